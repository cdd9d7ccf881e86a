"""Per-episode vehicle randomisation (``param_ranges``), as a user reaches it: ``gymnasium.make``
and ``gymnasium.make_vec``, the reset info, the episode values, and the physics of the drawn
vehicle checked against an independent model of the thesis' equations."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import suspension_gym  # noqa: F401  (registers the environments)

QUARTER = "suspension_gym/SemiActiveQuarterCar-v0"
HALF = "suspension_gym/SemiActiveHalfCar-v0"
FULL = "suspension_gym/SemiActiveFullCar-v0"
RANGES = {
    "payload": (0.0, 150.0),
    "payload_position": (-0.2, 0.8),
    "spring_stiffness": (0.9, 1.1),
    "tire_stiffness": (0.9, 1.1),
    "unsprung_mass": (0.85, 1.15),
}
NAMES = ["param_" + name for name in RANGES]


@pytest.mark.parametrize("env_id", [HALF, FULL])
def test_draws_are_within_bounds_deterministic_under_the_seed_and_in_the_reset_info(env_id: str) -> None:
    env = gym.make(env_id, param_ranges=RANGES)
    assert env.unwrapped.parameter_names == tuple(NAMES)
    seen = []
    for seed in range(40):
        _, info = env.reset(seed=seed)
        assert list(info) == NAMES
        for name, (low, high) in RANGES.items():
            assert low <= info["param_" + name] <= high
        assert env.reset(seed=seed)[1] == info
        seen.append([info[name] for name in NAMES])
    spread = np.ptp(np.array(seen), axis=0)
    widths = np.array([high - low for low, high in RANGES.values()])
    assert np.all(spread > 0.7 * widths)
    # Continuing the stream draws new vehicles.
    assert env.reset()[1] != env.reset()[1]


def test_the_quarter_car_draws_and_refuses_a_payload_position() -> None:
    env = gym.make(QUARTER, param_ranges={"payload": (50, 60), "tire_stiffness": 1.1})
    _, info = env.reset(seed=0)
    assert 50 <= info["param_payload"] <= 60 and info["param_tire_stiffness"] == 1.1
    with pytest.raises(ValueError, match=r"param_ranges\[\"payload_position\"\].*quarter car"):
        gym.make(QUARTER, param_ranges={"payload_position": (0, 1)})


@pytest.mark.parametrize(
    ("ranges", "message"),
    [
        ({"c_max": (0.9, 1.1)}, r"param_ranges\[\"c_max\"\].*unknown parameter; allowed: payload"),
        ({"payload": (10, 0)}, r"param_ranges\[\"payload\"\].*low <= high"),
        ({"spring_stiffness": (0, 1)}, r"param_ranges\[\"spring_stiffness\"\].*factor"),
        ({"payload": (0, 1, 2)}, r"param_ranges\[\"payload\"\].*\(low, high\) or one number"),
        ({"payload": (0, 5000), "payload_position": (0, 10)}, r"param_ranges.*payload=5000"),
        ({"tire_stiffness": (1, 1000), "unsprung_mass": (0.1, 1)}, r"param_ranges.*physics_dt"),
        ("heavy", r"param_ranges.*dict"),
    ],
)
def test_invalid_ranges_are_refused_by_name(ranges: object, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        gym.make(HALF, param_ranges=ranges)
    with pytest.raises(ValueError, match=message):
        gym.make_vec(HALF, num_envs=2, vectorization_mode="vector_entry_point", param_ranges=ranges)


def test_a_seed_names_the_same_road_with_and_without_randomisation() -> None:
    plain, drawn = gym.make(HALF), gym.make(HALF, param_ranges=RANGES)
    plain.reset(seed=11)
    drawn.reset(seed=11)
    offsets = np.linspace(0, 40, 101)
    np.testing.assert_array_equal(plain.unwrapped.road_around(offsets)[0], drawn.unwrapped.road_around(offsets)[0])


def test_the_vector_env_reports_each_episode_s_draws_at_reset_at_autoreset_and_at_its_end() -> None:
    kwargs = dict(param_ranges=RANGES, max_episode_steps=5)
    venv = gym.make_vec(HALF, num_envs=3, vectorization_mode="vector_entry_point", **kwargs)
    _, info = venv.reset(seed=100)
    singles = [gym.make(HALF, **kwargs) for _ in range(3)]
    for i, single in enumerate(singles):
        _, single_info = single.reset(seed=100 + i)
        for name in NAMES:
            assert info[name][i] == single_info[name]
            assert info["_" + name][i]
    np.testing.assert_array_equal(venv.unwrapped.parameter_draws(), [[info[n][i] for n in NAMES] for i in range(3)])
    first = {name: info[name].copy() for name in NAMES}
    action = np.full((3, 2), 1000.0, dtype=np.float32)
    for _ in range(4):
        _, _, _, _, info = venv.step(action)
        assert not any(name in info for name in NAMES)
    _, _, _, truncated, info = venv.step(action)
    assert truncated.all()
    for name in NAMES:  # the ended episode's values
        np.testing.assert_array_equal(info[name], first[name])
    # NEXT_STEP: the reset step reports the new episodes' draws, as a reset would.
    _, reward, _, _, info = venv.step(action)
    assert (reward == 0).all()
    for i, single in enumerate(singles):
        _, single_info = single.reset()
        for name in NAMES:
            assert info[name][i] == single_info[name]
    assert info["param_payload"].tolist() != first["param_payload"].tolist()
    # A partial reset reports only the sub-environments it reset.
    _, info = venv.reset(options={"reset_mask": np.array([False, True, False])})
    assert info["_param_payload"].tolist() == [False, True, False]


def test_same_step_autoreset_reports_the_new_draws_with_the_final_info() -> None:
    venv = gym.make_vec(
        HALF,
        num_envs=2,
        vectorization_mode="vector_entry_point",
        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
        param_ranges={"payload": (0, 300)},
        max_episode_steps=3,
    )
    _, info = venv.reset(seed=5)
    first = info["param_payload"].copy()
    for _ in range(3):
        _, _, _, truncated, info = venv.step(np.full((2, 2), 1000.0, dtype=np.float32))
    assert truncated.all()
    np.testing.assert_array_equal(info["final_info"]["param_payload"], first)
    np.testing.assert_array_equal(info["param_payload"], venv.unwrapped.parameter_draws()[:, 0])
    assert (info["param_payload"] != first).all()


def _bump_response(env_id: str, ranges: dict, action: float, seconds: float, **kwargs: object) -> tuple[dict, dict]:
    """The trace of one episode over the bump at constant damping, and its reset info."""
    env = gym.make(
        env_id,
        road="bump",
        speed_kmh=20,
        tire_liftoff=False,
        travel_limit=10.0,
        episode_duration=seconds,
        param_ranges=ranges,
        **kwargs,
    )
    _, info = env.reset(seed=0)
    env.unwrapped.set_trace(True)
    n = env.action_space.shape[0]
    for _ in range(round(seconds / env.unwrapped.control_dt)):
        env.step(np.full(n, action, dtype=np.float32))
    return env.unwrapped.take_trace(), info


def _quarter_body_frequency(payload: float, spring: float, tyre: float) -> float:
    """The body mode's damped frequency (Hz) of Table 5.1's quarter car laden with `payload`
    (kg), its stiffnesses times `spring` and `tyre`, at c_min (eqs 2.4-2.6)."""
    ms, mu = 365.0 + payload, 40.0
    ks, kt, c = 19_960.0 * spring, 175_500.0 * tyre, 258.0
    a = np.array(
        [
            [0, 1, 0, 0],
            [-ks / ms, -c / ms, ks / ms, c / ms],
            [0, 0, 0, 1],
            [ks / mu, c / mu, -(ks + kt) / mu, -c / mu],
        ]
    )
    return float(np.min(np.abs(np.linalg.eigvals(a).imag)[np.abs(np.linalg.eigvals(a).imag) > 0])) / (2 * np.pi)


def _measured_frequency(t: np.ndarray, signal: np.ndarray, after: float) -> float:
    """Frequency (Hz) from the zero crossings of `signal` after time `after` (s)."""
    keep = t > after
    t, x = t[keep], signal[keep]
    crossings = np.flatnonzero(np.sign(x[:-1]) != np.sign(x[1:]))
    times = t[crossings] - x[crossings] * (t[crossings + 1] - t[crossings]) / (x[crossings + 1] - x[crossings])
    assert len(times) >= 8
    return (len(times) - 1) / (2 * (times[-1] - times[0]))


@pytest.mark.parametrize(("payload", "spring", "tyre"), [(0.0, 1.0, 1.0), (300.0, 1.0, 1.0), (150.0, 1.3, 0.8)])
def test_the_body_frequency_shifts_as_the_drawn_vehicle_predicts(payload: float, spring: float, tyre: float) -> None:
    ranges = {"payload": payload, "spring_stiffness": spring, "tire_stiffness": tyre}
    trace, info = _bump_response(QUARTER, ranges, 258.0, 6.0)
    assert info == {"param_" + k: v for k, v in ranges.items()}
    measured = _measured_frequency(trace["t"], trace["heave"], after=0.5)
    predicted = _quarter_body_frequency(payload, spring, tyre)
    assert measured == pytest.approx(predicted, rel=5e-3)
    # 300 kg on a 365 kg quarter body: about sqrt(365 / 665) of the unladen frequency.
    if payload == 300.0:
        assert measured / _quarter_body_frequency(0, 1, 1) == pytest.approx(np.sqrt(365 / 665), rel=0.02)


def _half_car_model(params: dict, payload: float, position: float, spring: float, tyre: float, unsprung: float):
    """The laden half car's linear equations (thesis eqs 2.17-2.22), written here again: the
    payload a point mass `position` (m) behind the unladen CG, the stiffnesses and unsprung
    masses scaled. State: heave, pitch, front and rear wheel, each with its rate."""
    mass = params["sprung_mass"] + payload
    shift = payload * position / mass
    d_a = params["cg_to_front_axle"] + shift
    d_b = params["cg_to_rear_axle"] - shift
    inertia = params["pitch_inertia"] + params["sprung_mass"] * shift**2 + payload * (position - shift) ** 2
    lever = np.array([-d_a, d_b])
    ks = spring * np.array([params["spring_stiffness_front"], params["spring_stiffness_rear"]])
    kt = tyre * np.array([params["tire_stiffness_front"], params["tire_stiffness_rear"]])
    mu = unsprung * np.array([params["unsprung_mass_front"], params["unsprung_mass_rear"]])

    def derivative(c: np.ndarray, road: np.ndarray, s: np.ndarray) -> np.ndarray:
        x1, v1, theta, omega = s[:4]
        x2, v2 = s[4::2], s[5::2]
        stroke = x1 + lever * theta - x2
        stroke_velocity = v1 + lever * omega - v2
        force = ks * stroke + c * stroke_velocity
        tyre_force = kt * (road - x2)
        ds = np.empty(8)
        ds[0], ds[1] = v1, -force.sum() / mass
        ds[2], ds[3] = omega, -(lever * force).sum() / inertia
        ds[4::2], ds[5::2] = v2, (force + tyre_force) / mu
        return ds

    return derivative


@pytest.mark.parametrize("position", [-0.3, 0.9])
def test_the_half_car_drives_the_drawn_vehicle_with_its_centre_of_gravity_shift(position: float) -> None:
    """The env's heave and pitch over the bump equal an independent integration of the laden
    car's equations (the payload, its CG shift, its inertia, the factors)."""
    draws = dict(payload=250.0, position=position, spring=1.15, tyre=0.9, unsprung=1.1)
    ranges = {
        "payload": draws["payload"],
        "payload_position": position,
        "spring_stiffness": draws["spring"],
        "tire_stiffness": draws["tyre"],
        "unsprung_mass": draws["unsprung"],
    }
    trace, _ = _bump_response(HALF, ranges, 1000.0, 2.0)
    params = gym.make(HALF).unwrapped.params
    derivative = _half_car_model(params, **draws)
    t, road = trace["t"], trace["road"]
    c = np.array([1000.0, 1000.0])

    def rhs(time: float, s: np.ndarray) -> np.ndarray:
        heights = np.array([np.interp(time, t, road[:, 0]), np.interp(time, t, road[:, 1])])
        return derivative(c, heights, s)

    solution = solve_ivp(rhs, (t[0], t[-1]), np.zeros(8), t_eval=t, rtol=1e-9, atol=1e-12, max_step=1e-3)
    for name, row in (("heave", 0), ("pitch", 2)):
        error = np.max(np.abs(trace[name] - solution.y[row]))
        assert error < 0.01 * np.max(np.abs(solution.y[row])), name
    # The payload's position matters: the unshifted car is far off.
    unshifted = _half_car_model(params, **{**draws, "position": 0.0})
    other = solve_ivp(
        lambda time, s: unshifted(c, np.array([np.interp(time, t, road[:, 0]), np.interp(time, t, road[:, 1])]), s),
        (t[0], t[-1]),
        np.zeros(8),
        t_eval=t,
        rtol=1e-9,
        atol=1e-12,
        max_step=1e-3,
    )
    assert np.max(np.abs(trace["pitch"] - other.y[2])) > 0.05 * np.max(np.abs(other.y[2]))


def test_a_pickled_env_keeps_its_drawn_vehicle() -> None:
    import pickle

    env = gym.make(HALF, param_ranges=RANGES)
    _, info = env.reset(seed=4)
    for _ in range(30):
        env.step(np.array([800.0, 1500.0], dtype=np.float32))
    copy = pickle.loads(pickle.dumps(env))
    assert copy.unwrapped.parameter_info() == info
    for _ in range(50):
        a = env.step(np.array([1200.0, 500.0], dtype=np.float32))
        b = copy.step(np.array([1200.0, 500.0], dtype=np.float32))
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1] == b[1]


def test_draws_in_the_step_info_are_those_of_gymnasium_s_sync_vector_env_when_episodes_are_out_of_step() -> None:
    """An episode ends in the step where another sub-environment autoresets (after a masked
    reset): the info holds both the ended episode's draws and the new one's, each with its mask,
    as gymnasium's SyncVectorEnv of the single envs reports them."""
    kwargs = dict(param_ranges={"payload": (0, 150)}, max_episode_steps=5)
    action = np.full((2, 2), 1000.0, dtype=np.float32)

    def run(mode: str) -> list[dict]:
        venv = gym.make_vec(HALF, num_envs=2, vectorization_mode=mode, **kwargs)
        venv.reset(seed=1)
        venv.step(action)
        venv.reset(options={"reset_mask": np.array([False, True])})
        out = []
        for _ in range(12):
            info = venv.step(action)[4]
            out.append({k: np.asarray(v).tolist() for k, v in info.items() if k.endswith("param_payload")})
        return out

    native, sync = run("vector_entry_point"), run("sync")
    assert native == sync
    assert any(step.get("_param_payload") == [True, True] for step in native)


def test_the_clairvoyant_bound_drives_each_episodes_drawn_vehicle() -> None:
    # (Its return and gradient against the env's: tests/benchmark/test_bound.py.)
    from suspension_gym.benchmark import bound

    laden = {"param_ranges": {"payload": (0, 100)}, "episode_duration": 0.5}
    returns = {bound.make_episode(HALF, laden, seed=s).episode_return(np.full((50, 2), 1000.0)) for s in (0, 1)}
    assert len(returns) == 2
