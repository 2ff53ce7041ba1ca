"""``vortex_follow``: three layers.

1. Always, the repulsion between robots still under way is rotated by ``robot_vortex``
   (the keep-right rule of ``vortex``, but walls and robots parked at their goals repel
   plainly, so a corridor wall does not push a robot back).
2. The paper's non-minimum speed on the master (not into something: no boost that is unsafe
   as ``paper_safe`` checks it, nor when the master is cornered), then the braking governor
   (:mod:`apf_multi.core.strategies.governor`) on every robot.
3. A robot that has not come ``follow_progress`` m closer to its goal for ``follow_window``
   s (stuck, or circling under the boost) follows the obstacle boundary: its obstacle
   repulsion is rotated by ``follow_vortex`` (mostly tangential, a wall-following field)
   and the master's boost pauses, until it is ``follow_leave`` m closer to its goal than
   where it started following (the leave rule of Lumelsky and Stepanov's Bug2) or
   ``follow_time`` s passed.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from apf_multi.core.fields import field_force
from apf_multi.core.geometry import Obstacles
from apf_multi.core.strategies.base import Fleet, Strategy, knob
from apf_multi.core.strategies.paper import MasterBoost
from apf_multi.core.strategies.paper_safe import PaperSafeParams
from apf_multi.core.strategies.registry import register
from apf_multi.core.strategies.safety import boost_unsafe, cornered
from apf_multi.core.supervisor import ProgressTracker
from apf_multi.core.types import BoolArray, ComplexArray, FloatArray

_NO_OBSTACLES = Obstacles.build()


@dataclass(frozen=True)
class VortexFollowParams(PaperSafeParams):
    """The master's boost, the keep-right vortex and boundary following."""

    robot_vortex: float = knob(1.0, "tangential share of the repulsion between moving robots")
    follow_vortex: float = knob(3.0, "tangential share of obstacle repulsion when following")
    follow_window: float = knob(3.0, "s without progress before following")
    follow_progress: float = knob(0.25, "m of goal distance that counts as progress")
    follow_leave: float = knob(0.5, "m closer than where following began to stop it")
    follow_time: float = knob(30.0, "s, longest following")


class VortexFollow(Strategy[VortexFollowParams]):
    """Progress bookkeeping, tangential forces, the master's boost and the governor."""

    params_type = VortexFollowParams

    def __init__(self, fleet: Fleet, params: VortexFollowParams) -> None:
        super().__init__(fleet, params)
        self.boost = MasterBoost(fleet, params)
        n = fleet.n
        self.progress = ProgressTracker(n, params.follow_progress)
        self.leave_at = np.full(n, np.inf)  # finite while following
        self.follow_until = np.full(n, -np.inf)
        self.parked = np.zeros(n, dtype=bool)
        self.follows = 0  # times some robot started following
        self.pose = np.asarray(fleet.goals, dtype=float)[:, :2]  # replaced in before_plan

    @property
    def following(self) -> BoolArray:
        following: BoolArray = np.isfinite(self.leave_at)
        return following

    def before_plan(self, t: float, pose: FloatArray, speed: FloatArray,
                    distance: FloatArray) -> None:
        """Start and stop boundary following from each robot's progress."""
        p = self.params
        self.pose = pose
        self.parked |= distance <= self.fleet.control.goal_tolerance
        self.progress.update(t, distance)
        done = self.following & ((distance < self.leave_at) | (t >= self.follow_until))
        if done.any():  # progress is measured afresh from here
            self.leave_at[done] = np.inf
            self.follow_until[done] = -np.inf
            self.progress.restart(done, t, distance)
        start = (~self.following & ~self.parked & (distance > p.d_min)
                 & (self.progress.stalled(t) >= p.follow_window - 1e-9))
        if start.any():
            self.leave_at[start] = distance[start] - p.follow_leave
            self.follow_until[start] = t + p.follow_time
            self.follows += int(start.sum())

    def extra_force(self, t: float, distance: FloatArray, k_att: float) -> ComplexArray | None:
        """The tangential parts (complex, one per robot)."""
        pos = self.pose[:, :2]
        radii = self.fleet.radii
        extra = np.zeros(len(pos), dtype=complex)
        moving = np.flatnonzero(~self.parked)
        if len(moving) > 1 and self.params.robot_vortex:
            robots_only = replace(self.gains, k_att=0.0, vortex=0.0)
            push = field_force(pos[moving], pos[moving], radii[moving], _NO_OBSTACLES,
                               robots_only)
            extra[moving] += 1j * self.params.robot_vortex * push
        rows = np.flatnonzero(self.following)
        if len(rows) and self.params.follow_vortex and self.obstacles.count:
            walls_only = replace(self.gains, k_att=0.0, eta_robot=0.0, vortex=0.0)
            push = field_force(pos[rows], pos[rows], radii[rows], self.obstacles, walls_only)
            extra[rows] += 1j * self.params.follow_vortex * push
        return extra

    def _may_boost(self, v: FloatArray, pose: FloatArray, distance: FloatArray,
                   active: BoolArray) -> bool:
        """No boost while the master follows a boundary, nor into something."""
        m, p, f = self.fleet.master, self.params, self.fleet
        if m is None or not active[m]:
            return True  # the rule itself does nothing then
        if self.following[m]:
            return False
        unsafe = boost_unsafe(m, v, pose, distance, f.radii, self.obstacles, v_min=p.v_min,
                              d_min=p.d_min, safety_distance=p.safety_distance,
                              horizon=p.horizon, rule_done=self.boost.rule.done)
        return not (unsafe or cornered(m, v, pose, f.radii, f.limits.a_max, self.obstacles,
                                       v_min=p.v_min, safety_distance=p.safety_distance))

    def steer(self, v: FloatArray, w: FloatArray, pose: FloatArray, distance: FloatArray,
              active: BoolArray) -> BoolArray:
        if self._may_boost(v, pose, distance, active):
            boosted = self.boost.apply(v, distance, active)
        else:
            boosted = np.zeros(len(v), dtype=bool)
        return boosted


INFO = register("vortex_follow", VortexFollow, runs_in="planner", boosts="master",
                summary="keep-right vortex, boundary following, the master's safe boost")
