"""The paper's three outcomes, through the command a user types (figures 7-13)."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from apf_multi.core.runner import run
from apf_multi.core.scenario import load_scenario

REPO = Path(__file__).resolve().parents[2]


def cli_json(*args: str) -> dict:
    proc = subprocess.run([sys.executable, "-m", "apf_multi.cli", "run", *args, "--json"],
                          capture_output=True, text=True, timeout=120, check=True)
    return json.loads(proc.stdout)


def test_case1_both_arrive_without_supervisor():
    out = cli_json(str(REPO / "config/case1.yaml"), "--no-supervisor")
    assert out["supervisor"] is False
    assert all(r["reached"] for r in out["robots"].values())
    assert out["collisions"] == 0 and not out["local_minimum"]


def test_case2_local_minimum_without_supervisor(tmp_path):
    trace_file = tmp_path / "trace.npz"
    out = cli_json(str(REPO / "config/case2.yaml"), "--no-supervisor", "--trace",
                   str(trace_file))
    assert out["local_minimum"] is True
    assert not any(r["reached"] for r in out["robots"].values())
    scenario = load_scenario(REPO / "config/case2.yaml")
    for name, robot in out["robots"].items():
        longest = max(b - a for a, b in robot["stuck_intervals"])
        assert longest >= 20.0, name
        assert robot["final_distance_to_goal"] > 10 * scenario.supervisor.d_min
    # speeds near zero over the common stuck period (the paper's figures 9-10)
    from apf_multi.core.trace import Trace

    trace = Trace.load(trace_file)
    start = max(r["stuck_intervals"][0][0] for r in out["robots"].values())
    late = trace.t >= start
    assert trace.t[late][-1] - start >= 20.0
    assert np.abs(trace.v[late]).max() < 0.05 * 2.0


def test_case2_supervisor_frees_both_and_holds_master_speed(tmp_path):
    trace_file = tmp_path / "trace.npz"
    out = cli_json(str(REPO / "config/case2.yaml"), "--trace", str(trace_file))
    assert out["supervisor"] is True
    assert all(r["reached"] for r in out["robots"].values())
    assert out["collisions"] == 0 and out["boosts"] > 0
    from apf_multi.core.trace import Trace

    scenario = load_scenario(REPO / "config/case2.yaml")
    trace = Trace.load(trace_file)
    m = scenario.master_index
    spec = scenario.supervisor
    ramp = spec.v_min / scenario.robots[m].a_max  # the first seconds of acceleration
    dist = np.linalg.norm(trace.pose[:, m, :2] - scenario.goals[m], axis=1)
    held = (trace.t > ramp + scenario.step) & (dist >= spec.d_min)
    assert held.sum() > 100
    assert trace.v[held, m].min() >= spec.v_min - 1e-9


@pytest.mark.parametrize("change", [
    {"gains.eta_robot": 1.1}, {"gains.eta_obstacle": 0.9}, {"gains.rho0_obstacle": 1.1},
    {"gains.k_att": 0.9}, {"control.k_v": 1.1}, {"supervisor.v_min": 0.75},
])
def test_outcomes_are_not_a_knife_edge(change):
    """The designed outcomes survive a 10 % change of a parameter (see config comments)."""
    (key, factor), = change.items()
    section, name = key.split(".")
    outcomes = []
    for case, sup in (("case1", False), ("case2", False), ("case2", True)):
        s = load_scenario(REPO / f"config/{case}.yaml")
        part = getattr(s, section)
        if section == "supervisor":  # its keys are the strategies' knobs
            part = replace(part, values={**part.values, name: part.value(name) * factor})
        else:
            part = replace(part, **{name: getattr(part, name) * factor})
        s = replace(s, **{section: part})
        result = run(s, supervisor=sup)
        dist = np.linalg.norm(result.trace.pose[-1, :, :2] - s.goals, axis=1)
        outcomes.append(bool(np.all(dist <= s.control.goal_tolerance)))
    assert outcomes == [True, False, True]
