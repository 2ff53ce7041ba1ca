"""The list of escape strategies: each module registers one :class:`StrategyInfo`.

Everything that depends on which strategy does what asks here: scenario validation (the
``supervisor:`` keys and their ranges), the ROS bring-up (who runs it), the planner's
choices, plots (who is boosted), families and sweeps (the names).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from apf_multi.core.strategies.base import Fleet, Knob, Strategy, StrategyParams

RunsIn = Literal["planner", "supervisor", "headless"]
"""Where a strategy runs on a ROS graph: ``planner``: inside every robot's planner node,
from the fleet's poses (the lockstep graph equals the headless runner); ``supervisor``: in
the master's supervisor node, between its planner and its base; ``headless``: only in
:func:`apf_multi.core.runner.run` (it needs state the nodes do not share)."""

Boosts = Literal["nobody", "master", "all"]
"""Whose linear speed the strategy may raise to at least ``v_min``."""

NONE = "none"
"""Plain APF: the strategy of ``supervisor.enabled: false``."""


@dataclass(frozen=True)
class StrategyInfo:
    """One registered strategy."""

    name: str
    strategy: type[Strategy[StrategyParams]]
    runs_in: RunsIn
    boosts: Boosts
    needs_master: bool  # a scenario enabling it must name a master robot
    summary: str  # one line for help texts

    @property
    def params(self) -> type[StrategyParams]:
        return self.strategy.params_type

    def create(self, fleet: Fleet, params: StrategyParams | None = None
               ) -> Strategy[StrategyParams]:
        """A fresh run's state on ``fleet`` (default parameters when None)."""
        params = self.params() if params is None else params
        if not isinstance(params, self.params):
            raise TypeError(f"{self.name} takes {self.params.__name__}, got "
                            f"{type(params).__name__}")
        return self.strategy(fleet, params)

    @property
    def in_planners(self) -> bool:
        """A planner-side escape strategy (plain APF is not one: it needs no fleet state)."""
        return self.runs_in == "planner" and self.name != NONE


_REGISTRY: dict[str, StrategyInfo] = {}
_KNOBS: dict[str, tuple[float, Knob]] = {}


def register(name: str, strategy: type[Strategy[StrategyParams]], *, runs_in: RunsIn,
             boosts: Boosts, needs_master: bool = False, summary: str = "") -> StrategyInfo:
    """Add a strategy (its module calls this at import). A ``supervisor:`` key shared with
    another strategy must have the same default and range there."""
    if name in _REGISTRY:
        raise ValueError(f"strategy {name!r} is registered twice")
    for key, (default, spec) in strategy.params_type.knobs().items():
        known = _KNOBS.setdefault(key, (default, spec))
        if known[0] != default or known[1].kind != spec.kind:
            raise ValueError(f"strategy {name!r}: supervisor.{key} = {default!r} ({spec.kind}) "
                             f"disagrees with another strategy's {known[0]!r} ({known[1].kind})")
    info = StrategyInfo(name, strategy, runs_in, boosts, needs_master, summary)
    _REGISTRY[name] = info
    return info


def names() -> tuple[str, ...]:
    """Every strategy, in registration order."""
    return tuple(_REGISTRY)


def get(name: str) -> StrategyInfo:
    """The strategy called ``name`` (KeyError names the known ones)."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown strategy {name!r} (one of {', '.join(_REGISTRY)})") from None


def planner_names() -> tuple[str, ...]:
    """The strategies a ROS planner node runs itself (:attr:`StrategyInfo.in_planners`)."""
    return tuple(n for n, info in _REGISTRY.items() if info.in_planners)


def knobs() -> dict[str, tuple[float, Knob]]:
    """Every ``supervisor:`` key of every strategy: ``{key: (default, Knob)}``."""
    return dict(_KNOBS)


def knob_default(key: str) -> float:
    """The default of a ``supervisor:`` key."""
    return _KNOBS[key][0]
