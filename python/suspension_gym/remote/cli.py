"""``python -m suspension_gym.serve`` (or ``suspension-gym-serve``): the server's command line,
and ``--bench``, the served env's throughput and latency against the local one."""

from __future__ import annotations

import argparse
import logging
import os
import signal
import statistics
import subprocess
import sys
import threading
import time
from typing import Any

import gymnasium as gym
import numpy as np

from .. import HALF_CAR_ID
from . import client
from .protocol import (
    DEFAULT_HOST,
    DEFAULT_PORT,
    TOKEN_ENV_VAR,
)
from .server import ServerLimits, serve


def _start_server_process(extra_args: list[str]) -> tuple[subprocess.Popen[str], str]:
    """A server in a child process on a free loopback port; returns it and its address."""
    process = subprocess.Popen(
        [sys.executable, "-m", "suspension_gym.serve", "--port", "0", *extra_args],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    assert process.stdout is not None
    line = process.stdout.readline()
    if "listening on" not in line:
        process.kill()
        raise RuntimeError(f"the server did not start: {line!r}")
    return process, line.rsplit(" ", 1)[-1].strip()


def _steps_per_second(venv: gym.vector.VectorEnv, actions: np.ndarray, seconds: float) -> float:
    venv.step(actions)
    steps, start = 0, time.perf_counter()
    while True:
        venv.step(actions)
        steps += 1
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return steps * venv.num_envs / elapsed


def bench(
    num_envs: int = 1024,
    seconds: float = 2.0,
    repeats: int = 5,
    latency_steps: int = 3000,
    env_id: str = HALF_CAR_ID,
    address: str | None = None,
) -> dict[str, Any]:
    """Remote vs local env-steps/s with ``num_envs`` sub-environments, measured in the same run in
    interleaved repetitions of ``seconds`` each (medians): the local native vector env with its
    default threads (all cores), a remote world with the server's default engine threads, and one
    with as many as the local env; then the round-trip latency of one step of a
    one-sub-environment world. The server runs in a child process unless ``address`` is given.
    Returns the figures; :func:`main` prints them."""
    process = None
    if address is None:
        process, address = _start_server_process([])
    try:
        # Any: the native vector env (its threads, its Box spaces), typed as a bare VectorEnv.
        local: Any = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
        threads = local.num_threads if hasattr(local, "num_threads") else (os.cpu_count() or 1)
        served = client.make_vec(address, env_id, num_envs)
        served_threads = served.get_attr("num_threads")[0]
        served_all = client.make_vec(address, env_id, num_envs, num_threads=threads)
        middle = 0.5 * (local.single_action_space.low + local.single_action_space.high)
        actions = np.tile(middle.astype(np.float32), (num_envs, 1))
        for venv in (local, served, served_all):
            venv.reset(seed=0)
        rates: dict[str, list[float]] = {"local": [], "remote": [], "remote_all_threads": []}
        for _ in range(repeats):
            rates["local"].append(_steps_per_second(local, actions, seconds))
            rates["remote"].append(_steps_per_second(served, actions, seconds))
            rates["remote_all_threads"].append(_steps_per_second(served_all, actions, seconds))
        for venv in (served, served_all, local):
            venv.close()
        one = client.make_vec(address, env_id, 1)
        one.reset(seed=0)
        for _ in range(100):
            one.step(actions[:1])
        round_trips = []
        for _ in range(latency_steps):
            start = time.perf_counter()
            one.step(actions[:1])
            round_trips.append(time.perf_counter() - start)
        one.close()
    finally:
        if process is not None:
            process.send_signal(signal.SIGINT)
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
    round_trips.sort()
    medians = {name: statistics.median(values) for name, values in rates.items()}
    return {
        "num_envs": num_envs,
        "local_threads": threads,
        "remote_threads": served_threads,
        "rates": rates,
        "medians": medians,
        "ratio": medians["remote"] / medians["local"],
        "ratio_all_threads": medians["remote_all_threads"] / medians["local"],
        "latency_median_s": statistics.median(round_trips),
        "latency_p90_s": round_trips[int(0.9 * len(round_trips))],
        "latency_p99_s": round_trips[int(0.99 * len(round_trips))],
    }


def _format_bench(result: dict[str, Any]) -> str:
    rates, medians = result["rates"], result["medians"]

    def row(label: str, name: str) -> str:
        each = ", ".join(f"{r / 1e6:.3f}" for r in rates[name])
        return f"  {label:44s} {medians[name] / 1e6:6.3f} M env-steps/s  ({each})"

    threads, served = result["local_threads"], result["remote_threads"]
    return "\n".join(
        [
            f"N = {result['num_envs']}, loopback, medians of {len(rates['local'])} interleaved repetitions (M env-steps/s each):",
            row(f"local native vector env, {threads} threads", "local"),
            row(f"remote, server default ({served} engine thread{'s' if served > 1 else ''})", "remote"),
            row(f"remote, {threads} engine threads", "remote_all_threads"),
            f"  remote / local: {100 * result['ratio']:.1f} % (server default), {100 * result['ratio_all_threads']:.1f} % "
            f"({threads} engine threads)",
            f"round trip of one step, N = 1: median {result['latency_median_s'] * 1e6:.0f} us, "
            f"p90 {result['latency_p90_s'] * 1e6:.0f} us, p99 {result['latency_p99_s'] * 1e6:.0f} us",
        ]
    )


def _parser() -> argparse.ArgumentParser:
    defaults = ServerLimits()
    parser = argparse.ArgumentParser(
        prog="python -m suspension_gym.serve",
        description=(
            "Serve suspension_gym's native vector envs over dm_env_rpc (gRPC). Each CreateWorld makes one vector env "
            "(settings: env_id, num_envs, seed and the env's keywords); connect with "
            "suspension_gym.remote.make_vec(address, env_id, num_envs, ...) or any dm_env_rpc client."
        ),
        epilog=(
            "Security: the default host 127.0.0.1 is reachable from this machine only. Binding another address "
            f"requires a token (--token or ${TOKEN_ENV_VAR}; clients send the gRPC metadata 'authorization: Bearer "
            "<token>'), ideally with TLS (--tls-cert/--tls-key), or an explicit --insecure. A token without TLS "
            "crosses the network in clear text."
        ),
    )
    parser.add_argument("--host", default=DEFAULT_HOST, help="address to bind (default: %(default)s, loopback only)")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT, help="port (default: %(default)s; 0: a free port)")
    parser.add_argument(
        "--token",
        default=os.environ.get(TOKEN_ENV_VAR),
        help=f"shared token every call must carry (default: ${TOKEN_ENV_VAR}; prefer the variable, "
        "a command line is visible to other users)",
    )
    parser.add_argument("--tls-cert", help="PEM certificate (chain) of the server: serve TLS only")
    parser.add_argument("--tls-key", help="PEM private key of --tls-cert")
    parser.add_argument(
        "--insecure",
        action="store_true",
        help="allow binding a non-loopback address without a token (anyone who reaches it can run environments)",
    )
    parser.add_argument("--max-worlds", type=int, default=defaults.max_worlds, help="worlds alive at once (default: %(default)s)")
    parser.add_argument(
        "--max-num-envs",
        type=int,
        default=defaults.max_num_envs,
        help="sub-environments per world (default: %(default)s; about 32 kB each)",
    )
    parser.add_argument(
        "--max-total-envs",
        type=int,
        default=defaults.max_total_envs,
        help="sub-environments of all worlds together (default: %(default)s)",
    )
    parser.add_argument(
        "--max-connections",
        type=int,
        default=defaults.max_connections,
        help="client connections at once, one server thread each (default: %(default)s)",
    )
    parser.add_argument(
        "--max-message-bytes",
        type=int,
        default=defaults.max_message_bytes,
        help="largest gRPC message either way, bytes (default: %(default)s)",
    )
    parser.add_argument(
        "--threads-per-world",
        type=int,
        default=defaults.threads_per_world,
        help="engine threads of a world unless its client asks (num_threads; default: %(default)s)",
    )
    parser.add_argument(
        "--max-threads-per-world",
        type=int,
        default=defaults.max_threads_per_world,
        help="the most engine threads a client may ask for (default: %(default)s, the cores)",
    )
    parser.add_argument("--verbose", action="store_true", help="log connections and worlds")
    bench_group = parser.add_argument_group("benchmark (instead of serving)")
    bench_group.add_argument(
        "--bench", action="store_true", help="measure remote vs local env-steps/s and the N = 1 round trip on loopback, then exit"
    )
    bench_group.add_argument("--bench-num-envs", type=int, default=1024, help="N of the throughput run (default: %(default)s)")
    bench_group.add_argument("--bench-seconds", type=float, default=2.0, help="seconds per repetition (default: %(default)s)")
    bench_group.add_argument("--bench-repeats", type=int, default=5, help="repetitions (default: %(default)s)")
    return parser


def main(argv: list[str] | None = None) -> None:
    """The command line: serve until SIGINT/SIGTERM, or ``--bench``."""
    parser = _parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING, format="%(asctime)s %(name)s %(levelname)s %(message)s"
    )
    if args.bench:
        result = bench(num_envs=args.bench_num_envs, seconds=args.bench_seconds, repeats=args.bench_repeats)
        print(_format_bench(result))
        return
    try:
        limits = ServerLimits(
            max_worlds=args.max_worlds,
            max_num_envs=args.max_num_envs,
            max_total_envs=args.max_total_envs,
            max_connections=args.max_connections,
            max_message_bytes=args.max_message_bytes,
            threads_per_world=args.threads_per_world,
            max_threads_per_world=args.max_threads_per_world,
        )
        server = serve(
            args.host,
            args.port,
            token=args.token,
            tls_cert=args.tls_cert,
            tls_key=args.tls_key,
            limits=limits,
            insecure=args.insecure,
        )
    except (ValueError, OSError) as exc:
        parser.error(str(exc))
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    scheme = "TLS" if server.tls else "plaintext"
    auth = "token required" if args.token else "no token"
    print(f"suspension_gym.serve ({scheme}, {auth}): listening on {server.address}", flush=True)
    stop.wait()
    server.stop(grace=2.0)
