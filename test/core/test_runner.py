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
