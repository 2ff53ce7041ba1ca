"""The vortex_follow strategy: keep right, follow boundaries when no progress, brake in time."""

from __future__ import annotations

import numpy as np
import pytest

from apf_multi.core.families import generate
from apf_multi.core.fleet import FleetController
from apf_multi.core.runner import run
from apf_multi.core.scenario import parse_scenario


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
