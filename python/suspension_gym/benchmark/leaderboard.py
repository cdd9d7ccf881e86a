"""The leaderboard of every track, from its recorded report: ``python -m
suspension_gym.benchmark.leaderboard`` writes ``baselines/results/leaderboards.md`` (the docs
include it) and the README's results table (each track's top five)."""

from __future__ import annotations

import argparse
import csv
import pathlib
from collections.abc import Sequence
from typing import Any

import numpy as np

from . import tracks
from .evaluation import bootstrap_interval
from .suite import TUNED_SUFFIX

#: The marks around the README's results table.
README_TABLE_MARKS = ("<!-- results table: python -m suspension_gym.benchmark.leaderboard -->", "<!-- end of results table -->")
#: The generated page of every track's whole leaderboard, relative to the checkout.
LEADERBOARDS_FILE = "baselines/results/leaderboards.md"
#: Rows of each track in the README.
README_TOP = 5


def _read(path: pathlib.Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def ranked(track: tracks.Track, root: pathlib.Path, held_out: bool = False) -> dict[str, Any] | None:
    """:func:`rank` of the track's recorded report under the checkout `root` (``held_out``: of
    its held-out suite); None if it is not recorded."""
    directory = root / (track.recorded_held_out if held_out else track.recorded)
    return rank(directory) if (directory / "summary.csv").is_file() else None


def rank(directory: pathlib.Path) -> dict[str, Any]:
    """The ranked rows of the report in `directory` (its ``summary.csv`` and ``episodes.csv``):
    passive, the laws at their tuned gains, the references and the agents, best mean return
    first, each with its paired difference from the best law (``vs_best``, ``vs_best_ci``: per
    episode, the same roads; 95 % bootstrap over the seeds within each condition); that law
    (``best``), and the clairvoyant bound's mean return from its ``bounds.csv`` (None without)."""
    rows: list[dict[str, Any]] = [
        dict(r)
        for r in _read(directory / "summary.csv")
        if r["policy"] == "passive"
        or r["policy"].endswith(TUNED_SUFFIX)
        or r["policy"].startswith("agent:")
        or r["policy"] == "preview_mpc"
    ]
    rows.sort(key=lambda r: -float(r["mean_reward"]))
    laws = [r["policy"] for r in rows if not r["policy"].startswith("agent:") and r["policy"] != "preview_mpc"]
    best = laws[0]
    per_condition: dict[str, dict[str, dict[str, float]]] = {}
    for e in _read(directory / "episodes.csv"):
        per_condition.setdefault(e["policy"], {}).setdefault(e["condition"], {})[e["seed"]] = float(e["return"])
    reference = per_condition[best]
    for row in rows:
        # Each row's own resamples: its interval does not depend on which other rows there are.
        rng = np.random.default_rng(0)
        mine = per_condition[row["policy"]]
        differences = [np.array([mine[c][s] - reference[c][s] for s in reference[c]]) for c in reference]
        row["vs_best"] = float(np.mean(np.concatenate(differences)))
        row["vs_best_ci"] = bootstrap_interval(differences, rng) if row["policy"] != best else (0.0, 0.0)
    bound = None
    if rows[0].get("gap_closed") and (directory / "bounds.csv").is_file():
        values = [float(r["bound_return"]) for r in _read(directory / "bounds.csv")]
        bound = sum(values) / len(values)
    return {"rows": rows, "bound": bound, "best": best}


def _gap(row: dict[str, Any], with_interval: bool) -> str:
    if not row.get("gap_closed"):
        return "n/a"
    value = f"{100 * float(row['gap_closed']):.1f} %"
    if with_interval and row.get("gap_closed_ci_low"):
        value += f" [{100 * float(row['gap_closed_ci_low']):.1f}, {100 * float(row['gap_closed_ci_high']):.1f}]"
    return value


def _line(cells: Sequence[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _return(row: dict[str, Any]) -> str:
    return f"{float(row['mean_reward']):.1f} [{float(row['ci_low']):.1f}, {float(row['ci_high']):.1f}]"


def readme_table(root: pathlib.Path) -> str:
    """Each recorded track's top :data:`README_TOP`, passive and the bound."""
    lines = [_line(["track", "#", "policy", "mean reward [95 % CI]", "gap closed"]), "|---|---:|---|---|---:|"]
    for name in tracks.NAMES:
        board = ranked(tracks.get(name), root)
        if board is None:
            continue
        rows = board["rows"]
        for k, row in enumerate(rows[:README_TOP]):
            lines.append(_line([name, str(k + 1), f"`{row['policy']}`", _return(row), _gap(row, False)]))
        passive = next(r for r in rows if r["policy"] == "passive")
        if rows.index(passive) >= README_TOP:
            lines.append(_line([name, str(rows.index(passive) + 1), "`passive`", _return(passive), _gap(passive, False)]))
        bound = "n/a" if board["bound"] is None else f"{board['bound']:.1f}"
        lines.append(_line([name, "", "clairvoyant bound", bound, "100 %" if board["bound"] is not None else "n/a"]))
    return "\n".join(lines)


def _versus(row: dict[str, Any], best: str) -> str:
    if row["policy"] == best:
        return "(the best law)"
    low, high = row["vs_best_ci"]
    return f"{row['vs_best']:+.1f} [{low:+.1f}, {high:+.1f}]"


def table(board: dict[str, Any]) -> list[str]:
    """The Markdown lines of a :func:`rank` board."""
    out = [
        _line(["#", "policy", "mean reward [95 % CI]", f"vs `{board['best']}` [95 % CI]", "gap closed [95 % CI]"]),
        "|---:|---|---|---|---|",
    ]
    for k, row in enumerate(board["rows"]):
        out.append(_line([str(k + 1), f"`{row['policy']}`", _return(row), _versus(row, board["best"]), _gap(row, True)]))
    return out


def leaderboards(root: pathlib.Path) -> str:
    """The page of every track's whole leaderboard."""
    out = [
        "<!-- generated by python -m suspension_gym.benchmark.leaderboard from the recorded reports -->",
        "",
        "Per track: passive, every law at its tuned gains, the references and the agents, best first; "
        "the mean episode reward with its 95 % bootstrap interval, the paired difference from the best "
        "law on the same episodes (95 % bootstrap over the seeds within each condition) and the gap "
        "closed to the clairvoyant bound.",
        "",
    ]
    for name in tracks.NAMES:
        track = tracks.get(name)
        board = ranked(track, root)
        out += [f"### {name}", "", f"{track.description[0].upper()}{track.description[1:]}.", ""]
        if board is None:
            out += [f"Not recorded yet (`python -m suspension_gym.benchmark --track {name} --out {track.recorded}`).", ""]
            continue
        if board["bound"] is None:
            bound = "No clairvoyant bound recorded."
        else:
            bound = f"The clairvoyant bound's mean return: {board['bound']:.1f}."
        out += [f"{track.suite.describe()}. {bound} Recorded in `{track.recorded}/report.md`.", ""]
        out += table(board) + [""]
        held_out = ranked(track, root, held_out=True)
        if held_out is not None:
            out += [
                f"The held-out suite ({track.held_out.describe()}), recorded in `{track.recorded_held_out}/report.md`:",
                "",
                *table(held_out),
                "",
            ]
    return "\n".join(out)


def write(root: pathlib.Path, readme: pathlib.Path) -> list[pathlib.Path]:
    """Write the leaderboards page and the README's table under `root` (the checkout)."""
    page = root / LEADERBOARDS_FILE
    page.write_text(leaderboards(root))
    text = readme.read_text()
    start, end = README_TABLE_MARKS
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    readme.write_text(f"{head}{start}\n{readme_table(root)}\n{end}{tail}")
    return [page, readme]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m suspension_gym.benchmark.leaderboard", description=__doc__)
    parser.add_argument("--root", type=pathlib.Path, default=pathlib.Path("."), help="the source checkout")
    args = parser.parse_args(argv)
    for path in write(args.root, args.root / "README.md"):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
