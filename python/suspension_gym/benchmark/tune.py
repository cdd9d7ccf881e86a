"""Tune the classical laws' gains for the environment's own reward: ``python -m suspension_gym.tune``.
Reference: docs/baselines.md, "How the gains are tuned"."""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import multiprocessing
import pathlib
import platform
import shlex
import subprocess
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from .. import ENV_IDS, __version__, _core, data
from ..policies import baselines
from . import tracks
from .evaluation import evaluate

#: The shipped tuned-gains file, relative to the source checkout: what the tuner writes by default.
CHECKOUT_GAINS_FILE = data.CHECKOUT_DIR / "tuned_gains.json"

#: First seed of the search episodes (disjoint from the suite's 20,000,000 + and training's < 10,000,000).
SEARCH_SEED_BASE = 30_000_000
#: First seed of the validation episodes.
VALIDATION_SEED_BASE = 31_000_000
#: ISO 8608 classes the gains are tuned over (the suite's).
ROAD_CLASSES = ("A", "B", "C", "D")
#: Speed range of the search episodes (km/h), drawn per episode.
SPEED_RANGE_KMH = (40.0, 100.0)
#: Speeds of the validation grid (km/h, the suite's).
VALIDATION_SPEEDS_KMH = (40.0, 60.0, 80.0, 100.0)
#: Format version of the tuned-gains file.
FILE_FORMAT = 1


@dataclasses.dataclass(frozen=True)
class Gain:
    """One tuned gain: its range and whether it is searched on a log scale."""

    name: str
    low: float
    high: float
    log: bool = False

    def to_unit(self, value: float) -> float:
        if self.log:
            u = (math.log(value) - math.log(self.low)) / (math.log(self.high) - math.log(self.low))
        else:
            u = (value - self.low) / (self.high - self.low)
        return min(max(u, 0.0), 1.0)

    def from_unit(self, u: float) -> float:
        u = min(max(float(u), 0.0), 1.0)
        if self.log:
            return math.exp(math.log(self.low) + u * (math.log(self.high) - math.log(self.low)))
        return self.low + u * (self.high - self.low)


def search_space(name: str, model: str, params: dict[str, float], thesis: dict[str, float]) -> list[Gain]:
    """The gains of law `name` the tuner searches, with their ranges.

    On-state coefficients ``c_on``: the damper's own [c_min, c_max] (the hardware bounds stay;
    the off state stays c_min). Passive damping ``c_sky``: [c_min, c_max]. Continuous skyhook /
    groundhook gains: 100-20,000 N*s/m (log). Weights: [0, 1]. Mixed SH-ADD alpha: 1 ms - 1 s
    (log). LQR: ``force_weight`` 1e-11 - 1e-5 per N^2 and each term's weight 1/100 - 100 times
    the reward's (log); the heave weight stays the reward's (scaling every weight and the force
    weight together gives the same gain, so one of them is fixed). LQG: also the process-noise
    scale, 1e-3 - 1e3 (log; the measurement-noise scale stays 1: the filter gain depends on
    their ratio only).
    """
    corners = dict(baselines._corners(model))
    space = []
    for gain in baselines.law_gains(name, model):
        corner = next((c for k in ("c_sky", "c_gnd", "c_on") for c in corners if gain == f"{k}{c}"), None)
        if corner is not None and (gain.startswith("c_on") or name == "passive"):
            axle = corners[corner]
            space.append(Gain(gain, params[f"c_min{axle}"], params[f"c_max{axle}"]))
        elif gain.startswith(("c_sky", "c_gnd")):
            space.append(Gain(gain, 100.0, 20_000.0, log=True))
        elif gain == "alpha" and name == "mixed_sh_add":
            space.append(Gain(gain, 1e-3, 1.0, log=True))
        elif gain in ("alpha", "beta", "gamma", "delta", "mu"):
            space.append(Gain(gain, 0.0, 1.0))
        elif gain == "force_weight":
            space.append(Gain(gain, 1e-11, 1e-5, log=True))
        elif gain.startswith("weight_"):
            if gain == "weight_heave" or thesis[gain] <= 0:
                continue
            space.append(Gain(gain, thesis[gain] / 100, thesis[gain] * 100, log=True))
        elif gain == "process_noise_scale":
            space.append(Gain(gain, 1e-3, 1e3, log=True))
        else:
            raise ValueError(f"no search range for {name}'s gain {gain!r}")
    return space


@dataclasses.dataclass
class Recipe:
    """What a tuning run does (recorded in the file)."""

    model: str = "half"
    reward_weights: dict[str, float] | None = None
    preset: str = "default"
    search_seeds: int = 16
    validation_seeds: int = 16
    budget: int = 40
    episode_duration: float = 10.0
    #: Environment keywords of every episode besides the road's (the preview laws' preview, or
    #: a track's configuration).
    env_kwargs: dict[str, Any] = dataclasses.field(default_factory=dict)
    #: The benchmark track tuned for (:mod:`.tracks`; its entry of the file is its own).
    track: str | None = None

    @property
    def env_id(self) -> str:
        return ENV_IDS[self.model]

    def weights(self) -> dict[str, float]:
        return dict(self.reward_weights) if self.reward_weights is not None else _core.default_reward_weights(self.model)

    def base_kwargs(self) -> dict[str, Any]:
        kwargs: dict[str, Any] = {"episode_duration": self.episode_duration, **self.env_kwargs}
        if self.reward_weights is not None:
            kwargs["reward_weights"] = dict(self.reward_weights)
        return kwargs

    def search_conditions(self) -> list[tuple[dict[str, Any], list[int]]]:
        return [
            (
                {**self.base_kwargs(), "road": "iso8608", "road_class": c, "speed_kmh_range": SPEED_RANGE_KMH},
                [SEARCH_SEED_BASE + 1000 * i + k for k in range(self.search_seeds)],
            )
            for i, c in enumerate(ROAD_CLASSES)
        ]

    def validation_conditions(self) -> list[tuple[dict[str, Any], list[int]]]:
        out = []
        for i, c in enumerate(ROAD_CLASSES):
            for j, v in enumerate(VALIDATION_SPEEDS_KMH):
                first = VALIDATION_SEED_BASE + 1000 * (i * len(VALIDATION_SPEEDS_KMH) + j)
                out.append(
                    (
                        {**self.base_kwargs(), "road": "iso8608", "road_class": c, "speed_kmh": v},
                        [first + k for k in range(self.validation_seeds)],
                    )
                )
        return out

    def describe(self) -> dict[str, Any]:
        return {
            "objective": "mean episode return (the env's reward) per episode",
            **({"env_kwargs": dict(self.env_kwargs)} if self.env_kwargs else {}),
            "search": {
                "conditions": [{"road_class": c, "speed_kmh_range": list(SPEED_RANGE_KMH)} for c in ROAD_CLASSES],
                "seeds": f"{SEARCH_SEED_BASE} + 1000 * class_index + k, k < {self.search_seeds} "
                f"(class_index over {list(ROAD_CLASSES)})",
                "episodes": len(ROAD_CLASSES) * self.search_seeds,
                "episode_duration_s": self.episode_duration,
            },
            "validation": {
                "conditions": [{"road_class": c, "speed_kmh": v} for c in ROAD_CLASSES for v in VALIDATION_SPEEDS_KMH],
                "seeds": f"{VALIDATION_SEED_BASE} + 1000 * condition_index + k, k < {self.validation_seeds} "
                "(condition_index = 4 * class_index + speed_index)",
                "episodes": len(ROAD_CLASSES) * len(VALIDATION_SPEEDS_KMH) * self.validation_seeds,
                "episode_duration_s": self.episode_duration,
                "interval": "95 % bootstrap of the mean over episodes (2000 resamples within conditions, rng seed 0)",
            },
            "suite_seeds_avoided": "the benchmark suite's from 20,000,000 and training's below 10,000,000",
            "optimiser": {
                "method": "scipy.optimize.minimize(method='Powell') with bounds, from the thesis' gains",
                "coordinates": "each gain mapped to [0, 1], linearly or on a log scale (see tune.search_space)",
                "budget": f"{self.budget} objective evaluations per tuned gain (maxfev), xtol 1e-3, ftol 1e-5",
                "kept": "the best point evaluated",
            },
            "evaluation": "suspension_gym.benchmark.evaluate on the native vector env (num_threads=1); "
            "one policy per condition (the clipped LQG designed for the condition's road)",
        }


def _policy(name: str, env_id: str, kwargs: dict[str, Any], gains: dict[str, float]) -> baselines.Policy:
    import gymnasium as gym

    env = gym.make(env_id, **kwargs, **baselines.required_env_kwargs(name))
    try:
        return baselines.make(name, env, "thesis", **gains)
    finally:
        env.close()


def returns(
    name: str, gains: dict[str, float], env_id: str, conditions: Sequence[tuple[dict[str, Any], list[int]]]
) -> list[np.ndarray]:
    """Episode returns of law `name` with `gains` per condition (a fresh policy per condition)."""
    out = []
    for kwargs, seeds in conditions:
        policy = _policy(name, env_id, kwargs, gains)
        out.append(np.asarray(evaluate(policy, env_id, kwargs, seeds)["return"], dtype=float))
    return out


def _interval(per_condition: Sequence[np.ndarray], resamples: int = 2000) -> list[float]:
    rng = np.random.default_rng(0)
    n = sum(len(r) for r in per_condition)
    totals = np.zeros(resamples)
    for r in per_condition:
        totals += r[rng.integers(0, len(r), size=(resamples, len(r)))].sum(axis=1)
    means = totals / n
    return [float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))]


def tune_law(name: str, recipe: Recipe, log: Any = None) -> dict[str, Any]:
    """Tune one law: search, then validate beside the thesis' gains. Returns its file record."""
    import gymnasium as gym
    from scipy.optimize import minimize

    start = time.perf_counter()
    # Any: gym.make is typed as a bare Env, without the vehicle parameters.
    env: Any = gym.make(recipe.env_id, **recipe.base_kwargs(), **baselines.required_env_kwargs(name))
    thesis = baselines.thesis_gains(name, env)
    params = dict(env.unwrapped.params)
    env.close()
    space = search_space(name, recipe.model, params, thesis)
    conditions = recipe.search_conditions()
    cache: dict[tuple[float, ...], float] = {}
    history: list[tuple[float, dict[str, float]]] = []

    def gains_at(u: np.ndarray) -> dict[str, float]:
        return {**thesis, **{g.name: g.from_unit(x) for g, x in zip(space, u)}}

    def objective(u: np.ndarray) -> float:
        key = tuple(round(float(x), 12) for x in np.clip(u, 0.0, 1.0))
        if key not in cache:
            gains = gains_at(np.array(key))
            mean = float(np.mean(np.concatenate(returns(name, gains, recipe.env_id, conditions))))
            cache[key] = -mean
            history.append((mean, gains))
        return cache[key]

    x0 = np.array([g.to_unit(thesis[g.name]) for g in space])
    thesis_objective = -objective(x0)
    if space:
        result = minimize(
            objective,
            x0,
            method="Powell",
            bounds=[(0.0, 1.0)] * len(space),
            options={"maxfev": recipe.budget * len(space), "xtol": 1e-3, "ftol": 1e-5},
        )
        message = str(result.message)
    else:
        message = "nothing to tune"
    best_objective, best = max(history, key=lambda h: h[0])
    search_time = time.perf_counter() - start
    # Validation: thesis and tuned gains on the same (other) roads.
    validation = recipe.validation_conditions()
    r_thesis = returns(name, thesis, recipe.env_id, validation)
    r_tuned = returns(name, best, recipe.env_id, validation)
    diff = [b - a for a, b in zip(r_thesis, r_tuned)]
    per_class: dict[str, dict[str, float]] = {}
    for (kwargs, _), a, b in zip(validation, r_thesis, r_tuned):
        c = per_class.setdefault(kwargs["road_class"], {"thesis_return": 0.0, "tuned_return": 0.0, "n": 0})
        c["thesis_return"] += float(a.sum())
        c["tuned_return"] += float(b.sum())
        c["n"] += len(a)
    for c in per_class.values():
        n = c.pop("n")
        c["thesis_return"] /= n
        c["tuned_return"] /= n
    record: dict[str, Any] = {
        **({"env_kwargs": dict(recipe.env_kwargs)} if recipe.env_kwargs else {}),
        "gains": {g: float(v) for g, v in best.items()},
        "thesis_gains": {g: float(v) for g, v in thesis.items()},
        "tuned": [g.name for g in space],
        "search": {
            "thesis_objective": thesis_objective,
            "tuned_objective": best_objective,
            "evaluations": len(history),
            "budget": recipe.budget * len(space),
            "optimiser_message": message,
            "wall_time_s": round(search_time, 2),
            "ranges": {g.name: {"low": g.low, "high": g.high, "log": g.log} for g in space},
        },
        "validation": {
            "thesis_return": float(np.mean(np.concatenate(r_thesis))),
            "tuned_return": float(np.mean(np.concatenate(r_tuned))),
            "thesis_ci95": _interval(r_thesis),
            "tuned_ci95": _interval(r_tuned),
            "difference": float(np.mean(np.concatenate(diff))),
            "difference_ci95": _interval(diff),
            "episodes": int(sum(len(r) for r in r_tuned)),
            "per_class": per_class,
        },
        "wall_time_s": round(time.perf_counter() - start, 2),
    }
    if log is not None:
        v = record["validation"]
        print(
            f"tune: {name:<22} {len(history):4d} evals {record['wall_time_s']:7.1f} s   validation "
            f"thesis {v['thesis_return']:9.1f}  tuned {v['tuned_return']:9.1f}  "
            f"({v['difference']:+.1f} [{v['difference_ci95'][0]:+.1f}, {v['difference_ci95'][1]:+.1f}])",
            file=log,
            flush=True,
        )
    return record


def versions() -> dict[str, str]:
    """Versions of what produced the gains."""
    import gymnasium
    import scipy

    out = {
        "suspension_gym": __version__,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "gymnasium": gymnasium.__version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
    }
    # The checkout: the one the package runs from (an editable install), else the one the tuner
    # runs in (where it writes the shipped file by default); none for an installed wheel elsewhere.
    root = data.root().parents[2]
    if (root / data.CHECKOUT_DIR).resolve() != data.root().resolve():
        root = pathlib.Path.cwd()
        if not (root / CHECKOUT_GAINS_FILE).exists():
            return out
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10, check=False)
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
        if commit.returncode == 0:
            out["git_commit"] = commit.stdout.strip() + (" (with uncommitted changes)" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return out


def _tune_one(args: tuple[str, Recipe]) -> tuple[str, dict[str, Any]]:
    name, recipe = args
    return name, tune_law(name, recipe, log=sys.stderr)


def run(recipe: Recipe, laws: Sequence[str], out: pathlib.Path, command: str, jobs: int = 1) -> dict[str, Any]:
    """Tune `laws` with `recipe` and merge the result into the tuned-gains file `out` (the entry
    of the recipe's model and reward weights: its laws replaced, the others kept)."""
    import gymnasium as gym

    start = time.perf_counter()
    tasks = [(name, recipe) for name in laws]
    if jobs > 1 and len(tasks) > 1:
        with multiprocessing.get_context("spawn").Pool(min(jobs, len(tasks))) as pool:
            records = dict(pool.map(_tune_one, tasks, chunksize=1))
    else:
        records = dict(map(_tune_one, tasks))
    for name in laws:
        records[name]["command"] = command
    wall = time.perf_counter() - start
    env = gym.make(recipe.env_id, **recipe.base_kwargs())
    facts = baselines.env_facts(env)
    env.close()
    data: dict[str, Any] = {"format": FILE_FORMAT, "entries": []}
    if out.exists():
        data = json.loads(out.read_text(encoding="utf-8"))
        if data.get("format") != FILE_FORMAT or not isinstance(data.get("entries"), list):
            raise SystemExit(f"tune: {out} is not a tuned-gains file of format {FILE_FORMAT}; remove it or pick another --out")
    weights = recipe.weights()
    entry = next(
        (
            e
            for e in data["entries"]
            if e.get("model") == recipe.model
            and baselines.same_weights(e.get("reward_weights", {}), weights)
            and e.get("track") == recipe.track
        ),
        None,
    )
    if entry is None:
        entry = {"model": recipe.model, "preset": recipe.preset, "reward_weights": weights, "laws": {}}
        data["entries"].append(entry)
    if recipe.track is not None:
        # baselines.make(..., gains="tuned") picks this entry for an env made with these keywords;
        # laws tuned under other keywords (the track's before a change) are dropped.
        if json.dumps(entry.get("env_kwargs"), sort_keys=True) != json.dumps(recipe.env_kwargs, sort_keys=True):
            entry["laws"] = {}
        entry.update({"track": recipe.track, "env_kwargs": dict(recipe.env_kwargs)})
    run_record = {
        "command": command,
        **recipe.describe(),
        "laws_last_tuned": list(laws),
        "wall_time_s": round(wall, 1),
        "jobs": jobs,
    }
    entry.update(
        {
            "preset": recipe.preset,
            "env_id": recipe.env_id,
            "vehicle_params": dict(facts["params"]),
            "env": {"control_dt": facts["control_dt"], "travel_limit": facts["travel_limit"]},
        }
    )
    own_conditions = recipe.track is not None or not recipe.env_kwargs
    if not own_conditions:
        # Tuned in other conditions than the entry's (e.g. with a preview): the recipe is the laws' own.
        for name in laws:
            records[name]["recipe"] = run_record
    if own_conditions or "recipe" not in entry:
        entry.update(
            {
                "recipe": run_record,
                "versions": versions(),
                "written": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            }
        )
    merged = {**entry.get("laws", {}), **records}
    entry["laws"] = {name: merged[name] for name in baselines.NAMES if name in merged}
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(out.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    tmp.replace(out)
    return {"entry": entry, "wall_time_s": wall}


def _weights(text: str) -> dict[str, float]:
    out = {}
    for part in text.split(","):
        key, sep, value = part.partition("=")
        if not sep:
            raise argparse.ArgumentTypeError(f"expected term=weight pairs separated by commas, got {text!r}")
        try:
            out[key.strip()] = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"weight of {key.strip()!r} is not a number: {value!r}") from None
    return out


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def main(argv: Sequence[str] | None = None) -> int:
    defaults = Recipe()
    parser = argparse.ArgumentParser(
        prog="python -m suspension_gym.tune",
        description="Tune the classical laws' gains for the env's reward on training roads disjoint from the "
        "benchmark suite's, validate them beside the thesis' gains, and write them where "
        'baselines.make(..., gains="tuned") reads them.',
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument(
        "--model", choices=sorted(ENV_IDS), default=None, help=f"vehicle model (default: {defaults.model}, or the track's)"
    )
    parser.add_argument(
        "--track",
        choices=tracks.NAMES,
        default=None,
        help="tune for a benchmark track: its model and environment, its laws by default, into its own entry",
    )
    parser.add_argument(
        "--laws", help="comma-separated laws to tune (default: every law, the preview laws only with --preview-distance)"
    )
    parser.add_argument(
        "--preview-distance", type=float, default=0.0, help="road preview of every episode (m; the preview laws need one)"
    )
    parser.add_argument("--preview-noise", type=float, default=0.0, help="noise of each preview sample (m)")
    parser.add_argument(
        "--out",
        type=pathlib.Path,
        default=None,
        help=f"tuned-gains file to write or update (default: the shipped one, {CHECKOUT_GAINS_FILE}, run from the checkout)",
    )
    parser.add_argument(
        "--reward-weights",
        type=_weights,
        default=None,
        help="reward weights to tune for, e.g. heave=1,pitch=0.5,tyre=5,travel=4 (default: the model's)",
    )
    parser.add_argument("--preset", default=defaults.preset, help="name recorded for the reward-weight preset")
    parser.add_argument("--budget", type=_positive, default=defaults.budget, help="objective evaluations per tuned gain")
    parser.add_argument("--search-seeds", type=_positive, default=defaults.search_seeds, help="search episodes per road class")
    parser.add_argument(
        "--validation-seeds",
        type=_positive,
        default=defaults.validation_seeds,
        help="validation episodes per condition (class x speed)",
    )
    parser.add_argument("--episode-duration", type=float, default=defaults.episode_duration, help="episode length (s)")
    parser.add_argument("--jobs", type=_positive, default=1, help="laws tuned in parallel (processes)")
    args = parser.parse_args(argv)
    env_kwargs: dict[str, Any] = {}
    track = tracks.get(args.track) if args.track is not None else None
    model = args.model or defaults.model
    if track is not None:
        model = next(m for m, env_id in ENV_IDS.items() if env_id == track.env_id)
        if args.model is not None and args.model != model:
            parser.error(f"--model: the {track.name} track is of the {model} car, not the {args.model} car")
        for given, option in ((args.preview_distance, "--preview-distance"), (args.preview_noise, "--preview-noise")):
            if given:
                parser.error(f"{option}: the track sets the environment; leave it out with --track")
        env_kwargs = dict(track.env_kwargs)
    if args.preview_distance:
        env_kwargs["preview_distance"] = args.preview_distance
        if args.preview_noise:
            env_kwargs["preview_noise"] = args.preview_noise
    elif args.preview_noise:
        parser.error("--preview-noise: applies to a preview: give --preview-distance > 0 too")
    if args.laws is not None:
        laws = [n.strip() for n in args.laws.split(",") if n.strip()]
    elif track is not None:
        laws = list(track.tuned_laws)
    else:
        laws = list(baselines.names_for(env_kwargs))
    unknown = [n for n in laws if n not in baselines.NAMES]
    if unknown or not laws:
        parser.error(f"--laws: unknown law(s) {', '.join(unknown) or '(none given)'}; known: {', '.join(baselines.NAMES)}")
    if not (args.episode_duration > 0 and math.isfinite(args.episode_duration)):
        parser.error("--episode-duration: must be a number > 0")
    recipe = Recipe(
        model=model,
        reward_weights=args.reward_weights,
        preset=args.preset,
        search_seeds=args.search_seeds,
        validation_seeds=args.validation_seeds,
        budget=args.budget,
        episode_duration=args.episode_duration,
        env_kwargs=env_kwargs,
        track=track.name if track is not None and track.own_gains else None,
    )
    try:
        _check_weights(recipe)
    except ValueError as e:
        parser.error(str(e))
    out = args.out if args.out is not None else CHECKOUT_GAINS_FILE
    if args.out is None and not out.exists():
        parser.error(f"--out is required outside the source checkout (the default, {out}, is the checkout's shipped file)")
    command = shlex.join(["python", "-m", "suspension_gym.tune", *(sys.argv[1:] if argv is None else argv)])
    result = run(recipe, laws, out, command, jobs=args.jobs)
    print(f"tune: {len(laws)} law(s) of the {model} car in {result['wall_time_s']:.1f} s -> {out}")
    return 0


def _check_weights(recipe: Recipe) -> None:
    """Raise ValueError if the env refuses the recipe's reward weights or keywords."""
    import gymnasium as gym

    gym.make(recipe.env_id, **recipe.base_kwargs()).close()


if __name__ == "__main__":
    raise SystemExit(main())
