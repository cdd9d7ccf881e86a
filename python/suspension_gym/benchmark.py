"""The benchmark: every baseline law and any trained agents over a declared evaluation suite.

``python -m suspension_gym.benchmark`` (or ``suspension-gym-benchmark``). The default suite is
ISO 8608 classes A-D at 40, 60, 80 and 100 km/h with fixed evaluation seeds that no training
run uses, plus the thesis' half-sine bump at 60, 80 and 100 km/h, each a 10 s episode of the
default half car. Every policy is evaluated by the same code, :func:`evaluate`, on the native
vector environment. The report (terminal, ``report.md``, ``summary.csv``, ``episodes.csv``,
``suite.json``) gives per policy the mean episode reward with a 95 % interval, the ISO 2631
Wk-weighted heave RMS, the RMS pitch acceleration, the RMS dynamic tyre load ratio and the peak
stroke, each also as % change against passive; the plots (PNG) show the comfort / road-holding
trade-off, bars per metric, the time responses to the 60 km/h bump and the transmissibility.
``--quick`` runs a reduced suite in well under a minute.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import pathlib
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from . import HALF_CAR_ID, QUARTER_CAR_ID, baselines, thesis

#: Where the shipped agent lives, relative to the repository root.
SHIPPED_AGENT = pathlib.Path("agents") / "ppo_half_car"
#: The per-episode metrics the report summarises, with their units.
METRICS = (
    ("iso_weighted_heave_rms", "ISO 2631 Wk heave RMS", "m/s^2"),
    ("pitch_acc_rms", "RMS pitch acc", "rad/s^2"),
    ("tyre_load_ratio_rms", "RMS dyn. tyre load ratio", "-"),
    ("stroke_peak", "peak stroke", "m"),
)
#: First seed of the suite; training uses seeds below it (see suspension_gym.train).
SEED_BASE = 20_000_000


@dataclasses.dataclass(frozen=True)
class Condition:
    """One evaluation condition: a name, the environment keywords, and its seeds."""

    name: str
    env_kwargs: dict[str, Any]
    seeds: tuple[int, ...]
    kind: str  # "iso8608" or "bump"


@dataclasses.dataclass
class Suite:
    """The declared evaluation suite."""

    env_id: str = HALF_CAR_ID
    road_classes: tuple[str, ...] = ("A", "B", "C", "D")
    speeds_kmh: tuple[float, ...] = (40.0, 60.0, 80.0, 100.0)
    bump_speeds_kmh: tuple[float, ...] = (60.0, 80.0, 100.0)
    seeds_per_condition: int = 5
    seed_base: int = SEED_BASE
    episode_duration: float = 10.0

    def conditions(self) -> list[Condition]:
        out = []
        for i, road_class in enumerate(self.road_classes):
            for j, speed in enumerate(self.speeds_kmh):
                first = self.seed_base + 1000 * (i * len(self.speeds_kmh) + j)
                out.append(Condition(
                    f"ISO {road_class} {speed:g} km/h",
                    {"road": "iso8608", "road_class": road_class, "speed_kmh": float(speed),
                     "episode_duration": self.episode_duration},
                    tuple(first + k for k in range(self.seeds_per_condition)),
                    "iso8608",
                ))
        for speed in self.bump_speeds_kmh:
            # The bump road is deterministic: one episode.
            out.append(Condition(
                f"bump {speed:g} km/h",
                {"road": "bump", "speed_kmh": float(speed), "episode_duration": self.episode_duration},
                (self.seed_base,),
                "bump",
            ))
        return out

    def to_json(self) -> dict[str, Any]:
        return {**dataclasses.asdict(self), "conditions": [dataclasses.asdict(c) for c in self.conditions()]}


#: The reduced suite of ``--quick``.
QUICK_SUITE = Suite(road_classes=("C",), speeds_kmh=(60.0,), bump_speeds_kmh=(60.0,), seeds_per_condition=2,
                    episode_duration=2.0)


class AgentPolicy:
    """A trained agent with the baselines' ``predict`` signature, observation normalisation
    included. Loaded from the ``policy.npz`` that :mod:`suspension_gym.train` exports (plain
    numpy, no torch needed), or from an SB3 ``model.zip`` with its ``vecnormalize.pkl``."""

    def __init__(self, path: pathlib.Path) -> None:
        path = pathlib.Path(path)
        directory = path if path.is_dir() else path.parent
        record_path = directory / "training_record.json"
        self.record = json.loads(record_path.read_text()) if record_path.exists() else {}
        self.name = self.record.get("name", directory.name)
        kwargs = self.record.get("env_kwargs", {"normalize_actions": True})
        #: The keywords the environment needs for this policy's observations and actions.
        self.env_kwargs = {k: kwargs[k] for k in ("normalize_actions", "observation_mode", "control_dt", "physics_dt") if k in kwargs}
        self.env_kwargs.setdefault("normalize_actions", True)
        self._sb3 = None
        if path.suffix == ".zip":
            self._load_sb3(path, directory)
            return
        arrays = np.load(directory / "policy.npz" if path.is_dir() else path)
        self.layers = [(arrays[f"w{i}"], arrays[f"b{i}"]) for i in range(int(arrays["layers"]))]
        self.obs_mean, self.obs_var = arrays["obs_mean"], arrays["obs_var"]
        self.clip_obs, self.epsilon = float(arrays["clip_obs"]), float(arrays["epsilon"])
        activation = str(arrays["activation"])
        if activation not in ("Tanh", "ReLU"):
            raise ValueError(f"invalid `policy.npz`: unsupported activation {activation!r}")
        self.activation = np.tanh if activation == "Tanh" else (lambda x: np.maximum(x, 0.0))
        self.squash = bool(arrays["squash"])
        self.low, self.high = arrays["action_low"], arrays["action_high"]

    def _load_sb3(self, path: pathlib.Path, directory: pathlib.Path) -> None:
        import pickle

        import stable_baselines3 as sb3

        algo = getattr(sb3, self.record.get("algo", "ppo").upper())
        self._sb3 = algo.load(path, device="cpu")
        with open(directory / "vecnormalize.pkl", "rb") as f:
            self._vecnormalize = pickle.load(f)

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        """Deterministic actions (float32) for ``(obs_dim,)`` or ``(N, obs_dim)``."""
        obs = np.asarray(observation, dtype=np.float64)
        if self._sb3 is not None:
            normalised = self._vecnormalize.normalize_obs(obs)
            action, _ = self._sb3.predict(normalised, deterministic=True)
            return np.asarray(action, dtype=np.float32), None
        x = np.clip((obs - self.obs_mean) / np.sqrt(self.obs_var + self.epsilon), -self.clip_obs, self.clip_obs)
        for i, (w, b) in enumerate(self.layers):
            x = x @ w.T + b
            if i + 1 < len(self.layers):
                x = self.activation(x)
        if self.squash:
            x = self.low + (np.tanh(x) + 1.0) * 0.5 * (self.high - self.low)
        return np.clip(x, self.low, self.high).astype(np.float32), None


def load_agent(path: str | pathlib.Path) -> AgentPolicy:
    """A trained agent (directory written by suspension_gym.train, its ``policy.npz``, or an SB3
    ``model.zip``) as a policy with the baselines' ``predict`` signature."""
    path = pathlib.Path(path)
    if not path.exists():
        raise ValueError(f"invalid `path`: {path} does not exist")
    return AgentPolicy(path)


def _policy_env_kwargs(policy: Any) -> dict[str, Any]:
    if isinstance(policy, baselines.Policy):
        return {"normalize_actions": policy.normalize_actions,
                "observation_mode": "full" if "x1" in policy.observation_names else "sensors"}
    return dict(getattr(policy, "env_kwargs", {}))


def evaluate(policy: Any, env_id: str, env_kwargs: dict[str, Any], seeds: Sequence[int],
             trace: bool = False) -> dict[str, Any]:
    """Run one episode per seed (all at once, on the native vector env) and return
    ``{"return": array, <metric>: array, ...}`` per episode, in seed order.

    ``policy`` is a baseline name, a :class:`~suspension_gym.baselines.Policy`, an
    :class:`AgentPolicy`, or anything with ``predict(obs) -> (actions, _)`` (then ``env_kwargs``
    must fit it). With ``trace=True`` the first episode is also recorded at every physics step
    (``result["trace"]``).
    """
    kwargs = dict(env_kwargs)
    if isinstance(policy, str):
        if policy == "clipped_lqr":
            kwargs.setdefault("observation_mode", "full")
    else:
        kwargs.update(_policy_env_kwargs(policy))
    venv = gym.make_vec(env_id, num_envs=len(seeds), vectorization_mode="vector_entry_point", num_threads=1, **kwargs)
    if isinstance(policy, str):
        policy = baselines.make(policy, venv)
    if trace:
        venv.unwrapped.set_trace(0)
    obs, _ = venv.reset(seed=[int(s) for s in seeds])
    returns = np.zeros(len(seeds))
    done = np.zeros(len(seeds), dtype=bool)
    result: dict[str, Any] = {}
    while not done.all():
        actions, _ = policy.predict(obs)
        obs, rewards, terminated, truncated, info = venv.step(actions)
        returns += np.where(done, 0.0, rewards)
        ended = (terminated | truncated) & ~done
        for key, values in info.items():
            if not key.startswith("_"):
                column = result.setdefault(key, np.full(len(seeds), np.nan))
                column[ended] = values[ended]
        done |= ended
    result["return"] = returns
    if trace:
        result["trace"] = venv.unwrapped.take_trace()
    venv.close()
    return result


def _bootstrap_interval(per_condition: list[np.ndarray], rng: np.random.Generator, resamples: int = 2000) -> tuple[float, float]:
    """95 % interval of the mean over all episodes, resampling seeds within each condition."""
    n_total = sum(len(r) for r in per_condition)
    means = np.zeros(resamples)
    for k in range(resamples):
        total = 0.0
        for r in per_condition:
            total += rng.choice(r, size=len(r), replace=True).sum()
        means[k] = total / n_total
    return float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))


def run_suite(policies: dict[str, Any], suite: Suite, progress: Callable[[str], None] | None = None,
              trace_condition: str | None = "bump 60 km/h") -> dict[str, Any]:
    """Evaluate every policy over every condition of the suite."""
    conditions = suite.conditions()
    episodes: list[dict[str, Any]] = []
    traces: dict[str, dict[str, np.ndarray]] = {}
    try:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(policies) * len(conditions), desc="benchmark", unit="run", disable=progress is None)
    except ImportError:  # tqdm is in the train extra
        bar = None
    for name, policy in policies.items():
        for condition in conditions:
            want_trace = condition.name == trace_condition
            r = evaluate(policy, suite.env_id, condition.env_kwargs, condition.seeds, trace=want_trace)
            if want_trace:
                traces[name] = r.pop("trace")
            for k, seed in enumerate(condition.seeds):
                row = {"policy": name, "condition": condition.name, "kind": condition.kind, "seed": seed,
                       "return": float(r["return"][k])}
                row.update({key: float(values[k]) for key, values in r.items() if key != "return"})
                episodes.append(row)
            if bar is not None:
                bar.update(1)
            elif progress is not None:
                progress(f"{name}: {condition.name}")
    if bar is not None:
        bar.close()
    return {"suite": suite, "episodes": episodes, "traces": traces, "policies": list(policies)}


def summarise(results: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per policy: mean return with its 95 % interval, mean metrics over the ISO
    conditions (bumps are reported by their return only), and % changes against passive."""
    rng = np.random.default_rng(0)
    rows = []
    episodes = results["episodes"]
    for name in results["policies"]:
        mine = [e for e in episodes if e["policy"] == name]
        by_condition: dict[str, list[float]] = {}
        for e in mine:
            by_condition.setdefault(e["condition"], []).append(e["return"])
        per_condition = [np.array(v) for v in by_condition.values()]
        returns = np.concatenate(per_condition)
        lo, hi = _bootstrap_interval(per_condition, rng)
        row: dict[str, Any] = {"policy": name, "mean_reward": float(returns.mean()), "ci_low": lo, "ci_high": hi,
                               "episodes": len(returns)}
        iso = [e for e in mine if e["kind"] == "iso8608"] or mine
        for key, _, _ in METRICS:
            row[key] = float(np.mean([e[key] for e in iso]))
        rows.append(row)
    passive = next((r for r in rows if r["policy"] == "passive"), None)
    for row in rows:
        for key in ["mean_reward"] + [m[0] for m in METRICS]:
            if passive is None or passive[key] == 0:
                row[key + "_vs_passive_pct"] = float("nan")
            elif key == "mean_reward":
                # Rewards are penalties: a positive change is a smaller penalty, an improvement.
                row[key + "_vs_passive_pct"] = 100.0 * (row[key] - passive[key]) / abs(passive[key])
            else:
                row[key + "_vs_passive_pct"] = 100.0 * (row[key] - passive[key]) / passive[key]
    return rows


def format_table(rows: list[dict[str, Any]], markdown: bool = True) -> str:
    """The summary as a Markdown table (or aligned text)."""
    head = ["policy", "mean reward [95% CI]", "vs passive"]
    for _, title, unit in METRICS:
        head += [f"{title} ({unit})", "vs passive"]
    body = []
    for r in rows:
        line = [r["policy"], f"{r['mean_reward']:.1f} [{r['ci_low']:.1f}, {r['ci_high']:.1f}]",
                f"{r['mean_reward_vs_passive_pct']:+.1f}%"]
        for key, _, _ in METRICS:
            line += [f"{r[key]:.4g}", f"{r[key + '_vs_passive_pct']:+.1f}%"]
        body.append(line)
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|"]
        lines += ["| " + " | ".join(b) + " |" for b in body]
        return "\n".join(lines)
    widths = [max(len(x[i]) for x in [head] + body) for i in range(len(head))]
    return "\n".join("  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(x, widths))) for x in [head] + body)


def write_outputs(results: dict[str, Any], rows: list[dict[str, Any]], out: pathlib.Path, plots: bool = True,
                  thesis_table: bool = True) -> list[pathlib.Path]:
    """Write the report, CSVs, the suite and the plots into `out`; return the files."""
    out.mkdir(parents=True, exist_ok=True)
    files = []
    suite: Suite = results["suite"]
    (out / "suite.json").write_text(json.dumps(suite.to_json(), indent=2) + "\n")
    files.append(out / "suite.json")
    with open(out / "summary.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    files.append(out / "summary.csv")
    episode_keys = list(dict.fromkeys(k for e in results["episodes"] for k in e))
    with open(out / "episodes.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=episode_keys)
        writer.writeheader()
        writer.writerows(results["episodes"])
    files.append(out / "episodes.csv")
    conditions = suite.conditions()
    n_iso = sum(c.kind == "iso8608" for c in conditions)
    text = [
        "# Benchmark of semi-active suspension policies",
        "",
        f"Environment `{suite.env_id}`, {suite.episode_duration:g} s episodes at the default physics "
        f"(100 Hz control, 1 ms RK4 substeps). Suite: {n_iso} ISO 8608 conditions (classes "
        f"{', '.join(suite.road_classes)} at {', '.join(f'{s:g}' for s in suite.speeds_kmh)} km/h, "
        f"{suite.seeds_per_condition} seeds each from {suite.seed_base}) and the half-sine bump at "
        f"{', '.join(f'{s:g}' for s in suite.bump_speeds_kmh)} km/h. Mean reward over all episodes with a "
        "bootstrap 95 % interval; metrics are means over the ISO episodes; % against passive (for the "
        "reward, the reduction of the penalty).",
        "",
        format_table(rows),
        "",
    ]
    if plots:
        from . import plots as plotting

        iso = f"classes {'-'.join(suite.road_classes)} at {', '.join(f'{s:g}' for s in suite.speeds_kmh)} km/h"
        for path in plotting.all_plots(results, rows, out, iso):
            files.append(path)
            text.append(f"![{path.stem}]({path.name})")
        text.append("")
    if thesis_table and suite.env_id == HALF_CAR_ID:
        text += ["## The thesis' chapter 6 bump findings reproduced with `simulate()`", "", "```",
                 thesis.format_comparison("half"), "", thesis.format_comparison("quarter"), "```", ""]
    (out / "report.md").write_text("\n".join(text))
    files.insert(0, out / "report.md")
    return files


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="suspension-gym-benchmark", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="results", help="directory for the report files")
    parser.add_argument("--quick", action="store_true", help="reduced suite (class C 60 km/h, bump 60 km/h, 2 s)")
    parser.add_argument("--agent", action="append", default=None, metavar="PATH",
                        help=f"trained agent to include (repeatable); default: {SHIPPED_AGENT} if present")
    parser.add_argument("--no-agent", action="store_true", help="classical laws only")
    parser.add_argument("--policies", help="comma-separated baseline laws (default: all)")
    parser.add_argument("--model", choices=("half", "quarter"), default="half")
    parser.add_argument("--classes", help="road classes, e.g. A,B,C,D")
    parser.add_argument("--speeds", help="speeds in km/h, e.g. 40,60,80,100")
    parser.add_argument("--bump-speeds", help="bump speeds in km/h (empty for none)")
    parser.add_argument("--seeds", type=int, help="seeds per ISO condition")
    parser.add_argument("--seed-base", type=int, help="first evaluation seed")
    parser.add_argument("--duration", type=float, help="episode duration (s)")
    parser.add_argument("--no-plots", action="store_true")
    args = parser.parse_args(argv)

    suite = dataclasses.replace(QUICK_SUITE) if args.quick else Suite()
    if args.model == "quarter":
        suite.env_id = QUARTER_CAR_ID
    if args.classes:
        suite.road_classes = tuple(c.strip().upper() for c in args.classes.split(",") if c.strip())
    if args.speeds:
        suite.speeds_kmh = tuple(float(s) for s in args.speeds.split(",") if s.strip())
    if args.bump_speeds is not None:
        suite.bump_speeds_kmh = tuple(float(s) for s in args.bump_speeds.split(",") if s.strip())
    if args.seeds:
        suite.seeds_per_condition = args.seeds
    if args.seed_base is not None:
        suite.seed_base = args.seed_base
    if args.duration:
        suite.episode_duration = args.duration

    names = baselines.NAMES if not args.policies else tuple(p.strip() for p in args.policies.split(",") if p.strip())
    for name in names:
        if name not in baselines.NAMES:
            parser.error(f"unknown policy {name!r}; known: {', '.join(baselines.NAMES)}")
    if "passive" not in names:
        names = ("passive",) + tuple(names)
    policies: dict[str, Any] = {name: name for name in names}
    agent_paths = [] if args.no_agent else (args.agent or ([str(SHIPPED_AGENT)] if SHIPPED_AGENT.exists() else []))
    for path in agent_paths:
        agent = load_agent(path)
        if args.model == "half" and agent.record.get("env_id", HALF_CAR_ID) != suite.env_id:
            parser.error(f"agent {path} was trained on {agent.record.get('env_id')}, not {suite.env_id}")
        policies[f"agent:{agent.name}"] = agent

    start = time.time()
    print(f"benchmark: {len(policies)} policies x {len(suite.conditions())} conditions", file=sys.stderr)
    results = run_suite(policies, suite, progress=lambda m: print(m, file=sys.stderr))
    rows = summarise(results)
    print(format_table(rows, markdown=False))
    files = write_outputs(results, rows, pathlib.Path(args.out), plots=not args.no_plots)
    print(f"\n{time.time() - start:.0f} s; wrote:")
    for path in files:
        print(f"  {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
