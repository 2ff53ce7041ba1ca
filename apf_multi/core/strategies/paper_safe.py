"""``paper_safe``: the paper's rule, but a boost that would bring the master within
``safety_distance`` of an obstacle or robot within ``horizon`` seconds is not applied; the
master turns toward free space (the direction of its net repulsion) instead."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from apf_multi.core.control import wrap_angle
from apf_multi.core.strategies.base import Fleet, Strategy, knob
from apf_multi.core.strategies.paper import MasterBoost, PaperParams
from apf_multi.core.strategies.registry import register
from apf_multi.core.strategies.safety import boost_unsafe, net_repulsion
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
            f = self.fleet
            heading = float(np.angle(net_repulsion(m, pose, f.goals, f.radii, self.obstacles,
                                                   self.gains)))
            turn = f.control.k_w * float(wrap_angle(heading - pose[m, 2]))
            w_max = f.limits.w_max[m]
            w[m] = min(max(turn, -w_max), w_max)
            return np.zeros(len(v), dtype=bool)
        return self.boost.apply(v, distance, active)


INFO = register("paper_safe", PaperSafe, runs_in="headless", boosts="master",
                needs_master=True, summary="the paper's rule, no boost into an obstacle")
