"""Classical semi-active control laws as policies with the Stable-Baselines3 signature.
Reference: docs/baselines.md, "Reference"."""

from __future__ import annotations

import functools
import json
import math
import pathlib
from collections.abc import Mapping
from typing import Any, TypedDict

import numpy as np

from .. import _core, data

#: The law registry of the Rust core, one dict per law in the benchmark's order: ``name``,
#: ``equations``, ``summary``, ``parameters`` ({name: default}), ``parameter_docs``,
#: ``signals``, ``needs`` ("sensors" or "full_state"), ``family`` ("thesis" or
#: "beyond_thesis"), ``designed`` (its gain is designed here, with scipy, and given to Rust).
REGISTRY: dict[str, dict[str, Any]] = {law["name"]: law for law in _core.law_registry()}
#: Every baseline law: the thesis' chapter 4 with the weights of Table 6.1, then ADD, mixed
#: SH-ADD, the clipped LQR and the clipped LQG.
NAMES = tuple(REGISTRY)
#: The laws that read the road preview (``preview_distance > 0``; without it they are the clipped LQR).
PREVIEW_NAMES = tuple(name for name, law in REGISTRY.items() if law["needs"] == "preview")
#: The thesis' laws: passive and the ten of chapter 4.
THESIS_NAMES = tuple(name for name, law in REGISTRY.items() if law["family"] == "thesis")

#: Default cost of the clipped LQR's actuator force, per N^2 (the other weights are the
#: environment's reward weights). Chosen so that the regulator's forces stay within the range
#: a damper at c_max produces at stroke velocities of about 0.5 m/s on rough roads.
LQR_FORCE_WEIGHT: float = REGISTRY["clipped_lqr"]["parameters"]["force_weight"]

#: The gains a policy can be made with: the thesis' (the default) or the shipped tuned ones.
GAINS = ("thesis", "tuned")

#: Standard deviations of the sensor noise the LQG's filter is designed for (SI units: m/s, m,
#: m/s^2). The environment's sensors are exact (float32); a filter designed for exact sensors
#: would be singular, so it assumes small noise: about 1 % of each signal's RMS on the default
#: road (class C at 60 km/h, passive half car: body velocity 0.09 m/s, stroke velocity 0.23 m/s,
#: stroke 11 mm, wheel velocity 0.22 m/s, body acceleration 0.9-1.5 m/s^2), 4 % on class A.
SENSOR_NOISE: dict[str, float] = {
    "body_velocity": 1e-3,
    "stroke_velocity": 2e-3,
    "stroke": 1e-4,
    "wheel_velocity": 2e-3,
    "body_acc": 1e-2,
}
#: The ISO 8608 reference spatial frequency n0 (cycles/m).
ISO_N0 = 0.1


class _DesignRoad(TypedDict):
    road_class: str
    speed_kmh: float


#: The road the LQG's filter is designed for when the environment does not say (its defaults).
DEFAULT_DESIGN_ROAD: _DesignRoad = {"road_class": "C", "speed_kmh": 60.0}

_LQR_TERMS = ("heave", "pitch", "roll", "tyre", "travel")
_LQG_DESIGN = ("process_noise_scale", "measurement_noise_scale")
_LQG_ROAD = ("gd_n0", "speed_kmh")


def _law(name: str) -> dict[str, Any]:
    try:
        return REGISTRY[name]
    except KeyError:
        raise ValueError(f"invalid `name`: unknown law {name!r}; known: {', '.join(NAMES)}") from None


def describe(name: str) -> dict[str, Any]:
    """Equations, definition, parameters (with defaults), signals and needs of a law."""
    law = dict(_law(name))
    law["parameters"] = dict(law["parameters"])
    if law["designed"]:
        law["parameters"]["weights"] = "the environment's reward weights"
    if name == "clipped_lqg":
        law["parameters"]["gd_n0, speed_kmh"] = "the environment's road (class and speed)"
    return law


def names_for(env_kwargs: Mapping[str, Any]) -> tuple[str, ...]:
    """The laws of :data:`NAMES` that an environment made with `env_kwargs` gives something to:
    every one, but the preview laws only with a preview (``preview_distance > 0``)."""
    preview = float(env_kwargs.get("preview_distance") or 0.0) > 0
    return tuple(name for name in NAMES if preview or name not in PREVIEW_NAMES)


def required_env_kwargs(name: str) -> dict[str, Any]:
    """The environment keywords a law needs (``observation_mode="full"`` for a full-state law)."""
    return {"observation_mode": "full"} if _law(name)["needs"] in ("full_state", "preview") else {}


#: The public facts of an environment a policy is built from.
ENV_FACTS = (
    "model",
    "params",
    "observation_names",
    "normalize_actions",
    "action_mode",
    "observation_mode",
    "reward_weights",
    "travel_limit",
    "damper_model",
    "compression_ratio",
    "mr_force_scale",
    "observation_delay",
    "control_dt",
    "physics_dt",
    "speed_range",
    "preview_distance",
    "preview_spacing",
)


def env_facts(env: Any) -> dict[str, Any]:
    """The facts of :data:`ENV_FACTS` of a suspension_gym environment: a single env or the native
    vector env (behind any wrappers), or a gymnasium vector env of single envs (``sync`` or
    ``async``, read through its ``get_attr``)."""
    unwrapped = getattr(env, "unwrapped", env)
    if all(hasattr(unwrapped, name) for name in ENV_FACTS):
        return {name: getattr(unwrapped, name) for name in ENV_FACTS}
    get_attr = getattr(unwrapped, "get_attr", None)
    if callable(get_attr):
        try:
            return {name: get_attr(name)[0] for name in ENV_FACTS}
        except AttributeError:
            pass
    raise ValueError(
        "invalid `env`: not a suspension_gym environment; pass a single env "
        '(gym.make), the native vector env (gym.make_vec(..., vectorization_mode="vector_entry_point")) '
        "or a sync/async gymnasium vector env of suspension_gym envs"
    )


def _shape(model: str) -> dict[str, Any]:
    for shape in _core.model_shapes():
        if shape["name"] == model:
            return shape
    raise ValueError(f"invalid `model`: unknown model {model!r}")


def _corners(model: str) -> list[tuple[str, str]]:
    """(corner suffix, its axle's parameter suffix) per damper."""
    shape = _shape(model)
    corners = list(shape["corner_suffixes"])
    axles = shape.get("axle_suffixes", corners)
    wheel_axle = shape.get("wheel_axle", range(len(corners)))
    return [(corner, axles[axle]) for corner, axle in zip(corners, wheel_axle)]


def _lqr_terms(model: str) -> tuple[str, ...]:
    motions = _shape(model)["body_motions"]
    return tuple(t for t in _LQR_TERMS if t not in ("pitch", "roll") or t in motions)


def law_gains(name: str, model: str = "half") -> tuple[str, ...]:
    """The names of the gains of law `name` for `model`: what the tuner tunes and the report
    lists (see the module's docstring); every one a keyword of :func:`make`."""
    law = _law(name)

    def per_damper(*kinds: str) -> tuple[str, ...]:
        return tuple(f"{k}{corner}" for k in kinds for corner, _ in _corners(model))

    if law["designed"]:
        names = ("force_weight",) + tuple(f"weight_{t}" for t in _lqr_terms(model))
        return names + (("process_noise_scale",) if name == "clipped_lqg" else ())
    if name == "passive":
        return per_damper("c_sky")
    registry = tuple(p for p in law["parameters"] if p not in ("c_passive", "printed_sign"))
    extra = {"skyhook_continuous": ("c_sky",), "groundhook_continuous": ("c_gnd",)}.get(name, ())
    return registry + per_damper(*extra, "c_on")


def thesis_gains(name: str, env: Any) -> dict[str, float]:
    """The thesis' (default) value of each of :func:`law_gains` for `env`'s vehicle and reward."""
    facts = env_facts(env)
    model, params = facts["model"], facts["params"]
    law = _law(name)
    out: dict[str, float] = {}
    corners = dict(_corners(model))
    for gain in law_gains(name, model):
        if gain in law["parameters"]:
            out[gain] = float(law["parameters"][gain])
        elif gain.startswith("weight_"):
            out[gain] = float(facts["reward_weights"].get(gain[len("weight_") :], 0.0))
        elif gain in _LQG_DESIGN:
            out[gain] = 1.0
        else:
            kind, corner = next((k, c) for k in ("c_sky", "c_gnd", "c_on") for c in corners if gain == f"{k}{c}")
            out[gain] = float(params[f"{'c_max' if kind == 'c_on' else kind}{corners[corner]}"])
    return out


#: Significant digits a designed gain keeps (:func:`portable`): the LQR's, and the LQG filter's.
#: Measured on one machine over the OpenBLAS kernels it can run (OPENBLAS_CORETYPE: Haswell, Zen,
#: Sandybridge, Nehalem, Prescott, Core2, Bulldozer...): the LQR gains agree to 9 digits; the
#: filter's discrete Riccati equation is ill-conditioned, its gains differ by up to 1e-9 relative,
#: and agree to 6 digits on every AVX kernel (the full car's thesis design not on the SSE-only ones).
DESIGN_DIGITS, FILTER_DIGITS = 9, 6


def portable(matrix: np.ndarray, digits: int = DESIGN_DIGITS) -> np.ndarray:
    """`matrix` rounded to `digits` significant digits. The Riccati solvers run on the BLAS of
    the machine (OpenBLAS picks its kernels by CPU), whose results differ in the last bits from one
    CPU to another; rounded, a design is the same number everywhere (but for a value within that
    difference of a rounding boundary), and so are the episodes and recorded reports made with it.
    Not so for the full car's filter between OpenBLAS' Haswell and SkylakeX kernels (1.7e-6
    relative): ``make test`` pins the Haswell kernel. The Rust core's designs
    (``_core.lqr_design``, ``_core.kalman_gain``: a fixed order of operations, the same number on
    every CPU) need no rounding; using them here means regenerating the recorded reports."""
    flat = [float(f"{v:.{digits}g}") for v in np.asarray(matrix, dtype=np.float64).ravel()]
    return np.asarray(flat, dtype=np.float64).reshape(np.shape(matrix))


def _riccati(
    model: str, params: dict[str, float] | None, weights: dict[str, float] | None, travel_limit: float, force_weight: float
) -> dict[str, np.ndarray]:
    """The LQR design of the linear active suspension: ``a``, ``b``, ``r`` (the force's cost
    with the output terms), ``p`` (the continuous-time Riccati solution) and ``gain`` (unrounded)."""
    from scipy.linalg import solve_continuous_are

    a, b, c, d, outputs = _core.linear_model(model, params, travel_limit)
    if weights is None:
        weights = _core.default_reward_weights(model)
    # heave_acc, pitch_acc (roll_acc): their motion's weight; per wheel: the tyre's and the travel's.
    q = np.array(
        [
            weights.get(o.removesuffix("_acc") if o.endswith("_acc") else "tyre" if o.startswith("tyre") else "travel", 0.0)
            for o in outputs
        ]
    )
    if not (force_weight > 0 and np.isfinite(force_weight)):
        raise ValueError(f"invalid `force_weight`: must be a finite number > 0, got {force_weight}")
    if not np.all(np.isfinite(q) & (q >= 0)):
        raise ValueError(f"invalid `weights`: must be finite numbers >= 0, got {weights}")
    qy = np.diag(q)
    big_q = c.T @ qy @ c
    big_r = d.T @ qy @ d + force_weight * np.eye(b.shape[1])
    cross = c.T @ qy @ d
    p = solve_continuous_are(a, b, big_q, big_r, s=cross)
    return {"a": a, "b": b, "r": big_r, "p": p, "gain": np.linalg.solve(big_r, b.T @ p + cross.T)}


def lqr_gain(
    model: str = "half",
    params: dict[str, float] | None = None,
    weights: dict[str, float] | None = None,
    travel_limit: float = 0.1,
    force_weight: float = LQR_FORCE_WEIGHT,
) -> np.ndarray:
    """The clipped LQR's gain K (n_dampers x state length) for a vehicle.

    The linear model and its cost outputs come from the Rust core; the Riccati equation is
    solved with scipy (design-time maths), the gain rounded (:func:`portable`). ``weights`` are
    reward weights (default: the
    environment's defaults); per-wheel outputs share their term's weight.
    """
    return portable(_riccati(model, params, weights, travel_limit, force_weight)["gain"])


def wheel_lags(model: str, params: dict[str, float]) -> tuple[list[float], list[int]]:
    """How far behind the front axle each wheel runs on its track (m: 0 at the front, the
    wheelbase at the rear), and its track (0: the only or the left one, 1: the right one)."""
    shape = _shape(model)
    wheelbase = params.get("cg_to_front_axle", 0.0) + params.get("cg_to_rear_axle", 0.0)
    lags = [wheelbase * axle for axle in shape["wheel_axle"]]
    tracks = [1 if corner.endswith("_right") else 0 for corner in shape["corner_suffixes"]]
    return lags, tracks


def preview_lqr_design(
    model: str = "half",
    params: dict[str, float] | None = None,
    weights: dict[str, float] | None = None,
    travel_limit: float = 0.1,
    force_weight: float = LQR_FORCE_WEIGHT,
    speed: float = 60.0 / 3.6,
    preview_spacing: float = 0.25,
    preview_samples: int = 0,
) -> dict[str, np.ndarray]:
    """The clipped preview LQR's design: ``{"gain": K, "preview_gain": G}``, the force
    ``u = -K (x - x_eq) - G p`` for the preview entries ``p`` (the observation's order: per track
    the heights at 1, 2, ... ``preview_samples`` spacings ahead of its front wheel, relative to
    the road under it) at ``speed`` (m/s).

    Hac (1992), continuous time: with ``E = -d x_eq / d r`` the road's input to the deviation
    from equilibrium (``dx_dev/dt = A x_dev + B u + E dr/dt``; ``-_core.sensor_model(...)["e"]``),
    ``A_c = A - B K`` and ``P`` :func:`lqr_gain`'s Riccati solution, the optimal force for a
    known road velocity ``w_j(t + tau)`` at wheel j is ``-K x - R^-1 B' s`` with
    ``s = sum_j int_0^inf exp(A_c' tau) P E_j w_j(t + tau) dtau``. The road is linear between
    the samples (the conditional mean of a road whose height is integrated white noise, ISO 8608
    with waviness 2), and its velocity zero in expectation where nothing is seen: beyond the
    preview, and at a rear wheel over the wheelbase behind the front one (a memoryless law does
    not see it). Wheel j, ``lag_j`` behind the front axle, crosses the segment between the
    samples k and k + 1 of its track during ``tau`` in ``[(k s + lag_j) / V, ((k + 1) s + lag_j) / V]``,
    at the road velocity ``V (p_(k+1) - p_k) / s``. K and G are rounded (:func:`portable`).
    With no samples G is empty and the law is the clipped LQR."""
    from scipy.linalg import expm

    if not (speed > 0 and np.isfinite(speed)):
        raise ValueError(f"invalid `speed`: must be a finite number > 0 (m/s), got {speed}")
    if not (preview_spacing > 0 and np.isfinite(preview_spacing)):
        raise ValueError(f"invalid `preview_spacing`: must be a finite number > 0 (m), got {preview_spacing}")
    if preview_samples < 0:
        raise ValueError(f"invalid `preview_samples`: must be >= 0, got {preview_samples}")
    design = _riccati(model, params, weights, travel_limit, force_weight)
    a, b, p, gain = design["a"], design["b"], design["p"], design["gain"]
    n = int(preview_samples)
    # The preset's parameters with `params`' overrides (the wheelbase may be the preset's).
    lags, tracks = wheel_lags(model, _core.vehicle_params(model, None, params))
    wheels = b.shape[1]
    n_tracks = max(tracks) + 1
    preview_gain = np.zeros((wheels, n_tracks * n))
    if n:
        closed_t = (a - b @ gain).T
        # The deviation x - x_eq(r) moves with the road as -d x_eq / d r times its velocity.
        road = -_core.sensor_model(model, params)["e"]
        # R^-1 B' (A_c')^-1: int_t0^t1 exp(A_c' tau) dtau = (A_c')^-1 (exp(A_c' t1) - exp(A_c' t0)).
        front = np.linalg.solve(design["r"], b.T) @ np.linalg.inv(closed_t)
        step = expm(closed_t * preview_spacing / speed)
        for j in range(wheels):
            # exp(A_c' tau) P E_j at the sample times of wheel j: tau_k = (k s + lag_j) / V.
            at = [expm(closed_t * lags[j] / speed) @ p @ road[:, j]]
            for _ in range(n):
                at.append(step @ at[-1])
            # The force per unit road velocity over segment k, times V / s (the velocity per
            # height difference), integrated over its dtau: V / s * (at[k+1] - at[k]).
            segment = [speed / preview_spacing * front @ (at[k + 1] - at[k]) for k in range(n)]
            # p_k enters segment k - 1 with + and segment k with -; p_0 = 0.
            for k in range(1, n + 1):
                after = segment[k] if k < n else 0.0
                preview_gain[:, tracks[j] * n + k - 1] += segment[k - 1] - after
    return {"gain": portable(gain), "preview_gain": portable(preview_gain)}


def road_velocity_intensity(gd_n0: float, speed_kmh: float) -> float:
    """Intensity q (m^2/s) of the white noise that the road velocity under a tyre is, for an
    ISO 8608 road of ``gd_n0`` (Gd(n0), m^3) driven at ``speed_kmh``.

    With waviness w = 2 (thesis eq 5.5, Table 5.3; ISO 8608) the height PSD is
    Gd(n) = Gd(n0) (n0 / n)^2 over spatial frequency n (cycles/m). At speed V (m/s) the temporal
    frequency is f = n V and the one-sided temporal PSD of the height is Gd(f / V) / V, so that
    of the velocity dz/dt is (2 pi f)^2 Gd(f / V) / V = 4 pi^2 Gd(n0) n0^2 V: flat, the road
    height is integrated white noise. A white noise w with E[w(t) w(t + tau)] = q delta(tau)
    has the two-sided PSD q, i.e. the one-sided 2 q, hence q = 2 pi^2 Gd(n0) n0^2 V.
    """
    if not (gd_n0 >= 0 and math.isfinite(gd_n0)):
        raise ValueError(f"invalid `gd_n0`: must be a finite number >= 0 (m^3), got {gd_n0}")
    if not (speed_kmh > 0 and math.isfinite(speed_kmh)):
        raise ValueError(f"invalid `speed_kmh`: must be a finite number > 0, got {speed_kmh}")
    return 2.0 * math.pi**2 * gd_n0 * ISO_N0**2 * (speed_kmh / 3.6)


def design_road(env: Any) -> dict[str, float]:
    """The road the LQG's filter is designed for in `env`: ``{"gd_n0": m^3, "speed_kmh": km/h}``
    from the keywords the env was made with (its gymnasium ``spec``): ``gd_n0``, else
    ``thesis_k`` (Gd(n0) = 2^(2k-1) 1e-6 m^3, eqs 5.12-5.13), else the mean Gd(n0) of the
    ``road_class_choices`` (a mixture of white noises is a white noise of the mean intensity),
    else ``road_class``; and ``speed_kmh``, or the middle of ``speed_kmh_range`` (the intensity
    is linear in the speed). Missing keywords take the env's defaults (class C, 60 km/h); a
    bump or flat road takes class C at the env's speed (the filter needs some process noise)."""
    kwargs = spec_kwargs(env)
    if kwargs.get("road", "iso8608") != "iso8608":
        gd_n0 = _core.class_gd_n0(DEFAULT_DESIGN_ROAD["road_class"])
    elif kwargs.get("gd_n0") is not None:
        gd_n0 = float(kwargs["gd_n0"])
    elif kwargs.get("thesis_k") is not None:
        gd_n0 = 2.0 ** (2 * int(kwargs["thesis_k"]) - 1) * 1e-6
    elif kwargs.get("road_class_choices"):
        gd_n0 = float(np.mean([_core.class_gd_n0(c) for c in kwargs["road_class_choices"]]))
    else:
        gd_n0 = _core.class_gd_n0(kwargs.get("road_class") or DEFAULT_DESIGN_ROAD["road_class"])
    if kwargs.get("speed_kmh_range") is not None:
        low, high = kwargs["speed_kmh_range"]
        speed = 0.5 * (float(low) + float(high))
    else:
        speed = float(kwargs.get("speed_kmh") or DEFAULT_DESIGN_ROAD["speed_kmh"])
    return {"gd_n0": gd_n0, "speed_kmh": speed}


def lqg_filter_gain(
    model: str = "half",
    params: dict[str, float] | None = None,
    control_dt: float = 0.01,
    gd_n0: float | None = None,
    speed_kmh: float = 60.0,
    process_noise_scale: float = 1.0,
    measurement_noise_scale: float = 1.0,
) -> np.ndarray:
    """The clipped LQG's filter gain L (state length x 5 n_dampers): the steady-state Kalman
    gain of the correction ``e += L (y - h(e, c))`` (see ``env_core::control::lqg``).

    The filter estimates the deviation e = x - E r of the state from the static equilibrium on
    the road under the tyres (the sensors see no absolute height), which obeys the model with
    the road at zero, driven by the road velocity: de/dt = A e + B u - E dr/dt, sensors
    y = C e + D u (``_core.sensor_model``, read off the core's equations), where the damper
    force u = c V_rel is the filter's known input (in Rust the prediction integrates the
    model's own equations under the damping in effect). Each tyre's road velocity is white
    noise of intensity ``process_noise_scale *`` :func:`road_velocity_intensity` (``gd_n0``
    default: class C). The rear tyre's road is the front's delayed by wheelbase / speed; the
    filter treats the two as independent: over one control step (10 ms, against delays of
    0.1-0.25 s at 40-100 km/h) the rear's road velocity is uncorrelated with the front's
    present one, and using the front's past would need a delay line of
    wheelbase / (speed * control_dt) states in the filter (a preview controller, which the
    clipped LQR is not). Sensor noise: :data:`SENSOR_NOISE` times ``measurement_noise_scale``.

    The body accelerations get no gain (zero columns): given the damping in effect they are a
    combination of the strokes and stroke velocities (M a = -sum(k_s D + c V_rel)), so they
    tell the filter nothing new, and a fixed gain that weighed them as independent would be
    tuned to one damping's combination and destabilise the estimate at others (the error
    dynamics (I - L C) Phi(c) then stay stable for every damping in [c_min, c_max]; see
    tests/policies/test_lqg.py). The model is discretised over ``control_dt`` exactly (Van Loan's matrix
    exponential for the process-noise covariance) and the discrete algebraic Riccati equation
    solved with scipy for the a-priori covariance P; L = P C^T (C P C^T + R)^-1, rounded
    (:func:`portable`).
    """
    from scipy.linalg import expm, solve_discrete_are

    for label, value in [
        ("process_noise_scale", process_noise_scale),
        ("measurement_noise_scale", measurement_noise_scale),
        ("control_dt", control_dt),
    ]:
        if not (value > 0 and math.isfinite(value)):
            raise ValueError(f"invalid `{label}`: must be a finite number > 0, got {value}")
    m = _core.sensor_model(model, params)
    a, c, e = m["a"], m["c"], m["e"]
    names = m["sensor_names"]
    used = [i for i, name in enumerate(names) if not name.startswith("body_acc")]
    q = process_noise_scale * road_velocity_intensity(_core.class_gd_n0("C") if gd_n0 is None else gd_n0, speed_kmh)
    noise = -e  # the road velocity enters the deviation through -E
    n = a.shape[0]
    van_loan = expm(np.block([[-a, q * noise @ noise.T], [np.zeros((n, n)), a.T]]) * control_dt)
    phi = van_loan[n:, n:].T
    q_d = phi @ van_loan[:n, n:]
    q_d = 0.5 * (q_d + q_d.T)
    signal_of = {f"{s}{corner}": s for s in SENSOR_NOISE for corner, _ in _corners(model)}
    sigma = np.array([SENSOR_NOISE[signal_of[names[i]]] for i in used]) * measurement_noise_scale
    r = np.diag(sigma**2)
    h = c[used]
    p = solve_discrete_are(phi.T, h.T, q_d, r)
    s = h @ p @ h.T + r
    gain = np.zeros((n, len(names)))
    gain[:, used] = np.linalg.solve(s, h @ p).T
    return portable(gain, FILTER_DIGITS)


def lqg_design(
    model: str = "half",
    params: dict[str, float] | None = None,
    weights: dict[str, float] | None = None,
    travel_limit: float = 0.1,
    force_weight: float = LQR_FORCE_WEIGHT,
    control_dt: float = 0.01,
    gd_n0: float | None = None,
    speed_kmh: float = 60.0,
    process_noise_scale: float = 1.0,
    measurement_noise_scale: float = 1.0,
) -> dict[str, np.ndarray]:
    """The clipped LQG's design: ``{"gain": K, "filter_gain": L}`` (:func:`lqr_gain`,
    :func:`lqg_filter_gain`)."""
    return {
        "gain": lqr_gain(model, params, weights, travel_limit, force_weight),
        "filter_gain": lqg_filter_gain(model, params, control_dt, gd_n0, speed_kmh, process_noise_scale, measurement_noise_scale),
    }


# --- tuned gains -----------------------------------------------------------------------------


def tuned_gains_path() -> pathlib.Path:
    """The shipped tuned-gains file (package data, :func:`suspension_gym.data.tuned_gains_file`)."""
    return data.tuned_gains_file()


@functools.lru_cache(maxsize=8)
def _read(path: str, mtime: float) -> dict[str, Any]:
    with open(path, encoding="utf-8") as f:
        data = json.load(f)
    if not isinstance(data, dict) or not isinstance(data.get("entries"), list):
        raise ValueError(f"invalid tuned-gains file {path}: no list of entries")
    return data


def load_tuned_gains(path: str | pathlib.Path | None = None) -> dict[str, Any]:
    """The tuned-gains file (default: the shipped one) as written by ``python -m suspension_gym.tune``."""
    path = pathlib.Path(path) if path is not None else tuned_gains_path()
    if not path.exists():
        raise ValueError(f"no tuned gains: {path} does not exist; write it with `python -m suspension_gym.tune`")
    return _read(str(path), path.stat().st_mtime)


def same_weights(a: Mapping[str, float], b: Mapping[str, float]) -> bool:
    """Whether two reward-weight dicts are the same weights (a missing term weighs 0)."""
    return all(math.isclose(float(a.get(k, 0.0)), float(b.get(k, 0.0)), rel_tol=1e-12, abs_tol=0.0) for k in set(a) | set(b))


def spec_kwargs(env: Any) -> dict[str, Any]:
    """The keywords `env` (single or vector, behind any wrappers) was made with: its gymnasium
    ``spec``'s; empty for an env made without one."""
    spec = getattr(env, "spec", None) or getattr(getattr(env, "unwrapped", env), "spec", None)
    return dict(getattr(spec, "kwargs", None) or {})


def _canonical(value: Any) -> Any:
    """`value` with numbers as floats and sequences as lists, recursively (numpy scalars and
    arrays included), so that keywords given as ``(0, 150)`` and recorded as ``[0.0, 150.0]``
    compare equal."""
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_canonical(v) for v in value]
    if isinstance(value, (bool, np.bool_, str)) or value is None:
        return value.item() if isinstance(value, np.bool_) else value
    if isinstance(value, (int, float, np.integer, np.floating)):
        return float(value)
    return value


def _tuned_entry(
    model: str,
    reward_weights: Mapping[str, float] | None,
    path: str | pathlib.Path | None,
    env_kwargs: Mapping[str, Any] | None = None,
) -> tuple[dict[str, Any], pathlib.Path]:
    """The entry of `model` and `reward_weights` tuned for the environment made with
    `env_kwargs`: of the entries whose own ``env_kwargs`` (a track's, see
    :mod:`suspension_gym.benchmark.tracks`) the env was made with, the one that names most
    (the model's own entry names none)."""
    path = pathlib.Path(path) if path is not None else tuned_gains_path()
    data = load_tuned_gains(path)
    weights = dict(reward_weights) if reward_weights is not None else _core.default_reward_weights(model)
    made_with = dict(env_kwargs or {})
    fitting = [
        entry
        for entry in data["entries"]
        if entry.get("model") == model
        and same_weights(entry.get("reward_weights", {}), weights)
        and all(k in made_with and _canonical(made_with[k]) == _canonical(v) for k, v in entry.get("env_kwargs", {}).items())
    ]
    if fitting:
        return max(fitting, key=lambda e: len(e.get("env_kwargs", {}))), path
    tuned = "; ".join(f"{e.get('model')} car with {e.get('reward_weights')}" for e in data["entries"]) or "nothing"
    raise ValueError(
        f"invalid `gains`: no gains were tuned for the {model} car with reward weights {weights} "
        f"(in {path}: {tuned}); tune them with `python -m suspension_gym.tune --model {model} "
        f'--reward-weights {",".join(f"{k}={v:g}" for k, v in weights.items())}`, or use gains="thesis"'
    )


def tuned_gains(
    model: str = "half",
    reward_weights: Mapping[str, float] | None = None,
    path: str | pathlib.Path | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The gains tuned for `model` and `reward_weights` (default: the model's default weights)
    in an environment made with `env_kwargs` (a track's gains where the env is the track's), with
    their provenance, for the report: ``{"model", "reward_weights", "preset", "track",
    "gains": {law: {gain: value}}, "thesis_gains": {law: {gain: value}}, "validation": {law:
    {...}} (the validation returns of thesis and tuned gains and their 95 % intervals), "recipe"
    (command, seeds, conditions, optimiser, budget), "versions", "path"}``. ValueError if none
    were tuned for them."""
    entry, path = _tuned_entry(model, reward_weights, path, env_kwargs)
    laws = entry["laws"]
    return {
        "model": entry["model"],
        "reward_weights": entry["reward_weights"],
        "preset": entry.get("preset"),
        "track": entry.get("track"),
        "gains": {law: dict(v["gains"]) for law, v in laws.items()},
        "thesis_gains": {law: dict(v.get("thesis_gains", {})) for law, v in laws.items()},
        "validation": {law: dict(v.get("validation", {})) for law, v in laws.items()},
        "search": {law: dict(v.get("search", {})) for law, v in laws.items()},
        "recipe": entry.get("recipe", {}),
        "versions": entry.get("versions", {}),
        "path": str(path),
    }


def _tuned_for(
    name: str, facts: dict[str, Any], path: str | pathlib.Path | None, env_kwargs: Mapping[str, Any]
) -> dict[str, float]:
    entry, path = _tuned_entry(facts["model"], facts["reward_weights"], path, env_kwargs)
    if name not in entry["laws"]:
        where = f"--track {entry['track']}" if entry.get("track") else f"--model {facts['model']}"
        raise ValueError(
            f"invalid `gains`: {path} has no tuned gains of {name!r} for the {facts['model']} car with "
            f"reward weights {facts['reward_weights']}{' on the ' + entry['track'] + ' track' if entry.get('track') else ''} "
            f"(tuned: {', '.join(entry['laws'])}); run `python -m suspension_gym.tune {where} --laws {name}`"
        )
    recorded = entry.get("vehicle_params", {})
    differ = [k for k, v in recorded.items() if not math.isclose(float(facts["params"].get(k, math.nan)), float(v))]
    env = entry.get("env", {})
    differ += [k for k, v in env.items() if k in facts and not math.isclose(float(facts[k]), float(v))]
    if differ:
        tuned_for = ", ".join(f"{k}={recorded.get(k, env.get(k))}" for k in differ)
        this = ", ".join(f"{k}={facts['params'].get(k, facts.get(k))}" for k in differ)
        raise ValueError(
            f"invalid `gains`: the gains in {path} were tuned for another vehicle or environment "
            f"({tuned_for}); this env has {this}"
        )
    return dict(entry["laws"][name]["gains"])


class Policy:
    """A control law acting on observations, with the Stable-Baselines3 ``predict`` signature.

    ``gains``: ``"thesis"`` (default) or ``"tuned"`` (see the module's docstring); ``gains_file``
    reads the tuned gains from another file than the shipped one. ``params`` override single
    gains and parameters. The clipped LQG keeps a state per observation row (its filter's
    estimate, in Rust): see :meth:`predict`.
    """

    def __init__(
        self, name: str, env: Any, gains: str = "thesis", gains_file: str | pathlib.Path | None = None, **params: Any
    ) -> None:
        facts = env_facts(env)
        if facts["action_mode"] != "damping":
            raise ValueError(
                f"invalid `env`: the laws command the damping, and this env takes forces "
                f"(action_mode={facts['action_mode']!r}); make it with action_mode='damping'"
            )
        law = _law(name)
        if gains not in GAINS:
            raise ValueError(f"invalid `gains`: must be one of {', '.join(map(repr, GAINS))}, got {gains!r}")
        self.name = name
        self.gains_kind = gains
        self.model: str = facts["model"]
        self.observation_names = tuple(facts["observation_names"])
        self.normalize_actions = bool(facts["normalize_actions"])
        self.observation_mode: str = facts["observation_mode"]
        base = _tuned_for(name, facts, gains_file, spec_kwargs(env)) if gains == "tuned" else {}
        self.params = {**base, **params}
        damper_gains = {f"{k}{corner}" for k in ("c_sky", "c_gnd", "c_on") for corner, _ in _corners(self.model)}
        rust_gains = {k: v for k, v in self.params.items() if k in damper_gains}
        rest = {k: v for k, v in self.params.items() if k not in damper_gains}
        gain = filter_gain = preview_gain = None
        law_params = rest
        if law["designed"]:
            terms = _lqr_terms(self.model)
            allowed = {"force_weight", "weights", *(f"weight_{t}" for t in terms)}
            if name == "clipped_lqg":
                allowed |= {*_LQG_DESIGN, *_LQG_ROAD}
            unknown = set(rest) - allowed
            if unknown:
                raise ValueError(
                    f"invalid `{min(unknown)}`: {name} takes {', '.join(sorted(allowed))} "
                    f"and the law gains {', '.join(sorted(damper_gains))}"
                )
            weights = dict(rest.get("weights") or facts["reward_weights"])
            weights.update({t: float(rest[f"weight_{t}"]) for t in terms if f"weight_{t}" in rest})
            force_weight = float(rest.get("force_weight", REGISTRY[name]["parameters"]["force_weight"]))
            if name != "clipped_preview_lqr":
                gain = lqr_gain(self.model, facts["params"], weights, facts["travel_limit"], force_weight)
            else:  # its design solves the same Riccati equation once for both gains
                tracks = 2 if any(n.startswith("preview_right_") for n in self.observation_names) else 1
                samples = sum(n.startswith("preview_") for n in self.observation_names) // tracks
                low, high = facts["speed_range"]
                design = preview_lqr_design(
                    self.model,
                    facts["params"],
                    weights,
                    facts["travel_limit"],
                    force_weight,
                    speed=0.5 * (low + high),
                    preview_spacing=float(facts["preview_spacing"]),
                    preview_samples=samples,
                )
                gain, preview_gain = design["gain"], design["preview_gain"]
                self.preview_gain = preview_gain
            if name == "clipped_lqg":
                road = {**design_road(env), **{k: float(rest[k]) for k in _LQG_ROAD if k in rest}}
                self.design_road = road
                filter_gain = lqg_filter_gain(
                    self.model,
                    facts["params"],
                    float(facts["control_dt"]),
                    road["gd_n0"],
                    road["speed_kmh"],
                    float(rest.get("process_noise_scale", 1.0)),
                    float(rest.get("measurement_noise_scale", 1.0)),
                )
                self.filter_gain = filter_gain
            self.gain = gain
            law_params = {}
        self._policy = _core.Policy(
            name,
            {**facts, "observation_names": list(self.observation_names)},
            law_params,
            None if gain is None else gain.ravel().tolist(),
            None if filter_gain is None else filter_gain.ravel().tolist(),
            rust_gains,
            None if preview_gain is None else preview_gain.ravel().tolist(),
        )

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """The environment keywords this policy's observations and actions need."""
        return {"normalize_actions": self.normalize_actions, "observation_mode": self.observation_mode}

    @property
    def native(self) -> _core.Policy:
        """The law in Rust, which the native vector env can step whole episodes with
        (:meth:`suspension_gym.envs.vector.SemiActiveVectorEnv.run_episodes`)."""
        return self._policy

    @property
    def is_stateful(self) -> bool:
        """Whether the policy keeps a state between calls (the clipped LQG's filter estimates)."""
        return self._policy.is_stateful

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Actions (float32) for one observation ``(obs_dim,)`` or a batch ``(N, obs_dim)``, and
        the policy's state: None for the memoryless laws; for the clipped LQG its filter's
        estimates ``(N, state length)`` (each row's deviation from equilibrium on the road).

        The LQG keeps its estimates per row itself: with ``state=None`` it continues from them.
        They start afresh at the first call, for every row when the number of rows changes, for
        the rows flagged by ``episode_start`` (one bool per row or one for all, as
        Stable-Baselines3 passes it), and for a row whose velocities and damping entries are all
        exactly zero, which is what the env observes at every episode start, at rest with the
        dampers at c_min (so an autoreset restarts the filter even when nobody flags it). A ``state`` returned earlier continues
        from that state instead. Every row must continue its own episode from one call to the
        next (the vector envs' rows do).
        """
        if state is not None and self._policy.is_stateful:
            state = np.asarray(state, dtype=float)
            width = len(_shape(self.model)["state_names"])
            if state.ndim != 2 or state.shape[1] != width:
                raise ValueError(
                    f"invalid `state`: must be the (N, {width}) estimates a previous predict returned, got shape {state.shape}"
                )
            self._policy.set_estimates(state.tolist())
        actions = self._policy.act(observation, episode_start)
        return actions, self._policy.estimates()

    def reset(self) -> None:
        """Forget the state: the next call starts every row's episode afresh."""
        self._policy.reset()

    def __call__(self, observation: Any) -> np.ndarray:
        return self._policy.act(observation)

    def __repr__(self) -> str:
        return f"Policy({self.name!r}, model={self.model!r}, gains={self.gains_kind!r}, params={self.params})"


def make(name: str, env: Any, gains: str = "thesis", **params: Any) -> Policy:
    """The baseline policy ``name`` for ``env`` (single env, native vector env, or a gymnasium
    vector env of suspension_gym envs) with the thesis' gains or, with ``gains="tuned"``, the
    shipped tuned gains of the env's model and reward weights (ValueError if none were tuned for
    them; ``gains_file=`` names another file); ``params`` override single gains and parameters
    (see :func:`describe` and :func:`law_gains`)."""
    return Policy(name, env, gains=gains, **params)
