"""docs/training.md's "What a budget buys" measures the training runs against the laws on the
training CLI's validation episodes: those laws' returns, and the shipped PPO agent's, are what
the code gives on them now (a change of the env that moves them calls for measuring again); and
"Learning from scratch"'s recorded runs against the laws."""

from __future__ import annotations

import csv
import json
import pathlib
import re
import shlex

import numpy as np
import pytest

from suspension_gym import HALF_CAR_ID, baselines, benchmark, data
from suspension_gym.training import curves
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


def scratch_section() -> str:
    text = DOC.read_text()
    start = text.index("## Learning from scratch")
    end = min(text.index(heading, start + 1) for heading in ("\n# ", "\n## ") if heading in text[start + 1 :])
    return " ".join(text[start:end].split())


def test_the_spread_of_the_roads_is_the_codes():
    """The section's measurement of how much the roads spread the return, against the gain of the
    best law: on 64 validation episodes."""
    text = scratch_section()
    seeds = list(range(EVAL_SEED, EVAL_SEED + 64))
    passive = benchmark.evaluate("passive", HALF_CAR_ID, DEFAULT_ENV_KWARGS, seeds)["return"]
    law = benchmark.evaluate("clipped_lqr:tuned", HALF_CAR_ID, DEFAULT_ENV_KWARGS, seeds)["return"]
    gain = law - passive
    relative = gain / -passive
    claims = [
        f"standard deviation of {passive.std():.1f} about its mean of {passive.mean():.1f}",
        f"from {passive.min():.1f} on a rough road to {passive.max():.1f} on a smooth one",
        f"is {gain.mean():.1f} on average, a {100 * relative.mean():.1f} % reduction",
        f"a standard deviation of only {100 * relative.std():.1f} points",
        f"{passive.std() / gain.mean():.1f} times noisier",
    ]
    for claim in claims:
        assert claim in text, claim
    full = {**DEFAULT_ENV_KWARGS, "observation_mode": "full"}
    lqr = benchmark.evaluate("clipped_lqr:tuned", HALF_CAR_ID, full, seeds[:16])["return"].mean()
    assert f"the law {lqr:.1f}" in text


@pytest.mark.parametrize(
    ("agent", "seed", "law"),
    [("cmaes_full_half_car", 2, "clipped_lqr:tuned"), ("cmaes_sensors_half_car", 1, "clipped_lqg:tuned")],
)
def test_the_shipped_scratch_agents_are_the_documented_runs(agent, seed, law):
    """The table's shipped rows are the shipped agents: their recipe, their kept validation
    return, and their returns and the law's in the recorded suite and held-out summaries."""
    text = scratch_section()
    record = json.loads((data.agents_dir() / agent / "training_record.json").read_text())
    arguments = record["arguments"]
    assert (arguments["algo"], arguments["net"], arguments["episodes_per_candidate"], arguments["sigma"]) == (
        "cmaes",
        [8],
        16,
        0.05,
    )
    assert (arguments["timesteps"], arguments["seed"], arguments["keep_best"], record["residual"]) == (
        340_000_000,
        seed,
        True,
        None,
    )
    recorded = DOC.parents[1] / "baselines" / "results"
    means = {}
    for name, path in (("suite", recorded / "summary.csv"), ("held-out", recorded / "held_out" / "summary.csv")):
        with open(path) as f:
            rows = {row["policy"]: float(row["mean_reward"]) for row in csv.DictReader(f)}
        means[name] = (rows[f"agent:{agent}"], rows[law])
    (suite, suite_law), (held_out, held_out_law) = means["suite"], means["held-out"]
    row = f"**{seed} (shipped)** | {record['final_evaluation']['mean_return']:.1f} | **{suite:.2f}** ({suite - suite_law:+.2f} ["
    assert row in text
    assert f"| **{held_out:.2f}** ({held_out - held_out_law:+.2f} [" in text
    assert f"{suite_law:.2f}, {held_out_law:.2f})" in text


FORCE_RUNS = DOC.parents[1] / "baselines" / "results" / "learning" / "force"


@pytest.mark.parametrize(("observation_mode", "law"), [("full", "clipped_lqr"), ("sensors", "clipped_lqg")])
def test_the_linear_force_runs_are_the_documented_recipe_and_returns(observation_mode, law):
    """The subsection on force actions and a linear policy: the recorded runs of each observation
    mode are the documented command, and their kept validation return, held-out return and paired
    difference from the tuned law of that observation are what the code gives now."""
    from tests.training.test_first_agent import held_out_returns, paired, run_arguments

    text = scratch_section()
    documented = next(
        shlex.split(line)[3:]
        for block in re.findall(r"```sh\n(.*?)```", DOC.read_text(), re.S)
        for line in block.replace("\\\n", " ").splitlines()
        if line.startswith("python -m suspension_gym.train") and "action_mode=force" in line and "--net ''" in line
    )
    # The documented command is the full observation's; the sensors' runs differ in that alone.
    documented = [f"observation_mode={observation_mode}" if a == "observation_mode=full" else a for a in documented]
    law_returns = held_out_returns(f"{law}:tuned")
    assert f"tuned `{law}`'s {float(np.concatenate(law_returns).mean()):.2f}" in text
    table = text[text.index(f"| seed | validation | held-out | vs tuned `{law}` | wall |") :]
    for seed in (0, 1, 2):
        run = FORCE_RUNS / f"linear_{observation_mode}_seed{seed}"
        record = json.loads((run / "training_record.json").read_text())
        argv = record["command"][3:]
        assert argv[argv.index("--seed") + 1] == str(seed)
        assert run_arguments(argv) == run_arguments(documented)
        assert record["env_kwargs"]["action_mode"] == "force" and record["arguments"]["net"] == []
        assert record["env_kwargs"]["observation_mode"] == observation_mode
        mean, difference, low, high = paired(benchmark.load_agent(run), law_returns)
        validation = record["final_evaluation"]["mean_return"]
        interval = f"{difference:+.2f} [{low:+.2f}, {high:+.2f}]"
        row = f"| {seed} | {validation:.1f} | {mean:.2f} | {interval} | {record['wall_time_s']:.0f} s |"
        assert row in table, row


def test_the_sensor_runs_lead_inside_the_training_speeds_and_trail_outside():
    """The paragraph after the sensors' table: seed 0 against the tuned clipped LQG per held-out
    condition, ahead at 50-90 km/h on classes B-D, behind at 110 km/h on class D, by the stated
    shares of the law's return."""
    from tests.training.test_first_agent import held_out_returns

    text = scratch_section()
    suite = benchmark.HELD_OUT_SUITE
    names = [c.name for c in suite.conditions()]
    agent = dict(zip(names, held_out_returns(benchmark.load_agent(FORCE_RUNS / "linear_sensors_seed0"))))
    law = dict(zip(names, held_out_returns("clipped_lqg:tuned")))

    def gain(conditions: list[str]) -> float:
        ours, theirs = (sum(float(r[c].sum()) for c in conditions) for r in (agent, law))
        return 100 * (ours - theirs) / abs(theirs)

    inside = {k: [f"ISO {k} {v} km/h" for v in (50, 70, 90)] for k in "BCD"}
    assert all(gain([c]) > 0 for conditions in inside.values() for c in conditions)
    assert f"by {gain(inside['D']):.1f} % on class D and {gain(inside['C']):.1f} % on class C over those three speeds" in text
    assert f"110 km/h (by {-gain(['ISO D 110 km/h']):.1f} % on class D)" in text


def test_what_force_actions_buy_is_the_recorded_budgets():
    """ "What a budget buys" on force actions: the budgets and last returns it states are the
    recorded table's (itself checked against the runs' records by test_curves)."""
    learning = DOC.parents[1] / "baselines" / "results" / "learning"
    with open(learning / "learning_budgets.csv") as f:
        passed = {(row["run"], row["law"]): row for row in csv.DictReader(f)}
    with open(learning / "learning_curves.csv") as f:
        last = {row["run"]: float(row["mean_return"]) for row in csv.DictReader(f) if row["timesteps"]}
    text = section()

    def at(run: str, law: str) -> str:
        row = passed[(run, law)]
        return f"{int(row['first_passed_at_timesteps']) / 1e6:.3g} M"

    ppo, sac = "ppo_force_seed0", "sac_force_seed0"
    wall = f"{float(passed[(ppo, 'passive:tuned')]['wall_time_s']):.0f} s"
    assert f"PPO passes the tuned passive damper after {at(ppo, 'passive:tuned')} steps ({wall}) instead of" in text
    assert f"instead of {at('ppo_seed0', 'passive:tuned')}" in text
    wall = f"{float(passed[(ppo, 'skyhook_on_off:tuned')]['wall_time_s']):.0f} s"
    assert f"the tuned skyhook after {at(ppo, 'skyhook_on_off:tuned')} ({wall})" in text
    assert not passed[("ppo_seed0", "skyhook_on_off:tuned")]["first_passed_at_timesteps"]
    assert f"ends at {last[ppo]:.1f} (damping: {last['ppo_seed0']:.1f})" in text
    assert passed[(sac, "passive")]["first_passed_at_timesteps"]
    assert not passed[(sac, "passive:tuned")]["first_passed_at_timesteps"]
    assert f"ends at {last[sac]:.1f} (damping: {last['sac_seed0']:.1f})" in text
    for run in ("td3_force_seed0", "td3_seed0"):
        assert not passed[(run, "passive")]["first_passed_at_timesteps"]
    gradient = [f"{a}{m}_seed0" for a in ("ppo", "sac", "td3") for m in ("", "_force")]
    lq = ("clipped_lqr:tuned", "clipped_lqg:tuned")
    assert not any(passed[(run, law)]["first_passed_at_timesteps"] for run in gradient for law in lq)
    linear = sorted({run for run, _ in passed if run.startswith("linear_")})
    steps = [int(passed[(run, law)]["first_passed_at_timesteps"]) for run in linear for law in curves.LAWS]
    walls = [float(passed[(run, law)]["wall_time_s"]) for run in linear for law in curves.LAWS]
    assert len(linear) == 6 and len(steps) == 6 * len(curves.LAWS)
    assert f"within {min(steps) / 1e6:.0f}-{max(steps) / 1e6:.0f} M steps ({min(walls):.0f}-{max(walls):.0f} s)" in text
