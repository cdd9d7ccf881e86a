"""The benchmark's tracks as a user reaches them: ``suspension_gym.tracks``, ``--track`` in the
benchmark, tune and train CLIs (run from a directory other than the checkout), the realistic
track's own tuned gains, and what each track refuses."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

from suspension_gym import FULL_CAR_ID, HALF_CAR_ID, baselines, benchmark, tracks, tune
from suspension_gym.benchmark.evaluation import law_and_gains


def test_the_tracks_and_their_errors():
    assert tracks.NAMES == ("ideal", "realistic", "preview", "full")
    with pytest.raises(ValueError, match="invalid track 'wet': must be one of ideal, realistic, preview, full"):
        tracks.get("wet")
    # The ideal and full tracks are the default suites, recorded as they are.
    assert tracks.get("ideal").suite == benchmark.Suite()
    assert tracks.get("ideal").held_out == benchmark.HELD_OUT_SUITE
    assert tracks.get("full").suite == benchmark.Suite(env_id=FULL_CAR_ID)
    assert [p.name for p in tracks.get("ideal").agents] == [p.name for p in benchmark.SHIPPED_AGENTS]


@pytest.mark.parametrize("name", tracks.NAMES)
def test_every_track_makes_its_environments_and_names_what_evaluate_takes(name):
    track = tracks.get(name)
    for suite in (track.suite, track.held_out):
        assert suite.env_id == track.env_id and suite.env_kwargs == track.env_kwargs
        condition = suite.conditions()[0]
        gym.make(track.env_id, **condition.env_kwargs).close()
    suite_seeds = {s for c in track.suite.conditions() for s in c.seeds}
    assert not suite_seeds & {s for c in track.held_out.conditions() for s in c.seeds}
    assert track.baselines[0] == "passive"
    for policy in track.baselines:
        if policy != "preview_mpc":
            law_and_gains(policy)
    assert set(track.policies()) == set(track.baselines)
    assert set(track.tuned_laws) <= set(baselines.NAMES)


def test_the_realistic_track_has_gains_of_its_own_found_from_its_environment():
    track = tracks.get("realistic")
    realistic: object = gym.make(HALF_CAR_ID, **track.env_kwargs)
    ideal: object = gym.make(HALF_CAR_ID)
    for law in track.tuned_laws:
        pi = baselines.make(law, realistic, gains="tuned")
        assert pi.params != baselines.make(law, ideal, gains="tuned").params, law
    entry = baselines.tuned_gains("half", env_kwargs=track.env_kwargs)
    assert entry["track"] == "realistic" and set(entry["gains"]) == set(track.tuned_laws)
    # One keyword short of the track: the model's own entry.
    partial = {k: v for k, v in track.env_kwargs.items() if k != "param_ranges"}
    assert baselines.tuned_gains("half", env_kwargs=partial)["track"] is None
    # Its policies observe the sensors only.
    assert all(baselines.REGISTRY[law]["needs"] == "sensors" for law in track.tuned_laws)


def run(*args: str, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", *args], cwd=cwd, capture_output=True, text=True, timeout=900)


def test_the_benchmark_runs_a_track_and_says_what_it_leaves_out(tmp_path):
    out = tmp_path / "realistic"
    result = run("suspension_gym.benchmark", "--track", "realistic", "--quick", "--no-plots", "--out", str(out), cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    # The bound through the MR damper, on the drawn cars: every policy has its gap closed.
    with open(out / "gap_closed.csv", newline="") as f:
        closed = {row["policy"]: row for row in csv.DictReader(f)}
    assert {"passive", "clipped_lqg:tuned", "agent:cmaes_residual_lqg_realistic_seed1"} <= set(closed)
    assert "no robustness section on the realistic track" in result.stderr
    assert "including agent 'cmaes_residual_lqg_realistic_seed1'" in result.stderr
    suite = json.loads((out / "suite.json").read_text())
    assert suite["track"] == "realistic" and suite["env_kwargs"]["damper_model"] == "mr"
    summary = (out / "summary.csv").read_text()
    assert "clipped_lqg:tuned" in summary and "clipped_lqr" not in summary and "skyhook_on_off," not in summary
    # The track sets the environment: what would change it is refused.
    for extra in (["--model", "full"], ["--preview-distance", "5"]):
        refused = run("suspension_gym.benchmark", "--track", "realistic", "--quick", *extra, cwd=tmp_path)
        assert refused.returncode == 2 and "track" in refused.stderr, refused.stderr


def test_the_preview_track_runs_its_preview_laws_and_the_mpc(tmp_path):
    out = tmp_path / "preview"
    assert benchmark.main(["--track", "preview", "--quick", "--no-bound", "--no-plots", "--no-agent", "--out", str(out)]) == 0
    summary = (out / "summary.csv").read_text()
    assert "clipped_preview_lqr:tuned" in summary and "preview_mpc" in summary
    board = (out / "leaderboard.md").read_text()
    # The reference plans over the preview from the exact state: first; the best law is the one
    # every row is compared with.
    assert "| 1 | `preview_mpc` |" in board and "| 2 |" in board and "(the best law)" in board.split("| 2 |")[1].split("\n")[0]


def test_a_full_state_agent_is_refused_on_the_realistic_track(tmp_path, capsys):
    agent = next(p for p in tracks.get("ideal").agents if p.name == "cmaes_full_half_car")
    with pytest.raises(SystemExit):
        benchmark.main(["--track", "realistic", "--quick", "--agent", str(agent), "--out", str(tmp_path)])
    assert "the realistic track observes sensors only" in capsys.readouterr().err


def test_tune_writes_a_tracks_entry_that_its_environment_finds(tmp_path):
    out = tmp_path / "gains.json"
    tiny = ["--budget", "1", "--search-seeds", "1", "--validation-seeds", "1", "--episode-duration", "1"]
    assert tune.main(["--track", "realistic", "--laws", "skyhook_on_off", "--out", str(out), *tiny]) == 0
    entry = json.loads(out.read_text())["entries"][0]
    track = tracks.get("realistic")
    assert entry["track"] == "realistic" and entry["model"] == "half"
    assert json.dumps(entry["env_kwargs"], sort_keys=True) == json.dumps(track.env_kwargs, sort_keys=True)
    env = gym.make(HALF_CAR_ID, **track.env_kwargs)
    pi = baselines.make("skyhook_on_off", env, gains="tuned", gains_file=out)
    assert pi.params == entry["laws"]["skyhook_on_off"]["gains"]
    with pytest.raises(ValueError, match="tune --track realistic --laws clipped_lqg"):
        baselines.make("clipped_lqg", env, gains="tuned", gains_file=out)
    with pytest.raises(SystemExit):
        tune.main(["--track", "realistic", "--model", "quarter", "--out", str(out)])
    # Gains tuned under the track's former keywords do not survive a run under its present ones.
    stale = json.loads(out.read_text())
    stale["entries"][0]["env_kwargs"]["observation_delay"] = 1
    stale["entries"][0]["laws"]["passive"] = stale["entries"][0]["laws"]["skyhook_on_off"]
    out.write_text(json.dumps(stale))
    assert tune.main(["--track", "realistic", "--laws", "skyhook_on_off", "--out", str(out), *tiny]) == 0
    entry = json.loads(out.read_text())["entries"][0]
    assert entry["env_kwargs"]["observation_delay"] == 2 and list(entry["laws"]) == ["skyhook_on_off"]


def test_train_takes_a_track(tmp_path, capsys):
    from suspension_gym import train

    out = tmp_path / "agent"
    args = ["--algo", "cmaes", "--net", "4", "--population", "2", "--episodes-per-candidate", "1"]
    args += ["--timesteps", "200", "--eval-every", "0", "--eval-episodes", "1", "--env-kwarg", "episode_duration=0.1"]
    assert train.main(["--track", "realistic", *args, "--out", str(out)]) == 0
    record = json.loads((out / "training_record.json").read_text())
    assert record["track"] == "realistic" and record["env_kwargs"]["damper_model"] == "mr"
    agent = benchmark.load_agent(out)
    assert np.isfinite(benchmark.evaluate(agent, HALF_CAR_ID, tracks.get("realistic").env_kwargs, [0])["return"]).all()
    with pytest.raises(SystemExit):
        train.main(["--track", "realistic", "--env-kwarg", 'observation_mode="full"', *args, "--out", str(tmp_path / "x")])
    assert "observes sensors only" in capsys.readouterr().err


def test_the_leaderboard_ranks_and_pairs_by_episode(tmp_path):
    from suspension_gym.benchmark import leaderboard

    summary = "policy,mean_reward,ci_low,ci_high,episodes\n"
    summary += "passive,-12,-13,-11,4\nskyhook_on_off,-11,-12,-10,4\nskyhook_on_off:tuned,-9,-10,-8,4\nagent:x,-8.5,-9,-8,4\n"
    (tmp_path / "summary.csv").write_text(summary)
    returns = {"passive": [-12, -12, -12, -12], "skyhook_on_off:tuned": [-10, -8, -9, -9], "agent:x": [-9, -8, -8, -9]}
    returns["skyhook_on_off"] = [-11] * 4
    lines = ["policy,condition,seed,return"]
    for policy, values in returns.items():
        lines += [f"{policy},{'A' if k < 2 else 'B'},{k},{v}" for k, v in enumerate(values)]
    (tmp_path / "episodes.csv").write_text("\n".join(lines) + "\n")
    board = leaderboard.rank(tmp_path)
    # The thesis-gain law is left out; the best law is the best tuned one; pairs are per episode.
    assert [r["policy"] for r in board["rows"]] == ["agent:x", "skyhook_on_off:tuned", "passive"]
    assert board["best"] == "skyhook_on_off:tuned" and board["bound"] is None
    agent = board["rows"][0]
    assert agent["vs_best"] == pytest.approx(0.5)
    low, high = agent["vs_best_ci"]
    assert -1.0 <= low <= 0.5 <= high <= 1.0
    text = "\n".join(leaderboard.table(board))
    assert "| 2 | `skyhook_on_off:tuned` | -9.0 [-10.0, -8.0] | (the best law) | n/a |" in text


def test_a_track_keeps_its_observation_and_its_keywords(tmp_path, capsys):
    from suspension_gym import train

    # A law that needs the full state is refused on a sensors-only track, by name.
    with pytest.raises(SystemExit):
        benchmark.main(["--track", "realistic", "--quick", "--policies", "clipped_lqr", "--out", str(tmp_path)])
    assert "clipped_lqr need" in capsys.readouterr().err
    # Training may not change the track's keywords; the tuner's keywords come from the track.
    with pytest.raises(SystemExit):
        train.main(["--track", "realistic", "--env-kwarg", "observation_delay=0", "--out", str(tmp_path / "x")])
    assert "the realistic track sets observation_delay" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        tune.main(["--track", "preview", "--preview-noise", "0.01", "--out", str(tmp_path / "g.json")])
    assert "--preview-noise: the track sets the environment" in capsys.readouterr().err
    # The tuned gains are found whatever the keywords' spelling: tuples or lists, ints or floats.
    track = tracks.get("realistic")
    spelled = {**track.env_kwargs, "param_ranges": {"payload": (0, 150), "payload_position": (0, 1.2)}}
    assert baselines.tuned_gains("half", env_kwargs=spelled)["track"] == "realistic"


def test_what_the_realistic_sensors_hide_is_worth_two_percent_to_the_lq_law():
    """The docs' headroom figure: the tuned clipped LQR with the exact, undelayed state on the
    realistic track's car (MR damper, payloads) against the track's recorded clipped LQG."""
    import pathlib

    root = pathlib.Path(__file__).resolve().parents[2]
    track = tracks.get("realistic")
    returns = []
    for condition in track.suite.conditions():
        kwargs = {k: v for k, v in condition.env_kwargs.items() if k not in ("observation_delay", "observation_noise")}
        returns.append(benchmark.evaluate("clipped_lqr:tuned", HALF_CAR_ID, kwargs, condition.seeds)["return"])
    exact = float(np.mean(np.concatenate(returns)))
    with open(root / track.recorded / "summary.csv", newline="") as f:
        lqg = next(float(r["mean_reward"]) for r in csv.DictReader(f) if r["policy"] == "clipped_lqg:tuned")
    assert round(100 * (exact - lqg) / abs(lqg), 1) == 1.9, (exact, lqg)
