"""Type stubs of ``suspension_gym._core``, the PyO3 bindings of the Rust crate ``env-core``.

Kept by hand, documented, and checked against the compiled module by ``mypy.stubtest`` in
``make lint``. Every parameter is parsed and validated by the core: invalid values raise
``ValueError`` naming the parameter; an unknown keyword raises
``suspension_gym.errors.UnexpectedKeywordError`` (both a ``TypeError`` and a ``ValueError``).
Units are SI throughout.
"""

from collections.abc import Sequence
from typing import Any, final

import numpy as np
import numpy.typing as npt

__version__: str
__all__ = [
    "SingleEngine",
    "VectorEngine",
    "EnvFacts",
    "ObservationLayout",
    "Policy",
    "NetworkPolicy",
    "ClairvoyantEpisode",
    "PreviewMpc",
    "simulate",
    "transmissibility",
    "iso8608_profile",
    "class_gd_n0",
    "linear_model",
    "sensor_model",
    "lqr_design",
    "kalman_gain",
    "default_reward_weights",
    "vehicle_params",
    "model_shapes",
    "law_registry",
    "env_keywords",
    "__version__",
]

_F32 = npt.NDArray[np.float32]
_F64 = npt.NDArray[np.float64]
_Bool = npt.NDArray[np.bool_]

@final
class ObservationLayout:
    """The observation vector's entries, in order (``env.observation_layout``)."""

    @property
    def names(self) -> list[str]:
        """Entry names: a signal plus its corner's suffix (``stroke_front``), or a state name."""
    @property
    def units(self) -> list[str]:
        """Their units (``m``, ``m/s``, ``m/s^2``, ``rad``, ``rad/s``, ``-``)."""
    @property
    def low(self) -> list[float]:
        """Lowest values (``-inf`` if unbounded)."""
    @property
    def high(self) -> list[float]:
        """Highest values (``inf`` if unbounded)."""
    @property
    def kinds(self) -> list[str]:
        """``"sensor"``, ``"damping"``, ``"state"``, ``"tyre_deflection"``, ``"preview"`` or ``"memory"`` per entry."""
    @property
    def corners(self) -> list[int | None]:
        """The wheel each entry belongs to (front first), ``None`` for body states."""
    @property
    def descriptions(self) -> list[str]:
        """What each entry means."""
    def __len__(self) -> int: ...

@final
class EnvFacts:
    """What an environment is, fixed at its construction (``env.unwrapped.facts``)."""

    @property
    def model(self) -> str:
        """``"quarter"`` or ``"half"``."""
    @property
    def n_dampers(self) -> int:
        """Number of controllable dampers (the action length)."""
    @property
    def observation_layout(self) -> ObservationLayout:
        """The observation's layout."""
    @property
    def observation_mode(self) -> str:
        """``"sensors"`` or ``"full"``."""
    @property
    def state_names(self) -> list[str]:
        """Names of the physical state's entries."""
    @property
    def info_names(self) -> list[str]:
        """Names of the per-episode values reported at episode end."""
    @property
    def info_is_count(self) -> list[bool]:
        """Whether each per-episode value is a count (reported as an integer)."""
    @property
    def parameter_names(self) -> list[str]:
        """Names of the vehicle parameters drawn at each reset (``param_ranges``), as in the
        reset info and the per-episode values."""
    @property
    def c_min(self) -> list[float]:
        """Lowest damping coefficient per damper (N*s/m), front first."""
    @property
    def c_max(self) -> list[float]:
        """Highest damping coefficient per damper (N*s/m), front first."""
    @property
    def normalize_actions(self) -> bool:
        """Whether actions are in [-1, 1] (else the command's unit; always in the force mode)."""
    @property
    def action_mode(self) -> str:
        """``"damping"`` (the action is the command) or ``"force"`` (the damper force demanded)."""
    @property
    def force_scale(self) -> float | None:
        """The force mode's ``force_scale`` (N); None in the damping mode."""
    @property
    def autoreset_mode(self) -> str:
        """``"next_step"``, ``"same_step"`` or ``"disabled"``."""
    @property
    def episode_steps(self) -> int:
        """Control steps per episode."""
    @property
    def control_dt(self) -> float:
        """Control period (s)."""
    @property
    def physics_dt(self) -> float:
        """RK4 step (s)."""
    @property
    def travel_limit(self) -> float:
        """Suspension travel each side of equilibrium (m)."""
    @property
    def compression_ratio(self) -> float:
        """The damper's compression coefficient over its rebound one (1: the linear damper)."""
    @property
    def damper_model(self) -> str:
        """``"linear"``, ``"asymmetric"`` or ``"mr"``."""
    @property
    def mr_force_scale(self) -> float | None:
        """The MR damper's force scale (None for the other dampers)."""
    @property
    def damper_tau(self) -> float:
        """The damper's lag time constant (s)."""
    @property
    def observation_delay(self) -> int:
        """Control steps between a measurement and the observation that shows it."""
    @property
    def speed_range(self) -> tuple[float, float]:
        """Forward speed range (m/s), drawn uniformly per episode (equal ends: a fixed speed)."""
    @property
    def preview_distance(self) -> float:
        """How far ahead of the front wheel the road is previewed (m); 0: no preview."""
    @property
    def preview_spacing(self) -> float:
        """Distance between preview samples (m)."""
    @property
    def preview_memory(self) -> float:
        """How far behind the front wheel the previewed road is remembered (m); 0: no memory."""
    @property
    def command_min(self) -> list[float]:
        """The lowest command per damper, the action's bound: c_min (N*s/m), or 0 V for the MR
        damper."""
    @property
    def command_max(self) -> list[float]:
        """The highest command per damper: c_max (N*s/m), or the MR damper's highest voltage
        (V)."""
    @property
    def params(self) -> dict[str, float]:
        """The vehicle parameters (SI units)."""
    @property
    def reward_weights(self) -> dict[str, float]:
        """The reward weights, one per term of the model's reward."""

@final
class SingleEngine:
    """One environment, stepped by its caller (the engine of ``gym.make``)."""

    def __new__(cls, model: str, entropy: int, **env_kwargs: Any) -> SingleEngine:
        """``model`` is ``"quarter"`` or ``"half"``; generators never seeded start from
        ``entropy``; ``env_kwargs`` are the single environment's keywords."""
    def facts(self) -> EnvFacts:
        """The environment's facts."""
    def reset(self, seed: int | None = None) -> _F32:
        """Start an episode (seeded, or continuing the generator); the first observation."""
    def step(self, action: Any) -> tuple[_F32, float, bool, bool, dict[str, float | int] | None]:
        """One control step: ``(obs, reward, terminated, truncated, episode info or None)``.
        NaN/inf or wrongly shaped actions raise ``ValueError`` and change nothing."""
    def state(self) -> _F64:
        """The physical state vector."""
    def parameter_draws(self) -> _F64:
        """The vehicle parameters drawn for this episode (``param_ranges``), in the order of
        ``facts().parameter_names``."""
    def road_around(self, offsets: list[float]) -> tuple[_F64, float]:
        """Road heights (m) at ``offsets`` (m) from the front wheel (positive ahead), and the
        distance (m) the front wheel has travelled this episode."""
    def motion(self) -> tuple[float, float]:
        """Time (s) since this episode began, and the speed (m/s)."""
    def set_trace(self, on: bool) -> None:
        """Record every physics step from now on (``False`` to stop)."""
    def take_trace(self) -> dict[str, _F64]:
        """The physics-step record since the last call: ``t``, ``heave``, ``pitch``,
        ``heave_acc``, ``pitch_acc`` and, shape (T, n_dampers), ``wheel_acc``, ``body_acc``,
        ``deflection``, ``stroke_velocity``, ``damping``, ``tire_force``, ``road``."""
    def save_state(self) -> tuple[bytes, list[float]]:
        """The evolving state and the last observation (for pickling)."""
    def load_state(self, state: bytes, last_obs: list[float]) -> None:
        """Restore ``save_state`` output; ``ValueError`` (and no change) on a mismatch."""

@final
class VectorEngine:
    """N sub-environments stepped in one call with the GIL released (the engine of the native
    vector env); results are written into the caller's preallocated numpy buffers."""

    def __new__(cls, model: str, num_envs: int, entropy: int, **env_kwargs: Any) -> VectorEngine:
        """``env_kwargs`` are the vector environment's keywords (``num_threads``,
        ``autoreset_mode`` included); sub-environment i never seeded starts from
        ``entropy + i``."""
    def facts(self) -> EnvFacts:
        """The environment's facts."""
    @property
    def num_envs(self) -> int:
        """Number of sub-environments."""
    @property
    def num_threads(self) -> int:
        """Worker threads."""
    def state(self, index: int) -> _F64:
        """The physical state vector of sub-environment ``index``."""
    def parameter_draws(self) -> _F64:
        """The vehicle parameters drawn for every sub-environment's episode (``param_ranges``),
        N x len(``facts().parameter_names``), NaN for one not reset yet."""
    def road_around(self, index: int, offsets: list[float]) -> tuple[_F64, float]:
        """Road heights (m) of sub-environment ``index`` at ``offsets`` (m) from its front
        wheel, and the distance (m) its front wheel has travelled this episode."""
    def motion(self, index: int) -> tuple[float, float]:
        """Time (s) since sub-environment ``index``'s episode began, and its speed (m/s)."""
    def reset(self, obs: _F32, seed: Any = None, mask: _Bool | None = None) -> None:
        """Reset the sub-environments of ``mask`` (all if None) into the rows of ``obs``
        (N x obs_dim); ``seed``: None, an int (sub-environment i gets seed + i) or one per
        sub-environment."""
    def step(
        self,
        actions: Any,
        obs: _F32,
        reward: _F64,
        terminated: _Bool,
        truncated: _Bool,
        info: _F64,
        info_mask: _Bool,
        final_obs: _F32,
    ) -> None:
        """Step every sub-environment under ``actions`` (N x n_dampers), writing the results
        into the buffers; invalid actions raise ``ValueError`` and change nothing."""
    def run_episodes(
        self,
        policy: Policy | NetworkPolicy,
        obs: _F32,
        record_actions: bool = False,
        law: Policy | None = None,
        scale: float | None = None,
    ) -> tuple[_F64, _F64, _F32 | None, _Bool, _Bool]:
        """Step every sub-environment, just reset to ``obs`` (the last step's on return), until
        each has ended one episode, ``policy`` acting in Rust (a law, or a network, which with
        ``law`` and ``scale`` corrects the law: clip(law + scale * network, -1, 1)): the returns
        (N), the episode values (N x len(info_names)), the actions (N x steps x n_dampers, NaN
        after a row's end; None unless ``record_actions``), the last step's terminated and
        truncated flags."""
    def set_trace(self, index: int | None = None) -> None:
        """Record sub-environment ``index`` at every physics step from now on (None to stop)."""
    def take_trace(self) -> dict[str, _F64]:
        """The physics-step record since the last call (see ``SingleEngine.take_trace``)."""
    def save_state(self) -> bytes:
        """The evolving state of every sub-environment (for pickling)."""
    def load_state(self, state: bytes) -> None:
        """Restore ``save_state`` bytes; ``ValueError`` (and no change) on a mismatch."""

@final
class NetworkPolicy:
    """A trained agent's deterministic MLP policy (the ``policy.npz`` format), evaluated in f64."""

    def __new__(
        cls,
        layers: list[tuple[_F64, _F64]],
        activation: str,
        squash: bool,
        obs_mean: _F64,
        obs_var: _F64,
        clip_obs: float,
        epsilon: float,
        action_low: _F64,
        action_high: _F64,
    ) -> NetworkPolicy:
        """``layers``: (weight (outputs, inputs), bias) float64 arrays, first to last;
        ``activation``: ``"Tanh"``, ``"ReLU"`` or ``"Identity"`` between the layers; ``squash``:
        tanh onto the action bounds (else clipped to them); the observation normalisation
        ``clip((obs - obs_mean) / sqrt(obs_var + epsilon), ±clip_obs)``."""
    def act(self, observation: Any) -> _F32:
        """Actions for one observation ``(obs_dim,)`` or a batch ``(N, obs_dim)``, read as
        float64."""
    @property
    def obs_dim(self) -> int:
        """Length of an observation."""
    @property
    def action_dim(self) -> int:
        """Length of an action."""

@final
class Policy:
    """A control law of the registry applied to observation rows (a baseline policy), or the
    clipped LQG with its filter's estimate per row."""

    def __new__(
        cls,
        controller: str,
        facts: dict[str, Any],
        controller_params: dict[str, float] | None = None,
        lqr_gain: list[float] | None = None,
        filter_gain: list[float] | None = None,
        gains: dict[str, float] | None = None,
        preview_gain: list[float] | None = None,
    ) -> Policy:
        """The law ``controller`` for the environment of ``facts`` (``baselines.env_facts``: its
        ``model``, ``params``, ``observation_names``, ``normalize_actions``, ``control_dt``,
        ``physics_dt``, ``observation_delay`` (the LQG predicts over it) and damper:
        ``damper_model``, ``compression_ratio``, ``mr_force_scale``);
        ``lqr_gain`` (n_dampers x state length,
        row-major) for the clipped LQR and LQG, ``filter_gain`` (state length x 5 n_dampers,
        row-major) for the LQG, whose filter predicts over ``control_dt`` with RK4 steps of
        ``physics_dt`` (s); ``gains``: law gains per damper (``c_sky``, ``c_gnd``, ``c_on`` with
        the corner's suffix) in place of the vehicle's, the actions staying within its
        [c_min, c_max]; ``preview_gain`` (n_dampers x preview entries, row-major) for the
        clipped preview LQR beside its ``lqr_gain``. On the asymmetric damper the policy inverts the command in compression;
        on the MR damper it commands the voltage for the law's coefficient (the inverse of its
        post-yield force; the passive law holds one voltage)."""
    def act(self, observation: Any, episode_start: Any = None) -> _F32:
        """Actions for one observation ``(obs_dim,)`` or a batch ``(N, obs_dim)``;
        ``episode_start`` (one bool per row, or one) restarts the flagged rows' filters (a
        stateful policy also restarts every row when the number of rows changes)."""
    @property
    def is_stateful(self) -> bool:
        """Whether the policy keeps a state between calls (the clipped LQG's estimates)."""
    def estimates(self) -> _F64 | None:
        """The LQG's estimates ``(rows, state length)``: each row's deviation from the static
        equilibrium on the road, at the time of the row's last measurement (``observation_delay``
        steps back); None for a policy without state."""
    def set_estimates(self, estimates: list[list[float]]) -> None:
        """Continue from ``estimates`` (``(rows, state length)``); with a delay or the MR damper
        each row keeps its own record of the damping since (a new row: the damping it sees)."""
    def reset(self) -> None:
        """Forget every row's state: the next call starts every episode afresh."""

@final
class ClairvoyantEpisode:
    """One episode of an environment configuration after ``reset(seed=seed)``, its road known in
    advance: the return as a function of the whole action sequence (steps x dampers, the
    environment's action units) and its exact gradient by the discrete adjoint of the engine's
    step (env-core ``env/adjoint.rs``); what ``suspension_gym.benchmark.bound`` optimises. For float32
    actions the return is the environment's for the same seed and actions, bit for bit."""

    def __new__(cls, model: str, seed: int, **env_kwargs: Any) -> ClairvoyantEpisode:
        """The episode of ``model`` (``"quarter"``, ``"half"``, ...) configured by the single
        environment's keywords ``env_kwargs``, seeded ``seed``."""
    @property
    def steps(self) -> int:
        """Control steps of the episode."""
    @property
    def n_dampers(self) -> int:
        """Dampers (actions per control step)."""
    def bounds(self) -> tuple[_F64, _F64]:
        """(low, high): the action bounds of every step and damper, shape (steps, dampers)."""
    def episode_return(self, actions: npt.ArrayLike) -> float:
        """The return under ``actions`` (steps x dampers values; beyond the bounds they saturate)."""
    def rewards(self, actions: npt.ArrayLike) -> _F64:
        """The reward of every control step (fewer if the state became non-finite)."""
    def return_and_gradient(self, actions: npt.ArrayLike) -> tuple[float, _F64]:
        """(return, its gradient by the actions, shape (steps, dampers)): at a kink (lift-off,
        bump stop) the derivative of the branch evaluated; at the action bounds the derivative
        into the box."""

@final
class PreviewMpc:
    """One episode under a receding-horizon controller that sees the configuration's road
    preview and plans ``horizon`` control steps (``benchmark.preview_mpc``); with
    ``wheelbase_memory`` the rear's road between the axles is known (the front drove over it)."""

    def __new__(cls, model: str, seed: int, horizon: int, wheelbase_memory: bool = True, **env_kwargs: Any) -> PreviewMpc: ...
    @property
    def steps(self) -> int:
        """Control steps of the episode."""
    @property
    def step(self) -> int:
        """Control steps applied so far."""
    @property
    def n_dampers(self) -> int:
        """Dampers (actions per control step)."""
    @property
    def window_steps(self) -> int:
        """Control steps of the current window."""
    def action_bounds(self) -> tuple[_F64, _F64]:
        """(low, high): the bounds of one step's actions, one per damper."""
    def window_return_and_gradient(self, actions: Any) -> tuple[float, _F64]:
        """(the window's return, its gradient by ``actions``, shape (window_steps, dampers))."""
    def advance(self, action: Any) -> float:
        """Apply ``action`` (one per damper) for one control step; its reward."""
    @property
    def terminated(self) -> bool:
        """Whether the plant's state became non-finite (the episode ended, as the environment's)."""
    @property
    def episode_return(self) -> float:
        """The return of the steps applied so far."""
    def rewards(self) -> _F64:
        """The reward of every step applied so far."""

def simulate(**kwargs: Any) -> dict[str, Any]:
    """A closed-loop run in Rust (see ``suspension_gym.simulate``)."""

def transmissibility(sprung: list[float], unsprung: list[float], dt: float, f_max: float = 30.0) -> tuple[_F64, _F64]:
    """Transmissibility of acceleration |A_s(f)| / |A_u(f)| of two signals sampled every
    ``dt`` s: (frequencies (Hz) up to ``f_max``, ratio)."""

def iso8608_profile(**kwargs: Any) -> _F64:
    """Road heights (m): the first ``round(length / dx)`` samples of the road of ``seed``
    (see ``suspension_gym.roads.iso8608``)."""

def class_gd_n0(road_class: str) -> float:
    """Geometric-mean Gd(n0) of an ISO 8608 class (m^3)."""

def linear_model(
    model: str, params: dict[str, float] | None = None, travel_limit: float = 0.1
) -> tuple[_F64, _F64, _F64, _F64, list[str]]:
    """The linear active suspension the clipped LQR is designed on: ``(A, B, C, D,
    output_names)`` with dx/dt = A x + B u and cost outputs y = C x + D u."""

def sensor_model(model: str, params: dict[str, float] | None = None) -> dict[str, Any]:
    """The linear model with the road as input and the sensors as outputs, which the clipped
    LQG's filter is designed on: ``{"a", "b", "g", "c", "d", "h", "e": arrays,
    "sensor_names": list}`` with dx/dt = A x + B u + G r, sensors y = C x + D u + H r and the
    static equilibrium x_eq = E r (u: actuator force per suspension, r: road height per tyre)."""

def lqr_design(
    model: str,
    output_weights: Sequence[float],
    force_weight: float,
    params: dict[str, float] | None = None,
    travel_limit: float = 0.1,
    speed: float = 1.0,
    preview_spacing: float = 0.25,
    preview_samples: int = 0,
    lags: Sequence[float] | None = None,
    tracks: Sequence[int] | None = None,
) -> dict[str, _F64]:
    """The clipped (preview) LQR's design, the same number on every CPU: ``{"gain", "p", "r",
    "preview_gain"}`` for the cost outputs' weights (``linear_model``'s output order)."""

def kalman_gain(
    model: str,
    sensors: Sequence[int],
    sensor_sigma: Sequence[float],
    intensity: float,
    control_dt: float,
    params: dict[str, float] | None = None,
) -> _F64:
    """The clipped LQG's steady-state filter gain (states x sensors), the same number on every
    CPU; the columns of the sensors not in ``sensors`` are zero."""

def default_reward_weights(model: str) -> dict[str, float]:
    """The default reward weights of a model."""

def vehicle_params(model: str, preset: str | None = None, params: Any = None) -> dict[str, float]:
    """The parameters of ``preset`` (default: the model's) with ``params`` overrides."""

def model_shapes() -> list[dict[str, Any]]:
    """Every model's shape: ``name``, ``wheels``, ``state_names``, ``state_units``,
    ``corner_suffixes``, ``wheel_axle``, ``axle_suffixes``, ``body_motions``, ``default_preset``,
    ``description``."""

def law_registry() -> list[dict[str, Any]]:
    """The law registry, in the benchmark's order: ``name``, ``equations``, ``summary``,
    ``parameters``, ``parameter_docs``, ``signals``, ``needs``, ``family``, ``designed``."""

def env_keywords(kind: str) -> list[tuple[str, str, str]]:
    """The keywords of an environment kind (``"single"`` or ``"vector"``): (name, default,
    meaning) in documentation order."""
