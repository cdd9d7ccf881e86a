"""Learning curves of training runs: each run's validation returns against env-steps and against
wall time, with the classical laws on the same validation episodes as horizontal lines.
``python -m suspension_gym.training.curves RUN [RUN ...] --out DIR`` writes
``learning_curves.csv``, ``learning_curves.png`` and ``learning_budgets.csv`` / ``.md`` (when
each run first passed each law). Reference: docs/training.md, "Learning from
scratch". The plot requires the ``benchmark`` extra (matplotlib)."""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import pathlib
import re
from collections.abc import Sequence
from typing import Any

from .. import extras
from ..benchmark import plots
from ..benchmark.evaluation import evaluate
from .train import validation_seeds

#: The laws drawn as horizontal lines, on each run's own validation episodes.
LAWS = ("passive", "passive:tuned", "skyhook_on_off:tuned", "clipped_lqr:tuned", "clipped_lqg:tuned")


@dataclasses.dataclass(frozen=True)
class Run:
    """A training run's validation results, read from its ``training_record.json``."""

    label: str
    env_id: str
    env_kwargs: dict[str, Any]
    eval_seeds: tuple[int, ...]
    #: (env-steps, wall time in s, mean validation return) of each evaluation during training.
    points: tuple[tuple[int, float, float], ...]


def read_run(directory: pathlib.Path, label: str | None = None) -> Run:
    """The run in `directory` (a training CLI's ``--out``, or its ``training_record.json``),
    labelled `label` or its directory's name. Raises ValueError naming the run when its record is
    missing, unreadable or holds no evaluation with a wall time (runs before the evaluations
    recorded one)."""
    path = directory if directory.suffix == ".json" else directory / "training_record.json"
    try:
        record = json.loads(path.read_text())
        evaluations = record.get("evaluations") or []
        points = tuple(
            (int(e["timesteps"]), float(e["wall_time_s"]), float(e["mean_return"])) for e in evaluations if "wall_time_s" in e
        )
        episodes = int(record["arguments"]["eval_episodes"])
        env_id, env_kwargs = record["env_id"], dict(record["env_kwargs"])
    except (OSError, ValueError, KeyError, TypeError) as error:
        reason = f"{type(error).__name__}: {error}"
        raise ValueError(f"invalid run {str(directory)!r}: no readable training record ({reason})") from None
    if not points:
        raise ValueError(f"invalid run {str(directory)!r}: its training record has no evaluation with a wall time")
    return Run(
        label=label or (directory.parent.name if directory.suffix == ".json" else directory.name),
        env_id=env_id,
        env_kwargs=env_kwargs,
        eval_seeds=tuple(validation_seeds(episodes)),
        points=points,
    )


def law_returns(runs: Sequence[Run], laws: Sequence[str] = LAWS) -> dict[str, float]:
    """Mean return of each law on the runs' validation episodes, which must be the same for
    every run (the same env, keywords but the agent's observation and action forms, and seeds)."""

    def episodes(run: Run) -> tuple[Any, ...]:
        return run.env_id, run.eval_seeds, law_env_kwargs(run)

    first = runs[0]
    for run in runs[1:]:
        if episodes(run) != episodes(first):
            raise ValueError(f"invalid runs: {run.label!r} validates on other episodes than {first.label!r}")
    kwargs = law_env_kwargs(first)
    return {law: float(evaluate(law, first.env_id, kwargs, list(first.eval_seeds))["return"].mean()) for law in laws}


#: A run's keywords that shape only its agent's observation and actions: the laws read and act in
#: their own forms, so these do not change the laws' returns.
AGENT_FORM_KEYWORDS = ("observation_mode", "action_mode", "force_scale")


def law_env_kwargs(run: Run) -> dict[str, Any]:
    """The run's environment keywords without :data:`AGENT_FORM_KEYWORDS`: those of the episodes."""
    return {k: v for k, v in run.env_kwargs.items() if k not in AGENT_FORM_KEYWORDS}


def write_csv(path: pathlib.Path, runs: Sequence[Run], laws: dict[str, float]) -> None:
    """One row per evaluation of each run, then one per law (no steps, no wall time)."""
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["run", "timesteps", "wall_time_s", "mean_return"])
        for run in runs:
            for steps, wall, value in run.points:
                writer.writerow([run.label, steps, f"{wall:.1f}", f"{value:.2f}"])
        for law, value in laws.items():
            writer.writerow([law, "", "", f"{value:.2f}"])


def budgets(runs: Sequence[Run], laws: dict[str, float]) -> list[dict[str, Any]]:
    """Per run and law, the first evaluation whose validation return is above the law's (None
    where no evaluation is): ``{"run", "law", "law_return", "timesteps", "wall_time_s",
    "mean_return"}``."""
    rows = []
    for run in runs:
        for law, value in laws.items():
            first = next((p for p in run.points if p[2] > value), None)
            steps, wall, mean = first if first is not None else (None, None, None)
            rows.append(
                {"run": run.label, "law": law, "law_return": value, "timesteps": steps, "wall_time_s": wall, "mean_return": mean}
            )
    return rows


def write_budgets(path: pathlib.Path, rows: Sequence[dict[str, Any]]) -> None:
    """:func:`budgets` as a CSV, empty cells where a run never passed the law."""
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["run", "law", "law_return", "first_passed_at_timesteps", "wall_time_s", "mean_return"])
        for row in rows:
            passed = row["timesteps"] is not None
            writer.writerow(
                [
                    row["run"],
                    row["law"],
                    f"{row['law_return']:.2f}",
                    row["timesteps"] if passed else "",
                    f"{row['wall_time_s']:.1f}" if passed else "",
                    f"{row['mean_return']:.2f}" if passed else "",
                ]
            )


def budgets_markdown(runs: Sequence[Run], laws: dict[str, float], rows: Sequence[dict[str, Any]]) -> str:
    """:func:`budgets` as a Markdown table, one row per run: where it first passed each law
    (env-steps and wall time), and its last evaluation."""

    def cell(steps: int, wall: float) -> str:
        return f"{steps / 1e6:.3g} M, {wall:.0f} s"

    header = ["run", *(f"{law} ({value:.1f})" for law, value in laws.items()), "last evaluation"]
    lines = ["| " + " | ".join(header) + " |", "|---|" + "---:|" * (len(header) - 1)]
    for run in runs:
        passed = {row["law"]: row for row in rows if row["run"] == run.label}
        cells = [
            "not passed" if passed[law]["timesteps"] is None else cell(passed[law]["timesteps"], passed[law]["wall_time_s"])
            for law in laws
        ]
        steps, wall, value = run.points[-1]
        lines.append("| " + " | ".join([run.label, *cells, f"{cell(steps, wall)}: {value:.1f}"]) + " |")
    return "\n".join(lines) + "\n"


def plot(path: pathlib.Path, runs: Sequence[Run], laws: dict[str, float]) -> None:
    """Two panels, validation return against env-steps and against wall time, the laws as
    horizontal lines."""
    plt = plots.pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 5), sharey=True)
    # The runs in tab10's colours, one per recipe (the label without its "_seed<k>"), a line style
    # per seed of it; the laws in shades of grey, darker for the better laws.
    greys = plt.get_cmap("Greys")
    shades = {law: greys(0.35 + 0.6 * k / max(1, len(laws) - 1)) for k, law in enumerate(sorted(laws, key=laws.__getitem__))}
    recipe_of_run = [re.sub(r"_seed\d+$", "", run.label) for run in runs]
    recipes = list(dict.fromkeys(recipe_of_run))
    styles, seen = [], {recipe: 0 for recipe in recipes}
    for recipe in recipe_of_run:
        styles.append({"color": f"C{recipes.index(recipe) % 10}", "linestyle": ("-", "--", ":", "-.")[seen[recipe] % 4]})
        seen[recipe] += 1
    for axis, index, xlabel in ((axes[0], 0, "env-steps"), (axes[1], 1, "wall time (s)")):
        for run, style in zip(runs, styles):
            axis.plot([p[index] for p in run.points], [p[2] for p in run.points], marker=".", label=run.label, **style)
        for law, value in laws.items():
            axis.axhline(value, color=shades[law], linestyle="--", linewidth=1.2, label=law)
        # Logarithmic: the algorithms' budgets differ a hundredfold (CMA-ES's 340 M env-steps, PPO's 4 M).
        axis.set_xscale("log")
        axis.set_xlabel(f"{xlabel}, log scale")
        axis.grid(alpha=0.3, which="both")
    axes[0].set_ylabel(f"mean return, {len(runs[0].eval_seeds)} validation episodes")
    # Down to the lowest law (the passive car), not to the first evaluations far below it, unless
    # a run has no evaluation above that law.
    values = list(laws.values()) + [p[2] for run in runs for p in run.points]
    top, bottom = max(values), min(values)
    if laws and all(max(p[2] for p in run.points) > min(laws.values()) for run in runs):
        bottom = min(laws.values())
    margin = 0.05 * (top - bottom) or 1.0
    axes[0].set_ylim(bottom - margin, top + margin)
    axes[1].legend(fontsize=7, loc="lower right", ncol=2)
    fig.suptitle("Learning curves: validation return during training, the tuned laws as lines")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m suspension_gym.training.curves",
        description="Learning curves of training runs against the classical laws on their validation episodes.",
    )
    parser.add_argument("runs", nargs="+", type=pathlib.Path, help="training run directories (the training CLI's --out)")
    parser.add_argument("--labels", help="comma-separated labels of the runs (default: the directories' names)")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("."), help="directory for the CSVs and the PNG")
    parser.add_argument("--no-plot", action="store_true", help="the CSVs only")
    args = parser.parse_args(argv)
    labels = args.labels.split(",") if args.labels else [None] * len(args.runs)
    if len(labels) != len(args.runs):
        parser.error(f"argument --labels: {len(labels)} labels for {len(args.runs)} runs")
    if not args.no_plot:
        try:
            extras.require("the plot", "matplotlib")
        except extras.MissingExtraError as error:
            parser.error(f"{error} (or --no-plot)")
    try:
        runs = [read_run(directory, label) for directory, label in zip(args.runs, labels)]
    except ValueError as error:
        parser.error(f"argument runs: {error}")
    names = [run.label for run in runs]
    clashes = sorted({n for n in names if names.count(n) > 1} | (set(names) & set(LAWS)))
    if clashes:
        parser.error(f"argument --labels: each run needs its own label, not a law's; repeated or taken: {', '.join(clashes)}")
    try:
        laws = law_returns(runs)
    except ValueError as error:
        parser.error(f"argument runs: {error}")
    args.out.mkdir(parents=True, exist_ok=True)
    write_csv(args.out / "learning_curves.csv", runs, laws)
    passes = budgets(runs, laws)
    write_budgets(args.out / "learning_budgets.csv", passes)
    (args.out / "learning_budgets.md").write_text(budgets_markdown(runs, laws, passes))
    if not args.no_plot:
        plot(args.out / "learning_curves.png", runs, laws)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
