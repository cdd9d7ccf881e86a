"""Sensor realism: ``observation_noise`` (Gaussian measurement noise per signal or entry, seeded per
episode) and ``observation_delay`` (measurements shown that many control steps late). The
measured noise and delay are the requested ones, the physics and the rewards are untouched, the
options keep the native vector env bit for bit the single environments (any thread count, both
autoreset modes) and survive pickling, and bad values are refused by name. Off (the default),
the observation is exactly the ideal one (the golden hashes)."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from suspension_gym import FULL_CAR_ID, HALF_CAR_ID, QUARTER_CAR_ID


def rollout(env, steps: int, seed: int, action_seed: int = 0):
    """Observations and rewards of `steps` random in-range actions from reset(seed)."""
    rng = np.random.default_rng(action_seed)
    low, high = env.action_space.low, env.action_space.high
    obs, _ = env.reset(seed=seed)
    observations, rewards = [obs], []
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(rng.uniform(low, high).astype(np.float32))
        observations.append(obs)
        rewards.append(reward)
        assert not (terminated or truncated)
    return np.array(observations, dtype=np.float64), np.array(rewards)


@pytest.mark.parametrize("env_id", [QUARTER_CAR_ID, HALF_CAR_ID, FULL_CAR_ID])
def test_the_measured_noise_is_the_requested_one_and_nothing_else_changes(env_id):
    ideal = gym.make(env_id, episode_duration=31)
    names = ideal.unwrapped.observation_names
    one_entry = names[2]  # a stroke, by its own name
    noise = {"body_acc": 0.3, one_entry: 2e-3}
    noisy = gym.make(env_id, observation_noise=noise, episode_duration=31)
    steps = 3000
    (x, rx), (y, ry) = rollout(ideal, steps, seed=4), rollout(noisy, steps, seed=4)
    # Measurement noise does not touch the physics: same rewards, same everything unnamed.
    np.testing.assert_array_equal(rx, ry)
    error = y - x
    for i, name in enumerate(names):
        expected = noise.get(name, noise["body_acc"] if name.startswith("body_acc") else 0.0)
        if expected == 0.0:
            np.testing.assert_array_equal(error[:, i], 0.0, err_msg=name)
            continue
        e = error[:, i]
        # 3001 samples: the sample std is within 4 % of the true one with overwhelming odds.
        assert np.std(e) == pytest.approx(expected, rel=0.04), name
        assert abs(np.mean(e)) < 4 * expected / np.sqrt(len(e)), name
        # Independent from one step to the next.
        assert abs(np.corrcoef(e[:-1], e[1:])[0, 1]) < 0.08, name
    # Gaussian: about 4.6 % of the draws beyond two standard deviations.
    acc = error[:, names.index(next(n for n in names if n.startswith("body_acc")))]
    assert np.mean(np.abs(acc) > 2 * 0.3) == pytest.approx(0.0455, abs=0.012)


@pytest.mark.parametrize("env_id", [QUARTER_CAR_ID, HALF_CAR_ID, FULL_CAR_ID])
@pytest.mark.parametrize("delay", [1, 3])
def test_each_measurement_is_shown_delay_steps_late(env_id, delay):
    ideal = gym.make(env_id, observation_mode="full")
    late = gym.make(env_id, observation_mode="full", observation_delay=delay)
    names = ideal.unwrapped.observation_names
    damping = [i for i, n in enumerate(names) if n.startswith("damping")]
    measured = [i for i in range(len(names)) if i not in damping]
    (x, rx), (y, ry) = rollout(ideal, 40, seed=8), rollout(late, 40, seed=8)
    np.testing.assert_array_equal(rx, ry)
    # The damping entries are the damper's own state: current.
    np.testing.assert_array_equal(y[:, damping], x[:, damping])
    # The measurements: the one `delay` steps before, the reset's measurement before that.
    np.testing.assert_array_equal(y[delay:, measured], x[:-delay, measured])
    for t in range(delay):
        np.testing.assert_array_equal(y[t, measured], x[0, measured])


def test_noise_is_seeded_per_episode_and_delay_and_noise_compose():
    kwargs = dict(observation_noise={"stroke_velocity": 0.01, "body_acc": 0.2}, observation_delay=2)
    a, b = gym.make(HALF_CAR_ID, **kwargs), gym.make(HALF_CAR_ID, **kwargs)
    (x, _), (y, _) = rollout(a, 30, seed=1), rollout(b, 30, seed=1)
    np.testing.assert_array_equal(x, y)
    (z, _) = rollout(a, 30, seed=2)
    assert not np.array_equal(x, z)
    # The same seed again gives the same noise (a new generator per episode).
    np.testing.assert_array_equal(rollout(a, 30, seed=1)[0], x)
    # Noise and delay: the delayed noisy measurement is the noisy one of 2 steps before.
    noisy = gym.make(HALF_CAR_ID, observation_noise=kwargs["observation_noise"])
    (n, _) = rollout(noisy, 30, seed=1)
    names = a.unwrapped.observation_names
    measured = [i for i, name in enumerate(names) if not name.startswith("damping")]
    np.testing.assert_array_equal(x[2:, measured], n[:-2, measured])
    # The seed names the road, with or without sensors: the ideal env sees the same reward.
    np.testing.assert_array_equal(rollout(gym.make(HALF_CAR_ID), 30, seed=1)[1], rollout(a, 30, seed=1)[1])


SENSORS = dict(
    observation_noise={"body_acc": 0.5, "stroke": 1e-3},
    observation_delay=2,
    episode_duration=0.2,
    road_class_choices=["A", "D"],
    speed_kmh_range=(30.0, 110.0),
)


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_the_native_vector_env_is_the_single_envs_with_sensors_on(threads, mode):
    n, steps = 5, 70
    native = gym.make_vec(
        HALF_CAR_ID, num_envs=n, vectorization_mode="vector_entry_point", num_threads=threads, autoreset_mode=mode, **SENSORS
    )
    sync = gym.make_vec(HALF_CAR_ID, num_envs=n, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode}, **SENSORS)
    rng = np.random.default_rng(threads)
    low, high = native.single_action_space.low, native.single_action_space.high
    x, y = native.reset(seed=21)[0], sync.reset(seed=21)[0]
    np.testing.assert_array_equal(x, y)
    ends = 0
    for _ in range(steps):
        actions = rng.uniform(low, high, size=(n, len(low))).astype(np.float32)
        a, b = native.step(actions), sync.step(actions)
        for u, v in zip(a[:4], b[:4]):
            np.testing.assert_array_equal(u, v)
        if mode == AutoresetMode.SAME_STEP and a[3].any():
            np.testing.assert_array_equal(a[4]["final_obs"][a[3]].tolist(), b[4]["final_obs"][b[3]].tolist())
        ends += int(a[3].sum())
    assert ends >= 2 * n


def test_pickled_envs_continue_with_the_same_noise_and_history():
    env = gym.make(HALF_CAR_ID, **SENSORS).unwrapped
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    actions = [rng.uniform(env.action_space.low, env.action_space.high).astype(np.float32) for _ in range(40)]
    for a in actions[:7]:
        env.step(a)
    clone = pickle.loads(pickle.dumps(env))
    for a in actions[7:]:
        x, y = env.step(a), clone.step(a)
        np.testing.assert_array_equal(x[0], y[0])
        assert x[1:4] == y[1:4]
        if x[2] or x[3]:
            np.testing.assert_array_equal(env.reset()[0], clone.reset()[0])
    venv = gym.make_vec(HALF_CAR_ID, num_envs=3, vectorization_mode="vector_entry_point", **SENSORS)
    venv.reset(seed=5)
    batch = np.tile(actions[0], (3, 1))
    for _ in range(9):
        venv.step(batch)
    vclone = pickle.loads(pickle.dumps(venv))
    for _ in range(30):
        for u, v in zip(venv.step(batch)[:4], vclone.step(batch)[:4]):
            np.testing.assert_array_equal(u, v)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"observation_noise": {"body_acc": -0.1}}, "observation_noise.*finite number between 0 and"),
        ({"observation_noise": {"body_acc": float("nan")}}, "observation_noise.*finite number between 0 and"),
        ({"observation_noise": {"accelerometer": 0.1}}, "observation_noise.*unknown signal 'accelerometer'"),
        ({"observation_noise": {"damping": 0.1}}, "observation_noise.*damper's own state"),
        ({"observation_noise": {"damping_front": 0.1}}, "observation_noise.*damper's own state"),
        ({"observation_noise": {"state": 0.1}}, "observation_noise.*unknown signal 'state'"),  # sensors mode
        ({"observation_noise": 0.1}, "observation_noise.*dict"),
        ({"observation_noise": {"body_acc": 1e7}}, "observation_noise.*between 0 and 1e6"),
        ({"observation_delay": -1}, "observation_delay.*>= 0"),
        ({"observation_delay": 1001}, "observation_delay.*between 0 and 1000"),
        ({"observation_delay": 1.5}, "observation_delay"),
    ],
)
def test_bad_sensor_options_are_refused_by_name(kwargs, message):
    with pytest.raises(ValueError, match=message):
        gym.make(HALF_CAR_ID, **kwargs)
    with pytest.raises(ValueError, match=message):
        gym.make_vec(HALF_CAR_ID, num_envs=2, vectorization_mode="vector_entry_point", **kwargs)


def test_full_observations_take_state_and_tyre_deflection_noise():
    env = gym.make(HALF_CAR_ID, observation_mode="full", observation_noise={"state": 1e-4, "tire_deflection": 1e-5})
    ideal = gym.make(HALF_CAR_ID, observation_mode="full")
    (x, _), (y, _) = rollout(ideal, 500, seed=0), rollout(env, 500, seed=0)
    names = env.unwrapped.observation_names
    state = [names.index(s) for s in env.unwrapped.state_names]
    tyre = [i for i, n in enumerate(names) if n.startswith("tire_deflection")]
    assert np.std(y[:, state] - x[:, state]) == pytest.approx(1e-4, rel=0.06)
    assert np.std(y[:, tyre] - x[:, tyre]) == pytest.approx(1e-5, rel=0.06)
    sensors = [i for i in range(len(names)) if i not in state + tyre]
    np.testing.assert_array_equal(y[:, sensors], x[:, sensors])


def test_after_an_autoreset_the_delayed_observations_are_the_new_episodes():
    """No measurement of an ended episode leaks into the next: its first `delay` observations
    repeat the new reset's measurement (native vector env, NEXT_STEP: the reset step's obs)."""
    delay, n = 3, 2
    kwargs = dict(episode_duration=0.1, observation_mode="full")
    late = gym.make_vec(HALF_CAR_ID, num_envs=n, vectorization_mode="vector_entry_point", observation_delay=delay, **kwargs)
    ideal = gym.make_vec(HALF_CAR_ID, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)
    names = late.unwrapped.observation_names
    measured = [i for i, name in enumerate(names) if not name.startswith("damping")]
    action = np.tile(late.single_action_space.high, (n, 1))
    x, y = [late.reset(seed=9)[0]], [ideal.reset(seed=9)[0]]
    resets = []
    for step in range(1, 40):
        a, b = late.step(action), ideal.step(action)
        x.append(a[0])
        y.append(b[0])
        if a[3].any() or a[2].any():
            resets.append(step + 1)  # NEXT_STEP: the following step is the reset
    assert resets
    x, y = np.array(x), np.array(y)
    for r in resets:
        if r + delay >= len(x):
            continue
        for k in range(delay + 1):
            np.testing.assert_array_equal(x[r + k][:, measured], y[r][:, measured], err_msg=f"reset at {r}, +{k}")
        np.testing.assert_array_equal(x[r + delay + 1][:, measured], y[r + 1][:, measured])
