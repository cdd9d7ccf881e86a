"""The wheel as a user installs it: the one `make` built (target/wheel), in a fresh venv with the
benchmark's locked dependencies, run from an empty directory: the quick benchmark finds the tuned
gains and the shipped agents in the package data, not in the checkout."""

from __future__ import annotations

import csv
import pathlib
import subprocess
import sys

import pytest

from suspension_gym.policies.agents import SHIPPED_AGENTS

ROOT = pathlib.Path(__file__).resolve().parents[1]
WHEELS = sorted((ROOT / "target" / "wheel").glob("suspension_gym-*.whl"))
UV = ROOT / ".venv-tools" / "bin" / "uv"

pytestmark = pytest.mark.skipif(
    not (WHEELS and UV.exists()), reason="needs the wheel and uv that `make` builds and installs (make test runs it)"
)


def test_the_wheel_in_a_fresh_venv_runs_the_quick_benchmark_with_its_tuned_gains_and_agents(tmp_path):
    venv, work = tmp_path / "venv", tmp_path / "work"
    work.mkdir()
    subprocess.run([str(UV), "venv", "--quiet", "--python", sys.executable, str(venv)], check=True, timeout=120)
    python = venv / "bin" / "python"
    install = [str(UV), "pip", "install", "--quiet", "--python", str(python)]
    subprocess.run([*install, "-r", str(ROOT / "requirements" / "benchmark.txt"), str(WHEELS[-1])], check=True, timeout=600)
    where = subprocess.run(
        [str(python), "-c", "import suspension_gym; print(suspension_gym.__file__)"],
        cwd=work,
        capture_output=True,
        text=True,
        check=True,
    )
    package = pathlib.Path(where.stdout.strip()).parent
    assert package.is_relative_to(venv) and not package.is_relative_to(ROOT / "python")

    run = subprocess.run(
        [str(python), "-m", "suspension_gym.benchmark", "--quick", "--out", "out"],
        cwd=work,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert run.returncode == 0, run.stderr
    assert "thesis gains only" not in run.stderr and "no trained agent found" not in run.stderr
    agents = [agent.name for agent in SHIPPED_AGENTS]
    assert agents == ["ppo_half_car", "cmaes_residual_lqr_half_car", "cmaes_residual_lqg_half_car"] + [
        "cmaes_full_half_car",
        "cmaes_sensors_half_car",
        "cmaes_linear_force_full_half_car",
        "cmaes_linear_force_sensors_half_car",
    ]
    for agent in agents:
        assert f"'{agent}'" in run.stderr and str(package / "data" / "agents" / agent) in run.stderr
    with open(work / "out" / "summary.csv") as f:
        policies = [row["policy"] for row in csv.DictReader(f)]
    assert "clipped_lqr:tuned" in policies and "skyhook_on_off:tuned" in policies
    assert policies[-len(agents) :] == [f"agent:{agent}" for agent in agents]
    assert (work / "out" / "report.md").exists() and (work / "out" / "tradeoff.png").exists()
