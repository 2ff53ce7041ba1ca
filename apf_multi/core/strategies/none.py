"""``none``: plain APF, no escape (also what ``supervisor.enabled: false`` means)."""

from __future__ import annotations

from dataclasses import dataclass

from apf_multi.core.strategies.base import Strategy, StrategyParams
from apf_multi.core.strategies.registry import NONE, register


@dataclass(frozen=True)
class NoneParams(StrategyParams):
    """No parameters."""


class Plain(Strategy[NoneParams]):
    """Every hook of :class:`Strategy` does nothing."""

    params_type = NoneParams


INFO = register(NONE, Plain, runs_in="planner", boosts="nobody",
                summary="plain APF, no escape")
