"""Long run: ``python -m benches.soak [--steps 1e8] [--num-envs 1024] [--num-threads 2]``.

Steps a native vector environment with autoresets for a given number of env-steps, under
actions that sweep beyond the damper's range, and reports the resident memory at the start
(after warm-up) and at the end, and the number of non-finite observations or rewards (which
should be zero). A leak shows as memory growing with the run's length.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import gymnasium as gym
import numpy as np

from suspension_gym import HALF_CAR_ID


def resident_mb() -> float:
    """Current resident set size (MB), from /proc where available, else the peak."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def long_run(
    total_steps: int,
    num_envs: int = 1024,
    num_threads: int = 2,
    progress_every: float = 0.0,
    env_id: str = HALF_CAR_ID,
    **env_kwargs,
) -> dict:
    """Run and report: steps, seconds, env-steps/s, RSS at start and end (MB), non-finite count,
    episodes completed."""
    venv = gym.make_vec(
        env_id,
        num_envs=num_envs,
        vectorization_mode="vector_entry_point",
        num_threads=num_threads,
        road_class_choices=list("ABCDEFGH"),
        speed_kmh_range=(5.0, 200.0),
        copy=False,
        **env_kwargs,
    )
    obs, _ = venv.reset(seed=0)
    action_space = venv.single_action_space
    assert isinstance(action_space, gym.spaces.Box)
    low, high = action_space.low, action_space.high
    span = high - low
    # A fixed bank of actions from 50 % below c_min to 50 % above c_max, cycled.
    rng = np.random.default_rng(0)
    bank = [(low - 0.5 * span + 2.0 * span * rng.random((num_envs, low.size))).astype(np.float32) for _ in range(64)]
    for k in range(50):
        venv.step(bank[k % 64])
    start_rss = resident_mb()
    steps_per_call = num_envs
    calls = max(1, total_steps // steps_per_call)
    non_finite = 0
    episodes = 0
    start = time.time()
    last_report = start
    for k in range(calls):
        obs, rewards, terminated, truncated, _ = venv.step(bank[k % 64])
        if not (np.isfinite(obs).all() and np.isfinite(rewards).all()):
            non_finite += int((~np.isfinite(obs)).any(axis=1).sum() + (~np.isfinite(rewards)).sum())
        episodes += int(truncated.sum() + terminated.sum())
        if progress_every and time.time() - last_report > progress_every:
            last_report = time.time()
            print(f"{(k + 1) * steps_per_call:.3e} steps, RSS {resident_mb():.1f} MB", file=sys.stderr, flush=True)
    seconds = time.time() - start
    return {
        "steps": calls * steps_per_call,
        "seconds": round(seconds, 1),
        "env_steps_per_s": round(calls * steps_per_call / seconds),
        "rss_start_mb": round(start_rss, 1),
        "rss_end_mb": round(resident_mb(), 1),
        "non_finite": non_finite,
        "episodes": episodes,
        "num_envs": num_envs,
        "num_threads": num_threads,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benches.soak", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--steps", type=float, default=1e8)
    parser.add_argument("--num-envs", type=int, default=1024)
    parser.add_argument("--num-threads", type=int, default=2)
    args = parser.parse_args(argv)
    report = long_run(int(args.steps), args.num_envs, args.num_threads, progress_every=60.0)
    print(json.dumps(report, indent=2))
    return 0 if report["non_finite"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
