"""The clairvoyant bound: the adjoint gradient against finite differences (smooth episodes of
both models with and without damper lag, and the documented kinks), the return reproduced by an
open-loop replay through gym.make, never below a start, the cache, and gap closed by
construction."""

from __future__ import annotations

import json
import pathlib

import gymnasium as gym
import numpy as np
import pytest

from suspension_gym import HALF_CAR_ID, QUARTER_CAR_ID, _core, benchmark
from suspension_gym.benchmark import bound

SMOOTH = {"episode_duration": 0.5, "road_class": "A", "speed_kmh": 40.0}
SHORT = {"episode_duration": 1.0, "road_class": "C", "speed_kmh": 60.0}


def _inside(episode: _core.ClairvoyantEpisode, seed: int = 0) -> np.ndarray:
    """Actions well inside the bounds, f32-representable."""
    low, high = episode.bounds()
    u = 0.2 + 0.6 * np.random.default_rng(seed).random(low.shape)
    return (low + u * (high - low)).astype(np.float32).astype(np.float64)


@pytest.mark.parametrize("tau", [0.0, 0.01], ids=["ideal-damper", "damper-lag"])
@pytest.mark.parametrize("model", ["half", "quarter", "full"])
def test_the_adjoint_gradient_matches_central_differences_on_smooth_episodes(model, tau):
    """No lift-off, no bump stop (class A, 40 km/h): relative error < 1e-6, along random
    directions and per component (relative to the largest component)."""
    episode = _core.ClairvoyantEpisode(model, 3, damper_tau=tau, **SMOOTH)
    x = _inside(episode)
    value, gradient = episode.return_and_gradient(x)
    assert value == episode.episode_return(x)
    low, high = episode.bounds()
    rng = np.random.default_rng(1)
    for _ in range(3):
        d = rng.normal(size=x.shape) * (high - low) * 1e-3
        h = 1e-2
        fd = (episode.episode_return(x + h * d) - episode.episode_return(x - h * d)) / (2 * h)
        exact = float(np.sum(gradient * d))
        assert abs(fd - exact) < 1e-6 * abs(exact), (fd, exact)
    for i in [int(np.argmax(np.abs(gradient))), 5, 17, x.size - 1]:
        e = np.zeros(x.size)
        e[i] = 1.0
        e = e.reshape(x.shape)
        h = 0.1  # N*s/m
        fd = (episode.episode_return(x + h * e) - episode.episode_return(x - h * e)) / (2 * h)
        assert abs(fd - gradient.flat[i]) < 1e-6 * np.abs(gradient).max(), i


def test_a_vehicle_drawn_per_episode_is_the_episodes_own():
    """With ``param_ranges`` the clairvoyant episode drives the car the env draws for the seed:
    its return is the env's for the same actions, seed by seed (each a different car), and its
    gradient the central differences'."""
    laden = {**SMOOTH, "param_ranges": {"payload": (0.0, 150.0), "payload_position": (0.0, 1.2)}}
    returns = []
    for seed in (3, 4):
        episode = _core.ClairvoyantEpisode("half", seed, **laden)
        x = _inside(episode)
        env = gym.make(HALF_CAR_ID, **laden)
        env.reset(seed=seed)
        total = sum(env.step(a.astype(np.float32))[1] for a in x)
        assert abs(total - episode.episode_return(x)) <= 1e-9 * abs(total)
        returns.append(total)
        value, gradient = episode.return_and_gradient(x)
        d = np.random.default_rng(seed).normal(size=x.shape)
        h = 1e-2
        fd = (episode.episode_return(x + h * d) - episode.episode_return(x - h * d)) / (2 * h)
        assert abs(fd - float(np.sum(gradient * d))) < 1e-6 * abs(fd)
    unladen = _core.ClairvoyantEpisode("half", 3, **SMOOTH)
    assert unladen.episode_return(_inside(unladen)) != returns[0]


def test_normalized_actions_have_the_chain_rule_of_their_map():
    episode = _core.ClairvoyantEpisode("half", 3, normalize_actions=True, **SMOOTH)
    low, high = episode.bounds()
    assert np.all(low == -1.0) and np.all(high == 1.0)
    x = np.random.default_rng(0).uniform(-0.6, 0.6, size=low.shape)
    _, gradient = episode.return_and_gradient(x)
    d = np.random.default_rng(2).normal(size=x.shape) * 1e-3
    h = 1e-2
    fd = (episode.episode_return(x + h * d) - episode.episode_return(x - h * d)) / (2 * h)
    exact = float(np.sum(gradient * d))
    assert abs(fd - exact) < 1e-6 * abs(exact)


def test_lift_off_and_bump_stops_away_from_a_kink_are_smooth():
    """With lift-off (class E at 100 km/h, about 15 % of the samples airborne) and with bump stops
    engaged, a small step rarely crosses a kink: central differences agree to < 1e-6."""
    for kw in (
        {"episode_duration": 1.0, "road_class": "E", "speed_kmh": 100.0},
        {**SHORT, "bump_stop_stiffness": 1e5, "travel_limit": 0.01},
    ):
        episode = _core.ClairvoyantEpisode("half", 3, **kw)
        x = _inside(episode)
        replayed = bound.replay(HALF_CAR_ID, kw, [3], x[None].astype(np.float32))
        assert replayed["liftoff_fraction"][0] > 0.1 or replayed["overtravel_fraction"][0] > 0.1
        _, gradient = episode.return_and_gradient(x)
        low, high = episode.bounds()
        d = np.random.default_rng(4).normal(size=x.shape) * (high - low) * 1e-3
        h = 1e-2
        fd = (episode.episode_return(x + h * d) - episode.episode_return(x - h * d)) / (2 * h)
        exact = float(np.sum(gradient * d))
        assert abs(fd - exact) < 1e-6 * abs(exact)


def test_at_a_lift_off_kink_the_adjoint_is_the_derivative_of_the_branch_evaluated():
    """Documented kink: along a line through the actions, the return has a kink where a tyre
    sample's force reaches the lift-off floor. Located by bisection on the adjoint's directional
    derivative (which jumps there), just before the kink the adjoint equals the left-sided
    difference quotient (the branch evaluated), while central differences straddling the kink
    average the two branches' derivatives and miss it by about half the jump."""
    kw = {"episode_duration": 1.0, "road_class": "E", "speed_kmh": 100.0}
    episode = _core.ClairvoyantEpisode("half", 3, **kw)
    rng = np.random.default_rng(0)
    low, high = episode.bounds()
    x = low + (0.2 + 0.6 * rng.random(low.shape)) * (high - low)
    d = rng.normal(size=x.shape) * (high - low) * 1e-2

    def slope(t: float) -> float:
        return float(np.sum(episode.return_and_gradient(x + t * d)[1] * d))

    def phi(t: float) -> float:
        return episode.episode_return(x + t * d)

    ts = np.linspace(-1.0, 1.0, 2001)
    slopes = np.array([slope(t) for t in ts])
    jumps = np.abs(np.diff(slopes))
    k = int(np.argmax(jumps))
    assert jumps[k] > 20 * np.median(jumps), "no kink on the line"
    a, b = ts[k], ts[k + 1]
    ga, gb = slopes[k], slopes[k + 1]
    for _ in range(30):
        m = 0.5 * (a + b)
        gm = slope(m)
        if abs(gm - ga) > abs(gb - gm):
            b, gb = m, gm
        else:
            a, ga = m, gm
    jump = gb - ga
    assert abs(jump) > 1e-3 * abs(ga) and b - a < 1e-11
    # Second-order one-sided differences on either side of the kink: each branch's derivative.
    # (The return carries roundoff noise of about 1e-11 here, so steps far below 1e-4 see it.)
    h = 1e-3
    left = (3 * phi(a) - 4 * phi(a - h) + phi(a - 2 * h)) / (2 * h)
    right = (-3 * phi(b) + 4 * phi(b + h) - phi(b + 2 * h)) / (2 * h)
    assert abs(left - ga) < 1e-6 * abs(ga) and abs(right - gb) < 1e-6 * abs(gb)
    # Central differences straddling the kink see the mean of the two branches.
    central = (phi(a + 1e-4) - phi(a - 1e-4)) / 2e-4
    assert abs(central - 0.5 * (ga + gb)) < 0.05 * abs(jump)
    assert abs(central - ga) > 0.4 * abs(jump)


def test_at_the_bounds_the_adjoint_is_the_one_sided_derivative_into_the_box():
    """Documented kink: the command saturates at c_min; there the adjoint gives the derivative
    into the box (what L-BFGS-B needs at a face), beyond it the saturated return is flat."""
    episode = _core.ClairvoyantEpisode("half", 3, **SMOOTH)
    low, high = episode.bounds()
    x = low.copy()
    _, gradient = episode.return_and_gradient(x)
    for i in [3, 40, 77]:
        e = np.zeros(x.size)
        e[i] = 1.0
        e = e.reshape(x.shape)
        h = 0.5
        # Second-order one-sided difference into the box.
        right = (
            -3 * episode.episode_return(x) + 4 * episode.episode_return(x + h * e) - episode.episode_return(x + 2 * h * e)
        ) / (2 * h)
        assert abs(right - gradient.flat[i]) < 1e-6 * np.abs(gradient).max()
        assert episode.episode_return(x - h * e) == episode.episode_return(x)


def test_errors_name_the_parameter():
    episode = _core.ClairvoyantEpisode("half", 0, **SMOOTH)
    with pytest.raises(ValueError, match="actions"):
        episode.episode_return(np.zeros(3))
    bad = _inside(episode)
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="actions.*finite"):
        episode.return_and_gradient(bad)
    with pytest.raises(ValueError, match="speed_kmh"):
        _core.ClairvoyantEpisode("half", 0, speed_kmh=-1.0)
    with pytest.raises(ValueError, match="model"):
        _core.ClairvoyantEpisode("tricycle", 0)
    with pytest.raises(ValueError, match="seeds"):
        benchmark.clairvoyant_bound(HALF_CAR_ID, SMOOTH, [])
    with pytest.raises(ValueError, match="env_id"):
        bound.model_of("CartPole-v1")


@pytest.fixture(scope="module")
def short_bound(tmp_path_factory):
    """The bound of two 1 s half-car episodes, cached."""
    cache = tmp_path_factory.mktemp("bounds")
    return cache, benchmark.clairvoyant_bound(HALF_CAR_ID, SHORT, [11, 12], cache_dir=cache)


def test_replaying_the_actions_through_gym_make_reproduces_the_return(short_bound):
    _, result = short_bound
    assert result["actions"].shape == (2, 100, 2) and result["actions"].dtype == np.float32
    for seed, actions, value in zip([11, 12], result["actions"], result["return"]):
        env = gym.make(HALF_CAR_ID, **SHORT)
        env.reset(seed=seed)
        total, steps = 0.0, 0
        for a in actions:
            _, reward, terminated, truncated, _ = env.step(a)
            total += reward
            steps += 1
            if terminated or truncated:
                break
        assert steps == len(actions) and truncated
        assert abs(total - value) <= 1e-9 * abs(value)


def test_the_bound_is_never_below_a_start_and_improves_on_them(short_bound):
    _, result = short_bound
    starts = result["start_returns"]
    assert set(starts) >= {"passive", "skyhook_on_off", "clipped_lqr", "hybrid_sh_gh_b"}
    best = np.max(np.stack(list(starts.values())), axis=0)
    assert np.all(result["return"] >= best)
    # On these episodes the optimum is far better than any law (the laws close a fraction of it).
    assert np.all(result["return"] - best > 0.1 * np.abs(best))
    assert np.all(result["iterations"] > 0) and np.all(result["evaluations"] > result["iterations"] // 2)
    assert np.all(result["gradient_seconds"] > 0) and np.all(result["seconds"] > 0)
    for runs in result["runs"]:
        assert len(runs) == bound.N_OPTIMISED_STARTS and "passive" in [r["start"] for r in runs]


def test_a_policy_passed_in_is_a_start_and_bounds_it(short_bound):
    """A start better than every law (the bound's own actions, replayed open-loop) is used, and
    the bound is at least as good as it."""
    cache, result = short_bound
    replay = bound.OpenLoopPolicy(result["actions"], name="replay")
    again = benchmark.clairvoyant_bound(HALF_CAR_ID, SHORT, [11, 12], start_policies=[replay])
    np.testing.assert_allclose(again["start_returns"]["replay"], result["return"], rtol=1e-12)
    assert np.all(again["return"] >= again["start_returns"]["replay"])
    assert again["best_start"] == ["replay", "replay"]


def test_a_policy_acting_with_forces_is_no_start(short_bound):
    """A force-mode agent's actions are no damping commands: it is left out of the starts, so the
    bound is the one without it (the cached one: its key names the starts)."""
    cache, result = short_bound
    runs = pathlib.Path(__file__).resolve().parents[2] / "baselines" / "results" / "learning" / "force"
    agent = benchmark.load_agent(runs / "linear_full_seed0")
    assert agent.env_kwargs["action_mode"] == "force"
    again = benchmark.clairvoyant_bound(HALF_CAR_ID, SHORT, [11, 12], start_policies=[agent], cache_dir=cache)
    assert again["cached"].all()
    np.testing.assert_array_equal(again["return"], result["return"])
    assert np.isnan(again["start_returns"][f"agent:{agent.name}"]).all()


def test_bounds_are_cached_and_checked(short_bound, tmp_path):
    cache, result = short_bound
    files = sorted(cache.glob("half-seed*.npz"))
    assert len(files) == 2 and not result["cached"].any()
    hit = benchmark.clairvoyant_bound(HALF_CAR_ID, SHORT, [11, 12], cache_dir=cache)
    assert hit["cached"].all()
    np.testing.assert_array_equal(hit["return"], result["return"])
    np.testing.assert_array_equal(hit["actions"], result["actions"])
    assert hit["iterations"].tolist() == result["iterations"].tolist()
    with np.load(files[0]) as data:
        meta = json.loads(str(data["meta"]))
    assert meta["key_material"]["env_id"] == HALF_CAR_ID and meta["key_material"]["seed"] in (11, 12)
    # Another configuration is a miss; a lookup directory's hit is copied into the cache.
    other = {**SHORT, "speed_kmh": 61.0}
    jobs = [{"env_kwargs": other, "seed": 11, "starts": {"passive": np.full((100, 2), 1500.0)}}]
    miss = bound.episode_bounds(HALF_CAR_ID, jobs, cache_dir=tmp_path / "a")
    assert not miss[0]["cached"]
    copied = bound.episode_bounds(HALF_CAR_ID, jobs, cache_dir=tmp_path / "b", lookup_dirs=[tmp_path / "a"])
    assert copied[0]["cached"] and len(list((tmp_path / "b").glob("*.npz"))) == 1
    assert copied[0]["return"] == miss[0]["return"]
    # An entry whose actions no longer score its return (edited, or another engine) is not used.
    entry = next((tmp_path / "b").glob("*.npz"))
    with np.load(entry) as data:
        actions, meta = data["actions"].copy(), str(data["meta"])
    actions[:5] = 1000.0  # (not at a bound, where a change could saturate away)
    np.savez_compressed(entry, actions=actions, meta=np.array(meta))
    recomputed = bound.episode_bounds(HALF_CAR_ID, jobs, cache_dir=tmp_path / "b")
    assert not recomputed[0]["cached"] and recomputed[0]["return"] == miss[0]["return"]


def test_the_quarter_car_bound_replays_too():
    kw = {"episode_duration": 0.5, "road_class": "D", "speed_kmh": 80.0, "damper_tau": 0.008}
    result = benchmark.clairvoyant_bound(QUARTER_CAR_ID, kw, [5])
    assert result["actions"].shape == (1, 50, 1)
    replayed = bound.replay(QUARTER_CAR_ID, kw, [5], result["actions"])
    assert abs(replayed["return"][0] - result["return"][0]) <= 1e-9 * abs(result["return"][0])
    assert result["return"][0] >= max(v[0] for v in result["start_returns"].values())


def test_gap_closed_is_zero_for_passive_and_one_for_the_bound(tmp_path):
    """On the quick suite: the passive car closes 0 % of the gap exactly; the bound's own actions
    replayed open-loop as a policy close 100 %."""
    suite = benchmark.QUICK_SUITE
    policies = {"passive": "passive", "skyhook_on_off": "skyhook_on_off"}
    results = benchmark.run_suite(policies, suite)
    benchmark.compute_bounds(results, tmp_path / "bounds")
    for condition in suite.conditions():
        b = results["bounds"][condition.name]
        replay = bound.OpenLoopPolicy(np.stack([e["actions"] for e in b["entries"]]))
        r = benchmark.evaluate(replay, suite.env_id, condition.env_kwargs, condition.seeds)
        np.testing.assert_allclose(r["return"], b["return"], rtol=1e-9)
        for k, seed in enumerate(condition.seeds):
            results["episodes"].append(
                {
                    "policy": "bound",
                    "condition": condition.name,
                    "kind": condition.kind,
                    "seed": seed,
                    "return": float(r["return"][k]),
                }
            )
    results["policies"].append("bound")
    gaps = benchmark.gap_closed(results)
    assert gaps["suite"]["passive"]["gap_closed"] == 0.0
    assert gaps["suite"]["passive"]["gap_closed_pooled"] == 0.0
    assert abs(gaps["suite"]["bound"]["gap_closed"] - 1.0) < 1e-9
    assert abs(gaps["suite"]["bound"]["gap_closed_pooled"] - 1.0) < 1e-9
    for row in gaps["per_condition"]:
        if row["policy"] == "bound":
            assert abs(row["gap_closed"] - 1.0) < 1e-9 and abs(row["ci_low"] - 1.0) < 1e-9
        if row["policy"] == "passive":
            assert row["gap_closed"] == 0.0 and row["ci_low"] == row["ci_high"] == 0.0
    s = gaps["suite"]["skyhook_on_off"]
    assert s["gap_closed_ci_low"] <= s["gap_closed"] <= s["gap_closed_ci_high"] < 1.0
    # The frontier: one optimum per weighting, from comfort only to road holding only.
    frontier = benchmark.frontier_rows(results)
    assert [f["alpha"] for f in frontier] == list(suite.frontier_alphas)
    comfort, holding = frontier[0], frontier[-1]
    assert comfort["weight_tyre"] == 0.0 and holding["weight_heave"] == holding["weight_pitch"] == 0.0
    assert comfort["iso_weighted_heave_rms"] < holding["iso_weighted_heave_rms"]
    assert comfort["tyre_load_ratio_rms"] > holding["tyre_load_ratio_rms"]
