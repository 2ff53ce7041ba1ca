"""Pure-numpy core of apf_multi: fields, control, kinematics, supervisor rule, scenarios,
the headless runner and the run summary. Nothing here imports ROS."""

from apf_multi.core.control import ControlGains, Limits
from apf_multi.core.fields import Gains, forces, potential, potential_grid
from apf_multi.core.geometry import Obstacles
from apf_multi.core.metrics import RobotSummary, RunSummary, summarize
from apf_multi.core.runner import Base, RunResult, plan, run
from apf_multi.core.scenario import Scenario, ScenarioError, load_scenario, parse_scenario
from apf_multi.core.supervisor import MasterSupervisor, StuckParams, non_minimum_speed
from apf_multi.core.trace import Trace, TraceRecorder

__all__ = [
    "Base", "ControlGains", "Gains", "Limits", "MasterSupervisor", "Obstacles", "RobotSummary",
    "RunResult", "RunSummary", "Scenario", "ScenarioError", "StuckParams", "Trace",
    "TraceRecorder", "forces", "load_scenario", "non_minimum_speed", "parse_scenario", "plan",
    "potential", "potential_grid", "run", "summarize",
]
