"""Rollout datasets: episodes of any policy, generated on the native vector env, written as a
`Minari <https://minari.farama.org>`_ dataset (the Farama standard for offline RL).
Reference: docs/datasets.md, "Reference"."""

from __future__ import annotations

import argparse
import contextlib
import inspect
import json
import os
import re
import sys
import tempfile
import time
import warnings
from collections.abc import Iterator, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

from .. import ENV_IDS, HALF_CAR_ID, __version__, extras
from ..policies import baselines

#: How to get minari when it is missing.
#: Minari's per-episode reward statistics (what its DataCollector's EpisodeMetadataCallback
#: stores), written for every episode here too.
REWARD_STATISTICS = ("rewards_sum", "rewards_mean", "rewards_std", "rewards_max", "rewards_min")
#: Episode metadata key of the per-episode metrics: a float64 vector, in the order of the names
#: the dataset metadata holds under :data:`METRIC_NAMES_KEY`.
METRICS_KEY = "metrics"
#: Dataset metadata key of ``{"names": [...], "integer": [...]}``: the per-episode metrics in
#: their stored order, and those that are counts (stored exactly in float64, read as int64).
METRIC_NAMES_KEY = "episode_metrics"
#: Finished episodes are written to disk whenever this many of their steps are buffered.
DEFAULT_FLUSH_STEPS = 200_000
#: Minari's dataset id grammar, ``(namespace/)name-v<version>`` (the version is required).
DATASET_ID_PATTERN = re.compile(r"^(?:[-_\w][-_\w/]*[-_\w]+/)?[-_\w]+?-v\d+$")


def import_minari() -> Any:
    """``minari``, or an ImportError that says how to install it."""
    extras.require("Minari datasets", "minari")
    import minari

    return minari


def _policy_name(policy: Any) -> str:
    if isinstance(policy, str):
        return policy
    return str(getattr(policy, "name", type(policy).__name__))


def _required_env_kwargs(policy: Any, env_id: str) -> dict[str, Any]:
    """The environment keywords a policy's observations and actions need (as
    :func:`suspension_gym.benchmark.evaluate` applies them)."""
    if isinstance(policy, str):
        return baselines.required_env_kwargs(policy)
    if isinstance(policy, baselines.Policy):
        return policy.env_kwargs
    if callable(getattr(policy, "env_kwargs_for", None)):  # a trained agent (benchmark.AgentPolicy)
        return dict(policy.env_kwargs_for(env_id))
    return dict(getattr(policy, "env_kwargs", {}))


def resolve_env_kwargs(policy: Any, env_id: str, env_kwargs: dict[str, Any] | None) -> dict[str, Any]:
    """``env_kwargs`` with the keywords the policy needs added; a given keyword that contradicts
    the policy raises ValueError."""
    if env_kwargs is not None and not isinstance(env_kwargs, dict):
        raise ValueError(f"invalid `env_kwargs`: must be None or a dict, got {type(env_kwargs).__name__}")
    kwargs = dict(env_kwargs or {})
    for key, value in _required_env_kwargs(policy, env_id).items():
        if key in kwargs and kwargs[key] != value:
            raise ValueError(
                f"invalid `env_kwargs`: policy {_policy_name(policy)!r} needs {key}={value!r}, got {key}={kwargs[key]!r}"
            )
        kwargs[key] = value
    return kwargs


def env_spec_for(env_id: str, env_kwargs: dict[str, Any]) -> gym.envs.registration.EnvSpec:
    """The spec of ``gym.make(env_id, **env_kwargs)`` (keywords and ``max_episode_steps``), which a
    Minari dataset stores and ``recover_environment`` makes again."""
    env = gym.make(env_id, **env_kwargs)
    spec = env.spec
    env.close()
    assert spec is not None
    return spec


def _check_positive_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"invalid `{name}`: must be a positive integer, got {value!r}")
    return int(value)


@contextlib.contextmanager
def _quiet_minari_metadata_warnings() -> Iterator[None]:
    """Hide Minari's advice to give an author, e-mail and code permalink when they are not given
    (the caller's choice, passed through)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"`(code_permalink|author|author_email)` is set to None", category=UserWarning)
        yield


class _EpisodeWriter:
    """Finished episodes buffered and written to a Minari dataset in batches."""

    def __init__(
        self,
        minari: Any,
        dataset_id: str,
        spec: Any,
        metric_names: Sequence[str],
        integer_metric_names: Sequence[str],
        flush_steps: int,
        metadata: dict[str, Any],
    ) -> None:
        self._minari = minari
        self._dataset_id = dataset_id
        self._spec = spec
        self._metric_names = {"names": list(metric_names), "integer": list(integer_metric_names)}
        self._flush_steps = flush_steps
        self._metadata = metadata
        self._buffers: list[Any] = []
        self._episode_metadata: list[dict[str, Any]] = []
        self._buffered_steps = 0
        self.dataset: Any = None

    def add(
        self,
        seed: int,
        observations: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        terminations: np.ndarray,
        truncations: np.ndarray,
        metrics: np.ndarray,
    ) -> None:
        from minari.data_collector import EpisodeBuffer

        self._buffers.append(
            EpisodeBuffer(
                seed=seed,
                observations=observations,
                actions=actions,
                rewards=rewards,
                terminations=terminations,
                truncations=truncations,
                infos={},
            )
        )
        stats = {
            "rewards_sum": float(rewards.sum()),
            "rewards_mean": float(rewards.mean()),
            "rewards_std": float(rewards.std()),
            "rewards_max": float(rewards.max()),
            "rewards_min": float(rewards.min()),
        }
        self._episode_metadata.append({**stats, METRICS_KEY: metrics})
        self._buffered_steps += len(rewards)
        if self._buffered_steps >= self._flush_steps:
            self.flush()

    def flush(self) -> None:
        if self.dataset is None:
            with _quiet_minari_metadata_warnings():
                self.dataset = self._minari.create_dataset_from_buffers(
                    dataset_id=self._dataset_id,
                    buffer=self._buffers,
                    env=self._spec,
                    eval_env=self._spec,
                    requirements=[f"suspension-gym=={__version__}"],
                    **self._metadata,
                )
            self.dataset.storage.update_metadata({METRIC_NAMES_KEY: self._metric_names})
            first = 0
        elif self._buffers:
            first = self.dataset.storage.total_episodes
            self.dataset.update_dataset_from_buffer(self._buffers)
        else:
            return
        if self._episode_metadata:
            self.dataset.storage.update_episode_metadata(
                self._episode_metadata, range(first, first + len(self._episode_metadata))
            )
        self._buffers, self._episode_metadata, self._buffered_steps = [], [], 0


def collect(
    policy: Any,
    dataset_id: str,
    env_id: str = HALF_CAR_ID,
    env_kwargs: dict[str, Any] | None = None,
    num_episodes: int = 100,
    num_envs: int = 64,
    *,
    seed: int = 0,
    num_threads: int | None = None,
    algorithm_name: str | None = None,
    author: str | None = None,
    author_email: str | None = None,
    code_permalink: str | None = None,
    description: str | None = None,
    data_format: str = "hdf5",
    flush_steps: int = DEFAULT_FLUSH_STEPS,
) -> Any:
    """Run ``num_episodes`` episodes of ``policy`` on ``num_envs`` sub-environments of the native
    vector env ``env_id`` with ``env_kwargs`` and write them as the Minari dataset ``dataset_id``
    (``(namespace/)name-v<version>``, under ``MINARI_DATASETS_PATH`` or ``~/.minari/datasets``).
    Returns the ``minari.MinariDataset``.

    ``policy`` is a baseline name (:data:`suspension_gym.baselines.NAMES`), a baseline
    :class:`~suspension_gym.baselines.Policy`, a trained agent
    (:func:`suspension_gym.benchmark.load_agent`), or anything with
    ``predict(obs) -> (actions, _)`` over a batch of observations. The keywords a policy needs
    (an agent's ``normalize_actions`` and ``observation_mode``, ``observation_mode="full"`` for
    ``clipped_lqr``) are added to ``env_kwargs``; contradicting ones raise ValueError.

    Episode k (in the order episodes start) is reset with seed ``seed + k``. With fewer episodes
    left than sub-environments, the spare sub-environments run episodes that are not recorded;
    ``num_episodes`` a multiple of ``num_envs`` wastes none. ``algorithm_name`` (default: the
    policy's name), ``author``, ``author_email``, ``code_permalink`` and ``description`` go into
    the dataset's metadata; ``data_format`` is Minari's storage format (``"hdf5"``, or
    ``"arrow"`` with pyarrow installed).
    """
    minari = import_minari()
    if not isinstance(dataset_id, str) or not DATASET_ID_PATTERN.match(dataset_id):
        raise ValueError(
            f"invalid `dataset_id`: must be Minari's (namespace/)name-v<version>, e.g. "
            f"'suspension/skyhook-v0', got {dataset_id!r}"
        )
    from minari.storage import get_dataset_path

    if get_dataset_path(dataset_id).exists():
        raise ValueError(
            f"invalid `dataset_id`: the Minari dataset {dataset_id!r} exists already "
            f"({get_dataset_path(dataset_id)}); pick another name or version, or delete it "
            "with minari.delete_dataset"
        )
    num_episodes = _check_positive_int("num_episodes", num_episodes)
    num_envs = min(_check_positive_int("num_envs", num_envs), num_episodes)
    flush_steps = _check_positive_int("flush_steps", flush_steps)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"invalid `seed`: must be a non-negative integer, got {seed!r}")
    seed = int(seed)
    from minari.dataset._storages import get_storage_keys

    if data_format not in get_storage_keys():
        raise ValueError(f"invalid `data_format`: must be one of Minari's {', '.join(get_storage_keys())}, got {data_format!r}")
    if not callable(getattr(policy, "predict", None)) and not isinstance(policy, str):
        raise ValueError(f"invalid `policy`: must be a baseline name or have predict(obs), got {type(policy).__name__}")
    kwargs = resolve_env_kwargs(policy, env_id, env_kwargs)
    spec = env_spec_for(env_id, kwargs)

    vector_kwargs: dict[str, Any] = {**kwargs, "autoreset_mode": AutoresetMode.DISABLED}
    if num_threads is not None:
        vector_kwargs["num_threads"] = num_threads
    # Any: the native vector env (its facts, one seed per sub-environment), typed as a bare VectorEnv.
    venv: Any = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **vector_kwargs)
    native = venv.unwrapped
    if isinstance(policy, str):
        policy = baselines.make(policy, native)
    elif callable(getattr(policy, "bind", None)):  # a trained agent: a residual one acts through its law
        policy = policy.bind(native)
    metadata = {
        "algorithm_name": algorithm_name or _policy_name(policy),
        "author": author,
        "author_email": author_email,
        "code_permalink": code_permalink,
        "description": description
        or (
            f"{num_episodes} episodes of {_policy_name(policy)!r} on {env_id} with {kwargs}, seeds "
            f"from {seed}, collected by suspension_gym.datasets.collect on the native vector env"
        ),
        "data_format": data_format,
    }
    writer = _EpisodeWriter(
        minari, dataset_id, spec, native.info_names, _integer_info_names(env_id, kwargs), flush_steps, metadata
    )
    try:
        _run(policy, venv, num_episodes, seed, writer)
    finally:
        venv.close()
    writer.flush()
    return writer.dataset


def _integer_info_names(env_id: str, env_kwargs: dict[str, Any]) -> list[str]:
    """The episode infos of the env that are counts (int64 arrays in the vector env's infos)."""
    probe_kwargs: dict[str, Any] = {**env_kwargs, "max_episode_steps": 1}
    probe: Any = gym.make_vec(env_id, num_envs=1, vectorization_mode="vector_entry_point", num_threads=1, **probe_kwargs)
    probe.reset(seed=0)
    infos = probe.step(np.asarray(probe.action_space.sample()))[-1]
    probe.close()
    return [name for name in probe.unwrapped.info_names if np.issubdtype(infos[name].dtype, np.integer)]


# `venv` is Any: gym.make_vec's VectorEnv has neither the native env's facts nor a seed per sub-environment.
def _run(policy: Any, venv: Any, num_episodes: int, first_seed: int, writer: _EpisodeWriter) -> None:
    """Step ``venv`` (autoreset disabled) until ``num_episodes`` episodes have ended, resetting
    each finished sub-environment with the next seed, and hand every episode to ``writer``."""
    n = venv.num_envs
    steps = venv.unwrapped.episode_steps
    obs_shape, act_shape = venv.single_observation_space.shape, venv.single_action_space.shape
    observations = np.empty((n, steps + 1, *obs_shape), dtype=np.float32)
    actions = np.empty((n, steps, *act_shape), dtype=np.float32)
    rewards = np.empty((n, steps), dtype=np.float64)
    terminations = np.empty((n, steps), dtype=np.bool_)
    truncations = np.empty((n, steps), dtype=np.bool_)
    t = np.zeros(n, dtype=np.intp)
    rows = np.arange(n)
    metric_names = venv.unwrapped.info_names
    seeds = np.arange(first_seed, first_seed + n, dtype=np.int64)
    recorded = np.ones(n, dtype=np.bool_)  # False: a spare sub-environment whose episode is not kept
    started = n
    ended = 0
    obs, _ = venv.reset(seed=[int(s) for s in seeds])
    observations[:, 0] = obs
    # A stateful policy (the clipped LQG's filter, alone or under a residual agent) is told
    # which rows start an episode, when its predict takes `episode_start` (SB3's signature).
    tells_starts = "episode_start" in inspect.signature(policy.predict).parameters
    starts = np.ones(n, dtype=np.bool_)
    while ended < num_episodes:
        action, _ = policy.predict(obs, episode_start=starts) if tells_starts else policy.predict(obs)
        starts = np.zeros(n, dtype=np.bool_)
        action = np.asarray(action, dtype=np.float32).reshape(n, *act_shape)
        obs, reward, terminated, truncated, infos = venv.step(action)
        actions[rows, t] = action
        rewards[rows, t] = reward
        terminations[rows, t] = terminated
        truncations[rows, t] = truncated
        t += 1
        observations[rows, t] = obs
        done = terminated | truncated
        if not done.any():
            continue
        metrics = np.stack([infos[name] for name in metric_names], axis=1).astype(np.float64)
        for i in np.flatnonzero(done & recorded):
            length = t[i]
            writer.add(
                int(seeds[i]),
                observations[i, : length + 1].copy(),
                actions[i, :length].copy(),
                rewards[i, :length].copy(),
                terminations[i, :length].copy(),
                truncations[i, :length].copy(),
                metrics[i].copy(),
            )
            ended += 1
        if ended >= num_episodes:
            break
        for i in np.flatnonzero(done):
            recorded[i] = started < num_episodes
            if recorded[i]:
                seeds[i] = first_seed + started
                started += 1
            # A spare sub-environment replays its last seed (unrecorded) so the batch can step on.
        obs, _ = venv.reset(seed=[int(s) for s in seeds], options={"reset_mask": done})
        observations[done, 0] = obs[done]
        t[done] = 0
        starts = done


def load(dataset_id: str) -> Any:
    """``minari.load_dataset(dataset_id)``."""
    return import_minari().load_dataset(dataset_id)


def episode_seeds(dataset: Any) -> np.ndarray:
    """The reset seed of every episode of a dataset (int64, in episode order)."""
    metadata = dataset.storage.get_episode_metadata(dataset.episode_indices)
    return np.array([int(m["seed"]) for m in metadata], dtype=np.int64)


def episode_metrics(dataset: Any) -> dict[str, np.ndarray]:
    """The per-episode metrics of a dataset written by :func:`collect`, one array per metric (the
    env's ``info_names``, e.g. ``episode_return``, ``iso_weighted_heave_rms``; counts such as
    ``episode_length`` as int64), plus ``seed`` and Minari's reward statistics (``rewards_sum``,
    ...), in episode order."""
    layout = dataset.storage.metadata.get(METRIC_NAMES_KEY)
    if layout is None:
        raise ValueError(
            f"invalid `dataset`: {dataset.id!r} has no per-episode metrics "
            "(it was not written by suspension_gym.datasets.collect)"
        )
    rows = list(dataset.storage.get_episode_metadata(dataset.episode_indices))
    out: dict[str, np.ndarray] = {"seed": np.array([int(r["seed"]) for r in rows], dtype=np.int64)}
    for name in REWARD_STATISTICS:
        out[name] = np.array([r[name] for r in rows], dtype=np.float64)
    table = np.array([r[METRICS_KEY] for r in rows], dtype=np.float64).reshape(len(rows), len(layout["names"]))
    integer = set(layout["integer"])
    for j, name in enumerate(layout["names"]):
        out[name] = table[:, j].astype(np.int64) if name in integer else table[:, j]
    return out


# The throughput comparison with Minari's DataCollector ---------------------------------------


def datacollector_rate(
    policy_name: str, env_id: str, env_kwargs: dict[str, Any], total_steps: int, seed: int, dataset_id: str
) -> float:
    """Env-steps/s of Minari's ``DataCollector`` over one single env: ``total_steps`` steps of the
    baseline ``policy_name`` (one observation per call), every episode reset with its seed, then
    ``create_dataset``. (It needs jax: ``pip install "minari[create]"``.)"""
    minari = import_minari()
    env = minari.DataCollector(gym.make(env_id, **env_kwargs))
    policy = baselines.make(policy_name, env)
    start = time.perf_counter()
    episode = 0
    obs, _ = env.reset(seed=seed)
    for _ in range(total_steps):
        action, _ = policy.predict(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            episode += 1
            obs, _ = env.reset(seed=seed + episode)
    with _quiet_minari_metadata_warnings():
        env.create_dataset(
            dataset_id=dataset_id, algorithm_name=policy_name, eval_env=env_id, description="DataCollector throughput reference"
        )
    elapsed = time.perf_counter() - start
    env.close()
    return total_steps / elapsed


def collect_rate(
    policy_name: str,
    env_id: str,
    env_kwargs: dict[str, Any],
    total_steps: int,
    num_envs: int,
    num_threads: int | None,
    seed: int,
    dataset_id: str,
) -> float:
    """Env-steps/s of :func:`collect` for ``total_steps`` steps (whole episodes) of a baseline."""
    env: Any = gym.make(env_id, **env_kwargs)  # Any: typed as a bare Env, without episode_steps
    steps = env.unwrapped.episode_steps
    num_episodes = max(1, total_steps // steps)
    start = time.perf_counter()
    collect(policy_name, dataset_id, env_id, env_kwargs, num_episodes, num_envs, seed=seed, num_threads=num_threads)
    return num_episodes * steps / (time.perf_counter() - start)


def bench(
    total_steps: int = 1_000_000,
    policy: str = "skyhook_on_off",
    env_id: str = HALF_CAR_ID,
    env_kwargs: dict[str, Any] | None = None,
    num_envs: int = 250,
    num_threads: int | None = None,
    repeats: int = 3,
    datacollector_steps: int | None = None,
) -> dict[str, Any]:
    """Collect ``total_steps`` env-steps of a baseline with :func:`collect` and with Minari's
    ``DataCollector`` over a single env of the same id, alternating, ``repeats`` times in the same
    run (into a temporary ``MINARI_DATASETS_PATH``). ``datacollector_steps`` (default
    ``total_steps``) shortens the DataCollector runs. Returns the rates (env-steps/s) per
    repetition, their medians, the ratio of the medians and the ratio within each repetition."""
    env_kwargs = dict(env_kwargs or {})
    datacollector_steps = datacollector_steps or total_steps
    rates: dict[str, list[float]] = {"collect": [], "datacollector": []}
    old_path = os.environ.get("MINARI_DATASETS_PATH")
    with tempfile.TemporaryDirectory() as root:
        os.environ["MINARI_DATASETS_PATH"] = root
        try:
            for r in range(repeats):
                rates["collect"].append(
                    collect_rate(
                        policy,
                        env_id,
                        env_kwargs,
                        total_steps,
                        num_envs,
                        num_threads,
                        seed=1000 * r,
                        dataset_id=f"bench/collect{r}-v0",
                    )
                )
                rates["datacollector"].append(
                    datacollector_rate(
                        policy, env_id, env_kwargs, datacollector_steps, seed=1000 * r, dataset_id=f"bench/datacollector{r}-v0"
                    )
                )
                print(
                    f"repetition {r + 1}/{repeats}: collect {rates['collect'][-1]:,.0f} env-steps/s, "
                    f"DataCollector {rates['datacollector'][-1]:,.0f} env-steps/s",
                    file=sys.stderr,
                )
        finally:
            if old_path is None:
                os.environ.pop("MINARI_DATASETS_PATH", None)
            else:
                os.environ["MINARI_DATASETS_PATH"] = old_path
    medians = {k: float(np.median(v)) for k, v in rates.items()}
    paired = [a / b for a, b in zip(rates["collect"], rates["datacollector"])]
    return {
        "policy": policy,
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "total_steps": total_steps,
        "datacollector_steps": datacollector_steps,
        "num_envs": num_envs,
        "repeats": repeats,
        "rates": rates,
        "median": medians,
        "ratio": medians["collect"] / medians["datacollector"],
        "ratio_per_repetition": paired,
    }


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m suspension_gym.datasets",
        description="Collect a Minari dataset of a baseline law on the native vector env, or (--bench) "
        "measure collection speed against Minari's DataCollector over a single env.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("dataset_id", nargs="?", help="Minari dataset id, (namespace/)name-v<version>")
    parser.add_argument("--bench", action="store_true", help="run the throughput comparison instead")
    parser.add_argument("--policy", default="skyhook_on_off", choices=baselines.NAMES, help="baseline law")
    parser.add_argument("--env-id", default=HALF_CAR_ID, choices=tuple(ENV_IDS.values()), help="environment")
    parser.add_argument("--env-kwargs", type=json.loads, default={}, help="environment keywords as JSON")
    parser.add_argument("--episodes", type=int, default=100, help="episodes to collect")
    parser.add_argument("--num-envs", type=int, default=250, help="sub-environments of the native vector env")
    parser.add_argument("--num-threads", type=int, default=None, help="engine threads (default: all cores)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    parser.add_argument("--steps", type=int, default=1_000_000, help="--bench: env-steps per run")
    parser.add_argument(
        "--datacollector-steps", type=int, default=None, help="--bench: env-steps per DataCollector run (default: --steps)"
    )
    parser.add_argument("--repeats", type=int, default=3, help="--bench: repetitions")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        extras.require("collecting Minari datasets", "minari")
    except extras.MissingExtraError as error:
        parser.error(str(error))
    if args.bench:
        result = bench(
            args.steps,
            args.policy,
            args.env_id,
            args.env_kwargs,
            args.num_envs,
            args.num_threads,
            args.repeats,
            args.datacollector_steps,
        )
        print(
            f"{args.policy} on {args.env_id}, {result['total_steps']:,} env-steps per collect run "
            f"(N = {args.num_envs}), {result['datacollector_steps']:,} per DataCollector run, "
            f"{args.repeats} repetitions"
        )
        for name, label in (("collect", "suspension_gym.datasets.collect"), ("datacollector", "minari.DataCollector")):
            rates = ", ".join(f"{r:,.0f}" for r in result["rates"][name])
            print(f"  {label:32s} median {result['median'][name]:>12,.0f} env-steps/s  ({rates})")
        print(
            f"  ratio of the medians {result['ratio']:.1f}x; per repetition "
            + ", ".join(f"{r:.1f}x" for r in result["ratio_per_repetition"])
        )
        return 0
    if args.dataset_id is None:
        parser.error("give a dataset_id, or --bench")
    try:
        dataset = collect(
            args.policy,
            args.dataset_id,
            args.env_id,
            args.env_kwargs,
            args.episodes,
            args.num_envs,
            seed=args.seed,
            num_threads=args.num_threads,
        )
    except ValueError as error:
        parser.error(str(error))
    print(f"{dataset.id}: {dataset.total_episodes} episodes, {dataset.total_steps} steps in {dataset.storage.data_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
