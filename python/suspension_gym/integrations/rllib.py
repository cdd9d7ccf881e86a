"""Sampling throughput of Ray RLlib (new API stack) on suspension_gym: the native vector env in
each env runner against RLlib's default, gymnasium's SyncVectorEnv of single envs.

``python -m suspension_gym.integrations.rllib --bench`` builds PPO (its default RLModule, exploring) with 1 and
2 env runners, each holding ``--envs-per-runner`` sub-environments, once with
``gym_env_vectorize_mode="vector_entry_point"`` (the native vector env, ``num_threads=1``) and
once with ``"sync"`` (RLlib's default), and times ``EnvRunner.sample`` on all runners at once,
alternating the setups over ``--repeats`` rounds in the same run. Sampled env-steps/s count
every sub-environment step, including RLlib's own per-step work (RLModule forward pass,
connectors, episode bookkeeping). The training example is ``examples/rllib_ppo.py``.
Requires the ``rllib`` extra (ray[rllib] and torch).
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

import numpy as np

from .. import HALF_CAR_ID, extras

#: The two ways RLlib vectorises the env in each env runner.
VECTORIZE_MODES = ("vector_entry_point", "sync")


def import_ray() -> Any:
    """``ray``, or an ImportError that says how to install it."""
    extras.require("RLlib", "ray.rllib")
    import ray

    return ray


def sampling_config(
    env_id: str, env_kwargs: dict[str, Any], num_env_runners: int, envs_per_runner: int, vectorize_mode: str
) -> Any:
    """A PPO config whose env runners sample ``env_id``: ``vectorize_mode`` ``"vector_entry_point"``
    gives each runner one native vector env (``num_threads=1``), ``"sync"`` a SyncVectorEnv."""
    from ray.rllib.algorithms.ppo import PPOConfig

    if vectorize_mode not in VECTORIZE_MODES:
        raise ValueError(f"invalid `vectorize_mode`: must be one of {', '.join(VECTORIZE_MODES)}, got {vectorize_mode!r}")
    for name, value in (("num_env_runners", num_env_runners), ("envs_per_runner", envs_per_runner)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"invalid `{name}`: must be a positive integer, got {value!r}")
    env_config = dict(env_kwargs)
    if vectorize_mode == "vector_entry_point":
        env_config["num_threads"] = 1
    return (
        PPOConfig()
        .environment(env=f"suspension_gym:{env_id}", env_config=env_config)
        .env_runners(
            num_env_runners=num_env_runners, num_envs_per_env_runner=envs_per_runner, gym_env_vectorize_mode=vectorize_mode
        )
    )


def sampling_rate(algo: Any, steps_per_runner: int) -> float:
    """Sampled env-steps/s of all remote env runners of ``algo`` sampling ``steps_per_runner``
    env steps each, at the same time."""
    start = time.perf_counter()
    counts = algo.env_runner_group.foreach_env_runner(
        lambda runner: sum(episode.env_steps() for episode in runner.sample(num_timesteps=steps_per_runner, explore=True)),
        local_env_runner=False,
    )
    return sum(counts) / (time.perf_counter() - start)


def bench(
    runner_counts: tuple[int, ...] = (1, 2),
    envs_per_runner: int = 16,
    steps_per_runner: int = 20_000,
    repeats: int = 3,
    env_id: str = HALF_CAR_ID,
    env_kwargs: dict[str, Any] | None = None,
    num_cpus: int | None = None,
) -> dict[str, Any]:
    """Sampled env-steps/s for every (env runner count, vectorize mode), ``repeats`` rounds each,
    the setups alternating within every round. Starts (and shuts down) a local Ray with
    ``num_cpus`` unless one is running. Returns the rates and their medians."""
    ray = import_ray()
    env_kwargs = dict({"normalize_actions": True} if env_kwargs is None else env_kwargs)
    started = not ray.is_initialized()
    if started:
        # All setups' env runners exist at once (each reserves one logical CPU) so that the rounds
        # can alternate between them; only one setup samples at a time.
        ray.init(num_cpus=num_cpus or 1 + len(VECTORIZE_MODES) * sum(runner_counts))
    algos: dict[tuple[int, str], Any] = {}
    rates: dict[tuple[int, str], list[float]] = {}
    try:
        for count in runner_counts:
            for mode in VECTORIZE_MODES:
                algo = sampling_config(env_id, env_kwargs, count, envs_per_runner, mode).build_algo()
                sampling_rate(algo, 1000)  # first reset, torch warm-up
                algos[count, mode], rates[count, mode] = algo, []
        for r in range(repeats):
            for key, algo in algos.items():
                rates[key].append(sampling_rate(algo, steps_per_runner))
                print(
                    f"round {r + 1}/{repeats}: {key[0]} env runner(s), {key[1]}: {rates[key][-1]:,.0f} env-steps/s",
                    file=sys.stderr,
                )
    finally:
        for algo in algos.values():
            algo.stop()
        if started:
            ray.shutdown()
    return {
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "envs_per_runner": envs_per_runner,
        "steps_per_runner": steps_per_runner,
        "repeats": repeats,
        "rates": {f"{count}/{mode}": values for (count, mode), values in rates.items()},
        "median": {f"{count}/{mode}": float(np.median(values)) for (count, mode), values in rates.items()},
    }


def format_report(result: dict[str, Any]) -> str:
    """The bench result as a Markdown table: one row per env runner count."""
    counts = sorted({int(key.split("/")[0]) for key in result["median"]})
    lines = [
        f"RLlib sampled env-steps/s, {result['env_id']}, {result['envs_per_runner']} sub-envs per env runner, "
        f"{result['steps_per_runner']:,} steps per runner per round, median of {result['repeats']} rounds",
        "",
        "| env runners | native vector env (vector_entry_point) | SyncVectorEnv (RLlib default) | ratio |",
        "| --- | --- | --- | --- |",
    ]
    for count in counts:
        native, sync = result["median"][f"{count}/vector_entry_point"], result["median"][f"{count}/sync"]
        lines.append(f"| {count} | {native:,.0f} | {sync:,.0f} | {native / sync:.2f}x |")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m suspension_gym.integrations.rllib",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--bench", action="store_true", required=True, help="run the sampling throughput comparison")
    parser.add_argument("--runners", default="1,2", help="env runner counts, comma separated")
    parser.add_argument("--envs-per-runner", type=int, default=16, help="sub-environments per env runner")
    parser.add_argument("--steps", type=int, default=20_000, help="env steps sampled per env runner per round")
    parser.add_argument("--repeats", type=int, default=3, help="rounds")
    parser.add_argument(
        "--num-cpus",
        type=int,
        default=None,
        help="logical CPUs of the local Ray (default: one per env runner of all setups, plus one)",
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        counts = tuple(int(c) for c in args.runners.split(","))
    except ValueError:
        parser.error(f"invalid --runners: {args.runners!r}; give comma-separated integers, e.g. 1,2")
    print(format_report(bench(counts, args.envs_per_runner, args.steps, args.repeats, num_cpus=args.num_cpus)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
