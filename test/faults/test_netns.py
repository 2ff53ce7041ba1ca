"""Robots on separate hosts: the simulator on one network namespace, each planner on its
own, joined by veth links to a bridge, all made by this test (10.200.0.0/24 exists only
inside these namespaces; DDS there uses ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET over UDP only,
never the machine's real NIC). Cut one planner's link: its robot stops by the simulator's
watchdog, the other drives on; restore it: the robot drives again, nothing restarted."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from faults_util import module_cmd, ros_args, two_robots

pytestmark = [pytest.mark.ros, pytest.mark.timeout(150)]

OBSERVER = textwrap.dedent("""\
    import sys, rclpy
    from rclpy.node import Node
    from nav_msgs.msg import Odometry
    rclpy.init()
    node = Node("observer")
    out = open(sys.argv[1], "a", buffering=1)
    def cb(name):
        return lambda m: out.write(
            f"{name} {m.header.stamp.sec + m.header.stamp.nanosec * 1e-9:.3f} "
            f"{m.twist.twist.linear.x:.4f}\\n")
    for name in sys.argv[2:]:
        node.create_subscription(Odometry, f"/{name}/odom", cb(name), 100)
    try:
        rclpy.spin(node)
    except BaseException:
        pass
    """)


def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10)


class Hosts:
    """A hub namespace with a bridge and one namespace per extra host, veth-linked."""

    def __init__(self, tag: str, hosts: list[str]) -> None:
        self.hub = f"apfh{tag}"
        self.names = {h: f"apf{h}{tag}" for h in hosts}
        self.made: list[str] = []
        self.links: dict[str, str] = {}
        steps = [("netns", "add", self.hub)]
        for ns in self.names.values():
            steps.append(("netns", "add", ns))
        self._run(steps[:1])
        self.made.append(self.hub)
        for ns in self.names.values():
            self._run([("netns", "add", ns)])
            self.made.append(ns)
        hub = ["-n", self.hub]
        self._run([(*hub, "link", "set", "lo", "up"),
                   (*hub, "link", "add", "br0", "type", "bridge"),
                   (*hub, "addr", "add", "10.200.0.1/24", "dev", "br0"),
                   (*hub, "link", "set", "br0", "up")])
        for i, (host, ns) in enumerate(self.names.items(), start=2):
            a, b = f"v{host}{tag}h", f"v{host}{tag}"
            self._run([("link", "add", a, "type", "veth", "peer", "name", b),
                       ("link", "set", a, "netns", self.hub),
                       ("link", "set", b, "netns", ns),
                       (*hub, "link", "set", a, "master", "br0"),
                       (*hub, "link", "set", a, "up"),
                       ("-n", ns, "link", "set", "lo", "up"),
                       ("-n", ns, "addr", "add", f"10.200.0.{i}/24", "dev", b),
                       ("-n", ns, "link", "set", b, "up")])
            self.links[host] = a

    @staticmethod
    def _run(steps) -> None:
        for step in steps:
            r = _ip(*step)
            if r.returncode != 0:
                raise PermissionError(f"ip {' '.join(step)}: {r.stderr.strip()}")

    def cut(self, host: str, up: bool) -> None:
        self._run([("-n", self.hub, "link", "set", self.links[host], "up" if up else "down")])

    def cmd(self, host: str | None, cmd: list[str]) -> list[str]:
        return ["ip", "netns", "exec", self.names[host] if host else self.hub, *cmd]

    def close(self) -> None:
        for ns in reversed(self.made):
            _ip("netns", "delete", ns)  # removes its veth ends (and so their peers)


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.update({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",  # only inside the namespaces
                "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4",  # no shared memory across "hosts"
                "PYTHONUNBUFFERED": "1"})
    env.pop("ROS_STATIC_PEERS", None)
    return env


def _samples(path: Path) -> dict[str, list[tuple[float, float]]]:
    out: dict[str, list[tuple[float, float]]] = {}
    if path.exists():
        for line in path.read_text().splitlines():
            parts = line.split()
            if len(parts) == 3:
                out.setdefault(parts[0], []).append((float(parts[1]), float(parts[2])))
    return out


def _wait(cond, timeout: float, poll: float = 0.1) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(poll)  # other processes do the work; this only polls a file
    return bool(cond())


def _can_make_hosts(tag: str) -> str | None:
    """Why this machine cannot make the namespaces, veth pairs and bridge (None: it can)."""
    if os.geteuid() != 0:
        return "network namespaces need root (CAP_SYS_ADMIN/CAP_NET_ADMIN)"
    probe = f"apfp{tag}"
    try:
        for step in (("netns", "add", probe), ("-n", probe, "link", "add", "br0", "type",
                                                "bridge"),
                     ("-n", probe, "link", "add", "va", "type", "veth", "peer", "name", "vb")):
            r = _ip(*step)
            if r.returncode != 0:
                return f"ip {' '.join(step)}: {r.stderr.strip()}"
    except (FileNotFoundError, subprocess.SubprocessError) as exc:
        return f"cannot run ip: {exc}"
    finally:
        with contextlib.suppress(FileNotFoundError, subprocess.SubprocessError):
            _ip("netns", "delete", probe)  # (its links go with it)
    return None


def test_cut_link_stops_the_robot_and_restoring_it_recovers(procs, tmp_path, faults) -> None:
    tag = str(os.getpid() % 10000)
    why = _can_make_hosts(tag)
    if why is not None:
        pytest.skip(f"cannot make network namespaces here: {why}")
    try:  # the machine can: from here on a failure to build the hosts fails the test
        hosts = Hosts(tag, ["a", "b"])
    except BaseException:
        _cleanup(tag)
        raise
    try:
        _scenario_run(hosts, procs, tmp_path, faults)
    finally:
        hosts.close()


def _cleanup(tag: str) -> None:
    for name in (f"apfh{tag}", f"apfa{tag}", f"apfb{tag}"):
        _ip("netns", "delete", name)


def _scenario_run(hosts: Hosts, procs, tmp_path: Path, faults) -> None:
    path = two_robots(tmp_path, "nets", "na", "nb", goal_x=60.0, duration=300.0)
    env = _env()
    procs(hosts.cmd(None, module_cmd("bringup", *ros_args(
        scenario=path, planners=False, supervisor=False, record=False,
        real_time_factor=2.0, cmd_timeout=0.5))), env, "sim")
    for host, robot in (("a", "na"), ("b", "nb")):
        procs(hosts.cmd(host, module_cmd("planner", *ros_args(
            f"/{robot}", scenario=path, use_sim_time=True))), env, f"planner_{host}")
    obs_file = tmp_path / "observer.py"
    obs_file.write_text(OBSERVER)
    log = tmp_path / "odom.txt"
    procs(hosts.cmd(None, [sys.executable, str(obs_file), str(log), "na", "nb"]), env,
          "observer")

    def speed(name: str, t_from: float) -> list[float]:
        return [v for t, v in _samples(log).get(name, []) if t >= t_from]

    def now() -> float:
        s = _samples(log).get("nb", [])
        return s[-1][0] if s else 0.0

    assert _wait(lambda: speed("na", 0)[-1:] > [0.5] and speed("nb", 0)[-1:] > [0.5], 60), \
        "the robots never drove across the namespaces"
    hosts.cut("a", up=False)
    t_cut = now()
    faults.inject()
    assert _wait(lambda: now() > t_cut + 4.0, 20), "simulator stalled"
    stopped = speed("na", t_cut + 1.2)
    assert stopped and all(v == 0.0 for v in stopped), f"robot na drove on blind: {stopped}"
    # the other robot drives on: at least half the distance full speed (1 m/s) would cover
    # over the window, from its odometry's speeds and sim-time stamps (not min(v) > 0.5: at
    # rtf 2 the simulator's watchdog brakes it for a moment when one of its commands is
    # 0.25 wall s late, as on a loaded machine)
    drove = [(t, v) for t, v in _samples(log).get("nb", []) if t >= t_cut + 1.2]
    span = drove[-1][0] - drove[0][0]
    covered = sum(v * (b[0] - t) for (t, v), b in zip(drove, drove[1:], strict=False))
    assert span > 2.0 and covered > 0.5 * span, \
        (f"the other robot stopped too: {covered:.2f} m in {span:.2f} sim s",
         [v for _, v in drove][-10:])
    hosts.cut("a", up=True)
    t_up = now()
    assert _wait(lambda: speed("na", t_up)[-1:] > [0.5], 60), \
        "robot na did not recover after the link came back"
    recovered = next(t for t, v in _samples(log)["na"] if t >= t_up and v > 0.5)
    faults.survive()
    faults.note = (f"stopped by the watchdog; drove again {recovered - t_up:.1f} sim s "
                   "after the link came back, no restart")
