"""``vmin_all``: the paper's rule applied to every robot, each with its own goal distance
(a robot's rule ends, latched, once it came within ``d_min``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from apf_multi.core.strategies.base import Fleet, Strategy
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


INFO = register("vmin_all", VminAll, runs_in="planner", boosts="all",
                summary="the paper's rule on every robot")
