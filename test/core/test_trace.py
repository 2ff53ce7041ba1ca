"""Trace recording: buffers grow with what ran, and what was recorded comes back exactly."""

from __future__ import annotations

import tracemalloc

import numpy as np

from apf_multi.core import trace as trace_module
from apf_multi.core.runner import run
from apf_multi.core.scenario import parse_scenario
from apf_multi.core.trace import TraceRecorder


def test_recorder_grows_and_keeps_every_sample():
    rng = np.random.default_rng(0)
    rec = TraceRecorder(["a", "b"], capacity=4)
    poses, cmds = [], []
    for k in range(37):
        pose = rng.normal(size=(2, 3))
        rec.add(0.1 * k, pose, pose[:, 0], pose[:, 1])
        poses.append(pose)
        if k < 36:  # the last sample has no command
            cmd = rng.normal(size=2)
            rec.command(cmd, -cmd, 2 * cmd, boosted=k % 3 == 0)
            cmds.append(cmd)
    tr = rec.trace()
    assert len(tr.t) == 37 and np.array_equal(tr.pose, np.array(poses))
    assert np.array_equal(tr.v_cmd[:-1], np.array(cmds)) and np.isnan(tr.v_cmd[-1]).all()
    assert np.array_equal(tr.v_nav[:-1], 2 * np.array(cmds))
    assert tr.boosted.tolist() == [k % 3 == 0 and k < 36 for k in range(37)]


def _long_but_short_scenario():
    """Allowed to run 1e6 steps, arrives in about 200."""
    return parse_scenario({
        "step": 0.05, "duration": 5e4,
        "robots": [{"name": "r", "start": [0.0, 0.0, 0.0], "goal": [10.0, 0.0]}]})


def test_trace_memory_grows_with_what_ran_not_with_the_duration():
    scenario = _long_but_short_scenario()
    tracemalloc.start()
    try:
        result = run(scenario)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert len(result.trace.t) < 1000 and result.summary().all_reached
    # buffers for the whole duration would be 1e6 samples x 9 values x 8 bytes = 72 MB
    assert peak < 5_000_000, f"peak {peak / 1e6:.1f} MB for {len(result.trace.t)} samples"


def test_the_memory_test_sees_buffers_sized_for_the_duration(monkeypatch):
    """The control: with buffers as large as the scenario allows, the peak is that size."""
    monkeypatch.setattr(trace_module, "INITIAL_CAPACITY", 1_000_001)
    tracemalloc.start()
    try:
        run(_long_but_short_scenario())
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak > 50_000_000


def test_a_recorder_without_v_nav_allocates_no_buffer_for_it():
    """The simulator records no v_nav (record_nav False): its recorder holds buffers for
    the other fields only (a third less than with v_nav), and a v_nav handed to it is not
    kept. Broken once (the v_nav buffer allocated anyway) it fails."""
    def allocated(with_nav: bool) -> int:
        tracemalloc.start()
        try:
            rec = TraceRecorder([f"r{i}" for i in range(50)], v_nav=with_nav, capacity=4096)
            _, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
        for k in range(5000):  # grows past its capacity
            rec.add(0.1 * k, np.zeros((50, 3)), np.zeros(50), np.zeros(50))
            rec.command(np.ones(50), np.ones(50), np.full(50, 2.0))
        tr = rec.trace()
        assert len(tr.t) == 5000 and (tr.v_nav is not None) == with_nav
        return peak

    with_nav, without = allocated(True), allocated(False)
    one_field = 4096 * 50 * 8
    assert with_nav - without > 0.9 * one_field, (with_nav, without)
