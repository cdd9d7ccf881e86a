"""Residual control (suspension_gym.residual): a zero correction is the law exactly, whatever the
env kind and autoreset mode; a correction moves the command by scale * correction, clipped; a
stateful law is told where episodes start; bad values are refused by name; residual agents
train, load, refuse to act unbound and are evaluated through their law."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from suspension_gym import HALF_CAR_ID, QUARTER_CAR_ID, baselines, benchmark, residual

SHORT = {"episode_duration": 0.3, "road_class": "C", "speed_kmh": 70.0}


def _vector(env_id: str, n: int, law: str, mode: AutoresetMode = AutoresetMode.NEXT_STEP, **kwargs):
    return gym.make_vec(
        env_id,
        num_envs=n,
        vectorization_mode="vector_entry_point",
        num_threads=1,
        autoreset_mode=mode,
        **{**SHORT, **baselines.required_env_kwargs(law), "normalize_actions": True, **kwargs},
    )


def _run(venv, act, steps: int, seed: int = 3):
    """Observations and rewards over `steps` steps, `act(obs, starts)` choosing the actions."""
    obs, _ = venv.reset(seed=seed)
    observations, rewards = [obs.copy()], []
    for _ in range(steps):
        obs, reward, *_ = venv.step(act(obs))
        observations.append(obs.copy())
        rewards.append(reward.copy())
    return np.array(observations), np.array(rewards)


@pytest.mark.parametrize("env_id", [HALF_CAR_ID, QUARTER_CAR_ID])
@pytest.mark.parametrize("law", ["clipped_lqr", "clipped_lqg", "skyhook_on_off"])
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_a_zero_correction_is_the_law_across_autoresets(env_id, law, mode):
    # Episodes of 0.3 s: 75 steps cover three episodes and two autoresets per row.
    n, steps = 3, 75
    plain = _vector(env_id, n, law, mode)
    policy = baselines.make(law, plain, gains="tuned" if law != "skyhook_on_off" else "thesis")
    state = {"pending": np.zeros(n, dtype=bool), "done": np.ones(n, dtype=bool)}

    def law_actions(obs):
        # Tell the law where episodes start, as the wrapper does.
        actions, _ = policy.predict(obs, episode_start=state["done"])
        return actions

    obs, _ = plain.reset(seed=3)
    expected_obs, expected_rewards = [obs.copy()], []
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = plain.step(law_actions(obs))
        done = terminated | truncated
        if mode == AutoresetMode.NEXT_STEP:
            state["done"], state["pending"] = state["pending"], done
        else:
            state["done"] = done
        expected_obs.append(obs.copy())
        expected_rewards.append(reward.copy())
    gains = "tuned" if law != "skyhook_on_off" else "thesis"
    wrapped = residual.VectorResidualAction(_vector(env_id, n, law, mode), law, gains=gains, scale=0.5)
    width = wrapped.single_action_space.shape[0]
    got_obs, got_rewards = _run(wrapped, lambda obs: np.zeros((n, width), dtype=np.float32), steps)
    np.testing.assert_array_equal(got_obs, np.array(expected_obs))
    np.testing.assert_array_equal(got_rewards, np.array(expected_rewards))


@pytest.mark.parametrize("scale", [0.25, 1.0, 2.0])
def test_a_correction_moves_the_command_by_scale_times_it_clipped(scale):
    n = 4
    wrapped = residual.VectorResidualAction(_vector(HALF_CAR_ID, n, "clipped_lqr"), "clipped_lqr", scale=scale)
    twin = _vector(HALF_CAR_ID, n, "clipped_lqr")
    law = baselines.make("clipped_lqr", twin, gains="tuned")
    rng = np.random.default_rng(0)
    obs, _ = wrapped.reset(seed=5)
    twin_obs, _ = twin.reset(seed=5)
    for _ in range(40):
        correction = rng.uniform(-1, 1, size=(n, 2)).astype(np.float32)
        base, _ = law.predict(twin_obs)
        command = np.clip(base.astype(np.float64) + scale * correction, -1, 1).astype(np.float32)
        np.testing.assert_array_equal(wrapped.base_command(), base)
        obs, reward, *_ = wrapped.step(correction)
        twin_obs, twin_reward, *_ = twin.step(command)
        np.testing.assert_array_equal(obs, twin_obs)
        np.testing.assert_array_equal(reward, twin_reward)


def test_the_single_env_wrapper_is_the_vector_wrappers_row():
    single = residual.ResidualAction(
        gym.make(HALF_CAR_ID, **SHORT, observation_mode="full", normalize_actions=True), "clipped_lqr", scale=0.5
    )
    vector = residual.VectorResidualAction(_vector(HALF_CAR_ID, 1, "clipped_lqr"), "clipped_lqr", scale=0.5)
    obs, _ = single.reset(seed=9)
    vobs, _ = vector.reset(seed=9)
    np.testing.assert_array_equal(obs, vobs[0])
    rng = np.random.default_rng(1)
    for _ in range(70):
        correction = rng.uniform(-1, 1, size=2).astype(np.float32)
        obs, reward, terminated, truncated, _ = single.step(correction)
        vobs, vreward, *_ = vector.step(correction[None, :])
        np.testing.assert_array_equal(obs, vobs[0])
        assert reward == vreward[0]
        if terminated or truncated:
            break
    with pytest.raises(ValueError, match="invalid `action`"):
        single.step(np.array([np.nan, 0.0], dtype=np.float32))
    with pytest.raises(ValueError, match="invalid `action`"):
        single.step(np.zeros(3, dtype=np.float32))


def test_the_wrapper_goes_through_the_sb3_adapter_with_partial_resets():
    pytest.importorskip("stable_baselines3")
    from suspension_gym.sb3 import SB3VecEnv

    n = 3
    sb3_env = SB3VecEnv(residual.VectorResidualAction(_vector(HALF_CAR_ID, n, "clipped_lqg"), "clipped_lqg"))
    sb3_env.seed(3)
    obs = sb3_env.reset()
    returns, episode = np.zeros(n), []
    for _ in range(150):
        obs, rewards, dones, infos = sb3_env.step(np.zeros((n, 2), dtype=np.float32))
        returns += rewards
        for i in np.flatnonzero(dones):
            episode.append(infos[i]["episode_metrics"]["episode_return"])
    # The same law run directly by the benchmark's evaluation on each row's first episode.
    direct = benchmark.evaluate("clipped_lqg:tuned", HALF_CAR_ID, SHORT, seeds=[3, 4, 5])
    np.testing.assert_allclose(sorted(episode[:3]), sorted(direct["return"]), rtol=1e-6)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"law": "nope"}, "invalid `law`"),
        ({"law": "clipped_lqr", "gains": "best"}, "invalid `gains`"),
        ({"law": "clipped_lqr", "scale": 0.0}, "invalid `scale`"),
        ({"law": "clipped_lqr", "scale": 2.5}, "invalid `scale`"),
        ({"law": "clipped_lqr", "scale": float("nan")}, "invalid `scale`"),
    ],
)
def test_bad_specs_are_refused_by_name(kwargs, message):
    with pytest.raises(ValueError, match=message):
        residual.ResidualSpec(**kwargs)


def test_an_env_without_normalised_actions_is_refused():
    venv = gym.make_vec(HALF_CAR_ID, num_envs=2, vectorization_mode="vector_entry_point", observation_mode="full")
    with pytest.raises(ValueError, match="normalize_actions=True"):
        residual.VectorResidualAction(venv, "clipped_lqr")


@pytest.mark.parametrize("env_id", [HALF_CAR_ID, QUARTER_CAR_ID])
def test_a_residual_agent_trains_loads_and_is_evaluated_through_its_law(env_id, tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    from test_train import TINY

    from suspension_gym import train

    out = tmp_path / "residual"
    argv = ["--env-id", env_id, "--out", str(out), *TINY, "--residual-law", "clipped_lqr", "--residual-scale", "0.3"]
    argv += ["--eval-every", "200", "--keep-best"]
    assert train.main(argv) == 0
    assert "the law alone: mean return" in capsys.readouterr().err
    assert not (out / "best").exists()
    record = json.loads((out / "training_record.json").read_text())
    assert record["residual"] == {"law": "clipped_lqr", "gains": "tuned", "scale": 0.3, "params": {}}
    assert record["env_kwargs"]["observation_mode"] == "full" and record["law_evaluation"]["mean_return"] < 0
    assert len(record["evaluations"]) >= 1 and record["selected"]
    agent = benchmark.load_agent(out)
    assert agent.residual == residual.ResidualSpec("clipped_lqr", "tuned", 0.3)
    env = gym.make(env_id, episode_duration=0.5, **agent.env_kwargs_for(env_id))
    obs, _ = env.reset(seed=1)
    with pytest.raises(ValueError, match="residual agent"):
        agent.predict(obs)
    bound = agent.bind(env)
    law = baselines.make("clipped_lqr", env, gains="tuned")
    correction, _ = agent.outputs(obs)
    command, _ = bound.predict(obs)
    expected = np.clip(law.predict(obs)[0].astype(np.float64) + 0.3 * correction, -1, 1).astype(np.float32)
    np.testing.assert_array_equal(command, expected)
    # The benchmark evaluates it through its law; a zero network would reproduce the law.
    result = benchmark.evaluate(agent, env_id, {"episode_duration": 0.5}, seeds=[1, 2])
    law_result = benchmark.evaluate("clipped_lqr:tuned", env_id, {"episode_duration": 0.5}, seeds=[1, 2])
    assert np.all(np.isfinite(result["return"])) and not np.array_equal(result["return"], law_result["return"])


def test_a_conflicting_observation_mode_is_a_usage_error(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    from suspension_gym import train

    with pytest.raises(SystemExit):
        train.main(["--out", str(tmp_path / "x"), "--residual-law", "clipped_lqr", "--env-kwarg", "observation_mode=sensors"])
    assert "needs observation_mode='full'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        train.main(["--out", str(tmp_path / "x"), "--residual-law", "clipped_lqr", "--residual-scale", "3"])
    assert "invalid `scale`" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        train.main(["--out", str(tmp_path / "x"), "--keep-best", "--eval-every", "0"])
    assert "--keep-best" in capsys.readouterr().err
