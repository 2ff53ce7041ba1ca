"""``paper_safe``: the paper's rule, but a boost that would bring the master within
``safety_distance`` of an obstacle or robot within ``horizon`` seconds is not applied; the
master turns toward free space (the direction of its net repulsion) instead."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np

from apf_multi.core.control import wrap_angle
from apf_multi.core.geometry import ObstacleStack
from apf_multi.core.strategies.base import Fleet, Strategy, StrategyParams, knob
from apf_multi.core.strategies.paper import MasterBoost, PaperParams
from apf_multi.core.strategies.registry import register
from apf_multi.core.strategies.safety import boost_unsafe, boost_unsafe_runs, net_repulsion
from apf_multi.core.types import BoolArray, FloatArray


@dataclass(frozen=True)
class PaperSafeParams(PaperParams):
    """The paper's rule and the clearance a boost must keep."""

    safety_distance: float = knob(0.5, "clearance a boost must keep (m)")
    horizon: float = knob(1.0, "look-ahead of that check (s)")


class PaperSafe(Strategy[PaperSafeParams]):
    """The paper's rule with a look-ahead safety check."""

    params_type = PaperSafeParams

    def __init__(self, fleet: Fleet, params: PaperSafeParams) -> None:
        super().__init__(fleet, params)
        self.boost = MasterBoost(fleet, params)

    def unsafe(self, m: int, v: FloatArray, pose: FloatArray, distance: FloatArray) -> bool:
        p = self.params
        return boost_unsafe(m, v, pose, distance, self.fleet.radii, self.obstacles,
                            v_min=p.v_min, d_min=p.d_min, safety_distance=p.safety_distance,
                            horizon=p.horizon, rule_done=self.boost.rule.done)

    def steer(self, v: FloatArray, w: FloatArray, pose: FloatArray, distance: FloatArray,
              active: BoolArray) -> BoolArray:
        m = self.fleet.master
        if m is not None and active[m] and self.unsafe(m, v, pose, distance):
            self.turn_to_free_space(m, w, pose)
            return np.zeros(len(v), dtype=bool)
        return self.boost.apply(v, distance, active)

    def turn_to_free_space(self, m: int, w: FloatArray, pose: FloatArray) -> None:
        """Instead of an unsafe boost: turn the master toward its net repulsion."""
        f = self.fleet
        heading = float(np.angle(net_repulsion(m, pose, f.goals, f.radii, self.obstacles,
                                               self.gains)))
        turn = f.control.k_w * float(wrap_angle(heading - pose[m, 2]))
        w_max = f.limits.w_max[m]
        w[m] = min(max(turn, -w_max), w_max)

    steer_runs_stands_for = ("steer", "unsafe", "turn_to_free_space")

    @classmethod
    def steer_runs(cls, runs: Sequence[Strategy[StrategyParams]], v: FloatArray,
                   w: FloatArray, pose: FloatArray, distance: FloatArray, active: BoolArray,
                   radii: FloatArray, obstacles: ObstacleStack) -> BoolArray:
        mine = [cast(PaperSafe, r) for r in runs]
        masters = [r.fleet.master for r in mine]
        if None in masters:
            return cls.steer_each(runs, v, w, pose, distance, active, radii, obstacles)
        m = np.array(masters)
        params = [r.params for r in mine]
        unsafe = active[np.arange(len(m)), m] & boost_unsafe_runs(
            m, v, pose, distance, radii, obstacles,
            v_min=np.array([p.v_min for p in params]), d_min=np.array([p.d_min for p in params]),
            safety_distance=np.array([p.safety_distance for p in params]),
            horizon=np.array([p.horizon for p in params]),
            rule_done=np.array([r.boost.rule.done for r in mine]))
        for j in np.flatnonzero(unsafe):
            mine[j].turn_to_free_space(int(m[j]), w[j], pose[j])
        return MasterBoost.apply_runs([r.boost for r in mine], v, distance, active, unsafe)


INFO = register("paper_safe", PaperSafe, runs_in="headless", boosts="master",
                needs_master=True, summary="the paper's rule, no boost into an obstacle")
