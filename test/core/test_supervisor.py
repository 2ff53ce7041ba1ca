"""The non-minimum speed rule, its latch, and the stuck / local-minimum detector."""

from __future__ import annotations

import numpy as np
import pytest

from apf_multi.core.supervisor import (
    MasterSupervisor,
    StuckDetector,
    StuckParams,
    all_stuck_at_once,
    non_minimum_speed,
    stuck_intervals,
)

V_MIN, D_MIN = 0.5, 1.0


@pytest.mark.parametrize(
    ("v_m", "d", "expected"),
    [
        (0.0, 5.0, (0.5, False)),  # far and slow: boosted by v_min (step 2)
        (0.2, 5.0, (0.7, False)),  # v_m + v_min, not max(v_m, v_min)
        (0.5, 5.0, (0.5, False)),  # v_m == v_min is not below: unchanged
        (0.9, 5.0, (0.9, False)),  # fast enough: unchanged
        (0.2, 1.0, (0.7, False)),  # d == d_min still counts as far (d >= d_min)
        (0.2, 0.99, (0.2, True)),  # d < d_min: the algorithm ends (step 3), no boost
        (0.0, 0.0, (0.0, True)),
    ],
)
def test_rule_table(v_m, d, expected):
    assert non_minimum_speed(v_m, d, V_MIN, D_MIN) == expected


def test_supervisor_latches_its_end():
    sup = MasterSupervisor(V_MIN, D_MIN)
    assert sup.apply(0.0, 3.0) == (0.5, True)
    assert sup.apply(0.1, 0.5) == (0.1, False) and sup.done
    assert sup.apply(0.0, 3.0) == (0.0, False)  # ended: never boosts again
    assert sup.boosts == 1


def test_offline_and_online_stuck_detection_agree():
    params = StuckParams(speed_fraction=0.1, window=1.0)
    t = np.arange(0, 10, 0.1)
    speed = np.where((t > 2) & (t < 5), 0.01, 1.0)
    dist = np.full_like(t, 10.0)
    intervals = stuck_intervals(t, speed, dist, 1.0, D_MIN, params)
    assert intervals == [(pytest.approx(2.1), pytest.approx(4.9))]
    det = StuckDetector(params, np.array([1.0]), D_MIN)
    flags = np.array([det.update(tk, np.array([s]), np.array([10.0]))[0]
                      for tk, s in zip(t, speed, strict=True)])
    first = t[flags][0]
    assert first == pytest.approx(3.1)  # stuck once slow for the window
    assert np.all(flags[(t > 3.15) & (t < 4.85)])


def test_not_stuck_near_goal_or_when_short():
    params = StuckParams(0.1, 1.0)
    t = np.arange(0, 5, 0.1)
    assert stuck_intervals(t, np.zeros_like(t), np.full_like(t, 0.5), 1.0, D_MIN, params) == []
    slow = np.where((t > 1) & (t < 1.5), 0.0, 1.0)
    assert stuck_intervals(t, slow, np.full_like(t, 9.0), 1.0, D_MIN, params) == []


def test_local_minimum_needs_everyone_stuck_at_the_same_time():
    assert all_stuck_at_once([[(1.0, 5.0)], [(4.0, 9.0)]])
    assert not all_stuck_at_once([[(1.0, 3.0)], [(4.0, 9.0)]])
    assert not all_stuck_at_once([[(1.0, 3.0)], []])


def test_progress_tracker_counts_from_the_last_real_progress_and_a_clock_reset():
    from apf_multi.core.supervisor import ProgressTracker

    p = ProgressTracker(2, step=0.5)
    p.update(0.0, np.array([10.0, 10.0]))
    p.update(3.0, np.array([9.7, 9.4]))  # 0.3 m is no progress, 0.6 m is
    assert p.stalled(4.0).tolist() == [4.0, 1.0]
    p.update(1.0, np.array([9.7, 9.4]))  # back before robot 2's progress: counted afresh
    assert p.stalled(2.0).tolist() == [2.0, 1.0]
    p.update(5.0, np.float64(9.0), rows=0)
    p.forget(1)
    assert p.stalled(6.0)[0] == 1.0 and np.isnan(p.stalled(6.0)[1])
