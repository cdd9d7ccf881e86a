"""DAgger (Ross, Gordon and Bagnell, AISTATS 2011) of the planning reference ``preview_mpc``: the
teacher drives the first round's episodes and the agent every later round's, the teacher labels
every state reached, and an MLP is fitted to all the labels so far. Reference: docs/training.md,
"Imitating preview_mpc"."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import gymnasium as gym
import numpy as np

from ..benchmark.bound import single_threaded_blas
from ..benchmark.preview_mpc import Planner
from ..policies import mlp
from . import cmaes

#: The teachers of ``--teacher``.
TEACHERS = ("preview_mpc",)
#: Keywords of what the agent observes and how its actions are scaled, which the teacher (on the
#: exact state, in the env's units) does not take.
AGENT_ONLY_KEYWORDS = ("normalize_actions", "observation_mode", "preview_memory")


def teacher_env_kwargs(env_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """The episode's keywords as the teacher takes them (without :data:`AGENT_ONLY_KEYWORDS`)."""
    return {k: v for k, v in env_kwargs.items() if k not in AGENT_ONLY_KEYWORDS}


def to_command(normalised: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Normalised actions in [-1, 1] as commands in [low, high] (float32)."""
    return (low + (np.clip(normalised, -1.0, 1.0) + 1.0) * 0.5 * (high - low)).astype(np.float32)


def to_normalised(command: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Commands in [low, high] as normalised actions in [-1, 1] (float32)."""
    return (2.0 * (command - low) / (high - low) - 1.0).astype(np.float32)


def labelled_episode(env_id: str, env_kwargs: Mapping[str, Any], seed: int, driver: mlp.MlpPolicy | None) -> dict[str, Any]:
    """One episode of `env_id` under `env_kwargs` (the agent's, normalised actions) seeded
    `seed`, driven by `driver` (None: the teacher), the teacher's action at every step.
    Returns ``observations`` (float32, steps x obs), ``labels`` (the teacher's normalised
    actions, float32, steps x dampers), ``return`` (the episode's) and ``teacher_agrees`` (the
    teacher's plant ended with the env's return, as it must)."""
    env: Any = gym.make(env_id, disable_env_checker=True, **{**env_kwargs, "normalize_actions": False})
    planner = Planner(env_id, teacher_env_kwargs(env_kwargs), seed)
    observation, _ = env.reset(seed=int(seed))
    observations, labels, total = [], [], 0.0
    with single_threaded_blas():
        while not planner.done:
            planned = planner.plan()
            observations.append(np.asarray(observation, dtype=np.float32))
            labels.append(to_normalised(planned, planner.low, planner.high))
            action = planned if driver is None else to_command(driver.act(observation), planner.low, planner.high)
            observation, reward, terminated, truncated, _ = env.step(action)
            planner.advance(action)
            total += float(reward)
            if terminated or truncated:
                break
    env.close()
    return {
        "observations": np.array(observations),
        "labels": np.array(labels),
        "return": total,
        "teacher_agrees": bool(np.isclose(total, planner.mpc.episode_return, rtol=1e-9, atol=1e-9)),
    }


def _labelled_episode(job: tuple[str, dict[str, Any], int, mlp.MlpPolicy | None]) -> dict[str, Any]:
    return labelled_episode(*job)


class Regressor:
    """The agent's MLP (tanh hidden layers, tanh-squashed output) fitted to the labels by mean
    squared error with Adam, continuing from the last fit; exported as a ``policy.npz`` policy
    with the data's observation normalisation."""

    def __init__(self, observation_dim: int, action_dim: int, hidden: Sequence[int], learning_rate: float, seed: int) -> None:
        import torch

        torch.manual_seed(seed)
        sizes = [observation_dim, *hidden, action_dim]
        modules: list[Any] = []
        for i in range(len(sizes) - 1):
            modules.append(torch.nn.Linear(sizes[i], sizes[i + 1]))
            if i < len(sizes) - 2:
                modules.append(torch.nn.Tanh())
        self.torch = torch
        self.net = torch.nn.Sequential(*modules)
        self.optimiser = torch.optim.Adam(self.net.parameters(), lr=learning_rate)
        self.generator = torch.Generator().manual_seed(seed)
        self.mean = np.zeros(observation_dim)
        self.var = np.ones(observation_dim)

    def fit(self, observations: np.ndarray, labels: np.ndarray, epochs: int, batch_size: int) -> float:
        """`epochs` passes over the data in minibatches of `batch_size`; the normalisation is
        the data's. Returns the last epoch's mean loss."""
        torch = self.torch
        self.mean, self.var = observations.mean(axis=0), observations.var(axis=0)
        x = torch.tensor(cmaes.standardise(observations.astype(np.float64), self.mean, self.var), dtype=torch.float32)
        y = torch.tensor(labels, dtype=torch.float32)
        loss_sum = 0.0
        for _ in range(epochs):
            order = torch.randperm(len(x), generator=self.generator)
            loss_sum = 0.0
            for start in range(0, len(x), batch_size):
                rows = order[start : start + batch_size]
                loss = ((torch.tanh(self.net(x[rows])) - y[rows]) ** 2).mean()
                self.optimiser.zero_grad()
                loss.backward()
                self.optimiser.step()
                loss_sum += float(loss.detach()) * len(rows)
        return loss_sum / len(x)

    def export(self) -> mlp.MlpPolicy:
        """The network as a ``policy.npz`` policy (its outputs, in f64)."""
        layers = [m for m in self.net if isinstance(m, self.torch.nn.Linear)]
        return mlp.MlpPolicy(
            layers=mlp.layer_arrays(layers),
            activation="Tanh" if len(layers) > 1 else "Identity",
            squash=True,
            obs_mean=np.asarray(self.mean, dtype=np.float64),
            obs_var=np.asarray(self.var, dtype=np.float64),
            clip_obs=cmaes.CLIP_OBS,
            epsilon=cmaes.EPSILON,
            action_low=-np.ones(layers[-1].out_features),
            action_high=np.ones(layers[-1].out_features),
            algorithm="DAgger",
        )


def validate(env_id: str, env_kwargs: Mapping[str, Any], policy: mlp.MlpPolicy, seeds: Sequence[int]) -> dict[str, float]:
    """The validation result (:func:`suspension_gym.training.cmaes.summary`) of `policy` over
    the episodes `seeds`, stepped in Rust."""
    venv: Any = gym.make_vec(env_id, num_envs=len(seeds), vectorization_mode="vector_entry_point", num_threads=1, **env_kwargs)
    venv.reset(seed=[int(s) for s in seeds])
    result = venv.run_episodes(policy.native)
    venv.close()
    return cmaes.summary(result)


@dataclasses.dataclass
class DaggerResult:
    """What :func:`train` made."""

    policy: mlp.MlpPolicy
    #: Per round: ``round``, ``episodes`` (labelled so far), ``timesteps``, ``driver_return``
    #: (the mean return of the round's episodes), ``loss``, ``mean_return`` (validation) and
    #: metrics, ``wall_time_s``.
    evaluations: list[dict[str, Any]]
    final_evaluation: dict[str, float]
    #: "last" or "best evaluation, round <n>".
    selected: str
    timesteps: int
    parameters: int


def train(
    env_id: str,
    env_kwargs: Mapping[str, Any],
    *,
    hidden: Sequence[int],
    rounds: int,
    first_round_episodes: int,
    episodes_per_round: int,
    epochs: int,
    batch_size: int,
    learning_rate: float,
    seeds: Callable[[int, int], list[int]],
    eval_seeds: Sequence[int],
    workers: int,
    keep_best: bool,
    log: Callable[[str], None],
    clock: Callable[[], float],
) -> DaggerResult:
    """`rounds` rounds of DAgger: round 0 labels `first_round_episodes` episodes the teacher
    drives, each later round `episodes_per_round` that the last fit drives; after each, the
    regressor continues its fit on every label so far for `epochs` epochs and is validated on
    `eval_seeds`. ``seeds(round, count)`` gives a round's episode seeds; `workers` processes
    label episodes side by side."""
    probe: Any = gym.make(env_id, disable_env_checker=True, **env_kwargs)
    observation_dim, action_dim = int(probe.observation_space.shape[0]), int(probe.action_space.shape[0])
    probe.close()
    regressor = Regressor(observation_dim, action_dim, hidden, learning_rate, seed=seeds(0, 1)[0])
    began = clock()
    observations: list[np.ndarray] = []
    labels: list[np.ndarray] = []
    evaluations: list[dict[str, Any]] = []
    best: tuple[float, mlp.MlpPolicy, dict[str, float], int] | None = None
    driver: mlp.MlpPolicy | None = None
    timesteps = 0
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for round_ in range(rounds):
            count = first_round_episodes if round_ == 0 else episodes_per_round
            jobs = [(env_id, dict(env_kwargs), seed, driver) for seed in seeds(round_, count)]
            episodes = list(pool.map(_labelled_episode, jobs))
            if not all(e["teacher_agrees"] for e in episodes):
                raise RuntimeError("the teacher's plant and the environment disagree on an episode's return")
            observations += [e["observations"] for e in episodes]
            labels += [e["labels"] for e in episodes]
            timesteps += sum(len(e["labels"]) for e in episodes)
            loss = regressor.fit(np.concatenate(observations), np.concatenate(labels), epochs, batch_size)
            driver = regressor.export()
            result = validate(env_id, env_kwargs, driver, eval_seeds)
            evaluation = {
                "round": round_,
                "episodes": len(observations),
                "timesteps": timesteps,
                "driver_return": float(np.mean([e["return"] for e in episodes])),
                "loss": loss,
                **result,
                "wall_time_s": round(clock() - began, 1),
            }
            evaluations.append(evaluation)
            log(
                f"round {round_} ({'teacher' if round_ == 0 else 'agent'} drove {count} episodes, mean return "
                f"{evaluation['driver_return']:.1f}; loss {loss:.4f}): validation mean return {result['mean_return']:.1f}"
            )
            if best is None or result["mean_return"] > best[0]:
                best = (result["mean_return"], driver, result, round_)
    assert best is not None and driver is not None
    if keep_best:
        policy, final, selected = best[1], best[2], f"best evaluation, round {best[3]}"
    else:
        policy, final, selected = driver, evaluations[-1], "last"
    parameters = sum(w.size + b.size for w, b in policy.layers)
    final = {k: v for k, v in final.items() if k == "mean_return" or k in cmaes.VALIDATION_METRICS}
    return DaggerResult(policy, evaluations, final, selected, timesteps, parameters)


def default_workers() -> int:
    """Processes labelling episodes: one per core."""
    return os.cpu_count() or 1
