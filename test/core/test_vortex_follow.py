"""The vortex_follow strategy: keep right, follow boundaries when no progress (on the goal's
side, legs measured in metres that double when a side was wrong), brake in time."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from apf_multi.core.families import generate
from apf_multi.core.fleet import FleetController
from apf_multi.core.runner import run
from apf_multi.core.scenario import load_scenario, parse_scenario

REPO = Path(__file__).resolve().parents[2]


def outcome(family: str, seed: int, strategy: str) -> dict:
    s = parse_scenario(generate(family, seed=seed, strategy=strategy))
    r = run(s, stop_on_deadlock=10.0)
    return r.summary().to_dict()


def reached(summary: dict) -> bool:
    return all(r["reached"] for r in summary["robots"].values())


@pytest.mark.parametrize("family", ["corridor", "utrap", "door"])
def test_frees_what_the_plain_field_and_the_paper_leave_stuck(family):
    freed = 0
    for seed in range(8):
        plain = outcome(family, seed, "none")
        if reached(plain):
            continue
        ours = outcome(family, seed, "vortex_follow")
        assert ours["collisions"] == 0, (family, seed)
        freed += reached(ours)
    assert freed >= 3, family


def test_a_robot_without_progress_follows_and_leaves_when_closer():
    s = parse_scenario(generate("utrap", seed=1, strategy="vortex_follow"))
    esc = FleetController.for_scenario(s).strategy
    pose = np.array([[0.0, 0.0, 0.0]])
    for k in range(80):  # 4 s at the same place: no progress for follow_window (3 s)
        esc.before_plan(k * 0.05, pose, np.zeros(1), np.array([10.0]))
    assert esc.following[0] and esc.follows == 1
    esc.before_plan(4.05, pose, np.zeros(1), np.array([9.4]))  # 0.6 m closer: leaves
    assert not esc.following[0]


def test_governor_brakes_in_time_for_a_wall_ahead():
    data = generate("utrap", seed=1, strategy="vortex_follow")
    s = parse_scenario(data)
    esc = FleetController.for_scenario(s).strategy
    # robot 0 faces the cup's bottom from inside at 0.4 m clearance, commanded v_max
    wall = s.obstacles.polygons()[0]
    x = wall[:, 0].min() - s.radii[0] - 0.4
    pose = np.array([[x, 0.0, 0.0]])
    v, w = np.array([1.5]), np.zeros(1)
    esc.before_plan(0.0, pose, np.zeros(1), np.array([5.0]))
    esc.command(v, w, pose, np.array([5.0]), np.ones(1, bool))
    a = s.limits.a_max[0]
    assert v[0] ** 2 / (2 * a) <= 0.4 - esc.params.governor_margin + 1e-9
    pose[0, 2] = np.pi  # facing away: no limit
    v = np.array([1.5])
    esc.command(v, w, pose, np.array([5.0]), np.ones(1, bool))
    assert v[0] == 1.5


def with_strategy(s, strategy: str = "vortex_follow", **values):
    return replace(s, supervisor=replace(s.supervisor, strategy=strategy, enabled=True,
                                         values={**s.supervisor.values, **values}))


@pytest.mark.parametrize("case", ["case1", "case2"])
def test_solves_both_paper_cases(case):
    """Robot 2 used to shuttle along the right arm (boundary following always turned the
    same way); it now follows toward the goal's side, to the door."""
    s = with_strategy(load_scenario(REPO / f"config/{case}.yaml"))
    m = run(s).summary()
    assert all(r.reached for r in m.robots.values()), m.robots
    assert m.collisions == 0


@pytest.mark.parametrize("scene", ["cup_2", "cup_5", "cup_10", "cup_15", "long_door_10",
                                   "long_door_40", "long_door_150"])
def test_held_out_cups_of_any_depth_and_doors_in_walls_of_any_length(scene):
    """Hand-written scenes nobody tuned for (benchmarks/heldout): cups 2-15 m deep, doors in
    walls 10-150 m long (off-centre), with the scale-free defaults."""
    s = with_strategy(load_scenario(REPO / f"benchmarks/heldout/{scene}.yaml"))
    m = run(s).summary()
    assert all(r.reached for r in m.robots.values()), (scene, m.robots)
    assert m.collisions == 0


def wall_world(goal_x: float) -> dict:
    """One robot below a 60 m wall (y = 0), goal above it at ``goal_x``."""
    return {"defaults": {"radius": 0.5, "v_max": 1.0, "a_max": 1.0, "w_max": 2.0},
            "robots": [{"name": "r", "start": [0.0, -1.2, 1.5708], "goal": [goal_x, 6.0],
                        "master": True}],
            "obstacles": [{"wall": {"from": [-30.0, 0.0], "to": [30.0, 0.0],
                                    "thickness": 0.2}}],
            "supervisor": {"enabled": True, "strategy": "vortex_follow"}}


def stalled_below_the_wall(goal_x: float):
    """The strategy of a robot stalled 1.2 m below the wall until it starts following."""
    s = parse_scenario(wall_world(goal_x))
    esc = FleetController.for_scenario(s).strategy
    t, distance = 0.0, np.array([np.hypot(goal_x, 7.2)])
    while not esc.following[0]:
        esc.before_plan(t, np.array([[0.0, -1.2, 1.5708]]), np.zeros(1), distance)
        t += 0.05
    return esc, t


def along_the_wall(esc, x: float, goal_x: float) -> float:
    """The x component of the follower's total pull (its field's attraction plus the
    strategy's force) at ``x`` below the wall."""
    attraction = (goal_x - x) + 1j * 7.2
    return float((esc.extra_force(0.0, np.array([abs(attraction)]), 1.0)[0]
                  + attraction).real)


@pytest.mark.parametrize("goal_x", [-10.0, 10.0])
def test_the_follow_goes_to_the_goals_side(goal_x):
    esc, _ = stalled_below_the_wall(goal_x)
    assert np.sign(along_the_wall(esc, 0.0, goal_x)) == np.sign(goal_x)


def test_a_follow_that_gets_no_closer_turns_back_after_a_leg_in_metres_then_doubles():
    esc, t = stalled_below_the_wall(0.0)  # goal straight above: both ways lead away
    p, first = esc.params, esc.leg_length[0]
    assert first == pytest.approx(max(p.follow_distance, 3.0 * 7.2), rel=1e-3)
    way = np.sign(along_the_wall(esc, 0.0, 0.0))
    x = 0.0
    while esc.turns == 0:  # drive along the wall at 1 m/s, the goal getting farther
        x += way * 0.05
        esc.before_plan(t, np.array([[x, -1.2, 0.0]]), np.ones(1),
                        np.array([np.hypot(x, 7.2)]))
        t += 0.05
        assert esc.following[0]
    assert abs(x) == pytest.approx(first, abs=0.1)  # turned after the leg, in metres
    assert esc.leg_length[0] == pytest.approx(2.0 * first)
    assert np.sign(along_the_wall(esc, x, 0.0)) == -way
