"""Parameters: descriptors, ranges, read-only, refusals with a reason (``ros2 param set``
semantics, through the parameter service), int -> double coercion and --params-file."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest
from nodes_util import Ros

pytestmark = pytest.mark.ros


def _param(name, value):
    from rclpy.parameter import Parameter

    return Parameter(name, value=value)


def _set(ros: Ros, client, **values):
    """Set through the node's SetParameters service, as `ros2 param set` does."""
    from rclpy.parameter import Parameter

    future = client.set_parameters([Parameter(k, value=v) for k, v in values.items()])
    assert ros.wait(future.done, timeout=10)
    return future.result().results


def test_param_set_semantics(ros) -> None:
    from rcl_interfaces.msg import ParameterType
    from rclpy.parameter_client import AsyncParameterClient

    from apf_multi.nodes.planner import PlannerNode

    planner = ros.add(PlannerNode(namespace="/ps", context=ros.context, parameter_overrides=[
        _param("goal_x", 1.0), _param("goal_y", 2.0), _param("wait_for_obstacles", False)]))
    client = AsyncParameterClient(ros.node("ps_client"), "/ps/planner")
    assert ros.wait(lambda: client.services_are_ready(), timeout=10)

    # out of a descriptor's range: rclpy's own reason; what a range cannot say (zero for a
    # gain that must be positive, inf for an optional goal): this package's callback
    refused = {
        "k_att": (-1.0, "k_att out of range"),
        "odom_timeout": (math.nan, "odom_timeout out of range"),
        "eta_robot": (0.0, "eta_robot: must be > 0"),
        "goal_x": (math.inf, "goal_x: must be finite"),
        "radius": (2.0, "read-only"),
        "lockstep": (True, "read-only"),
    }
    for name, (value, reason) in refused.items():
        [result] = _set(ros, client, **{name: value})
        assert not result.successful, name
        assert reason in result.reason, (name, result.reason)
    assert planner.gains.k_att == 1.0 and planner.radii[planner.me] == 1.0

    [ok] = _set(ros, client, k_att=3)  # an integer for a double: accepted as 3.0
    assert ok.successful, ok.reason
    assert planner.gains.k_att == 3.0 and isinstance(planner.gains.k_att, float)
    [ok] = _set(ros, client, goal_x=-4.5)
    assert ok.successful and planner.goal.tolist() == [-4.5, 2.0]

    desc = planner.describe_parameter("k_att")
    assert desc.description and desc.floating_point_range[0].from_value == 0.0
    assert desc.type == ParameterType.PARAMETER_DOUBLE and not desc.read_only
    assert planner.describe_parameter("radius").read_only
    assert planner.describe_parameter("control_rate").additional_constraints


def test_refused_start_up_value_is_a_usage_error(ros) -> None:
    from apf_multi.errors import UsageError
    from apf_multi.nodes.planner import PlannerNode
    from apf_multi.nodes.simulator import SimulatorNode

    with pytest.raises(UsageError, match="lockstep_timeout: must be > 0"):
        SimulatorNode(context=ros.context, parameter_overrides=[
            _param("lockstep_timeout", 0.0)])
    with pytest.raises(UsageError, match="odom_reliability: must be one of"):
        PlannerNode(namespace="/su", context=ros.context, parameter_overrides=[
            _param("odom_reliability", "maybe")])
    with pytest.raises(UsageError, match="robot"):
        PlannerNode(namespace="/su", context=ros.context, parameter_overrides=[
            _param("robot", "not a name")])


def test_params_file(tmp_path) -> None:
    from apf_multi.nodes.planner import PlannerNode

    good = tmp_path / "good.yaml"
    good.write_text("/pf/planner:\n  ros__parameters:\n    goal_x: 3\n    goal_y: -1.5\n"
                    "    k_att: 2.5\n    control_rate: 10\n", encoding="utf-8")
    ros = Ros(["--ros-args", "--params-file", str(good)])
    try:
        planner = ros.add(PlannerNode(namespace="/pf", context=ros.context))
        assert planner.goal.tolist() == [3.0, -1.5]
        assert planner.gains.k_att == 2.5 and planner.p["control_rate"] == 10.0
    finally:
        ros.close()

    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    k_att: -2.0\n", encoding="utf-8")
    result = subprocess.run(
        [sys.executable, "-m", "apf_multi.nodes.planner", "--ros-args", "--params-file",
         str(bad), "-r", "__ns:=/pf"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stderr
    assert "error:" in result.stderr and "k_att" in result.stderr
    assert "Traceback" not in result.stderr


def test_fleet_or_scenario_not_both_and_the_fleets_scenario(ros) -> None:
    """Planner and supervisor take a fleet file or a scenario (a fleet file is one): both
    is a usage error naming the node; a fleet alone gives its scenario; a scenario alone
    is read from its file."""
    from pathlib import Path

    from apf_multi.nodes.params import ParameterError
    from apf_multi.nodes.planner import PlannerNode
    from apf_multi.nodes.supervisor import SupervisorNode

    config = Path(__file__).resolve().parents[2] / "config"
    fleet = _param("fleet", str(config / "fleets" / "diff_drive.yaml"))
    case = _param("scenario", str(config / "case1.yaml"))
    # each case its own node name
    cases = [(PlannerNode, {"namespace": "/robot2", "node_name": "both"}, "/robot2/both",
              {"namespace": "/robot1"}, {"namespace": "/robot2"}),
             (SupervisorNode, {"node_name": "sup_both"}, "/sup_both", {"node_name": "sup_fleet"},
              {"node_name": "sup_case"})]
    for make, both, name, with_fleet, with_case in cases:
        with pytest.raises(ParameterError, match=f"{name}: give fleet or scenario, not both"):
            make(context=ros.context, parameter_overrides=[fleet, case], **both)
        # (one node at a time: the fleet's commands are TwistStamped, case1's Twist)
        node = make(context=ros.context, parameter_overrides=[fleet], **with_fleet)
        assert node.fleet is not None and node.scenario is node.fleet.scenario
        node.destroy_node()
        node = make(context=ros.context, parameter_overrides=[case], **with_case)
        assert node.fleet is None and node.scenario.source.endswith("case1.yaml")
        node.destroy_node()


def test_a_planner_strategy_over_a_fleet_whose_supervisor_boosts_is_warned(ros, monkeypatch
                                                                            ) -> None:
    """`-p strategy:=vortex_follow` over a fleet file whose supervisor runs `paper` leaves
    the supervisor boosting the master's commands too: the planner says so, once, with
    what to set in the file; the file's own strategy draws no warning. Broken once (the
    warning dropped): fails."""
    from pathlib import Path

    from apf_multi.nodes.planner import PlannerNode

    said: list[str] = []

    class Logger:
        def __init__(self, real):
            self.real = real

        def warning(self, message, *args, **kwargs):
            said.append(message)
            return self.real.warning(message)

        def __getattr__(self, name):
            return getattr(self.real, name)

    real = PlannerNode.get_logger
    monkeypatch.setattr(PlannerNode, "get_logger", lambda self: Logger(real(self)))
    fleet = _param("fleet", str(Path(__file__).resolve().parents[2] / "config" / "fleets"
                                / "diff_drive.yaml"))
    node = PlannerNode(context=ros.context, parameter_overrides=[fleet], namespace="/robot1",
                       node_name="own_strategy")
    node.destroy_node()
    assert not [m for m in said if "overrides" in m]
    node = PlannerNode(context=ros.context, namespace="/robot1", node_name="override",
                       parameter_overrides=[fleet, _param("strategy", "vortex_follow")])
    node.destroy_node()
    warned = [m for m in said if "overrides" in m]
    assert len(warned) == 1 and "supervisor still runs paper" in warned[0]
    assert "supervisor: {strategy: vortex_follow}" in warned[0]
