"""``paper``: the paper's non-minimum speed algorithm on the master, exactly as written
(:func:`apf_multi.core.supervisor.non_minimum_speed`): while the master is ``d_min`` or
farther from its goal and slower than ``v_min``, its speed is raised by ``v_min``.

:class:`MasterBoost` is that rule on the master's row, shared by the strategies that build
on it (``paper_safe``, ``vortex_follow``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np

from apf_multi.core.geometry import ObstacleStack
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

    @staticmethod
    def apply_runs(boosts: Sequence[MasterBoost], v: FloatArray, distance: FloatArray,
                   active: BoolArray, skip: BoolArray | None = None) -> BoolArray:
        """:meth:`apply` of several runs at once, in place on ``v`` ``(B, N)``: each run's
        master through its own rule (:meth:`MasterSupervisor.command`'s decisions and
        arithmetic, vectorized), but not the runs ``skip`` (their rules untouched); the
        boosted mask ``(B, N)``."""
        boosted = np.zeros(v.shape, dtype=bool)
        with_master = [j for j, b in enumerate(boosts)
                       if b.master is not None and (skip is None or not skip[j])]
        if not with_master:
            return boosted
        rows = np.array(with_master)
        rules = [boosts[j].rule for j in with_master]
        m = np.array([boosts[j].master for j in with_master])
        v_min = np.array([r.v_min for r in rules])
        d_min = np.array([r.d_min for r in rules])
        done = np.array([r.done for r in rules])
        v_m, d = v[rows, m], distance[rows, m]
        acting = active[rows, m] & ~done
        ends = acting & (d < d_min)
        raise_ = acting & ~ends & (v_m < v_min)
        speed = np.where(raise_, v_m + v_min, v_m)
        raised = acting & (speed != v_m)  # (a NaN speed the rule does not touch is not)
        v[rows, m] = speed
        boosted[rows, m] = raised
        for k in np.flatnonzero(ends):
            rules[k].done = True
        for k in np.flatnonzero(raised):
            rules[k].boosts += 1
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

    steer_runs_stands_for = ("steer",)

    @classmethod
    def steer_runs(cls, runs: Sequence[Strategy[StrategyParams]], v: FloatArray,
                   w: FloatArray, pose: FloatArray, distance: FloatArray, active: BoolArray,
                   radii: FloatArray, obstacles: ObstacleStack) -> BoolArray:
        return MasterBoost.apply_runs([cast(Paper, r).boost for r in runs], v, distance,
                                      active)


INFO = register("paper", Paper, runs_in="supervisor", boosts="master", needs_master=True,
                summary="the paper's non-minimum speed on the master")
