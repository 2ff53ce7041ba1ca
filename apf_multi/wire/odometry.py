"""``nav_msgs/Odometry`` as CDR: the layout once, for one message and for numpy batches.

Body (after the 4-byte encapsulation header): ``header.stamp`` (int32 sec, uint32
nanosec), ``header.frame_id`` (uint32 length with its NUL, chars), ``child_frame_id``
(4-aligned, same form), then, 8-aligned, a fixed block of 85 float64 whose fields sit at the
named offsets below (:data:`POSITION` ... :data:`TWIST_COVARIANCE`). Only the strings move
the block; everything else is fixed, so a batch of messages decodes with a few numpy gathers.

Conventions: frame ``odom``, child ``NAME/base_link``, heading as a z-rotation quaternion
(:func:`apf_multi.core.frames.yaw_to_quaternion`), ``twist.twist`` = the base's actual (v, w).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from apf_multi.core.frames import quaternion_to_yaw, yaw_to_quaternion
from apf_multi.wire.cdr import (
    CDR_LE_HEADER,
    F64,
    HEADER_SIZE,
    I64,
    U8,
    Bytes,
    CdrError,
    Mask,
    align,
    batch_header,
    batch_string_end,
    byte_order,
    decode_batches,
    put_f64,
    put_stamps,
    read_header,
    read_string,
    split_stamp,
    take,
    template_rows,
    write_header,
    write_string,
)
from apf_multi.wire.checks import (
    MAX_COORDINATE,
    MAX_SPEED,
    BadMessage,
    check_finite,
    check_frame,
    check_quaternion,
)
from apf_multi.wire.twist import TwistRows

# offsets (bytes) inside the fixed block
POSITION = 0  # 3 float64
ORIENTATION = 24  # 4 float64, x y z w
POSE_COVARIANCE = 56  # 36 float64
LINEAR = 344  # 3 float64 (twist.twist.linear)
ANGULAR = 368  # 3 float64 (twist.twist.angular)
TWIST_COVARIANCE = 392  # 36 float64
FIXED_SIZE = 680


@dataclass(frozen=True)
class OdometryValues:
    """The fields of one Odometry the package uses (checked)."""

    stamp_ns: int
    frame_id: str
    x: float
    y: float
    yaw: float
    v: float
    w: float


@dataclass
class OdometryBatch(TwistRows):
    """Many decoded Odometry messages; ``ok`` False where a message could not be taken
    (not plain CDR, malformed): its row is zeros. ``pose`` holds position and orientation
    as they lie in the message (7 float64), ``twist`` linear and angular (6)."""

    stamp_ns: I64
    pose: F64  # (n, 7): x y z, then the quaternion x y z w
    twist: F64  # (n, 6): linear x y z, angular x y z
    ok: Mask

    @classmethod
    def zeros(cls, n: int) -> OdometryBatch:
        """``n`` rows not decoded (yet)."""
        return cls(np.zeros(n, np.int64), np.zeros((n, 7)), np.zeros((n, 6)), np.zeros(n, bool))

    @property
    def position(self) -> F64:
        return self.pose[:, :3]

    @property
    def orientation(self) -> F64:  # x y z w
        return self.pose[:, 3:7]



def block_offset(frame_id: str, child_frame_id: str) -> int:
    """Body offset of the fixed block for these frame names."""
    _, end = write_string(frame_id, 8)
    _, end = write_string(child_frame_id, end)
    return align(end, 8)


def template(frame_id: str, child_frame_id: str) -> bytearray:
    """A serialized Odometry: these frames, zero stamp/pose/twist, orientation w = 1."""
    body, off = write_header(0, frame_id)
    chunk, off = write_string(child_frame_id, off)
    body += chunk
    body += b"\0" * (align(off, 8) - off) + b"\0" * FIXED_SIZE
    buf = bytearray(CDR_LE_HEADER + body)
    struct.pack_into("<d", buf, HEADER_SIZE + align(off, 8) + ORIENTATION + 24, 1.0)
    return buf


class OdometryEncoder:
    """Serialized Odometry of one robot: frames fixed, stamp / pose / twist patched per call."""

    def __init__(self, frame_id: str, child_frame_id: str) -> None:
        self.buffer = template(frame_id, child_frame_id)
        self.block = HEADER_SIZE + block_offset(frame_id, child_frame_id)  # absolute

    def encode(self, stamp_ns: int, x: float, y: float, qz: float, qw: float, v: float,
               w: float) -> bytes:
        buf, p = self.buffer, self.block
        struct.pack_into("<iI", buf, HEADER_SIZE, *split_stamp(stamp_ns))
        struct.pack_into("<2d", buf, p + POSITION, x, y)
        struct.pack_into("<2d", buf, p + ORIENTATION + 16, qz, qw)
        struct.pack_into("<d", buf, p + LINEAR, v)
        struct.pack_into("<d", buf, p + ANGULAR + 16, w)
        return bytes(buf)


def encode_batch(stamps_ns: ArrayLike, x: ArrayLike, y: ArrayLike, yaw: ArrayLike,
                 v: ArrayLike, w: ArrayLike, frame_id: str, child_frame_id: str
                 ) -> list[bytes]:
    """One Odometry per sample (same bytes as :class:`OdometryEncoder`), filled with numpy."""
    rows = template_rows(template(frame_id, child_frame_id), len(np.asarray(stamps_ns)))
    p = HEADER_SIZE + block_offset(frame_id, child_frame_id)
    put_stamps(rows, stamps_ns)
    _, _, qz, qw = yaw_to_quaternion(np.asarray(yaw, dtype=float))
    put_f64(rows, p + POSITION, x)
    put_f64(rows, p + POSITION + 8, y)
    put_f64(rows, p + ORIENTATION + 16, qz)
    put_f64(rows, p + ORIENTATION + 24, qw)
    put_f64(rows, p + LINEAR, v)
    put_f64(rows, p + ANGULAR + 16, w)
    return [row.tobytes() for row in rows]


def decode(data: Bytes, frame: str | None = None) -> OdometryValues:
    """Checked values of one serialized Odometry (raises :class:`BadMessage`)."""
    try:
        order = byte_order(data, "odometry")
        stamp, frame_id, off = read_header(data, order)
        _, off = read_string(data, align(off, 4), order)
        p = HEADER_SIZE + align(off, 8)
        px, py, pz, qx, qy, qz, qw = struct.unpack_from(order + "7d", data, p + POSITION)
        twist = struct.unpack_from(order + "6d", data, p + LINEAR)
    except (CdrError, struct.error, UnicodeDecodeError) as exc:
        raise BadMessage(f"odometry: malformed ({exc})") from None
    check_finite((px, py, pz), "odometry position", MAX_COORDINATE)
    check_quaternion((qx, qy, qz, qw), "odometry orientation")
    check_finite(twist, "odometry twist", MAX_SPEED)
    if frame is not None:
        check_frame(frame_id, frame, "odometry")
    # numpy's arctan2, as the core's observe(): math.atan2 differs in the last bit for ~7 %
    # of headings, which is enough for a lockstep run to drift from the headless one
    yaw = float(quaternion_to_yaw(qx, qy, qz, qw))
    return OdometryValues(stamp, frame_id, px, py, yaw, twist[0], twist[5])


def _decode_rows(buf: U8, s: I64, n_: I64, rows: Mask, order: str, heads: U8
                 ) -> OdometryBatch:
    """The Odometry among ``rows`` (all in byte ``order``): :func:`decode_batch`'s step."""
    stamp, end1, ok = batch_header(buf, s, n_, rows, order, heads)
    end2, ok = batch_string_end(buf, s, n_, end1, ok, order)
    block = (end2 + 7) & ~7
    ok &= block + FIXED_SIZE <= n_ - HEADER_SIZE
    at = s + HEADER_SIZE + block
    pose = take(buf, at + POSITION, ok, 56, order + "f8")
    twist = take(buf, at + LINEAR, ok, 48, order + "f8")
    return OdometryBatch(stamp, pose.astype(np.float64, copy=False),
                         twist.astype(np.float64, copy=False), ok)


def decode_batch(buf: U8, starts: ArrayLike, lengths: ArrayLike) -> OdometryBatch:
    """Decode the Odometry messages at ``starts`` (each ``lengths`` bytes, from the
    encapsulation header) in ``buf``; CDR_LE and CDR_BE rows, anything else ``ok`` False.

    Four gathers per batch: the first 16 bytes (encapsulation, stamp, frame_id length),
    child_frame_id's length, the pose and the twist."""
    return decode_batches(buf, starts, lengths, OdometryBatch.zeros, _decode_rows)
