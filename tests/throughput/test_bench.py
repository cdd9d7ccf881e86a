"""The throughput report's targets: the full car's vector-env target is its own (2.5 M env-steps/s
at N = 1024 and 4096, 2 threads), the other models' 5 M. The figures here are made up: timing
goals are checked by running the script, never by a timed test."""

from __future__ import annotations

import numpy as np
import pytest

from benches import throughput as bench
from suspension_gym import HALF_CAR_ID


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
    assert "numba loop |" not in text and 'pip install "suspension-gym[bench]"' in text
    assert results["targets_met"] is True


def test_numba_loop_rate_measures_a_quick_run():
    numba = pytest.importorskip("numba")
    from benches.numba_loop import LOOPS

    threads = min(bench.NUMBA_THREADS, numba.config.NUMBA_NUM_THREADS)
    for model, loop_class in LOOPS.items():
        loop = loop_class(bench.NUMBA_MIN_SIZE, seed=0, max_episode_steps=20)
        rate = bench.numba_loop_rate(loop, threads, seconds=0.01)
        assert rate > 0, model
        assert np.isfinite(loop.obs).all() and np.isfinite(loop.reward).all()


def test_the_report_gives_the_compute_bound_and_the_profile():
    results = fake_results("half", 6e6)
    results["ops"] = {"substeps": 10, "phases": [("a", 300.0, 100.0), ("b", 100.0, 0.0)], "ops": 400.0, "fusable": 100.0}
    results["vector_unit"], results["clock_hz"] = ("AVX-512", 8), 2e9
    results["profile"] = {"kernel": 80.0, "kernel_symbol": "step_avx512", "phases": {"x": 50.0, "y": 30.0}}
    text = bench.report(results)
    # 2e9 cycles/s * 2 instructions * 8 lanes / (400 operations * 10 substeps) = 8 M; with FMA 300 operations.
    assert "bounds the engine at **8.000 M** env-steps/s without FMA and 10.667 M with it" in text
    assert "| **total** | **400.0** | **100.0** |" in text
    assert "- Rust engine alone, N = 1024, 1 thread: 3.333 M, 42% of the bound without FMA." in text
    assert "| x | 50.0 % |" in text and text.index("| x |") < text.index("| y |")


def test_samples_are_attributed_to_the_phases_by_their_inline_chains():
    annotate = """
    10.00 :   10a0:  vaddpd %zmm1,%zmm2,%zmm3
     5.50 :   10a6:  vgatherqpd (%r15,%zmm5,8),%zmm6{%k1}
     0.00 :   10b0:  nop
     2.50 :   10c0:  inc %rax
"""
    addr2line = "\n".join(
        [
            "0x00000000000010a0",
            "evaluate<2, 8, Lanes<8>>",
            "/work/env-core/src/vehicle/dynamics.rs:380",
            "derivative<2, 8, Lanes<8>>",
            "/work/env-core/src/vehicle/dynamics.rs:339",
            "rk4_advance",
            "/work/env-core/src/integrate.rs:51",
            "0x00000000000010a6",
            "interpolate_gathered<2>",
            "/work/env-core/src/env/chunk/road_sampling.rs:192",
            "0x00000000000010b0",
            "step_with_road<2, 8>",
            "/work/env-core/src/env/chunk.rs:300",
            "0x00000000000010c0",
            "step_with_road<2, 8>",
            "/work/env-core/src/env/chunk.rs:380",
        ]
    )
    phases = bench.attribute_samples(annotate, addr2line)
    road = "road sampling (windows, prefetch, interpolation)"
    assert phases == {"equations of motion": 10.0, road: 5.5, bench.PROFILE_REST: 2.5}


def test_the_operation_counts_come_from_the_engine_for_every_model():
    binary = bench.throughput_binary()
    for model, derivative in (("quarter", 13.0), ("half", 38.0)):
        counts = bench.operation_counts(binary, model)
        assert counts["substeps"] == 10
        phases = {name: ops for name, ops, _ in counts["phases"]}
        assert phases["equations of motion (stages 2-4)"] == 3 * derivative
        assert counts["ops"] == pytest.approx(sum(phases.values()), abs=0.05)
    assert bench.operation_counts(binary, "full")["ops"] > 2 * bench.operation_counts(binary, "half")["ops"] * 0.95


@pytest.mark.skipif(not bench.profile_available(), reason="perf is not installed or not allowed here")
def test_the_profile_attributes_most_of_the_kernel():
    profile = bench.profile_phases(bench.throughput_binary(), "half", n=64, seconds=0.3)
    assert profile["kernel"] > 50
    assert 90 < profile["annotated_percent"] < 110  # the annotation covers the kernel's samples
    assert profile["phases"]["equations of motion"] > 5


def test_the_cli_writes_the_report_with_the_compute_bound(tmp_path):
    out = tmp_path / "throughput.md"
    arguments = ["--model", "quarter", "--sizes", "16", "--repeats", "1", "--seconds", "0.05", "--no-numba"]
    code = bench.main([*arguments, "--out", str(out)])
    assert code == 0
    text = out.read_text()
    assert "| 16 | 1 |" in text and "| 16 | 2 |" in text
    assert "## Compute bound" in text and "env-steps/s without FMA" in text


def test_without_a_checkout_the_cli_says_so_plainly(monkeypatch, capsys):
    monkeypatch.setattr(bench, "repository_root", lambda: None)
    with pytest.raises(SystemExit) as exit_info:
        bench.main(["--model", "quarter", "--sizes", "16", "--repeats", "1", "--seconds", "0.05", "--no-numba"])
    assert exit_info.value.code == 2
    assert "need the repository checkout" in capsys.readouterr().err


def test_the_realism_comparison_runs_every_option_against_the_default(capsys):
    """``python -m benches.throughput --realism``: the native vector env with sensor noise, the
    delay, a randomised vehicle and the MR damper (then the asymmetric one) against the default,
    paired; the verdict is printed, not asserted
    (timing goals are checked by the benchmark scripts, never by tests)."""
    import gymnasium as gym

    env = gym.make_vec(HALF_CAR_ID, num_envs=2, vectorization_mode="vector_entry_point", **bench.REALISM_KWARGS)
    assert env.get_attr("damper_model") == ("mr", "mr")
    assert env.get_attr("parameter_names")[0] == ("param_payload", "param_payload_position", "param_tire_stiffness")
    assert env.single_action_space.high.tolist() == [2.25, 2.25]
    result = bench.realism_ratio("half", 16, 2, 0.02, 2)
    assert len(result["pairs"]) == 2 and all(d > 0 and r > 0 for d, r in result["pairs"])
    assert result["ratio"] == pytest.approx(np.median([r / d for d, r in result["pairs"]]))
    assert bench.main(["--realism", "--repeats", "1", "--seconds", "0.02", "--sizes", "16"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 2 and all("N = 16, 2 threads" in line and "target 0.70" in line for line in out)
    assert "with the mr damper" in out[0] and "with the asymmetric damper" in out[1]
    asymmetric = bench.realism_ratio("half", 16, 2, 0.02, 1, "asymmetric")
    assert len(asymmetric["pairs"]) == 1 and asymmetric["realism"] > 0
    assert bench.REALISM_KWARGS["param_ranges"] == {
        "payload": (0.0, 150.0),
        "payload_position": (0.0, 1.2),
        "tire_stiffness": (0.9, 1.1),
    }
    # Every model the CLI offers, as a user runs it (the quarter car's payload at its corner).
    for model, names in (("quarter", ("param_payload", "param_tire_stiffness")), ("full", None)):
        assert bench.main(["--realism", "--model", model, "--repeats", "1", "--seconds", "0.02", "--sizes", "16"]) == 0
        lines = capsys.readouterr().out.splitlines()
        assert len(lines) == 2 and all(f"{model} car, N = 16" in line for line in lines)
        if names:
            env = gym.make_vec(
                bench.ENV_IDS[model], num_envs=2, vectorization_mode="vector_entry_point", **bench.realism_kwargs(model)
            )
            assert env.get_attr("parameter_names")[0] == names
            env.close()


def test_the_preview_comparison_runs_against_the_default(capsys):
    """``python -m benches.throughput --preview``: road preview 15 m ahead at 0.25 m against the
    default, paired; the verdict is printed, not asserted."""
    result = bench.option_ratio("half", 16, 2, 0.02, 2, bench.PREVIEW_KWARGS)
    assert len(result["pairs"]) == 2 and all(d > 0 and p > 0 for d, p in result["pairs"])
    assert bench.main(["--preview", "--repeats", "1", "--seconds", "0.02", "--sizes", "16"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 1 and "N = 16, 2 threads" in out[0] and "preview 15 m at 0.25 m" in out[0] and "target 0.60" in out[0]
