"""The force action mode (``action_mode="force"``): an action demands a damper force and the
damper acts with its dissipative coefficient at the stroke velocity the observation showed. It
is the damping task reparametrised: a user who demands the clipped LQR's forces drives the
clipped LQR's episode; its spaces, its state (pickling) and its refusals."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest

from suspension_gym import HALF_CAR_ID, QUARTER_CAR_ID, baselines, benchmark, residual
from suspension_gym.benchmark import bound

KWARGS = {"road_class": "C", "speed_kmh": 80.0, "episode_duration": 1.0, "observation_mode": "full"}


def test_demanding_the_clipped_lqrs_forces_drives_the_clipped_lqrs_episode():
    """The law's coefficient c at the observed stroke velocity v is the force c v, (c - c_sky) v
    beyond the passive damper's; demanded in the force mode it gives c back (c v / v, within
    [c_min, c_max]), so the episodes agree to the rounding of the float32 actions."""
    damping = gym.make(HALF_CAR_ID, **KWARGS)
    force = gym.make(HALF_CAR_ID, action_mode="force", normalize_actions=True, **KWARGS)
    law = baselines.make("clipped_lqr", damping, gains="tuned")
    scale = force.unwrapped.force_scale
    obs, _ = damping.reset(seed=7)
    force_obs, _ = force.reset(seed=7)
    stroke_velocity = [damping.unwrapped.observation_names.index(f"stroke_velocity_{c}") for c in ("front", "rear")]
    low, high = damping.unwrapped.damping_bounds
    c_sky = np.array([damping.unwrapped.params[f"c_sky_{c}"] for c in ("front", "rear")])
    # From rest (V_rel = 0) no force tells a coefficient and the force mode holds c_sky: so
    # does the damping mode's first step here, and the episodes move before the law acts.
    obs, *_ = damping.step(c_sky.astype(np.float32))
    force_obs, *_ = force.step(np.zeros(2, dtype=np.float32))
    returns = np.zeros(2)
    interior = []
    done = False
    while not done:
        c = law.predict(obs[None])[0][0].astype(np.float64)
        interior.append((low < c) & (c < high))
        # The force beyond the passive damper's (each axle's c_sky).
        demanded = (c - c_sky) * force_obs[stroke_velocity].astype(np.float64)
        action = np.tanh(demanded / scale)
        obs, reward, terminated, truncated, _ = damping.step(c.astype(np.float32))
        force_obs, force_reward, *_ = force.step(action.astype(np.float32))
        returns += reward, force_reward
        np.testing.assert_allclose(force_obs, obs, rtol=1e-4, atol=1e-5)
        done = terminated or truncated
    assert returns[1] == pytest.approx(returns[0], rel=1e-5)
    # Many commands lie inside the bounds: the test sees the division, not only the clipping.
    assert np.mean(interior) > 0.2


def test_the_zero_force_is_the_passive_damper():
    kwargs = {"road_class": "D", "episode_duration": 0.5}
    force = benchmark.evaluate(
        ZeroForce(), HALF_CAR_ID, {**kwargs, "action_mode": "force", "normalize_actions": True}, seeds=[1, 2]
    )
    passive = benchmark.evaluate("passive", HALF_CAR_ID, kwargs, seeds=[1, 2])
    np.testing.assert_allclose(force["return"], passive["return"], rtol=1e-9)


class ZeroForce:
    """Demands no force beyond the passive damper's."""

    def predict(self, obs):
        return np.zeros((len(obs), 2), dtype=np.float32), None


def test_the_spaces_and_facts_of_the_force_mode():
    env = gym.make(QUARTER_CAR_ID, action_mode="force", normalize_actions=True)
    assert (env.action_space.low, env.action_space.high) == (-1.0, 1.0) and env.action_space.shape == (1,)
    assert (env.unwrapped.action_mode, env.unwrapped.force_scale) == ("force", 1000.0)
    env = gym.make(QUARTER_CAR_ID, action_mode="force", normalize_actions=True, force_scale=500.0)
    assert env.unwrapped.force_scale == 500.0
    env = gym.make(QUARTER_CAR_ID)
    assert (env.unwrapped.action_mode, env.unwrapped.force_scale) == ("damping", None)
    venv = gym.make_vec(
        HALF_CAR_ID, num_envs=2, vectorization_mode="vector_entry_point", action_mode="force", normalize_actions=True
    )
    assert venv.unwrapped.action_mode == "force" and venv.single_action_space.high.tolist() == [1.0, 1.0]


def test_a_pickled_force_mode_env_continues_as_the_original():
    env = gym.make(
        HALF_CAR_ID, action_mode="force", normalize_actions=True, observation_noise={"stroke_velocity": 0.02}, observation_delay=2
    )
    env.reset(seed=3)
    for k in range(30):
        env.step(np.array([0.3 * np.sin(k), -0.2], dtype=np.float32))
    copy = pickle.loads(pickle.dumps(env))
    for k in range(30):
        action = np.array([0.4 * np.cos(k), 0.25], dtype=np.float32)
        a, b = env.step(action), copy.step(action)
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1] == b[1]


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"action_mode": "torque"}, "action_mode"),
        ({"force_scale": 800.0}, "force_scale"),
        ({"action_mode": "force", "normalize_actions": True, "force_scale": 0.0}, "force_scale"),
        ({"action_mode": "force"}, "normalize_actions=True"),
    ],
)
def test_invalid_force_mode_keywords_are_refused_by_name(kwargs, name):
    with pytest.raises(ValueError, match=name):
        gym.make(HALF_CAR_ID, **kwargs)


def test_what_commands_or_plans_damping_refuses_the_force_mode():
    env = gym.make(HALF_CAR_ID, action_mode="force", normalize_actions=True)
    with pytest.raises(ValueError, match="action_mode='damping'"):
        baselines.make("skyhook_on_off", env)
    with pytest.raises(ValueError, match="action_mode='damping'"):
        residual.ResidualAction(env, "clipped_lqr")
    with pytest.raises(ValueError, match="action_mode"):
        bound.make_episode(HALF_CAR_ID, {"action_mode": "force", "normalize_actions": True, "episode_duration": 0.2}, seed=1)
    with pytest.raises(ValueError, match="action_mode"):
        benchmark.evaluate("passive", HALF_CAR_ID, {"action_mode": "force", "normalize_actions": True}, seeds=[1])
