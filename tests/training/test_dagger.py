"""``--algo dagger``: DAgger of ``preview_mpc``, run as a user runs it; its labels are the
teacher's own actions, the agent drives the later rounds, and the exported policy acts as the
fitted network."""

from __future__ import annotations

import json
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

from suspension_gym import HALF_CAR_ID, benchmark, train
from suspension_gym.benchmark import preview_mpc, tracks
from suspension_gym.training import dagger

torch = pytest.importorskip("torch")

#: Short preview-track episodes, observed as the shipped DAgger agents observe them.
KWARGS = {
    **train.DEFAULT_ENV_KWARGS,
    **tracks.get("preview").env_kwargs,
    "observation_mode": "full",
    "preview_memory": 3.0,
    "episode_duration": 0.3,
}


def test_the_teachers_labels_are_its_own_episode_and_its_plant_is_the_envs():
    labelled = dagger.labelled_episode(HALF_CAR_ID, KWARGS, 5, None)
    own = preview_mpc.episode(HALF_CAR_ID, dagger.teacher_env_kwargs(KWARGS), 5)
    env = gym.make(HALF_CAR_ID, **{**KWARGS, "normalize_actions": False}).unwrapped
    low, high = env.damping_bounds
    np.testing.assert_array_equal(labelled["labels"], dagger.to_normalised(own["actions"], low, high))
    assert labelled["return"] == pytest.approx(own["return"], rel=1e-12) and labelled["teacher_agrees"]
    # The observations are the agent's: the full state, the preview and the memory.
    assert labelled["observations"].shape == (30, len(env.observation_names))
    assert env.observation_names[-1] == "memory_12"
    first, _ = env.reset(seed=5)
    np.testing.assert_array_equal(labelled["observations"][0], first)


def test_an_agent_drives_and_the_teacher_labels_what_it_reaches():
    network = dagger.Regressor(len(gym.make(HALF_CAR_ID, **KWARGS).unwrapped.observation_names), 2, [8], 1e-3, seed=0)
    driver = network.export()
    labelled = dagger.labelled_episode(HALF_CAR_ID, KWARGS, 5, driver)
    assert labelled["teacher_agrees"]
    # The env stepped the driver's commands: replaying them gives the same return.
    env = gym.make(HALF_CAR_ID, **KWARGS)
    env.reset(seed=5)
    total = sum(float(env.step(driver.act(obs))[1]) for obs in labelled["observations"])
    assert total == pytest.approx(labelled["return"], rel=1e-6)
    teacher = dagger.labelled_episode(HALF_CAR_ID, KWARGS, 5, None)
    assert not np.array_equal(labelled["labels"], teacher["labels"])


def test_the_exported_policy_is_the_fitted_network():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(500, 6)) * [1, 2, 3, 0.1, 5, 1] + 4
    y = np.tanh(x[:, :2] - 4).astype(np.float32)
    regressor = dagger.Regressor(6, 2, [16, 16], 3e-3, seed=1)
    first = regressor.fit(x, y, 2, 64)
    last = regressor.fit(x, y, 40, 64)
    assert last < first / 2
    policy = regressor.export()
    assert policy.squash and policy.algorithm == "DAgger" and policy.activation == "Tanh"
    with torch.no_grad():
        inputs = torch.tensor(np.clip((x - regressor.mean) / np.sqrt(regressor.var + 1e-8), -10, 10), dtype=torch.float32)
        expected = torch.tanh(regressor.net(inputs)).numpy()
    np.testing.assert_allclose(policy.act(x), expected, atol=2e-6)


def test_the_cli_trains_an_agent_the_benchmark_evaluates(tmp_path):
    out = tmp_path / "dagger"
    command = [sys.executable, "-m", "suspension_gym.train", "--track", "preview", "--algo", "dagger"]
    for keyword in ("observation_mode=full", "preview_memory=3.0", "episode_duration=0.3"):
        command += ["--env-kwarg", keyword]
    command += ["--net", "16", "--rounds", "2", "--first-round-episodes", "2", "--episodes-per-round", "2"]
    command += ["--n-epochs", "3", "--batch-size", "32", "--eval-episodes", "3", "--keep-best", "--workers", "2"]
    command += ["--seed", "3", "--out", str(out), "--no-progress"]
    run = subprocess.run(command, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    assert "round 0 (teacher drove 2 episodes" in run.stderr and "round 1 (agent drove 2 episodes" in run.stderr
    record = json.loads((out / "training_record.json").read_text())
    assert record["algo"] == "dagger" and record["teacher"] == "preview_mpc" and record["timesteps"] == 4 * 30
    assert [e["episodes"] for e in record["evaluations"]] == [2, 4]
    assert record["parameters"] == 94 * 16 + 16 + 16 * 2 + 2 and "torch" in record["versions"]
    agent = benchmark.load_agent(out)
    assert agent.algorithm == "DAgger" and agent.env_kwargs["preview_memory"] == 3.0
    seeds = train.validation_seeds(3)
    result = benchmark.evaluate(agent, HALF_CAR_ID, {**KWARGS, "observation_mode": "sensors"}, seeds=seeds)
    np.testing.assert_allclose(result["return"].mean(), record["final_evaluation"]["mean_return"], rtol=1e-6)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        ([], "needs a preview"),
        (["--track", "preview", "--residual-law", "clipped_lqr"], "not a correction of a law"),
        (["--track", "preview", "--env-kwarg", "action_mode=force"], "action_mode must be damping"),
        (["--track", "preview", "--seed", "100"], "--seed"),
    ],
)
def test_invalid_dagger_runs_are_usage_errors(argv, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        train.main(["--algo", "dagger", "--out", str(tmp_path / "x"), *argv])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
