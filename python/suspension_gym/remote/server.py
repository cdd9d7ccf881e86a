"""The environment server: worlds of native vector envs behind dm_env_rpc's Environment service
over gRPC (``python -m suspension_gym.serve``; the docs' server page)."""

from __future__ import annotations

import dataclasses
import hmac
import ipaddress
import logging
import os
import secrets
import threading
from collections.abc import Callable, Iterable, Iterator, Mapping
from concurrent import futures
from typing import TYPE_CHECKING, Any

import grpc
import gymnasium as gym
import numpy as np
from dm_env_rpc.v1 import (
    dm_env_flatten_utils,
    dm_env_rpc_pb2,
    dm_env_rpc_pb2_grpc,
    spec_manager,
    tensor_spec_utils,
    tensor_utils,
)
from dm_env_rpc.v1.extensions import properties_pb2
from google.protobuf import any_pb2
from google.rpc import code_pb2, status_pb2
from gymnasium.vector import AutoresetMode

from ..errors import UnexpectedKeywordError
from .protocol import (
    ACTION_NAME,
    ACTION_UID,
    DEFAULT_HOST,
    DEFAULT_PORT,
    DISCOUNT_UID,
    ENV_IDS,
    EPISODE_ENDED_UID,
    EPISODE_METRIC_PREFIX,
    EPISODE_METRIC_UID0,
    FINAL_OBSERVATION_UID,
    OBSERVATION_UID,
    PROPERTY_ATTRIBUTES,
    REASON_UNEXPECTED_KEYWORD,
    RESET_SETTINGS,
    RESET_WORLD_SETTINGS,
    REWARD_UID,
    SERVICE_NAME,
    STATE_PROPERTY,
    TERMINATED_UID,
    TOKEN_ENV_VAR,
    TOKEN_METADATA_KEY,
    TRUNCATED_UID,
    RequestError,
)
from .wire import (
    FixedTensorEntry,
    FixedTensorReader,
    map_entry_wire,
    pack_array,
    payload_elements,
    serialize_response,
    setting_value,
    shaped,
    step_response_wire,
    tensor_wire,
    unpack_array,
)

if TYPE_CHECKING:
    from ..envs.vector import SemiActiveVectorEnv


log = logging.getLogger("suspension_gym.serve")


def _invalid(message: str) -> RequestError:
    return RequestError(code_pb2.INVALID_ARGUMENT, message)


def _check_settings(settings: Mapping[str, Any], accepted: tuple[str, ...], request: str) -> None:
    unknown = sorted(set(settings) - set(accepted))
    if unknown:
        allowed = ", ".join(accepted) if accepted else "none"
        raise _invalid(f"invalid {request} setting {unknown[0]!r}: accepted settings are {allowed}")


def _integer_setting(tensor: dm_env_rpc_pb2.Tensor, name: str, low: int, high: int | None = None) -> int:
    field = tensor.WhichOneof("payload")
    if field not in ("int8s", "int32s", "int64s", "uint8s", "uint32s", "uint64s") or list(tensor.shape):
        raise _invalid(f"invalid setting {name!r}: must be an integer scalar, got payload {field} shape {list(tensor.shape)}")
    value = int(unpack_array(tensor).item())
    if value < low or (high is not None and value > high):
        bound = f"{low}..{high}" if high is not None else f">= {low}"
        raise _invalid(f"invalid setting {name!r}: must be an integer in {bound}, got {value}")
    return value


def _seed_setting(tensor: dm_env_rpc_pb2.Tensor, num_envs: int) -> int | list[int]:
    field = tensor.WhichOneof("payload")
    if field not in ("int8s", "int32s", "int64s", "uint8s", "uint32s", "uint64s"):
        raise _invalid(f"invalid setting 'seed': must be a non-negative integer or {num_envs} of them, got payload {field}")
    try:
        seeds = unpack_array(tensor)
    except ValueError as exc:
        raise _invalid(f"invalid setting 'seed': {exc}") from None
    if seeds.ndim == 0:
        if int(seeds) < 0:
            raise _invalid(f"invalid setting 'seed': must be a non-negative integer, got {int(seeds)}")
        return int(seeds)
    if seeds.shape != (num_envs,) or (seeds < 0).any():
        raise _invalid(
            f"invalid setting 'seed': a seed array must hold {num_envs} non-negative integers (one per "
            f"sub-environment), got shape {list(seeds.shape)}"
        )
    return [int(s) for s in seeds]


@dataclasses.dataclass(frozen=True)
class ServerLimits:
    """What one server accepts. Memory is about 32 kB per sub-environment."""

    #: Worlds alive at once.
    max_worlds: int = 16
    #: Sub-environments of one world.
    max_num_envs: int = 16384
    #: Sub-environments of all worlds together.
    max_total_envs: int = 65536
    #: Connections (dm_env_rpc streams) at once; each holds one server thread.
    max_connections: int = 32
    #: Largest gRPC message either way (bytes); a world whose step would answer more is refused.
    max_message_bytes: int = 64 * 1024 * 1024
    #: Engine threads of a world unless the client asks (``num_threads``). One: the engine's idle
    #: workers spin for a while after each step, which on a served world takes a core from the
    #: transport between steps (measured: 1 thread serves N = 1024 faster than 2 on 2 cores),
    #: and several worlds spread over the cores anyway.
    threads_per_world: int = 1
    #: The most engine threads a client may ask for.
    max_threads_per_world: int = os.cpu_count() or 1

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"invalid `{field.name}`: must be a positive integer, got {value!r}")
        if self.threads_per_world > self.max_threads_per_world:
            raise ValueError(
                f"invalid `threads_per_world`: {self.threads_per_world} is above `max_threads_per_world` "
                f"({self.max_threads_per_world})"
            )


class World:
    """One native vector env served to one agent at a time."""

    def __init__(
        self,
        name: str,
        env_id: str,
        venv: SemiActiveVectorEnv,
        owner: Session,
        first_reset: dict[str, Any],
        info_dtypes: dict[str, np.dtype],
    ) -> None:
        self.name = name
        self.env_id = env_id
        self.venv = venv
        self.owner: Session | None = owner
        self.agent: Session | None = None
        self.lock = threading.Lock()
        self.num_envs = venv.num_envs
        self.autoreset_mode = AutoresetMode(venv.metadata["autoreset_mode"])
        self.pending_reset: dict[str, Any] = first_reset
        #: Set by a ResetWorld from another connection: the agent's next step answers INTERRUPTED.
        self.interrupt_agent = False
        #: A world of one sub-environment in NextStep mode follows dm_env's episodes: the step that
        #: ends the episode answers TERMINATED (terminated) or INTERRUPTED (truncated), dm_env's
        #: LAST, and the next step begins the next episode (FIRST) by the env's own autoreset.
        self.episodic = self.num_envs == 1 and self.autoreset_mode == AutoresetMode.NEXT_STEP
        #: Set when an episodic world answered its episode's end: the next step autoresets.
        self.awaiting_autoreset = False
        self.last_obs: np.ndarray | None = None
        self.destroyed = False
        action_space = venv.single_action_space
        self.action_low = np.broadcast_to(action_space.low, (self.num_envs, *action_space.shape))
        self.action_high = np.broadcast_to(action_space.high, (self.num_envs, *action_space.shape))
        self.action_shape = [self.num_envs, *action_space.shape]
        self._action_low_flat = np.ascontiguousarray(self.action_low).reshape(-1)
        self._action_high_flat = np.ascontiguousarray(self.action_high).reshape(-1)
        self._action_reader = FixedTensorReader(np.float32, tuple(self.action_shape))
        self.obs_dim = int(venv.single_observation_space.shape[0])
        self.info_names = tuple(info_dtypes)
        self.info_dtypes = info_dtypes
        self.specs = self._build_specs()
        # dm_env_rpc's own managers of the uid <-> name mapping (they also check the specs:
        # unique names, at most one variable dimension).
        self.action_specs = spec_manager.SpecManager(self.specs.actions)
        self.observation_specs = spec_manager.SpecManager(self.specs.observations)
        self.observation_uids = frozenset(self.observation_specs.uids())
        self.properties = self._read_properties()
        self._plans: dict[tuple[int, ...], tuple[tuple[int, ...], tuple[int, ...], bytes]] = {}
        n = self.num_envs
        self._fixed_entries = {
            OBSERVATION_UID: FixedTensorEntry(2, OBSERVATION_UID, np.float32, (n, self.obs_dim)),
            REWARD_UID: FixedTensorEntry(2, REWARD_UID, np.float64, (n,)),
            DISCOUNT_UID: FixedTensorEntry(2, DISCOUNT_UID, np.float64, (n,)),
            TERMINATED_UID: FixedTensorEntry(2, TERMINATED_UID, np.bool_, (n,)),
            TRUNCATED_UID: FixedTensorEntry(2, TRUNCATED_UID, np.bool_, (n,)),
            EPISODE_ENDED_UID: FixedTensorEntry(2, EPISODE_ENDED_UID, np.bool_, (n,)),
        }
        # Map entries of the observations that do not change while no episode ends.
        self._quiet_entries = {
            EPISODE_METRIC_UID0 + j: map_entry_wire(
                2, EPISODE_METRIC_UID0 + j, pack_array(np.zeros(0, dtype=info_dtypes[name])).SerializeToString()
            )
            for j, name in enumerate(self.info_names)
        }
        self._quiet_entries[FINAL_OBSERVATION_UID] = map_entry_wire(
            2, FINAL_OBSERVATION_UID, tensor_wire(np.zeros((0, self.obs_dim), dtype=np.float32))
        )
        self._quiet_entries[EPISODE_ENDED_UID] = self._fixed_entries[EPISODE_ENDED_UID].wire(np.zeros(n, np.bool_))

    def _build_specs(self) -> dm_env_rpc_pb2.ActionObservationSpecs:
        venv, n = self.venv, self.num_envs
        specs = dm_env_rpc_pb2.ActionObservationSpecs()
        action = specs.actions[ACTION_UID]
        action.name, action.dtype = ACTION_NAME, dm_env_rpc_pb2.FLOAT
        action.shape[:] = self.action_shape
        tensor_spec_utils.set_bounds(action, self.action_low, self.action_high)
        space = venv.single_observation_space
        observation = specs.observations[OBSERVATION_UID]
        observation.name, observation.dtype = "observation", dm_env_rpc_pb2.FLOAT
        observation.shape[:] = [n, self.obs_dim]
        tensor_spec_utils.set_bounds(
            observation, np.broadcast_to(space.low, (n, self.obs_dim)), np.broadcast_to(space.high, (n, self.obs_dim))
        )
        for uid, name, dtype in [
            (REWARD_UID, "reward", dm_env_rpc_pb2.DOUBLE),
            (DISCOUNT_UID, "discount", dm_env_rpc_pb2.DOUBLE),
            (TERMINATED_UID, "terminated", dm_env_rpc_pb2.BOOL),
            (TRUNCATED_UID, "truncated", dm_env_rpc_pb2.BOOL),
            (EPISODE_ENDED_UID, "episode_ended", dm_env_rpc_pb2.BOOL),
        ]:
            spec = specs.observations[uid]
            spec.name, spec.dtype = name, dtype
            spec.shape[:] = [n]
        tensor_spec_utils.set_bounds(specs.observations[DISCOUNT_UID], 0.0, 1.0)
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            spec = specs.observations[FINAL_OBSERVATION_UID]
            spec.name, spec.dtype = "final_observation", dm_env_rpc_pb2.FLOAT
            spec.shape[:] = [-1, self.obs_dim]
        for j, name in enumerate(self.info_names):
            spec = specs.observations[EPISODE_METRIC_UID0 + j]
            spec.name = EPISODE_METRIC_PREFIX + name
            spec.dtype = tensor_utils.np_type_to_data_type(self.info_dtypes[name])
            spec.shape[:] = [-1]
        return specs

    def _read_properties(self) -> dict[str, dm_env_rpc_pb2.Tensor | dict[str, dm_env_rpc_pb2.Tensor]]:
        """The env's facts as tensors (a dict for a dict-valued attribute)."""
        properties: dict[str, Any] = {}
        for name in PROPERTY_ATTRIBUTES:
            try:
                value = getattr(self.venv, name) if name == "num_threads" else self.venv.get_attr(name)[0]
            except AttributeError:
                continue
            if value is None:
                # None (an OPTIONAL_PROPERTIES one: mr_force_scale without the MR damper) travels
                # as an empty array.
                properties[name] = pack_array(np.zeros(0, dtype=np.float64))
            elif isinstance(value, dict):
                properties[name] = {key: pack_array(np.asarray(v)) for key, v in value.items()}
            elif isinstance(value, tuple) and value and isinstance(value[0], str):
                properties[name] = pack_array(np.asarray(value, dtype=np.str_))
            elif isinstance(value, (bool, int, float, str, np.generic)):
                properties[name] = pack_array(np.asarray(value))
            else:
                properties[name] = pack_array(np.asarray(value, dtype=np.float64))
        return properties

    def read_property(self, key: str) -> dm_env_rpc_pb2.Tensor:
        if key == STATE_PROPERTY:
            return pack_array(np.stack(self.venv.get_attr("state")).astype(np.float64))
        head, _, tail = key.partition(".")
        value = self.properties.get(head)
        if isinstance(value, dict):
            if tail in value:
                return value[tail]
        elif value is not None and not tail:
            return value
        raise RequestError(
            code_pb2.NOT_FOUND,
            f"no property {key!r}; readable: {', '.join(self._property_keys())} (list a dict-valued one, such as "
            "'params', for its keys)",
        )

    def _property_keys(self) -> list[str]:
        return [*self.properties, STATE_PROPERTY]

    def list_properties(self, key: str) -> list[properties_pb2.PropertySpec]:
        def spec(name: str, tensor: dm_env_rpc_pb2.Tensor | None, listable: bool) -> properties_pb2.PropertySpec:
            out = properties_pb2.PropertySpec(is_readable=not listable, is_listable=listable)
            out.spec.name = name
            if tensor is not None:
                out.spec.dtype = tensor_utils.np_type_to_data_type(tensor_utils.get_tensor_type(tensor))
                out.spec.shape[:] = tensor.shape
            return out

        if not key:
            specs = []
            for name, value in self.properties.items():
                specs.append(spec(name, None, True) if isinstance(value, dict) else spec(name, value, False))
            state = spec(STATE_PROPERTY, None, False)
            state.spec.dtype = dm_env_rpc_pb2.DOUBLE
            state.spec.shape[:] = [self.num_envs, -1]
            state.description = "physical state of every sub-environment (SI units), read when asked"
            return [*specs, state]
        value = self.properties.get(key)
        if isinstance(value, dict):
            return [spec(f"{key}.{sub}", tensor, False) for sub, tensor in value.items()]
        raise RequestError(
            code_pb2.NOT_FOUND,
            f"no listable property {key!r}; listable: "
            f"{', '.join(k for k, v in self.properties.items() if isinstance(v, dict)) or 'none'} ('' for the root)",
        )

    # -- stepping (the caller holds self.lock) --------------------------------------------------

    def begin_sequence(self) -> np.ndarray:
        """Reset the vector env as the last Reset / ResetWorld (or CreateWorld's seed) asked."""
        args, self.pending_reset = self.pending_reset, {}
        seed = args.get("seed")
        options = {"reset_mask": args["reset_mask"]} if "reset_mask" in args else None
        try:
            obs, _ = self.venv.reset(seed=seed, options=options)
        except ValueError as exc:
            self.pending_reset = args
            raise _invalid(str(exc)) from None
        self.last_obs = obs
        return obs

    def decode_actions(self, actions: Mapping[int, dm_env_rpc_pb2.Tensor]) -> np.ndarray:
        """The actions tensor of a StepRequest, checked against the spec: dtype, shape, bounds."""
        if set(actions) != {ACTION_UID}:
            unknown = sorted(set(actions) - {ACTION_UID})
            problem = f"unknown action uid {unknown[0]}" if unknown else "missing action"
            raise _invalid(
                f"{problem}: every step needs exactly the action uid {ACTION_UID} "
                f"{self.action_specs.uid_to_name(ACTION_UID)!r}, a float32 tensor of "
                f"shape {self.action_shape} (num_envs x dampers)"
            )
        tensor = actions[ACTION_UID]
        array = self._action_reader.read(tensor)
        if array is not None:
            flat = array.reshape(-1)
            if ((flat >= self._action_low_flat) & (flat <= self._action_high_flat)).all():
                return array
        field, flat = payload_elements(tensor)
        if field != "floats":
            raise _invalid(
                f"invalid action {ACTION_NAME!r}: must be float32 (dm_env_rpc FLOAT, payload 'floats'), got payload {field}"
            )
        shape = list(tensor.shape)
        if len(shape) != len(self.action_shape) or any(d >= 0 and d != s for d, s in zip(shape, self.action_shape)):
            raise _invalid(f"invalid action {ACTION_NAME!r}: must have shape {self.action_shape}, got shape {shape}")
        try:
            array = shaped(flat, shape, f"invalid action {ACTION_NAME!r}")
        except ValueError as exc:
            raise _invalid(f"{exc}; the shape is {self.action_shape}") from None
        if list(array.shape) != self.action_shape:
            raise _invalid(f"invalid action {ACTION_NAME!r}: must have shape {self.action_shape}, got {list(array.shape)}")
        flat = array.reshape(-1)
        for outside, bound, word in [
            (flat < self._action_low_flat, self.action_low, "below the minimum"),
            (flat > self._action_high_flat, self.action_high, "above the maximum"),
        ]:
            if outside.any():
                i, j = np.unravel_index(int(np.argmax(outside)), array.shape)
                raise _invalid(
                    f"invalid action {ACTION_NAME!r}: {array[i, j]!r} for sub-environment {i} damper {j} is {word} "
                    f"{bound[i, j]!r} of the action space (the spec's bounds; clip before sending)"
                )
        return array

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        try:
            obs, rewards, terminated, truncated, infos = self.venv.step(actions)
        except ValueError as exc:
            raise _invalid(str(exc)) from None
        self.last_obs = obs
        return obs, rewards, terminated, truncated, infos

    def plan(self, requested: Iterable[int]) -> tuple[tuple[int, ...], tuple[int, ...], bytes]:
        """For a list of requested uids: the uids in order without repeats, those that change at
        every step, and the joined entries of the others while no episode ends. Cached (a few
        distinct lists per world); unknown uids are an error."""
        key = tuple(requested)
        plan = self._plans.get(key)
        if plan is None:
            uids = tuple(dict.fromkeys(key))
            unknown = [uid for uid in uids if uid not in self.observation_uids]
            if unknown:
                raise _invalid(
                    f"unknown observation uid {unknown[0]}; observations: "
                    + ", ".join(f"{uid} {self.observation_specs.uid_to_name(uid)!r}" for uid in sorted(self.observation_uids))
                )
            dynamic = tuple(uid for uid in uids if uid in self._fixed_entries and uid != EPISODE_ENDED_UID)
            quiet = b"".join(self._quiet_entries[uid] for uid in uids if uid in self._quiet_entries)
            plan = (uids, dynamic, quiet)
            if len(self._plans) < 16:
                self._plans[key] = plan
        return plan

    def encode_step(
        self,
        state: int,
        requested: Iterable[int],
        obs: np.ndarray,
        rewards: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        infos: Mapping[str, Any],
    ) -> bytes:
        """The serialised EnvironmentResponse of one vector step with the requested observations
        (checked by :meth:`plan`)."""
        uids, dynamic, quiet = self.plan(requested)
        fixed = self._fixed_entries
        values = {OBSERVATION_UID: obs, REWARD_UID: rewards, TERMINATED_UID: terminated, TRUNCATED_UID: truncated}
        if DISCOUNT_UID in dynamic:
            values[DISCOUNT_UID] = 1.0 - np.asarray(terminated, dtype=np.float64)
        entries = [fixed[uid].wire(values[uid]) for uid in dynamic]
        if not infos:
            entries.append(quiet)
            return step_response_wire(state, entries)
        metrics = infos["final_info"] if self.autoreset_mode == AutoresetMode.SAME_STEP else infos
        ended = np.asarray(metrics["_" + self.info_names[0]], dtype=np.bool_)
        for uid in uids:
            if uid in dynamic:
                continue
            if uid == EPISODE_ENDED_UID:
                entries.append(fixed[uid].wire(ended))
            elif uid == FINAL_OBSERVATION_UID:
                final_obs = np.stack(list(infos["final_obs"][ended])).astype(np.float32, copy=False)
                entries.append(map_entry_wire(2, uid, tensor_wire(final_obs)))
            else:
                name = self.info_names[uid - EPISODE_METRIC_UID0]
                column = np.asarray(metrics[name])[ended].astype(self.info_dtypes[name], copy=False)
                entries.append(map_entry_wire(2, uid, tensor_wire(column)))
        return step_response_wire(state, entries)

    def close(self) -> None:
        self.destroyed = True
        self.venv.close()


class Session:
    """One client connection (one dm_env_rpc stream)."""

    def __init__(self, peer: str) -> None:
        self.peer = peer
        self.id = secrets.token_hex(4)
        self.lock = threading.Lock()
        self.world: World | None = None
        #: False after JoinWorld, Reset and ResetWorld: the next step begins a sequence.
        self.running = False
        self.created: dict[str, World] = {}
        self.closed = False


def _probe_info_dtypes(env_id: str, kwargs: dict[str, Any]) -> dict[str, np.dtype]:
    """Names and dtypes of the episode metrics of ``env_id`` with ``kwargs``, in the vector env's
    order, read off a one-sub-environment, one-step episode (public API only)."""
    kwargs = {k: v for k, v in kwargs.items() if k not in ("num_threads", "autoreset_mode", "copy")}
    kwargs["max_episode_steps"] = 1
    # Any: gym.make_vec is typed as a bare VectorEnv, whose spaces have no low or high.
    probe: Any = gym.make_vec(env_id, num_envs=1, vectorization_mode="vector_entry_point", num_threads=1, **kwargs)
    try:
        probe.reset(seed=0)
        low = np.asarray(probe.single_action_space.low, dtype=np.float32)
        _, _, _, _, infos = probe.step(low[None, :])
    finally:
        probe.close()
    return {name: np.asarray(value).dtype for name, value in infos.items() if not name.startswith("_")}


def _check_message_size(venv: SemiActiveVectorEnv, limits: ServerLimits) -> None:
    """Refuse a world whose largest message (the specs with their bounds, or a step at which
    every episode ends) would exceed the server's message limit."""
    n, obs_dim = venv.num_envs, int(venv.single_observation_space.shape[0])
    dampers = int(venv.single_action_space.shape[0])
    n_metrics = len(venv.get_attr("info_names")[0])
    step_bytes = n * (4 * obs_dim * 2 + 8 * 2 + 3 + 8 * n_metrics)
    spec_bytes = n * 4 * 2 * (obs_dim + dampers)
    largest = 4096 + max(step_bytes, spec_bytes)
    if largest > limits.max_message_bytes:
        raise RequestError(
            code_pb2.RESOURCE_EXHAUSTED,
            f"invalid setting 'num_envs': {n} sub-environments need messages of up to {largest} bytes, above the "
            f"server's limit of {limits.max_message_bytes} (--max-message-bytes)",
        )


class EnvironmentService(dm_env_rpc_pb2_grpc.EnvironmentServicer):
    """The dm_env_rpc ``Environment`` service: worlds of native vector envs.

    :attr:`world_count` and :attr:`connection_count` say what is alive (for tests and
    monitoring)."""

    def __init__(self, limits: ServerLimits | None = None) -> None:
        self.limits = limits or ServerLimits()
        self._lock = threading.Lock()
        self._worlds: dict[str, World] = {}
        self._reserved_envs = 0
        self._reserved_worlds = 0
        self._sessions: dict[str, Session] = {}
        self._handlers: dict[str, Callable[..., bytes | None]] = {
            "create_world": self._create_world,
            "join_world": self._join_world,
            "step": self._step,
            "reset": self._reset,
            "reset_world": self._reset_world,
            "leave_world": self._leave_world,
            "destroy_world": self._destroy_world,
            "extension": self._extension,
        }
        self._count_lock = threading.Lock()
        #: Counters since the start (for monitoring and the load test's figures).
        self.requests_served = 0
        self.errors_answered = 0
        self.worlds_created = 0
        self.worlds_destroyed = 0
        self.connections_closed = 0

    @property
    def world_count(self) -> int:
        """Worlds alive now."""
        with self._lock:
            return len(self._worlds)

    @property
    def connection_count(self) -> int:
        """Client connections (streams) open now."""
        with self._lock:
            return len(self._sessions)

    def world_names(self) -> list[str]:
        with self._lock:
            return list(self._worlds)

    # -- the stream ------------------------------------------------------------------------------

    def Process(
        self, request_iterator: Iterator[dm_env_rpc_pb2.EnvironmentRequest], context: grpc.ServicerContext
    ) -> Iterator[dm_env_rpc_pb2.EnvironmentResponse]:
        """One client connection: answer each request in order; when the stream ends (the client
        left, closed its channel or died), leave its world and destroy the worlds it created."""
        session = Session(context.peer())
        with self._lock:
            self._sessions[session.id] = session
        # When the RPC ends while this generator is not waiting for a request (the client died as
        # its answer was sent), gRPC may never resume the generator: clean up from the callback,
        # on a thread of its own so that gRPC's thread does not wait for a step in progress.
        context.add_callback(lambda: threading.Thread(target=self._close_session, args=(session,), daemon=True).start())
        log.info("connection %s from %s", session.id, session.peer)
        try:
            for request in request_iterator:
                yield self._handle(session, request)
        except grpc.RpcError:
            pass  # the client went away mid-stream
        finally:
            self._close_session(session)

    def _handle(self, session: Session, request: dm_env_rpc_pb2.EnvironmentRequest) -> dm_env_rpc_pb2.EnvironmentResponse | bytes:
        """The answer to one request: a message, or for a step its serialised bytes."""
        response = dm_env_rpc_pb2.EnvironmentResponse()
        kind = request.WhichOneof("payload")
        with session.lock:
            with self._count_lock:
                self.requests_served += 1
            try:
                if session.closed:
                    raise RequestError(code_pb2.UNAVAILABLE, "the connection is closing")
                if kind is None:
                    raise _invalid(
                        "empty EnvironmentRequest: set one of create_world, join_world, step, reset, reset_world, "
                        "leave_world, destroy_world, extension"
                    )
                handler = self._handlers.get(kind)
                if handler is None:
                    raise RequestError(code_pb2.UNIMPLEMENTED, f"request {kind!r} is not supported")
                answer = getattr(response, kind)
                answer.SetInParent()  # an empty answer (LeaveWorldResponse, ...) still names its kind
                encoded = handler(session, getattr(request, kind), answer)
                if encoded is not None:
                    return encoded
            except RequestError as exc:
                with self._count_lock:
                    self.errors_answered += 1
                response.Clear()
                response.error.CopyFrom(exc.status())
            except Exception as exc:  # noqa: BLE001 - an internal fault answers this client only
                with self._count_lock:
                    self.errors_answered += 1
                log.exception("internal error on %s request from %s", kind, session.peer)
                response.Clear()
                response.error.CopyFrom(status_pb2.Status(code=code_pb2.INTERNAL, message=f"internal error: {exc!r}"))
        return response

    # -- requests ------------------------------------------------------------------------------

    def _create_world(
        self, session: Session, request: dm_env_rpc_pb2.CreateWorldRequest, response: dm_env_rpc_pb2.CreateWorldResponse
    ) -> None:
        limits = self.limits
        settings = dict(request.settings)
        for required in ("env_id", "num_envs"):
            if required not in settings:
                raise _invalid(
                    f"CreateWorld needs the setting {required!r}: env_id is one of {', '.join(ENV_IDS)}; num_envs "
                    f"an integer in 1..{limits.max_num_envs}"
                )
        env_id = setting_value(settings.pop("env_id"), "env_id")
        if env_id not in ENV_IDS:
            raise _invalid(f"invalid setting 'env_id': must be one of {', '.join(ENV_IDS)}, got {env_id!r}")
        num_envs = _integer_setting(settings.pop("num_envs"), "num_envs", 1, limits.max_num_envs)
        first_reset: dict[str, Any] = {}
        if "seed" in settings:
            first_reset["seed"] = _seed_setting(settings.pop("seed"), num_envs)
        kwargs = dm_env_flatten_utils.unflatten_dict(
            {name: setting_value(tensor, name) for name, tensor in settings.items()}, "."
        )
        if "num_threads" in kwargs:
            threads = kwargs["num_threads"]
            most = limits.max_threads_per_world
            if isinstance(threads, bool) or not isinstance(threads, int) or not 1 <= threads <= most:
                raise _invalid(f"invalid setting 'num_threads': must be an integer in 1..{most}, got {threads!r}")
        else:
            kwargs["num_threads"] = limits.threads_per_world
        for reserved in ("copy", "render_mode"):
            if reserved in kwargs:
                raise _invalid(f"invalid setting {reserved!r}: the server decides it; remove the setting")
        with self._lock:
            if len(self._worlds) + self._reserved_worlds >= limits.max_worlds:
                raise RequestError(
                    code_pb2.RESOURCE_EXHAUSTED,
                    f"the server holds its maximum of {limits.max_worlds} worlds (--max-worlds); destroy one first",
                )
            in_use = sum(w.num_envs for w in self._worlds.values()) + self._reserved_envs
            if in_use + num_envs > limits.max_total_envs:
                raise RequestError(
                    code_pb2.RESOURCE_EXHAUSTED,
                    f"invalid setting 'num_envs': {num_envs} more sub-environments would exceed the server's total of "
                    f"{limits.max_total_envs} (--max-total-envs; {in_use} in use)",
                )
            self._reserved_worlds += 1
            self._reserved_envs += num_envs
        try:
            try:
                # Any: the vector entry point makes a SemiActiveVectorEnv, typed as a bare VectorEnv.
                venv: Any = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs)
            except UnexpectedKeywordError as exc:
                raise RequestError(code_pb2.INVALID_ARGUMENT, str(exc), REASON_UNEXPECTED_KEYWORD) from None
            except (ValueError, TypeError) as exc:
                raise _invalid(str(exc)) from None
            try:
                _check_message_size(venv, limits)
                info_dtypes = _probe_info_dtypes(env_id, kwargs)
                name = "world-" + secrets.token_urlsafe(12)
                world = World(name, env_id, venv, session, first_reset, info_dtypes)
            except BaseException:
                venv.close()
                raise
        finally:
            with self._lock:
                self._reserved_worlds -= 1
                self._reserved_envs -= num_envs
        with self._lock:
            self._worlds[name] = world
            self.worlds_created += 1
        session.created[name] = world
        log.info("connection %s created %s: %s x %d", session.id, name, env_id, num_envs)
        response.world_name = name

    def _find_world(self, name: str) -> World:
        with self._lock:
            world = self._worlds.get(name)
        if world is None:
            raise RequestError(code_pb2.NOT_FOUND, f"no world named {name!r} (create one with CreateWorldRequest)")
        return world

    def _join_world(
        self, session: Session, request: dm_env_rpc_pb2.JoinWorldRequest, response: dm_env_rpc_pb2.JoinWorldResponse
    ) -> None:
        if session.world is not None:
            raise RequestError(
                code_pb2.FAILED_PRECONDITION,
                f"already joined to world {session.world.name!r}: a connection joins one world at a time; send "
                "LeaveWorldRequest first",
            )
        _check_settings(request.settings, (), "JoinWorld")
        world = self._find_world(request.world_name)
        with self._lock:
            if world.destroyed:
                raise RequestError(code_pb2.NOT_FOUND, f"no world named {request.world_name!r}")
            if world.agent is not None:
                raise RequestError(
                    code_pb2.FAILED_PRECONDITION,
                    f"world {world.name!r} already has its agent (another connection joined it); a world takes one agent",
                )
            world.agent = session
            world.awaiting_autoreset = False
        session.world = world
        session.running = False
        response.specs.CopyFrom(world.specs)

    def _leave_world(
        self, session: Session, request: dm_env_rpc_pb2.LeaveWorldRequest, response: dm_env_rpc_pb2.LeaveWorldResponse
    ) -> None:
        self._leave(session)

    def _leave(self, session: Session) -> None:
        world, session.world, session.running = session.world, None, False
        if world is None:
            return
        with self._lock:
            world.agent = None
            orphan = world.owner is None
        if orphan:
            self._destroy(world)

    def _step(self, session: Session, request: dm_env_rpc_pb2.StepRequest, response: dm_env_rpc_pb2.StepResponse) -> bytes:
        world = session.world
        if world is None:
            raise RequestError(code_pb2.FAILED_PRECONDITION, "no world joined: send JoinWorldRequest before StepRequest")
        requested = tuple(request.requested_observations)
        world.plan(requested)  # unknown uids are refused before anything changes
        with world.lock:
            if world.destroyed:
                raise RequestError(code_pb2.NOT_FOUND, f"world {world.name!r} was destroyed")
            if (world.interrupt_agent and session.running) or not session.running:
                zeros, flags = np.zeros(world.num_envs), np.zeros(world.num_envs, np.bool_)
                if session.running:
                    # Another connection reset the world: this sequence ends here with its last
                    # observation; the next step begins the new one.
                    world.interrupt_agent = False
                    session.running = False
                    assert world.last_obs is not None  # set by the step or reset that began the sequence
                    return world.encode_step(dm_env_rpc_pb2.INTERRUPTED, requested, world.last_obs, zeros, flags, flags, {})
                world.interrupt_agent = False
                if world.awaiting_autoreset:
                    # The step after an episode's end: the env resets the sub-environment (the
                    # action is ignored, as dm_env has it) and answers the next episode's first
                    # observation, as gymnasium's NextStep autoreset does.
                    world.awaiting_autoreset = False
                    obs, rewards, terminated, truncated, infos = world.step(world.action_low)
                else:
                    obs, rewards, terminated, truncated, infos = world.begin_sequence(), zeros, flags, flags, {}
                session.running = True
                return world.encode_step(dm_env_rpc_pb2.RUNNING, requested, obs, rewards, terminated, truncated, infos)
            actions = world.decode_actions(request.actions)
            obs, rewards, terminated, truncated, infos = world.step(actions)
            state = dm_env_rpc_pb2.RUNNING
            if world.episodic and (terminated[0] or truncated[0]):
                state = dm_env_rpc_pb2.TERMINATED if terminated[0] else dm_env_rpc_pb2.INTERRUPTED
                world.awaiting_autoreset, session.running = True, False
            return world.encode_step(state, requested, obs, rewards, terminated, truncated, infos)

    def _reset(self, session: Session, request: dm_env_rpc_pb2.ResetRequest, response: dm_env_rpc_pb2.ResetResponse) -> None:
        world = session.world
        if world is None:
            raise RequestError(code_pb2.FAILED_PRECONDITION, "no world joined: send JoinWorldRequest before ResetRequest")
        _check_settings(request.settings, RESET_SETTINGS, "Reset")
        args: dict[str, Any] = {}
        if "seed" in request.settings:
            args["seed"] = _seed_setting(request.settings["seed"], world.num_envs)
        if "reset_mask" in request.settings:
            tensor = request.settings["reset_mask"]
            try:
                mask = unpack_array(tensor)
            except ValueError as exc:
                raise _invalid(f"invalid setting 'reset_mask': {exc}") from None
            if mask.dtype != np.bool_ or mask.shape != (world.num_envs,):
                raise _invalid(
                    f"invalid setting 'reset_mask': must be {world.num_envs} bools (one per sub-environment), got "
                    f"{mask.dtype} shape {list(mask.shape)}"
                )
            if not mask.any():
                raise _invalid("invalid setting 'reset_mask': must select at least one sub-environment")
            args["reset_mask"] = mask
        with world.lock:
            if args or session.running or world.awaiting_autoreset:
                world.pending_reset = args
            world.interrupt_agent = world.awaiting_autoreset = False
            session.running = False
        response.specs.CopyFrom(world.specs)

    def _reset_world(
        self, session: Session, request: dm_env_rpc_pb2.ResetWorldRequest, response: dm_env_rpc_pb2.ResetWorldResponse
    ) -> None:
        if not request.world_name and session.world is not None:
            world = session.world
        else:
            world = self._find_world(request.world_name)
        _check_settings(request.settings, RESET_WORLD_SETTINGS, "ResetWorld")
        args: dict[str, Any] = {}
        if "seed" in request.settings:
            args["seed"] = _seed_setting(request.settings["seed"], world.num_envs)
        with world.lock:
            world.pending_reset = args
            world.awaiting_autoreset = False
            if world.agent is session:
                session.running = False
            elif world.agent is not None:
                world.interrupt_agent = True

    def _destroy_world(
        self, session: Session, request: dm_env_rpc_pb2.DestroyWorldRequest, response: dm_env_rpc_pb2.DestroyWorldResponse
    ) -> None:
        world = self._find_world(request.world_name)
        if world.agent is session:
            raise RequestError(code_pb2.FAILED_PRECONDITION, f"joined to world {world.name!r}: send LeaveWorldRequest first")
        self._destroy(world, if_joined="refuse")

    def _destroy(self, world: World, if_joined: str = "destroy") -> None:
        """Remove ``world`` and free its vector env (no-op if already gone). While an agent is
        joined to it, ``if_joined`` says: ``"destroy"`` all the same, ``"refuse"`` (an error) or
        ``"orphan"`` (no owner any more: destroyed when its agent leaves)."""
        with self._lock:
            if world.agent is not None and if_joined != "destroy":
                if if_joined == "orphan":
                    world.owner = None
                    return
                raise RequestError(
                    code_pb2.FAILED_PRECONDITION, f"world {world.name!r} has an agent joined from another connection"
                )
            if self._worlds.pop(world.name, None) is None:
                return
            self.worlds_destroyed += 1
            owner = world.owner
            world.owner = None
        if owner is not None:
            owner.created.pop(world.name, None)
        with world.lock:
            world.close()
        log.info("destroyed %s", world.name)

    def _extension(self, session: Session, request: any_pb2.Any, response: any_pb2.Any) -> None:
        if not request.Is(properties_pb2.PropertyRequest.DESCRIPTOR):
            raise RequestError(
                code_pb2.UNIMPLEMENTED,
                f"unknown extension {request.type_url!r}; supported: dm_env_rpc.v1.extensions.properties.PropertyRequest",
            )
        world = session.world
        if world is None:
            raise RequestError(code_pb2.FAILED_PRECONDITION, "no world joined: properties are those of the joined world")
        property_request = properties_pb2.PropertyRequest()
        request.Unpack(property_request)
        out = properties_pb2.PropertyResponse()
        kind = property_request.WhichOneof("payload")
        with world.lock:
            if kind == "read_property":
                out.read_property.value.CopyFrom(world.read_property(property_request.read_property.key))
            elif kind == "list_property":
                out.list_property.values.extend(world.list_properties(property_request.list_property.key))
            elif kind == "write_property":
                raise RequestError(code_pb2.PERMISSION_DENIED, "properties are read-only: make a new world with the keyword")
            else:
                raise _invalid("empty PropertyRequest")
        response.Pack(out)

    # -- ends ------------------------------------------------------------------------------------

    def _close_session(self, session: Session) -> None:
        with session.lock:
            if session.closed:
                return
            session.closed = True
            self._leave(session)
            for world in list(session.created.values()):
                self._destroy(world, if_joined="orphan")
            session.created.clear()
        with self._lock:
            self._sessions.pop(session.id, None)
            self.connections_closed += 1
        log.info("connection %s closed", session.id)

    def destroy_all(self) -> None:
        """Destroy every world (the server is stopping)."""
        with self._lock:
            worlds = list(self._worlds.values())
        for world in worlds:
            self._destroy(world)


class _TokenInterceptor(grpc.ServerInterceptor):
    """Refuses every call whose metadata lacks ``authorization: Bearer <token>``."""

    def __init__(self, token: str) -> None:
        self._expected = f"Bearer {token}".encode()

        def deny(request_iterator: Any, context: grpc.ServicerContext) -> Any:
            context.abort(
                grpc.StatusCode.UNAUTHENTICATED,
                f"missing or wrong token: send the gRPC metadata {TOKEN_METADATA_KEY!r}: 'Bearer <token>'",
            )

        self._deny = grpc.stream_stream_rpc_method_handler(deny)

    def intercept_service(self, continuation: Callable[..., Any], handler_call_details: Any) -> Any:
        for key, value in handler_call_details.invocation_metadata or ():
            if key == TOKEN_METADATA_KEY:
                given = value.encode() if isinstance(value, str) else bytes(value)
                if hmac.compare_digest(given, self._expected):
                    return continuation(handler_call_details)
        return self._deny


def is_loopback(host: str) -> bool:
    """Whether ``host`` names this machine only (127.0.0.0/8, ::1, localhost)."""
    if host.strip("[]") == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


class Server:
    """A running environment server; :func:`serve` starts one. A context manager: leaving it
    stops the server and destroys its worlds."""

    def __init__(self, grpc_server: grpc.Server, service: EnvironmentService, host: str, port: int, tls: bool) -> None:
        self.grpc_server = grpc_server
        self.service = service
        self.host = host
        self.port = port
        self.tls = tls

    @property
    def address(self) -> str:
        """``host:port`` to connect to."""
        host = f"[{self.host}]" if ":" in self.host and not self.host.startswith("[") else self.host
        return f"{host}:{self.port}"

    @property
    def world_count(self) -> int:
        return self.service.world_count

    @property
    def connection_count(self) -> int:
        return self.service.connection_count

    def stop(self, grace: float | None = 1.0) -> None:
        """Stop serving (open streams get ``grace`` seconds) and destroy every world."""
        self.grpc_server.stop(grace).wait()
        self.service.destroy_all()

    def wait(self) -> None:
        """Block until the server stops."""
        self.grpc_server.wait_for_termination()

    def __enter__(self) -> Server:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop(grace=0.5)


def _read_file(path: str | os.PathLike[str], what: str) -> bytes:
    try:
        with open(path, "rb") as handle:
            return handle.read()
    except OSError as exc:
        raise ValueError(f"invalid `{what}`: cannot read {os.fspath(path)!r}: {exc.strerror}") from None


def serve(
    host: str = DEFAULT_HOST,
    port: int = DEFAULT_PORT,
    *,
    token: str | None = None,
    tls_cert: str | os.PathLike[str] | None = None,
    tls_key: str | os.PathLike[str] | None = None,
    limits: ServerLimits | None = None,
    insecure: bool = False,
) -> Server:
    """Start an environment server on ``host:port`` (port 0: a free port, see ``Server.port``)
    and return it running, in background threads.

    ``token``: every call must carry it (gRPC metadata ``authorization: Bearer <token>``).
    ``tls_cert`` / ``tls_key``: PEM files; the server then speaks TLS only. A ``host`` other than
    loopback is refused without a token unless ``insecure=True``.
    """
    limits = limits or ServerLimits()
    if token is not None and not token:
        raise ValueError("invalid `token`: must be a non-empty string")
    if not is_loopback(host) and token is None and not insecure:
        raise ValueError(
            f"refusing to bind {host!r} without a token: anyone who reaches it could run environments. Give a token "
            f"(--token or ${TOKEN_ENV_VAR}), ideally with TLS (--tls-cert/--tls-key), or say --insecure"
        )
    if (tls_cert is None) != (tls_key is None):
        raise ValueError("invalid TLS setup: give both `tls_cert` and `tls_key` (PEM files), or neither")
    service = EnvironmentService(limits)
    options = [
        ("grpc.max_receive_message_length", limits.max_message_bytes),
        ("grpc.max_send_message_length", limits.max_message_bytes),
        # Notice peers that vanish without closing their connection (a machine that went away).
        ("grpc.keepalive_time_ms", 60_000),
        ("grpc.keepalive_timeout_ms", 20_000),
        ("grpc.http2.max_pings_without_data", 0),
        ("grpc.keepalive_permit_without_calls", 1),
        ("grpc.so_reuseport", 0),
    ]
    grpc_server = grpc.server(
        futures.ThreadPoolExecutor(max_workers=limits.max_connections, thread_name_prefix="suspension-gym-serve"),
        interceptors=[_TokenInterceptor(token)] if token is not None else None,
        options=options,
        maximum_concurrent_rpcs=limits.max_connections,
    )
    handlers = {
        "Process": grpc.stream_stream_rpc_method_handler(
            service.Process,
            request_deserializer=dm_env_rpc_pb2.EnvironmentRequest.FromString,
            response_serializer=serialize_response,
        )
    }
    grpc_server.add_generic_rpc_handlers((grpc.method_handlers_generic_handler(SERVICE_NAME, handlers),))
    bind = f"[{host}]:{port}" if ":" in host and not host.startswith("[") else f"{host}:{port}"
    if tls_cert is not None and tls_key is not None:  # both or neither (checked above)
        credentials = grpc.ssl_server_credentials([(_read_file(tls_key, "tls_key"), _read_file(tls_cert, "tls_cert"))])
        bound = grpc_server.add_secure_port(bind, credentials)
    else:
        bound = grpc_server.add_insecure_port(bind)
    if not bound:
        raise OSError(f"cannot bind {bind}: the address is in use or not on this machine")
    grpc_server.start()
    return Server(grpc_server, service, host.strip("[]"), bound, tls_cert is not None)
