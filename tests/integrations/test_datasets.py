"""Rollout datasets: suspension_gym.datasets.collect writes Minari datasets that load back,
recover their environment, replay bit for bit from their recorded seeds, and hold what Minari's
own DataCollector would have recorded."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

minari = pytest.importorskip("minari", reason="minari is in the datasets extra")

from suspension_gym import ENV_IDS, HALF_CAR_ID, QUARTER_CAR_ID, baselines, benchmark, datasets  # noqa: E402

#: Short episodes keep the tests quick.
SHORT = {"max_episode_steps": 40, "road_class": "B", "speed_kmh": 80.0}


@pytest.fixture(autouse=True)
def minari_root(tmp_path, monkeypatch):
    """Every test writes its datasets under its own temporary MINARI_DATASETS_PATH."""
    root = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


def replay(env: gym.Env, seed: int, episode) -> dict[str, np.ndarray]:
    """Reset `env` with `seed`, step it with the episode's actions and return what it gave."""
    obs, _ = env.reset(seed=seed)
    out = {"observations": [obs], "rewards": [], "terminations": [], "truncations": []}
    info: dict = {}
    for action in episode.actions:
        obs, reward, terminated, truncated, info = env.step(action)
        out["observations"].append(obs)
        out["rewards"].append(reward)
        out["terminations"].append(terminated)
        out["truncations"].append(truncated)
    result = {key: np.array(values) for key, values in out.items()}
    result["info"] = info
    return result


def assert_replays_bit_for_bit(dataset) -> None:
    """Every episode of `dataset` replays exactly in its recovered environment from its seed,
    metrics at the last step included."""
    env = dataset.recover_environment()
    metrics = datasets.episode_metrics(dataset)
    for k, (episode, seed) in enumerate(zip(dataset, datasets.episode_seeds(dataset))):
        got = replay(env, int(seed), episode)
        for key in ("observations", "rewards", "terminations", "truncations"):
            np.testing.assert_array_equal(got[key], getattr(episode, key), err_msg=f"episode {k} {key}")
        for name in env.unwrapped.info_names:
            assert got["info"][name] == metrics[name][k], (k, name)
    env.close()


def test_collect_writes_a_minari_dataset_that_loads_back_with_its_seeds_and_metrics():
    written = datasets.collect(
        "skyhook_on_off", "suspension/skyhook-v0", HALF_CAR_ID, SHORT, num_episodes=6, num_envs=3, seed=500
    )
    dataset = minari.load_dataset("suspension/skyhook-v0")
    assert dataset.total_episodes == written.total_episodes == 6
    assert dataset.total_steps == 6 * 40
    env = gym.make(HALF_CAR_ID, **SHORT)
    assert dataset.observation_space == env.observation_space and dataset.action_space == env.action_space
    for episode in dataset:
        assert episode.observations.shape == (41, 12) and episode.observations.dtype == np.float32
        assert episode.actions.shape == (40, 2) and episode.actions.dtype == np.float32
        assert episode.rewards.dtype == np.float64 and episode.rewards.shape == (40,)
        assert not episode.terminations.any()
        assert episode.truncations[-1] and not episode.truncations[:-1].any()
    np.testing.assert_array_equal(datasets.episode_seeds(dataset), np.arange(500, 506))
    metrics = datasets.episode_metrics(dataset)
    assert set(env.unwrapped.info_names) | set(datasets.REWARD_STATISTICS) | {"seed"} == set(metrics)
    assert metrics["episode_length"].dtype == np.int64 and (metrics["episode_length"] == 40).all()
    returns = np.array([episode.rewards.sum() for episode in dataset])
    np.testing.assert_allclose(metrics["episode_return"], returns, rtol=1e-12)
    np.testing.assert_allclose(metrics["rewards_sum"], returns, rtol=1e-12)
    assert dataset.storage.metadata["algorithm_name"] == "skyhook_on_off"


def test_the_recovered_environment_is_the_same_env_and_every_episode_replays_bit_for_bit():
    # 7 episodes over 3 sub-environments: the last round runs spare, unrecorded episodes.
    kwargs = {**SHORT, "speed_kmh_range": [40.0, 100.0], "params": {"sprung_mass": 700.0}}
    kwargs.pop("speed_kmh")
    dataset = datasets.collect("hybrid_sh_gh_b", "suspension/hybrid-v1", HALF_CAR_ID, kwargs, num_episodes=7, num_envs=3, seed=42)
    recovered = minari.load_dataset("suspension/hybrid-v1").recover_environment()
    expected = gym.make(HALF_CAR_ID, **kwargs).spec
    assert recovered.spec.id == HALF_CAR_ID
    assert recovered.spec.kwargs == expected.kwargs
    assert recovered.spec.max_episode_steps == expected.max_episode_steps == 40
    assert recovered.unwrapped.params == gym.make(HALF_CAR_ID, **kwargs).unwrapped.params
    np.testing.assert_array_equal(datasets.episode_seeds(dataset), np.arange(42, 49))
    assert_replays_bit_for_bit(minari.load_dataset("suspension/hybrid-v1"))


def test_the_clipped_lqr_gets_its_full_observations_and_the_quarter_car_works():
    dataset = datasets.collect(
        "clipped_lqr", "suspension/lqr-v0", QUARTER_CAR_ID, {"max_episode_steps": 25}, num_episodes=4, num_envs=4
    )
    assert dataset.recover_environment().spec.kwargs["observation_mode"] == "full"
    assert_replays_bit_for_bit(dataset)


def test_collect_takes_a_trained_agent_and_anything_with_predict():
    shipped = benchmark.find_shipped_agent()
    assert shipped is not None
    agent = benchmark.load_agent(shipped)
    dataset = datasets.collect(agent, "suspension/agent-v0", HALF_CAR_ID, SHORT, num_episodes=2, num_envs=2)
    assert dataset.recover_environment().spec.kwargs["normalize_actions"] is True
    assert_replays_bit_for_bit(dataset)

    class ConstantDamping:
        """Every damper at 1500 N*s/m."""

        def predict(self, observations):
            return np.full((len(observations), 2), 1500.0, dtype=np.float32), None

    dataset = datasets.collect(ConstantDamping(), "suspension/constant-v0", HALF_CAR_ID, SHORT, num_episodes=3, num_envs=2)
    assert all((episode.actions == 1500.0).all() for episode in dataset)
    assert dataset.storage.metadata["algorithm_name"] == "ConstantDamping"
    assert_replays_bit_for_bit(dataset)


def test_large_collections_are_written_in_batches():
    dataset = datasets.collect(
        "passive", "suspension/batches-v0", HALF_CAR_ID, SHORT, num_episodes=9, num_envs=4, flush_steps=100
    )
    assert dataset.total_episodes == 9
    np.testing.assert_array_equal(datasets.episode_seeds(dataset), np.arange(9))
    assert len(datasets.episode_metrics(dataset)["episode_return"]) == 9
    assert_replays_bit_for_bit(minari.load_dataset("suspension/batches-v0"))


def test_the_arrow_format_holds_the_same_episodes():
    pytest.importorskip("pyarrow", reason="Minari's arrow format needs pyarrow")
    hdf5 = datasets.collect("balance_on_off", "suspension/h5-v0", HALF_CAR_ID, SHORT, num_episodes=3, num_envs=3)
    arrow = datasets.collect(
        "balance_on_off", "suspension/arrow-v0", HALF_CAR_ID, SHORT, num_episodes=3, num_envs=3, data_format="arrow"
    )
    for a, b in zip(hdf5, arrow):
        for key in ("observations", "actions", "rewards", "terminations", "truncations"):
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
    for name, values in datasets.episode_metrics(hdf5).items():
        np.testing.assert_array_equal(values, datasets.episode_metrics(arrow)[name], err_msg=name)


def test_collect_records_what_minaris_datacollector_records_over_a_single_env():
    pytest.importorskip("jax", reason="Minari's DataCollector needs jax (minari[create])")
    seeds = [11, 12, 13]
    ours = datasets.collect(
        "groundhook_on_off", "suspension/ours-v0", HALF_CAR_ID, SHORT, num_episodes=3, num_envs=3, seed=seeds[0]
    )
    env = minari.DataCollector(gym.make(HALF_CAR_ID, **SHORT))
    policy = baselines.make("groundhook_on_off", env)
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        done = False
        while not done:
            obs, _, terminated, truncated, _ = env.step(policy.predict(obs)[0])
            done = terminated or truncated
    theirs = env.create_dataset(
        "suspension/theirs-v0",
        eval_env=HALF_CAR_ID,
        algorithm_name="groundhook_on_off",
        author="tests",
        author_email="-",
        code_permalink="-",
        description="reference",
    )
    env.close()
    assert theirs.env_spec == ours.env_spec
    assert theirs.observation_space == ours.observation_space and theirs.action_space == ours.action_space
    np.testing.assert_array_equal(datasets.episode_seeds(theirs), seeds)
    for a, b in zip(ours, theirs):
        for key in ("observations", "actions", "rewards", "terminations", "truncations"):
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
            assert getattr(a, key).dtype == getattr(b, key).dtype, key


@pytest.mark.parametrize(
    "kwargs, parameter",
    [
        ({"dataset_id": "no_version"}, "dataset_id"),
        ({"dataset_id": "bad id-v0"}, "dataset_id"),
        ({"num_episodes": 0}, "num_episodes"),
        ({"num_envs": 0}, "num_envs"),
        ({"num_envs": 2.5}, "num_envs"),
        ({"seed": -1}, "seed"),
        ({"flush_steps": 0}, "flush_steps"),
        ({"data_format": "csv"}, "data_format"),
        ({"env_kwargs": ["road_class", "C"]}, "env_kwargs"),
        ({"policy": object()}, "policy"),
        ({"policy": "no_such_law"}, "name"),
    ],
)
def test_invalid_arguments_raise_value_errors_naming_them(kwargs, parameter):
    call = {
        "policy": "passive",
        "dataset_id": "suspension/invalid-v0",
        "env_kwargs": SHORT,
        "num_episodes": 1,
        "num_envs": 1,
        **kwargs,
    }
    with pytest.raises(ValueError, match=f"`{parameter}`"):
        datasets.collect(**call)


def test_an_existing_dataset_or_a_contradicted_policy_is_refused_before_collecting():
    datasets.collect("passive", "suspension/once-v0", HALF_CAR_ID, SHORT, num_episodes=1, num_envs=1)
    with pytest.raises(ValueError, match="`dataset_id`.*exists already"):
        datasets.collect("passive", "suspension/once-v0", HALF_CAR_ID, SHORT, num_episodes=1, num_envs=1)
    agent = benchmark.load_agent(benchmark.find_shipped_agent())
    with pytest.raises(ValueError, match="`env_kwargs`.*normalize_actions=True"):
        datasets.collect(
            agent, "suspension/contradicted-v0", HALF_CAR_ID, {**SHORT, "normalize_actions": False}, num_episodes=1, num_envs=1
        )
    with pytest.raises(ValueError, match="`env_kwargs`.*observation_mode='full'"):
        datasets.collect(
            "clipped_lqr",
            "suspension/contradicted-v0",
            HALF_CAR_ID,
            {**SHORT, "observation_mode": "sensors"},
            num_episodes=1,
            num_envs=1,
        )
    with pytest.raises(ValueError, match="`dataset`"):
        datasets.episode_metrics(_a_dataset_without_metrics())


def _a_dataset_without_metrics():
    """A Minari dataset written by Minari alone (no per-episode metrics)."""
    from minari.data_collector import EpisodeBuffer

    env = gym.make(HALF_CAR_ID, **SHORT)
    obs, _ = env.reset(seed=0)
    buffer = EpisodeBuffer(
        seed=0,
        observations=np.stack([obs, obs]),
        actions=np.zeros((1, 2), np.float32),
        rewards=np.zeros(1),
        terminations=np.zeros(1, bool),
        truncations=np.ones(1, bool),
    )
    return minari.create_dataset_from_buffers(
        "suspension/plain-v0",
        [buffer],
        env=env,
        author="tests",
        author_email="-",
        code_permalink="-",
        algorithm_name="none",
        description="plain",
        eval_env=HALF_CAR_ID,
    )


def test_the_command_line_collects_a_dataset(tmp_path, minari_root):
    env = {**os.environ, "MINARI_DATASETS_PATH": str(minari_root)}
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "suspension_gym.datasets",
            "suspension/cli-v0",
            "--policy",
            "skyhook_continuous",
            "--episodes",
            "3",
            "--num-envs",
            "2",
            "--seed",
            "7",
            "--env-kwargs",
            json.dumps(SHORT),
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert "3 episodes, 120 steps" in result.stdout
    dataset = minari.load_dataset("suspension/cli-v0")
    np.testing.assert_array_equal(datasets.episode_seeds(dataset), [7, 8, 9])
    bad = subprocess.run(
        [sys.executable, "-m", "suspension_gym.datasets", "malformed", "--episodes", "1"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert bad.returncode == 2 and "invalid `dataset_id`" in bad.stderr


def test_the_command_line_takes_every_model(capsys):
    for model, env_id in ENV_IDS.items():
        argv = [f"suspension/{model}-v0", "--env-id", env_id, "--episodes", "2", "--num-envs", "2"]
        assert datasets.main([*argv, "--env-kwargs", json.dumps(SHORT)]) == 0
        assert "2 episodes, 80 steps" in capsys.readouterr().out
        dataset = minari.load_dataset(f"suspension/{model}-v0")
        assert dataset.recover_environment().unwrapped.model == model


def test_the_throughput_comparison_runs_at_a_tiny_budget():
    pytest.importorskip("jax", reason="Minari's DataCollector needs jax (minari[create])")
    result = datasets.bench(total_steps=200, policy="passive", env_kwargs={"max_episode_steps": 50}, num_envs=2, repeats=2)
    assert len(result["rates"]["collect"]) == len(result["rates"]["datacollector"]) == 2
    assert all(rate > 0 for rates in result["rates"].values() for rate in rates)
    assert result["ratio"] == pytest.approx(result["median"]["collect"] / result["median"]["datacollector"])
    assert result["ratio_per_repetition"] == pytest.approx(
        [a / b for a, b in zip(result["rates"]["collect"], result["rates"]["datacollector"])]
    )
    assert os.environ["MINARI_DATASETS_PATH"].endswith("minari")  # the temporary root was restored


def test_a_residual_agent_on_the_lqg_is_recorded_as_the_benchmark_evaluates_it():
    """The shipped sensor agent corrects the clipped LQG, whose filter is told where each
    episode starts even after a partial reset over noisy sensors: every recorded episode's
    return is the benchmark's for its seed (2 sub-environments, 4 episodes)."""
    path = next(p for p in benchmark.find_shipped_agents() if "lqg" in p.name)
    agent = benchmark.load_agent(path)
    kwargs = {**SHORT, "observation_noise": {"body_velocity": 0.01, "stroke_velocity": 0.01, "wheel_velocity": 0.01}}
    dataset = datasets.collect(agent, "suspension/residual-v0", HALF_CAR_ID, kwargs, num_episodes=4, num_envs=2)
    recorded = datasets.episode_metrics(dataset)["episode_return"]
    expected = benchmark.evaluate(agent, HALF_CAR_ID, kwargs, seeds=datasets.episode_seeds(dataset))["return"]
    np.testing.assert_allclose(recorded, expected, rtol=1e-9)
