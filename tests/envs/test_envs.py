"""The Gymnasium environments: API conformance, native vector env vs sync, determinism, bad
input, pickling, and a short PPO run on the native engine."""

from __future__ import annotations

import pickle
import warnings

import cloudpickle
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

from suspension_gym import HALF_CAR_ID, QUARTER_CAR_ID

IDS = (HALF_CAR_ID, QUARTER_CAR_ID)
# Short, randomised episodes so that a few dozen steps cover several autoresets.
RANDOMISED = dict(episode_duration=0.2, road_class_choices=["A", "C", "E"], speed_kmh_range=(30.0, 110.0))


def random_actions(space: gym.spaces.Box, steps: int, seed: int) -> list[np.ndarray]:
    """Actions within and well beyond the bounds."""
    rng = np.random.default_rng(seed)
    lo, hi = space.low, space.high
    span = hi - lo
    return [(lo - 0.5 * span + 2.0 * span * rng.random(space.shape)).astype(np.float32) for _ in range(steps)]


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_env_checker(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped)
    check_env(gym.make(env_id, normalize_actions=True, observation_mode="full").unwrapped)


@pytest.mark.parametrize("env_id", IDS)
def test_sb3_env_checker_without_warnings(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id, normalize_actions=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env.unwrapped, warn=True)


def test_module_prefixed_id():
    env = gym.make("suspension_gym:suspension_gym/SemiActiveHalfCar-v0")
    assert env.unwrapped.observation_names[0] == "body_velocity_front"


def test_spaces_and_attributes():
    env = gym.make(HALF_CAR_ID)
    u = env.unwrapped
    assert env.action_space.dtype == np.float32 and env.observation_space.dtype == np.float32
    np.testing.assert_array_equal(env.action_space.low, [258.0, 324.0])
    np.testing.assert_array_equal(env.action_space.high, [2838.0, 3564.0])
    assert len(u.observation_names) == env.observation_space.shape[0] == 12
    assert u.params["sprung_mass"] == 730.0
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.float32 and info == {}
    assert u.state.shape == (8,)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert type(reward) is float and type(terminated) is bool and type(truncated) is bool
    q = gym.make(QUARTER_CAR_ID, normalize_actions=True, observation_mode="full")
    assert q.action_space.shape == (1,) and q.action_space.low[0] == -1.0
    assert q.observation_space.shape == (6 + 4 + 1,)


def test_episode_end_reports_metrics_in_info():
    env = gym.make(HALF_CAR_ID, episode_duration=0.5)
    env.reset(seed=1)
    for step in range(50):
        _, _, terminated, truncated, info = env.step(np.array([1290.0, 1620.0], dtype=np.float32))
        assert not terminated
        assert truncated == (step == 49)
        assert (info != {}) == truncated
    for key in (
        "iso_weighted_heave_rms",
        "pitch_acc_rms",
        "tyre_load_ratio_rms",
        "stroke_peak",
        "reward_heave",
        "reward_pitch",
        "reward_tyre",
        "reward_travel",
        "episode_return",
    ):
        assert np.isfinite(info[key]), key
    terms = sum(info[k] for k in ("reward_heave", "reward_pitch", "reward_tyre", "reward_travel"))
    assert terms == pytest.approx(info["episode_return"])
    assert info["episode_length"] == 50


def rollout(env, actions, seed):
    """Observations, rewards and flags of a vector env over `actions`, reset once with `seed`."""
    obs, _ = env.reset(seed=seed)
    record = [obs.copy()]
    for a in actions:
        obs, rew, term, trunc, _ = env.step(a)
        record.extend([obs.copy(), rew.copy(), term.copy(), trunc.copy()])
    return record


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_native_vector_env_matches_sync_bit_for_bit(env_id, threads, mode):
    n = 6
    native = gym.make_vec(
        env_id, num_envs=n, vectorization_mode="vector_entry_point", num_threads=threads, autoreset_mode=mode, **RANDOMISED
    )
    sync = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode}, **RANDOMISED)
    actions = random_actions(native.action_space, 75, seed=threads)
    a, b = rollout(native, actions, seed=123), rollout(sync, actions, seed=123)
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x.dtype == y.dtype
        np.testing.assert_array_equal(x, y)
    # Several episodes ended along the way.
    assert sum(int(r.sum()) for r in a[4::4]) >= 3 * n


def test_same_step_final_observation_matches_sync():
    kwargs = dict(num_envs=3, autoreset_mode=AutoresetMode.SAME_STEP, episode_duration=0.1)
    native = gym.make_vec(HALF_CAR_ID, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec(
        HALF_CAR_ID,
        vectorization_mode="sync",
        num_envs=3,
        vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP},
        episode_duration=0.1,
    )
    native.reset(seed=5)
    sync.reset(seed=5)
    action = np.tile(np.float32([1000.0, 1500.0]), (3, 1))
    for _ in range(10):
        _, _, _, trunc_a, info_a = native.step(action)
        _, _, _, trunc_b, info_b = sync.step(action)
    assert trunc_a.all() and trunc_b.all()
    for i in range(3):
        np.testing.assert_array_equal(info_a["final_obs"][i], info_b["final_obs"][i])
        assert info_a["final_info"]["episode_return"][i] == info_b["final_info"]["episode_return"][i]
    np.testing.assert_array_equal(info_a["_final_obs"], info_b["_final_obs"])


def test_vector_info_is_a_dict_of_arrays_with_masks():
    venv = gym.make_vec(HALF_CAR_ID, num_envs=4, vectorization_mode="vector_entry_point", episode_duration=0.1)
    venv.reset(seed=0)
    action = np.tile(np.float32([1290.0, 1620.0]), (4, 1))
    for step in range(10):
        _, _, _, truncated, info = venv.step(action)
        assert bool(info) == (step == 9)
    assert info["_iso_weighted_heave_rms"].tolist() == [True] * 4
    assert info["iso_weighted_heave_rms"].shape == (4,) and info["iso_weighted_heave_rms"].dtype == np.float64
    # NEXT_STEP: the next step resets, with zero reward.
    _, reward, terminated, truncated, info = venv.step(action)
    assert not reward.any() and not terminated.any() and not truncated.any() and info == {}
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP


def test_reset_mask_resets_only_the_selected():
    venv = gym.make_vec(HALF_CAR_ID, num_envs=3, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    action = np.tile(np.float32([2000.0, 2000.0]), (3, 1))
    for _ in range(5):
        obs, *_ = venv.step(action)
    mask = np.array([False, True, False])
    reset_obs, _ = venv.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(reset_obs[[0, 2]], obs[[0, 2]])
    assert not np.array_equal(reset_obs[1], obs[1])
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": np.array([0, 1, 0])})
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": np.zeros(3, dtype=bool)})


def test_determinism_and_entropy():
    actions = random_actions(gym.make(HALF_CAR_ID).action_space, 40, seed=0)

    def run(seed, **kwargs):
        env = gym.make(HALF_CAR_ID, **kwargs)
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for a in actions:
            out.append(env.step(a)[0])
        return np.array(out)

    a = run(7, road_class_choices=["B", "D"], speed_kmh_range=(40.0, 100.0))
    b = run(7, road_class_choices=["B", "D"], speed_kmh_range=(40.0, 100.0))
    c = run(8, road_class_choices=["B", "D"], speed_kmh_range=(40.0, 100.0))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    # The same env reset again with the same seed repeats itself.
    env = gym.make(HALF_CAR_ID)
    first = env.reset(seed=3)[0], env.step(actions[0])[0]
    second = env.reset(seed=3)[0], env.step(actions[0])[0]
    np.testing.assert_array_equal(first[1], second[1])
    # seed=None draws fresh entropy: two new envs drive different roads.
    x, y = run(None), run(None)
    assert not np.array_equal(x, y)


@pytest.mark.parametrize("bad", [[np.nan, 1000.0], [1000.0, np.inf], [1000.0, -np.inf]])
def test_non_finite_actions_raise_and_change_nothing(bad):
    env = gym.make(HALF_CAR_ID)
    ref = gym.make(HALF_CAR_ID)
    env.reset(seed=4)
    ref.reset(seed=4)
    good = np.float32([1500.0, 1700.0])
    env.step(good)
    ref.step(good)
    with pytest.raises(ValueError, match="action"):
        env.step(np.float32(bad))
    np.testing.assert_array_equal(env.unwrapped.state, ref.unwrapped.state)
    a, b = env.step(good), ref.step(good)
    np.testing.assert_array_equal(a[0], b[0])
    assert a[1] == b[1]


@pytest.mark.parametrize("bad", [np.zeros(3, np.float32), np.zeros((1, 2), np.float32), np.float32(1000.0), "x", [None, 1.0]])
def test_wrongly_shaped_or_typed_actions_raise(bad):
    env = gym.make(HALF_CAR_ID)
    env.reset(seed=0)
    before = env.unwrapped.state
    with pytest.raises(ValueError, match="action"):
        env.step(bad)
    np.testing.assert_array_equal(env.unwrapped.state, before)


def test_vector_bad_actions_change_nothing():
    venv = gym.make_vec(HALF_CAR_ID, num_envs=3, vectorization_mode="vector_entry_point")
    ref = gym.make_vec(HALF_CAR_ID, num_envs=3, vectorization_mode="vector_entry_point")
    venv.reset(seed=1)
    ref.reset(seed=1)
    good = np.tile(np.float32([1000.0, 1000.0]), (3, 1))
    bad = good.copy()
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="action"):
        venv.step(bad)
    with pytest.raises(ValueError, match="action"):
        venv.step(good[:2])
    np.testing.assert_array_equal(venv.step(good)[0], ref.step(good)[0])


def test_lists_and_other_dtypes_are_accepted():
    env = gym.make(HALF_CAR_ID)
    ref = gym.make(HALF_CAR_ID)
    env.reset(seed=2)
    ref.reset(seed=2)
    a = env.step([1000, 2000])[0]
    b = ref.step(np.array([1000.0, 2000.0], dtype=np.float64))[0]
    np.testing.assert_array_equal(a, b)
    # Non-contiguous arrays are fine too.
    wide = np.float32([[1000.0, 0.0, 2000.0]])[0, ::2]
    c = gym.make(HALF_CAR_ID)
    c.reset(seed=2)
    np.testing.assert_array_equal(c.step(wide)[0], a)


def test_step_before_reset_raises():
    env = gym.make(HALF_CAR_ID, disable_env_checker=True).unwrapped
    with pytest.raises(ValueError, match="reset"):
        env.step(np.float32([1000.0, 1000.0]))
    venv = gym.make_vec(HALF_CAR_ID, num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match="reset"):
        venv.step(np.ones((2, 2), np.float32) * 1000)


def test_stepping_an_ended_episode_without_reset_raises():
    env = gym.make(HALF_CAR_ID, episode_duration=0.05)
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.float32([1000.0, 1000.0]))
    with pytest.raises(ValueError, match="reset"):
        env.step(np.float32([1000.0, 1000.0]))


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"road_class": "K"}, "road_class"),
        ({"speed_kmh": -5}, "speed_kmh"),
        ({"control_dt": 0.01, "physics_dt": 0.003}, "physics_dt"),
        ({"physics_dt": 0.1, "control_dt": 0.1}, "physics_dt"),
        ({"params": {"unsprung_mass_front": 0.0}}, "unsprung_mass_front"),
        ({"params": {"mass": 1.0}}, "mass"),
        ({"reward_weights": {"speed": 1.0}}, "speed"),
        ({"observation_mode": "camera"}, "observation_mode"),
        ({"road": "cobbles"}, "road"),
        ({"episode_duration": 0.0}, "episode_duration"),
        ({"damper_tau": -1.0}, "damper_tau"),
        ({"speed_kmh_range": (100.0, 50.0)}, "speed_kmh_range"),
        ({"road_class_choices": ["A", "Z"]}, "road_class_choices"),
        ({"num_threads": 2}, "num_threads"),
        ({"frobnicate": True}, "frobnicate"),
        ({"render_mode": "ascii"}, "render_mode"),
    ],
)
def test_invalid_kwargs_raise_value_error_naming_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name):
        gym.make(HALF_CAR_ID, **kwargs)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"num_threads": 0}, "num_threads"),
        ({"autoreset_mode": "whenever"}, "autoreset_mode"),
        ({"road_class": "X"}, "road_class"),
    ],
)
def test_invalid_vector_kwargs(kwargs, name):
    with pytest.raises(ValueError, match=name):
        gym.make_vec(HALF_CAR_ID, num_envs=2, vectorization_mode="vector_entry_point", **kwargs)


@pytest.mark.parametrize("dumps, loads", [(pickle.dumps, pickle.loads), (cloudpickle.dumps, cloudpickle.loads)])
def test_pickled_envs_continue_bit_identically(dumps, loads):
    actions = random_actions(gym.make(HALF_CAR_ID).action_space, 60, seed=9)
    env = gym.make(HALF_CAR_ID, **RANDOMISED).unwrapped
    env.reset(seed=11)
    for a in actions[:13]:
        env.step(a)
    clone = loads(dumps(env))
    np.testing.assert_array_equal(clone.state, env.state)
    for a in actions[13:]:
        x, y = env.step(a), clone.step(a)
        np.testing.assert_array_equal(x[0], y[0])
        assert x[1:4] == y[1:4] and x[4].keys() == y[4].keys()
        if x[2] or x[3]:
            np.testing.assert_array_equal(env.reset()[0], clone.reset()[0])

    venv = gym.make_vec(HALF_CAR_ID, num_envs=5, vectorization_mode="vector_entry_point", num_threads=2, **RANDOMISED)
    batch = [np.tile(a, (5, 1)) for a in actions]
    venv.reset(seed=3)
    for a in batch[:17]:
        venv.step(a)
    vclone = loads(dumps(venv))
    assert vclone.num_threads == 2
    for a in batch[17:]:
        x, y = venv.step(a), vclone.step(a)
        for u, v in zip(x[:4], y[:4]):
            np.testing.assert_array_equal(u, v)


def test_sb3_vecenv_trains_ppo_with_vecnormalize_and_vecmonitor():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from suspension_gym.sb3 import SB3VecEnv

    venv = gym.make_vec(
        HALF_CAR_ID, num_envs=8, vectorization_mode="vector_entry_point", normalize_actions=True, episode_duration=1.0
    )
    env = VecNormalize(VecMonitor(SB3VecEnv(venv)))
    model = PPO("MlpPolicy", env, n_steps=128, batch_size=256, n_epochs=2, seed=0, device="cpu")
    model.learn(total_timesteps=3072)
    assert model.num_timesteps >= 3072
    # VecMonitor saw whole episodes.
    assert len(model.ep_info_buffer) > 0
    obs = env.reset()
    actions, _ = model.predict(obs, deterministic=True)
    assert actions.shape == (8, 2)


def test_sb3_vecenv_terminal_observation_and_truncation_flag():
    from suspension_gym.sb3 import SB3VecEnv

    for mode in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
        venv = gym.make_vec(
            HALF_CAR_ID, num_envs=2, vectorization_mode="vector_entry_point", episode_duration=0.05, autoreset_mode=mode
        )
        env = SB3VecEnv(venv)
        env.seed(0)
        obs = env.reset()
        for _ in range(5):
            obs, rewards, dones, infos = env.step(np.tile(np.float32([1000.0, 1000.0]), (2, 1)))
        assert dones.all() and rewards.dtype == np.float32
        for info in infos:
            assert info["TimeLimit.truncated"] is True
            assert info["terminal_observation"].shape == (12,)
            assert "iso_weighted_heave_rms" in info["episode_metrics"]
        # The returned observation already belongs to the next episode.
        assert not np.array_equal(obs[0], infos[0]["terminal_observation"])
