"""A bounded load test of the environment server on loopback.

8 client processes step 2,500 times each (small worlds, short episodes, every result checked
bit for bit against a local vector env in the client), two of them interleaving malformed
requests; meanwhile 4 more clients are killed with SIGKILL mid-episode and one sends bytes that
are no protobuf message at all. No error may reach a well-behaved client, no world may be left
at the end, and the server's memory must stay flat. The server runs in this process so that its
worlds, connections and RSS can be read; the clients are this file run as a script.

Run ``pytest -s tests/remote/test_serve_load.py`` to see the figures.
"""

from __future__ import annotations

import gc
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np

STEADY_CLIENTS = 8
MALFORMED_CLIENTS = 2  # of the steady ones
STEPS = 2_500
KILLED_CLIENTS = 4
NUM_ENVS = 2
EPISODE_STEPS = 25
MALFORMED_EVERY = 100  # steps: 25 times per malformed client, each of the 13 kinds at least once


def rss_bytes() -> int:
    """Resident set size of this process (Linux)."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


def wait_until(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return predicate()


def spawn(role: str, address: str, seed: int, steps: int = STEPS) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, __file__, role, address, str(seed), str(steps)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_load_clients_killed_and_malformed_no_leak_flat_memory():
    from suspension_gym.remote import server as remote_server

    server = remote_server.serve(port=0, limits=remote_server.ServerLimits(max_worlds=16, max_connections=32))
    try:
        # Warm up (imports, allocator pools, one killed client) before the first RSS reading.
        warm = spawn("steady", server.address, 100, 500)
        victim = spawn("victim", server.address, 101, 10**6)
        assert victim.stdout.readline().startswith("stepping")
        victim.send_signal(signal.SIGKILL)
        victim.wait()
        assert warm.wait(timeout=120) == 0, warm.stderr.read()
        assert wait_until(lambda: server.world_count == 0, 20)
        gc.collect()
        rss_before = rss_bytes()
        created_before = server.service.worlds_created
        errors_before = server.service.errors_answered

        start = time.monotonic()
        steady = [spawn("malformed" if i < MALFORMED_CLIENTS else "steady", server.address, i) for i in range(STEADY_CLIENTS)]
        garbage = spawn("garbage", server.address, 50, 10**6)
        kills, peak_worlds = 0, 0
        for wave in range(KILLED_CLIENTS // 2):
            victims = [spawn("victim", server.address, 60 + 2 * wave + k, 10**6) for k in range(2)]
            for victim in victims:
                assert victim.stdout.readline().startswith("stepping")  # mid-episode, world alive
            peak_worlds = max(peak_worlds, server.world_count)
            time.sleep(0.5)
            for victim in victims:
                victim.send_signal(signal.SIGKILL)
                victim.wait()
                kills += 1
        summaries = []
        for process in steady:
            out, err = process.communicate(timeout=600)
            assert process.returncode == 0, err[-2000:]
            summaries.append(json.loads(out.strip().splitlines()[-1]))
        garbage_out, garbage_err = garbage.communicate(timeout=120)
        assert garbage.returncode == 0, garbage_err[-2000:]
        elapsed = time.monotonic() - start

        assert wait_until(lambda: server.world_count == 0 and server.connection_count == 0, 30), (
            f"left: {server.world_count} worlds, {server.connection_count} connections"
        )
        gc.collect()
        rss_after = rss_bytes()
        total_steps = sum(s["steps"] for s in summaries)
        malformed_sent = sum(s["malformed_sent"] for s in summaries)
        assert all(s["steps"] == STEPS and s["mismatches"] == 0 and s["unexpected_errors"] == 0 for s in summaries)
        assert malformed_sent == sum(s["malformed_refused"] for s in summaries) > 0
        figures = {
            "clients": STEADY_CLIENTS,
            "steps_each": STEPS,
            "total_steps": total_steps,
            "num_envs": NUM_ENVS,
            "episode_steps": EPISODE_STEPS,
            "clients_sending_malformed": MALFORMED_CLIENTS,
            "malformed_requests_refused": malformed_sent,
            "garbage_messages": 1,
            "killed_with_sigkill": kills,
            "worlds_created": server.service.worlds_created - created_before,
            "peak_worlds": peak_worlds,
            "worlds_at_end": server.world_count,
            "connections_at_end": server.connection_count,
            "errors_answered": server.service.errors_answered - errors_before,
            "rss_before_mib": round(rss_before / 2**20, 1),
            "rss_after_mib": round(rss_after / 2**20, 1),
            "seconds": round(elapsed, 1),
        }
        print("\nload test:", json.dumps(figures))
        # Every world made was freed: the steady clients' (closed), the killed ones' and the
        # garbage sender's (their streams ended); the malformed CreateWorld requests made none.
        assert figures["worlds_created"] == STEADY_CLIENTS + KILLED_CLIENTS + 1, figures
        assert server.service.worlds_destroyed == server.service.worlds_created
        # Memory flat: a generous bound (allocator noise), far below what leaked worlds would hold.
        assert rss_after - rss_before < 64 * 2**20, figures
    finally:
        server.stop(grace=0)


# ---------------------------------------------------------------------------------------------
# The clients (this file run as a script).
# ---------------------------------------------------------------------------------------------


def _malformed_requests(far) -> list:
    """(request, expected google.rpc code) pairs that the server must refuse, world unchanged."""
    from dm_env_rpc.v1 import dm_env_rpc_pb2, tensor_utils
    from google.rpc import code_pb2

    from suspension_gym import HALF_CAR_ID
    from suspension_gym.remote import protocol, wire

    def step(array) -> dm_env_rpc_pb2.StepRequest:
        return dm_env_rpc_pb2.StepRequest(
            actions={protocol.ACTION_UID: wire.pack_array(array)}, requested_observations=[protocol.OBSERVATION_UID]
        )

    nan = np.full((NUM_ENVS, 2), 1000.0, np.float32)
    nan[-1, -1] = np.nan
    bad = code_pb2.INVALID_ARGUMENT
    return [
        (step(nan), bad),
        (step(np.full((NUM_ENVS + 1, 2), 1000.0, np.float32)), bad),
        (step(np.full((NUM_ENVS, 2), 1000.0, np.float64)), bad),
        (step(np.full((NUM_ENVS, 2), -5.0, np.float32)), bad),
        (dm_env_rpc_pb2.StepRequest(actions={7: wire.pack_array(np.ones((NUM_ENVS, 2), np.float32))}), bad),
        (
            dm_env_rpc_pb2.StepRequest(
                actions={protocol.ACTION_UID: wire.pack_array(np.ones((NUM_ENVS, 2), np.float32))}, requested_observations=[12345]
            ),
            bad,
        ),
        (dm_env_rpc_pb2.JoinWorldRequest(world_name="no-such-world"), code_pb2.FAILED_PRECONDITION),  # joined already
        (dm_env_rpc_pb2.JoinWorldRequest(world_name=far.world_name), code_pb2.FAILED_PRECONDITION),
        (dm_env_rpc_pb2.DestroyWorldRequest(world_name="no-such-world"), code_pb2.NOT_FOUND),
        (
            dm_env_rpc_pb2.CreateWorldRequest(
                settings={
                    "env_id": tensor_utils.pack_tensor(HALF_CAR_ID),
                    "num_envs": tensor_utils.pack_tensor(1),
                    "no_such_keyword": tensor_utils.pack_tensor(1),
                }
            ),
            bad,
        ),
        (
            dm_env_rpc_pb2.CreateWorldRequest(
                settings={"env_id": tensor_utils.pack_tensor("CartPole-v1"), "num_envs": tensor_utils.pack_tensor(1)}
            ),
            bad,
        ),
        (dm_env_rpc_pb2.ResetRequest(settings={"seed": tensor_utils.pack_tensor(-4)}), bad),
        (dm_env_rpc_pb2.EnvironmentRequest(), bad),
    ]


def _client(role: str, address: str, seed: int, steps: int) -> None:
    import gymnasium as gym
    from dm_env_rpc.v1 import dm_env_rpc_pb2, error
    from google.rpc import code_pb2

    from suspension_gym import HALF_CAR_ID, remote

    kwargs = {"max_episode_steps": EPISODE_STEPS, "num_threads": 1}
    far = remote.make_vec(address, HALF_CAR_ID, NUM_ENVS, **kwargs)
    near = gym.make_vec(HALF_CAR_ID, num_envs=NUM_ENVS, vectorization_mode="vector_entry_point", **kwargs)
    rng = np.random.default_rng(seed)
    mismatches = unexpected = malformed_sent = malformed_refused = 0
    obs_far, _ = far.reset(seed=seed)
    obs_near, _ = near.reset(seed=seed)
    mismatches += not np.array_equal(obs_far, obs_near)
    low, high = near.single_action_space.low, near.single_action_space.high
    malformed = _malformed_requests(far) if role == "malformed" else []
    done = 0
    deadline = time.monotonic() + 300  # bounded in time too (victims step until killed)
    while done < steps and time.monotonic() < deadline:
        actions = rng.uniform(low, high, size=(NUM_ENVS, 2)).astype(np.float32)
        try:
            result_far = far.step(actions)
        except Exception as exc:  # noqa: BLE001 - counted: a well-behaved client must see none
            unexpected += 1
            print(f"unexpected error: {exc!r}", file=sys.stderr)
            break
        result_near = near.step(actions)
        same = all(np.array_equal(a, b) for a, b in zip(result_far[:4], result_near[:4]))
        same = (
            same
            and sorted(result_far[4]) == sorted(result_near[4])
            and all(np.array_equal(result_far[4][k], result_near[4][k]) for k in result_near[4])
        )
        mismatches += not same
        done += 1
        if role == "victim" and done == 3 * EPISODE_STEPS + 7:
            print("stepping", flush=True)  # mid-episode: the test kills this process now
        if role == "garbage" and done == 2 * EPISODE_STEPS + 3:
            # Bytes that are no EnvironmentRequest: gRPC ends this stream; the server frees the world.
            try:
                far.connection.exchange(b"\xff\xff\xff\xff not protobuf")
            except Exception:  # noqa: BLE001 - expected: the stream is gone
                print(json.dumps({"garbage_refused": True}))
                return
            raise SystemExit("the server answered a garbage message")
        if malformed and done % MALFORMED_EVERY == 0:
            request, code = malformed[(done // MALFORMED_EVERY) % len(malformed)]
            malformed_sent += 1
            try:
                if isinstance(request, dm_env_rpc_pb2.EnvironmentRequest):
                    answer = far.connection.exchange(request)
                    refused = answer.WhichOneof("payload") == "error" and answer.error.code == code
                else:
                    far.connection.send(request)
                    refused = False
            except error.DmEnvRpcError as exc:
                refused = exc.code == code
            malformed_refused += refused
            # A step before join, on a second connection of the same client.
            other = remote.connect(address)
            try:
                other.send(dm_env_rpc_pb2.StepRequest())
            except error.DmEnvRpcError as exc:
                malformed_refused += exc.code == code_pb2.FAILED_PRECONDITION
            malformed_sent += 1
            other.close()
    far.close()
    near.close()
    print(
        json.dumps(
            {
                "role": role,
                "steps": done,
                "mismatches": mismatches,
                "unexpected_errors": unexpected,
                "malformed_sent": malformed_sent,
                "malformed_refused": malformed_refused,
            }
        )
    )
    sys.exit(1 if (mismatches or unexpected) else 0)


if __name__ == "__main__":
    _client(sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]))
    os._exit(0)
