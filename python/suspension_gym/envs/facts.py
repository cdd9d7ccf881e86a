"""What single and vector environments share: the engine's facts as attributes, the spaces, the
checks of render modes and reset options, and the Gymnasium-layout docstrings made from the
core's tables (the observation layout and the keyword tables), so that they cannot disagree
with what the engine does.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec

from .. import _core


def make_spaces(facts: _core.EnvFacts) -> tuple[spaces.Box, spaces.Box]:
    """The single-environment action and observation spaces of an engine's facts."""
    low = np.asarray(facts.command_min, dtype=np.float32)
    high = np.asarray(facts.command_max, dtype=np.float32)
    if facts.normalize_actions:
        action_space = spaces.Box(-1.0, 1.0, shape=low.shape, dtype=np.float32)
    else:
        action_space = spaces.Box(low, high, dtype=np.float32)
    layout = facts.observation_layout
    low = np.asarray(layout.low, dtype=np.float32)
    high = np.asarray(layout.high, dtype=np.float32)
    return action_space, spaces.Box(low, high, dtype=np.float32)


#: The render modes of every environment (``suspension_gym.envs.render``; pygame, the ``render`` extra).
RENDER_MODES = ("human", "rgb_array")


def check_render_mode(render_mode: str | None) -> None:
    """ValueError unless `render_mode` is None or one of :data:`RENDER_MODES`."""
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f'invalid `render_mode`: must be None, "human" or "rgb_array", got {render_mode!r}')


def check_options(options: dict[str, Any] | None, accepted: tuple[str, ...]) -> dict[str, Any]:
    """``reset(options=...)`` as a dict, with any key outside ``accepted`` rejected."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise ValueError(f"invalid `options`: must be None or a dict, got {type(options).__name__}")
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        allowed = ", ".join(accepted) if accepted else "none"
        raise ValueError(f"invalid `options`: unknown key {unknown[0]!r}; accepted: {allowed}")
    return options


class EngineAttributes:
    """The public facts of the engine behind an environment (single or vector): what baselines,
    benchmarks and wrappers read, never private state."""

    #: What the environment is, fixed at construction.
    facts: _core.EnvFacts
    _spec: EnvSpec | None = None

    @property
    def params(self) -> dict[str, float]:
        """The vehicle parameters in use (SI units); with ``param_ranges``, the configuration's,
        to which each episode applies its draws (:attr:`parameter_names`)."""
        return dict(self.facts.params)

    @property
    def reward_weights(self) -> dict[str, float]:
        """The reward weights in use."""
        return dict(self.facts.reward_weights)

    @property
    def spec(self) -> EnvSpec | None:
        """The gymnasium spec the env was made from, its ``max_episode_steps`` the episode's length."""
        return self._spec

    @spec.setter
    def spec(self, spec: EnvSpec | None) -> None:
        """Set by ``gym.make`` and ``gym.make_vec`` once the env is built; kept with
        ``max_episode_steps`` the episode's length (``make`` leaves it out), so that a client
        reading the horizon off the spec has it."""
        self._spec = None if spec is None else dataclasses.replace(spec, max_episode_steps=self.episode_steps)

    @property
    def episode_steps(self) -> int:
        """Control steps per episode."""
        return self.facts.episode_steps

    @property
    def control_dt(self) -> float:
        """Control period (s)."""
        return self.facts.control_dt

    @property
    def physics_dt(self) -> float:
        """RK4 step (s)."""
        return self.facts.physics_dt

    @property
    def normalize_actions(self) -> bool:
        """Whether actions are in [-1, 1] (else the command's unit; always in the force mode)."""
        return self.facts.normalize_actions

    @property
    def action_mode(self) -> str:
        """``"damping"`` (the action is the damping command) or ``"force"`` (the damper force
        demanded; see ``action_mode`` in the keyword table)."""
        return self.facts.action_mode

    @property
    def force_scale(self) -> float | None:
        """The force mode's ``force_scale`` (N); None in the damping mode."""
        return self.facts.force_scale

    @property
    def observation_mode(self) -> str:
        """``"sensors"`` or ``"full"``."""
        return self.facts.observation_mode

    @property
    def compression_ratio(self) -> float:
        """The damper's compression coefficient over its rebound one (1: the linear damper;
        ``damper_model="asymmetric"``)."""
        return self.facts.compression_ratio

    @property
    def damper_model(self) -> str:
        """``"linear"``, ``"asymmetric"`` or ``"mr"`` (the magnetorheological damper)."""
        return self.facts.damper_model

    @property
    def mr_force_scale(self) -> float | None:
        """The MR damper's force scale (``damper_model="mr"``; None for the other dampers)."""
        return self.facts.mr_force_scale

    @property
    def observation_delay(self) -> int:
        """Control steps between a measurement and the observation that shows it (0: none)."""
        return self.facts.observation_delay

    @property
    def command_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The commands' bounds per damper, front first: (c_min, c_max) in N*s/m, or for the
        MR damper (0, 2.25) V."""
        return np.asarray(self.facts.command_min), np.asarray(self.facts.command_max)

    @property
    def travel_limit(self) -> float:
        """Suspension travel each side of equilibrium (m)."""
        return self.facts.travel_limit

    @property
    def speed_range(self) -> tuple[float, float]:
        """Forward speed range (m/s), drawn uniformly per episode (equal ends: a fixed speed)."""
        return self.facts.speed_range

    @property
    def preview_distance(self) -> float:
        """How far ahead of the front wheel the road is previewed (m); 0: no preview."""
        return self.facts.preview_distance

    @property
    def preview_spacing(self) -> float:
        """Distance between preview samples (m)."""
        return self.facts.preview_spacing

    @property
    def preview_memory(self) -> float:
        """How far behind the front wheel the previewed road is remembered (m); 0: no memory."""
        return self.facts.preview_memory

    @property
    def damping_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(c_min, c_max) per damper (N*s/m), front first."""
        return np.asarray(self.facts.c_min), np.asarray(self.facts.c_max)

    @property
    def observation_layout(self) -> _core.ObservationLayout:
        """The observation's entries: ``names``, ``units``, ``low``, ``high``, ``kinds``
        ("sensor", "damping", "state", "tyre_deflection", "preview", "memory"), ``corners``, ``descriptions``."""
        return self.facts.observation_layout

    @property
    def observation_names(self) -> tuple[str, ...]:
        """Names of the observation's entries, in order."""
        return tuple(self.facts.observation_layout.names)

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the physical state's entries (SI units: m, m/s, rad, rad/s)."""
        return tuple(self.facts.state_names)

    @property
    def info_names(self) -> tuple[str, ...]:
        """The per-episode values reported in ``info`` when an episode ends."""
        return tuple(self.facts.info_names)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """The vehicle parameters drawn at each reset with ``param_ranges`` (``param_<name>``),
        reported in the reset info and, at the end of an episode, among :attr:`info_names`."""
        return tuple(self.facts.parameter_names)


#: The engine's facts an environment has as attributes: ``model`` and the properties of
#: :class:`EngineAttributes` (but the gymnasium ``spec``), in their order. The vector env's
#: ``get_attr``, the server's properties and the baselines read these names.
ENGINE_FACTS: tuple[str, ...] = (
    "model",
    *(name for name, value in vars(EngineAttributes).items() if isinstance(value, property) and name != "spec"),
)


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A Markdown table (Gymnasium's docstrings use them)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def _bound(x: float) -> str:
    return "-Inf" if x == -np.inf else "Inf" if x == np.inf else f"{x:g}"


def env_docstring(model: str, kind: str = "single") -> str:
    """The documentation of an environment in Gymnasium's section layout, made from the core's
    facts of the default configuration and its keyword table."""
    shape = next(m for m in _core.model_shapes() if m["name"] == model)
    facts = _core.SingleEngine(model, 0).facts()
    layout = facts.observation_layout
    full = _core.SingleEngine(model, 0, observation_mode="full").facts().observation_layout
    sensors = len(layout.names)
    observation_rows = [
        (str(i), name, unit, _bound(low), _bound(high), description)
        for i, (name, unit, low, high, description) in enumerate(
            zip(full.names, full.units, full.low, full.high, full.descriptions, strict=True)
        )
    ]
    corners = [suffix.lstrip("_") or "the wheel" for suffix in shape["corner_suffixes"]]
    action_rows = [
        (str(w), corner, f"{c_min:g}", f"{c_max:g}")
        for w, (corner, c_min, c_max) in enumerate(zip(corners, facts.c_min, facts.c_max, strict=True))
    ]
    weights = ", ".join(f"{term} {value:g}" for term, value in facts.reward_weights.items())
    keyword_rows = [(f"`{name}`", default, doc) for name, default, doc in _core.env_keywords(kind)]
    return f"""{shape["description"][0].upper() + shape["description"][1:]}.

## Description

The damping coefficient of each controllable damper is the action; the physics (thesis
chapter 2 equations of motion, 1 ms RK4 steps, tyre lift-off, optional damper lag and bump
stops) runs in Rust. Roads: ISO 8608 random profiles named by the seed, or the half-sine bump.

## Action Space

`Box(c_min, c_max, ({len(corners)},), float32)`: the damping coefficient (N*s/m) commanded per
damper, front first; with `normalize_actions=True`, `Box(-1, 1)` mapped linearly onto
[c_min, c_max]. Finite values beyond the bounds saturate; NaN/inf raise `ValueError`.

The damper (`damper_model`): `"linear"` (F = c V_rel, the thesis'); `"asymmetric"` (the
commanded coefficient in rebound, `compression_ratio` times it in compression); `"mr"`, the
magnetorheological damper of Spencer et al. (1997, the modified Bouc-Wen model with their
identified parameters, forces times `mr_force_scale`), whose action is its command voltage,
`Box(0, 2.25)` V (or `Box(-1, 1)` normalised), whose hysteresis is part of the state (snapshots,
pickling), whose current driver is the lag `damper_tau` (default 1/190 s) and whose damping
observation is the voltage in effect over 2.25 V. `damper_tau` lags every model's command.
The baseline laws run on each: they decide a coefficient, and command what makes the damper act
with it (over the ratio in compression; for the MR damper, the voltage of its post-yield force
`|F| = c1/(c0 + c1) (alpha(u) z_s + c0(u) |V_rel|)`, clamped to [0, 2.25] V); the passive law holds
one command (its coefficient; for the MR damper that one's voltage at 0.5 m/s). With the MR damper,
`observation_mode="full"` does not observe its hysteresis (z and the internal displacement).

{_table(("Num", "Damper", "c_min (N*s/m)", "c_max (N*s/m)"), action_rows)}

## Observation Space

`Box(low, high, ({sensors},), float32)` with `observation_mode="sensors"` (the default, entries
0-{sensors - 1}); `observation_mode="full"` appends the physical state and the tyre deflections
({len(full.names)} entries).
`observation_noise` adds zero-mean Gaussian measurement noise (a standard deviation per signal
or entry, seeded per episode; Box-Muller deviates, within 6.66 standard deviations) and
`observation_delay` shows each measurement that many control steps late (the damping entries,
the damper's own state, are exact and current).

{_table(("Num", "Observation", "Unit", "Min", "Max", "Meaning"), observation_rows)}

## Rewards

Minus the weighted mean squares over the control step of the ISO 2631-1 Wk-weighted heave
acceleration, the pitch and roll accelerations (of a body that pitches, rolls), the dynamic tyre load over the
static load and the stroke over the travel limit, summed over the wheels. Default weights:
{weights} (the passive car scores about -1 per step on the default road).

## Starting State

At rest at static equilibrium on the road under the wheels, the dampers at c_min.

## Episode End

Truncation after `episode_duration` (10 s) or `max_episode_steps` control steps, with the
episode's metrics in `info`; termination only for a non-finite state (reward -1000).

## Rendering

`render_mode="rgb_array"` (frames `uint8 (320, 640, 3)`) or `"human"` (a window at the control
rate): a side view of the car on the road, dampers coloured by the damping in effect
(`suspension_gym.envs.render`; pygame, the `render` extra).

## Arguments

{_table(("Keyword", "Default", "Meaning"), keyword_rows)}
"""
