"""The clipped preview LQR (``clipped_preview_lqr``): the clipped LQR plus a gain per previewed road
sample. With no preview it is the clipped LQR exactly; its preview gain is the optimum of its class
on the linear active car; it uses the preview on the semi-active car; bad input names itself."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from scipy.linalg import expm

import suspension_gym
from suspension_gym import ENV_IDS, FULL_CAR_ID, HALF_CAR_ID, _core, baselines
from suspension_gym.benchmark.evaluation import evaluate


def episode_actions(env_id: str, kwargs: dict, name: str, seed: int) -> np.ndarray:
    env = gym.make(env_id, **kwargs)
    policy = baselines.make(name, env)
    obs, _ = env.reset(seed=seed)
    actions = []
    for _ in range(env.unwrapped.episode_steps):
        action, _ = policy.predict(obs)
        actions.append(action)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    return np.array(actions)


@pytest.mark.parametrize("model", list(ENV_IDS))
def test_with_no_preview_it_is_the_clipped_lqr_exactly(model):
    env_id = ENV_IDS[model]
    kwargs = {"observation_mode": "full", "road_class": "D", "episode_duration": 1.0}
    preview = episode_actions(env_id, kwargs, "clipped_preview_lqr", 3)
    np.testing.assert_array_equal(preview, episode_actions(env_id, kwargs, "clipped_lqr", 3))
    # Partial parameter overrides keep the preset's wheelbase.
    partial = baselines.preview_lqr_design("half", {"sprung_mass": 730.0}, preview_samples=4)["preview_gain"]
    np.testing.assert_array_equal(partial, baselines.preview_lqr_design("half", preview_samples=4)["preview_gain"])
    design = baselines.preview_lqr_design(model, preview_samples=0)
    assert design["preview_gain"].shape == (preview.shape[1], 0)
    np.testing.assert_array_equal(design["gain"], baselines.lqr_gain(model))


def linear_active_cost(scale: float, seed: int = 0, design: dict | None = None) -> float:
    """The design cost per second (heave, pitch, tyre and travel terms at the default weights, plus
    the force's) of the linear active half car under ``u = -K x_dev - scale G p`` on a random
    road whose height is integrated white noise sampled every spacing and linear between: the
    process the design assumes (the rear's road follows the front's a wheelbase later)."""
    speed, spacing, samples, dt = 20.0, 0.25, 40, 0.0025
    if design is None:
        design = baselines.preview_lqr_design("half", speed=speed, preview_spacing=spacing, preview_samples=samples)
    k, g = design["gain"], design["preview_gain"]
    a, b, c, d, outputs = _core.linear_model("half", None, 0.1)
    e = -_core.sensor_model("half")["e"]
    weights = _core.default_reward_weights("half")
    q = np.array(
        [
            weights[o.removesuffix("_acc")] if o.endswith("_acc") else weights["tyre" if o.startswith("tyre") else "travel"]
            for o in outputs
        ]
    )
    # Zero-order hold over dt of the force and the road velocity (both constant over a step).
    n, m = a.shape[0], b.shape[1] + e.shape[1]
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = a, np.hstack([b, e])
    phi = expm(block * dt)
    ad, bd = phi[:n, :n], phi[:n, n:]
    rng = np.random.default_rng(seed)
    wheelbase = sum(_core.vehicle_params("half")[p] for p in ("cg_to_front_axle", "cg_to_rear_axle"))
    duration = 60.0
    grid = np.cumsum(rng.normal(0.0, 0.01, int((duration * speed + samples * spacing) / spacing) + 2))
    height = lambda xi: np.interp(xi, np.arange(grid.size) * spacing, grid)  # noqa: E731
    x = np.zeros(n)
    total = 0.0
    steps = int(duration / dt)
    for i in range(steps):
        front = wheelbase + speed * i * dt
        p = height(front + spacing * np.arange(1, samples + 1)) - height(front)
        u = -k @ x - scale * g @ p
        # The road velocity at each wheel over the step.
        rdot = (
            np.array(
                [height(front + speed * dt) - height(front), height(front - wheelbase + speed * dt) - height(front - wheelbase)]
            )
            / dt
        )
        y = c @ x + d @ u
        total += (q @ y**2 + baselines.LQR_FORCE_WEIGHT * u @ u) * dt
        x = ad @ x + bd @ np.concatenate([u, rdot])
    return total / duration


def test_the_preview_gain_is_the_best_of_its_scale_on_the_linear_active_car(monkeypatch):
    costs = {s: linear_active_cost(s) for s in (0.0, 0.8, 1.0, 1.25)}
    assert costs[1.0] < 0.8 * costs[0.0], costs
    assert costs[1.0] < costs[0.8] and costs[1.0] < costs[1.25], costs
    # The rear's gains are timed by the wheelbase: designed for a rear wheel twice as far back,
    # or at the front axle, the law does worse.
    true_lags = baselines.wheel_lags
    for factor in (0.0, 2.0):
        monkeypatch.setattr(
            baselines, "wheel_lags", lambda m, p, f=factor: ([x * f for x in true_lags(m, p)[0]], true_lags(m, p)[1])
        )
        wrong = baselines.preview_lqr_design("half", speed=20.0, preview_spacing=0.25, preview_samples=40)
        assert linear_active_cost(1.0, design=wrong) > 1.01 * costs[1.0], factor


@pytest.mark.parametrize("env_id", [HALF_CAR_ID, FULL_CAR_ID])
def test_the_preview_improves_the_semi_active_car_on_a_random_road(env_id):
    kwargs = {"observation_mode": "full", "road_class": "C", "speed_kmh": 60.0, "episode_duration": 4.0}
    seeds = [11, 12, 13]
    lqr = evaluate(baselines.make("clipped_lqr", gym.make(env_id, **kwargs)), env_id, kwargs, seeds)["return"]
    with_preview = {**kwargs, "preview_distance": 5.0}
    preview = evaluate(baselines.make("clipped_preview_lqr", gym.make(env_id, **with_preview)), env_id, with_preview, seeds)
    assert np.all(preview["return"] > lqr), (preview["return"], lqr)
    assert preview["return"].sum() > 1.04 * lqr.sum(), (preview["return"], lqr)


def test_bad_input_names_the_parameter():
    sensors = gym.make(HALF_CAR_ID, preview_distance=1.0)
    with pytest.raises(ValueError, match="needs the full state"):
        baselines.make("clipped_preview_lqr", sensors)
    env = gym.make(HALF_CAR_ID, preview_distance=1.0, observation_mode="full")
    facts = {**baselines.env_facts(env), "observation_names": list(env.unwrapped.observation_names)}
    gain = baselines.lqr_gain().ravel().tolist()
    with pytest.raises(ValueError, match="preview_gain.*4"):
        _core.Policy("clipped_preview_lqr", facts, lqr_gain=gain, preview_gain=[0.0] * 6)
    with pytest.raises(ValueError, match="preview_gain"):
        _core.Policy("clipped_lqr", facts, lqr_gain=gain, preview_gain=[0.0] * 8)
    with pytest.raises(ValueError, match="preview_gain"):
        suspension_gym.simulate(controller="clipped_preview_lqr", lqr_gain=gain)
    with pytest.raises(ValueError, match="baselines.make"):
        suspension_gym.simulate(controller="clipped_lqg", lqr_gain=gain)
    with pytest.raises(ValueError, match="preview_spacing"):
        baselines.preview_lqr_design(preview_spacing=0.0, preview_samples=3)
    assert baselines.required_env_kwargs("clipped_preview_lqr") == {"observation_mode": "full"}
