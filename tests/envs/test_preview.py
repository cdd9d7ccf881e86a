"""Road preview (``preview_distance``, ``preview_spacing``, ``preview_noise``, ``preview_memory``):
the road heights ahead of (and remembered behind) the front axle at the end of the observation,
as the seed's road has them; off by default and then absent; the rest of the episode unchanged
by turning it on."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest

from suspension_gym import ENV_IDS, FULL_CAR_ID, HALF_CAR_ID, QUARTER_CAR_ID, roads

ROAD = {"road_class": "D", "speed_kmh": 60.0, "episode_duration": 1.0}


def preview_of(env: gym.Env, obs: np.ndarray) -> dict[str, np.ndarray]:
    names = env.unwrapped.observation_names
    return {name: obs[i] for i, name in enumerate(names) if name.startswith("preview")}


def test_off_by_default_and_named_with_units_when_on():
    for env_id in ENV_IDS.values():
        plain = gym.make(env_id).unwrapped
        assert not any(n.startswith("preview") for n in plain.observation_names)
        env = gym.make(env_id, preview_distance=1.0, preview_spacing=0.5).unwrapped
        layout = env.observation_layout
        tracks = ["_left", "_right"] if env.model == "full" else [""]
        expected = [f"preview{track}_{k}" for track in tracks for k in (1, 2)]
        assert list(layout.names[len(plain.observation_names) :]) == expected
        assert set(layout.kinds[len(plain.observation_names) :]) == {"preview"}
        assert set(layout.units[len(plain.observation_names) :]) == {"m"}
        assert "0.5 m ahead of the front axle" in layout.descriptions[len(plain.observation_names)]
        assert env.observation_space.shape == (len(layout.names),)


def test_the_memory_follows_the_preview_named_with_units():
    for env_id in ENV_IDS.values():
        plain = gym.make(env_id, preview_distance=1.0, preview_spacing=0.5).unwrapped
        assert not any(n.startswith("memory") for n in plain.observation_names)
        assert plain.preview_memory == 0.0
        env = gym.make(env_id, preview_distance=1.0, preview_spacing=0.5, preview_memory=1.5).unwrapped
        assert env.preview_memory == 1.5
        layout = env.observation_layout
        n = len(plain.observation_names)
        assert layout.names[:n] == plain.observation_layout.names
        tracks = ["_left", "_right"] if env.model == "full" else [""]
        assert list(layout.names[n:]) == [f"memory{track}_{k}" for track in tracks for k in (1, 2, 3)]
        assert set(layout.kinds[n:]) == {"memory"} and set(layout.units[n:]) == {"m"}
        assert "1.5 m behind the front axle" in layout.descriptions[n + 2]
        assert env.observation_space.shape == (len(layout.names),)
        # A memory without a preview ahead: what the front wheel drove over.
        alone = gym.make(env_id, preview_memory=1.0, preview_noise=0.01).unwrapped
        assert alone.observation_names[-1] == ("memory_right_4" if env.model == "full" else "memory_4")


@pytest.mark.parametrize("env_id", [QUARTER_CAR_ID, HALF_CAR_ID, FULL_CAR_ID])
def test_the_memory_is_the_seeds_road_behind_the_front_wheel(env_id):
    dx, spacing, memory = 0.05, 0.25, 3.0
    profile = roads.iso8608(road_class="D", length=400.0, dx=dx, seed=7)
    grid = np.arange(len(profile)) * dx
    env = gym.make(env_id, preview_distance=2.0, preview_memory=memory, preview_spacing=spacing, **ROAD)
    obs, _ = env.reset(seed=7)
    names = env.unwrapped.observation_names
    params = env.unwrapped.params
    start = 0.0 if env.unwrapped.model == "quarter" else params["cg_to_front_axle"] + params["cg_to_rear_axle"]
    behind = spacing * np.arange(1, round(memory / spacing) + 1)
    key = "memory_left" if env.unwrapped.model == "full" else "memory"
    index = [names.index(f"{key}_{k}") for k in range(1, len(behind) + 1)]
    for step in range(60):
        time_s, speed = env.unwrapped.motion()
        front = start + speed * time_s
        if front >= memory:  # (before, the road behind the start wraps around the profile)
            expected = np.interp(front - behind, grid, profile) - np.interp(front, grid, profile)
            np.testing.assert_allclose(obs[index], expected, rtol=0, atol=4e-9, err_msg=f"step {step}")
        obs, *_ = env.step(env.action_space.sample())
    assert front >= memory + 5.0


@pytest.mark.parametrize("env_id", [QUARTER_CAR_ID, HALF_CAR_ID, FULL_CAR_ID])
def test_the_preview_is_the_seeds_road_ahead_of_the_front_wheel(env_id):
    dx, spacing, distance = 0.05, 0.25, 15.0
    profile = roads.iso8608(road_class="D", length=400.0, dx=dx, seed=7)
    grid = np.arange(len(profile)) * dx
    env = gym.make(env_id, preview_distance=distance, preview_spacing=spacing, **ROAD)
    obs, _ = env.reset(seed=7)
    params = env.unwrapped.params
    start = 0.0 if env.unwrapped.model == "quarter" else params["cg_to_front_axle"] + params["cg_to_rear_axle"]
    ahead = spacing * np.arange(1, round(distance / spacing) + 1)
    for step in range(40):
        time_s, speed = env.unwrapped.motion()
        front = start + speed * time_s
        # The left (or only) track: the one-track road of the seed.
        key = "preview_left" if env.unwrapped.model == "full" else "preview"
        seen = np.array([preview_of(env, obs)[f"{key}_{k}"] for k in range(1, len(ahead) + 1)])
        expected = np.interp(front + ahead, grid, profile) - np.interp(front, grid, profile)
        # Equal to the float32 the observation holds.
        np.testing.assert_allclose(seen, expected, rtol=0, atol=4e-9, err_msg=f"step {step}")
        obs, *_ = env.step(env.action_space.sample())


@pytest.mark.parametrize("extra", [{"preview_distance": 15.0}, {"preview_distance": 15.0, "preview_memory": 3.0}])
def test_turning_the_preview_on_changes_nothing_else(extra):
    plain = gym.make_vec(HALF_CAR_ID, num_envs=3, vectorization_mode="vector_entry_point", **ROAD)
    preview = gym.make_vec(HALF_CAR_ID, num_envs=3, vectorization_mode="vector_entry_point", **extra, **ROAD)
    a, _ = plain.reset(seed=3)
    b, _ = preview.reset(seed=3)
    n = a.shape[1]
    np.testing.assert_array_equal(a, b[:, :n])
    rng = np.random.default_rng(0)
    for _ in range(120):
        action = rng.uniform(plain.action_space.low, plain.action_space.high).astype(np.float32)
        a, ra, ta, tra, ia = plain.step(action)
        b, rb, tb, trb, ib = preview.step(action)
        np.testing.assert_array_equal(a, b[:, :n])
        np.testing.assert_array_equal(ra, rb)
        np.testing.assert_array_equal(tra, trb)


def test_single_and_vector_envs_agree_and_a_pickled_env_continues():
    kwargs = {"preview_distance": 5.0, "preview_noise": 0.005, **ROAD}
    single = gym.make(FULL_CAR_ID, **kwargs)
    vector = gym.make_vec(FULL_CAR_ID, num_envs=2, vectorization_mode="vector_entry_point", **kwargs)
    s, _ = single.reset(seed=11)
    v, _ = vector.reset(seed=[11, 12])
    np.testing.assert_array_equal(s, v[0])
    for step in range(30):
        action = np.full(single.action_space.shape, 1000.0, dtype=np.float32)
        s, *_ = single.step(action)
        v, *_ = vector.step(np.stack([action, action]))
        np.testing.assert_array_equal(s, v[0])
        if step == 10:
            copy = pickle.loads(pickle.dumps(single.unwrapped))
    later = [single.step(action)[0] for _ in range(5)]
    for _ in range(19):
        copy.step(action)
    copied = [copy.step(action)[0] for _ in range(5)]
    np.testing.assert_array_equal(np.array(later), np.array(copied))


def test_the_noise_has_the_requested_standard_deviation_on_the_preview_alone():
    kwargs = {"preview_distance": 10.0, "preview_memory": 3.0, **ROAD}
    exact = gym.make_vec(HALF_CAR_ID, num_envs=64, vectorization_mode="vector_entry_point", **kwargs)
    noisy = gym.make_vec(HALF_CAR_ID, num_envs=64, vectorization_mode="vector_entry_point", preview_noise=0.005, **kwargs)
    a, _ = exact.reset(seed=0)
    b, _ = noisy.reset(seed=0)
    names = exact.unwrapped.observation_names
    preview = np.array([n.startswith(("preview", "memory")) for n in names])
    errors = []
    for _ in range(50):
        action = np.full((64, 2), 1200.0, dtype=np.float32)
        a, *_ = exact.step(action)
        b, *_ = noisy.step(action)
        np.testing.assert_array_equal(a[:, ~preview], b[:, ~preview])
        errors.append(b[:, preview] - a[:, preview])
    errors = np.concatenate(errors)
    ahead, behind = errors[:, :40].ravel(), errors[:, 40:].ravel()
    assert ahead.size == 50 * 64 * 40 and behind.size == 50 * 64 * 12
    assert abs(ahead.std() / 0.005 - 1.0) < 0.02 and abs(ahead.mean()) < 1e-4
    # The memory: the mean of the preview's 40 looks at each point.
    assert abs(behind.std() / (0.005 / np.sqrt(40)) - 1.0) < 0.03 and abs(behind.mean()) < 2e-5


@pytest.mark.parametrize(
    ("kwargs", "keyword"),
    [
        ({"preview_distance": -1.0}, "preview_distance"),
        ({"preview_distance": 1e3}, "preview_distance"),
        ({"preview_distance": 1.0, "preview_spacing": 0.0}, "preview_spacing"),
        ({"preview_distance": 1.0, "preview_spacing": 2.0}, "preview_spacing"),
        ({"preview_distance": 100.0, "preview_spacing": 0.01}, "preview_spacing"),
        ({"preview_noise": 0.01}, "preview_noise"),
        ({"preview_memory": -1.0}, "preview_memory"),
        ({"preview_memory": 1e3}, "preview_memory"),
        ({"preview_memory": 50.0, "preview_spacing": 0.01}, "preview_spacing"),
        ({"preview_memory": 0.1}, "preview_spacing"),
        ({"preview_distance": 1.0, "preview_noise": 0.01, "observation_noise": {"preview": 0.01}}, "preview_noise"),
        ({"preview_distance": 1.0, "preview_noise": -0.01}, "observation_noise"),
    ],
)
def test_invalid_preview_keywords_name_themselves(kwargs, keyword):
    with pytest.raises(ValueError, match=keyword):
        gym.make(HALF_CAR_ID, **kwargs)
