"""Lidar input: the simulator's LaserScan, the planner on scan input, case 2 with scan:=true.

The simulator's scans are checked against hand-computed ranges; the planner is shown to
avoid an obstacle it knows only from the scan (and, as the control, to hit it when no scan
comes); the paper's case 2 is run through ``sim`` with ``scan:=true`` in lockstep.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from nodes_util import REPO, lockstep_sim, reliable, write_scenario

pytestmark = pytest.mark.ros

SCAN_WORLD = """\
name: {name}
step: 0.05
duration: {duration}
gains: {{k_att: 1.0, eta_obstacle: 20.0, rho0_obstacle: 2.0, eta_robot: 20.0, rho0_robot: 2.0}}
defaults: {{radius: 0.5, v_max: 1.0, w_max: 2.0, a_max: 2.0, alpha_max: 4.0}}
robots:
  - name: {name}
    start: [0.0, 0.0, 0.0]
    goal: [12.0, 0.0]
{second}obstacles:
  - circle: {{center: [6.0, 0.3], radius: 1.0}}
"""


def _param(name, value):
    from rclpy.parameter import Parameter

    return Parameter(name, value=value)


def _world(tmp_path, name: str, second: str = "", duration: float = 40.0):
    return write_scenario(tmp_path, name, text=SCAN_WORLD.format(
        name=name, second=second, duration=duration))


# -- messages -----------------------------------------------------------------------------


def _scan(n: int = 8, **fields):
    from apf_multi.nodes import conversions as conv

    inc = 2 * math.pi / n
    msg = conv.make_scan("r/base_link", -math.pi, inc, n, 0.1, 10.0)
    conv.fill_scan(msg, 5, np.full(n, 3.0))
    for key, value in fields.items():
        setattr(msg, key, value)
    return msg


def test_scan_values_accepts_rep117_and_rejects_malformed() -> None:
    from apf_multi.nodes import conversions as conv

    msg = _scan(ranges=[1.0, math.inf, -math.inf, math.nan, 2.0, 0.0, 11.0, 3.0])
    s = conv.scan_values(msg, "r/base_link")
    assert s.stamp_ns == 5 and len(s.angles) == 8 and s.angles[0] == pytest.approx(-math.pi)
    assert math.isnan(s.ranges[3])  # kept as "no return"; the selection drops it
    bad = {
        "NaN angle_increment": _scan(angle_increment=math.nan),
        "zero angle_increment": _scan(angle_increment=0.0),
        "inf angle_min": _scan(angle_min=-math.inf),
        "NaN range_max": _scan(range_max=math.nan),
        "range_min >= range_max": _scan(range_min=10.0),
        "lengths": _scan(ranges=[1.0] * 5),
        "no ranges": _scan(ranges=[]),
        "intensities": _scan(intensities=[1.0, 2.0]),
    }
    for what, m in bad.items():
        with pytest.raises(conv.BadMessage):
            conv.scan_values(m)
            pytest.fail(what)
    with pytest.raises(conv.BadMessage, match="frame"):
        conv.scan_values(msg, "other/base_link")


# -- the simulator's scans ----------------------------------------------------------------


def test_simulator_publishes_laser_scans(ros, tmp_path) -> None:
    """Frame, length, angles and ranges: ahead of robot 'sa' the circle at (6, 0.3) r 1,
    behind it robot 'sb' (r 0.5) at (-3, 0), elsewhere nothing within range_max (+inf)."""
    from sensor_msgs.msg import LaserScan

    from apf_multi.nodes.simulator import SimulatorNode

    second = "  - name: sb\n    start: [-3.0, 0.0, 1.5707963267948966]\n    goal: [-3.0, 5.0]\n"
    path = _world(tmp_path, "sa", second)
    ros.add(SimulatorNode(context=ros.context, parameter_overrides=[
        _param("scenario", str(path)), _param("real_time_factor", 5.0),
        _param("startup_timeout", 0.0), _param("exit_when_done", False),
        _param("publish_scan", True), _param("scan_rate", 10.0),
        _param("scan_range_max", 8.0)]))
    test = ros.node("sa_test")
    got: dict[str, list] = {"sa": [], "sb": []}
    for name in got:
        test.create_subscription(LaserScan, f"/{name}/scan",
                                 lambda m, name=name: got[name].append(m), reliable())
    assert ros.wait(lambda: len(got["sa"]) >= 3 and len(got["sb"]) >= 1, timeout=20)
    m = got["sa"][0]
    assert m.header.frame_id == "sa/base_link"
    assert len(m.ranges) == 360 and m.range_max == pytest.approx(8.0)
    assert m.angle_min == pytest.approx(-math.pi)
    assert m.angle_increment == pytest.approx(math.radians(1.0))
    assert m.angle_max == pytest.approx(math.pi - math.radians(1.0), abs=1e-6)
    r = np.array(m.ranges)
    # beam 180 is straight ahead: the circle's surface along y = 0 at x = 6 - sqrt(1 - 0.09)
    assert r[180] == pytest.approx(6.0 - math.sqrt(1.0 - 0.09), abs=1e-5)
    # beam 0 is straight behind: robot sb's disc at 3 - 0.5
    assert r[0] == pytest.approx(2.5, abs=1e-5)
    assert np.isinf(r[90]) and np.isinf(r[270])  # sideways: nothing within 8 m
    # 10 Hz at a 0.05 s step: every second sample, stamped with the sample's sim time
    stamps = [s.header.stamp.sec * 10**9 + s.header.stamp.nanosec for s in got["sa"][:3]]
    assert np.diff(stamps).tolist() == [100_000_000, 100_000_000]
    # sb faces +y: sa's disc (r 0.5) at (0, 0) is 2.5 m away on its right (beam at -pi/2)
    assert np.array(got["sb"][0].ranges)[90] == pytest.approx(2.5, abs=1e-5)


# -- the planner on scan input -------------------------------------------------------------


def _drive(ros, tmp_path, name: str, publish_scan: bool):
    """One robot through the scan world in lockstep, its planner on scan input; returns
    the simulator (after the run) and the planner."""
    from apf_multi.nodes.planner import PlannerNode
    from apf_multi.nodes.simulator import SimulatorNode

    path = _world(tmp_path, name, duration=25.0)
    sim = ros.add(SimulatorNode(context=ros.context, parameter_overrides=[
        _param("scenario", str(path)), _param("real_time_factor", 0.0),
        _param("publish_scan", publish_scan), _param("scan_rate", 20.0),
        _param("lockstep_timeout", 0.5), _param("startup_settle", 0.1)]))
    planner = ros.add(PlannerNode(namespace=f"/{name}", context=ros.context,
                                  parameter_overrides=[
        _param("scenario", str(path)), _param("lockstep", True),
        _param("obstacle_source", "scan"), _param("scan_reliability", "reliable"),
        _param("wait_for_obstacles", publish_scan)]))
    assert ros.wait(lambda: sim.finished, timeout=60), f"t = {sim.sim_time}"
    return sim, planner


def test_planner_avoids_an_obstacle_it_sees_only_in_the_scan(ros, tmp_path) -> None:
    from apf_multi.core.geometry import obstacle_clearance_matrix

    sim, planner = _drive(ros, tmp_path, "sp", publish_scan=True)
    summary = sim.summary(False).to_dict()
    robot = summary["robots"]["sp"]
    assert robot["reached"], summary
    assert robot["min_obstacle_clearance"] > 0.1, summary  # went around, not through
    assert sim.lockstep_timeouts == 0 and planner.scan_stamp > 0
    assert planner.rejected["scan"] == 0
    # the planner never had the obstacle list: only circles from scan returns
    pose = sim.trace().pose[:, 0, :2]
    clear = obstacle_clearance_matrix(pose, np.full(len(pose), 0.5), sim.scenario.obstacles)
    assert clear.min() == pytest.approx(robot["min_obstacle_clearance"])


def test_without_scans_the_same_planner_drives_into_the_obstacle(ros, tmp_path) -> None:
    """The control: no scan, no obstacle (wait_for_obstacles off) -> it collides, so the
    avoidance above comes from the scan."""
    sim, planner = _drive(ros, tmp_path, "sn", publish_scan=False)
    assert planner.scan is None
    assert sim.summary(False).to_dict()["robots"]["sn"]["min_obstacle_clearance"] < 0.0


def test_planner_rejects_bad_scans_and_keeps_the_last(ros) -> None:
    from sensor_msgs.msg import LaserScan

    from apf_multi.nodes.planner import PlannerNode

    planner = ros.add(PlannerNode(namespace="/sr", context=ros.context, parameter_overrides=[
        _param("goal_x", 5.0), _param("goal_y", 0.0), _param("obstacle_source", "scan"),
        _param("scan_reliability", "reliable")]))
    test = ros.node("sr_test")
    pub = test.create_publisher(LaserScan, "/sr/scan", reliable())
    assert ros.wait(lambda: pub.get_subscription_count() > 0, timeout=10)
    good = _scan(ranges=[math.inf, math.nan, 1.0, math.inf, 2.0, math.inf, -math.inf, 3.0])
    pub.publish(good)
    assert ros.wait(lambda: planner.scan is not None, timeout=10)
    pub.publish(_scan(angle_increment=math.nan))
    pub.publish(_scan(ranges=[1.0] * 3))
    assert ros.wait(lambda: planner.rejected["scan"] == 2, timeout=10), planner.rejected
    assert planner.scan.stamp_ns == 5 and len(planner.scan.ranges) == 8
    planner.pose[planner.me] = (0.0, 0.0, 0.0)
    obs = planner.scan_obstacles()  # the valid returns in range (rho0 5 + 1 + 0.05) only
    assert obs.n_circles == 3
    assert np.all(obs.circle_radii == 0.05)


# -- case 2 through `sim` ------------------------------------------------------------------


@pytest.mark.timeout(240)
def test_case2_with_scan_input_in_lockstep(procs, tmp_path) -> None:
    """Measured: with scan:=true both robots of case 2 still arrive, without a collision,
    within a few seconds of the obstacle-list run (headless 61.35 s; scan 62.6 s); the bag
    holds every robot's scans, one per odometry sample."""
    from rosbags.highlevel import AnyReader

    from apf_multi.core.runner import run
    from apf_multi.core.scenario import load_scenario

    case2 = REPO / "config" / "case2.yaml"
    bag = tmp_path / "bag"
    got = lockstep_sim(procs, case2, tmp_path, scan=True)
    assert got["collisions"] == 0, got
    assert all(r["reached"] for r in got["robots"].values()), got["robots"]
    headless = run(load_scenario(case2)).trace.t[-1]
    assert abs(got["sim_time"] - headless) < 0.1 * headless, (got["sim_time"], headless)
    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        first = next(reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(
            [c for c in reader.connections if c.topic == "/robot1/scan"]))
    for name in ("robot1", "robot2"):
        assert types[f"/{name}/scan"] == "sensor_msgs/msg/LaserScan", types
        # one scan per odometry sample; the bag is closed after a short drain, which may
        # cut between the last sample's odometry and its scan
        assert abs(counts[f"/{name}/scan"] - counts[f"/{name}/odom"]) <= 1, counts
        assert counts[f"/{name}/scan"] > 1000, counts
    assert len(first.ranges) > 0 and first.header.frame_id, first.header
