"""``sim``: a whole simulated run of a scenario in one process.

``ros2 run apf_multi sim [--ros-args -p NAME:=VALUE ...]`` hosts the simulator, a planner per
robot (``/NAME/planner``), the master's supervisor and the bag recorder in one process on
one executor, runs until every robot is at its goal (or the duration), and prints the run
summary (:func:`apf_multi.core.metrics.summarize`, the schema of ``apf-multi run --json``)
as JSON on stdout. Switch hosted nodes off (``planners:=false`` ...) and the same command is
a bare simulator for someone else's planners. Which nodes, with which parameters, is
:func:`apf_multi.nodes.graph.node_specs` (one node object per spec here; the launch file
starts the same specs as processes).

Parameters of the ``sim`` node (forwarded to the hosted nodes):

================== ========= ===============================================================
scenario           ''        scenario YAML ('' = share/apf_multi/config/case2.yaml)
simulator          true      host the simulator
planners           true      host one planner per robot
supervisor         true      host the master's supervisor (when the scenario has a master);
                             then the master's planner publishes /MASTER/cmd_vel_nav
record             true      host the recorder (apf_multi.nodes.recorder.RecorderNode)
real_time_factor   1.0       0 = lockstep (deterministic, equals the headless runner)
cmd_vel_stamped    false     TwistStamped instead of Twist on every cmd_vel
robot_poses        true      planners read /robot_poses instead of N-1 odometry topics
control_rate       20.0      planner commands per second (not in lockstep)
exit_when_done     true      end when every robot is at its goal or at the duration
lockstep_timeout   2.0       wall s the lockstep simulator waits for a command
lockstep_resend    1.0       wall s without every answer before it sends the sample again
cmd_timeout        0.5       sim s without a command before a robot stops
executor           events    events (rclpy.experimental.EventsExecutor) or single
bag_dir            ''        recorder: bag folder or parent ('' = its default, bags/)
summary_file       ''        also write the summary JSON here
trace_file         ''        save the simulator's Trace (.npz, or .csv)
scan               false     simulator publishes /NAME/scan (LaserScan, one per step) and
                             the planners take their obstacles from it, not /obstacles;
                             the recorder records the scans
startup_wait_for   []        nodes the simulator waits for (subscribed to every odometry)
                             before the first sample; [] = the graph's recorder, if any
fleet              ''        a fleet file instead of a scenario: the simulator publishes
                             its robots' topics, frames and pose source; planners and
                             supervisor read it; the recorder records its topics
================== ========= ===============================================================

Anything else (gains, timeouts, ...) goes to the hosted nodes by name, e.g.
``--params-file`` with ``/robot1/planner:`` or ``/**:`` sections.
"""

from __future__ import annotations

import contextlib
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from apf_multi.core import strategies
from apf_multi.nodes import EXECUTORS
from apf_multi.nodes.graph import (
    GRAPH_PARAMS,
    GraphOptions,
    NodeSpec,
    escape_roles,
    neighbour_radius,
    node_specs,
    simulator_parameters,
)
from apf_multi.nodes.params import Param, declare, load_scenario_param

__all__ = ["BRINGUP_PARAMS", "build", "escape_roles", "help_text", "host", "main",
           "neighbour_radius"]

DRAIN_TIME = 0.5
"""Wall seconds the executor keeps spinning after the run so the recorder gets the last
messages already on their way."""

BRINGUP_PARAMS = [
    *GRAPH_PARAMS,
    Param("executor", "events", "executor kind", choices=EXECUTORS, read_only=True),
    Param("summary_file", "", "write the summary JSON here too", read_only=True),
    Param("trace_file", "", "save the simulator trace here", read_only=True),
]
"""The ``sim`` node's parameters: the graph's (:data:`~apf_multi.nodes.graph.GRAPH_PARAMS`)
and this process's own."""


def build(bring) -> dict[str, Any]:
    """Create the hosted nodes from the ``sim`` node's parameters: one node per
    :class:`~apf_multi.nodes.graph.NodeSpec` of :func:`~apf_multi.nodes.graph.node_specs`
    (the list the launch file starts as processes)."""
    p = bring.p
    fleet = None
    if p["fleet"]:
        from apf_multi.fleet import load_fleet

        fleet = load_fleet(p["fleet"])
        scenario = fleet.scenario
    else:
        scenario = load_scenario_param(p["scenario"], default=True)
    options = GraphOptions.from_parameters(p, scenario="" if fleet else str(scenario.source))
    planner_strategy, with_supervisor = escape_roles(scenario, options.supervisor)
    in_planners = planner_strategy != strategies.NONE
    if options.supervisor and scenario.master_index is None and not in_planners:
        bring.get_logger().info(f"scenario {scenario.name!r} has no master: no supervisor")
    strategy = scenario.supervisor.strategy
    if (options.supervisor and scenario.supervisor.enabled
            and strategies.get(strategy).runs_in == "headless"):
        on_graph = [n for n in strategies.names() if strategies.get(n).runs_in != "headless"
                    and n != strategies.NONE]
        bring.get_logger().warning(
            f"scenario {scenario.name!r} asks for supervisor.strategy {strategy!r}, which "
            f"runs headless only; the ROS graph runs 'paper' (the supervisor node) instead "
            f"(in the nodes: {', '.join(on_graph)})")
    nodes: dict[str, Any] = {"scenario": scenario, "planners": [],
                             "planner_strategy": in_planners}
    for spec in node_specs(scenario, options, fleet):
        node = host(spec, scenario, fleet)
        if spec.executable == "planner":
            nodes["planners"].append(node)
        else:
            nodes[KINDS[spec.executable]] = node
    return nodes


KINDS = {"sim": "simulator", "supervisor": "supervisor", "recorder": "recorder"}
"""The key under which :func:`build` keeps the node of each executable."""


def host(spec: NodeSpec, scenario, fleet=None) -> Any:
    """The in-process node of ``spec`` (``scenario``, ``fleet``: the loaded files, parsed
    once for all the nodes)."""
    from rclpy.parameter import Parameter

    def overrides(values) -> list[Any]:
        return [Parameter(key, value=value) for key, value in values.items()]

    if spec.executable == "sim":
        from apf_multi.nodes.simulator import SimulatorNode

        return SimulatorNode(scenario=scenario, fleet=fleet, parameter_overrides=overrides(
            simulator_parameters(spec, scenario)), remappings=spec.remappings)
    if spec.remappings:
        raise ValueError(f"{spec.executable}: remappings are not supported in one process")
    if spec.executable == "planner":
        from apf_multi.nodes.planner import PlannerNode

        return PlannerNode(node_name=spec.name or "planner", namespace=spec.namespace,
                           scenario=None if fleet else scenario, fleet=fleet,
                           parameter_overrides=overrides(spec.parameters))
    if spec.executable == "supervisor":
        from apf_multi.nodes.supervisor import SupervisorNode

        return SupervisorNode(node_name=spec.name or "supervisor",
                              scenario=None if fleet else scenario,
                              parameter_overrides=overrides(spec.parameters))
    if spec.executable == "recorder":
        from apf_multi.nodes.recorder import RecorderNode

        return RecorderNode(parameter_overrides=overrides(spec.parameters))
    raise ValueError(f"no in-process node for executable {spec.executable!r}")


class _Bringup:
    """Holds the ``sim`` node's own parameters (a plain node: nothing else on it)."""

    def __init__(self) -> None:
        from rclpy.node import Node

        self.node = Node("sim")
        self.p = declare(self.node, BRINGUP_PARAMS)

    def get_logger(self):
        return self.node.get_logger()


def main(argv: Sequence[str] | None = None) -> int:
    """The ``sim`` executable. Exit status: 0 done (or stopped by Ctrl-C/SIGTERM: the
    summary of what ran is printed, the bag closed), 2 bad parameters or scenario."""
    from rclpy.executors import ExternalShutdownException

    from apf_multi.errors import UsageError
    from apf_multi.nodes import halt, make_executor, plain_arguments, ros_session, spin_until

    status = plain_arguments(argv, help_text)
    if status is not None:
        return status
    try:
        with ros_session(argv) as stop:
            nodes: dict[str, Any] = {}
            ros_nodes: list[Any] = []
            try:
                bring = _Bringup()
                nodes = build(bring)
                ros_nodes = [bring.node] + [nodes[key] for key in KINDS.values()
                                            if nodes.get(key) is not None]
                ros_nodes += nodes["planners"]
                executor = make_executor(bring.p["executor"])
                for node in ros_nodes:
                    executor.add_node(node)
                sim = nodes.get("simulator")
                began = time.monotonic()
                final = None
                with contextlib.suppress(ExternalShutdownException):
                    spin_until(executor, lambda: stop.is_set()
                               or (sim is not None and sim.finished))
                    # read now: during the drain the lockstep planners answer the last sample,
                    # one strategy step more than the run had
                    final = _escape_state(nodes, sim) if sim is not None else None
                    if nodes.get("recorder") is not None:
                        # the last samples are still queued for the recorder: let it take them
                        spin_until(executor, lambda: False, timeout=DRAIN_TIME, poll=0.05)
                halt(ros_nodes)
                if sim is not None:
                    _report(bring, nodes, sim, time.monotonic() - began, final)
                return 0
            finally:
                recorder = nodes.get("recorder")
                if recorder is not None and hasattr(recorder, "close"):
                    try:
                        recorder.close()
                    except Exception as exc:  # report, but still tear the graph down
                        print(f"recorder: close failed: {exc}", file=sys.stderr)
                for node in ros_nodes:
                    node.destroy_node()
    except UsageError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def help_text(prog: str) -> str:
    """``sim -h``."""
    from apf_multi.nodes import usage

    return usage(prog, "The whole graph in one process: the simulator, a planner per robot, "
                 "the master's supervisor and the recorder (each can be left out), run to "
                 "the end of the scenario; the summary JSON on stdout.",
                 BRINGUP_PARAMS)


def _escape_state(nodes: dict[str, Any], sim) -> tuple[int, bool]:
    """``(boosts, supervised)``: a hosted supervisor's state; when the hosted planners run the
    strategy, the samples at which any of them boosted (the summary's definition); else what
    a separate supervisor reported."""
    sup = nodes.get("supervisor")
    if sup is not None:
        return sup.rule.boosts, bool(sup.p["enabled"])
    if nodes.get("planner_strategy") and nodes["planners"]:
        return len(set().union(*(pl.boosted_stamps for pl in nodes["planners"]))), True
    return sim.supervisor_boosts, sim.supervisor_enabled


def _report(bring, nodes: dict[str, Any], sim, wall: float,
            final: tuple[int, bool] | None = None) -> None:
    """Print the summary JSON (stdout) and a one-line human report (stderr)."""
    if not sim.started:
        print("sim: no sample was simulated", file=sys.stderr)
        return
    boosts, supervised = final if final is not None else _escape_state(nodes, sim)
    summary = sim.summary(supervised, boosts=boosts).to_dict()
    summary["ros"] = {
        "lockstep": sim.lockstep, "real_time_factor": sim.measured_rtf(),
        "steps": sim.k, "lockstep_timeouts": sim.lockstep_timeouts,
        "lockstep_resends": sim.lockstep_resends,
        "command_rate": float(sim.cmd_count.min() / sim.sim_time) if sim.sim_time else 0.0,
        "finish_reason": sim.finish_reason or "interrupted",
        "rejected": dict(sim.rejected),
    }
    recorder = nodes.get("recorder")
    for attr in ("bag_path", "bag_dir", "path"):
        if recorder is not None and getattr(recorder, attr, None):
            summary["bag"] = str(getattr(recorder, attr))
            break
    if recorder is not None and getattr(recorder, "failure", None):
        summary["bag_error"] = recorder.failure
    text = json.dumps(summary, indent=2)
    print(text, flush=True)
    p = bring.p
    if p["summary_file"]:
        Path(p["summary_file"]).write_text(text + "\n", encoding="utf-8")
    if p["trace_file"]:
        sim.trace().save(p["trace_file"])
    arrived = [n for n, r in summary["robots"].items() if r["reached"]]
    print(f"sim: {summary['scenario']}: {len(arrived)}/{len(summary['robots'])} robots "
          f"arrived in {summary['sim_time']:.2f} s sim time, {wall:.2f} s wall in all "
          f"(stepping {sim.wall_time:.2f} s: real-time factor {sim.measured_rtf():.2f})",
          file=sys.stderr)


if __name__ == "__main__":
    raise SystemExit(main())
