"""PPO from Ray RLlib (new API stack) on the semi-active half car, scaled out over env runners.

Each env runner holds one native vector env (``gym_env_vectorize_mode="vector_entry_point"``)
of ``--envs-per-runner`` sub-environments, stepped in one Rust call on one thread
(``num_threads=1``: the env runners are the parallelism). The env's keywords travel in
``env_config``. The env is named by its id (``import suspension_gym`` registers the ids with Ray
Tune's registry, which makes them in every env runner) or, with ``--register``, through a
``ray.tune.register_env`` of your own under another name, with the package's creator
(``suspension_gym.integrations.ray_registry.make_env``: the native vector env when RLlib asks for
``num_envs`` sub-environments).

    python examples/rllib_ppo.py --iterations 50 --env-runners 2
    python examples/rllib_ppo.py --register                      # name the env by register_env
    ray start --head                                             # on a cluster: the head node,
    ray start --address HEAD_IP:6379                             # then on every other node,
    python examples/rllib_ppo.py --address auto --env-runners 32 # then from any node

A callback also logs the env's own ``episode_return`` (``info`` at each episode's last step)
beside RLlib's ``env_runners/episode_return_mean``; the last line printed is a JSON summary.
Needs the ``rllib`` extra (``pip install "suspension-gym[rllib]"``).
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import time

import ray
from ray.rllib.algorithms.ppo import PPOConfig
from ray.tune.registry import register_env

import suspension_gym
from suspension_gym.integrations import ray_registry

ENV_ID = suspension_gym.HALF_CAR_ID
#: The name under which --register registers the creator with Ray Tune.
REGISTERED_NAME = "suspension-half-car"


#: The env creator --register registers: the package's own (the native vector env when RLlib
#: passes ``num_envs``, else a single env; the other keys of the env config are its keywords).
make_suspension_env = functools.partial(ray_registry.make_env, ENV_ID)


def log_env_episode_return(episode, env_runner, metrics_logger, **kwargs) -> None:
    """on_episode_end: log the env's own ``episode_return`` over the window RLlib averages its
    ``episode_return_mean`` over, and how far RLlib's return of the episode is from it."""
    config = env_runner.config
    window = max(1, math.ceil(config.metrics_num_episodes_for_smoothing / (config.num_env_runners or 1)))
    env_return = float(episode.get_infos(-1)["episode_return"])
    metrics_logger.log_value("env_episode_return_mean", env_return, reduce="mean", window=window)
    metrics_logger.log_value("env_episode_return_min", env_return, reduce="min", window=window)
    metrics_logger.log_value("env_episode_return_max", env_return, reduce="max", window=window)
    mismatch = abs(episode.get_return() - env_return)
    metrics_logger.log_value("episode_return_mismatch_max", mismatch, reduce="max", window=window)


def build_config(args: argparse.Namespace) -> PPOConfig:
    """PPO over ``args.env_runners`` env runners, each with a vector env of
    ``args.envs_per_runner`` sub-environments (native unless ``args.vectorize == "sync"``)."""
    env_config = {"normalize_actions": True}
    if args.episode_steps is not None:
        env_config["max_episode_steps"] = args.episode_steps
    if args.vectorize == "vector_entry_point":
        env_config["num_threads"] = 1
    env = REGISTERED_NAME if args.register else ENV_ID
    return (
        PPOConfig()
        .environment(env=env, env_config=env_config)
        .env_runners(
            num_env_runners=args.env_runners,
            num_envs_per_env_runner=args.envs_per_runner,
            gym_env_vectorize_mode=args.vectorize,
            rollout_fragment_length="auto",
        )
        .training(
            train_batch_size_per_learner=args.train_batch,
            minibatch_size=min(512, args.train_batch),
            num_epochs=args.epochs,
            gamma=0.95,
            lr=3e-4,
        )
        .callbacks(on_episode_end=log_env_episode_return)
        .debugging(seed=args.seed)
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--iterations", type=int, default=20, help="PPO training iterations")
    parser.add_argument("--env-runners", type=int, default=2, help="env runners (Ray actors)")
    parser.add_argument("--envs-per-runner", type=int, default=16, help="sub-environments per env runner")
    parser.add_argument(
        "--vectorize",
        choices=("vector_entry_point", "sync"),
        default="vector_entry_point",
        help="vector env of each env runner: the native one, or RLlib's default SyncVectorEnv",
    )
    parser.add_argument(
        "--episode-steps", type=int, default=None, help="max_episode_steps (default: the env's 10 s = 1000 steps)"
    )
    parser.add_argument("--train-batch", type=int, default=8000, help="env steps per training iteration")
    parser.add_argument("--epochs", type=int, default=10, help="PPO epochs per iteration")
    parser.add_argument("--register", action="store_true", help="name the env through ray.tune.register_env")
    parser.add_argument("--address", default=None, help="Ray cluster address (e.g. auto); default: a local Ray")
    parser.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray (default: all)")
    parser.add_argument("--seed", type=int, default=0)
    return parser


def main(argv: list[str] | None = None) -> dict:
    args = build_parser().parse_args(argv)
    if args.address is not None:
        ray.init(address=args.address)
    else:
        ray.init(num_cpus=args.num_cpus)
    if args.register:
        register_env(REGISTERED_NAME, make_suspension_env)
    algo = build_config(args).build_algo()
    start = time.perf_counter()
    for iteration in range(1, args.iterations + 1):
        runners = algo.train()["env_runners"]
        print(
            f"iteration {iteration}: episode_return_mean {runners.get('episode_return_mean', float('nan')):.2f} "
            f"(env's own {runners.get('env_episode_return_mean', float('nan')):.2f}), "
            f"{runners['num_episodes_lifetime']} episodes, {runners['num_env_steps_sampled_lifetime']} env steps",
            flush=True,
        )
    summary = {
        key: runners.get(key)
        for key in (
            "episode_return_mean",
            "episode_return_min",
            "episode_return_max",
            "env_episode_return_mean",
            "env_episode_return_min",
            "env_episode_return_max",
            "episode_return_mismatch_max",
            "num_episodes_lifetime",
            "num_env_steps_sampled_lifetime",
        )
    }
    summary["wall_time_s"] = time.perf_counter() - start
    algo.stop()
    ray.shutdown()
    print(json.dumps(summary))
    return summary


if __name__ == "__main__":
    main()
