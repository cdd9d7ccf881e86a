"""The README and the docs are executable: every Python block of either runs as written in a fresh
interpreter, from a directory that is not the repository; the README's results table is the one
generated from the recorded summary, and the figures the docs' results page states are the
recorded ones."""

from __future__ import annotations

import csv
import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
#: The docs' own pages (not those the build generates into envs/ and reports/).
DOCS = {p.name: p.read_text() for p in sorted((ROOT / "docs").glob("*.md"))}
GLANCE = DOCS["results.md"]
BLOCKS = [
    (f"{name}:{i}", block)
    for name, text in {"README.md": README, **DOCS}.items()
    for i, block in enumerate(re.findall(r"```python\n(.*?)```", text, flags=re.S))
]


def test_the_readme_is_short_and_the_docs_have_their_python_blocks():
    assert len(README.splitlines()) <= 150
    assert sum(name.startswith("README") for name, _ in BLOCKS) >= 1 and len(BLOCKS) >= 7


def test_the_readme_results_table_and_the_leaderboards_are_generated_from_the_recorded_reports():
    from suspension_gym.benchmark import leaderboard, tracks

    start, end = leaderboard.README_TABLE_MARKS
    table = README.split(start)[1].split(end)[0].strip()
    expected = leaderboard.readme_table(ROOT)
    assert table == expected, f"regenerate it: make readme-table\n{expected}"
    page = (ROOT / leaderboard.LEADERBOARDS_FILE).read_text()
    assert page == leaderboard.leaderboards(ROOT), "regenerate it: make readme-table"
    # Every track is recorded, and each one's rows are its top five, passive and its bound.
    for name in tracks.NAMES:
        board = leaderboard.ranked(tracks.get(name), ROOT)
        assert board is not None, f"the {name} track has no recorded report"
        mine = [line for line in table.splitlines() if line.startswith(f"| {name} |")]
        passive_in_top = any(r["policy"] == "passive" for r in board["rows"][: leaderboard.README_TOP])
        assert len(mine) == leaderboard.README_TOP + (1 if passive_in_top else 2)
        assert f"`{board['rows'][0]['policy']}`" in mine[0]
        assert board["bound"] is not None, f"the {name} track's report has no clairvoyant bound"


@pytest.mark.parametrize("index", range(len(BLOCKS)), ids=[name for name, _ in BLOCKS])
def test_every_python_block_runs_as_written(index, tmp_path):
    block = BLOCKS[index][1]
    if "torchrl" in block:
        pytest.importorskip("torchrl")
    if "stable_baselines3" in block:
        pytest.importorskip("stable_baselines3")
    result = subprocess.run([sys.executable, "-c", block], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, f"block {index}:\n{block}\n--- stderr:\n{result.stderr[-3000:]}"


def recorded_rewards() -> dict[str, float]:
    with open(ROOT / "baselines" / "results" / "summary.csv") as f:
        return {row["policy"]: float(row["mean_reward"]) for row in csv.DictReader(f)}


def test_the_gap_closed_at_a_glance_is_the_recorded_one():
    glance = " ".join(GLANCE.split())
    with open(ROOT / "baselines" / "results" / "summary.csv") as f:
        gap = {row["policy"]: float(row["gap_closed"]) for row in csv.DictReader(f)}
    claims = {
        "clipped_lqg:tuned": r"tuned `clipped_lqg` closes (\d+\.\d) %",
        "hybrid_sh_gh:tuned": r"tuned `hybrid_sh_gh` (\d+\.\d) %",
        "agent:ppo_half_car": r"the PPO agent (\d+\.\d) %",
        "agent:cmaes_full_half_car": r"the from-scratch agents (\d+\.\d) % \(full observation\)",
        "agent:cmaes_sensors_half_car": r"\(full observation\) and (\d+\.\d) % \(sensors\)",
        "agent:cmaes_residual_lqg_half_car": r"the residual sensor agent closes (\d+\.\d) %",
        "agent:cmaes_residual_lqr_half_car": r"residual full-observation agent (\d+\.\d) %",
        "agent:cmaes_linear_force_full_half_car": r"the linear force-action agents (\d+\.\d) % \(full observation\)",
        "agent:cmaes_linear_force_sensors_half_car": r"\(full observation\) and (\d+\.\d) % \(sensors\s+only\)",
    }
    for policy, pattern in claims.items():
        match = re.search(pattern, glance)
        assert match, policy
        assert float(match.group(1)) == round(100 * gap[policy], 1), policy
    best = max((p for p in gap if not p.startswith("agent:")), key=gap.__getitem__)
    assert best == "clipped_lqg:tuned", best


def test_the_results_at_a_glance_are_the_recorded_ones():
    glance = GLANCE
    recorded = recorded_rewards()
    claims = {
        "agent:ppo_half_car": re.search(r"shipped PPO agent \*\*(-?\d+\.\d)\*\*", glance),
        "agent:cmaes_residual_lqr_half_car": re.search(r"residual agents \*\*(-?\d+\.\d)\*\*", glance),
        "agent:cmaes_residual_lqg_half_car": re.search(r"full observation\) and \*\*(-?\d+\.\d)\*\*", glance),
        "agent:cmaes_full_half_car": re.search(r"trained from\s+scratch .*? \*\*(-?\d+\.\d)\*\*", glance, flags=re.S),
        "agent:cmaes_sensors_half_car": re.search(r"and \*\*(-?\d+\.\d)\*\* \(sensors\);", glance),
        "agent:cmaes_linear_force_full_half_car": re.search(r"\)\),\s+\*\*(-?\d+\.\d)\*\* \(full observation\)", glance),
        "agent:cmaes_linear_force_sensors_half_car": re.search(r"and \*\*(-?\d+\.\d)\*\* \(sensors, ahead", glance),
        "clipped_lqr:tuned": re.search(r"tuned clipped LQR scores\s+(-\d+\.\d)", glance),
        "clipped_lqg:tuned": re.search(r"tuned clipped LQG (-\d+\.\d)", glance),
    }
    # The from-scratch full-observation agent is said to have the best mean reward of every policy,
    # and the residual agents to be ahead of every law.
    best = max(recorded, key=recorded.__getitem__)
    assert best == "agent:cmaes_full_half_car", best
    laws = [p for p in recorded if not p.startswith("agent:")]
    assert min(recorded[f"agent:cmaes_residual_{law}_half_car"] for law in ("lqr", "lqg")) > max(recorded[p] for p in laws)
    assert recorded["agent:cmaes_linear_force_sensors_half_car"] > max(recorded[f"clipped_{k}:tuned"] for k in ("lqr", "lqg"))
    for law in ("hybrid_sh_gh_b", "passive", "mixed_sh_add", "clipped_lqr"):
        claims[law] = re.search(rf"`{law}`[^-\d]*(-\d+\.\d)", glance)
    for policy, match in claims.items():
        assert match, policy
        assert float(match.group(1)) == round(recorded[policy], 1), policy
    # "best thesis law" is the best thesis law.
    from suspension_gym import baselines

    best = max(baselines.THESIS_NAMES[1:], key=recorded.__getitem__)
    assert f"best thesis law\n`{best}`" in glance or f"best thesis law `{best}`" in glance
    # And the laws said to beat passive on the suite's reward are those that do.
    beat = sorted(name for name in baselines.names_for({}) if recorded[name] > recorded["passive"])
    sentence = re.search(r"On the suite's reward only (.*?) beat passive", DOCS["baselines.md"], flags=re.S).group(1)
    assert sorted(re.findall(r"`(\w+)`", sentence)) == beat


def test_the_robustness_at_a_glance_is_the_recorded_one():
    glance = " ".join(GLANCE.split())
    with open(ROOT / "baselines" / "results" / "robustness.csv") as f:
        rows = {(r["policy"], r["variant"]): r for r in csv.DictReader(f)}

    def mean(policy, variant):
        return round(float(rows[(policy, variant)]["mean_return"]), 1)

    fall = re.search(r"tuned clipped LQR falls from (-\d+\.\d) to (-\d+\.\d)", glance)
    assert (float(fall.group(1)), float(fall.group(2))) == (
        mean("clipped_lqr:tuned", "nominal"),
        mean("clipped_lqr:tuned", "delay"),
    )
    passive = float(re.search(r"behind the tuned passive damper \((-\d+\.\d)\)", glance).group(1))
    assert passive == mean("passive:tuned", "delay") and passive > mean("clipped_lqr:tuned", "delay")
    for agent in ("agent:cmaes_residual_lqr_half_car", "agent:cmaes_residual_lqg_half_car"):
        assert mean(agent, "delay") < passive, agent
    skyhook = [
        p for p, v in rows if v == "delay" and p.startswith(("skyhook_", "hybrid_sh_", "mixed_sh_")) and p.endswith(":tuned")
    ]
    assert len(skyhook) == 6 and "skyhook-based laws 14-19 %" in glance
    assert all(14.0 <= round(float(rows[(p, "delay")]["change_pct"])) <= 19.0 for p in skyhook)
    noise = [abs(float(r["change_pct"])) for (_, v), r in rows.items() if v == "noise"]
    assert "at most 1 %" in glance and round(max(noise), 1) <= 1.0
    lag = [float(rows[(p, "lag")]["change_pct"]) for p in ("clipped_lqr:tuned", "clipped_lqg:tuned")]
    assert "lag costs the LQ laws 6-7 %" in glance and all(6.0 <= round(x) <= 7.0 for x in lag)
    # The LQG predicts over the delay: it loses less, still behind the tuned passive damper.
    lqg = re.search(r"loses (\d+\.\d) % \((-\d+\.\d)\)", glance)
    assert float(lqg.group(1)) == round(float(rows[("clipped_lqg:tuned", "delay")]["change_pct"]), 1)
    assert float(lqg.group(2)) == mean("clipped_lqg:tuned", "delay") < passive
    best = re.search(r"stay the best \((-\d+\.\d), (-\d+\.\d)\)", glance)
    mr = {p: float(r["mean_return"]) for (p, v), r in rows.items() if v == "mr" and not r["refused"]}
    ranked = sorted(mr, key=mr.__getitem__, reverse=True)
    assert ranked[:2] == ["clipped_lqg:tuned", "clipped_lqr:tuned"]
    assert (float(best.group(1)), float(best.group(2))) == (mean("clipped_lqg:tuned", "mr"), mean("clipped_lqr:tuned", "mr"))
    laden = float(re.search(r"keeps the tuned clipped LQR first \((-\d+\.\d)", glance).group(1))
    payload = {p: float(r["mean_return"]) for (p, v), r in rows.items() if v == "payload"}
    assert laden == mean("clipped_lqr:tuned", "payload") and max(payload, key=payload.__getitem__) == "clipped_lqr:tuned"
    rises = [-float(rows[(p, "payload")]["change_pct"]) for p in payload]
    assert "by 8-10 %" in glance and all(8.0 <= round(x) <= 10.0 for x in rises)


def test_the_value_of_preview_the_readme_and_the_docs_state_is_the_recorded_one():
    with open(ROOT / "baselines" / "results" / "preview" / "preview.csv") as f:
        rows = list(csv.DictReader(f))

    def gap(policy, seconds=0.0, noise=0.0, iso=False):
        values = [
            float(r["gap_closed"])
            for r in rows
            if (r["policy"], float(r["preview_s"]), float(r["noise_m"])) == (policy, seconds, noise)
            and (r["condition"].startswith("ISO") or not iso)
        ]
        return f"{100 * sum(values) / len(values):.1f} %"

    readme = " ".join(README.split())
    assert f"closes {gap('preview_mpc')} of the gap without preview" in readme
    assert f"{gap('preview_mpc:no_wheelbase_memory')} if it forgets it) and {gap('preview_mpc', 1.0)} with 1 s" in readme
    assert f"the clipped preview LQR {gap('clipped_preview_lqr', 1.0)}" in readme
    docs = " ".join(DOCS["benchmark.md"].split())
    for claim in (
        f"rises from {gap('preview_mpc')} without preview to {gap('preview_mpc', 0.1)} with 0.1 s",
        f"{gap('preview_mpc', 0.25)} with 0.25 s and {gap('preview_mpc', 1.0)} with 1 s",
        f"it stops at {gap('preview_mpc', 1.0, 0.005)}",
        f"{gap('clipped_preview_lqr')} to {gap('clipped_preview_lqr', 1.0)}",
        f"({gap('clipped_preview_lqr', 1.0, 0.005)} with the noise)",
        f"tuned clipped LQR ({gap('clipped_lqr:tuned', iso=True)}) and LQG ({gap('clipped_lqg:tuned', iso=True)})",
        f"closes {gap('preview_mpc:no_wheelbase_memory', iso=True)}.",
        f"takes the MPC from {gap('preview_mpc:no_wheelbase_memory', iso=True)} to {gap('preview_mpc', iso=True)}",
        f"({gap('preview_mpc', 1.0, 0.005, iso=True)})",
    ):
        assert claim in docs, claim
