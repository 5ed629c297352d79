"""ROS 2 messages serialised to CDR without rclpy (rosbags' type store): the bytes a tmaze node
publishes raw and a bag stores, the same either way."""

from __future__ import annotations

import struct
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING, TypeVar

import numpy as np
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

if TYPE_CHECKING:
    from rosbags.typesys.store import Msg

M = TypeVar("M", bound="Msg")


@cache
def typestore() -> Typestore:
    """The ROS 2 Jazzy message types (rosbags), used for every (de)serialisation of tmaze."""
    return get_typestore(Stores.ROS2_JAZZY)


def deserialize(data: bytes | memoryview, kind: type[M]) -> M:
    """One CDR message as an instance of ``kind``, a rosbags message class of the Jazzy store
    (``rosbags.typesys.stores.ros2_jazzy``); TypeError if the store gives another class."""
    msg = typestore().deserialize_cdr(bytes(data), kind.__msgtype__)
    if not isinstance(msg, kind):
        raise TypeError(f"{kind.__msgtype__} read as {type(msg).__name__}, not {kind.__name__}")
    return msg


def cdr_stamp_ns(data: bytes | memoryview) -> int:
    """The leading builtin_interfaces/Time of a CDR message (after its encapsulation header: a
    header's stamp, a /clock's time), read without decoding the rest; ValueError if the message
    is too short or the time is before 1970 (a log time is unsigned)."""
    if len(data) < 12:
        raise ValueError(f"{len(data)} bytes, too short for a stamped message")
    little = data[1] & 1  # CDR_LE = 0x0001, CDR_BE = 0x0000
    sec, nanosec = struct.unpack_from("<iI" if little else ">iI", data, 4)
    if sec < 0:
        raise ValueError(f"negative stamp ({sec} s)")
    return sec * 1_000_000_000 + nanosec


@dataclass(frozen=True)
class Layout:
    """A fixed-size message serialised once, and where the fields that change per step lie.

    All messages of one topic in a trial have the same size (fixed frame ids, names and array
    lengths), so a trial's messages are the template repeated, with the changing fields written
    column-wise by numpy instead of serialising every message.
    """

    template: np.ndarray  # uint8, including the 4-byte CDR encapsulation header
    fields: Mapping[str, tuple[int, np.dtype, int]]  # name -> byte offset, dtype, element count

    def fill(self, n: int, **columns: np.ndarray) -> list[bytes]:
        """The n serialised messages whose patched fields take the given per-step values."""
        if set(columns) != set(self.fields):
            raise ValueError(f"fill needs exactly the fields {sorted(self.fields)}")
        buf = np.tile(self.template, (n, 1))
        for name, values in columns.items():
            offset, dtype, count = self.fields[name]
            block = np.ascontiguousarray(values, dtype=dtype).reshape(n, count)
            buf[:, offset : offset + count * dtype.itemsize] = block.view(np.uint8)
        size = buf.shape[1]
        flat = buf.tobytes()
        return [flat[i : i + size] for i in range(0, n * size, size)]


def layout(
    msgtype: str,
    build: Callable[[dict[str, np.ndarray]], Msg],
    fields: Mapping[str, tuple[str, int]],
) -> Layout:
    """Locate each field by serialising the message with random sentinel values in them."""
    rng = np.random.default_rng(20210604)
    sentinels: dict[str, np.ndarray] = {}
    for name, (dtype, count) in fields.items():
        kind = np.dtype(dtype)
        values: np.ndarray
        if kind.kind == "f":
            values = rng.uniform(1000.0, 2000.0, count)
        else:
            high = min(int(np.iinfo(kind).max), 999_999_999)  # nanosec must stay below 1e9
            values = rng.integers(high // 4, high, count)
        sentinels[name] = values.astype(kind)
    raw = bytes(typestore().serialize_cdr(build(sentinels), msgtype, little_endian=True))
    located = {}
    for name, values in sentinels.items():
        pattern = values.tobytes()
        offset = raw.find(pattern)
        if offset < 0 or raw.find(pattern, offset + 1) >= 0:
            raise RuntimeError(f"cannot place field {name!r} in the CDR layout of {msgtype}")
        located[name] = (offset, values.dtype, values.size)
    return Layout(np.frombuffer(raw, dtype=np.uint8), located)
