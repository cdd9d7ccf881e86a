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
    # The passive law holds one command, its c_sky (a passive asymmetric damper): c_sky in
    # rebound, ratio x c_sky in compression.
    c_passive = np.asarray(linear["damping"])[0]
    np.testing.assert_array_equal(command, np.broadcast_to(c_passive, command.shape))
    expected = np.where(v < 0, ratio * c_passive, c_passive)
    np.testing.assert_allclose((force / np.where(moving, v, 1.0))[moving], np.broadcast_to(expected, v.shape)[moving], rtol=1e-9)
    assert np.any(v[moving] < 0) and np.any(v[moving] > 0)
    # A semi-active law gets the coefficient it wants through the inverse: its command over the
    # ratio in compression, where that is within c_max.
    sky = suspension_gym.simulate(controller="skyhook_continuous", damper_model="asymmetric", compression_ratio=ratio, **kwargs)
    v, force, command = (np.asarray(sky[k]) for k in ("stroke_velocity", "damper_force", "damping"))
    c_max = gym.make(f"suspension_gym/SemiActive{model.capitalize()}Car-v0").action_space.high.astype(float)
    inverted = moving & (v < 0) & (command < c_max) & (command > 0)
    assert inverted.any()
    np.testing.assert_allclose(force[inverted], (ratio * command * v)[inverted], rtol=1e-12)


def test_a_policy_commands_the_inverse_in_compression():
    env = gym.make(HALF_CAR_ID, damper_model="asymmetric", compression_ratio=0.5)
    assert env.unwrapped.compression_ratio == 0.5
    names = env.unwrapped.observation_names
    obs = np.zeros(len(names), dtype=np.float32)
    # Continuous skyhook wants c_sky V_abs / V_rel = c_sky / 2 at both dampers, the front in
    # compression (commanded over the ratio), the rear in rebound.
    obs[names.index("body_velocity_front")] = -0.1
    obs[names.index("stroke_velocity_front")] = -0.2
    obs[names.index("body_velocity_rear")] = 0.1
    obs[names.index("stroke_velocity_rear")] = 0.2
    linear = baselines.make("skyhook_continuous", gym.make(HALF_CAR_ID))(obs)
    action = baselines.make("skyhook_continuous", env)(obs)
    assert action[0] == pytest.approx(2 * linear[0]) and action[1] == pytest.approx(linear[1])
    c_sky = baselines.thesis_gains("skyhook_continuous", env)
    assert linear[0] == pytest.approx(c_sky["c_sky_front"] / 2)
    # The passive law holds its coefficient whatever the stroke does (a passive asymmetric damper).
    passive = baselines.make("passive", env)
    np.testing.assert_array_equal(passive(obs), passive(np.zeros_like(obs)))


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


def test_the_damper_reads_back_as_asked_and_the_policies_build_on_it():
    """An asymmetric damper of ratio 1 is still the asymmetric one (not renamed linear); every
    damper's facts reach the baseline policies through the env's facts, not loose values."""
    for kwargs, expected in [
        ({}, ("linear", 1.0, None)),
        ({"damper_model": "asymmetric", "compression_ratio": 1.0}, ("asymmetric", 1.0, None)),
        ({"damper_model": "asymmetric"}, ("asymmetric", 0.5, None)),
        ({"damper_model": "mr", "mr_force_scale": 0.5}, ("mr", 1.0, 0.5)),
    ]:
        env = gym.make(HALF_CAR_ID, **kwargs).unwrapped
        assert (env.damper_model, env.compression_ratio, env.mr_force_scale) == expected, kwargs
        facts = baselines.env_facts(env)
        assert (facts["damper_model"], facts["compression_ratio"], facts["mr_force_scale"]) == expected
        obs, _ = env.reset(seed=0)
        assert np.all(np.isfinite(baselines.make("skyhook_continuous", env)(obs)))
    env = gym.make(HALF_CAR_ID)
    with pytest.raises(ValueError, match='has no "damper_model"'):
        suspension_gym._core.Policy("passive", {k: v for k, v in baselines.env_facts(env).items() if k != "damper_model"})
    with pytest.raises(ValueError, match="compression_ratio"):
        suspension_gym._core.Policy(
            "passive", {**baselines.env_facts(env), "damper_model": "asymmetric", "compression_ratio": 0.0}
        )
