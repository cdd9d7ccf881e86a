"""Throughput benchmark: ``python -m benches.throughput``.

Measures, in one run and with the default physics (10 RK4 substeps per control step), env-steps
per second of

(a) the single environment through ``gym.make`` (with its default wrappers),
(b) the native vector environment for N in {1, 16, 256, 1024, 4096} on 1 and 2 threads,
(c) Gymnasium's ``SyncVectorEnv`` of single environments (the same physics, one Python call
    per sub-environment),
(d) the Rust engine alone, the stepping loop in Rust (no Python per step),
(e) a hand-written numba loop of the same physics (``benches.numba_loop``: scalar RK4 per
    sub-environment, ``prange`` over 2 threads, the road read from a table, no Wk filter, no
    metrics) for N >= 256, when numba is installed (``pip install 'suspension-gym[bench]'``),

each the median of several repetitions, and prints a table with the ratios native / sync,
Python-visible / Rust-alone, native / numba and 2 threads / 1 thread. ``--out FILE`` also
writes it as Markdown. Actions are constant mid-range damping; episodes autoreset as in training.
"""

from __future__ import annotations

import argparse
import functools
import os
import pathlib
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

from suspension_gym import ENV_IDS, extras
from suspension_gym.benchmark.robustness import SENSOR_NOISE, payload_ranges

SIZES = (1, 16, 256, 1024, 4096)
THREADS = (1, 2)

#: Targets of the throughput issue (this 2-core machine, default physics).
TARGETS = {
    "vector_2_threads": 5_000_000,
    "python_over_rust_4096": 0.80,
    "threads_2_over_1_4096": 1.8,
    "single_env": 100_000,
    "render_ms": 2.0,
    "native_over_numba": 3.0,
}
#: The vector env's target per model where it differs (the full car does four wheels' work).
VECTOR_TARGETS = {"full": 2_500_000}

#: The numba loop competes from this size up (below it a call's overhead is what is measured) ...
NUMBA_MIN_SIZE = 256
#: ... on this many threads.
NUMBA_THREADS = 2
#: What to do without numba.
NUMBA_MISSING = f"the numba loop competitor needs numba: {extras.install_hint(['numba'])} (or pip install numba)"


def _median_rate(run: Callable[[], float], repeats: int) -> float:
    return statistics.median(run() for _ in range(repeats))


def _steps_for(n: int, seconds: float, rate_guess: float) -> int:
    return max(20, int(seconds * rate_guess / n))


def single_env_rate(env_id: str, seconds: float) -> float:
    env = gym.make(env_id)
    env.reset(seed=0)
    space = env.action_space
    assert isinstance(space, gym.spaces.Box)
    action = np.asarray((space.low + space.high) / 2, dtype=np.float32)
    for _ in range(200):
        env.step(action)
    steps = _steps_for(1, seconds, 300_000)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def render_frame_ms(env_id: str, frames: int = 300) -> float | None:
    """Milliseconds per ``render()`` of a ``render_mode="rgb_array"`` env stepped over the bump
    (the frame and the step's drawing; not the step); None without the ``render`` extra."""
    try:
        import pygame  # noqa: F401
    except ImportError:
        return None
    env = gym.make(env_id, render_mode="rgb_array", road="bump", speed_kmh=30.0)
    env.reset(seed=0)
    total = 0.0
    for _ in range(frames):
        env.step(env.action_space.sample())
        start = time.perf_counter()
        env.render()
        total += time.perf_counter() - start
    env.close()
    return 1e3 * total / frames


def vector_env_rate(
    env_id: str, n: int, threads: int, seconds: float, mode: str = "vector_entry_point", env_kwargs: dict | None = None
) -> float:
    kwargs = env_kwargs or {}
    if mode == "sync":
        venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", **kwargs)
        guess = 250_000
    else:
        venv = gym.make_vec(env_id, num_envs=n, vectorization_mode=mode, num_threads=threads, **kwargs)
        guess = 3_000_000 * threads if n >= 256 else 300_000 * n
    venv.reset(seed=0)
    single = venv.single_action_space
    assert isinstance(single, gym.spaces.Box)
    action = np.tile(np.asarray((single.low + single.high) / 2, dtype=np.float32), (n, 1))
    for _ in range(3):
        venv.step(action)
    steps = _steps_for(n, seconds, guess)
    start = time.perf_counter()
    for _ in range(steps):
        venv.step(action)
    rate = steps * n / (time.perf_counter() - start)
    venv.close()
    return rate


#: The tyre stiffness range (relative) every ``--realism`` run draws from.
REALISM_TIRE_STIFFNESS = (0.9, 1.1)


def realism_kwargs(model: str, damper_model: str = "mr") -> dict:
    """Every realism option on (``--realism``) for `model`: noise on every sensor signal at the
    benchmark's robustness levels, a measurement delay of 2 control steps, the damper model
    `damper_model`, and the robustness section's payload on that model (the quarter car's at its
    corner) with a tyre stiffness drawn within 10 %."""
    return {
        "observation_noise": dict(SENSOR_NOISE),
        "observation_delay": 2,
        "damper_model": damper_model,
        "param_ranges": {**payload_ranges(ENV_IDS[model]), "tire_stiffness": REALISM_TIRE_STIFFNESS},
    }


#: Every realism option on for the half car, with the MR damper (:func:`realism_kwargs`).
REALISM_KWARGS: dict = realism_kwargs("half")
#: The realism target: with every option on, at least this fraction of the default's rate.
REALISM_TARGET = 0.70
#: The damper models ``--realism`` measures with every other option on: the MR damper (of
#: :data:`REALISM_KWARGS`) and the asymmetric one.
REALISM_DAMPERS = ("mr", "asymmetric")


#: The road preview ``--preview`` measures (issue 29's: 15 m ahead at 0.25 m) ...
PREVIEW_KWARGS: dict = {"preview_distance": 15.0, "preview_spacing": 0.25}
#: ... and its target: at least this fraction of the default's rate.
PREVIEW_TARGET = 0.60


def realism_ratio(model: str, n: int, threads: int, seconds: float, repeats: int, damper_model: str = "mr") -> dict:
    """The native vector env's env-steps/s with the default physics and with every realism
    option on (:func:`realism_kwargs`), alternating repetition by repetition; the median of each
    and the median of the paired ratios."""
    return option_ratio(model, n, threads, seconds, repeats, realism_kwargs(model, damper_model))


def option_ratio(model: str, n: int, threads: int, seconds: float, repeats: int, kwargs: dict) -> dict:
    """The native vector env's env-steps/s with the default keywords and with `kwargs`,
    alternating repetition by repetition: the median of each (``"default"``, ``"realism"``) and
    the median of the paired ratios."""
    env_id = ENV_IDS[model]
    pairs = [
        (
            vector_env_rate(env_id, n, threads, seconds),
            vector_env_rate(env_id, n, threads, seconds, env_kwargs=kwargs),
        )
        for _ in range(repeats)
    ]
    return {
        "default": statistics.median(d for d, _ in pairs),
        "realism": statistics.median(r for _, r in pairs),
        "ratio": statistics.median(r / d for d, r in pairs),
        "pairs": pairs,
    }


def numba_loop_available() -> bool:
    """Whether the numba competitor can run (numba importable)."""
    return extras.is_installed("numba")


def numba_loop_rate(loop, threads: int, seconds: float) -> float:
    """Env-steps per second of the numba loop ``loop`` (a :class:`benches.numba_loop.NumbaLoop`)
    on ``threads`` threads, warm (compiled and stepped before the timing), constant mid-range
    damping as for the native vector env."""
    import numba

    numba.set_num_threads(threads)
    n = loop.n
    c_min, c_max = np.asarray(loop.facts.c_min), np.asarray(loop.facts.c_max)
    action = np.tile(((c_min + c_max) / 2).astype(np.float32), (n, 1))
    for _ in range(3):
        loop.step(action)
    steps = _steps_for(n, seconds, 1_500_000 * threads)
    start = time.perf_counter()
    for _ in range(steps):
        loop.step(action)
    return steps * n / (time.perf_counter() - start)


def _numba_info() -> str:
    import numba

    return f"numba {numba.__version__}, threading layer {numba.threading_layer()}"


def repository_root() -> pathlib.Path | None:
    """The repository checkout whose ``env-core`` the throughput harness is built from: the one
    this package is in (an editable install), else the current directory or one of its parents
    (an installed package run from a checkout), else None."""
    here = pathlib.Path(__file__).resolve().parents[1]
    cwd = pathlib.Path.cwd().resolve()
    for root in (here, cwd, *cwd.parents):
        if (root / "env-core" / "Cargo.toml").exists():
            return root
    return None


def throughput_binary() -> pathlib.Path:
    """The engine's throughput harness (``env-core/src/bin/throughput.rs``), built with cargo
    in the repository checkout (:func:`repository_root`; the harness is not part of the wheel),
    with the cargo profile ``SUSPENSION_GYM_CARGO_PROFILE`` (default ``release``, what measures;
    ``make test`` builds with ``ci``). The extension's crate is selected too, so that cargo
    resolves the dependencies' features as for the wheel and reuses the wheel's build of
    env-core (``make wheel``): only the harness itself is compiled."""
    root = repository_root()
    if root is None:
        raise RuntimeError(
            "the Rust-engine-alone figures need the repository checkout (cargo builds the harness): "
            "run from the checkout or one of its directories"
        )
    profile = os.environ.get("SUSPENSION_GYM_CARGO_PROFILE", "release")
    build = [
        "cargo",
        "build",
        "--profile",
        profile,
        "--quiet",
        "-p",
        "env-core",
        "-p",
        "suspension-gym-python",
        "--bin",
        "throughput",
    ]
    subprocess.run(build, cwd=root, check=True)
    return pathlib.Path(os.environ.get("CARGO_TARGET_DIR", root / "target")) / profile / "throughput"


def rust_rate(binary: pathlib.Path, model: str, n: int, threads: int, seconds: float) -> float:
    """Env-steps per second of the engine alone (the harness prints `...: <rate> env-steps/s`)."""
    steps = _steps_for(n, seconds, 3_000_000 * threads if n >= 256 else 400_000 * n)
    out = subprocess.run(
        [str(binary), model, str(n), str(threads), str(steps)], capture_output=True, text=True, check=True
    ).stdout
    return float(out.rsplit(":", 1)[1].split()[0])


#: Vector floating-point units per core the compute bound assumes: two (ports 0 and 5 of Intel
#: cores since Skylake-SP for 512-bit vectors, and of AVX2 cores for 256-bit ones).
VECTOR_FP_PORTS = 2


def operation_counts(binary: pathlib.Path, model: str) -> dict:
    """Floating-point operations per sub-environment and physics substep, phase by phase
    (``throughput --ops``, counted on the engine's own code: ``env-core/src/env/roofline.rs``):
    ``{"substeps": n, "phases": [(phase, ops, fusable), ...], "ops": total, "fusable": total}``."""
    out = subprocess.run([str(binary), "--ops", model], capture_output=True, text=True, check=True).stdout.splitlines()
    substeps = int(out[0].split()[1])
    rows = [line.split(None, 2) for line in out[1:]]
    phases = [(name, float(ops), float(fusable)) for ops, fusable, name in rows if name != "total"]
    (total_ops, total_fusable) = next((float(o), float(f)) for o, f, name in rows if name == "total")
    return {"substeps": substeps, "phases": phases, "ops": total_ops, "fusable": total_fusable}


def vector_unit() -> tuple[str, int]:
    """The widest vector unit the engine uses here and its f64 lanes (the kernel's dispatch:
    AVX-512 with F and VL, else AVX2, else the 128-bit baseline)."""
    flags: set[str] = set()
    try:
        for line in pathlib.Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                flags = set(line.split(":", 1)[1].split())
                break
    except OSError:
        pass
    if {"avx512f", "avx512vl"} <= flags:
        return "AVX-512", 8
    if "avx2" in flags:
        return "AVX2", 4
    return "SSE2", 2


def clock_hz() -> float | None:
    """The processor's clock as the kernel reports it (``cpu MHz`` of /proc/cpuinfo; in a virtual
    machine the nominal clock, turbo unknown), or None."""
    try:
        text = pathlib.Path("/proc/cpuinfo").read_text()
    except OSError:
        return None
    mhz = [float(m) for m in re.findall(r"^cpu MHz\s*:\s*([0-9.]+)", text, re.M)]
    return max(mhz) * 1e6 if mhz else None


def compute_bound(counts: dict, lanes: int, clock: float, fma: bool = False) -> float:
    """Env-steps per second one core could reach if it did nothing but the counted arithmetic at
    ``VECTOR_FP_PORTS`` vector instructions of ``lanes`` lanes per cycle (with ``fma``, every
    fusable add folded into its multiply)."""
    ops = counts["ops"] - (counts["fusable"] if fma else 0.0)
    return clock * VECTOR_FP_PORTS * lanes / (ops * counts["substeps"])


#: The phases of the kernel's profile: the first pattern found in a sampled instruction's inline
#: chain (function names and source files, innermost first) names its phase.
PROFILE_PHASES = (
    (r"road_sampling\.rs|road/profile\.rs", "road sampling (windows, prefetch, interpolation)"),
    (r"metrics\.rs", "metrics and the Wk filter"),
    (r"vehicle/dynamics\.rs", "equations of motion"),
    (r"vehicle/damper\.rs", "damper (commands, lag)"),
    (r"write_observation|write_fresh_observations", "observation"),
    (r"write_info|reset_lane|begin_episode", "episode ends and resets"),
    (r"integrate\.rs", "RK4 stage states and combination"),
)
#: Everything else in the kernel.
PROFILE_REST = "step loop (actions, reward, flags)"


def classify_chain(chain: list[str]) -> str:
    """The phase of one sampled instruction from its ``addr2line -i -f`` lines."""
    text = "\n".join(chain)
    for pattern, phase in PROFILE_PHASES:
        if re.search(pattern, text):
            return phase
    return PROFILE_REST


def attribute_samples(annotate: str, addr2line: str) -> dict[str, float]:
    """Per phase, the percentage of the kernel's samples: ``annotate`` is ``perf annotate
    --stdio`` of the kernel symbol (lines ``<percent> : <address>: <instruction>``), ``addr2line``
    the output of ``addr2line -a -i -f`` on those addresses (an ``0x...`` line, then function and
    file:line lines per address)."""
    percent = {
        int(address, 16): float(value) for value, address in re.findall(r"^\s+(\d+\.\d+) :\s+([0-9a-f]+):", annotate, re.M)
    }
    chains: dict[int, list[str]] = {}
    current: list[str] = []
    for line in addr2line.splitlines():
        if line.startswith("0x"):
            current = chains.setdefault(int(line, 16), [])
        else:
            current.append(line)
    phases: dict[str, float] = {}
    for address, value in percent.items():
        phase = classify_chain(chains.get(address, []))
        phases[phase] = phases.get(phase, 0.0) + value
    return phases


def profile_available() -> bool:
    """Whether ``perf`` (Debian's linux-perf) and ``addr2line`` are installed and allowed."""
    if not (shutil.which("perf") and shutil.which("addr2line")):
        return False
    probe = subprocess.run(["perf", "record", "-e", "cpu-clock", "-o", os.devnull, "true"], capture_output=True)
    return probe.returncode == 0


def profile_phases(binary: pathlib.Path, model: str, n: int = 1024, seconds: float = 1.0) -> dict:
    """Where the engine's time goes: ``perf record`` (cpu-clock samples; the hardware counters are
    often not exposed in a virtual machine) of the engine alone at N = ``n``, 1 thread, and the
    kernel's samples attributed to the phases of the control step by their inline chains.
    Returns ``{"kernel": percent of all samples in the kernel, "phases": {phase: percent of all}}``
    (and ``"annotated_percent"``, the sum of the kernel's per-instruction percentages)."""
    steps = _steps_for(n, seconds, 3_000_000 if model != "full" else 2_000_000)
    with tempfile.TemporaryDirectory() as tmp:
        data = str(pathlib.Path(tmp) / "perf.data")
        subprocess.run(
            ["perf", "record", "-q", "-e", "cpu-clock", "-F", "5000", "-o", data, str(binary), model, str(n), "1", str(steps)],
            capture_output=True,
            check=True,
        )
        symbols = subprocess.run(
            ["perf", "report", "-i", data, "--no-children", "--stdio", "--sort", "sym"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        kernels = re.findall(r"^\s+(\d+\.\d+)%\s+\[\.\]\s+(env_core::env::chunk::Chunk<_,_>::step\w*)", symbols, re.M)
        if not kernels:
            raise RuntimeError("the profile has no samples in the chunk kernel")
        share, symbol = max((float(v), name) for v, name in kernels)
        annotate = subprocess.run(
            ["perf", "annotate", "-i", data, "--stdio", "-s", symbol], capture_output=True, text=True, check=True
        ).stdout
    addresses = re.findall(r"^\s+\d+\.\d+ :\s+([0-9a-f]+):", annotate, re.M)
    lines = subprocess.run(
        ["addr2line", "-a", "-i", "-f", "-e", str(binary), *("0x" + a for a in addresses)],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    phases = attribute_samples(annotate, lines)
    # perf annotate's per-instruction percentages of the symbol are rounded and need not add up
    # to 100 (they came to 103 on a loaded machine): the phases are their shares of the sum.
    annotated = sum(phases.values())
    if not annotated > 0:
        raise RuntimeError(f"perf annotate attributed no samples to the kernel ({symbol})")
    return {
        "kernel": share,
        "kernel_symbol": symbol,
        "annotated_percent": annotated,
        "phases": {k: v * share / annotated for k, v in phases.items()},
    }


def run(
    model: str = "half",
    repeats: int = 5,
    seconds: float = 0.5,
    sizes=SIZES,
    threads=THREADS,
    sync_sizes=(1, 16, 256),
    progress: Callable[[str], None] = print,
    numba: bool | None = None,
    profile: bool = False,
) -> dict:
    """Measure (see the module docstring). ``numba``: measure the numba loop (True: numba
    required; None: if it is installed; False: not). ``profile``: also record where the engine's
    time goes (:func:`profile_phases`; needs perf)."""
    env_id = ENV_IDS[model]
    results: dict = {"model": model, "repeats": repeats, "vector": {}, "rust": {}, "sync": {}, "numba": {}}
    make_loop = None
    if numba is not False:
        if not numba_loop_available():
            if numba:
                raise RuntimeError(NUMBA_MISSING)
            results["numba_note"] = NUMBA_MISSING
            progress(NUMBA_MISSING)
        else:
            from .numba_loop import LOOPS

            make_loop = LOOPS.get(model)
            if make_loop is None:
                written_for = " and ".join(sorted(LOOPS))
                results["numba_note"] = f"the numba loop is written for the {written_for} car, not the {model} car"
    progress(f"single env through gym.make ({env_id}) ...")
    results["single"] = _median_rate(lambda: single_env_rate(env_id, seconds), repeats)
    progress("rendering (rgb_array) ...")
    renders = [render_frame_ms(env_id) for _ in range(repeats)]
    results["render_ms"] = None if renders[0] is None else float(np.median([r for r in renders if r is not None]))
    binary = throughput_binary()
    results["ops"] = operation_counts(binary, model)
    results["vector_unit"] = vector_unit()
    results["clock_hz"] = clock_hz()
    if profile:
        progress("profile of the engine alone (perf) ...")
        results["profile"] = profile_phases(binary, model)
    for n in sizes:
        for t in threads:
            native = functools.partial(vector_env_rate, env_id, n, t, seconds)
            if make_loop is not None and n >= NUMBA_MIN_SIZE and t == NUMBA_THREADS:
                # The native vector env and the numba loop alternate, repetition by repetition, so
                # that the load of a shared machine weighs on both alike.
                progress(f"native vector env and numba loop N={n} threads={t} (alternating) ...")
                loop = make_loop(n, seed=0)
                competitor = functools.partial(numba_loop_rate, loop, t, seconds)
                pairs = [(native(), competitor()) for _ in range(repeats)]
                results["vector"][(n, t)] = statistics.median(v for v, _ in pairs)
                results["numba"][(n, t)] = statistics.median(m for _, m in pairs)
                results["numba_info"] = _numba_info()
                del loop
            else:
                progress(f"native vector env N={n} threads={t} ...")
                results["vector"][(n, t)] = _median_rate(native, repeats)
            progress(f"Rust engine alone N={n} threads={t} ...")
            results["rust"][(n, t)] = _median_rate(functools.partial(rust_rate, binary, model, n, t, seconds), repeats)
    for n in (n for n in sync_sizes if n in sizes):
        progress(f"SyncVectorEnv N={n} ...")
        results["sync"][n] = _median_rate(
            functools.partial(vector_env_rate, env_id, n, 1, seconds, mode="sync"), max(1, repeats // 2)
        )
    return results


def _fmt(rate: float) -> str:
    return f"{rate / 1e6:.3f} M" if rate >= 1e6 else f"{rate / 1e3:.1f} k"


def report(results: dict) -> str:
    """The Markdown report of :func:`run`'s results, with the targets checked."""
    vector, rust, sync = results["vector"], results["rust"], results["sync"]
    numba = results.get("numba") or {}
    sizes = sorted({n for n, _ in vector})
    threads = sorted({t for _, t in vector})
    lines = [
        f"# Throughput, {results['model']} car, default physics (10 RK4 substeps per step)",
        "",
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} logical CPUs; "
        f"Python {platform.python_version()}; median of {results['repeats']} repetitions; env-steps per second.",
        "",
        f"Single environment through `gym.make`: **{_fmt(results['single'])}** steps/s.",
        "",
        "| N | threads | native vector env | Rust engine alone | Python-visible / Rust | SyncVectorEnv | native / sync |"
        + (" numba loop | native / numba |" if numba else ""),
        "|---:|---:|---:|---:|---:|---:|---:|" + ("---:|---:|" if numba else ""),
    ]
    for n in sizes:
        for t in threads:
            v, r = vector[(n, t)], rust[(n, t)]
            s = sync.get(n) if t == 1 else None
            row = f"| {n} | {t} | {_fmt(v)} | {_fmt(r)} | {v / r:.2f} | {_fmt(s) if s else '-'} | "
            row += f"{f'{v / s:.1f}x' if s else '-'} |"
            if numba:
                m = numba.get((n, t))
                row += f" {_fmt(m)} | {v / m:.2f}x |" if m else " - | - |"
            lines.append(row)
    if numba:
        lines += [
            "",
            f"Numba loop ({results.get('numba_info', 'numba')}; `benches.numba_loop`): the same physics as the "
            "engine, bit for bit on the same road and damping (`tests/throughput/test_numba_loop.py`), written as scalar RK4 per "
            f"sub-environment with `prange` over {NUMBA_THREADS} threads, the road read from a precomputed table; it does "
            "less per step than the engine (no Wk filter, no metrics, no info, no new road per episode).",
        ]
    elif results.get("numba_note"):
        lines += ["", f"Numba loop not measured: {results['numba_note']}."]
    lines += ["", "2 threads over 1 thread (native vector env / Rust alone):", ""]
    if 1 in threads and 2 in threads:
        for n in sizes:
            lines.append(f"- N = {n}: {vector[(n, 2)] / vector[(n, 1)]:.2f}x / {rust[(n, 2)] / rust[(n, 1)]:.2f}x")
    lines += roofline_section(results)
    checks = []
    target = VECTOR_TARGETS.get(results["model"], TARGETS["vector_2_threads"])
    for n in (1024, 4096):
        if (n, 2) in vector:
            checks.append((f"vector env N={n}, 2 threads >= {target / 1e6:g} M", vector[(n, 2)], vector[(n, 2)] >= target))
    if (4096, 2) in vector:
        ratio = vector[(4096, 2)] / rust[(4096, 2)]
        checks.append(("Python-visible / Rust-alone at N=4096 >= 0.80", ratio, ratio >= TARGETS["python_over_rust_4096"]))
    if (4096, 1) in vector and (4096, 2) in vector:
        ratio = rust[(4096, 2)] / rust[(4096, 1)]
        checks.append(("2 threads / 1 thread at N=4096 (engine) >= 1.8x", ratio, ratio >= TARGETS["threads_2_over_1_4096"]))
    for n in (1024, 4096):
        if (n, NUMBA_THREADS) in numba and (n, NUMBA_THREADS) in vector:
            ratio = vector[(n, NUMBA_THREADS)] / numba[(n, NUMBA_THREADS)]
            name = f"native vector env / numba loop N={n}, {NUMBA_THREADS} threads >= {TARGETS['native_over_numba']:g}x"
            checks.append((name, ratio, ratio >= TARGETS["native_over_numba"]))
    checks.append(("single env through gym.make >= 100 k", results["single"], results["single"] >= TARGETS["single_env"]))
    if results.get("render_ms") is not None:
        render_ms = results["render_ms"]
        checks.append(("render() rgb_array, ms per frame <= 2", render_ms, render_ms <= TARGETS["render_ms"]))
    lines += ["", "| target | measured | met |", "|---|---:|:---:|"]
    for name, value, ok in checks:
        shown = _fmt(value) if value > 100 else f"{value:.2f}"
        lines.append(f"| {name} | {shown} | {'yes' if ok else 'NO'} |")
    results["targets_met"] = all(ok for *_, ok in checks)
    return "\n".join(lines) + "\n"


def roofline_section(results: dict) -> list[str]:
    """The report's compute bound: the counted operations, the bound they set at this machine's
    vector width without and with FMA, the measured figure against it, and (when profiled) where
    the time goes."""
    counts = results.get("ops")
    if not counts:
        return []
    unit, lanes = results.get("vector_unit") or vector_unit()
    clock = results.get("clock_hz")
    lines = [
        "",
        "## Compute bound",
        "",
        f"Floating-point operations per sub-environment and physics substep, counted on the engine's own code "
        f"(`throughput --ops {results['model']}`; `env-core/src/env/roofline.rs`); {counts['substeps']} substeps per "
        "env-step. *Fusable*: adds taking a product, which a fused multiply-add would fold (the engine forms none, so "
        "that every vector unit and the scalar code agree bit for bit).",
        "",
        "| phase | operations | fusable |",
        "|---|---:|---:|",
    ]
    lines += [f"| {name} | {ops:.1f} | {fusable:.1f} |" for name, ops, fusable in counts["phases"]]
    lines.append(f"| **total** | **{counts['ops']:.1f}** | **{counts['fusable']:.1f}** |")
    if clock:
        bound = compute_bound(counts, lanes, clock)
        bound_fma = compute_bound(counts, lanes, clock, fma=True)
        lines += [
            "",
            f"At {clock / 1e9:.2f} GHz (the clock /proc/cpuinfo reports), {unit} ({lanes} f64 lanes) and {VECTOR_FP_PORTS} "
            f"vector instructions per cycle, one core's arithmetic alone bounds the engine at **{_fmt(bound)}** env-steps/s "
            f"without FMA and {_fmt(bound_fma)} with it ({_fmt(2 * bound)} / {_fmt(2 * bound_fma)} on 2 cores).",
        ]
        rust = results.get("rust", {})
        for t in (1, 2):
            if (1024, t) in rust:
                measured = rust[(1024, t)]
                lines.append(
                    f"- Rust engine alone, N = 1024, {t} thread{'s' if t > 1 else ''}: {_fmt(measured)}, "
                    f"{measured / (t * bound):.0%} of the bound without FMA."
                )
    profile = results.get("profile")
    if profile:
        lines += [
            "",
            f"Where the time goes (perf cpu-clock samples of the engine alone, N = 1024, 1 thread): the chunk kernel "
            f"(`{profile['kernel_symbol']}`) takes {profile['kernel']:.1f} % of the samples (the rest: road synthesis at "
            "the resets, the thread pool, the harness), by phase of the control step:",
            "",
            "| phase | share of all samples |",
            "|---|---:|",
        ]
        for name, share in sorted(profile["phases"].items(), key=lambda kv: -kv[1]):
            lines.append(f"| {name} | {share:.1f} % |")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benches.throughput", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--model", choices=tuple(ENV_IDS), default="half")
    parser.add_argument("--repeats", type=int, default=5, help="repetitions per measurement (median reported)")
    parser.add_argument("--seconds", type=float, default=0.5, help="approximate length of one repetition")
    parser.add_argument("--quick", action="store_true", help="3 repetitions of 0.2 s, N up to 1024")
    parser.add_argument(
        "--sizes", type=lambda text: tuple(int(n) for n in text.split(",")), help="comma-separated N to measure (default: all)"
    )
    parser.add_argument("--out", help="also write the Markdown report to this file")
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--numba", dest="numba", action="store_true", default=None, help="require the numba competitor")
    which.add_argument("--no-numba", dest="numba", action="store_false", help="skip the numba competitor")
    parser.add_argument(
        "--profile", action="store_true", help="also record where the engine's time goes (perf record; Debian's linux-perf)"
    )
    parser.add_argument(
        "--realism",
        action="store_true",
        help="instead, the native vector env at N = 1024 on 2 threads with every realism option on (sensor noise, "
        "a delay of 2 steps, a randomised payload and tyre stiffness, and the MR damper, then the asymmetric one) "
        f"against the default, alternating; target >= {REALISM_TARGET:.0%}%",
    )
    parser.add_argument(
        "--preview",
        action="store_true",
        help="instead, the native vector env at N = 1024 on 2 threads with road preview (15 m ahead at 0.25 m) "
        f"against the default, alternating; target >= {PREVIEW_TARGET:.0%}",
    )
    args = parser.parse_args(argv)
    if args.profile and not profile_available():
        parser.error("--profile needs perf and addr2line, allowed to record (apt install linux-perf binutils)")
    sizes: tuple[int, ...]
    repeats, seconds, sizes = args.repeats, args.seconds, SIZES
    if args.quick:
        repeats, seconds, sizes = 3, 0.2, (1, 16, 256, 1024)
    if args.sizes:
        sizes = args.sizes
    if args.preview or args.realism:
        n = sizes[-1] if args.sizes else 1024
        if args.preview:
            comparisons = [("preview 15 m at 0.25 m", PREVIEW_KWARGS, PREVIEW_TARGET)]
        else:
            comparisons = [
                (f"every realism option with the {damper} damper", realism_kwargs(args.model, damper), REALISM_TARGET)
                for damper in REALISM_DAMPERS
            ]
        for label, kwargs, target in comparisons:
            r = option_ratio(args.model, n, 2, seconds, repeats, kwargs)
            verdict = "met" if r["ratio"] >= target else "NOT met"
            print(
                f"native vector env, {args.model} car, N = {n}, 2 threads: default {_fmt(r['default'])}, {label} "
                f"{_fmt(r['realism'])} env-steps/s; median paired ratio {r['ratio']:.2f} (target {target:.2f}: {verdict})"
            )
        return 0
    try:
        results = run(
            args.model,
            repeats,
            seconds,
            sizes,
            progress=lambda m: print(m, file=sys.stderr, flush=True),
            numba=args.numba,
            profile=args.profile,
        )
    except RuntimeError as error:
        # numba asked for but missing, or no checkout to build the harness in: say so plainly.
        parser.error(str(error))
    text = report(results)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text)
        print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
