"""``paper``: the paper's non-minimum speed algorithm on the master, exactly as written
(:func:`apf_multi.core.supervisor.non_minimum_speed`): while the master is ``d_min`` or
farther from its goal and slower than ``v_min``, its speed is raised by ``v_min``.

:class:`MasterBoost` is that rule on the master's row, shared by the strategies that build
on it (``paper_safe``, ``vortex_follow``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from apf_multi.core.strategies.base import Fleet, Strategy, StrategyParams, knob
from apf_multi.core.strategies.registry import register
from apf_multi.core.supervisor import MasterSupervisor
from apf_multi.core.types import BoolArray, FloatArray


@dataclass(frozen=True)
class PaperParams(StrategyParams):
    """The paper's rule: boost by ``v_min`` until within ``d_min`` of the goal."""

    v_min: float = knob(0.3, "minimum speed of a boosted robot (m/s)")
    d_min: float = knob(2.0, "the rule ends within this distance of the goal (m); also "
                             "where stuck detection stops counting")


class MasterBoost:
    """The paper's rule on the master's row (latched once it ends)."""

    def __init__(self, fleet: Fleet, params: PaperParams) -> None:
        self.master = fleet.master
        self.rule = MasterSupervisor(params.v_min, params.d_min)

    def apply(self, v: FloatArray, distance: FloatArray, active: BoolArray) -> BoolArray:
        """Boost the master's ``v`` in place while it is under way; the boosted mask."""
        boosted = np.zeros(len(v), dtype=bool)
        m = self.master
        if m is None:
            return boosted
        v_m, boosted[m] = self.rule.command(float(v[m]), float(distance[m]),
                                            driving=bool(active[m]))
        v[m] = v_m
        return boosted


class Paper(Strategy[PaperParams]):
    """The non-minimum speed algorithm on the master."""

    params_type = PaperParams

    def __init__(self, fleet: Fleet, params: PaperParams) -> None:
        super().__init__(fleet, params)
        self.boost = MasterBoost(fleet, params)

    def steer(self, v: FloatArray, w: FloatArray, pose: FloatArray, distance: FloatArray,
              active: BoolArray) -> BoolArray:
        return self.boost.apply(v, distance, active)


INFO = register("paper", Paper, runs_in="supervisor", boosts="master", needs_master=True,
                summary="the paper's non-minimum speed on the master")
