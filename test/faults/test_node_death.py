"""A node dies: planner, supervisor, simulator (SIGKILL to its process group).

The simulator runs in this process (its trace is read directly) unless it is the node killed;
planners and the supervisor are child processes started the way a launch file starts them.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from faults_util import LogWatch, child_env, fresh_participant, module_cmd, ros_args, two_robots
from nodes_util import reliable

# isolated: this process hosts nodes whose peers get SIGKILLed (test/conftest.py)
pytestmark = [pytest.mark.ros, pytest.mark.timeout(120), pytest.mark.isolated]

CMD_TIMEOUT = 0.5
STOP_MARGIN = CMD_TIMEOUT + 0.5 + 0.15  # watchdog + v_max / a_max to rest + 3 steps
RTF = 2.0
# Fast DDS 2.14's shared-memory transport: a process SIGKILLed while it writes into a port that
# others write into too (the simulator's) leaves that port locked, and every other local writer
# to it blocks for healthy_check_timeout (1 s wall) before the port is rebuilt; measured here:
# the surviving planner froze for 1.00 s inside publish(). Hosts share no port (test_netns), so
# on a fleet this does not happen; on one machine a neighbour may stand still this long (the
# freeze at RTF, plus braking and the ramp back to speed), and then it must drive on.
SHM_STALL = 1.0 * RTF + 0.5


def _p(name, value):
    from rclpy.parameter import Parameter

    return Parameter(name, value=value)


def _sim(ros, path, rtf: float = RTF):
    from apf_multi.nodes.simulator import SimulatorNode

    return ros.add(SimulatorNode(context=ros.context, parameter_overrides=[
        _p("scenario", str(path)), _p("real_time_factor", rtf), _p("cmd_timeout", CMD_TIMEOUT),
        _p("startup_timeout", 60.0), _p("startup_settle", 0.3)]))


def _planner(procs, path, ns: str, name: str, env: dict[str, str] | None = None, **extra):
    return procs(module_cmd("planner", *ros_args(ns, scenario=path, use_sim_time=True,
                                                  **extra)), child_env(**(env or {})), name)


def _speeds(sim, robot: int, t_from: float) -> np.ndarray:
    tr = sim.trace()
    return tr.v[tr.t >= t_from, robot]


def _drove_on(ros, sim, robot: int, t_kill: float) -> float:
    """Sim seconds ``robot`` (not the one whose node died) spent below 0.5 m/s after
    ``t_kill``; fails unless it drives (again) and that time is within SHM_STALL."""
    assert ros.wait(lambda: sim.base.v[robot] > 0.5, timeout=10), \
        f"robot {robot} did not drive on: {_speeds(sim, robot, t_kill)[-5:]}"
    slow = float(np.count_nonzero(_speeds(sim, robot, t_kill) < 0.5) * sim.dt)
    assert slow <= SHM_STALL, f"robot {robot} slow for {slow:.2f} sim s after the kill"
    return slow


def test_killed_planner_stops_its_robot_and_a_restarted_one_takes_over(
        ros, procs, tmp_path, faults) -> None:
    """Kill one planner mid-run: its robot stops within cmd_timeout (+ braking), the other
    drives on; a new planner process picks the robot up where it stands and brings it in."""
    path = two_robots(tmp_path, "death_p", "dpa", "dpb", goal_x=14.0)
    sim = _sim(ros, path)
    pa = _planner(procs, path, "/dpa", "planner_a")
    _planner(procs, path, "/dpb", "planner_b")
    # both planners must be driving before the kill (a loaded machine starts them late)
    assert ros.wait(lambda: sim.sim_time >= 3.0 and bool(np.all(sim.base.v > 0.5)),
                    timeout=40), (sim.started, sim.base.v, pa.report())
    pa.kill()
    t_kill = sim.sim_time
    faults.inject()
    assert ros.wait(lambda: sim.sim_time >= t_kill + SHM_STALL + 1.0, timeout=20)
    stopped = _speeds(sim, 0, t_kill + STOP_MARGIN)
    assert stopped.size and np.all(stopped == 0.0), f"robot dpa still moving: {stopped[:5]}"
    slow = _drove_on(ros, sim, 1, t_kill)
    assert sim.stale[0] and not sim.stale[1]
    x_stop = sim.base.pose[0, 0]
    pa2 = _planner(procs, path, "/dpa", "planner_a2", env=fresh_participant(tmp_path, 90))
    assert ros.wait(lambda: sim.finished, timeout=60), (sim.sim_time, pa2.report())
    summary = sim.summary(False).to_dict()
    assert summary["robots"]["dpa"]["reached"] and summary["robots"]["dpb"]["reached"], summary
    assert summary["collisions"] == 0
    assert 1.0 < x_stop < 13.0, x_stop  # it was stopped part way, not at the start or goal
    faults.survive()
    faults.note = (f"killed at t={t_kill:.2f}s, stopped by t+{STOP_MARGIN:.2f}s, restarted; "
                   f"neighbour slow {slow:.2f} sim s")


def test_killed_supervisor_leaves_the_master_stopped_not_boosting(
        ros, procs, tmp_path, faults) -> None:
    """Kill the supervisor while it boosts the master: nothing relays /MASTER/cmd_vel_nav to
    /MASTER/cmd_vel any more, so the simulator's watchdog stops the master (documented
    behaviour: stop, not fall back); a restarted supervisor resumes the chain."""
    from diagnostic_msgs.msg import DiagnosticArray

    path = two_robots(tmp_path, "death_s", "dsm", "dsb", goal_x=30.0, master=True, v_min=0.5)
    sim = _sim(ros, path)
    # the master's planner drives at most 0.3 m/s, so the rule (v_min 0.5) keeps boosting
    _planner(procs, path, "/dsm", "planner_m", cmd_vel_topic="cmd_vel_nav", v_max=0.3)
    _planner(procs, path, "/dsb", "planner_b")
    sup = procs(module_cmd("supervisor", *ros_args(scenario=path, use_sim_time=True)),
                child_env(), "supervisor")
    status: list[dict[str, str]] = []
    test = ros.node("death_s_test")
    test.create_subscription(DiagnosticArray, "/supervisor/status", lambda m: status.append(
        {kv.key: kv.value for kv in m.status[0].values}) if m.status else None, reliable())
    # the supervisor's output publisher is new, so its first boosted commands can go out before
    # DDS has matched it with the simulator: wait for the boost to reach the base, not the status
    assert ros.wait(lambda: sim.sim_time >= 3.0 and status and status[-1]["boosting"] == "true"
                    and sim.base.v[0] > 0.6, timeout=40), \
        ("master not boosted above its planner's 0.3 m/s", status[-1:], sim.base.v[0],
         sup.report())
    sup.kill()
    t_kill = sim.sim_time
    faults.inject()
    assert ros.wait(lambda: sim.sim_time >= t_kill + SHM_STALL + 1.0, timeout=20)
    stopped = _speeds(sim, 0, t_kill + STOP_MARGIN)
    assert np.all(stopped == 0.0), f"master still moving after its supervisor died: {stopped}"
    slow = _drove_on(ros, sim, 1, t_kill)
    sup2 = procs(module_cmd("supervisor", *ros_args(scenario=path, use_sim_time=True)),
                 child_env(**fresh_participant(tmp_path, 91)), "supervisor2")
    t_restart = sim.sim_time
    assert ros.wait(lambda: sim.sim_time > t_restart and sim.base.v[0] > 0.6, timeout=30), \
        ("master did not resume through a restarted supervisor", status[-1:], sup2.report())
    faults.survive()
    faults.note = (f"master stops (watchdog); resumes when the supervisor is back; "
                   f"neighbour slow {slow:.2f} sim s")


def test_killed_simulator_planner_publishes_zero_and_says_why(ros, procs, tmp_path,
                                                                faults) -> None:
    """Kill the simulator (and with it /clock): a sim-time planner must not go silent or
    keep its last command; it publishes zero and logs that odometry stopped."""
    from geometry_msgs.msg import Twist

    from apf_multi.nodes.planner import PlannerNode

    path = two_robots(tmp_path, "death_sim", "dka", "dkb", goal_x=40.0)
    sim = procs(module_cmd("bringup", *ros_args(
        scenario=path, planners=False, supervisor=False, record=False,
        real_time_factor=1.0)), child_env(), "sim")
    planners = [ros.add(PlannerNode(namespace=f"/{n}", context=ros.context,
                                    parameter_overrides=[
                                        _p("scenario", str(path)), _p("use_sim_time", True),
                                        _p("odom_timeout", 0.5)]))
                for n in ("dka", "dkb")]
    test = ros.node("death_sim_test")
    cmds: list[tuple[float, float]] = []
    test.create_subscription(Twist, "/dka/cmd_vel", lambda m: cmds.append(
        (time.monotonic(), m.linear.x)), reliable(100))
    logs = LogWatch(test, {planners[0].get_logger().name})
    assert ros.wait(lambda: any(v > 0.5 for _, v in cmds[-5:]), timeout=40), sim.report()
    sim.kill()
    t_kill = time.monotonic()
    faults.inject()
    assert ros.wait(lambda: any(t > t_kill + 0.2 and v == 0.0 for t, v in cmds), timeout=10), \
        f"no zero command after the simulator died (last: {cmds[-3:]})"
    ros.spin_for(1.5)
    after = [v for t, v in cmds if t > t_kill + 2.6]
    assert after and all(v == 0.0 for v in after), after[:5]
    said = [m for _, _, m in logs.lines if "publishing zero" in m]
    assert len(said) == 1, logs.lines
    assert math.isfinite(cmds[-1][1])
    faults.survive()
    faults.note = "zero + one warning: " + said[0][:60]
