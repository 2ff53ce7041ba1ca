"""Helpers of the fault-injection suite: scenarios, node command lines, log counting."""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path

import numpy as np

TWO_ROBOTS = """\
name: {name}
step: 0.05
duration: {duration}
defaults: {{radius: 0.4, v_max: 1.0, w_max: 2.0, a_max: 2.0, alpha_max: 4.0}}
supervisor: {{enabled: {sup}, v_min: {v_min}, d_min: 1.0}}
robots:
  - name: {a}
    start: [0.0, 0.0, {a_theta}]
    goal: [{gx}, 0.0]
    master: {master}
  - name: {b}
    start: [0.0, 6.0, 0.0]
    goal: [{gx}, 6.0]
"""


def two_robots(directory: Path, name: str, a: str, b: str, goal_x: float = 12.0,
               duration: float = 120.0, master: bool = False, v_min: float = 0.3,
               a_theta: float = 0.0) -> Path:
    """Two robots side by side, far apart, driving in +x; ``a`` may be the master."""
    path = directory / f"{name}.yaml"
    path.write_text(TWO_ROBOTS.format(name=name, a=a, b=b, gx=goal_x, duration=duration,
                                      master=str(master).lower(), sup=str(master).lower(),
                                      v_min=v_min, a_theta=a_theta), encoding="utf-8")
    return path


def ros_args(ns: str | None = None, **params) -> list[str]:
    out = ["--ros-args"]
    if ns:
        out += ["-r", f"__ns:={ns}"]
    for key, value in params.items():
        text = str(value).lower() if isinstance(value, bool) else str(value)
        out += ["-p", f"{key}:={text}"]
    return out


def module_cmd(module: str, *args: str) -> list[str]:
    return [sys.executable, "-m", f"apf_multi.nodes.{module}", *args]


# Fast DDS's shared-memory transport (which rmw_fastrtps always adds for
# ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) names a participant's port by its participant id,
# and a new process takes the lowest free id: a node restarted after a SIGKILL inherits the dead
# node's port, and writers that still hold the old port's segment keep writing into it, so the
# restarted node matches everything and receives nothing (eProsima/Fast-DDS#5053, #5469;
# measured here: 2 of 10 supervisor restarts got no message in 30 s, 0 of 10 with its own id).
FRESH_PARTICIPANT = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="restarted_node" is_default_profile="true">
    <rtps><participantID>{id}</participantID></rtps>
  </participant>
</profiles>
"""


def fresh_participant(directory: Path, participant_id: int) -> dict[str, str]:
    """Environment for a node restarted after a SIGKILL: its own Fast DDS participant id, so
    it cannot inherit the dead node's shared-memory port (README, "Faults")."""
    path = directory / f"fastdds_participant_{participant_id}.xml"
    path.write_text(FRESH_PARTICIPANT.format(id=participant_id), encoding="utf-8")
    return {"FASTRTPS_DEFAULT_PROFILES_FILE": str(path)}


def child_env(**extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_LOGGING_BUFFERED_STREAM"] = "0"
    env.update(extra)
    return env


def finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


class LogWatch:
    """Collects /rosout lines of the given logger names (with their wall receipt time)."""

    def __init__(self, node, names: set[str] | None = None) -> None:
        import time

        from rcl_interfaces.msg import Log
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        self.lines: list[tuple[float, str, str]] = []
        self._time = time.monotonic
        node.create_subscription(
            Log, "/rosout", self._on, QoSProfile(depth=1000,
                                                  reliability=ReliabilityPolicy.RELIABLE))
        self.names = names

    def _on(self, m) -> None:
        if self.names is None or m.name in self.names:
            self.lines.append((self._time(), m.name, m.msg))

    def matching(self, text: str) -> list[tuple[float, str, str]]:
        return [line for line in self.lines if text in line[2]]


def mark(sim) -> tuple[float, float, np.ndarray]:
    """Where a run is now, for :func:`drove_on`: wall time, sim time, the robots' x."""
    return time.monotonic(), sim.sim_time, sim.base.pose[:, 0].copy()


def drove_on(sim, since: tuple[float, float, np.ndarray], seconds: float | None = None
             ) -> None:
    """Since ``since`` (:func:`mark`) each robot has covered in +x (towards its goal) at
    least half what full speed would in ``seconds`` (default: the sim time since), not one
    reading of v: on a loaded machine a late command has the simulator's watchdog brake a
    robot for a moment, and a reading then fails with the behaviour right."""
    _, t0, x0 = since
    seconds = sim.sim_time - t0 if seconds is None else seconds
    moved = sim.base.pose[:, 0] - x0
    assert np.all(moved > 0.5 * seconds * sim.base.limits.v_max), \
        (f"moved {moved} m in {seconds:.2f} sim s", sim.base.v)
