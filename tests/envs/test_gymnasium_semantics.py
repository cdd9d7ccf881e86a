"""Gymnasium semantics as real clients rely on them: episode length, seeds and roads, keyword
errors, autoreset modes, reset options, info types, get_attr / set_attr, and the clients
themselves (TorchRL's GymWrapper and GymEnv)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import suspension_gym
from suspension_gym import HALF_CAR_ID, QUARTER_CAR_ID, _core, baselines, roads
from suspension_gym.envs.facts import ENGINE_FACTS
from suspension_gym.errors import UnexpectedKeywordError

pytestmark = pytest.mark.gymnasium_compat

MODES = ("sync", "async", "vector_entry_point")


def keyword_names(kind: str) -> list[str]:
    """The keywords an environment kind takes, from the core's table."""
    return [name for name, _, _ in _core.env_keywords(kind)]


def rollout(venv: gym.vector.VectorEnv, steps: int, seed: int = 11) -> list[tuple]:
    """Observations, rewards, flags and episode infos of `steps` steps under fixed actions."""
    rng = np.random.default_rng(seed)
    low, high = venv.single_action_space.low, venv.single_action_space.high
    obs, _ = venv.reset(seed=seed)
    out = [(obs.copy(),)]
    for _ in range(steps):
        actions = rng.uniform(low, high, size=(venv.num_envs, len(low))).astype(np.float32)
        obs, reward, terminated, truncated, info = venv.step(actions)
        episode = {k: np.asarray(v) for k, v in info.items() if not k.startswith("_") and k != "episode"}
        out.append((obs.copy(), reward.astype(np.float64), terminated.copy(), truncated.copy(), episode))
    venv.close()
    return out


def assert_same(a: list[tuple], b: list[tuple]) -> None:
    assert len(a) == len(b)
    for step, (x, y) in enumerate(zip(a, b)):
        for k, (u, v) in enumerate(zip(x[:4], y[:4])):
            np.testing.assert_array_equal(u, v, err_msg=f"step {step}, item {k}")
        if len(x) > 4:
            assert x[4].keys() == y[4].keys(), step
            for key in x[4]:
                np.testing.assert_array_equal(x[4][key], y[4][key], err_msg=f"step {step}, {key}")
                assert x[4][key].dtype == y[4][key].dtype, key


@pytest.mark.parametrize(
    "kwargs, steps",
    [
        ({"episode_duration": 0.3}, 70),
        ({"road_class": "B", "speed_kmh": 80, "max_episode_steps": 15}, 40),
        ({"episode_duration": 0.2, "max_episode_steps": 35}, 80),  # longer than episode_duration
        ({"speed_kmh_range": [40.0, 90.0], "road_class_choices": ["A", "D"], "max_episode_steps": 12}, 30),
    ],
)
def test_every_vectorization_mode_gives_the_same_episodes(kwargs, steps):
    runs = {mode: rollout(gym.make_vec(HALF_CAR_ID, num_envs=3, vectorization_mode=mode, **kwargs), steps) for mode in MODES}
    assert_same(runs["vector_entry_point"], runs["sync"])
    assert_same(runs["vector_entry_point"], runs["async"])
    # The episode metrics are there at every last step, in every mode.
    native = runs["vector_entry_point"]
    ends = [s for s, x in enumerate(native[1:], 1) if x[3].any() or x[2].any()]
    assert ends, "no episode ended"
    for s in ends:
        assert "iso_weighted_heave_rms" in native[s][4] and native[s][4]["episode_length"].dtype == np.int64


def test_gym_make_max_episode_steps_is_the_episode_length_with_its_metrics():
    for steps in (7, 1500):
        env = gym.make(QUARTER_CAR_ID, max_episode_steps=steps, episode_duration=0.1)
        assert env.unwrapped.episode_steps == steps
        env.reset(seed=0)
        for k in range(steps):
            _, _, terminated, truncated, info = env.step(env.action_space.low)
            assert truncated == (k == steps - 1) and not terminated
        assert info["episode_length"] == steps and isinstance(info["episode_length"], int)
        assert np.isfinite(info["iso_weighted_heave_rms"])
    # max_episode_steps=-1 is gymnasium's "no TimeLimit": the env's own duration.
    assert gym.make(QUARTER_CAR_ID, max_episode_steps=-1, episode_duration=0.5).unwrapped.episode_steps == 50
    # Passed to the class directly, as to the vector env.
    assert suspension_gym.envs.SemiActiveHalfCarEnv(max_episode_steps=9).episode_steps == 9


def front_wheel_road(env_id: str, seed: int, **kwargs) -> tuple[np.ndarray, np.ndarray, float]:
    """(distance of the front wheel from the road's start (m), road height under it (m), speed
    in km/h) at every physics step of the first episode after reset(seed)."""
    env = gym.make(env_id, **kwargs).unwrapped
    env.reset(seed=seed)
    env.set_trace(True)
    for _ in range(env.episode_steps):
        _, _, _, _, info = env.step(env.action_space.low)
    trace = env.take_trace()
    # On a random road the rear wheel starts at the road's start, the front one a wheelbase on.
    start = env.params["cg_to_front_axle"] + env.params["cg_to_rear_axle"] if env.model == "half" else 0.0
    return start + info["speed_kmh"] / 3.6 * trace["t"], trace["road"][:, 0], info["speed_kmh"]


@pytest.mark.parametrize("env_id", [QUARTER_CAR_ID, HALF_CAR_ID])
def test_a_seed_names_a_road_whatever_the_speed_or_duration(env_id):
    dx = 0.05
    profile = roads.iso8608(road_class="C", length=400.0, dx=dx, seed=21)
    grid = np.arange(len(profile)) * dx
    seen = []
    for kwargs in (
        {"speed_kmh": 60, "episode_duration": 2.0},
        {"speed_kmh": 61, "episode_duration": 2.0},
        {"speed_kmh": 60, "episode_duration": 7.0},
        {"speed_kmh": 140, "episode_duration": 1.0},
        {"speed_kmh_range": [40.0, 100.0], "episode_duration": 3.0},
        {"speed_kmh": 60, "max_episode_steps": 333},
    ):
        x, height, speed = front_wheel_road(env_id, 21, road_class="C", **kwargs)
        # The road under the front wheel is the seed's profile, linearly interpolated.
        np.testing.assert_allclose(height, np.interp(x, grid, profile), rtol=0, atol=1e-12, err_msg=str(kwargs))
        seen.append(speed)
    assert 40.0 <= seen[4] <= 100.0 and min(abs(seen[4] - s) for s in (60.0, 61.0)) > 0.5  # drawn
    # Another seed, another road; another class, the same road scaled.
    x, other, _ = front_wheel_road(env_id, 22, road_class="C", speed_kmh=60, episode_duration=1.0)
    assert not np.allclose(other, np.interp(x, grid, profile))
    x, rougher, _ = front_wheel_road(env_id, 21, road_class="E", speed_kmh=60, episode_duration=1.0)
    np.testing.assert_allclose(rougher, 4.0 * np.interp(x, grid, profile), rtol=1e-12, atol=1e-15)


def test_the_road_of_a_seed_is_the_same_in_simulate_and_roads():
    res = suspension_gym.simulate(model="quarter", road_class="D", seed=4, speed_kmh=50, duration=3.0, dt=1e-3)
    profile = roads.iso8608(road_class="D", length=60.0, dx=0.05, seed=4)
    x = res["t"] * 50 / 3.6
    np.testing.assert_allclose(res["road"][:, 0], np.interp(x, np.arange(len(profile)) * 0.05, profile), atol=1e-12)
    longer = roads.iso8608(road_class="D", length=600.0, dx=0.05, seed=4)
    np.testing.assert_array_equal(longer[: len(profile)], profile)


@pytest.mark.parametrize(
    "make, kind",
    [
        (lambda **kw: gym.make(HALF_CAR_ID, **kw), "single"),
        (lambda **kw: gym.make(QUARTER_CAR_ID, **kw), "single"),
        (lambda **kw: gym.make_vec(HALF_CAR_ID, num_envs=2, vectorization_mode="vector_entry_point", **kw), "vector"),
    ],
)
def test_unknown_keywords_raise_type_and_value_error_listing_what_is_accepted(make, kind):
    with pytest.raises(UnexpectedKeywordError) as caught:
        make(frameskip=4)
    error = caught.value
    assert isinstance(error, TypeError) and isinstance(error, ValueError)
    message = str(error)
    assert "unexpected keyword argument 'frameskip'" in message
    accepted = message.split("accepted: ")[1].split(" was raised")[0].split(", ")
    assert accepted == keyword_names(kind)
    assert {"bump_height", "bump_length", "bump_start", "max_episode_steps", "render_mode"} <= set(accepted)
    assert ({"num_threads", "autoreset_mode", "num_envs", "copy"} <= set(accepted)) == (kind == "vector")
    # What the single env does not take is unexpected there, not a silent success.
    if kind == "single":
        with pytest.raises(UnexpectedKeywordError, match="'num_threads'"):
            make(num_threads=2)


def test_simulate_and_roads_reject_unknown_keywords_the_same_way():
    for call, name in (
        (lambda: suspension_gym.simulate(bogus=1), "simulate()"),
        (lambda: roads.iso8608(road_length=3.0), "roads.iso8608()"),
    ):
        with pytest.raises(TypeError, match=rf"{name.replace('(', '[(]').replace(')', '[)]')} got an unexpected"):
            call()


def test_keywords_documented_are_the_keywords_parsed():
    # Every keyword the tables list reaches a parser that takes it: None means "the default" to
    # the engine, and the Python classes take render_mode, num_envs and copy themselves.
    import inspect

    from suspension_gym.envs import SemiActiveSuspensionEnv
    from suspension_gym.envs.vector import SemiActiveVectorEnv

    classes = {"single": SemiActiveSuspensionEnv, "vector": SemiActiveVectorEnv}
    for kind, cls in classes.items():
        python_side = set(inspect.signature(cls.__init__).parameters) - {"self", "kwargs"}
        engine = (
            _core.SingleEngine if kind == "single" else lambda model, entropy, **kw: _core.VectorEngine(model, 1, entropy, **kw)
        )
        for name in keyword_names(kind):
            if name in python_side:
                continue
            engine("half", 0, **{name: None})
        assert python_side <= set(keyword_names(kind)), kind


def test_road_errors_name_the_callers_keyword():
    with pytest.raises(ValueError, match="invalid `dx`"):
        roads.iso8608(dx=0.5)
    with pytest.raises(ValueError, match="invalid `road_dx`"):
        gym.make(HALF_CAR_ID, road_dx=0.5)
    with pytest.raises(ValueError, match="invalid `seed`"):
        roads.iso8608(seed=-1)
    with pytest.raises(ValueError, match="invalid `seed`"):
        suspension_gym.simulate(seed=-1)
    with pytest.raises(ValueError, match="invalid `length`"):
        roads.iso8608(length=1e12)


def test_disabled_autoreset_needs_a_masked_reset_like_gymnasium():
    kwargs = {"episode_duration": 0.05, "autoreset_mode": AutoresetMode.DISABLED}
    native = gym.make_vec(HALF_CAR_ID, num_envs=3, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec(
        HALF_CAR_ID,
        num_envs=3,
        vectorization_mode="sync",
        vector_kwargs={"autoreset_mode": AutoresetMode.DISABLED},
        episode_duration=0.05,
    )
    assert native.metadata["autoreset_mode"] == AutoresetMode.DISABLED
    actions = np.full((3, 2), 1500.0, dtype=np.float32)
    for env in (native, sync):
        env.reset(seed=[5, 6, 7])
    for _ in range(5):
        a = native.step(actions)
        b = sync.step(actions)
        for x, y in zip(a[:4], b[:4]):
            np.testing.assert_array_equal(x, y)
    assert a[3].all() and "iso_weighted_heave_rms" in a[4]
    before = native.unwrapped.state(1).copy()
    with pytest.raises(ValueError, match="reset"):
        native.step(actions)
    np.testing.assert_array_equal(native.unwrapped.state(1), before)
    mask = np.array([True, True, True])
    obs_native, _ = native.reset(options={"reset_mask": mask})
    obs_sync, _ = sync.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(obs_native, obs_sync)
    np.testing.assert_array_equal(native.step(actions)[1], sync.step(actions)[1])


def test_reset_options_are_checked_and_counts_are_integers():
    env = gym.make(HALF_CAR_ID, episode_duration=0.02)
    with pytest.raises(ValueError, match="unknown key 'reset_mask'"):
        env.reset(options={"reset_mask": [True]})
    env.reset(options={})
    venv = gym.make_vec(HALF_CAR_ID, num_envs=2, vectorization_mode="vector_entry_point", episode_duration=0.02)
    with pytest.raises(ValueError, match="unknown key 'mask'; accepted: reset_mask"):
        venv.reset(options={"mask": np.array([True, False])})
    venv.reset(seed=0)
    venv.step(np.zeros((2, 2), np.float32))
    _, _, _, truncated, info = venv.step(np.zeros((2, 2), np.float32))
    assert truncated.all()
    assert info["episode_length"].dtype == np.int64 and info["episode_length"].tolist() == [2, 2]
    assert info["iso_weighted_heave_rms"].dtype == np.float64


def test_get_attr_and_set_attr_follow_gymnasium():
    native = gym.make_vec(HALF_CAR_ID, num_envs=3, vectorization_mode="vector_entry_point", speed_kmh=70)
    sync = gym.make_vec(HALF_CAR_ID, num_envs=3, vectorization_mode="sync", speed_kmh=70)
    native.reset(seed=1)
    sync.reset(seed=1)
    # Every engine fact (declared once, envs.facts.ENGINE_FACTS) and the spaces, one per
    # sub-environment, the same through the native env as through gymnasium's sync one.
    for name in (*ENGINE_FACTS, "action_space", "observation_space"):
        a, b = native.get_attr(name), sync.get_attr(name)
        assert isinstance(a, tuple) and len(a) == 3, name
        if name == "observation_layout":
            a, b = [x.names for x in a], [x.names for x in b]
        if name.endswith("_bounds"):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=name)
        else:
            assert a == b, name
    for x, y in zip(native.get_attr("state"), sync.get_attr("state")):
        np.testing.assert_array_equal(x, y)
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        native.get_attr("nope")
    with pytest.raises(AttributeError, match="cannot set 'reward_weights'.*make a new environment"):
        native.set_attr("reward_weights", {"heave": 2.0})
    assert native.call("model") == ("half",) * 3


def test_baselines_read_public_facts_of_every_vector_env_kind():
    actions = {}
    obs = None
    for mode in MODES:
        venv = gym.make_vec(HALF_CAR_ID, num_envs=2, vectorization_mode=mode, observation_mode="full")
        obs, _ = venv.reset(seed=3)
        actions[mode] = baselines.make("clipped_lqr", venv).predict(obs)[0]
        venv.close()
    np.testing.assert_array_equal(actions["async"], actions["vector_entry_point"])
    np.testing.assert_array_equal(actions["sync"], actions["vector_entry_point"])
    with pytest.raises(ValueError, match="not a suspension_gym environment"):
        baselines.make("passive", gym.make("CartPole-v1"))


def test_simulate_designs_the_clipped_lqr_and_takes_its_2d_gain():
    designed = suspension_gym.simulate(controller="clipped_lqr", road="bump", duration=1.0, dt=1e-3)
    gain = baselines.lqr_gain("half", suspension_gym.vehicle_params("half"))
    assert gain.shape == (2, 8)
    given = suspension_gym.simulate(controller="clipped_lqr", lqr_gain=gain, road="bump", duration=1.0, dt=1e-3)
    np.testing.assert_array_equal(designed["damping"], given["damping"])
    assert designed["damping"].std() > 0
    with pytest.raises(ValueError, match=r"lqr_gain.*\(2, 8\)"):
        suspension_gym.simulate(controller="clipped_lqr", lqr_gain=gain.T)
    quarter = suspension_gym.simulate(model="quarter", controller="clipped_lqr", road="bump", duration=1.0, dt=1e-3)
    assert np.isfinite(quarter["metrics"]["heave_acc_rms"])


def test_sb3_adapter_steps_through_gymnasium_transforms_and_refuses_the_rest():
    pytest.importorskip("stable_baselines3")
    from gymnasium.wrappers.vector import RecordEpisodeStatistics, TransformObservation, TransformReward

    from suspension_gym.sb3 import SB3VecEnv

    def make():
        return gym.make_vec(HALF_CAR_ID, num_envs=2, vectorization_mode="vector_entry_point", episode_duration=0.03)

    plain = SB3VecEnv(make())
    wrapped = SB3VecEnv(TransformReward(TransformObservation(make(), lambda o: 2.0 * o), lambda r: 10.0 * r))
    for env in (plain, wrapped):
        env.seed(4)
    obs_plain, obs_wrapped = plain.reset(), wrapped.reset()
    np.testing.assert_array_equal(obs_wrapped, 2.0 * obs_plain)
    actions = np.full((2, 2), 1000.0, dtype=np.float32)
    for _ in range(3):
        obs_plain, rew_plain, done_plain, info_plain = plain.step(actions)
        obs_wrapped, rew_wrapped, done_wrapped, info_wrapped = wrapped.step(actions)
        np.testing.assert_allclose(obs_wrapped, 2.0 * obs_plain)
        np.testing.assert_allclose(rew_wrapped, 10.0 * rew_plain, rtol=1e-6)
    assert done_plain.all() and done_wrapped.all()
    np.testing.assert_allclose(info_wrapped[0]["terminal_observation"], 2.0 * info_plain[0]["terminal_observation"])
    assert isinstance(info_plain[0]["episode_metrics"]["episode_length"], int)
    with pytest.raises(ValueError, match="RecordEpisodeStatistics is none of them"):
        SB3VecEnv(RecordEpisodeStatistics(make()))


@pytest.mark.parametrize("mode", [AutoresetMode.SAME_STEP, AutoresetMode.DISABLED])
def test_torchrl_gym_wrapper_passes_its_spec_check_over_the_native_vector_env(mode):
    pytest.importorskip("torchrl", reason="TorchRL is in the dev extra")
    from torchrl.envs import GymWrapper
    from torchrl.envs.utils import check_env_specs

    venv = gym.make_vec(
        HALF_CAR_ID, num_envs=4, vectorization_mode="vector_entry_point", autoreset_mode=mode, episode_duration=0.1
    )
    env = GymWrapper(venv)
    assert tuple(env.batch_size) == (4,)
    check_env_specs(env)
    rollout = env.rollout(25, break_when_any_done=False)
    assert rollout["next", "done"].any()
    reward = rollout["next", "reward"].numpy()
    assert np.all(np.isfinite(reward)) and np.all(reward <= 0)


def test_torchrl_gym_env_makes_the_registered_id():
    pytest.importorskip("torchrl", reason="TorchRL is in the dev extra")
    from torchrl.envs import GymEnv
    from torchrl.envs.utils import check_env_specs

    env = GymEnv(HALF_CAR_ID, episode_duration=0.2)  # TorchRL retries without frameskip
    check_env_specs(env)
    assert env.rollout(30)["next", "done"].any()


def test_road_around_the_car_is_the_seeds_road():
    env = gym.make(HALF_CAR_ID, road_class="D", speed_kmh=72).unwrapped
    env.reset(seed=8)
    for _ in range(25):
        env.step(env.action_space.low)
    wheelbase = env.params["cg_to_front_axle"] + env.params["cg_to_rear_axle"]
    offsets = np.array([-wheelbase, -1.0, 0.0, 3.5, 20.0])
    heights, travelled = env.road_around(offsets)
    assert travelled == pytest.approx(25 * 0.01 * 72 / 3.6)
    profile = roads.iso8608(road_class="D", length=100.0, dx=0.05, seed=8)
    expected = np.interp(wheelbase + travelled + offsets, np.arange(len(profile)) * 0.05, profile)
    np.testing.assert_allclose(heights, expected, atol=1e-12)
    venv = gym.make_vec(HALF_CAR_ID, num_envs=2, vectorization_mode="vector_entry_point", road_class="D")
    venv.reset(seed=7)  # sub-environment 1 is seeded 8: the same road, at its start
    heights, travelled = venv.unwrapped.road_around(1, offsets)
    assert travelled == 0.0
    np.testing.assert_allclose(heights, np.interp(wheelbase + offsets, np.arange(len(profile)) * 0.05, profile), atol=1e-12)


@pytest.mark.parametrize(
    "kwargs, steps",
    [({}, 1000), ({"max_episode_steps": 50}, 50), ({"episode_duration": 2.0}, 200)],
    ids=["default", "make", "duration"],
)
def test_the_spec_states_the_episode_length_the_env_truncates_at(kwargs, steps):
    """A client that reads the horizon off ``env.spec.max_episode_steps`` gets the episode's length."""
    env = gym.make(HALF_CAR_ID, **kwargs)
    assert env.spec.max_episode_steps == env.unwrapped.spec.max_episode_steps == steps
    env.reset(seed=0)
    for step in range(1, steps + 1):
        *_, terminated, truncated, info = env.step(env.action_space.high)
        assert truncated == (step == steps) and not terminated
    assert info["episode_length"] == steps
    venv = gym.make_vec(HALF_CAR_ID, num_envs=2, vectorization_mode="vector_entry_point", **kwargs)
    assert venv.spec.max_episode_steps == venv.unwrapped.episode_steps == steps
    # Made again from its spec, the env is the same.
    assert gym.make(env.spec).unwrapped.episode_steps == steps
