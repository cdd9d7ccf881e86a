"""``preview_mpc``: the receding-horizon reference with road preview. With a preview as long as the
episode and no noise it is the clairvoyant bound; with none it is at least the clipped LQR; its
actions replayed through the environment score the plant's return."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from suspension_gym import FULL_CAR_ID, HALF_CAR_ID, QUARTER_CAR_ID, _core, baselines
from suspension_gym.benchmark import preview_mpc
from suspension_gym.benchmark.bound import clairvoyant_bound
from suspension_gym.benchmark.evaluation import evaluate

SHORT = {"road_class": "D", "speed_kmh": 60.0, "episode_duration": 0.8}


@pytest.mark.parametrize("env_id", [QUARTER_CAR_ID, HALF_CAR_ID, FULL_CAR_ID])
def test_a_preview_as_long_as_the_episode_reproduces_the_clairvoyant_bound(env_id):
    seeds = [4]
    bound = clairvoyant_bound(env_id, SHORT, seeds)["return"]
    # 20 m ahead at 60 km/h: 1.2 s, beyond the episode's end from the first step.
    mpc = preview_mpc.evaluate_mpc(env_id, {**SHORT, "preview_distance": 20.0}, seeds)
    # The bar is 0.5 %; measured here: 4e-9 (half), 6e-11 (quarter), 5e-6 (full car).
    assert mpc["return"][0] >= bound[0] * (1 + 1e-4), (mpc["return"], bound)
    # Its actions replayed through the environment score the plant's return (float32 state).
    np.testing.assert_allclose(mpc["return"], mpc["plant_return"], rtol=1e-5)


def test_without_preview_it_is_at_least_the_clipped_lqr_and_below_the_bound():
    seeds = [4, 5]
    full = {**SHORT, "observation_mode": "full"}
    lqr = evaluate(baselines.make("clipped_lqr", gym.make(HALF_CAR_ID, **full)), HALF_CAR_ID, full, seeds)["return"]
    mpc = preview_mpc.evaluate_mpc(HALF_CAR_ID, SHORT, seeds)
    bound = clairvoyant_bound(HALF_CAR_ID, SHORT, seeds)["return"]
    assert np.all(mpc["return"] > lqr), (mpc["return"], lqr)
    assert np.all(mpc["return"] <= bound + 1e-9 * np.abs(bound)), (mpc["return"], bound)
    assert np.all(mpc["seconds"] > 0) and np.all(mpc["evaluations"] >= 80)


def test_the_robustness_section_leaves_the_planning_reference_out():
    from suspension_gym.benchmark import robustness

    chosen = robustness.policies_of({"passive": "passive", "preview_mpc": preview_mpc.PreviewMpcReference()}, ":tuned")
    # Noise, delay and lag are nothing to a plan made on the exact state; the MR damper it refuses.
    assert list(chosen) == ["passive"]


def test_the_window_is_the_preview_and_at_least_a_second():
    env = gym.make(HALF_CAR_ID, preview_distance=50.0, speed_kmh=90.0)
    assert preview_mpc.horizon_steps(env) == 200
    assert preview_mpc.horizon_steps(gym.make(HALF_CAR_ID)) == 100


def test_bad_input_names_the_parameter():
    with pytest.raises(ValueError, match="damper_model"):
        _core.PreviewMpc("half", 0, 10, damper_model="mr")
    with pytest.raises(ValueError, match="horizon"):
        _core.PreviewMpc("half", 0, 0)
    with pytest.raises(ValueError, match="horizon"):
        _core.PreviewMpc("half", 0, -3)
    with pytest.raises(ValueError, match="seed"):
        _core.PreviewMpc("half", -1, 10)
    mpc = _core.PreviewMpc("half", 0, 10, episode_duration=0.02)
    with pytest.raises(ValueError, match="actions"):
        mpc.window_return_and_gradient(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="action"):
        mpc.advance([1.0])
    mpc.advance([1000.0, 1000.0])
    mpc.advance([1000.0, 1000.0])
    with pytest.raises(ValueError, match="ended"):
        mpc.advance([1000.0, 1000.0])
    assert mpc.rewards().shape == (2,) and mpc.step == 2


def test_the_value_of_preview_study_runs_from_the_command_line(tmp_path):
    from suspension_gym.benchmark import preview_value

    assert preview_value.main(["--quick", "--workers", "1", "--out", str(tmp_path)]) == 0
    report = (tmp_path / "preview.md").read_text()
    assert "| preview_mpc | 0 mm |" in report and "| clipped_preview_lqr | 5 mm |" in report
    assert "| clipped_lqr:tuned |" in report and preview_value.NO_MEMORY in report
    assert (tmp_path / "preview.png").read_bytes()[:4] == b"\x89PNG"
    import csv

    with open(tmp_path / "preview.csv") as f:
        rows = list(csv.DictReader(f))
    mpc = {(float(r["preview_s"]), float(r["noise_m"])): float(r["gap_closed"]) for r in rows if r["policy"] == "preview_mpc"}
    lqr = {
        (float(r["preview_s"]), float(r["noise_m"])): float(r["gap_closed"]) for r in rows if r["policy"] == "clipped_preview_lqr"
    }
    # Preview helps both; the MPC is ahead of the clipped law; noise costs the MPC.
    assert mpc[(0.25, 0.0)] > mpc[(0.0, 0.0)] and lqr[(0.25, 0.0)] > lqr[(0.0, 0.0)]
    assert all(mpc[k] > lqr[k] for k in mpc)
    assert mpc[(0.25, 0.005)] < mpc[(0.25, 0.0)]
    # The report is made again from the table (and the time the study took) alone.
    (tmp_path / "preview.png").unlink()
    assert preview_value.main(["--quick", "--report-only", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "preview.md").read_text() == report and (tmp_path / "preview.png").exists()
    assert "The whole study took" in report
