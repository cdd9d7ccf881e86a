"""The native vector environment: all sub-environments stepped in one Rust call.

``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point", num_threads=T, **kwargs)``
returns a :class:`SemiActiveVectorEnv`. It takes the single environment's keyword arguments plus
``num_threads`` (default: all cores), ``autoreset_mode`` (``AutoresetMode.NEXT_STEP`` default,
``SAME_STEP`` or ``DISABLED``) and ``copy`` (return copies of the internal buffers, default True).

Sub-environment i reset with seed s is, bit for bit, the single environment reset with s + i,
and ``make_vec(..., vectorization_mode="sync")`` / ``"async"`` with the same keywords (including
``max_episode_steps``) gives the same observations, rewards, flags and episode infos.
With ``AutoresetMode.DISABLED`` nothing resets by itself: reset the sub-environments that ended
with ``reset(options={"reset_mask": mask})`` before stepping them again.
"""

from __future__ import annotations

import secrets
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from .. import _core
from .facts import ENGINE_FACTS, RENDER_MODES, EngineAttributes, check_options, check_render_mode, make_spaces

#: Attributes of the single environment that :meth:`SemiActiveVectorEnv.get_attr` reads for
#: each sub-environment (the sub-environments share one configuration).
SUB_ENV_ATTRIBUTES = (*ENGINE_FACTS, "facts", "render_mode", "metadata", "spec")


class SemiActiveVectorEnv(EngineAttributes, gym.vector.VectorEnv):
    """N semi-active suspensions stepped together in Rust, the GIL released, over the engine's
    own worker threads."""

    model = "half"
    #: Boxes (gymnasium's VectorEnv declares bare spaces): see :func:`~suspension_gym.envs.facts.make_spaces`.
    single_action_space: spaces.Box
    single_observation_space: spaces.Box

    def __init__(
        self,
        num_envs: int = 1,
        *,
        num_threads: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        copy: bool = True,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        check_render_mode(render_mode)
        self._render_mode = render_mode
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(
                f"invalid `autoreset_mode`: must be AutoresetMode.NEXT_STEP, SAME_STEP or DISABLED, got {autoreset_mode!r}"
            ) from None
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise ValueError(f"invalid `num_envs`: must be a positive integer, got {num_envs!r}")
        self._init_args = dict(num_envs=int(num_envs), num_threads=num_threads, autoreset_mode=mode.value, copy=copy, **kwargs)
        self._build(secrets.randbits(64))

    def _build(self, entropy: int) -> None:
        args = dict(self._init_args)
        num_envs, mode, self.copy = args.pop("num_envs"), args.pop("autoreset_mode"), args.pop("copy")
        if args.get("num_threads") is None:
            args.pop("num_threads")
        self._core = _core.VectorEngine(self.model, num_envs, entropy, autoreset_mode=mode, **args)
        self.facts = self._core.facts()
        self.num_envs = num_envs
        self.autoreset_mode = AutoresetMode(mode)
        self.metadata = {
            "autoreset_mode": self.autoreset_mode,
            "render_modes": list(RENDER_MODES),
            "render_fps": round(1.0 / self.facts.control_dt),
        }
        self.render_mode = self._render_mode
        # One side view, made on the first frame (suspension_gym.envs.render, pygame); none without a
        # render mode.
        self._view: Any = None
        self.single_action_space, self.single_observation_space = make_spaces(self.facts)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self._info_dtypes = tuple(np.int64 if count else np.float64 for count in self.facts.info_is_count)
        obs_dim = len(self.observation_names)
        self._obs = np.zeros((num_envs, obs_dim), dtype=np.float32)
        self._final_obs = np.zeros((num_envs, obs_dim), dtype=np.float32)
        self._rewards = np.zeros(num_envs, dtype=np.float64)
        self._terminations = np.zeros(num_envs, dtype=np.bool_)
        self._truncations = np.zeros(num_envs, dtype=np.bool_)
        self._info = np.zeros((num_envs, len(self.info_names)), dtype=np.float64)
        self._info_mask = np.zeros(num_envs, dtype=np.bool_)
        # Sub-environments whose episode ended at the last step (NEXT_STEP resets them at this one).
        self._ended = np.zeros(num_envs, dtype=np.bool_)
        # Whether every sub-environment was reset and not stepped since (run_episodes needs it).
        self._just_reset = False

    @property
    def num_threads(self) -> int:
        """Worker threads of the engine."""
        return self._core.num_threads

    def state(self, index: int) -> np.ndarray:
        """The physical state vector of sub-environment ``index``."""
        return self._core.state(index)

    def road_around(self, index: int, offsets: Any) -> tuple[np.ndarray, float]:
        """Road heights (m) of sub-environment ``index`` at ``offsets`` (m) from its front wheel
        (positive ahead), and the distance (m) its front wheel has travelled this episode."""
        return self._core.road_around(index, [float(x) for x in np.ravel(offsets)])

    def motion(self, index: int) -> tuple[float, float]:
        """Time (s) since sub-environment ``index``'s episode began, and its speed (m/s)."""
        return self._core.motion(index)

    def set_trace(self, index: int | None) -> None:
        """Record sub-environment ``index`` at every physics step from now on (None to stop)."""
        self._core.set_trace(index)

    def take_trace(self) -> dict[str, np.ndarray]:
        """The physics-step record since the last call: ``t``, ``heave``, ``pitch``, ``heave_acc``,
        ``pitch_acc`` and, shape (T, n_dampers), ``wheel_acc``, ``body_acc``, ``deflection``,
        ``stroke_velocity``, ``damping``, ``tire_force``, ``road``."""
        return self._core.take_trace()

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all sub-environments, or those of ``options["reset_mask"]`` (the only option).
        An integer seed seeds sub-environment i with ``seed + i``; a list gives each its own
        seed."""
        options = check_options(options, ("reset_mask",))
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            if seed < 0:
                raise ValueError(f"invalid `seed`: must be a non-negative integer, got {seed}")
            super().reset(seed=int(seed))
        mask = None
        if options.get("reset_mask") is not None:
            mask = np.asarray(options["reset_mask"])
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
                raise ValueError(
                    f"invalid `reset_mask`: must be a bool array of shape ({self.num_envs},), got {mask.dtype} {mask.shape}"
                )
            if not mask.any():
                raise ValueError("invalid `reset_mask`: must select at least one sub-environment")
            mask = np.ascontiguousarray(mask)
        self._core.reset(self._obs, seed=seed, mask=mask)
        self._ended[:] = False if mask is None else self._ended & ~mask
        self._just_reset = mask is None or bool(mask.all())
        if self.render_mode == "human":
            self.render()
        reset = np.ones(self.num_envs, dtype=np.bool_) if mask is None else mask.copy()
        return (self._obs.copy() if self.copy else self._obs), self._parameter_infos(reset)

    def run_episodes(
        self,
        policy: _core.Policy | _core.NetworkPolicy,
        record_actions: bool = False,
        law: _core.Policy | None = None,
        scale: float | None = None,
    ) -> dict[str, np.ndarray]:
        """Step every sub-environment from its observation after a reset until each has ended
        one episode, the native ``policy`` acting in Rust at every step, with no Python call per
        step: a law (``suspension_gym.baselines.Policy.native``), or a trained agent's network
        (``MlpPolicy.native``), which with ``law`` and ``scale`` corrects that law's commands as
        a residual agent does. Returns ``{<info name>: ..., "return": ...}``, one value per row
        (the episode's values at its end), and with ``record_actions`` also ``"actions"`` (rows
        x steps x dampers, float32, NaN after a row's episode ended). The rows that end early
        are stepped on (they autoreset) until the last ends; step or reset as usual afterwards.
        ValueError, and nothing changes, if a sub-environment was stepped since the last reset,
        with ``autoreset_mode`` DISABLED, or for a policy made for another observation or
        action scale."""
        if not self._just_reset:
            raise ValueError("invalid call: run_episodes needs every sub-environment just reset; call reset() first")
        if self.autoreset_mode == AutoresetMode.DISABLED:
            raise ValueError(
                "invalid `autoreset_mode`: run_episodes steps the rows that ended until the last ends, "
                "which needs NEXT_STEP or SAME_STEP, got DISABLED"
            )
        returns, infos, actions, terminated, truncated = self._core.run_episodes(policy, self._obs, record_actions, law, scale)
        self._just_reset = False
        self._terminations[:], self._truncations[:] = terminated, truncated
        self._ended = terminated | truncated
        result: dict[str, np.ndarray] = {name: infos[:, j] for j, name in enumerate(self.info_names)}
        result["return"] = returns
        if actions is not None:
            result["actions"] = actions
        return result

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every sub-environment. NaN/inf or wrongly shaped actions raise ``ValueError``
        and change nothing."""
        self._core.step(
            actions,
            self._obs,
            self._rewards,
            self._terminations,
            self._truncations,
            self._info,
            self._info_mask,
            self._final_obs,
        )
        self._just_reset = False
        infos: dict[str, Any] = self._episode_infos() if self._info_mask.any() else {}
        if self.facts.parameter_names:
            # The draws of the episodes that began in this step: with NEXT_STEP those that ended
            # at the last one, with SAME_STEP those that ended now.
            ended = self._terminations | self._truncations
            if self.autoreset_mode == AutoresetMode.NEXT_STEP:
                began = self._ended.copy()
            elif self.autoreset_mode == AutoresetMode.SAME_STEP:
                began = ended.copy()
            else:
                began = np.zeros(self.num_envs, dtype=np.bool_)
            self._ended = ended
            if began.any():
                # Merged with the values of the episodes that ended in this step (the same keys):
                # each sub-environment's own, as gymnasium's vector envs merge their infos.
                ended_values = infos if self.autoreset_mode == AutoresetMode.NEXT_STEP else {}
                for name, value in self._parameter_infos(began).items():
                    if name in ended_values:
                        value = value | ended_values[name] if name.startswith("_") else np.where(began, value, ended_values[name])
                    infos[name] = value
        if self.render_mode == "human":
            self.render()
        if self.copy:
            return self._obs.copy(), self._rewards.copy(), self._terminations.copy(), self._truncations.copy(), infos
        return self._obs, self._rewards, self._terminations, self._truncations, infos

    def render(self) -> tuple[np.ndarray, ...] | None:
        """``render_mode="rgb_array"``: the frame of every sub-environment (``uint8 (H, W, 3)``
        each, about 2 ms apiece), as gymnasium's SyncVectorEnv returns them; ``"human"``:
        sub-environment 0 drawn in a window (after every step; returns None). See
        :mod:`suspension_gym.envs.render`."""
        if self.render_mode is None:
            gym.logger.warn('calling render() without a render_mode; make the env with render_mode="rgb_array"')
            return None
        if self._view is None:
            from .render import SideView

            self._view = SideView(self.facts)
        offsets = self._view.road_offsets()

        def draw(index: int) -> None:
            heights, travelled = self.road_around(index, offsets)
            self._view.draw(self.state(index), self._obs[index], heights, travelled, self.motion(index))

        if self.render_mode == "human":
            draw(0)
            self._view.show(self.metadata["render_fps"])
            return None
        frames = []
        for index in range(self.num_envs):
            draw(index)
            frames.append(self._view.rgb_array())
        return tuple(frames)

    def close_extras(self, **kwargs: Any) -> None:
        """Close the render window, if any (also for an env whose construction was refused:
        gymnasium's ``__del__`` closes it)."""
        view = getattr(self, "_view", None)
        if view is not None:
            view.close()
            self._view = None

    def _parameter_infos(self, began: np.ndarray) -> dict[str, np.ndarray]:
        """The vehicle parameters drawn (``param_ranges``) for the episodes that began where
        ``began`` is set, as gymnasium's dict of arrays with ``_key`` masks (empty without)."""
        names = self.facts.parameter_names
        if not names:
            return {}
        draws = self._core.parameter_draws()
        values: dict[str, Any] = {}
        for j, name in enumerate(names):
            values[name] = np.where(began, draws[:, j], 0.0)
            values["_" + name] = began
        return values

    def parameter_draws(self) -> np.ndarray:
        """The vehicle parameters drawn (``param_ranges``) for every sub-environment's current
        episode, shape (num_envs, len(parameter_names)), in the order of ``parameter_names``."""
        return self._core.parameter_draws()

    def _episode_infos(self) -> dict[str, Any]:
        """Gymnasium's dict of arrays with ``_key`` masks for the episodes that ended."""
        mask = self._info_mask.copy()
        values: dict[str, Any] = {}
        for j, (name, dtype) in enumerate(zip(self.info_names, self._info_dtypes)):
            column = np.where(mask, self._info[:, j], 0.0).astype(dtype)
            values[name] = column
            values["_" + name] = mask
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(mask):
                final_obs[i] = self._final_obs[i].copy()
            return {"final_obs": final_obs, "_final_obs": mask, "final_info": values, "_final_info": mask}
        return values

    def get_attr(self, name: str) -> tuple[Any, ...]:
        """The attribute ``name`` of every sub-environment, as gymnasium's vector envs return it:
        one value per sub-environment. The sub-environments share one configuration, so these
        are the single environment's facts (:data:`SUB_ENV_ATTRIBUTES`), ``state`` (each
        sub-environment's own), ``action_space`` and ``observation_space`` (the single ones)."""
        if name == "state":
            return tuple(self.state(i) for i in range(self.num_envs))
        if name == "action_space":
            return (self.single_action_space,) * self.num_envs
        if name == "observation_space":
            return (self.single_observation_space,) * self.num_envs
        if name not in SUB_ENV_ATTRIBUTES:
            raise AttributeError(
                f"the sub-environments of the native vector env have no attribute {name!r}; "
                f"readable: state, action_space, observation_space, {', '.join(SUB_ENV_ATTRIBUTES)}"
            )
        return (getattr(self, name),) * self.num_envs

    def set_attr(self, name: str, values: Any) -> None:
        """Not supported: the sub-environments share one configuration held by the engine.
        Make a new environment with the keyword instead (e.g. ``reward_weights=...``)."""
        raise AttributeError(
            f"cannot set {name!r} on the sub-environments of the native vector env: they share one "
            "configuration, fixed at construction; make a new environment with the keyword instead"
        )

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """gymnasium's ``call``: the attribute ``name`` of each sub-environment (see
        :meth:`get_attr`); no per-sub-environment methods exist."""
        if args or kwargs:
            raise AttributeError(f"the sub-environments of the native vector env have no method {name!r}")
        return self.get_attr(name)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_core"] = state["_core"].save_state()
        state.pop("facts")
        state["_view"] = None  # pygame objects do not pickle; the copy draws its own
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        saved = state.pop("_core")
        self._init_args = state["_init_args"]
        self._render_mode = state.get("_render_mode")
        self._build(0)
        state["facts"] = self.facts
        # Buffers, spaces and generators exactly as pickled; then the engine's own state.
        self.__dict__.update(state)
        self._core.load_state(saved)


class HalfCarVectorEnv(SemiActiveVectorEnv):
    """Vector environment of the 4-DOF half car."""

    model = "half"


class QuarterCarVectorEnv(SemiActiveVectorEnv):
    """Vector environment of the 2-DOF quarter car."""

    model = "quarter"


class FullCarVectorEnv(SemiActiveVectorEnv):
    """Vector environment of the 7-DOF full car."""

    model = "full"
