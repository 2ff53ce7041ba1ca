"""``virtual_obstacle``: a stuck robot drops a virtual circular obstacle just ahead of it
toward its goal, which raises the potential at the minimum (Safadi's virtual-force idea,
the paper's ref. [7]; Park and Lee's virtual obstacle concept)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np

from apf_multi.core.geometry import Obstacles
from apf_multi.core.strategies.base import (
    PREPARE_HOOKS,
    Fleet,
    NewlyStuck,
    Preparation,
    Strategy,
    StrategyParams,
    knob,
)
from apf_multi.core.strategies.registry import register
from apf_multi.core.types import BoolArray, FloatArray


@dataclass(frozen=True)
class VirtualObstacleParams(StrategyParams):
    """Virtual obstacles for stuck robots."""

    d_min: float = knob(2.0, "the rule ends within this distance of the goal (m); also "
                             "where stuck detection stops counting")
    virtual_radius: float = knob(0.5, "radius of each dropped obstacle (m)")


class VirtualObstacle(Strategy[VirtualObstacleParams]):
    """Drops circles where robots get stuck; they stay for the run."""

    params_type = VirtualObstacleParams

    def __init__(self, fleet: Fleet, params: VirtualObstacleParams) -> None:
        super().__init__(fleet, params)
        self.stuck = NewlyStuck(fleet, params.d_min)
        self.virtual: list[tuple[tuple[float, float], float]] = []

    @property
    def added_obstacles(self) -> list[tuple[tuple[float, float], float]]:
        return self.virtual

    def set_obstacles(self, obstacles: Obstacles) -> None:
        self.base_obstacles = obstacles
        self._rebuild()

    def before_plan(self, t: float, pose: FloatArray, speed: FloatArray,
                    distance: FloatArray) -> None:
        new = self.stuck.update(t, speed, distance)
        if new.any():
            self._drop(pose, new)

    prepare_runs_stands_for = (*PREPARE_HOOKS, "_drop")

    @classmethod
    def prepare_runs(cls, runs: Sequence[Strategy[StrategyParams]], t: FloatArray,
                     pose: FloatArray, speed: FloatArray, distance: FloatArray
                     ) -> list[Preparation]:
        """The runs' stuck detection at once; obstacles dropped per run, only where a
        robot became stuck."""
        mine = [cast(VirtualObstacle, r) for r in runs]
        new = NewlyStuck.update_runs([r.stuck for r in mine], t[:, None], speed, distance)
        for j in np.flatnonzero(new.any(axis=-1)).tolist():
            mine[j]._drop(pose[j], new[j])
        return [(r.obstacles, r.gains, None) for r in mine]

    def _drop(self, pose: FloatArray, new: BoolArray) -> None:
        goals = self.fleet.goals[new]
        pos = pose[new, :2]
        ahead = goals - pos
        ahead /= np.maximum(np.linalg.norm(ahead, axis=1, keepdims=True), 1e-9)
        r = self.params.virtual_radius
        centers = pos + ahead * (self.fleet.radii[new] + r + 0.05)[:, None]
        self.virtual += [((float(x), float(y)), r) for x, y in centers]
        self._rebuild()

    def _rebuild(self) -> None:
        if not self.virtual:
            self.obstacles = self.base_obstacles
            return
        base = self.base_obstacles
        circles = [((float(c[0]), float(c[1])), float(r))
                   for c, r in zip(base.circle_centers, base.circle_radii, strict=True)]
        self.obstacles = Obstacles.build(circles + self.virtual, base.polygons())


INFO = register("virtual_obstacle", VirtualObstacle, runs_in="headless", boosts="nobody",
                summary="virtual obstacles where robots get stuck")
