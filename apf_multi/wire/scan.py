"""``sensor_msgs/LaserScan``: the checks a scan gets and its returns as obstacles.

:func:`scan_values` reads any object with the message's attribute names (an rclpy message,
a rosbags one); ranges of +-inf / NaN are kept ("no return", REP 117) and dropped by the
selection in :func:`scan_to_obstacles`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apf_multi.core.geometry import Obstacles
from apf_multi.wire.checks import MAX_COORDINATE, BadMessage, check_finite, check_frame

MAX_SCAN_BEAMS = 100_000
"""A scan with more beams than this is treated as corrupt."""


@dataclass(frozen=True)
class ScanValues:
    """A checked LaserScan: beam angles relative to the sensor heading and raw ranges."""

    stamp_ns: int
    frame_id: str
    angles: NDArray[np.float64]  # (B,) rad
    ranges: NDArray[np.float64]  # (B,) m
    range_min: float
    range_max: float


def scan_values(msg: Any, frame: str | None = None) -> ScanValues:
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
    stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
    angles = (float(msg.angle_min) + inc * np.arange(n)).astype(np.float64)
    return ScanValues(stamp, msg.header.frame_id, angles,
                      ranges, float(msg.range_min), float(msg.range_max))


def scan_to_obstacles(scan: ScanValues, pose: NDArray[np.float64], point_radius: float, *,
                      use_range: float = math.inf,
                      neighbours: NDArray[np.float64] | None = None,
                      neighbour_radii: NDArray[np.float64] | None = None,
                      **select: Any) -> Obstacles:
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
