"""``geometry_msgs/Twist`` and ``TwistStamped`` (velocity commands) as CDR.

Twist body: linear xyz, angular xyz (6 float64) at body offset 0. TwistStamped body: a
std_msgs/Header (stamp, frame_id), then, 8-aligned, the same 6 float64. ``v`` is
``linear.x``, ``w`` is ``angular.z``.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from apf_multi.wire.cdr import (
    CDR_LE_HEADER,
    F64,
    HEADER_SIZE,
    I64,
    U8,
    Batch,
    Bytes,
    CdrError,
    Mask,
    align,
    batch_header,
    byte_order,
    decode_batches,
    put_f64,
    put_stamps,
    read_header,
    split_stamp,
    take,
    template_rows,
    write_header,
    write_string,
)
from apf_multi.wire.checks import MAX_SPEED, BadMessage, check_finite

LINEAR_X = 0
ANGULAR_Z = 40
TWIST_SIZE = 48


class TwistRows(Batch):
    """A batch holding a ``geometry_msgs/Twist`` per message (its own, or an Odometry's
    ``twist.twist``) as ``twist`` (n, 6): linear x y z, angular x y z."""

    twist: F64

    @property
    def linear(self) -> F64:
        return self.twist[:, :3]

    @property
    def angular(self) -> F64:
        return self.twist[:, 3:6]


@dataclass
class TwistBatch(TwistRows):
    stamp_ns: I64  # zeros for Twist
    twist: F64  # (n, 6): linear x y z, angular x y z
    ok: Mask

    @classmethod
    def zeros(cls, n: int) -> TwistBatch:
        """``n`` rows not decoded (yet)."""
        return cls(np.zeros(n, np.int64), np.zeros((n, 6)), np.zeros(n, bool))


def twist_offset(stamped: bool, frame_id: str = "") -> int:
    """Body offset of the 6 float64."""
    if not stamped:
        return 0
    _, end = write_string(frame_id, 8)
    return align(end, 8)


def template(stamped: bool, frame_id: str = "") -> bytearray:
    """A serialized Twist / TwistStamped of zeros (and this frame)."""
    body = b""
    if stamped:
        head, off = write_header(0, frame_id)
        body = head + b"\0" * (align(off, 8) - off)
    return bytearray(CDR_LE_HEADER + body + b"\0" * TWIST_SIZE)


class CommandEncoder:
    """Serialized Twist / TwistStamped (frame fixed), stamp and (v, w) patched per message."""

    def __init__(self, stamped: bool, frame: str = "") -> None:
        self.stamped = stamped
        self.buffer = template(stamped, frame)
        self.twist = HEADER_SIZE + twist_offset(stamped, frame)  # absolute

    def encode(self, v: float, w: float, stamp_ns: int = 0) -> bytes:
        buf = self.buffer
        if self.stamped:
            struct.pack_into("<iI", buf, HEADER_SIZE, *split_stamp(stamp_ns))
        struct.pack_into("<d", buf, self.twist + LINEAR_X, v)
        struct.pack_into("<d", buf, self.twist + ANGULAR_Z, w)
        return bytes(buf)


def encode_batch(v: ArrayLike, w: ArrayLike, stamps_ns: ArrayLike | None = None,
                 frame_id: str = "") -> list[bytes]:
    """One command per sample: Twist, or TwistStamped when ``stamps_ns`` is given."""
    vv = np.asarray(v, dtype="<f8")
    stamped = stamps_ns is not None
    rows = template_rows(template(stamped, frame_id), len(vv))
    p = HEADER_SIZE + twist_offset(stamped, frame_id)
    if stamps_ns is not None:
        put_stamps(rows, stamps_ns)
    put_f64(rows, p + LINEAR_X, vv)
    put_f64(rows, p + ANGULAR_Z, w)
    return [row.tobytes() for row in rows]


def _offset(data: Bytes, stamped: bool, order: str) -> tuple[int | None, int]:
    if not stamped:
        return None, HEADER_SIZE
    stamp, _, end = read_header(data, order)
    return stamp, HEADER_SIZE + align(end, 8)


def decode(data: Bytes, stamped: bool) -> tuple[float, float, int | None]:
    """Checked ``(v, w, stamp_ns)`` of a serialized Twist (stamp None) or TwistStamped."""
    try:
        order = byte_order(data, "velocity command")
        stamp, offset = _offset(data, stamped, order)
        values = struct.unpack_from(order + "6d", data, offset)
    except (CdrError, struct.error, UnicodeDecodeError) as exc:
        raise BadMessage(f"velocity command: malformed ({exc})") from None
    check_finite(values, "velocity command", MAX_SPEED)
    return values[0], values[5], stamp


def with_linear_x(data: Bytes, stamped: bool, v: float) -> bytes:
    """``data`` (a serialized command) with its linear x replaced by ``v``."""
    order = byte_order(data, "velocity command")
    _, offset = _offset(data, stamped, order)
    buf = bytearray(data)
    struct.pack_into(order + "d", buf, offset + LINEAR_X, v)
    return bytes(buf)


def decode_batch(buf: U8, starts: ArrayLike, lengths: ArrayLike, stamped: bool
                 ) -> TwistBatch:
    """Decode Twist (``stamped`` False) or TwistStamped messages in ``buf``."""

    def decode(buf: U8, s: I64, n_: I64, rows: Mask, order: str, heads: U8) -> TwistBatch:
        if stamped:
            stamp, end1, ok = batch_header(buf, s, n_, rows, order, heads)
            rel = (end1 + 7) & ~7
        else:
            n = len(s)
            stamp, ok, rel = np.zeros(n, np.int64), rows.copy(), np.zeros(n, np.int64)
        ok &= rel + TWIST_SIZE <= n_ - HEADER_SIZE
        vals = take(buf, s + HEADER_SIZE + rel, ok, TWIST_SIZE, order + "f8")
        return TwistBatch(stamp, vals.astype(np.float64, copy=False), ok)

    return decode_batches(buf, starts, lengths, TwistBatch.zeros, decode)
