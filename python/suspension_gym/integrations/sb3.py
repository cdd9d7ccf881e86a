"""A Stable-Baselines3 ``VecEnv`` over the native vector environment.
Reference: docs/training.md, "The SB3 adapter"."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from ..envs.vector import SemiActiveVectorEnv

#: The gymnasium vector wrappers the adapter steps through: stateless transforms of the
#: observations, actions or rewards.
TRANSFORM_WRAPPERS = (
    gym.vector.VectorObservationWrapper,
    gym.vector.VectorActionWrapper,
    gym.vector.VectorRewardWrapper,
)


class SB3VecEnv(VecEnv):
    """Present a :class:`~suspension_gym.envs.vector.SemiActiveVectorEnv` (possibly wrapped in
    gymnasium's vector transforms) as an SB3 ``VecEnv``."""

    def __init__(self, venv: gym.vector.VectorEnv):
        native = getattr(venv, "unwrapped", venv)
        if not isinstance(native, SemiActiveVectorEnv):
            raise ValueError(
                "invalid `venv`: SB3VecEnv needs suspension_gym's native vector env "
                '(gym.make_vec(..., vectorization_mode="vector_entry_point"))'
            )
        layer = venv
        while layer is not native:
            if not isinstance(layer, TRANSFORM_WRAPPERS):
                raise ValueError(
                    f"invalid `venv`: SB3VecEnv steps through gymnasium's observation, action and reward "
                    f"transforms only, and {type(layer).__name__} is none of them; wrap the SB3VecEnv in "
                    "SB3's VecEnvWrappers (VecMonitor, VecNormalize, ...) instead"
                )
            layer = layer.env
        #: The vector env as given (its wrappers apply). Any: its reset takes one seed per
        #: sub-environment (the native env's and gymnasium's vector wrappers' do; VectorEnv's stub: an int).
        self.venv: Any = venv
        #: The native vector env behind the wrappers.
        self.native = native
        self._actions: np.ndarray | None = None
        super().__init__(native.num_envs, venv.single_observation_space, venv.single_action_space)

    # SB3 VecEnv API ---------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        seeds = self._seeds
        if all(s is None for s in seeds):
            obs, _ = self.venv.reset()
        else:
            if any(s is None for s in seeds):
                raise ValueError("invalid `seed`: seed all sub-environments or none")
            obs, _ = self.venv.reset(seed=[int(s) for s in seeds if s is not None])  # none is None (checked)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        actions = np.asarray(self._actions, dtype=np.float32).reshape(self.num_envs, -1)
        self._actions = None
        obs, rewards, terminated, truncated, infos = self.venv.step(actions)
        dones = terminated | truncated
        step_infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            done_idx = np.flatnonzero(dones)
            if self.native.autoreset_mode == AutoresetMode.SAME_STEP:
                final_obs, episode = infos["final_obs"], infos["final_info"]
                terminal = {i: final_obs[i] for i in done_idx}
            else:
                episode = infos
                terminal = {i: obs[i].copy() for i in done_idx}
                obs, _ = self.venv.reset(options={"reset_mask": dones})
            names = [k for k in episode if not k.startswith("_")]
            for i in done_idx:
                info = step_infos[i]
                info["terminal_observation"] = terminal[i]
                info["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                info["episode_metrics"] = {k: episode[k][i].item() for k in names}
        return obs, rewards.astype(np.float32), dones, step_infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        values = self.native.get_attr(attr_name)
        return [values[i] for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError(f"cannot set `{attr_name}` on individual sub-environments of the native vector env")

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any) -> list[Any]:
        raise AttributeError(f"the native vector env has no per-sub-environment method `{method_name}`")

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """Every sub-environment's frame when the native env renders ``rgb_array`` (SB3's
        ``render`` tiles them, ``VecVideoRecorder`` records that), else None per env."""
        if self.native.render_mode == "rgb_array":
            return list(self.native.render() or ())
        return [None for _ in range(self.num_envs)]

    def _get_indices(self, indices: VecEnvIndices) -> Iterable[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices
