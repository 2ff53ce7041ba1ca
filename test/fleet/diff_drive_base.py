"""A robot base that behaves as Jazzy's ros2_control ``diff_drive_controller`` does, in a
process of its own, for the fleet end-to-end tests (no ros2_control here).

From ros2_controllers (jazzy) ``diff_drive_controller/src/diff_drive_controller.cpp`` and
``diff_drive_controller_parameter.yaml``:

* node ``diff_drive_controller`` in namespace ``/NAME``: subscribes ``~/cmd_vel``
  (``geometry_msgs/TwistStamped``, ``SystemDefaultsQoS``), publishes ``~/odom``
  (``nav_msgs/Odometry``, ``SystemDefaultsQoS``), so ``/NAME/diff_drive_controller/cmd_vel``
  and ``/NAME/diff_drive_controller/odom``;
* a command whose ``header.stamp`` is ``cmd_vel_timeout`` (0.5 s) or more older than the
  node's clock when it arrives is ignored ("Ignoring the received message ... older than the
  current time"); a zero stamp is taken as now (warned once);
* every update: if the last accepted command's stamp is more than ``cmd_vel_timeout`` old,
  brake (zero), else drive it (NaN commands are not applied);
* odometry at ``publish_rate`` (50 Hz), frame ``NAME/odom``, child ``NAME/base_link``
  (``tf_frame_prefix_enable`` true, the prefix being the namespace), starting at (0, 0, 0);
  twist = the velocity driven (``open_loop``-style: the commanded one after the limits).

Here: unicycle kinematics at ``--rate`` Hz (the controller's update and publish rate), wall
clock (``use_sim_time`` false). Optional ``--v-max``, ``--w-max``, ``--a-max`` limits (the
controller's ``linear.x.max_velocity`` etc., NaN = none, its default). ``--odom-qos
best_effort`` publishes odometry best effort (a vendor's base that does). ``--start X,Y,YAW``
starts the odometry elsewhere (a base restarted where it stood).

It counts the commands it accepted and the ones it ignored as stale, and writes them as JSON
to ``--report FILE`` (every second and at exit: ``accepted``, ``first_accepted_ns`` (its
clock when it took the first) and ``first_accepted_stamp_ns`` (that command's stamp),
``stale``, ``zero_stamp``,
``nan``, ``stale_after_start`` = stale ones after the first accepted command, ``pose``), and
prints them at exit. Ctrl-C or SIGTERM: exit 0.

    python test/fleet/diff_drive_base.py --name robot1 --report /tmp/robot1.json
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import signal
import sys
import threading
from pathlib import Path

NS = 1_000_000_000


def parse_args(argv: list[str]) -> argparse.Namespace:
    return make_parser().parse_args(argv)


def make_parser() -> argparse.ArgumentParser:
    """The controller's options (cyclone_base.py adds its own)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--name", required=True, help="robot name = namespace")
    ap.add_argument("--rate", type=float, default=50.0, help="update/publish rate (Hz)")
    ap.add_argument("--cmd-vel-timeout", type=float, default=0.5,
                    help="s; 0 disables (as the controller's parameter)")
    ap.add_argument("--v-max", type=float, default=math.nan)
    ap.add_argument("--w-max", type=float, default=math.nan)
    ap.add_argument("--a-max", type=float, default=math.nan)
    ap.add_argument("--odom-qos", choices=("system_default", "reliable", "best_effort"),
                    default="system_default")
    ap.add_argument("--start", default="0,0,0", help="X,Y,YAW in its odom frame")
    ap.add_argument("--report", default="", help="JSON counts file")
    return ap


class Base:
    """The controller's state and rules, without ROS (times in integer ns)."""

    def __init__(self, timeout: float, v_max: float, w_max: float, a_max: float,
                 start: tuple[float, float, float]) -> None:
        self.timeout_ns = int(round(timeout * NS))
        self.v_max, self.w_max, self.a_max = v_max, w_max, a_max
        self.x, self.y, self.yaw = start
        self.v = self.w = 0.0
        self.cmd: tuple[float, float, int] | None = None  # v, w, stamp of the last accepted
        self.accepted = self.stale = self.zero_stamp = self.nan = 0
        self.stale_after_start = 0
        self.first_accepted_ns: int | None = None  # when the first command was taken ...
        self.first_accepted_stamp_ns: int | None = None  # ... and its stamp

    def receive(self, v: float, w: float, stamp_ns: int, now_ns: int) -> bool:
        """A TwistStamped arrived: keep it unless it is ``cmd_vel_timeout`` old."""
        if stamp_ns == 0:
            self.zero_stamp += 1
            stamp_ns = now_ns
        if self.timeout_ns == 0 or now_ns - stamp_ns < self.timeout_ns:
            self.cmd = (v, w, stamp_ns)
            self.accepted += 1
            if self.first_accepted_ns is None:
                self.first_accepted_ns, self.first_accepted_stamp_ns = now_ns, stamp_ns
            return True
        self.stale += 1
        if self.accepted:
            self.stale_after_start += 1
        return False

    def update(self, now_ns: int, dt: float) -> None:
        """One controller update: brake on a timed-out command, apply limits, integrate."""
        v = w = 0.0
        if self.cmd is not None:
            cv, cw, stamp = self.cmd
            if self.timeout_ns and now_ns - stamp > self.timeout_ns:
                v = w = 0.0
            elif math.isfinite(cv) and math.isfinite(cw):
                v, w = cv, cw
            else:
                self.nan += 1
                v, w = self.v, self.w
        if math.isfinite(self.v_max):
            v = max(-self.v_max, min(self.v_max, v))
        if math.isfinite(self.w_max):
            w = max(-self.w_max, min(self.w_max, w))
        if math.isfinite(self.a_max) and dt > 0:
            dv = self.a_max * dt
            v = max(self.v - dv, min(self.v + dv, v))
        # exact unicycle step (the controller's Odometry::integrateExact; midpoint at w ~ 0)
        if abs(w) < 1e-6:
            heading = self.yaw + 0.5 * w * dt
            self.x += v * dt * math.cos(heading)
            self.y += v * dt * math.sin(heading)
        else:
            r = v / w
            yaw1 = self.yaw + w * dt
            self.x += r * (math.sin(yaw1) - math.sin(self.yaw))
            self.y -= r * (math.cos(yaw1) - math.cos(self.yaw))
        self.yaw = math.atan2(math.sin(self.yaw + w * dt), math.cos(self.yaw + w * dt))
        self.v, self.w = v, w

    def report(self) -> dict[str, object]:
        return {"accepted": self.accepted, "first_accepted_ns": self.first_accepted_ns,
                "first_accepted_stamp_ns": self.first_accepted_stamp_ns,
                "stale": self.stale,
                "stale_after_start": self.stale_after_start, "zero_stamp": self.zero_stamp,
                "nan": self.nan, "pose": [self.x, self.y, self.yaw]}

    def orientation(self) -> tuple[float, float]:
        """``(z, w)`` of the yaw's quaternion (x = y = 0)."""
        return math.sin(self.yaw / 2), math.cos(self.yaw / 2)


# What the controller logs, word for word (the tests look for these), and the report file:
# shared with cyclone_base.py, the same base on another DDS vendor.
ZERO_STAMP_WARNING = ("Received TwistStamped with zero timestamp, setting it to current time, "
                      "this message will only be shown once")


def stale_warning(stamp_ns: int, now_ns: int, timeout: float) -> str:
    return (f"Ignoring the received message (timestamp {stamp_ns / NS:.10f}) because it is "
            f"older than the current time by {(now_ns - stamp_ns) / NS:.10f} seconds, which "
            f"exceeds the allowed timeout ({timeout:.4f})")


def write_report(path: Path | None, report: dict[str, object]) -> None:
    """Replace ``path`` atomically with ``report`` as JSON (a reader never sees half)."""
    if path is None:
        return
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(report))
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    import rclpy
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.clock import Clock, ClockType
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_system_default
    from rclpy.signals import SignalHandlerOptions

    stop = threading.Event()

    def on_signal(signum: int, frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    rclpy.init(args=["diff_drive_base"], signal_handler_options=SignalHandlerOptions.NO)
    x0, y0, yaw0 = (float(v) for v in args.start.split(","))
    base = Base(args.cmd_vel_timeout, args.v_max, args.w_max, args.a_max, (x0, y0, yaw0))
    node = Node("diff_drive_controller", namespace=f"/{args.name}")
    prefix = node.get_namespace().strip("/") + "/"
    odom_qos = {"system_default": qos_profile_system_default,
                "reliable": QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE),
                "best_effort": QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT),
                }[args.odom_qos]
    odom_pub = node.create_publisher(Odometry, "~/odom", odom_qos)
    log = node.get_logger()
    said = {"zero": False}

    def now_ns() -> int:
        return int(node.get_clock().now().nanoseconds)

    def on_cmd(msg: TwistStamped) -> None:
        stamp = msg.header.stamp.sec * NS + msg.header.stamp.nanosec
        if stamp == 0 and not said["zero"]:
            said["zero"] = True
            log.warning(ZERO_STAMP_WARNING)
        now = now_ns()
        if not base.receive(msg.twist.linear.x, msg.twist.angular.z, stamp, now):
            log.warning(stale_warning(stamp, now, args.cmd_vel_timeout),
                        throttle_duration_sec=1.0)

    node.create_subscription(TwistStamped, "~/cmd_vel", on_cmd, qos_profile_system_default)
    msg = Odometry()
    msg.header.frame_id = prefix + "odom"
    msg.child_frame_id = prefix + "base_link"
    dt = 1.0 / args.rate
    report_path = Path(args.report) if args.report else None

    def write_base_report() -> None:
        write_report(report_path, base.report())

    steady = Clock(clock_type=ClockType.STEADY_TIME)
    last_tick = [0]

    def tick() -> None:
        # the period since the last update, as ros2_control passes it to the controller's
        # update(): a loaded machine that fires the timer late loses no distance
        now, t = now_ns(), int(steady.now().nanoseconds)
        base.update(now, (t - last_tick[0]) / NS if last_tick[0] else dt)
        last_tick[0] = t
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now, NS)
        msg.pose.pose.position.x, msg.pose.pose.position.y = base.x, base.y
        msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = base.orientation()
        msg.twist.twist.linear.x, msg.twist.twist.angular.z = base.v, base.w
        odom_pub.publish(msg)

    node.create_timer(dt, tick, clock=steady)
    node.create_timer(1.0, write_base_report, clock=steady)
    log.info(f"diff_drive_controller stand-in: {node.get_namespace()}/diff_drive_controller/"
             f"cmd_vel (TwistStamped, cmd_vel_timeout {args.cmd_vel_timeout:g} s) -> "
             f"~/odom ({msg.header.frame_id} -> {msg.child_frame_id}, {args.odom_qos}, "
             f"{args.rate:g} Hz)")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        with contextlib.suppress(ExternalShutdownException):
            while not stop.is_set() and rclpy.ok():
                executor.spin_once(timeout_sec=0.05)
    finally:
        write_base_report()
        print(json.dumps(base.report()), flush=True)
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
