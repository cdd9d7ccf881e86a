"""Policy search by evolution strategy: CMA-ES (Hansen's ``cma``) over the weights of a small MLP.

What :mod:`suspension_gym.train` runs with ``--algo cmaes``. Each generation, every candidate
network of the population drives the same episodes (common random numbers: the same roads,
classes and speeds for all, new ones every generation), all at once on one native vector env,
and CMA-ES ranks the candidates by their mean episode return, the benchmark's own objective:
no discount, no value function, no exploration noise on the actions, so the deterministic
policy is the one optimised. With a residual law (:mod:`suspension_gym.residual`) the output
layer starts at zero, so the search starts at the law's return.

The network: ``tanh`` hidden layers, a linear output clipped to [-1, 1] (the normalised action,
or the correction of a residual law); its inputs are the observations standardised with the
mean and standard deviation measured under the initial policy. It is exported as a
``policy.npz`` (:mod:`suspension_gym.policies.mlp`), which :func:`suspension_gym.benchmark.load_agent`
evaluates without torch. Requires the ``train`` extra (``cma``).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from .. import extras
from ..benchmark.evaluation import run_episodes
from ..policies import mlp, residual

#: Inputs beyond this many standard deviations are clipped (as VecNormalize clips).
CLIP_OBS = 10.0
#: Added to the measured variances.
EPSILON = 1e-8


def import_cma() -> Any:
    """The ``cma`` package, or ImportError saying how to install it."""
    extras.require("--algo cmaes", "cma")
    import cma

    return cma


@dataclasses.dataclass(frozen=True)
class Network:
    """The shape of the searched MLP."""

    observation_dim: int
    hidden: tuple[int, ...]
    action_dim: int

    @property
    def sizes(self) -> list[int]:
        return [self.observation_dim, *self.hidden, self.action_dim]

    @property
    def parameter_count(self) -> int:
        sizes = self.sizes
        return sum(sizes[i] * sizes[i + 1] + sizes[i + 1] for i in range(len(sizes) - 1))

    def layers(self, theta: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """(weight (out, in), bias) of each layer, from the flat parameter vector `theta`."""
        sizes, out, i = self.sizes, [], 0
        for n_in, n_out in zip(sizes[:-1], sizes[1:], strict=True):
            weight = theta[i : i + n_in * n_out].reshape(n_out, n_in)
            i += n_in * n_out
            out.append((weight, theta[i : i + n_out]))
            i += n_out
        return out

    def initial(self, rng: np.random.Generator) -> np.ndarray:
        """Hidden layers drawn with variance 1 / fan-in, the output layer zero (the network's
        first output is 0: the residual law alone, or mid-range damping)."""
        theta = np.zeros(self.parameter_count)
        sizes, i = self.sizes, 0
        for k, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
            if k < len(sizes) - 2:
                theta[i : i + n_in * n_out] = rng.normal(size=n_in * n_out) / np.sqrt(n_in)
            i += n_in * n_out + n_out
        return theta

    def population_outputs(self, thetas: Sequence[np.ndarray], x: np.ndarray) -> np.ndarray:
        """Outputs (P, E, action_dim) in [-1, 1] of the P candidates `thetas` on standardised
        inputs `x` (P, E, observation_dim), candidate p on its own rows."""
        per_layer = list(zip(*(self.layers(t) for t in thetas), strict=True))
        h = x
        for k, layer in enumerate(per_layer):
            weights = np.stack([w for w, _ in layer])
            biases = np.stack([b for _, b in layer])
            h = np.einsum("ped,pod->peo", h, weights) + biases[:, None, :]
            if k + 1 < len(per_layer):
                h = np.tanh(h)
        return np.clip(h, -1.0, 1.0)

    def export(
        self, theta: np.ndarray, mean: np.ndarray, var: np.ndarray, residual_spec: residual.ResidualSpec | None = None
    ) -> mlp.MlpPolicy:
        """The candidate `theta` as a ``policy.npz`` policy (the same outputs), recording the
        law a residual agent corrects."""
        return mlp.MlpPolicy(
            layers=tuple((w.copy(), b.copy()) for w, b in self.layers(theta)),
            activation="Tanh" if self.hidden else "Identity",
            squash=False,
            obs_mean=np.asarray(mean, dtype=np.float64),
            obs_var=np.asarray(var, dtype=np.float64),
            clip_obs=CLIP_OBS,
            epsilon=EPSILON,
            action_low=-np.ones(self.action_dim),
            action_high=np.ones(self.action_dim),
            algorithm="CMA-ES",
            residual=None if residual_spec is None else residual_spec.to_dict(),
        )


class Rollouts:
    """Episodes of P candidates x E seeds at once on one native vector env of `env_id`."""

    def __init__(
        self,
        env_id: str,
        env_kwargs: dict[str, Any],
        rows: int,
        num_threads: int,
        residual_spec: residual.ResidualSpec | None,
    ) -> None:
        # Any: the native vector env (one seed per sub-environment), typed as a bare VectorEnv.
        self.venv: Any = gym.make_vec(
            env_id, num_envs=rows, vectorization_mode="vector_entry_point", num_threads=num_threads, **env_kwargs
        )
        self.rows = rows
        self.spec = residual_spec
        self.law = None if residual_spec is None else residual_spec.make_law(self.venv)
        self.observation_dim = int(np.prod(self.venv.single_observation_space.shape or (1,)))
        self.action_dim = int(np.prod(self.venv.single_action_space.shape or (1,)))

    def run(
        self,
        act: Callable[[np.ndarray], np.ndarray],
        seeds: Sequence[int],
        observe: Callable[[np.ndarray], None] | None = None,
    ) -> dict[str, np.ndarray]:
        """One episode per row, row r seeded ``seeds[r]``; ``act(obs)`` gives the network
        outputs per row (a residual's corrections, else the actions). Returns the episode
        returns and metrics per row (``"return"``, and the env's episode metrics)."""
        if len(seeds) != self.rows:
            raise ValueError(f"invalid `seeds`: need {self.rows}, got {len(seeds)}")
        obs, _ = self.venv.reset(seed=[int(s) for s in seeds])
        if self.law is not None:
            self.law.reset()

        def actions(obs: np.ndarray) -> np.ndarray:
            outputs = act(obs)
            if self.law is not None and self.spec is not None:
                base, _ = self.law.predict(obs)
                return residual.combine(base, outputs, self.spec.scale)
            return outputs.astype(np.float32)

        def seen(obs: np.ndarray, _actions: Any, done: np.ndarray) -> None:
            assert observe is not None
            observe(obs[~done])

        return run_episodes(self.venv, obs, actions, None if observe is None else seen)

    def close(self) -> None:
        self.venv.close()


def standardise(obs: np.ndarray, mean: np.ndarray, var: np.ndarray) -> np.ndarray:
    """Inputs as the exported policy computes them (:class:`suspension_gym.policies.mlp.MlpPolicy`)."""
    return np.clip((obs - mean) / np.sqrt(var + EPSILON), -CLIP_OBS, CLIP_OBS)


def observation_statistics(
    rollouts: Rollouts, network: Network, theta: np.ndarray, seeds: Sequence[int]
) -> tuple[np.ndarray, np.ndarray]:
    """Mean and variance of the observations over episodes of the policy `theta` (identity
    inputs)."""
    seen: list[np.ndarray] = []
    zeros, ones = np.zeros(network.observation_dim), np.ones(network.observation_dim)

    def act(obs: np.ndarray) -> np.ndarray:
        return network.population_outputs([theta], standardise(obs, zeros, ones)[None])[0]

    rollouts.run(act, seeds, observe=lambda obs: seen.append(obs.astype(np.float64)))
    data = np.concatenate(seen)
    return data.mean(axis=0), data.var(axis=0)


def candidate_returns(
    rollouts: Rollouts, network: Network, thetas: Sequence[np.ndarray], seeds: Sequence[int], mean: np.ndarray, var: np.ndarray
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Mean return of each candidate over the episodes `seeds` (every candidate the same ones),
    and every row's results."""
    p, e = len(thetas), len(seeds)

    def act(obs: np.ndarray) -> np.ndarray:
        x = standardise(obs, mean, var).reshape(p, e, -1)
        return network.population_outputs(thetas, x).reshape(p * e, -1)

    result = rollouts.run(act, [s for _ in range(p) for s in seeds])
    return result["return"].reshape(p, e).mean(axis=1), result


@dataclasses.dataclass
class SearchResult:
    """What :func:`search` found."""

    #: The network and the exported policy of the selected candidate.
    network: Network
    policy: mlp.MlpPolicy
    #: Validation results during the search: ``timesteps``, ``generation``, ``mean_return``,
    #: metrics, and ``wall_time_s`` since the search began (its validations included).
    evaluations: list[dict[str, Any]]
    #: The selected policy's validation result.
    final_evaluation: dict[str, float]
    #: The initial network's validation result (a residual law alone: its output starts at zero).
    initial_evaluation: dict[str, float]
    #: "last" or "best evaluation, at <n> timesteps".
    selected: str
    generations: int
    timesteps: int
    population: int


#: The episode metrics a validation result averages (with the mean return), here and in
#: :func:`suspension_gym.train.evaluate_model`.
VALIDATION_METRICS = ("iso_weighted_heave_rms", "pitch_acc_rms", "tyre_load_ratio_rms", "stroke_peak")


def summary(result: dict[str, np.ndarray]) -> dict[str, float]:
    """A validation result: the mean return and the means of :data:`VALIDATION_METRICS` over
    the episodes of `result` (as :meth:`Rollouts.run` returns them)."""
    out = {"mean_return": float(np.mean(result["return"]))}
    for key in VALIDATION_METRICS:
        if key in result:
            out[key] = float(np.nanmean(result[key]))
    return out


def search(
    env_id: str,
    env_kwargs: dict[str, Any],
    residual_spec: residual.ResidualSpec | None,
    hidden: Sequence[int],
    episodes: int,
    population: int | None,
    sigma: float,
    timesteps: int,
    seed: int,
    num_threads: int,
    eval_every: int,
    eval_seeds: Sequence[int],
    train_seed_limit: int,
    keep_best: bool,
    progress: Callable[[int], None] | None = None,
    log: Callable[[str], None] | None = None,
) -> SearchResult:
    """CMA-ES over the network's weights until `timesteps` env-steps are spent (whole
    generations). Each generation's `episodes` training seeds are drawn from [0,
    `train_seed_limit`) by a generator seeded `seed`; the CMA mean is evaluated on `eval_seeds`
    every `eval_every` env-steps (0: only at the end), and with `keep_best` the best evaluated
    mean is selected instead of the last."""
    cma = import_cma()
    start = time.perf_counter()
    rng = np.random.default_rng(seed)
    probe = Rollouts(env_id, env_kwargs, episodes, num_threads, residual_spec)
    network = Network(probe.observation_dim, tuple(hidden), probe.action_dim)
    theta0 = network.initial(rng)
    mean, var = observation_statistics(probe, network, theta0, rng.integers(0, train_seed_limit, size=episodes).tolist())
    probe.close()
    options = {"seed": seed + 1, "verbose": -9, "CMA_diagonal": True}
    if population:
        options["popsize"] = population
    strategy = cma.CMAEvolutionStrategy(theta0, sigma, options)
    p = int(strategy.popsize)
    rollouts = Rollouts(env_id, env_kwargs, p * episodes, num_threads, residual_spec)
    validation = Rollouts(env_id, env_kwargs, len(eval_seeds), num_threads, residual_spec)

    def evaluate(theta: np.ndarray) -> dict[str, float]:
        return summary(candidate_returns(validation, network, [theta], eval_seeds, mean, var)[1])

    # The output layer starts at zero: the initial network is the residual law alone.
    initial = evaluate(theta0)
    if log is not None and residual_spec is not None:
        log(f"the law alone: mean return {initial['mean_return']:.1f}")
    evaluations: list[dict[str, Any]] = []
    best: tuple[dict[str, Any], np.ndarray] | None = None
    spent, generation, next_eval = 0, 0, eval_every
    while spent < timesteps:
        thetas = strategy.ask()
        seeds = rng.integers(0, train_seed_limit, size=episodes).tolist()
        returns, rows = candidate_returns(rollouts, network, thetas, seeds, mean, var)
        strategy.tell(thetas, list(-returns))
        generation += 1
        steps = int(np.nansum(rows.get("episode_length", np.zeros(1))))
        spent += steps
        if progress is not None:
            progress(steps)
        if eval_every and spent >= next_eval:
            next_eval = (spent // eval_every + 1) * eval_every
            centre = np.array(strategy.mean)
            result = {"timesteps": spent, "generation": generation, **evaluate(centre)}
            result["wall_time_s"] = round(time.perf_counter() - start, 1)
            evaluations.append(result)
            if log is not None:
                log(f"eval at {spent} (generation {generation}): mean return {result['mean_return']:.1f}")
            if best is None or result["mean_return"] > best[0]["mean_return"]:
                best = (result, centre)
    rollouts.close()
    last = np.array(strategy.mean)
    final = evaluate(last)
    selected, chosen = "last", last
    if keep_best and best is not None and best[0]["mean_return"] > final["mean_return"]:
        selected, chosen = f"best evaluation, at {best[0]['timesteps']} timesteps", best[1]
        final = {k: v for k, v in best[0].items() if k not in ("timesteps", "generation", "wall_time_s")}
    validation.close()
    return SearchResult(
        network=network,
        policy=network.export(chosen, mean, var, residual_spec),
        evaluations=evaluations,
        final_evaluation=final,
        initial_evaluation=initial,
        selected=selected,
        generations=generation,
        timesteps=spent,
        population=p,
    )
