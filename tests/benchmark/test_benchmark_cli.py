"""The benchmark's command line as a user runs it: both vehicle models, agents that do or do not
fit, invalid values, the shipped agent from any working directory, and what the report and the
plots say about the suite actually run."""

from __future__ import annotations

import csv
import itertools
import json
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from suspension_gym import HALF_CAR_ID, QUARTER_CAR_ID, baselines, benchmark, data, train
from suspension_gym.benchmark import plots

PNG = b"\x89PNG\r\n\x1a\n"


def _train(out, *extra: str) -> None:
    """A PPO agent trained for a few hundred steps by the training CLI."""
    assert (
        train.main(
            [
                "--timesteps",
                "256",
                "--n-envs",
                "2",
                "--n-steps",
                "64",
                "--batch-size",
                "64",
                "--n-epochs",
                "1",
                "--net",
                "16",
                "--eval-every",
                "0",
                "--eval-episodes",
                "1",
                "--env-kwarg",
                "episode_duration=0.5",
                "--out",
                str(out),
                "--no-progress",
                *extra,
            ]
        )
        == 0
    )


@pytest.fixture(scope="module")
def agents(tmp_path_factory):
    root = tmp_path_factory.mktemp("agents")
    _train(root / "half")
    _train(root / "quarter", "--env-id", QUARTER_CAR_ID)
    _train(root / "half_full", "--env-kwarg", 'observation_mode="full"')
    return root


def _summary(out):
    with open(out / "summary.csv") as f:
        return list(csv.DictReader(f))


def test_quick_quarter_car_benchmark_with_an_agent_and_plots(agents, tmp_path, capsys):
    out = tmp_path / "quarter"
    assert benchmark.main(["--quick", "--model", "quarter", "--agent", str(agents / "quarter"), "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "including agent 'quarter'" in captured.err
    rows = _summary(out)
    assert rows[-1]["policy"] == "agent:quarter" and rows[0]["policy"] == "passive"
    assert not [column for column in rows[0] if "pitch" in column]
    for r in rows:
        for key, value in r.items():
            if key != "policy":
                assert np.isfinite(float(value)), (r["policy"], key)
    report = (out / "report.md").read_text()
    assert report.startswith("# Benchmark of semi-active suspension policies: quarter car")
    assert "pitch" not in report.lower() and "nan" not in report.lower()
    assert f"`{QUARTER_CAR_ID}`" in report and "class C at 60 km/h" in report and "2 s episodes" in report
    assert "pitch" not in captured.out.lower() and "nan" not in captured.out.lower()
    for png in ("tradeoff.png", "metrics.png", "bump_response.png", "transmissibility.png"):
        data = (out / png).read_bytes()
        assert data[:8] == PNG and len(data) > 20_000, png
        assert f"![{png[:-4]}]({png})" in report


def test_quick_quarter_car_benchmark_without_agents_skips_the_shipped_half_car_agent(tmp_path, capsys):
    out = tmp_path / "quarter"
    assert benchmark.main(["--quick", "--no-plots", "--model", "quarter", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    if benchmark.find_shipped_agent() is not None:
        assert "not including the shipped agent" in err and HALF_CAR_ID in err
    rows = _summary(out)
    names = baselines.names_for({})
    assert [r["policy"] for r in rows] == list(names) + [n + benchmark.TUNED_SUFFIX for n in names]


def test_quick_full_car_benchmark_has_roll_and_every_law_at_both_gains(tmp_path, capsys):
    out = tmp_path / "full"
    assert benchmark.main(["--quick", "--model", "full", "--no-agent", "--out", str(out)]) == 0
    rows = _summary(out)
    names = baselines.names_for({})
    assert [r["policy"] for r in rows] == list(names) + [n + benchmark.TUNED_SUFFIX for n in names]
    assert all(float(r["roll_acc_rms"]) > 0 for r in rows)
    report = (out / "report.md").read_text()
    assert report.startswith("# Benchmark of semi-active suspension policies: full car")
    assert "RMS roll acc" in report and "## Gap closed" in report
    gap = {r["policy"]: float(r["gap_closed"]) for r in rows}
    assert gap["passive"] == 0.0 and max(gap.values()) < 1.0
    for png in ("tradeoff.png", "metrics.png", "bump_response.png", "transmissibility.png"):
        assert (out / png).read_bytes()[:8] == PNG, png
    # The clip of the best law and (no agent here) the passive car on the bump.
    assert (out / "bump_clip.mp4").stat().st_size > 1000 and "[bump_clip.mp4](bump_clip.mp4)" in report


def test_thesis_gains_only(tmp_path):
    assert benchmark.main(["--quick", "--no-plots", "--no-bound", "--no-agent", "--gains", "thesis", "--out", str(tmp_path)]) == 0
    assert [r["policy"] for r in _summary(tmp_path)] == list(baselines.names_for({}))


def test_metric_bars_have_no_pitch_panel_for_the_quarter_car(tmp_path):
    assert benchmark.main(["--quick", "--no-plots", "--no-agent", "--model", "quarter", "--out", str(tmp_path)]) == 0
    rows = [{k: v if k == "policy" else float(v) for k, v in r.items()} for r in _summary(tmp_path)]
    keys = [key for key, _, _ in plots.metric_panels(rows)]
    assert keys == ["mean_reward", "iso_weighted_heave_rms", "tyre_load_ratio_rms", "stroke_peak"]


def _refused(argv, capsys) -> str:
    with pytest.raises(SystemExit) as exit_info:
        benchmark.main(argv)
    assert exit_info.value.code == 2
    captured = capsys.readouterr()
    assert "benchmark:" not in captured.err.replace("suspension-gym-benchmark:", ""), "ran before refusing"
    return captured.err


def test_an_agent_for_the_other_model_is_refused_before_anything_runs(agents, tmp_path, capsys):
    out = tmp_path / "out"
    err = _refused(["--quick", "--model", "quarter", "--agent", str(agents / "half"), "--out", str(out)], capsys)
    assert "error:" in err and HALF_CAR_ID in err and QUARTER_CAR_ID in err
    err = _refused(["--quick", "--agent", str(agents / "quarter"), "--out", str(out)], capsys)
    assert QUARTER_CAR_ID in err and HALF_CAR_ID in err
    assert not out.exists()


def test_an_agent_without_record_is_checked_by_its_spaces(agents, tmp_path, capsys):
    # The quarter-car agent's files without their record: 1 damper, 6 observations.
    bare = tmp_path / "bare_quarter"
    shutil.copytree(agents / "quarter", bare)
    (bare / "training_record.json").unlink()
    err = _refused(["--quick", "--agent", str(bare), "--out", str(tmp_path / "out")], capsys)
    assert "outputs 1 damping values per step" in err and "takes 2" in err
    err = _refused(["--quick", "--agent", str(bare / "model.zip"), "--out", str(tmp_path / "out")], capsys)
    assert "outputs 1 damping values per step" in err
    assert not (tmp_path / "out").exists()


def test_an_agent_with_another_observation_layout_is_refused(agents, tmp_path, capsys):
    wrong = tmp_path / "wrong_layout"
    shutil.copytree(agents / "half_full", wrong)
    record = json.loads((wrong / "training_record.json").read_text())
    record["env_kwargs"]["observation_mode"] = "sensors"
    (wrong / "training_record.json").write_text(json.dumps(record))
    err = _refused(["--quick", "--agent", str(wrong), "--out", str(tmp_path / "out")], capsys)
    assert "takes 22 observations" in err and "gives 12" in err


def test_an_agent_of_the_full_observation_mode_runs_with_or_without_its_record(agents, tmp_path, capsys):
    bare = tmp_path / "bare_full"
    shutil.copytree(agents / "half_full", bare)
    (bare / "training_record.json").unlink()
    for path in (agents / "half_full", bare):
        assert benchmark.load_agent(path).env_kwargs_for(HALF_CAR_ID)["observation_mode"] == "full"
    out = tmp_path / "out"
    assert (
        benchmark.main(
            [
                "--quick",
                "--no-plots",
                "--gains",
                "thesis",
                "--policies",
                "passive",
                "--agent",
                str(agents / "half_full"),
                "--agent",
                str(bare),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert [r["policy"] for r in _summary(out)] == ["passive", "agent:half_full", "agent:bare_full"]


@pytest.mark.parametrize(
    "argv",
    [
        ["--classes", "Z"],
        ["--classes", ","],
        ["--speeds", "fast"],
        ["--speeds", "-40"],
        ["--speeds", "0"],
        ["--bump-speeds", "60,nope"],
        ["--bump-speeds", "1000"],
        ["--policies", "skyhook,nope"],
        ["--seeds", "0"],
        ["--duration", "-1"],
        ["--model", "truck"],
        ["--preview-distance", "-1"],
        ["--preview-distance", "1000"],
        ["--preview-noise", "0.005"],
    ],
    ids=lambda a: " ".join(a),
)
def test_invalid_values_are_usage_errors(argv, tmp_path, capsys):
    err = _refused(["--quick", "--no-agent", "--out", str(tmp_path / "out"), *argv], capsys)
    assert "usage:" in err and "error:" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_a_preview_benchmark_runs_the_preview_law_and_says_so(tmp_path):
    argv = ["--quick", "--no-agent", "--no-plots", "--no-robustness", "--gains", "thesis", "--duration", "2", "--bump-speeds", ""]
    assert benchmark.main([*argv, "--preview-distance", "5", "--preview-noise", "0.005", "--out", str(tmp_path / "p")]) == 0
    suite = json.loads((tmp_path / "p" / "suite.json").read_text())
    assert suite["env_kwargs"] == {"preview_distance": 5.0, "preview_noise": 0.005}
    assert all(c["env_kwargs"]["preview_distance"] == 5.0 for c in suite["conditions"])
    report = (tmp_path / "p" / "report.md").read_text()
    assert "preview_distance=5.0" in report and "| clipped_preview_lqr |" in report and "| preview_mpc |" in report
    with open(tmp_path / "p" / "summary.csv") as f:
        rows = {r["policy"]: float(r["mean_reward"]) for r in csv.DictReader(f)}
    # The receding-horizon reference is ahead of the clipped law, and below each episode's bound.
    assert rows["preview_mpc"] > rows["clipped_preview_lqr"]
    with open(tmp_path / "p" / "gap_closed.csv") as f:
        assert all(float(r["gap_closed"]) <= 1.0 for r in csv.DictReader(f) if r["policy"] == "preview_mpc")
    assert benchmark.main([*argv, "--preview-distance", "5", "--no-preview-mpc", "--no-bound", "--out", str(tmp_path / "q")]) == 0
    assert "preview_mpc" not in (tmp_path / "q" / "report.md").read_text()
    # Without a preview the preview law is left out, and the suite's file is what it was.
    assert benchmark.main([*argv, "--out", str(tmp_path / "n")]) == 0
    assert "env_kwargs" not in json.loads((tmp_path / "n" / "suite.json").read_text())
    assert "clipped_preview_lqr" not in (tmp_path / "n" / "report.md").read_text()
    with open(tmp_path / "n" / "summary.csv") as f:
        plain = {r["policy"]: float(r["mean_reward"]) for r in csv.DictReader(f)}
    # On class C (on the bump the clipped law's anticipation buys nothing: docs/baselines.md).
    assert rows["clipped_preview_lqr"] > plain["clipped_lqr"]


def test_agents_without_the_preview_are_left_out_of_a_preview_benchmark_or_refused(agents, tmp_path, capsys):
    argv = ["--quick", "--no-plots", "--no-robustness", "--no-bound", "--duration", "0.5", "--preview-distance", "5"]
    assert benchmark.main([*argv, "--policies", "passive", "--out", str(tmp_path / "shipped")]) == 0
    err = capsys.readouterr().err
    if benchmark.find_shipped_agent() is not None:
        assert "not including the shipped agent" in err and "with preview_distance=5.0 the env gives" in err
    err = _refused([*argv, "--agent", str(agents / "half"), "--out", str(tmp_path / "mine")], capsys)
    assert "cannot benchmark" in err and "preview_distance=5.0" in err and "Traceback" not in err


def test_an_invalid_road_class_is_a_usage_error_on_the_command_line(tmp_path):
    run = subprocess.run(
        [sys.executable, "-m", "suspension_gym.benchmark", "--quick", "--classes", "Z", "--out", str(tmp_path / "out")],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 2
    assert "error:" in run.stderr and "road_class" in run.stderr and '"Z"' in run.stderr
    assert "Traceback" not in run.stderr


def test_the_shipped_agent_is_found_from_any_working_directory(tmp_path):
    shipped = benchmark.find_shipped_agent()
    assert shipped == data.agents_dir() / "ppo_half_car" and shipped.is_dir()
    run = subprocess.run(
        [sys.executable, "-m", "suspension_gym.benchmark", "--quick", "--no-plots", "--out", str(tmp_path / "out")],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    assert f"including agent 'ppo_half_car' (ppo) from {shipped}" in run.stderr
    # Every shipped agent, the residual ones acting through their laws.
    shipped_all = benchmark.find_shipped_agents()
    assert [p.name for p in shipped_all] == [p.name for p in benchmark.SHIPPED_AGENTS]
    for path in shipped_all[1:]:
        assert f"including agent '{path.name}' (CMA-ES) from {path}" in run.stderr
    assert [r["policy"] for r in _summary(tmp_path / "out")][-len(shipped_all) :] == [f"agent:{p.name}" for p in shipped_all]


def test_the_benchmark_says_when_it_found_no_agent(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(data, "root", lambda: tmp_path)
    assert benchmark.main(["--quick", "--no-plots", "--policies", "passive", "--out", str(tmp_path / "out")]) == 0
    err = capsys.readouterr().err
    assert "no trained agent found" in err
    # Without the repository, no tuned gains either: the laws at their thesis gains, said so.
    assert "the laws at their thesis gains only" in err
    assert [r["policy"] for r in _summary(tmp_path / "out")] == ["passive"]


def test_the_report_describes_the_suite_actually_run(tmp_path):
    out = tmp_path / "out"
    assert (
        benchmark.main(
            [
                "--no-agent",
                "--no-plots",
                "--policies",
                "passive,skyhook_on_off",
                "--classes",
                "a,C",
                "--speeds",
                "50",
                "--bump-speeds",
                "",
                "--seeds",
                "1",
                "--duration",
                "0.5",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    title, _, paragraph = (out / "report.md").read_text().split("\n")[:3]
    assert title == "# Benchmark of semi-active suspension policies: half car"
    assert "half car, ISO 8608 classes A, C at 50 km/h (1 seed each from 20000000), 0.5 s episodes" in paragraph
    assert "bump" not in paragraph
    assert len(json.loads((out / "suite.json").read_text())["conditions"]) == 2


def test_tradeoff_labels_do_not_overlap_and_the_title_names_the_suite(tmp_path, monkeypatch):
    # A clock that races (a loaded machine): the layout must not depend on how fast it runs.
    adjust_text_module = pytest.importorskip("adjustText")
    ticks = itertools.count()
    monkeypatch.setattr(adjust_text_module, "timer", lambda: 0.25 * next(ticks))
    out = tmp_path / "out"
    assert (
        benchmark.main(
            [
                "--quick",
                "--no-agent",
                "--no-plots",
                "--classes",
                "B,D",
                "--speeds",
                "40,90",
                "--seeds",
                "1",
                "--duration",
                "1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    rows = [{k: v if k == "policy" else float(v) for k, v in r.items()} for r in _summary(out)]
    suite = benchmark.Suite(
        road_classes=("B", "D"), speeds_kmh=(40.0, 90.0), bump_speeds_kmh=(60.0,), seeds_per_condition=1, episode_duration=1.0
    )
    fig = plots.tradeoff_figure(rows, suite.describe())
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    ax = fig.axes[0]
    assert "classes B, D at 40, 90 km/h" in ax.get_title()
    labels = [t for t in ax.texts if t.get_text()]
    assert sorted(t.get_text() for t in labels) == sorted(r["policy"] for r in rows)
    boxes = [t.get_window_extent(renderer) for t in labels]
    overlapping = [
        (a.get_text(), b.get_text()) for (a, ba), (b, bb) in itertools.combinations(zip(labels, boxes), 2) if ba.overlaps(bb)
    ]
    assert not overlapping
    plots.pyplot().close(fig)


def test_the_held_out_suite_runs_conditions_and_seeds_nothing_else_uses(tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["--held-out", "--no-agent", "--no-plots", "--no-bound", "--policies", "passive", "--gains", "thesis"]
    assert benchmark.main([*argv, "--duration", "0.2", "--seeds", "1", "--out", str(out)]) == 0
    suite = json.loads((out / "suite.json").read_text())
    names = [c["name"] for c in suite["conditions"]]
    assert len(names) == 4 * 5 + 3 and "ISO A 30 km/h" in names and "ISO D 110 km/h" in names and "bump 90 km/h" in names
    grid = benchmark.Suite()
    assert not set(names) & {c.name for c in grid.conditions()}
    seeds = [s for c in suite["conditions"] for s in c["seeds"]]
    assert min(seeds) == benchmark.HELD_OUT_SEED_BASE > max(s for c in grid.conditions() for s in c.seeds)
    from suspension_gym import tune

    assert min(seeds) > tune.VALIDATION_SEED_BASE + 1000 * 16  # above the tuning seeds (16 conditions of < 1000 seeds)
    with pytest.raises(SystemExit):
        benchmark.main(["--held-out", "--quick", "--out", str(out)])
    assert "--held-out: not allowed with --quick" in capsys.readouterr().err


def test_bounds_cache_puts_the_bounds_where_it_is_told(tmp_path):
    out, cache = tmp_path / "out", tmp_path / "cache"
    argv = ["--quick", "--no-agent", "--no-plots", "--no-robustness", "--policies", "passive,skyhook_on_off"]
    assert (
        benchmark.main(
            [*argv, "--classes", "B", "--speeds", "60", "--seeds", "1", "--duration", "0.2"]
            + ["--out", str(out), "--bounds-cache", str(cache)]
        )
        == 0
    )
    assert sorted(p.suffix for p in cache.iterdir()) and all(p.suffix == ".npz" for p in cache.iterdir())
    assert not (out / "bounds").exists()
    rows = {r["policy"]: r for r in _summary(out)}
    assert rows["skyhook_on_off"]["gap_closed"] != ""


def test_a_benchmark_killed_midway_reuses_its_finished_evaluations_and_writes_the_same_report(tmp_path):
    """Killed with SIGKILL while evaluating and started again, the run reads back what it had
    finished (the cache files are not written again) and writes what an uninterrupted run
    writes: every table byte for byte, and the report but for the bound's measured CPU time
    (which differs between any two runs)."""
    argv = ["--quick", "--no-agent", "--no-plots", "--policies", "passive,skyhook_on_off,groundhook_on_off,clipped_lqg"]
    command = [sys.executable, "-m", "suspension_gym.benchmark", *argv]
    whole, resumed = tmp_path / "whole", tmp_path / "resumed"
    subprocess.run([*command, "--out", str(whole)], check=True, capture_output=True, timeout=600)
    run = subprocess.Popen([*command, "--out", str(resumed)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    cache = resumed / "evaluations"
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and run.poll() is None and len(list(cache.glob("*.pkl"))) < 6:
        time.sleep(0.02)
    run.send_signal(signal.SIGKILL)
    assert run.wait() == -signal.SIGKILL, "the run finished before it could be killed"
    finished = {path: path.stat().st_mtime_ns for path in cache.glob("*.pkl")}
    assert 6 <= len(finished) < len(list((whole / "evaluations").glob("*.pkl")))
    assert not (resumed / "report.md").exists()
    subprocess.run([*command, "--out", str(resumed)], check=True, capture_output=True, timeout=600)
    assert {path: path.stat().st_mtime_ns for path in finished} == finished, "finished evaluations are read back"
    assert sorted(p.name for p in cache.glob("*.pkl")) == sorted(p.name for p in (whole / "evaluations").glob("*.pkl"))
    for name in ("summary.csv", "episodes.csv", "suite.json", "gap_closed.csv", "bounds.csv", "robustness.csv"):
        assert (resumed / name).read_bytes() == (whole / name).read_bytes(), name

    def without_measured_cost(path):
        return [line for line in path.read_text().splitlines() if not line.startswith("Cost: ")]

    assert without_measured_cost(resumed / "report.md") == without_measured_cost(whole / "report.md")
