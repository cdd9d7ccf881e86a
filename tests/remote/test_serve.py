"""The environment server (suspension_gym.remote.server) and its client (suspension_gym.remote).

dm_env_rpc's own compliance suites, remote vs local bit for bit in every autoreset mode, the
protocol's dm_env_adaptor as a client, errors as values (each followed by a check that the world
did not change), disconnects, token and TLS, limits and the command line. The server runs
in-process on a free loopback port.
"""

from __future__ import annotations

import gc
import shutil
import signal
import subprocess
import sys
import threading
import time

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

pytest.importorskip("dm_env_rpc", reason="the server needs the serve extra")

import dm_env  # noqa: E402
from dm_env_rpc.v1 import compliance, dm_env_adaptor, dm_env_rpc_pb2, error, spec_manager, tensor_utils  # noqa: E402
from dm_env_rpc.v1.extensions import properties as dm_env_rpc_properties  # noqa: E402
from google.rpc import code_pb2  # noqa: E402

import suspension_gym  # noqa: E402
from suspension_gym import baselines, remote  # noqa: E402
from suspension_gym.errors import UnexpectedKeywordError  # noqa: E402
from suspension_gym.remote import cli, protocol, wire  # noqa: E402
from suspension_gym.remote import server as remote_server  # noqa: E402

HALF, QUARTER = suspension_gym.HALF_CAR_ID, suspension_gym.QUARTER_CAR_ID

_SERVER: remote_server.Server | None = None
_SERVER_LOCK = threading.Lock()


def without_rendering(metadata: dict) -> dict:
    """An env's metadata without its render entries (the remote env does not render)."""
    return {k: v for k, v in metadata.items() if k not in ("render_modes", "render_fps")}


def shared_server() -> remote_server.Server:
    """One in-process server for the whole module (started on first use)."""
    global _SERVER
    with _SERVER_LOCK:
        if _SERVER is None:
            _SERVER = remote_server.serve(
                port=0,
                limits=remote_server.ServerLimits(max_worlds=12, max_num_envs=64, max_total_envs=256, max_threads_per_world=2),
            )
        return _SERVER


def teardown_module() -> None:
    global _SERVER
    if _SERVER is not None:
        _SERVER.stop(grace=0)
        _SERVER = None


def wait_until(predicate, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return predicate()


def world_settings(env_id: str = HALF, num_envs: int = 2, **kwargs) -> dict[str, dm_env_rpc_pb2.Tensor]:
    settings = {"env_id": env_id, "num_envs": num_envs, "num_threads": 1, "max_episode_steps": 6, **kwargs}
    return {name: tensor_utils.pack_tensor(value) for name, value in settings.items()}


def local_vec(env_id: str = HALF, num_envs: int = 2, **kwargs) -> gym.vector.VectorEnv:
    return gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", num_threads=1, **kwargs)


def assert_same_infos(remote_infos: dict, local_infos: dict) -> None:
    assert list(remote_infos) == list(local_infos)
    for key, expected in local_infos.items():
        got = remote_infos[key]
        if isinstance(expected, dict):
            assert_same_infos(got, expected)
        elif key == "final_obs":
            for a, b in zip(got, expected):
                assert (a is None) == (b is None)
                if b is not None:
                    assert a.dtype == b.dtype and np.array_equal(a, b)
        else:
            assert got.dtype == expected.dtype, key
            np.testing.assert_array_equal(got, expected, err_msg=key)


def assert_same_step(remote_result: tuple, local_result: tuple) -> None:
    for got, expected in zip(remote_result[:4], local_result[:4]):
        assert got.dtype == expected.dtype and got.shape == expected.shape
        assert got.tobytes() == expected.tobytes()  # bit for bit, NaN payloads and signed zeros included
    assert_same_infos(remote_result[4], local_result[4])


class ServerConnection:
    """A raw dm_env_rpc connection to the shared server."""

    def __init__(self) -> None:
        self.server = shared_server()
        self.connection = remote.connect(self.server.address)

    def close(self) -> None:
        self.connection.close()


class JoinedConnection(ServerConnection):
    """A connection that created and joined a two-sub-environment half-car world."""

    def __init__(self, **settings) -> None:
        super().__init__()
        self.world_name = self.connection.send(dm_env_rpc_pb2.CreateWorldRequest(settings=world_settings(**settings))).world_name
        self.specs = self.connection.send(dm_env_rpc_pb2.JoinWorldRequest(world_name=self.world_name)).specs

    def close(self) -> None:
        try:
            self.connection.send(dm_env_rpc_pb2.LeaveWorldRequest())
            self.connection.send(dm_env_rpc_pb2.DestroyWorldRequest(world_name=self.world_name))
        finally:
            super().close()


# ---------------------------------------------------------------------------------------------
# dm_env_rpc's own compliance test cases.
# ---------------------------------------------------------------------------------------------


class TestComplianceStep(compliance.Step):
    @property
    def connection(self):
        return self._joined.connection

    @property
    def specs(self):
        return self._joined.specs

    @property
    def required_actions(self):
        action = np.full((2, 2), 1000.0, dtype=np.float32)
        return {protocol.ACTION_UID: wire.pack_array(action)}

    def setUp(self):
        super().setUp()
        self._joined = JoinedConnection()

    def tearDown(self):
        self._joined.close()
        super().tearDown()


class TestComplianceCreateDestroyWorld(compliance.CreateDestroyWorld):
    @property
    def connection(self):
        return self._connection.connection

    @property
    def required_world_settings(self):
        return {name: tensor_utils.pack_tensor(value) for name, value in {"env_id": HALF, "num_envs": 2}.items()}

    @property
    def invalid_world_settings(self):
        # (the suite merges each into the required settings, which win for env_id and num_envs:
        # those are checked in test_create_world_errors_name_the_setting)
        return {
            "no_such_keyword": tensor_utils.pack_tensor(1),
            "speed_kmh": tensor_utils.pack_tensor(-5.0),
            "num_threads": tensor_utils.pack_tensor(1000),
            "params.no_such_parameter": tensor_utils.pack_tensor(1.0),
            "seed": tensor_utils.pack_tensor("zero"),
        }

    @property
    def has_multiple_world_support(self):
        return True

    def setUp(self):
        super().setUp()
        self._connection = ServerConnection()

    def tearDown(self):
        self._connection.close()
        super().tearDown()


class TestComplianceJoinLeaveWorld(compliance.JoinLeaveWorld):
    @property
    def connection(self):
        return self._connection.connection

    @property
    def world_name(self):
        return self._world_name

    @property
    def invalid_join_settings(self):
        return {"invalid_setting": tensor_utils.pack_tensor(123)}

    def setUp(self):
        self._connection = ServerConnection()
        self._world_name = self.connection.send(dm_env_rpc_pb2.CreateWorldRequest(settings=world_settings())).world_name
        super().setUp()

    def tearDown(self):
        super().tearDown()
        try:
            self.connection.send(dm_env_rpc_pb2.DestroyWorldRequest(world_name=self.world_name))
        finally:
            self._connection.close()


class TestComplianceReset(compliance.Reset):
    @property
    def connection(self):
        return self._connection.connection

    def join_world(self):
        return self.connection.send(dm_env_rpc_pb2.JoinWorldRequest(world_name=self._world_name)).specs

    def setUp(self):
        self._connection = ServerConnection()
        self._world_name = self.connection.send(dm_env_rpc_pb2.CreateWorldRequest(settings=world_settings())).world_name
        super().setUp()

    def tearDown(self):
        super().tearDown()
        try:
            self.connection.send(dm_env_rpc_pb2.LeaveWorldRequest())
            self.connection.send(dm_env_rpc_pb2.DestroyWorldRequest(world_name=self._world_name))
        finally:
            self._connection.close()


class TestComplianceResetWorld(compliance.ResetWorld):
    @property
    def connection(self):
        return self._connection.connection

    @property
    def world_name(self):
        return self._world_name

    @property
    def required_reset_world_settings(self):
        return {"seed": tensor_utils.pack_tensor(3)}

    def setUp(self):
        self._connection = ServerConnection()
        self._world_name = self.connection.send(dm_env_rpc_pb2.CreateWorldRequest(settings=world_settings())).world_name
        super().setUp()

    def tearDown(self):
        super().tearDown()
        try:
            self.connection.send(dm_env_rpc_pb2.DestroyWorldRequest(world_name=self._world_name))
        finally:
            self._connection.close()


def test_specs_name_every_tensor():
    joined = JoinedConnection()
    try:
        observations = spec_manager.SpecManager(joined.specs.observations)
        assert {
            "observation",
            "reward",
            "discount",
            "terminated",
            "truncated",
            "episode_ended",
            "episode.episode_length",
            "episode.iso_weighted_heave_rms",
        } <= set(observations.names())
        assert observations.name_to_spec("episode.episode_length").dtype == dm_env_rpc_pb2.INT64
        assert list(observations.name_to_spec("observation").shape) == [2, 12]
        assert spec_manager.SpecManager(joined.specs.actions).name_to_uid("action") == protocol.ACTION_UID
    finally:
        joined.close()


def test_compliance_suites_left_no_world():
    server = shared_server()
    assert wait_until(lambda: server.world_count == 0 and server.connection_count == 0)


# ---------------------------------------------------------------------------------------------
# Remote vs local, bit for bit.
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED])
@pytest.mark.parametrize(
    "env_id, kwargs",
    [
        (HALF, {}),
        (QUARTER, {"normalize_actions": True, "observation_mode": "full"}),
        (
            HALF,
            {
                "params": {"sprung_mass": 650.0},
                "speed_kmh_range": (40.0, 90.0),
                "road_class_choices": ["B", "D"],
                "reward_weights": {"heave": 2.0},
            },
        ),
    ],
)
def test_remote_matches_local_over_autoresets(mode, env_id, kwargs):
    server = shared_server()
    num_envs, episode = 3, 5
    kwargs = {"max_episode_steps": episode, "autoreset_mode": mode, **kwargs}
    far = remote.make_vec(server.address, env_id, num_envs, num_threads=1, **kwargs)
    near = local_vec(env_id, num_envs, **kwargs)
    try:
        assert far.single_action_space == near.single_action_space
        assert far.single_observation_space == near.single_observation_space
        assert far.action_space == near.action_space and far.observation_space == near.observation_space
        assert far.num_envs == near.num_envs
        # The same metadata, but for rendering: the remote env does not render.
        assert without_rendering(far.metadata) == without_rendering(near.metadata)
        assert far.metadata["render_modes"] == [] and far.render_mode is None
        obs_far, info_far = far.reset(seed=11)
        obs_near, info_near = near.reset(seed=11)
        assert obs_far.tobytes() == obs_near.tobytes() and info_far == info_near == {}
        rng = np.random.default_rng(0)
        low, high = near.single_action_space.low, near.single_action_space.high
        episodes_ended = 0
        for t in range(4 * episode + 2):
            # Some actions beyond the bounds: they saturate remotely exactly as locally.
            actions = rng.uniform(low - 0.2 * (high - low), high + 0.2 * (high - low), size=(num_envs, len(low)))
            actions = actions.astype(np.float32 if t % 2 else np.float64)
            result_far, result_near = far.step(actions), near.step(actions)
            assert_same_step(result_far, result_near)
            done = result_near[2] | result_near[3]
            episodes_ended += int(done.sum())
            if mode == AutoresetMode.DISABLED and done.any():
                obs_far, _ = far.reset(options={"reset_mask": done})
                obs_near, _ = near.reset(options={"reset_mask": done})
                assert obs_far.tobytes() == obs_near.tobytes()
        assert episodes_ended >= 3 * num_envs  # several autoresets happened
        assert "episode_length" in result_near[4] or episodes_ended  # infos crossed with their int64 counts
        # A second seeded reset with one seed per sub-environment.
        obs_far, _ = far.reset(seed=[5, 9, 2])
        obs_near, _ = near.reset(seed=[5, 9, 2])
        assert obs_far.tobytes() == obs_near.tobytes()
        assert_same_step(far.step(np.tile(low, (num_envs, 1))), near.step(np.tile(low, (num_envs, 1))))
    finally:
        far.close()
        near.close()


def test_episode_metrics_cross_with_their_dtypes():
    server = shared_server()
    far = remote.make_vec(server.address, HALF, 2, num_threads=1, max_episode_steps=3)
    near = local_vec(HALF, 2, max_episode_steps=3)
    far.reset(seed=1)
    near.reset(seed=1)
    actions = np.full((2, 2), 1500.0, dtype=np.float32)
    for _ in range(2):
        assert far.step(actions)[4] == {} and near.step(actions)[4] == {}
    infos_far, infos_near = far.step(actions)[4], near.step(actions)[4]
    assert infos_far["episode_length"].dtype == np.int64 and list(infos_far["episode_length"]) == [3, 3]
    assert infos_far["iso_weighted_heave_rms"].dtype == np.float64
    assert_same_infos(infos_far, infos_near)
    far.close()
    near.close()


def test_get_attr_reads_the_servers_facts():
    server = shared_server()
    kwargs = {"max_episode_steps": 40, "params": {"sprung_mass": 700.0}, "normalize_actions": True}
    far = remote.make_vec(server.address, HALF, 2, num_threads=1, **kwargs)
    near = local_vec(HALF, 2, **kwargs)
    try:
        for name in (
            "episode_steps",
            "control_dt",
            "physics_dt",
            "normalize_actions",
            "observation_mode",
            "model",
            "travel_limit",
            "observation_names",
            "state_names",
            "info_names",
            "params",
            "reward_weights",
            "action_space",
            "observation_space",
            "damper_model",
            "mr_force_scale",
        ):
            assert far.get_attr(name) == near.get_attr(name), name
        assert [without_rendering(m) for m in far.get_attr("metadata")] == [
            without_rendering(m) for m in near.get_attr("metadata")
        ]
        for bounds in ("damping_bounds", "command_bounds"):
            bounds_far, bounds_near = far.get_attr(bounds)[0], near.get_attr(bounds)[0]
            assert all(np.array_equal(a, b) for a, b in zip(bounds_far, bounds_near)), bounds
        assert far.get_attr("mr_force_scale") == (None, None)
        far.reset(seed=4)
        near.reset(seed=4)
        far.step(np.zeros((2, 2), np.float32))
        near.step(np.zeros((2, 2), np.float32))
        for a, b in zip(far.get_attr("state"), near.get_attr("state")):
            assert np.array_equal(a, b)
        with pytest.raises(AttributeError, match="episode_steps"):
            far.get_attr("no_such_attribute")
        with pytest.raises(AttributeError):
            far.set_attr("speed_kmh", [1, 2])
    finally:
        far.close()
        near.close()


def act_alike(far, near, law, steps=30):
    """The law made for each of a served and a local vector env; stepped together from one seed,
    they observe and act alike. Returns the two policies."""
    policies = [baselines.make(law, env) for env in (far, near)]
    obs = [env.reset(seed=3)[0] for env in (far, near)]
    for _ in range(steps):
        np.testing.assert_array_equal(*obs)
        actions = [p.predict(o)[0] for p, o in zip(policies, obs)]
        np.testing.assert_array_equal(*actions)
        obs = [env.step(a)[0] for env, a in zip((far, near), actions)]
    return policies


def test_a_remote_mr_damper_env_gives_its_facts_and_a_law_acts_as_locally():
    server = shared_server()
    kwargs = {"max_episode_steps": 30, "damper_model": "mr", "mr_force_scale": 0.5}
    far = remote.make_vec(server.address, HALF, 2, num_threads=1, **kwargs)
    near = local_vec(HALF, 2, **kwargs)
    try:
        assert far.get_attr("damper_model") == ("mr", "mr") and far.get_attr("mr_force_scale") == (0.5, 0.5)
        assert far.single_action_space == near.single_action_space
        act_alike(far, near, "skyhook_on_off")
    finally:
        far.close()
        near.close()


def test_a_remote_env_with_road_preview_serves_its_entries_and_the_preview_law_acts_as_locally():
    server = shared_server()
    kwargs = {"max_episode_steps": 30, "preview_distance": 3.0, "preview_noise": 0.002, "observation_mode": "full"}
    far = remote.make_vec(server.address, HALF, 2, num_threads=1, **kwargs)
    near = local_vec(HALF, 2, **kwargs)
    try:
        assert far.get_attr("preview_distance") == (3.0, 3.0)
        np.testing.assert_array_equal(far.get_attr("speed_range"), near.get_attr("speed_range"))
        assert far.single_observation_space == near.single_observation_space
        policies = act_alike(far, near, "clipped_preview_lqr")
        np.testing.assert_array_equal(policies[0].preview_gain, policies[1].preview_gain)
    finally:
        far.close()
        near.close()


def test_protocols_own_dm_env_adaptor_client():
    """dm_env_rpc's DmEnvAdaptor steps a world created with dm_env_adaptor.create_world."""
    server = shared_server()
    connection = remote.connect(server.address)
    settings = {
        "env_id": HALF,
        "num_envs": 2,
        "num_threads": 1,
        "max_episode_steps": 4,
        "seed": 21,
        "params": {"sprung_mass": 640.0},
    }
    world = dm_env_adaptor.create_world(connection, settings)
    env = dm_env_adaptor.join_world(connection, world, {})
    near = local_vec(HALF, 2, max_episode_steps=4, params={"sprung_mass": 640.0})
    try:
        spec = env.action_spec()["action"]
        assert spec.shape == (2, 2) and spec.dtype == np.float32
        assert np.array_equal(spec.minimum, np.tile(near.single_action_space.low, (2, 1)))
        assert env.observation_spec()["observation"].shape == (2, near.single_observation_space.shape[0])
        first = env.reset()
        assert first.step_type == dm_env.StepType.FIRST
        assert np.array_equal(first.observation["observation"], near.reset(seed=21)[0])
        actions = np.full((2, 2), 900.0, dtype=np.float32)
        for _ in range(9):
            timestep = env.step({"action": actions})
            obs, reward, terminated, truncated, infos = near.step(actions)
            assert timestep.step_type == dm_env.StepType.MID  # the batch sequence goes on; sub-envs reset themselves
            assert np.array_equal(timestep.observation["observation"], obs)
            assert np.array_equal(timestep.reward, reward)
            assert np.array_equal(timestep.discount, 1.0 - terminated)
            assert np.array_equal(timestep.observation["truncated"], truncated)
            ended = timestep.observation["episode_ended"]
            if infos:
                assert ended.all()
                assert np.array_equal(timestep.observation["episode"]["episode_return"], infos["episode_return"])
                assert timestep.observation["episode"]["episode_length"].dtype == np.int64
            else:
                assert not ended.any() and timestep.observation["episode"]["episode_return"].shape == (0,)
        properties = dm_env_rpc_properties.PropertiesExtension(connection)
        assert properties["episode_steps"] == 4
        assert properties["params.sprung_mass"] == 640.0
        assert "sprung_mass" in {spec.key.split(".", 1)[1] for spec in properties.list("params")}
        with pytest.raises(PermissionError):
            properties["episode_steps"] = 5
    finally:
        env.close()
        connection.send(dm_env_rpc_pb2.DestroyWorldRequest(world_name=world))
        connection.close()
        near.close()


def dm_env_agent_loop(env: dm_env.Environment, episodes: int, reset_each_episode: bool) -> list[tuple]:
    """A dm_env agent loop written against the dm_env API alone (as acme's EnvironmentLoop):
    per episode its return, its length and the discount of its LAST step. Each episode begins
    with ``env.reset()``, or (``reset_each_episode=False``) with the step after LAST, which
    dm_env says begins the next episode (FIRST)."""
    action = {"action": np.full(env.action_spec()["action"].shape, 1500.0, dtype=np.float32)}
    episodes_seen: list[tuple] = []
    timestep = env.reset()
    while len(episodes_seen) < episodes:
        assert timestep.first()
        episode_return, length = 0.0, 0
        while True:
            timestep = env.step(action)
            assert not timestep.first()
            episode_return += float(timestep.reward[0])
            length += 1
            if timestep.last():
                break
            assert length < 100, "the episode never ended with a LAST step"
        episodes_seen.append((episode_return, length, float(timestep.discount[0]), timestep.observation["episode"]))
        timestep = env.reset() if reset_each_episode else env.step(action)
    return episodes_seen


@pytest.mark.parametrize("reset_each_episode", [True, False], ids=["reset after LAST", "step after LAST"])
def test_a_dm_env_agent_sees_every_episode_end_of_a_one_env_world(reset_each_episode):
    """A world of one sub-environment follows dm_env's episodes: the truncating step is LAST with
    discount 1, a terminating one LAST with discount 0, and the next episode begins with FIRST;
    the loop's returns and lengths are the env's own episode metrics (and, stepping on after
    LAST, the local env's episodes under its NextStep autoreset, bit for bit)."""
    server = shared_server()
    connection = remote.connect(server.address)
    worlds = []
    try:
        world = dm_env_adaptor.create_world(
            connection, {"env_id": QUARTER, "num_envs": 1, "num_threads": 1, "max_episode_steps": 5, "seed": 3}
        )
        worlds.append(world)
        env = dm_env_adaptor.join_world(connection, world, {})
        seen = dm_env_agent_loop(env, 3, reset_each_episode)
        assert [(length, discount) for _, length, discount, _ in seen] == [(5, 1.0)] * 3
        for episode_return, _, _, metrics in seen:
            assert episode_return == pytest.approx(float(metrics["episode_return"][0]), rel=1e-12)
            assert metrics["episode_length"].tolist() == [5]
        if not reset_each_episode:
            near = local_vec(QUARTER, 1, max_episode_steps=5)
            near.reset(seed=3)
            local_returns = []
            while len(local_returns) < 3:
                _, _, _, _, infos = near.step(np.full((1, 1), 1500.0, dtype=np.float32))
                if infos:
                    local_returns.append(float(infos["episode_return"][0]))
            assert [episode_return for episode_return, *_ in seen] == pytest.approx(local_returns, rel=1e-12)
            near.close()
        env.close()
        # A non-finite state terminates: LAST with discount 0, then FIRST.
        world = dm_env_adaptor.create_world(
            connection,
            {"env_id": QUARTER, "num_envs": 1, "num_threads": 1, "road": "bump", "bump_height": 1e307, "bump_start": 0.0},
        )
        worlds.append(world)
        env = dm_env_adaptor.join_world(connection, world, {})
        seen = dm_env_agent_loop(env, 2, reset_each_episode)
        assert [(length, discount) for _, length, discount, _ in seen] == [(1, 0.0)] * 2
        assert [episode_return for episode_return, *_ in seen] == [-1000.0] * 2
        env.close()
    finally:
        for world in worlds:
            connection.send(dm_env_rpc_pb2.DestroyWorldRequest(world_name=world))
        connection.close()


def test_create_world_seed_and_reset_world_seed_name_the_roads():
    joined = JoinedConnection(seed=7)
    try:
        first = joined.connection.send(dm_env_rpc_pb2.StepRequest(requested_observations=[protocol.OBSERVATION_UID]))
        near = local_vec(HALF, 2, max_episode_steps=6)
        assert np.array_equal(wire.unpack_array(first.observations[protocol.OBSERVATION_UID]), near.reset(seed=7)[0])
        joined.connection.send(
            dm_env_rpc_pb2.ResetWorldRequest(world_name=joined.world_name, settings={"seed": tensor_utils.pack_tensor(8)})
        )
        again = joined.connection.send(dm_env_rpc_pb2.StepRequest(requested_observations=[protocol.OBSERVATION_UID]))
        assert np.array_equal(wire.unpack_array(again.observations[protocol.OBSERVATION_UID]), near.reset(seed=8)[0])
        near.close()
    finally:
        joined.close()


def test_reset_world_from_another_connection_interrupts_the_agent():
    server = shared_server()
    joined = JoinedConnection()
    other = remote.connect(server.address)
    try:
        step = dm_env_rpc_pb2.StepRequest(
            actions={protocol.ACTION_UID: wire.pack_array(np.full((2, 2), 800, np.float32))},
            requested_observations=[protocol.OBSERVATION_UID],
        )
        assert joined.connection.send(step).state == dm_env_rpc_pb2.RUNNING  # first step: the sequence begins
        last = joined.connection.send(step)
        other.send(dm_env_rpc_pb2.ResetWorldRequest(world_name=joined.world_name, settings={"seed": tensor_utils.pack_tensor(2)}))
        interrupted = joined.connection.send(step)
        assert interrupted.state == dm_env_rpc_pb2.INTERRUPTED
        assert interrupted.observations == last.observations  # the last observation of the ended sequence
        begun = joined.connection.send(step)
        assert begun.state == dm_env_rpc_pb2.RUNNING
        near = local_vec(HALF, 2, max_episode_steps=6)
        assert np.array_equal(wire.unpack_array(begun.observations[protocol.OBSERVATION_UID]), near.reset(seed=2)[0])
        near.close()
        with pytest.raises(error.DmEnvRpcError, match="agent joined from another connection"):
            other.send(dm_env_rpc_pb2.DestroyWorldRequest(world_name=joined.world_name))
        with pytest.raises(error.DmEnvRpcError, match="already has its agent"):
            other.send(dm_env_rpc_pb2.JoinWorldRequest(world_name=joined.world_name))
    finally:
        other.close()
        joined.close()


# ---------------------------------------------------------------------------------------------
# Errors are values: named, and the world unchanged.
# ---------------------------------------------------------------------------------------------


def expect_error(connection, request, code: int, *words: str) -> None:
    with pytest.raises(error.DmEnvRpcError) as caught:
        connection.send(request)
    assert caught.value.code == code, caught.value
    for word in words:
        assert word in caught.value.message, (word, caught.value.message)


def test_bad_requests_answer_named_errors_and_change_nothing():
    shared_server()
    joined = JoinedConnection()
    connection = joined.connection
    near = local_vec(HALF, 2, max_episode_steps=6)
    requested = sorted(joined.specs.observations)
    good = np.full((2, 2), 1200.0, dtype=np.float32)

    def step(actions_tensor):
        return dm_env_rpc_pb2.StepRequest(actions={protocol.ACTION_UID: actions_tensor}, requested_observations=requested)

    def assert_world_unchanged():
        response = connection.send(step(wire.pack_array(good)))
        obs, reward, *_ = near.step(good)
        assert np.array_equal(wire.unpack_array(response.observations[protocol.OBSERVATION_UID]), obs)
        assert np.array_equal(wire.unpack_array(response.observations[protocol.REWARD_UID]), reward)

    try:
        connection.send(dm_env_rpc_pb2.ResetRequest(settings={"seed": tensor_utils.pack_tensor(3)}))
        connection.send(dm_env_rpc_pb2.StepRequest())
        near.reset(seed=3)
        assert_world_unchanged()
        bad_nan = good.copy()
        bad_nan[1, 0] = np.nan
        cases = [
            (step(wire.pack_array(bad_nan)), code_pb2.INVALID_ARGUMENT, ["finite", "sub-environment 1"]),
            (step(wire.pack_array(np.full((3, 2), 1200.0, np.float32))), code_pb2.INVALID_ARGUMENT, ["shape", "[2, 2]"]),
            (step(wire.pack_array(np.full((2, 2, 1), 1200.0, np.float32))), code_pb2.INVALID_ARGUMENT, ["shape"]),
            (step(wire.pack_array(good.astype(np.float64))), code_pb2.INVALID_ARGUMENT, ["float32", "doubles"]),
            (step(tensor_utils.pack_tensor(np.full((2, 2), 1200, np.int32))), code_pb2.INVALID_ARGUMENT, ["float32"]),
            (step(wire.pack_array(np.full((2, 2), 1e9, np.float32))), code_pb2.INVALID_ARGUMENT, ["above the maximum"]),
            (step(wire.pack_array(np.full((2, 2), -1.0, np.float32))), code_pb2.INVALID_ARGUMENT, ["below the minimum"]),
            (dm_env_rpc_pb2.StepRequest(), code_pb2.INVALID_ARGUMENT, ["missing action", "action"]),
            (dm_env_rpc_pb2.StepRequest(actions={9: wire.pack_array(good)}), code_pb2.INVALID_ARGUMENT, ["uid 9"]),
            (
                dm_env_rpc_pb2.StepRequest(actions={protocol.ACTION_UID: wire.pack_array(good)}, requested_observations=[999]),
                code_pb2.INVALID_ARGUMENT,
                ["observation uid 999"],
            ),
            (dm_env_rpc_pb2.JoinWorldRequest(world_name=joined.world_name), code_pb2.FAILED_PRECONDITION, ["already joined"]),
            (
                dm_env_rpc_pb2.DestroyWorldRequest(world_name=joined.world_name),
                code_pb2.FAILED_PRECONDITION,
                ["LeaveWorldRequest"],
            ),
            (dm_env_rpc_pb2.DestroyWorldRequest(world_name="no-such-world"), code_pb2.NOT_FOUND, ["no-such-world"]),
            (dm_env_rpc_pb2.ResetWorldRequest(world_name="no-such-world"), code_pb2.NOT_FOUND, ["no-such-world"]),
            (
                dm_env_rpc_pb2.ResetRequest(settings={"seed": tensor_utils.pack_tensor(-1)}),
                code_pb2.INVALID_ARGUMENT,
                ["seed", "non-negative"],
            ),
            (dm_env_rpc_pb2.ResetRequest(settings={"seed": tensor_utils.pack_tensor(1.5)}), code_pb2.INVALID_ARGUMENT, ["seed"]),
            (
                dm_env_rpc_pb2.ResetRequest(settings={"reset_mask": wire.pack_array(np.ones(3, bool))}),
                code_pb2.INVALID_ARGUMENT,
                ["reset_mask", "2 bools"],
            ),
            (
                dm_env_rpc_pb2.ResetRequest(settings={"options": tensor_utils.pack_tensor(1)}),
                code_pb2.INVALID_ARGUMENT,
                ["options", "seed, reset_mask"],
            ),
        ]
        for request, code, words in cases:
            expect_error(connection, request, code, *words)
            assert_world_unchanged()
        # A request with no payload at all, sent on the raw stream.
        answer = connection.exchange(dm_env_rpc_pb2.EnvironmentRequest())
        assert answer.WhichOneof("payload") == "error" and "empty EnvironmentRequest" in answer.error.message
        assert_world_unchanged()
        # Unknown extensions and write_property are refused.
        from google.protobuf import any_pb2, wrappers_pb2

        unknown = any_pb2.Any()
        unknown.Pack(wrappers_pb2.StringValue(value="x"))
        expect_error(connection, unknown, code_pb2.UNIMPLEMENTED, "unknown extension")
        assert_world_unchanged()
    finally:
        near.close()
        joined.close()


def test_step_and_reset_before_join_and_unknown_world():
    connection = ServerConnection()
    try:
        step = dm_env_rpc_pb2.StepRequest(actions={protocol.ACTION_UID: wire.pack_array(np.ones((2, 2), np.float32))})
        expect_error(connection.connection, step, code_pb2.FAILED_PRECONDITION, "JoinWorldRequest before StepRequest")
        expect_error(connection.connection, dm_env_rpc_pb2.ResetRequest(), code_pb2.FAILED_PRECONDITION, "JoinWorldRequest")
        expect_error(connection.connection, dm_env_rpc_pb2.JoinWorldRequest(world_name="nope"), code_pb2.NOT_FOUND, "'nope'")
    finally:
        connection.close()


@pytest.mark.parametrize(
    "settings, code, words",
    [
        ({"env_id": "CartPole-v1", "num_envs": 2}, code_pb2.INVALID_ARGUMENT, ["env_id", HALF]),
        ({"env_id": HALF}, code_pb2.INVALID_ARGUMENT, ["num_envs"]),
        ({"num_envs": 2}, code_pb2.INVALID_ARGUMENT, ["env_id"]),
        ({"env_id": HALF, "num_envs": 0}, code_pb2.INVALID_ARGUMENT, ["num_envs", "1..64"]),
        ({"env_id": HALF, "num_envs": 65}, code_pb2.INVALID_ARGUMENT, ["num_envs", "1..64"]),
        ({"env_id": HALF, "num_envs": 2.0}, code_pb2.INVALID_ARGUMENT, ["num_envs", "integer"]),
        ({"env_id": HALF, "num_envs": 2, "no_such_keyword": 1}, code_pb2.INVALID_ARGUMENT, ["no_such_keyword", "accepted"]),
        ({"env_id": HALF, "num_envs": 2, "road_class": "Z"}, code_pb2.INVALID_ARGUMENT, ["road_class"]),
        ({"env_id": HALF, "num_envs": 2, "params.no_such_parameter": 1.0}, code_pb2.INVALID_ARGUMENT, ["no_such_parameter"]),
        ({"env_id": HALF, "num_envs": 2, "num_threads": 3}, code_pb2.INVALID_ARGUMENT, ["num_threads", "1..2"]),
        ({"env_id": HALF, "num_envs": 2, "autoreset_mode": "Sometimes"}, code_pb2.INVALID_ARGUMENT, ["autoreset_mode"]),
        ({"env_id": HALF, "num_envs": 2, "copy": False}, code_pb2.INVALID_ARGUMENT, ["copy"]),
        ({"env_id": HALF, "num_envs": 2, "seed": -3}, code_pb2.INVALID_ARGUMENT, ["seed"]),
    ],
)
def test_create_world_errors_name_the_setting(settings, code, words):
    server = shared_server()
    before = server.world_count
    connection = ServerConnection()
    try:
        packed = {name: tensor_utils.pack_tensor(value) for name, value in settings.items()}
        expect_error(connection.connection, dm_env_rpc_pb2.CreateWorldRequest(settings=packed), code, *words)
        assert server.world_count == before
    finally:
        connection.close()


def test_remote_errors_are_the_local_exceptions():
    server = shared_server()
    with pytest.raises(UnexpectedKeywordError, match="no_such_keyword"):
        remote.make_vec(server.address, HALF, 2, no_such_keyword=1)
    with pytest.raises(ValueError, match="speed_kmh"):
        remote.make_vec(server.address, HALF, 2, speed_kmh=-1.0)
    with pytest.raises(ValueError, match="autoreset_mode"):
        remote.make_vec(server.address, HALF, 2, autoreset_mode="Sometimes")
    far = remote.make_vec(server.address, HALF, 2, num_threads=1, max_episode_steps=6)
    near = local_vec(HALF, 2, max_episode_steps=6)
    far.reset(seed=0)
    near.reset(seed=0)
    good = np.full((2, 2), 1000.0, np.float32)
    for bad, match in [
        (np.full((2, 2), np.inf, np.float32), "finite"),
        (np.ones((2, 3), np.float32), "shape"),
        (np.ones(2, np.float32), "shape"),
        ("fast", "real numbers"),
    ]:
        with pytest.raises(ValueError, match=match):
            far.step(bad)
        with pytest.raises(ValueError):
            near.step(bad)
    assert_same_step(far.step(good), near.step(good))
    with pytest.raises(ValueError, match="seed"):
        far.reset(seed=-1)
    with pytest.raises(ValueError, match="options"):
        far.reset(options={"other": 1})
    far.close()
    near.close()
    assert wait_until(lambda: server.world_count == 0)


def test_limits_on_worlds_and_sub_environments():
    server = remote_server.serve(port=0, limits=remote_server.ServerLimits(max_worlds=2, max_num_envs=8, max_total_envs=10))
    try:
        first = remote.make_vec(server.address, QUARTER, 8)
        with pytest.raises(remote.ServerError, match="max-total-envs"):
            remote.make_vec(server.address, QUARTER, 3)
        second = remote.make_vec(server.address, QUARTER, 2)
        with pytest.raises(remote.ServerError, match="max-worlds"):
            remote.make_vec(server.address, QUARTER, 1)
        with pytest.raises(ValueError, match="num_envs"):
            remote.make_vec(server.address, QUARTER, 9)
        assert server.world_count == 2
        first.close()
        third = remote.make_vec(server.address, QUARTER, 1)
        assert server.world_count == 2
        second.close()
        third.close()
        assert wait_until(lambda: server.world_count == 0)
    finally:
        server.stop(grace=0)
    tiny = remote_server.serve(port=0, limits=remote_server.ServerLimits(max_message_bytes=64 * 1024))
    try:
        with pytest.raises(remote.ServerError, match="max-message-bytes"):
            remote.make_vec(tiny.address, HALF, 2048)
        assert tiny.world_count == 0
    finally:
        tiny.stop(grace=0)


# ---------------------------------------------------------------------------------------------
# Several clients, disconnects.
# ---------------------------------------------------------------------------------------------


def test_concurrent_clients_are_independent():
    server = shared_server()
    failures: list[BaseException] = []

    def client(seed: int) -> None:
        try:
            far = remote.make_vec(server.address, HALF, 2, num_threads=1, max_episode_steps=4)
            near = local_vec(HALF, 2, max_episode_steps=4)
            assert np.array_equal(far.reset(seed=seed)[0], near.reset(seed=seed)[0])
            actions = np.full((2, 2), 300.0 + 100 * seed, np.float32)
            for _ in range(30):
                assert_same_step(far.step(actions), near.step(actions))
            far.close()
            near.close()
        except BaseException as exc:  # noqa: BLE001 - reported below
            failures.append(exc)

    threads = [threading.Thread(target=client, args=(seed,)) for seed in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert not failures, failures
    assert wait_until(lambda: server.world_count == 0)


def test_a_client_that_disconnects_mid_episode_frees_its_world():
    server = shared_server()
    before = server.world_count
    far = remote.make_vec(server.address, HALF, 2, num_threads=1)
    far.reset(seed=0)
    far.step(np.full((2, 2), 1000.0, np.float32))
    assert server.world_count == before + 1
    far._connection._channel.close()  # abruptly: no LeaveWorld, no DestroyWorld
    assert wait_until(lambda: server.world_count == before), "the server kept the world of a closed connection"
    far._connection = None


def test_an_env_dropped_without_close_frees_its_world():
    server = shared_server()
    before = server.world_count
    far = remote.make_vec(server.address, QUARTER, 1)
    far.reset(seed=0)
    assert server.world_count == before + 1
    del far
    gc.collect()
    assert wait_until(lambda: server.world_count == before)


def test_orphaned_world_lives_until_its_agent_leaves():
    server = shared_server()
    creator = remote.connect(server.address)
    agent = remote.connect(server.address)
    name = creator.send(dm_env_rpc_pb2.CreateWorldRequest(settings=world_settings())).world_name
    agent.send(dm_env_rpc_pb2.JoinWorldRequest(world_name=name))
    agent.send(dm_env_rpc_pb2.StepRequest())
    creator.close()
    time.sleep(0.3)
    assert name in server.service.world_names()  # its agent still steps it
    agent.send(dm_env_rpc_pb2.StepRequest(actions={protocol.ACTION_UID: wire.pack_array(np.full((2, 2), 500, np.float32))}))
    agent.send(dm_env_rpc_pb2.LeaveWorldRequest())
    assert wait_until(lambda: name not in server.service.world_names())
    agent.close()


# ---------------------------------------------------------------------------------------------
# Security: token, TLS, loopback by default.
# ---------------------------------------------------------------------------------------------


def test_token_is_checked_on_every_call():
    server = remote_server.serve(port=0, token="s3cret")
    try:
        with pytest.raises(ConnectionError, match="UNAUTHENTICATED"):
            remote.make_vec(server.address, QUARTER, 1)
        with pytest.raises(ConnectionError, match="UNAUTHENTICATED"):
            remote.make_vec(server.address, QUARTER, 1, token="wrong")
        far = remote.make_vec(server.address, QUARTER, 1, token="s3cret")
        far.reset(seed=0)
        far.step(np.full((1, 1), 1000.0, np.float32))
        far.close()
        assert server.world_count == 0
    finally:
        server.stop(grace=0)


@pytest.fixture(scope="module")
def self_signed_certificate(tmp_path_factory):
    if shutil.which("openssl") is None:
        pytest.skip("openssl is needed to make a test certificate")
    folder = tmp_path_factory.mktemp("tls")
    cert, key = folder / "server.pem", folder / "server.key"
    subprocess.run(
        [
            "openssl",
            "req",
            "-x509",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-keyout",
            str(key),
            "-out",
            str(cert),
            "-days",
            "1",
            "-subj",
            "/CN=localhost",
            "-addext",
            "subjectAltName=DNS:localhost,IP:127.0.0.1",
        ],
        check=True,
        capture_output=True,
    )
    return cert, key


def test_tls_with_token(self_signed_certificate):
    cert, key = self_signed_certificate
    server = remote_server.serve("127.0.0.1", 0, token="t0ken", tls_cert=cert, tls_key=key)
    try:
        assert server.tls
        far = remote.make_vec(server.address, HALF, 2, token="t0ken", root_certificates=cert, max_episode_steps=3)
        near = local_vec(HALF, 2, max_episode_steps=3)
        assert np.array_equal(far.reset(seed=1)[0], near.reset(seed=1)[0])
        for _ in range(4):
            assert_same_step(far.step(np.full((2, 2), 700.0, np.float32)), near.step(np.full((2, 2), 700.0, np.float32)))
        far.close()
        near.close()
        with pytest.raises(ConnectionError, match="UNAUTHENTICATED"):
            remote.make_vec(server.address, HALF, 1, root_certificates=cert)
        with pytest.raises(ConnectionError, match="no environment server answered"):
            remote.make_vec(server.address, HALF, 1, token="t0ken", connect_timeout=1.0)  # plaintext to a TLS server
    finally:
        server.stop(grace=0)


def test_non_loopback_bind_needs_a_token_or_insecure(capsys):
    for host in ("127.0.0.1", "::1", "localhost"):
        assert remote_server.is_loopback(host)
    assert (
        remote_server.is_loopback("127.3.0.1")
        and not remote_server.is_loopback("0.0.0.0")
        and not remote_server.is_loopback("10.1.2.3")
    )
    with pytest.raises(ValueError, match="without a token"):
        remote_server.serve("0.0.0.0", 0)
    with pytest.raises(SystemExit) as exited:
        cli.main(["--host", "0.0.0.0", "--port", "0"])
    assert exited.value.code == 2 and "--insecure" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    text = capsys.readouterr().out
    assert "--insecure" in text and "--token" in text and "127.0.0.1" in text and "--max-worlds" in text
    with pytest.raises(ValueError, match="both"):
        remote_server.serve("127.0.0.1", 0, tls_cert="cert.pem")
    with pytest.raises(ValueError, match="max_worlds"):
        remote_server.ServerLimits(max_worlds=0)
    with pytest.raises(ValueError, match="threads_per_world"):
        remote_server.ServerLimits(threads_per_world=3, max_threads_per_world=2)


def test_command_line_server_serves_and_stops(tmp_path):
    # -X faulthandler: a server that does not stop is made to dump every thread's stack (SIGABRT)
    # into the failure (it did not stop within 20 s once, in a whole suite's run, and never alone).
    process = subprocess.Popen(
        [sys.executable, "-X", "faulthandler", "-m", "suspension_gym.serve", "--port", "0", "--max-worlds", "3"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = process.stdout.readline()
        assert "listening on 127.0.0.1:" in line and "plaintext" in line
        address = line.rsplit(" ", 1)[-1].strip()
        far = remote.make_vec(address, QUARTER, 2, max_episode_steps=3)
        near = local_vec(QUARTER, 2, max_episode_steps=3)
        assert np.array_equal(far.reset(seed=3)[0], near.reset(seed=3)[0])
        for _ in range(5):
            assert_same_step(far.step(np.full((2, 1), 600.0, np.float32)), near.step(np.full((2, 1), 600.0, np.float32)))
        far.close()
        near.close()
    finally:
        process.send_signal(signal.SIGTERM)
        try:
            code = process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            process.send_signal(signal.SIGABRT)
            stacks = process.communicate(timeout=20)[1]
            pytest.fail(f"the server did not stop within 20 s of SIGTERM; its threads:\n{stacks}")
        assert code == 0


# ---------------------------------------------------------------------------------------------
# Tensors on the wire.
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "array",
    [
        np.arange(12, dtype=np.float32).reshape(3, 4),
        np.array([1.5, -0.0, np.nan, np.inf]),
        np.array([True, False, True]),
        np.zeros((0, 5), np.float32),
        np.array([3, -(2**40)], dtype=np.int64),
        np.array(2.5),
        np.array(["a", "bc"]),
        np.arange(300, dtype=np.float64).astype(">f8"),
    ],
)
def test_pack_array_round_trips_like_the_protocols_packer(array):
    tensor = wire.pack_array(array)
    if array.dtype.byteorder != ">":
        assert tensor == tensor_utils.pack_tensor(array) or array.size == 0
    assert tensor.WhichOneof("payload") is not None
    back = wire.unpack_array(tensor)
    assert back.shape == array.shape and back.dtype == array.dtype.newbyteorder("=")
    assert back.tobytes() == array.astype(array.dtype.newbyteorder("=")).tobytes()
    assert back.flags.writeable
    assert np.array_equal(
        tensor_utils.unpack_tensor(dm_env_rpc_pb2.Tensor.FromString(tensor.SerializeToString())),
        array,
        equal_nan=array.dtype.kind == "f",
    )


def test_unpack_array_variable_dimension_and_broadcast():
    tensor = wire.pack_array(np.arange(6, dtype=np.float32))
    tensor.shape[:] = [-1, 2]
    assert wire.unpack_array(tensor).shape == (3, 2)
    one = wire.pack_array(np.array([7.0], np.float32))
    one.shape[:] = [2, 3]
    assert np.array_equal(wire.unpack_array(one), np.full((2, 3), 7.0, np.float32))
    tensor.shape[:] = [-1, -1]
    with pytest.raises(ValueError, match="more than one variable"):
        wire.unpack_array(tensor)
    tensor.shape[:] = [4, 2]
    with pytest.raises(ValueError, match="do not fill"):
        wire.unpack_array(tensor)


def test_grpc_transport_error_is_a_connection_error():
    server = remote_server.serve(port=0)
    far = remote.make_vec(server.address, QUARTER, 1)
    far.reset(seed=0)
    server.stop(grace=0)
    with pytest.raises(ConnectionError):
        far.step(np.full((1, 1), 1000.0, np.float32))
    far.close()


@pytest.mark.parametrize(
    "array",
    [
        np.linspace(-3, 3, 24, dtype=np.float32).reshape(4, 6),
        np.array([0.5, -0.0, np.inf]),
        np.array([True, False] * 70),
        np.zeros(0),
        np.zeros((0, 3), np.float32),
        np.arange(5, dtype=np.int64),
        np.float64(2.0),
    ],
)
def test_wire_bytes_are_what_protobuf_reads(array):
    array = np.asarray(array)
    tensor = dm_env_rpc_pb2.Tensor.FromString(wire.tensor_wire(array))
    assert tensor == tensor_utils.pack_tensor(array) or array.size == 0
    assert tensor.WhichOneof("payload") is not None and list(tensor.shape) == list(array.shape)
    if array.size and array.dtype in (np.float32, np.float64, np.bool_):
        entry = wire.FixedTensorEntry(2, 300, array.dtype, array.shape)
        wrapped = wire.step_response_wire(dm_env_rpc_pb2.RUNNING, [entry.wire(array)])
        response = dm_env_rpc_pb2.EnvironmentResponse.FromString(wrapped)
        assert response.step.state == dm_env_rpc_pb2.RUNNING and list(response.step.observations) == [300]
        assert np.array_equal(tensor_utils.unpack_tensor(response.step.observations[300]), array)


def test_step_request_wire_is_what_protobuf_reads():
    action = np.arange(8, dtype=np.float32).reshape(4, 2)
    request = wire.StepRequestWire(protocol.ACTION_UID, np.float32, (4, 2), [1, 2, 100, 20000]).wire(action)
    parsed = dm_env_rpc_pb2.EnvironmentRequest.FromString(request)
    expected = dm_env_rpc_pb2.EnvironmentRequest()
    expected.step.actions[protocol.ACTION_UID].CopyFrom(tensor_utils.pack_tensor(action))
    expected.step.requested_observations.extend([1, 2, 100, 20000])
    assert parsed == expected


def test_connection_limit_and_message_size_limit():
    server = remote_server.serve(port=0, limits=remote_server.ServerLimits(max_connections=2, max_message_bytes=256 * 1024))
    try:
        first, second = remote.make_vec(server.address, QUARTER, 1), remote.make_vec(server.address, QUARTER, 1)
        with pytest.raises(ConnectionError, match="RESOURCE_EXHAUSTED"):
            remote.make_vec(server.address, QUARTER, 1)
        second.close()
        assert wait_until(lambda: server.connection_count == 1)
        third = remote.make_vec(server.address, QUARTER, 1)
        # A message above --max-message-bytes ends that stream (gRPC's own check) and frees its world.
        oversized = dm_env_rpc_pb2.CreateWorldRequest(settings={"env_id": tensor_utils.pack_tensor("x" * 300_000)})
        with pytest.raises(ConnectionError, match="RESOURCE_EXHAUSTED"):
            third._send(oversized)
        assert wait_until(lambda: server.world_count == 1 and server.connection_count == 1)
        first.reset(seed=0)
        first.step(np.full((1, 1), 1000.0, np.float32))  # the others are served on
        first.close()
        third.close()
    finally:
        server.stop(grace=0)
