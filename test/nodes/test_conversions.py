"""Message <-> array conversions: exact round trips and the checks on incoming messages."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytestmark = pytest.mark.ros

SCENE = """\
name: conv
robots:
  - {name: a, start: [0.0, 0.0, 0.0], goal: [30.0, 0.0], master: true}
obstacles:
  - box: {center: [10.0, 4.0], size: [2.0, 1.0], yaw: 0.3}
  - circle: {center: [15.0, -2.0], radius: 1.5}
  - polygon: [[20.0, 0.0], [22.0, 0.0], [21.0, 2.0]]
  - circle: {center: [25.0, 3.0], radius: 0.5}
"""


def _scenario():
    from apf_multi.core.scenario import parse_scenario_text

    return parse_scenario_text(SCENE, "conv.yaml")


def test_obstacles_round_trip_exactly_in_spec_order() -> None:
    from visualization_msgs.msg import Marker

    from apf_multi.nodes import conversions as conv

    s = _scenario()
    msg = conv.obstacles_to_markers(s.obstacles, s.obstacle_specs, "odom")
    assert [m.id for m in msg.markers] == [0, 1, 2, 3]
    assert [m.type for m in msg.markers] == [Marker.LINE_STRIP, Marker.CYLINDER,
                                             Marker.LINE_STRIP, Marker.CYLINDER]
    circle = msg.markers[1]
    assert (circle.ns, circle.scale.x, circle.scale.y, circle.scale.z) == ("circles", 3.0,
                                                                           3.0, 1.0)
    strip = msg.markers[0]
    assert strip.ns == "polygons" and strip.points[0] == strip.points[-1]
    assert all(m.header.frame_id == "odom" and m.color.a > 0 for m in msg.markers)
    back = conv.markers_to_obstacles(msg, "odom")
    for field in ("circle_centers", "circle_radii", "polygon_vertices", "polygon_sizes"):
        assert np.array_equal(getattr(back, field), getattr(s.obstacles, field)), field


def test_no_obstacles_is_deleteall_and_an_empty_array_is_refused() -> None:
    from visualization_msgs.msg import Marker, MarkerArray

    from apf_multi.core.geometry import Obstacles
    from apf_multi.nodes import conversions as conv

    msg = conv.obstacles_to_markers(Obstacles(), (), "odom")
    assert [m.action for m in msg.markers] == [Marker.DELETEALL]
    assert conv.markers_to_obstacles(msg, "odom").count == 0
    with pytest.raises(conv.BadMessage, match="empty"):
        conv.markers_to_obstacles(MarkerArray(), "odom")


@pytest.mark.parametrize("damage", ["nan", "inf", "frame", "concave", "few", "scale", "type"])
def test_bad_obstacle_messages_are_refused(damage: str) -> None:
    from geometry_msgs.msg import Point
    from visualization_msgs.msg import Marker

    from apf_multi.nodes import conversions as conv

    s = _scenario()
    msg = conv.obstacles_to_markers(s.obstacles, s.obstacle_specs, "odom")
    strip, circle = msg.markers[0], msg.markers[1]
    if damage == "nan":
        circle.pose.position.y = math.nan
    elif damage == "inf":
        strip.points[1].x = math.inf
    elif damage == "frame":
        circle.header.frame_id = "map"
    elif damage == "concave":
        strip.points = [Point(x=x, y=y) for x, y in
                        [(0, 0), (4, 0), (1, 1), (0, 4), (0, 0)]]
    elif damage == "few":
        strip.points = strip.points[:2]
    elif damage == "scale":
        circle.scale.y = 2 * circle.scale.x
    else:
        circle.type = Marker.SPHERE
    with pytest.raises(conv.BadMessage):
        conv.markers_to_obstacles(msg, "odom")


def test_robot_poses_cdr_is_a_real_pose_array() -> None:
    from geometry_msgs.msg import PoseArray
    from rclpy.serialization import deserialize_message, serialize_message

    from apf_multi.core.runner import observe
    from apf_multi.nodes import conversions as conv

    rng = np.random.default_rng(1)
    for n, frame in [(0, "odom"), (1, "map"), (7, "o"), (50, "odom_frame")]:
        pose = rng.normal(size=(n, 3)) * [10, 10, 3]
        data = conv.pose_array_cdr(pose, 12_345_678_901, frame)
        msg = deserialize_message(data, PoseArray)
        assert msg.header.frame_id == frame and len(msg.poses) == n
        assert conv.stamp_to_ns(msg.header.stamp) == 12_345_678_901
        for blob in (data, serialize_message(msg)):
            stamp, got_frame, got = conv.pose_array_from_cdr(blob)
            assert (stamp, got_frame) == (12_345_678_901, frame)
            assert np.array_equal(got, observe(pose)), "heading as a subscriber decodes it"
    bad = conv.pose_array_cdr(np.array([[math.nan, 0.0, 0.0]]), 0, "odom")
    with pytest.raises(conv.BadMessage):
        conv.pose_array_from_cdr(bad)
    with pytest.raises(conv.BadMessage):
        conv.pose_array_from_cdr(data[:-9])


def test_odometry_and_commands_are_checked() -> None:
    """The wire layer's raw decoders on rclpy's own serialization (another CDR writer)."""
    from geometry_msgs.msg import Twist, TwistStamped
    from rclpy.serialization import serialize_message

    from apf_multi.core.frames import yaw_to_quaternion
    from apf_multi.core.runner import observe
    from apf_multi.nodes import conversions as conv

    def odom(msg):
        return serialize_message(msg)

    msg = conv.make_odometry("r1", "odom")
    conv.fill_odometry(msg, 1_500_000_000, 1.0, 2.0, 0.0, 1.0, 0.5, -0.25)
    o = conv.odometry_from_cdr(odom(msg), "odom")
    assert (o.stamp_ns, o.x, o.y, o.yaw, o.v, o.w) == (1_500_000_000, 1.0, 2.0, 0.0, 0.5, -0.25)
    assert msg.child_frame_id == "r1/base_link"
    yaw = 2.5
    _, _, qz, qw = yaw_to_quaternion(yaw)
    conv.fill_odometry(msg, 0, 0.0, 0.0, float(qz), float(qw), 0.0, 0.0)
    assert conv.odometry_from_cdr(odom(msg)).yaw == observe(np.array([[0.0, 0.0, yaw]]))[0, 2]
    with pytest.raises(conv.BadMessage, match="frame"):
        conv.odometry_from_cdr(odom(msg), "map")
    for field, value in [("x", math.nan), ("y", math.inf), ("x", 1e7)]:
        bad = conv.make_odometry("r1", "odom")
        setattr(bad.pose.pose.position, field, value)
        with pytest.raises(conv.BadMessage):
            conv.odometry_from_cdr(odom(bad))
    zero_q = conv.make_odometry("r1", "odom")
    zero_q.pose.pose.orientation.w = 0.0
    with pytest.raises(conv.BadMessage, match="quaternion"):
        conv.odometry_from_cdr(odom(zero_q))

    cmd = Twist()
    cmd.linear.x, cmd.angular.z = 0.7, -0.2
    assert conv.command_from_cdr(serialize_message(cmd), False) == (0.7, -0.2, None)
    stamped = TwistStamped()
    stamped.header.frame_id = "r1/base_link"
    stamped.twist.linear.x, stamped.twist.angular.z = 0.7, -0.2
    conv.set_stamp(stamped.header.stamp, 42)
    assert conv.command_from_cdr(serialize_message(stamped), True) == (0.7, -0.2, 42)
    for value in (math.nan, math.inf, -1e4):
        cmd.angular.z = value
        with pytest.raises(conv.BadMessage):
            conv.command_from_cdr(serialize_message(cmd), False)
    with pytest.raises(conv.BadMessage, match="frame"):
        conv.goal_values(conv.make_goal(1.0, 2.0, "map"), "odom")
    assert conv.goal_values(conv.make_goal(1.0, 2.0, "odom"), "odom") == (1.0, 2.0)


def test_decoded_odometry_heading_is_the_cores_observed_heading_bit_for_bit() -> None:
    """A planner's heading from odometry CDR equals :func:`observed_yaw`, the heading the
    headless runner plans with, in every bit (``math.atan2`` differs for ~7 % of them)."""
    from apf_multi.bag.messages import odometry
    from apf_multi.core.frames import observed_yaw
    from apf_multi.nodes.conversions import odometry_from_cdr

    yaws = np.random.default_rng(5).uniform(-math.pi, math.pi, 2000)
    got = np.array([odometry_from_cdr(odometry(0, 1.0, 2.0, float(y), 0.0, 0.0)).yaw
                    for y in yaws])
    assert np.array_equal(got, observed_yaw(yaws))
