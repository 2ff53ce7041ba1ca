"""Escape strategies: each one does what its docstring says, reproducibly."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from apf_multi.core.escape import STRATEGIES, make_escape
from apf_multi.core.fields import Gains, forces
from apf_multi.core.geometry import Obstacles
from apf_multi.core.runner import run
from apf_multi.core.scenario import load_scenario, parse_scenario

REPO = Path(__file__).resolve().parents[2]


def case2(strategy: str):
    s = load_scenario(REPO / "config/case2.yaml")
    return replace(s, supervisor=replace(s.supervisor, strategy=strategy,
                                         enabled=strategy != "none"))


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_every_strategy_runs_and_is_reproducible(strategy):
    s = case2(strategy)
    a, b = run(s, stop_on_deadlock=20.0), run(s, stop_on_deadlock=20.0)
    assert a.strategy == strategy
    assert np.array_equal(a.trace.pose, b.trace.pose)


def test_none_deadlocks_and_stops_early_when_asked():
    result = run(case2("none"), stop_on_deadlock=10.0)
    assert result.trace.t[-1] < 60.0  # stuck from ~36 s: ended 10 s later, not at 200 s


def test_vortex_turns_repulsion_by_its_share():
    obstacles = Obstacles.build([((0.0, 0.0), 1.0)])
    pos, goals, radii = np.array([[2.0, 0.0]]), np.array([[2.0, 0.0]]), np.array([0.5])
    plain = forces(pos, goals, radii, obstacles, Gains(rho0_obstacle=3.0)).repulsive[0]
    turned = forces(pos, goals, radii, obstacles, Gains(rho0_obstacle=3.0, vortex=1.0)).total[0]
    assert plain[0] > 0 and plain[1] == 0
    assert turned == pytest.approx([plain[0], plain[0]])  # (1 + i) * F: 45 degrees, left


def test_vmin_all_boosts_every_robot_far_from_goal():
    esc = make_escape(case2("vmin_all"), True)
    v, w = np.array([0.0, 0.1]), np.zeros(2)
    boosted = esc.command(v, w, np.zeros((2, 3)), np.array([5.0, 5.0]), np.ones(2, bool))
    assert boosted and v == pytest.approx([0.8, 0.9])


def paper_safe_world(wall_x: float) -> dict:
    return {"step": 0.05, "duration": 5.0,
            "robots": [{"name": "m", "start": [0.0, 0.0, 0.0], "goal": [30.0, 0.0],
                        "master": True}],
            "obstacles": [{"circle": {"center": [wall_x, 0.0], "radius": 1.0}}],
            "supervisor": {"enabled": True, "strategy": "paper_safe", "v_min": 0.8,
                           "d_min": 1.0, "safety_distance": 0.5, "horizon": 1.0}}


def test_paper_safe_refuses_a_boost_into_an_obstacle_and_turns_away():
    s = parse_scenario(paper_safe_world(2.6))
    esc = make_escape(s, True)
    v, w = np.array([0.0]), np.array([0.0])
    pose = np.array([[0.0, 0.0, 0.0]])
    assert not esc.command(v, w, pose, np.array([30.0]), np.ones(1, bool))
    assert v[0] == 0.0 and w[0] != 0.0
    s = parse_scenario(paper_safe_world(8.0))
    esc = make_escape(s, True)
    v, w = np.array([0.0]), np.array([0.0])
    assert esc.command(v, w, pose, np.array([30.0]), np.ones(1, bool)) and v[0] == 0.8


def test_virtual_obstacle_is_dropped_where_a_robot_is_stuck():
    result = run(case2("virtual_obstacle"))
    assert result.virtual_obstacles, "no virtual obstacle was placed"
    (x, y), r = result.virtual_obstacles[0]
    assert 50 < x < 70 and 28 < y < 36 and r == 0.5  # at the door of case 2


def test_random_kicks_depend_on_the_seed():
    a = run(case2("random"))
    s = case2("random")
    b = run(replace(s, supervisor=replace(s.supervisor, seed=7)))
    assert not np.array_equal(a.trace.pose, b.trace.pose)
