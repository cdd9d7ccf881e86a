"""The recorded benchmark reports are what the code produces: the whole suite (every law at its
thesis and its tuned gains, the shipped agent, the clairvoyant bounds looked up in the recorded
cache) rerun gives the recorded tables bit for bit, for the half car (``baselines/results``) and
the full car (``baselines/results/full_car``), the robustness section's tables included. A change
of behaviour must come with regenerated reports (``python -m suspension_gym.benchmark --out baselines/results`` and
``... --model full --out baselines/results/full_car``)."""

from __future__ import annotations

import pathlib

import pytest

from suspension_gym import benchmark
from suspension_gym.benchmark import bound

RECORDED = pathlib.Path(__file__).resolve().parents[2] / "baselines" / "results"
REPORTS = {"half": RECORDED, "full": RECORDED / "full_car"}
TABLES = (
    "summary.csv",
    "episodes.csv",
    "suite.json",
    "gap_closed.csv",
    "bounds.csv",
    "frontier.csv",
    "robustness.csv",
    "robustness_episodes.csv",
)


@pytest.mark.parametrize("model", sorted(REPORTS))
def test_the_full_suite_reproduces_the_recorded_tables(model, tmp_path, monkeypatch):
    def not_recorded(*args, **kwargs):
        raise AssertionError("a bound missing from the recorded cache: regenerate the report")

    monkeypatch.setattr(bound, "optimise_episode", not_recorded)
    assert benchmark.main(["--model", model, "--out", str(tmp_path), "--no-plots"]) == 0
    for name in TABLES:
        assert (tmp_path / name).read_text() == (REPORTS[model] / name).read_text(), name


def test_the_held_out_suite_reproduces_its_recorded_tables(tmp_path):
    """``python -m suspension_gym.benchmark --held-out --no-bound --no-plots --out
    baselines/results/held_out``: conditions and seeds no training or tuning used."""
    assert benchmark.main(["--held-out", "--no-bound", "--no-plots", "--out", str(tmp_path)]) == 0
    for name in ("summary.csv", "episodes.csv", "suite.json", "robustness.csv", "robustness_episodes.csv"):
        assert (tmp_path / name).read_text() == (RECORDED / "held_out" / name).read_text(), name
