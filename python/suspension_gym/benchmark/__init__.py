"""The benchmark: every classical law and any trained agents over a declared suite, against the
clairvoyant optimum of every episode. ``python -m suspension_gym.benchmark`` is its command line
(:mod:`.cli`); the docs' benchmark page describes the suites, the report and the bound."""

from ..policies.agents import (
    SHIPPED_AGENT,
    SHIPPED_AGENTS,
    AgentPolicy,
    find_shipped_agent,
    find_shipped_agents,
    import_sb3,
    load_agent,
)
from .bounds import clairvoyant_bound, compute_bounds, frontier_points, frontier_rows, gap_closed, shipped_bounds_dirs
from .cli import build_parser, main
from .evaluation import evaluate, law_and_gains, run_episodes, run_suite
from .report import summarise, write_outputs
from .suite import (
    HELD_OUT_SEED_BASE,
    HELD_OUT_SUITE,
    METRICS,
    QUICK_SUITE,
    SEED_BASE,
    TUNED_SUFFIX,
    Condition,
    Suite,
)

__all__ = [
    "AgentPolicy",
    "Condition",
    "HELD_OUT_SEED_BASE",
    "HELD_OUT_SUITE",
    "METRICS",
    "QUICK_SUITE",
    "SEED_BASE",
    "SHIPPED_AGENT",
    "SHIPPED_AGENTS",
    "TUNED_SUFFIX",
    "Suite",
    "build_parser",
    "clairvoyant_bound",
    "compute_bounds",
    "evaluate",
    "find_shipped_agent",
    "find_shipped_agents",
    "frontier_points",
    "frontier_rows",
    "gap_closed",
    "import_sb3",
    "law_and_gains",
    "load_agent",
    "main",
    "run_episodes",
    "run_suite",
    "shipped_bounds_dirs",
    "summarise",
    "write_outputs",
]
