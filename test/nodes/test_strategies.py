"""Escape strategies on the ROS graph: the planner-side ones give the headless results.

``vmin_all``, ``vortex`` and ``vortex_follow`` run inside every robot's planner node
(:meth:`apf_multi.core.fleet.FleetController.step` over the fleet it sees, own row kept). Through
``sim`` in lockstep, a corridor swap (where the paper's rule fails and ``vortex_follow``
brings both robots through) must give the headless summary on every key but wall time.
"""

from __future__ import annotations

import pytest
from nodes_util import lockstep_sim

pytestmark = pytest.mark.ros


def _scenario(tmp_path, strategy: str):
    from apf_multi.core.families import generate, to_yaml

    path = tmp_path / f"corridor_{strategy}.yaml"
    path.write_text(to_yaml(generate("corridor", None, 0, strategy)), encoding="utf-8")
    return path


def _headless(path) -> dict:
    from apf_multi.core.runner import run
    from apf_multi.core.scenario import load_scenario

    scenario = load_scenario(path)
    result = run(scenario)  # `boosts` as `apf-multi run --json` counts them
    return result.summary().to_dict()


@pytest.mark.timeout(240)
@pytest.mark.parametrize("strategy", ["vortex_follow", "vortex", "vmin_all"])
def test_planner_strategies_in_lockstep_equal_headless(procs, tmp_path, strategy) -> None:
    path = _scenario(tmp_path, strategy)
    # recorded: bringup then drains the recorder after the run, while the lockstep planners
    # answer the last sample (a strategy step the run did not have, not counted)
    got = lockstep_sim(procs, path, tmp_path)
    want = _headless(path)
    for key, value in want.items():
        if key != "wall_time":
            assert got[key] == value, f"{key}: ROS {got[key]} vs headless {value}"
    if strategy == "vortex_follow":  # the point of running it on robots
        assert all(r["reached"] for r in got["robots"].values()), got["robots"]
        assert got["collisions"] == 0 and got["boosts"] > 0, got


def test_paper_rule_fails_in_the_same_corridor(tmp_path) -> None:
    """The control: the paper's rule does not get both robots through this corridor."""
    got = _headless(_scenario(tmp_path, "paper"))
    assert not all(r["reached"] for r in got["robots"].values()), got["robots"]


def test_planner_takes_the_strategy_from_the_scenario_and_needs_one(ros, tmp_path) -> None:
    """Default: the scenario's strategy if it runs in planners (else none); a strategy
    without the fleet's scenario is refused at start-up, naming the parameter."""
    from rclpy.parameter import Parameter

    from apf_multi.nodes.params import ParameterError
    from apf_multi.nodes.planner import PlannerNode

    def planner(ns: str, **params):
        return ros.add(PlannerNode(namespace=ns, context=ros.context, parameter_overrides=[
            Parameter(k, value=str(v) if k == "scenario" else v) for k, v in params.items()]))

    follow = planner("/robot1", scenario=_scenario(tmp_path, "vortex_follow"))
    assert follow.strategy == "vortex_follow" and follow.controller is not None
    paper = planner("/robot1", scenario=_scenario(tmp_path, "paper"))
    assert paper.strategy == "none" and paper.controller is None  # paper: the supervisor's
    chosen = planner("/robot2", scenario=_scenario(tmp_path, "paper"), strategy="vortex")
    assert chosen.controller is not None and chosen.controller.name == "vortex"
    with pytest.raises(ParameterError, match="strategy 'vortex_follow' needs the scenario"):
        planner("/lone", strategy="vortex_follow")


def test_supervisor_node_passes_through_when_the_planners_run_the_strategy(ros,
                                                                         tmp_path) -> None:
    """Separate processes: a supervisor started on a vortex_follow scenario must not apply
    the paper's rule on top of the master planner's own boost."""
    from rclpy.parameter import Parameter

    from apf_multi.nodes.supervisor import SupervisorNode

    def supervisor(strategy: str):
        return ros.add(SupervisorNode(context=ros.context, parameter_overrides=[
            Parameter("scenario", value=str(_scenario(tmp_path, strategy)))]))

    assert supervisor("paper").p["enabled"] is True
    assert supervisor("vortex_follow").p["enabled"] is False
