"""PlannerLogic decisions with a fake clock: no DDS, milliseconds each."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from apf_multi.core.control import ControlGains, Limits
from apf_multi.core.fields import Gains
from apf_multi.core.geometry import Obstacles
from apf_multi.fleet.health import Level
from apf_multi.fleet.planner import Command, NoteList, PlannerConfig, PlannerLogic, Pose

S = 1_000_000_000


class Clock:
    def __init__(self) -> None:
        self.t = 100.0
        self.wall = 1000.0

    def now(self) -> float:
        return self.t

    def monotonic(self) -> float:
        return self.wall

    def advance(self, dt: float, wall: bool = True) -> None:
        self.t += dt
        if wall:
            self.wall += dt


NO_OBSTACLES = Obstacles()


def make(names=("a", "b"), me=0, goal=(10.0, 0.0), obstacles=NO_OBSTACLES, **config):
    clock = Clock()
    n = len(names)
    cfg = PlannerConfig(names=tuple(names), me=me, **config)
    notes = NoteList()
    inf = np.full(n, np.inf)
    logic = PlannerLogic(cfg, radii=[0.3] * n, gains=Gains(rho0_robot=1.0, rho0_obstacle=0.5),
                         control=ControlGains(goal_tolerance=0.2),
                         limits=Limits(np.full(n, 0.5), np.full(n, 2.0), inf, inf),
                         goal=goal, obstacles=obstacles, clock=clock.now,
                         wall=clock.monotonic, notes=notes)
    return logic, clock, notes


def odom(stamp, x, y=0.0, yaw=0.0, frame="odom"):
    return Pose(stamp, frame, x, y, yaw)


def test_never_heard_neighbour_stops_the_robot_said_once():
    logic, clock, notes = make()
    logic.on_odometry(0, odom(S, 0.0))
    for _ in range(5):
        cmd = logic.tick()
        assert (cmd.v, cmd.w) == (0.0, 0.0) and "b odometry: never heard" in cmd.reason
        clock.advance(0.05)
    assert len([w for w in notes.warnings if "unknown neighbours" in w]) == 1
    logic.on_odometry(1, odom(S, 5.0, 3.0))
    cmd = logic.tick()
    assert cmd.v > 0 and cmd.reason == ""
    assert "every neighbour is heard again" in notes.infos


def test_no_phantom_neighbour_at_a_scenario_start():
    """The neighbour's pose is only ever what it sent, never an assumed start."""
    logic, clock, _ = make()
    assert not logic.neighbour_heard(1)
    logic.on_odometry(0, odom(S, 0.0))
    assert logic.tick().v == 0.0


def test_stale_neighbour_stops_and_a_fresh_one_resumes():
    logic, clock, notes = make(neighbour_timeout=0.5)
    logic.on_odometry(1, odom(S, 5.0, 3.0))
    for k in range(12):  # own odometry keeps coming, the neighbour's stops
        logic.on_odometry(0, odom(S + k * S // 20, 0.0))
        cmd = logic.tick()
        clock.advance(0.05)
        if k < 9:
            assert cmd.v > 0, k
    assert cmd.v == 0.0 and "stale" in cmd.reason
    logic.on_odometry(1, odom(2 * S, 5.0, 3.0))
    assert logic.tick().v > 0


def test_rejected_neighbour_frame_stops_until_a_good_message():
    logic, clock, notes = make()
    logic.on_odometry(0, odom(S, 0.0))
    logic.on_odometry(1, odom(S, 5.0, 3.0))
    assert logic.tick().v > 0
    logic.reject("odom", 1, "odometry: frame 'odom', expected 'b/odom'")
    cmd = logic.tick()
    assert cmd.v == 0.0 and "expected 'b/odom'" in cmd.reason
    assert notes.rejections[-1][0] == "b odom"
    logic.on_odometry(1, odom(S + 1, 5.0, 3.0))
    assert logic.tick().v > 0


def test_cap_never_heard_is_zero_far_stale_is_capped_near_is_zero():
    logic, clock, _ = make(unknown_neighbour="cap", neighbour_timeout=0.5, a_max=1.0,
                           period=0.05)
    logic.on_odometry(0, odom(S, 0.0))
    assert logic.tick().v == 0.0  # never heard: the gap is unknown
    logic.on_odometry(1, odom(S, 0.0, 5.0))  # 5 m to the side
    clock.advance(1.0)
    logic.on_odometry(0, odom(2 * S, 0.0))
    cmd = logic.tick()
    # gap = 5 - 0.6 - 0.5 m/s * 1 s = 3.9 m: cap a(sqrt(T^2 + 2g/a) - T) ~ 2.74 > v_max
    assert cmd.v == pytest.approx(0.5)  # the cap is above v_max here
    clock.advance(8.0)  # it may have covered the whole gap by now
    logic.on_odometry(0, odom(10 * S, 0.0))
    assert logic.tick().v == 0.0


def test_cap_value_follows_the_braking_rule():
    logic, clock, _ = make(unknown_neighbour="cap", neighbour_timeout=0.1, a_max=1.0,
                           period=0.05)
    logic.on_odometry(1, odom(S, 1.5, 0.0))  # right ahead, 1.5 m
    clock.advance(0.5)
    logic.on_odometry(0, odom(S, 0.0))
    gap = 1.5 - 0.6 - 0.5 * 0.5
    cap = 1.0 * (math.sqrt(0.05 ** 2 + 2 * gap / 1.0) - 0.05)
    assert logic._cap(1, clock.now()) == pytest.approx(cap)
    assert abs(logic.command().v) <= cap + 1e-12


def test_own_odometry_stale_gives_zero_said_once_and_negative_age_is_stale():
    logic, clock, notes = make(names=("a",), odom_timeout=0.3)
    logic.on_odometry(0, odom(S, 0.0))
    assert logic.tick().v > 0
    clock.advance(0.4)
    assert logic.tick().v == 0.0 and logic.tick().v == 0.0
    assert len([w for w in notes.warnings if "stale" in w]) == 1
    logic.on_odometry(0, odom(2 * S, 0.0))
    assert logic.tick().v > 0 and "odometry is back" in notes.infos
    clock.advance(-5.0)  # the clock went back
    assert logic.tick().v == 0.0


def test_one_command_per_tick_and_the_wall_watchdog_only_when_the_timer_stops():
    logic, clock, _ = make(names=("a",), wall_timeout=2.0, period=0.05, odom_timeout=0.0)
    logic.on_odometry(0, odom(S, 0.0))
    clock.advance(3.0)  # no odometry for 3 wall s
    cmd = logic.tick()
    assert cmd.v == 0.0 and "wall s" in cmd.reason
    assert logic.wall_tick() is None  # the control timer sent this period's zero
    clock.advance(0.2)  # the node clock... and wall time go on; the timer stopped firing
    late = logic.wall_tick()
    assert late is not None and late.v == 0.0
    assert logic.wall_tick() is None  # not twice in one period
    assert logic.commands_sent == 2


def test_goal_latching_and_a_new_goal():
    logic, clock, notes = make(names=("a",), goal=(1.0, 0.0))
    logic.on_odometry(0, odom(S, 0.9))
    assert logic.tick().reason == "at the goal"
    logic.on_odometry(0, odom(2 * S, 0.5))  # pushed away: stays latched
    assert logic.tick().v == 0.0 and not logic.active
    logic.set_goal(3.0, 0.0)
    assert logic.tick().v > 0 and logic.active
    assert any("reached goal" in m for m in notes.infos)


def test_waiting_for_obstacles_is_said_once_and_not_silent():
    logic, clock, notes = make(names=("a",), obstacles=None, wait_for_obstacles=True,
                               labels={"obstacles": ("/obstacles",)})
    logic.on_odometry(0, odom(S, 0.0))
    for _ in range(3):
        cmd = logic.tick()
        assert cmd.v == 0.0 and "waiting for obstacles on /obstacles" in cmd.reason
    assert len([w for w in notes.warnings if "waiting for obstacles" in w]) == 1
    health = {h.name.split(": ")[1]: h for h in logic.health("/a/planner")}
    assert health["inputs"].level == Level.WARN
    logic.on_obstacles(Obstacles())
    assert logic.tick().v > 0


def test_lockstep_waits_for_every_neighbour_at_the_first_sample_then_only_live_ones():
    logic, clock, _ = make(names=("a", "b", "c"), lockstep=True)
    assert logic.on_odometry(0, odom(0, 0.0)) is None
    assert logic.on_odometry(1, odom(0, 5.0, 3.0)) is None  # c not in yet
    cmd = logic.on_odometry(2, odom(0, 5.0, -3.0))
    assert cmd is not None and cmd.stamp_ns == 0 and cmd.v > 0
    # sample 1: c's stream died after sample 0; b keeps up
    assert logic.on_odometry(0, odom(S // 20, 0.0)) is None
    cmd = logic.on_odometry(1, odom(S // 20, 5.0, 3.0))
    # c kept up with sample 0 (the previous), so it is still waited for at sample 1
    assert cmd is None
    logic.on_odometry(0, odom(S // 10, 0.0))  # sample 2 supersedes 1; c is behind now
    cmd = logic.on_odometry(1, odom(S // 10, 5.0, 3.0))
    assert cmd is not None and cmd.stamp_ns == S // 10


def test_lockstep_sample_sent_again_is_answered_again_without_computing():
    """A lockstep simulator publishes a sample again when an answer did not come: the
    planner offers the answer it gave, flagged a repeat (the node sends it again), and
    does not compute or step its strategy twice."""
    logic, clock, _ = make(lockstep=True)
    logic.on_odometry(1, odom(0, 2.0, 0.5))
    first = logic.on_odometry(0, odom(0, 0.0))
    assert first is not None and first.stamp_ns == 0 and first.v > 0
    computed = []
    real_command = logic.command
    logic.command = lambda: computed.append(1) or real_command()  # type: ignore[method-assign]
    assert logic.on_odometry(1, odom(0, 2.0, 0.5)) is None  # a neighbour's again: no answer
    again = logic.on_odometry(0, odom(0, 0.0))
    assert again == replace(first, repeat=True) and not computed and logic.commands_sent == 1
    logic.on_odometry(1, odom(S // 20, 2.0, 0.5))
    nxt = logic.on_odometry(0, odom(S // 20, 0.01))
    assert nxt is not None and nxt.stamp_ns == S // 20 and computed == [1]


def test_lockstep_command_equals_the_field_row():
    from apf_multi.core.fleet import plan

    logic, clock, _ = make(lockstep=True)
    logic.on_odometry(0, odom(0, 0.0, 0.0, 0.3))
    cmd = logic.on_odometry(1, odom(0, 2.0, 0.5))
    pose = np.array([[0.0, 0.0, 0.3], [2.0, 0.5, 0.0]])
    goals = np.array([[10.0, 0.0], [2.0, 0.5]])
    inf = np.full(2, np.inf)
    v, w = plan(pose, goals, np.full(2, 0.3), Obstacles(), logic.gains, logic.control,
                Limits(np.full(2, 0.5), np.full(2, 2.0), inf, inf), np.array([True, False]))
    assert (cmd.v, cmd.w) == (v[0], w[0])


def test_odometry_is_placed_in_the_fleet_frame_by_its_origin():
    origins = np.array([[0.0, 0.0, 0.0], [3.0, 3.0, -math.pi / 2]])
    logic, clock, _ = make(origins=origins, frame="map")
    logic.on_odometry(1, odom(S, 1.0, 0.0, 0.0, frame="b/odom"))
    assert logic.pose[1] == pytest.approx([3.0, 2.0, -math.pi / 2])
    logic.on_odometry(0, odom(S, 1.0, 0.0))
    assert logic.pose[0] == pytest.approx([1.0, 0.0, 0.0])


def test_localization_pose_is_odometry_corrected_by_the_latest_fix():
    logic, clock, _ = make(pose_source="localization", frame="map")
    logic.on_odometry(0, odom(S, 1.0, 0.0))
    logic.on_odometry(1, odom(S, 0.0, 0.0))
    cmd = logic.tick()
    assert cmd.v == 0.0 and "no pose yet" in cmd.reason  # no fix of its own yet
    # the fix says: at the odometry of stamp S, the robot is at (2, 1) facing +y in map
    logic.on_fix(0, Pose(S, "map", 2.0, 1.0, math.pi / 2))
    logic.on_fix(1, Pose(S, "map", 6.0, 4.0, 0.0))
    assert logic.pose[0] == pytest.approx([2.0, 1.0, math.pi / 2])
    logic.on_odometry(0, odom(2 * S, 2.0, 0.0))  # 1 m further forward in odom
    assert logic.pose[0] == pytest.approx([2.0, 2.0, math.pi / 2])
    cmd = logic.tick()
    assert cmd.reason == "" and cmd.w < 0  # known: it turns towards the goal at (10, 0)


def test_mocap_gives_every_pose_own_included():
    logic, clock, _ = make(pose_source="mocap", frame="map")
    logic.on_odometry(0, odom(S, 99.0))  # odometry does not place the robot
    assert logic.tick().reason.startswith("no pose of a yet")
    logic.on_poses(S, np.array([[1.0, 0.0, 0.0], [5.0, 3.0, 0.0]]))
    assert logic.pose[0] == pytest.approx([1.0, 0.0, 0.0])
    assert logic.tick().v > 0
    clock.advance(1.0)
    assert logic.tick().v == 0.0  # the PoseArray went stale


def test_own_restart_forgets_every_stamp():
    logic, clock, notes = make()
    logic.on_odometry(1, odom(50 * S, 5.0, 3.0))
    logic.on_odometry(0, odom(50 * S, 0.0))
    logic.on_odometry(0, odom(S, 0.0))  # 49 s back: a restarted simulation
    assert notes.rejections[-1][0] == "odom time"
    assert logic.odom[1].stamp == -1 and logic.odom[0].stamp == S
    assert logic.on_odometry(1, odom(S, 5.0, 3.0)) is None  # not refused as late
    assert logic.odom[1].stamp == S


def test_startup_report_says_what_was_received():
    logic, clock, _ = make(names=("a", "b", "c"))
    logic.on_odometry(0, odom(S, 0.0))
    logic.on_odometry(2, odom(S, 5.0, 2.0))
    report = logic.received_report()
    assert "own pose: heard" in report and "b: b odometry: never heard" in report
    assert "c: heard" in report


def test_health_levels():
    logic, clock, _ = make()
    h = {s.name.split(": ")[1]: s for s in logic.health("/a/planner")}
    assert h["inputs"].level == Level.ERROR and h["commands"].level == Level.WARN
    logic.on_odometry(0, odom(S, 0.0))
    logic.on_odometry(1, odom(S, 5.0, 3.0))
    logic.tick()
    h = {s.name.split(": ")[1]: s for s in logic.health("/a/planner")}
    assert all(s.level == Level.OK for s in h.values()), h
    assert h["neighbours"].value("heard") == "1" and h["commands"].value("sent") == "1"
    clock.advance(2.0)
    h = {s.name.split(": ")[1]: s for s in logic.health("/a/planner")}
    assert h["neighbours"].level == Level.ERROR and h["inputs"].level == Level.ERROR


def test_late_odometry_is_dropped_and_counted():
    logic, clock, notes = make(names=("a",))
    logic.on_odometry(0, odom(10 * S + S // 10, 1.1))
    logic.on_odometry(0, odom(10 * S + S // 20, -5.0))
    assert logic.pose[0, 0] == 1.1 and notes.rejections[-1][0] == "odom"


def test_strategy_needs_the_fleets_scenario():
    with pytest.raises(ValueError, match="needs the scenario"):
        make(strategy="vortex")


def test_lockstep_answer_is_stamped_with_its_sample_timer_answer_is_not():
    logic, clock, _ = make(names=("a",), lockstep=True)
    assert logic.on_odometry(0, odom(7 * S, 0.0)).stamp_ns == 7 * S
    free, clock, _ = make(names=("a",))
    free.on_odometry(0, odom(7 * S, 0.0))
    assert free.tick().stamp_ns is None  # the node stamps it with its current time
    assert replace(free.tick(), stamp_ns=1).stamp_ns == 1


def test_localization_fixes_need_no_freshness_odometry_carries_the_pose():
    """AMCL publishes only when the robot moves: an old fix with fresh odometry is known."""
    logic, clock, _ = make(pose_source="localization", frame="map", neighbour_timeout=0.5)
    for i, (x, y) in enumerate([(0.0, 0.0), (5.0, 3.0)]):
        logic.on_odometry(i, odom(S, 0.0))
        logic.on_fix(i, Pose(S, "map", x, y, 0.0))
    for k in range(1, 40):  # 2 s: odometry keeps coming, no new fix
        clock.advance(0.05)
        for i in range(2):
            logic.on_odometry(i, odom(S + k * S // 20, 0.0))
    cmd = logic.tick()
    assert cmd.v > 0 and cmd.reason == ""
    logic.reject("pose", 1, "pose: frame 'odom', expected 'map'")
    assert "b pose: last message rejected" in logic.tick().reason


def test_fix_before_the_odometry_of_its_stamp_waits_for_it():
    """A simulator publishes amcl_pose(k) before odometry(k): the fix is placed with the
    odometry of its own stamp, not the one before (off by a step of motion)."""
    logic, clock, _ = make(names=("a",), pose_source="localization", frame="map")
    logic.on_odometry(0, odom(S, 1.0))
    logic.on_fix(0, Pose(2 * S, "map", 5.0, 5.0, 0.0))  # odometry of 2 S not in yet
    assert not logic.placed[0] and logic.tick().v == 0.0
    logic.on_odometry(0, odom(2 * S, 1.5))
    assert logic.placed[0] and logic.pose[0] == pytest.approx([5.0, 5.0, 0.0])


def _governed_scenario():
    from apf_multi.core.scenario import parse_scenario

    return parse_scenario({
        "robots": [{"name": "a", "start": [0.0, 0.0, 0.0], "goal": [4.0, 0.0],
                    "radius": 0.3, "v_max": 0.5, "a_max": 0.2},
                   {"name": "b", "start": [1.2, 0.0, 3.14159], "goal": [-3.0, 0.0],
                    "radius": 0.3, "v_max": 0.5, "a_max": 0.2}],
        "gains": {"rho0_robot": 0.5}})


def test_strategy_none_governs_its_row_as_the_headless_step():
    """Where the braking governor binds, the planner's row equals FleetController's."""
    from apf_multi.core.fleet import FleetController, observe

    scenario = _governed_scenario()
    pose = scenario.starts
    ctl = FleetController.for_scenario(scenario, enabled=False)
    head = ctl.step(0.0, pose, scenario.goals, np.ones(2, dtype=bool), seen=observe(pose))
    free = FleetController.for_scenario(scenario.with_supervisor(False), enabled=False)
    free.strategy.params = replace(free.strategy.params, governor=False)
    ungoverned = free.step(0.0, pose, scenario.goals, np.ones(2, dtype=bool),
                           seen=observe(pose))
    assert head.v[0] < ungoverned.v[0], "the governor does not bind here"
    clock = Clock()
    for govern, expected in ((True, head.v[0]), (False, ungoverned.v[0])):
        cfg = PlannerConfig(names=("a", "b"), me=0, scenario=scenario, govern=govern,
                            lockstep=True)
        inf = np.full(2, np.inf)
        logic = PlannerLogic(cfg, radii=scenario.radii, gains=scenario.gains,
                             control=scenario.control,
                             limits=Limits(scenario.limits.v_max, scenario.limits.w_max,
                                           inf, inf),
                             goal=(4.0, 0.0), obstacles=scenario.obstacles, clock=clock.now,
                             wall=clock.monotonic)
        seen = observe(pose)
        logic.on_odometry(0, odom(0, *seen[0]))
        cmd = logic.on_odometry(1, odom(0, *seen[1]))
        assert cmd.v == expected and cmd.w == head.w[0]


def _boosting_logic():
    """A lockstep ``vmin_all`` planner whose robot faces away from its goal: every own
    sample is boosted to v_min."""
    from apf_multi.core.scenario import parse_scenario

    scenario = parse_scenario({
        "robots": [{"name": "a", "start": [0.0, 0.0, math.pi], "goal": [6.0, 0.0],
                    "radius": 0.3, "v_max": 0.5},
                   {"name": "b", "start": [0.0, 4.0, 0.0], "goal": [0.0, 8.0],
                    "radius": 0.3, "v_max": 0.5}],
        "supervisor": {"enabled": True, "strategy": "vmin_all", "v_min": 0.3, "d_min": 0.5}})
    clock = Clock()
    cfg = PlannerConfig(names=("a", "b"), me=0, scenario=scenario, strategy="vmin_all",
                        lockstep=True)
    return PlannerLogic(cfg, radii=scenario.radii, gains=scenario.gains,
                        control=scenario.control, limits=scenario.limits, goal=(6.0, 0.0),
                        obstacles=scenario.obstacles, clock=clock.now, wall=clock.monotonic)


def test_boosted_samples_counted_once_each_in_a_few_bytes():
    """The strategy's boosted samples (a run's boosts: their union over the planners): a
    republished sample and a restarted run's samples of the same times count once; what is
    kept grows by at most 16 bytes a boosted sample (a set of ints took ~60)."""
    from memory_util import package_growth

    logic = _boosting_logic()

    def sample(stamp: int) -> Command | None:
        logic.on_odometry(1, odom(stamp, 0.0, 4.0))
        return logic.on_odometry(0, odom(stamp, 0.0, 0.0, math.pi))

    def run(k0: int, k1: int) -> None:
        for k in range(k0, k1):
            assert sample(k * S // 10).v == pytest.approx(0.3)

    kept = package_growth(run, warm=100, more=2000)
    assert kept <= 16 * 2000, f"{kept / 2000:.0f} bytes kept per boosted sample"
    sample(2099 * S // 10)  # republished
    for k in range(20):  # a restarted run: stamps from 0 again
        sample(k * S // 10)
    assert logic.boosted_stamps == {k * S // 10 for k in range(2100)}
    assert logic.boosts == 2100
    boosting = next(h for h in logic.health("p") if h.name == "p: boosting")
    assert boosting.value("boosts") == "2100"


def test_state_stays_bounded_over_many_samples():
    """What the logic keeps does not grow with the samples it sees (the soak's per-node
    check, in a second): lockstep on the PoseArray of 3 robots and its own odometry, a new
    goal now and then, health; between sample 1000 and 3000 what the package holds grows
    by at most 2 KB (a list item a sample would be 16 KB and more)."""
    from memory_util import package_growth

    logic, clock, notes = make(names=("a", "b", "c"), lockstep=True, pose_source="poses",
                               goal=(30.0, 0.0))
    pose = np.array([[0.0, 0.0, 0.0], [5.0, 5.0, 0.0], [-5.0, 5.0, 0.0]])

    def run(k0: int, k1: int) -> None:
        for k in range(k0, k1):
            clock.advance(0.1)
            pose[0, 0] = 0.01 * k
            logic.on_poses(k * S // 10, pose.copy())
            assert logic.on_odometry(0, odom(k * S // 10, *pose[0])).v > 0
            if k % 10 == 0:
                logic.health("p")
            if k % 500 == 0:
                logic.set_goal(30.0 + k / 500, 0.0)
        notes.infos.clear()  # (the test's own record of what was said)

    kept = package_growth(run, warm=1000, more=2000)
    assert kept <= 2048, f"{kept} bytes more kept after 2000 more samples"


def test_lockstep_sample_sent_again_is_answered_without_a_missing_neighbour():
    """A neighbour's sample lost on a connection still matching is not sent again: when the
    simulator sends the own sample again, the planner answers with what has come, a
    never-heard neighbour unknown (stop), one heard before at its previous pose, and says so;
    the neighbour's next sample is waited for again."""
    logic, clock, notes = make(lockstep=True)
    assert logic.on_odometry(0, odom(0, 0.0)) is None  # b's first sample lost: waiting
    first = logic.on_odometry(0, odom(0, 0.0))  # the simulator sends it again
    assert first is not None and first.stamp_ns == 0 and first.v == 0.0
    assert "never heard" in first.reason and not first.repeat
    assert any("t = 0.000 s came again; answering without b odometry" in w
               for w in notes.warnings)
    logic.on_odometry(1, odom(S // 20, 2.0, 0.5))
    nxt = logic.on_odometry(0, odom(S // 20, 0.01))
    assert nxt is not None and nxt.v > 0 and nxt.stamp_ns == S // 20
    assert logic.on_odometry(0, odom(2 * S // 20, 0.02)) is None  # b keeps up: waited for
    again = logic.on_odometry(0, odom(2 * S // 20, 0.02))
    assert again is not None and again.stamp_ns == 2 * S // 20 and again.v > 0
