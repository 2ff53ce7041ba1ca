"""Pure-numpy core of apf_multi (nothing here imports ROS).

- :mod:`~apf_multi.core.geometry`, :mod:`~apf_multi.core.fields`,
  :mod:`~apf_multi.core.control`, :mod:`~apf_multi.core.kinematics`: obstacles, the
  potential fields, force to command, the unicycle;
- :mod:`~apf_multi.core.strategies`: the escape strategies, one module each, in a registry;
- :mod:`~apf_multi.core.fleet`: :class:`FleetController`, one control step of the fleet
  (the field, then the strategy), which the headless runner and the ROS planner call;
- :mod:`~apf_multi.core.runner`: the stepping loop (:class:`Simulation`) and :func:`run`;
- :mod:`~apf_multi.core.trace`, :mod:`~apf_multi.core.metrics`: a run's samples and its
  typed :class:`RunSummary`;
- :mod:`~apf_multi.core.scenario`, :mod:`~apf_multi.core.families`: scenario files and
  seeded generators; :mod:`~apf_multi.core.supervisor`: the paper's rule and stuck detection;
- :mod:`~apf_multi.core.types`: the array types.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names for type checkers; at run time each loads on first use
    from apf_multi.core.control import ControlGains, Limits
    from apf_multi.core.fields import Gains, forces, potential, potential_grid
    from apf_multi.core.fleet import FleetController, StepResult, plan
    from apf_multi.core.geometry import Obstacles
    from apf_multi.core.metrics import RobotSummary, RunSummary, summarize
    from apf_multi.core.runner import Base, RunResult, run
    from apf_multi.core.scenario import Scenario, ScenarioError, load_scenario, parse_scenario
    from apf_multi.core.supervisor import MasterSupervisor, StuckParams, non_minimum_speed
    from apf_multi.core.trace import Trace, TraceRecorder

# Re-exported names -> their module. Loaded lazily (PEP 562) so that importing one core
# module (bag analysis needs metrics, scenario, trace...) does not import all of them.
_EXPORTS = {
    "control": ("ControlGains", "Limits"),
    "fields": ("Gains", "forces", "potential", "potential_grid"),
    "fleet": ("FleetController", "StepResult", "plan"),
    "geometry": ("Obstacles",),
    "metrics": ("RobotSummary", "RunSummary", "summarize"),
    "runner": ("Base", "RunResult", "run"),
    "scenario": ("Scenario", "ScenarioError", "load_scenario", "parse_scenario"),
    "supervisor": ("MasterSupervisor", "StuckParams", "non_minimum_speed"),
    "trace": ("Trace", "TraceRecorder"),
}
_MODULE_OF = {name: module for module, names in _EXPORTS.items() for name in names}


def __getattr__(name: str) -> Any:
    module = _MODULE_OF.get(name)
    if module is None:  # a submodule (``apf_multi.core.runner``) loads on first use too
        try:
            return importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{name}":
                raise
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_MODULE_OF))


__all__ = [
    "Base", "ControlGains", "FleetController", "Gains", "Limits", "MasterSupervisor",
    "Obstacles", "RobotSummary", "RunResult", "RunSummary", "Scenario", "ScenarioError",
    "StepResult", "StuckParams", "Trace", "TraceRecorder", "forces", "load_scenario",
    "non_minimum_speed", "parse_scenario", "plan", "potential", "potential_grid", "run",
    "summarize",
]
