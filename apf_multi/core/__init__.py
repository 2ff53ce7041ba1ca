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

from apf_multi.core.control import ControlGains, Limits
from apf_multi.core.fields import Gains, forces, potential, potential_grid
from apf_multi.core.fleet import FleetController, StepResult, plan
from apf_multi.core.geometry import Obstacles
from apf_multi.core.metrics import RobotSummary, RunSummary, summarize
from apf_multi.core.runner import Base, RunResult, run
from apf_multi.core.scenario import Scenario, ScenarioError, load_scenario, parse_scenario
from apf_multi.core.supervisor import MasterSupervisor, StuckParams, non_minimum_speed
from apf_multi.core.trace import Trace, TraceRecorder

__all__ = [
    "Base", "ControlGains", "FleetController", "Gains", "Limits", "MasterSupervisor",
    "Obstacles", "RobotSummary", "RunResult", "RunSummary", "Scenario", "ScenarioError",
    "StepResult", "StuckParams", "Trace", "TraceRecorder", "forces", "load_scenario",
    "non_minimum_speed", "parse_scenario", "plan", "potential", "potential_grid", "run",
    "summarize",
]
