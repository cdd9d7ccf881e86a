"""Single Gymnasium environments over the Rust engine (a batch of one).

``gym.make("suspension_gym/SemiActiveHalfCar-v0", **kwargs)`` and
``gym.make("suspension_gym/SemiActiveQuarterCar-v0", **kwargs)``. Keyword arguments (the same
for the vector environment; defaults in brackets):

- vehicle: ``preset`` [the model's thesis preset, Table 5.1 / 5.2] and ``params`` (dict of
  overrides; unknown names are rejected; :func:`suspension_gym.vehicle_params` lists them)
- road: ``road`` ``"iso8608"`` | ``"bump"`` | ``"flat"`` [``"iso8608"``]; ``road_class``
  A-H [``"C"``] or ``gd_n0`` (m^3) or ``thesis_k``; ``road_class_choices`` (a class drawn
  uniformly at each reset); ``waviness``, ``n_min``, ``n_max``, ``road_dx``, ``road_length``,
  ``spectral_weighting``; bump: ``bump_height``, ``bump_length``, ``bump_start``
- ``speed_kmh`` [60] or ``speed_kmh_range`` (low, high) drawn uniformly at each reset
- ``control_dt`` (s) [0.01] and ``physics_dt`` (s) [0.001]; the first a whole multiple of the
  second; ``episode_duration`` (s) [10.0] (or ``max_episode_steps``)
- ``tire_liftoff`` [True], ``damper_tau`` (s) [0.0], ``travel_limit`` (m) [0.1],
  ``bump_stop_stiffness`` (N/m) [0]
- ``reward_weights`` (dict of ``heave``, ``pitch``, ``tyre``, ``travel``), ``normalize_actions``
  [False], ``observation_mode`` ``"sensors"`` | ``"full"`` [``"sensors"``]

The environment owns its episode length (``episode_duration``): it truncates itself, and reports
the episode's metrics in ``info`` at its last step. (Gymnasium's ``max_episode_steps`` argument
of ``gym.make`` adds a ``TimeLimit`` on top, which can only shorten the episode.)
"""

from __future__ import annotations

import secrets
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _core


def make_spaces(core: _core.BatchEnv) -> tuple[spaces.Box, spaces.Box]:
    """The single-environment action and observation spaces of an engine."""
    c_min, c_max = (np.asarray(b, dtype=np.float32) for b in core.damping_bounds)
    if core.normalize_actions:
        action_space = spaces.Box(-1.0, 1.0, shape=c_min.shape, dtype=np.float32)
    else:
        action_space = spaces.Box(c_min, c_max, dtype=np.float32)
    names = core.observation_names
    low = np.full(len(names), -np.inf, dtype=np.float32)
    high = np.full(len(names), np.inf, dtype=np.float32)
    for i, name in enumerate(names):
        if name.startswith("damping"):
            low[i], high[i] = 0.0, 1.0
    return action_space, spaces.Box(low, high, dtype=np.float32)


_VECTOR_ONLY = ("num_threads", "autoreset_mode")


class EngineAttributes:
    """Read-only facts of the engine behind an environment (single or vector)."""

    _core: _core.BatchEnv

    @property
    def params(self) -> dict[str, float]:
        """The vehicle parameters in use (SI units)."""
        return self._core.params

    @property
    def reward_weights(self) -> dict[str, float]:
        """The reward weights in use."""
        return self._core.reward_weights

    @property
    def episode_steps(self) -> int:
        """Control steps per episode."""
        return self._core.episode_steps

    @property
    def control_dt(self) -> float:
        """Control period (s)."""
        return self._core.control_dt


class SemiActiveSuspensionEnv(EngineAttributes, gym.Env):
    """A semi-active suspension: the action is the damping coefficient of each damper.

    Observation (float32), per damper, front then rear: body velocity at the mount (m/s),
    stroke velocity (m/s), stroke (m), wheel velocity (m/s), body acceleration at the mount
    (m/s^2); then each damper's coefficient in effect, normalised to [0, 1]. With
    ``observation_mode="full"`` the physical state and the tyre deflections follow.
    ``observation_names`` lists them.

    Reward: minus the weighted mean squares, over the control step, of the ISO 2631-1
    Wk-weighted heave acceleration, the pitch acceleration, the dynamic tyre load ratio and the
    stroke over the travel limit. With the default weights the passive car scores about -1 per
    step on the default road.
    """

    metadata = {"render_modes": [], "render_fps": 100}
    model = "half"

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        if render_mode is not None:
            raise ValueError(f"invalid `render_mode`: this environment does not render, got {render_mode!r}")
        for name in _VECTOR_ONLY:
            if name in kwargs:
                raise ValueError(f"invalid `{name}`: applies to the vector environment only")
        self._kwargs = dict(kwargs)
        self._core = _core.BatchEnv(self.model, 1, secrets.randbits(64), "disabled", num_threads=1, **kwargs)
        self.action_space, self.observation_space = make_spaces(self._core)
        self.observation_names: tuple[str, ...] = tuple(self._core.observation_names)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self._core.control_dt)}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Start an episode; ``seed`` makes it fully deterministic. ``options`` are not used."""
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
            raise ValueError(f"invalid `seed`: must be None or a non-negative integer, got {seed!r}")
        super().reset(seed=None if seed is None else int(seed))
        return self._core.reset_single(seed), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Advance one control step. NaN/inf or wrongly shaped actions raise ``ValueError``
        and leave the environment unchanged; finite out-of-range actions saturate."""
        obs, reward, terminated, truncated, info = self._core.step_single(action)
        return obs, reward, terminated, truncated, ({} if info is None else info)

    @property
    def state(self) -> np.ndarray:
        """The physical state vector (see ``suspension_gym.STATE_NAMES``)."""
        return self._core.state(0)

    def set_trace(self, on: bool = True) -> None:
        """Record every physics step from now on (``on=False`` to stop); see :meth:`take_trace`."""
        self._core.set_trace(0 if on else None)

    def take_trace(self) -> dict[str, np.ndarray]:
        """The physics-step record since the last call (the same layout as
        :meth:`suspension_gym.vector.SemiActiveVectorEnv.take_trace`)."""
        return self._core.take_trace()

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        core = state.pop("_core")
        state["_core_state"] = (core.save_state(), core.last_obs())
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        saved, last_obs = state.pop("_core_state")
        self.__dict__.update(state)
        self._core = _core.BatchEnv(self.model, 1, 0, "disabled", num_threads=1, **self._kwargs)
        self._core.load_state(saved)
        self._core.set_last_obs(list(last_obs))


class SemiActiveHalfCarEnv(SemiActiveSuspensionEnv):
    """The 4-DOF half car (thesis section 2.5, Table 5.2): two dampers, front and rear."""

    model = "half"


class SemiActiveQuarterCarEnv(SemiActiveSuspensionEnv):
    """The 2-DOF quarter car (thesis section 2.3, Table 5.1): one damper."""

    model = "quarter"
