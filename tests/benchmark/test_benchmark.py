"""The benchmark's quick path, trained-agent evaluation and the training script's artefacts."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from suspension_gym import HALF_CAR_ID, baselines, benchmark, train


@pytest.fixture(scope="module")
def tiny_agent(tmp_path_factory):
    """A PPO agent trained for a few thousand steps by the training script."""
    out = tmp_path_factory.mktemp("agent")
    code = train.main(
        [
            "--timesteps",
            "4096",
            "--n-envs",
            "4",
            "--n-steps",
            "128",
            "--batch-size",
            "256",
            "--eval-every",
            "2048",
            "--eval-episodes",
            "2",
            "--env-kwarg",
            "episode_duration=1.0",
            "--out",
            str(out),
            "--no-progress",
        ]
    )
    assert code == 0
    return out


def test_training_writes_every_artefact(tiny_agent):
    for name in ("model.zip", "vecnormalize.pkl", "policy.npz", "training_record.json"):
        assert (tiny_agent / name).stat().st_size > 0, name
    record = json.loads((tiny_agent / "training_record.json").read_text())
    assert record["timesteps"] >= 4096 and record["algo"] == "ppo" and record["seed"] == 0
    assert record["env_kwargs"]["normalize_actions"] is True
    assert {"python", "stable_baselines3", "torch", "suspension_gym"} <= set(record["versions"])
    assert len(record["evaluations"]) >= 1 and "mean_return" in record["final_evaluation"]
    assert record["wall_time_s"] > 0 and "--timesteps" in record["command"]


def test_agent_evaluation_is_deterministic(tiny_agent):
    agent = benchmark.load_agent(tiny_agent)
    kwargs = {"road_class": "C", "speed_kmh": 60.0, "episode_duration": 1.0}
    a = benchmark.evaluate(agent, HALF_CAR_ID, kwargs, seeds=[7, 8, 9])
    b = benchmark.evaluate(benchmark.load_agent(tiny_agent), HALF_CAR_ID, kwargs, seeds=[7, 8, 9])
    np.testing.assert_array_equal(a["return"], b["return"])
    np.testing.assert_array_equal(a["iso_weighted_heave_rms"], b["iso_weighted_heave_rms"])
    assert np.all(np.isfinite(a["return"]))


def test_exported_policy_matches_the_sb3_model(tiny_agent):
    exported = benchmark.load_agent(tiny_agent)
    model = benchmark.load_agent(tiny_agent / "model.zip")
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(32, 12)).astype(np.float32) * np.float32([0.3, 1.0, 0.02, 1.0, 3.0] * 2 + [0.5, 0.5])
    np.testing.assert_allclose(exported.predict(obs)[0], model.predict(obs)[0], atol=1e-5)
    one, _ = exported.predict(obs[0])
    assert one.shape == (2,) and one.dtype == np.float32


def test_evaluate_takes_baseline_names_and_policies():
    kwargs = {"road_class": "B", "speed_kmh": 40.0, "episode_duration": 0.5}
    by_name = benchmark.evaluate("skyhook_on_off", HALF_CAR_ID, kwargs, seeds=[1, 2])
    import gymnasium as gym

    venv = gym.make_vec(HALF_CAR_ID, num_envs=2, vectorization_mode="vector_entry_point", **kwargs)
    by_policy = benchmark.evaluate(baselines.make("skyhook_on_off", venv), HALF_CAR_ID, kwargs, seeds=[1, 2])
    np.testing.assert_array_equal(by_name["return"], by_policy["return"])
    lqr = benchmark.evaluate("clipped_lqr", HALF_CAR_ID, kwargs, seeds=[1, 2])
    assert np.all(np.isfinite(lqr["return"]))


def test_quick_benchmark_writes_a_well_formed_report_and_plots(tiny_agent, tmp_path, capsys):
    out = tmp_path / "results"
    assert benchmark.main(["--quick", "--out", str(out), "--agent", str(tiny_agent)]) == 0
    printed = capsys.readouterr().out
    assert "passive" in printed and "mixed_sh_add" in printed
    with open(out / "summary.csv") as f:
        rows = list(csv.DictReader(f))
    names = baselines.names_for({})
    assert [r["policy"] for r in rows][: len(names)] == list(names)
    assert rows[-1]["policy"].startswith("agent:")
    for r in rows:
        assert float(r["ci_low"]) <= float(r["mean_reward"]) <= float(r["ci_high"])
        for key in ("iso_weighted_heave_rms", "pitch_acc_rms", "tyre_load_ratio_rms", "stroke_peak"):
            assert np.isfinite(float(r[key])) and float(r[key]) > 0
    passive = next(r for r in rows if r["policy"] == "passive")
    assert float(passive["mean_reward_vs_passive_pct"]) == 0.0
    with open(out / "episodes.csv") as f:
        episodes = list(csv.DictReader(f))
    # Two ISO seeds and one bump episode per policy.
    assert len(episodes) == 3 * len(rows)
    report = (out / "report.md").read_text()
    assert report.count("\n| ") >= len(rows) + 1 and "vs passive" in report
    for png in ("tradeoff.png", "metrics.png", "bump_response.png", "transmissibility.png"):
        data = (out / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, png
    suite = json.loads((out / "suite.json").read_text())
    assert len(suite["conditions"]) == 2
    # The report opens with the gap closed (the agent included), then the raw rewards; the
    # frontier is computed (a tiny one: three weightings) and drawn.
    assert report.index("## Gap closed") < report.index("## Reward and metrics") < report.index("## The comfort")
    gap_table = report.split("## Gap closed")[1].split("## Reward")[0]
    assert all(f"| {r['policy']} |" in gap_table for r in rows)
    assert float(passive["gap_closed"]) == 0.0 and float(passive["gap_closed_pooled"]) == 0.0
    for r in rows:
        assert float(r["gap_closed_ci_low"]) <= float(r["gap_closed"]) <= float(r["gap_closed_ci_high"]) <= 1.0
    with open(out / "bounds.csv") as f:
        bounds = list(csv.DictReader(f))
    assert len(bounds) == 3
    for b in bounds:
        mine = [e for e in episodes if e["condition"] == b["condition"] and e["seed"] == b["seed"]]
        assert len(mine) == len(rows) and float(b["bound_return"]) >= max(float(e["return"]) for e in mine)
    with open(out / "frontier.csv") as f:
        frontier = list(csv.DictReader(f))
    assert [float(f["alpha"]) for f in frontier] == [0.0, 0.5, 1.0]
    assert float(frontier[0]["iso_weighted_heave_rms"]) < float(frontier[-1]["iso_weighted_heave_rms"])
    with open(out / "gap_closed.csv") as f:
        assert len(list(csv.DictReader(f))) == 2 * len(rows)
    assert (out / "bounds").is_dir() and len(list((out / "bounds").glob("*.npz"))) == 3 + 3 * 2


def test_no_bound_runs_without_the_bounds(tmp_path):
    out = tmp_path / "results"
    assert (
        benchmark.main(["--quick", "--no-agent", "--no-plots", "--no-bound", "--policies", "skyhook_on_off", "--out", str(out)])
        == 0
    )
    report = (out / "report.md").read_text()
    assert "Gap closed" not in report and "## Reward and metrics" in report
    assert not (out / "bounds").exists() and not (out / "gap_closed.csv").exists()
    with open(out / "summary.csv") as f:
        assert "gap_closed" not in next(csv.DictReader(f))


def test_the_tradeoff_plot_draws_the_frontier_behind_the_points(tmp_path):
    results = benchmark.run_suite({"passive": "passive", "skyhook_on_off": "skyhook_on_off"}, benchmark.QUICK_SUITE)
    benchmark.compute_bounds(results, tmp_path / "bounds")
    from suspension_gym.benchmark import plots

    frontier = benchmark.frontier_rows(results)
    points = benchmark.frontier_points(results)
    assert [p["policy"] for p in points] == ["passive", "skyhook_on_off"]
    fig = plots.tradeoff_figure(points, "ISO C 60 km/h", frontier)
    ax = fig.axes[0]
    (line,) = ax.lines
    np.testing.assert_allclose(line.get_xdata(), [f["iso_weighted_heave_rms"] for f in frontier])
    assert line.get_zorder() < min(c.get_zorder() for c in ax.collections if len(c.get_offsets()) == 1)
    # Every policy lies beyond the frontier: no point below and left of the optimum it is closest to.
    for p in points:
        assert not any(
            p["iso_weighted_heave_rms"] < f["iso_weighted_heave_rms"] and p["tyre_load_ratio_rms"] < f["tyre_load_ratio_rms"]
            for f in frontier
        )
    plots.pyplot().close(fig)


def test_load_agent_rejects_a_missing_path(tmp_path):
    with pytest.raises(ValueError, match="path"):
        benchmark.load_agent(tmp_path / "nope")


def test_evaluate_refuses_empty_seeds():
    with pytest.raises(ValueError, match="seeds.*empty"):
        benchmark.evaluate("passive", HALF_CAR_ID, {"episode_duration": 0.5}, seeds=[])


# --- load_agent on any Stable-Baselines3 model.zip ----------------------------------------------

SB3_ALGORITHMS = ("PPO", "A2C", "SAC", "TD3")
TINY_ENV = {"episode_duration": 0.5, "road_class": "C", "speed_kmh": 60.0}


def _train_like_the_readme(algo: str, directory, normalize_actions: bool = True, vecnormalize: bool = True):
    """What a user following the README's SB3 workflow writes: model.save("dir/model") and
    VecNormalize.save("dir/vecnormalize.pkl"), a few hundred steps on a tiny config."""
    import gymnasium as gym
    import stable_baselines3 as sb3
    from stable_baselines3.common.vec_env import VecNormalize

    from suspension_gym.sb3 import SB3VecEnv

    venv = gym.make_vec(
        HALF_CAR_ID,
        num_envs=4,
        vectorization_mode="vector_entry_point",
        num_threads=1,
        normalize_actions=normalize_actions,
        **TINY_ENV,
    )
    env = VecNormalize(SB3VecEnv(venv)) if vecnormalize else SB3VecEnv(venv)
    kwargs = {"n_steps": 32} if algo in ("PPO", "A2C") else {"learning_starts": 64, "batch_size": 64, "buffer_size": 2000}
    if algo == "PPO":
        kwargs["batch_size"] = 64
    model = getattr(sb3, algo)("MlpPolicy", env, policy_kwargs={"net_arch": [16, 16]}, seed=0, device="cpu", **kwargs)
    model.learn(total_timesteps=300)
    directory.mkdir(parents=True, exist_ok=True)
    model.save(directory / "model")
    if vecnormalize:
        env.save(str(directory / "vecnormalize.pkl"))
    return model, env if vecnormalize else None


@pytest.fixture(scope="module")
def sb3_models(tmp_path_factory):
    """Per algorithm: (directory with model.zip and vecnormalize.pkl, model, VecNormalize)."""
    root = tmp_path_factory.mktemp("sb3")
    return {algo: (root / algo, *_train_like_the_readme(algo, root / algo)) for algo in SB3_ALGORITHMS}


def _observations(n: int = 48) -> np.ndarray:
    """Real observations of the half car on a rough road, plus scaled noise."""
    import gymnasium as gym

    venv = gym.make_vec(
        HALF_CAR_ID, num_envs=n // 2, vectorization_mode="vector_entry_point", num_threads=1, normalize_actions=True, **TINY_ENV
    )
    obs, _ = venv.reset(seed=list(range(n // 2)))
    for _ in range(20):
        obs, *_ = venv.step(np.zeros((n // 2, 2), dtype=np.float32))
    rng = np.random.default_rng(1)
    noise = rng.normal(size=obs.shape) * np.std(obs, axis=0) * 3
    return np.concatenate([obs, obs + noise]).astype(np.float32)


@pytest.mark.parametrize("with_record", [False, True], ids=["no-record", "record"])
@pytest.mark.parametrize("with_vecnormalize", [False, True], ids=["no-vecnormalize", "vecnormalize"])
@pytest.mark.parametrize("algo", SB3_ALGORITHMS)
def test_load_agent_reads_any_sb3_model_zip(sb3_models, tmp_path, algo, with_vecnormalize, with_record):
    import shutil

    source, model, vecnormalize = sb3_models[algo]
    directory = tmp_path / f"user_{algo.lower()}"
    directory.mkdir()
    shutil.copy(source / "model.zip", directory)
    if with_vecnormalize:
        shutil.copy(source / "vecnormalize.pkl", directory)
    if with_record:
        # The record says "ppo" whatever the model is: the algorithm must come from the zip.
        (directory / "training_record.json").write_text(
            json.dumps({"algo": "ppo", "env_id": HALF_CAR_ID, "env_kwargs": {"normalize_actions": True, **TINY_ENV}})
        )
    obs = _observations()
    expected_input = vecnormalize.normalize_obs(obs) if with_vecnormalize else obs
    expected, _ = model.predict(expected_input, deterministic=True)
    for path in (directory, directory / "model.zip"):
        agent = benchmark.load_agent(path)
        assert agent.algorithm == algo
        assert agent.observation_dim == 12 and agent.action_dim == 2 and agent.normalize_actions
        actions, _ = agent.predict(obs)
        np.testing.assert_allclose(actions, expected, atol=1e-6)
        assert agent.env_kwargs_for(HALF_CAR_ID) == {"normalize_actions": True} | (
            {} if with_record else {"observation_mode": "sensors"}
        )
    result = benchmark.evaluate(agent, HALF_CAR_ID, TINY_ENV, seeds=[3, 4])
    assert np.all(np.isfinite(result["return"])) and np.all(result["return"] < 0)


def test_load_agent_infers_raw_actions_from_the_action_space(tmp_path):
    """A model trained on damping in N*s/m (normalize_actions=False), no VecNormalize, no record."""
    model, _ = _train_like_the_readme("PPO", tmp_path / "raw", normalize_actions=False, vecnormalize=False)
    agent = benchmark.load_agent(tmp_path / "raw")
    assert not agent.normalize_actions
    assert agent.env_kwargs_for(HALF_CAR_ID) == {"normalize_actions": False, "observation_mode": "sensors"}
    obs = _observations()
    np.testing.assert_allclose(agent.predict(obs)[0], model.predict(obs, deterministic=True)[0], atol=1e-6)
    result = benchmark.evaluate(agent, HALF_CAR_ID, TINY_ENV, seeds=[5])
    assert np.isfinite(result["return"][0])
    low, high = model.action_space.low, model.action_space.high
    assert np.all(agent.predict(obs)[0] >= low) and np.all(agent.predict(obs)[0] <= high) and low[0] > 1.0


def test_load_agent_rejects_a_directory_without_a_policy(tmp_path):
    (tmp_path / "vecnormalize.pkl").write_bytes(b"")
    with pytest.raises(ValueError, match="neither a policy.npz .* nor a Stable-Baselines3 model.zip"):
        benchmark.load_agent(tmp_path)


def test_load_agent_rejects_a_zip_that_is_not_an_sb3_model(tmp_path):
    import zipfile

    with zipfile.ZipFile(tmp_path / "model.zip", "w") as archive:
        archive.writestr("readme.txt", "not a model")
    with pytest.raises(ValueError, match="not a Stable-Baselines3 model.zip"):
        benchmark.load_agent(tmp_path / "model.zip")
