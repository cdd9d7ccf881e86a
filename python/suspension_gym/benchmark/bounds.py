"""The clairvoyant bound over a suite: every episode's optimum (:mod:`.bound`), the comfort /
road-holding frontier, what they cost, and each policy's gap closed."""

from __future__ import annotations

import pathlib
import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from .. import data
from ..policies import baselines
from . import bound
from .evaluation import evaluate
from .suite import COMFORT_TERMS, FRONTIER_CONDITION, ROAD_HOLDING_TERMS, Condition, Suite


def clairvoyant_bound(
    env_id: str, env_kwargs: dict[str, Any], seeds: Sequence[int], start_policies: Any = (), **options: Any
) -> dict[str, Any]:
    """The clairvoyant optimum of each seed's episode: the best found upper estimate of what any
    policy, even one that knows the road in advance, can score on it (a local optimum of a
    non-convex problem, never worse than any start); see :func:`suspension_gym.benchmark.bound.clairvoyant_bound`.

    Returns ``{"return": per seed, "actions": seeds x steps x dampers (float32, the env's action
    units), ...optimiser diagnostics}``. Keywords: ``cache_dir``, ``workers``."""
    return bound.clairvoyant_bound(env_id, env_kwargs, seeds, start_policies, **options)


def frontier_condition(suite: Suite) -> Condition | None:
    """The condition of the trade-off frontier: :data:`FRONTIER_CONDITION` if the suite runs it,
    else its first ISO condition; None without ISO conditions or weightings."""
    iso = [c for c in suite.conditions() if c.kind == "iso8608"]
    if not iso or not suite.frontier_alphas:
        return None
    return next((c for c in iso if c.name == FRONTIER_CONDITION), iso[0])


def frontier_weights(defaults: dict[str, float], alpha: float) -> dict[str, float]:
    """The reward weights of frontier weighting `alpha` (see :data:`FRONTIER_ALPHAS`)."""
    out = {}
    for term, weight in defaults.items():
        if term in COMFORT_TERMS:
            out[term] = 2.0 * (1.0 - alpha) * weight
        elif term in ROAD_HOLDING_TERMS:
            out[term] = 2.0 * alpha * weight
        else:
            out[term] = weight
    return out


def shipped_bounds_dirs() -> list[pathlib.Path]:
    """The recorded bounds shipped in the package data (every model's recorded report's)."""
    return [d for d in [data.bounds_dir()] if d.is_dir()]


def compute_bounds(
    results: dict[str, Any],
    cache_dir: str | pathlib.Path | None,
    lookup_dirs: Sequence[str | pathlib.Path] = (),
    progress: Callable[[str], None] | None = None,
    workers: int | None = None,
) -> None:
    """The clairvoyant optimum of every episode of the suite run in `results` (from
    :func:`run_suite`) and the comfort / road-holding frontier, added to `results` as
    ``"bounds"`` (per condition: the entries of :func:`suspension_gym.benchmark.bound.bound_episode`, their
    returns, and the metrics of their actions replayed through the environment) and
    ``"frontier"``. Starts: the actions every policy of the run stepped with (and every classical
    law, run here if the suite did not), each episode's own; the frontier starts from the
    classical laws and, along the weightings of one seed, from the previous weighting's optimum.
    Bounds are looked up in `cache_dir` and `lookup_dirs` before anything is computed."""
    suite: Suite = results["suite"]
    conditions = suite.conditions()
    recorded = results["actions"]
    started = time.time()
    laws = list(baselines.names_for(suite.env_kwargs))
    starters = list(dict.fromkeys(laws + list(results["policies"])))
    for name in starters:
        if name in recorded:
            continue
        for condition in conditions:
            r = evaluate(name, suite.env_id, condition.env_kwargs, condition.seeds, record_actions=True)
            recorded.setdefault(name, {})[condition.name] = {
                "actions": r["actions"],
                "normalize_actions": r["normalize_actions"],
                "action_mode": r["action_mode"],
            }

    def starts_of(condition: Condition, names: Sequence[str]) -> list[dict[str, np.ndarray]]:
        env: Any = gym.make(suite.env_id, disable_env_checker=True, **condition.env_kwargs)
        low, high = env.unwrapped.damping_bounds
        normalized = bool(env.unwrapped.normalize_actions)
        steps = env.unwrapped.episode_steps
        env.close()
        per_seed: list[dict[str, np.ndarray]] = [{} for _ in condition.seeds]
        for name in names:
            rec = recorded[name][condition.name]
            if rec["actions"].shape[1] == steps:
                bound.add_starts(per_seed, name, rec, normalized, low, high)
        return per_seed

    jobs, owners = [], []
    for condition in conditions:
        for seed, starts in zip(condition.seeds, starts_of(condition, starters)):
            jobs.append({"env_kwargs": condition.env_kwargs, "seed": seed, "starts": starts})
            owners.append(condition.name)
    entries = bound.episode_bounds(suite.env_id, jobs, cache_dir, lookup_dirs, workers=workers, progress=progress)
    bounds: dict[str, dict[str, Any]] = {}
    for condition in conditions:
        mine = [e for e, owner in zip(entries, owners) if owner == condition.name]
        actions = np.stack([e["actions"] for e in mine])
        replayed = bound.replay(suite.env_id, condition.env_kwargs, condition.seeds, actions)
        returns = np.array([e["return"] for e in mine])
        bounds[condition.name] = {
            "entries": mine,
            "return": returns,
            "metrics": replayed,
            "replay_error": float(np.max(np.abs(replayed["return"] - returns) / np.abs(returns))),
        }
    results["bounds"] = bounds

    frontier: list[dict[str, Any]] = []
    frontier_cond = frontier_condition(suite)
    if frontier_cond is not None:
        env: Any = gym.make(suite.env_id, disable_env_checker=True, **frontier_cond.env_kwargs)
        defaults = dict(env.unwrapped.reward_weights)
        env.close()
        law_starts = starts_of(frontier_cond, laws)
        weightings = [frontier_weights(defaults, a) for a in suite.frontier_alphas]
        chains = [
            [
                {"env_kwargs": {**frontier_cond.env_kwargs, "reward_weights": w}, "seed": seed, "starts": starts}
                for w in weightings
            ]
            for seed, starts in zip(frontier_cond.seeds, law_starts)
        ]
        chained = bound.chained_bounds(suite.env_id, chains, cache_dir, lookup_dirs, workers=workers, progress=progress)
        for k, (alpha, weights) in enumerate(zip(suite.frontier_alphas, weightings)):
            mine = [chain[k] for chain in chained]
            kwargs = {**frontier_cond.env_kwargs, "reward_weights": weights}
            replayed = bound.replay(suite.env_id, kwargs, frontier_cond.seeds, np.stack([e["actions"] for e in mine]))
            frontier.append(
                {
                    "alpha": float(alpha),
                    "weights": weights,
                    "condition": frontier_cond.name,
                    "seeds": list(frontier_cond.seeds),
                    "entries": mine,
                    "metrics": replayed,
                    "return": np.array([e["return"] for e in mine]),
                }
            )
    results["frontier"] = frontier
    results["bound_seconds"] = time.time() - started


def bound_timing(results: dict[str, Any]) -> dict[str, Any]:
    """What computing the bounds cost: CPU seconds per episode (as recorded when computed, on
    one core), gradient evaluations, iterations, how many were looked up."""
    entries = [e for b in results.get("bounds", {}).values() for e in b["entries"]]
    frontier = [e for f in results.get("frontier", []) for e in f["entries"]]

    def stats(es: list[dict[str, Any]]) -> dict[str, Any]:
        if not es:
            return {}
        seconds = np.array([e["seconds"] for e in es])
        return {
            "episodes": len(es),
            "cached": int(sum(e["cached"] for e in es)),
            "cpu_seconds_total": float(seconds.sum()),
            "cpu_seconds_median": float(np.median(seconds)),
            "cpu_seconds_max": float(seconds.max()),
            "gradient_ms_median": 1e3 * float(np.median([e["gradient_seconds"] for e in es])),
            "iterations_median": float(np.median([e["iterations"] for e in es])),
            "evaluations_median": float(np.median([e["evaluations"] for e in es])),
        }

    return {"bounds": stats(entries), "frontier": stats(frontier)}


def gap_closed(results: dict[str, Any], resamples: int = 2000) -> dict[str, Any]:
    """Each policy's ``gap_closed = (R_policy - R_passive) / (R_bound - R_passive)`` (0 =
    passive, 1 = the clairvoyant optimum), per condition (from the condition's mean returns)
    and over the suite: the mean over the conditions (each condition weighs the same) and pooled
    (the sums over every episode: conditions weigh by their reward scale). 95 % bootstrap
    intervals resample the seeds within each condition, the same seeds for the policy, the
    passive car and the bound (paired). Returns ``{"per_condition": rows, "suite": {policy:
    {...}}}``."""
    rng = np.random.default_rng(12)
    suite: Suite = results["suite"]
    bounds = results["bounds"]
    episodes = results["episodes"]
    conditions = [c for c in suite.conditions() if c.name in bounds]

    def returns(policy: str, condition: Condition) -> np.ndarray:
        by_seed = {e["seed"]: e["return"] for e in episodes if e["policy"] == policy and e["condition"] == condition.name}
        return np.array([by_seed[s] for s in condition.seeds])

    resampled = {c.name: rng.integers(0, len(c.seeds), size=(resamples, len(c.seeds))) for c in conditions}
    per_condition, suite_stats = [], {}
    for policy in results["policies"]:
        gaps, gap_draws, num_draws, den_draws = [], [], np.zeros(resamples), np.zeros(resamples)
        num_total = den_total = 0.0
        for c in conditions:
            r, r0, rb = returns(policy, c), returns("passive", c), bounds[c.name]["return"]
            num, den = r - r0, rb - r0
            gap = float(num.mean() / den.mean()) if den.mean() > 0 else float("nan")
            idx = resampled[c.name]
            draws = num[idx].mean(axis=1) / den[idx].mean(axis=1)
            gaps.append(gap)
            gap_draws.append(draws)
            num_draws += num[idx].sum(axis=1)
            den_draws += den[idx].sum(axis=1)
            num_total += num.sum()
            den_total += den.sum()
            per_condition.append(
                {
                    "policy": policy,
                    "condition": c.name,
                    "gap_closed": gap,
                    "ci_low": float(np.percentile(draws, 2.5)),
                    "ci_high": float(np.percentile(draws, 97.5)),
                    "mean_return": float(r.mean()),
                    "passive_return": float(r0.mean()),
                    "bound_return": float(rb.mean()),
                    "episodes": len(r),
                }
            )
        mean_draws = np.mean(gap_draws, axis=0)
        pooled_draws = num_draws / den_draws
        suite_stats[policy] = {
            "gap_closed": float(np.mean(gaps)),
            "gap_closed_ci_low": float(np.percentile(mean_draws, 2.5)),
            "gap_closed_ci_high": float(np.percentile(mean_draws, 97.5)),
            "gap_closed_pooled": float(num_total / den_total) if den_total > 0 else float("nan"),
            "gap_closed_pooled_ci_low": float(np.percentile(pooled_draws, 2.5)),
            "gap_closed_pooled_ci_high": float(np.percentile(pooled_draws, 97.5)),
        }
    return {"per_condition": per_condition, "suite": suite_stats}


def frontier_rows(results: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per weighting of the frontier: the weights and the means over the seeds of the
    clairvoyant optimum's return (under those weights) and metrics."""
    rows = []
    for f in results.get("frontier", []):
        row: dict[str, Any] = {"alpha": f["alpha"], "condition": f["condition"], "seeds": len(f["seeds"])}
        row.update({f"weight_{term}": w for term, w in f["weights"].items()})
        row["mean_return"] = float(np.mean(f["return"]))
        for key in ("iso_weighted_heave_rms", "pitch_acc_rms", "tyre_load_ratio_rms", "stroke_peak", "liftoff_fraction"):
            if key in f["metrics"]:
                row[key] = float(np.mean(f["metrics"][key]))
        row["iterations_mean"] = float(np.mean([e["iterations"] for e in f["entries"]]))
        rows.append(row)
    return rows


def frontier_points(results: dict[str, Any]) -> list[dict[str, Any]]:
    """Each policy's mean metrics on the frontier's condition (the points drawn beside it)."""
    frontier = results.get("frontier") or []
    if not frontier:
        return []
    condition = frontier[0]["condition"]
    points = []
    for name in results["policies"]:
        mine = [e for e in results["episodes"] if e["policy"] == name and e["condition"] == condition]
        row = {"policy": name}
        for key in ("iso_weighted_heave_rms", "tyre_load_ratio_rms", "return"):
            row[key] = float(np.mean([e[key] for e in mine]))
        points.append(row)
    return points
