"""Ray RLlib (new API stack) on the native vector env: the example trains on a local Ray with two
env runners and the episode returns RLlib logs are the env's own; both ways of naming the env give
each env runner the native vector env; the sampling benchmark runs. Needs the rllib extra (ray
pins its own gymnasium, so `make test` runs this in a second venv)."""

from __future__ import annotations

import argparse
import importlib.util
import json
import pathlib
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("ray.rllib", reason="Ray RLlib is in the rllib extra")

from suspension_gym import HALF_CAR_ID  # noqa: E402
from suspension_gym.envs.vector import SemiActiveVectorEnv  # noqa: E402
from suspension_gym.integrations import rllib as suspension_rllib  # noqa: E402

pytestmark = pytest.mark.rllib

EXAMPLE = pathlib.Path(__file__).resolve().parents[2] / "examples" / "rllib_ppo.py"


def load_example():
    """examples/rllib_ppo.py as a module."""
    spec = importlib.util.spec_from_file_location("rllib_ppo_example", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("register", [False, True], ids=["bare id", "register_env"])
def test_one_iteration_on_a_local_ray_with_two_env_runners_logs_the_envs_own_returns(register, tmp_path):
    episode_steps, envs_per_runner, batch = 50, 4, 800
    result = subprocess.run(
        [
            sys.executable,
            str(EXAMPLE),
            "--iterations",
            "1",
            "--env-runners",
            "2",
            "--num-cpus",
            "2",
            "--envs-per-runner",
            str(envs_per_runner),
            "--episode-steps",
            str(episode_steps),
            "--train-batch",
            str(batch),
            "--epochs",
            "1",
        ]
        + (["--register"] if register else []),
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert result.returncode == 0, result.stderr[-5000:]
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    # 800 env steps over 2 runners x 4 sub-envs: 100 steps each, two 50-step episodes per sub-env.
    assert summary["num_env_steps_sampled_lifetime"] == batch
    assert summary["num_episodes_lifetime"] == batch // episode_steps
    # RLlib's episode returns (its env_runners/episode_return_*) are the env's episode_return.
    assert summary["episode_return_mismatch_max"] == pytest.approx(0.0, abs=1e-9)
    for stat in ("mean", "min", "max"):
        assert summary[f"episode_return_{stat}"] == pytest.approx(summary[f"env_episode_return_{stat}"], rel=1e-12)
    assert summary["episode_return_max"] < 0


@pytest.mark.parametrize("name", ["bare id", "module:id", "register_env"])
def test_every_way_of_naming_the_env_gives_each_env_runner_the_native_vector_env(name):
    from ray.rllib.env.single_agent_env_runner import SingleAgentEnvRunner
    from ray.tune.registry import register_env

    example = load_example()
    register = name == "register_env"
    if register:
        register_env(example.REGISTERED_NAME, example.make_suspension_env)
    args = example.build_parser().parse_args(
        ["--envs-per-runner", "3", "--episode-steps", "20", "--env-runners", "0"] + (["--register"] if register else [])
    )
    config = example.build_config(args)
    if name == "module:id":
        config = config.environment(env=f"suspension_gym:{example.ENV_ID}")
    runner = SingleAgentEnvRunner(config=config)
    native = runner.env.unwrapped
    assert isinstance(native, SemiActiveVectorEnv) and native.num_envs == 3 and native.num_threads == 1
    assert native.normalize_actions and native.episode_steps == 20
    episodes = runner.sample(num_episodes=3, explore=True)
    assert [len(e) for e in episodes] == [20, 20, 20]
    for episode in episodes:
        assert episode.get_return() == episode.get_infos(-1)["episode_return"]
        assert episode.get_infos(-1)["episode_length"] == 20
    runner.stop()


def test_the_creator_makes_a_single_env_or_the_native_vector_env():
    example = load_example()
    single = example.make_suspension_env({"normalize_actions": True, "num_threads": 1})
    assert single.spec.id == HALF_CAR_ID and single.unwrapped.normalize_actions
    vector = example.make_suspension_env({"num_envs": 4, "num_threads": 1, "max_episode_steps": 30})
    assert isinstance(vector, SemiActiveVectorEnv) and vector.num_envs == 4 and vector.episode_steps == 30


def test_rllibs_default_sync_mode_holds_a_syncvectorenv_of_single_envs():
    from ray.rllib.env.single_agent_env_runner import SingleAgentEnvRunner

    config = suspension_rllib.sampling_config(HALF_CAR_ID, {"max_episode_steps": 20}, 1, 2, "sync")
    runner = SingleAgentEnvRunner(config=config.env_runners(num_env_runners=0))
    assert isinstance(runner.env.unwrapped, gym.vector.SyncVectorEnv)
    episodes = runner.sample(num_episodes=2, explore=True)
    assert all(e.get_return() == e.get_infos(-1)["episode_return"] for e in episodes)
    runner.stop()


def test_the_sampling_benchmark_runs_at_a_tiny_budget():
    result = suspension_rllib.bench(
        runner_counts=(1,),
        envs_per_runner=2,
        steps_per_runner=200,
        repeats=1,
        env_kwargs={"max_episode_steps": 50, "normalize_actions": True},
    )
    assert set(result["median"]) == {"1/vector_entry_point", "1/sync"}
    assert all(np.isfinite(rate) and rate > 0 for rate in result["median"].values())
    report = suspension_rllib.format_report(result)
    assert "| 1 |" in report and "SyncVectorEnv" in report


@pytest.mark.parametrize(
    "kwargs, parameter",
    [
        ({"vectorize_mode": "async"}, "vectorize_mode"),
        ({"num_env_runners": 0}, "num_env_runners"),
        ({"envs_per_runner": 0}, "envs_per_runner"),
    ],
)
def test_invalid_sampling_setups_raise_value_errors_naming_them(kwargs, parameter):
    call = {
        "env_id": HALF_CAR_ID,
        "env_kwargs": {},
        "num_env_runners": 1,
        "envs_per_runner": 2,
        "vectorize_mode": "sync",
        **kwargs,
    }
    with pytest.raises(ValueError, match=f"`{parameter}`"):
        suspension_rllib.sampling_config(**call)


def test_the_example_documents_its_cluster_use():
    parser = load_example().build_parser()
    assert isinstance(parser, argparse.ArgumentParser)
    text = EXAMPLE.read_text()
    assert "ray start --head" in text and "--address auto" in text
