"""Headings through a quaternion: what a planner decodes from odometry."""

from __future__ import annotations

import numpy as np

from apf_multi.core.frames import observed_yaw, quaternion_to_yaw, yaw_to_quaternion


def test_observed_yaw_is_the_quaternion_round_trip_to_the_bit() -> None:
    """The folded form gives the bits of the round trip through a quaternion for headings
    of every size and the edge cases (signed zeros, +-pi, the wrap, subnormals, a
    million random ones). Broken once (``w * z`` without the ``+ 0.0``, which keeps -0.0
    where the round trip gives +0.0): fails."""
    rng = np.random.default_rng(5)
    edges = [0.0, -0.0, np.pi, -np.pi, np.nextafter(np.pi, 0), 2 * np.pi, -2 * np.pi,
             1e-300, -1e-300, 5e-324, -5e-324, 1e6, -1e6, 3.0e8]
    yaws = np.concatenate([edges, rng.uniform(-4.0, 4.0, 10**6),
                           rng.uniform(-1e-8, 1e-8, 10**4), rng.uniform(-1e3, 1e3, 10**4)])
    expected = quaternion_to_yaw(*yaw_to_quaternion(yaws))
    got = observed_yaw(yaws)
    assert np.array_equal(got.view(np.int64), expected.view(np.int64))
    assert np.signbit(observed_yaw(np.array([-0.0]))) == np.signbit(expected[1])
    assert observed_yaw(0.25).shape == ()
