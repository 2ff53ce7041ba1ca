"""One stream's rules: order, restarts, freshness by receipt time (no ROS, no clock)."""

from __future__ import annotations

from apf_multi.fleet.streams import REWIND_NS, OdomStream, Offer

S = 1_000_000_000


def test_late_messages_are_dropped_the_same_stamp_is_used():
    s = OdomStream("odom")
    assert s.offer(10 * S, now=1.0) is Offer.USED
    assert s.offer(10 * S + S // 10, now=1.1) is Offer.USED
    assert s.offer(10 * S + S // 20, now=1.2) is Offer.LATE  # older than the last used
    assert (s.stamp, s.received, s.late) == (10 * S + S // 10, 1.1, 1)
    assert s.offer(10 * S + S // 10, now=1.3) is Offer.USED  # republished sample
    # ... which keeps the sample before it as the previous one (lockstep's "keeps up")
    assert (s.prev_stamp, s.received, s.count) == (10 * S, 1.3, 3)


def test_a_step_back_of_a_second_or_more_is_a_restart():
    s = OdomStream("odom")
    s.offer(100 * S, now=0.0)
    assert s.offer(100 * S - REWIND_NS + 1, now=0.1) is Offer.LATE
    assert s.offer(100 * S - REWIND_NS, now=0.2) is Offer.RESTART
    assert (s.stamp, s.prev_stamp, s.restarts) == (99 * S, -1, 1)
    assert s.offer(99 * S + 1, now=0.3) is Offer.USED


def test_freshness_by_receipt_time_negative_age_is_stale():
    s = OdomStream("odom")
    assert not s.fresh(0.0, 0.5) and s.age(0.0) is None and not s.heard
    assert s.why_not_fresh(0.0, 0.5) == "never heard"
    s.offer(5, now=10.0)  # the stamp is not compared with the clock
    assert s.fresh(10.0, 0.5) and s.fresh(10.5, 0.5) and not s.fresh(10.51, 0.5)
    assert "stale" in s.why_not_fresh(10.6, 0.5)
    assert not s.fresh(9.9, 0.5) and "clock went back" in s.why_not_fresh(9.9, 0.5)
    assert s.fresh(1e6, 0.0) and not s.fresh(9.9, 0.0)  # 0: never stale, but not negative


def test_a_rejected_message_makes_the_stream_unusable_until_a_good_one():
    s = OdomStream("robot2 odometry")
    s.offer(1, now=0.0)
    s.reject("odometry: frame 'odom', expected 'robot2/odom'")
    assert not s.fresh(0.1, 0.5) and "rejected" in s.why_not_fresh(0.1, 0.5)
    s.offer(2, now=0.2)
    assert s.fresh(0.3, 0.5) and s.rejected is None


def test_wall_age_and_forget():
    s = OdomStream("odom")
    assert s.wall_age(5.0) is None
    s.offer(3 * S, now=0.0, wall=100.0)
    assert s.wall_age(102.5) == 2.5
    s.forget()
    assert s.offer(1, now=0.1) is Offer.USED and s.prev_stamp == -1
