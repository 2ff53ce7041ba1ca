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
the planners match the simulator's robots. The nodes and their parameters are
:func:`apf_multi.nodes.graph.node_specs`, the list the executable ``sim`` hosts in one
process: the same graph either way.
"""

from __future__ import annotations

import os
from collections.abc import Mapping

try:
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    from launch import LaunchDescription
except ImportError:  # no launch (the PyPI wheels): node_specs_for() still imports
    DeclareLaunchArgument = OpaqueFunction = LaunchConfiguration = Node = None
    LaunchDescription = None

PACKAGE = "apf_multi"


def _default_scenario() -> str:
    from ament_index_python.packages import get_package_share_directory

    return os.path.join(get_package_share_directory(PACKAGE), "config", "case2.yaml")


LAUNCH_ARGUMENTS = ("scenario", "real_time_factor", "supervisor", "record", "cmd_vel_stamped",
                    "simulator", "control_rate", "lockstep_timeout")
"""The ``sim`` parameters (apf_multi.nodes.graph.GRAPH_PARAMS) offered as launch arguments,
with the same defaults and descriptions."""


def node_specs_for(arguments: Mapping[str, str]) -> list:
    """The nodes to launch for these launch arguments (text, as given on the command line):
    :func:`apf_multi.nodes.graph.node_specs` of the scenario."""
    from apf_multi.core.scenario import load_scenario
    from apf_multi.nodes.graph import GraphOptions, node_specs

    simulated = GraphOptions.from_text({"simulator": arguments["simulator"]}).simulator
    # a launched simulator runs until Ctrl-C; the other nodes follow its /clock, and with
    # real robots (simulator:=false) there is no /robot_poses
    options = GraphOptions.from_text(arguments, exit_when_done=False,
                                     use_sim_time=simulated, robot_poses=simulated)
    return node_specs(load_scenario(arguments["scenario"]), options)


def _nodes(context, *args, **kwargs):
    arguments = {name: LaunchConfiguration(name).perform(context) for name in LAUNCH_ARGUMENTS}
    return [Node(package=PACKAGE, executable=spec.executable, name=spec.name,
                 namespace=spec.namespace or None, output="screen",
                 parameters=[dict(spec.parameters)], remappings=list(spec.remappings))
            for spec in node_specs_for(arguments)]


def generate_launch_description() -> LaunchDescription:
    from apf_multi.nodes.graph import GRAPH_PARAMS

    params = {p.name: p for p in GRAPH_PARAMS}
    defaults = {name: str(params[name].default).lower()
                if isinstance(params[name].default, bool) else str(params[name].default)
                for name in LAUNCH_ARGUMENTS} | {"scenario": _default_scenario()}
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=defaults[name],
                                description=params[name].description)
          for name in LAUNCH_ARGUMENTS),
        OpaqueFunction(function=_nodes),
    ])
