"""Robustness: random valid and invalid configurations, hostile actions and inputs, extreme
roads, long runs, determinism across threads, processes and pickling."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import suspension_gym
from suspension_gym import HALF_CAR_ID, QUARTER_CAR_ID, _core, baselines

CLASSES = list("ABCDEFGH")


@st.composite
def valid_config(draw):
    """A random physically valid configuration, wide ranges."""
    env_id = draw(st.sampled_from([HALF_CAR_ID, QUARTER_CAR_ID]))
    model = "half" if env_id == HALF_CAR_ID else "quarter"
    base = suspension_gym.vehicle_params(model)
    params = {}
    for name, value in base.items():
        if name.startswith(("c_min", "c_max")):
            continue
        params[name] = value * draw(st.floats(0.3, 3.0))
    for suffix in ("_front", "_rear") if model == "half" else ("",):
        c_min = draw(st.floats(0.0, 2000.0))
        params["c_min" + suffix] = c_min
        params["c_max" + suffix] = c_min + draw(st.floats(0.0, 6000.0))
    physics_dt = draw(st.sampled_from([2e-4, 5e-4, 1e-3]))
    substeps = draw(st.sampled_from([1, 2, 5, 10, 20]))
    kwargs = dict(
        params=params,
        road_class=draw(st.sampled_from(CLASSES)),
        speed_kmh=draw(st.floats(5.0, 200.0)),
        physics_dt=physics_dt,
        control_dt=physics_dt * substeps,
        episode_duration=physics_dt * substeps * draw(st.integers(5, 40)),
        damper_tau=draw(st.sampled_from([0.0, 0.0015, 0.008, 0.02])),
        tire_liftoff=draw(st.booleans()),
        travel_limit=draw(st.floats(0.02, 0.3)),
        bump_stop_stiffness=draw(st.sampled_from([0.0, 1e5, 1e6])),
        normalize_actions=draw(st.booleans()),
        observation_mode=draw(st.sampled_from(["sensors", "full"])),
    )
    return env_id, kwargs


hostile_action = st.one_of(
    st.floats(-1e9, 1e9),
    st.floats(-5.0, 5.0),
    st.just(0.0),
    st.just(-0.0),
    st.just(1e30),
    st.just(-1e30),
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(config=valid_config(), data=st.data())
def test_random_valid_configurations_stay_finite_and_dissipative(config, data):
    env_id, kwargs = config
    try:
        env = gym.make(env_id, **kwargs)
    except ValueError as e:
        # The only configuration a valid parameter set may still fail on: a physics step
        # beyond RK4's stability limit for those parameters, reported as such.
        assert "physics_dt" in str(e) and "largest stable step" in str(e), e
        return
    u = env.unwrapped
    u.set_trace(True)
    obs, _ = env.reset(seed=data.draw(st.integers(0, 2**32)))
    n = env.action_space.shape[0]
    for _ in range(data.draw(st.integers(1, 30))):
        action = np.array([data.draw(hostile_action) for _ in range(n)], dtype=np.float64)
        obs, reward, terminated, truncated, info = env.step(action)
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        assert not terminated
        if truncated:
            assert all(np.isfinite(v) for v in info.values())
            obs, _ = env.reset()
    trace = u.take_trace()
    suffixes = ("_front", "_rear") if n == 2 else ("",)
    c_min = np.array([u.params["c_min" + s] for s in suffixes])
    c_max = np.array([u.params["c_max" + s] for s in suffixes])
    damping = trace["damping"]
    # The damping held is always within the damper's range, so the damper force never does
    # positive work on the car: F * v = c * v^2 >= 0.
    assert np.all(damping >= c_min - 1e-9) and np.all(damping <= c_max + 1e-9)
    assert np.all(damping * trace["stroke_velocity"] ** 2 >= 0)
    assert np.all(np.isfinite(trace["heave_acc"])) and np.all(np.isfinite(trace["wheel_acc"]))


invalid_kwargs = st.one_of(
    st.fixed_dictionaries({"speed_kmh": st.one_of(st.floats(max_value=0.0), st.just(float("nan")), st.just(float("inf")))}),
    st.fixed_dictionaries({"physics_dt": st.one_of(st.floats(max_value=0.0), st.just(float("nan")), st.floats(0.5, 1e6))}),
    st.fixed_dictionaries({"control_dt": st.floats(max_value=0.0)}),
    st.fixed_dictionaries({"road_class": st.text().filter(lambda s: s.strip().upper() not in CLASSES)}),
    st.fixed_dictionaries({"params": st.fixed_dictionaries({"sprung_mass": st.floats(max_value=0.0)})}),
    st.fixed_dictionaries(
        {"params": st.fixed_dictionaries({"tire_stiffness_front": st.one_of(st.floats(max_value=0.0), st.just(float("nan")))})}
    ),
    st.fixed_dictionaries({"params": st.fixed_dictionaries({"c_min_front": st.floats(3000.0, 1e9)})}),
    st.fixed_dictionaries(
        {
            "params": st.dictionaries(
                st.text(min_size=1).filter(lambda s: s not in suspension_gym.vehicle_params("half")),
                st.floats(),
                min_size=1,
                max_size=2,
            )
        }
    ),
    st.fixed_dictionaries({"damper_tau": st.one_of(st.floats(max_value=-1e-12), st.just(float("inf")))}),
    st.fixed_dictionaries({"travel_limit": st.floats(max_value=0.0)}),
    st.fixed_dictionaries({"bump_stop_stiffness": st.floats(max_value=-1e-9)}),
    st.fixed_dictionaries({"episode_duration": st.floats(max_value=0.0)}),
    st.fixed_dictionaries({"reward_weights": st.fixed_dictionaries({"heave": st.floats(max_value=-1e-12)})}),
    st.fixed_dictionaries({"speed_kmh_range": st.tuples(st.floats(100, 200), st.floats(0.0, 99.0))}),
    st.fixed_dictionaries({"road": st.text().filter(lambda s: s not in ("iso8608", "bump", "flat"))}),
    st.fixed_dictionaries({"observation_mode": st.text().filter(lambda s: s not in ("sensors", "full"))}),
    st.fixed_dictionaries({"normalize_actions": st.one_of(st.integers(), st.text(), st.floats())}),
    st.dictionaries(
        st.text(min_size=1).filter(lambda s: s.isidentifier() and s not in ("render_mode",)),
        st.integers(),
        min_size=1,
        max_size=1,
    ).filter(lambda d: next(iter(d)) not in _KNOWN),
)
_KNOWN = {name for name, _, _ in _core.env_keywords("vector")}


@settings(max_examples=200, deadline=None)
@given(kwargs=invalid_kwargs)
def test_random_invalid_configurations_raise_value_error(kwargs):
    with pytest.raises(ValueError):
        _core.VectorEngine("half", 1, 0, num_threads=1, **kwargs)


def test_a_too_large_physics_step_names_the_largest_stable_one():
    with pytest.raises(ValueError, match=r"physics_dt.*largest stable step"):
        gym.make(HALF_CAR_ID, physics_dt=0.05, control_dt=0.05)
    # Stiffer tyres lower the limit.
    with pytest.raises(ValueError, match="physics_dt"):
        gym.make(HALF_CAR_ID, physics_dt=0.01, control_dt=0.01, params={"tire_stiffness_front": 1e7, "tire_stiffness_rear": 1e7})
    gym.make(HALF_CAR_ID, physics_dt=0.005, control_dt=0.01)


@pytest.mark.parametrize("policy", ["skyhook_on_off", "groundhook_on_off", "balance_on_off", "random"])
def test_class_h_at_150_kmh_for_60_s(policy):
    env = gym.make(
        HALF_CAR_ID, road_class="H", speed_kmh=150.0, episode_duration=60.0, travel_limit=0.08, bump_stop_stiffness=2e5
    )
    obs, _ = env.reset(seed=1)
    rng = np.random.default_rng(0)
    pi = None if policy == "random" else baselines.make(policy, env)
    while True:
        action = rng.uniform(-1e4, 1e4, 2).astype(np.float32) if pi is None else pi.predict(obs)[0]
        obs, reward, terminated, truncated, info = env.step(action)
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        if terminated or truncated:
            break
    assert truncated and not terminated
    assert info["episode_length"] == 6000
    # Such a road lifts the wheels off and hits the bump stops, and the metrics count it.
    assert info["liftoff_fraction"] > 0.0
    assert info["overtravel_fraction"] > 0.0
    assert all(np.isfinite(v) for v in info.values())


def test_a_million_steps_of_the_vector_env_stay_finite_without_leaking():
    from benches.soak import long_run

    report = long_run(total_steps=1_000_000, num_envs=1024, num_threads=2)
    assert report["non_finite"] == 0
    # Memory flat: the peak after the run is within a few MB of the peak after warm-up.
    assert report["rss_end_mb"] - report["rss_start_mb"] < 20.0


@pytest.mark.parametrize("threads", [1, 2, 4])
def test_results_identical_for_any_thread_count(threads):
    def run(t):
        venv = gym.make_vec(
            HALF_CAR_ID,
            num_envs=37,
            vectorization_mode="vector_entry_point",
            num_threads=t,
            episode_duration=0.3,
            road_class_choices=["B", "E"],
            speed_kmh_range=(20, 180),
        )
        obs, _ = venv.reset(seed=5)
        out = [obs]
        rng = np.random.default_rng(1)
        for _ in range(70):
            obs, r, te, tr, _ = venv.step(rng.uniform(0, 4000, (37, 2)).astype(np.float32))
            out += [obs, r, te, tr]
        return out

    for a, b in zip(run(1), run(threads)):
        np.testing.assert_array_equal(a, b)


def test_two_processes_produce_the_same_benchmark_table(tmp_path):
    outputs = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        subprocess.run(
            [sys.executable, "-m", "suspension_gym.benchmark", "--quick", "--no-agent", "--no-plots", "--out", str(out)],
            check=True,
            capture_output=True,
        )
        outputs.append((out / "summary.csv").read_text())
    assert outputs[0] == outputs[1]


# Fuzzing the bindings' input parsing ---------------------------------------------------------

weird = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=5),
    st.binary(max_size=5),
    st.lists(st.floats(), max_size=4),
    st.dictionaries(st.text(max_size=3), st.floats(), max_size=2),
    st.just(object()),
    st.just(np.zeros((2, 3))),
    st.just(np.array(["a", "b"])),
    st.just(1 + 2j),
    st.just(np.float16(3.0)),
    st.just(np.int8(7)),
)


@settings(max_examples=300, deadline=None)
@given(key=st.sampled_from(sorted(_KNOWN) + ["num_threads", "bogus"]), value=weird)
def test_fuzzed_keyword_values_give_clean_errors(key, value):
    try:
        env = _core.SingleEngine("half", 0, **{key: value})
    except (ValueError, TypeError, OverflowError):
        return
    # Accepted: it must then work.
    obs = env.reset(0)
    assert np.all(np.isfinite(obs))


@settings(max_examples=300, deadline=None)
@given(action=weird)
def test_fuzzed_actions_give_clean_errors_and_change_nothing(action):
    env = gym.make(HALF_CAR_ID, disable_env_checker=True).unwrapped
    env.reset(seed=0)
    before = env.state.copy()
    try:
        env.step(action)
    except ValueError:
        np.testing.assert_array_equal(env.state, before)


def test_unusual_arrays_are_accepted_or_rejected_cleanly():
    venv = gym.make_vec(HALF_CAR_ID, num_envs=4, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    base = np.full((4, 2), 1500.0)
    for actions in (
        base.astype(np.float32),
        base.astype(np.float64),
        base.astype(np.int64),
        np.asfortranarray(base),
        np.full((4, 4), 1500.0)[:, ::2],
        base.astype(np.float32)[::-1],
        base.astype(object),
        base.tolist(),
    ):
        readonly = np.array(actions)
        if isinstance(actions, np.ndarray):
            readonly.setflags(write=False)
        for a in (actions, readonly):
            venv.step(a)
    for bad in (
        base[:3],
        base.T,
        base.reshape(8),
        np.full((4, 2), "x"),
        np.full((4, 2), np.nan),
        np.full((4, 2), None),
        np.full((4, 2), 1 + 2j),
    ):
        with pytest.raises(ValueError, match="action"):
            venv.step(bad)
    with pytest.raises(ValueError, match="num_envs"):
        gym.make_vec(HALF_CAR_ID, num_envs=10**12, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match="num_envs"):
        gym.make_vec(HALF_CAR_ID, num_envs=0, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match="seed"):
        venv.reset(seed=-1)
    with pytest.raises(ValueError, match="seed"):
        venv.reset(seed=[1, 2])
