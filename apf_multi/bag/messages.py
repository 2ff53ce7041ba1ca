"""CDR bytes of this package's messages for bags, from plain numbers, without rclpy.

The fixed-layout messages come from the wire layer (:mod:`apf_multi.wire`: one layout per
message, numpy batches for a run's tens of thousands of samples); the one message whose
layout is too irregular to write by hand, the ``/obstacles`` MarkerArray, is serialized by
``rosbags``' Jazzy typestore from the wire layer's marker convention. :func:`typestore` is
the package's one rosbags typestore (the bag writer's message definitions use it too).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import cache
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apf_multi.wire import markers as wire_markers
from apf_multi.wire import odometry as wire_odometry
from apf_multi.wire import poses as wire_poses
from apf_multi.wire import status as wire_status
from apf_multi.wire import twist as wire_twist
from apf_multi.wire.names import (
    CLOCK,
    DIAGNOSTIC_ARRAY,
    LASER_SCAN,
    MARKER_ARRAY,
    ODOMETRY,
    POSE_STAMPED,
    STATUS_KEYS,
    STATUS_NAME,
    TWIST,
    TWIST_STAMPED,
)

__all__ = [
    "CLOCK", "DIAGNOSTIC_ARRAY", "LASER_SCAN", "MARKER_ARRAY", "ODOMETRY", "POSE_STAMPED",
    "STATUS_KEYS", "STATUS_NAME", "TWIST", "TWIST_STAMPED", "clock", "clock_batch",
    "deserialize", "make", "obstacle_markers", "odometry", "odometry_batch", "pose_stamped",
    "serialize", "status_values", "supervisor_status", "twist", "twist_batch",
    "twist_stamped", "twist_stamped_batch", "typestore",
]

status_values = wire_status.status_values


@cache
def typestore() -> Any:
    """rosbags' ROS 2 Jazzy typestore (message classes, serializer, definitions)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


_NUMPY = {"bool": np.bool_, "byte": np.uint8, "char": np.uint8, "int8": np.int8,
          "uint8": np.uint8, "int16": np.int16, "uint16": np.uint16, "int32": np.int32,
          "uint32": np.uint32, "int64": np.int64, "uint64": np.uint64, "float32": np.float32,
          "float64": np.float64}


def _default(desc: tuple[Any, Any]) -> Any:
    kind, spec = desc
    kind = int(kind)
    if kind == 1:  # BASE
        base = spec[0]
        return "" if base == "string" else False if base == "bool" else (
            0.0 if base.startswith("float") else 0)
    if kind == 2:  # NAME
        return make(spec)
    sub, size = spec
    base = sub[1][0] if int(sub[0]) == 1 else None
    if kind == 3:  # fixed-size ARRAY
        if base in _NUMPY:
            return np.zeros(size, dtype=_NUMPY[base])
        return [_default(sub) for _ in range(size)]
    return np.zeros(0, dtype=_NUMPY[base]) if base in _NUMPY else []  # SEQUENCE


def make(msgtype: str, **fields: Any) -> Any:
    """A rosbags message object of ``msgtype``: given fields, zeros/empties elsewhere."""
    store = typestore()
    _, field_defs = store.fielddefs[msgtype]
    values = {name: fields.pop(name) if name in fields else _default(desc)
              for name, desc in field_defs}
    if fields:
        raise TypeError(f"{msgtype} has no field(s) {', '.join(sorted(fields))}")
    return store.types[msgtype](**values)


def serialize(message: Any, msgtype: str) -> bytes:
    return bytes(typestore().serialize_cdr(message, msgtype))


def deserialize(data: bytes | memoryview, msgtype: str) -> Any:
    """The rosbags message object in CDR ``data``."""
    return typestore().deserialize_cdr(data, msgtype)


# ---------------------------------------------------------------------------------------
# one message at a time


def odometry(stamp_ns: int, x: float, y: float, yaw: float, v: float, w: float,
             frame_id: str = "odom", child_frame_id: str = "base_link") -> bytes:
    """nav_msgs/Odometry: pose (x, y, yaw) and the base's actual (v, w)."""
    return odometry_batch(np.array([stamp_ns]), [x], [y], [yaw], [v], [w], frame_id,
                          child_frame_id)[0]


def twist(v: float, w: float) -> bytes:
    """geometry_msgs/Twist with linear.x = v, angular.z = w."""
    return wire_twist.CommandEncoder(False).encode(v, w)


def twist_stamped(stamp_ns: int, v: float, w: float, frame_id: str = "") -> bytes:
    return wire_twist.CommandEncoder(True, frame_id).encode(v, w, stamp_ns)


def pose_stamped(stamp_ns: int, x: float, y: float, yaw: float = 0.0,
                 frame_id: str = "odom") -> bytes:
    """geometry_msgs/PoseStamped (a goal: ``/NAME/goal_pose``)."""
    return wire_poses.encode_pose_stamped(stamp_ns, x, y, yaw, frame_id)


def clock(stamp_ns: int) -> bytes:
    return wire_poses.encode_clock(stamp_ns)


def supervisor_status(stamp_ns: int, values: Mapping[str, str]) -> bytes:
    """diagnostic_msgs/DiagnosticArray of the supervisor's status (see the wire layer)."""
    return wire_status.encode_status(stamp_ns, values)


def obstacle_markers(obstacle_specs: Sequence[Mapping[str, Any]], stamp_ns: int = 0,
                     frame_id: str = "odom") -> bytes:
    """visualization_msgs/MarkerArray of a scenario's ``obstacle_specs``
    (:func:`apf_multi.wire.markers.obstacle_markers`)."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    hdr = make("std_msgs/msg/Header", stamp=make("builtin_interfaces/msg/Time", sec=sec,
                                                 nanosec=nanosec), frame_id=frame_id)
    markers = []
    for f in wire_markers.obstacle_markers(obstacle_specs):
        markers.append(make(
            "visualization_msgs/msg/Marker", header=hdr, ns=f.ns, id=f.id, type=f.type,
            action=f.action, frame_locked=f.frame_locked,
            pose=make("geometry_msgs/msg/Pose",
                      position=make("geometry_msgs/msg/Point", x=f.position[0],
                                    y=f.position[1]),
                      orientation=make("geometry_msgs/msg/Quaternion", w=1.0)),
            scale=make("geometry_msgs/msg/Vector3", x=f.scale[0], y=f.scale[1], z=f.scale[2]),
            color=make("std_msgs/msg/ColorRGBA", r=f.color[0], g=f.color[1], b=f.color[2],
                       a=f.color[3]),
            points=[make("geometry_msgs/msg/Point", x=x, y=y) for x, y in f.points]))
    return serialize(make(MARKER_ARRAY, markers=markers), MARKER_ARRAY)


# ---------------------------------------------------------------------------------------
# whole arrays at once (the wire layer's numpy paths)


def odometry_batch(stamps_ns: ArrayLike, x: ArrayLike, y: ArrayLike, yaw: ArrayLike,
                   v: ArrayLike, w: ArrayLike, frame_id: str = "odom",
                   child_frame_id: str = "base_link") -> list[bytes]:
    """Odometry for every sample of one robot."""
    return wire_odometry.encode_batch(stamps_ns, x, y, yaw, v, w, frame_id, child_frame_id)


def twist_batch(v: ArrayLike, w: ArrayLike) -> list[bytes]:
    return wire_twist.encode_batch(v, w)


def twist_stamped_batch(stamps_ns: ArrayLike, v: ArrayLike, w: ArrayLike,
                        frame_id: str = "") -> list[bytes]:
    return wire_twist.encode_batch(v, w, stamps_ns, frame_id)


def clock_batch(stamps_ns: NDArray[np.int64]) -> list[bytes]:
    return wire_poses.encode_clock_batch(stamps_ns)
