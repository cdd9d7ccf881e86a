"""suspension_gym: a Gymnasium-compatible, Rust-core simulator of a semi-active suspension.

The physics (quarter, half and full car, ISO 8608 and bump roads, the classical semi-active laws,
metrics) lives in the Rust crate ``env-core``; this package wraps it.

>>> import suspension_gym
>>> res = suspension_gym.simulate(model="half", road="bump", speed_kmh=60,
...                               controller="skyhook_on_off", tire_liftoff=False)
>>> round(res["metrics"]["heave_peak"] * 1000, 1)  # peak body displacement (mm)
1.2
"""

from __future__ import annotations

from typing import Any

from gymnasium.envs.registration import register, registry

from . import _core, errors, roads
from ._core import __version__
from .integrations import ray_registry as _ray_registry

__all__ = [
    "simulate",
    "roads",
    "errors",
    "vehicle_params",
    "baselines",
    "benchmark",
    "HALF_CAR_ID",
    "QUARTER_CAR_ID",
    "FULL_CAR_ID",
    "ENV_IDS",
    "MODEL_NAMES",
    "__version__",
]

#: Gymnasium id of the 4-DOF half car.
HALF_CAR_ID = "suspension_gym/SemiActiveHalfCar-v0"
#: Gymnasium id of the 2-DOF quarter car.
QUARTER_CAR_ID = "suspension_gym/SemiActiveQuarterCar-v0"
#: Gymnasium id of the 7-DOF full car (heave, pitch, roll; two-track roads).
FULL_CAR_ID = "suspension_gym/SemiActiveFullCar-v0"
#: The Gymnasium id of each model (the names of ``_core.model_shapes()``).
ENV_IDS = {"quarter": QUARTER_CAR_ID, "half": HALF_CAR_ID, "full": FULL_CAR_ID}
#: What the models read like in reports, per Gymnasium id.
MODEL_NAMES = {env_id: f"{model} car" for model, env_id in ENV_IDS.items()}

for _model, _id in ENV_IDS.items():
    _single, _vector = f"SemiActive{_model.title()}CarEnv", f"{_model.title()}CarVectorEnv"
    if _id not in registry:
        # No max_episode_steps: the environment truncates itself at `episode_duration`, so that
        # it knows its last step and reports the episode's metrics there.
        register(
            id=_id,
            entry_point=f"suspension_gym.envs:{_single}",
            vector_entry_point=f"suspension_gym.envs:{_vector}",
        )
# RLlib's env runners make the ids too (Ray Tune's registry ships them; Ray is not imported here).
_ray_registry.install(tuple(ENV_IDS.values()))


def simulate(**kwargs: Any) -> dict[str, Any]:
    """Run a closed-loop simulation entirely in Rust and return its time series and metrics.

    The control law is evaluated at every integration step. Keywords (defaults in brackets):

    - ``model``: ``"quarter"``, ``"half"`` or ``"full"`` [``"half"``]
    - ``preset``: ``"thesis_quarter"`` / ``"thesis_half"`` / ``"thesis_full"`` [the model's
      thesis preset];
      ``params``: dict of parameter overrides (see :func:`vehicle_params` for the names)
    - ``road``: ``"iso8608"``, ``"bump"`` or ``"flat"`` [``"iso8608"``]
    - ISO road: ``road_class`` A-H [``"C"``] or ``gd_n0`` (m^3) or ``thesis_k`` (3-9, eq 5.13);
      ``waviness`` [2], ``n_min`` / ``n_max`` (cycles/m) [0.011 / 2.83], ``road_dx`` (m)
      [0.05], ``road_length`` (m) [what the run needs], ``spectral_weighting``
      [``"bin_integral"``; ``"point_sample"`` is eq 5.12 literally], ``seed`` [0]
    - bump road: ``bump_height`` (m) [0.1], ``bump_length`` (m) [0.3], ``bump_start`` (m) [0]
    - full car only: ``track_coherence`` [``"isotropic"``; ``"identical"``, ``"independent"``]
      between the left and right ISO tracks, ``bump_side`` [``"both"``; ``"left"``, ``"right"``]
    - ``speed_kmh`` [60], ``duration`` (s) [10], ``dt`` (s) [1e-4]
    - ``tire_liftoff`` [True; False is the thesis' linear tyre], ``travel_limit`` (m) [0.1],
      ``bump_stop_stiffness`` (N/m) [0 = none], ``damper_tau`` (s) [0 = ideal damper],
      ``damper_model`` [``"linear"``; ``"asymmetric"``: the coefficient in rebound,
      ``compression_ratio`` (0.5) times it in compression, the law's wanted coefficient
      commanded over the ratio in compression; ``"mr"``: the magnetorheological damper of
      Spencer et al. 1997 (modified Bouc-Wen), the law's wanted coefficient commanded as the
      voltage of its post-yield force (the passive law: one voltage), forces times ``mr_force_scale`` (1), ``damper_tau``
      then 1/190 s by default (their current driver)]
    - ``controller``: a law of :data:`suspension_gym.baselines.NAMES` [``"passive"``];
      ``controller_params``: dict, e.g. ``{"alpha": 0.85}`` for ``hybrid_sh_gh``;
      ``clipped_lqr`` is designed as the baseline designs it
      (:func:`suspension_gym.baselines.lqr_gain` with the default reward weights) unless
      ``lqr_gain`` gives its gain, an ``(n_dampers, state length)`` array;
      ``clipped_preview_lqr`` sees the road ``preview_distance`` (m) ahead of the front axle every
      ``preview_spacing`` (m) [0.25] and is designed as the baseline designs it
      (:func:`suspension_gym.baselines.preview_lqr_design` at the run's speed) unless
      ``lqr_gain`` and ``preview_gain`` give its gains

    Returns a dict of numpy arrays: ``t``, ``heave``, ``heave_acc``, ``pitch`` and ``pitch_acc``
    (half and full car), ``roll`` and ``roll_acc`` (full car); per wheel, shape
    ``(T, n_wheels)``, front first (full car: FL, FR, RL, RR): ``wheel_acc``,
    ``body_acc`` (at the mount), ``deflection``, ``stroke_velocity``, ``damping`` (held: the
    command after the lag; an asymmetric damper's rebound one; the MR damper's viscous
    coefficient c0 c1 / (c0 + c1)), ``damper_force``,
    ``tire_force`` (dynamic), ``road``; ``transmissibility_freq`` (Hz) and ``transmissibility``
    (F, n_wheels); and ``metrics``, a dict of floats.

    Invalid values raise ``ValueError`` naming the keyword; an unknown keyword raises
    :class:`suspension_gym.errors.UnexpectedKeywordError` (a ``TypeError`` and a ``ValueError``).
    """
    if kwargs.get("controller") == "clipped_lqr":
        kwargs["lqr_gain"] = _clipped_lqr_gain(kwargs)
    if kwargs.get("controller") == "clipped_preview_lqr" and "preview_gain" not in kwargs and "lqr_gain" not in kwargs:
        kwargs.update(_preview_lqr_design(kwargs))
    return _core.simulate(**kwargs)


def _preview_lqr_design(kwargs: dict[str, Any]) -> dict[str, list[float]]:
    """The clipped preview LQR's gains for a ``simulate`` call, designed for its vehicle, speed
    and preview (the core checks the keywords themselves when it runs)."""
    from .policies import baselines  # on first use: the design-time maths load scipy

    model = kwargs.get("model", "half")
    try:
        params = vehicle_params(model, kwargs.get("preset"), kwargs.get("params"))
        distance, spacing = float(kwargs.get("preview_distance", 0.0)), float(kwargs.get("preview_spacing", 0.25))
        speed = float(kwargs.get("speed_kmh", 60.0)) / 3.6
        samples = int(distance / spacing + 1e-9) if 0 < distance <= 100 and spacing > 0 else 0
        if samples > 1000:
            return {}  # more than the preview takes: the core names preview_spacing
        design = baselines.preview_lqr_design(
            model,
            params,
            None,
            float(kwargs.get("travel_limit", 0.1)),
            speed=speed,
            preview_spacing=spacing,
            preview_samples=samples,
        )
    except (TypeError, ValueError):
        return {}  # the core names the keyword
    return {"lqr_gain": design["gain"].ravel().tolist(), "preview_gain": design["preview_gain"].ravel().tolist()}


def _clipped_lqr_gain(kwargs: dict[str, Any]) -> list[float]:
    """The clipped LQR's gain for a ``simulate`` call: ``lqr_gain`` as given (checked against
    the model's shape) or designed for the vehicle, flattened row-major."""
    import numpy as np

    from .policies import baselines  # on first use: the design-time maths load scipy

    model = kwargs.get("model", "half")
    shape = next((m for m in _core.model_shapes() if m["name"] == model), None)
    if shape is None:
        _core.simulate(model=model)  # raises the core's error naming `model`
        raise AssertionError(f"the core accepted the model {model!r}, which no model shape names")
    n_dampers, state_len = shape["wheels"], len(shape["state_names"])
    gain = kwargs.get("lqr_gain")
    if gain is None:
        params = vehicle_params(model, kwargs.get("preset"), kwargs.get("params"))
        gain = baselines.lqr_gain(model, params, travel_limit=kwargs.get("travel_limit", 0.1))
    gain = np.asarray(gain, dtype=np.float64)
    if gain.shape not in ((n_dampers, state_len), (n_dampers * state_len,)):
        raise ValueError(f"invalid `lqr_gain`: must have shape ({n_dampers}, {state_len}) for the {model} car, got {gain.shape}")
    return gain.ravel().tolist()


def vehicle_params(model: str = "half", preset: str | None = None, params: dict | None = None) -> dict[str, float]:
    """The named parameters (SI units) of a preset, with optional overrides applied and validated."""
    return _core.vehicle_params(model, preset, params)


def __getattr__(name: str) -> Any:
    """``suspension_gym.baselines`` and ``.benchmark`` load on first use (the benchmark pulls in
    more than a training loop needs)."""
    if name in ("baselines", "benchmark"):
        import importlib

        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
