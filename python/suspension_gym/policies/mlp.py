"""The ``policy.npz`` format: a trained agent's deterministic policy as plain numpy arrays, so that
evaluating it needs no torch (the network is evaluated in Rust, ``_core.NetworkPolicy``). This
module is its one owner: :func:`write` (used by :mod:`suspension_gym.train`) and :func:`read`
(used by :func:`suspension_gym.benchmark.load_agent`). Reference: docs/training.md, "The
exported policy file"."""

from __future__ import annotations

import dataclasses
import json
import pathlib
from collections.abc import Sequence
from typing import Any

import numpy as np

from .. import _core

#: The hidden-layer activations the format supports (torch's module names).
ACTIVATIONS = ("Tanh", "ReLU", "Identity")


@dataclasses.dataclass(frozen=True)
class MlpPolicy:
    """A deterministic MLP policy with its observation normalisation."""

    #: (weight, bias) of each linear layer, first to last.
    layers: tuple[tuple[np.ndarray, np.ndarray], ...]
    #: Activation between the layers (a key of :data:`ACTIVATIONS`).
    activation: str
    #: Whether the output is tanh-squashed onto the action bounds (else clipped to them).
    squash: bool
    #: Observation normalisation.
    obs_mean: np.ndarray
    obs_var: np.ndarray
    clip_obs: float
    epsilon: float
    #: Action bounds.
    action_low: np.ndarray
    action_high: np.ndarray
    #: The algorithm that trained it.
    algorithm: str
    #: A residual agent's law (:meth:`suspension_gym.residual.ResidualSpec.to_dict`), else None.
    residual: dict[str, Any] | None = None
    #: The network in Rust (built from the fields; ValueError naming the field that is invalid).
    native: _core.NetworkPolicy = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "native", self._native())

    def _native(self) -> _core.NetworkPolicy:
        def f64(values: Any) -> np.ndarray:
            return np.ascontiguousarray(values, dtype=np.float64)

        return _core.NetworkPolicy(
            [(f64(weight), f64(bias)) for weight, bias in self.layers],
            self.activation,
            bool(self.squash),
            f64(self.obs_mean),
            f64(self.obs_var),
            float(self.clip_obs),
            float(self.epsilon),
            f64(self.action_low),
            f64(self.action_high),
        )

    def __getstate__(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k != "native"}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        object.__setattr__(self, "native", self._native())

    @property
    def observation_dim(self) -> int:
        """Length of an observation."""
        return int(self.obs_mean.shape[0])

    def act(self, observation: Any) -> np.ndarray:
        """Actions (float32) for ``(obs_dim,)`` or ``(N, obs_dim)`` observations (read as
        float64). In f64: ``x = clip((obs - obs_mean) / sqrt(obs_var +
        epsilon), ±clip_obs)``, each layer ``x = x @ weight.T + bias`` with the activation
        between layers, then ``action_low + (tanh(x) + 1) / 2 * (action_high - action_low)`` if
        squashed, clipped to the action bounds."""
        return self.native.act(observation)


def write(path: pathlib.Path | str, policy: MlpPolicy) -> None:
    """Write `policy` to `path` (a ``.npz``)."""
    if policy.activation not in ACTIVATIONS:
        raise ValueError(f"invalid `activation`: {policy.activation!r}; supported: {', '.join(ACTIVATIONS)}")
    arrays: dict[str, Any] = {}
    for i, (weight, bias) in enumerate(policy.layers):
        arrays[f"w{i}"] = np.asarray(weight, dtype=np.float64)
        arrays[f"b{i}"] = np.asarray(bias, dtype=np.float64)
    arrays.update(
        layers=np.int64(len(policy.layers)),
        activation=np.array(policy.activation),
        squash=np.bool_(policy.squash),
        obs_mean=np.asarray(policy.obs_mean, dtype=np.float64),
        obs_var=np.asarray(policy.obs_var, dtype=np.float64),
        clip_obs=np.float64(policy.clip_obs),
        epsilon=np.float64(policy.epsilon),
        action_low=np.asarray(policy.action_low, dtype=np.float64),
        action_high=np.asarray(policy.action_high, dtype=np.float64),
        algorithm=np.array(policy.algorithm),
    )
    if policy.residual is not None:
        arrays["residual"] = np.array(json.dumps(policy.residual, sort_keys=True))
    np.savez(path, **arrays)


def read(path: pathlib.Path | str, algorithm: str = "unknown") -> MlpPolicy:
    """Read a ``policy.npz``; `algorithm` names the trainer when the file predates the
    ``algorithm`` entry."""
    arrays = np.load(path)
    activation = str(arrays["activation"])
    if activation not in ACTIVATIONS:
        raise ValueError(f"invalid `policy.npz`: unsupported activation {activation!r}")
    return MlpPolicy(
        layers=tuple((arrays[f"w{i}"], arrays[f"b{i}"]) for i in range(int(arrays["layers"]))),
        activation=activation,
        squash=bool(arrays["squash"]),
        obs_mean=arrays["obs_mean"],
        obs_var=arrays["obs_var"],
        clip_obs=float(arrays["clip_obs"]),
        epsilon=float(arrays["epsilon"]),
        action_low=arrays["action_low"],
        action_high=arrays["action_high"],
        algorithm=str(arrays["algorithm"]) if "algorithm" in arrays else algorithm,
        residual=json.loads(str(arrays["residual"])) if "residual" in arrays else None,
    )


def identity_normalisation(observation_dim: int) -> dict[str, Any]:
    """The normalisation fields of a policy trained without observation normalisation."""
    return {"obs_mean": np.zeros(observation_dim), "obs_var": np.ones(observation_dim), "clip_obs": np.inf, "epsilon": 0.0}


def layer_arrays(layers: Sequence[Any]) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """(weight, bias) float64 arrays of torch linear layers."""
    return tuple(
        (layer.weight.detach().cpu().numpy().astype(np.float64), layer.bias.detach().cpu().numpy().astype(np.float64))
        for layer in layers
    )
