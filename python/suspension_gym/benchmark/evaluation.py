"""Every policy evaluated by the same code on the native vector env: :func:`evaluate` (one policy,
one configuration, given seeds) and :func:`run_suite` (policies over a suite), with a cache of
finished evaluations so that a benchmark killed mid-run reruns only what it had not finished."""

from __future__ import annotations

import functools
import hashlib
import json
import os
import pathlib
import pickle
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from .. import _core, data
from ..policies import baselines
from ..policies.agents import AgentPolicy, acting_in, native_form
from .suite import TUNED_SUFFIX, Suite


def policy_env_kwargs(policy: Any, env_id: str) -> dict[str, Any]:
    if isinstance(policy, baselines.Policy):
        return policy.env_kwargs
    if isinstance(policy, AgentPolicy):
        return policy.env_kwargs_for(env_id)
    return dict(getattr(policy, "env_kwargs", {}))


class Replay:
    """The policy that steps recorded actions (seeds x steps x dampers) one step per call."""

    def __init__(self, actions: np.ndarray) -> None:
        self.actions = np.asarray(actions, dtype=np.float32)
        self.step = 0

    def predict(self, observation: Any) -> tuple[np.ndarray, None]:
        if self.step >= self.actions.shape[1]:
            raise ValueError(f"invalid `actions`: {self.actions.shape[1]} steps, but the episodes are longer")
        self.step += 1
        return self.actions[:, self.step - 1], None


def law_and_gains(name: str) -> tuple[str, str]:
    """The law and the gains a baseline policy's name in the benchmark means: ``"skyhook_on_off"``
    is the law at the thesis' gains, ``"skyhook_on_off" + TUNED_SUFFIX`` at the tuned ones
    (:func:`suspension_gym.baselines.tuned_gains`). ValueError for anything else."""
    law = name.removesuffix(TUNED_SUFFIX)
    if law not in baselines.NAMES:
        raise ValueError(
            f"invalid policy {name!r}: must be one of {', '.join(baselines.NAMES)}, optionally followed "
            f"by {TUNED_SUFFIX!r} for its tuned gains"
        )
    return law, "tuned" if name.endswith(TUNED_SUFFIX) else "thesis"


def evaluate(
    policy: Any,
    env_id: str,
    env_kwargs: Mapping[str, Any],
    seeds: Sequence[int],
    trace: bool = False,
    record_actions: bool = False,
) -> dict[str, Any]:
    """Run one episode per seed (all at once, on the native vector env) and return
    ``{"return": array, <metric>: array, ...}`` per episode, in seed order.

    ``policy`` is a baseline name, a :class:`~suspension_gym.baselines.Policy`, an
    :class:`AgentPolicy` (refused with ValueError when it does not fit `env_id`), anything
    with ``predict(obs) -> (actions, _)`` (then ``env_kwargs`` must fit it), or a reference that
    plans each episode's actions itself, ``plan(env_id, env_kwargs, seeds) -> actions`` (seeds x
    steps x dampers; ``preview_mpc``), whose actions are then stepped. With ``trace=True``
    the first episode is also recorded at every physics step (``result["trace"]``). With
    ``record_actions=True`` the actions stepped are returned too: ``result["actions"]`` (seeds x
    steps x dampers, float32 as the environment takes them; NaN after a terminated episode's
    end), ``result["normalize_actions"]`` (whether they are in [-1, 1]) and
    ``result["action_mode"]`` (``"force"``: they are forces, not damping commands).
    """
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("invalid `seeds`: empty; give at least one seed (one episode per seed)")
    kwargs = dict(env_kwargs)
    if isinstance(policy, str):
        law, gains = law_and_gains(policy)
        kwargs.update(baselines.required_env_kwargs(law))
    else:
        kwargs.update(policy_env_kwargs(policy, env_id))
        if callable(getattr(policy, "plan", None)):
            policy = Replay(policy.plan(env_id, kwargs, seeds))
    # Any: the native vector env (its trace, one seed per sub-environment), typed as a bare VectorEnv.
    venv: Any = gym.make_vec(env_id, num_envs=len(seeds), vectorization_mode="vector_entry_point", num_threads=1, **kwargs)
    if isinstance(policy, str):
        policy = baselines.make(law, venv, gains=gains)
    else:
        policy = acting_in(policy, venv)
    if trace:
        venv.unwrapped.set_trace(0)
    obs, _ = venv.reset(seed=seeds)
    recorded = []

    def record(obs: np.ndarray, actions: Any, done: np.ndarray) -> None:
        step = np.array(actions, dtype=np.float32).reshape(len(seeds), -1)
        step[done] = np.nan
        recorded.append(step)

    native = venv.unwrapped
    result: dict[str, Any] = {}
    in_rust = native_form(policy)
    if in_rust is not None:
        # A law or a policy.npz agent steps the episodes in Rust, the same arithmetic as the
        # loop below.
        rust_policy, keywords = in_rust
        result.update(native.run_episodes(rust_policy, record_actions, **keywords))
        actions = result.pop("actions", None)
    else:
        result.update(run_episodes(venv, obs, lambda o: policy.predict(o)[0], record if record_actions else None))
        actions = np.stack(recorded, axis=1) if record_actions else None
    if trace:
        result["trace"] = native.take_trace()
    if record_actions:
        result["actions"] = actions
        result["normalize_actions"] = bool(native.normalize_actions)
        result["action_mode"] = str(native.action_mode)
    venv.close()
    return result


@functools.cache
def code_fingerprint() -> str:
    """A digest of the code that produces an evaluation: the extension (all the physics) and
    the package's Python modules, so that a cache never outlives a change to either."""
    digest = hashlib.sha256()
    package = pathlib.Path(__file__).resolve().parent.parent
    for path in [pathlib.Path(_core.__file__), *sorted(package.rglob("*.py"))]:
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _policy_identity(policy: Any) -> Any:
    """What determines a policy's actions, for the cache key: a baseline's name (and the tuned
    gains file's contents for a tuned one), an agent's files; None for anything else (not cached)."""
    if isinstance(policy, str):
        _, gains = law_and_gains(policy)
        tuned = hashlib.sha256(data.tuned_gains_file().read_bytes()).hexdigest() if gains == "tuned" else None
        return {"law": policy, "tuned_gains": tuned}
    if callable(getattr(policy, "cache_identity", None)):
        return policy.cache_identity()
    if isinstance(policy, AgentPolicy):
        path = pathlib.Path(policy.path)
        files = [path, path.parent / "vecnormalize.pkl", path.parent / "training_record.json"]
        return {"agent": [hashlib.sha256(f.read_bytes()).hexdigest() for f in files if f.is_file()]}
    return None


def evaluate_cached(
    cache: pathlib.Path | None,
    policy: Any,
    env_id: str,
    env_kwargs: Mapping[str, Any],
    seeds: Sequence[int],
    trace: bool = False,
    record_actions: bool = False,
) -> dict[str, Any]:
    """:func:`evaluate`, its result kept in `cache` (a directory; None: no cache) under a key of
    everything that determines it (the policy, the environment, its keywords, the seeds, what is
    recorded, the code's :func:`code_fingerprint`), written whole or not at all; a later call with the same key
    reads it back instead of running the episodes again."""
    identity = _policy_identity(policy) if cache is not None else None
    if cache is None or identity is None:
        return evaluate(policy, env_id, env_kwargs, seeds, trace=trace, record_actions=record_actions)
    material = {
        "code": code_fingerprint(),
        "policy": identity,
        "env_id": env_id,
        "env_kwargs": dict(env_kwargs),
        "seeds": [int(s) for s in seeds],
        "trace": trace,
        "record_actions": record_actions,
    }
    key = hashlib.sha256(json.dumps(material, sort_keys=True, default=str).encode()).hexdigest()[:32]
    path = cache / f"{key}.pkl"
    if path.is_file():
        with open(path, "rb") as f:
            return pickle.load(f)
    result = evaluate(policy, env_id, env_kwargs, seeds, trace=trace, record_actions=record_actions)
    cache.mkdir(parents=True, exist_ok=True)
    partial = path.with_suffix(f".{os.getpid()}.partial")
    with open(partial, "wb") as f:
        pickle.dump(result, f, protocol=pickle.HIGHEST_PROTOCOL)
    os.replace(partial, path)
    return result


def run_episodes(
    venv: Any,
    obs: np.ndarray,
    act: Callable[[np.ndarray], Any],
    on_step: Callable[[np.ndarray, Any, np.ndarray], None] | None = None,
) -> dict[str, np.ndarray]:
    """Step every row of the vector env `venv`, just reset to the observations `obs`, until each
    has ended one episode; ``act(obs)`` gives the actions, and ``on_step(obs, actions, done)``
    sees each step before it is taken (`done`: the rows already ended, whose actions count for
    nothing). Returns ``{"return": ...}`` and the env's episode infos, one value per row."""
    rows = len(obs)
    returns = np.zeros(rows)
    done = np.zeros(rows, dtype=bool)
    result: dict[str, np.ndarray] = {}
    while not done.all():
        actions = act(obs)
        if on_step is not None:
            on_step(obs, actions, done)
        obs, rewards, terminated, truncated, info = venv.step(actions)
        returns += np.where(done, 0.0, rewards)
        ended = (terminated | truncated) & ~done
        for key, values in info.items():
            if not key.startswith("_"):
                column = result.setdefault(key, np.full(rows, np.nan))
                column[ended] = values[ended]
        done |= ended
    result["return"] = returns
    return result


def bootstrap_interval(per_condition: list[np.ndarray], rng: np.random.Generator, resamples: int = 2000) -> tuple[float, float]:
    """95 % interval of the mean over all episodes, resampling seeds within each condition."""
    n_total = sum(len(r) for r in per_condition)
    totals = np.zeros(resamples)
    for r in per_condition:
        totals += r[rng.integers(0, len(r), size=(resamples, len(r)))].sum(axis=1)
    means = totals / n_total
    return float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))


def default_trace_condition(suite: Suite) -> str | None:
    """The bump condition whose first episode the plots show: 60 km/h (the thesis' figures) if
    the suite runs it, else its first bump; None without bumps."""
    bumps = [c.name for c in suite.conditions() if c.kind == "bump"]
    return "bump 60 km/h" if "bump 60 km/h" in bumps else (bumps[0] if bumps else None)


def run_suite(
    policies: dict[str, Any],
    suite: Suite,
    progress: Callable[[str], None] | None = None,
    trace_condition: str | None = None,
    cache: pathlib.Path | None = None,
) -> dict[str, Any]:
    """Evaluate every policy over every condition of the suite. The first episode of
    `trace_condition` (default: :func:`default_trace_condition`) is recorded for the plots.
    With `cache`, finished evaluations are kept there and reused (:func:`evaluate_cached`)."""
    conditions = suite.conditions()
    if trace_condition is None:
        trace_condition = default_trace_condition(suite)
    episodes: list[dict[str, Any]] = []
    traces: dict[str, dict[str, np.ndarray]] = {}
    actions: dict[str, dict[str, dict[str, Any]]] = {}
    try:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(policies) * len(conditions), desc="benchmark", unit="run", disable=progress is None)
    except ImportError:  # tqdm is in the benchmark and train extras
        bar = None
    for name, policy in policies.items():
        for condition in conditions:
            want_trace = condition.name == trace_condition
            r = evaluate_cached(
                cache, policy, suite.env_id, condition.env_kwargs, condition.seeds, trace=want_trace, record_actions=True
            )
            if want_trace:
                traces[name] = r.pop("trace")
            actions.setdefault(name, {})[condition.name] = {
                "actions": r.pop("actions"),
                "normalize_actions": r.pop("normalize_actions"),
                "action_mode": r.pop("action_mode"),
            }
            for k, seed in enumerate(condition.seeds):
                row = {
                    "policy": name,
                    "condition": condition.name,
                    "kind": condition.kind,
                    "seed": seed,
                    "return": float(r["return"][k]),
                }
                row.update({key: float(values[k]) for key, values in r.items() if key != "return"})
                episodes.append(row)
            if bar is not None:
                bar.update(1)
            elif progress is not None:
                progress(f"{name}: {condition.name}")
    if bar is not None:
        bar.close()
    trace_speed = next((c.env_kwargs["speed_kmh"] for c in conditions if c.name == trace_condition), None)
    return {
        "suite": suite,
        "episodes": episodes,
        "traces": traces,
        "policies": list(policies),
        "trace_condition": trace_condition,
        "trace_speed_kmh": trace_speed,
        "actions": actions,
    }
