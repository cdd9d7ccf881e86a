"""Baseline policies: API, agreement with the laws' definitions, and their expected behaviour."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import reference_laws
from hypothesis import given, settings
from hypothesis import strategies as st

from suspension_gym import HALF_CAR_ID, QUARTER_CAR_ID, baselines

PER_DAMPER = [n for n in baselines.NAMES if not baselines.REGISTRY[n]["designed"]]


def constants(env, suffix):
    p = env.unwrapped.params
    return {
        "c_min": p[f"c_min{suffix}"],
        "c_max": p[f"c_max{suffix}"],
        "c_sky": p[f"c_sky{suffix}"],
        "c_gnd": p[f"c_gnd{suffix}"],
        "k_s": p[f"spring_stiffness{suffix}"],
    }


def test_names_and_descriptions():
    assert len(baselines.NAMES) == 16 and baselines.NAMES[0] == "passive"
    assert baselines.NAMES[-3:] == ("clipped_lqr", "clipped_preview_lqr", "clipped_lqg")
    assert baselines.PREVIEW_NAMES == ("clipped_preview_lqr",)
    # The preview laws only where there is a preview: the default benchmark is unchanged.
    assert baselines.names_for({}) == tuple(n for n in baselines.NAMES if n != "clipped_preview_lqr")
    assert baselines.names_for({"preview_distance": 5.0}) == baselines.NAMES
    for name in baselines.NAMES:
        info = baselines.describe(name)
        assert info["equations"] and info["summary"]
    assert baselines.describe("hybrid_sh_gh_b")["parameters"] == {"delta": 0.65, "mu": 0.15}
    with pytest.raises(ValueError, match="name"):
        baselines.describe("fuzzy")


@pytest.mark.parametrize("env_id", [HALF_CAR_ID, QUARTER_CAR_ID])
def test_predict_shapes_and_spaces(env_id):
    env = gym.make(env_id)
    venv = gym.make_vec(env_id, num_envs=5, vectorization_mode="vector_entry_point", normalize_actions=True)
    obs, _ = env.reset(seed=0)
    vobs, _ = venv.reset(seed=0)
    for name in PER_DAMPER:
        action, state = baselines.make(name, env).predict(obs)
        assert state is None and action.dtype == np.float32 and action.shape == env.action_space.shape
        assert env.action_space.contains(action)
        actions, _ = baselines.make(name, venv).predict(vobs)
        assert actions.shape == (5, env.action_space.shape[0])
        assert np.all(np.abs(actions) <= 1.0)
    with pytest.raises(ValueError, match="observation"):
        baselines.make("passive", env).predict(np.zeros(3, np.float32))
    with pytest.raises(ValueError, match="observation"):
        baselines.make("passive", env).predict(np.full(obs.shape, np.nan, np.float32))


def test_parameters_are_overridable_and_validated():
    env = gym.make(HALF_CAR_ID)
    obs, _ = env.reset(seed=0)
    a, _ = baselines.make("passive", env, c_passive=2000.0).predict(obs)
    np.testing.assert_array_equal(a, [2000.0, 2000.0])
    with pytest.raises(ValueError, match="alpha"):
        baselines.make("hybrid_sh_gh", env, alpha=3.0)
    with pytest.raises(ValueError, match="beta"):
        baselines.make("skyhook_on_off", env, beta=0.5)


def test_law_gains_are_law_parameters_within_the_hardware():
    env = gym.make(HALF_CAR_ID)
    obs, _ = env.reset(seed=0)
    names = env.unwrapped.observation_names
    on = build_observation(
        names, {"body_velocity_front": 0.1, "stroke_velocity_front": 0.1, "body_velocity_rear": 0.1, "stroke_velocity_rear": 0.1}
    )
    # The on-state coefficient replaces c_max when on; the rear keeps the vehicle's c_max.
    a, _ = baselines.make("skyhook_on_off", env, c_on_front=1000.0).predict(on)
    np.testing.assert_array_equal(a, [1000.0, 3564.0])
    # Normalised actions stay over the damper's own [c_min, c_max].
    b, _ = baselines.make("skyhook_on_off", gym.make(HALF_CAR_ID, normalize_actions=True), c_on_front=1000.0).predict(on)
    np.testing.assert_allclose(b[0], 2 * (1000.0 - 258.0) / (2838.0 - 258.0) - 1, rtol=1e-6)
    # The passive damping is each axle's c_sky.
    c, _ = baselines.make("passive", env, c_sky_front=900.0).predict(obs)
    np.testing.assert_array_equal(c, [900.0, 1620.0])
    # The env is untouched.
    assert env.unwrapped.params["c_max_front"] == 2838.0 and env.unwrapped.params["c_sky_front"] == 1290.0
    with pytest.raises(ValueError, match="c_on_front"):
        baselines.make("skyhook_on_off", env, c_on_front=3000.0)  # beyond the damper's c_max
    with pytest.raises(ValueError, match="c_sky_rear"):
        baselines.make("passive", env, c_sky_rear=-1.0)
    with pytest.raises(ValueError, match="gains"):
        baselines.make("passive", env, gains="best")


def test_thesis_gains_name_every_tunable_gain():
    env = gym.make(HALF_CAR_ID)
    for name in baselines.NAMES:
        gains = baselines.thesis_gains(name, env)
        assert tuple(gains) == baselines.law_gains(name, "half") and gains, name
        # Thesis gains applied explicitly are the default policy.
        e = gym.make(HALF_CAR_ID, **baselines.required_env_kwargs(name))
        obs, _ = e.reset(seed=1)
        np.testing.assert_array_equal(baselines.make(name, e, **gains).predict(obs)[0], baselines.make(name, e).predict(obs)[0])
    assert baselines.thesis_gains("hybrid_sh_gh_b", env) == {"delta": 0.65, "mu": 0.15, "c_on_front": 2838.0, "c_on_rear": 3564.0}
    assert baselines.thesis_gains("clipped_lqr", env) == {
        "force_weight": 1e-8,
        "weight_heave": 1.0,
        "weight_pitch": 0.5,
        "weight_tyre": 5.0,
        "weight_travel": 4.0,
    }
    assert baselines.law_gains("passive", "quarter") == ("c_sky",)


def test_clipped_lqr_needs_the_full_state():
    with pytest.raises(ValueError, match="observation_mode"):
        baselines.make("clipped_lqr", gym.make(HALF_CAR_ID))
    env = gym.make(HALF_CAR_ID, observation_mode="full")
    obs, _ = env.reset(seed=0)
    pi = baselines.make("clipped_lqr", env)
    assert pi.gain.shape == (2, 8) and np.all(np.isfinite(pi.gain))
    for _ in range(50):
        action, _ = pi.predict(obs)
        assert env.action_space.contains(action)
        obs, *_ = env.step(action)


signal = st.one_of(
    st.just(0.0),
    st.just(-0.0),
    st.just(1e-7),
    st.just(-1e-7),
    st.floats(-2.0, 2.0, width=32),
    st.floats(-0.0625, 0.0625, width=32),
    st.floats(-40.0, 40.0, width=32),
)


def build_observation(names, values):
    obs = np.zeros(len(names), dtype=np.float32)
    for i, name in enumerate(names):
        obs[i] = values.get(name, 0.5)
    return obs


@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_predict_matches_the_definitions_on_random_signals(data):
    for env_id, suffixes in [(HALF_CAR_ID, ("_front", "_rear")), (QUARTER_CAR_ID, ("",))]:
        env = gym.make(env_id)
        names = env.unwrapped.observation_names
        values = {}
        for s in suffixes:
            for k in ("body_velocity", "stroke_velocity", "stroke", "wheel_velocity", "body_acc"):
                values[k + s] = data.draw(signal)
        obs = build_observation(names, values)
        for law in PER_DAMPER:
            action, _ = baselines.make(law, env).predict(obs)
            for w, s in enumerate(suffixes):
                signals = ("body_velocity", "stroke_velocity", "stroke", "wheel_velocity", "body_acc")
                args = [float(obs[names.index(k + s)]) for k in signals]
                expected = reference_laws.damping(law, *args, constants(env, s))
                assert action[w] == np.float32(expected), (law, s, args, action[w], expected)


def test_normalised_actions_map_back_to_the_same_damping():
    plain = gym.make(HALF_CAR_ID)
    norm = gym.make(HALF_CAR_ID, normalize_actions=True)
    obs, _ = plain.reset(seed=3)
    for law in PER_DAMPER:
        a, _ = baselines.make(law, plain).predict(obs)
        b, _ = baselines.make(law, norm).predict(obs)
        lo, hi = plain.action_space.low, plain.action_space.high
        np.testing.assert_allclose(lo + (b + 1) / 2 * (hi - lo), a, rtol=1e-5)


def episode_metrics(law, seeds=(0, 1, 2, 3, 4), env_id=HALF_CAR_ID, **kwargs):
    """Mean metrics over one 10 s episode per seed on the default road (class C, 60 km/h)."""
    venv = gym.make_vec(
        env_id, num_envs=len(seeds), vectorization_mode="vector_entry_point", **baselines.required_env_kwargs(law), **kwargs
    )
    pi = baselines.make(law, venv)
    obs, _ = venv.reset(seed=list(seeds))
    returns = np.zeros(len(seeds))
    while True:
        actions, _ = pi.predict(obs)
        obs, rewards, terminated, truncated, info = venv.step(actions)
        returns += rewards
        if truncated.all():
            break
    out = {k: float(np.mean(v)) for k, v in info.items() if not k.startswith("_")}
    out["mean_reward"] = float(returns.mean())
    return out


@pytest.fixture(scope="module")
def default_road():
    return {law: episode_metrics(law) for law in baselines.NAMES}


def test_skyhook_lowers_heave_acceleration_of_passive(default_road):
    passive = default_road["passive"]
    # On-off skyhook lowers the heave acceleration (by 5 % on these seeds); its switching at the
    # 100 Hz control rate puts energy into the 4-8 Hz band the Wk weighting stresses, so its
    # Wk-weighted figure stays within about 1 % of passive either way (0.635 vs 0.629 on these
    # seeds, 0.621 vs 0.626 on 40 others). The continuous law lowers both.
    assert default_road["skyhook_on_off"]["heave_acc_rms"] < 0.97 * passive["heave_acc_rms"]
    assert default_road["skyhook_continuous"]["iso_weighted_heave_rms"] < 0.85 * passive["iso_weighted_heave_rms"]


def test_groundhook_lowers_dynamic_tyre_load_of_passive(default_road):
    # Half car: at the front axle. (At the rear, where the body's pitch dominates the light
    # wheel, on-off groundhook raises it slightly, and the pooled figure with it: 0.1774 vs
    # 0.1764 on these seeds.)
    tyre = "tyre_load_ratio_rms_front"
    assert default_road["groundhook_on_off"][tyre] < 0.95 * default_road["passive"][tyre]
    # Quarter car: overall.
    quarter = {law: episode_metrics(law, env_id=QUARTER_CAR_ID) for law in ("passive", "groundhook_on_off")}
    assert quarter["groundhook_on_off"]["tyre_load_ratio_rms"] < 0.95 * quarter["passive"]["tyre_load_ratio_rms"]


def test_continuous_laws_chatter_less_than_their_on_off_forms(default_road):
    for family in ("skyhook", "groundhook", "balance"):
        assert default_road[f"{family}_continuous"]["heave_jerk_rms"] < default_road[f"{family}_on_off"]["heave_jerk_rms"], family


def test_every_law_runs_finite_and_the_lqr_is_competitive(default_road):
    for law, m in default_road.items():
        assert all(np.isfinite(v) for v in m.values()), law
    best_thesis = max(default_road[law]["mean_reward"] for law in baselines.THESIS_NAMES)
    assert default_road["clipped_lqr"]["mean_reward"] > best_thesis
