"""The magnetorheological damper (``damper_model="mr"``): Spencer et al.'s (1997) modified Bouc-Wen
model. Its force in a whole-vehicle run equals the published equations integrated independently
here (scipy, on the run's own stroke), its action is the voltage, its hysteresis is state (pickling),
the laws reach it through the documented inverse (the passive law through one constant voltage), a
damper too strong for the physics step is refused, and what cannot model it refuses it by name.

The engine's own test (env-core, ``vehicle::mr_damper``) checks the scheme on Spencer et al.'s
2.5 Hz, 1.5 cm test at 0, 0.75, 1.5 and 2.25 V against a fine integration of the same equations.
"""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

import suspension_gym
from suspension_gym import FULL_CAR_ID, HALF_CAR_ID, QUARTER_CAR_ID, baselines
from suspension_gym.benchmark import bound

#: Spencer et al. (1997)'s identified parameters, SI (their N, cm, s, V values converted).
SPENCER = dict(
    c0a=2100.0, c0b=350.0, c1a=28300.0, c1b=295.0, k0=4690.0, k1=500.0,
    alpha_a=14000.0, alpha_b=69500.0, gamma=3.63e6, beta=3.63e6, A=301.0,
)  # fmt: skip
VOLTAGE_MAX = 2.25


def spencer_force(t, stroke, voltage, scale=1.0):
    """The published equations, F = c1 y' + k1 x with the Bouc-Wen z and the internal y, driven by
    the stroke x(t) (a cubic spline through the samples) at the voltage series u(t) held per
    sample, integrated by scipy's LSODA to 1e-9."""
    p = {k: v * (scale if k not in ("gamma", "beta", "A") else 1.0) for k, v in SPENCER.items()}
    x = CubicSpline(t, stroke)
    dx = x.derivative()
    dt = t[1] - t[0]

    def field(tt):
        # The voltage held over [t_k, t_k+1).
        u = voltage[min(int(np.floor(tt / dt + 1e-6)), len(voltage) - 1)]
        return p["c0a"] + p["c0b"] * u, p["c1a"] + p["c1b"] * u, p["alpha_a"] + p["alpha_b"] * u

    def rate(tt, state):
        y, z = state
        c0, c1, alpha = field(tt)
        dy = (alpha * z + c0 * dx(tt) + p["k0"] * (x(tt) - y)) / (c0 + c1)
        rel = dx(tt) - dy
        dz = -p["gamma"] * abs(rel) * z * abs(z) - p["beta"] * rel * z * z + p["A"] * rel
        return [dy, dz]

    sol = solve_ivp(rate, (t[0], t[-1]), [stroke[0], 0.0], t_eval=t, method="LSODA", rtol=1e-9, atol=1e-12, max_step=dt)
    forces = []
    for k, tt in enumerate(t):
        c0, c1, _ = field(tt)
        dy = rate(tt, sol.y[:, k])[0]
        forces.append(c1 * dy + p["k1"] * x(tt))
    return np.asarray(forces)


@pytest.mark.parametrize("model", ["quarter", "half"])
@pytest.mark.parametrize("controller, scale", [("skyhook_on_off", 1.0), ("passive", 0.4)])
def test_the_force_in_a_vehicle_run_is_the_published_models(model, controller, scale):
    run = suspension_gym.simulate(
        model=model, damper_model="mr", mr_force_scale=scale, controller=controller,
        road_class="D", speed_kmh=60, duration=0.5, dt=2e-4, damper_tau=0.0, seed=4,
    )  # fmt: skip
    t = np.asarray(run["t"])
    stroke = np.asarray(run["deflection"])
    force = np.asarray(run["damper_force"])
    viscous = np.asarray(run["damping"])
    for w in range(stroke.shape[1]):
        # The voltage held, recovered from the viscous coefficient c0 c1 / (c0 + c1) it gives
        # (increasing in the voltage; solved on a fine grid).
        grid = np.linspace(0.0, VOLTAGE_MAX, 22501)
        c0 = scale * (SPENCER["c0a"] + SPENCER["c0b"] * grid)
        c1 = scale * (SPENCER["c1a"] + SPENCER["c1b"] * grid)
        voltage = np.interp(viscous[:, w], c0 * c1 / (c0 + c1), grid)
        reference = spencer_force(t, stroke[:, w], voltage, scale)
        peak = np.abs(reference).max()
        # The engine holds the hysteretic states over each 0.2 ms step: within 0.02-0.06 % of
        # the peak here.
        assert np.abs(force[:, w] - reference).max() < 0.005 * peak, (w, peak)
        # A hysteretic force: not a function of the stroke velocity alone.
        assert np.abs(force[:, w] - viscous[:, w] * np.asarray(run["stroke_velocity"])[:, w]).max() > 0.05 * peak
        if controller == "skyhook_on_off":
            # The on-off law switches between (near) 0 V and a high voltage.
            assert voltage.min() < 0.01 and voltage.max() > 0.5


def test_the_action_is_the_voltage_and_the_observation_its_fraction():
    env = gym.make(HALF_CAR_ID, damper_model="mr", damper_tau=0.0)
    u = env.unwrapped
    assert u.damper_model == "mr" and u.mr_force_scale == 1.0 and u.facts.damper_tau == 0.0
    assert env.action_space.low.tolist() == [0.0, 0.0] and env.action_space.high.tolist() == [2.25, 2.25]
    np.testing.assert_array_equal(u.command_bounds[1], [2.25, 2.25])
    names = u.observation_names
    obs, _ = env.reset(seed=1)
    assert obs[names.index("damping_front")] == 0.0  # at rest at 0 V
    obs, *_ = env.step(np.array([0.9, 5.0], dtype=np.float32))  # the rear saturates
    assert obs[names.index("damping_front")] == pytest.approx(0.4)
    assert obs[names.index("damping_rear")] == 1.0
    normalised = gym.make(HALF_CAR_ID, damper_model="mr", normalize_actions=True)
    assert normalised.action_space.low.tolist() == [-1.0, -1.0]
    # Spencer et al.'s current driver is the default lag.
    assert gym.make(HALF_CAR_ID, damper_model="mr").unwrapped.facts.damper_tau == pytest.approx(1 / 190)
    assert gym.make(HALF_CAR_ID).unwrapped.facts.damper_tau == 0.0


@pytest.mark.parametrize("env_id", [QUARTER_CAR_ID, HALF_CAR_ID, FULL_CAR_ID])
def test_a_pickled_env_keeps_the_hysteresis(env_id):
    env = gym.make(env_id, damper_model="mr")
    env.reset(seed=5)
    rng = np.random.default_rng(0)
    actions = rng.uniform(0, 2.25, (80, env.action_space.shape[0])).astype(np.float32)
    for a in actions[:40]:
        env.step(a)
    twin = pickle.loads(pickle.dumps(env))
    for a in actions[40:]:
        one, two = env.step(a), twin.step(a)
        np.testing.assert_array_equal(one[0], two[0])
        assert one[1] == two[1]


def _post_yield(u, v, scale=1.0):
    """Spencer's force with z saturated and the springs neglected: c1/(c0+c1) (alpha z_s + c0 |v|)."""
    zs = np.sqrt(SPENCER["A"] / (SPENCER["gamma"] + SPENCER["beta"]))
    c0 = scale * (SPENCER["c0a"] + SPENCER["c0b"] * u)
    c1 = scale * (SPENCER["c1a"] + SPENCER["c1b"] * u)
    alpha = scale * (SPENCER["alpha_a"] + SPENCER["alpha_b"] * u)
    return c1 / (c0 + c1) * (alpha * zs + c0 * abs(v))


def _inverse(c, v, scale=1.0):
    """The voltage whose post-yield force is c |v|, clamped to [0, 2.25] V (by bisection)."""
    from scipy.optimize import brentq

    wanted = c * abs(v)
    if wanted <= _post_yield(0.0, v, scale):
        return 0.0
    if wanted >= _post_yield(VOLTAGE_MAX, v, scale):
        return VOLTAGE_MAX
    return brentq(lambda u: _post_yield(u, v, scale) - wanted, 0.0, VOLTAGE_MAX, xtol=1e-12)


def test_the_passive_law_holds_one_voltage():
    """A passive MR damper is one at a constant voltage: the passive law commands the voltage of its
    coefficient at 0.5 m/s, whatever it measures (the inverse at each measured velocity would be a
    semi-active law)."""
    env = gym.make(HALF_CAR_ID, damper_model="mr", mr_force_scale=0.5)
    names = env.unwrapped.observation_names
    policy = baselines.make("passive", env)
    c_sky = baselines.thesis_gains("passive", env)
    expected = [_inverse(c_sky["c_sky_front"], 0.5, 0.5), _inverse(c_sky["c_sky_rear"], 0.5, 0.5)]
    rng = np.random.default_rng(0)
    for _ in range(5):
        obs = rng.normal(0.0, 0.3, len(names)).astype(np.float32)
        np.testing.assert_allclose(policy(obs), expected, rtol=1e-5)
    run = suspension_gym.simulate(damper_model="mr", mr_force_scale=0.5, controller="passive", road_class="D", duration=0.5)
    viscous = np.asarray(run["damping"])
    assert np.all(viscous[10:] == viscous[-1])  # one voltage, after the driver's lag settles


@pytest.mark.parametrize("normalize", [False, True])
def test_a_law_commands_the_voltage_of_its_coefficient(normalize):
    env = gym.make(HALF_CAR_ID, damper_model="mr", mr_force_scale=0.3, normalize_actions=normalize)
    names = env.unwrapped.observation_names
    policy = baselines.make("skyhook_on_off", env)
    c_on = baselines.thesis_gains("skyhook_on_off", env)["c_on_front"]
    obs = np.zeros(len(names), dtype=np.float32)
    obs[names.index("body_velocity_front")] = 0.2
    obs[names.index("stroke_velocity_front")] = 0.1  # on: the law wants c_on
    obs[names.index("body_velocity_rear")] = 0.2
    obs[names.index("stroke_velocity_rear")] = -0.5  # off: the law wants c_min
    action = policy(obs)
    params = env.unwrapped.params
    expected = [_inverse(c_on, 0.1, 0.3), _inverse(params["c_min_rear"], -0.5, 0.3)]
    if normalize:
        expected = [2 * e / VOLTAGE_MAX - 1 for e in expected]
    np.testing.assert_allclose(action, expected, rtol=1e-5, atol=1e-6)
    assert 0.0 < _inverse(c_on, 0.1, 0.3) < VOLTAGE_MAX  # within the range, not clamped


@pytest.mark.parametrize("env_id", [QUARTER_CAR_ID, HALF_CAR_ID, FULL_CAR_ID])
def test_every_law_runs_on_the_mr_damper(env_id):
    mr = dict(damper_model="mr", mr_force_scale=0.5)
    venv = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", **mr)
    assert venv.get_attr("damper_model") == ("mr",) * 3
    returns = {}
    for name in baselines.NAMES:
        if name == "clipped_lqg":
            continue
        full = bool(baselines.required_env_kwargs(name))
        env = venv
        if full:
            env = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", observation_mode="full", **mr)
        policy = baselines.make(name, env)
        obs, _ = env.reset(seed=0)
        total = np.zeros(3)
        commanded = []
        for _ in range(100):
            actions = policy.predict(obs)[0]
            commanded.append(actions)
            obs, reward, *_ = env.step(actions)
            total += reward
        assert np.all(np.isfinite(total)), name
        commanded = np.asarray(commanded)
        assert np.all((commanded >= 0.0) & (commanded <= VOLTAGE_MAX)), name
        if name == "passive":
            # One voltage per damper, whatever happens.
            assert np.all(commanded == commanded[0]), name
        elif name in ("skyhook_on_off", "groundhook_on_off", "clipped_lqr"):
            # A semi-active law varies the voltage.
            assert np.ptp(commanded, axis=0).max() > 0.1, name
        returns[name] = total.sum()
    # The laws command different voltages, so the runs differ.
    assert len(set(returns.values())) > len(returns) // 2


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"mr_force_scale": 0.5}, 'mr_force_scale.*damper_model="mr"'),
        ({"damper_model": "mr", "mr_force_scale": 0.0}, "mr_force_scale.*> 0"),
        ({"damper_model": "mr", "compression_ratio": 0.5}, "compression_ratio.*asymmetric"),
    ],
)
def test_bad_mr_settings_are_refused_by_name(kwargs, name):
    with pytest.raises(ValueError, match=name):
        gym.make(HALF_CAR_ID, **kwargs)
    with pytest.raises(ValueError, match=name):
        suspension_gym.simulate(**kwargs)


def test_the_clairvoyant_episode_is_the_envs_through_the_hysteresis():
    """The bound's episode on the realistic track's damper and drawn cars: its return is the
    env's for the same voltages, and its gradient the central differences' at steps of 1e-4 V
    (larger ones straddle the hysteresis' switches between loading and unloading)."""
    kwargs = {
        "damper_model": "mr",
        "mr_force_scale": 0.5,
        "param_ranges": {"payload": (0.0, 150.0), "payload_position": (0.0, 1.2)},
        "episode_duration": 0.5,
        "road_class": "A",
        "speed_kmh": 40.0,
    }
    episode = bound.make_episode(HALF_CAR_ID, kwargs, 4)
    low, high = episode.bounds()
    np.testing.assert_array_equal(high, 2.25)
    x = (low + (0.2 + 0.6 * np.random.default_rng(0).random(low.shape)) * (high - low)).astype(np.float32)
    env = gym.make(HALF_CAR_ID, **kwargs)
    env.reset(seed=4)
    total = sum(env.step(a)[1] for a in x)
    x = x.astype(np.float64)
    assert abs(total - episode.episode_return(x)) <= 1e-9 * abs(total)
    value, gradient = episode.return_and_gradient(x)
    assert value == episode.episode_return(x)
    d = np.random.default_rng(1).normal(size=x.shape)
    h = 1e-4
    fd = (episode.episode_return(x + h * d) - episode.episode_return(x - h * d)) / (2 * h)
    assert abs(fd - float(np.sum(gradient * d))) < 1e-6 * abs(fd)


@pytest.mark.parametrize("env_id", [QUARTER_CAR_ID, HALF_CAR_ID])
def test_a_damper_too_strong_for_the_step_is_refused_and_a_sized_one_converges(env_id):
    """Before yield the MR damper acts with about c0 + c1, which the integrator sees a step late
    (its hysteresis is held over each step): the stability check counts it, so a strong damper
    asks for a smaller physics step, by name. Within the check, 1 ms gives the 0.1 ms result."""
    with pytest.raises(ValueError, match="physics_dt.*too large"):
        gym.make(env_id, damper_model="mr", mr_force_scale=10.0)
    gym.make(env_id, damper_model="mr", mr_force_scale=10.0, physics_dt=2e-4)

    def episode_return(physics_dt):
        env = gym.make(env_id, damper_model="mr", mr_force_scale=2.0, physics_dt=physics_dt, road_class="D")
        env.reset(seed=1)
        high = env.action_space.high
        return sum(env.step(high)[1] for _ in range(300))

    coarse, fine = episode_return(1e-3), episode_return(1e-4)
    assert abs(coarse - fine) < 0.005 * abs(fine)
