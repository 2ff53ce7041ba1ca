"""Bags for the analysis tests, written WITHOUT this package's recorder or writer.

* :func:`write_mcap_ros2` - a bare ``.mcap`` made with ``mcap-ros2-support``'s writer
  (messages as dicts, encoded by its dynamic CDR encoder), the scenario in an MCAP metadata
  record named ``apf_multi``;
* :func:`write_rosbags` - a rosbag2 folder written by ``rosbags.rosbag2.Writer`` (sqlite3 or
  MCAP storage), messages serialized with the rosbags typestore, the scenario in
  ``custom_data``.

Both publish what the ROS graph conventions say, from a headless run's trace: per sample k
``/NAME/odom`` (stamp = k * step), and for every sample but the last ``/NAME/cmd_vel``
(after the supervisor) and the master's ``/MASTER/cmd_vel_nav`` (before it); ``/clock`` per
sample; ``/obstacles`` once.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from apf_multi.core.frames import yaw_to_quaternion
from apf_multi.core.runner import RunResult

# Two robots head-on past a circle, with fixed gains; the scenarios below differ only in
# name, duration, supervisor and robot2's lane (y).
HEAD_ON = """\
name: {name}
# explicit gains: these runs were designed with fixed gains, not the scale-free
# defaults a scenario without gains gets (apf_multi.core.scale)
gains: {{k_att: 1.0, eta_obstacle: 100.0, rho0_obstacle: 5.0, eta_robot: 100.0, rho0_robot: 5.0}}
control: {{k_v: 0.5, k_w: 2.0, goal_tolerance: 0.5}}
step: 0.05
duration: {duration}
supervisor: {{enabled: {supervisor}, v_min: 0.3, d_min: 2.0}}
stuck: {{speed_fraction: 0.05, window: 1.0}}
robots:
  - {{name: robot1, start: [0, 0, 0], goal: [10, 0], master: true}}
  - {{name: robot2, start: [10, {lane}, 3.14], goal: [0, {lane}]}}
obstacles:
  - circle: {{center: [5, 3], radius: 1.0}}
"""

# Both robots reach their goals (time_to_goal set), the supervisor boosts the master.
TINY_SCENARIO = HEAD_ON.format(name="tiny", duration="25.0", supervisor="true", lane="0.5")

# Head-on without the supervisor: both robots stall (stuck intervals, a local minimum).
DEADLOCK_SCENARIO = HEAD_ON.format(name="deadlock", duration="12.0", supervisor="false",
                                   lane="0")


def stamp(t: float) -> tuple[int, int]:
    ns = int(round(t * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000


def obstacle_dict(specs) -> dict[str, Any]:
    """The /obstacles MarkerArray of the convention (apf_multi.wire.markers) as a dict."""
    from apf_multi.wire.markers import obstacle_markers

    markers = []
    for f in obstacle_markers(specs):
        markers.append({
            "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": "odom"},
            "ns": f.ns, "id": f.id, "type": f.type, "action": f.action,
            "pose": {"position": {"x": f.position[0], "y": f.position[1], "z": 0.0},
                     "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
            "scale": {"x": f.scale[0], "y": f.scale[1], "z": f.scale[2]},
            "color": {"r": f.color[0], "g": f.color[1], "b": f.color[2], "a": f.color[3]},
            "frame_locked": f.frame_locked,
            "points": [{"x": x, "y": y, "z": 0.0} for x, y in f.points]})
    return {"markers": markers}


def run_messages(result: RunResult, stamp_offsets: dict[str, float] | None = None,
                 stamped_cmd: bool = False, goal_poses: dict[str, tuple[float, float]] | None
                 = None, only: set[str] | None = None, obstacles: Any = True,
                 jitter: dict[str, float] | None = None, zero_stamps: set[str] | None = None,
                 drop: set[str] | None = None, seed: int = 0
                 ) -> list[tuple[str, str, int, dict[str, Any]]]:
    """(topic, type, log time ns, message as nested dict) in publication order.

    ``stamp_offsets`` shifts one robot's odometry stamps (unaligned clocks); ``jitter``
    adds uniform 0..J s to each of a robot's stamps (seeded); ``zero_stamps`` robots get
    header stamps of 0 (an unstamped driver); ``goal_poses`` adds one PoseStamped goal per
    robot; ``obstacles``: True = the scenario's obstacles as /obstacles, False = no
    /obstacles topic, or a list of specs to publish instead; ``drop``: topics left out;
    ``only`` keeps just these topics.
    """
    tr, sc = result.trace, result.scenario
    offsets = stamp_offsets or {}
    rng = np.random.default_rng(seed)
    jitters = {name: rng.uniform(0.0, j, len(tr.t)) for name, j in (jitter or {}).items()}
    zeros = zero_stamps or set()
    master = sc.master_index
    out: list[tuple[str, str, int, dict[str, Any]]] = []
    if obstacles is not False:
        specs = sc.obstacle_specs if obstacles is True else obstacles
        out.append(("/obstacles", "visualization_msgs/msg/MarkerArray", 0,
                    obstacle_dict(specs)))
    cmd_type = "geometry_msgs/msg/TwistStamped" if stamped_cmd else "geometry_msgs/msg/Twist"
    for k, t in enumerate(tr.t):
        log = int(round(t * 1e9))
        sec, nsec = stamp(t)
        out.append(("/clock", "rosgraph_msgs/msg/Clock", log,
                    {"clock": {"sec": sec, "nanosec": nsec}}))
        for i, name in enumerate(tr.names):
            x, y, yaw = tr.pose[k, i]
            qx, qy, qz, qw = (float(c) for c in yaw_to_quaternion(yaw))
            s2, n2 = stamp(t + offsets.get(name, 0.0)
                           + (jitters[name][k] if name in jitters else 0.0))
            if name in zeros:
                s2, n2 = 0, 0
            out.append((f"/{name}/odom", "nav_msgs/msg/Odometry", log, {
                "header": {"stamp": {"sec": s2, "nanosec": n2}, "frame_id": "odom"},
                "child_frame_id": f"{name}/base_link",
                "pose": {"pose": {"position": {"x": float(x), "y": float(y), "z": 0.0},
                                  "orientation": {"x": qx, "y": qy, "z": qz, "w": qw}},
                         "covariance": [0.0] * 36},
                "twist": {"twist": {"linear": {"x": float(tr.v[k, i]), "y": 0.0, "z": 0.0},
                                    "angular": {"x": 0.0, "y": 0.0, "z": float(tr.w[k, i])}},
                          "covariance": [0.0] * 36},
            }))
        if k == len(tr.t) - 1:
            break
        for i, name in enumerate(tr.names):
            twist = {"linear": {"x": float(tr.v_cmd[k, i]), "y": 0.0, "z": 0.0},
                     "angular": {"x": 0.0, "y": 0.0, "z": float(tr.w_cmd[k, i])}}
            nav = {"linear": {"x": float(tr.v_nav[k, i]), "y": 0.0, "z": 0.0},
                   "angular": twist["angular"]}
            if stamped_cmd:
                header = {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": ""}
                twist, nav = {"header": header, "twist": twist}, {"header": header, "twist": nav}
            if i == master:
                out.append((f"/{name}/cmd_vel_nav", cmd_type, log, nav))
            out.append((f"/{name}/cmd_vel", cmd_type, log, twist))
    for name, (gx, gy) in (goal_poses or {}).items():
        out.append((f"/{name}/goal_pose", "geometry_msgs/msg/PoseStamped", 1, {
            "header": {"stamp": {"sec": 0, "nanosec": 1}, "frame_id": "odom"},
            "pose": {"position": {"x": gx, "y": gy, "z": 0.0},
                     "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}))
    out.sort(key=lambda m: m[2])  # stable: keeps publication order within a time
    return [m for m in out if (only is None or m[0] in only) and m[0] not in (drop or ())]


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def run_metadata(result: RunResult) -> dict[str, str]:
    """The run's scenario and supervisor flag under the keys the package reads (spelled out
    here, not taken from its writer)."""
    return {"apf_multi.scenario": result.scenario.text,
            "apf_multi.supervisor": "true" if result.supervisor else "false"}


def write_mcap_ros2(path: Path, result: RunResult, metadata: dict[str, str] | None = None,
                    **kw: Any) -> Path:
    """A bare .mcap written with ``mcap_ros2.writer.Writer``."""
    from mcap_ros2.writer import Writer

    store = _typestore()
    schemas: dict[str, Any] = {}
    meta = run_metadata(result) if metadata is None else metadata
    with path.open("wb") as fh:
        writer = Writer(fh)
        for topic, msgtype, log, msg in run_messages(result, **kw):
            if msgtype not in schemas:
                schemas[msgtype] = writer.register_msgdef(
                    msgtype, store.generate_msgdef(msgtype, ros_version=2)[0])
            writer.write_message(topic, schemas[msgtype], msg, log_time=log, publish_time=log)
        if meta:
            writer.add_metadata("apf_multi", meta)
        writer.finish()
    return path


def _build(store: Any, msgtype: str, value: Any) -> Any:
    """A rosbags message object from a nested dict."""
    cls = store.types[msgtype]
    fields = store.fielddefs[msgtype][1]
    kwargs = {}
    for fname, desc in fields:
        v = value.get(fname) if isinstance(value, dict) else None
        kind = desc[0]
        if kind == 2:  # NAME: nested message
            sub = desc[1]
            kwargs[fname] = _build(store, sub, v or {})
        elif kind == 3:  # array
            kwargs[fname] = np.array(v if v is not None else [0.0] * desc[1][1], dtype=float)
        elif kind == 4:  # sequence
            kwargs[fname] = [_build(store, desc[1][0][1], e) for e in (v or [])] \
                if desc[1][0][0] == 2 else np.array(v or [], dtype=float)
        else:
            kwargs[fname] = v if v is not None else _zero(desc)
    return cls(**kwargs)


def _zero(desc: Any) -> Any:
    base = desc[1][0] if isinstance(desc[1], tuple) else desc[1]
    return "" if base == "string" else (False if base == "bool" else 0)


def write_rosbags(path: Path, result: RunResult, storage: str = "sqlite3",
                  custom: dict[str, str] | None = None, transform: Callable | None = None,
                  **kw: Any) -> Path:
    """A rosbag2 folder written with ``rosbags.rosbag2.Writer`` (``storage``: sqlite3/mcap)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = _typestore()
    plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
    custom_data = run_metadata(result) if custom is None else custom
    conns: dict[str, Any] = {}
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        for key, value in custom_data.items():
            writer.set_custom_data(key, value)
        for topic, msgtype, log, msg in run_messages(result, **kw):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            raw = bytes(store.serialize_cdr(_build(store, msgtype, msg), msgtype))
            if transform is not None:
                raw = transform(topic, raw)
            writer.write(conns[topic], log, raw)
    return path
