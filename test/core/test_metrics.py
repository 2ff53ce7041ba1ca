"""Stall metrics of the run summary: stuck relative to goal_tolerance, deadlocks of any
subset of robots, local minima that parked robots do not hide (apf_multi.core.metrics)."""

from __future__ import annotations

import numpy as np
import pytest

from apf_multi.core.metrics import summarize
from apf_multi.core.scenario import parse_scenario_text
from apf_multi.core.trace import Trace

STEP = 0.1


def scenario(goals: list[tuple[float, float]], d_min: float = 2.0):
    robots = "".join(f"  - {{name: r{i}, start: [{-10 * (i + 1)}, -10], goal: [{x}, {y}]}}\n"
                     for i, (x, y) in enumerate(goals))
    return parse_scenario_text(
        "defaults: {radius: 0.5, v_max: 1.0, a_max: 1.0}\n"
        "gains: {rho0_robot: 1.0}\ncontrol: {goal_tolerance: 0.5}\n"
        f"supervisor: {{d_min: {d_min}}}\nstuck: {{speed_fraction: 0.05, window: 5.0}}\n"
        f"robots:\n{robots}")


def trace_of(paths: list[np.ndarray]) -> Trace:
    """A trace whose robots follow ``paths`` ((T, 2) each); speeds from the samples."""
    pos = np.stack(paths, axis=1)
    t = STEP * np.arange(len(pos))
    speed = np.vstack([np.linalg.norm(np.diff(pos, axis=0), axis=2) / STEP,
                       np.zeros((1, len(paths)))])
    pose = np.concatenate([pos, np.zeros(pos.shape[:2] + (1,))], axis=2)
    return Trace([f"r{i}" for i in range(len(paths))], t, pose, speed, np.zeros_like(speed),
                 np.zeros(len(t), dtype=bool))


def hold(p: tuple[float, float], samples: int) -> np.ndarray:
    return np.tile(np.array(p, dtype=float), (samples, 1))


def drive(a: tuple[float, float], b: tuple[float, float], samples: int) -> np.ndarray:
    return np.linspace(a, b, samples)


def test_a_robot_at_rest_short_of_its_goal_is_stuck_whatever_d_min():
    """The issue's case: 1.49 m short for 100 s with d_min 2 m was 'stuck never'."""
    s = scenario([(0.0, 0.0)], d_min=2.0)
    path = np.vstack([drive((-10, 0), (-1.49, 0), 100), hold((-1.49, 0), 1000)])
    m = summarize(trace_of([path]), s, False, 0.0).to_dict()
    (interval,) = m["robots"]["r0"]["stuck_intervals"]
    assert interval[0] == pytest.approx(9.9) and interval[1] == pytest.approx(109.9)
    assert m["local_minimum"]  # a single trapped robot is a local minimum of its field


def test_a_robot_at_its_goal_is_not_stuck():
    s = scenario([(0.0, 0.0)])
    path = np.vstack([drive((-10, 0), (-0.4, 0), 100), hold((-0.4, 0), 500)])
    m = summarize(trace_of([path]), s, False, 0.0).to_dict()
    assert m["robots"]["r0"]["stuck_intervals"] == [] and not m["local_minimum"]


def test_a_parked_robot_does_not_hide_the_deadlock_of_the_others():
    """r0 arrives and parks; r1 and r2 block each other nose to nose from 20 s on."""
    s = scenario([(0.0, 0.0), (10.0, 0.0), (0.0, 10.0)])
    n = 600
    r0 = np.vstack([drive((-10, 0), (0, 0), 100), hold((0, 0), n - 100)])
    r1 = np.vstack([drive((20, 5), (5, 5), 200), hold((5, 5), n - 200)])
    r2 = np.vstack([drive((-10, 5), (3.6, 5), 200), hold((3.6, 5), n - 200)])
    m = summarize(trace_of([r0, r1, r2]), s, False, 0.0).to_dict()
    assert m["robots"]["r0"]["reached"] and m["local_minimum"]
    (dead,) = m["deadlocks"]
    assert dead["robots"] == ["r1", "r2"]
    assert dead["start"] == pytest.approx(19.9) and dead["end"] == pytest.approx(59.9)


def test_a_deadlock_of_some_robots_while_others_drive_on():
    """Two robots stuck together, a third driving around: a deadlock, no local minimum;
    a fourth stuck alone far away is not part of it."""
    s = scenario([(10.0, 0.0), (0.0, 0.0), (50.0, 50.0), (30.0, 0.0)])
    n = 600
    r0 = hold((4.0, 0.0), n)
    r1 = hold((5.6, 0.3), n)
    angle = np.linspace(0, 12, n)
    r2 = np.column_stack([20 + 5 * np.cos(angle), 20 + 5 * np.sin(angle)])
    r3 = hold((-30.0, 0.0), n)
    m = summarize(trace_of([r0, r1, r2, r3]), s, False, 0.0).to_dict()
    assert not m["local_minimum"]
    assert [d["robots"] for d in m["deadlocks"]] == [["r0", "r1"]]
    assert m["robots"]["r3"]["stuck_intervals"]


def test_robots_stuck_at_different_times_are_no_deadlock():
    s = scenario([(10.0, 0.0), (0.0, 0.0)])
    r0 = np.vstack([hold((4.0, 0.0), 100), drive((4.0, 0.0), (4.0, 9.0), 500)])
    r1 = np.vstack([drive((5.6, -9.0), (5.6, 0.3), 300), hold((5.6, 0.3), 300)])
    m = summarize(trace_of([r0, r1]), s, False, 0.0).to_dict()
    assert m["deadlocks"] == []
    assert all(r["stuck_intervals"] for r in m["robots"].values())


def _pairs_by_sample(pose: np.ndarray, radii: np.ndarray, cutoff: float) -> tuple[float, int]:
    """The robot statistics written out sample by sample (every pair i < j): the smallest
    gap within ``cutoff`` and the contacts (gap < 0) that begin."""
    n = pose.shape[1]
    i, j = np.triu_indices(n, k=1)
    best, onsets, before = np.inf, 0, set()
    for xy in pose[:, :, :2]:
        d = xy[i] - xy[j]
        gap = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]) - radii[i] - radii[j]
        near = gap <= cutoff
        if near.any():
            best = min(best, float(gap[near].min()))
        now = {(int(a), int(b)) for a, b in zip(i[gap < 0], j[gap < 0], strict=True)}
        onsets += len(now - before)
        before = now
    return best, onsets


def _crowd(n: int, samples: int, seed: int) -> tuple[Trace, np.ndarray]:
    rng = np.random.default_rng(seed)
    side = 0.4 * np.sqrt(n) + 1.0  # crowded: the robots touch now and then
    xy = np.cumsum(rng.normal(0, 0.05, (samples, n, 2)), axis=0) + rng.uniform(0, side, (1, n, 2))
    pose = np.concatenate([xy, np.zeros((samples, n, 1))], axis=2)
    zeros = np.zeros((samples, n))
    trace = Trace([f"r{k}" for k in range(n)], STEP * np.arange(samples), pose, zeros, zeros,
                  np.zeros(samples, dtype=bool))
    return trace, rng.uniform(0.2, 0.3, n)


@pytest.mark.parametrize("n", [5, 70])
def test_robot_statistics_equal_the_sample_by_sample_definition(n, monkeypatch):
    """Dense (few robots) and cell-grid (> 64 robots) paths, in small chunks (contacts
    carried across chunk borders), give the per-sample definition's gap and onsets."""
    from apf_multi.core import metrics

    trace, radii = _crowd(n, 300, seed=n)
    cutoff = np.inf if n <= 64 else 10.0 * float(radii.max())
    want = _pairs_by_sample(trace.pose, radii, cutoff)
    assert want[1] > 3  # the crowd touches, so onsets are counted
    assert metrics._robot_stats(trace, radii) == want
    monkeypatch.setattr(metrics, "_PAIR_CHUNK_ELEMENTS", 7 * n)
    monkeypatch.setattr(metrics, "_CHUNK_ELEMENTS", 40 * n)
    assert metrics._robot_stats(trace, radii) == want
