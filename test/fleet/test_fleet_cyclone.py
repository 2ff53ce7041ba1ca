"""Interop with another DDS vendor: the diff_drive.yaml fleet whose three robot bases run on
Eclipse Cyclone DDS (test/fleet/cyclone_base.py, the cyclonedds Python binding, no rclpy),
driven by our planners and supervisor on rclpy over Fast DDS, each a process of its own, on
loopback in this session's ROS_DOMAIN_ID (Fast DDS: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST;
Cyclone: lo only, unicast discovery to 127.0.0.1, cyclone_base.loopback_config).

* the wire: Cyclone's CDR of a TwistStamped and an Odometry has rclpy's layout (each reads
  the other's); a base writing XCDR2 is not matched, and rclpy reports an incompatible QoS;
* every command crossed Fast DDS -> Cyclone (the bases count them: at the planners' control
  rate, header.stamp fresh at arrival, none stale after the first) and every odometry
  Cyclone -> Fast DDS (the planners, the supervisor and the probe use it): all three arrive,
  no contact, the supervisor reports its master odometry and commands OK; printed beside
  the bases' counts: when each base's reader matched and its first command came, set beside
  a Fast DDS reader in this process (the first commands often reach a Cyclone base 0.2-0.45 s
  late, several at once: the Fast DDS writer matched first, its first sample came from a
  writer Cyclone did not know yet and was dropped, and Cyclone held the next ones until the
  writer's next heartbeat; README);
* a Cyclone base killed (SIGKILL): its neighbours' planners stop and say so; restarted where
  it stood, they go on and all arrive.

Needs the ``cyclonedds`` wheel (setup.py, extra ``test``); the only skip is its absence.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("cyclonedds", reason="no `cyclonedds` wheel (PyPI cyclonedds, Eclipse "
                    f"Cyclone DDS) installed for Python {sys.version.split()[0]}: "
                    "pip install cyclonedds")

from faults_util import child_env  # noqa: E402
from test_fleet_e2e import Fleet, Probe, kill_and_restart  # noqa: E402

pytestmark = pytest.mark.ros

HERE = Path(__file__).resolve().parent


class CycloneFleet(Fleet):
    """The fleet of test_fleet_e2e with every base on Cyclone DDS."""

    BASE_SCRIPT = "cyclone_base.py"
    BASE_LABEL = "cyclone"


# -- the wire ---------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["TwistStamped", "Odometry"])
def test_cyclone_types_serialize_as_rclpy_does(kind: str) -> None:
    """Same fields, order, alignment and encapsulation (plain CDR, little endian) as the
    rosidl type support Fast DDS uses: what one writes the other reads."""
    import cyclone_base as cb
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message, serialize_message

    ros = {"TwistStamped": TwistStamped, "Odometry": Odometry}[kind]()
    dds = getattr(cb, kind)()
    for m in (ros, dds):
        m.header.stamp.sec, m.header.stamp.nanosec = 1_797_000_000, 123_456_789
        m.header.frame_id = "robot1/odom"
    if kind == "TwistStamped":
        for m in (ros, dds):
            m.twist.linear.x, m.twist.linear.y, m.twist.angular.z = 0.25, -1e-3, math.pi
    else:
        ros.child_frame_id = dds.child_frame_id = "robot1/base_link"
        for m in (ros, dds):
            p = m.pose.pose
            p.position.x, p.position.y, p.position.z = 1.5, -2.0, 0.0
            p.orientation.z, p.orientation.w = math.sin(0.3), math.cos(0.3)
            m.twist.twist.linear.x, m.twist.twist.angular.z = 0.5, -0.25
        cov = [float(k) / 7 for k in range(36)]
        ros.pose.covariance = cov
        dds.pose.covariance = list(cov)
        ros.twist.covariance = cov[::-1]
        dds.twist.covariance = cov[::-1]
    ours, theirs = dds.serialize(), bytes(serialize_message(ros))
    # same size and layout; padding bytes may differ (rclpy leaves them unset): each side
    # reads the other's bytes as the same message
    assert len(ours) == len(theirs) and ours[:4] == theirs[:4] == b"\x00\x01\x00\x00"
    assert deserialize_message(ours, type(ros)) == ros
    assert type(dds).deserialize(theirs) == dds
    assert dds.__idl_typename__ == f"{type(ros).__module__.split('.')[0]}::msg::dds_::{kind}_"


def test_a_base_writing_xcdr2_is_not_matched_and_rclpy_says_so(ros, procs, tmp_path) -> None:
    """rmw_fastrtps reads only XCDR1 (qos.cpp): a vendor's base offering only XCDR2 (Cyclone's
    default for @appendable/@mutable types) gets no reader, and the reader's node is told
    (incompatible QoS), while the same base in XCDR1 beside it is heard."""
    from nav_msgs.msg import Odometry
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    node = ros.node("cyclone_xcdr_probe")
    got: dict[str, list] = {"xcdr1": [], "xcdr2": []}
    incompatible: dict[str, list] = {"xcdr1": [], "xcdr2": []}
    for rep, name in (("xcdr1", "base_x1"), ("xcdr2", "base_x2")):
        node.create_subscription(
            Odometry, f"/{name}/diff_drive_controller/odom", got[rep].append,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE),
            event_callbacks=SubscriptionEventCallbacks(incompatible_qos=incompatible[rep].append))
        procs([sys.executable, str(HERE / "cyclone_base.py"), "--name", name,
               "--representation", rep], child_env(), f"cyclone_{rep}")
    assert ros.wait(lambda: got["xcdr1"] and incompatible["xcdr2"], timeout=30), \
        (f"xcdr1 heard {len(got['xcdr1'])}, xcdr2 incompatible events "
         f"{len(incompatible['xcdr2'])}")
    ros.spin_for(1.0)  # the XCDR1 base's odometry keeps coming; none from the XCDR2 one
    assert not got["xcdr2"] and not incompatible["xcdr1"], (len(got["xcdr2"]), incompatible)


# -- a fleet of Cyclone bases -------------------------------------------------------------


def check_commands(name: str, r: dict, rate: float) -> str:
    """What a base counted: commands at about the control rate, fresh when they arrived;
    returns a summary."""
    assert r["vendor"] == "cyclonedds" and r["accepted"] > 0, (name, r)
    # none too old after the first accepted (the first may come late: it was written while
    # discovery was still matching, and came by a reliable repair: 0.40-0.46 s here)
    assert r["stale_after_start"] == 0, (name, r)
    assert r["age_median"] < 0.05, (f"{name}: commands {r['age_median']:.3f} s old at "
                                    "arrival (median): not stamped when sent", r)
    span = r["last_at"] - r["first_at"]
    got = (r["received"] - 1) / span
    assert 0.5 * rate <= got <= 1.5 * rate, \
        (f"{name}: {got:.1f} commands/s over {span:.1f} s, control rate {rate:g} Hz", r)
    return (f"{name}: {r['received']} commands, {got:.1f}/s, age median "
            f"{r['age_median'] * 1e3:.2f} ms, max {r['age_max'] * 1e3:.0f} ms, first "
            f"{r['age_first'] * 1e3:.0f} ms")


def first_commands(node, fleet) -> dict[str, tuple[float, float]]:
    """``(header.stamp, arrival)`` (wall s) of the first command on each robot's cmd_vel
    topic, as a Fast DDS reader in this process sees it: set beside when each Cyclone base
    matched its writer and had its first command."""
    from geometry_msgs.msg import TwistStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    first: dict[str, tuple[float, float]] = {}

    def on_cmd(name: str, m) -> None:
        if name not in first:
            first[name] = (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, time.time())

    for name in fleet.names:
        node.create_subscription(TwistStamped, fleet.robot(name).cmd_vel_topic,
                                 lambda m, name=name: on_cmd(name, m),
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    return first


def discovery_timing(name: str, r: dict, fast: tuple[float, float] | None) -> str:
    """When the base's reader matched and its first command came, in ms after the first
    command was stamped (as a Fast DDS reader here had it)."""
    if fast is None:
        return f"{name}: no command at the Fast DDS reader"
    sent, arrived = fast
    return (f"{name}: Fast DDS reader +{(arrived - sent) * 1e3:.0f} ms; Cyclone base matched "
            f"{(r['matched_at'] - sent) * 1e3:+.0f} ms, first command "
            f"{(r['first_at'] - sent) * 1e3:+.0f} ms, {r['age_first'] * 1e3:.0f} ms old")


def test_planners_drive_cyclone_bases_to_their_goals(ros, procs, tmp_path) -> None:
    run = CycloneFleet(procs, tmp_path)
    probe = Probe(run.fleet)
    node = ros.node("cyclone_probe")
    probe.attach(node)
    fast_first = first_commands(node, run.fleet)
    took = run.drive_home(ros, probe)
    reports = run.stop()
    assert sorted(reports) == sorted(run.fleet.names), (reports, run.describe())
    rate = 1.0 / run.fleet.scenario.step
    counted = [check_commands(name, r, rate) for name, r in reports.items()]
    assert probe.min_gap > 0.0, f"robots touched: min gap {probe.min_gap:.3f} m"
    assert probe.min_obstacle_gap > 0.0, f"pillar touched: {probe.min_obstacle_gap:.3f} m"
    last = {n: (level, message) for _, n, level, message in probe.diagnostics
            if n.startswith("supervisor: ")}
    assert last.get("supervisor: master odometry", (None,))[0] == 0, last
    assert last.get("supervisor: commands", (None,))[0] == 0, last
    print(f"Cyclone fleet arrived in {took:.1f} s wall; min gap {probe.min_gap:.3f} m, "
          f"pillar {probe.min_obstacle_gap:.3f} m; {'; '.join(counted)}")
    print("the first command, after its stamp: " + "; ".join(
        discovery_timing(name, reports[name], fast_first.get(name)) for name in reports))


@pytest.mark.isolated
def test_killed_cyclone_base_stops_its_neighbours_and_they_go_on(ros, procs,
                                                                 tmp_path) -> None:
    print("Cyclone base: " + kill_and_restart(ros, CycloneFleet(procs, tmp_path),
                                              "cyclone_probe_kill"))
