"""`python -m suspension_gym.training.curves`: the learning curves of real training runs, their
points the runs' own evaluations and the laws' lines the benchmark's returns on the same
validation episodes."""

from __future__ import annotations

import csv
import json
import pathlib
import re
import subprocess
import sys

import pytest

from suspension_gym import HALF_CAR_ID, benchmark, train
from suspension_gym.training import curves

RUN = ["--algo", "cmaes", "--population", "4", "--episodes-per-candidate", "2", "--net", "4", "--timesteps", "1600"]
RUN += ["--eval-every", "300", "--eval-episodes", "2", "--env-kwarg", "episode_duration=0.5", "--no-progress"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    for seed, mode in ((0, "sensors"), (1, "full")):
        argv = [*RUN, "--seed", str(seed), "--env-kwarg", f'observation_mode="{mode}"', "--out", str(root / mode)]
        assert train.main(argv) == 0
    return root


def test_the_curves_are_the_runs_evaluations_and_the_laws_returns(runs, tmp_path):
    out = tmp_path / "curves"
    command = [sys.executable, "-m", "suspension_gym.training.curves", str(runs / "sensors"), str(runs / "full")]
    command += ["--labels", "scratch sensors,scratch full", "--out", str(out)]
    run = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    with open(out / "learning_curves.csv") as f:
        rows = list(csv.DictReader(f))
    for mode, label in (("sensors", "scratch sensors"), ("full", "scratch full")):
        evaluations = json.loads((runs / mode / "training_record.json").read_text())["evaluations"]
        mine = [row for row in rows if row["run"] == label]
        assert len(mine) == len(evaluations) >= 4
        for row, evaluation in zip(mine, evaluations):
            assert int(row["timesteps"]) == evaluation["timesteps"]
            assert float(row["mean_return"]) == pytest.approx(evaluation["mean_return"], abs=0.006)
            assert float(row["wall_time_s"]) == pytest.approx(evaluation["wall_time_s"], abs=0.06)
        walls = [float(row["wall_time_s"]) for row in mine]
        assert walls == sorted(walls)
    kwargs = {**train.DEFAULT_ENV_KWARGS, "episode_duration": 0.5}
    seeds = [train.EVAL_SEED, train.EVAL_SEED + 1]
    laws = {row["run"]: float(row["mean_return"]) for row in rows if not row["timesteps"]}
    assert list(laws) == list(curves.LAWS)
    for law, value in laws.items():
        assert value == pytest.approx(benchmark.evaluate(law, HALF_CAR_ID, kwargs, seeds)["return"].mean(), abs=0.006)
    assert (out / "learning_curves.png").stat().st_size > 10_000
    with open(out / "learning_budgets.csv") as f:
        passes = list(csv.DictReader(f))
    assert [(row["run"], row["law"]) for row in passes] == [(r, law) for r in ("scratch sensors", "scratch full") for law in laws]
    for row in passes:
        assert float(row["law_return"]) == pytest.approx(laws[row["law"]], abs=0.006)
        above = [r for r in rows if r["run"] == row["run"] and float(r["mean_return"]) > float(row["law_return"])]
        if above:
            first = above[0]
            assert (row["first_passed_at_timesteps"], row["wall_time_s"]) == (first["timesteps"], first["wall_time_s"])
            assert row["mean_return"] == first["mean_return"]
        else:
            assert row["first_passed_at_timesteps"] == row["wall_time_s"] == row["mean_return"] == ""
    assert any(row["first_passed_at_timesteps"] == "" for row in passes)  # the tiny runs pass no tuned LQ law
    table = (out / "learning_budgets.md").read_text().splitlines()
    header = r"\| run \| " + "".join(rf"{re.escape(law)} \(-\d+\.\d\) \| " for law in laws) + r"last evaluation \|"
    assert re.fullmatch(header, table[0])
    for label, line in zip(("scratch sensors", "scratch full"), table[2:], strict=True):
        mine = [row for row in passes if row["run"] == label]
        assert line.startswith(f"| {label} | ") and line.count("not passed") == sum(not r["wall_time_s"] for r in mine)
        for row in mine:
            if row["wall_time_s"]:
                assert f"{int(row['first_passed_at_timesteps']) / 1e6:.3g} M, {float(row['wall_time_s']):.0f} s" in line


def refused(capsys, argv: list[str]) -> str:
    with pytest.raises(SystemExit) as exit_info:
        curves.main(argv)
    assert exit_info.value.code == 2
    return capsys.readouterr().err


def test_runs_on_other_episodes_and_runs_without_timed_evaluations_are_refused(runs, tmp_path, capsys):
    out = tmp_path / "out"
    other = tmp_path / "other"
    assert train.main([*RUN, "--eval-episodes", "3", "--out", str(other)]) == 0
    capsys.readouterr()
    err = refused(capsys, [str(runs / "sensors"), str(other), "--no-plot", "--out", str(out)])
    assert "argument runs:" in err and "'other' validates on other episodes than 'sensors'" in err
    untimed = tmp_path / "untimed"
    untimed.mkdir()
    record = json.loads((runs / "full" / "training_record.json").read_text())
    for evaluation in record["evaluations"]:
        del evaluation["wall_time_s"]
    (untimed / "training_record.json").write_text(json.dumps(record))
    assert "has no evaluation with a wall time" in refused(capsys, [str(untimed), "--out", str(out)])
    err = refused(capsys, [str(tmp_path / "missing"), "--out", str(out)])
    assert f"invalid run {str(tmp_path / 'missing')!r}: no readable training record" in err
    assert "each run needs its own label" in refused(capsys, [str(runs / "full"), str(runs / "full"), "--out", str(out)])
    assert "passive" in refused(capsys, [str(runs / "full"), "--labels", "passive", "--out", str(out)])
    assert "2 labels for 1 runs" in refused(capsys, [str(runs / "full"), "--labels", "a,b", "--out", str(out)])
    assert not out.exists(), "a refused call writes nothing"


def test_a_ppo_runs_evaluations_are_timed_and_drawn(tmp_path):
    """The SB3 runs' evaluations carry their wall time as the CMA-ES runs' do."""
    pytest.importorskip("stable_baselines3")
    run = tmp_path / "ppo"
    argv = ["--timesteps", "512", "--n-envs", "4", "--n-steps", "64", "--batch-size", "64", "--n-epochs", "1"]
    argv += ["--eval-every", "256", "--eval-episodes", "2", "--env-kwarg", "episode_duration=0.5", "--no-progress"]
    assert train.main([*argv, "--out", str(run)]) == 0
    evaluations = json.loads((run / "training_record.json").read_text())["evaluations"]
    assert len(evaluations) == 2 and 0 <= evaluations[0]["wall_time_s"] <= evaluations[1]["wall_time_s"]
    # Its own training_record.json is a run too.
    assert curves.main([str(run / "training_record.json"), "--no-plot", "--out", str(tmp_path / "out")]) == 0
    text = (tmp_path / "out" / "learning_curves.csv").read_text()
    assert text.count("\nppo,") == 2


def test_the_recorded_curves_are_the_recorded_runs(tmp_path):
    """baselines/results/learning: the CSVs and the budgets table are what the command gives on
    the runs' records kept beside it (the laws' lines on today's code): a run of each algorithm
    the CLI offers with each action mode, and the force-action CMA-ES runs of a linear policy."""
    recorded = pathlib.Path(__file__).resolve().parents[2] / "baselines" / "results" / "learning"
    runs = sorted((recorded / "runs").iterdir())
    scratch = [f"{mode}_seed{seed}" for mode in ("full", "sensors") for seed in range(3)]
    gradient = [f"{algo}{mode}_seed0" for algo in ("ppo", "sac", "td3") for mode in ("", "_force")]
    assert [run.name for run in runs] == sorted([*scratch, *gradient])
    linear = sorted((recorded / "force").iterdir())
    assert [run.name for run in linear] == [f"linear_{mode}_seed{seed}" for mode in ("full", "sensors") for seed in range(3)]
    assert curves.main([*map(str, runs + linear), "--no-plot", "--out", str(tmp_path)]) == 0
    for name in ("learning_curves.csv", "learning_budgets.csv", "learning_budgets.md"):
        assert (tmp_path / name).read_text() == (recorded / name).read_text(), name
