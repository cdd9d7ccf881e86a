"""`python -m benches.training_throughput`: its contenders measure real (tiny) training runs, whole
SB3 rollouts and their updates, and its report states the ratios to the recommended recipe.
Timing goals are checked by running the script, never here."""

from __future__ import annotations

import pathlib
import re
import shlex

import pytest

from benches import training_throughput as bench


def test_the_cli_recipes_are_the_documented_ones():
    """Each recipe's options (pairs of an option and its value) are those of one documented
    training command."""
    doc = pathlib.Path(__file__).resolve().parents[2] / "docs" / "training.md"
    commands = [
        shlex.split(line)[3:]
        for block in re.findall(r"```sh\n(.*?)```", doc.read_text(), re.S)
        for line in block.replace("\\\n", " ").splitlines()
        if line.startswith("python -m suspension_gym.train ")
    ]
    for recipe in (bench.CMAES_RECIPE, bench.PPO_MINUTE_RECIPE):
        wanted = set(zip(recipe[::2], recipe[1::2]))
        assert any(wanted <= set(zip(command, command[1:])) for command in commands), recipe


def test_a_cli_run_reports_its_records_steps_and_wall_time():
    pytest.importorskip("cma")
    steps, wall = bench.cli_run([*bench.CMAES_RECIPE, "--env-kwarg", "episode_duration=0.5"], 200_000.0)(0.5)
    assert steps >= 50_000 and 0 < wall < 60


def test_an_sb3_default_run_stops_after_whole_rollouts():
    pytest.importorskip("stable_baselines3")
    steps, wall = bench.sb3_default_run("PPO", 1)(0.0)
    # PPO's default rollout is 2048 steps: one whole rollout and its update, then one step of the next.
    assert steps == 2048 + 1 and wall > 0


def test_the_report_gives_each_rate_and_its_ratio_to_the_recipe():
    rows = [{"name": "recipe", "rate": 400_000.0}, {"name": "SB3 PPO defaults, 1 env", "rate": 800.0}]
    text = bench.report(rows, seconds=20, repeats=3)
    assert "| recipe | 400,000 | 1x |" in text
    assert "| SB3 PPO defaults, 1 env | 800 | 0.002x |" in text
    assert "3 runs of about 20 s each" in text


@pytest.mark.parametrize(
    "argv, message", [(["--seconds", "0"], "--seconds: must be positive"), (["--repeats", "0"], "--repeats: at least 1")]
)
def test_invalid_arguments_are_refused(argv, message, capsys):
    with pytest.raises(SystemExit):
        bench.main(argv)
    assert message in capsys.readouterr().err


def test_the_documented_rates_are_the_recorded_ones():
    root = pathlib.Path(__file__).resolve().parents[2]
    recorded = (root / "baselines" / "results" / "training_throughput.md").read_text()
    rates = dict(re.findall(r"^\| (.+?) \| ([\d,]+) \|", recorded, re.M))
    assert len(rates) == 6
    text = " ".join((root / "docs" / "training.md").read_text().split())
    for name, phrase in (
        ("CMA-ES, the from-scratch recipe (train CLI)", "CMA-ES {} env-steps/s"),
        ("PPO, the one-minute recipe (train CLI)", "the one-minute PPO {} ("),
        ("PPO, the train CLI's defaults (64 envs)", "the CLI's PPO {},"),
        ("SB3 PPO defaults, 64 envs", "defaults {} on 64 environments"),
        ("SB3 PPO defaults, 1 env", "and {} on one"),
        ("SB3 SAC defaults, 1 env", "SAC at its defaults {}:"),
    ):
        assert phrase.format(rates[name]) in text, name
    rate = {name: float(value.replace(",", "")) for name, value in rates.items()}
    sb3 = rate["SB3 PPO defaults, 64 envs"]
    ppo, cmaes = rate["PPO, the one-minute recipe (train CLI)"], rate["CMA-ES, the from-scratch recipe (train CLI)"]
    assert f"the one-minute PPO runs {ppo / sb3:.1f} times as many" in text
    assert f"CMA-ES {cmaes / sb3:.0f} times." in text
