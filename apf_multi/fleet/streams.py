"""One input stream's rules: order, restarts and freshness (no ROS).

Every timed input of a node (a robot's odometry, a pose estimate, the PoseArray of a motion
capture system, a laser scan) is an :class:`OdomStream`. The rules, written once here:

- **Order**: a message stamped before the last one used is late (out of order) and dropped;
  the same stamp again is used (a republished sample).
- **Restart**: a stamp :data:`REWIND_NS` (1 s) or more before the last one is a time reset (a
  restarted simulation or driver): the stream forgets its stamps and uses the message.
- **Freshness** by *receipt* time on the node's clock (stamps of other machines' clocks are
  not compared with ours): fresh while ``0 <= now - received <= timeout``; a negative age
  (the clock went back) is stale, and ``timeout`` 0 means never stale.
- **Rejected**: a message that could not be used (wrong frame, NaN, ...) makes the stream
  unusable until a good message comes (its old data is no longer trusted).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

REWIND_NS = 1_000_000_000
"""A stamp this much (ns) older than the last one: time restarted, not a late message."""


class Offer(enum.Enum):
    """What :meth:`OdomStream.offer` did with a message."""

    USED = "used"
    LATE = "late"  # stamped before the last one used: dropped
    RESTART = "restart"  # stamped 1 s or more before the last one: stamps reset, used


@dataclass
class OdomStream:
    """The state of one input stream. Times: ``stamp`` / ``prev_stamp`` integer ns of the
    last sample used and of the one before it (-1: none), ``received`` node-clock seconds
    and ``received_wall`` monotonic seconds of the last one used (None: never)."""

    name: str
    stamp: int = -1
    prev_stamp: int = -1
    received: float | None = None
    received_wall: float | None = None
    count: int = 0  # messages used
    late: int = 0  # messages dropped as out of order
    restarts: int = 0
    rejected: str | None = None  # why the last message was refused (None: it was not)

    @property
    def heard(self) -> bool:
        """Has a message ever been used?"""
        return self.received is not None

    def offer(self, stamp_ns: int, now: float, wall: float | None = None) -> Offer:
        """A message stamped ``stamp_ns`` arrived at ``now`` (node clock, s; ``wall``
        monotonic s): use it, or drop it when late."""
        verdict = Offer.USED
        if stamp_ns < self.stamp:
            if self.stamp - stamp_ns < REWIND_NS:
                self.late += 1
                return Offer.LATE
            verdict = Offer.RESTART
            self.restarts += 1
            self.forget()
        if stamp_ns != self.stamp:  # the same sample again (a resend) keeps the previous one
            self.prev_stamp = self.stamp
        self.stamp = stamp_ns
        self.received = now
        self.received_wall = wall
        self.count += 1
        self.rejected = None
        return verdict

    def reject(self, reason: str) -> None:
        """The last message could not be used: the stream is not usable until one is."""
        self.rejected = reason

    def forget(self) -> None:
        """Forget the stamps (time restarted elsewhere): the next message is used whatever
        its stamp."""
        self.stamp = self.prev_stamp = -1

    def age(self, now: float) -> float | None:
        """Seconds since the last message used (None: never heard)."""
        return None if self.received is None else now - self.received

    def fresh(self, now: float, timeout: float) -> bool:
        """Heard, not rejected since, and ``0 <= age <= timeout`` (``timeout`` 0: any
        non-negative age)."""
        age = self.age(now)
        if age is None or self.rejected is not None or age < 0.0:
            return False
        return timeout <= 0.0 or age <= timeout

    def wall_age(self, wall: float) -> float | None:
        """Monotonic seconds since the last message used (None: never, or no wall time)."""
        return None if self.received_wall is None else wall - self.received_wall

    def why_not_fresh(self, now: float, timeout: float) -> str:
        """A short reason :meth:`fresh` is False ('' when it is fresh)."""
        age = self.age(now)
        if age is None:
            return "never heard" + (f" (last message rejected: {self.rejected})"
                                    if self.rejected else "")
        if self.rejected is not None:
            return f"last message rejected: {self.rejected}"
        if age < 0.0:
            return f"clock went back by {-age:.2f} s since the last message"
        if timeout > 0.0 and age > timeout:
            return f"stale ({age:.2f} s > {timeout:g} s)"
        return ""
