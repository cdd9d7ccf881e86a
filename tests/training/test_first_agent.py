"""docs/training.md's "A first agent in a minute": the recorded one-minute runs
(``baselines/results/learning/minute``) are the documented commands, and their held-out returns
and paired differences from the tuned passive damper are what the code gives now. The PPO recipe
with force actions and the CMA-ES recipe beat the tuned passive damper on the held-out suite in
every seed, their paired intervals above zero; the same minute of PPO with damping actions does
not."""

from __future__ import annotations

import csv
import json
import pathlib
import re
import shlex
import subprocess
import sys

import numpy as np
import pytest

from suspension_gym import benchmark
from suspension_gym.benchmark.evaluation import bootstrap_interval

ROOT = pathlib.Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "training.md"
MINUTE = ROOT / "baselines" / "results" / "learning" / "minute"
SEEDS = (0, 1, 2)


def section() -> str:
    text = DOC.read_text()
    start = text.index("## A first agent in a minute")
    return text[start : text.index("\n## ", start + 1)]


def held_out_returns(policy) -> list[np.ndarray]:
    suite = benchmark.HELD_OUT_SUITE
    return [benchmark.evaluate(policy, suite.env_id, c.env_kwargs, list(c.seeds))["return"] for c in suite.conditions()]


def paired(policy, reference: list[np.ndarray]) -> tuple[float, float, float, float]:
    """Held-out mean, and the mean paired difference from `reference` with its 95 % bootstrap
    interval (seeds resampled within conditions; the docs' numbers come from the same code)."""
    returns = held_out_returns(policy)
    differences = [a - b for a, b in zip(returns, reference)]
    low, high = bootstrap_interval(differences, np.random.default_rng(0))
    return float(np.concatenate(returns).mean()), float(np.concatenate(differences).mean()), low, high


#: The recipes: (directory prefix of the recorded runs, --algo, whether its actions are forces,
#: its label in the table).
RECIPES = (("ppo_force", "ppo", True, "PPO, force actions"), ("cmaes", "cmaes", False, "CMA-ES"), ("ppo", "ppo", False, "PPO"))


def documented_command(algo: str, force: bool) -> list[str]:
    """The arguments of the section's ``python -m suspension_gym.train --algo <algo> ...`` line,
    with ``--env-kwarg action_mode=force`` or without."""
    for block in re.findall(r"```sh\n(.*?)```", section(), re.S):
        for line in block.replace("\\\n", " ").splitlines():
            arguments = shlex.split(line, comments=True)
            if arguments[:3] != ["python", "-m", "suspension_gym.train"] or arguments[arguments.index("--algo") + 1] != algo:
                continue
            if ("action_mode=force" in arguments) == force:
                return arguments[3:]
    raise AssertionError(f"no documented {algo} command (force actions: {force})")


def run_arguments(argv: list[str]) -> list[str]:
    """The arguments that make the run, without its seed, its directory and its progress bar."""
    valued = ("--seed", "--out")
    return [a for i, a in enumerate(argv) if a not in (*valued, "--no-progress") and (i == 0 or argv[i - 1] not in valued)]


@pytest.fixture(scope="module")
def tuned_passive() -> list[np.ndarray]:
    return held_out_returns("passive:tuned")


@pytest.fixture(scope="module")
def passive() -> list[np.ndarray]:
    return held_out_returns("passive")


@pytest.mark.parametrize(("prefix", "algo", "force", "label"), RECIPES)
def test_the_recorded_runs_are_the_documented_commands_and_returns(prefix, algo, force, label, tuned_passive, passive):
    text = " ".join(section().split())
    documented = documented_command(algo, force)
    reference = float(np.concatenate(tuned_passive).mean())
    assert f"tuned passive damper ({reference:.1f})" in text
    assert f"untuned passive car ({float(np.concatenate(passive).mean()):.1f})" in text
    for seed in SEEDS:
        run = MINUTE / f"{prefix}_seed{seed}"
        record = json.loads((run / "training_record.json").read_text())
        argv = record["command"][3:]
        assert argv[argv.index("--seed") + 1] == str(seed)
        assert run_arguments(argv) == run_arguments(documented)
        mean, difference, low, high = paired(benchmark.load_agent(run), tuned_passive)
        interval = f"{difference:+.1f} [{low:+.1f}, {high:+.1f}]"
        row = f"| {label} | {seed} | {record['wall_time_s']:.0f} s | {mean:.1f} | {interval} |"
        assert row in section(), row
        if prefix == "ppo":
            assert difference < 0, f"seed {seed}: PPO with damping actions beats the tuned passive damper: update the docs"
        else:
            assert low > 0, f"seed {seed}: the one-minute {label} run does not beat the tuned passive damper"


def test_the_documented_evaluation_ranks_the_first_agent_above_the_tuned_passive_damper(tmp_path):
    """The section's benchmark command, as written but for the run's directory (the recorded
    seed-0 run of the first command) and the output's, from a directory other than the checkout."""
    line = next(
        line
        for block in re.findall(r"```sh\n(.*?)```", section(), re.S)
        for line in block.replace("\\\n", " ").splitlines()
        if line.startswith("python -m suspension_gym.benchmark")
    )
    arguments = shlex.split(line)[3:]
    arguments[arguments.index("--agent") + 1] = str(MINUTE / "ppo_force_seed0")
    arguments[arguments.index("--out") + 1] = str(tmp_path / "held_out")
    command = [sys.executable, "-m", "suspension_gym.benchmark", *arguments]
    run = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    with open(tmp_path / "held_out" / "summary.csv") as f:
        rewards = {row["policy"]: float(row["mean_reward"]) for row in csv.DictReader(f)}
    assert list(rewards) == ["passive", "passive:tuned", "agent:ppo_force_seed0"]
    assert rewards["agent:ppo_force_seed0"] > rewards["passive:tuned"] > rewards["passive"]
    assert "agent:ppo_force_seed0" in run.stdout
