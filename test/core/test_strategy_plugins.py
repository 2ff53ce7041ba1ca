"""Escape strategies: the registry, and each strategy does what its docstring says."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from apf_multi.core import strategies
from apf_multi.core.fields import Gains, forces
from apf_multi.core.fleet import FleetController
from apf_multi.core.geometry import Obstacles
from apf_multi.core.runner import run
from apf_multi.core.scenario import load_scenario, parse_scenario

REPO = Path(__file__).resolve().parents[2]


def case2(strategy: str):
    s = load_scenario(REPO / "config/case2.yaml")
    return replace(s, supervisor=replace(s.supervisor, strategy=strategy,
                                         enabled=strategy != "none"))


@pytest.mark.parametrize("strategy", strategies.names())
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
    esc = FleetController.for_scenario(case2("vmin_all")).strategy
    v, w = np.array([0.0, 0.1]), np.zeros(2)
    apart = np.array([[0.0, 0.0, 0.0], [100.0, 100.0, 0.0]])
    boosted = esc.command(v, w, apart, np.array([5.0, 5.0]), np.ones(2, bool))
    assert boosted.all() and v == pytest.approx([0.8, 0.9])


def paper_safe_world(wall_x: float) -> dict:
    return {"step": 0.05, "duration": 5.0,
            "robots": [{"name": "m", "start": [0.0, 0.0, 0.0], "goal": [30.0, 0.0],
                        "master": True}],
            "obstacles": [{"circle": {"center": [wall_x, 0.0], "radius": 1.0}}],
            "supervisor": {"enabled": True, "strategy": "paper_safe", "v_min": 0.8,
                           "d_min": 1.0, "safety_distance": 0.5, "horizon": 1.0}}


def test_paper_safe_refuses_a_boost_into_an_obstacle_and_turns_away():
    s = parse_scenario(paper_safe_world(2.6))
    esc = FleetController.for_scenario(s).strategy
    v, w = np.array([0.0]), np.array([0.0])
    pose = np.array([[0.0, 0.0, 0.0]])
    assert not esc.command(v, w, pose, np.array([30.0]), np.ones(1, bool)).any()
    assert v[0] == 0.0 and w[0] != 0.0
    s = parse_scenario(paper_safe_world(8.0))
    esc = FleetController.for_scenario(s).strategy
    v, w = np.array([0.0]), np.array([0.0])
    assert esc.command(v, w, pose, np.array([30.0]), np.ones(1, bool)).all() and v[0] == 0.8


def test_virtual_obstacle_is_dropped_where_a_robot_is_stuck():
    result = run(case2("virtual_obstacle"))
    assert result.virtual_obstacles, "no virtual obstacle was placed"
    (x, y), r = result.virtual_obstacles[0]
    assert 50 < x < 70 and 28 < y < 36 and r == 0.5  # at the door of case 2


# -- the braking governor, every strategy's switch ----------------------------------------

def wall_ahead(strategy: str, governor: bool | None) -> dict:
    """A master 0.4 m in front of a wall, facing it (its goal behind the wall)."""
    sup = {"enabled": strategy != "none", "strategy": strategy}
    if governor is not None:
        sup["governor"] = governor
    return {"step": 0.05, "duration": 5.0,
            "defaults": {"radius": 0.5, "v_max": 2.0, "a_max": 1.0, "w_max": 2.0},
            "robots": [{"name": "m", "start": [0.0, 0.0, 0.0], "goal": [10.0, 0.0],
                        "master": True}],
            "obstacles": [{"wall": {"from": [1.0, -5.0], "to": [1.0, 5.0],
                                    "thickness": 0.2}}],
            "supervisor": sup}


@pytest.mark.parametrize("strategy", strategies.names())
def test_the_governor_caps_every_strategy_and_is_on_unless_switched_off(strategy):
    pose, distance, active = np.zeros((1, 3)), np.array([10.0]), np.ones(1, bool)
    commanded = {}
    for governor in (None, True, False):
        s = parse_scenario(wall_ahead(strategy, governor))
        assert s.supervisor.governor == (governor is not False)
        esc = FleetController.for_scenario(s).strategy
        v, w = np.array([2.0]), np.zeros(1)
        esc.before_plan(0.0, pose, np.zeros(1), distance)
        esc.command(v, w, pose, distance, active)
        commanded[governor] = float(v[0])
    room = 0.4 - s.supervisor.value("governor_margin")  # 0.05 m: a tenth of the radius
    assert commanded[None] == commanded[True] == pytest.approx((2.0 * 1.0 * room) ** 0.5)
    assert commanded[False] >= 2.0  # the strategy's command as it is (a boost may add)


def test_paper_ungoverned_hits_the_walls_of_a_narrow_corridor_governed_not():
    """Held-out scene: the boosted master of `paper` touches the walls as the paper states
    the rule; the governor (the default) keeps it clear, the rule otherwise unchanged."""
    s = load_scenario(REPO / "benchmarks/heldout/corridor_narrow_follow.yaml")
    got = {}
    for governor in (False, True):
        g = replace(s, supervisor=replace(s.supervisor, strategy="paper", enabled=True,
                                          values={**s.supervisor.values,
                                                  "governor": governor}))
        r = run(g, stop_on_deadlock=20.0)
        got[governor] = (r.summary().collisions, r.boosts)
    assert got[False][0] > 0 and got[True][0] == 0, got
    assert got[True][1] > 0  # the paper's boost still ran


@pytest.mark.parametrize("case", ["case1", "case2"])
def test_the_paper_cases_are_the_papers_algorithm_with_the_governor_on(case):
    """The case files keep the governor on (the default); it never binds there: the same
    runs bit for bit as with `governor: false` (the paper's rule as written), with and
    without the supervisor."""
    s = load_scenario(REPO / f"config/{case}.yaml")
    assert s.supervisor.governor
    off = replace(s, supervisor=replace(s.supervisor, values={**s.supervisor.values,
                                                              "governor": False}))
    for supervisor in (True, False):
        a, b = run(s, supervisor=supervisor), run(off, supervisor=supervisor)
        assert np.array_equal(a.trace.pose, b.trace.pose), (case, supervisor)


def test_random_kicks_depend_on_the_seed():
    a = run(case2("random"))
    s = case2("random")
    b = run(replace(s, supervisor=replace(s.supervisor, values={**s.supervisor.values,
                                                                "seed": 7})))
    assert not np.array_equal(a.trace.pose, b.trace.pose)


# -- the registry -------------------------------------------------------------------------

def test_registry_states_where_each_strategy_runs_and_whom_it_boosts():
    table = {n: (strategies.get(n).runs_in, strategies.get(n).boosts) for n in strategies.names()}
    assert table == {
        "none": ("planner", "nobody"), "paper": ("supervisor", "master"),
        "paper_safe": ("headless", "master"), "vmin_all": ("planner", "all"),
        "random": ("headless", "nobody"), "virtual_obstacle": ("headless", "nobody"),
        "vortex": ("planner", "nobody"), "vortex_follow": ("planner", "master")}
    assert strategies.planner_names() == ("vmin_all", "vortex", "vortex_follow")
    with pytest.raises(KeyError, match="unknown strategy 'nope'.*one of none, paper"):
        strategies.get("nope")


def test_supervisor_keys_and_ranges_come_from_the_parameters_dataclasses():
    knobs = strategies.knobs()
    params = {f for n in strategies.names() for f in strategies.get(n).params.knobs()}
    assert set(knobs) == params and "follow_distance" in knobs and knobs["seed"][1].kind == "count"
    world = paper_safe_world(8.0)
    world["supervisor"]["horizon"] = -1.0
    with pytest.raises(ValueError, match="supervisor.horizon: must be positive"):
        parse_scenario(world)
    world["supervisor"]["horizon"] = 2.0
    world["supervisor"]["warp"] = 1.0
    with pytest.raises(ValueError, match="supervisor.warp: unknown key"):
        parse_scenario(world)
    del world["supervisor"]["warp"]
    p = parse_scenario(world).supervisor.params()
    assert type(p).__name__ == "PaperSafeParams" and p.horizon == 2.0 and p.v_min == 0.8


def test_a_strategy_is_one_registration_and_shared_keys_must_agree(monkeypatch):
    """A new strategy: a Strategy subclass with a params dataclass and one register()
    call; its key is then a scenario key, and a shared key with another default is
    refused at registration."""
    from dataclasses import dataclass

    from apf_multi.core.strategies import Strategy, StrategyParams, knob, registry

    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))
    monkeypatch.setattr(registry, "_KNOBS", dict(registry._KNOBS))

    @dataclass(frozen=True)
    class BrakeParams(StrategyParams):
        factor: float = knob(0.5, "speed factor")

    class Brake(Strategy):
        params_type = BrakeParams

        def steer(self, v, w, pose, distance, active):
            v *= self.params.factor
            return np.zeros(len(v), dtype=bool)

    strategies.register("brake", Brake, runs_in="headless", boosts="nobody")
    world = paper_safe_world(8.0)
    world["supervisor"].update(strategy="brake", factor=0.25)
    s = parse_scenario(world)
    result = run(s)
    assert result.strategy == "brake" and 0 < result.trace.v_cmd[5, 0] <= 0.25 * 2.0

    @dataclass(frozen=True)
    class BadParams(StrategyParams):
        v_min: float = knob(9.0, "another default for a shared key")

    class Bad(Strategy):
        params_type = BadParams

    with pytest.raises(ValueError, match="supervisor.v_min"):
        strategies.register("bad", Bad, runs_in="headless", boosts="nobody")


def test_the_governor_brakes_for_oblique_approaches_and_for_turns_toward_a_wall():
    """Braking along its heading, a robot at angle a to a wall closes cos(a) v^2 / 2a_max of
    the clearance; turning toward the wall while it stops, the worst heading it sweeps."""
    from apf_multi.core.strategies.governor import govern

    wall = Obstacles.build([], [np.array([[-50.0, 1.0], [50.0, 1.0], [50.0, 2.0],
                                          [-50.0, 2.0]])])  # lower face at y = 1
    radii, a_max, active = np.array([0.5]), np.array([1.0]), np.ones(1, bool)
    room = 1.0 - 0.5 - 0.1  # clearance less the margin
    for angle in (0.3, 0.8, 1.5):  # heading above the wall's direction
        v = np.array([5.0])
        govern(v, np.array([[0.0, 0.0, angle]]), radii, a_max, wall, active, 0.1)
        assert np.sin(angle) * v[0] ** 2 / 2.0 == pytest.approx(room)
    along = np.array([[0.0, 0.0, 0.0]])  # parallel to the wall
    v = np.array([2.0])
    govern(v, along, radii, a_max, wall, active, 0.1)
    assert v[0] == 2.0  # not approaching: no cap
    v = np.array([2.0])
    govern(v, along, radii, a_max, wall, active, 0.1, w=np.array([1.0]))  # turning in
    assert v[0] < 2.0 and v[0] ** 2 / 2.0 <= room + 1e-9
    v = np.array([2.0])
    govern(v, along, radii, a_max, wall, active, 0.1, w=np.array([-1.0]))  # turning away
    assert v[0] == 2.0
