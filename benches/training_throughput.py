"""End-to-end training throughput: ``python -m benches.training_throughput``.

Env-steps per second of whole training runs, the learner included, on the half car with the
training CLI's roads, in one run so that the ratios compare like with like on a shared machine:

- the recommended from-scratch recipe (CMA-ES of a linear policy with force actions,
  docs/training.md "Force actions and a linear policy") and the one-minute PPO recipe (force
  actions, the docs' first tutorial), both through ``python -m suspension_gym.train``;
- the training CLI's PPO settings (the shipped PPO agent's);
- Stable-Baselines3's PPO and SAC at their default settings on the same env through
  :class:`suspension_gym.sb3.SB3VecEnv`, on 1 environment (``make_vec_env``'s default) and, for
  PPO, on 64.

Each contender runs for about ``--seconds`` (a fixed number of steps for the CLI runs, chosen
from a short probe; for the others, whole rollouts and their updates until the time is up, at
least one), timed from its setup to its end (the CLI runs' final evaluation included), torch on
the cores the engine leaves; the contenders take turns ``--repeats`` times and the median rate
of each is reported, with its ratio to the recommended recipe. Needs the ``train`` extra
(stable-baselines3, cma).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Callable

import gymnasium as gym

from suspension_gym import HALF_CAR_ID
from suspension_gym.training import train

#: The recommended from-scratch recipe's arguments (docs/training.md, "Force actions and a linear
#: policy"), but its length and its observation mode (the throughput is the same with either).
CMAES_RECIPE = ["--algo", "cmaes", "--net", "", "--episodes-per-candidate", "16", "--sigma", "0.05"]
CMAES_RECIPE += ["--env-kwarg", "action_mode=force"]
#: The one-minute PPO recipe's arguments (docs/training.md, the first tutorial), but its length.
PPO_MINUTE_RECIPE = ["--algo", "ppo", "--env-kwarg", "action_mode=force", "--n-envs", "16", "--n-steps", "256"]
PPO_MINUTE_RECIPE += ["--batch-size", "1024", "--n-epochs", "4", "--learning-rate", "1e-3", "--log-std-init", "-1.5"]
#: The training CLI's PPO defaults (the shipped PPO agent's settings).
PPO_CLI = ["--algo", "ppo"]


@dataclasses.dataclass(frozen=True)
class Contender:
    name: str
    #: (seconds) -> (env-steps, wall seconds of the training loop)
    run: Callable[[float], tuple[int, float]]


def learner_threads() -> int:
    """Torch's threads in every contender: the training CLI's rule (the cores its one engine
    thread leaves)."""
    return max(1, (os.cpu_count() or 2) - 1)


def cli_run(arguments: list[str], steps_per_second_guess: float) -> Callable[[float], tuple[int, float]]:
    """A run of the training CLI for about ``seconds``: its record's steps, and the wall time of
    the whole call (setup, training and the final evaluation)."""

    def run(seconds: float) -> tuple[int, float]:
        timesteps = max(1, int(seconds * steps_per_second_guess))
        with tempfile.TemporaryDirectory() as out:
            argv = [*arguments, "--timesteps", str(timesteps), "--eval-every", "0", "--no-progress", "--out", out]
            start = time.perf_counter()
            train.main(argv)
            wall = time.perf_counter() - start
            with open(f"{out}/training_record.json") as file:
                record = json.load(file)
        return int(record["timesteps"]), wall

    return run


def sb3_default_run(algo: str, n_envs: int) -> Callable[[float], tuple[int, float]]:
    """SB3's ``algo`` at its default settings on ``n_envs`` native environments: whole rollouts
    and their updates until ``seconds`` have passed (at least one); the steps, and the wall time
    of the setup and the training."""

    def run(seconds: float) -> tuple[int, float]:
        import stable_baselines3 as sb3
        import torch
        from stable_baselines3.common.callbacks import BaseCallback

        from suspension_gym.sb3 import SB3VecEnv

        class Stop(BaseCallback):
            """Stops at the first step of a rollout that begins after ``seconds``, once at
            least one rollout has ended (and been learnt from)."""

            rollouts_ended = 0
            starting = False

            def _on_rollout_start(self) -> None:
                self.starting = True

            def _on_rollout_end(self) -> None:
                self.rollouts_ended += 1

            def _on_step(self) -> bool:
                first, self.starting = self.starting, False
                return not (first and self.rollouts_ended > 0 and time.perf_counter() - start >= seconds)

        torch.set_num_threads(learner_threads())
        start = time.perf_counter()
        venv = gym.make_vec(
            HALF_CAR_ID, num_envs=n_envs, vectorization_mode="vector_entry_point", num_threads=1, **train.DEFAULT_ENV_KWARGS
        )
        env = SB3VecEnv(venv)
        model = getattr(sb3, algo)("MlpPolicy", env, seed=0, device="cpu")
        model.learn(total_timesteps=10**12, callback=Stop())
        wall = time.perf_counter() - start
        env.close()
        return int(model.num_timesteps), wall

    return run


#: The CLI contenders: name, arguments, and a first guess of their rate (env-steps/s) that
#: sizes their probe run.
CLI_CONTENDERS = (
    ("CMA-ES, the from-scratch recipe (train CLI)", CMAES_RECIPE, 300_000.0),
    ("PPO, the one-minute recipe (train CLI)", PPO_MINUTE_RECIPE, 15_000.0),
    ("PPO, the train CLI's defaults (64 envs)", PPO_CLI, 12_000.0),
)


def contenders(probe_seconds: float) -> list[Contender]:
    """The CLI contenders, each sized by the rate of a probe run of ``probe_seconds``, then SB3's
    defaults."""
    out = []
    for name, arguments, guess in CLI_CONTENDERS:
        steps, wall = cli_run(arguments, guess)(probe_seconds)
        out.append(Contender(name, cli_run(arguments, steps / max(wall, 1e-9))))
    return [
        *out,
        Contender("SB3 PPO defaults, 64 envs", sb3_default_run("PPO", 64)),
        Contender("SB3 PPO defaults, 1 env", sb3_default_run("PPO", 1)),
        Contender("SB3 SAC defaults, 1 env", sb3_default_run("SAC", 1)),
    ]


def measure(seconds: float, repeats: int) -> list[dict]:
    """Every contender ``repeats`` times, taken in turn (so that a change of the machine's load
    falls on all of them), the median rate of each."""
    runs = contenders(min(seconds, 5.0))
    rates: dict[str, list[float]] = {contender.name: [] for contender in runs}
    for _ in range(repeats):
        for contender in runs:
            steps, wall = contender.run(seconds)
            rates[contender.name].append(steps / wall)
            print(f"{contender.name}: {steps / wall:,.0f} env-steps/s", file=sys.stderr, flush=True)
    return [{"name": name, "rate": statistics.median(values), "rates": values} for name, values in rates.items()]


def report(rows: list[dict], seconds: float, repeats: int) -> str:
    reference = rows[0]["rate"]
    lines = [
        f"End-to-end training throughput, half car, the training CLI's roads ({repeats} runs of about {seconds:g} s each, "
        "median; env-steps per second including the learner):",
        "",
        "| run | env-steps/s | vs the CMA-ES recipe |",
        "|---|---:|---:|",
    ]
    for row in rows:
        lines.append(f"| {row['name']} | {row['rate']:,.0f} | {row['rate'] / reference:.3g}x |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benches.training_throughput", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seconds", type=float, default=30.0, help="approximate length of one training run")
    parser.add_argument("--repeats", type=int, default=3, help="runs per contender (median reported)")
    parser.add_argument("--out", help="also write the Markdown table to this file")
    args = parser.parse_args(argv)
    if not args.seconds > 0:
        parser.error(f"argument --seconds: must be positive, got {args.seconds}")
    if args.repeats < 1:
        parser.error(f"argument --repeats: at least 1, got {args.repeats}")
    text = report(measure(args.seconds, args.repeats), args.seconds, args.repeats)
    print(text)
    if args.out:
        with open(args.out, "w") as file:
            file.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
