"""A hand-written numba loop of the engine's physics: the throughput benchmark's competitor.

What a user who knows numba would write in an afternoon to step N copies of the environment:
one ``@numba.njit(parallel=True)`` function over the sub-environments (``numba.prange``),
scalar RK4 per sub-environment with the engine's physics step and substeps, and the road read
by index from a table precomputed per sub-environment (the heights under each wheel at every
half-substep time of the episode, a control step's end stored again as the next one's start, as
the engine samples them: no interpolation in the loop; 8 bytes x wheels x (2 x substeps + 1) x
episode steps per sub-environment, 1.4 GB for 4096 half cars). It does less per step than the
engine: no ISO 2631 Wk filter (its heave reward term is the plain squared heave acceleration),
no episode metrics, no info, no NaN checks, one road per sub-environment driven again at every
episode (the engine synthesises a new road at each reset), and the reset in the step that ends
an episode (the engine's NEXT_STEP autoreset spends a step on it).

The equations are the engine's (``env-core/src/vehicle/dynamics.rs``, ``integrate.rs``,
``env/chunk.rs``), written with the same IEEE operations in the same order and the road table
built with the engine's sampling arithmetic (``env/chunk/road_sampling.rs``), so that on the same road
under the same damping its trajectory is the engine's bit for bit (``tests/throughput/test_numba_loop.py``).
The defaults are reproduced: tyre lift-off (or the linear tyre), the ideal damper
(``damper_tau=0``), no bump stops, the ISO 8608 road of the seed at a constant speed.

    import numpy as np
    from benches.numba_loop import NumbaHalfCar

    car = NumbaHalfCar(1024, seed=0)      # the roads of seeds 0..1023, as gym.make_vec(num_envs=1024)'s
    obs = car.reset()                     # (1024, 12) float32
    actions = np.full((1024, 2), 1500.0, dtype=np.float32)   # N*s/m, front and rear
    obs, reward = car.step(actions)       # (1024, 12) float32, (1024,) float64

Needs numba (``pip install 'suspension-gym[bench]'`` or ``pip install numba``); the rest of the
package never imports this module.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np

from suspension_gym import _core, roads

#: Standard gravity of the engine's static loads (``vehicle/params.rs``).
GRAVITY = 9.81

#: Keywords of the environments this loop reproduces (with their default behaviour where noted in
#: :data:`_DEFAULT_ONLY`); any other keyword is refused rather than silently ignored.
SUPPORTED_KEYWORDS = (
    "preset",
    "params",
    "road",
    "road_class",
    "gd_n0",
    "thesis_k",
    "waviness",
    "n_min",
    "n_max",
    "spectral_weighting",
    "road_dx",
    "speed_kmh",
    "control_dt",
    "physics_dt",
    "episode_duration",
    "max_episode_steps",
    "tire_liftoff",
    "travel_limit",
    "bump_stop_stiffness",
    "damper_tau",
    "reward_weights",
)
#: Keywords accepted only at their default value (the loop does not implement the alternative).
_DEFAULT_ONLY = {"road": "iso8608", "bump_stop_stiffness": 0.0, "damper_tau": 0.0}
#: The road keywords passed on to :func:`suspension_gym.roads.iso8608`.
_ROAD_KEYWORDS = ("road_class", "gd_n0", "thesis_k", "waviness", "n_min", "n_max", "spectral_weighting")

# Indices into the parameter tuple of the kernels.
# Half car: levers (-d_a, d_b), springs, tyres, 1/M_s, 1/I_yy, 1/M_u, tyre force floors, 1/static
# loads, c_min, c_max, reward weights (heave, pitch, tyre, travel), 1/travel_limit^2.
_H_LF, _H_LR, _H_KSF, _H_KSR, _H_KTF, _H_KTR, _H_IMS, _H_II, _H_IMUF, _H_IMUR = range(10)
_H_FLF, _H_FLR, _H_ILF, _H_ILR, _H_CMINF, _H_CMINR, _H_CMAXF, _H_CMAXR = range(10, 18)
_H_WH, _H_WP, _H_WT, _H_WTR, _H_ITR = range(18, 23)
# Quarter car: spring, tyre, 1/M_s, 1/M_u, tyre force floor, 1/static load, c_min, c_max,
# reward weights (heave, tyre, travel), 1/travel_limit^2.
_Q_KS, _Q_KT, _Q_IMS, _Q_IMU, _Q_FL, _Q_IL, _Q_CMIN, _Q_CMAX, _Q_WH, _Q_WT, _Q_WTR, _Q_ITR = range(12)


# ---------------------------------------------------------------------------------------------
# Half car
# ---------------------------------------------------------------------------------------------


@numba.njit(inline="always", fastmath=False, cache=True)
def _clip(command, low, high):
    """A command clipped to [low, high] as the engine's damper clips it."""
    c = np.float64(command)
    if not c > low:
        c = low
    if not c < high:
        c = high
    return c


@numba.njit(inline="always", fastmath=False, cache=True)
def _half_eval(x1, v1, th, om, x2f, v2f, x2r, v2r, cf, cr, rf, rr, p):
    """The equations of motion (dynamics.rs `evaluate`): the accelerations and what the reward
    and the observation read."""
    lf = p[_H_LF]
    lr = p[_H_LR]
    # Mounts x1 - d_a theta and x1 + d_b theta; strokes and stroke velocities.
    mvf = v1 + om * lf
    mvr = v1 + om * lr
    sf = (x1 + th * lf) - x2f
    sr = (x1 + th * lr) - x2r
    svf = mvf - v2f
    svr = mvr - v2r
    # Suspension force k_s * stroke + c * stroke velocity (no bump stop).
    ff = sf * p[_H_KSF] + cf * svf
    fr = sr * p[_H_KSR] + cr * svr
    # Tyre k_t (road - x2), floored at -static load with lift-off.
    tf = (rf - x2f) * p[_H_KTF]
    if not tf > p[_H_FLF]:
        tf = p[_H_FLF]
    tr = (rr - x2r) * p[_H_KTR]
    if not tr > p[_H_FLR]:
        tr = p[_H_FLR]
    af = (ff + tf) * p[_H_IMUF]
    ar = (fr + tr) * p[_H_IMUR]
    heave_acc = ((0.0 - ff) - fr) * p[_H_IMS]
    pitch_acc = ((0.0 - ff * lf) - fr * lr) * p[_H_II]
    return heave_acc, pitch_acc, af, ar, tf, tr, sf, sr, mvf, mvr, svf, svr


@numba.njit(inline="always", fastmath=False, cache=True)
def _half_observe(obs, i, x1, v1, th, om, x2f, v2f, x2r, v2r, cf, cr, rf, rr, p):
    """The engine's default observation (chunk.rs `write_observation`) into row i."""
    ha, pa, _, _, _, _, sf, sr, mvf, mvr, svf, svr = _half_eval(x1, v1, th, om, x2f, v2f, x2r, v2r, cf, cr, rf, rr, p)
    obs[i, 0] = mvf
    obs[i, 1] = svf
    obs[i, 2] = sf
    obs[i, 3] = v2f
    obs[i, 4] = ha + pa * p[_H_LF]
    obs[i, 5] = mvr
    obs[i, 6] = svr
    obs[i, 7] = sr
    obs[i, 8] = v2r
    obs[i, 9] = ha + pa * p[_H_LR]
    obs[i, 10] = (cf - p[_H_CMINF]) / (p[_H_CMAXF] - p[_H_CMINF])
    obs[i, 11] = (cr - p[_H_CMINR]) / (p[_H_CMAXR] - p[_H_CMINR])


@numba.njit(inline="always", fastmath=False, cache=True)
def _half_rest(state, coefficient, i, rf, rr, p):
    """Static equilibrium on the road heights (rf, rr), at rest (dynamics.rs `equilibrium_on`),
    the dampers at c_min (chunk.rs `reset_lane`)."""
    theta = (rr - rf) * (1.0 / (p[_H_LR] - p[_H_LF]))
    state[i, 0] = rf - theta * p[_H_LF]
    state[i, 1] = 0.0
    state[i, 2] = theta
    state[i, 3] = 0.0
    state[i, 4] = rf
    state[i, 5] = 0.0
    state[i, 6] = rr
    state[i, 7] = 0.0
    coefficient[i, 0] = p[_H_CMINF]
    coefficient[i, 1] = p[_H_CMINR]


@numba.njit(parallel=True, fastmath=False, cache=True)
def half_car_reset(state, coefficient, steps, road, p, obs):
    """Every sub-environment to rest at the start of its road; its observation into ``obs``."""
    for i in numba.prange(state.shape[0]):
        rf = road[i, 0, 0]
        rr = road[i, 0, 1]
        _half_rest(state, coefficient, i, rf, rr, p)
        steps[i] = 0
        _half_observe(
            obs, i, state[i, 0], 0.0, state[i, 2], 0.0, rf, 0.0, rr, 0.0, coefficient[i, 0], coefficient[i, 1], rf, rr, p
        )


@numba.njit(parallel=True, fastmath=False, cache=True)
def half_car_step(state, coefficient, steps, actions, road, p, dt, substeps, episode_steps, obs, reward):
    """One control step of every sub-environment: clip the commands, ``substeps`` RK4 steps of
    ``dt`` with the damping held, the reward and the observation; a sub-environment at the end of
    its episode is put back to rest at the start of its road (its new first observation).

    ``road[i, k, w]``: height under wheel w of sub-environment i at the k-th stage time, each
    control step taking ``2 * substeps + 1`` entries (its start, every half substep, its end)."""
    half = dt * 0.5
    sixth = dt / 6.0
    inv_substeps = 1.0 / substeps
    per_step = 2 * substeps + 1
    for i in numba.prange(state.shape[0]):
        # Commands, clipped to [c_min, c_max]; the ideal damper holds them over the step.
        cf = _clip(actions[i, 0], p[_H_CMINF], p[_H_CMAXF])
        cr = _clip(actions[i, 1], p[_H_CMINR], p[_H_CMAXR])
        x1 = state[i, 0]
        v1 = state[i, 1]
        th = state[i, 2]
        om = state[i, 3]
        x2f = state[i, 4]
        v2f = state[i, 5]
        x2r = state[i, 6]
        v2r = state[i, 7]
        base = steps[i] * per_step
        heave_sq = 0.0
        pitch_sq = 0.0
        tyre_sq = 0.0
        travel_sq = 0.0
        for sub in range(substeps):
            k = base + 2 * sub
            # k1, with what the reward reads at the start of the substep.
            a1, b1, af1, ar1, tf, tr, sf, sr, _, _, _, _ = _half_eval(
                x1, v1, th, om, x2f, v2f, x2r, v2r, cf, cr, road[i, k, 0], road[i, k, 1], p
            )
            heave_sq += a1 * a1
            pitch_sq += b1 * b1
            qf = tf * p[_H_ILF]
            qr = tr * p[_H_ILR]
            tyre_sq += qf * qf + qr * qr
            travel_sq += sf * sf + sr * sr
            # k2 at the midpoint.
            y1 = x1 + v1 * half
            w1 = v1 + a1 * half
            y2 = th + om * half
            w2 = om + b1 * half
            y3 = x2f + v2f * half
            w3 = v2f + af1 * half
            y4 = x2r + v2r * half
            w4 = v2r + ar1 * half
            rfm = road[i, k + 1, 0]
            rrm = road[i, k + 1, 1]
            a2, b2, af2, ar2, _, _, _, _, _, _, _, _ = _half_eval(y1, w1, y2, w2, y3, w3, y4, w4, cf, cr, rfm, rrm, p)
            # k3 at the midpoint.
            v1_2, om_2, v2f_2, v2r_2 = w1, w2, w3, w4
            y1 = x1 + v1_2 * half
            w1 = v1 + a2 * half
            y2 = th + om_2 * half
            w2 = om + b2 * half
            y3 = x2f + v2f_2 * half
            w3 = v2f + af2 * half
            y4 = x2r + v2r_2 * half
            w4 = v2r + ar2 * half
            a3, b3, af3, ar3, _, _, _, _, _, _, _, _ = _half_eval(y1, w1, y2, w2, y3, w3, y4, w4, cf, cr, rfm, rrm, p)
            # k4 at the end.
            v1_3, om_3, v2f_3, v2r_3 = w1, w2, w3, w4
            y1 = x1 + v1_3 * dt
            w1 = v1 + a3 * dt
            y2 = th + om_3 * dt
            w2 = om + b3 * dt
            y3 = x2f + v2f_3 * dt
            w3 = v2f + af3 * dt
            y4 = x2r + v2r_3 * dt
            w4 = v2r + ar3 * dt
            a4, b4, af4, ar4, _, _, _, _, _, _, _, _ = _half_eval(
                y1, w1, y2, w2, y3, w3, y4, w4, cf, cr, road[i, k + 2, 0], road[i, k + 2, 1], p
            )
            # state += (k1 + 2 (k2 + k3) + k4) dt / 6 (integrate.rs `rk4_in_place`).
            x1 += (v1 + (v1_2 + v1_3) * 2.0 + w1) * sixth
            v1 += (a1 + (a2 + a3) * 2.0 + a4) * sixth
            th += (om + (om_2 + om_3) * 2.0 + w2) * sixth
            om += (b1 + (b2 + b3) * 2.0 + b4) * sixth
            x2f += (v2f + (v2f_2 + v2f_3) * 2.0 + w3) * sixth
            v2f += (af1 + (af2 + af3) * 2.0 + af4) * sixth
            x2r += (v2r + (v2r_2 + v2r_3) * 2.0 + w4) * sixth
            v2r += (ar1 + (ar2 + ar3) * 2.0 + ar4) * sixth
        # The reward: minus the weighted means of the squares over the substeps (chunk.rs).
        r = 0.0
        r += -p[_H_WH] * heave_sq * inv_substeps
        r += -p[_H_WP] * pitch_sq * inv_substeps
        r += -p[_H_WT] * tyre_sq * inv_substeps
        r += -p[_H_WTR] * (travel_sq * p[_H_ITR]) * inv_substeps
        reward[i] = r
        steps[i] += 1
        if steps[i] >= episode_steps:
            # End of the episode: back to rest at the start of the road.
            rf = road[i, 0, 0]
            rr = road[i, 0, 1]
            _half_rest(state, coefficient, i, rf, rr, p)
            steps[i] = 0
            _half_observe(
                obs, i, state[i, 0], 0.0, state[i, 2], 0.0, rf, 0.0, rr, 0.0, coefficient[i, 0], coefficient[i, 1], rf, rr, p
            )
        else:
            state[i, 0] = x1
            state[i, 1] = v1
            state[i, 2] = th
            state[i, 3] = om
            state[i, 4] = x2f
            state[i, 5] = v2f
            state[i, 6] = x2r
            state[i, 7] = v2r
            coefficient[i, 0] = cf
            coefficient[i, 1] = cr
            k = base + 2 * substeps
            _half_observe(obs, i, x1, v1, th, om, x2f, v2f, x2r, v2r, cf, cr, road[i, k, 0], road[i, k, 1], p)


# ---------------------------------------------------------------------------------------------
# Quarter car
# ---------------------------------------------------------------------------------------------


@numba.njit(inline="always", fastmath=False, cache=True)
def _quarter_eval(x1, v1, x2, v2, c, r, p):
    """The quarter car's equations of motion (dynamics.rs `evaluate` with one wheel, no pitch)."""
    s = x1 - x2
    sv = v1 - v2
    f = s * p[_Q_KS] + c * sv
    t = (r - x2) * p[_Q_KT]
    if not t > p[_Q_FL]:
        t = p[_Q_FL]
    return (0.0 - f) * p[_Q_IMS], (f + t) * p[_Q_IMU], t, s, sv


@numba.njit(inline="always", fastmath=False, cache=True)
def _quarter_observe(obs, i, x1, v1, x2, v2, c, r, p):
    ha, _, _, s, sv = _quarter_eval(x1, v1, x2, v2, c, r, p)
    obs[i, 0] = v1
    obs[i, 1] = sv
    obs[i, 2] = s
    obs[i, 3] = v2
    obs[i, 4] = ha
    obs[i, 5] = (c - p[_Q_CMIN]) / (p[_Q_CMAX] - p[_Q_CMIN])


@numba.njit(parallel=True, fastmath=False, cache=True)
def quarter_car_reset(state, coefficient, steps, road, p, obs):
    """Every sub-environment to rest at the start of its road; its observation into ``obs``."""
    for i in numba.prange(state.shape[0]):
        r = road[i, 0, 0]
        state[i, 0] = r
        state[i, 1] = 0.0
        state[i, 2] = r
        state[i, 3] = 0.0
        coefficient[i, 0] = p[_Q_CMIN]
        steps[i] = 0
        _quarter_observe(obs, i, r, 0.0, r, 0.0, p[_Q_CMIN], r, p)


@numba.njit(parallel=True, fastmath=False, cache=True)
def quarter_car_step(state, coefficient, steps, actions, road, p, dt, substeps, episode_steps, obs, reward):
    """:func:`half_car_step` for the quarter car (one wheel, no pitch)."""
    half = dt * 0.5
    sixth = dt / 6.0
    inv_substeps = 1.0 / substeps
    per_step = 2 * substeps + 1
    for i in numba.prange(state.shape[0]):
        c = _clip(actions[i, 0], p[_Q_CMIN], p[_Q_CMAX])
        x1 = state[i, 0]
        v1 = state[i, 1]
        x2 = state[i, 2]
        v2 = state[i, 3]
        base = steps[i] * per_step
        heave_sq = 0.0
        tyre_sq = 0.0
        travel_sq = 0.0
        for sub in range(substeps):
            k = base + 2 * sub
            a1, b1, t, s, _ = _quarter_eval(x1, v1, x2, v2, c, road[i, k, 0], p)
            heave_sq += a1 * a1
            q = t * p[_Q_IL]
            tyre_sq += q * q
            travel_sq += s * s
            rm = road[i, k + 1, 0]
            v1_2 = v1 + a1 * half
            v2_2 = v2 + b1 * half
            a2, b2, _, _, _ = _quarter_eval(x1 + v1 * half, v1_2, x2 + v2 * half, v2_2, c, rm, p)
            v1_3 = v1 + a2 * half
            v2_3 = v2 + b2 * half
            a3, b3, _, _, _ = _quarter_eval(x1 + v1_2 * half, v1_3, x2 + v2_2 * half, v2_3, c, rm, p)
            v1_4 = v1 + a3 * dt
            v2_4 = v2 + b3 * dt
            a4, b4, _, _, _ = _quarter_eval(x1 + v1_3 * dt, v1_4, x2 + v2_3 * dt, v2_4, c, road[i, k + 2, 0], p)
            x1 += (v1 + (v1_2 + v1_3) * 2.0 + v1_4) * sixth
            v1 += (a1 + (a2 + a3) * 2.0 + a4) * sixth
            x2 += (v2 + (v2_2 + v2_3) * 2.0 + v2_4) * sixth
            v2 += (b1 + (b2 + b3) * 2.0 + b4) * sixth
        r = 0.0
        r += -p[_Q_WH] * heave_sq * inv_substeps
        r += -p[_Q_WT] * tyre_sq * inv_substeps
        r += -p[_Q_WTR] * (travel_sq * p[_Q_ITR]) * inv_substeps
        reward[i] = r
        steps[i] += 1
        if steps[i] >= episode_steps:
            r0 = road[i, 0, 0]
            state[i, 0] = r0
            state[i, 1] = 0.0
            state[i, 2] = r0
            state[i, 3] = 0.0
            coefficient[i, 0] = p[_Q_CMIN]
            steps[i] = 0
            _quarter_observe(obs, i, r0, 0.0, r0, 0.0, p[_Q_CMIN], r0, p)
        else:
            state[i, 0] = x1
            state[i, 1] = v1
            state[i, 2] = x2
            state[i, 3] = v2
            coefficient[i, 0] = c
            _quarter_observe(obs, i, x1, v1, x2, v2, c, road[i, base + 2 * substeps, 0], p)


# ---------------------------------------------------------------------------------------------
# Road tables and the classes
# ---------------------------------------------------------------------------------------------


def road_table(
    profiles: np.ndarray,
    dx: float,
    speed: float,
    behind: tuple[float, ...],
    front_start: float,
    dt: float,
    substeps: int,
    episode_steps: int,
) -> np.ndarray:
    """Heights under each wheel at every stage time of an episode, shape
    ``(n, episode_steps * (2 * substeps + 1), n_wheels)``: per control step its start, every half
    substep and its end, from the profiles ``(n, samples)`` spaced ``dx`` (m) with the front wheel
    at ``front_start + speed * t`` and each wheel ``behind[w]`` metres behind it.

    The positions and the linear interpolation are the engine's arithmetic
    (``env/chunk/road_sampling.rs``: the step's first position located, then ``u0 + k * du``), so the
    table holds the heights the engine integrates over, bit for bit."""
    per_step = 2 * substeps + 1
    inv_dx = 1.0 / dx
    du = (speed * (0.5 * dt)) * inv_dx
    steps = np.arange(episode_steps, dtype=np.float64)
    front0 = front_start + speed * ((steps * substeps) * dt)  # (E,)
    k = np.arange(per_step, dtype=np.float64)
    n, samples = profiles.shape
    table = np.empty((n, episode_steps * per_step, len(behind)), dtype=np.float64)
    for w, back in enumerate(behind):
        u = (front0 - back) * inv_dx
        if np.any(u < 0.0):
            raise ValueError("the road table starts before the profile")
        first = np.floor(u)
        u0 = u - first
        pos = u0[:, None] + k[None, :] * du  # (E, per_step)
        floor = np.floor(pos)
        index = (first[:, None] + floor).astype(np.int64).ravel()
        frac = (pos - floor).ravel()
        if index.max() + 1 >= samples:
            raise ValueError("the road profiles are too short for the episode")
        for start in range(0, n, 64):
            z = profiles[start : start + 64]
            h0 = z[:, index]
            table[start : start + 64, :, w] = h0 + frac * (z[:, index + 1] - h0)
    return table


class NumbaLoop:
    """``n`` sub-environments stepped by the hand-written numba loop (see the module docstring).

    ``seed``: sub-environment i drives the road of seed ``seed + i`` (as sub-environment i of
    ``gym.make_vec(..., num_envs=n)`` reset with ``seed``); ``substeps``: RK4 steps per control
    step (``physics_dt = control_dt / substeps``, over any ``physics_dt`` given; default: the
    environment's, 10);
    ``env_kwargs``: the environment's keywords in :data:`SUPPORTED_KEYWORDS`, validated by the
    engine, whose parameters, reward weights, timing and travel limit the loop then uses.

    The observation is the engine's default one (``observation_mode="sensors"``); the reward is
    the engine's but for the Wk filter (the squared heave acceleration itself)."""

    model = "half"
    n_wheels = 2
    state_len = 8

    def __init__(self, n: int, seed: int = 0, substeps: int | None = None, **env_kwargs: Any) -> None:
        unknown = sorted(set(env_kwargs) - set(SUPPORTED_KEYWORDS))
        if unknown:
            raise ValueError(f"the numba loop does not reproduce the keywords {unknown}; it takes {SUPPORTED_KEYWORDS}")
        for name, default in _DEFAULT_ONLY.items():
            if name in env_kwargs and env_kwargs[name] != default:
                raise ValueError(f"the numba loop reproduces only `{name}={default!r}`, got {env_kwargs[name]!r}")
        if n < 1:
            raise ValueError(f"invalid `n`: must be >= 1, got {n}")
        if substeps is not None:
            control_dt = float(env_kwargs.get("control_dt", 0.01))
            env_kwargs["physics_dt"] = control_dt / substeps
        facts = _core.SingleEngine(self.model, 0, **env_kwargs).facts()
        self.facts = facts
        self.n = n
        self.seed = seed
        self.dt = facts.physics_dt
        self.substeps = round(facts.control_dt / facts.physics_dt)
        self.episode_steps = facts.episode_steps
        self.params = dict(facts.params)
        self.reward_weights = dict(facts.reward_weights)
        self.tire_liftoff = bool(env_kwargs.get("tire_liftoff", True))
        self.speed = float(env_kwargs.get("speed_kmh", 60.0)) / 3.6
        dx = float(env_kwargs.get("road_dx", 0.05))
        road_options = {k: env_kwargs[k] for k in _ROAD_KEYWORDS if k in env_kwargs}
        wheelbase = self._wheelbase()
        behind = (0.0, wheelbase)[: self.n_wheels]
        # As the engine's episode (keywords.rs `road_length_needed`): the rear wheel starts at the
        # beginning of the profile, the front wheel a wheelbase ahead.
        length = wheelbase + self.speed * self.episode_steps * facts.control_dt + 1.0
        profiles = np.stack([roads.iso8608(length=length, dx=dx, seed=seed + i, **road_options) for i in range(n)])
        self.road = road_table(profiles, dx, self.speed, behind, wheelbase, self.dt, self.substeps, self.episode_steps)
        self.p = self._param_tuple()
        self.state = np.zeros((n, self.state_len), dtype=np.float64)
        self.coefficient = np.zeros((n, self.n_wheels), dtype=np.float64)
        self.steps = np.zeros(n, dtype=np.int64)
        self.obs = np.zeros((n, 6 * self.n_wheels), dtype=np.float32)
        self.reward = np.zeros(n, dtype=np.float64)
        self.reset()

    def _wheelbase(self) -> float:
        return self.params["cg_to_front_axle"] + self.params["cg_to_rear_axle"]

    def _param_tuple(self) -> tuple[float, ...]:
        raise NotImplementedError

    def _floor(self, load: float) -> float:
        return -load if self.tire_liftoff else -np.inf

    def _inv_travel_sq(self) -> float:
        travel = self.facts.travel_limit
        return 1.0 / (travel * travel) if np.isfinite(travel) else 0.0

    def reset(self) -> np.ndarray:
        """Every sub-environment to rest at the start of its road; the observations ``(n,
        obs_dim)`` float32 (a buffer the next call overwrites)."""
        reset = half_car_reset if self.n_wheels == 2 else quarter_car_reset
        reset(self.state, self.coefficient, self.steps, self.road, self.p, self.obs)
        return self.obs

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One control step under ``actions`` ``(n, n_dampers)`` float32 (N*s/m, clipped to the
        damper's range): ``(observations, rewards)``, buffers the next call overwrites. A
        sub-environment at the end of its episode starts again from rest."""
        step = half_car_step if self.n_wheels == 2 else quarter_car_step
        step(
            self.state,
            self.coefficient,
            self.steps,
            actions,
            self.road,
            self.p,
            self.dt,
            self.substeps,
            self.episode_steps,
            self.obs,
            self.reward,
        )
        return self.obs, self.reward


class NumbaHalfCar(NumbaLoop):
    """The half car (state ``[x1, x1_dot, theta, theta_dot, x2f, x2f_dot, x2r, x2r_dot]``)."""

    model = "half"
    n_wheels = 2

    def _param_tuple(self) -> tuple[float, ...]:
        q = self.params
        da, db = q["cg_to_front_axle"], q["cg_to_rear_axle"]
        wheelbase = da + db
        body = q["sprung_mass"] * GRAVITY
        # Static tyre loads (params.rs `static_tire_loads`): the body shared by the axles in
        # proportion to the CG's position, plus the wheel's own weight.
        loads = (
            body * db / wheelbase / 1.0 + q["unsprung_mass_front"] * GRAVITY,
            body * da / wheelbase / 1.0 + q["unsprung_mass_rear"] * GRAVITY,
        )
        w = self.reward_weights
        values = [0.0] * 23
        values[_H_LF], values[_H_LR] = -da, db
        values[_H_KSF], values[_H_KSR] = q["spring_stiffness_front"], q["spring_stiffness_rear"]
        values[_H_KTF], values[_H_KTR] = q["tire_stiffness_front"], q["tire_stiffness_rear"]
        values[_H_IMS], values[_H_II] = 1.0 / q["sprung_mass"], 1.0 / q["pitch_inertia"]
        values[_H_IMUF], values[_H_IMUR] = 1.0 / q["unsprung_mass_front"], 1.0 / q["unsprung_mass_rear"]
        values[_H_FLF], values[_H_FLR] = self._floor(loads[0]), self._floor(loads[1])
        values[_H_ILF], values[_H_ILR] = 1.0 / loads[0], 1.0 / loads[1]
        values[_H_CMINF], values[_H_CMINR] = q["c_min_front"], q["c_min_rear"]
        values[_H_CMAXF], values[_H_CMAXR] = q["c_max_front"], q["c_max_rear"]
        values[_H_WH], values[_H_WP], values[_H_WT], values[_H_WTR] = w["heave"], w["pitch"], w["tyre"], w["travel"]
        values[_H_ITR] = self._inv_travel_sq()
        return tuple(float(v) for v in values)


class NumbaQuarterCar(NumbaLoop):
    """The quarter car (state ``[x1, x1_dot, x2, x2_dot]``)."""

    model = "quarter"
    n_wheels = 1
    state_len = 4

    def _wheelbase(self) -> float:
        return 0.0

    def _param_tuple(self) -> tuple[float, ...]:
        q = self.params
        load = (q["sprung_mass"] + q["unsprung_mass"]) * GRAVITY
        w = self.reward_weights
        values = [0.0] * 12
        values[_Q_KS], values[_Q_KT] = q["spring_stiffness"], q["tire_stiffness"]
        values[_Q_IMS], values[_Q_IMU] = 1.0 / q["sprung_mass"], 1.0 / q["unsprung_mass"]
        values[_Q_FL], values[_Q_IL] = self._floor(load), 1.0 / load
        values[_Q_CMIN], values[_Q_CMAX] = q["c_min"], q["c_max"]
        values[_Q_WH], values[_Q_WT], values[_Q_WTR] = w["heave"], w["tyre"], w["travel"]
        values[_Q_ITR] = self._inv_travel_sq()
        return tuple(float(v) for v in values)


#: The loop of each model it is written for.
LOOPS: dict[str, type[NumbaLoop]] = {"half": NumbaHalfCar, "quarter": NumbaQuarterCar}
