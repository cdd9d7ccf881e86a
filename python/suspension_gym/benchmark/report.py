"""The benchmark's report: the summary rows, the tables (terminal and Markdown), the CSV files,
the sections on the bounds and the frontier, and :func:`write_outputs`."""

from __future__ import annotations

import csv
import json
import pathlib
from typing import Any

import numpy as np

from .. import HALF_CAR_ID
from . import bound, robustness, thesis
from . import plots as plotting
from .bounds import bound_timing, frontier_rows, gap_closed
from .clip import CLIP_SECONDS, bump_clip
from .evaluation import bootstrap_interval
from .suite import COMFORT_TERMS, METRICS, Suite


def reported_metrics(rows: list[dict[str, Any]]) -> list[tuple[str, str, str]]:
    """The entries of :data:`METRICS` the rows have (the quarter car has no pitch, only the full
    car rolls)."""
    return [m for m in METRICS if rows and all(m[0] in r for r in rows)]


def summarise(results: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per policy: mean return with its 95 % interval, mean metrics over the ISO
    conditions (bumps are reported by their return only; a suite without ISO conditions gives
    the bumps' metrics), and % changes against passive. Metrics the model does not have (the
    quarter car's pitch) are left out."""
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
        lo, hi = bootstrap_interval(per_condition, rng)
        row: dict[str, Any] = {
            "policy": name,
            "mean_reward": float(returns.mean()),
            "ci_low": lo,
            "ci_high": hi,
            "episodes": len(returns),
        }
        iso = [e for e in mine if e["kind"] == "iso8608"] or mine
        for key, _, _ in METRICS:
            values = [e[key] for e in iso if key in e]
            if len(values) == len(iso):
                row[key] = float(np.mean(values))
        rows.append(row)
    metrics = reported_metrics(rows)
    passive = next((r for r in rows if r["policy"] == "passive"), None)
    for row in rows:
        for key in ["mean_reward"] + [m[0] for m in metrics]:
            if passive is None or passive[key] == 0:
                row[key + "_vs_passive_pct"] = float("nan")
            elif key == "mean_reward":
                # Rewards are penalties: a positive change is a smaller penalty, an improvement.
                row[key + "_vs_passive_pct"] = 100.0 * (row[key] - passive[key]) / abs(passive[key])
            else:
                row[key + "_vs_passive_pct"] = 100.0 * (row[key] - passive[key]) / passive[key]
    if results.get("bounds") and passive is not None:
        gaps = gap_closed(results)
        results["gap_closed"] = gaps
        for row in rows:
            row.update(gaps["suite"][row["policy"]])
    return rows


def format_table(rows: list[dict[str, Any]], markdown: bool = True) -> str:
    """The summary as a Markdown table (or aligned text), with the metrics the rows have."""
    metrics = reported_metrics(rows)
    head = ["policy", "mean reward [95% CI]", "vs passive"]
    for _, title, unit in metrics:
        head += [f"{title} ({unit})", "vs passive"]
    body = []
    for r in rows:
        line = [
            r["policy"],
            f"{r['mean_reward']:.1f} [{r['ci_low']:.1f}, {r['ci_high']:.1f}]",
            f"{r['mean_reward_vs_passive_pct']:+.1f}%",
        ]
        for key, _, _ in metrics:
            line += [f"{r[key]:.4g}", f"{r[key + '_vs_passive_pct']:+.1f}%"]
        body.append(line)
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|"]
        lines += ["| " + " | ".join(b) + " |" for b in body]
        return "\n".join(lines)
    widths = [max(len(x[i]) for x in [head] + body) for i in range(len(head))]
    return "\n".join("  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(x, widths))) for x in [head] + body)


def _duration(seconds: float) -> str:
    return f"{seconds / 60:.1f} min" if seconds >= 120 else f"{seconds:.0f} s"


def _pct(x: float) -> str:
    return f"{100.0 * x:.1f} %" if np.isfinite(x) else "n/a"


def format_gap_table(rows: list[dict[str, Any]], markdown: bool = True) -> str:
    """Gap closed per policy, best first: over the suite (the mean over the conditions, and
    pooled over the episodes) with 95 % intervals, beside the mean reward."""
    head = ["policy", "gap closed, suite mean [95% CI]", "pooled over episodes [95% CI]", "mean reward"]
    ordered = sorted(rows, key=lambda r: -r["gap_closed"] if np.isfinite(r["gap_closed"]) else np.inf)
    body = [
        [
            r["policy"],
            f"{_pct(r['gap_closed'])} [{_pct(r['gap_closed_ci_low'])}, {_pct(r['gap_closed_ci_high'])}]",
            f"{_pct(r['gap_closed_pooled'])} [{_pct(r['gap_closed_pooled_ci_low'])}, {_pct(r['gap_closed_pooled_ci_high'])}]",
            f"{r['mean_reward']:.1f}",
        ]
        for r in ordered
    ]
    return _render(head, body, markdown)


def _render(head: list[str], body: list[list[str]], markdown: bool = True) -> str:
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|"]
        return "\n".join(lines + ["| " + " | ".join(b) + " |" for b in body])
    widths = [max(len(x[i]) for x in [head] + body) for i in range(len(head))]
    return "\n".join("  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(x, widths))) for x in [head] + body)


def _short(condition: str) -> str:
    return condition.replace(" km/h", "").replace("ISO ", "")


def format_condition_gaps(results: dict[str, Any]) -> str:
    """Gap closed (%) per policy (rows) and condition (columns)."""
    per = results["gap_closed"]["per_condition"]
    conditions = list(dict.fromkeys(r["condition"] for r in per))
    head = ["policy"] + [_short(c) for c in conditions]
    value = {(r["policy"], r["condition"]): r["gap_closed"] for r in per}
    body = [[p] + [f"{100 * value[(p, c)]:.0f}" for c in conditions] for p in results["policies"]]
    return _render(head, body)


def bound_rows(results: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per episode of the suite: its bound, the passive car's and the best start's
    returns, the optimiser's work, and the metrics of the bound's actions replayed."""
    rows = []
    for condition, b in results["bounds"].items():
        for k, e in enumerate(b["entries"]):
            row = {
                "condition": condition,
                "seed": e["seed"],
                "bound_return": e["return"],
                "passive_return": e["start_returns"].get("passive", float("nan")),
                "best_start": e["best_start"],
                "best_start_return": e["best_start_return"],
                "source": e["source"],
                "iterations": e["iterations"],
                "evaluations": e["evaluations"],
            }
            for key, _, _ in METRICS + (("liftoff_fraction", "", ""),):
                if key in b["metrics"]:
                    row[key] = float(b["metrics"][key][k])
            rows.append(row)
    return rows


def _write_csv(path: pathlib.Path, rows: list[dict[str, Any]]) -> pathlib.Path:
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)
    return path


def bound_section(results: dict[str, Any]) -> list[str]:
    """The report's text on the bounds: what they are, what they cost, per condition."""
    timing = bound_timing(results)
    b, fr = timing["bounds"], timing.get("frontier") or {}
    text = [
        "## The clairvoyant optimum (the bound)",
        "",
        "For every episode (an environment configuration and a seed: the road is known in advance) the damping "
        "sequence per control step and damper within its range ([c_min, c_max]; the MR damper's voltage) that "
        "maximises the episode's return under exactly the environment's dynamics and reward, found by SciPy's "
        "L-BFGS-B on the exact gradient (the "
        "discrete adjoint of the engine's step, env-core `env/adjoint.rs`), multi-started from the actions of every "
        f"policy of this run; the {bound.N_OPTIMISED_STARTS - 1} best starts and the passive car are optimised "
        f"({bound.LBFGSB_OPTIONS['maxiter']} iterations at most each) and the best result (or start) is kept. It "
        "is the best found upper estimate of what any policy, even one that knows the road, can score: the problem "
        "is non-convex, so it is a local optimum, not a proof of optimality; it is never below any policy of the run "
        "on its episode. The bound's actions replayed open-loop through the environment score its return "
        f"(largest relative difference {max(v['replay_error'] for v in results['bounds'].values()):.1e}).",
        "",
    ]
    if b:
        text += [
            f"Cost: {b['episodes']} episodes, {b['cached']} of them looked up in the cache (`bounds/`); as computed, "
            f"{b['cpu_seconds_median']:.1f} s of one core per episode (median; at most {b['cpu_seconds_max']:.1f} s; "
            f"{_duration(b['cpu_seconds_total'])} of CPU in all), {b['evaluations_median']:.0f} return-and-gradient "
            f"evaluations of {b['gradient_ms_median']:.2f} ms each and {b['iterations_median']:.0f} L-BFGS-B "
            "iterations per episode (medians)"
            + (f"; the frontier {_duration(fr['cpu_seconds_total'])} of CPU for {fr['episodes']} optima" if fr else "")
            + ".",
            "",
        ]
    head = [
        "condition",
        "passive",
        "best policy of the run",
        "bound",
        "bound: Wk heave RMS (m/s^2)",
        "bound: RMS tyre load ratio",
    ]
    body = []
    for condition, bd in results["bounds"].items():
        mine = [e for e in results["episodes"] if e["condition"] == condition]
        means = {p: np.mean([e["return"] for e in mine if e["policy"] == p]) for p in results["policies"]}
        best = max(means, key=means.__getitem__)
        body.append(
            [
                condition,
                f"{means.get('passive', float('nan')):.1f}",
                f"{best} {means[best]:.1f}",
                f"{bd['return'].mean():.1f}",
                f"{np.mean(bd['metrics']['iso_weighted_heave_rms']):.3f}",
                f"{np.mean(bd['metrics']['tyre_load_ratio_rms']):.3f}",
            ]
        )
    text += ["Mean episode reward per condition:", "", _render(head, body), ""]
    return text


def frontier_section(results: dict[str, Any]) -> list[str]:
    """The report's text on the trade-off frontier."""
    rows = frontier_rows(results)
    if not rows:
        return []
    f0 = results["frontier"][0]
    terms = [k.removeprefix("weight_") for k in rows[0] if k.startswith("weight_")]
    head = ["alpha"] + [f"w_{t}" for t in terms] + ["Wk heave RMS (m/s^2)", "RMS tyre load ratio", "mean return"]
    body = [
        [f"{r['alpha']:g}"]
        + [f"{r['weight_' + t]:g}" for t in terms]
        + [f"{r['iso_weighted_heave_rms']:.4f}", f"{r['tyre_load_ratio_rms']:.4f}", f"{r['mean_return']:.1f}"]
        for r in rows
    ]
    comfort = [t for t in terms if t in COMFORT_TERMS]
    comfort_text = " and ".join(comfort)
    return [
        "## The comfort / road-holding frontier",
        "",
        f"The clairvoyant optimum of each of {len(rows)} reward weightings on {f0['condition']} ({len(f0['seeds'])} "
        f"seeds, the suite's): alpha = 0 is comfort only (the {comfort_text} term{'s' if len(comfort) > 1 else ''}), "
        "alpha = 1 road holding only (the tyre term); the comfort terms weigh 2 (1 - alpha) times their defaults and "
        "the tyre term 2 alpha "
        "times its default; the travel term keeps its default weight throughout (the rattle space is a constraint "
        "of the car whatever the weighting), and alpha = 0.5 is the default reward. Each optimum starts from the "
        "classical laws and from the previous weighting's optimum of the same seed. One point per weighting: the "
        "means over the seeds of its ISO Wk heave RMS and RMS dynamic tyre load ratio (`tradeoff.png` draws it "
        "behind every policy's point on the same condition).",
        "",
        _render(head, body),
        "",
    ]


def write_outputs(
    results: dict[str, Any],
    rows: list[dict[str, Any]],
    out: pathlib.Path,
    plots: bool = True,
    clip: bool = True,
    thesis_table: bool = True,
    policies: dict[str, Any] | None = None,
    robustness_result: dict[str, Any] | None = None,
) -> list[pathlib.Path]:
    """Write the report, CSVs, the suite and the plots into `out`; return the files. With
    `plots`, `clip` and the run's `policies` (name -> what :func:`run_suite` evaluated), also the
    bump clip (:func:`bump_clip`); with `robustness_result` (:func:`suspension_gym.benchmark.robustness.run`),
    its section and tables."""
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
    has_bounds = "gap_closed" in results
    if has_bounds:
        files.append(_write_csv(out / "gap_closed.csv", results["gap_closed"]["per_condition"]))
        files.append(_write_csv(out / "bounds.csv", bound_rows(results)))
        if results.get("frontier"):
            files.append(_write_csv(out / "frontier.csv", frontier_rows(results)))
    n_iso = sum(c.kind == "iso8608" for c in suite.conditions())
    scope = "the ISO episodes" if n_iso else "the bump episodes"
    text = [
        f"# Benchmark of semi-active suspension policies: {suite.model_name}",
        "",
        f"Environment `{suite.env_id}`. Suite: {suite.describe()}, at the default physics (100 Hz "
        f"control, 1 ms RK4 substeps); {len(suite.conditions())} conditions, {n_iso} of them ISO 8608.",
        "",
    ]
    if has_bounds:
        text += [
            "## Gap closed",
            "",
            "How much of the possible improvement over the passive car each policy achieves: gap closed = "
            "(R_policy - R_passive) / (R_bound - R_passive), 0 % for the passive car, 100 % for the clairvoyant "
            "optimum of the episode (below). Per condition from the mean returns over its seeds; over the suite the "
            "mean over the conditions (each weighs the same) and, pooled over every episode, the ratio of the summed "
            "differences (rough roads, with the largest rewards, weigh most); 95 % bootstrap intervals resample the "
            "seeds within each condition, paired (the same seeds for the policy, the passive car and the bound).",
            "",
            format_gap_table(rows),
            "",
        ]
    text += [
        "## Reward and metrics",
        "",
        f"Mean reward over all episodes with a bootstrap 95 % interval; metrics are means over {scope}; % against "
        "passive (for the reward, the reduction of the penalty).",
        "",
        format_table(rows),
        "",
    ]
    if has_bounds:
        text += ["## Gap closed per condition (%)", "", format_condition_gaps(results), ""]
        text += bound_section(results)
        text += frontier_section(results)
    if robustness_result is not None:
        text += robustness.section(robustness_result)
        files += robustness.write(robustness_result, out)
    if plots:
        for path in plotting.all_plots(results, rows, out):
            files.append(path)
            text.append(f"![{path.stem}]({path.name})")
        text.append("")
        video = bump_clip(results, rows, policies, out / "bump_clip.mp4") if clip and policies else None
        if video is not None:
            files.append(video)
            episode = f"The first {CLIP_SECONDS:g} s of the {results['trace_condition']} episode"
            text += [f"{episode}: [{video.name}]({video.name}).", ""]
    if thesis_table and suite.env_id == HALF_CAR_ID:
        text += [
            "## The thesis' chapter 6 bump findings reproduced with `simulate()`",
            "",
            "```",
            thesis.format_comparison("half"),
            "",
            thesis.format_comparison("quarter"),
            "```",
            "",
        ]
    (out / "report.md").write_text("\n".join(text))
    files.insert(0, out / "report.md")
    return files
