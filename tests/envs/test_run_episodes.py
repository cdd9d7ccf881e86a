"""`SemiActiveVectorEnv.run_episodes`: whole episodes under a baseline law stepped in Rust give
bit for bit what the benchmark's Python loop (one `step` and one `predict` per control step)
gives, in `benchmark.evaluate`'s results, for every law of every model at both gains, on the
bump, with sensor noise and delay, the asymmetric damper, road preview and drawn roads; a policy
of another env, an env not just reset and one that does not autoreset are refused, and change
nothing."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from suspension_gym import ENV_IDS, HALF_CAR_ID, baselines
from suspension_gym.benchmark import evaluation
from suspension_gym.benchmark.robustness import SENSOR_NOISE


def make(env_id: str, law: str, kwargs: dict, rows: int, gains: str = "thesis"):
    venv = gym.make_vec(
        env_id,
        num_envs=rows,
        vectorization_mode="vector_entry_point",
        num_threads=1,
        **kwargs,
        **baselines.required_env_kwargs(law),
    )
    return venv, baselines.make(law, venv, gains=gains)


class PythonLoop:
    """A law that is not a ``baselines.Policy``: ``evaluate`` steps it with the Python loop."""

    def __init__(self, law: baselines.Policy) -> None:
        self.law = law
        self.env_kwargs = law.env_kwargs

    def predict(self, observation):
        return self.law.predict(observation)


def episodes(env_id: str, law: str, kwargs: dict, seeds: list[int], gains: str, python: bool) -> dict:
    """``benchmark.evaluate``'s result for the law (a fresh one each time), stepped in Rust or,
    with `python`, by the Python loop."""
    _, policy = make(env_id, law, kwargs, len(seeds), gains)
    kwargs = {**kwargs, **baselines.required_env_kwargs(law)}
    return evaluation.evaluate(PythonLoop(policy) if python else policy, env_id, kwargs, seeds, record_actions=True)


def python_loop(env_id: str, law: str, kwargs: dict, seeds: list[int], gains: str = "thesis") -> dict:
    return episodes(env_id, law, kwargs, seeds, gains, python=True)


def rust_loop(env_id: str, law: str, kwargs: dict, seeds: list[int], gains: str = "thesis") -> dict:
    return episodes(env_id, law, kwargs, seeds, gains, python=False)


def assert_same(fast: dict, slow: dict) -> None:
    assert list(fast) == list(slow)
    for key, values in slow.items():
        values, other = np.asarray(values), np.asarray(fast[key])
        assert values.dtype == other.dtype, key
        assert np.array_equal(other, values, equal_nan=values.dtype.kind in "fc"), key


@pytest.mark.parametrize("env_id", sorted(ENV_IDS.values()))
def test_every_law_of_every_model_steps_the_python_loops_episodes(env_id):
    kwargs = {"road_class_choices": ["A", "D"], "speed_kmh_range": [30.0, 110.0], "episode_duration": 1.0}
    for law in baselines.names_for({}):
        for gains in ("thesis", "tuned"):
            seeds = [3, 4, 5, 6, 7]
            assert_same(rust_loop(env_id, law, kwargs, seeds, gains), python_loop(env_id, law, kwargs, seeds, gains))


@pytest.mark.parametrize(
    "kwargs",
    [
        {"road": "bump", "speed_kmh": 100.0, "travel_limit": 0.04},
        {
            "road_class": "D",
            "speed_kmh": 90.0,
            "episode_duration": 1.0,
            **{"observation_noise": SENSOR_NOISE, "observation_delay": 2},
        },
        {"road_class": "C", "speed_kmh": 60.0, "episode_duration": 1.0, "damper_model": "asymmetric", "compression_ratio": 0.5},
        {"road_class": "C", "speed_kmh": 60.0, "episode_duration": 1.0, "preview_distance": 3.0},
    ],
    ids=["bump-short-travel", "noise-and-delay", "asymmetric", "preview"],
)
def test_the_episodes_are_the_python_loops_in_every_configuration(kwargs):
    seeds = list(range(11, 20))
    preview = ["clipped_preview_lqr"] if "preview_distance" in kwargs else []
    for law in ("skyhook_on_off", "clipped_lqr", "clipped_lqg", *preview):
        fast, slow = rust_loop(HALF_CAR_ID, law, kwargs, seeds), python_loop(HALF_CAR_ID, law, kwargs, seeds)
        assert_same(fast, slow)


def test_the_env_steps_on_as_usual_after_the_episodes():
    venv, policy = make(HALF_CAR_ID, "skyhook_on_off", {"episode_duration": 0.2}, 3)
    venv.reset(seed=0)
    result = venv.unwrapped.run_episodes(policy.native)
    assert "actions" not in result and result["return"].shape == (3,)
    actions = np.zeros((3, 2), dtype=np.float32)
    # NEXT_STEP: the rows that ended at the episodes' last step are reset by this one ...
    _, rewards, terminated, truncated, _ = venv.step(actions)
    assert not (terminated | truncated).any() and not rewards.any()
    # ... and the next one steps their new episodes.
    _, rewards, terminated, truncated, _ = venv.step(actions)
    assert not (terminated | truncated).any() and (rewards < 0).all()


def test_a_policy_of_another_env_and_an_env_not_just_reset_are_refused_and_change_nothing():
    venv, policy = make(HALF_CAR_ID, "skyhook_on_off", {"episode_duration": 0.2}, 2)
    native = venv.unwrapped
    _, quarter = make(ENV_IDS["quarter"], "skyhook_on_off", {}, 2)
    _, normalised = make(HALF_CAR_ID, "skyhook_on_off", {"normalize_actions": True}, 2)
    _, full = make(HALF_CAR_ID, "skyhook_on_off", {"observation_mode": "full"}, 2)
    venv.reset(seed=0)
    state = native.state(0)
    for other, what in ((quarter, "with 1 dampers"), (normalised, "in \\[-1, 1\\]"), (full, "tire_deflection_rear\\] with 2")):
        with pytest.raises(ValueError, match=f"invalid `policy`: acts on the observation .*{what}"):
            native.run_episodes(other.native)
        assert np.array_equal(native.state(0), state)
    first = native.run_episodes(policy.native)
    with pytest.raises(ValueError, match="needs every sub-environment just reset; call reset"):
        native.run_episodes(policy.native)
    venv.reset(seed=0)
    venv.step(np.zeros((2, 2), dtype=np.float32))
    with pytest.raises(ValueError, match="just reset"):
        native.run_episodes(policy.native)
    venv.reset(seed=0)
    assert np.array_equal(native.run_episodes(policy.native)["return"], first["return"])
    disabled, law = make(HALF_CAR_ID, "skyhook_on_off", {"autoreset_mode": AutoresetMode.DISABLED}, 2)
    disabled.reset(seed=0)
    with pytest.raises(ValueError, match="invalid `autoreset_mode`: .* got DISABLED"):
        disabled.unwrapped.run_episodes(law.native)


def test_a_stateful_law_starts_every_call_afresh():
    """The clipped LQG's filter: with sensor noise its rows do not look "at rest" at a reset,
    so only the call's own reset restarts them; the same seeds give the same episodes twice."""
    kwargs = {"road_class": "D", "speed_kmh": 90.0, "episode_duration": 0.5, "observation_noise": SENSOR_NOISE}
    venv, policy = make(HALF_CAR_ID, "clipped_lqg", kwargs, 3)
    venv.reset(seed=[1, 2, 3])
    first = venv.unwrapped.run_episodes(policy.native)["return"]
    venv.reset(seed=[1, 2, 3])
    assert np.array_equal(venv.unwrapped.run_episodes(policy.native)["return"], first)
