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

Randomness comes from ``supervisor.seed`` only.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from apf_multi.core.control import wrap_angle
from apf_multi.core.fields import Gains, field_force
from apf_multi.core.geometry import FloatArray, Obstacles, obstacle_pairs
from apf_multi.core.supervisor import MasterSupervisor, StuckDetector

STRATEGIES = ("none", "paper", "paper_safe", "vmin_all", "random", "virtual_obstacle", "vortex")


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
    detector: StuckDetector | None = None
    safety_distance: float = 0.5
    horizon: float = 1.0
    perturbation_gain: float = 1.0
    perturbation_time: float = 2.0
    virtual_radius: float = 0.5
    seed: int = 0
    goals: FloatArray | None = None  # virtual obstacles are placed goal-ward
    gains: Gains | None = None  # for the free-space direction of paper_safe

    def __post_init__(self) -> None:
        n = len(self.radii)
        self.master_rule = MasterSupervisor(self.v_min, self.d_min)
        self.done = np.zeros(n, dtype=bool)
        self.boosts = 0
        self.rng = np.random.default_rng(self.seed)
        self.kick = np.zeros(n, dtype=complex)
        self.kick_until = np.full(n, -np.inf)
        self.was_stuck = np.zeros(n, dtype=bool)
        self.virtual: list[tuple[tuple[float, float], float]] = []
        self.base_obstacles = self.obstacles

    @property
    def needs_stuck(self) -> bool:
        return self.strategy in ("random", "virtual_obstacle")

    def before_plan(self, t: float, pose: FloatArray, speed: FloatArray,
                    distance: FloatArray) -> None:
        """Update stuck state; drop virtual obstacles for newly stuck robots."""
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

    def extra_force(self, t: float, distance: FloatArray, k_att: float) -> np.ndarray | None:
        """Random kicks to add to the field force (complex, one per robot), or None."""
        if self.strategy != "random":
            return None
        kicking = t < self.kick_until
        if not kicking.any():
            return None
        return kicking * (self.perturbation_gain * k_att) * distance * self.kick

    def command(self, v: FloatArray, w: FloatArray, pose: FloatArray, distance: FloatArray,
                active: np.ndarray) -> bool:
        """Apply the speed strategies in place; return whether any robot was boosted."""
        if self.strategy in ("paper", "paper_safe"):
            m = self.master
            if m is None or not active[m]:
                return False
            if self.strategy == "paper_safe" and self._unsafe(m, v, pose, distance):
                heading = float(np.angle(self._repulsion(m, pose)))
                turn = self.k_w * float(wrap_angle(heading - pose[m, 2]))
                w[m] = min(max(turn, -self.w_max[m]), self.w_max[m])
                return False
            v[m], boosted = self.master_rule.apply(float(v[m]), float(distance[m]))
            self.boosts += int(boosted)
            return boosted
        if self.strategy == "vmin_all":
            self.done |= distance < self.d_min
            boost = active & ~self.done & (v < self.v_min)
            v += boost * self.v_min
            self.boosts += int(boost.sum())
            return bool(boost.any())
        return False

    def _repulsion(self, m: int, pose: FloatArray) -> complex:
        """The master's net repulsion: it points to free space."""
        no_pull = replace(self.gains, k_att=0.0)
        return complex(field_force(pose[:, :2], self.goals[m : m + 1], self.radii,
                                   self.obstacles, no_pull, rows=np.array([m]))[0])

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



def make_escape(scenario, enabled: bool) -> Escape:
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
        gains=scenario.gains,
    )
    return escape
