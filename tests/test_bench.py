"""The throughput report's targets: the full car's vector-env target is its own (2.5 M env-steps/s
at N = 1024 and 4096, 2 threads), the other models' 5 M. The figures here are made up: timing
goals are checked by running the script, never by a timed test."""

from __future__ import annotations

import numpy as np
import pytest

from suspension_gym import bench


def fake_results(model: str, vector_rate: float) -> dict:
    sizes, threads = (1024, 4096), (1, 2)
    return {
        "model": model,
        "repeats": 1,
        "single": 200_000.0,
        "vector": {(n, t): vector_rate * t / 2 for n in sizes for t in threads},
        "rust": {(n, t): vector_rate * t / 2 / 0.9 for n in sizes for t in threads},
        "sync": {},
    }


@pytest.mark.parametrize(
    "model, rate, met", [("full", 3e6, True), ("half", 3e6, False), ("half", 6e6, True), ("full", 2e6, False)]
)
def test_the_vector_target_is_the_models(model, rate, met):
    results = fake_results(model, rate)
    text = bench.report(results)
    target = "2.5" if model == "full" else "5"
    assert f"vector env N=1024, 2 threads >= {target} M" in text
    assert results["targets_met"] is met


def test_the_render_target_is_checked_when_measured():
    results = fake_results("half", 6e6)
    results["render_ms"] = 1.5
    assert "render() rgb_array, ms per frame <= 2 | 1.50 | yes" in bench.report(results)
    results["render_ms"] = 2.5
    bench.report(results)
    assert results["targets_met"] is False


def test_render_frame_ms_measures_a_frame():
    pytest.importorskip("pygame")
    ms = bench.render_frame_ms(bench.ENV_IDS["quarter"], frames=5)
    assert ms is not None and ms > 0


@pytest.mark.parametrize("ratio, met", [(3.5, True), (1.7, False)])
def test_the_numba_competitor_is_a_column_and_a_target(ratio, met):
    results = fake_results("half", 6e6)
    results["numba"] = {(n, 2): results["vector"][(n, 2)] / ratio for n in (1024, 4096)}
    results["numba_info"] = "numba 0.0, threading layer test"
    text = bench.report(results)
    assert "| numba loop | native / numba |" in text
    assert f"| 1024 | 2 | 6.000 M | 6.667 M | 0.90 | - | - | {6e6 / ratio / 1e6:.3f} M | {ratio:.2f}x |" in text
    assert "| 1024 | 1 | 3.000 M | 3.333 M | 0.90 | - | - | - | - |" in text
    for n in (1024, 4096):
        assert f"| native vector env / numba loop N={n}, 2 threads >= 3x | {ratio:.2f} | {'yes' if met else 'NO'} |" in text
    assert results["targets_met"] is met


def test_without_numba_the_report_says_how_to_install_it():
    results = fake_results("half", 6e6)
    results["numba"] = {}
    results["numba_note"] = bench.NUMBA_MISSING
    text = bench.report(results)
    assert "numba loop |" not in text and "pip install 'suspension-gym[bench]'" in text
    assert results["targets_met"] is True


def test_numba_loop_rate_measures_a_quick_run():
    numba = pytest.importorskip("numba")
    from suspension_gym.numba_loop import LOOPS

    threads = min(bench.NUMBA_THREADS, numba.config.NUMBA_NUM_THREADS)
    for model, loop_class in LOOPS.items():
        loop = loop_class(bench.NUMBA_MIN_SIZE, seed=0, max_episode_steps=20)
        rate = bench.numba_loop_rate(loop, threads, seconds=0.01)
        assert rate > 0, model
        assert np.isfinite(loop.obs).all() and np.isfinite(loop.reward).all()
