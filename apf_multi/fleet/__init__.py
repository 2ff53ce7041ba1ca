"""A real fleet, without ROS: the fleet file (:mod:`.fleetfile`), planar frames
(:mod:`.se2`), the one input-stream rule (:mod:`.streams`), the planner's decisions
(:mod:`.planner`), the supervisor's (:mod:`.supervisor`) and health statuses
(:mod:`.health`). The nodes in :mod:`apf_multi.nodes` subscribe, call these, and publish."""

from apf_multi.fleet.fleetfile import FleetConfig, RobotWiring, load_fleet, parse_fleet

__all__ = ["FleetConfig", "RobotWiring", "load_fleet", "parse_fleet"]
