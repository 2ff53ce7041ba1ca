"""Control and kinematics: the base never exceeds its speed or acceleration limits."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from apf_multi.core.control import ControlGains, Limits, force_to_command, wrap_angle
from apf_multi.core.kinematics import integrate_unicycle
from apf_multi.core.runner import Base


def limits(n: int) -> Limits:
    return Limits(np.full(n, 1.5), np.full(n, 2.0), np.full(n, 0.8), np.full(n, 3.0))


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), dt=st.floats(0.005, 0.2))
def test_base_never_exceeds_limits(seed, dt):
    rng = np.random.default_rng(seed)
    n = 7
    lim = limits(n)
    base = Base(np.zeros((n, 3)), lim)
    for _ in range(60):
        v_prev, w_prev = base.v.copy(), base.w.copy()
        base.step(rng.uniform(-10, 10, n), rng.uniform(-10, 10, n), dt)
        assert np.all(np.abs(base.v) <= lim.v_max + 1e-12)
        assert np.all(np.abs(base.w) <= lim.w_max + 1e-12)
        assert np.all(np.abs(base.v - v_prev) <= lim.a_max * dt + 1e-12)
        assert np.all(np.abs(base.w - w_prev) <= lim.alpha_max * dt + 1e-12)


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_command_within_speed_limits_and_forward_only(seed):
    rng = np.random.default_rng(seed)
    n = 20
    force = rng.normal(0, 50, (n, 2))
    theta = rng.uniform(-np.pi, np.pi, n)
    v, w = force_to_command(force, theta, ControlGains(), limits(n))
    assert np.all(v >= 0) and np.all(v <= 1.5)
    assert np.all(np.abs(w) <= 2.0)


def test_robot_turns_toward_force_and_stops_without_one():
    lim = limits(3)
    force = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    v, w = force_to_command(force, np.zeros(3), ControlGains(k_v=1.0, k_w=1.0), lim)
    assert v[0] == 1.0 and w[0] == 0.0  # ahead: full speed, no turn
    assert abs(v[1]) < 1e-12 and w[1] > 0  # to the left: turn left before driving
    assert v[2] == 0.0 and w[2] == 0.0  # no force: stand still


def test_unicycle_integrates_a_circle():
    pose = np.array([[0.0, 0.0, 0.0]])
    for _ in range(1000):
        pose = integrate_unicycle(pose, np.array([1.0]), np.array([1.0]), 2 * np.pi / 1000)
    assert np.allclose(pose[0, :2], 0.0, atol=1e-5)
    assert abs(wrap_angle(pose[0, 2])) < 1e-9


def test_wrap_angle_by_parts_is_the_plain_modulo_to_the_bit():
    """Large arrays take the modulo by parts (exact within two turns); every value, sign of
    zero, NaN and infinity equal the plain ``(a + pi) % 2pi - pi``."""
    import warnings

    from apf_multi.core.control import WRAP_BY_PARTS, wrap_angle

    rng = np.random.default_rng(0)
    edges = [-np.pi, np.pi, 0.0, -0.0, -3 * np.pi, 3 * np.pi, np.nextafter(-np.pi, 0.0),
             np.nextafter(np.pi, 4.0), np.nextafter(3 * np.pi, 0.0), -1e-300, np.nan, np.inf]
    for scale in (0.5, 1.0, 3.0, 7.0, 1e6):
        x = np.concatenate([rng.uniform(-scale * np.pi, scale * np.pi, 5000), edges])
        assert x.size >= WRAP_BY_PARTS
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # inf % 2pi is NaN, both ways
            want = (x + np.pi) % (2.0 * np.pi) - np.pi
            got = wrap_angle(x)
        assert np.array_equal(got, want, equal_nan=True)
        assert np.array_equal(np.signbit(got), np.signbit(want))
