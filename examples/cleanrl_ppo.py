"""CleanRL-style PPO (after cleanrl/ppo_continuous_action.py) over the native vector env.

The differences from CleanRL's script, all due to the env being one gymnasium vector env:
- the env is ``gym.make_vec(..., vectorization_mode="vector_entry_point")`` (every sub-env stepped
  in one Rust call) with ``normalize_actions=True``, and CleanRL's per-env wrappers are
  gymnasium's vector wrappers (``gym.wrappers.vector.RecordEpisodeStatistics``, ``ClipAction``,
  ``NormalizeObservation``, ``TransformObservation``, ``NormalizeReward``, ``TransformReward``);
- episode statistics are read from ``infos["episode"]`` with its ``infos["_episode"]`` mask;
- autoreset is NEXT_STEP (``envs.metadata["autoreset_mode"]``): the step after an episode ends
  only resets its sub-env (the action is ignored, the reward is 0), so that step is masked out of
  the advantage computation and the loss; and since its observation is the episode's last one, a
  truncated episode bootstraps from it (only terminations cut the return).

    python examples/cleanrl_ppo.py --total-timesteps 1000000

PPO needs about 1 M steps to pass the passive damper (docs/training.md, "What a budget buys"):
at 100 k it is still below it, as expected.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import time

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
import torch.optim as optim
from gymnasium.vector import AutoresetMode
from torch.distributions.normal import Normal

import suspension_gym


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--env-id", default=suspension_gym.HALF_CAR_ID)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--total-timesteps", type=int, default=1_000_000)
    parser.add_argument("--learning-rate", type=float, default=3e-4)
    parser.add_argument("--num-envs", type=int, default=16, help="sub-environments of the native vector env")
    parser.add_argument("--num-threads", type=int, default=1, help="engine threads")
    parser.add_argument("--num-steps", type=int, default=256, help="steps per sub-env per rollout")
    parser.add_argument("--episode-steps", type=int, default=None, help="max_episode_steps (default: 10 s)")
    parser.add_argument("--gamma", type=float, default=0.95)
    parser.add_argument("--gae-lambda", type=float, default=0.95)
    parser.add_argument("--num-minibatches", type=int, default=32)
    parser.add_argument("--update-epochs", type=int, default=10)
    parser.add_argument("--clip-coef", type=float, default=0.2)
    parser.add_argument("--ent-coef", type=float, default=0.0)
    parser.add_argument("--vf-coef", type=float, default=0.5)
    parser.add_argument("--max-grad-norm", type=float, default=0.5)
    args = parser.parse_args()
    args.batch_size = args.num_envs * args.num_steps
    args.minibatch_size = args.batch_size // args.num_minibatches
    args.num_iterations = max(1, args.total_timesteps // args.batch_size)
    return args


def make_envs(args: argparse.Namespace) -> gym.vector.VectorEnv:
    """The native vector env in CleanRL's wrappers, as vector wrappers."""
    kwargs = {} if args.episode_steps is None else {"max_episode_steps": args.episode_steps}
    envs = gym.make_vec(
        args.env_id,
        num_envs=args.num_envs,
        vectorization_mode="vector_entry_point",
        num_threads=args.num_threads,
        normalize_actions=True,
        **kwargs,
    )
    envs = gym.wrappers.vector.RecordEpisodeStatistics(envs)
    envs = gym.wrappers.vector.ClipAction(envs)
    envs = gym.wrappers.vector.NormalizeObservation(envs)
    envs = gym.wrappers.vector.TransformObservation(envs, lambda obs: np.clip(obs, -10, 10))
    envs = gym.wrappers.vector.NormalizeReward(envs, gamma=args.gamma)
    envs = gym.wrappers.vector.TransformReward(envs, lambda reward: np.clip(reward, -10, 10))
    return envs


def layer_init(layer, std=2**0.5, bias_const=0.0):
    torch.nn.init.orthogonal_(layer.weight, std)
    torch.nn.init.constant_(layer.bias, bias_const)
    return layer


class Agent(nn.Module):
    def __init__(self, envs):
        super().__init__()
        obs_dim = int(np.prod(envs.single_observation_space.shape))
        act_dim = int(np.prod(envs.single_action_space.shape))
        self.critic = nn.Sequential(
            layer_init(nn.Linear(obs_dim, 64)),
            nn.Tanh(),
            layer_init(nn.Linear(64, 64)),
            nn.Tanh(),
            layer_init(nn.Linear(64, 1), std=1.0),
        )
        self.actor_mean = nn.Sequential(
            layer_init(nn.Linear(obs_dim, 64)),
            nn.Tanh(),
            layer_init(nn.Linear(64, 64)),
            nn.Tanh(),
            layer_init(nn.Linear(64, act_dim), std=0.01),
        )
        self.actor_logstd = nn.Parameter(torch.zeros(1, act_dim))

    def get_value(self, x):
        return self.critic(x)

    def get_action_and_value(self, x, action=None):
        action_mean = self.actor_mean(x)
        action_std = torch.exp(self.actor_logstd.expand_as(action_mean))
        probs = Normal(action_mean, action_std)
        if action is None:
            action = probs.sample()
        return action, probs.log_prob(action).sum(1), probs.entropy().sum(1), self.critic(x)


def main() -> dict:
    args = parse_args()
    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    torch.backends.cudnn.deterministic = True
    torch.set_num_threads(max(1, (os.cpu_count() or 2) - args.num_threads))  # the engine has the others
    device = torch.device("cpu")

    envs = make_envs(args)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert isinstance(envs.single_action_space, gym.spaces.Box), "only continuous action space is supported"
    agent = Agent(envs).to(device)
    optimizer = optim.Adam(agent.parameters(), lr=args.learning_rate, eps=1e-5)

    # Storage. dones[t] = 1: the episode of that sub-env ended at step t - 1, so step t is the
    # NEXT_STEP reset step (obs[t] is the episode's last observation).
    obs = torch.zeros((args.num_steps, args.num_envs) + envs.single_observation_space.shape).to(device)
    actions = torch.zeros((args.num_steps, args.num_envs) + envs.single_action_space.shape).to(device)
    logprobs = torch.zeros((args.num_steps, args.num_envs)).to(device)
    rewards = torch.zeros((args.num_steps, args.num_envs)).to(device)
    dones = torch.zeros((args.num_steps, args.num_envs)).to(device)
    terminateds = torch.zeros((args.num_steps, args.num_envs)).to(device)
    values = torch.zeros((args.num_steps, args.num_envs)).to(device)

    global_step = 0
    start_time = time.time()
    next_obs, _ = envs.reset(seed=args.seed)
    next_obs = torch.Tensor(next_obs).to(device)
    next_done = torch.zeros(args.num_envs).to(device)
    episode_returns, return_mismatch, masked_steps = [], 0.0, 0

    for iteration in range(1, args.num_iterations + 1):
        frac = 1.0 - (iteration - 1.0) / args.num_iterations
        optimizer.param_groups[0]["lr"] = frac * args.learning_rate

        for step in range(0, args.num_steps):
            global_step += args.num_envs
            obs[step] = next_obs
            dones[step] = next_done

            with torch.no_grad():
                action, logprob, _, value = agent.get_action_and_value(next_obs)
                values[step] = value.flatten()
            actions[step] = action
            logprobs[step] = logprob

            next_obs, reward, terminations, truncations, infos = envs.step(action.cpu().numpy())
            next_done = np.logical_or(terminations, truncations)
            rewards[step] = torch.tensor(reward).to(device).view(-1)
            terminateds[step] = torch.tensor(terminations, dtype=torch.float32).to(device)
            next_obs, next_done = torch.Tensor(next_obs).to(device), torch.Tensor(next_done).to(device)

            if "episode" in infos:
                for i in np.flatnonzero(infos["_episode"]):
                    episodic_return = float(infos["episode"]["r"][i])
                    episode_returns.append(episodic_return)
                    # The env's own return of the episode (raw rewards, as RecordEpisodeStatistics sees them).
                    return_mismatch = max(return_mismatch, abs(episodic_return - infos["episode_return"][i]))
                    print(
                        f"global_step={global_step}, episodic_return={episodic_return:.2f}, "
                        f"episodic_length={infos['episode']['l'][i]}"
                    )

        # Advantages (GAE) with the NEXT_STEP reset steps masked out.
        with torch.no_grad():
            valid = 1.0 - dones  # 0 at the reset steps
            next_value = agent.get_value(next_obs).reshape(1, -1)
            advantages = torch.zeros_like(rewards).to(device)
            lastgaelam = 0
            for t in reversed(range(args.num_steps)):
                if t == args.num_steps - 1:
                    episode_continues = 1.0 - next_done
                    nextvalues = next_value
                else:
                    episode_continues = 1.0 - dones[t + 1]
                    nextvalues = values[t + 1]  # after an episode's last step: V(its last observation)
                nextnonterminal = 1.0 - terminateds[t]  # truncation bootstraps, termination does not
                delta = rewards[t] + args.gamma * nextvalues * nextnonterminal - values[t]
                lastgaelam = delta + args.gamma * args.gae_lambda * episode_continues * lastgaelam
                advantages[t] = lastgaelam = lastgaelam * valid[t]
            returns = advantages + values

        b_obs = obs.reshape((-1,) + envs.single_observation_space.shape)
        b_logprobs = logprobs.reshape(-1)
        b_actions = actions.reshape((-1,) + envs.single_action_space.shape)
        b_advantages = advantages.reshape(-1)
        b_returns = returns.reshape(-1)
        b_values = values.reshape(-1)
        b_valid = np.flatnonzero(valid.reshape(-1).cpu().numpy())  # the loss sees the real steps only
        masked_steps += args.batch_size - len(b_valid)
        minibatch_size = max(1, len(b_valid) // args.num_minibatches)

        clipfracs = []
        for _epoch in range(args.update_epochs):
            b_inds = np.random.permutation(b_valid)
            for start in range(0, len(b_inds), minibatch_size):
                mb_inds = b_inds[start : start + minibatch_size]

                _, newlogprob, entropy, newvalue = agent.get_action_and_value(b_obs[mb_inds], b_actions[mb_inds])
                logratio = newlogprob - b_logprobs[mb_inds]
                ratio = logratio.exp()
                with torch.no_grad():
                    approx_kl = ((ratio - 1) - logratio).mean()
                    clipfracs += [((ratio - 1.0).abs() > args.clip_coef).float().mean().item()]

                mb_advantages = b_advantages[mb_inds]
                mb_advantages = (mb_advantages - mb_advantages.mean()) / (mb_advantages.std(unbiased=False) + 1e-8)
                pg_loss1 = -mb_advantages * ratio
                pg_loss2 = -mb_advantages * torch.clamp(ratio, 1 - args.clip_coef, 1 + args.clip_coef)
                pg_loss = torch.max(pg_loss1, pg_loss2).mean()

                newvalue = newvalue.view(-1)
                v_loss_unclipped = (newvalue - b_returns[mb_inds]) ** 2
                v_clipped = b_values[mb_inds] + torch.clamp(newvalue - b_values[mb_inds], -args.clip_coef, args.clip_coef)
                v_loss = 0.5 * torch.max(v_loss_unclipped, (v_clipped - b_returns[mb_inds]) ** 2).mean()

                loss = pg_loss - args.ent_coef * entropy.mean() + v_loss * args.vf_coef
                optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
                optimizer.step()

        print(
            f"iteration {iteration}/{args.num_iterations}: SPS {int(global_step / (time.time() - start_time))}, "
            f"approx_kl {approx_kl.item():.4f}, clipfrac {np.mean(clipfracs):.3f}"
        )

    envs.close()
    summary = {
        "global_step": global_step,
        "episodes": len(episode_returns),
        "mean_return_last_10": float(np.mean(episode_returns[-10:])) if episode_returns else None,
        "max_return_mismatch": return_mismatch,
        "masked_reset_steps": masked_steps,
    }
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    main()
