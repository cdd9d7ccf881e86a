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
#: Noise on the velocities: an episode's first observation is then not all zeros, so a stateful
#: law cannot detect the start by itself and relies on the wrapper's flags.
NOISY = {"observation_noise": {"body_velocity": 0.01, "stroke_velocity": 0.01, "wheel_velocity": 0.01}}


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
    """Observations and rewards over `steps` steps, `act(obs)` choosing the actions; with
    DISABLED, the rows that ended are reset with reset_mask before the next step."""
    obs, _ = venv.reset(seed=seed)
    observations, rewards = [obs.copy()], []
    disabled = AutoresetMode(venv.metadata["autoreset_mode"]) == AutoresetMode.DISABLED
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = venv.step(act(obs))
        if disabled and (terminated | truncated).any():
            obs, _ = venv.reset(options={"reset_mask": terminated | truncated})
        observations.append(obs.copy())
        rewards.append(reward.copy())
    return np.array(observations), np.array(rewards)


@pytest.mark.parametrize("env_id", [HALF_CAR_ID, QUARTER_CAR_ID])
@pytest.mark.parametrize("law", ["clipped_lqr", "clipped_lqg", "skyhook_on_off"])
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED])
def test_a_zero_correction_is_the_law_across_autoresets(env_id, law, mode):
    """The law run by hand, restarted at each row's true first observation (the steps where a
    row's episode begins, known from the fixed episode length and the autoreset mode), against
    the wrapper with zero corrections, over noisy sensors."""
    # Episodes of 0.3 s (30 steps): 75 steps cover three episodes and two resets per row.
    n, steps, length = 3, 75, 30
    gains = "tuned" if law != "skyhook_on_off" else "thesis"
    plain = _vector(env_id, n, law, mode, **NOISY)
    policy = baselines.make(law, plain, gains=gains)
    # The observation after step k (k = 0: the reset's) is an episode's first when k is a
    # multiple of the episode length, one step later with NEXT_STEP (its reset step).
    offset = 1 if mode == AutoresetMode.NEXT_STEP else 0
    first = {0} | {e * (length + offset) for e in range(1, 4)}
    calls = {"k": 0}

    def law_actions(obs):
        start = calls["k"] in first
        calls["k"] += 1
        actions, _ = policy.predict(obs, episode_start=np.full(n, start))
        return actions

    expected_obs, expected_rewards = _run(plain, law_actions, steps)
    wrapped = residual.VectorResidualAction(_vector(env_id, n, law, mode, **NOISY), law, gains=gains, scale=0.5)
    width = wrapped.single_action_space.shape[0]
    got_obs, got_rewards = _run(wrapped, lambda obs: np.zeros((n, width), dtype=np.float32), steps)
    np.testing.assert_array_equal(got_obs, expected_obs)
    np.testing.assert_array_equal(got_rewards, expected_rewards)
    if law == "clipped_lqg":
        # Never told, the filter carries its estimate into the next episode (the noisy first
        # observation hides the start): the comparison above has teeth.
        unflagged_env = _vector(env_id, n, law, mode, **NOISY)
        unflagged = baselines.make(law, unflagged_env, gains=gains)
        _, stale_rewards = _run(unflagged_env, lambda obs: unflagged.predict(obs)[0], steps)
        assert np.array_equal(stale_rewards[:length], expected_rewards[:length])
        assert not np.array_equal(stale_rewards[length + offset :], expected_rewards[length + offset :])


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
    """SB3's adapter resets the rows that ended right away (reset_mask): every row's episodes,
    the later ones included, are those of the wrapper stepped directly, over noisy sensors."""
    pytest.importorskip("stable_baselines3")
    from suspension_gym.sb3 import SB3VecEnv

    n, steps = 3, 150

    def episode_returns(step):
        found = [[] for _ in range(n)]
        for _ in range(steps):
            dones, returns = step()
            for i in np.flatnonzero(dones):
                found[i].append(returns[i])
        return found

    sb3_env = SB3VecEnv(residual.VectorResidualAction(_vector(HALF_CAR_ID, n, "clipped_lqg", **NOISY), "clipped_lqg"))
    sb3_env.seed(3)
    sb3_env.reset()

    def sb3_step():
        _, _, dones, infos = sb3_env.step(np.zeros((n, 2), dtype=np.float32))
        return dones, {i: infos[i]["episode_metrics"]["episode_return"] for i in np.flatnonzero(dones)}

    direct_env = residual.VectorResidualAction(_vector(HALF_CAR_ID, n, "clipped_lqg", **NOISY), "clipped_lqg")
    direct_env.reset(seed=3)

    def direct_step():
        _, _, terminated, truncated, info = direct_env.step(np.zeros((n, 2), dtype=np.float32))
        dones = terminated | truncated
        return dones, {i: info["episode_return"][i] for i in np.flatnonzero(dones)}

    through_sb3, direct = episode_returns(sb3_step), episode_returns(direct_step)
    assert all(len(row) >= 4 for row in through_sb3)
    for row_sb3, row_direct in zip(through_sb3, direct, strict=True):
        k = min(len(row_sb3), len(row_direct))
        np.testing.assert_allclose(row_sb3[:k], row_direct[:k], rtol=1e-6)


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
    from suspension_gym import train
    from tests.training.test_train import TINY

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
    # The policy.npz alone (copied without its record) still knows its law.
    (tmp_path / "alone").mkdir()
    (tmp_path / "alone" / "policy.npz").write_bytes((out / "policy.npz").read_bytes())
    assert benchmark.load_agent(tmp_path / "alone" / "policy.npz").residual == agent.residual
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
