"""Put a fleet's recorded odometry in the fleet frame, as its planners do.

A real fleet's odometry is in each robot's own frame (a diff_drive base starts at (0, 0, 0)
of ``NAME/odom``; Nav2 robots keep ``odom`` per robot), so a bag of it read as it is has
no shared frame: separations, clearances and goal distances would be wrong. A bag that
carries a fleet file (the recorder with ``fleet:=FILE``), or read with ``--scenario
FLEET_FILE``, is placed by the fleet's pose source, the planner's rule
(:class:`apf_multi.fleet.planner.PlannerLogic`):

* ``odom``: each robot's odometry composed with its ``odom_origin``;
* ``localization``: each localization pose (``topics.pose``, e.g. ``amcl_pose``, in the
  fleet frame) places the robot's odometry frame where the odometry of the pose's stamp
  (interpolated) meets it, and every later sample is placed by the latest such offset; the
  samples before the first pose are placed by the first (a note says so); a robot with no
  pose at all is placed by its ``odom_origin`` (a note);
* ``mocap``: each sample takes the latest ``topics.poses`` PoseArray at or before it (the
  first for samples before it).

Speeds stay the odometry's (body-frame twist).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from apf_multi.bag.decode import RawMessages
from apf_multi.bag.sources import Source
from apf_multi.core.trace import Trace
from apf_multi.errors import BagError
from apf_multi.fleet import se2
from apf_multi.wire.checks import BadMessage
from apf_multi.wire.names import POSE_ARRAY, POSE_WITH_COVARIANCE
from apf_multi.wire.poses import decode_pose_array, decode_pose_with_covariance

if TYPE_CHECKING:
    from apf_multi.core.types import FloatArray, IntArray
    from apf_multi.fleet.fleetfile import FleetConfig


def pose_topics(fleet: FleetConfig | None) -> list[str]:
    """The topics placing a fleet's odometry needs besides the odometry."""
    if fleet is None:
        return []
    if fleet.pose_source == "localization":
        return [r.pose_topic for r in fleet.robots]
    if fleet.pose_source == "mocap":
        return [fleet.poses_topic]
    return []


def unplaced_hint(source: Source) -> list[str]:
    """A note for a bag read without a fleet file that has localization poses: a fleet's
    bag, whose robots' odometry frames need not be one frame (then separations and goal
    distances are wrong until the fleet file places them)."""
    localized = sorted(t for t, info in source.topics.items()
                       if info.msgtype == POSE_WITH_COVARIANCE)
    if not localized:
        return []
    return [f"the bag has localization poses ({', '.join(localized)}) but no fleet file: "
            "the odometry is read as if every robot's were in one frame; if it is a "
            "fleet's, give the fleet file (--scenario FLEET_FILE) to place it"]


def place(trace: Trace, stamps: IntArray, fleet: FleetConfig, source: Source,
          raw: RawMessages, notes: list[str], by_receive_time: bool = False) -> str:
    """Put ``trace.pose`` (odometry, sampled at ``stamps`` ns) in the fleet frame, in place,
    by the fleet's pose source; returns where the poses came from (the JSON's sources).
    ``by_receive_time``: ``stamps`` are the bag's receive times (the odometry had no
    stamps), so the poses are timed by theirs too."""
    order = [fleet.robot(n) for n in trace.names]
    if fleet.pose_source == "mocap":
        _from_pose_arrays(trace, stamps, fleet, source, raw, notes, by_receive_time)
        return f"bag {fleet.poses_topic} (mocap, in {fleet.frame!r})"
    origins = np.array([r.odom_origin for r in order], dtype=float)  # (N, 3)
    if fleet.pose_source == "odom":
        trace.pose[:] = se2.compose(origins[None, :, :], trace.pose)
        return f"odometry placed by the fleet file's odom_origin (in {fleet.frame!r})"
    base = stamps[0] if len(stamps) else 0  # times interpolated in float: ns since it
    t = (stamps - base).astype(float)
    for i, wiring in enumerate(order):
        fix_stamps, fixes = _fixes(source, raw, wiring.pose_topic, fleet.frame, notes,
                                   by_receive_time)
        odom = trace.pose[:, i]
        if not len(fixes):
            notes.append(f"{wiring.name}: no localization pose on {wiring.pose_topic}: "
                         "placed by its odom_origin")
            trace.pose[:, i] = se2.compose(origins[i], odom)
            continue
        at = se2.interpolate(t, odom, (fix_stamps - base).astype(float))
        offsets = se2.compose(fixes, se2.inverse(at))  # odometry frame in the fleet's
        which = np.searchsorted(fix_stamps, stamps, side="right") - 1
        early = int(np.count_nonzero(which < 0))
        if early:
            notes.append(f"{wiring.name}: {early} odometry samples before its first "
                         f"localization pose: placed by that pose")
        trace.pose[:, i] = se2.compose(offsets[np.maximum(which, 0)], odom)
    topics = ", ".join(r.pose_topic for r in order)
    return f"odometry placed by the bag's localization poses ({topics}, in {fleet.frame!r})"


def _fixes(source: Source, raw: RawMessages, topic: str, frame: str, notes: list[str],
           by_receive_time: bool) -> tuple[IntArray, FloatArray]:
    """The stamps (ns, ``(K,)`` int64: exact, where float64 rounds wall-clock ns to 256) and
    the poses ``(K, 3)`` ``x, y, yaw`` of ``topic``'s poses in ``frame``, sorted by stamp
    (others are left out, said once)."""
    if source.topics.get(topic) is None or source.topics[topic].msgtype != POSE_WITH_COVARIANCE:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 3))
    stamps: list[int] = []
    rows: list[tuple[float, float, float]] = []
    other = 0
    for received, data in raw.get(topic, []):
        try:
            stamp, frame_id, x, y, yaw = decode_pose_with_covariance(data)
        except BadMessage as exc:
            raise BagError(f"{source.path}: a pose on {topic} cannot be decoded ({exc})"
                           ) from None
        if frame_id != frame:
            other += 1
            continue
        stamps.append(received if by_receive_time else stamp)
        rows.append((x, y, yaw))
    if other:
        notes.append(f"{other} poses on {topic} not in the fleet frame {frame!r}: left out")
    at = np.array(stamps, dtype=np.int64)
    order = np.argsort(at, kind="stable")
    return at[order], np.array(rows, dtype=float).reshape(-1, 3)[order]


def _from_pose_arrays(trace: Trace, stamps: IntArray, fleet: FleetConfig, source: Source,
                      raw: RawMessages, notes: list[str], by_receive_time: bool) -> None:
    topic = fleet.poses_topic
    if source.topics.get(topic) is None or source.topics[topic].msgtype != POSE_ARRAY:
        raise BagError(f"{source.path}: the fleet's poses come from {topic} (mocap), which "
                       "the bag does not have as a PoseArray")
    got: list[tuple[int, FloatArray]] = []
    for received, data in raw.get(topic, []):
        try:
            stamp, frame_id, pose = decode_pose_array(data)
        except BadMessage as exc:
            raise BagError(f"{source.path}: a PoseArray on {topic} cannot be decoded ({exc})"
                           ) from None
        if frame_id == fleet.frame and len(pose) == len(fleet.robots):
            got.append((received if by_receive_time else stamp, pose))
    if not got:
        raise BagError(f"{source.path}: no PoseArray on {topic} in {fleet.frame!r} with "
                       f"one pose per robot ({len(fleet.robots)})")
    got.sort(key=lambda item: item[0])
    at = np.array([s for s, _ in got], dtype=np.int64)
    poses = np.stack([p for _, p in got])  # (K, fleet robots, 3), in the fleet's order
    column = [fleet.names.index(name) for name in trace.names]
    which = np.searchsorted(at, stamps, side="right") - 1
    early = int(np.count_nonzero(which < 0))
    if early:
        notes.append(f"{early} samples before the first PoseArray on {topic}: placed by it")
    trace.pose[:] = poses[np.maximum(which, 0)][:, column]
