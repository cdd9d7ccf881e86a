"""Single Gymnasium environments over the Rust engine (a batch of one).

``gym.make("suspension_gym/SemiActiveHalfCar-v0", **kwargs)`` (and the quarter and full car's
ids). Each class's docstring lists its spaces, rewards, episode end and every keyword argument,
made from the core's own tables (:func:`suspension_gym.envs.facts.env_docstring`).
"""

from __future__ import annotations

import secrets
import sys
from typing import Any

import gymnasium as gym
import numpy as np

from .. import _core
from .facts import RENDER_MODES, EngineAttributes, check_options, check_render_mode, env_docstring, make_spaces


def _time_limit_of_gymnasium_make() -> int | None:
    """The episode length asked of the ``gymnasium.make`` call that is constructing this
    environment (its ``max_episode_steps`` argument, else its spec's), if there is one.

    ``gym.make`` keeps ``max_episode_steps`` to itself and wraps the environment in a
    ``TimeLimit``; the environment must know its last step to report the episode's metrics there
    and to end episodes as the native vector env does, so it reads the value off the calling
    frame of ``make``: ``make`` takes ``max_episode_steps`` out of the keywords before it calls the
    constructor and sets the env's spec without it, so the env has no other way to know it.
    Constructed any other way, the environment takes ``max_episode_steps`` as a keyword argument.
    """
    make_code = gym.envs.registration.make.__code__
    frame = sys._getframe(1)
    for _ in range(8):
        next_frame = frame.f_back
        if next_frame is None:
            return None
        frame = next_frame
        if frame.f_code is make_code:
            steps = frame.f_locals.get("max_episode_steps")
            if steps is None:
                spec = frame.f_locals.get("env_spec")
                steps = getattr(spec, "max_episode_steps", None)
            return None if steps is None or steps == -1 else int(steps)
    return None


class SemiActiveSuspensionEnv(EngineAttributes, gym.Env):
    """A semi-active suspension; see the model classes for their documentation."""

    metadata: dict[str, Any] = {"render_modes": list(RENDER_MODES), "render_fps": 100}
    #: "quarter", "half" or "full" (the subclass's model).
    model = "half"

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        check_render_mode(render_mode)
        if "max_episode_steps" not in kwargs:
            steps = _time_limit_of_gymnasium_make()
            if steps is not None:
                kwargs["max_episode_steps"] = steps
        self._kwargs = dict(kwargs)
        self._core = _core.SingleEngine(self.model, secrets.randbits(64), **kwargs)
        self.facts = self._core.facts()
        self.render_mode = render_mode
        # The side view (suspension_gym.envs.render, pygame) is made on the first frame drawn; without
        # a render mode nothing of it is imported or kept.
        self._view: Any = None
        self._last_obs: np.ndarray | None = None
        self.action_space, self.observation_space = make_spaces(self.facts)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.facts.control_dt)}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Start an episode; ``seed`` makes it fully deterministic and names its road. No
        ``options`` are defined (any key is rejected)."""
        check_options(options, ())
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
            raise ValueError(f"invalid `seed`: must be None or a non-negative integer, got {seed!r}")
        super().reset(seed=None if seed is None else int(seed))
        obs = self._core.reset(seed)
        if self.render_mode is not None:
            self._last_obs = obs.copy()
            if self.render_mode == "human":
                self.render()
        return obs, self.parameter_info()

    def parameter_info(self) -> dict[str, float]:
        """The vehicle parameters drawn for this episode with ``param_ranges``, by their
        ``param_<name>`` names (empty without): what :meth:`reset` returns as its info."""
        names = self.facts.parameter_names
        if not names:
            return {}
        return {name: float(value) for name, value in zip(names, self._core.parameter_draws())}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Advance one control step. NaN/inf or wrongly shaped actions raise ``ValueError``
        and leave the environment unchanged; finite out-of-range actions saturate."""
        obs, reward, terminated, truncated, info = self._core.step(action)
        if self.render_mode is not None:
            self._last_obs = obs.copy()
            if self.render_mode == "human":
                self.render()
        return obs, reward, terminated, truncated, ({} if info is None else info)

    def render(self) -> np.ndarray | None:
        """The frame (``render_mode="rgb_array"``: ``uint8 (H, W, 3)``), or draw it in the window
        (``"human"``, done after every step; returns None); see :mod:`suspension_gym.envs.render`.
        Without a render mode: a warning, and None."""
        if self.render_mode is None:
            gym.logger.warn('calling render() without a render_mode; make the env with render_mode="rgb_array"')
            return None
        if self._view is None:
            from .render import SideView

            self._view = SideView(self.facts)
        heights, travelled = self.road_around(self._view.road_offsets())
        self._view.draw(self.state, self._last_obs, heights, travelled, self.motion())
        if self.render_mode == "rgb_array":
            return self._view.rgb_array()
        self._view.show(self.metadata["render_fps"])
        return None

    def close(self) -> None:
        """Close the render window, if any."""
        if self._view is not None:
            self._view.close()
            self._view = None

    @property
    def state(self) -> np.ndarray:
        """The physical state vector, in the order of :attr:`state_names`."""
        return self._core.state()

    def road_around(self, offsets: Any) -> tuple[np.ndarray, float]:
        """Road heights (m) at ``offsets`` (m) from the front wheel's position now (positive
        ahead), and the distance (m) the front wheel has travelled this episode."""
        return self._core.road_around([float(x) for x in np.ravel(offsets)])

    def motion(self) -> tuple[float, float]:
        """Time (s) since the episode began, and the speed (m/s)."""
        return self._core.motion()

    def set_trace(self, on: bool = True) -> None:
        """Record every physics step from now on (``on=False`` to stop); see :meth:`take_trace`."""
        self._core.set_trace(bool(on))

    def take_trace(self) -> dict[str, np.ndarray]:
        """The physics-step record since the last call (the same layout as
        :meth:`suspension_gym.envs.vector.SemiActiveVectorEnv.take_trace`)."""
        return self._core.take_trace()

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        core = state.pop("_core")
        state.pop("facts")
        state["_view"] = None  # pygame objects do not pickle; the copy draws its own
        state["_core_state"] = core.save_state()
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        saved, last_obs = state.pop("_core_state")
        self.__dict__.update(state)
        self._core = _core.SingleEngine(self.model, 0, **self._kwargs)
        self.facts = self._core.facts()
        self._core.load_state(saved, list(last_obs))


class SemiActiveHalfCarEnv(SemiActiveSuspensionEnv):
    model = "half"


class SemiActiveQuarterCarEnv(SemiActiveSuspensionEnv):
    model = "quarter"


class SemiActiveFullCarEnv(SemiActiveSuspensionEnv):
    model = "full"


SemiActiveHalfCarEnv.__doc__ = env_docstring("half")
SemiActiveQuarterCarEnv.__doc__ = env_docstring("quarter")
SemiActiveFullCarEnv.__doc__ = env_docstring("full")
