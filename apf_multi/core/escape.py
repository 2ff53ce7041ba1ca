"""Ways out of local minima, one code path each, selected by ``supervisor.strategy``.

- ``none``: plain APF (also what ``supervisor.enabled: false`` means).
- ``paper``: the paper's non-minimum speed algorithm on the master, exactly as written
  (:func:`apf_multi.core.supervisor.non_minimum_speed`).
- ``paper_safe``: the same, but a boost that would bring the master within
  ``safety_distance`` of an obstacle or robot within ``horizon`` seconds is not applied; the
  master turns toward free space (the direction of its net repulsion) instead.
- ``vmin_all``: the paper's rule applied to every robot, each with its own goal distance.
- ``random``: a robot stuck for ``stuck.window`` gets a random extra force of
  ``perturbation_gain`` times its attraction, in a random direction, for
  ``perturbation_time`` seconds (the "random movement" escape cited by the paper, sec. III).
- ``virtual_obstacle``: a stuck robot drops a virtual circular obstacle just ahead of it
  toward its goal, which raises the potential at the minimum (Safadi's virtual-force idea,
  the paper's ref. [7]; Park and Lee's virtual obstacle concept).
- ``vortex``: a tangential field: every repulsion is rotated, ``F_rep (1 + i vortex)`` in
  complex form, so robots circulate around obstacles and each other instead of stopping
  head-on (De Luca and Oriolo's vortex fields; with the same sign for all, a "keep right"
  rule for robots meeting head-on).
- ``vortex_follow``: three layers. (1) Always, the repulsion between robots still under way
  is rotated by ``robot_vortex`` (the keep-right rule of ``vortex``, but walls and robots
  parked at their goals repel plainly, so a corridor wall does not push a robot back).
  (2) The paper's non-minimum speed on the master. (3) A robot that has not come
  ``follow_progress`` m closer to its goal for ``follow_window`` s (stuck, or circling
  under the boost) follows the obstacle boundary: its obstacle repulsion is rotated by
  ``follow_vortex`` (mostly tangential, a wall-following field) and the master's boost
  pauses, until it is ``follow_leave`` m closer to its goal than where it started
  following (the leave rule of Lumelsky and Stepanov's Bug2) or ``follow_time`` s passed.

Randomness comes from ``supervisor.seed`` only.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from apf_multi.core.control import wrap_angle
from apf_multi.core.fields import Gains, field_force
from apf_multi.core.geometry import Obstacles, obstacle_pairs
from apf_multi.core.supervisor import MasterSupervisor, StuckDetector

if TYPE_CHECKING:
    from apf_multi.core.scenario import Scenario
from apf_multi.core.types import BoolArray, FloatArray

STRATEGIES = ("none", "paper", "paper_safe", "vmin_all", "random", "virtual_obstacle", "vortex",
              "vortex_follow")
_NO_OBSTACLES = Obstacles.build()


@dataclass
class Escape:
    """Per-run state of the selected strategy; the runner calls it every step."""

    strategy: str
    v_min: float
    d_min: float
    radii: FloatArray
    v_max: FloatArray
    w_max: FloatArray
    k_w: float
    master: int | None
    obstacles: Obstacles
    goals: FloatArray  # virtual obstacles are placed goal-ward
    gains: Gains  # for the free-space direction of paper_safe
    a_max: FloatArray  # vortex_follow: braking distance of a boost
    detector: StuckDetector | None = None
    safety_distance: float = 0.5
    horizon: float = 1.0
    perturbation_gain: float = 1.0
    perturbation_time: float = 2.0
    virtual_radius: float = 0.5
    seed: int = 0
    robot_vortex: float = 1.0  # vortex_follow: rotation of robot-robot repulsion
    follow_vortex: float = 3.0  # vortex_follow: rotation of obstacle repulsion when following
    follow_window: float = 3.0  # s without progress before following
    follow_progress: float = 0.25  # m of goal distance that counts as progress
    follow_leave: float = 0.5  # m closer than at the start of following to stop it
    follow_time: float = 30.0  # s, longest following
    goal_tolerance: float = 0.5  # robots this close to their goals are parked

    def __post_init__(self) -> None:
        n = len(self.radii)
        self.master_rule = MasterSupervisor(self.v_min, self.d_min)
        self.done = np.zeros(n, dtype=bool)
        self.boosts = 0
        self.row_boosts = np.zeros(n, dtype=np.int64)  # boosted steps of each robot
        self.rng = np.random.default_rng(self.seed)
        self.kick = np.zeros(n, dtype=complex)
        self.kick_until = np.full(n, -np.inf)
        self.was_stuck = np.zeros(n, dtype=bool)
        self.virtual: list[tuple[tuple[float, float], float]] = []
        self.base_obstacles = self.obstacles
        self.best = np.full(n, np.inf)  # vortex_follow: closest goal distance so far ...
        self.best_t = np.zeros(n)  # ... and when it was reached
        self.leave_at = np.full(n, np.inf)  # finite while following
        self.follow_until = np.full(n, -np.inf)
        self.parked = np.zeros(n, dtype=bool)
        self.follows = 0  # times some robot started following
        self.pose: FloatArray | None = None

    @property
    def following(self) -> BoolArray:
        following: BoolArray = np.isfinite(self.leave_at)
        return following

    def before_plan(self, t: float, pose: FloatArray, speed: FloatArray,
                    distance: FloatArray) -> None:
        """Update stuck state; drop virtual obstacles for newly stuck robots."""
        if self.strategy == "vortex_follow":
            self._update_following(t, pose, distance)
            return
        if self.detector is None:
            return
        stuck = self.detector.update(t, speed, distance)
        new = stuck & ~self.was_stuck
        self.was_stuck = stuck
        if not new.any():
            return
        if self.strategy == "random":
            angle = self.rng.uniform(-np.pi, np.pi, int(new.sum()))
            self.kick[new] = np.exp(1j * angle)
            self.kick_until[new] = t + self.perturbation_time
        elif self.strategy == "virtual_obstacle":
            self._drop_virtual(pose, new)

    def _drop_virtual(self, pose: FloatArray, new: np.ndarray) -> None:
        goals = self.goals[new]
        pos = pose[new, :2]
        ahead = goals - pos
        ahead /= np.maximum(np.linalg.norm(ahead, axis=1, keepdims=True), 1e-9)
        centers = pos + ahead * (self.radii[new] + self.virtual_radius + 0.05)[:, None]
        self.virtual += [((float(x), float(y)), self.virtual_radius) for x, y in centers]
        base = self.base_obstacles
        circles = [((float(c[0]), float(c[1])), float(r))
                   for c, r in zip(base.circle_centers, base.circle_radii, strict=True)]
        self.obstacles = Obstacles.build(circles + self.virtual, base.polygons())

    def _update_following(self, t: float, pose: FloatArray, distance: FloatArray) -> None:
        """Progress bookkeeping of ``vortex_follow``: start and stop boundary following."""
        self.pose = pose
        self.parked |= distance <= self.goal_tolerance
        better = distance < self.best - self.follow_progress
        self.best = np.where(better, distance, self.best)
        self.best_t = np.where(better, t, self.best_t)
        done = self.following & ((distance < self.leave_at) | (t >= self.follow_until))
        if done.any():  # progress is measured afresh from here
            self.leave_at[done] = np.inf
            self.follow_until[done] = -np.inf
            self.best[done] = distance[done]
            self.best_t[done] = t
        start = (~self.following & ~self.parked & (distance > self.d_min)
                 & (t - self.best_t >= self.follow_window - 1e-9))
        if start.any():
            self.leave_at[start] = distance[start] - self.follow_leave
            self.follow_until[start] = t + self.follow_time
            self.follows += int(start.sum())

    def _follow_force(self) -> np.ndarray:
        """The tangential parts of ``vortex_follow`` (complex, one per robot)."""
        assert self.pose is not None, "before_plan comes first"
        pos = self.pose[:, :2]
        extra = np.zeros(len(pos), dtype=complex)
        moving = np.flatnonzero(~self.parked)
        if len(moving) > 1 and self.robot_vortex:
            robots_only = replace(self.gains, k_att=0.0, vortex=0.0)
            push = field_force(pos[moving], pos[moving], self.radii[moving], _NO_OBSTACLES,
                               robots_only)
            extra[moving] += 1j * self.robot_vortex * push
        rows = np.flatnonzero(self.following)
        if len(rows) and self.follow_vortex and self.obstacles.count:
            walls_only = replace(self.gains, k_att=0.0, eta_robot=0.0, vortex=0.0)
            push = field_force(pos[rows], pos[rows], self.radii[rows], self.obstacles,
                               walls_only)
            extra[rows] += 1j * self.follow_vortex * push
        return extra

    def extra_force(self, t: float, distance: FloatArray, k_att: float) -> np.ndarray | None:
        """Random kicks or vortex_follow's tangential forces (complex, one per robot)."""
        if self.strategy == "vortex_follow":
            return self._follow_force()
        if self.strategy != "random":
            return None
        kicking = t < self.kick_until
        if not kicking.any():
            return None
        return kicking * (self.perturbation_gain * k_att) * distance * self.kick

    def command(self, v: FloatArray, w: FloatArray, pose: FloatArray, distance: FloatArray,
                active: np.ndarray) -> bool:
        """Apply the speed strategies in place; return whether any robot was boosted."""
        if self.strategy == "vortex_follow":
            boosted = self._boost_master(v, w, pose, distance, active)
            self._govern(v, pose, active)
            return boosted
        return self._boost_master(v, w, pose, distance, active)

    def _govern(self, v: FloatArray, pose: FloatArray, active: np.ndarray) -> None:
        """Braking governor of ``vortex_follow``: no robot approaches an obstacle (or half
        the gap to a robot) faster than it can stop within that clearance less
        ``GOVERNOR_MARGIN`` (``v^2 / 2 a_max``), like Nav2's collision monitor "approach"
        mode. The vortices add force, so they must not add speed into a corner."""
        rows = np.flatnonzero(active & (v > 0))
        if not len(rows):
            return
        pos, a = pose[:, :2], self.a_max
        heading = np.column_stack([np.cos(pose[rows, 2]), np.sin(pose[rows, 2])])
        reach = float((v[rows] ** 2 / (2.0 * a[rows])).max()) + GOVERNOR_MARGIN
        limit = np.full(len(rows), np.inf)
        near = obstacle_pairs(pos[rows], self.radii[rows], self.obstacles, reach)
        if len(near.robot):
            toward = -np.einsum("ij,ij->i", heading[near.robot], near.normal)
            room = np.maximum(near.clearance - GOVERNOR_MARGIN, 0.0)
            cap = np.where(toward > 1e-6, np.sqrt(2.0 * a[rows][near.robot] * room)
                           / np.maximum(toward, 1e-6), np.inf)
            np.minimum.at(limit, near.robot, cap)
        if len(pose) > 1:
            delta = pos[None, :, :] - pos[rows][:, None, :]  # from each governed robot
            dist = np.linalg.norm(delta, axis=2)
            gap = dist - self.radii[rows][:, None] - self.radii[None, :]
            gap[np.arange(len(rows)), rows] = np.inf
            toward = np.einsum("ik,ijk->ij", heading, delta) / np.maximum(dist, 1e-9)
            room = np.maximum(gap / 2.0 - GOVERNOR_MARGIN, 0.0)
            cap = np.where(toward > 1e-6, np.sqrt(2.0 * a[rows][:, None] * room)
                           / np.maximum(toward, 1e-6), np.inf)
            limit = np.minimum(limit, cap.min(axis=1))
        v[rows] = np.minimum(v[rows], limit)

    def _boost_master(self, v: FloatArray, w: FloatArray, pose: FloatArray,
                      distance: FloatArray, active: np.ndarray) -> bool:
        if self.strategy in ("paper", "paper_safe", "vortex_follow"):
            m = self.master
            if m is None or not active[m]:
                return False
            if self.strategy == "vortex_follow" and self.following[m]:
                return False  # the boost pauses while the master follows a boundary
            if self.strategy == "vortex_follow" and (self._unsafe(m, v, pose, distance)
                                                     or self._cornered(m, v, pose)):
                return False  # no boost into something: the field's own command stands
            if self.strategy == "paper_safe" and self._unsafe(m, v, pose, distance):
                heading = float(np.angle(self._repulsion(m, pose)))
                turn = self.k_w * float(wrap_angle(heading - pose[m, 2]))
                w[m] = min(max(turn, -self.w_max[m]), self.w_max[m])
                return False
            v[m], boosted = self.master_rule.apply(float(v[m]), float(distance[m]))
            self.boosts += int(boosted)
            self.row_boosts[m] += int(boosted)
            return boosted
        if self.strategy == "vmin_all":
            self.done |= distance < self.d_min
            boost = active & ~self.done & (v < self.v_min)
            v += boost * self.v_min
            self.boosts += int(boost.sum())
            self.row_boosts += boost
            return bool(boost.any())
        return False

    def _repulsion(self, m: int, pose: FloatArray) -> complex:
        """The master's net repulsion: it points to free space."""
        no_pull = replace(self.gains, k_att=0.0)
        return complex(field_force(pose[:, :2], self.goals[m : m + 1], self.radii,
                                   self.obstacles, no_pull, rows=np.array([m]))[0])

    def _cornered(self, m: int, v: FloatArray, pose: FloatArray) -> bool:
        """Is the master already so close to something that, boosted, it could not stop
        short of it in any direction (``safety_distance`` plus its braking distance)?"""
        speed = float(v[m]) + self.v_min
        reach = self.safety_distance + speed * speed / (2.0 * float(self.a_max[m]))
        here = pose[m : m + 1, :2]
        if len(obstacle_pairs(here, self.radii[m : m + 1], self.obstacles, reach).robot):
            return True
        others = np.delete(np.arange(len(pose)), m)
        gaps = (np.linalg.norm(pose[others, :2] - here, axis=1) - self.radii[m]
                - self.radii[others])
        return bool(np.any(gaps < reach))

    def _unsafe(self, m: int, v: FloatArray, pose: FloatArray, distance: FloatArray) -> bool:
        """Would the boosted master come within ``safety_distance`` of something soon?"""
        if self.master_rule.done or distance[m] < self.d_min or v[m] >= self.v_min:
            return False
        travel = (v[m] + self.v_min) * self.horizon
        ahead = pose[m, :2] + travel * np.array([np.cos(pose[m, 2]), np.sin(pose[m, 2])])
        probe = np.linspace(0.0, 1.0, 5)[:, None] * (ahead - pose[m, :2]) + pose[m, :2]
        radius = np.full(len(probe), self.radii[m])
        near = obstacle_pairs(probe, radius, self.obstacles, self.safety_distance)
        if len(near.robot):
            return True
        others = np.delete(np.arange(len(pose)), m)
        gaps = (np.linalg.norm(probe[:, None, :] - pose[None, others, :2], axis=2)
                - self.radii[m] - self.radii[others][None, :])
        return bool(np.any(gaps < self.safety_distance))



GOVERNOR_MARGIN = 0.1
"""vortex_follow: clearance (m) the braking governor keeps in reserve."""


def make_escape(scenario: Scenario, enabled: bool) -> Escape:
    """The escape state for a run of ``scenario`` (``enabled`` False means ``none``)."""
    spec = scenario.supervisor
    strategy = spec.strategy if enabled else "none"
    limits = scenario.limits
    detector = None
    if strategy in ("random", "virtual_obstacle"):
        detector = StuckDetector(scenario.stuck, limits.v_max, spec.d_min)
    escape = Escape(
        strategy=strategy, v_min=spec.v_min, d_min=spec.d_min, radii=scenario.radii,
        v_max=limits.v_max, w_max=limits.w_max, k_w=scenario.control.k_w,
        master=scenario.master_index, obstacles=scenario.obstacles, detector=detector,
        safety_distance=spec.safety_distance, horizon=spec.horizon,
        perturbation_gain=spec.perturbation_gain, perturbation_time=spec.perturbation_time,
        virtual_radius=spec.virtual_radius, seed=spec.seed, goals=scenario.goals,
        gains=scenario.gains, robot_vortex=spec.robot_vortex, follow_vortex=spec.follow_vortex,
        follow_window=spec.follow_window, follow_progress=spec.follow_progress,
        follow_leave=spec.follow_leave, follow_time=spec.follow_time,
        goal_tolerance=scenario.control.goal_tolerance, a_max=limits.a_max,
    )
    return escape
