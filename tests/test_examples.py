"""Every client example in examples/ runs as a user runs it (its own interpreter, from a directory
that is not the repository) at a tiny budget, and what it reports holds together. The RLlib
example has its own test (tests/integrations/test_rllib.py)."""

from __future__ import annotations

import json
import pathlib
import subprocess
import sys

import pytest

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"
#: Episodes of 50 steps keep the budgets tiny and let several end within one rollout.
EPISODE_STEPS = 50


def run_example(name: str, args: list[str], cwd: pathlib.Path) -> dict:
    """Run examples/`name` with `args` from `cwd`; return the JSON summary it prints last."""
    result = subprocess.run([sys.executable, str(EXAMPLES / name), *args], cwd=cwd, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, f"{name} failed:\n{result.stdout[-2000:]}\n{result.stderr[-4000:]}"
    return json.loads(result.stdout.strip().splitlines()[-1])


def test_every_example_is_named_in_the_docs_training_page():
    page = (EXAMPLES.parent / "docs" / "training.md").read_text()
    for script in sorted(EXAMPLES.glob("*.py")):
        assert f"examples/{script.name}" in page, script.name


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_the_stable_baselines3_example_trains_saves_and_evaluates(algo, tmp_path):
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "agent"
    summary = run_example(
        "sb3_train.py",
        ["--algo", algo, "--timesteps", "1000", "--episode-steps", str(EPISODE_STEPS), "--eval-episodes", "2", "--out", str(out)],
        tmp_path,
    )
    assert summary["algo"] == algo and summary["timesteps"] >= 1000
    assert (out / "model.zip").stat().st_size > 0 and (out / "vecnormalize.pkl").stat().st_size > 0
    # Two held-out episodes of 50 steps, the passive car near -1 per step on the default road.
    assert -5 * EPISODE_STEPS < summary["passive_mean_return"] < 0
    assert -5 * EPISODE_STEPS < summary[f"{algo.upper()}_mean_return"] < 0


def test_the_cleanrl_example_reads_episode_statistics_and_masks_the_next_step_resets(tmp_path):
    pytest.importorskip("torch")
    num_envs, num_steps = 8, 64
    summary = run_example(
        "cleanrl_ppo.py",
        [
            "--total-timesteps",
            str(2 * num_envs * num_steps),
            "--num-envs",
            str(num_envs),
            "--num-steps",
            str(num_steps),
            "--episode-steps",
            str(EPISODE_STEPS),
            "--num-minibatches",
            "4",
            "--update-epochs",
            "2",
        ],
        tmp_path,
    )
    # 128 steps per sub-env: episodes end at steps 49 and 100, each followed by a NEXT_STEP reset
    # step (50 and 101) that the advantage computation masks out.
    assert summary["global_step"] == 2 * num_envs * num_steps
    assert summary["episodes"] == summary["masked_reset_steps"] == 2 * num_envs
    # RecordEpisodeStatistics' returns over the native vector env are the env's own episode_return.
    assert summary["max_return_mismatch"] < 1e-9


def test_the_torchrl_example_collects_same_step_episodes_and_trains(tmp_path):
    pytest.importorskip("torchrl")
    num_envs, steps = 8, 64
    summary = run_example(
        "torchrl_ppo.py",
        [
            "--total-frames",
            str(2 * num_envs * steps),
            "--num-envs",
            str(num_envs),
            "--steps",
            str(steps),
            "--episode-steps",
            str(EPISODE_STEPS),
            "--epochs",
            "2",
            "--minibatch",
            "128",
        ],
        tmp_path,
    )
    # SAME_STEP autoreset: no extra step per episode, so 128 steps per sub-env end two episodes each.
    assert summary["frames"] == 2 * num_envs * steps
    assert summary["episodes"] == 2 * num_envs
    assert -5 * EPISODE_STEPS < summary["mean_return_last_batch"] < 0
