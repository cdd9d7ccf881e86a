"""Train a Stable-Baselines3 agent on the native vector environment.

``python -m suspension_gym.train`` (or ``suspension-gym-train``, or ``agents/train.py``):
PPO by default (SAC and TD3 selectable) on :class:`suspension_gym.sb3.SB3VecEnv` with
observation and reward normalisation (``VecNormalize``), a progress bar, periodic evaluation
on held-out seeds, and TensorBoard logs when tensorboard is installed. It writes, side by side
in ``--out``:

- ``model.zip``: the SB3 model,
- ``vecnormalize.pkl``: the observation normalisation statistics,
- ``policy.npz``: the deterministic policy exported to plain arrays (evaluated by
  :func:`suspension_gym.benchmark.load_agent` without torch),
- ``training_record.json``: command line, versions, seed, wall time, steps, evaluations.

Requires the ``train`` extra (stable-baselines3, tqdm, rich).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import platform
import sys
import time
from typing import Any

import gymnasium as gym
import numpy as np

from . import HALF_CAR_ID, QUARTER_CAR_ID

#: Training conditions: a random ISO class among A-D and a random speed in 40-100 km/h per
#: episode, the ranges of the benchmark suite; actions normalised to [-1, 1] for SB3.
DEFAULT_ENV_KWARGS: dict[str, Any] = {
    "normalize_actions": True,
    "road_class_choices": ["A", "B", "C", "D"],
    "speed_kmh_range": [40.0, 100.0],
}
#: Seeds of the evaluations during training (held out from training, which uses --seed).
EVAL_SEED = 10_000_000
#: Seeds the benchmark suite uses start here; training never uses them.
BENCHMARK_SEED_BASE = 20_000_000


def _parse_kwargs(pairs: list[str]) -> dict[str, Any]:
    """``key=value`` pairs, values parsed as JSON when possible (numbers, lists, bools)."""
    out: dict[str, Any] = {}
    for pair in pairs:
        if "=" not in pair:
            raise ValueError(f"invalid `--env-kwarg`: expected key=value, got {pair!r}")
        key, raw = pair.split("=", 1)
        try:
            out[key] = json.loads(raw)
        except json.JSONDecodeError:
            out[key] = raw
    return out


def export_policy(model: Any, vecnormalize: Any, path: pathlib.Path) -> None:
    """Write the deterministic policy of an on- or off-policy SB3 model as plain arrays: the
    observation normalisation, the layers of the actor MLP and its activation."""
    import torch

    policy = model.policy
    arrays: dict[str, np.ndarray] = {}
    if hasattr(policy, "mlp_extractor"):  # PPO / A2C: shared extractor + action_net
        layers = [m for m in policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
        layers.append(policy.action_net)
        activation = type(next(m for m in policy.mlp_extractor.policy_net if not isinstance(m, torch.nn.Linear))).__name__
        squash = False
    else:  # SAC / TD3: actor.latent_pi + mu
        actor = policy.actor
        layers = [m for m in actor.latent_pi if isinstance(m, torch.nn.Linear)]
        layers.append(actor.mu)
        activation = type(next(m for m in actor.latent_pi if not isinstance(m, torch.nn.Linear))).__name__
        squash = True
    for i, layer in enumerate(layers):
        arrays[f"w{i}"] = layer.weight.detach().cpu().numpy().astype(np.float64)
        arrays[f"b{i}"] = layer.bias.detach().cpu().numpy().astype(np.float64)
    rms = vecnormalize.obs_rms
    arrays["obs_mean"] = np.asarray(rms.mean, dtype=np.float64)
    arrays["obs_var"] = np.asarray(rms.var, dtype=np.float64)
    arrays["clip_obs"] = np.float64(vecnormalize.clip_obs)
    arrays["epsilon"] = np.float64(vecnormalize.epsilon)
    arrays["layers"] = np.int64(len(layers))
    arrays["activation"] = np.array(activation)
    arrays["squash"] = np.bool_(squash)
    arrays["action_low"] = np.asarray(model.action_space.low, dtype=np.float64)
    arrays["action_high"] = np.asarray(model.action_space.high, dtype=np.float64)
    np.savez(path, **arrays)


def evaluate_model(model: Any, vecnormalize: Any, env_id: str, env_kwargs: dict[str, Any], episodes: int) -> dict[str, float]:
    """Mean return and metrics of the deterministic policy over `episodes` held-out episodes."""
    from .sb3 import SB3VecEnv

    venv = gym.make_vec(env_id, num_envs=episodes, vectorization_mode="vector_entry_point", num_threads=1, **env_kwargs)
    env = SB3VecEnv(venv)
    env.seed(EVAL_SEED)
    obs = env.reset()
    returns = np.zeros(episodes)
    done_metrics: list[dict[str, float]] = [{} for _ in range(episodes)]
    finished = np.zeros(episodes, dtype=bool)
    while not finished.all():
        actions, _ = model.predict(vecnormalize.normalize_obs(obs), deterministic=True)
        obs, rewards, dones, infos = env.step(actions)
        returns += np.where(finished, 0.0, rewards)
        for i in np.flatnonzero(dones & ~finished):
            done_metrics[i] = infos[i]["episode_metrics"]
        finished |= dones
    keys = ("iso_weighted_heave_rms", "pitch_acc_rms", "tyre_load_ratio_rms", "stroke_peak")
    out = {"mean_return": float(returns.mean())}
    for key in keys:
        values = [m[key] for m in done_metrics if key in m]
        if values:
            out[key] = float(np.mean(values))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="suspension-gym-train", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env-id", default=HALF_CAR_ID, choices=(HALF_CAR_ID, QUARTER_CAR_ID))
    parser.add_argument("--env-kwarg", action="append", default=[], metavar="KEY=VALUE",
                        help="environment keyword (JSON values), overriding the training defaults")
    parser.add_argument("--algo", choices=("ppo", "sac", "td3"), default="ppo")
    parser.add_argument("--timesteps", type=int, default=24_000_000)
    parser.add_argument("--n-envs", type=int, default=64)
    parser.add_argument("--num-threads", type=int, default=1, help="engine threads (the learner uses the rest)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-every", type=int, default=2_000_000, help="timesteps between evaluations (0: none)")
    parser.add_argument("--eval-episodes", type=int, default=16)
    parser.add_argument("--gamma", type=float, default=0.95)
    parser.add_argument("--learning-rate", type=float, default=3e-4)
    parser.add_argument("--n-steps", type=int, default=256, help="PPO: steps per environment per update")
    parser.add_argument("--batch-size", type=int, default=2048)
    parser.add_argument("--n-epochs", type=int, default=10, help="PPO: epochs per update")
    parser.add_argument("--ent-coef", type=float, default=0.0)
    parser.add_argument("--net", default="64,64", help="hidden layer sizes, comma separated")
    parser.add_argument("--log-std-init", type=float, default=-1.0, help="PPO: initial log std of the actions")
    parser.add_argument("--out", default="agents/ppo_half_car")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)

    import stable_baselines3 as sb3
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from .sb3 import SB3VecEnv

    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    env_kwargs = {**DEFAULT_ENV_KWARGS, **_parse_kwargs(args.env_kwarg)}
    if env_kwargs.get("normalize_actions") is not True:
        raise ValueError("invalid `normalize_actions`: training needs normalize_actions=True")
    torch.set_num_threads(max(1, 2 - args.num_threads))
    venv = gym.make_vec(args.env_id, num_envs=args.n_envs, vectorization_mode="vector_entry_point",
                        num_threads=args.num_threads, **env_kwargs)
    env = SB3VecEnv(venv)
    env.seed(args.seed)
    env = VecNormalize(VecMonitor(env), norm_obs=True, norm_reward=True, gamma=args.gamma)
    net = [int(x) for x in args.net.split(",") if x]

    try:
        import tensorboard  # noqa: F401

        tensorboard_log = str(out / "tensorboard")
    except ImportError:
        tensorboard_log = None
    if args.algo == "ppo":
        model = sb3.PPO("MlpPolicy", env, n_steps=args.n_steps, batch_size=args.batch_size, n_epochs=args.n_epochs,
                        learning_rate=args.learning_rate, gamma=args.gamma, gae_lambda=0.95, clip_range=0.2,
                        ent_coef=args.ent_coef, policy_kwargs={"net_arch": net, "log_std_init": args.log_std_init},
                        seed=args.seed, device="cpu", tensorboard_log=tensorboard_log, verbose=0)
    else:
        algo = sb3.SAC if args.algo == "sac" else sb3.TD3
        model = algo("MlpPolicy", env, learning_starts=10_000, batch_size=256, train_freq=1, gradient_steps=1,
                     learning_rate=args.learning_rate, gamma=args.gamma, policy_kwargs={"net_arch": net},
                     seed=args.seed, device="cpu", tensorboard_log=tensorboard_log, verbose=0)

    evaluations: list[dict[str, Any]] = []

    class Evaluate(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.next_at = args.eval_every

        def _on_step(self) -> bool:
            if args.eval_every and self.num_timesteps >= self.next_at:
                self.next_at += args.eval_every
                result = {"timesteps": int(self.num_timesteps), **evaluate_model(self.model, env, args.env_id, env_kwargs, args.eval_episodes)}
                evaluations.append(result)
                print(f"eval at {result['timesteps']}: mean return {result['mean_return']:.1f}", file=sys.stderr, flush=True)
            return True

    start = time.time()
    model.learn(total_timesteps=args.timesteps, callback=Evaluate(), progress_bar=not args.no_progress)
    wall = time.time() - start
    final = evaluate_model(model, env, args.env_id, env_kwargs, args.eval_episodes)

    model.save(out / "model.zip")
    env.save(str(out / "vecnormalize.pkl"))
    export_policy(model, env, out / "policy.npz")
    record = {
        "command": [sys.executable, "-m", "suspension_gym.train", *(argv if argv is not None else sys.argv[1:])],
        "algo": args.algo,
        "env_id": args.env_id,
        "env_kwargs": env_kwargs,
        "n_envs": args.n_envs,
        "seed": args.seed,
        "timesteps": int(model.num_timesteps),
        "wall_time_s": round(wall, 1),
        "versions": {
            "python": platform.python_version(),
            "suspension_gym": __import__("suspension_gym").__version__,
            "stable_baselines3": sb3.__version__,
            "torch": torch.__version__,
            "gymnasium": gym.__version__,
            "numpy": np.__version__,
        },
        "machine": {"cpus": __import__("os").cpu_count(), "platform": platform.platform()},
        "evaluations": evaluations,
        "final_evaluation": final,
    }
    (out / "training_record.json").write_text(json.dumps(record, indent=2) + "\n")
    print(f"wrote {out}/model.zip, vecnormalize.pkl, policy.npz, training_record.json "
          f"({record['timesteps']} steps in {wall:.0f} s; final mean return {final['mean_return']:.1f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
