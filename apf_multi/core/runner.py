"""The headless runner: planner, supervisor and base composed exactly as the ROS graph does.

One step, for every robot at once:

1. the planner turns the field force at the current poses into a command (:func:`plan`);
2. the supervisor applies the non-minimum speed rule to the master's linear speed;
3. the base limits the command (speeds, accelerations) and integrates the unicycle.

The ROS nodes call the same three functions in the same order, so a lockstep ROS run and
this runner produce the same trajectories.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from apf_multi.core.control import Limits, limit_command
from apf_multi.core.fleet import FleetController, goal_distances, observe
from apf_multi.core.kinematics import integrate_unicycle
from apf_multi.core.metrics import RunSummary, summarize
from apf_multi.core.scenario import Scenario
from apf_multi.core.supervisor import StuckDetector
from apf_multi.core.trace import Trace, TraceRecorder
from apf_multi.core.types import BoolArray, FloatArray


@dataclass
class Base:
    """The simulated robots: poses, the velocities they actually have, and their limits."""

    pose: FloatArray
    limits: Limits
    v: FloatArray = field(init=False)
    w: FloatArray = field(init=False)

    def __post_init__(self) -> None:
        self.pose = np.array(self.pose, dtype=float)
        self.v = np.zeros(len(self.pose))
        self.w = np.zeros(len(self.pose))

    def step(self, v_cmd: FloatArray, w_cmd: FloatArray, dt: float) -> None:
        self.v, self.w = limit_command(v_cmd, w_cmd, self.v, self.w, self.limits, dt)
        self.pose = integrate_unicycle(self.pose, self.v, self.w, dt)


@dataclass
class RunResult:
    scenario: Scenario
    supervisor: bool
    trace: Trace
    wall_time: float
    boosts: int  # boosted robot-steps (the summary's `boosts` counts boosted samples)
    strategy: str = "paper"
    virtual_obstacles: list[tuple[tuple[float, float], float]] = field(default_factory=list)

    def summary(self) -> RunSummary:
        """The run's summary (``apf-multi run --json`` is its ``to_dict()``)."""
        return summarize(self.trace, self.scenario, self.supervisor, self.wall_time)


def run(scenario: Scenario, supervisor: bool | None = None, max_steps: int | None = None,
        stop_when_arrived: bool = True, stop_on_deadlock: float | None = None) -> RunResult:
    """Run a scenario to its end: all robots at their goals, or its duration.

    ``supervisor`` overrides the scenario's ``supervisor.enabled``. ``stop_on_deadlock``
    (seconds) also ends the run once every robot under way has been stuck that long.
    """
    use_supervisor = scenario.supervisor.enabled if supervisor is None else supervisor
    n = len(scenario.robots)
    dt = scenario.step
    steps = int(round(scenario.duration / dt)) if max_steps is None else max_steps
    goals = scenario.goals
    limits = scenario.limits
    fleet = FleetController.for_scenario(scenario, use_supervisor)
    deadlock = (StuckDetector(scenario.stuck, limits.v_max, scenario.supervisor.d_min)
                if stop_on_deadlock else None)
    base = Base(scenario.starts, limits)
    tol = scenario.control.goal_tolerance

    recorder = TraceRecorder(scenario.names)
    active = np.ones(n, dtype=bool)

    began = time.perf_counter()
    k = 0
    while True:
        t = k * dt
        recorder.add(t, base.pose, base.v, base.w)
        distance = goal_distances(base.pose, goals)
        active &= distance > tol
        if k == steps or (stop_when_arrived and not active.any()):
            break
        if (deadlock is not None and stop_on_deadlock is not None
                and _deadlocked(deadlock, t, base.v, distance, active, stop_on_deadlock)):
            break
        cmd = fleet.step(t, base.pose, goals, active, seen=observe(base.pose), speed=base.v,
                         distance=distance)
        recorder.command(cmd.v, cmd.w, cmd.v_nav, cmd.any_boosted)
        base.step(cmd.v, cmd.w, dt)
        k += 1
    wall = time.perf_counter() - began
    trace = recorder.trace()
    return RunResult(scenario, use_supervisor, trace, wall, fleet.boosts, fleet.name,
                     fleet.strategy.added_obstacles)


def _deadlocked(detector: StuckDetector, t: float, speed: FloatArray, distance: FloatArray,
                active: BoolArray, hold: float) -> bool:
    """Every robot still under way has been stuck for ``hold`` seconds (sweeps stop here)."""
    stuck = detector.update(t, speed, distance)
    since = detector.slow_since[active]
    return bool(active.any() and stuck[active].all() and np.all(t - since >= hold))
