"""The benchmark's quick path, trained-agent evaluation and the training script's artefacts."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from suspension_gym import HALF_CAR_ID, baselines, benchmark, train


@pytest.fixture(scope="module")
def tiny_agent(tmp_path_factory):
    """A PPO agent trained for a few thousand steps by the training script."""
    out = tmp_path_factory.mktemp("agent")
    code = train.main(["--timesteps", "4096", "--n-envs", "4", "--n-steps", "128", "--batch-size", "256",
                       "--eval-every", "2048", "--eval-episodes", "2", "--env-kwarg", "episode_duration=1.0",
                       "--out", str(out), "--no-progress"])
    assert code == 0
    return out


def test_training_writes_every_artefact(tiny_agent):
    for name in ("model.zip", "vecnormalize.pkl", "policy.npz", "training_record.json"):
        assert (tiny_agent / name).stat().st_size > 0, name
    record = json.loads((tiny_agent / "training_record.json").read_text())
    assert record["timesteps"] >= 4096 and record["algo"] == "ppo" and record["seed"] == 0
    assert record["env_kwargs"]["normalize_actions"] is True
    assert {"python", "stable_baselines3", "torch", "suspension_gym"} <= set(record["versions"])
    assert len(record["evaluations"]) >= 1 and "mean_return" in record["final_evaluation"]
    assert record["wall_time_s"] > 0 and "--timesteps" in record["command"]


def test_agent_evaluation_is_deterministic(tiny_agent):
    agent = benchmark.load_agent(tiny_agent)
    kwargs = {"road_class": "C", "speed_kmh": 60.0, "episode_duration": 1.0}
    a = benchmark.evaluate(agent, HALF_CAR_ID, kwargs, seeds=[7, 8, 9])
    b = benchmark.evaluate(benchmark.load_agent(tiny_agent), HALF_CAR_ID, kwargs, seeds=[7, 8, 9])
    np.testing.assert_array_equal(a["return"], b["return"])
    np.testing.assert_array_equal(a["iso_weighted_heave_rms"], b["iso_weighted_heave_rms"])
    assert np.all(np.isfinite(a["return"]))


def test_exported_policy_matches_the_sb3_model(tiny_agent):
    exported = benchmark.load_agent(tiny_agent)
    model = benchmark.load_agent(tiny_agent / "model.zip")
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(32, 12)).astype(np.float32) * np.float32([0.3, 1.0, 0.02, 1.0, 3.0] * 2 + [0.5, 0.5])
    np.testing.assert_allclose(exported.predict(obs)[0], model.predict(obs)[0], atol=1e-5)
    one, _ = exported.predict(obs[0])
    assert one.shape == (2,) and one.dtype == np.float32


def test_evaluate_takes_baseline_names_and_policies():
    kwargs = {"road_class": "B", "speed_kmh": 40.0, "episode_duration": 0.5}
    by_name = benchmark.evaluate("skyhook_on_off", HALF_CAR_ID, kwargs, seeds=[1, 2])
    import gymnasium as gym

    venv = gym.make_vec(HALF_CAR_ID, num_envs=2, vectorization_mode="vector_entry_point", **kwargs)
    by_policy = benchmark.evaluate(baselines.make("skyhook_on_off", venv), HALF_CAR_ID, kwargs, seeds=[1, 2])
    np.testing.assert_array_equal(by_name["return"], by_policy["return"])
    lqr = benchmark.evaluate("clipped_lqr", HALF_CAR_ID, kwargs, seeds=[1, 2])
    assert np.all(np.isfinite(lqr["return"]))


def test_quick_benchmark_writes_a_well_formed_report_and_plots(tiny_agent, tmp_path, capsys):
    out = tmp_path / "results"
    assert benchmark.main(["--quick", "--out", str(out), "--agent", str(tiny_agent)]) == 0
    printed = capsys.readouterr().out
    assert "passive" in printed and "mixed_sh_add" in printed
    with open(out / "summary.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["policy"] for r in rows][: len(baselines.NAMES)] == list(baselines.NAMES)
    assert rows[-1]["policy"].startswith("agent:")
    for r in rows:
        assert float(r["ci_low"]) <= float(r["mean_reward"]) <= float(r["ci_high"])
        for key in ("iso_weighted_heave_rms", "pitch_acc_rms", "tyre_load_ratio_rms", "stroke_peak"):
            assert np.isfinite(float(r[key])) and float(r[key]) > 0
    passive = next(r for r in rows if r["policy"] == "passive")
    assert float(passive["mean_reward_vs_passive_pct"]) == 0.0
    with open(out / "episodes.csv") as f:
        episodes = list(csv.DictReader(f))
    # Two ISO seeds and one bump episode per policy.
    assert len(episodes) == 3 * len(rows)
    report = (out / "report.md").read_text()
    assert report.count("\n| ") >= len(rows) + 1 and "vs passive" in report
    for png in ("tradeoff.png", "metrics.png", "bump_response.png", "transmissibility.png"):
        data = (out / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, png
    suite = json.loads((out / "suite.json").read_text())
    assert len(suite["conditions"]) == 2


def test_load_agent_rejects_a_missing_path(tmp_path):
    with pytest.raises(ValueError, match="path"):
        benchmark.load_agent(tmp_path / "nope")
