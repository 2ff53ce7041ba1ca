"""Planar transforms: odometry placed in the fleet frame by its origin."""

from __future__ import annotations

import math

import numpy as np
import pytest

from apf_multi.fleet.se2 import compose, inverse, relative, wrap_angle


def test_odometry_in_map_by_its_origin():
    # robot2's odom frame sits at (3, 3) facing -y; driving 1 m forward in odom = 1 m down
    origin = (3.0, 3.0, -math.pi / 2)
    assert compose(origin, (1.0, 0.0, 0.0)) == pytest.approx([3.0, 2.0, -math.pi / 2])
    assert compose(origin, (0.0, 1.0, math.pi / 2)) == pytest.approx([4.0, 3.0, 0.0])
    # robot3 faces -x: its odometry (2, 0) is map (4, 2.5)
    assert compose((6.0, 2.5, math.pi), (2.0, 0.0, 0.0))[:2] == pytest.approx([4.0, 2.5])


def test_inverse_and_relative_undo_compose():
    rng = np.random.default_rng(7)
    a = np.column_stack([rng.uniform(-5, 5, (50, 2)), rng.uniform(-4, 4, 50)])
    b = np.column_stack([rng.uniform(-5, 5, (50, 2)), rng.uniform(-4, 4, 50)])
    ident = compose(a, inverse(a))
    assert np.abs(ident).max() < 1e-12
    assert np.abs(compose(inverse(a), a)).max() < 1e-12
    back = compose(a, relative(a, b))
    assert back[:, :2] == pytest.approx(b[:, :2], abs=1e-12)
    assert np.abs(wrap_angle(back[:, 2] - b[:, 2])).max() < 1e-12


def test_vectorized_one_origin_many_poses_matches_one_by_one():
    origin = np.array([1.0, -2.0, 0.7])
    poses = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0], [-4.0, 0.5, -1.0]])
    many = compose(origin, poses)
    assert many.shape == (3, 3)
    for row, pose in zip(many, poses, strict=True):
        assert row == pytest.approx(compose(origin, pose))


def test_yaw_is_wrapped():
    assert wrap_angle(3 * math.pi) == pytest.approx(-math.pi)
    assert compose((0, 0, 3.0), (0, 0, 3.0))[2] == pytest.approx(6.0 - 2 * math.pi)
    assert -math.pi <= float(compose((0, 0, math.pi), (0, 0, 0.0))[2]) < math.pi
