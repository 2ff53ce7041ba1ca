"""Escape strategies as plug-ins: one module per strategy, each with a frozen parameters
dataclass and a registration saying where it runs and whom it boosts.

Ask the registry, never a list of names: :func:`names`, :func:`get` (a
:class:`StrategyInfo`: ``runs_in``, ``boosts``, ``needs_master``, ``params``, ``create``),
:func:`planner_names`, :func:`knobs` (every ``supervisor:`` key with its default and range).
Adding a strategy is one module here that subclasses :class:`Strategy` and calls
:func:`register`, plus its import below (the import order is the order of :func:`names`).

Reusable pieces: :mod:`~apf_multi.core.strategies.governor` (the braking governor),
:mod:`~apf_multi.core.strategies.safety` (boost look-ahead, cornered, free space),
:class:`~apf_multi.core.strategies.paper.MasterBoost` (the paper's rule on the master).
"""

from __future__ import annotations

from apf_multi.core.strategies import (  # noqa: F401 - each module registers its strategy
    none,
    paper,
    paper_safe,
    random_kicks,
    virtual_obstacle,
    vmin_all,
    vortex,
    vortex_follow,
)
from apf_multi.core.strategies.base import Fleet, Knob, Strategy, StrategyParams, knob
from apf_multi.core.strategies.registry import (
    NONE,
    Boosts,
    RunsIn,
    StrategyInfo,
    get,
    knob_default,
    knobs,
    names,
    planner_names,
    register,
)

__all__ = [
    "NONE", "Boosts", "Fleet", "Knob", "RunsIn", "Strategy", "StrategyInfo", "StrategyParams",
    "get", "knob", "knob_default", "knobs", "names", "planner_names", "register",
]
