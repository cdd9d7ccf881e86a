"""What road preview is worth: ``preview_mpc`` and ``clipped_preview_lqr`` against the preview
time, with and without noise, as gap closed. Reference: docs/benchmark.md, "Road preview"."""

from __future__ import annotations

import argparse
import concurrent.futures
import csv
import dataclasses
import pathlib
import re
import sys
import time
from typing import Any

import gymnasium as gym
import numpy as np

from .. import extras
from ..policies import agents, baselines
from . import plots, preview_mpc
from .bound import clairvoyant_bound
from .evaluation import evaluate
from .suite import TUNED_SUFFIX, Suite

#: Preview times (s) ahead of the front axle, as distance at each condition's speed.
PREVIEW_SECONDS = (0.0, 0.1, 0.25, 0.5, 1.0)
#: Standard deviation of each preview sample's noise (m): a camera's estimate, about 5 mm.
REALISTIC_NOISE = 0.005
#: The study's suite: classes B-D at 60 and 100 km/h, 3 seeds, and the bump.
SUITE = Suite(road_classes=("B", "C", "D"), speeds_kmh=(60.0, 100.0), bump_speeds_kmh=(60.0, 100.0), seeds_per_condition=3)
QUICK_SUITE = Suite(road_classes=("C",), speeds_kmh=(60.0,), bump_speeds_kmh=(), seeds_per_condition=1, episode_duration=1.0)
#: The references drawn as horizontal lines (no preview).
REFERENCES = ("clipped_lqr", "clipped_lqr" + TUNED_SUFFIX, "clipped_lqg" + TUNED_SUFFIX)


def _with_preview(kwargs: dict[str, Any], seconds: float, noise: float) -> dict[str, Any]:
    if seconds <= 0:
        return dict(kwargs)
    out = {**kwargs, "preview_distance": seconds * kwargs["speed_kmh"] / 3.6}
    if noise > 0:
        out["preview_noise"] = noise
    return out


#: The zero-preview MPC that forgets the road between the axles (a rear wheel's road held at its
#: height now): what the front wheel's memory is worth to the rear.
NO_MEMORY = "preview_mpc:no_wheelbase_memory"


def _mpc(job: tuple[str, dict[str, Any], tuple[int, ...], bool]) -> dict[str, Any]:
    env_id, kwargs, seeds, memory = job
    return preview_mpc.evaluate_mpc(env_id, kwargs, seeds, wheelbase_memory=memory)


def run(suite: Suite, previews: tuple[float, ...], noises: tuple[float, ...], workers: int = 2) -> list[dict[str, Any]]:
    """One row per policy, preview time, noise and episode: ``condition``, ``seed``, ``policy``,
    ``preview_s``, ``noise_m``, ``return``, ``passive``, ``bound``, ``gap_closed``, ``seconds``."""
    rows: list[dict[str, Any]] = []
    env_id = suite.env_id
    conditions = suite.conditions()
    bounds = {c.name: clairvoyant_bound(env_id, c.env_kwargs, c.seeds)["return"] for c in conditions}
    passive = {c.name: evaluate("passive", env_id, c.env_kwargs, c.seeds)["return"] for c in conditions}
    shipped = (
        {path.name: agents.load_agent(path) for path in agents.find_shipped_agents()}
        if not extras.missing("stable_baselines3")
        else {}
    )

    def add(
        condition: Any, policy: str, seconds: float, noise: float, returns: np.ndarray, cost: np.ndarray | None = None
    ) -> None:
        for k, seed in enumerate(condition.seeds):
            span = bounds[condition.name][k] - passive[condition.name][k]
            rows.append(
                {
                    "condition": condition.name,
                    "seed": seed,
                    "policy": policy,
                    "preview_s": seconds,
                    "noise_m": noise,
                    "return": float(returns[k]),
                    "passive": float(passive[condition.name][k]),
                    "bound": float(bounds[condition.name][k]),
                    "gap_closed": float((returns[k] - passive[condition.name][k]) / span) if span > 0 else float("nan"),
                    "seconds": float(cost[k]) if cost is not None else float("nan"),
                }
            )

    for condition in conditions:
        for name in REFERENCES:
            add(condition, name, 0.0, 0.0, evaluate(name, env_id, condition.env_kwargs, condition.seeds)["return"])
        for name, agent in shipped.items():
            add(condition, name, 0.0, 0.0, evaluate(agent, env_id, condition.env_kwargs, condition.seeds)["return"])
    jobs = []
    for condition in conditions:
        for noise in noises:
            for seconds in previews:
                if seconds == 0 and noise > 0:
                    continue
                kwargs = _with_preview(condition.env_kwargs, seconds, noise)
                law = "clipped_preview_lqr" if seconds > 0 else "clipped_lqr"
                env = gym.make(env_id, disable_env_checker=True, **{**kwargs, "observation_mode": "full"})
                returns = evaluate(baselines.make(law, env), env_id, {**kwargs, "observation_mode": "full"}, condition.seeds)[
                    "return"
                ]
                add(condition, "clipped_preview_lqr", seconds, noise, returns)
                jobs.append((condition, seconds, noise, (env_id, kwargs, condition.seeds, True)))
        jobs.append((condition, 0.0, 0.0, (env_id, dict(condition.env_kwargs), condition.seeds, False)))
    with concurrent.futures.ProcessPoolExecutor(max_workers=workers) as pool:
        results = list(pool.map(_mpc, [job for *_, job in jobs]))
    for (condition, seconds, noise, job), result in zip(jobs, results):
        add(condition, "preview_mpc" if job[-1] else NO_MEMORY, seconds, noise, result["return"], result["seconds"])
    return rows


def table(rows: list[dict[str, Any]]) -> str:
    """Gap closed (mean over the episodes) per policy, preview time and noise, as Markdown."""
    keys = sorted({(r["policy"], r["noise_m"]) for r in rows if r["policy"] in ("preview_mpc", "clipped_preview_lqr")})
    previews = sorted({r["preview_s"] for r in rows})
    lines = [
        "| policy | preview noise | " + " | ".join(f"{p:g} s" for p in previews) + " |",
        "|---|---:|" + "---:|" * len(previews),
    ]
    for policy, noise in keys:
        cells = []
        for p in previews:
            values = [r["gap_closed"] for r in rows if (r["policy"], r["noise_m"], r["preview_s"]) == (policy, noise, p)]
            if not values and noise > 0 and p == 0:
                values = [r["gap_closed"] for r in rows if (r["policy"], r["noise_m"], r["preview_s"]) == (policy, 0.0, 0.0)]
            cells.append(f"{100 * np.mean(values):.1f} %" if values else "")
        lines.append(f"| {policy} | {noise * 1000:g} mm | " + " | ".join(cells) + " |")
    references = sorted({r["policy"] for r in rows} - {"preview_mpc", "clipped_preview_lqr"})
    lines += ["", "| reference (no preview) | gap closed |", "|---|---:|"]
    for name in references:
        lines.append(f"| {name} | {100 * np.mean([r['gap_closed'] for r in rows if r['policy'] == name]):.1f} % |")
    return "\n".join(lines)


def plot(rows: list[dict[str, Any]], path: pathlib.Path) -> None:
    """``preview.png``: gap closed against preview time, the references as horizontal lines."""
    plt = plots.pyplot()
    fig, ax = plt.subplots(figsize=(9.5, 4.8))
    previews = sorted({r["preview_s"] for r in rows})
    for policy, style in (("preview_mpc", "-o"), ("clipped_preview_lqr", "-s")):
        for noise in sorted({r["noise_m"] for r in rows if r["policy"] == policy}):
            ys = []
            for p in previews:
                n = 0.0 if p == 0 else noise
                ys.append(
                    100
                    * np.mean([r["gap_closed"] for r in rows if (r["policy"], r["noise_m"], r["preview_s"]) == (policy, n, p)])
                )
            ax.plot(previews, ys, style, label=f"{policy}, noise {noise * 1000:g} mm")
    references = {
        name: 100 * np.mean([r["gap_closed"] for r in rows if r["policy"] == name])
        for name in {r["policy"] for r in rows} - {"preview_mpc", "clipped_preview_lqr"}
    }
    # The references' labels right of the axes, at least 3 points of gap apart.
    placed: list[float] = []
    for name, value in sorted(references.items(), key=lambda item: item[1]):
        ax.axhline(value, ls=":", lw=1, color="grey")
        y = max([value, *(p + 3.0 for p in placed[-1:])])
        placed.append(y)
        ax.annotate(f"{name} ({value:.1f} %)", (1.01, y), xycoords=("axes fraction", "data"), fontsize=7, va="center")
    ax.set_xlabel("preview time ahead of the front axle (s)")
    ax.set_ylabel("gap closed, mean over episodes (%)")
    ax.set_title("What road preview is worth (half car)")
    ax.axhline(100, color="black", lw=0.8)
    ax.legend(fontsize=8, loc="center right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


#: The report's sentence on the study's wall time (kept when the report is made again).
TOOK = " The whole study took {:.1f} min on 2 cores."


def report(rows: list[dict[str, Any]], suite: Suite, minutes: float | None, plotted: bool) -> str:
    """``preview.md``: the table, the MPC's cost and the study's."""
    mpc_seconds = [r["seconds"] for r in rows if r["policy"].startswith("preview_mpc")]
    took = TOOK.format(minutes) if minutes is not None else ""
    parts = {
        "All episodes": rows,
        "The ISO 8608 roads alone": [r for r in rows if r["condition"].startswith("ISO")],
        "The bump alone": [r for r in rows if r["condition"].startswith("bump")],
    }
    sections = "".join(f"{title}:\n\n{table(part)}\n\n" for title, part in parts.items() if part)
    figure = "![Gap closed against preview time](preview.png)\n\n" if plotted else ""
    return (
        f"# What road preview is worth\n\nSuite: {suite.describe()}. Gap closed = (R - R_passive) / (R_bound - R_passive) "
        "per episode, mean over the episodes; the preview as time ahead of the front axle at each condition's speed; "
        f"noise: standard deviation of each preview sample ({REALISTIC_NOISE * 1000:g} mm: a camera's estimate). "
        "`clipped_preview_lqr` at the thesis' weights; `preview_mpc` plans the preview time and at least 1 s "
        f"(`{NO_MEMORY}`: without preview and forgetting the road between the axles). "
        "Made by `python -m suspension_gym.benchmark.preview_value`.\n\n"
        f"{figure}{sections}preview_mpc costs {np.median(mpc_seconds):.1f} s of one core per episode (median; at most "
        f"{np.max(mpc_seconds):.1f} s) for {suite.episode_duration:g} s of driving.{took}\n"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m suspension_gym.benchmark.preview_value", description=__doc__)
    parser.add_argument(
        "--out", type=pathlib.Path, default=pathlib.Path("results/preview"), help="directory for preview.md, .csv, .png"
    )
    parser.add_argument("--quick", action="store_true", help="class C at 60 km/h, one 1 s episode, previews 0 and 0.25 s")
    parser.add_argument("--workers", type=int, default=2, help="processes running the MPC")
    parser.add_argument(
        "--report-only",
        action="store_true",
        help="rewrite preview.md and preview.png from OUT/preview.csv (and the time it took)",
    )
    args = parser.parse_args(argv)
    suite = dataclasses.replace(QUICK_SUITE if args.quick else SUITE)
    minutes = None
    if args.report_only:
        previous = (args.out / "preview.md").read_text() if (args.out / "preview.md").exists() else ""
        found = re.search(r"The whole study took ([0-9.]+) min", previous)
        minutes = float(found.group(1)) if found else None
        with open(args.out / "preview.csv", newline="") as f:
            rows: list[dict[str, Any]] = [
                {k: (v if k in ("condition", "policy") else int(v) if k == "seed" else float(v)) for k, v in r.items()}
                for r in csv.DictReader(f)
            ]
    else:
        started = time.time()
        previews = (0.0, 0.25) if args.quick else PREVIEW_SECONDS
        rows = run(suite, previews, (0.0, REALISTIC_NOISE), workers=args.workers)
        minutes = (time.time() - started) / 60
        args.out.mkdir(parents=True, exist_ok=True)
        with open(args.out / "preview.csv", "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    plotted = not extras.missing("matplotlib")
    if plotted:
        plot(rows, args.out / "preview.png")
    text = report(rows, suite, minutes, plotted)
    (args.out / "preview.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
