"""Load-time warnings for scenarios that cannot succeed (apf_multi.core.feasibility)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from apf_multi.core.feasibility import ScenarioWarning
from apf_multi.core.runner import run
from apf_multi.core.scenario import feasibility_warnings, load_scenario, parse_scenario_text

REPO = Path(__file__).resolve().parents[2]
ROOM = """\
  - {wall: {from: [0, 0], to: [10, 0], thickness: 0.2}}
  - {wall: {from: [10, 0], to: [10, 8], thickness: 0.2}}
  - {wall: {from: [10, 8], to: [0, 8], thickness: 0.2}}
  - {wall: {from: [0, 8], to: [0, 0], thickness: 0.2}}
"""


def scene(robots: str, obstacles: str = ROOM, gains: str = "") -> str:
    return (f"defaults: {{radius: 0.2, v_max: 0.5, a_max: 1.0}}\nduration: 120\n{gains}"
            f"robots:\n{robots}obstacles:\n{obstacles}")


def test_shared_goals_name_both_robots(tmp_path):
    path = tmp_path / "shared.yaml"
    path.write_text(scene("  - {name: a, start: [1, 1], goal: [5, 5]}\n"
                          "  - {name: b, start: [2, 1], goal: [5.1, 5]}\n"))
    with pytest.warns(ScenarioWarning, match="'a' and 'b' have goals 0.1 m apart"):
        s = load_scenario(path)
    assert any("'a' and 'b'" in w for w in s.warnings)


@pytest.mark.parametrize("clearance", [0.25, 1.0, 1.6])
def test_a_goal_inside_a_repulsion_is_reported_with_the_distance_it_is_held_short(clearance):
    """The issue's room: explicit gains with rho0 2 m, a goal near a wall; the predicted
    shortfall is where the run actually stops."""
    goal_x = 10.0 - 0.1 - 0.2 - clearance
    text = scene(f"  - {{name: a, start: [1, 3], goal: [{goal_x}, 3]}}\n",
                 "  - {wall: {from: [10, -2], to: [10, 8], thickness: 0.2}}\n",
                 "gains: {k_att: 1.0, eta_obstacle: 40.0, rho0_obstacle: 2.0, "
                 "eta_robot: 150.0, rho0_robot: 4.0}\n")
    s = parse_scenario_text(text)
    (found,) = feasibility_warnings(s)
    short = float(found.split("about ")[1].split(" m")[0])
    stopped = float(np.linalg.norm(run(s).trace.pose[-1, 0, :2] - s.goals[0]))
    assert "'a'" in found and "obstacle 0" in found
    assert short == pytest.approx(stopped, rel=0.1)


def test_the_defaults_keep_the_same_goals_clear():
    """Without gains, the defaults' rho0 is capped by the goal clearance: no warning."""
    s = parse_scenario_text(scene("  - {name: a, start: [1, 3], goal: [9.45, 3]}\n"))
    assert feasibility_warnings(s) == ()
    r = run(s)
    assert np.linalg.norm(r.trace.pose[-1, 0, :2] - s.goals[0]) <= s.control.goal_tolerance


def test_a_goal_between_two_parked_robots_is_held_short():
    s = parse_scenario_text(scene(
        "  - {name: a, start: [1, 1], goal: [5, 4]}\n"
        "  - {name: b, start: [1, 7], goal: [5.9, 4]}\n",
        gains="gains: {rho0_robot: 1.5, eta_robot: 3.0}\n"))
    found = feasibility_warnings(s)
    assert any("holds 'a'" in w and "'b''s goal" in w for w in found)


def test_corridor_walls_on_both_sides_cancel():
    """A goal inside the repulsion of two walls that cancel is reachable: no warning."""
    walls = ("  - {wall: {from: [0, -0.4], to: [20, -0.4], thickness: 0.2}}\n"
             "  - {wall: {from: [0, 0.4], to: [20, 0.4], thickness: 0.2}}\n")
    s = parse_scenario_text(scene("  - {name: a, start: [1, 0], goal: [15, 0]}\n", walls,
                                  "gains: {rho0_obstacle: 0.5}\n"))
    assert feasibility_warnings(s) == ()


def test_a_goal_out_of_reach_of_its_robot_is_reported():
    s = parse_scenario_text(scene("  - {name: a, start: [1, 1], goal: [12, 5]}\n"
                                  "  - {name: b, start: [3, 1], goal: [4, 4]}\n"))
    (found,) = [w for w in feasibility_warnings(s) if "cannot get" in w]
    assert "'a'" in found and "'b'" not in found
    # a door just wider than the robot is a path; one narrower is not
    for gap, blocked in ((0.5, False), (0.3, True)):
        inner = (f"  - {{wall: {{from: [5, 0], to: [5, {4 - gap / 2}], thickness: 0.2}}}}\n"
                 f"  - {{wall: {{from: [5, {4 + gap / 2}], to: [5, 8], thickness: 0.2}}}}\n")
        s = parse_scenario_text(scene("  - {name: a, start: [1, 4], goal: [9, 4]}\n",
                                      ROOM + inner))
        assert any("cannot get" in w for w in feasibility_warnings(s)) == blocked, gap


def test_the_papers_cases_and_the_held_out_room_load_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error", ScenarioWarning)
        for path in (REPO / "config/case1.yaml", REPO / "config/case2.yaml",
                     REPO / "benchmarks/heldout/room_small_table.yaml"):
            assert load_scenario(path).warnings == ()
