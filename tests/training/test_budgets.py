"""docs/training.md's "What a budget buys" measures the training runs against the laws on the
training CLI's validation episodes: those laws' returns, and the shipped PPO agent's, are what
the code gives on them now (a change of the env that moves them calls for measuring again)."""

from __future__ import annotations

import pathlib
import re

import pytest

from suspension_gym import HALF_CAR_ID, baselines, benchmark, data
from suspension_gym.training.train import DEFAULT_ENV_KWARGS, EVAL_SEED

DOC = pathlib.Path(__file__).resolve().parents[2] / "docs" / "training.md"


def section() -> str:
    text = DOC.read_text()
    start = text.index("## What a budget buys")
    return " ".join(text[start : text.index("\n## ", start + 1)].split())


@pytest.mark.parametrize(
    ("policy", "phrase"),
    [
        ("passive", "passive"),
        ("passive:tuned", "passive at its tuned coefficient"),
        ("skyhook_on_off:tuned", "skyhook on-off at tuned gains"),
        ("clipped_lqg:tuned", "the best tuned law (the clipped LQG)"),
        ("agent", "The shipped PPO agent (24 M steps) scores"),
    ],
)
def test_the_documented_returns_are_the_codes(policy, phrase):
    match = re.search(re.escape(phrase) + r" (-\d+\.\d)", section())
    assert match, f"no return after {phrase!r}"
    if policy == "agent":
        policy = benchmark.load_agent(data.agents_dir() / "ppo_half_car")
    seeds = list(range(EVAL_SEED, EVAL_SEED + 16))
    result = benchmark.evaluate(policy, HALF_CAR_ID, DEFAULT_ENV_KWARGS, seeds)
    assert f"{result['return'].mean():.1f}" == match.group(1)


def test_the_best_tuned_law_is_the_best():
    seeds = list(range(EVAL_SEED, EVAL_SEED + 16))
    means = {
        name: benchmark.evaluate(name + ":tuned", HALF_CAR_ID, DEFAULT_ENV_KWARGS, seeds)["return"].mean()
        for name in baselines.names_for({})
    }
    assert max(means, key=means.__getitem__) == "clipped_lqg"
