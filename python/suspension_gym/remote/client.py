"""The client of the environment server (:mod:`suspension_gym.remote.server`): a gymnasium vector env
whose sub-environments live in a server process, on this machine or another.
Reference: docs/server.md, "The client"."""

from __future__ import annotations

import os
import queue
from typing import Any

import grpc
import gymnasium as gym
import numpy as np
from dm_env_rpc.v1 import dm_env_flatten_utils, dm_env_rpc_pb2, error, message_utils, tensor_spec_utils, tensor_utils
from dm_env_rpc.v1.extensions import properties as dm_env_rpc_properties
from google.rpc import code_pb2, error_details_pb2
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from ..errors import UnexpectedKeywordError
from .protocol import (
    ACTION_UID,
    DISCOUNT_UID,
    EPISODE_ENDED_UID,
    EPISODE_METRIC_PREFIX,
    ERROR_DOMAIN,
    FINAL_OBSERVATION_UID,
    OBSERVATION_UID,
    OPTIONAL_PROPERTIES,
    PROCESS_METHOD,
    REASON_UNEXPECTED_KEYWORD,
    REWARD_UID,
    STATE_PROPERTY,
    TERMINATED_UID,
    TOKEN_METADATA_KEY,
    TRUNCATED_UID,
)
from .wire import (
    FixedTensorReader,
    StepRequestWire,
    pack_array,
    serialize_request,
    unpack_array,
)

__all__ = ["connect", "make_vec", "Connection", "RemoteVectorEnv", "ServerError"]


class ServerError(RuntimeError):
    """An error status answered by the server that is not about an invalid value (no such
    world, a limit reached, a request out of order); ``code`` is the ``google.rpc.Code``."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(f"{code_pb2.Code.Name(code) if code in code_pb2.Code.values() else code}: {message}")
        self.code = code
        self.message = message


def _python_error(exc: error.DmEnvRpcError) -> Exception:
    """The exception a local environment would raise for the server's error status."""
    reasons = set()
    for detail in exc.details:
        info = error_details_pb2.ErrorInfo()
        if detail.Is(error_details_pb2.ErrorInfo.DESCRIPTOR) and detail.Unpack(info) and info.domain == ERROR_DOMAIN:
            reasons.add(info.reason)
    if REASON_UNEXPECTED_KEYWORD in reasons:
        return UnexpectedKeywordError(exc.message)
    if exc.code == code_pb2.INVALID_ARGUMENT:
        return ValueError(exc.message)
    return ServerError(exc.code, exc.message)


class Connection:
    """A dm_env_rpc connection (the protocol's ``ConnectionType``: ``send`` and ``close``) over
    one gRPC stream, usable by ``dm_env_adaptor.DmEnvAdaptor`` and the properties extension.
    :meth:`exchange` sends an ``EnvironmentRequest`` (or its serialised bytes) and returns the
    ``EnvironmentResponse``. Closing ends the stream, which frees the worlds it made."""

    def __init__(self, channel: grpc.Channel, metadata: list[tuple[str, str]] | None, address: str) -> None:
        self.address = address
        self._channel = channel
        self._requests: queue.SimpleQueue[Any] = queue.SimpleQueue()
        process = channel.stream_stream(
            PROCESS_METHOD,
            request_serializer=serialize_request,
            response_deserializer=dm_env_rpc_pb2.EnvironmentResponse.FromString,
        )
        self._responses = process(iter(self._requests.get, None), metadata=metadata)
        self._closed = False

    def exchange(self, request: dm_env_rpc_pb2.EnvironmentRequest | bytes) -> dm_env_rpc_pb2.EnvironmentResponse:
        """One request, one response (in order, on this connection's stream)."""
        if self._closed:
            raise ValueError("cannot send on a closed connection")
        self._requests.put(request)
        return next(self._responses)

    def send(self, request: Any) -> Any:
        """dm_env_rpc's ``Connection.send``: a request message in, its response message out;
        an error status raises ``dm_env_rpc.v1.error.DmEnvRpcError``."""
        environment_request, field_name = message_utils.pack_environment_request(request)
        return message_utils.unpack_environment_response(self.exchange(environment_request), field_name)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._requests.put(None)  # half-close: the server ends the stream
            self._channel.close()

    def __del__(self) -> None:
        # An env dropped without close(): end the stream, so that the server frees its world.
        try:
            self.close()
        except Exception:  # noqa: BLE001 - nothing to report to at garbage collection
            pass

    def __enter__(self) -> Connection:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def connect(
    address: str,
    *,
    token: str | None = None,
    tls: bool = False,
    root_certificates: bytes | str | os.PathLike[str] | None = None,
    timeout: float = 10.0,
) -> Connection:
    """A dm_env_rpc connection to the server at ``address`` (``host:port``).

    ``token``: the server's shared token (sent as gRPC metadata ``authorization: Bearer
    <token>``). ``tls=True`` speaks TLS, checking the server's certificate against
    ``root_certificates`` (PEM bytes or a file path; e.g. the server's self-signed certificate)
    or, without them, the system's roots; ``root_certificates`` implies ``tls``. Raises
    ``ConnectionError`` if no server answers within ``timeout`` seconds.
    """
    options = [("grpc.max_send_message_length", -1), ("grpc.max_receive_message_length", -1)]
    if root_certificates is not None or tls:
        roots = root_certificates
        if roots is not None and not isinstance(roots, bytes):
            with open(roots, "rb") as handle:
                roots = handle.read()
        channel = grpc.secure_channel(address, grpc.ssl_channel_credentials(root_certificates=roots), options=options)
    else:
        channel = grpc.insecure_channel(address, options=options)
    try:
        grpc.channel_ready_future(channel).result(timeout=timeout)
    except grpc.FutureTimeoutError:
        channel.close()
        raise ConnectionError(
            f"no environment server answered at {address} within {timeout} s (is it running? TLS on both sides or neither?)"
        ) from None
    metadata = [(TOKEN_METADATA_KEY, f"Bearer {token}")] if token is not None else None
    return Connection(channel, metadata, address)


def _space_of(spec: dm_env_rpc_pb2.TensorSpec) -> spaces.Box:
    """The single-environment Box of a ``[num_envs, ...]`` float32 spec with bounds."""
    bounds = tensor_spec_utils.bounds(spec)
    low = np.broadcast_to(bounds.min, tuple(spec.shape))[0]
    high = np.broadcast_to(bounds.max, tuple(spec.shape))[0]
    return spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)


class RemoteVectorEnv(gym.vector.VectorEnv):
    """A native vector env served by :mod:`suspension_gym.remote.server`: one world of ``num_envs``
    sub-environments, created on construction and destroyed by :meth:`close` (or when this
    process ends: the server frees the worlds of connections that go away)."""

    def __init__(
        self,
        address: str,
        env_id: str,
        num_envs: int = 1,
        *,
        token: str | None = None,
        tls: bool = False,
        root_certificates: bytes | str | os.PathLike[str] | None = None,
        connect_timeout: float = 10.0,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **kwargs: Any,
    ) -> None:
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(
                f"invalid `autoreset_mode`: must be AutoresetMode.NEXT_STEP, SAME_STEP or DISABLED, got {autoreset_mode!r}"
            ) from None
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"invalid `num_envs`: must be a positive integer, got {num_envs!r}")
        self.closed = True  # until the world exists
        self.address = address
        self._connection: Connection | None = connect(
            address, token=token, tls=tls, root_certificates=root_certificates, timeout=connect_timeout
        )
        self.world_name: str | None = None
        try:
            settings = {"env_id": env_id, "num_envs": int(num_envs), "autoreset_mode": mode.value, **kwargs}
            flat = dm_env_flatten_utils.flatten_dict(settings, ".", strict=False)
            packed = {name: tensor_utils.pack_tensor(value) for name, value in flat.items() if value is not None}
            self.world_name = self._send(dm_env_rpc_pb2.CreateWorldRequest(settings=packed)).world_name
            self.closed = False
            specs = self._send(dm_env_rpc_pb2.JoinWorldRequest(world_name=self.world_name)).specs
        except BaseException:
            self.close()
            raise
        self._specs = specs
        self.num_envs = int(num_envs)
        self.autoreset_mode = mode
        self.metadata = {"autoreset_mode": mode, "render_modes": []}
        self.render_mode = None
        self.single_action_space = _space_of(specs.actions[ACTION_UID])
        self.single_observation_space = _space_of(specs.observations[OBSERVATION_UID])
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._action_shape = (self.num_envs, *self.single_action_space.shape)
        self._low_flat = np.tile(self.single_action_space.low, self.num_envs)
        self._high_flat = np.tile(self.single_action_space.high, self.num_envs)
        self._metrics = [
            (uid, spec.name[len(EPISODE_METRIC_PREFIX) :], tensor_utils.data_type_to_np_type(spec.dtype))
            for uid, spec in sorted(specs.observations.items())
            if spec.name.startswith(EPISODE_METRIC_PREFIX)
        ]
        n = self.num_envs
        self._readers = {
            OBSERVATION_UID: FixedTensorReader(np.float32, (n, *self.single_observation_space.shape)),
            REWARD_UID: FixedTensorReader(np.float64, (n,)),
            TERMINATED_UID: FixedTensorReader(np.bool_, (n,)),
            TRUNCATED_UID: FixedTensorReader(np.bool_, (n,)),
            EPISODE_ENDED_UID: FixedTensorReader(np.bool_, (n,)),
        }
        # Every observation but discount (1 - terminated), every step.
        requested = sorted(uid for uid in specs.observations if uid != DISCOUNT_UID)
        self._step_request = StepRequestWire(ACTION_UID, np.float32, self._action_shape, requested)
        self._properties = dm_env_rpc_properties.PropertiesExtension(self._connection)

    @property
    def connection(self) -> Connection:
        """The dm_env_rpc connection to the server, joined to this env's world (for
        protocol-level requests, e.g. ``dm_env_rpc.v1.extensions.properties``)."""
        if self._connection is None:
            raise ValueError("the remote vector env is closed")
        return self._connection

    # -- transport -----------------------------------------------------------------------------

    def _send(self, request: Any) -> Any:
        environment_request, field_name = message_utils.pack_environment_request(request)
        return self._exchange(environment_request, field_name)

    def _exchange(self, request: dm_env_rpc_pb2.EnvironmentRequest | bytes, field_name: str) -> Any:
        """Send one request; its response message, or the exception of the error it answers."""
        connection = self._connection
        if connection is None:
            raise AttributeError("the remote vector env is closed: it has no connection")
        try:
            response = connection.exchange(request)
        except grpc.RpcError as exc:
            code = exc.code() if hasattr(exc, "code") else None
            details = exc.details() if hasattr(exc, "details") else str(exc)
            raise ConnectionError(f"the environment server at {self.address} failed the call: {code}: {details}") from exc
        try:
            return message_utils.unpack_environment_response(response, field_name)
        except error.DmEnvRpcError as exc:
            raise _python_error(exc) from exc

    def _observation(self, observations: Any, uid: int) -> np.ndarray:
        """A fixed-shape observation as a writable array of its own."""
        tensor = observations[uid]
        array = self._readers[uid].read(tensor)
        return unpack_array(tensor) if array is None else array.copy()

    def _first_step(self) -> np.ndarray:
        response = self._send(dm_env_rpc_pb2.StepRequest(requested_observations=[OBSERVATION_UID]))
        return unpack_array(response.observations[OBSERVATION_UID])

    # -- gymnasium -----------------------------------------------------------------------------

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-environment, or those of ``options["reset_mask"]`` (the only option).
        An integer seed seeds sub-environment i with ``seed + i``; a list gives each its own."""
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"invalid `options`: must be None or a dict, got {type(options).__name__}")
        unknown = sorted(set(options or {}) - {"reset_mask"})
        if unknown:
            raise ValueError(f"invalid `options`: unknown key {unknown[0]!r}; accepted: reset_mask")
        settings = {}
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer, list, tuple, np.ndarray)):
                raise ValueError(f"invalid `seed`: must be None, a non-negative integer or a list of them, got {seed!r}")
            settings["seed"] = tensor_utils.pack_tensor(np.asarray(seed, dtype=np.int64))
        mask = (options or {}).get("reset_mask")
        if mask is not None:
            mask = np.asarray(mask)
            if mask.dtype != np.bool_:
                raise ValueError(
                    f"invalid `reset_mask`: must be a bool array of shape ({self.num_envs},), got {mask.dtype} {mask.shape}"
                )
            settings["reset_mask"] = pack_array(mask)
        self._send(dm_env_rpc_pb2.ResetRequest(settings=settings))
        if isinstance(seed, (int, np.integer)):
            super().reset(seed=int(seed))
        return self._first_step(), {}

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every sub-environment in one request. NaN/inf or wrongly shaped actions raise
        ``ValueError`` and change nothing; finite out-of-range actions saturate."""
        try:
            array = np.asarray(actions, dtype=np.float64) if not isinstance(actions, np.ndarray) else actions
            if array.dtype.kind not in "fiub":
                array = array.astype(np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"invalid `action`: must be an array of real numbers, got {type(actions).__name__}") from None
        if array.shape != self._action_shape:
            raise ValueError(f"invalid `action`: must have shape {self._action_shape}, got shape {list(array.shape)}")
        finite = np.isfinite(array)
        if not finite.all():
            i, j = np.argwhere(~finite)[0]
            raise ValueError(f"invalid `action`: must be finite, got {array[i, j]} for sub-environment {i} damper {j}")
        # Saturate as the local env does (max/min over flat arrays: np.clip with broadcast
        # bounds is several times slower).
        flat = np.minimum(np.maximum(array.reshape(-1), self._low_flat), self._high_flat).astype(np.float32, copy=False)
        request = self._step_request.wire(flat.reshape(self._action_shape))
        observations = self._exchange(request, "step").observations
        obs, rewards, terminated, truncated, ended = (
            self._observation(observations, uid)
            for uid in (OBSERVATION_UID, REWARD_UID, TERMINATED_UID, TRUNCATED_UID, EPISODE_ENDED_UID)
        )
        infos: dict[str, Any] = {}
        if ended.any():
            values: dict[str, Any] = {}
            for uid, name, dtype in self._metrics:
                column = np.zeros(self.num_envs, dtype=dtype)
                column[ended] = unpack_array(observations[uid])
                values[name] = column
                values["_" + name] = ended
            if self.autoreset_mode == AutoresetMode.SAME_STEP:
                final_obs = np.full(self.num_envs, None, dtype=object)
                rows = unpack_array(observations[FINAL_OBSERVATION_UID])
                for row, i in zip(rows, np.flatnonzero(ended)):
                    final_obs[i] = row
                infos = {"final_obs": final_obs, "_final_obs": ended, "final_info": values, "_final_info": ended}
            else:
                infos = values
        return obs, rewards, terminated, truncated, infos

    # -- attributes ----------------------------------------------------------------------------

    def get_attr(self, name: str) -> tuple[Any, ...]:
        """The attribute ``name`` of every sub-environment, as the native vector env returns it:
        one value per sub-environment, read from the server's properties (``state`` is each
        sub-environment's own; the others are shared)."""
        if name == "action_space":
            return (self.single_action_space,) * self.num_envs
        if name == "observation_space":
            return (self.single_observation_space,) * self.num_envs
        if name in ("metadata", "render_mode"):
            return (getattr(self, name),) * self.num_envs
        specs = {spec.key: spec for spec in self._property_list("")}
        if name not in specs:
            raise AttributeError(
                f"the sub-environments of the remote vector env have no attribute {name!r}; readable: action_space, "
                f"observation_space, metadata, render_mode, {', '.join(specs)}"
            )
        if specs[name].listable:
            value: Any = {spec.key.split(".", 1)[1]: self._read_property(spec.key).item() for spec in self._property_list(name)}
            return tuple(dict(value) for _ in range(self.num_envs))
        array = self._read_property(name)
        if name == STATE_PROPERTY:
            return tuple(array[i] for i in range(self.num_envs))
        if array.ndim == 0:
            value = array.item()
        elif name in OPTIONAL_PROPERTIES and array.size == 0:
            value = None  # the server's None (see serve.OPTIONAL_PROPERTIES)
        elif array.dtype.kind == "U":
            value = tuple(str(x) for x in array)
        elif name in ("damping_bounds", "command_bounds"):
            value = (array[0], array[1])
        else:
            value = array
        return (value,) * self.num_envs

    def _property_list(self, key: str) -> list[Any]:
        try:
            return list(self._properties.list(key))
        except (KeyError, error.DmEnvRpcError) as exc:
            raise AttributeError(f"the server lists no property {key!r}") from exc

    def _read_property(self, key: str) -> np.ndarray:
        try:
            return np.asarray(self._properties.read(key))
        except (KeyError, error.DmEnvRpcError) as exc:
            raise AttributeError(f"the server has no property {key!r}") from exc

    def set_attr(self, name: str, values: Any) -> None:
        """Not supported, as for the native vector env: the sub-environments share one
        configuration; make a new environment with the keyword instead."""
        raise AttributeError(
            f"cannot set {name!r} on the sub-environments of the remote vector env: they share one configuration, "
            "fixed at construction; make a new environment with the keyword instead"
        )

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """gymnasium's ``call``: the attribute ``name`` of each sub-environment."""
        if args or kwargs:
            raise AttributeError(f"the sub-environments of the remote vector env have no method {name!r}")
        return self.get_attr(name)

    def close_extras(self, **kwargs: Any) -> None:
        """Leave and destroy the world, then close the connection (errors of a connection that
        is already gone are ignored: the server frees the world of a closed connection)."""
        connection, self._connection = getattr(self, "_connection", None), None
        if connection is None:
            return
        try:
            if self.world_name is not None:
                connection.send(dm_env_rpc_pb2.LeaveWorldRequest())
                connection.send(dm_env_rpc_pb2.DestroyWorldRequest(world_name=self.world_name))
        except (error.DmEnvRpcError, grpc.RpcError, ValueError):
            pass
        finally:
            connection.close()

    def close(self, **kwargs: Any) -> None:
        if getattr(self, "_connection", None) is not None and self.closed:
            self.close_extras()  # the world was never made: close the connection all the same
            return
        super().close(**kwargs)

    def __repr__(self) -> str:
        return f"RemoteVectorEnv({self.address!r}, world={self.world_name!r}, num_envs={getattr(self, 'num_envs', '?')})"


def make_vec(address: str, env_id: str, num_envs: int = 1, **kwargs: Any) -> RemoteVectorEnv:
    """A gymnasium vector env of ``num_envs`` sub-environments of ``env_id`` served at ``address``
    (``host:port``): the local ``gym.make_vec(env_id, num_envs,
    vectorization_mode="vector_entry_point", **kwargs)`` over the network, bit for bit.

    Connection keywords: ``token``, ``tls``, ``root_certificates``, ``connect_timeout`` (see
    :func:`connect`); every other keyword is the environment's (``autoreset_mode``,
    ``max_episode_steps``, ``params={...}``, ``num_threads``, ...). ``None`` values are left out,
    which is each keyword's default.
    """
    return RemoteVectorEnv(address, env_id, num_envs, **kwargs)
