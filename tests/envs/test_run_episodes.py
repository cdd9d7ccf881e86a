"""`SemiActiveVectorEnv.run_episodes`: whole episodes under a baseline law or a trained agent's
network stepped in Rust give bit for bit what the benchmark's Python loop (one `step` and one
`predict` per control step) gives, in `benchmark.evaluate`'s results, for every law of every
model at both gains, on the bump, with sensor noise and delay, the asymmetric damper, road
preview and drawn roads, and for every shipped agent on its track (residual agents and force
actions included); a policy of another env, an env not just reset and one that does not
autoreset are refused, and change nothing."""

from __future__ import annotations

import dataclasses
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from suspension_gym import ENV_IDS, HALF_CAR_ID, baselines, tracks
from suspension_gym.benchmark import evaluation
from suspension_gym.benchmark.robustness import SENSOR_NOISE
from suspension_gym.policies import agents, mlp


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


SHIPPED = [(name, agent) for name in tracks.NAMES for agent in tracks.get(name).agents]


@pytest.mark.parametrize(("track", "agent"), SHIPPED, ids=[f"{t}-{a.name}" for t, a in SHIPPED])
def test_every_shipped_agent_steps_the_python_loops_episodes(track, agent, monkeypatch):
    """On its track's environment (the realistic one's payload drawn per episode), short
    episodes of drawn roads."""
    spec = tracks.get(track)
    policy = agents.load_agent(agent)
    kwargs = {**spec.env_kwargs, "road_class_choices": ["B", "D"], "speed_kmh_range": [40.0, 100.0], "episode_duration": 1.0}
    venv = gym.make_vec(
        spec.env_id, num_envs=2, vectorization_mode="vector_entry_point", **kwargs, **policy.env_kwargs_for(spec.env_id)
    )
    assert agents.native_form(agents.acting_in(policy, venv)) is not None
    seeds = [5, 6, 7, 8]
    fast = evaluation.evaluate(policy, spec.env_id, kwargs, seeds, record_actions=True)
    with monkeypatch.context() as python:
        python.setattr(evaluation, "native_form", lambda policy: None)
        slow = evaluation.evaluate(policy, spec.env_id, kwargs, seeds, record_actions=True)
    assert_same(fast, slow)
    assert np.isfinite(fast["actions"]).all() and len(np.unique(fast["actions"])) > 10


def test_an_agents_network_acts_as_its_policy_file_defines_it():
    """``MlpPolicy.act`` (the network in Rust) against the format's formula in numpy, for a
    squashed ReLU network, single rows and batches; it pickles; invalid fields are refused
    naming the field."""
    rng = np.random.default_rng(0)
    layers = ((rng.normal(size=(5, 3)), rng.normal(size=5)), (rng.normal(size=(2, 5)), rng.normal(size=2)))
    policy = mlp.MlpPolicy(
        layers=layers,
        activation="ReLU",
        squash=True,
        obs_mean=rng.normal(size=3),
        obs_var=rng.uniform(0.5, 2.0, size=3),
        clip_obs=2.0,
        epsilon=1e-8,
        action_low=np.array([300.0, 300.0]),
        action_high=np.array([3000.0, 2500.0]),
        algorithm="test",
    )
    obs = rng.normal(size=(50, 3)).astype(np.float32) * 3
    x = np.clip((obs - policy.obs_mean) / np.sqrt(policy.obs_var + policy.epsilon), -2.0, 2.0)
    x = np.maximum(x @ layers[0][0].T + layers[0][1], 0.0) @ layers[1][0].T + layers[1][1]
    expected = (policy.action_low + (np.tanh(x) + 1.0) * 0.5 * (policy.action_high - policy.action_low)).astype(np.float32)
    assert np.array_equal(policy.act(obs), expected)
    relu_nan = dataclasses.replace(policy, obs_mean=np.zeros(3), obs_var=np.ones(3), epsilon=0.0, clip_obs=np.inf)
    assert np.isnan(relu_nan.act(np.array([np.nan, 0.0, 0.0]))).all()  # as numpy's maximum keeps NaN
    assert policy.act(obs[0]).shape == (2,) and np.array_equal(policy.act(obs[0]), policy.act(obs)[0])
    assert np.array_equal(pickle.loads(pickle.dumps(policy)).act(obs), policy.act(obs))
    for field, value, message in (
        ("activation", "GELU", "invalid `activation`: must be one of Tanh, ReLU, Identity"),
        ("obs_var", -np.ones(3), "invalid `obs_var`"),
        ("action_low", np.array([3500.0, 300.0]), "invalid `action_low`: must be finite and at most action_high"),
        ("layers", (layers[0],), "invalid `action_low`: the bounds must have one entry per output of the last layer"),
        ("layers", (layers[0], (layers[1][0].T, layers[1][1])), "invalid `layers\\[1\\]`"),
    ):
        with pytest.raises(ValueError, match=message):
            dataclasses.replace(policy, **{field: value})
    with pytest.raises(ValueError, match="invalid `observation`: must have shape \\(3,\\) or \\(N, 3\\)"):
        policy.act(np.zeros(4))


def numpy_formula(policy: mlp.MlpPolicy, obs: np.ndarray) -> np.ndarray:
    """The policy.npz format's actions in numpy (what ``MlpPolicy.act`` computed before it was
    evaluated in Rust)."""
    x = np.clip(
        (np.asarray(obs, dtype=np.float64) - policy.obs_mean) / np.sqrt(policy.obs_var + policy.epsilon),
        -policy.clip_obs,
        policy.clip_obs,
    )
    activation = {"Tanh": np.tanh, "ReLU": lambda v: np.maximum(v, 0.0), "Identity": lambda v: v}[policy.activation]
    for i, (weight, bias) in enumerate(policy.layers):
        x = x @ weight.T + bias
        if i + 1 < len(policy.layers):
            x = activation(x)
    if policy.squash:
        x = policy.action_low + (np.tanh(x) + 1.0) * 0.5 * (policy.action_high - policy.action_low)
    return np.clip(x, policy.action_low, policy.action_high).astype(np.float32)


@pytest.mark.parametrize("agent", [a for _, a in SHIPPED], ids=[a.name for _, a in SHIPPED])
def test_every_shipped_agents_network_acts_as_the_numpy_formula_bit_for_bit(agent):
    """On 2,000 rows around its observation statistics, as float32 (the environments') and as
    float64 observations."""
    policy = agents.load_agent(agent).network
    rng = np.random.default_rng(1)
    obs = rng.normal(size=(2000, policy.observation_dim)) * np.sqrt(policy.obs_var) * 2 + policy.obs_mean
    for rows in (obs.astype(np.float32), obs):
        assert np.array_equal(policy.act(rows), numpy_formula(policy, rows))


def test_a_network_of_another_env_and_misused_residual_keywords_are_refused_and_change_nothing():
    agent = agents.load_agent(tracks.get("ideal").agents[0])
    venv = gym.make_vec(HALF_CAR_ID, num_envs=2, vectorization_mode="vector_entry_point", observation_mode="full")
    native = venv.unwrapped
    venv.reset(seed=0)
    state = native.state(0)
    law = baselines.make("skyhook_on_off", venv)
    for call, message in (
        (lambda: native.run_episodes(agent.network.native), "invalid `policy`: is a network of 12 observations and 2 actions"),
        (lambda: native.run_episodes(law.native, law=law.native, scale=0.5), "invalid `law`: `law` and `scale` go together"),
        (lambda: native.run_episodes(agent.network.native, scale=0.5), "invalid `law`"),
        (lambda: native.run_episodes(object()), "invalid `policy`: must be a suspension_gym._core.Policy or NetworkPolicy"),
    ):
        with pytest.raises(ValueError, match=message):
            call()
        assert np.array_equal(native.state(0), state)
