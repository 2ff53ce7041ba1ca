"""``sim``: a whole simulated run of a scenario in one process.

``ros2 run apf_multi sim [--ros-args -p NAME:=VALUE ...]`` hosts the simulator, a planner per
robot (``/NAME/planner``), the master's supervisor and the bag recorder in one process on
one executor, runs until every robot is at its goal (or the duration), and prints the run
summary (:func:`apf_multi.core.metrics.summarize`, the schema of ``apf-multi run --json``)
as JSON on stdout. Switch hosted nodes off (``planners:=false`` ...) and the same command is
a bare simulator for someone else's planners.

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
cmd_timeout        0.5       sim s without a command before a robot stops
executor           events    events (rclpy.experimental.EventsExecutor) or single
bag_dir            ''        recorder: bag folder or parent ('' = its default, bags/)
summary_file       ''        also write the summary JSON here
trace_file         ''        save the simulator's Trace (.npz, or .csv)
scan               false     simulator publishes /NAME/scan (LaserScan, one per step) and
                             the planners take their obstacles from it, not /obstacles;
                             the recorder records the scans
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
from apf_multi.nodes.params import Param, declare, load_scenario_param

DRAIN_TIME = 0.5
"""Wall seconds the executor keeps spinning after the run so the recorder gets the last
messages already on their way."""

BRINGUP_PARAMS = [
    Param("scenario", "", "scenario YAML ('' = the package's config/case2.yaml)",
          read_only=True),
    Param("simulator", True, "host the simulator", read_only=True),
    Param("planners", True, "host one planner per robot", read_only=True),
    Param("supervisor", True, "host the master's supervisor", read_only=True),
    Param("record", True, "host the bag recorder", read_only=True),
    Param("real_time_factor", 1.0, "0 = lockstep", lo=0.0, hi=1000.0, read_only=True),
    Param("cmd_vel_stamped", False, "TwistStamped on cmd_vel", read_only=True),
    Param("robot_poses", True, "planners use /robot_poses", read_only=True),
    Param("control_rate", 20.0, "planner rate (Hz)", lo=0.0, hi=1000.0, positive=True,
          read_only=True),
    Param("exit_when_done", True, "end when every robot is done", read_only=True),
    Param("lockstep_timeout", 2.0, "lockstep wait (wall s)", lo=0.0, hi=3600.0,
          positive=True, read_only=True),
    Param("cmd_timeout", 0.5, "watchdog (sim s), 0 = off", lo=0.0, hi=3600.0, read_only=True),
    Param("executor", "events", "executor kind", choices=EXECUTORS, read_only=True),
    Param("bag_dir", "", "recorder: where bags go ('' = its default, bags/)", read_only=True),
    Param("summary_file", "", "write the summary JSON here too", read_only=True),
    Param("trace_file", "", "save the simulator trace here", read_only=True),
    Param("scan", False, "simulate a LaserScan per robot and let the planners take their "
          "obstacles from it (not from /obstacles)", read_only=True),
]


def neighbour_radius(scenario) -> float:
    """A distance beyond which no robot can push another: influence + both radii."""
    return float(scenario.gains.rho0_robot + 2.0 * scenario.radii.max() + 1.0)


def escape_roles(scenario, supervisor: bool) -> tuple[str, bool]:
    """Who runs the scenario's escape strategy on the graph: ``(strategy, supervisor_node)``.

    ``strategy`` is what every planner runs (``none`` or a strategy the registry runs in
    planners, :func:`apf_multi.core.strategies.planner_names`); ``supervisor_node`` whether
    the master's supervisor node sits in its command chain (``paper``; also the
    pass-through relay of a disabled supervisor).
    """
    strategy = scenario.supervisor.strategy if supervisor and scenario.supervisor.enabled \
        else strategies.NONE
    if strategies.get(strategy).in_planners:
        return strategy, False
    return strategies.NONE, bool(supervisor) and scenario.master_index is not None


def build(bring) -> dict[str, Any]:
    """Create the hosted nodes from the ``sim`` node's parameters."""
    from rclpy.parameter import Parameter

    from apf_multi.nodes.planner import PlannerNode
    from apf_multi.nodes.simulator import SimulatorNode
    from apf_multi.nodes.supervisor import SupervisorNode

    p = bring.p
    scenario = load_scenario_param(p["scenario"], default=True)
    path = scenario.source
    lockstep = p["real_time_factor"] == 0.0
    master = scenario.master_index
    planner_strategy, with_supervisor = escape_roles(scenario, bool(p["supervisor"]))
    in_planners = planner_strategy != "none"
    if p["supervisor"] and master is None and not in_planners:
        bring.get_logger().info(f"scenario {scenario.name!r} has no master: no supervisor")
    strategy = scenario.supervisor.strategy
    if (p["supervisor"] and scenario.supervisor.enabled
            and strategies.get(strategy).runs_in == "headless"):
        on_graph = [n for n in strategies.names() if strategies.get(n).runs_in != "headless"
                    and n != strategies.NONE]
        bring.get_logger().warning(
            f"scenario {scenario.name!r} asks for supervisor.strategy {strategy!r}, which "
            f"runs headless only; the ROS graph runs 'paper' (the supervisor node) instead "
            f"(in the nodes: {', '.join(on_graph)})")
    common = [Parameter("scenario", value=path),
              Parameter("cmd_vel_stamped", value=bool(p["cmd_vel_stamped"]))]
    sim_time = [Parameter("use_sim_time", value=True)]
    # scan:=true: one scan per step (so a lockstep planner answers every sample with the
    # scan of that sample), reliable (in-process, nothing may be lost in lockstep)
    scan_sim = ([Parameter("publish_scan", value=True),
                 Parameter("scan_rate", value=1.0 / scenario.step)] if p["scan"] else [])
    scan_planner = ([Parameter("obstacle_source", value="scan"),
                     Parameter("scan_reliability", value="reliable")] if p["scan"] else [])
    nodes: dict[str, Any] = {"scenario": scenario, "planners": [],
                             "planner_strategy": in_planners}
    if p["simulator"]:
        nodes["simulator"] = SimulatorNode(scenario=scenario, parameter_overrides=common + [
            Parameter("real_time_factor", value=float(p["real_time_factor"])),
            Parameter("exit_when_done", value=bool(p["exit_when_done"])),
            Parameter("publish_robot_poses", value=bool(p["robot_poses"])),
            Parameter("lockstep_timeout", value=float(p["lockstep_timeout"])),
            Parameter("cmd_timeout", value=float(p["cmd_timeout"]))] + scan_sim)
    if p["planners"]:
        for i, name in enumerate(scenario.names):
            topic = "cmd_vel_nav" if with_supervisor and i == master else "cmd_vel"
            nodes["planners"].append(PlannerNode(namespace=f"/{name}", scenario=scenario,
                                                 parameter_overrides=(
                common + sim_time + [
                    Parameter("robot", value=name),
                    Parameter("strategy", value=planner_strategy),
                    Parameter("lockstep", value=lockstep),
                    Parameter("cmd_vel_topic", value=topic),
                    Parameter("control_rate", value=float(p["control_rate"])),
                    Parameter("neighbour_radius", value=neighbour_radius(scenario)),
                    Parameter("robot_poses_topic",
                              value="/robot_poses" if p["robot_poses"] else "")]
                + scan_planner)))
    if with_supervisor:
        nodes["supervisor"] = SupervisorNode(scenario=scenario,
                                             parameter_overrides=common + sim_time)
    if p["record"]:
        extra = [Parameter("bag_dir", value=p["bag_dir"])] if p["bag_dir"] else []
        nodes["recorder"] = _recorder(bring, common + sim_time + extra + [
            Parameter("supervisor", value=with_supervisor or in_planners),
            Parameter("scan", value=bool(p["scan"]))])
    return nodes


def _recorder(bring, overrides) -> Any:
    """The recorder of the bag issue, if it is installed (imported only when wanted)."""
    try:
        from apf_multi.nodes.recorder import RecorderNode
    except ImportError as exc:
        bring.get_logger().warning(
            f"record:=true but apf_multi.nodes.recorder.RecorderNode is not available "
            f"({exc}); running without a bag (record:=false silences this)")
        return None
    return RecorderNode(parameter_overrides=overrides)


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
    from apf_multi.nodes import halt, make_executor, ros_session, spin_until

    with ros_session(argv) as stop:
        bring = None
        nodes: dict[str, Any] = {}
        ros_nodes: list[Any] = []
        try:
            try:
                bring = _Bringup()
                nodes = build(bring)
            except UsageError as exc:
                print(f"error: {exc}", file=sys.stderr)
                return 2
            ros_nodes = [bring.node] + [n for key in ("simulator", "supervisor", "recorder")
                                        if nodes.get(key) is not None for n in [nodes[key]]]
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
                final = _escape_state(nodes, sim)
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
