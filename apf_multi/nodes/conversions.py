"""rclpy messages <-> the wire layer (:mod:`apf_multi.wire`), with the checks every input gets.

The layouts, conventions and checks live in :mod:`apf_multi.wire` (ROS-free); this module is
the thin rclpy side: building rclpy message objects and reading them into the wire layer's
plain values. Everything a node receives goes through a function here (or the wire layer's
raw CDR decoders, re-exported below) that either returns plain floats / numpy arrays or
raises :class:`BadMessage` naming what is wrong; nodes log that reason (throttled) and drop
the message, so bad input never reaches a robot.

Raw CDR (the hot paths: N messages per simulator step): rclpy turns every received message
into Python objects (an Odometry is 12 of them) and every published one back; at 50 robots
x 20 Hz that is most of a process's time. The simulator, planners and supervisor therefore
publish bytes from the wire layer's encoders and subscribe with ``raw=True``.
"""

from __future__ import annotations

import array
import importlib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from apf_multi.core.frames import quaternion_to_yaw, yaw_to_quaternion
from apf_multi.core.geometry import Obstacles
from apf_multi.errors import UsageError
from apf_multi.wire import markers as wire_markers
from apf_multi.wire import odometry as wire_odometry
from apf_multi.wire import poses as wire_poses
from apf_multi.wire import twist as wire_twist
from apf_multi.wire.checks import (
    MAX_COORDINATE,
    MAX_QUATERNION,
    MAX_SPEED,
    BadMessage,
    check_finite,
    check_frame,
    check_quaternion,
)
from apf_multi.wire.markers import (
    CIRCLES_NS,
    MAX_OBSTACLES,
    POLYGONS_NS,
    specs_of,
    specs_to_obstacles,
)
from apf_multi.wire.names import base_frame
from apf_multi.wire.odometry import OdometryValues
from apf_multi.wire.scan import MAX_SCAN_BEAMS, ScanValues, scan_to_obstacles, scan_values

__all__ = [
    "CIRCLES_NS", "MAX_COORDINATE", "MAX_OBSTACLES", "MAX_SCAN_BEAMS", "MAX_SPEED",
    "POLYGONS_NS", "BadMessage", "CommandEncoder", "OdometryEncoder", "OdometryValues",
    "ScanValues", "check_finite", "check_frame", "command_from_cdr",
    "fill_odometry", "fill_scan", "goal_values", "make_command", "make_goal", "make_odometry",
    "make_pose_with_covariance", "make_scan", "markers_to_obstacles", "markers_to_specs",
    "message_class",
    "obstacles_to_markers", "odometry_from_cdr", "pose_array_cdr",
    "pose_array_from_cdr", "pose_with_covariance_values", "scan_to_obstacles", "scan_values",
    "set_command_cdr", "set_stamp", "specs_to_obstacles", "stamp_to_ns", "status_type",
    "status_values", "twist_type",
]

# the raw CDR paths, from the wire layer
odometry_from_cdr = wire_odometry.decode
command_from_cdr = wire_twist.decode
set_command_cdr = wire_twist.with_linear_x
pose_array_cdr = wire_poses.encode_pose_array
pose_array_from_cdr = wire_poses.decode_pose_array
CommandEncoder = wire_twist.CommandEncoder


class OdometryEncoder(wire_odometry.OdometryEncoder):
    """Serialized Odometry of robot ``name`` (child frame ``NAME/base_link``) in ``frame``."""

    def __init__(self, name: str, frame: str) -> None:
        super().__init__(frame, base_frame(name))


def message_class(msgtype: str) -> Any:
    """The rclpy message class of ``pkg/msg/Type`` (:class:`UsageError` if not installed)."""
    try:
        pkg, kind, name = msgtype.split("/")
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ValueError, ImportError, AttributeError):
        raise UsageError(f"message type {msgtype} is not installed (no Python package "
                         f"{msgtype.split('/')[0]})") from None


# ---------------------------------------------------------------------------------------
# time


def stamp_to_ns(stamp: Any) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def set_stamp(stamp: Any, ns: int) -> None:
    """Write integer nanoseconds into a builtin_interfaces/Time in place."""
    stamp.sec, stamp.nanosec = divmod(int(ns), 1_000_000_000)


# ---------------------------------------------------------------------------------------
# odometry


def make_odometry(name: str, frame: str) -> Any:
    """An rclpy Odometry for robot ``name`` with its frames set (the wire convention)."""
    from nav_msgs.msg import Odometry

    msg = Odometry()
    msg.header.frame_id = frame
    msg.child_frame_id = base_frame(name)
    msg.pose.pose.orientation.w = 1.0
    return msg


def fill_odometry(msg: Any, stamp_ns: int, x: float, y: float, qz: float, qw: float, v: float,
                  w: float) -> None:
    """Write one sample into a reused rclpy Odometry."""
    set_stamp(msg.header.stamp, stamp_ns)
    pose = msg.pose.pose
    pose.position.x, pose.position.y = x, y
    pose.orientation.z, pose.orientation.w = qz, qw
    msg.twist.twist.linear.x = v
    msg.twist.twist.angular.z = w


# ---------------------------------------------------------------------------------------
# velocity commands


def twist_type(stamped: bool) -> Any:
    """geometry_msgs/TwistStamped if ``stamped`` else geometry_msgs/Twist."""
    from geometry_msgs.msg import Twist, TwistStamped

    return TwistStamped if stamped else Twist


def make_command(stamped: bool, frame: str = "") -> Any:
    msg = twist_type(stamped)()
    if stamped:
        msg.header.frame_id = frame
    return msg


# ---------------------------------------------------------------------------------------
# goals


def goal_values(msg: Any, frame: str) -> tuple[float, float]:
    """Checked goal position of an rclpy PoseStamped in ``frame``."""
    check_frame(msg.header.frame_id, frame, "goal")
    p = msg.pose.position
    q = msg.pose.orientation
    check_finite((p.x, p.y, p.z), "goal position", MAX_COORDINATE)
    check_finite((q.x, q.y, q.z, q.w), "goal orientation", MAX_QUATERNION)
    return float(p.x), float(p.y)


def pose_with_covariance_values(msg: Any, frame: str) -> tuple[int, float, float, float]:
    """Checked ``(stamp_ns, x, y, yaw)`` of an rclpy PoseWithCovarianceStamped in ``frame``
    (a localization estimate such as AMCL's ``amcl_pose``; the covariance is not used)."""
    check_frame(msg.header.frame_id, frame, "pose")
    p = msg.pose.pose.position
    q = msg.pose.pose.orientation
    check_finite((p.x, p.y, p.z), "pose position", MAX_COORDINATE)
    quaternion = (float(q.x), float(q.y), float(q.z), float(q.w))
    check_quaternion(quaternion, "pose orientation")
    return (stamp_to_ns(msg.header.stamp), float(p.x), float(p.y),
            float(quaternion_to_yaw(*quaternion)))


def make_pose_with_covariance(x: float, y: float, yaw: float, frame: str,
                              stamp_ns: int = 0) -> Any:
    """An rclpy PoseWithCovarianceStamped (what AMCL publishes on ``amcl_pose``)."""
    from geometry_msgs.msg import PoseWithCovarianceStamped

    msg = PoseWithCovarianceStamped()
    msg.header.frame_id = frame
    set_stamp(msg.header.stamp, stamp_ns)
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(x), float(y)
    _, _, qz, qw = yaw_to_quaternion(yaw)
    msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = float(qz), float(qw)
    return msg


def make_goal(x: float, y: float, frame: str, stamp_ns: int = 0) -> Any:
    from geometry_msgs.msg import PoseStamped

    msg = PoseStamped()
    msg.header.frame_id = frame
    set_stamp(msg.header.stamp, stamp_ns)
    msg.pose.position.x = float(x)
    msg.pose.position.y = float(y)
    msg.pose.orientation.w = 1.0
    return msg


# ---------------------------------------------------------------------------------------
# obstacles (the convention: apf_multi.wire.markers)


def obstacles_to_markers(obstacles: Obstacles, specs: Sequence[Mapping[str, Any]] | None,
                         frame: str, stamp_ns: int = 0) -> Any:
    """The rclpy MarkerArray of the obstacles (ids in ``specs`` order; without specs,
    circles first, then polygons). No obstacles -> one DELETEALL marker."""
    from geometry_msgs.msg import Point
    from visualization_msgs.msg import Marker, MarkerArray

    specs = list(specs) if specs else specs_of(obstacles)
    kinds = ["circle" if "circle" in s else "polygon" for s in specs]
    if kinds.count("circle") != obstacles.n_circles or len(kinds) != obstacles.count:
        raise ValueError("obstacle specs do not match the obstacles")
    out = MarkerArray()
    for fields in wire_markers.obstacle_markers(specs):
        m = Marker()
        m.header.frame_id = frame
        set_stamp(m.header.stamp, stamp_ns)
        m.ns, m.id, m.type, m.action = fields.ns, fields.id, fields.type, fields.action
        m.frame_locked = fields.frame_locked
        m.pose.orientation.w = 1.0
        m.pose.position.x, m.pose.position.y = fields.position
        m.scale.x, m.scale.y, m.scale.z = fields.scale
        m.color.r, m.color.g, m.color.b, m.color.a = fields.color
        m.points = [Point(x=x, y=y) for x, y in fields.points]
        out.markers.append(m)
    return out


def markers_to_specs(msg: Any, frame: str | None = None) -> list[dict[str, Any]]:
    """Checked obstacles of a MarkerArray as scenario-style specs (see the wire layer)."""
    return wire_markers.specs_from_markers(msg.markers, frame)


def markers_to_obstacles(msg: Any, frame: str | None = None) -> Obstacles:
    """Checked core obstacles of a MarkerArray (raises :class:`BadMessage`)."""
    return specs_to_obstacles(markers_to_specs(msg, frame))


# ---------------------------------------------------------------------------------------
# laser scans (checks: apf_multi.wire.scan)


def make_scan(frame: str, angle_min: float, angle_increment: float, n_beams: int,
              range_min: float, range_max: float, scan_time: float = 0.0) -> Any:
    """A LaserScan with the fixed fields set (the simulator reuses it per robot)."""
    from sensor_msgs.msg import LaserScan

    msg = LaserScan()
    msg.header.frame_id = frame
    msg.angle_min = float(angle_min)
    msg.angle_increment = float(angle_increment)
    msg.angle_max = float(angle_min + angle_increment * (n_beams - 1))
    msg.range_min = float(range_min)
    msg.range_max = float(range_max)
    msg.scan_time = float(scan_time)
    return msg


def fill_scan(msg: Any, stamp_ns: int, ranges: np.ndarray) -> None:
    """Write one scan's stamp and ranges (float32) into a reused LaserScan."""
    set_stamp(msg.header.stamp, stamp_ns)
    msg.ranges = array.array("f", np.asarray(ranges, dtype=np.float32).tobytes())


# ---------------------------------------------------------------------------------------
# supervisor status (the keys: apf_multi.wire.names.STATUS_KEYS)


def status_type() -> Any:
    """diagnostic_msgs/DiagnosticArray (package.xml requires diagnostic_msgs)."""
    from diagnostic_msgs.msg import DiagnosticArray

    return DiagnosticArray


def status_values(msg: Any) -> dict[str, str]:
    """The key/values of an rclpy ``/supervisor/status`` DiagnosticArray."""
    return {kv.key: kv.value for st in msg.status for kv in st.values}
