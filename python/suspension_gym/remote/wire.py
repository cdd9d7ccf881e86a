"""The protobuf wire codec of the hot path: tensors packed and read without the generic
converters, and step requests and responses written byte by byte (what dm_env_rpc's messages
parse to)."""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np
from dm_env_rpc.v1 import (
    dm_env_rpc_pb2,
    tensor_utils,
)
from google.rpc import code_pb2

from .protocol import RequestError

#: numpy dtype -> Tensor payload field whose packed encoding is the array's raw little-endian
#: bytes (fixed-width floats) or one byte 0/1 per element (bools, varints of 0 and 1).
_RAW_PAYLOADS: dict[np.dtype[Any], str] = {
    np.dtype(np.float32): "floats",
    np.dtype(np.float64): "doubles",
    np.dtype(np.bool_): "bools",
}

_RAW_DTYPES: dict[str, np.dtype[Any]] = {field: dtype for dtype, field in _RAW_PAYLOADS.items()}

_RAW_ITEMSIZE = {"floats": 4, "doubles": 8, "bools": 1}


def _varint_slow(n: int) -> bytes:
    out = bytearray()
    while True:
        byte, n = n & 0x7F, n >> 7
        if n:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


_SMALL_VARINTS = tuple(_varint_slow(n) for n in range(1 << 14))


def _varint(n: int) -> bytes:
    """Protobuf's base-128 varint of a non-negative integer."""
    return _SMALL_VARINTS[n] if n < 16384 else _varint_slow(n)


def pack_array(value: Any, dtype: Any = None) -> dm_env_rpc_pb2.Tensor:
    """A dm_env_rpc ``Tensor`` holding ``value`` (array or scalar), of ``dtype`` if given.

    float32, float64 and bool arrays are copied in as bytes (one C call); other dtypes go through
    ``dm_env_rpc.v1.tensor_utils.pack_tensor``. The payload is always set, even when empty.
    """
    array = np.asarray(value) if dtype is None else np.asarray(value, dtype=dtype)
    field = _RAW_PAYLOADS.get(array.dtype)
    if field is None:
        return tensor_utils.pack_tensor(array)
    tensor = dm_env_rpc_pb2.Tensor()
    tensor.shape[:] = array.shape
    payload = getattr(tensor, field)
    if array.size:
        raw = array.astype(array.dtype.newbyteorder("<"), copy=False).tobytes()
        payload.MergeFromString(b"\x0a" + _varint(len(raw)) + raw)
    else:
        payload.SetInParent()
    return tensor


def payload_elements(tensor: dm_env_rpc_pb2.Tensor) -> tuple[str | None, np.ndarray]:
    """The payload field of ``tensor`` and its elements as a flat writable array."""
    field = tensor.WhichOneof("payload")
    if field in _RAW_ITEMSIZE:
        raw = getattr(tensor, field).SerializeToString()
        if not raw:
            return field, np.zeros(0, dtype=_RAW_DTYPES[field])
        # Canonical encoding (upb re-serialises what it parsed): tag 0x0a, varint length, data.
        length, shift, i = 0, 0, 1
        while i < len(raw):
            byte = raw[i]
            length |= (byte & 0x7F) << shift
            shift += 7
            i += 1
            if not byte & 0x80:
                break
        if raw[0] == 0x0A and i + length == len(raw) and length % _RAW_ITEMSIZE[field] == 0:
            if field == "bools":
                return field, np.frombuffer(raw, dtype=np.uint8, offset=i).astype(np.bool_)
            return field, np.frombuffer(raw, dtype=np.dtype(_RAW_DTYPES[field]).newbyteorder("<"), offset=i).astype(
                _RAW_DTYPES[field]
            )
        return field, np.array(getattr(tensor, field).array, dtype=_RAW_DTYPES[field])
    if field is None:
        return None, np.zeros(0)
    return field, np.asarray(tensor_utils.unpack_proto(tensor))


def unpack_array(tensor: dm_env_rpc_pb2.Tensor) -> np.ndarray:
    """The numpy array (writable, shaped) held by a dm_env_rpc ``Tensor``: the inverse of
    :func:`pack_array`, with dm_env_rpc's rules for a variable dimension (-1) and for one
    element broadcast to the whole shape. Raises ``ValueError`` for an inconsistent tensor."""
    _, flat = payload_elements(tensor)
    return shaped(flat, list(tensor.shape), "tensor")


def shaped(flat: np.ndarray, shape: list[int], what: str) -> np.ndarray:
    """``flat`` reshaped to ``shape`` by dm_env_rpc's rules (one -1 inferred, a single element
    broadcast)."""
    if not shape:
        if flat.size != 1:
            raise ValueError(f"{what}: a scalar tensor must hold exactly 1 element, got {flat.size}")
        return flat.reshape(())
    variable = [i for i, d in enumerate(shape) if d < 0]
    if len(variable) > 1:
        raise ValueError(f"{what}: shape {shape} has more than one variable (-1) dimension")
    if variable:
        known = math.prod(d for d in shape if d >= 0)
        if known == 0 or flat.size % known:
            raise ValueError(f"{what}: {flat.size} elements do not fill shape {shape}")
        shape = [flat.size // known if d < 0 else d for d in shape]
    size = math.prod(shape)
    if flat.size == size:
        return flat.reshape(shape)
    if flat.size == 1:
        return np.full(shape, flat[0], dtype=flat.dtype)
    raise ValueError(f"{what}: {flat.size} elements do not fill shape {shape}")


# Step messages are encoded straight to protobuf wire bytes: one message per step holds every
# sub-environment's results, and building Tensor objects only to serialise them again cost more
# than the engine's step at N = 1024. The bytes are exactly what protobuf itself would write for
# the same message (tests parse them back with protobuf and dm_env_rpc's own unpacker).
_TENSOR_FIELD = {np.dtype(np.float32): 1, np.dtype(np.float64): 2, np.dtype(np.bool_): 9}

_SHAPE_TAG = b"\x7a"  # Tensor.shape: field 15, packed


def _length_delimited(field: int, length: int) -> bytes:
    """Tag and length of a length-delimited field."""
    return _varint(field << 3 | 2) + _varint(length)


def tensor_wire(array: np.ndarray) -> bytes:
    """The serialised ``Tensor`` of ``array`` (float32, float64 or bool; others through
    protobuf)."""
    field = _TENSOR_FIELD.get(array.dtype)
    if field is None:
        return pack_array(array).SerializeToString()
    raw = array.astype(array.dtype.newbyteorder("<"), copy=False).tobytes() if array.size else b""
    inner = b"\x0a" + _varint(len(raw)) + raw if raw else b""
    out = _length_delimited(field, len(inner)) + inner
    if array.ndim:
        dims = b"".join(_varint(d) for d in array.shape)
        out += _SHAPE_TAG + _varint(len(dims)) + dims
    return out


def map_entry_wire(field: int, uid: int, tensor: bytes) -> bytes:
    """One entry ``uid -> tensor`` of a ``map<uint64, Tensor>`` field."""
    body_length = 1 + len(_varint(uid)) + 1 + len(_varint(len(tensor))) + len(tensor)
    return _length_delimited(field, body_length) + b"\x08" + _varint(uid) + b"\x12" + _varint(len(tensor)) + tensor


class FixedTensorEntry:
    """A map entry ``uid -> Tensor`` whose dtype and shape never change (float32, float64 or
    bool, at least one element): its wire bytes are a constant prefix, the array's raw bytes and
    a constant suffix (the shape), so a step costs one concatenation per entry."""

    def __init__(self, field: int, uid: int, dtype: Any, shape: tuple[int, ...]) -> None:
        self.dtype = np.dtype(dtype).newbyteorder("<")
        self.shape = tuple(shape)
        nbytes = math.prod(self.shape) * self.dtype.itemsize
        if nbytes == 0 or np.dtype(dtype) not in _TENSOR_FIELD:
            raise ValueError(f"a fixed entry needs a non-empty float32, float64 or bool array, got {dtype} {shape}")
        inner_header = b"\x0a" + _varint(nbytes)
        payload_header = _length_delimited(_TENSOR_FIELD[np.dtype(dtype)], len(inner_header) + nbytes) + inner_header
        dims = b"".join(_varint(d) for d in self.shape)
        self.suffix = _SHAPE_TAG + _varint(len(dims)) + dims if self.shape else b""
        tensor_length = len(payload_header) + nbytes + len(self.suffix)
        key = b"\x08" + _varint(uid) + b"\x12" + _varint(tensor_length)
        self.prefix = _length_delimited(field, len(key) + tensor_length) + key + payload_header

    def wire(self, array: np.ndarray) -> bytes:
        """The entry's bytes for ``array`` (of the entry's shape)."""
        array = np.asarray(array).astype(self.dtype, copy=False)
        if array.shape != self.shape:
            raise ValueError(f"array of shape {array.shape} for an entry of shape {self.shape}")
        return b"".join((self.prefix, array.tobytes(), self.suffix))


def step_response_wire(state: int, entries: Iterable[bytes]) -> bytes:
    """A serialised ``EnvironmentResponse`` holding a ``StepResponse`` (field 3)."""
    body = (b"\x08" + _varint(state) if state else b"") + b"".join(entries)
    return _length_delimited(3, len(body)) + body


class FixedTensorReader:
    """Reads the tensors of one dtype and shape (float32, float64 or bool) in their canonical
    encoding with one copy; :meth:`read` answers None for anything else (use
    :func:`unpack_array` then)."""

    def __init__(self, dtype: Any, shape: tuple[int, ...]) -> None:
        dtype = np.dtype(dtype)
        self.field = _RAW_PAYLOADS[dtype]
        self.shape = list(shape)
        self._dtype = np.dtype(np.uint8) if dtype == np.bool_ else dtype.newbyteorder("<")
        self._view = dtype
        nbytes = math.prod(shape) * dtype.itemsize
        self._header = b"\x0a" + _varint(nbytes) if nbytes else b""
        self._length = len(self._header) + nbytes

    def read(self, tensor: dm_env_rpc_pb2.Tensor) -> np.ndarray | None:
        """The tensor's array (read-only, a view of a fresh buffer), or None."""
        if tensor.WhichOneof("payload") != self.field or tensor.shape != self.shape:
            return None
        raw = getattr(tensor, self.field).SerializeToString()
        if len(raw) != self._length or not raw.startswith(self._header):
            return None
        array = np.frombuffer(raw, self._dtype, offset=len(self._header)).reshape(self.shape)
        return array.view(self._view) if self._dtype != self._view else array


class StepRequestWire:
    """Serialised ``EnvironmentRequest`` messages holding a ``StepRequest`` (field 3) with one
    fixed-shape action tensor and a fixed list of requested observation uids."""

    def __init__(self, action_uid: int, dtype: Any, shape: tuple[int, ...], requested: Iterable[int]) -> None:
        self._action = FixedTensorEntry(1, action_uid, dtype, shape)
        uids = b"".join(_varint(uid) for uid in requested)
        self._requested = _length_delimited(2, len(uids)) + uids if uids else b""
        self._body_length = (
            len(self._action.prefix)
            + self._action.dtype.itemsize * math.prod(shape)
            + len(self._action.suffix)
            + len(self._requested)
        )
        self._header = _length_delimited(3, self._body_length)

    def wire(self, action: np.ndarray) -> bytes:
        return b"".join((self._header, self._action.wire(action), self._requested))


def serialize_response(response: dm_env_rpc_pb2.EnvironmentResponse | bytes) -> bytes:
    """gRPC's response serializer: protobuf messages, or bytes already encoded."""
    return response if isinstance(response, bytes) else response.SerializeToString()


def serialize_request(request: dm_env_rpc_pb2.EnvironmentRequest | bytes) -> bytes:
    """gRPC's request serializer: protobuf messages, or bytes already encoded."""
    return request if isinstance(request, bytes) else request.SerializeToString()


def setting_value(tensor: dm_env_rpc_pb2.Tensor, name: str) -> Any:
    """A setting tensor as a Python value: a scalar as int/float/bool/str, an array as a list."""
    try:
        array = unpack_array(tensor)
    except (ValueError, TypeError) as exc:
        raise RequestError(code_pb2.INVALID_ARGUMENT, f"invalid setting {name!r}: {exc}") from None
    if array.dtype.kind == "O":
        raise RequestError(code_pb2.INVALID_ARGUMENT, f"invalid setting {name!r}: proto payloads are not accepted")
    return array.item() if array.ndim == 0 else array.tolist()
