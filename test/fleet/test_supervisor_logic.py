"""SupervisorLogic without ROS: the rule's gate, freshness, order and rewinds, inputs that
never came, output stamps and the status, each decided in microseconds with fake clocks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from apf_multi.core.supervisor import StuckParams
from apf_multi.fleet.health import Level
from apf_multi.fleet.supervisor import (
    MAX_CLOCK_LAG_S,
    SupervisorConfig,
    SupervisorLogic,
    output_stamp,
)
from apf_multi.wire.names import STATUS_KEYS

S = 1_000_000_000


class Clock:
    """A settable clock (seconds)."""

    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def make(names=("m",), goals=((20.0, 0.0),), **kwargs):
    node, wall = Clock(100.0), Clock(5.0)
    config = SupervisorConfig(tuple(names), names[0], np.array(goals, float),
                              np.full(len(names), 1.0), v_min=0.5, d_min=1.0,
                              odom_timeout=0.3, pose_topic="/m/odom", input_topic="/m/nav",
                              output_topic="/m/cmd", **kwargs)
    return SupervisorLogic(config, node, wall), node, wall


def test_boosts_on_fresh_odometry_passes_through_on_stale_and_says_so_once() -> None:
    logic, node, _ = make()
    logic.on_odom(0, 0.0, 0.0, 0.0, 1 * S)
    d = logic.on_command(0.1, None)
    assert d.v == pytest.approx(0.6) and d.boosted and d.changed
    node.t += 0.5  # older than odom_timeout
    d = logic.on_command(0.1, None)
    assert (d.v, d.boosted, d.changed) == (0.1, False, True)
    logic.on_command(0.1, None)
    texts = [n.text for n in logic.drain_notices()]
    assert sum("stale" in t for t in texts) == 1, texts
    logic.on_odom(0, 0.0, 0.0, 0.0, 2 * S)
    assert any("back" in n.text for n in logic.drain_notices())
    assert logic.on_command(0.1, None).v == pytest.approx(0.6)
    assert logic.status_values()["boosts"] == "2"


def test_a_clock_that_went_back_is_stale() -> None:
    logic, node, _ = make()
    logic.on_odom(0, 0.0, 0.0, 0.0, 1 * S)
    node.t -= 10.0
    assert logic.master_stale()


def test_never_boosts_without_odometry_or_when_disabled_or_arrived() -> None:
    logic, _, _ = make()
    assert logic.on_command(0.1, None).v == 0.1  # no odometry ever
    off, _, _ = make(enabled=False)
    off.on_odom(0, 0.0, 0.0, 0.0, S)
    assert off.on_command(0.1, None).v == 0.1
    there, _, _ = make()
    there.on_odom(0, 19.8, 0.0, 0.0, S)  # within goal_tolerance: done driving
    assert there.on_command(0.1, None).v == 0.1


def test_a_stamped_command_uses_the_distance_at_its_stamp() -> None:
    """d_min is 1 m: the sample at 1 s is 0.5 m from the goal (rule ends), the later one
    far; a command stamped 1 s uses the near one."""
    logic, _, _ = make()
    logic.on_odom(0, 0.0, 0.0, 0.0, S)
    logic.on_odom(0, 19.5, 0.0, 0.0, 2 * S)
    logic.master_active = True  # (reached latches; keep driving for the check)
    logic.on_odom(0, 0.0, 0.0, 0.0, 3 * S)
    assert logic.on_command(0.1, 3 * S).boosted
    assert not logic.on_command(0.1, 2 * S).boosted and logic.rule.done


def test_out_of_order_refused_and_a_rewind_resets_the_stuck_detector() -> None:
    logic, _, _ = make(stuck=StuckParams(0.05, 5.0))
    for t in np.arange(50.0, 52.0, 0.1):
        assert logic.on_odom(0, 0.0, 0.0, 0.0, int(t * S)) is None
    assert not logic.stuck[0]
    for t in np.arange(1.0, 7.05, 0.1):
        logic.on_odom(0, 0.0, 0.0, 0.0, int(t * S))
    assert logic.stuck[0], "stuck detector kept the old (later) start time"
    assert logic.rewinds == 1
    assert logic.on_odom(0, 0.0, 0.0, 0.0, int(6.95 * S)) == "out of order"
    assert logic.rewinds == 1


def test_missing_inputs_are_said_within_the_silence_and_on_the_status() -> None:
    logic, _, wall = make(silence=1.0)
    assert not logic.check()
    assert logic.status_message() == "watching" and logic.status_level() == Level.OK
    wall.t += 1.05
    assert logic.check()  # changed: publish the status now
    texts = [n.text for n in logic.drain_notices()]
    assert any("no master odometry on /m/odom" in t for t in texts), texts
    assert any("no commands from the master's planner on /m/nav" in t for t in texts), texts
    assert logic.status_message() == "no master odometry on /m/odom"
    assert logic.status_level() == Level.WARN
    health = {h.name: h for h in logic.health()}
    assert health["supervisor: master odometry"].level == Level.ERROR
    assert health["supervisor: commands"].level == Level.WARN
    assert not logic.check()  # said once
    logic.on_odom(0, 0.0, 0.0, 0.0, S)
    assert any("receiving again" in n.text for n in logic.drain_notices())
    assert logic.status_message() == "no commands from the master's planner on /m/nav"
    logic.on_command(0.0, None)
    assert logic.status_message() == "boosting"
    wall.t += 1.5  # odometry silent again (wall): said again
    assert logic.check() and logic.silent["odom"] and logic.silent["cmd"]


def test_a_watching_supervisor_does_not_wait_for_commands() -> None:
    logic, _, wall = make(relay=False)
    logic.on_odom(0, 0.0, 0.0, 0.0, S)
    wall.t += 0.9
    logic.on_odom(0, 0.0, 0.0, 0.0, 2 * S)
    wall.t += 0.9
    assert not logic.check() and not logic.silent["cmd"]
    assert all("commands" not in h.name for h in logic.health())


def test_output_stamp_is_the_node_clock() -> None:
    now = 500 * S
    assert output_stamp(100 * S, now, sim_time=False) == now  # old planner stamp
    assert output_stamp(None, now, sim_time=True) == now
    assert output_stamp(now + S // 2, now, sim_time=False) == now  # wall: never ahead
    # sim time: our /clock lags the sample the planner answered (lockstep)
    assert output_stamp(now + S // 20, now, sim_time=True) == now + S // 20
    assert output_stamp(now + int(2 * MAX_CLOCK_LAG_S * S), now, sim_time=True) == now


def test_status_values_keys_and_fleet_state() -> None:
    logic, _, _ = make(("m", "b"), ((20.0, 0.0), (20.0, 6.0)), stuck=StuckParams(0.05, 1.0))
    for k in range(30):
        logic.on_odom(1, 20.0, 6.0, 0.0, k * S // 10)  # b at its goal
        logic.on_odom(0, 0.0, 0.0, 0.0, k * S // 10)  # m still, far: stuck
    values = logic.status_values()
    assert tuple(values) == STATUS_KEYS
    assert values["reached"] == "b" and values["stuck"] == "m"
    assert logic.status_message().endswith("; stuck: m")
    fleet = {h.name: h for h in logic.health()}["supervisor: fleet"]
    assert fleet.level == Level.WARN and fleet.value("stuck") == "m"


def test_a_new_goal_restarts_the_rule() -> None:
    logic, _, _ = make()
    logic.on_odom(0, 19.2, 0.0, 0.0, S)  # within d_min, short of the goal tolerance
    assert not logic.on_command(0.1, None).boosted
    assert logic.rule.done and logic.master_active
    logic.set_goal(0, 40.0, 0.0)
    logic.on_odom(0, 19.2, 0.0, 0.0, 2 * S)
    assert not logic.rule.done and logic.on_command(0.1, None).boosted
    assert math.isclose(logic.master_distance, 20.8)


def test_a_rejected_master_pose_stops_the_boost_until_a_good_one() -> None:
    logic, _, _ = make()
    logic.on_odom(0, 0.0, 0.0, 0.0, S)
    logic.reject(0, "odometry: frame 'odom', expected 'm/odom'")
    assert logic.master_stale() and not logic.on_command(0.1, None).boosted
    logic.on_odom(0, 0.0, 0.0, 0.0, 2 * S)
    assert logic.on_command(0.1, None).boosted


def test_no_boost_while_a_neighbour_is_unknown_said_once() -> None:
    """The master's planner stops for a neighbour never heard, stale or rejected: boosting
    its zero would drive it anyway."""
    logic, node, _ = make(("m", "b"), ((20.0, 0.0), (20.0, 6.0)))
    logic.on_odom(0, 0.0, 0.0, 0.0, S)
    assert not logic.on_command(0.0, None).boosted  # b never heard
    logic.on_odom(1, 0.0, 6.0, 0.0, S)
    assert logic.on_command(0.0, None).boosted
    node.t += 0.2
    logic.on_odom(0, 0.0, 0.0, 0.0, 2 * S)
    node.t += 0.2  # b's last pose is 0.4 s old (timeout 0.3)
    d = logic.on_command(0.0, None)
    assert not d.boosted and d.v == 0.0
    assert logic.status_message() == "not boosting: unknown b"
    assert logic.status_level() == Level.WARN
    logic.on_command(0.0, None)
    logic.on_odom(1, 0.0, 6.0, 0.0, 2 * S)
    assert logic.on_command(0.0, None).boosted
    logic.reject(1, "odometry: frame 'odom', expected 'b/odom'")
    assert not logic.on_command(0.0, None).boosted
    logic.on_odom(1, 0.0, 6.0, 0.0, 3 * S)
    assert logic.on_command(0.0, None).boosted
    texts = [n.text for n in logic.drain_notices()]
    assert sum("not boosting: b never heard" in t for t in texts) == 1, texts
    assert sum("not boosting: b stale" in t for t in texts) == 1, texts
    assert sum("not boosting: b last message rejected" in t for t in texts) == 1, texts
    assert sum("every robot heard again" in t for t in texts) == 3, texts
    assert len(texts) == 6, texts  # each change said once


def test_placement_by_origin_and_by_localization_fixes() -> None:
    from apf_multi.fleet.supervisor import Placement

    fixed = Placement([(3.0, 3.0, -math.pi / 2)])
    x, y, _ = fixed.place(0, S, 1.0, 0.0, 0.0)
    assert (x, y) == pytest.approx((3.0, 2.0))
    amcl = Placement([(0.0, 0.0, 0.0)], localized=True)
    assert amcl.place(0, S, 1.0, 0.0, 0.0) is None  # no fix yet: not placed
    amcl.fix(0, S, 10.0, 5.0, math.pi / 2)  # at odometry (1, 0, 0) the robot is here
    x, y, yaw = amcl.place(0, 2 * S, 2.0, 0.0, 0.0)  # one more metre forward in odom
    assert (x, y, yaw) == pytest.approx((10.0, 6.0, math.pi / 2))



def test_a_fix_before_its_odometry_is_placed_exactly_when_that_odometry_comes() -> None:
    from apf_multi.fleet.supervisor import Placement

    amcl = Placement([(0.0, 0.0, 0.0)], localized=True)
    amcl.place(0, 1 * S, 1.0, 0.0, 0.0)
    amcl.fix(0, 2 * S, 5.0, 5.0, 0.0)  # odometry of 2 s not in yet: nearest (1 s) for now
    x, y, _ = amcl.place(0, 2 * S, 1.5, 0.0, 0.0)  # the odometry of the fix's stamp
    assert (x, y) == pytest.approx((5.0, 5.0)), "offset not recomputed from its own stamp"



def test_the_governor_runs_after_the_rule_on_the_poses_of_the_commands_stamp() -> None:
    """The headless order: the rule's boost, then the braking governor, for the master's
    row, every robot's pose at the command's stamp (the others as obstacles only)."""
    from apf_multi.core.geometry import Obstacles
    from apf_multi.core.strategies.paper import PaperParams
    from apf_multi.fleet.supervisor import Governor

    calls = []

    def apply(params, v, w, pose, radii, a_max, obstacles, active):
        calls.append((v.copy(), pose.copy(), active.copy(), params.governor_margin, w.copy()))
        v[active & (v > 0)] = np.minimum(v[active & (v > 0)], 0.25)

    gov = Governor(apply, PaperParams(governor_margin=0.03), np.array([0.3, 0.3]),
                   np.array([1.0, 1.0]), Obstacles())
    logic, _, _ = make(("m", "b"), ((20.0, 0.0), (20.0, 6.0)), governor=gov)
    logic.on_odom(0, 0.0, 0.0, 0.0, S, yaw=0.1)
    logic.on_odom(1, 1.0, 6.0, 0.0, S, yaw=0.2)
    logic.on_odom(0, 0.5, 0.0, 0.0, 2 * S, yaw=0.3)
    logic.on_odom(1, 1.5, 6.0, 0.0, 2 * S, yaw=0.4)
    d = logic.on_command(0.1, S, w=0.7)  # boosted to 0.6, governed to 0.25
    assert d.boosted and d.v == 0.25
    v, pose, active, margin, w = calls[-1]
    assert list(v) == [0.6, 0.0] and list(w) == [0.7, 0.0] and margin == 0.03
    assert pose.tolist() == [[0.0, 0.0, 0.1], [1.0, 6.0, 0.2]], "not the poses of its stamp"
    assert list(active) == [True, True]
    assert logic.on_command(0.1, None).v == 0.25 and calls[-1][1][0, 0] == 0.5  # latest
    assert logic.governed == 2


GOVERNED = """
name: governed
step: 0.05
defaults: {radius: 0.3, v_max: 0.5, w_max: 2.0, a_max: 0.5, alpha_max: 4.0}
supervisor: {enabled: true, strategy: paper, v_min: 0.2, d_min: 0.3}
robots:
  - {name: m, start: [0.0, 0.0, 0.0], goal: [10.0, 0.0], master: true}
  - {name: b, start: [0.0, 5.0, 0.0], goal: [10.0, 5.0]}
obstacles:
  - circle: {center: [1.0, 0.05], radius: 0.3}
"""


@pytest.mark.parametrize("x", [0.0, 0.35, 0.37])
def test_boost_then_governor_equals_the_headless_strategy(x) -> None:
    """The master's field command through the supervisor (the rule, then the scenario's
    governor) is the headless FleetController's master command, float for float, where
    the governor binds (x = 0.35, 0.37: boosted 0.2 capped near the pillar) and not."""
    from apf_multi.core.fleet import FleetController, observe
    from apf_multi.core.scenario import parse_scenario_text
    from apf_multi.fleet.supervisor import governor_for

    s = parse_scenario_text(GOVERNED, "governed")
    pose = np.array([[x, 0.0, 0.1], [0.0, 5.0, 0.0]])
    seen = observe(pose)
    want = FleetController.for_scenario(s).step(0.0, pose, np.array(s.goals),
                                                np.array([True, True]), seen=seen)
    assert want.boosted[0]
    sup = s.supervisor
    config = SupervisorConfig(tuple(s.names), "m", np.array(s.goals), np.full(2, 0.5),
                              v_min=sup.v_min, d_min=sup.d_min,
                              goal_tolerance=s.control.goal_tolerance,
                              governor=governor_for(s, s.names))
    logic = SupervisorLogic(config, Clock(1.0), Clock(1.0))
    for i in range(2):
        logic.on_odom(i, seen[i, 0], seen[i, 1], 0.0, S, yaw=seen[i, 2])
    got = logic.on_command(float(want.v_nav[0]), S, float(want.w[0]))
    assert got.v == want.v[0]
    assert (logic.governed == 1) == (want.v[0] < sup.v_min)


def test_state_stays_bounded_over_many_samples() -> None:
    """What the logic keeps does not grow with the samples it sees (the soak's per-node
    check, in a second): 3 robots' odometry, the master's stamped commands, checks, status
    and health; between sample 1000 and 3000 what the package holds grows by at most 2 KB
    (a list item a sample would be 16 KB and more)."""
    from memory_util import package_growth

    logic, node, wall = make(("m", "a", "b"), ((20.0, 0.0), (5.0, 5.0), (-5.0, 5.0)))

    def run(k0: int, k1: int) -> None:
        for k in range(k0, k1):
            node.t = wall.t = k * 0.1
            for i in range(3):
                assert logic.on_odom(i, 0.01 * k, float(i), 0.3, k * S // 10) is None
            logic.on_command(0.1, k * S // 10, 0.2)
            logic.sent()
            if k % 10 == 0:
                logic.check()
                logic.health()
                logic.status_values()
            logic.drain_notices()

    kept = package_growth(run, warm=1000, more=2000)
    assert kept <= 2048, f"{kept} bytes more kept after 2000 more samples"
