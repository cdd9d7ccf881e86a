"""Each command without an optional dependency it reaches, as a user without that extra runs it:
a fresh interpreter in which the modules are not importable (a finder ahead of every other one
refuses them), the command given on its command line."""

from __future__ import annotations

import csv
import subprocess
import sys

import gymnasium as gym
import pytest

from suspension_gym import HALF_CAR_ID, extras

#: Runs `python -m MODULE ARGS...` with the modules of argv[1] (comma-separated) not importable.
WITHOUT = """
import runpy, sys
hidden = set(sys.argv[1].split(","))
class Uninstalled:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in hidden:
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None
sys.meta_path.insert(0, Uninstalled())
module, sys.argv = sys.argv[2], [sys.argv[2], *sys.argv[3:]]
runpy.run_module(module, run_name="__main__", alter_sys=True)
"""


def run_without(hidden: tuple[str, ...], module: str, *args: str, cwd: object = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", WITHOUT, ",".join(hidden), module, *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
    )


#: A benchmark of two laws on one short ISO and one bump condition, no bound.
SMALL_BENCHMARK = ("--quick", "--no-agent", "--no-bound", "--no-robustness", "--policies", "skyhook_on_off")


def test_the_benchmark_without_matplotlib_writes_its_tables_and_says_so_once(tmp_path):
    out = tmp_path / "out"
    run = run_without(("matplotlib", "adjustText"), "suspension_gym.benchmark", *SMALL_BENCHMARK, "--out", str(out))
    assert run.returncode == 0, run.stderr
    warning = 'no plots or clip, tables only: matplotlib, adjustText not installed (pip install "suspension-gym[benchmark]")'
    assert run.stderr.count(warning) == 1, run.stderr
    assert run.stderr.index(warning) < run.stderr.index("policies x"), "the check comes before the run"
    with open(out / "summary.csv") as f:
        policies = {row["policy"] for row in csv.DictReader(f)}
    assert policies == {"passive", "skyhook_on_off", "passive:tuned", "skyhook_on_off:tuned"}
    assert "## Reward and metrics" in (out / "report.md").read_text()
    assert not list(out.glob("*.png")) and not list(out.glob("*.mp4"))


def test_the_benchmark_without_moviepy_draws_the_plots_but_no_clip(tmp_path):
    out = tmp_path / "out"
    run = run_without(("moviepy",), "suspension_gym.benchmark", *SMALL_BENCHMARK, "--out", str(out))
    assert run.returncode == 0, run.stderr
    assert run.stderr.count('no bump clip: moviepy not installed (pip install "suspension-gym[render]")') == 1, run.stderr
    assert list(out.glob("*.png")) and not list(out.glob("*.mp4"))
    assert "bump_clip" not in (out / "report.md").read_text()


def test_a_trained_agent_without_stable_baselines3_is_refused_before_the_run(tmp_path):
    agent = tmp_path / "agent"
    agent.mkdir()
    (agent / "model.zip").write_bytes(b"")
    run = run_without(("stable_baselines3",), "suspension_gym.benchmark", "--quick", "--agent", str(agent))
    assert run.returncode == 2
    assert 'needs stable_baselines3, which is not installed: pip install "suspension-gym[train]"' in run.stderr
    assert "policies x" not in run.stderr


@pytest.mark.parametrize(
    ("hidden", "module", "args", "extra"),
    [
        (("stable_baselines3",), "suspension_gym.train", ("--timesteps", "100", "--out", "run"), "train"),
        (("cma",), "suspension_gym.train", ("--algo", "cmaes", "--timesteps", "100", "--out", "run"), "train"),
        (("minari",), "suspension_gym.datasets", ("test/skyhook-v0", "--episodes", "1"), "datasets"),
        (("grpc",), "suspension_gym.serve", ("--port", "0"), "serve"),
        (("dm_env_rpc",), "suspension_gym.serve", ("--port", "0"), "serve"),
        (("matplotlib",), "suspension_gym.training.curves", ("run", "--out", "out"), "benchmark"),
    ],
)
def test_every_command_names_the_extra_it_is_missing(hidden, module, args, extra, tmp_path):
    run = run_without(hidden, module, *args, cwd=tmp_path)
    assert run.returncode != 0
    assert f'needs {hidden[0]}, which is not installed: pip install "suspension-gym[{extra}]"' in run.stderr, run.stderr
    assert "Traceback" not in run.stderr
    assert not list(tmp_path.iterdir()), "nothing was written"


def test_rendering_without_pygame_says_which_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "pygame", None)
    env = gym.make(HALF_CAR_ID, render_mode="rgb_array")
    env.reset(seed=0)
    with pytest.raises(extras.MissingExtraError, match=r"rendering needs pygame.*suspension-gym\[render\]"):
        env.render()


def test_the_check_reports_only_what_is_missing():
    assert extras.missing("numpy", "a_module_nobody_has") == ("a_module_nobody_has",)
    assert extras.install_hint(["moviepy", "matplotlib", "pygame"]) == 'pip install "suspension-gym[benchmark,render]"'
    extras.require("nothing", "numpy")
