"""``vmin_all``: the paper's rule applied to every robot, each with its own goal distance
(a robot's rule ends, latched, once it came within ``d_min``)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np

from apf_multi.core.geometry import ObstacleStack
from apf_multi.core.strategies.base import Fleet, Strategy, StrategyParams
from apf_multi.core.strategies.paper import PaperParams
from apf_multi.core.strategies.registry import register
from apf_multi.core.types import BoolArray, FloatArray


@dataclass(frozen=True)
class VminAllParams(PaperParams):
    """The paper's rule, for every robot."""


class VminAll(Strategy[VminAllParams]):
    """Boost every robot under way that is slower than ``v_min``."""

    params_type = VminAllParams

    def __init__(self, fleet: Fleet, params: VminAllParams) -> None:
        super().__init__(fleet, params)
        self.done = np.zeros(fleet.n, dtype=bool)

    def steer(self, v: FloatArray, w: FloatArray, pose: FloatArray, distance: FloatArray,
              active: BoolArray) -> BoolArray:
        self.done |= distance < self.params.d_min
        boost: BoolArray = active & ~self.done & (v < self.params.v_min)
        v += boost * self.params.v_min
        return boost

    steer_runs_stands_for = ("steer",)

    @classmethod
    def steer_runs(cls, runs: Sequence[Strategy[StrategyParams]], v: FloatArray,
                   w: FloatArray, pose: FloatArray, distance: FloatArray, active: BoolArray,
                   radii: FloatArray, obstacles: ObstacleStack) -> BoolArray:
        mine = [cast(VminAll, r) for r in runs]
        d_min = np.array([[r.params.d_min] for r in mine])
        v_min = np.array([[r.params.v_min] for r in mine])
        done = np.stack([r.done for r in mine]) | (distance < d_min)
        for r, row in zip(mine, done, strict=True):
            r.done = row
        boost: BoolArray = active & ~done & (v < v_min)
        v += boost * v_min
        return boost


INFO = register("vmin_all", VminAll, runs_in="planner", boosts="all",
                summary="the paper's rule on every robot")
