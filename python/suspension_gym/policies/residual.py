"""Residual control: the agent's action is a correction on top of a classical law's command.
Reference: docs/training.md, "Residual control in detail"."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

from . import baselines

#: The largest correction scale: the width of the normalised action range.
MAX_SCALE = 2.0


@dataclasses.dataclass(frozen=True)
class ResidualSpec:
    """Which law a residual agent corrects, and how much it may correct it."""

    #: A baseline law (:data:`suspension_gym.baselines.NAMES`).
    law: str
    #: The law's gains: ``"thesis"`` or ``"tuned"`` (see :func:`suspension_gym.baselines.make`).
    gains: str = "tuned"
    #: Command = clip(law + scale * action, -1, 1); in (0, 2].
    scale: float = 0.5
    #: Overrides of single law gains and parameters.
    params: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.law not in baselines.NAMES:
            raise ValueError(f"invalid `law`: must be one of {', '.join(baselines.NAMES)}, got {self.law!r}")
        if self.gains not in baselines.GAINS:
            raise ValueError(f"invalid `gains`: must be one of {', '.join(map(repr, baselines.GAINS))}, got {self.gains!r}")
        scale = float(self.scale)
        if not (0.0 < scale <= MAX_SCALE):
            raise ValueError(f"invalid `scale`: must be in (0, {MAX_SCALE}], got {self.scale!r}")
        object.__setattr__(self, "scale", scale)
        object.__setattr__(self, "params", dict(self.params))

    def to_dict(self) -> dict[str, Any]:
        """The spec as JSON-ready values (what a training record stores)."""
        return {"law": self.law, "gains": self.gains, "scale": self.scale, "params": dict(self.params)}

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> ResidualSpec:
        """The spec :meth:`to_dict` wrote."""
        unknown = set(values) - {"law", "gains", "scale", "params"}
        if unknown:
            raise ValueError(f"invalid residual spec: unknown key {min(unknown)!r}; known: law, gains, scale, params")
        if "law" not in values:
            raise ValueError("invalid residual spec: `law` is missing")
        return cls(
            law=str(values["law"]),
            gains=str(values.get("gains", "tuned")),
            scale=float(values.get("scale", 0.5)),
            params=dict(values.get("params", {})),
        )

    def env_kwargs(self) -> dict[str, Any]:
        """The environment keywords the law needs (e.g. ``observation_mode="full"`` for the
        clipped LQR), with the normalised actions the residual needs."""
        return {**baselines.required_env_kwargs(self.law), "normalize_actions": True}

    def make_law(self, env: Any) -> baselines.Policy:
        """The law for `env` (any env :func:`suspension_gym.baselines.make` takes). ValueError
        when the env's actions are not normalised."""
        facts = baselines.env_facts(env)
        if not facts["normalize_actions"]:
            raise ValueError("invalid `env`: residual control needs normalised actions; make the env with normalize_actions=True")
        return baselines.make(self.law, env, gains=self.gains, **self.params)


def combine(base: np.ndarray, correction: Any, scale: float) -> np.ndarray:
    """``clip(base + scale * correction, -1, 1)`` (float32), the command a residual sends.
    ValueError naming `action` for a non-finite correction or one of another shape."""
    correction = np.asarray(correction, dtype=np.float64)
    if correction.shape != base.shape:
        if correction.size != base.size:
            raise ValueError(f"invalid `action`: expected shape {base.shape}, got {correction.shape}")
        correction = correction.reshape(base.shape)
    if not np.all(np.isfinite(correction)):
        raise ValueError("invalid `action`: must be finite")
    return np.clip(base.astype(np.float64) + scale * correction, -1.0, 1.0).astype(np.float32)


def _spec(law: str | ResidualSpec, gains: str, scale: float, params: Mapping[str, Any]) -> ResidualSpec:
    if isinstance(law, ResidualSpec):
        return law
    return ResidualSpec(law=law, gains=gains, scale=scale, params=params)


class ResidualAction(gym.Wrapper):
    """A single environment whose action is a correction of `law`'s command (see the module's
    docstring). ``law`` is a law's name (then ``gains``, ``scale`` and ``params`` apply) or a
    :class:`ResidualSpec`."""

    def __init__(self, env: gym.Env, law: str | ResidualSpec, gains: str = "tuned", scale: float = 0.5, **params: Any):
        super().__init__(env)
        self.spec_residual = _spec(law, gains, scale, params)
        #: The law the agent corrects.
        self.law = self.spec_residual.make_law(env)
        self._obs: np.ndarray | None = None
        self._start = True

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._obs, self._start = np.asarray(obs), True
        return obs, info

    def base_command(self) -> np.ndarray:
        """The law's command for the current observation (what a zero correction sends)."""
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        base, _ = self.law.predict(self._obs[None, :], episode_start=np.array([self._start]))
        return base[0]

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        command = combine(self.base_command(), action, self.spec_residual.scale)
        obs, reward, terminated, truncated, info = self.env.step(command)
        self._obs, self._start = np.asarray(obs), False
        return obs, reward, terminated, truncated, info


class VectorResidualAction(gym.vector.VectorActionWrapper):
    """The native vector env (or a gymnasium vector env of single envs) whose actions are
    corrections of `law`'s commands, row by row (see the module's docstring). It follows the
    env's autoreset mode to tell a stateful law where episodes start, and is a vector action
    transform, so :class:`suspension_gym.sb3.SB3VecEnv` steps through it."""

    def __init__(
        self, env: gym.vector.VectorEnv, law: str | ResidualSpec, gains: str = "tuned", scale: float = 0.5, **params: Any
    ):
        super().__init__(env)
        self.spec_residual = _spec(law, gains, scale, params)
        #: The law the agent corrects.
        self.law = self.spec_residual.make_law(env)
        self._mode = AutoresetMode(env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP))
        self._obs: np.ndarray | None = None
        self._starts = np.ones(self.num_envs, dtype=bool)
        self._pending = np.zeros(self.num_envs, dtype=bool)

    def reset(self, *, seed: Any = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        mask = None if options is None else options.get("reset_mask")
        if mask is None or self._obs is None:
            self._starts = np.ones(self.num_envs, dtype=bool)
            self._pending[:] = False
        else:
            mask = np.asarray(mask, dtype=bool)
            self._starts = self._starts | mask
            self._pending &= ~mask
        self._obs = np.asarray(obs)
        return obs, info

    def base_command(self) -> np.ndarray:
        """The law's commands for the current observations, one row per sub-environment."""
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        base, _ = self.law.predict(self._obs, episode_start=self._starts)
        return base

    def actions(self, actions: Any) -> np.ndarray:
        return combine(self.base_command(), actions, self.spec_residual.scale)

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        obs, rewards, terminated, truncated, info = self.env.step(self.actions(actions))
        done = np.asarray(terminated) | np.asarray(truncated)
        if self._mode == AutoresetMode.NEXT_STEP:
            # The rows that ended last step were reset by this one: their observation is an
            # episode's first.
            self._starts, self._pending = self._pending, done
        else:
            # SAME_STEP: a done row's observation is already the next episode's first.
            # DISABLED: the row waits for a reset with reset_mask, which flags it.
            self._starts = done if self._mode == AutoresetMode.SAME_STEP else np.zeros(self.num_envs, dtype=bool)
        self._obs = np.asarray(obs)
        return obs, rewards, terminated, truncated, info


class ResidualPolicy:
    """A correction policy (anything with ``predict(obs) -> (actions, _)``) on top of `law`, for
    `env`: ``predict`` returns the commands the residual wrappers would send, with the baselines'
    ``predict`` signature."""

    def __init__(self, agent: Any, spec: ResidualSpec, env: Any):
        self.agent = agent
        self.spec = spec
        self.name = str(getattr(agent, "name", type(agent).__name__))
        #: The law the agent corrects.
        self.law = spec.make_law(env)

    @property
    def is_stateful(self) -> bool:
        """Whether the law keeps a state between calls."""
        return self.law.is_stateful

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        """Commands (float32) for ``(obs_dim,)`` or ``(N, obs_dim)`` observations; `episode_start`
        flags the rows that start an episode (for a stateful law), as in
        :meth:`suspension_gym.baselines.Policy.predict`."""
        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 1
        batch = obs[None, :] if single else obs
        base, _ = self.law.predict(batch, episode_start=episode_start)
        correction, _ = self.agent.predict(batch, deterministic=True)
        command = combine(base, correction, self.spec.scale)
        return (command[0] if single else command), None

    def reset(self) -> None:
        """Forget the law's state: the next call starts every row's episode afresh."""
        self.law.reset()

    def __repr__(self) -> str:
        return f"ResidualPolicy({self.agent!r} on {self.spec.law!r} ({self.spec.gains} gains), scale={self.spec.scale})"
