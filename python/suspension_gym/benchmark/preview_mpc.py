"""``preview_mpc``: a receding-horizon reference with road preview, on the clairvoyant bound's
machinery. Reference: docs/benchmark.md, "Road preview"."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from .. import _core
from .bound import _engine_kwargs, model_of, replay, single_threaded_blas

#: The window covers the preview and at least this long (s): the body's motion (about 1.2 Hz)
#: settles within it.
HORIZON_SECONDS = 1.0
#: L-BFGS-B options of the first window (from the constant start) and of every later one (warm
#: started from the previous plan, shifted by one step).
FIRST_WINDOW_OPTIONS: dict[str, Any] = {"maxiter": 300, "maxfun": 600, "maxcor": 20, "ftol": 1e-12, "gtol": 1e-10}
WINDOW_OPTIONS: dict[str, Any] = {"maxiter": 12, "maxfun": 24, "maxcor": 10, "ftol": 1e-12, "gtol": 1e-10}


def horizon_steps(env: Any) -> int:
    """The window (control steps) for `env`: its preview time at the middle of its speeds, and at
    least :data:`HORIZON_SECONDS`."""
    low, high = env.unwrapped.speed_range
    preview_time = env.unwrapped.preview_distance / (0.5 * (low + high))
    return max(1, math.ceil(max(HORIZON_SECONDS, preview_time) / env.unwrapped.control_dt - 1e-9))


class Planner:
    """``preview_mpc`` along one episode, whoever drives it: :meth:`plan` gives the step's action
    (at every control step L-BFGS-B maximises the return of the next ``horizon`` steps, default
    :func:`horizon_steps`, from the plant's exact state over the road as the preview sees it:
    env-core ``env/receding.rs``; ``wheelbase_memory``: the rear's road between the axles known,
    as the front drove over it), and :meth:`advance` steps the plant with the action applied,
    the planner's or another's (a learner it teaches). Call both inside
    :func:`~suspension_gym.benchmark.bound.single_threaded_blas`."""

    def __init__(
        self,
        env_id: str,
        env_kwargs: Mapping[str, Any],
        seed: int,
        horizon: int | None = None,
        window_options: Mapping[str, Any] | None = None,
        wheelbase_memory: bool = True,
    ) -> None:
        kwargs = _engine_kwargs(env_kwargs)
        env: Any = gym.make(env_id, disable_env_checker=True, **kwargs)
        self.horizon = horizon_steps(env) if horizon is None else int(horizon)
        env.close()
        self.mpc = _core.PreviewMpc(model_of(env_id), int(seed), self.horizon, wheelbase_memory, **kwargs)
        self.low, self.high = self.mpc.action_bounds()
        self.evaluations = 0
        self._plan = np.tile(0.5 * (self.low + self.high), (self.mpc.window_steps, 1))
        self._scale = max(abs(self.mpc.window_return_and_gradient(self._plan)[0]), 1e-12)
        self._options = dict(FIRST_WINDOW_OPTIONS)
        self._window_options = dict(window_options or WINDOW_OPTIONS)

    @property
    def done(self) -> bool:
        """Whether the episode has ended (its last step taken, or a non-finite state)."""
        return self.mpc.step >= self.mpc.steps or self.mpc.terminated

    def _objective(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        self.evaluations += 1
        value, gradient = self.mpc.window_return_and_gradient(x.reshape(-1, self.mpc.n_dampers))
        if not np.isfinite(value):
            return float("inf"), np.zeros(x.size)
        return -value / self._scale, -gradient.ravel() / self._scale

    def plan(self) -> np.ndarray:
        """The action (float32, per damper, in the env's physical units) of the current step."""
        from scipy.optimize import minimize

        steps = self.mpc.window_steps
        plan = self._plan[:steps]
        bounds = list(zip(np.tile(self.low, steps), np.tile(self.high, steps)))
        result = minimize(self._objective, plan.ravel(), jac=True, method="L-BFGS-B", bounds=bounds, options=self._options)
        self._options = self._window_options
        self._plan = np.clip(result.x.reshape(steps, -1), self.low, self.high)
        return self._plan[0].astype(np.float32)

    def advance(self, action: np.ndarray) -> None:
        """Step the plant with `action` (what the env steps with) and shift the plan by a step."""
        self.mpc.advance(action)
        self._plan = np.concatenate([self._plan[1:], self._plan[-1:]])


def episode(
    env_id: str,
    env_kwargs: Mapping[str, Any],
    seed: int,
    horizon: int | None = None,
    window_options: Mapping[str, Any] | None = None,
    wheelbase_memory: bool = True,
) -> dict[str, Any]:
    """One episode of ``preview_mpc`` (:class:`Planner`), its own actions applied. Returns
    ``return`` (the plant's), ``actions`` (float32, steps x dampers: what an environment steps
    with), ``horizon``, ``evaluations`` and ``seconds`` (CPU time of this thread)."""
    began = time.thread_time()
    planner = Planner(env_id, env_kwargs, seed, horizon, window_options, wheelbase_memory)
    mpc = planner.mpc
    applied = []
    with single_threaded_blas():
        while mpc.step < mpc.steps:
            action = planner.plan()
            applied.append(action)
            planner.advance(action)
            if mpc.terminated:
                # A non-finite state ends the episode, as it ends the environment's: the rest
                # of the actions are never stepped.
                applied += [action] * (mpc.steps - mpc.step)
                break
    return {
        "return": mpc.episode_return,
        "actions": np.array(applied, dtype=np.float32),
        "horizon": planner.horizon,
        "evaluations": planner.evaluations,
        "seconds": time.thread_time() - began,
    }


class PreviewMpcReference:
    """``preview_mpc`` as a policy of the benchmark (:func:`suspension_gym.benchmark.evaluate`
    steps the actions it plans per episode with :func:`episode`)."""

    name = "preview_mpc"

    def plan(self, env_id: str, env_kwargs: Mapping[str, Any], seeds: Sequence[int]) -> np.ndarray:
        return np.stack([episode(env_id, env_kwargs, seed)["actions"] for seed in seeds])

    def cache_identity(self) -> dict[str, Any]:
        """What determines its actions beside the code and the episodes: its optimiser's settings."""
        return {"reference": self.name, "horizon_s": HORIZON_SECONDS, "first": FIRST_WINDOW_OPTIONS, "later": WINDOW_OPTIONS}


def evaluate_mpc(env_id: str, env_kwargs: Mapping[str, Any], seeds: Sequence[int], **options: Any) -> dict[str, Any]:
    """``preview_mpc`` on each seed's episode, its actions replayed through the environment:
    what :func:`suspension_gym.benchmark.evaluate` returns (``return`` and the metrics per seed),
    with ``seconds`` (CPU per episode) and ``evaluations`` per seed."""
    runs = [episode(env_id, env_kwargs, seed, **options) for seed in seeds]
    out = replay(env_id, env_kwargs, seeds, np.stack([r["actions"] for r in runs]))
    out["seconds"] = np.array([r["seconds"] for r in runs])
    out["evaluations"] = np.array([r["evaluations"] for r in runs])
    out["plant_return"] = np.array([r["return"] for r in runs])
    return out
