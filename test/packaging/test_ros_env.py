"""The ROS 2 Jazzy Python stack of the dev env works, confined to this host and domain."""

from __future__ import annotations

import os

import pytest


@pytest.mark.ros
def test_rclpy_node_sees_its_own_topic() -> None:
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor

    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('apf_env_probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    try:
        executor.add_node(node)
        received = []
        node.create_subscription(Odometry, 'probe_odom', received.append, 10)
        publisher = node.create_publisher(Odometry, 'probe_odom', 10)
        # Wait on the executor (bounded), not on sleeps: publish until the message is back.
        for _ in range(100):
            publisher.publish(Odometry())
            executor.spin_once(timeout_sec=0.05)
            if received:
                break
        assert received, 'no Odometry came back over the local DDS loop within ~5 s'
        topics = dict(node.get_topic_names_and_types())
        assert topics['/probe_odom'] == ['nav_msgs/msg/Odometry']
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)


@pytest.mark.ros
def test_ament_index_sees_the_message_packages() -> None:
    from ament_index_python.packages import get_package_share_directory

    for package in ('geometry_msgs', 'nav_msgs', 'sensor_msgs', 'visualization_msgs',
                    'rosgraph_msgs', 'std_msgs', 'rcl_interfaces'):
        assert os.path.isfile(os.path.join(get_package_share_directory(package), 'package.xml'))
