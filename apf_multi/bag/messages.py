"""CDR bytes of this package's ROS messages, built from plain numbers without rclpy.

Used by the headless bag (:mod:`apf_multi.bag.headless`) and by tests that publish or
check recorded bytes. Every message is serialized by ``rosbags``' Jazzy typestore
(``serialize_cdr``), so the bytes are what an rclpy publisher sends. The ``*_batch``
functions serialize one template with rosbags, locate the numeric fields in it, and write
whole arrays of values into copies of it with numpy (a run's odometry is tens of thousands
of messages); the tests check they equal the one-at-a-time serialization.

Conventions (see the shared ROS graph conventions): odometry ``header.frame_id`` "odom",
``child_frame_id`` "NAME/base_link", heading as a z-rotation quaternion, ``twist.twist``
= actual (v, w); obstacles as one MarkerArray (circle: CYLINDER in ns "circles", scale
2r x 2r x 1; polygon: closed LINE_STRIP in ns "polygons", scale.x 0.2; id = index in the
scenario's obstacle list; frame "odom"); supervisor status as a DiagnosticArray with one
DiagnosticStatus whose values are the keys master, enabled, boosting, boosts, done, stuck,
reached (as :mod:`apf_multi.nodes.supervisor` publishes them).
"""

from __future__ import annotations

import json
import struct
from collections.abc import Callable, Mapping, Sequence
from functools import cache
from typing import Any

import numpy as np

from apf_multi.core.frames import yaw_to_quaternion

ODOMETRY = "nav_msgs/msg/Odometry"
TWIST = "geometry_msgs/msg/Twist"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
CLOCK = "rosgraph_msgs/msg/Clock"
LASER_SCAN = "sensor_msgs/msg/LaserScan"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
STRING = "std_msgs/msg/String"
STATUS_TYPE = DIAGNOSTIC_ARRAY
STATUS_NAME = "apf_multi: supervisor"  # as the supervisor node names its DiagnosticStatus
STATUS_KEYS = ("master", "enabled", "boosting", "boosts", "done", "stuck", "reached")

_NS = 1_000_000_000


@cache
def typestore():
    """rosbags' ROS 2 Jazzy typestore (message classes, serializer, definitions)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _base_default(name: str) -> Any:
    if name == "string":
        return ""
    if name == "bool":
        return False
    if name.startswith("float"):
        return 0.0
    return 0


_NUMPY = {"bool": np.bool_, "byte": np.uint8, "char": np.uint8, "int8": np.int8,
          "uint8": np.uint8, "int16": np.int16, "uint16": np.uint16, "int32": np.int32,
          "uint32": np.uint32, "int64": np.int64, "uint64": np.uint64, "float32": np.float32,
          "float64": np.float64}


def _default(desc: tuple) -> Any:
    kind, spec = desc
    kind = int(kind)
    if kind == 1:  # BASE
        return _base_default(spec[0])
    if kind == 2:  # NAME
        return make(spec)
    sub, size = spec
    base = sub[1][0] if int(sub[0]) == 1 else None
    if kind == 3:  # fixed-size ARRAY
        if base in _NUMPY:
            return np.zeros(size, dtype=_NUMPY[base])
        return [_default(sub) for _ in range(size)]
    # SEQUENCE
    if base in _NUMPY:
        return np.zeros(0, dtype=_NUMPY[base])
    return []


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
    """The rosbags message object in CDR ``data`` (for tests and checks)."""
    return typestore().deserialize_cdr(data, msgtype)


# ---------------------------------------------------------------------------------------
# building blocks


def time_msg(stamp_ns: int) -> Any:
    stamp_ns = int(stamp_ns)
    return make("builtin_interfaces/msg/Time", sec=stamp_ns // _NS, nanosec=stamp_ns % _NS)


def header(stamp_ns: int, frame_id: str) -> Any:
    return make("std_msgs/msg/Header", stamp=time_msg(stamp_ns), frame_id=frame_id)


def _vector3(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Any:
    return make("geometry_msgs/msg/Vector3", x=float(x), y=float(y), z=float(z))


def _pose(x: float, y: float, yaw: float) -> Any:
    qx, qy, qz, qw = (float(c) for c in yaw_to_quaternion(float(yaw)))
    return make("geometry_msgs/msg/Pose",
                position=make("geometry_msgs/msg/Point", x=float(x), y=float(y), z=0.0),
                orientation=make("geometry_msgs/msg/Quaternion", x=qx, y=qy, z=qz, w=qw))


def _twist(v: float, w: float) -> Any:
    return make(TWIST, linear=_vector3(v), angular=_vector3(0.0, 0.0, w))


# ---------------------------------------------------------------------------------------
# one message at a time


def odometry(stamp_ns: int, x: float, y: float, yaw: float, v: float, w: float,
             frame_id: str = "odom", child_frame_id: str = "base_link") -> bytes:
    """nav_msgs/Odometry: pose (x, y, yaw) and the base's actual (v, w)."""
    msg = make(ODOMETRY, header=header(stamp_ns, frame_id), child_frame_id=child_frame_id,
               pose=make("geometry_msgs/msg/PoseWithCovariance", pose=_pose(x, y, yaw)),
               twist=make("geometry_msgs/msg/TwistWithCovariance", twist=_twist(v, w)))
    return serialize(msg, ODOMETRY)


def twist(v: float, w: float) -> bytes:
    """geometry_msgs/Twist with linear.x = v, angular.z = w."""
    return serialize(_twist(v, w), TWIST)


def twist_stamped(stamp_ns: int, v: float, w: float, frame_id: str = "") -> bytes:
    return serialize(make(TWIST_STAMPED, header=header(stamp_ns, frame_id), twist=_twist(v, w)),
                     TWIST_STAMPED)


def pose_stamped(stamp_ns: int, x: float, y: float, yaw: float = 0.0,
                 frame_id: str = "odom") -> bytes:
    """geometry_msgs/PoseStamped (a goal: ``/NAME/goal_pose``)."""
    return serialize(make(POSE_STAMPED, header=header(stamp_ns, frame_id), pose=_pose(x, y, yaw)),
                     POSE_STAMPED)


def clock(stamp_ns: int) -> bytes:
    return serialize(make(CLOCK, clock=time_msg(stamp_ns)), CLOCK)


def obstacle_markers(obstacle_specs: Sequence[Mapping[str, Any]], stamp_ns: int = 0,
                     frame_id: str = "odom") -> bytes:
    """visualization_msgs/MarkerArray of a scenario's ``obstacle_specs`` (see module doc)."""
    markers = []
    hdr = header(stamp_ns, frame_id)
    color = make("std_msgs/msg/ColorRGBA", r=0.5, g=0.5, b=0.5, a=1.0)
    identity = make("geometry_msgs/msg/Quaternion", w=1.0)
    for index, spec in enumerate(obstacle_specs):
        if "circle" in spec:
            (cx, cy), r = spec["circle"]["center"], float(spec["circle"]["radius"])
            markers.append(make(
                "visualization_msgs/msg/Marker", header=hdr, ns="circles", id=index, type=3,
                action=0, pose=make("geometry_msgs/msg/Pose",
                                    position=make("geometry_msgs/msg/Point", x=float(cx),
                                                  y=float(cy)), orientation=identity),
                scale=_vector3(2 * r, 2 * r, 1.0), color=color))
        elif "polygon" in spec:
            verts = [*spec["polygon"], spec["polygon"][0]]
            markers.append(make(
                "visualization_msgs/msg/Marker", header=hdr, ns="polygons", id=index, type=4,
                action=0, pose=make("geometry_msgs/msg/Pose", orientation=identity),
                scale=_vector3(0.2), color=color,
                points=[make("geometry_msgs/msg/Point", x=float(px), y=float(py))
                        for px, py in verts]))
        else:
            raise ValueError(f"obstacle {index}: neither circle nor polygon: {spec!r}")
    return serialize(make(MARKER_ARRAY, markers=markers), MARKER_ARRAY)


def _flag(value: bool) -> str:
    return "true" if value else "false"


def status_values(*, master: str, boosting: bool, boosts: int, done: bool,
                  stuck: Sequence[str] = (), reached: Sequence[str] = (),
                  enabled: bool = True) -> dict[str, str]:
    """The supervisor status key/values (strings, as DiagnosticStatus carries them), in the
    supervisor node's order: master, enabled, boosting, boosts, done, stuck, reached."""
    return {"master": master, "enabled": _flag(enabled), "boosting": _flag(boosting),
            "boosts": str(int(boosts)), "done": _flag(done), "stuck": ",".join(stuck),
            "reached": ",".join(reached)}


def supervisor_status(stamp_ns: int, values: Mapping[str, str]) -> bytes:
    """diagnostic_msgs/DiagnosticArray with one status named like the supervisor node's
    (level WARN while a robot is stuck, else OK; message boosting / done / watching)."""
    stuck = values.get("stuck", "")
    message = ("boosting" if values.get("boosting") == "true"
               else "done" if values.get("done") == "true" else "watching")
    status = make("diagnostic_msgs/msg/DiagnosticStatus", level=1 if stuck else 0,
                  name=STATUS_NAME, message=message + (f"; stuck: {stuck}" if stuck else ""),
                  hardware_id=values.get("master", ""),
                  values=[make("diagnostic_msgs/msg/KeyValue", key=k, value=str(v))
                          for k, v in values.items()])
    return serialize(make(DIAGNOSTIC_ARRAY, header=header(stamp_ns, ""), status=[status]),
                     DIAGNOSTIC_ARRAY)


def supervisor_status_string(values: Mapping[str, str]) -> bytes:
    """The std_msgs/String (JSON) form of the status, for graphs without diagnostic_msgs."""
    return serialize(make(STRING, data=json.dumps(dict(values), sort_keys=True)), STRING)


# ---------------------------------------------------------------------------------------
# whole arrays at once: a rosbags-serialized template with numpy-written fields


class _Template:
    """A serialized message and the byte offsets of its numeric fields."""

    def __init__(self, build: Callable[[dict[str, float]], bytes],
                 fields: Mapping[str, str]) -> None:
        self.fields = dict(fields)  # name -> struct format ('d', 'i', 'I')
        sentinels = {name: _sentinel(i, fmt) for i, (name, fmt) in enumerate(fields.items())}
        data = build(sentinels)
        self.offsets: dict[str, int] = {}
        for name, fmt in self.fields.items():
            packed = struct.pack("<" + fmt, sentinels[name])
            at = data.find(packed)
            if at < 0 or data.find(packed, at + 1) >= 0:
                raise RuntimeError(f"cannot locate field {name} in the template")
            self.offsets[name] = at
        self.template = np.frombuffer(build({name: 0 for name in fields}), dtype=np.uint8)

    def fill(self, count: int, values: Mapping[str, np.ndarray]) -> list[bytes]:
        out = np.tile(self.template, (count, 1))
        for name, fmt in self.fields.items():
            dtype = {"d": "<f8", "i": "<i4", "I": "<u4"}[fmt]
            column = np.broadcast_to(np.asarray(values[name]), (count,)).astype(dtype)
            off = self.offsets[name]
            out[:, off:off + column.itemsize] = column.view(np.uint8).reshape(count, -1)
        return [row.tobytes() for row in out]


def _sentinel(i: int, fmt: str) -> float | int:
    if fmt == "d":
        return 1.2345678901234567e-200 * (i + 3)
    return 0x1A2B3C00 + 17 * (i + 1) if fmt == "i" else 0x0A1B2C00 + 19 * (i + 1)


_ODOM_FIELDS = {"sec": "i", "nanosec": "I", "x": "d", "y": "d", "qz": "d", "qw": "d",
                "v": "d", "w": "d"}


def _odom_builder(frame_id: str, child_frame_id: str) -> Callable[[dict], bytes]:
    def build(f: dict) -> bytes:
        hdr = make("std_msgs/msg/Header", stamp=make(
            "builtin_interfaces/msg/Time", sec=int(f["sec"]), nanosec=int(f["nanosec"])),
            frame_id=frame_id)
        pose = make("geometry_msgs/msg/Pose",
                    position=make("geometry_msgs/msg/Point", x=float(f["x"]), y=float(f["y"])),
                    orientation=make("geometry_msgs/msg/Quaternion", z=float(f["qz"]),
                                     w=float(f["qw"])))
        msg = make(ODOMETRY, header=hdr, child_frame_id=child_frame_id,
                   pose=make("geometry_msgs/msg/PoseWithCovariance", pose=pose),
                   twist=make("geometry_msgs/msg/TwistWithCovariance",
                              twist=_twist(f["v"], f["w"])))
        return serialize(msg, ODOMETRY)
    return build


@cache
def _odom_template(frame_id: str, child_frame_id: str) -> _Template:
    return _Template(_odom_builder(frame_id, child_frame_id), _ODOM_FIELDS)


@cache
def _twist_template() -> _Template:
    return _Template(lambda f: serialize(_twist(f["v"], f["w"]), TWIST), {"v": "d", "w": "d"})


@cache
def _twist_stamped_template(frame_id: str) -> _Template:
    def build(f: dict) -> bytes:
        hdr = make("std_msgs/msg/Header", stamp=make(
            "builtin_interfaces/msg/Time", sec=int(f["sec"]), nanosec=int(f["nanosec"])),
            frame_id=frame_id)
        return serialize(make(TWIST_STAMPED, header=hdr, twist=_twist(f["v"], f["w"])),
                         TWIST_STAMPED)
    return _Template(build, {"sec": "i", "nanosec": "I", "v": "d", "w": "d"})


@cache
def _clock_template() -> _Template:
    return _Template(lambda f: serialize(make(CLOCK, clock=make(
        "builtin_interfaces/msg/Time", sec=int(f["sec"]), nanosec=int(f["nanosec"]))), CLOCK),
        {"sec": "i", "nanosec": "I"})


def _split_stamps(stamps_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    return stamps // _NS, stamps % _NS


def odometry_batch(stamps_ns: np.ndarray, x: np.ndarray, y: np.ndarray, yaw: np.ndarray,
                   v: np.ndarray, w: np.ndarray, frame_id: str = "odom",
                   child_frame_id: str = "base_link") -> list[bytes]:
    """Odometry for every sample of one robot (same bytes as :func:`odometry`)."""
    sec, nsec = _split_stamps(stamps_ns)
    _, _, qz, qw = yaw_to_quaternion(np.asarray(yaw, dtype=float))
    return _odom_template(frame_id, child_frame_id).fill(
        len(sec), {"sec": sec, "nanosec": nsec, "x": x, "y": y, "qz": qz, "qw": qw,
                   "v": v, "w": w})


def twist_batch(v: np.ndarray, w: np.ndarray) -> list[bytes]:
    v = np.asarray(v, dtype=float)
    return _twist_template().fill(len(v), {"v": v, "w": w})


def twist_stamped_batch(stamps_ns: np.ndarray, v: np.ndarray, w: np.ndarray,
                        frame_id: str = "") -> list[bytes]:
    sec, nsec = _split_stamps(stamps_ns)
    return _twist_stamped_template(frame_id).fill(
        len(sec), {"sec": sec, "nanosec": nsec, "v": v, "w": w})


def clock_batch(stamps_ns: np.ndarray) -> list[bytes]:
    sec, nsec = _split_stamps(stamps_ns)
    return _clock_template().fill(len(sec), {"sec": sec, "nanosec": nsec})
