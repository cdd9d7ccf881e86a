"""The benchmark's robustness section (:mod:`suspension_gym.benchmark.robustness`): each variant changes the
environment it says and nothing else, every policy runs the same episodes under each, a policy
that cannot run a variant says why, and the CLI writes the section and its tables (and leaves them
out with ``--no-robustness``), run as a user runs it: ``python -m suspension_gym.benchmark``
from another directory, with the shipped agents."""

from __future__ import annotations

import csv
import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from suspension_gym import FULL_CAR_ID, HALF_CAR_ID, QUARTER_CAR_ID, benchmark
from suspension_gym.benchmark import robustness

TINY = benchmark.Suite(
    road_classes=("C", "E"), speeds_kmh=(50.0, 80.0), bump_speeds_kmh=(60.0,), seeds_per_condition=2, episode_duration=1.0
)


def _rows(result):
    return {(r["policy"], r["variant"]): r for r in result["rows"]}


def test_the_conditions_are_the_classes_at_the_speed_nearest_60():
    assert [c.name for c in robustness.conditions(benchmark.Suite())] == [
        "ISO B 60 km/h",
        "ISO C 60 km/h",
        "ISO D 60 km/h",
        "bump 60 km/h",
    ]
    assert [c.name for c in robustness.conditions(benchmark.HELD_OUT_SUITE)] == [
        "ISO B 50 km/h",
        "ISO C 50 km/h",
        "ISO D 50 km/h",
        "bump 50 km/h",
    ]
    assert [c.name for c in robustness.conditions(TINY)] == ["ISO C 50 km/h", "bump 60 km/h"]
    # A suite without those classes and bumps still runs one condition.
    other = dataclasses.replace(TINY, road_classes=("A",), bump_speeds_kmh=())
    assert [c.name for c in robustness.conditions(other)] == ["ISO A 50 km/h"]


def test_each_variant_changes_what_it_says_and_the_episodes_are_paired():
    policies = {"passive": "passive", "skyhook_on_off": "skyhook_on_off", "clipped_lqg": "clipped_lqg"}
    result = robustness.run(policies, TINY)
    rows = _rows(result)
    assert set(rows) == {(p, v) for p in policies for v in robustness.VARIANT_NAMES}
    # Passive reads no measurement: noise and delay leave it exactly as it was.
    nominal = rows[("passive", "nominal")]["mean_return"]
    assert rows[("passive", "noise")]["mean_return"] == nominal
    assert rows[("passive", "delay")]["mean_return"] == nominal
    assert rows[("passive", "noise")]["change_pct"] == 0.0
    # A law that reads them is changed by each, and by each damper.
    for variant in robustness.VARIANT_NAMES[1:]:
        assert rows[("skyhook_on_off", variant)]["mean_return"] != rows[("skyhook_on_off", "nominal")]["mean_return"], variant
    # The same episodes for every policy and variant, one row per seed of each condition.
    episodes = result["episodes"]
    keys = {(e["condition"], e["seed"]) for e in episodes}
    assert keys == {(c.name, s) for c in robustness.conditions(TINY) for s in c.seeds}
    for (policy, variant), row in rows.items():
        if row["refused"]:
            continue
        mine = [e["return"] for e in episodes if e["policy"] == policy and e["variant"] == variant]
        assert len(mine) == row["episodes"] == 3
        assert row["mean_return"] == pytest.approx(np.mean(mine), rel=1e-12)
        assert row["ci_low"] <= row["mean_return"] <= row["ci_high"]
    # A variant is the benchmark's evaluation with its keywords, nothing else.
    condition = robustness.conditions(TINY)[0]
    direct = benchmark.evaluate(
        "skyhook_on_off", HALF_CAR_ID, {**condition.env_kwargs, "damper_model": "mr", "mr_force_scale": 0.5}, condition.seeds
    )
    mine = [
        e["return"]
        for e in episodes
        if e["policy"] == "skyhook_on_off" and e["variant"] == "mr" and e["condition"] == condition.name
    ]
    assert mine == direct["return"].tolist()
    # So is the payload: the vehicle drawn from each episode's seed, the same for every policy.
    laden = {**condition.env_kwargs, **robustness._payload(HALF_CAR_ID)}
    payload = benchmark.evaluate("passive", HALF_CAR_ID, laden, condition.seeds)
    mine = [
        e["return"]
        for e in episodes
        if e["policy"] == "passive" and e["variant"] == "payload" and e["condition"] == condition.name
    ]
    assert mine == payload["return"].tolist()
    assert rows[("passive", "payload")]["mean_return"] != rows[("passive", "nominal")]["mean_return"]
    # The clipped LQG runs under every variant (on the MR damper its filter models the
    # coefficient the damper's inverse aims at).
    assert not any(r["refused"] for r in rows.values())
    table = robustness.format_table(result)
    assert table.count("\n") == 1 + len(policies)


@pytest.mark.parametrize("env_id", [QUARTER_CAR_ID, HALF_CAR_ID, FULL_CAR_ID])
def test_a_full_state_observation_is_noisy_too(env_id):
    sensors = robustness.VARIANTS[1].env_kwargs(env_id, "sensors")["observation_noise"]
    full = robustness.VARIANTS[1].env_kwargs(env_id, "full")["observation_noise"]
    assert sensors == robustness.SENSOR_NOISE
    import gymnasium as gym

    layout = gym.make(env_id, observation_mode="full").unwrapped.observation_layout
    state = [n for n, k in zip(layout.names, layout.kinds, strict=True) if k in ("state", "tyre_deflection")]
    assert state and set(full) == set(sensors) | set(state)
    # The environment takes it, and the state entries are noisy.
    env = gym.make(env_id, observation_mode="full", **robustness.VARIANTS[1].env_kwargs(env_id, "full"))
    exact = gym.make(env_id, observation_mode="full")
    obs, _ = env.reset(seed=1)
    ref, _ = exact.reset(seed=1)
    for _ in range(5):
        obs, *_ = env.step(env.action_space.high)
        ref, *_ = exact.step(exact.action_space.high)
    index = layout.names.index(state[0])
    assert obs[index] != ref[index]


def test_the_policies_of_the_section_are_each_law_once_and_every_agent():
    names = ("passive", "skyhook_on_off", "add", "add:tuned", "passive:tuned")
    policies = {name: name for name in names}
    agent = object()
    policies["agent:x"] = agent
    chosen = robustness.policies_of(policies, benchmark.TUNED_SUFFIX)
    assert list(chosen) == ["passive", "skyhook_on_off", "add:tuned", "passive:tuned", "agent:x"]


def test_the_cli_writes_the_section_with_the_shipped_agents_from_any_directory(tmp_path):
    out = tmp_path / "out"
    run = subprocess.run(
        [sys.executable, "-m", "suspension_gym.benchmark", "--quick", "--no-plots", "--no-bound", "--out", str(out)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    report = (out / "report.md").read_text()
    assert "## Robustness to realism" in report
    with open(out / "robustness.csv") as f:
        rows = list(csv.DictReader(f))
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    shipped = [f"agent:{p.name}" for p in benchmark.find_shipped_agents()]
    assert policies[-len(shipped) :] == shipped and policies[0] == "passive"
    assert all(p.endswith(benchmark.TUNED_SUFFIX) for p in policies[2 : -len(shipped)])
    by = {(r["policy"], r["variant"]): r for r in rows}
    # Every agent runs every variant (the residual one on the LQG too: its law models the MR
    # damper through the damper's inverse).
    for agent in shipped:
        for variant in robustness.VARIANT_NAMES:
            assert not by[(agent, variant)]["refused"], (agent, variant)
    assert "robustness.csv" in run.stdout and "robustness_episodes.csv" in run.stdout
    # And without it.
    bare = tmp_path / "bare"
    assert benchmark.main(["--quick", "--no-plots", "--no-bound", "--no-agent", "--no-robustness", "--out", str(bare)]) == 0
    assert "Robustness" not in (bare / "report.md").read_text() and not (bare / "robustness.csv").exists()
