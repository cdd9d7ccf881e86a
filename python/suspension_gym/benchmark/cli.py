"""The benchmark: every classical law and any trained agents over a declared suite, against the
clairvoyant optimum of every episode; the report, its tables and plots go to ``--out``.
Reference: docs/benchmark.md, "The suite and the report"."""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys
import time
from typing import Any

import gymnasium as gym
import numpy as np

from .. import ENV_IDS, data, extras
from ..policies import baselines
from ..policies.agents import SHIPPED_AGENTS, AgentPolicy, find_shipped_agents, load_agent
from . import leaderboard, robustness, tracks
from .bounds import compute_bounds, shipped_bounds_dirs
from .evaluation import run_suite
from .preview_mpc import PreviewMpcReference
from .report import format_gap_table, format_table, summarise, write_outputs
from .suite import HELD_OUT_SEED_BASE, HELD_OUT_SUITE, QUICK_SUITE, TUNED_SUFFIX, Suite


def _float_list(text: str) -> tuple[float, ...]:
    """Comma-separated numbers, e.g. ``40,60,80``; empty for an empty string."""
    try:
        return tuple(float(s) for s in text.split(",") if s.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers (km/h), got {text!r}") from None


def _class_list(text: str) -> tuple[str, ...]:
    """Comma-separated ISO 8608 road classes, e.g. ``A,B,C`` (checked by the environment)."""
    return tuple(c.strip().upper() for c in text.split(",") if c.strip())


def positive_int(text: str) -> int:
    """argparse type: a whole number >= 1 (the training CLI takes it too)."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return value


def _number(text: str, allowed: str, ok: Any) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (np.isfinite(value) and ok(value)):
        raise argparse.ArgumentTypeError(f"expected a finite number {allowed}, got {text!r}")
    return value


def _positive_float(text: str) -> float:
    return _number(text, "> 0", lambda v: v > 0)


def _non_negative_float(text: str) -> float:
    return _number(text, ">= 0", lambda v: v >= 0)


class HelpFormatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """The module docstring as it is written, and every option's default (options whose default
    is None say in their help what they default to); the training CLI's too."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if action.default is None:
            return action.help
        return super()._get_help_string(action)


def build_parser() -> argparse.ArgumentParser:
    full, quick = Suite(), QUICK_SUITE
    parser = argparse.ArgumentParser(prog="suspension-gym-benchmark", description=__doc__, formatter_class=HelpFormatter)
    parser.add_argument("--out", default="results", help="directory for the report files")
    parser.add_argument(
        "--track",
        choices=tracks.NAMES,
        default=None,
        help="a benchmark track: its model, environment, suites, fair baselines and shipped agents "
        "(default: the ideal half car, or the --model's default environment)",
    )
    parser.add_argument("--quick", action="store_true", help="reduced suite (class C 60 km/h, bump 60 km/h, 2 s)")
    parser.add_argument(
        "--held-out",
        action="store_true",
        help="the held-out suite: classes A-D at 30, 50, 70, 90, 110 km/h and bumps at 50, 70, 90 km/h, "
        f"3 seeds each from {HELD_OUT_SEED_BASE} (seeds nothing else uses, speeds off the suite's grid)",
    )
    parser.add_argument(
        "--agent",
        action="append",
        default=None,
        metavar="PATH",
        help=f"trained agent to include (repeatable; default: the repository's {', '.join(map(str, SHIPPED_AGENTS))} "
        "that are there and fit the model)",
    )
    parser.add_argument("--no-agent", action="store_true", help="classical laws only")
    parser.add_argument(
        "--gains",
        choices=("thesis", "tuned", "both"),
        default=None,
        help="the classical laws at the thesis' gains, at the gains tuned for the reward "
        f"(python -m suspension_gym.tune; named law{TUNED_SUFFIX}), or both; passive (the "
        "reference of every comparison) is always in (default: both, or a --track's baselines)",
    )
    parser.add_argument("--policies", help="comma-separated baseline laws (default: all)")
    parser.add_argument("--model", choices=tuple(ENV_IDS), default=None, help="vehicle model (default: half, or the track's)")

    def default(field: str) -> str:
        values = [getattr(full, field), getattr(quick, field)]
        values = [
            ",".join(f"{v:g}" if isinstance(v, float) else str(v) for v in x)
            if isinstance(x, tuple)
            else f"{x:g}"
            if isinstance(x, float)
            else str(x)
            for x in values
        ]
        return f"(default: {values[0]}; --quick: {values[1]})"

    parser.add_argument("--classes", type=_class_list, help=f"ISO 8608 road classes, e.g. A,B {default('road_classes')}")
    parser.add_argument("--speeds", type=_float_list, help=f"speeds in km/h, e.g. 40,60 {default('speeds_kmh')}")
    parser.add_argument(
        "--bump-speeds", type=_float_list, help=f"bump speeds in km/h, empty for none {default('bump_speeds_kmh')}"
    )
    parser.add_argument("--seeds", type=positive_int, help=f"seeds per ISO condition {default('seeds_per_condition')}")
    parser.add_argument("--seed-base", type=int, help=f"first evaluation seed {default('seed_base')}")
    parser.add_argument("--duration", type=_positive_float, help=f"episode duration (s) {default('episode_duration')}")
    parser.add_argument(
        "--preview-distance",
        type=_non_negative_float,
        default=0.0,
        help="road preview ahead of the front axle (m) in every condition; the preview laws run with it",
    )
    parser.add_argument("--preview-noise", type=_non_negative_float, help="standard deviation of each preview sample's noise (m)")
    parser.add_argument(
        "--no-preview-mpc",
        action="store_true",
        help="with a preview, leave out preview_mpc (the receding-horizon reference: about 0.75 s of CPU per s of driving)",
    )
    parser.add_argument("--no-plots", action="store_true", help="tables only")
    parser.add_argument(
        "--no-robustness",
        action="store_true",
        help="no robustness section (else passive, each law at its tuned gains and every agent again with sensor "
        "noise, a measurement delay, a damper lag, an asymmetric and an MR damper)",
    )
    parser.add_argument(
        "--no-bound",
        action="store_true",
        help="no clairvoyant bounds, gap-closed tables or frontier (else cached under OUT/bounds and "
        "looked up in the recorded ones, the package data's, first)",
    )
    parser.add_argument(
        "--evaluations-cache",
        type=pathlib.Path,
        default=None,
        help="where finished evaluations are kept, so that a run killed midway and started again reruns only "
        "the rest (default OUT/evaluations; keyed by the code, the policy, the conditions and the seeds)",
    )
    parser.add_argument(
        "--bounds-cache",
        type=pathlib.Path,
        default=None,
        help="where to cache the bounds (default OUT/bounds; the recorded reports are made with "
        "python/suspension_gym/data/bounds, the shipped ones)",
    )
    return parser


def _check_fits(agent: AgentPolicy, suite: Suite, track: tracks.Track | None = None) -> None:
    """ValueError unless `agent` acts in the suite's environment, its keywords (a preview adds
    observations) included, and observes what the track allows."""
    kwargs = agent.env_kwargs_for(suite.env_id)
    mode = kwargs.get("observation_mode", "sensors")
    if track is not None and track.observation_modes is not None and mode not in track.observation_modes:
        raise ValueError(
            f"the {track.name} track observes {' or '.join(track.observation_modes)} only; agent {agent.name!r} observes {mode!r}"
        )
    if suite.env_kwargs:
        env: Any = gym.make(suite.env_id, disable_env_checker=True, **{**suite.env_kwargs, **kwargs})
        size = env.observation_space.shape[0]
        env.close()
        if size != agent.observation_dim:
            extra = ", ".join(f"{k}={v!r}" for k, v in suite.env_kwargs.items())
            raise ValueError(
                f"agent {agent.name!r} takes {agent.observation_dim} observations, but with {extra} the env gives {size}"
            )


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)

    if args.quick and args.held_out:
        parser.error("argument --held-out: not allowed with --quick")
    track = tracks.get(args.track) if args.track is not None else None
    if track is not None:
        if args.model is not None and ENV_IDS[args.model] != track.env_id:
            parser.error(f"argument --model: the {track.name} track is of the {track.env_id} environment")
        for given, option in ((args.preview_distance, "--preview-distance"), (args.preview_noise is not None, "--preview-noise")):
            if given:
                parser.error(f"argument {option}: a track sets the environment; leave it out with --track")
        base = track.held_out if args.held_out else track.suite
        if args.quick:
            base = dataclasses.replace(QUICK_SUITE, env_id=base.env_id, env_kwargs=dict(base.env_kwargs), track=base.track)
        suite = dataclasses.replace(base)
    else:
        suite = (
            dataclasses.replace(QUICK_SUITE) if args.quick else dataclasses.replace(HELD_OUT_SUITE) if args.held_out else Suite()
        )
        suite.env_id = ENV_IDS[args.model or "half"]
    if args.classes is not None:
        if not args.classes:
            parser.error("argument --classes: give at least one road class")
        suite.road_classes = args.classes
    if args.speeds is not None:
        if not args.speeds:
            parser.error("argument --speeds: give at least one speed")
        suite.speeds_kmh = args.speeds
    if args.bump_speeds is not None:
        suite.bump_speeds_kmh = args.bump_speeds
    if args.seeds is not None:
        suite.seeds_per_condition = args.seeds
    if args.seed_base is not None:
        suite.seed_base = args.seed_base
    if args.duration is not None:
        suite.episode_duration = args.duration
    if args.preview_distance > 0:
        suite.env_kwargs = {"preview_distance": args.preview_distance}
        if args.preview_noise:
            suite.env_kwargs["preview_noise"] = args.preview_noise
    elif args.preview_noise is not None:
        parser.error("argument --preview-noise: applies to a preview: give --preview-distance > 0 too")
    # Every condition must make an environment: the environment's own checks (speeds, seeds,
    # durations) become usage errors before anything runs.
    for condition in suite.conditions():
        try:
            gym.make(suite.env_id, disable_env_checker=True, **condition.env_kwargs).close()
        except ValueError as error:
            parser.error(f"condition {condition.name!r}: {error}")

    policies = _policies(parser, args, suite, track)

    if args.no_agent:
        print("benchmark: no trained agents (--no-agent)", file=sys.stderr)
    elif args.agent:
        for path in args.agent:
            try:
                agent = load_agent(path)
                _check_fits(agent, suite, track)
            except (ValueError, ImportError) as error:
                parser.error(f"argument --agent: cannot benchmark {path} on the {suite.model_name}: {error}")
            _add_agent(policies, agent, path)
    else:
        shipped_agents = find_shipped_agents() if track is None else list(track.agents)
        if not shipped_agents and track is not None:
            print(f"benchmark: no shipped agent of the {track.name} track; classical baselines only", file=sys.stderr)
        elif not shipped_agents:
            print(
                f"benchmark: no trained agent found (looked for {', '.join(map(str, SHIPPED_AGENTS))} in "
                f"{data.agents_dir()}); classical laws only",
                file=sys.stderr,
            )
        for shipped in shipped_agents:
            try:
                agent = load_agent(shipped)
                _check_fits(agent, suite, track)
            except (ValueError, ImportError) as error:
                print(f"benchmark: not including the shipped agent {shipped}: {error}", file=sys.stderr)
            else:
                _add_agent(policies, agent, shipped)

    plots, clip = _outputs_installed(not args.no_plots)
    start = time.time()
    print(f"benchmark: {len(policies)} policies x {len(suite.conditions())} conditions: {suite.describe()}", file=sys.stderr)
    out = pathlib.Path(args.out)
    evaluations = args.evaluations_cache if args.evaluations_cache is not None else out / "evaluations"
    results = run_suite(policies, suite, progress=lambda m: print(m, file=sys.stderr), cache=evaluations)
    if not args.no_bound:
        cache = args.bounds_cache if args.bounds_cache is not None else out / "bounds"
        print(f"benchmark: clairvoyant bounds (cached in {cache}, looked up in the recorded ones first)", file=sys.stderr)
        compute_bounds(results, cache, shipped_bounds_dirs(), progress=lambda m: print(m, file=sys.stderr))
    robustness_result = None
    if not args.no_robustness and track is not None and not track.robustness:
        print(f"benchmark: no robustness section on the {track.name} track (its variants are of the ideal car)", file=sys.stderr)
    elif not args.no_robustness:
        chosen = robustness.policies_of(policies, TUNED_SUFFIX)
        print(
            f"benchmark: robustness, {len(chosen)} policies x {len(robustness.VARIANTS)} variants x "
            f"{len(robustness.conditions(suite))} conditions",
            file=sys.stderr,
        )
        robustness_result = robustness.run(chosen, suite, progress=lambda m: print(m, file=sys.stderr), cache=evaluations)
    rows = summarise(results)
    if "gap_closed" in results:
        print(format_gap_table(rows, markdown=False))
        print()
    print(format_table(rows, markdown=False))
    if robustness_result is not None:
        print()
        print(robustness.format_table(robustness_result, markdown=False))
    files = write_outputs(results, rows, out, plots=plots, clip=clip, policies=policies, robustness_result=robustness_result)
    board = leaderboard.rank(out)
    ranking = "\n".join(leaderboard.table(board))
    print(f"\nThe ranking, with each policy's paired difference from the best law:\n{ranking}")
    files.append(out / "leaderboard.md")
    files[-1].write_text(f"# Leaderboard: {suite.describe()}\n\n{ranking}\n")
    print(f"\n{time.time() - start:.0f} s; wrote:")
    for path in files:
        print(f"  {path}")
    return 0


def _policies(
    parser: argparse.ArgumentParser, args: argparse.Namespace, suite: Suite, track: tracks.Track | None
) -> dict[str, Any]:
    """The classical policies of the run: a track's baselines, or the laws of --policies at
    --gains (default: every law at both gains), passive always first."""
    if track is not None and not args.policies and args.gains is None:
        fair = track.policies()
        if args.no_preview_mpc:
            fair.pop("preview_mpc", None)
        return fair
    names = (
        baselines.names_for(suite.env_kwargs)
        if not args.policies
        else tuple(p.strip() for p in args.policies.split(",") if p.strip())
    )
    for name in names:
        if name not in baselines.NAMES:
            parser.error(f"argument --policies: unknown policy {name!r}; known: {', '.join(baselines.NAMES)}")
    if track is not None and track.observation_modes is not None:
        # A law that needs another observation would see what the track does not give (the full
        # state, exact where the track's sensors are noisy).
        observed = {n: baselines.required_env_kwargs(n).get("observation_mode", "sensors") for n in names}
        refused = [n for n, mode in observed.items() if mode not in track.observation_modes]
        if refused and args.policies:
            parser.error(
                f"argument --policies: the {track.name} track observes {' or '.join(track.observation_modes)} only; "
                f"{', '.join(refused)} need{'s' if len(refused) == 1 else ''} another observation"
            )
        names = tuple(n for n in names if n not in refused)
    if "passive" not in names:
        names = ("passive",) + tuple(names)
    gains = args.gains or "both"
    policies: dict[str, Any] = {}
    if gains in ("thesis", "both"):
        policies.update({name: name for name in names})
    if gains in ("tuned", "both"):
        env: Any = gym.make(suite.env_id, disable_env_checker=True, **suite.env_kwargs)
        model = baselines.env_facts(env.unwrapped)["model"]
        env.close()
        try:
            tuned = baselines.tuned_gains(model, env_kwargs=suite.env_kwargs)["gains"]
        except ValueError as error:
            if gains == "tuned":
                parser.error(f"argument --gains: {error}")
            print(f"benchmark: the laws at their thesis gains only: {error}", file=sys.stderr)
        else:
            policies.update({name + TUNED_SUFFIX: name + TUNED_SUFFIX for name in names if name in tuned})
    if "passive" not in policies:
        policies = {"passive": "passive", **policies}
    if suite.env_kwargs.get("preview_distance") and not args.no_preview_mpc and not args.policies:
        reference = PreviewMpcReference()
        policies[reference.name] = reference
    return policies


def _outputs_installed(plots: bool) -> tuple[bool, bool]:
    """Whether to draw the plots and the bump clip, checked before the run: without their
    optional dependencies the report has the tables only, and one warning says what to install."""
    if not plots:
        return False, False
    absent = extras.missing("matplotlib", "adjustText")
    if absent:
        print(
            f"benchmark: no plots or clip, tables only: {', '.join(absent)} not installed ({extras.install_hint(absent)})",
            file=sys.stderr,
        )
        return False, False
    absent = extras.missing("pygame", "moviepy")
    if absent:
        print(f"benchmark: no bump clip: {', '.join(absent)} not installed ({extras.install_hint(absent)})", file=sys.stderr)
        return True, False
    return True, True


def _add_agent(policies: dict[str, Any], agent: AgentPolicy, path: str | pathlib.Path) -> None:
    """Add `agent` under a name no other policy has, and say so."""
    key = f"agent:{agent.name}"
    if key in policies:
        key = next(f"agent:{agent.name}#{k}" for k in range(2, len(policies) + 2) if f"agent:{agent.name}#{k}" not in policies)
    policies[key] = agent
    print(
        f"benchmark: including agent {key.removeprefix('agent:')!r} ({agent.algorithm or 'unknown algorithm'}) from {path}",
        file=sys.stderr,
    )
