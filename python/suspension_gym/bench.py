"""Throughput benchmark: ``python -m suspension_gym.bench``.

Measures, in one run and with the default physics (10 RK4 substeps per control step), env-steps
per second of

(a) the single environment through ``gym.make`` (with its default wrappers),
(b) the native vector environment for N in {1, 16, 256, 1024, 4096} on 1 and 2 threads,
(c) Gymnasium's ``SyncVectorEnv`` of single environments (the same physics, one Python call
    per sub-environment),
(d) the Rust engine alone, the stepping loop in Rust (no Python per step),
(e) a hand-written numba loop of the same physics (``suspension_gym.numba_loop``: scalar RK4 per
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
import statistics
import subprocess
import sys
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

from . import ENV_IDS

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
NUMBA_MISSING = "the numba loop competitor needs numba: pip install 'suspension-gym[bench]' (or pip install numba)"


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


def vector_env_rate(env_id: str, n: int, threads: int, seconds: float, mode: str = "vector_entry_point") -> float:
    if mode == "sync":
        venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync")
        guess = 250_000
    else:
        venv = gym.make_vec(env_id, num_envs=n, vectorization_mode=mode, num_threads=threads)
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


def numba_loop_available() -> bool:
    """Whether the numba competitor can run (numba importable)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def numba_loop_rate(loop, threads: int, seconds: float) -> float:
    """Env-steps per second of the numba loop ``loop`` (a :class:`suspension_gym.numba_loop.NumbaLoop`)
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


def throughput_binary() -> pathlib.Path:
    """The engine's throughput harness (``env-core/src/bin/throughput.rs``), built with cargo
    from the repository this package is in (the harness is not part of the wheel)."""
    root = pathlib.Path(__file__).resolve().parents[2]
    if not (root / "env-core" / "Cargo.toml").exists():
        raise RuntimeError("the Rust-engine-alone figures need the repository checkout (cargo builds the harness)")
    subprocess.run(["cargo", "build", "--release", "--quiet", "-p", "env-core", "--bin", "throughput"], cwd=root, check=True)
    return root / "target" / "release" / "throughput"


def rust_rate(binary: pathlib.Path, model: str, n: int, threads: int, seconds: float) -> float:
    """Env-steps per second of the engine alone (the harness prints `...: <rate> env-steps/s`)."""
    steps = _steps_for(n, seconds, 3_000_000 * threads if n >= 256 else 400_000 * n)
    out = subprocess.run(
        [str(binary), model, str(n), str(threads), str(steps)], capture_output=True, text=True, check=True
    ).stdout
    return float(out.rsplit(":", 1)[1].split()[0])


def run(
    model: str = "half",
    repeats: int = 5,
    seconds: float = 0.5,
    sizes=SIZES,
    threads=THREADS,
    sync_sizes=(1, 16, 256),
    progress: Callable[[str], None] = print,
    numba: bool | None = None,
) -> dict:
    """Measure (see the module docstring). ``numba``: measure the numba loop (True: numba
    required; None: if it is installed; False: not)."""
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
    for n in sync_sizes:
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
            f"Numba loop ({results.get('numba_info', 'numba')}; `suspension_gym.numba_loop`): the same physics as the "
            "engine, bit for bit on the same road and damping (`tests/test_numba_loop.py`), written as scalar RK4 per "
            f"sub-environment with `prange` over {NUMBA_THREADS} threads, the road read from a precomputed table; it does "
            "less per step than the engine (no Wk filter, no metrics, no info, no new road per episode).",
        ]
    elif results.get("numba_note"):
        lines += ["", f"Numba loop not measured: {results['numba_note']}."]
    lines += ["", "2 threads over 1 thread (native vector env / Rust alone):", ""]
    if 1 in threads and 2 in threads:
        for n in sizes:
            lines.append(f"- N = {n}: {vector[(n, 2)] / vector[(n, 1)]:.2f}x / {rust[(n, 2)] / rust[(n, 1)]:.2f}x")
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m suspension_gym.bench", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--model", choices=tuple(ENV_IDS), default="half")
    parser.add_argument("--repeats", type=int, default=5, help="repetitions per measurement (median reported)")
    parser.add_argument("--seconds", type=float, default=0.5, help="approximate length of one repetition")
    parser.add_argument("--quick", action="store_true", help="3 repetitions of 0.2 s, N up to 1024")
    parser.add_argument("--out", help="also write the Markdown report to this file")
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--numba", dest="numba", action="store_true", default=None, help="require the numba competitor")
    which.add_argument("--no-numba", dest="numba", action="store_false", help="skip the numba competitor")
    args = parser.parse_args(argv)
    sizes: tuple[int, ...]
    repeats, seconds, sizes = args.repeats, args.seconds, SIZES
    if args.quick:
        repeats, seconds, sizes = 3, 0.2, (1, 16, 256, 1024)
    try:
        results = run(
            args.model, repeats, seconds, sizes, progress=lambda m: print(m, file=sys.stderr, flush=True), numba=args.numba
        )
    except RuntimeError as error:
        if str(error) != NUMBA_MISSING:
            raise
        parser.error(NUMBA_MISSING)
    text = report(results)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text)
        print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
