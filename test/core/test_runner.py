"""The headless runner: deterministic, its trace files round-trip, its step order."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from apf_multi.core.metrics import summarize
from apf_multi.core.runner import run
from apf_multi.core.scenario import load_scenario
from apf_multi.core.trace import Trace

REPO = Path(__file__).resolve().parents[2]


def test_runs_are_reproducible_bit_for_bit():
    s = load_scenario(REPO / "config/case2.yaml")
    a, b = run(s), run(s)
    assert np.array_equal(a.trace.pose, b.trace.pose) and np.array_equal(a.trace.v, b.trace.v)


def test_trace_files_round_trip(tmp_path):
    s = load_scenario(REPO / "config/case1.yaml")
    result = run(s, max_steps=200)
    result.trace.save(tmp_path / "t.npz")
    back = Trace.load(tmp_path / "t.npz")
    assert back.names == result.trace.names and np.array_equal(back.pose, result.trace.pose)
    result.trace.save(tmp_path / "t.csv")
    lines = (tmp_path / "t.csv").read_text().splitlines()
    assert lines[0] == "t,robot,x,y,theta,v,w"
    assert len(lines) == 1 + len(result.trace.t) * 2


def test_stops_when_everyone_arrived_and_reports_time_to_goal():
    s = load_scenario(REPO / "config/case1.yaml")
    result = run(s)
    summary = result.summary().to_dict()
    last = max(r["time_to_goal"] for r in summary["robots"].values())
    assert summary["sim_time"] == last
    assert np.isnan(result.trace.v_cmd[-1]).all() and not np.isnan(result.trace.v_cmd[0]).any()


def test_collisions_are_counted_once_per_contact():
    s = load_scenario(REPO / "config/case1.yaml")
    result = run(s, max_steps=10)
    trace = result.trace
    trace.pose[3:6, 1, :2] = trace.pose[3:6, 0, :2] + [0.5, 0.0]  # robots overlap 3 samples
    summary = summarize(trace, s, False, 0.0).to_dict()
    assert summary["collisions"] == 1 and summary["min_separation"] < 0


def test_simulation_ends_on_arrival_duration_or_deadlock_and_a_new_goal_resumes():
    from apf_multi.core.runner import Simulation

    s = load_scenario(REPO / "config/case1.yaml")
    sim = Simulation(s, steps=3)
    assert sim.end is None and len(sim.trace().t) == 1
    for _ in range(3):
        sim.step(np.full(2, 1.0), np.zeros(2))
    assert sim.end == "duration 0.15 s reached" and len(sim.trace().t) == 4
    sim.step(np.full(2, 0.5), np.zeros(2))  # past the duration: stepped, not recorded
    tr = sim.trace()
    assert sim.k == 4 and len(tr.t) == 4 and tr.v_cmd[-1].tolist() == [0.5, 0.5]

    sim = Simulation(s)
    sim.set_goal(0, tuple(sim.base.pose[0, :2]))
    sim.set_goal(1, tuple(sim.base.pose[1, :2]))
    sim.step(np.zeros(2), np.zeros(2))
    assert sim.end == "every robot is at its goal"
    sim.set_goal(1, (50.0, 50.0))
    assert sim.end is None and sim.active.tolist() == [False, True]

    # standing still far from the goals: every robot under way slow (stuck after the
    # stuck window) for the hold time
    sim = Simulation(s, stop_on_deadlock=8.0)
    while not sim.done:
        sim.step(np.zeros(2), np.zeros(2))
    assert s.stuck.window < 8.0
    assert sim.end.startswith("deadlock") and sim.t == pytest.approx(8.0)


def test_summary_json_keeps_the_keys_and_their_order():
    s = load_scenario(REPO / "config/case1.yaml")
    d = run(s, max_steps=20).summary().to_dict()
    assert list(d) == ["scenario", "supervisor", "sim_time", "wall_time", "collisions",
                       "min_separation", "local_minimum", "deadlocks", "boosts", "robots"]
    assert list(d["robots"]["robot1"]) == [
        "master", "reached", "time_to_goal", "path_length", "final_distance_to_goal",
        "min_obstacle_clearance", "stuck_intervals"]
    assert json.loads(json.dumps(d)) == d


TRACE_ARRAYS = ("t", "pose", "v", "w", "boosted", "v_cmd", "w_cmd", "v_nav")


def _assert_same_run(alone, batched, label):
    for name in TRACE_ARRAYS:
        a, b = getattr(alone.trace, name), getattr(batched.trace, name)
        assert a.shape == b.shape, f"{label}: {name} {a.shape} != {b.shape}"
        assert np.array_equal(a, b, equal_nan=True), f"{label}: {name} differs"
    assert alone.trace.names == batched.trace.names
    assert (alone.boosts, alone.strategy, alone.virtual_obstacles) == (
        batched.boosts, batched.strategy, batched.virtual_obstacles), label
    assert alone.summary().to_dict() | {"wall_time": 0} == (
        batched.summary().to_dict() | {"wall_time": 0}), label


@pytest.mark.parametrize("family,strategy", [
    ("door", "none"), ("door", "vortex_follow"), ("utrap", "paper"), ("door", "paper"),
    ("door", "paper_safe"), ("antipodal", "paper_safe"), ("door", "vmin_all"),
    ("clutter", "virtual_obstacle"), ("door", "virtual_obstacle"), ("corridor", "random"),
    ("door", "random"), ("antipodal", "vortex")])
def test_a_batch_of_runs_equals_each_run_alone_bit_for_bit(family, strategy):
    """run_batch steps the runs together (one field pass per step over runs of equal
    obstacle shapes; clutter's differ, virtual obstacles change them mid-run) and drops each
    as it ends; every run's trace, counts and summary are those of run() alone."""
    from apf_multi.core.families import generate
    from apf_multi.core.runner import run_batch
    from apf_multi.core.scenario import parse_scenario

    scenarios = [parse_scenario(generate(family, seed=seed, strategy=strategy))
                 for seed in range(5)]
    batched = run_batch(scenarios, stop_on_deadlock=10.0)
    alone = [run(s, stop_on_deadlock=10.0) for s in scenarios]
    lengths = {len(r.trace.t) for r in alone}
    assert len(batched) == len(scenarios)
    for seed, (a, b) in enumerate(zip(alone, batched, strict=True)):
        _assert_same_run(a, b, f"{family}/{strategy}/{seed}")
    if family == "door":  # the runs end at different steps: the batch drops them one by one
        assert len(lengths) > 1


def test_a_batch_keeps_the_order_of_scenarios_of_different_kinds():
    """Scenarios that cannot step together (other robot counts) run in their own batches;
    the results come back in the order given."""
    from apf_multi.core.families import generate
    from apf_multi.core.runner import run_batch
    from apf_multi.core.scenario import parse_scenario

    scenarios = [parse_scenario(generate("door", n=n, seed=seed, strategy="paper"))
                 for seed, n in ((0, 2), (1, 3), (2, 2))]
    batched = run_batch(scenarios, max_steps=150)
    for s, b in zip(scenarios, batched, strict=True):
        _assert_same_run(run(s, max_steps=150), b, s.name)


def test_runs_of_different_scales_step_in_one_batch(monkeypatch):
    """Seeds of a scale-free family have their own step, gains and stuck detection; they
    still step as one batch (each with its own (B, 1) parameters), so the batch tests
    above compare batched runs of different scales. Broken once (batch_key with the step
    again) it fails."""
    from apf_multi.core import runner
    from apf_multi.core.families import generate
    from apf_multi.core.scenario import parse_scenario

    sizes = []

    class Spy(runner.BatchSimulation):
        def __init__(self, scenarios, **kwargs):
            sizes.append(len(scenarios))
            super().__init__(scenarios, **kwargs)

    monkeypatch.setattr(runner, "BatchSimulation", Spy)
    scenarios = [parse_scenario(generate("door", seed=seed, strategy="paper"))
                 for seed in range(4)]
    assert len({s.step for s in scenarios}) == 4 and len({s.gains for s in scenarios}) == 4
    results = runner.run_batch(scenarios, max_steps=20)
    assert sizes == [4]
    for s, r in zip(scenarios, results, strict=True):
        assert np.allclose(np.diff(r.trace.t), s.step)


def test_a_batch_planner_follows_a_run_whose_obstacles_change():
    """The batched planner keeps how it groups and finishes the runs while they plan with
    the same objects; when one run's obstacles change (a virtual obstacle, say, just ahead
    of a robot) it plans afresh: its commands are a fresh planner's, with the new
    obstacle's braking cap. Broken once (the finishing plan kept across a new grouping:
    that run then governed by nobody): fails."""
    from apf_multi.core.fleet import FleetController, goal_distances
    from apf_multi.core.geometry import Obstacles
    from apf_multi.core.runner import _Planner
    from apf_multi.sweep.chunks import _scenario

    scenarios = [_scenario("door", None, seed, "paper") for seed in range(3)]
    fleets = [FleetController.for_scenario(s) for s in scenarios]
    pose = np.stack([s.starts for s in scenarios]).astype(float)
    goals = np.stack([s.goals for s in scenarios]).astype(float)
    radii = np.stack([f.fleet.radii for f in fleets])
    distance = goal_distances(pose, goals)
    active = np.ones(radii.shape, dtype=bool)

    def commands(planner, preps):
        planner.forces(pose, goals, radii, preps)
        v, w = np.full(radii.shape, 1.0), np.zeros(radii.shape)
        planner.finish(fleets, v, w, pose, distance, active, radii)
        return v

    preps = [f.strategy.prepare(0.0, pose[j], np.zeros(2), distance[j])
             for j, f in enumerate(fleets)]
    warm = _Planner()
    before = commands(warm, preps)
    x, y, theta = pose[0, 0]
    ahead = x + np.cos(theta) * (radii[0, 0] + 0.05), y + np.sin(theta) * (radii[0, 0] + 0.05)
    base = preps[0][0]
    circles = [(tuple(c), float(r)) for c, r in zip(base.circle_centers, base.circle_radii,
                                                    strict=True)]
    grown = Obstacles.build([*circles, (ahead, 0.02)], base.polygons())
    fleets[0].strategy.obstacles = grown
    preps[0] = (grown, preps[0][1], preps[0][2])
    after = commands(warm, preps)
    assert np.array_equal(after, commands(_Planner(), preps))
    assert after[0, 0] < before[0, 0]  # the new obstacle's cap
