"""The diff_drive_controller stand-in of diff_drive_base.py, but on Eclipse Cyclone DDS (the
``cyclonedds`` Python binding) instead of rclpy over Fast DDS: a robot base of another DDS
vendor speaking the ROS 2 wire types, for the interop test (test_fleet_cyclone.py).

Same rules and counts (``Base``, ``parse_args`` and the report of diff_drive_base.py); what
is new is the DDS side, written the way a ROS 2 rmw maps onto DDS:

* topics ``rt/NAME/diff_drive_controller/odom`` and ``rt/NAME/diff_drive_controller/cmd_vel``
  (ROS topic ``/x`` = DDS topic ``rt/x``);
* types named as rosidl_typesupport names them, ``nav_msgs::msg::dds_::Odometry_`` and
  ``geometry_msgs::msg::dds_::TwistStamped_`` (the ``typename`` of cyclonedds.idl), @final,
  keyless, in plain CDR (XCDR1: rmw_fastrtps writes and reads only that, qos.cpp);
* reliable, volatile, keep-last 10 on both (``--odom-qos best_effort`` for the writer);
  ``--representation xcdr2`` offers and requests XCDR2 only (what rmw_fastrtps does not read).

Discovery stays on loopback: unless ``CYCLONEDDS_URI`` is set, :func:`loopback_config` is used
(lo only, no multicast, unicast SPDP to 127.0.0.1 for participant indices 0..31: what
rmw_fastrtps does for ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, whose participants listen on
no multicast and probe 127.0.0.1 for 32 participant ports), domain ``ROS_DOMAIN_ID``.
Fast DDS's LOCALHOST participants announce the host's other addresses too (eth0's here, seen
in Cyclone's discovery trace), so Cyclone sends to those: packets to the host's own
addresses stay in the host.

The report adds ``vendor`` (``cyclonedds``), ``received`` (every TwistStamped taken), the
ages at arrival (now minus header.stamp, s) ``age_first``, ``age_median``, ``age_max`` and
``late`` (``[s after the first, age]`` of the first 20 that were 0.1 s old or more), and
``first_at`` / ``last_at`` (wall s of the first and the last received) and ``matched_at``
(wall s when its cmd_vel reader first matched a writer, polled at every wake-up).

    python test/fleet/cyclone_base.py --name robot1 --report /tmp/robot1.json
"""

# no `from __future__ import annotations`: cyclonedds.idl reads the field types at run time
import json
import os
import signal
import statistics
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.idl.types import array, float64, int32, uint32  # noqa: E402
from diff_drive_base import (  # noqa: E402
    NS,
    ZERO_STAMP_WARNING,
    Base,
    make_parser,
    stale_warning,
    write_report,
)

# rmw_fastrtps for LOCALHOST: UDPv4 maxInitialPeersRange = 32 on 127.0.0.1 (participant.cpp);
# the same range both ways, so each side finds the other at any index the other can take.
PARTICIPANT_INDICES = 32


def loopback_config(max_index: int = PARTICIPANT_INDICES - 1) -> str:
    """A Cyclone DDS configuration (for ``CYCLONEDDS_URI``) that stays on loopback and meets
    Fast DDS's LOCALHOST mode: lo only, no multicast (lo has none, and Fast DDS listens on
    none), unicast discovery to 127.0.0.1 at participant indices 0..``max_index``, and a
    participant index of its own (so its unicast discovery port is one of those)."""
    return ("<CycloneDDS><Domain Id=\"any\">"
            "<General><Interfaces><NetworkInterface address=\"127.0.0.1\"/></Interfaces>"
            "<AllowMulticast>false</AllowMulticast></General>"
            "<Discovery><ParticipantIndex>auto</ParticipantIndex>"
            f"<MaxAutoParticipantIndex>{max_index}</MaxAutoParticipantIndex>"
            "<Peers><Peer Address=\"127.0.0.1\"/></Peers></Discovery>"
            "</Domain></CycloneDDS>")


# The ROS 2 messages the base speaks, as cyclonedds IDL structs (@final, keyless by default)
# named as rosidl names them; fields in the .msg order, which is the wire order.

def dds_name(pkg: str, msg: str) -> str:
    """The DDS type name rosidl gives ``pkg/msg/Msg``: ``pkg::msg::dds_::Msg_``."""
    return f"{pkg}::msg::dds_::{msg}_"


@dataclass
class Time(IdlStruct, typename=dds_name("builtin_interfaces", "Time")):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
class Header(IdlStruct, typename=dds_name("std_msgs", "Header")):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class Vector3(IdlStruct, typename=dds_name("geometry_msgs", "Vector3")):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Twist(IdlStruct, typename=dds_name("geometry_msgs", "Twist")):
    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
class TwistStamped(IdlStruct, typename=dds_name("geometry_msgs", "TwistStamped")):
    header: Header = field(default_factory=Header)
    twist: Twist = field(default_factory=Twist)


@dataclass
class Point(IdlStruct, typename=dds_name("geometry_msgs", "Point")):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Quaternion(IdlStruct, typename=dds_name("geometry_msgs", "Quaternion")):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
class Pose(IdlStruct, typename=dds_name("geometry_msgs", "Pose")):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class PoseWithCovariance(IdlStruct, typename=dds_name("geometry_msgs", "PoseWithCovariance")):
    pose: Pose = field(default_factory=Pose)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class TwistWithCovariance(IdlStruct,
                          typename=dds_name("geometry_msgs", "TwistWithCovariance")):
    twist: Twist = field(default_factory=Twist)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class Odometry(IdlStruct, typename=dds_name("nav_msgs", "Odometry")):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)


def main(argv: list[str] | None = None) -> int:
    ap = make_parser()
    ap.add_argument("--representation", choices=("xcdr1", "xcdr2"), default="xcdr1",
                    help="data representation of both endpoints (xcdr2: what rmw_fastrtps "
                         "does not read, to see the mismatch)")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    # before the library reads it (at the first participant)
    os.environ.setdefault("CYCLONEDDS_URI", loopback_config())
    from cyclonedds.core import Policy, Qos, ReadCondition, SampleState, WaitSet
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.pub import DataWriter
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration

    stop = threading.Event()

    def on_signal(signum: int, frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)

    x0, y0, yaw0 = (float(v) for v in args.start.split(","))
    base = Base(args.cmd_vel_timeout, args.v_max, args.w_max, args.a_max, (x0, y0, yaw0))
    domain = int(os.environ.get("ROS_DOMAIN_ID", "0"))
    ns = f"{args.name}/diff_drive_controller"
    representation = Policy.DataRepresentation(
        use_cdrv0_representation=args.representation == "xcdr1",
        use_xcdrv2_representation=args.representation == "xcdr2")
    reliable = Qos(Policy.Reliability.Reliable(duration(seconds=1)),
                   Policy.Durability.Volatile, Policy.History.KeepLast(10), representation)
    odom_qos = reliable if args.odom_qos != "best_effort" else Qos(
        Policy.Reliability.BestEffort, Policy.Durability.Volatile, Policy.History.KeepLast(10),
        representation)

    participant = DomainParticipant(domain)
    odom_writer = DataWriter(participant, Topic(participant, f"rt/{ns}/odom", Odometry),
                             qos=odom_qos)
    cmd_reader = DataReader(participant, Topic(participant, f"rt/{ns}/cmd_vel", TwistStamped),
                            qos=reliable)
    waitset = WaitSet(participant)
    waitset.attach(ReadCondition(cmd_reader, SampleState.Any))

    report_path = Path(args.report) if args.report else None
    ages: list[float] = []
    arrivals: list[float] = []  # wall s of the first and the last command received
    late: list[list[float]] = []  # [s after the first, age] of commands 0.1 s old or more
    matched_at: float | None = None  # wall s when the reader first matched a writer
    said_zero = False
    last_stale_warning = -1.0

    def report() -> dict[str, object]:
        return base.report() | {
            "received": len(ages), "vendor": "cyclonedds",
            "age_first": ages[0] if ages else None, "age_max": max(ages) if ages else None,
            "age_median": statistics.median(ages) if ages else None,
            "first_at": arrivals[0] if arrivals else None,
            "last_at": arrivals[-1] if arrivals else None, "late": late[:20],
            "matched_at": matched_at}

    def on_cmd(msg) -> None:  # noqa: ANN001
        nonlocal said_zero, last_stale_warning
        stamp = msg.header.stamp.sec * NS + msg.header.stamp.nanosec
        now = time.time_ns()
        ages.append((now - stamp) / NS)
        arrivals[1:] = [now / NS]  # [first, last]: the first one is both
        if ages[-1] >= 0.1:
            late.append([round(now / NS - arrivals[0], 3), round(ages[-1], 3)])
        if stamp == 0 and not said_zero:
            said_zero = True
            print(f"[WARN] [{now / NS:.9f}] [{ns}]: {ZERO_STAMP_WARNING}", file=sys.stderr,
                  flush=True)
        if not base.receive(msg.twist.linear.x, msg.twist.angular.z, stamp, now):
            t = time.monotonic()
            if t - last_stale_warning >= 1.0:  # throttled as the controller's (1 s)
                last_stale_warning = t
                print(f"[WARN] [{now / NS:.9f}] [{ns}]: "
                      f"{stale_warning(stamp, now, args.cmd_vel_timeout)}",
                      file=sys.stderr, flush=True)

    prefix = f"{args.name}/"
    dt = 1.0 / args.rate
    print(f"[INFO] [{time.time():.9f}] [{ns}]: diff_drive_controller stand-in on Cyclone DDS "
          f"(domain {domain}): rt/{ns}/cmd_vel (TwistStamped, cmd_vel_timeout "
          f"{args.cmd_vel_timeout:g} s) -> rt/{ns}/odom ({prefix}odom -> {prefix}base_link, "
          f"{args.odom_qos}, {args.rate:g} Hz)", file=sys.stderr, flush=True)
    next_tick = next_report = time.monotonic()
    last_tick: float | None = None
    try:
        while not stop.is_set():
            wait = next_tick - time.monotonic()
            if wait > 0:
                waitset.wait(duration(seconds=wait))
            if matched_at is None and cmd_reader.get_subscription_matched_status().current_count:
                matched_at = time.time()
            for msg in cmd_reader.take(N=100):
                if isinstance(msg, TwistStamped):  # not an invalid sample (writer gone)
                    on_cmd(msg)
            t = time.monotonic()
            if t < next_tick:
                continue
            next_tick = max(next_tick + dt, t)  # behind (a loaded machine): no burst
            now = time.time_ns()
            # the period since the last update (as ros2_control passes it): a late tick
            # loses no distance
            base.update(now, t - last_tick if last_tick is not None else dt)
            last_tick = t
            qz, qw = base.orientation()
            sec, nanosec = divmod(now, NS)
            odom = Odometry()
            odom.header.stamp = Time(sec=sec, nanosec=nanosec)
            odom.header.frame_id = prefix + "odom"
            odom.child_frame_id = prefix + "base_link"
            odom.pose.pose.position.x, odom.pose.pose.position.y = base.x, base.y
            odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = qz, qw
            odom.twist.twist.linear.x, odom.twist.twist.angular.z = base.v, base.w
            odom_writer.write(odom)
            if t >= next_report:
                next_report = t + 1.0
                write_report(report_path, report())
    finally:
        write_report(report_path, report())
        print(json.dumps(report()), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
