"""Scale-free defaults (apf_multi.core.scale): calibrated on the paper's robot, homogeneous
under the similarity map, and what a scenario without gains gets."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
import yaml

from apf_multi.core.metrics import summarize
from apf_multi.core.runner import run
from apf_multi.core.scale import (
    default_parameters,
    fleet_parameters,
    scale_scenario_data,
)
from apf_multi.core.scenario import load_scenario, parse_scenario

REPO = Path(__file__).resolve().parents[2]
HELDOUT = REPO / "benchmarks" / "heldout"


def gainless(case: str) -> dict:
    """A paper case file without any gains, control gains, stuck or strategy knobs."""
    data = yaml.safe_load((REPO / "config" / f"{case}.yaml").read_text())
    for key in ("gains", "control", "stuck"):
        data.pop(key)
    data["supervisor"] = {"enabled": True}
    return data


def outcome(data: dict, supervisor: bool) -> tuple[bool, bool, int]:
    """(every robot arrived, local minimum, collisions) of one headless run."""
    s = parse_scenario(data)
    r = run(s, supervisor=supervisor)
    m = summarize(r.trace, s, r.supervisor, r.wall_time).to_dict()
    return all(x["reached"] for x in m["robots"].values()), m["local_minimum"], m["collisions"]


def test_defaults_of_the_papers_robot_are_the_case_files_values():
    case2 = load_scenario(REPO / "config" / "case2.yaml")
    p = default_parameters(1.0, 2.0, 2.0, 2.0, 4.0)
    for key, value in asdict(case2.gains).items():
        assert getattr(p.gains, key) == pytest.approx(value), key
    assert p.control == case2.control
    assert p.stuck == case2.stuck
    assert (p.strategy.v_min, p.strategy.d_min) == (case2.supervisor.v_min,
                                                     case2.supervisor.d_min)
    assert p.step == case2.step


def scaled_parameters(p, s: float, tau: float) -> dict[str, float]:
    """Every default of ``p`` mapped by the similarity (lengths x s, times x tau)."""
    g, c, k, st = p.gains, p.control, p.strategy, p.stuck
    return {
        "k_att": g.k_att, "eta_obstacle": g.eta_obstacle * s**4,
        "rho0_obstacle": g.rho0_obstacle * s, "eta_robot": g.eta_robot * s**4,
        "rho0_robot": g.rho0_robot * s, "k_v": c.k_v / tau, "k_w": c.k_w / tau,
        "goal_tolerance": c.goal_tolerance * s, "window": st.window * tau,
        "speed_fraction": st.speed_fraction, "v_min": k.v_min * s / tau, "d_min": k.d_min * s,
        "safety_distance": k.safety_distance * s, "horizon": k.horizon * tau,
        "perturbation_time": k.perturbation_time * tau, "virtual_radius": k.virtual_radius * s,
        "follow_window": k.follow_window * tau, "follow_progress": k.follow_progress * s,
        "follow_leave": k.follow_leave * s, "follow_distance": k.follow_distance * s,
        "governor_margin": k.governor_margin * s,
    }


def flat(p) -> dict[str, float]:
    return scaled_parameters(p, 1.0, 1.0)


@pytest.mark.parametrize("s, tau", [(0.1, 0.1), (10.0, 10.0), (0.2, 1.0), (7.0, 7.0**0.5),
                                    (3.0, 0.5)])
@pytest.mark.parametrize("robot", [(1.0, 2.0, 2.0, 2.0), (0.2, 0.5, 1.0, 2.0),
                                   (1.0, 2.0, 0.5, 2.0), (0.65, 1.5, 2.0, 0.4)])
def test_defaults_are_homogeneous_under_the_similarity(robot, s, tau):
    """default_parameters(scaled robot) == scaled default_parameters(robot), with and
    without the task's caps (goal clearance and gap)."""
    r, v, a, w = robot
    for task in ({}, {"goal_clearance": 0.6 * r, "goal_gap": 1.5 * r}):
        base = default_parameters(r, v, a, w, **task)
        scaled_task = {k: x * s for k, x in task.items()}
        scaled = default_parameters(r * s, v * s / tau, a * s / tau**2, w / tau, **scaled_task)
        want = scaled_parameters(base, s, tau)
        got = flat(scaled)
        for key in want:
            assert got[key] == pytest.approx(want[key], rel=1e-12), key
        # the step is a tenth of a radius of travel unless the 20 Hz nominal is shorter
        if max(1.0, tau) * 0.1 * r / v <= 0.05:
            assert scaled.step == pytest.approx(base.step * tau)
        else:
            assert scaled.step <= min(0.05, base.step * tau) + 1e-15


@pytest.mark.parametrize("s", [0.1, 1.0, 10.0])
def test_case2_keeps_its_three_outcomes_with_defaults_at_every_size(s):
    """Case 1 reaches both, case 2 without supervisor is a local minimum, with the
    supervisor both arrive: with default gains, scaled 0.1x and 10x (lengths x s, times
    x s at equal speed), and the trajectories are the unscaled ones."""
    assert outcome(scale_scenario_data(gainless("case1"), s), False) == (True, False, 0)
    assert outcome(scale_scenario_data(gainless("case2"), s), False) == (False, True, 0)
    assert outcome(scale_scenario_data(gainless("case2"), s), True) == (True, False, 0)
    one = run(parse_scenario(gainless("case2")), supervisor=True).trace
    big = run(parse_scenario(scale_scenario_data(gainless("case2"), s)), supervisor=True).trace
    assert len(one.t) == len(big.t)
    np.testing.assert_allclose(big.t, one.t * s, rtol=1e-9, atol=1e-9 * s)
    np.testing.assert_allclose(big.pose[:, :, :2], one.pose[:, :, :2] * s, rtol=1e-6,
                               atol=1e-6 * s)


def test_the_paper_case_files_keep_their_explicit_gains():
    """A file's own values win over the defaults, even for a robot the defaults would give
    other values (here case 2 with robots half as large)."""
    data = yaml.safe_load((REPO / "config" / "case2.yaml").read_text())
    data["defaults"]["radius"] = 0.5
    s = parse_scenario(data)
    assert asdict(s.gains) == {**data["gains"], "vortex": 0.0}
    assert asdict(s.control) == data["control"]
    assert (s.supervisor.v_min, s.supervisor.d_min) == (0.8, 1.0)
    assert asdict(s.stuck) == data["stuck"]
    assert default_parameters(0.5, 2.0, 2.0, 2.0).gains.rho0_obstacle != 3.0


def test_missing_keys_come_from_the_defaults_one_by_one():
    data = gainless("case2")
    data["gains"] = {"eta_robot": 123.0}
    s = parse_scenario(data)
    assert s.gains.eta_robot == 123.0 and s.gains.rho0_robot == pytest.approx(6.0)
    assert s.gains.eta_obstacle == pytest.approx(300.0)


def test_goals_near_walls_cap_the_influence_distance():
    """The paper's rule: rho0 less than the shortest length from the destination to the
    obstacles; two goals close together cap the robots' reach the same way."""
    free = default_parameters(0.2, 0.5, 1.0, 2.0)
    near = default_parameters(0.2, 0.5, 1.0, 2.0, goal_clearance=0.3, goal_gap=0.5)
    assert free.gains.rho0_obstacle > 0.3 and near.gains.rho0_obstacle == pytest.approx(0.3)
    assert free.gains.rho0_robot > 0.5 and near.gains.rho0_robot == pytest.approx(0.5)
    assert near.notes and not free.notes
    floor = default_parameters(0.2, 0.5, 1.0, 2.0, goal_clearance=0.01)
    assert floor.gains.rho0_obstacle == pytest.approx(0.1)  # half a radius, not 0


def test_a_mixed_fleet_takes_room_from_its_largest_and_precision_from_its_smallest():
    small = default_parameters(0.2, 0.5, 1.0, 2.0)
    big = default_parameters(1.0, 2.0, 2.0, 2.0)
    fleet = fleet_parameters([0.2, 1.0], [0.5, 2.0], [1.0, 2.0], [2.0, 2.0])
    assert fleet.gains.rho0_obstacle == big.gains.rho0_obstacle
    assert fleet.control.goal_tolerance == small.control.goal_tolerance
    assert fleet.control.k_v == min(small.control.k_v, big.control.k_v)
    assert fleet.step == min(small.step, big.step)
    one = fleet_parameters([0.2], [0.5], [1.0], [2.0])
    assert one == small


def test_small_robots_in_a_furnished_room_arrive_with_the_defaults():
    """Four 0.2 m robots in a 10 m room with a table, goals 0.45-0.7 m from the walls, no
    gains in the file (the issue's room: 0 of 5 runs with the former fixed defaults)."""
    s = load_scenario(HELDOUT / "room_small_table.yaml")
    assert s.gains.rho0_obstacle < 0.5 and s.control.goal_tolerance == pytest.approx(0.1)
    from dataclasses import replace

    s = replace(s, supervisor=replace(s.supervisor, strategy="vortex_follow"))
    r = run(s)
    m = summarize(r.trace, s, r.supervisor, r.wall_time).to_dict()
    assert all(x["reached"] for x in m["robots"].values()) and m["collisions"] == 0
