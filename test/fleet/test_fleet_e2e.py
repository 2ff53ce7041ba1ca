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
from faults_util import child_env, fresh_participant, module_cmd

from apf_multi.fleet.fleetfile import FleetConfig, load_fleet
from apf_multi.fleet.se2 import compose, inverse

pytestmark = pytest.mark.ros

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
FLEET = REPO / "config" / "fleets" / "diff_drive.yaml"
README_MARKER = "<!-- real-robot-commands -->"
RUN_LIMIT = 60.0  # wall s for the fleet to arrive (headless: about 19 s of driving)
LOG_TIME = re.compile(r"^\[(\w+)\] \[(\d+\.\d+)\] \[([^\]]+)\]: (.*)$")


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
    status: list[tuple[float, int, str, dict[str, str]]] = field(default_factory=list)  # stamp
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
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        for i, name in enumerate(self.fleet.names):
            w = self.fleet.robot(name)
            node.create_subscription(Odometry, w.odom_topic,
                                     lambda m, i=i: self._on_odom(i, m), reliable)
        node.create_subscription(DiagnosticArray, "/supervisor/status", self._on_status,
                                 QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                                            durability=DurabilityPolicy.TRANSIENT_LOCAL))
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
            stamp = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9  # when it was sent
            self.status.append((stamp, st.level[0], st.message,
                                {kv.key: kv.value for kv in st.values}))

    def _on_diagnostics(self, m) -> None:
        for st in m.status:
            self.diagnostics.append((time.time(), st.name, st.level[0], st.message))

    def distances(self) -> np.ndarray:
        return np.linalg.norm(self.pose[:, :2] - self.goals, axis=1)

    def arrived(self) -> bool:
        return bool(self.heard.all() and np.all(self.distances() <= self.tolerance))


class Fleet:
    """The processes of one fleet run; the bases run ``BASE_SCRIPT`` (in test/fleet), each
    labelled ``{BASE_LABEL}_{name}`` unless told otherwise."""

    BASE_SCRIPT = "diff_drive_base.py"
    BASE_LABEL = "base"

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
        cmd = [sys.executable, str(HERE / self.BASE_SCRIPT), "--name", name,
               "--report", str(self.report_path(name)), *extra]
        proc = self.procs(cmd, env or child_env(), label or f"{self.BASE_LABEL}_{name}")
        self.bases[name] = proc
        return proc

    def start_planner(self, name: str):
        proc = self.procs(module_cmd("planner", "--ros-args", "-r", f"__ns:=/{name}",
                                  "-p", f"fleet:={self.file}"), child_env(), f"planner_{name}")
        self.planners[name] = proc
        return proc

    def start_supervisor(self, *extra: str):
        self.supervisor = self.procs(module_cmd("supervisor", "--ros-args",
                                             "-p", f"fleet:={self.file}", *extra),
                                     child_env(), "supervisor")
        return self.supervisor

    def start_all(self) -> None:
        for name in self.fleet.names:
            self.start_base(name)
        for name in self.fleet.names:
            self.start_planner(name)
        self.start_supervisor()

    def drive_home(self, ros, probe: Probe) -> float:
        """Start every process, wait (at most RUN_LIMIT) until ``probe`` has all arrived:
        the wall time that took."""
        self.start_all()
        began = time.monotonic()
        ok = ros.wait(probe.arrived, timeout=RUN_LIMIT)
        took = time.monotonic() - began
        assert ok, (f"not all arrived in {RUN_LIMIT:g} s: heard {probe.heard}, distances "
                    f"{probe.distances()}, tolerance {probe.tolerance}", self.describe())
        return took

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
    took = run.drive_home(ros, probe)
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


def kill_and_restart(ros, run: Fleet, probe_name: str,
                     restart_env: dict[str, str] | None = None) -> str:
    """Kill robot2's base (SIGKILL) under way: its neighbours' planners stop within the
    planners' timeout + the bases' brake and say why, the supervisor stops boosting; restart
    it where it stood (in its own odom frame): they go on, hear it again and all arrive with
    no contact. The line to print."""
    probe = Probe(run.fleet)
    probe.attach(ros.node(probe_name))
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
    # the supervisor did not boost the master's stop (the master's planner stops for robot2)
    said = [m for _, _, _, m in log_lines(run.supervisor.stderr)
            if m.startswith(f"not boosting: {victim}")]
    assert said, ("the supervisor did not say it stopped boosting", run.supervisor.report())
    w = run.fleet.robot(victim)
    local = compose(inverse(np.asarray(w.odom_origin, dtype=float)), stood)
    run.start_base(victim, "--start", ",".join(f"{c:.6f}" for c in local),
                   env=restart_env, label=f"{victim}_restarted")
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
    return (f"neighbours stopped within {stop_by:g} s of the kill; went on {went_on:.1f} s "
            f"after the restart; min gap {probe.min_gap:.3f} m")


@pytest.mark.isolated
def test_killed_base_stops_its_neighbours_and_they_go_on_after_restart(
        ros, procs, tmp_path) -> None:
    # the restarted Fast DDS base gets a participant id of its own
    print(kill_and_restart(ros, Fleet(procs, tmp_path), "fleet_probe_kill",
                           child_env(**fresh_participant(tmp_path, 92))))


# -- QoS mismatch into the supervisor ---------------------------------------------------


def test_best_effort_master_odometry_is_reported_by_the_supervisor_within_2_s(
        ros, procs, tmp_path) -> None:
    """Times are the supervisor's own (its log lines' and its status messages' stamps),
    so a loaded machine delaying process start or DDS discovery does not count: within 2 s
    of being up it says there is no master odometry (log and status); the incompatible-QoS
    event comes when discovery matches the two endpoints (not in the node's hands), and
    from then on the status and /diagnostics carry it."""
    run = Fleet(procs, tmp_path)
    probe = Probe(run.fleet)
    probe.attach(ros.node("fleet_probe_qos"))
    master = run.fleet.master.name
    topic = run.fleet.master.odom_topic
    base = run.start_base(master, "--odom-qos", "best_effort")
    # the base is up (its odometry publisher exists) before the supervisor starts
    assert ros.wait(lambda: "stand-in" in base.stderr, timeout=30), base.report()
    sup = run.start_supervisor()

    def seen() -> str:
        return (f"statuses (stamp, level, message): {[s[:3] for s in probe.status[-6:]]}\n"
                f"diagnostics: {probe.diagnostics[-6:]}\n{sup.report()}")

    def logged(text: str) -> list[tuple[float, str]]:
        return [(t, m) for t, _, _, m in log_lines(sup.stderr) if text in m]

    assert ros.wait(lambda: logged(f"master {master}: ") and logged("no master odometry")
                    and any("no master odometry" in s[2] for s in probe.status),
                    timeout=30), ("the supervisor never said it has no master odometry",
                                  seen())
    up = logged(f"master {master}: ")[0][0]  # its start-up line: configured, spinning next
    silent = logged("no master odometry")[0][0]
    first_status = next(t for t, _, m, _ in probe.status if "no master odometry" in m)
    assert silent - up <= 2.0 and first_status - up <= 2.0, \
        (f"said {silent - up:.2f} s (log) / {first_status - up:.2f} s (status) after it was "
         "up, not within 2 s", seen())
    assert ros.wait(lambda: logged("RELIABILITY") and any(
        lv == 2 and "incompatible QoS" in m and topic in m for _, lv, m, _ in probe.status),
        timeout=30), ("no incompatible-QoS report", seen())
    qos, warned = logged("RELIABILITY")[0]
    assert topic in warned and "best_effort" in warned, warned  # topic, policy, the offer
    qos_status = next(t for t, lv, m, _ in probe.status if lv == 2 and "incompatible QoS" in m)
    assert qos_status - qos <= 2.0, (f"status carried the QoS event {qos_status - qos:.2f} s "
                                     "after it was logged", seen())
    assert ros.wait(lambda: any(n == "supervisor: qos" and lv == 2
                                for _, n, lv, _ in probe.diagnostics), timeout=10), \
        ("no ERROR 'supervisor: qos' on /diagnostics", seen())
    print(f"up -> 'no master odometry' {silent - up:.2f} s (status {first_status - up:.2f} "
          f"s); QoS event {qos - up:.2f} s after up (discovery), on the status "
          f"{qos_status - qos:.2f} s later")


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
    env.update(child_env())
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
