"""Damper models (``damper_model``): the thesis' linear damper (F = c V_rel, the default) and the
asymmetric one real dampers are (the commanded coefficient in rebound, ``compression_ratio``
times it in compression). The force follows the model, every law reaches the coefficient it
wants through the documented inverse (the command is the wanted coefficient over the ratio in
compression), and bad values are refused by name."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import suspension_gym
from suspension_gym import FULL_CAR_ID, HALF_CAR_ID, QUARTER_CAR_ID, baselines


@pytest.mark.parametrize("model", ["quarter", "half", "full"])
@pytest.mark.parametrize("ratio", [0.5, 0.3])
def test_the_asymmetric_force_and_the_inverse_give_the_law_its_coefficient(model, ratio):
    kwargs = dict(model=model, road_class="D", duration=3.0, dt=1e-3, seed=2)
    linear = suspension_gym.simulate(controller="passive", **kwargs)
    asym = suspension_gym.simulate(controller="passive", damper_model="asymmetric", compression_ratio=ratio, **kwargs)
    v, force, command = (np.asarray(asym[k]) for k in ("stroke_velocity", "damper_force", "damping"))
    moving = np.abs(v) > 1e-4
    # The force: the command in rebound, ratio x the command in compression; never feeding energy in.
    effective = np.where(v < 0, ratio * command, command)
    np.testing.assert_allclose(force[moving], (effective * v)[moving], rtol=1e-12)
    assert np.all(force * v >= 0)
    # The passive law wants its c_sky both ways: the inverse commands c_sky / ratio in
    # compression, which the damper delivers where it is within c_max, else saturates at c_max.
    c_passive = np.asarray(linear["damping"])[0]
    c_max = gym.make(f"suspension_gym/SemiActive{model.capitalize()}Car-v0").action_space.high.astype(float)
    wanted_in_compression = np.minimum(c_passive / ratio, c_max) * ratio
    expected = np.where(v < 0, wanted_in_compression, c_passive)
    np.testing.assert_allclose((force / np.where(moving, v, 1.0))[moving], np.broadcast_to(expected, v.shape)[moving], rtol=1e-9)
    assert np.any(v[moving] < 0) and np.any(v[moving] > 0)


def test_a_policy_commands_the_inverse_in_compression():
    env = gym.make(HALF_CAR_ID, damper_model="asymmetric", compression_ratio=0.5)
    assert env.unwrapped.compression_ratio == 0.5
    policy = baselines.make("passive", env)
    names = env.unwrapped.observation_names
    obs = np.zeros(len(names), dtype=np.float32)
    c_sky = policy(obs)  # at rest: the coefficient itself
    obs[names.index("stroke_velocity_front")] = -0.1
    obs[names.index("stroke_velocity_rear")] = 0.1
    action = policy(obs)
    assert action[0] == pytest.approx(min(2 * c_sky[0], env.action_space.high[0]))
    assert action[1] == pytest.approx(c_sky[1])
    linear = baselines.make("passive", gym.make(HALF_CAR_ID))
    np.testing.assert_array_equal(linear(obs), c_sky)


@pytest.mark.parametrize("env_id", [QUARTER_CAR_ID, HALF_CAR_ID, FULL_CAR_ID])
def test_every_env_kind_reports_its_damper_and_the_laws_run_on_it(env_id):
    venv = gym.make_vec(env_id, num_envs=4, vectorization_mode="vector_entry_point", damper_model="asymmetric")
    sync = gym.make_vec(env_id, num_envs=2, vectorization_mode="sync", damper_model="asymmetric")
    assert venv.get_attr("compression_ratio") == (0.5,) * 4 and sync.get_attr("compression_ratio") == (0.5,) * 2
    for name in ("skyhook_on_off", "hybrid_sh_gh", "clipped_lqg"):
        policy = baselines.make(name, venv)
        obs, _ = venv.reset(seed=0)
        total = np.zeros(4)
        for _ in range(50):
            obs, reward, *_ = venv.step(policy.predict(obs)[0])
            total += reward
        assert np.all(np.isfinite(total))
    # The linear damper by default, and the asymmetric one changes the physics.
    linear = gym.make(env_id)
    asym = gym.make(env_id, damper_model="asymmetric")
    assert linear.unwrapped.compression_ratio == 1.0
    a = [linear.reset(seed=3)[0], asym.reset(seed=3)[0]]
    action = linear.action_space.high
    for _ in range(30):
        a = [linear.step(action)[0], asym.step(action)[0]]
    assert not np.array_equal(*a)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"compression_ratio": 0.5}, "compression_ratio.*asymmetric"),
        ({"damper_model": "magic"}, 'damper_model.*"linear", "asymmetric" or "mr"'),
        ({"damper_model": "asymmetric", "compression_ratio": 0.0}, "compression_ratio.*\\(0, 10\\]"),
        ({"damper_model": "asymmetric", "compression_ratio": float("inf")}, "compression_ratio"),
    ],
)
def test_bad_damper_models_are_refused_by_name(kwargs, name):
    with pytest.raises(ValueError, match=name):
        gym.make(HALF_CAR_ID, **kwargs)
    with pytest.raises(ValueError, match=name):
        suspension_gym.simulate(**kwargs)
