"""The apf_multi graph as separate processes (for a real ROS 2 Jazzy install).

    ros2 launch apf_multi apf_multi.launch.py [scenario:=FILE] [real_time_factor:=0.0]
        [supervisor:=true] [record:=true] [cmd_vel_stamped:=false] [simulator:=true]

Starts the bare simulator (the ``sim`` executable with its hosted nodes off), one
``planner`` per robot of the scenario in namespace ``/NAME``, the master's ``supervisor``
(the master's planner then publishes ``/MASTER/cmd_vel_nav``) and the ``recorder``.
``simulator:=false`` leaves out the simulator, so the planners and the supervisor drive
real robots whose bases take ``/NAME/cmd_vel`` and publish ``/NAME/odom`` in the shared
``odom`` frame (remap or set the planners' topic parameters otherwise).

The robots are read from the scenario when the launch file runs (an OpaqueFunction), so
the planners match the simulator's robots. The executable ``sim`` with its defaults is the
one-process form of the same graph.
"""

from __future__ import annotations

import os

from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

PACKAGE = "apf_multi"


def _default_scenario() -> str:
    from ament_index_python.packages import get_package_share_directory

    return os.path.join(get_package_share_directory(PACKAGE), "config", "case2.yaml")


def _truthy(text: str) -> bool:
    return text.strip().lower() in ("1", "true", "yes", "on")


def _nodes(context, *args, **kwargs):
    from apf_multi.core.scenario import load_scenario
    from apf_multi.nodes.bringup import escape_roles, neighbour_radius

    arg = {name: LaunchConfiguration(name).perform(context) for name in (
        "scenario", "real_time_factor", "supervisor", "record", "cmd_vel_stamped",
        "simulator", "control_rate")}
    scenario = load_scenario(arg["scenario"])
    rtf = float(arg["real_time_factor"])
    stamped = _truthy(arg["cmd_vel_stamped"])
    master = scenario.master_index
    # paper: the supervisor node; vmin_all, vortex, vortex_follow: inside every planner
    strategy, supervised = escape_roles(scenario, _truthy(arg["supervisor"]))
    simulated = _truthy(arg["simulator"])
    common = {"scenario": arg["scenario"], "cmd_vel_stamped": stamped,
              "use_sim_time": simulated}
    actions = []
    if simulated:
        actions.append(Node(
            # no name=: launch_ros's __node remap would rename every node of the process
            package=PACKAGE, executable="sim", output="screen",
            parameters=[{"scenario": arg["scenario"], "cmd_vel_stamped": stamped,
                         "real_time_factor": rtf, "planners": False, "supervisor": False,
                         "record": False, "exit_when_done": False}]))
    for i, name in enumerate(scenario.names):
        actions.append(Node(
            package=PACKAGE, executable="planner", name="planner", namespace=name,
            output="screen",
            parameters=[common | {
                "robot": name,
                "strategy": strategy,
                "lockstep": rtf == 0.0,
                "cmd_vel_topic": "cmd_vel_nav" if supervised and i == master else "cmd_vel",
                "control_rate": float(arg["control_rate"]),
                "neighbour_radius": neighbour_radius(scenario),
                "robot_poses_topic": "/robot_poses" if simulated else "",
            }]))
    if supervised:
        actions.append(Node(package=PACKAGE, executable="supervisor", name="supervisor",
                            output="screen", parameters=[common]))
    if _truthy(arg["record"]):
        actions.append(Node(package=PACKAGE, executable="recorder", name="recorder",
                            output="screen",
                            parameters=[common | {"supervisor": supervised
                                                  or strategy != "none"}]))
    return actions


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        DeclareLaunchArgument("scenario", default_value=_default_scenario(),
                              description="scenario YAML file"),
        DeclareLaunchArgument("real_time_factor", default_value="1.0",
                              description="sim seconds per wall second; 0 = lockstep"),
        DeclareLaunchArgument("supervisor", default_value="true",
                              description="run the master's supervisor"),
        DeclareLaunchArgument("record", default_value="true",
                              description="record a bag"),
        DeclareLaunchArgument("cmd_vel_stamped", default_value="false",
                              description="TwistStamped instead of Twist on cmd_vel"),
        DeclareLaunchArgument("simulator", default_value="true",
                              description="run the simulator (false: real robots)"),
        DeclareLaunchArgument("control_rate", default_value="20.0",
                              description="planner commands per second"),
        OpaqueFunction(function=_nodes),
    ])
