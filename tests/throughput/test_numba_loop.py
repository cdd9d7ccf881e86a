"""The throughput benchmark's numba competitor (``benches.numba_loop``) does the engine's
physics: on the same roads under the same damping its observations, rewards (without the Wk
filter, which it leaves out) and states are the engine's bit for bit; it is deterministic and its
results do not depend on the number of threads."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import suspension_gym
from suspension_gym import _core

numba = pytest.importorskip("numba")
numba_loop = pytest.importorskip("benches.numba_loop")

#: The engine's reward without its heave term: the numba loop's heave term is the plain squared
#: heave acceleration, the engine's the Wk-weighted one.
NO_HEAVE = {"reward_weights": {"heave": 0.0}}


def actions_for(n: int, n_dampers: int, c_min, c_max) -> np.ndarray:
    """Constant damping, a different value per sub-environment, some beyond the range (clipped)."""
    lo, hi = np.asarray(c_min), np.asarray(c_max)
    fractions = np.linspace(-0.1, 1.1, n)[:, None] * np.ones(n_dampers)
    return (lo + fractions * (hi - lo)).astype(np.float32)


@pytest.mark.parametrize("model", ["half", "quarter"])
def test_the_loop_is_the_vector_env_bit_for_bit(model):
    n, steps, seed = 5, 300, 11
    venv = gym.make_vec(
        suspension_gym.ENV_IDS[model], num_envs=n, vectorization_mode="vector_entry_point", num_threads=1, **NO_HEAVE
    )
    obs_env, _ = venv.reset(seed=seed)
    loop = numba_loop.LOOPS[model](n, seed=seed, **NO_HEAVE)
    obs = loop.reset()
    np.testing.assert_array_equal(obs, obs_env)
    c_min, c_max = venv.unwrapped.damping_bounds
    actions = actions_for(n, len(c_min), c_min, c_max)
    for k in range(steps):
        obs_env, reward_env, terminated, truncated, _ = venv.step(actions)
        obs, reward = loop.step(actions)
        assert not terminated.any() and not truncated.any()
        np.testing.assert_array_equal(obs, obs_env, err_msg=f"observation at step {k + 1}")
        np.testing.assert_array_equal(reward, reward_env, err_msg=f"reward at step {k + 1}")
    for i in range(n):
        np.testing.assert_array_equal(loop.state[i], venv.unwrapped.state(i))
    venv.close()


def test_heave_and_pitch_follow_the_engine_trace_at_every_control_step():
    """Body heave and pitch over 3 s on the road of one seed at constant damping: the engine's
    record of every physics step, at the ends of the control steps, equals the loop's state."""
    seed, steps = 3, 300
    env = _core.SingleEngine("half", 0)
    env.reset(seed=seed)
    env.set_trace(True)
    loop = numba_loop.NumbaHalfCar(1, seed=seed)
    action = np.array([[1290.0, 1620.0]], dtype=np.float32)  # the passive damping, c_sky
    heave, pitch = [], []
    for _ in range(steps):
        env.step(action[0])
        loop.step(action)
        heave.append(loop.state[0, 0])
        pitch.append(loop.state[0, 2])
    trace = env.take_trace()
    substeps = loop.substeps
    # trace row j is the state at the start of physics step j; the loop's after control step k is
    # row (k + 1) * substeps.
    np.testing.assert_array_equal(np.array(heave[:-1]), trace["heave"][substeps::substeps])
    np.testing.assert_array_equal(np.array(pitch[:-1]), trace["pitch"][substeps::substeps])
    np.testing.assert_array_equal(loop.state[0], env.state())
    assert np.abs(trace["heave"]).max() > 1e-3  # the road moves the car


def test_the_heave_term_is_the_squared_heave_acceleration_at_the_substeps():
    """The loop's reward differs from the engine's only in its heave term: minus the weight times
    the mean over the substeps of the (unweighted) squared heave acceleration."""
    seed, steps = 4, 100
    env = _core.SingleEngine("half", 0, **NO_HEAVE)
    env.reset(seed=seed)
    env.set_trace(True)
    loop = numba_loop.NumbaHalfCar(1, seed=seed)
    action = np.array([[900.0, 2000.0]], dtype=np.float32)
    weight = loop.reward_weights["heave"]
    assert weight > 0
    differences = []
    for _ in range(steps):
        _, reward_env, *_ = env.step(action[0])
        _, reward = loop.step(action)
        differences.append(reward[0] - reward_env)
    acc = env.take_trace()["heave_acc"].reshape(steps, loop.substeps)
    expected = -weight * (acc**2).mean(axis=1)
    np.testing.assert_allclose(differences, expected, rtol=1e-9, atol=1e-15)


def test_an_episode_ends_at_rest_on_the_start_of_the_road_and_repeats():
    length = 7
    loop = numba_loop.NumbaHalfCar(3, seed=0, max_episode_steps=length)
    first = loop.reset().copy()
    rest = loop.state.copy()
    actions = np.full((3, 2), 1500.0, dtype=np.float32)
    episode = []
    for _ in range(length):
        obs, reward = loop.step(actions)
        episode.append((obs.copy(), reward.copy()))
    np.testing.assert_array_equal(episode[-1][0], first)
    np.testing.assert_array_equal(loop.state, rest)
    for k in range(length):
        obs, reward = loop.step(actions)
        np.testing.assert_array_equal(obs, episode[k][0])
        np.testing.assert_array_equal(reward, episode[k][1])


def test_deterministic_and_thread_count_invariant():
    n, steps = 64, 40
    actions = np.random.default_rng(0).uniform(200.0, 3600.0, size=(n, 2)).astype(np.float32)
    before = numba.get_num_threads()
    runs = []
    try:
        for threads in sorted({1, min(2, numba.config.NUMBA_NUM_THREADS)}) * 2:
            numba.set_num_threads(threads)
            loop = numba_loop.NumbaHalfCar(n, seed=5)
            out = [loop.step(actions)[0].copy() for _ in range(steps)]
            runs.append((np.stack(out), loop.state.copy()))
    finally:
        numba.set_num_threads(before)
    for obs, state in runs[1:]:
        np.testing.assert_array_equal(obs, runs[0][0])
        np.testing.assert_array_equal(state, runs[0][1])


def test_parameters_come_from_the_engine():
    loop = numba_loop.NumbaHalfCar(2, seed=0, params={"sprung_mass": 800.0}, travel_limit=0.08, control_dt=0.02)
    assert loop.params["sprung_mass"] == 800.0
    assert loop.substeps == 20 and loop.dt == pytest.approx(1e-3)
    assert loop.p[numba_loop._H_IMS] == 1.0 / 800.0
    assert loop.p[numba_loop._H_ITR] == 1.0 / (0.08 * 0.08)
    assert numba_loop.NumbaHalfCar(1, substeps=5).dt == pytest.approx(2e-3)


@pytest.mark.parametrize(
    "kwargs", [{"damper_tau": 0.01}, {"road": "bump"}, {"bump_stop_stiffness": 1e5}, {"observation_mode": "full"}]
)
def test_what_the_loop_does_not_reproduce_is_refused(kwargs):
    with pytest.raises(ValueError, match="numba loop"):
        numba_loop.NumbaHalfCar(1, **kwargs)


def test_the_package_and_the_bench_import_without_numba():
    code = (
        "import sys; sys.modules['numba'] = None\n"
        "import suspension_gym, benches.throughput as b\n"
        "assert b.numba_loop_available() is False\n"
        "assert 'pip install' in b.NUMBA_MISSING\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
