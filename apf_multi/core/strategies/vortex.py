"""``vortex``: a tangential field: every repulsion is rotated, ``F_rep (1 + i vortex)`` in
complex form, so robots circulate around obstacles and each other instead of stopping
head-on (De Luca and Oriolo's vortex fields; with the same sign for all, a "keep right"
rule for robots meeting head-on)."""

from __future__ import annotations

from dataclasses import dataclass, replace

from apf_multi.core.fields import Gains
from apf_multi.core.strategies.base import Strategy, StrategyParams, knob
from apf_multi.core.strategies.registry import register


@dataclass(frozen=True)
class VortexParams(StrategyParams):
    """How far every repulsion turns."""

    vortex: float = knob(1.0, "tangential over radial share of every repulsion")


class Vortex(Strategy[VortexParams]):
    """The field with its repulsions rotated."""

    params_type = VortexParams

    _rotated: tuple[Gains, Gains] | None = None  # (gains, the same rotated): made once

    def field_gains(self, gains: Gains) -> Gains:
        if self._rotated is None or self._rotated[0] is not gains:
            self._rotated = (gains, replace(gains, vortex=self.params.vortex))
        return self._rotated[1]


INFO = register("vortex", Vortex, runs_in="planner", boosts="nobody",
                summary="rotated repulsion (keep right)")
