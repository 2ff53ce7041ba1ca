"""A real fleet end to end: config/fleets/diff_drive.yaml with three diff_drive_controller
bases (test/fleet/diff_drive_base.py), three planners and the supervisor, each a process of
its own over Fast DDS on loopback (this session's ROS_DOMAIN_ID), at real speed.

* all three arrive, no contact (centre distance > sum of radii at every probe sample), and
  no base ignored a command as stale after its first accepted one;
* a base killed (SIGKILL) mid-run: its neighbours' planners stop (the fleet's
  ``unknown_neighbour: stop``) and say so; restarted where it stood, they go on and arrive;
* best-effort odometry into the supervisor's reliable subscription: reported within 2 s
  ("no master odometry on TOPIC" in the log and on ``/supervisor/status``), and the
  incompatible-QoS event naming topic and policy (log, status, ``/diagnostics``) as soon as
  discovery matches the endpoints;
* README's real-robot commands, run literally (``ros2 run`` -> the colcon-built package).
"""

from __future__ import annotations

import json
import math
import os
import re
import shlex
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from apf_multi.fleet.fleetfile import FleetConfig, load_fleet
from apf_multi.fleet.se2 import compose, inverse

pytestmark = pytest.mark.ros

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
FLEET = REPO / "config" / "fleets" / "diff_drive.yaml"
README_MARKER = "<!-- real-robot-commands -->"
RUN_LIMIT = 60.0  # wall s for the fleet to arrive (headless: about 19 s of driving)
QOS_DISCOVERY_BOUND = 5.0  # s: the incompatible-QoS event waits for DDS discovery
LOG_TIME = re.compile(r"^\[(\w+)\] \[(\d+\.\d+)\] \[([^\]]+)\]: (.*)$")


def _env(**extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_LOGGING_BUFFERED_STREAM"] = "0"
    env.update(extra)
    return env


def _module(name: str, *args: str) -> list[str]:
    return [sys.executable, "-m", f"apf_multi.nodes.{name}", *args]


def log_lines(text: str) -> list[tuple[float, str, str, str]]:
    """``(wall time, severity, logger, message)`` of rclpy's console lines."""
    out = []
    for line in text.splitlines():
        m = LOG_TIME.match(line)
        if m:
            out.append((float(m.group(2)), m.group(1), m.group(3), m.group(4)))
    return out


@dataclass
class Probe:
    """Follows every base's odometry (in the fleet frame), the supervisor's status and
    /diagnostics from the test process."""

    fleet: FleetConfig
    pose: np.ndarray = field(init=False)
    speed: np.ndarray = field(init=False)
    heard: np.ndarray = field(init=False)
    min_gap: float = math.inf
    min_obstacle_gap: float = math.inf
    samples: int = 0
    status: list[tuple[float, int, str, dict[str, str]]] = field(default_factory=list)
    diagnostics: list[tuple[float, str, int, str]] = field(default_factory=list)
    speeds: list[tuple[float, np.ndarray]] = field(default_factory=list)

    def __post_init__(self) -> None:
        n = len(self.fleet.names)
        self.pose = np.full((n, 3), np.nan)
        self.speed = np.zeros(n)
        self.heard = np.zeros(n, dtype=bool)
        s = self.fleet.scenario
        self.radii = np.array([r.radius for r in s.robots])
        self.goals = np.array(s.goals, dtype=float)
        self.tolerance = float(s.control.goal_tolerance)
        self.circles = [(np.array(o["circle"]["center"], float), float(o["circle"]["radius"]))
                        for o in (s.obstacle_specs or []) if "circle" in o]

    def attach(self, node) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        for i, name in enumerate(self.fleet.names):
            w = self.fleet.robot(name)
            node.create_subscription(Odometry, w.odom_topic,
                                     lambda m, i=i: self._on_odom(i, m), reliable)
        node.create_subscription(DiagnosticArray, "/supervisor/status", self._on_status,
                                 reliable)
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics,
                                 reliable)

    def _on_odom(self, i: int, m) -> None:
        w = self.fleet.robot(self.fleet.names[i])
        assert m.header.frame_id == w.odom_frame and m.child_frame_id == w.base_frame
        q = m.pose.pose.orientation
        yaw = 2.0 * math.atan2(q.z, q.w)
        self.pose[i] = compose(w.odom_origin, (m.pose.pose.position.x,
                                               m.pose.pose.position.y, yaw))
        self.speed[i] = m.twist.twist.linear.x
        self.heard[i] = True
        if not self.heard.all():
            return
        self.samples += 1
        self.speeds.append((time.monotonic(), self.speed.copy()))
        xy = self.pose[:, :2]
        d = np.linalg.norm(xy[:, None] - xy[None], axis=2)
        gap = d - self.radii[:, None] - self.radii[None]
        np.fill_diagonal(gap, np.inf)
        self.min_gap = min(self.min_gap, float(gap.min()))
        for center, radius in self.circles:
            clear = np.linalg.norm(xy - center, axis=1) - self.radii - radius
            self.min_obstacle_gap = min(self.min_obstacle_gap, float(clear.min()))

    def _on_status(self, m) -> None:
        for st in m.status:
            self.status.append((time.time(), st.level[0], st.message,
                                {kv.key: kv.value for kv in st.values}))

    def _on_diagnostics(self, m) -> None:
        for st in m.status:
            self.diagnostics.append((time.time(), st.name, st.level[0], st.message))

    def distances(self) -> np.ndarray:
        return np.linalg.norm(self.pose[:, :2] - self.goals, axis=1)

    def arrived(self) -> bool:
        return bool(self.heard.all() and np.all(self.distances() <= self.tolerance))


class Fleet:
    """The processes of one fleet run."""

    def __init__(self, procs, tmp_path: Path, fleet_file: Path = FLEET) -> None:
        self.procs = procs
        self.tmp = tmp_path
        self.file = fleet_file
        self.fleet = load_fleet(fleet_file)
        self.bases: dict[str, object] = {}
        self.planners: dict[str, object] = {}
        self.supervisor = None
        self.restarts = 0

    def report_path(self, name: str) -> Path:
        return self.tmp / f"base_{name}.json"

    def start_base(self, name: str, *extra: str, env: dict[str, str] | None = None,
                   label: str | None = None):
        cmd = [sys.executable, str(HERE / "diff_drive_base.py"), "--name", name,
               "--report", str(self.report_path(name)), *extra]
        proc = self.procs(cmd, env or _env(), label or f"base_{name}")
        self.bases[name] = proc
        return proc

    def start_planner(self, name: str):
        proc = self.procs(_module("planner", "--ros-args", "-r", f"__ns:=/{name}",
                                  "-p", f"fleet:={self.file}"), _env(), f"planner_{name}")
        self.planners[name] = proc
        return proc

    def start_supervisor(self, *extra: str):
        self.supervisor = self.procs(_module("supervisor", "--ros-args",
                                             "-p", f"fleet:={self.file}", *extra),
                                     _env(), "supervisor")
        return self.supervisor

    def start_all(self) -> None:
        for name in self.fleet.names:
            self.start_base(name)
        for name in self.fleet.names:
            self.start_planner(name)
        self.start_supervisor()

    def reports(self) -> dict[str, dict]:
        return {name: json.loads(self.report_path(name).read_text())
                for name in self.fleet.names if self.report_path(name).exists()}

    def describe(self) -> str:
        procs = [*self.bases.values(), *self.planners.values(), self.supervisor]
        return "\n".join(p.report() for p in procs if p is not None)

    def stop(self) -> dict[str, dict]:
        """Ctrl-C every process (planners first: their zero reaches live bases); the bases'
        final reports."""
        for p in [*self.planners.values(), self.supervisor]:
            if p is not None:
                p.interrupt()
        for p in self.bases.values():
            p.interrupt()
        return self.reports()


# -- the fleet arrives ------------------------------------------------------------------


def test_diff_drive_fleet_arrives_without_contact(ros, procs, tmp_path) -> None:
    run = Fleet(procs, tmp_path)
    probe = Probe(run.fleet)
    probe.attach(ros.node("fleet_probe"))
    run.start_all()
    began = time.monotonic()
    ok = ros.wait(probe.arrived, timeout=RUN_LIMIT)
    took = time.monotonic() - began
    assert ok, (f"not all arrived in {RUN_LIMIT:g} s: distances {probe.distances()}, "
                f"tolerance {probe.tolerance}", run.describe())
    reports = run.stop()
    assert probe.min_gap > 0.0, f"robots touched: min gap {probe.min_gap:.3f} m"
    assert probe.min_obstacle_gap > 0.0, f"pillar touched: {probe.min_obstacle_gap:.3f} m"
    assert len(reports) == 3
    for name, r in reports.items():
        assert r["accepted"] > 0, (name, r)
        assert r["stale_after_start"] == 0, (name, r, run.describe())
    # the master's commands went through the supervisor, which saw them and its odometry
    sup = [s for s in probe.diagnostics if s[1].startswith("supervisor: ")]
    assert sup, "no supervisor statuses on /diagnostics"
    last = {name: (level, message) for _, name, level, message in sup}
    assert last["supervisor: master odometry"][0] == 0, last
    assert last["supervisor: commands"][0] == 0, last
    print(f"fleet arrived in {took:.1f} s wall; min gap {probe.min_gap:.3f} m, pillar "
          f"{probe.min_obstacle_gap:.3f} m; {probe.samples} samples; bases: {reports}")


# -- a base dies and comes back ---------------------------------------------------------


@pytest.mark.isolated
def test_killed_base_stops_its_neighbours_and_they_go_on_after_restart(
        ros, procs, tmp_path) -> None:
    from faults_util import fresh_participant

    run = Fleet(procs, tmp_path)
    probe = Probe(run.fleet)
    probe.attach(ros.node("fleet_probe_kill"))
    run.start_all()
    victim, others = "robot2", [0, 2]
    vi = run.fleet.names.index(victim)
    # under way: every robot has moved 0.5 m
    assert ros.wait(lambda: probe.heard.all(), timeout=30), run.describe()
    start = probe.pose.copy()
    assert ros.wait(lambda: np.all(np.linalg.norm(probe.pose[:, :2] - start[:, :2], axis=1)
                                   > 0.5), timeout=30), (probe.pose, run.describe())
    base = run.bases[victim]
    os.killpg(base.popen.pid, signal.SIGKILL)
    base.popen.wait(timeout=10)
    t_kill = time.monotonic()
    stood = probe.pose[vi].copy()
    # the neighbours stop: the planners' timeout (fleet.timeout) + the bases' brake
    stop_by = run.fleet.timeout + 1.5
    ros.spin_for(stop_by)
    after = [v for t, v in probe.speeds if t > t_kill + stop_by - 0.3]
    assert after and all(np.all(v[others] == 0.0) for v in after), \
        (f"neighbours still moving {stop_by:g} s after {victim}'s base died",
         after[-3:], run.describe())
    held = probe.pose[others, :2].copy()
    for i in others:
        name = run.fleet.names[i]
        said = [m for _, _, _, m in log_lines(run.planners[name].stderr)
                if "unknown neighbours" in m and victim in m]
        assert said, (f"{name}'s planner did not say why it stopped",
                      run.planners[name].report())
    # restart where it stood (in its own odom frame), with a participant id of its own
    w = run.fleet.robot(victim)
    local = compose(inverse(np.asarray(w.odom_origin, dtype=float)), stood)
    run.start_base(victim, "--start", ",".join(f"{c:.6f}" for c in local),
                   env=_env(**fresh_participant(tmp_path, 92)), label=f"base_{victim}_2")
    t_restart = time.monotonic()
    assert ros.wait(lambda: np.all(np.linalg.norm(probe.pose[others, :2] - held, axis=1)
                                   > 0.2), timeout=20), \
        ("neighbours did not go on after the restart", probe.pose, run.describe())
    went_on = time.monotonic() - t_restart
    assert ros.wait(probe.arrived, timeout=RUN_LIMIT), \
        ("not all arrived after the restart", probe.distances(), run.describe())
    run.stop()
    assert probe.min_gap > 0.0, f"robots touched: min gap {probe.min_gap:.3f} m"
    for i in others:
        name = run.fleet.names[i]
        assert any("heard again" in m for _, _, _, m in log_lines(
            run.planners[name].stderr)), run.planners[name].report()
    print(f"neighbours stopped within {stop_by:g} s of the kill; went on {went_on:.1f} s "
          f"after the restart; min gap {probe.min_gap:.3f} m")


# -- QoS mismatch into the supervisor ---------------------------------------------------


def test_best_effort_master_odometry_is_reported_by_the_supervisor_within_2_s(
        ros, procs, tmp_path) -> None:
    run = Fleet(procs, tmp_path)
    probe = Probe(run.fleet)
    probe.attach(ros.node("fleet_probe_qos"))
    master = run.fleet.master.name
    topic = run.fleet.master.odom_topic
    base = run.start_base(master, "--odom-qos", "best_effort")
    # the base is up (its odometry publisher exists) before the supervisor starts
    assert ros.wait(lambda: "stand-in" in base.stderr, timeout=20), base.report()
    sup = run.start_supervisor()
    assert ros.wait(lambda: any("RELIABILITY" in m and topic in m
                                for _, _, _, m in log_lines(sup.stderr))
                    and any("no master odometry" in s[2] for s in probe.status),
                    timeout=20), (probe.status[-2:], sup.report())
    lines = log_lines(sup.stderr)
    t0 = lines[0][0]  # the supervisor's first line: it is up
    qos = next(t for t, sev, _, m in lines if "RELIABILITY" in m and topic in m)
    silent = next(t for t, sev, _, m in lines if "no master odometry" in m)
    first_status = next(t for t, _, m, _ in probe.status if "no master odometry" in m)
    # never silent: within 2 s the log and the status say there is no master odometry (its
    # `silence`, 1 s); the QoS event naming the policy comes when DDS discovery has matched
    # the two endpoints (0.0 - 2.3 s after start measured on the loaded 2-core CI machine)
    assert silent - t0 <= 2.0 and first_status - t0 <= 2.0, (silent - t0, first_status - t0)
    assert qos - t0 <= QOS_DISCOVERY_BOUND, (qos - t0, lines[:6])
    warned = next(m for t, sev, _, m in lines if "RELIABILITY" in m and topic in m)
    assert "best_effort" in warned, warned  # names the publisher's offer
    level, message = next((lv, m) for _, lv, m, _ in reversed(probe.status))
    assert level >= 1 and "incompatible QoS" in message, (level, message)
    assert ros.wait(lambda: any(n == "supervisor: qos" and lv == 2
                                for _, n, lv, _ in probe.diagnostics), timeout=3), \
        probe.diagnostics[-5:]
    print(f"QoS event logged {qos - t0:.2f} s, 'no master odometry' {silent - t0:.2f} s, "
          f"status {first_status - t0:.2f} s after the supervisor's first line")


# -- README's commands, literally ---------------------------------------------------------


def readme_commands() -> list[str]:
    """The fenced block after README's :data:`README_MARKER`, one command per line."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    at = text.find(README_MARKER)
    assert at >= 0, f"README.md has no {README_MARKER} block"
    block = re.search(r"```[a-z]*\n(.*?)```", text[at:], re.S)
    assert block, "no fenced block after the marker"
    lines = [ln.strip() for ln in block.group(1).splitlines()]
    return [ln for ln in lines if ln and not ln.startswith("#")]


ROS2_SHIM = """#!/bin/sh
# a stand-in for `ros2` (no ros2 CLI in the wheels): run / pkg prefix of one package prefix
set -e
case "$1" in
  run) shift; pkg="$1"; exe="$2"; shift 2; exec "{prefix}/lib/$pkg/$exe" "$@" ;;
  pkg) if [ "$2" = prefix ] && [ "$3" = --share ]; then echo "{prefix}/share/$4";
       elif [ "$2" = prefix ]; then echo "{prefix}"; else exit 2; fi ;;
  *) echo "ros2 shim: only 'run' and 'pkg prefix'" >&2; exit 2 ;;
esac
"""


def test_readme_real_robot_commands_run_literally(colcon_prefix, ros, procs,
                                                   tmp_path) -> None:
    commands = readme_commands()
    assert any("supervisor" in c for c in commands) and \
        sum("planner" in c for c in commands) == 3, commands
    shim_dir = tmp_path / "bin"
    shim_dir.mkdir()
    shim = shim_dir / "ros2"
    shim.write_text(ROS2_SHIM.replace("{prefix}", str(colcon_prefix.prefix)))
    shim.chmod(0o755)
    env = dict(colcon_prefix.env)
    env.update(_env())
    env["PATH"] = f"{shim_dir}{os.pathsep}{env.get('PATH', '')}"
    fleet_files = {m.group(0) for c in commands for m in re.finditer(r"\S+\.yaml", c)}
    assert len(fleet_files) == 1, fleet_files
    path = fleet_files.pop().split("fleet:=")[-1]
    resolved = Path(path if os.path.isabs(path) else REPO / path)
    run = Fleet(procs, tmp_path, resolved if resolved.exists() else FLEET)
    probe = Probe(run.fleet)
    probe.attach(ros.node("fleet_probe_readme"))
    for name in run.fleet.names:
        run.start_base(name)
    started = [procs(["bash", "-c", command], env, f"readme_{k}", cwd=REPO)
               for k, command in enumerate(commands)]
    ok = ros.wait(probe.arrived, timeout=RUN_LIMIT)
    assert ok, ("README's commands did not bring the fleet home", probe.distances(),
                [shlex.quote(c) for c in commands], "\n".join(p.report() for p in started))
    for p in started:
        assert p.interrupt() == 0, p.report()
    reports = run.stop()
    assert all(r["stale_after_start"] == 0 for r in reports.values()), reports
    assert probe.min_gap > 0.0, probe.min_gap
