"""The recorded benchmark reports are what the code produces: the whole suite (every law at its
thesis and its tuned gains, the shipped agent, the clairvoyant bounds looked up in the recorded
cache) rerun gives the recorded tables bit for bit, for the half car (``baselines/results``) and
the full car (``baselines/results/full_car``), the robustness section's tables included, and of
the other tracks. A change of behaviour must come with regenerated reports (``python -m
suspension_gym.benchmark --out baselines/results``, ``... --track full --out
baselines/results/full_car`` and the others named below)."""

from __future__ import annotations

import pathlib

import pytest

from suspension_gym import benchmark
from suspension_gym.benchmark import bound

RECORDED = pathlib.Path(__file__).resolve().parents[2] / "baselines" / "results"
REPORTS = {"ideal": RECORDED, "full": RECORDED / "full_car"}
TABLES = (
    "summary.csv",
    "episodes.csv",
    "suite.json",
    "gap_closed.csv",
    "bounds.csv",
    "frontier.csv",
    "robustness.csv",
    "robustness_episodes.csv",
    "leaderboard.md",
)


@pytest.mark.parametrize("track", sorted(REPORTS))
def test_the_full_suite_reproduces_the_recorded_tables(track, tmp_path, monkeypatch):
    def not_recorded(*args, **kwargs):
        raise AssertionError("a bound missing from the recorded cache: regenerate the report")

    monkeypatch.setattr(bound, "optimise_episode", not_recorded)
    assert benchmark.main(["--track", track, "--out", str(tmp_path), "--no-plots"]) == 0
    for name in TABLES:
        assert (tmp_path / name).read_text() == (REPORTS[track] / name).read_text(), name


def test_the_held_out_suite_reproduces_its_recorded_tables(tmp_path):
    """``python -m suspension_gym.benchmark --held-out --no-bound --no-plots --out
    baselines/results/held_out``: conditions and seeds no training or tuning used."""
    assert benchmark.main(["--held-out", "--no-bound", "--no-plots", "--out", str(tmp_path)]) == 0
    for name in ("summary.csv", "episodes.csv", "suite.json", "robustness.csv", "robustness_episodes.csv", "leaderboard.md"):
        assert (tmp_path / name).read_text() == (RECORDED / "held_out" / name).read_text(), name


def test_the_full_cars_held_out_suite_reproduces_its_recorded_tables(tmp_path):
    """``python -m suspension_gym.benchmark --track full --held-out --no-bound --no-robustness --no-plots
    --out baselines/results/full_car/held_out``."""
    args = ["--track", "full", "--held-out", "--no-bound", "--no-robustness", "--no-plots", "--out", str(tmp_path)]
    assert benchmark.main(args) == 0
    for name in ("summary.csv", "episodes.csv", "suite.json", "leaderboard.md"):
        assert (tmp_path / name).read_text() == (RECORDED / "full_car" / "held_out" / name).read_text(), name


def test_the_realistic_track_reproduces_its_recorded_tables(tmp_path, monkeypatch):
    """``python -m suspension_gym.benchmark --track realistic --out baselines/results/realistic``
    (the bounds through the MR damper looked up in the recorded cache) and its held-out suite
    (``--held-out --no-bound --no-plots --out baselines/results/realistic/held_out``)."""

    def not_recorded(*args, **kwargs):
        raise AssertionError("a bound missing from the recorded cache: regenerate the report")

    monkeypatch.setattr(bound, "optimise_episode", not_recorded)
    tables = ("summary.csv", "episodes.csv", "suite.json", "leaderboard.md")
    for extra, directory, names in (
        ([], RECORDED / "realistic", (*tables, "gap_closed.csv", "bounds.csv", "frontier.csv")),
        (["--held-out", "--no-bound"], RECORDED / "realistic" / "held_out", tables),
    ):
        out = tmp_path / directory.name
        assert benchmark.main(["--track", "realistic", *extra, "--out", str(out), "--no-plots"]) == 0
        for name in names:
            assert (out / name).read_text() == (directory / name).read_text(), (directory, name)


def test_the_preview_track_reproduces_its_recorded_episodes_but_the_mpcs(tmp_path):
    """``python -m suspension_gym.benchmark --track preview --out baselines/results/preview``: every
    policy's episodes but preview_mpc's (about 10 minutes of CPU; ``tests/benchmark/test_preview_mpc.py``
    checks it on its own)."""
    import csv

    assert benchmark.main(["--track", "preview", "--no-preview-mpc", "--no-bound", "--out", str(tmp_path), "--no-plots"]) == 0

    def rows(path):
        with open(path, newline="") as f:
            return [r for r in csv.DictReader(f) if r["policy"] != "preview_mpc"]

    assert rows(tmp_path / "episodes.csv") == rows(RECORDED / "preview" / "episodes.csv")
    # The track's agents (DAgger of preview_mpc) are in it.
    assert {f"agent:dagger_preview_mpc_seed{k}" for k in (1, 2, 3)} <= {r["policy"] for r in rows(tmp_path / "episodes.csv")}


def test_the_preview_tracks_held_out_suite_reproduces_its_recorded_tables(tmp_path):
    """``python -m suspension_gym.benchmark --track preview --held-out --no-bound --no-preview-mpc
    --no-plots --out baselines/results/preview/held_out`` (the laws and the agents; the MPC would
    take about 20 minutes of CPU)."""
    args = ["--track", "preview", "--held-out", "--no-bound", "--no-preview-mpc", "--no-plots", "--out", str(tmp_path)]
    assert benchmark.main(args) == 0
    for name in ("summary.csv", "episodes.csv", "suite.json", "leaderboard.md"):
        assert (tmp_path / name).read_text() == (RECORDED / "preview" / "held_out" / name).read_text(), name
