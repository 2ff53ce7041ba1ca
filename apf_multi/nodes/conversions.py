"""ROS messages <-> core arrays, in one place, with the checks every input gets.

Everything a node receives goes through a function here that either returns plain floats /
numpy arrays or raises :class:`BadMessage` naming what is wrong (NaN, infinity, a value
beyond :data:`MAX_COORDINATE` / :data:`MAX_SPEED`, a wrong frame, an empty obstacle list).
Nodes log that reason (throttled) and drop the message, so bad input never reaches a robot.

Conventions (shared with the recorder and bag analysis):

* ``/NAME/odom`` nav_msgs/Odometry: frame ``odom``, child ``NAME/base_link``, heading as a
  quaternion from :func:`apf_multi.core.frames.yaw_to_quaternion`, twist = actual (v, w).
* ``/obstacles`` visualization_msgs/MarkerArray: a circle is a CYLINDER in ns ``circles``
  (position = centre, scale.x = scale.y = 2 r, scale.z = 1); a polygon is a LINE_STRIP in
  ns ``polygons`` whose points are the vertices with the first repeated at the end
  (scale.x = 0.2); marker id = index of the obstacle in the scenario's ``obstacle_specs``.
  A world without obstacles is one DELETEALL marker: an array with no markers at all is
  ambiguous (a broken publisher looks the same) and is rejected.
* ``/robot_poses`` geometry_msgs/PoseArray: every robot in scenario order, one message per
  simulator step, stamped with the step's sim time. The simulator writes it, and planners
  read it, as raw CDR with numpy (:func:`pose_array_cdr`, :func:`pose_array_from_cdr`): a
  50-pose array decodes in microseconds instead of building 150 Python message objects.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np

from apf_multi.core.frames import quaternion_to_yaw, yaw_to_quaternion
from apf_multi.core.geometry import Obstacles

MAX_COORDINATE = 1e6
"""Positions (m) beyond this magnitude are treated as corrupt input."""
MAX_SPEED = 1e3
"""Linear / angular speeds (m/s, rad/s) beyond this magnitude are treated as corrupt input."""
MAX_OBSTACLES = 4096
"""Most markers an obstacle MarkerArray may hold (more: refused, the last ones are kept)."""

CIRCLES_NS = "circles"
POLYGONS_NS = "polygons"
POLYGON_LINE_WIDTH = 0.2
CYLINDER_HEIGHT = 1.0


class BadMessage(ValueError):
    """An incoming message that must not be used; ``str(exc)`` says why."""


# ---------------------------------------------------------------------------------------
# time


def stamp_to_ns(stamp) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def set_stamp(stamp, ns: int) -> None:
    """Write integer nanoseconds into a builtin_interfaces/Time in place."""
    stamp.sec, stamp.nanosec = divmod(int(ns), 1_000_000_000)


def stamp_from_ns(ns: int):
    from builtin_interfaces.msg import Time

    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


# ---------------------------------------------------------------------------------------
# checks


def check_finite(values, what: str, limit: float) -> None:
    """Raise :class:`BadMessage` unless every value is finite and within ``limit``."""
    # a few message fields: no numpy overhead (the comparison is False for NaN)
    if isinstance(values, tuple) and all(-limit <= v <= limit for v in values):
        return
    arr = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise BadMessage(f"{what}: not finite ({arr.ravel().tolist()[:8]})")
    if np.any(np.abs(arr) > limit):
        raise BadMessage(f"{what}: beyond {limit:g} ({arr.ravel().tolist()[:8]})")


def check_frame(frame_id: str, expected: str, what: str) -> None:
    if frame_id != expected:
        raise BadMessage(f"{what}: frame {frame_id!r}, expected {expected!r}")


# ---------------------------------------------------------------------------------------
# odometry


def make_odometry(name: str, frame: str):
    """An Odometry message for robot ``name`` with its frames and covariances set once;
    :func:`fill_odometry` updates the changing fields each step."""
    from nav_msgs.msg import Odometry

    msg = Odometry()
    msg.header.frame_id = frame
    msg.child_frame_id = f"{name}/base_link"
    msg.pose.pose.orientation.w = 1.0
    return msg


def fill_odometry(msg, stamp_ns: int, x: float, y: float, qz: float, qw: float, v: float,
                  w: float) -> None:
    """Write one sample into a reused Odometry; ``qz, qw`` from
    :func:`apf_multi.core.frames.yaw_to_quaternion` (vectorized over robots by the caller)."""
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    pose = msg.pose.pose
    pose.position.x = x
    pose.position.y = y
    pose.orientation.z = qz
    pose.orientation.w = qw
    twist = msg.twist.twist
    twist.linear.x = v
    twist.angular.z = w


@dataclass(frozen=True)
class OdometryValues:
    stamp_ns: int
    frame_id: str
    x: float
    y: float
    yaw: float
    v: float
    w: float


def odometry_values(msg, frame: str | None = None) -> OdometryValues:
    """Checked pose, heading and velocities of an Odometry message."""
    p = msg.pose.pose.position
    q = msg.pose.pose.orientation
    t = msg.twist.twist
    check_finite((p.x, p.y, p.z), "odometry position", MAX_COORDINATE)
    check_finite((q.x, q.y, q.z, q.w), "odometry orientation", 2.0)
    if q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w < 1e-12:
        raise BadMessage("odometry orientation: zero quaternion")
    check_finite((t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z),
                 "odometry twist", MAX_SPEED)
    if frame is not None:
        check_frame(msg.header.frame_id, frame, "odometry")
    return OdometryValues(stamp_to_ns(msg.header.stamp), msg.header.frame_id, float(p.x),
                          float(p.y), float(quaternion_to_yaw(q.x, q.y, q.z, q.w)),
                          float(t.linear.x), float(t.angular.z))


# ---------------------------------------------------------------------------------------
# velocity commands


def twist_type(stamped: bool):
    """geometry_msgs/TwistStamped if ``stamped`` else geometry_msgs/Twist."""
    from geometry_msgs.msg import Twist, TwistStamped

    return TwistStamped if stamped else Twist


def make_command(stamped: bool, frame: str = ""):
    msg = twist_type(stamped)()
    if stamped:
        msg.header.frame_id = frame
    return msg


def fill_command(msg, v: float, w: float, stamp_ns: int | None = None) -> None:
    """Write (v, w) (and the stamp of a TwistStamped) into a reused command message."""
    twist = msg.twist if hasattr(msg, "twist") else msg
    twist.linear.x = float(v)
    twist.angular.z = float(w)
    if stamp_ns is not None and hasattr(msg, "header"):
        set_stamp(msg.header.stamp, stamp_ns)


def command_values(msg) -> tuple[float, float, int | None]:
    """Checked ``(v, w, stamp_ns)`` of a Twist (stamp None) or TwistStamped."""
    twist = msg.twist if hasattr(msg, "twist") else msg
    check_finite((twist.linear.x, twist.linear.y, twist.linear.z, twist.angular.x,
                  twist.angular.y, twist.angular.z), "velocity command", MAX_SPEED)
    stamp = stamp_to_ns(msg.header.stamp) if hasattr(msg, "header") else None
    return float(twist.linear.x), float(twist.angular.z), stamp


# ---------------------------------------------------------------------------------------
# goals


def goal_values(msg, frame: str) -> tuple[float, float]:
    """Checked goal position of a geometry_msgs/PoseStamped in ``frame``."""
    check_frame(msg.header.frame_id, frame, "goal")
    p = msg.pose.position
    q = msg.pose.orientation
    check_finite((p.x, p.y, p.z), "goal position", MAX_COORDINATE)
    check_finite((q.x, q.y, q.z, q.w), "goal orientation", 2.0)
    return float(p.x), float(p.y)


def make_goal(x: float, y: float, frame: str, stamp_ns: int = 0):
    from geometry_msgs.msg import PoseStamped

    msg = PoseStamped()
    msg.header.frame_id = frame
    set_stamp(msg.header.stamp, stamp_ns)
    msg.pose.position.x = float(x)
    msg.pose.position.y = float(y)
    msg.pose.orientation.w = 1.0
    return msg


# ---------------------------------------------------------------------------------------
# obstacles


def obstacles_to_markers(obstacles: Obstacles, specs: tuple[dict, ...] | list[dict] | None,
                         frame: str, stamp_ns: int = 0):
    """The MarkerArray of the obstacles (ids in ``specs`` order; without specs, circles
    first, then polygons). No obstacles -> one DELETEALL marker."""
    from visualization_msgs.msg import Marker, MarkerArray

    kinds = (["circle" if "circle" in s else "polygon" for s in specs] if specs
             else ["circle"] * obstacles.n_circles + ["polygon"] * obstacles.n_polygons)
    if kinds.count("circle") != obstacles.n_circles or len(kinds) != obstacles.count:
        raise ValueError("obstacle specs do not match the obstacles")
    polygons = obstacles.polygons()
    out = MarkerArray()
    if not kinds:
        clear = Marker()
        clear.header.frame_id = frame
        set_stamp(clear.header.stamp, stamp_ns)
        clear.action = Marker.DELETEALL
        out.markers.append(clear)
        return out
    n_circle = n_poly = 0
    for idx, kind in enumerate(kinds):
        m = Marker()
        m.header.frame_id = frame
        set_stamp(m.header.stamp, stamp_ns)
        m.id = idx
        m.action = Marker.ADD
        m.pose.orientation.w = 1.0
        m.color.a = 1.0
        m.frame_locked = True
        if kind == "circle":
            c = obstacles.circle_centers[n_circle]
            r = float(obstacles.circle_radii[n_circle])
            n_circle += 1
            m.ns, m.type = CIRCLES_NS, Marker.CYLINDER
            m.pose.position.x, m.pose.position.y = float(c[0]), float(c[1])
            m.scale.x = m.scale.y = 2.0 * r
            m.scale.z = CYLINDER_HEIGHT
            m.color.r = m.color.g = m.color.b = 0.5
        else:
            from geometry_msgs.msg import Point

            verts = polygons[n_poly]
            n_poly += 1
            m.ns, m.type = POLYGONS_NS, Marker.LINE_STRIP
            m.points = [Point(x=float(x), y=float(y)) for x, y in
                        np.vstack([verts, verts[:1]])]
            m.scale.x = POLYGON_LINE_WIDTH
            m.color.r, m.color.g, m.color.b = 0.8, 0.3, 0.1
        out.markers.append(m)
    return out


def markers_to_specs(msg, frame: str | None = None) -> list[dict]:
    """Checked obstacles of a MarkerArray as scenario-style specs, in marker id order:
    ``{"circle": {"center": [x, y], "radius": r}}`` or ``{"polygon": [[x, y], ...]}``."""
    from visualization_msgs.msg import Marker

    if not msg.markers:
        raise BadMessage("obstacles: empty marker list (send one DELETEALL marker for none)")
    if len(msg.markers) > MAX_OBSTACLES:
        raise BadMessage(f"obstacles: {len(msg.markers)} markers, more than {MAX_OBSTACLES} "
                         "(every planner step would slow to a crawl)")
    found: dict[int, dict] = {}
    for m in msg.markers:
        if m.action == Marker.DELETEALL:
            found.clear()
            continue
        if m.action != Marker.ADD:
            continue
        where = f"obstacles: marker {m.ns}/{m.id}"
        if frame is not None:
            check_frame(m.header.frame_id, frame, where)
        if m.ns == CIRCLES_NS and m.type == Marker.CYLINDER:
            check_finite((m.pose.position.x, m.pose.position.y, m.scale.x, m.scale.y), where,
                         MAX_COORDINATE)
            if m.scale.x <= 0 or abs(m.scale.x - m.scale.y) > 1e-9 * max(1.0, m.scale.x):
                raise BadMessage(f"{where}: scale.x = scale.y > 0 required, got "
                                 f"{m.scale.x}, {m.scale.y}")
            found[m.id] = {"circle": {"center": [m.pose.position.x, m.pose.position.y],
                                      "radius": m.scale.x / 2.0}}
        elif m.ns == POLYGONS_NS and m.type == Marker.LINE_STRIP:
            pts = np.array([(p.x, p.y) for p in m.points], dtype=float).reshape(-1, 2)
            check_finite(pts, where, MAX_COORDINATE)
            if len(pts) > 1 and np.array_equal(pts[0], pts[-1]):
                pts = pts[:-1]
            if len(pts) < 3 or not _is_convex(pts):
                raise BadMessage(f"{where}: needs at least 3 vertices of a convex polygon")
            found[m.id] = {"polygon": pts.tolist()}
        else:
            raise BadMessage(f"{where}: unknown ns/type (expected {CIRCLES_NS}/CYLINDER or "
                             f"{POLYGONS_NS}/LINE_STRIP)")
    return [found[k] for k in sorted(found)]


def specs_to_obstacles(specs: list[dict]) -> Obstacles:
    """Core obstacles of specs, in the scenario's order (circles first, then polygons)."""
    circles = [(tuple(s["circle"]["center"]), s["circle"]["radius"]) for s in specs
               if "circle" in s]
    polygons = [np.array(s["polygon"], dtype=float) for s in specs if "polygon" in s]
    return Obstacles.build(circles, polygons)


def markers_to_obstacles(msg, frame: str | None = None) -> Obstacles:
    """Checked core obstacles of a MarkerArray (raises :class:`BadMessage`)."""
    return specs_to_obstacles(markers_to_specs(msg, frame))


def _is_convex(pts: np.ndarray) -> bool:
    edges = np.roll(pts, -1, axis=0) - pts
    cross = edges[:, 0] * np.roll(edges[:, 1], -1) - edges[:, 1] * np.roll(edges[:, 0], -1)
    nonzero = cross[np.abs(cross) > 1e-12]
    return len(nonzero) >= 3 and bool(np.all(nonzero > 0) or np.all(nonzero < 0))


# ---------------------------------------------------------------------------------------
# laser scans (sensor_msgs/LaserScan)

MAX_SCAN_BEAMS = 100_000
"""A scan with more beams than this is treated as corrupt."""


@dataclass(frozen=True)
class ScanValues:
    """A checked LaserScan: beam angles relative to the sensor heading and raw ranges
    (+-inf / NaN kept: "no return" per REP 117, dropped by the selection)."""

    stamp_ns: int
    frame_id: str
    angles: np.ndarray  # (B,) rad
    ranges: np.ndarray  # (B,) m, float64
    range_min: float
    range_max: float


def make_scan(frame: str, angle_min: float, angle_increment: float, n_beams: int,
              range_min: float, range_max: float, scan_time: float = 0.0):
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


def fill_scan(msg, stamp_ns: int, ranges: np.ndarray) -> None:
    """Write one scan's stamp and ranges (float32) into a reused LaserScan."""
    import array

    set_stamp(msg.header.stamp, stamp_ns)
    msg.ranges = array.array("f", np.asarray(ranges, dtype=np.float32).tobytes())


def scan_values(msg, frame: str | None = None) -> ScanValues:
    """Checked fields of a LaserScan (raises :class:`BadMessage`): finite angles with a
    non-zero increment, ``0 <= range_min < range_max`` finite, as many ranges as the angles
    say (+-1 for rounding), intensities empty or as many."""
    check_finite((msg.angle_min, msg.angle_max, msg.angle_increment), "scan angles", 1e3)
    check_finite((msg.range_min, msg.range_max), "scan range limits", MAX_COORDINATE)
    check_finite((msg.time_increment, msg.scan_time), "scan times", 1e6)
    if frame is not None:
        check_frame(msg.header.frame_id, frame, "scan")
    inc = float(msg.angle_increment)
    if abs(inc) < 1e-9:
        raise BadMessage(f"scan: angle_increment {inc} is zero")
    if not 0.0 <= msg.range_min < msg.range_max:
        raise BadMessage(f"scan: need 0 <= range_min < range_max, got {msg.range_min}, "
                         f"{msg.range_max}")
    n = len(msg.ranges)
    if not 0 < n <= MAX_SCAN_BEAMS:
        raise BadMessage(f"scan: {n} ranges (1..{MAX_SCAN_BEAMS} expected)")
    expected = (msg.angle_max - msg.angle_min) / inc + 1.0
    if abs(expected - n) > 1.0 + 1e-6:
        raise BadMessage(f"scan: {n} ranges but angle_min/max/increment give {expected:.2f}")
    if len(msg.intensities) not in (0, n):
        raise BadMessage(f"scan: {len(msg.intensities)} intensities for {n} ranges")
    ranges = np.asarray(msg.ranges, dtype=float)
    return ScanValues(stamp_to_ns(msg.header.stamp), msg.header.frame_id,
                      float(msg.angle_min) + inc * np.arange(n), ranges,
                      float(msg.range_min), float(msg.range_max))


def scan_to_obstacles(scan: ScanValues, pose, point_radius: float, *,
                      use_range: float = math.inf, neighbours=None, neighbour_radii=None,
                      **select) -> Obstacles:
    """The scan's kept returns as circles of ``point_radius`` in the odom frame, the sensor
    at ``pose`` (x, y, yaw: the robot's odometry; no mounting offset). Returns beyond
    ``use_range`` (where they cannot push) and on the discs of known ``neighbours`` (N, 2)
    of ``neighbour_radii`` are dropped; ``select`` goes to
    :func:`apf_multi.core.scan.scan_obstacle_points` (mode, merge_distance, max_points...)."""
    from apf_multi.core.scan import scan_obstacle_points

    pts = scan_obstacle_points(pose, scan.angles, scan.ranges, range_min=scan.range_min,
                               range_max=min(scan.range_max, use_range),
                               exclude_centers=neighbours, exclude_radii=neighbour_radii,
                               **select)
    return Obstacles(circle_centers=pts, circle_radii=np.full(len(pts), float(point_radius)))


# ---------------------------------------------------------------------------------------
# robot poses (PoseArray as raw CDR)

_CDR_LE = b"\x00\x01\x00\x00"


def _align(offset: int, n: int) -> int:
    return (offset + n - 1) // n * n


def pose_array_cdr(pose: np.ndarray, stamp_ns: int, frame: str) -> bytes:
    """Serialized geometry_msgs/PoseArray (little-endian CDR) of ``pose`` (N, 3)."""
    n = len(pose)
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    name = frame.encode() + b"\0"
    head = struct.pack("<iII", sec, nanosec, len(name)) + name
    off = _align(len(head), 4)
    head += b"\0" * (off - len(head)) + struct.pack("<I", n)
    if n:
        off = _align(len(head), 8)
        head += b"\0" * (off - len(head))
    body = np.zeros((n, 7))
    body[:, 0] = pose[:, 0]
    body[:, 1] = pose[:, 1]
    _, _, body[:, 5], body[:, 6] = yaw_to_quaternion(pose[:, 2])
    return _CDR_LE + head + body.astype("<f8").tobytes()


def pose_array_from_cdr(data: bytes) -> tuple[int, str, np.ndarray]:
    """``(stamp_ns, frame_id, pose (N, 3))`` of a serialized PoseArray, checked."""
    try:
        if data[:4] != _CDR_LE:
            raise BadMessage("robot poses: not little-endian CDR")
        sec, nanosec, length = struct.unpack_from("<iII", data, 4)
        frame = data[16:16 + length - 1].decode()
        off = _align(12 + length, 4)
        (n,) = struct.unpack_from("<I", data, 4 + off)
        off = _align(off + 4, 8)
        body = (np.frombuffer(data, dtype="<f8", count=7 * n, offset=4 + off).reshape(n, 7)
                if n else np.zeros((0, 7)))
    except (struct.error, ValueError, UnicodeDecodeError) as exc:
        if isinstance(exc, BadMessage):
            raise
        raise BadMessage(f"robot poses: malformed ({exc})") from None
    check_finite(body[:, :3], "robot poses position", MAX_COORDINATE)
    check_finite(body[:, 3:], "robot poses orientation", 2.0)
    pose = np.empty((n, 3))
    pose[:, 0] = body[:, 0]
    pose[:, 1] = body[:, 1]
    pose[:, 2] = quaternion_to_yaw(body[:, 3], body[:, 4], body[:, 5], body[:, 6])
    return sec * 1_000_000_000 + nanosec, frame, pose


def pose_array_values(msg) -> tuple[int, str, np.ndarray]:
    """Same as :func:`pose_array_from_cdr` for a deserialized PoseArray."""
    body = np.array([(p.position.x, p.position.y, p.position.z, p.orientation.x,
                      p.orientation.y, p.orientation.z, p.orientation.w) for p in msg.poses],
                    dtype=float).reshape(-1, 7)
    check_finite(body[:, :3], "robot poses position", MAX_COORDINATE)
    check_finite(body[:, 3:], "robot poses orientation", 2.0)
    pose = np.column_stack([body[:, 0], body[:, 1],
                            quaternion_to_yaw(body[:, 3], body[:, 4], body[:, 5], body[:, 6])])
    return stamp_to_ns(msg.header.stamp), msg.header.frame_id, pose


# ---------------------------------------------------------------------------------------
# supervisor status


def status_type():
    """diagnostic_msgs/DiagnosticArray where installed, else std_msgs/String (JSON)."""
    try:
        from diagnostic_msgs.msg import DiagnosticArray
        return DiagnosticArray
    except ImportError:
        from std_msgs.msg import String
        return String


def status_values(msg) -> dict[str, str]:
    """The key/values of a ``/supervisor/status`` message (either type)."""
    if hasattr(msg, "data"):
        import json

        try:
            values = json.loads(msg.data)
        except ValueError as exc:
            raise BadMessage(f"status: not JSON ({exc})") from None
        if not isinstance(values, dict):
            raise BadMessage("status: not a JSON object")
        return {str(k): str(v) for k, v in values.items()}
    return {kv.key: kv.value for st in msg.status for kv in st.values}


# ---------------------------------------------------------------------------------------
# odometry and commands as raw CDR (the hot paths: N messages per simulator step)
#
# rclpy turns every received message into Python objects (an Odometry is 12 of them) and
# every published one back; at 50 robots x 20 Hz that is most of the process's time. The
# simulator, planners and supervisor therefore publish bytes built here and subscribe with
# ``raw=True``, decoding only the fields they use. The layouts are plain little-endian CDR
# (what rmw_fastrtps_cpp sends), checked against rclpy's serializer in the tests.


def _string_end(data, offset: int) -> int:
    """Offset just past a CDR string whose length field starts at ``offset`` (body-relative)."""
    (length,) = struct.unpack_from("<I", data, 4 + offset)
    return offset + 4 + length


class OdometryEncoder:
    """Serialized nav_msgs/Odometry of one robot: frames fixed, the rest patched per step."""

    def __init__(self, name: str, frame: str) -> None:
        from rclpy.serialization import serialize_message

        self.buffer = bytearray(serialize_message(make_odometry(name, frame)))
        o = _align(_string_end(self.buffer, 8), 4)
        self.pose = _align(_string_end(self.buffer, o), 8) + 4  # absolute offsets
        self.twist = self.pose + 56 + 288

    def encode(self, stamp_ns: int, x: float, y: float, qz: float, qw: float, v: float,
               w: float) -> bytes:
        buf = self.buffer
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        struct.pack_into("<iI", buf, 4, sec, nanosec)
        struct.pack_into("<2d", buf, self.pose, x, y)
        struct.pack_into("<2d", buf, self.pose + 40, qz, qw)
        struct.pack_into("<d", buf, self.twist, v)
        struct.pack_into("<d", buf, self.twist + 40, w)
        return bytes(buf)


def odometry_from_cdr(data: bytes, frame: str | None = None) -> OdometryValues:
    """Checked values of a serialized Odometry (same checks as :func:`odometry_values`)."""
    try:
        if data[:4] != _CDR_LE:
            raise BadMessage("odometry: not little-endian CDR")
        sec, nanosec, length = struct.unpack_from("<iII", data, 4)
        frame_id = bytes(data[16:16 + length - 1]).decode()
        o = _align(_string_end(data, 8), 4)
        p = _align(_string_end(data, o), 8) + 4
        px, py, pz, qx, qy, qz, qw = struct.unpack_from("<7d", data, p)
        twist = struct.unpack_from("<6d", data, p + 56 + 288)
    except (struct.error, UnicodeDecodeError) as exc:
        raise BadMessage(f"odometry: malformed ({exc})") from None
    check_finite((px, py, pz), "odometry position", MAX_COORDINATE)
    check_finite((qx, qy, qz, qw), "odometry orientation", 2.0)
    if qx * qx + qy * qy + qz * qz + qw * qw < 1e-12:
        raise BadMessage("odometry orientation: zero quaternion")
    check_finite(twist, "odometry twist", MAX_SPEED)
    if frame is not None:
        check_frame(frame_id, frame, "odometry")
    # numpy's arctan2, as the core's observe(): math.atan2 differs in the last bit for ~7 %
    # of headings, which is enough for a lockstep run to drift from the headless one
    yaw = float(quaternion_to_yaw(qx, qy, qz, qw))
    return OdometryValues(sec * 1_000_000_000 + nanosec, frame_id, px, py, yaw, twist[0],
                          twist[5])


class CommandEncoder:
    """Serialized Twist / TwistStamped (frame fixed), stamp and (v, w) patched per message."""

    def __init__(self, stamped: bool, frame: str = "") -> None:
        from rclpy.serialization import serialize_message

        self.stamped = stamped
        self.buffer = bytearray(serialize_message(make_command(stamped, frame)))
        self.twist = (_align(_string_end(self.buffer, 8), 8) if stamped else 0) + 4

    def encode(self, v: float, w: float, stamp_ns: int = 0) -> bytes:
        buf = self.buffer
        if self.stamped:
            struct.pack_into("<iI", buf, 4, *divmod(int(stamp_ns), 1_000_000_000))
        struct.pack_into("<d", buf, self.twist, v)
        struct.pack_into("<d", buf, self.twist + 40, w)
        return bytes(buf)


def command_from_cdr(data: bytes, stamped: bool) -> tuple[float, float, int | None]:
    """Checked ``(v, w, stamp_ns)`` of a serialized Twist (stamp None) or TwistStamped."""
    try:
        if data[:4] != _CDR_LE:
            raise BadMessage("velocity command: not little-endian CDR")
        stamp = None
        offset = 4
        if stamped:
            sec, nanosec = struct.unpack_from("<iI", data, 4)
            stamp = sec * 1_000_000_000 + nanosec
            offset = _align(_string_end(data, 8), 8) + 4
        values = struct.unpack_from("<6d", data, offset)
    except struct.error as exc:
        raise BadMessage(f"velocity command: malformed ({exc})") from None
    check_finite(values, "velocity command", MAX_SPEED)
    return values[0], values[5], stamp


def set_command_cdr(data: bytes, stamped: bool, v: float) -> bytes:
    """``data`` (a serialized command) with its linear x replaced by ``v``."""
    buf = bytearray(data)
    offset = _align(_string_end(buf, 8), 8) + 4 if stamped else 4
    struct.pack_into("<d", buf, offset, v)
    return bytes(buf)
