"""The training CLI as a user runs it: every algorithm trains, exports and reloads; its options,
defaults, warnings and errors."""

from __future__ import annotations

import json
import pathlib
import pickle
import signal
import subprocess
import sys
import time

import gymnasium as gym
import numpy as np
import pytest

from suspension_gym import ENV_IDS, HALF_CAR_ID, benchmark, data, train

REPOSITORY = pathlib.Path(__file__).resolve().parents[2]
#: A run of a few hundred steps on short episodes.
TINY = [
    "--timesteps",
    "400",
    "--n-envs",
    "4",
    "--n-steps",
    "64",
    "--batch-size",
    "64",
    "--n-epochs",
    "2",
    "--learning-starts",
    "100",
    "--off-policy-batch-size",
    "64",
    "--buffer-size",
    "2000",
    "--net",
    "16,16",
    "--eval-every",
    "0",
    "--eval-episodes",
    "2",
    "--env-kwarg",
    "episode_duration=0.5",
    "--no-progress",
]


def _observations(n: int = 48) -> np.ndarray:
    import gymnasium as gym

    venv = gym.make_vec(
        HALF_CAR_ID,
        num_envs=n // 2,
        vectorization_mode="vector_entry_point",
        num_threads=1,
        normalize_actions=True,
        episode_duration=0.5,
        road_class="D",
    )
    obs, _ = venv.reset(seed=list(range(n // 2)))
    for _ in range(25):
        obs, *_ = venv.step(np.zeros((n // 2, 2), dtype=np.float32))
    noise = np.random.default_rng(2).normal(size=obs.shape) * np.std(obs, axis=0) * 3
    return np.concatenate([obs, obs + noise]).astype(np.float32)


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_each_algorithm_trains_exports_and_reloads(algo, tmp_path, capsys):
    import stable_baselines3 as sb3

    out = tmp_path / algo
    assert train.main(["--algo", algo, "--out", str(out), *TINY]) == 0
    assert "warning" not in capsys.readouterr().err
    record = json.loads((out / "training_record.json").read_text())
    assert record["algo"] == algo and record["gradient_updates"] > 0 and record["warnings"] == []
    assert record["arguments"]["learning_starts"] == 100
    model = getattr(sb3, algo.upper()).load(out / "model.zip", device="cpu")
    with open(out / "vecnormalize.pkl", "rb") as f:
        vecnormalize = pickle.load(f)
    obs = _observations()
    expected, _ = model.predict(vecnormalize.normalize_obs(obs), deterministic=True)
    exported = benchmark.load_agent(out)
    assert exported.path.name == "policy.npz" and exported.algorithm == algo.upper()
    np.testing.assert_allclose(exported.predict(obs)[0], expected, atol=1e-5)
    reloaded = benchmark.load_agent(out / "model.zip")
    assert reloaded.algorithm == algo.upper()
    np.testing.assert_allclose(reloaded.predict(obs)[0], expected, atol=1e-5)
    result = benchmark.evaluate(exported, HALF_CAR_ID, {"episode_duration": 0.5}, seeds=[1, 2])
    assert np.all(np.isfinite(result["return"]))


@pytest.mark.parametrize("algo", ["ppo", "cmaes"])
@pytest.mark.parametrize("model", ["quarter", "full"])
def test_every_model_trains_from_the_command_line(model, algo, tmp_path, capsys):
    """The half car is the default (above); the quarter and the full car train too, and the
    exported agent acts on its own model."""
    out = tmp_path / algo
    budget = ["--population", "4", "--episodes-per-candidate", "2"] if algo == "cmaes" else []
    assert train.main(["--algo", algo, "--env-id", ENV_IDS[model], "--out", str(out), *TINY, *budget]) == 0
    agent = benchmark.load_agent(out)
    env = gym.make(ENV_IDS[model], episode_duration=0.2, **agent.env_kwargs_for(ENV_IDS[model]))
    obs, _ = env.reset(seed=0)
    assert agent.predict(obs[None])[0].shape == (1, env.unwrapped.facts.n_dampers)


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_a_run_killed_with_sigkill_resumes_from_its_last_checkpoint_to_its_total(algo, tmp_path):
    out = tmp_path / "run"
    total = 6_000
    argv = ["--algo", algo, *TINY, "--timesteps", str(total), "--checkpoint-every", "1000", "--eval-every", "1500"]
    argv += ["--out", str(out)]
    command = [sys.executable, "-m", "suspension_gym.train", *argv]
    run = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    pointer = out / "checkpoint.json"
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and run.poll() is None:
        if pointer.exists() and json.loads(pointer.read_text())["timesteps"] >= 2000:
            break
        time.sleep(0.05)
    run.send_signal(signal.SIGKILL)
    assert run.wait() == -signal.SIGKILL, "the run finished before it could be killed: give it more steps"
    killed_at = json.loads(pointer.read_text())["timesteps"]
    assert not (out / "training_record.json").exists()
    assert train.main(["--resume", str(out)]) == 0
    record = json.loads((out / "training_record.json").read_text())
    assert total <= record["timesteps"] < total + 1000
    assert [r["timesteps"] for r in record["resumed"]] == [killed_at]
    assert record["command"][3:] == argv, "the record is the run's own command"
    # The evaluations before the kill are kept, those after it added: one every 1500 steps.
    assert [e["timesteps"] // 1500 for e in record["evaluations"]] == list(range(1, total // 1500 + 1))
    assert not pointer.exists() and not list(out.glob("checkpoint-*")), "a finished run keeps no checkpoint"
    agent = benchmark.load_agent(out)
    assert agent.algorithm == algo.upper()
    with pytest.raises(SystemExit):
        train.main(["--resume", str(out)])  # finished


def test_resume_refuses_other_arguments_and_a_directory_without_checkpoint(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        train.main(["--resume", str(tmp_path)])
    assert exit_info.value.code == 2 and "has no checkpoint.json" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        train.main(["--resume", str(tmp_path), "--timesteps", "10"])
    assert exit_info.value.code == 2 and "give no other (got --timesteps)" in capsys.readouterr().err


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_a_run_without_any_gradient_update_warns(algo, tmp_path, capsys):
    out = tmp_path / algo
    argv = ["--algo", algo, "--out", str(out), *TINY, "--timesteps", "200", "--learning-starts", "10000"]
    assert train.main(argv) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "without any gradient update" in err and "--learning-starts 10000" in err
    record = json.loads((out / "training_record.json").read_text())
    assert record["gradient_updates"] == 0
    assert len(record["warnings"]) == 1 and "without any gradient update" in record["warnings"][0]


def test_help_shows_every_default():
    run = subprocess.run([sys.executable, "-m", "suspension_gym.train", "--help"], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0
    text = " ".join(run.stdout.split())
    assert " ".join(train.__doc__.split()[:8]) in text
    for action in train.build_parser()._actions:
        if action.dest == "help":
            continue
        if action.default is None:
            assert "(default: " in " ".join(action.help.split()), action.dest
        else:
            assert f"(default: {action.default})" in text, action.dest
    for option in ("--learning-starts", "--overwrite", "--algo"):
        assert option in text
    assert "(default: 24000000)" in text and "(default: 10000)" in text


def test_the_training_cli_runs_as_a_module_and_every_shipped_recipe_parses():
    run = subprocess.run(
        [sys.executable, "-m", "suspension_gym.train", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPOSITORY.parent,
    )
    assert run.returncode == 0 and "usage: suspension-gym-train" in run.stdout and "--learning-starts" in run.stdout
    # The command in each shipped agent's record is a valid command line of today's CLI.
    records = sorted(data.agents_dir().glob("*/training_record.json"))
    assert records
    for record in records:
        command = json.loads(record.read_text())["command"]
        arguments = command[command.index("suspension_gym.train") + 1 :]
        train.build_parser().parse_args(arguments)


def test_the_default_out_is_a_new_run_directory(tmp_path, monkeypatch):
    shipped = data.agents_dir() / "ppo_half_car" / "model.zip"
    before = shipped.read_bytes() if shipped.exists() else None
    monkeypatch.chdir(tmp_path)
    tiny = [a for a in TINY]
    assert train.main(tiny) == 0
    assert train.main(tiny) == 0
    runs = sorted((tmp_path / "runs").iterdir())
    assert len(runs) == 2 and all(r.name.startswith("ppo_half_") for r in runs)
    for run in runs:
        assert (run / "model.zip").exists() and (run / "policy.npz").exists()
        assert json.loads((run / "training_record.json").read_text())["arguments"]["out"] == str(run.resolve())
    assert not (tmp_path / "agents").exists()
    if before is not None:
        assert shipped.read_bytes() == before


def test_an_out_holding_a_model_is_refused_without_overwrite(tmp_path, capsys):
    out = tmp_path / "mine"
    assert train.main(["--out", str(out), *TINY]) == 0
    first = (out / "model.zip").read_bytes()
    with pytest.raises(SystemExit) as exit_info:
        train.main(["--out", str(out), *TINY, "--seed", "1"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "already holds a model.zip" in err and "--overwrite" in err
    assert (out / "model.zip").read_bytes() == first
    assert train.main(["--out", str(out), *TINY, "--seed", "1", "--overwrite"]) == 0
    assert json.loads((out / "training_record.json").read_text())["seed"] == 1


def test_training_and_benchmark_seeds_have_one_definition(capsys):
    assert train.SEED_BASE is benchmark.SEED_BASE
    with pytest.raises(SystemExit):
        train.main(["--seed", str(train.EVAL_SEED - 2), "--n-envs", "4"])
    assert "argument --seed" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv",
    [
        ["--algo", "dqn"],
        ["--net", "64,x"],
        ["--timesteps", "0"],
        ["--env-kwarg", "normalize_actions=false"],
        ["--env-kwarg", "speed_kmh"],
        ["--learning-starts", "-1"],
        ["--algo", "cmaes", "--population", "1"],
        ["--algo", "cmaes", "--sigma", "0"],
        ["--algo", "cmaes", "--residual-law", "clipped_lqr", "--env-kwarg", 'reward_weights={"heave": 2.0}'],
        ["--algo", "cmaes", "--env-kwarg", "speed_kmh=-5"],
    ],
    ids=lambda a: " ".join(a),
)
def test_invalid_values_are_usage_errors(argv, tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        train.main(["--out", str(tmp_path / "out"), *argv])
    assert exit_info.value.code == 2 and "error:" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("residual_law", [None, "clipped_lqg"])
def test_cmaes_trains_exports_and_its_evaluations_are_the_benchmarks(residual_law, tmp_path, capsys):
    """--algo cmaes (no torch): the exported policy.npz acts as the searched network, and the
    validation return in the record is what the benchmark's evaluation gives on the same seeds."""
    out = tmp_path / "cmaes"
    argv = ["--algo", "cmaes", "--out", str(out), *TINY, "--population", "4", "--episodes-per-candidate", "3"]
    argv += ["--timesteps", "1200", "--eval-every", "300", "--eval-episodes", "3", "--keep-best", "--net", "8"]
    if residual_law:
        argv += ["--residual-law", residual_law]
    assert train.main(argv) == 0
    captured = capsys.readouterr()
    assert "generations of 4" in captured.out and "eval at" in captured.err
    record = json.loads((out / "training_record.json").read_text())
    assert record["algo"] == "cmaes" and record["population"] == 4 and record["generations"] >= 2
    assert record["timesteps"] >= 1200 and record["parameters"] == 12 * 8 + 8 + 8 * 2 + 2
    assert "cma" in record["versions"] and not (out / "model.zip").exists()
    assert len(record["evaluations"]) == record["generations"]
    agent = benchmark.load_agent(out)
    assert agent.algorithm == "CMA-ES" and agent.normalize_actions
    kwargs = {**train.DEFAULT_ENV_KWARGS, "episode_duration": 0.5}
    seeds = list(range(train.EVAL_SEED, train.EVAL_SEED + 3))
    result = benchmark.evaluate(agent, HALF_CAR_ID, kwargs, seeds=seeds)
    np.testing.assert_allclose(result["return"].mean(), record["final_evaluation"]["mean_return"], rtol=1e-6)
    if residual_law:
        assert record["law_evaluation"]["mean_return"] < 0 and agent.residual is not None


def test_the_es_network_starts_at_the_law_and_exports_exactly():
    from suspension_gym.training import cmaes as es

    network = es.Network(12, (8, 4), 2)
    theta = network.initial(np.random.default_rng(0))
    assert theta.size == network.parameter_count == 12 * 8 + 8 + 8 * 4 + 4 + 4 * 2 + 2
    obs = _observations()
    mean, var = obs.mean(axis=0), obs.var(axis=0)
    x = es.standardise(obs, mean, var)
    assert np.all(network.population_outputs([theta], x[None])[0] == 0.0)  # the output layer starts at zero
    theta = theta + np.random.default_rng(1).normal(size=theta.size)
    exported = network.export(theta, mean, var)
    np.testing.assert_allclose(exported.act(obs), network.population_outputs([theta], x[None])[0], atol=1e-6)


def test_a_cmaes_run_is_reproducible_from_its_seed(tmp_path):
    """The recorded command of a shipped CMA-ES agent reproduces it: the same seed gives the same
    policy.npz, and another seed another one."""
    base = ["--algo", "cmaes", *TINY, "--population", "4", "--episodes-per-candidate", "2", "--net", "4"]
    base += ["--timesteps", "800", "--residual-law", "clipped_lqr"]
    for name, seed in (("a", "3"), ("b", "3"), ("c", "4")):
        assert train.main([*base, "--seed", seed, "--out", str(tmp_path / name)]) == 0
    policies = {name: np.load(tmp_path / name / "policy.npz") for name in "abc"}
    for key in policies["a"].files:
        np.testing.assert_array_equal(policies["a"][key], policies["b"][key])
    assert not np.array_equal(policies["a"]["w1"], policies["c"]["w1"])
