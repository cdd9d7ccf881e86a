"""The clipped LQG: its design model, its road-noise intensity, its filter and its policy state."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import suspension_gym
from suspension_gym import HALF_CAR_ID, QUARTER_CAR_ID, _core, baselines, benchmark


def test_registered_as_a_sensor_law_beyond_the_thesis():
    law = baselines.REGISTRY["clipped_lqg"]
    assert (law["needs"], law["family"], law["designed"]) == ("sensors", "beyond_thesis", True)
    assert "clipped_lqg" in baselines.NAMES and baselines.required_env_kwargs("clipped_lqg") == {}
    assert baselines.law_gains("clipped_lqg", "quarter") == (
        "force_weight",
        "weight_heave",
        "weight_tyre",
        "weight_travel",
        "process_noise_scale",
    )


@pytest.mark.parametrize("model", ["half", "quarter"])
def test_sensor_model_is_the_env_observation_and_its_equilibrium_is_static(model):
    m = _core.sensor_model(model)
    a, g, c, d, h, e = (m[k] for k in "agcdhe")
    np.testing.assert_allclose(a @ e + g, 0.0, atol=1e-6)
    np.testing.assert_allclose(c @ e, 0.0, atol=1e-9)
    assert not h.any()
    # The same rows as the observation's sensor entries, read off a moment of a real episode.
    env_id = HALF_CAR_ID if model == "half" else QUARTER_CAR_ID
    env = gym.make(env_id, observation_mode="full", tire_liftoff=False, road_class="D")
    names = env.unwrapped.observation_names
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(30):
        obs, *_ = env.step(rng.uniform(env.action_space.low, env.action_space.high).astype(np.float32))
    state_names = env.unwrapped.state_names
    x = np.array([obs[names.index(n)] for n in state_names], dtype=float)
    p = env.unwrapped.params
    corners = [s for s in ("_front", "_rear", "") if f"damping{s}" in names]
    damping = np.array([p[f"c_min{s}"] + obs[names.index(f"damping{s}")] * (p[f"c_max{s}"] - p[f"c_min{s}"]) for s in corners])
    x2 = x[[state_names.index(n) for n in state_names if n.startswith("x2") and not n.endswith("_dot")]]
    road = x2 - np.array([obs[names.index(f"tire_deflection{s}")] for s in corners])
    stroke_velocity = np.array([obs[names.index(f"stroke_velocity{s}")] for s in corners])
    y = c @ x + d @ (damping * stroke_velocity) + h @ road
    measured = np.array([obs[names.index(n)] for n in m["sensor_names"]])
    np.testing.assert_allclose(y, measured, rtol=1e-4, atol=1e-5)


def test_road_velocity_is_white_with_the_derived_intensity():
    # q = 2 pi^2 Gd(n0) n0^2 V: the one-sided PSD of dz/dt is 2 q, flat, on the env's own roads.
    from scipy.signal import welch

    speed_kmh, dx = 60.0, 0.05
    v = speed_kmh / 3.6
    z = suspension_gym.roads.iso8608(road_class="C", length=4000.0, dx=dx, seed=5)
    velocity = np.diff(z) / (dx / v)
    f, psd = welch(velocity, fs=v / dx, nperseg=4096)
    band = (f > 1.0) & (f < 40.0)  # inside the synthesised band (0.011-2.83 cycles/m: 0.2-47 Hz)
    q = baselines.road_velocity_intensity(_core.class_gd_n0("C"), speed_kmh)
    assert abs(np.mean(psd[band]) / (2 * q) - 1) < 0.1
    # Flat: the octave means agree within sampling scatter (the finite difference's own roll-off
    # is 3 % at 40 Hz).
    octaves = [np.mean(psd[(f > lo) & (f < 2 * lo)]) for lo in (1.25, 2.5, 5.0, 10.0, 20.0)]
    assert max(octaves) / min(octaves) < 1.25
    with pytest.raises(ValueError, match="speed_kmh"):
        baselines.road_velocity_intensity(1e-4, 0.0)


def test_design_road_follows_the_env_keywords():
    def make(**kw):
        return gym.make(HALF_CAR_ID, **kw)

    c = _core.class_gd_n0("C")
    assert baselines.design_road(make()) == {"gd_n0": c, "speed_kmh": 60.0}
    assert baselines.design_road(make(road_class="A", speed_kmh=100)) == {"gd_n0": c / 16, "speed_kmh": 100.0}
    assert baselines.design_road(make(thesis_k=3))["gd_n0"] == pytest.approx(32e-6)
    mixed = baselines.design_road(make(road_class_choices=["A", "D"], speed_kmh_range=(40, 100)))
    assert mixed["gd_n0"] == pytest.approx((c / 16 + 4 * c) / 2) and mixed["speed_kmh"] == 70.0
    venv = gym.make_vec(HALF_CAR_ID, num_envs=2, vectorization_mode="vector_entry_point", gd_n0=1e-4)
    assert baselines.design_road(venv)["gd_n0"] == 1e-4
    # A rougher or faster road: a filter that trusts the model less (a larger gain).
    slow = baselines.lqg_filter_gain("half", gd_n0=c / 16, speed_kmh=40)
    fast = baselines.lqg_filter_gain("half", gd_n0=c * 4, speed_kmh=100)
    assert slow.shape == (8, 10) and np.abs(fast).sum() > np.abs(slow).sum()
    with pytest.raises(ValueError, match="process_noise_scale"):
        baselines.lqg_filter_gain("half", process_noise_scale=0.0)


def deviation(obs, names, state_names, e_matrix):
    """The true deviation from equilibrium e = x - E r, from a full observation."""
    x = np.array([obs[names.index(n)] for n in state_names], dtype=float)
    corners = [s for s in ("_front", "_rear", "") if f"tire_deflection{s}" in names]
    x2 = x[[i for i, n in enumerate(state_names) if n.startswith("x2") and not n.endswith("_dot")]]
    road = x2 - np.array([obs[names.index(f"tire_deflection{s}")] for s in corners])
    return x - e_matrix @ road


@pytest.mark.parametrize("damper", [{}, {"damper_model": "asymmetric"}])
def test_the_filter_tracks_the_state_from_the_sensors(damper):
    # The linear model (no lift-off) on the default road, from the true initial state (the
    # engine starts at rest on the road, the filter's prior): the estimate follows the
    # deviation from equilibrium, which a full observation gives for the comparison. With the
    # asymmetric damper the filter predicts with it (as well as with the linear one).
    env = gym.make(HALF_CAR_ID, observation_mode="full", tire_liftoff=False, **damper)
    names, state_names = env.unwrapped.observation_names, env.unwrapped.state_names
    pi = baselines.make("clipped_lqg", env)
    e_matrix = _core.sensor_model("half")["e"]
    obs, _ = env.reset(seed=11)
    truth, estimate = [], []
    for _ in range(600):
        action, state = pi.predict(obs)
        truth.append(deviation(obs, names, state_names, e_matrix))
        estimate.append(state[0])
        obs, *_ = env.step(action)
    truth, estimate = np.array(truth), np.array(estimate)
    np.testing.assert_array_equal(estimate[0], 0.0)
    error_rms = np.sqrt(np.mean((estimate - truth) ** 2, axis=0))
    rms = np.sqrt(np.mean(truth**2, axis=0))
    # Measured (seed 11, 6 s), error RMS over the component's RMS: wheel velocities 0.4-0.8 %
    # (measured by sensors), body heave and pitch rates 5 and 10 % (the filter weighs the
    # sensors as if noisy, SENSOR_NOISE), heave and pitch 11 and 16 %, the wheel displacements
    # (the tyre deflections, which no sensor reads) 23 and 27 %; the estimate follows the truth
    # closely (correlation > 0.96 for every component).
    wheels = [state_names.index(n) for n in ("x2f_dot", "x2r_dot")]
    assert np.all(error_rms[wheels] < 0.02 * rms[wheels]), error_rms / rms
    assert np.all(error_rms < 0.35 * rms), error_rms / rms
    for k in range(len(state_names)):
        assert np.corrcoef(estimate[:, k], truth[:, k])[0, 1] > 0.95, state_names[k]


def test_it_reads_only_the_sensor_entries():
    full = gym.make(HALF_CAR_ID, observation_mode="full")
    sensors = gym.make(HALF_CAR_ID)
    names = full.unwrapped.observation_names
    pi_full, pi_sensors = baselines.make("clipped_lqg", full), baselines.make("clipped_lqg", sensors)
    obs, _ = full.reset(seed=2)
    keep = [names.index(n) for n in sensors.unwrapped.observation_names]
    state_entries = [i for i in range(len(names)) if i not in keep]
    rng = np.random.default_rng(1)
    for _ in range(40):
        scrambled = obs.copy()
        scrambled[state_entries] = rng.normal(size=len(state_entries))
        a, _ = pi_full.predict(scrambled)
        b, _ = pi_sensors.predict(obs[keep])
        np.testing.assert_array_equal(a, b)
        obs, *_ = full.step(a)


def rollout_observations(num_envs=4, steps=60, seed=7):
    venv = gym.make_vec(HALF_CAR_ID, num_envs=num_envs, vectorization_mode="vector_entry_point", road_class="D")
    pi = baselines.make("clipped_lqg", venv)
    obs, _ = venv.reset(seed=seed)
    history, actions = [], []
    for _ in range(steps):
        a, _ = pi.predict(obs)
        history.append(obs)
        actions.append(a)
        obs, *_ = venv.step(a)
    return venv, np.array(history), np.array(actions)


def test_a_batch_of_rows_equals_one_policy_per_row():
    venv, history, actions = rollout_observations()
    for row in range(history.shape[1]):
        single = baselines.make("clipped_lqg", venv)
        for t in range(history.shape[0]):
            a, state = single.predict(history[t, row])
            np.testing.assert_array_equal(a, actions[t, row])
        assert state.shape == (1, 8)


def test_episode_start_restarts_the_flagged_rows_and_a_new_batch_restarts_all():
    venv, history, _ = rollout_observations()
    pi = baselines.make("clipped_lqg", venv)
    for t in range(30):
        pi.predict(history[t])
    fresh = baselines.make("clipped_lqg", venv)
    first, fresh_state = fresh.predict(history[30])
    cont = baselines.make("clipped_lqg", venv)
    for t in range(31):
        expected, expected_state = cont.predict(history[t])
    a, state = pi.predict(history[30], episode_start=np.array([False, True, False, True]))
    np.testing.assert_array_equal(a[[1, 3]], first[[1, 3]])
    np.testing.assert_array_equal(state[[1, 3]], fresh_state[[1, 3]])
    np.testing.assert_array_equal(a[[0, 2]], expected[[0, 2]])
    np.testing.assert_array_equal(state[[0, 2]], expected_state[[0, 2]])
    # One flag for all rows.
    b, _ = pi.predict(history[30], episode_start=True)
    np.testing.assert_array_equal(b, first)
    # Two rows now: both start afresh.
    c, _ = pi.predict(history[30][:2])
    np.testing.assert_array_equal(c, first[:2])
    # reset() forgets everything.
    pi.reset()
    d, _ = pi.predict(history[30])
    np.testing.assert_array_equal(d, first)
    with pytest.raises(ValueError, match="episode_start"):
        pi.predict(history[31], episode_start=[True, False])


def test_an_autoreset_restarts_the_filter_without_a_flag():
    # NEXT_STEP autoreset: the step after an episode's last returns the next episode's first
    # observation (at rest on the road: velocities zero, dampers at c_min, strokes and
    # accelerations zero to rounding), which restarts the row by itself.
    venv = gym.make_vec(HALF_CAR_ID, num_envs=3, vectorization_mode="vector_entry_point", max_episode_steps=15)
    pi = baselines.make("clipped_lqg", venv)
    obs, _ = venv.reset(seed=4)
    after = None
    for t in range(40):
        if t == 16:
            names = venv.unwrapped.observation_names
            at_rest = [i for i, n in enumerate(names) if "velocity" in n or n.startswith("damping")]
            np.testing.assert_array_equal(obs[:, at_rest], 0.0)  # the new episodes' first observations
            np.testing.assert_allclose(obs, 0.0, atol=1e-12)
            after = baselines.make("clipped_lqg", venv)
        a, state = pi.predict(obs)
        if after is not None:
            b, fresh = after.predict(obs)
            np.testing.assert_array_equal(a, b)
            np.testing.assert_array_equal(state, fresh)
        obs, *_ = venv.step(a)
    assert after is not None


def test_a_returned_state_continues_as_stable_baselines3_passes_it():
    venv, history, actions = rollout_observations(steps=20)
    pi = baselines.make("clipped_lqg", venv)
    state, starts, states = None, np.ones(4, dtype=bool), []
    for t in range(20):
        a, state = pi.predict(history[t], state=state, episode_start=starts)
        starts = np.zeros(4, dtype=bool)
        states.append(state)
        np.testing.assert_array_equal(a, actions[t])
    # Another policy handed the state of step 9 continues from there as the first one did.
    other = baselines.make("clipped_lqg", venv)
    a, _ = other.predict(history[10], state=states[9])
    np.testing.assert_array_equal(a, actions[10])
    with pytest.raises(ValueError, match="state"):
        pi.predict(history[0], state=np.zeros((4, 7)))


def test_it_beats_passive_and_is_close_to_the_full_state_lqr_on_the_default_road():
    # Default road (class C, 60 km/h), seeds 0-4, 10 s, measured: half car passive -1007.0 per
    # episode, clipped_lqr -882.8, clipped_lqg -882.0; quarter car -856.1, -759.1, -759.6 (the
    # sensors give all but the tyre deflections, which the filter estimates well enough).
    for env_id in (HALF_CAR_ID, QUARTER_CAR_ID):
        result = {
            name: benchmark.evaluate(name, env_id, {}, range(5))["return"].mean()
            for name in ("passive", "clipped_lqr", "clipped_lqg")
        }
        assert result["clipped_lqg"] > 0.95 * result["passive"], result
        assert result["clipped_lqg"] > 1.02 * result["clipped_lqr"], result


def test_with_a_delay_it_predicts_over_it_and_on_the_mr_damper_it_runs():
    # The state the late measurement shows, predicted over the delay (the engine's estimate of
    # the past is the filter's; see the Rust test for exactness): on class C at 60 km/h with
    # 20 ms delay, the LQG that knows the delay against the same design built for none, on the
    # same episodes. Measured (seeds 20000000-20000007, tuned gains): -934.4 against -1076.9,
    # passive -936.6; the MR damper (x 0.5) with the delay: -929.8, passive -971.4.
    seeds = range(20_000_000, 20_000_008)
    delayed = {"road_class": "C", "speed_kmh": 60.0, "observation_delay": 2}

    def mean_return(build_kwargs, env_kwargs, name="clipped_lqg"):
        pi = baselines.make(name, gym.make(HALF_CAR_ID, **build_kwargs), gains="tuned")
        return benchmark.evaluate(pi, HALF_CAR_ID, env_kwargs, seeds)["return"].mean()

    aware = mean_return(delayed, delayed)
    unaware = mean_return({"road_class": "C", "speed_kmh": 60.0}, delayed)
    passive = mean_return(delayed, delayed, "passive")
    assert aware > unaware + 0.1 * abs(unaware), (aware, unaware)
    mr = {**delayed, "damper_model": "mr", "mr_force_scale": 0.5}
    on_mr, passive_on_mr = mean_return(mr, mr), mean_return(mr, mr, "passive")
    assert on_mr > passive_on_mr + 0.02 * abs(passive_on_mr), (on_mr, passive_on_mr)
    # The figures docs/baselines.md states.
    stated = [round(v, 1) for v in (aware, unaware, passive, on_mr, passive_on_mr)]
    assert stated == [-934.4, -1076.9, -936.6, -929.8, -971.4], stated


@pytest.mark.parametrize("road_class", ["A", "D"])
def test_the_fixed_gain_keeps_the_error_stable_at_every_damping(road_class):
    # Error dynamics of the filter at a damping c held: (I - L C) Phi(c), Phi(c) = expm(A(c) dt).
    from scipy.linalg import expm

    m = _core.sensor_model("half")
    a, b, c, d = m["a"], m["b"], m["c"], m["d"]
    names = m["sensor_names"]
    stroke_velocity = c[[i for i, n in enumerate(names) if n.startswith("stroke_velocity")]]
    gain = baselines.lqg_filter_gain("half", gd_n0=_core.class_gd_n0(road_class), speed_kmh=100.0)
    p = suspension_gym.vehicle_params("half")
    worst = 0.0
    for cf in np.linspace(p["c_min_front"], p["c_max_front"], 5):
        for cr in np.linspace(p["c_min_rear"], p["c_max_rear"], 5):
            damping = np.diag([cf, cr])
            phi = expm((a + b @ damping @ stroke_velocity) * 0.01)
            h = c + d @ damping @ stroke_velocity
            worst = max(worst, np.abs(np.linalg.eigvals((np.eye(8) - gain @ h) @ phi)).max())
    assert worst < 0.99, worst  # measured 0.94 (the undamped design's own is 0.93)


def test_design_overrides_and_errors():
    env = gym.make(HALF_CAR_ID)
    pi = baselines.make("clipped_lqg", env, gd_n0=1e-3, speed_kmh=90.0, process_noise_scale=2.0, weight_tyre=10.0)
    assert pi.design_road == {"gd_n0": 1e-3, "speed_kmh": 90.0}
    assert pi.gain.shape == (2, 8) and pi.filter_gain.shape == (8, 10)
    with pytest.raises(ValueError, match="alpha"):
        baselines.make("clipped_lqg", env, alpha=0.5)
    with pytest.raises(ValueError, match="measurement_noise_scale"):
        baselines.make("clipped_lqg", env, measurement_noise_scale=-1.0)
    with pytest.raises(ValueError, match="filter_gain"):
        _core.Policy("clipped_lqg", baselines.env_facts(env), None, [0.0] * 16, [0.0] * 79)
    with pytest.raises(ValueError, match="filter_gain"):
        _core.Policy("passive", baselines.env_facts(env), None, None, [0.0] * 80)
