"""The braking governor's robot part for large fleets (pairs from a grid) is exactly the
dense computation: same caps, bit for bit, whichever robots are under way."""

from __future__ import annotations

import numpy as np
import pytest

from apf_multi.core.geometry import Obstacles
from apf_multi.core.strategies import governor


def _fleet(n: int, seed: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    side = np.sqrt(n) * 2.0  # dense enough that many pairs are within braking reach
    pose = np.column_stack([rng.uniform(0, side, n), rng.uniform(0, side, n),
                            rng.uniform(-np.pi, np.pi, n)])
    radii = rng.uniform(0.2, 0.6, n)
    v = rng.uniform(0.0, 2.0, n)
    v[rng.random(n) < 0.1] = 0.0
    w = rng.uniform(-2.0, 2.0, n)
    a_max = rng.uniform(0.5, 3.0, n)
    active = rng.random(n) < 0.9
    return pose, radii, v, w, a_max, active


@pytest.mark.parametrize("n,seed", [(65, 0), (150, 1), (400, 2), (1000, 3)])
def test_large_fleet_caps_equal_the_dense_block(monkeypatch: pytest.MonkeyPatch,
                                                n: int, seed: int) -> None:
    pose, radii, v, w, a_max, active = _fleet(n, seed)
    obstacles = Obstacles.build(circles=[((5.0, 5.0), 1.0)])
    sparse = v.copy()
    governor.govern(sparse, pose, radii, a_max, obstacles, active, 0.05, w)
    monkeypatch.setattr(governor, "DENSE_ROBOT_LIMIT", 10**9)
    dense = v.copy()
    governor.govern(dense, pose, radii, a_max, obstacles, active, 0.05, w)
    assert np.array_equal(sparse, dense)
    assert (dense < v).sum() > n // 10, "the case must have binding robot caps"
