"""``geometry_msgs/PoseArray`` (``/robot_poses``), ``PoseStamped`` (goals) and
``rosgraph_msgs/Clock`` as CDR.

PoseArray body: header, uint32 count, then (8-aligned when non-empty) count x 7 float64
(position xyz, orientation xyzw): every robot in scenario order, one message per simulator
step. PoseStamped body: header, then, 8-aligned, 7 float64. Clock body: int32 sec, uint32
nanosec.
"""

from __future__ import annotations

import struct

import numpy as np
from numpy.typing import NDArray

from apf_multi.core.frames import quaternion_to_yaw, yaw_to_quaternion
from apf_multi.wire.cdr import (
    CDR_LE_HEADER,
    HEADER_SIZE,
    Bytes,
    CdrError,
    align,
    byte_order,
    read_header,
    split_stamp,
    write_header,
)
from apf_multi.wire.checks import (
    MAX_COORDINATE,
    MAX_QUATERNION,
    BadMessage,
    check_finite,
    check_frame,
)


def encode_pose_array(pose: NDArray[np.float64], stamp_ns: int, frame: str) -> bytes:
    """Little-endian CDR PoseArray of ``pose`` (N, 3: x, y, yaw)."""
    n = len(pose)
    head, off = write_header(stamp_ns, frame)
    pad = align(off, 4) - off
    head += b"\0" * pad + struct.pack("<I", n)
    off += pad + 4
    if n:
        head += b"\0" * (align(off, 8) - off)
    body = np.zeros((n, 7))
    body[:, 0] = pose[:, 0]
    body[:, 1] = pose[:, 1]
    _, _, body[:, 5], body[:, 6] = yaw_to_quaternion(pose[:, 2])
    return CDR_LE_HEADER + head + body.astype("<f8").tobytes()


def decode_pose_array(data: Bytes) -> tuple[int, str, NDArray[np.float64]]:
    """``(stamp_ns, frame_id, pose (N, 3))`` of a serialized PoseArray, checked."""
    try:
        order = byte_order(data, "robot poses")
        stamp, frame, off = read_header(data, order)
        off = align(off, 4)
        (n,) = struct.unpack_from(order + "I", data, HEADER_SIZE + off)
        off = align(off + 4, 8)
        if n and HEADER_SIZE + off + 56 * n > len(data):
            raise CdrError(f"{n} poses do not fit in {len(data)} bytes")
        body = (np.frombuffer(data, dtype=order + "f8", count=7 * n,
                              offset=HEADER_SIZE + off).reshape(n, 7).astype(float)
                if n else np.zeros((0, 7)))
    except (CdrError, struct.error, ValueError, UnicodeDecodeError) as exc:
        raise BadMessage(f"robot poses: malformed ({exc})") from None
    check_finite(body[:, :3], "robot poses position", MAX_COORDINATE)
    check_finite(body[:, 3:], "robot poses orientation", MAX_QUATERNION)
    pose = np.empty((n, 3))
    pose[:, 0] = body[:, 0]
    pose[:, 1] = body[:, 1]
    pose[:, 2] = quaternion_to_yaw(body[:, 3], body[:, 4], body[:, 5], body[:, 6])
    return stamp, frame, pose


def encode_pose_stamped(stamp_ns: int, x: float, y: float, yaw: float = 0.0,
                        frame: str = "odom") -> bytes:
    """Little-endian CDR PoseStamped (a goal on ``/NAME/goal_pose``)."""
    head, off = write_header(stamp_ns, frame)
    head += b"\0" * (align(off, 8) - off)
    _, _, qz, qw = yaw_to_quaternion(yaw)
    return CDR_LE_HEADER + head + struct.pack("<7d", x, y, 0.0, 0.0, 0.0, float(qz), float(qw))


def decode_pose_stamped(data: Bytes, frame: str | None = None
                        ) -> tuple[int, str, float, float, float]:
    """``(stamp_ns, frame_id, x, y, yaw)`` of a serialized PoseStamped, checked."""
    return _decode_pose(data, frame, "goal")


def decode_pose_with_covariance(data: Bytes, frame: str | None = None
                                ) -> tuple[int, str, float, float, float]:
    """``(stamp_ns, frame_id, x, y, yaw)`` of a serialized PoseWithCovarianceStamped (a
    localization pose, as AMCL's ``amcl_pose``), checked; its covariance is not read."""
    return _decode_pose(data, frame, "localization pose")


def _decode_pose(data: Bytes, frame: str | None, what: str
                 ) -> tuple[int, str, float, float, float]:
    """A header, then a Pose (8-aligned): the start of PoseStamped and of
    PoseWithCovarianceStamped alike."""
    try:
        order = byte_order(data, what)
        stamp, frame_id, off = read_header(data, order)
        px, py, pz, qx, qy, qz, qw = struct.unpack_from(order + "7d", data,
                                                        HEADER_SIZE + align(off, 8))
    except (CdrError, struct.error, UnicodeDecodeError) as exc:
        raise BadMessage(f"{what}: malformed ({exc})") from None
    if frame is not None:
        check_frame(frame_id, frame, what)
    check_finite((px, py, pz), f"{what} position", MAX_COORDINATE)
    check_finite((qx, qy, qz, qw), f"{what} orientation", MAX_QUATERNION)
    return stamp, frame_id, px, py, float(quaternion_to_yaw(qx, qy, qz, qw))


def encode_clock(stamp_ns: int) -> bytes:
    return CDR_LE_HEADER + struct.pack("<iI", *split_stamp(stamp_ns))


def encode_clock_batch(stamps_ns: NDArray[np.int64]) -> list[bytes]:
    return [encode_clock(int(s)) for s in np.asarray(stamps_ns, dtype=np.int64)]


def decode_clock(data: Bytes) -> int:
    try:
        order = byte_order(data, "clock")
        sec, nanosec = struct.unpack_from(order + "iI", data, HEADER_SIZE)
    except (CdrError, struct.error) as exc:
        raise BadMessage(f"clock: malformed ({exc})") from None
    return int(sec) * 1_000_000_000 + int(nanosec)
