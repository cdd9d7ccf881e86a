"""The clairvoyant optimum of an episode: the benchmark's upper reference.
Reference: docs/benchmark.md, "The clairvoyant bound"."""

from __future__ import annotations

import concurrent.futures
import contextlib
import hashlib
import json
import os
import pathlib
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from .. import __version__, _core
from ..policies import baselines
from .evaluation import Replay, evaluate

#: Bump when the optimiser or what a bound means changes (the engine's own changes show in the
#: starts' returns, which are part of the key).
BOUND_CACHE_VERSION = 1
#: SciPy L-BFGS-B options of every optimised start (objective: -return / |best start's return|).
LBFGSB_OPTIONS: dict[str, Any] = {"maxiter": 300, "maxfun": 600, "maxcor": 20, "ftol": 1e-12, "gtol": 1e-10}
#: Starts optimised per episode: the best ones by return, and the passive car.
N_OPTIMISED_STARTS = 6
#: The start always optimised (if it is among the starts): a constant damping.
NEUTRAL_START = "passive"


_BLAS_LOCK = threading.Lock()
_BLAS_STATE: dict[str, Any] = {"depth": 0, "limiter": None}


@contextlib.contextmanager
def single_threaded_blas() -> Any:
    """The BLAS behind SciPy limited to one thread while bounds are computed (re-entrant,
    process-wide). L-BFGS-B's vector operations on a few thousand variables are several times
    slower when OpenBLAS spreads them over threads, and the bounds run in parallel per episode
    anyway. Needs ``threadpoolctl`` (a dependency); without it nothing is limited."""
    with _BLAS_LOCK:
        if _BLAS_STATE["depth"] == 0:
            try:
                from threadpoolctl import threadpool_limits
            except ImportError:
                _BLAS_STATE["limiter"] = None
            else:
                _BLAS_STATE["limiter"] = threadpool_limits(limits=1, user_api="blas")
        _BLAS_STATE["depth"] += 1
    try:
        yield
    finally:
        with _BLAS_LOCK:
            _BLAS_STATE["depth"] -= 1
            if _BLAS_STATE["depth"] == 0 and _BLAS_STATE["limiter"] is not None:
                _BLAS_STATE["limiter"].restore_original_limits()
                _BLAS_STATE["limiter"] = None


def model_of(env_id: str) -> str:
    """The core model (``"half"``, ``"quarter"``, ...) of a registered environment id."""
    try:
        spec = gym.spec(env_id)
    except gym.error.Error as error:
        raise ValueError(f"invalid `env_id`: {error}") from None
    creator = gym.envs.registration.load_env_creator(spec.entry_point) if isinstance(spec.entry_point, str) else spec.entry_point
    model = getattr(creator, "model", None)
    if not isinstance(model, str):
        raise ValueError(f"invalid `env_id`: {env_id} is not a suspension_gym environment")
    return model


def _engine_kwargs(env_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    kwargs = dict(env_kwargs)
    if kwargs.pop("render_mode", None) is not None:
        raise ValueError("invalid `env_kwargs`: render_mode has no meaning for the bound")
    return kwargs


def make_episode(env_id: str, env_kwargs: Mapping[str, Any], seed: int) -> _core.ClairvoyantEpisode:
    """The clairvoyant episode of `env_id` configured by `env_kwargs` after ``reset(seed=seed)``."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"invalid `seeds`: each must be a non-negative integer, got {seed!r}")
    return _core.ClairvoyantEpisode(model_of(env_id), int(seed), **_engine_kwargs(env_kwargs))


def to_action_units(
    actions: np.ndarray, normalized: bool, episode_normalized: bool, low: np.ndarray, high: np.ndarray
) -> np.ndarray:
    """Actions recorded in one action space (``normalized``: [-1, 1]) in another one (N*s/m or
    [-1, 1]), as float64: [-1, 1] to N*s/m with the engine's own formula (so the command is
    the one the engine formed), N*s/m to [-1, 1] by its inverse. `low`/`high` are c_min/c_max."""
    a = np.asarray(actions, dtype=np.float64)
    if normalized == episode_normalized:
        return a
    if normalized:
        return low + (a + 1.0) * 0.5 * (high - low)
    return 2.0 * (a - low) / (high - low) - 1.0


def _digest(actions: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(actions, dtype=np.float64).tobytes()).hexdigest()[:20]


def _canonical(value: Any) -> Any:
    """Environment keywords as plain JSON values (numpy scalars and tuples included)."""
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in sorted(value.items())}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_canonical(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    if value is None or isinstance(value, str):
        return value
    raise ValueError(f"invalid `env_kwargs`: cannot key a bound on a value of type {type(value).__name__}")


def cache_key(env_id: str, env_kwargs: Mapping[str, Any], seed: int, starts: Mapping[str, tuple[np.ndarray, float]]) -> str:
    """The cache key of an episode's bound: a hash of everything the result depends on."""
    material = {
        "env_id": env_id,
        "env_kwargs": _canonical(dict(env_kwargs)),
        "seed": int(seed),
        "bound_cache_version": BOUND_CACHE_VERSION,
        "package_version": __version__,
        "lbfgsb": _canonical(LBFGSB_OPTIONS),
        "n_optimised_starts": N_OPTIMISED_STARTS,
        "starts": {name: [_digest(a), repr(float(r))] for name, (a, r) in sorted(starts.items())},
    }
    return hashlib.sha256(json.dumps(material, sort_keys=True).encode()).hexdigest()[:32]


def _clock() -> float:
    """CPU time of this thread: what one core spends, whatever else runs beside it."""
    return time.thread_time()


def optimise_episode(episode: _core.ClairvoyantEpisode, starts: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """The clairvoyant optimum of one episode from `starts` (name -> actions, steps x dampers, in
    the episode's action units). Returns ``return``, ``actions`` (float32, steps x dampers: what
    an environment steps with), the starts' returns, the runs of L-BFGS-B and timings (CPU
    seconds of the calling thread)."""
    from scipy.optimize import minimize

    if not starts:
        raise ValueError("invalid `starts`: give at least one start")
    began = _clock()
    low, high = episode.bounds()
    shape = low.shape
    start_returns: dict[str, float] = {}
    clipped: dict[str, np.ndarray] = {}
    for name, actions in starts.items():
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != shape:
            raise ValueError(f"invalid `starts`: {name!r} has shape {a.shape}, the episode takes {shape}")
        # Saturation is the identity on the dynamics: the clipped start scores the same.
        clipped[name] = np.clip(a, low, high)
        start_returns[name] = episode.episode_return(a)
    ranked = sorted(start_returns, key=lambda n: (-start_returns[n], n))
    chosen = ranked[: N_OPTIMISED_STARTS - 1]
    if NEUTRAL_START in start_returns and NEUTRAL_START not in chosen:
        chosen.append(NEUTRAL_START)
    chosen += [n for n in ranked if n not in chosen][: N_OPTIMISED_STARTS - len(chosen)]
    scale = max(abs(start_returns[ranked[0]]), 1e-12)
    timing = {"evaluations": 0, "gradient_seconds": 0.0}

    def objective(x: np.ndarray) -> tuple[float, np.ndarray]:
        t = _clock()
        value, gradient = episode.return_and_gradient(x.reshape(shape))
        timing["gradient_seconds"] += _clock() - t
        timing["evaluations"] += 1
        if not np.isfinite(value):
            return float("inf"), np.zeros(x.size)
        return -value / scale, -gradient.ravel() / scale

    bounds = list(zip(low.ravel(), high.ravel()))
    runs = []
    candidates: list[tuple[float, str, np.ndarray]] = []
    for name in chosen:
        t = _clock()
        with single_threaded_blas():
            result = minimize(
                objective, clipped[name].ravel(), jac=True, method="L-BFGS-B", bounds=bounds, options=dict(LBFGSB_OPTIONS)
            )
        # What an environment can step with: float32 actions, and the return they score.
        actions = np.clip(result.x.reshape(shape), low, high).astype(np.float32)
        value = episode.episode_return(actions)
        runs.append(
            {
                "start": name,
                "start_return": start_returns[name],
                "return": value,
                "iterations": int(result.nit),
                "evaluations": int(result.nfev),
                "message": str(result.message),
                "seconds": _clock() - t,
            }
        )
        candidates.append((value, f"L-BFGS-B from {name}", actions))
    for name in ranked[:1]:
        # The best start itself, as an environment steps it.
        actions = clipped[name].astype(np.float32)
        candidates.append((episode.episode_return(actions), f"start {name}", actions))
    value, source, actions = max(candidates, key=lambda c: c[0])
    evaluations = max(timing["evaluations"], 1)
    return {
        "return": float(value),
        "actions": actions,
        "source": source,
        "start_returns": start_returns,
        "best_start": ranked[0],
        "best_start_return": start_returns[ranked[0]],
        "runs": runs,
        "iterations": sum(r["iterations"] for r in runs),
        "evaluations": timing["evaluations"],
        "gradient_seconds": timing["gradient_seconds"] / evaluations,
        "seconds": _clock() - began,
    }


def _save(path: pathlib.Path, entry: dict[str, Any], material: dict[str, Any]) -> None:
    meta = {k: v for k, v in entry.items() if k != "actions"}
    meta["key_material"] = material
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}.npz")
    np.savez_compressed(tmp, actions=entry["actions"], meta=np.array(json.dumps(meta, sort_keys=True)))
    os.replace(tmp, path)


def _load(path: pathlib.Path, episode: _core.ClairvoyantEpisode) -> dict[str, Any] | None:
    """A cached entry, if it is there and its actions still score its return exactly."""
    try:
        with np.load(path, allow_pickle=False) as data:
            actions = data["actions"]
            meta = json.loads(str(data["meta"]))
    except (OSError, KeyError, ValueError):
        return None
    low, _ = episode.bounds()
    if actions.shape != low.shape or actions.dtype != np.float32 or episode.episode_return(actions) != meta.get("return"):
        return None
    meta.pop("key_material", None)
    return {**meta, "actions": actions}


def _file_name(model: str, seed: int, key: str) -> str:
    return f"{model}-seed{seed}-{key}.npz"


def _map(fn: Callable[[Any], Any], items: Sequence[Any], workers: int | None) -> list[Any]:
    """``[fn(x) for x in items]`` over `workers` threads (default: every core); the core
    releases the GIL, and each item's result depends on the item only."""
    workers = max(1, min(workers or os.cpu_count() or 1, len(items)))
    with single_threaded_blas():
        if workers == 1:
            return [fn(x) for x in items]
        with concurrent.futures.ThreadPoolExecutor(workers) as pool:
            return list(pool.map(fn, items))


def bound_episode(
    env_id: str,
    env_kwargs: Mapping[str, Any],
    seed: int,
    starts: Mapping[str, np.ndarray],
    cache_dir: str | pathlib.Path | None = None,
    lookup_dirs: Iterable[str | pathlib.Path] = (),
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """The clairvoyant optimum of one episode from `starts` (name -> actions in the episode's
    action units), looked up first in `cache_dir` and then in `lookup_dirs` (a hit found
    elsewhere is copied into `cache_dir`), otherwise computed (:func:`optimise_episode`) and
    stored in `cache_dir`. The entry has ``cached`` (whether it was looked up) and ``key``."""
    seed = int(seed)
    model = model_of(env_id)
    cache = pathlib.Path(cache_dir) if cache_dir is not None else None
    lookups = ([cache] if cache is not None else []) + [pathlib.Path(d) for d in lookup_dirs]
    episode = make_episode(env_id, env_kwargs, seed)
    scored = {}
    for name, a in starts.items():
        a = np.asarray(a, dtype=np.float64)
        scored[name] = (a, episode.episode_return(a))
    key = cache_key(env_id, env_kwargs, seed, scored)
    file_name = _file_name(model, seed, key)
    material = _material(env_id, env_kwargs, seed, key)
    for directory in lookups:
        entry = _load(directory / file_name, episode)
        if entry is not None:
            if cache is not None and directory != cache:
                _save(cache / file_name, entry, material)
            return {**entry, "cached": True, "key": key}
    entry = optimise_episode(episode, {n: a for n, (a, _) in scored.items()})
    entry.update(seed=seed, env_id=env_id, env_kwargs=_canonical(dict(env_kwargs)))
    if cache is not None:
        _save(cache / file_name, entry, material)
    if progress is not None:
        progress(
            f"bound of seed {seed}: {entry['return']:.6g} (best start {entry['best_start']} "
            f"{entry['best_start_return']:.6g}) in {entry['seconds']:.1f} s"
        )
    return {**entry, "cached": False, "key": key}


def episode_bounds(
    env_id: str,
    jobs: Sequence[Mapping[str, Any]],
    cache_dir: str | pathlib.Path | None = None,
    lookup_dirs: Iterable[str | pathlib.Path] = (),
    workers: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """:func:`bound_episode` of every job (a mapping with ``env_kwargs``, ``seed`` and
    ``starts``), over `workers` threads (default: every core), in job order."""
    lookup_dirs = list(lookup_dirs)
    return _map(
        lambda job: bound_episode(env_id, job["env_kwargs"], job["seed"], job["starts"], cache_dir, lookup_dirs, progress),
        list(jobs),
        workers,
    )


def chained_bounds(
    env_id: str,
    chains: Sequence[Sequence[Mapping[str, Any]]],
    cache_dir: str | pathlib.Path | None = None,
    lookup_dirs: Iterable[str | pathlib.Path] = (),
    workers: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[list[dict[str, Any]]]:
    """Chains of jobs (as :func:`episode_bounds`), each job of a chain also started from the
    optimum of the job before it (start ``"previous optimum"``): a continuation, e.g. along a
    sweep of reward weights on one episode. Chains run in parallel over `workers` threads."""
    lookup_dirs = list(lookup_dirs)

    def run(chain: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
        out: list[dict[str, Any]] = []
        for job in chain:
            starts = dict(job["starts"])
            if out:
                starts["previous optimum"] = out[-1]["actions"].astype(np.float64)
            out.append(bound_episode(env_id, job["env_kwargs"], job["seed"], starts, cache_dir, lookup_dirs, progress))
        return out

    return _map(run, list(chains), workers)


def _material(env_id: str, env_kwargs: Mapping[str, Any], seed: int, key: str) -> dict[str, Any]:
    return {
        "env_id": env_id,
        "env_kwargs": _canonical(dict(env_kwargs)),
        "seed": seed,
        "key": key,
        "bound_cache_version": BOUND_CACHE_VERSION,
        "package_version": __version__,
    }


def _policy_name(policy: Any, index: int) -> str:
    if isinstance(policy, str):
        return policy
    name = getattr(policy, "name", None)
    if isinstance(name, str) and name:
        return name if name.startswith("agent:") or not hasattr(policy, "env_kwargs_for") else f"agent:{name}"
    return f"policy{index}"


def record_starts(
    policies: Mapping[str, Any],
    env_id: str,
    env_kwargs: Mapping[str, Any],
    seeds: Sequence[int],
    normalized: bool,
    low: np.ndarray,
    high: np.ndarray,
) -> tuple[list[dict[str, np.ndarray]], dict[str, np.ndarray]]:
    """Run every policy over the seeds' episodes (:func:`suspension_gym.benchmark.evaluate`) and
    return per seed its action sequence in the episode's action units (``normalized``; `low`,
    `high` the dampers' c_min, c_max), and per policy its returns. A policy whose episode has
    another length (another control period) is left out."""
    per_seed: list[dict[str, np.ndarray]] = [{} for _ in seeds]
    returns: dict[str, np.ndarray] = {}
    for name, policy in policies.items():
        result = evaluate(policy, env_id, env_kwargs, seeds, record_actions=True)
        add_starts(per_seed, name, result, normalized, low, high)
        returns[name] = result["return"]
    return per_seed, returns


def add_starts(
    per_seed: list[dict[str, np.ndarray]],
    name: str,
    result: Mapping[str, Any],
    normalized: bool,
    low: np.ndarray,
    high: np.ndarray,
) -> None:
    """Add the recorded actions of an :func:`~suspension_gym.benchmark.evaluate` result (run with
    ``record_actions=True``) as the start `name` of each seed, in the episode's action units. A
    policy acting with forces (``action_mode="force"``) gives no start: its actions are no
    damping commands, which the clairvoyant episode takes."""
    if result.get("action_mode", "damping") == "force":
        return
    actions = result["actions"]
    for i in range(len(per_seed)):
        a = to_action_units(actions[i], bool(result["normalize_actions"]), normalized, low, high)
        if np.all(np.isfinite(a)):
            per_seed[i][name] = a


def clairvoyant_bound(
    env_id: str,
    env_kwargs: Mapping[str, Any],
    seeds: Sequence[int],
    start_policies: Iterable[Any] | Mapping[str, Any] = (),
    *,
    cache_dir: str | pathlib.Path | None = None,
    workers: int | None = None,
) -> dict[str, Any]:
    """The clairvoyant optimum of each seed's episode of `env_id` with `env_kwargs`.

    The best found upper estimate of what any policy, even one that knows the road in advance,
    can score on the episode: the damping sequence per control step and damper within the
    action bounds maximising the return under exactly the environment's dynamics and reward,
    found by L-BFGS-B on the exact adjoint gradient from the recorded actions of every classical
    law and of `start_policies` (baseline names, policies with ``predict``, agents; or a dict
    name -> policy; one acting with forces gives no start, its ``start_returns`` are NaN).
    Non-convex, so a local optimum; never worse than the best start.

    Returns a dict: ``return`` (per seed), ``actions`` (seeds x steps x dampers, float32, in the
    environment's action units: replayed open-loop after ``reset(seed=s)`` they score
    ``return``), ``start_returns`` (name -> per seed), ``best_start`` and ``source`` (per seed),
    ``iterations`` and ``evaluations`` (L-BFGS-B iterations and return-and-gradient evaluations
    per seed, all starts together), ``gradient_seconds`` (CPU time of one evaluation),
    ``seconds`` (CPU time per seed), ``runs`` (per seed, each optimised start), ``cached``.
    With `cache_dir` results are cached there (see :func:`episode_bounds`).
    """
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("invalid `seeds`: empty; give at least one seed (one episode per seed)")
    if isinstance(start_policies, Mapping):
        extra = dict(start_policies)
    else:
        extra = {}
        for i, policy in enumerate(start_policies):
            extra[_policy_name(policy, i)] = policy
    policies: dict[str, Any] = {name: name for name in baselines.names_for(env_kwargs)}
    for name, policy in extra.items():
        if name in policies and policies[name] != policy:
            raise ValueError(f"invalid `start_policies`: two starts are named {name!r}")
        policies[name] = policy
    # Any: gym.make is typed as returning a bare Env, without this package's attributes.
    env: Any = gym.make(env_id, disable_env_checker=True, **_engine_kwargs(env_kwargs))
    low, high = env.unwrapped.damping_bounds
    normalized = bool(env.unwrapped.normalize_actions)
    env.close()
    starts, _ = record_starts(policies, env_id, env_kwargs, seeds, normalized, low, high)
    jobs = [{"env_kwargs": env_kwargs, "seed": seed, "starts": s} for seed, s in zip(seeds, starts)]
    entries = episode_bounds(env_id, jobs, cache_dir=cache_dir, workers=workers)
    out: dict[str, Any] = {
        "seeds": np.array(seeds),
        "return": np.array([e["return"] for e in entries]),
        "actions": np.stack([e["actions"] for e in entries]),
        "start_returns": {name: np.array([e["start_returns"].get(name, np.nan) for e in entries]) for name in policies},
    }
    for key in ("best_start", "source", "runs"):
        out[key] = [e[key] for e in entries]
    for key in ("iterations", "evaluations", "gradient_seconds", "seconds", "cached"):
        out[key] = np.array([e[key] for e in entries])
    return out


class OpenLoopPolicy:
    """Recorded actions played back as a policy (the baselines' ``predict`` signature): step k of
    an episode gets ``actions[:, k]`` for a batch of seeds (``actions``: seeds x steps x
    dampers, as :func:`clairvoyant_bound` returns them) or ``actions[k]`` for a single
    environment (``actions``: steps x dampers). It counts its calls, starting over after the
    last step; :meth:`reset` starts over at once. ``env_kwargs`` are the keywords the actions
    need (``normalize_actions`` when they are in [-1, 1])."""

    def __init__(self, actions: np.ndarray, name: str = "open_loop", normalize_actions: bool = False) -> None:
        self.actions = np.asarray(actions, dtype=np.float32)
        if self.actions.ndim not in (2, 3):
            raise ValueError(
                f"invalid `actions`: must be (steps, dampers) or (seeds, steps, dampers), got shape {self.actions.shape}"
            )
        self.name = name
        self.env_kwargs = {"normalize_actions": bool(normalize_actions)}
        self._step = 0

    def reset(self) -> None:
        """Start from the first step again."""
        self._step = 0

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        steps = self.actions.shape[-2]
        k = self._step % steps
        self._step = k + 1
        if self.actions.ndim == 2:
            return self.actions[k].copy(), None
        n = np.asarray(observation).shape[0] if np.ndim(observation) == 2 else 1
        if n != self.actions.shape[0]:
            raise ValueError(f"invalid `observation`: {n} environments, the actions are of {self.actions.shape[0]}")
        return self.actions[:, k].copy(), None


def replay(env_id: str, env_kwargs: Mapping[str, Any], seeds: Sequence[int], actions: np.ndarray) -> dict[str, np.ndarray]:
    """Step each seed's episode open-loop with `actions` (seeds x steps x dampers) on the native
    vector env: ``{"return": per seed, <metric>: per seed}`` by :func:`suspension_gym.benchmark.evaluate`."""
    return evaluate(Replay(actions), env_id, _engine_kwargs(env_kwargs), seeds)
