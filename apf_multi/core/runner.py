"""The stepping loop: :class:`Simulation` (the bases, who is under way, the recording, the
end) and :func:`run`, the headless runner that drives it with a :class:`FleetController`.

One step, for every robot at once:

1. the planner turns the field force at the current poses into a command and the strategy
   (the supervisor's rule, ...) changes it (:meth:`FleetController.step`);
2. the base limits the command (speeds, accelerations) and integrates the unicycle
   (:meth:`Simulation.step`), and the new sample is recorded.

The ROS simulator node drives the same :class:`Simulation` with the commands it receives,
and the planner nodes call the same :class:`FleetController`, so a lockstep ROS run and this
runner produce the same trajectories.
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
from apf_multi.core.supervisor import DeadlockWatch
from apf_multi.core.trace import Trace, TraceRecorder
from apf_multi.core.types import FloatArray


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


class Simulation:
    """One run's stepping loop over a scenario's robots (all at once).

    At construction and after every :meth:`step` the new sample is taken: recorded (up to
    ``steps`` steps), each robot's goal distance measured, robots within goal tolerance
    marked done (latched until :meth:`set_goal`), and the end checked: :attr:`end` names
    why the run is over (every robot arrived, the duration, a deadlock) or is None. The
    driver decides whether to stop there (:attr:`done`).

    ``stop_when_arrived`` False: arriving is not an end. ``stop_on_deadlock`` (s): also end
    once every robot under way has been stuck that long. ``record_nav``: the trace keeps the
    planners' ``v_nav`` (a headless run knows it; a simulator that only sees commands not).
    """

    def __init__(self, scenario: Scenario, *, steps: int | None = None,
                 stop_when_arrived: bool = True, stop_on_deadlock: float | None = None,
                 record_nav: bool = True) -> None:
        self.scenario = scenario
        self.dt = scenario.step
        self.steps = int(round(scenario.duration / self.dt)) if steps is None else steps
        self.goals = scenario.goals.copy()
        self.tol = scenario.control.goal_tolerance
        self.base = Base(scenario.starts, scenario.limits)
        self.active = np.ones(len(scenario.robots), dtype=bool)
        self.stop_when_arrived = stop_when_arrived
        self.deadlock = (DeadlockWatch(scenario.stuck, scenario.limits.v_max,
                                       scenario.supervisor.d_min, stop_on_deadlock)
                         if stop_on_deadlock else None)
        self.recorder = TraceRecorder(scenario.names, v_nav=record_nav)
        self.k = 0
        self.end: str | None = None
        self._deadlocked = False
        self.distance = goal_distances(self.base.pose, self.goals)
        self._sample()

    @property
    def t(self) -> float:
        """Time of the current sample (s)."""
        return self.k * self.dt

    @property
    def done(self) -> bool:
        return self.end is not None

    @property
    def recording(self) -> bool:
        """Is the current sample within the run's ``steps`` (and so recorded)?"""
        return self.k <= self.steps

    def set_goal(self, i: int, goal: tuple[float, float]) -> None:
        """A new goal for robot ``i``: it is under way again."""
        self.goals[i] = goal
        self.active[i] = True
        self.end = self._end(feed=False)

    def step(self, v: FloatArray, w: FloatArray, v_nav: FloatArray | None = None,
             boosted: bool = False) -> None:
        """Apply the commands answering the current sample for one step, take the next."""
        if self.k <= self.steps:  # recording
            self.recorder.command(v, w, v_nav, boosted)
        self.base.step(v, w, self.dt)
        self.k += 1
        self._sample()

    def _sample(self) -> None:
        base, k = self.base, self.k
        if k <= self.steps:  # recording
            self.recorder.add(k * self.dt, base.pose, base.v, base.w)
        self.distance = goal_distances(base.pose, self.goals)
        self.active &= self.distance > self.tol
        self.end = self._end()

    def _end(self, feed: bool = True) -> str | None:
        """Why the run is over at this sample (``feed``: a new sample for the deadlock
        watch; without one its last verdict stands)."""
        if self.stop_when_arrived and not self.active.any():
            return "every robot is at its goal"
        if self.k >= self.steps:
            return f"duration {self.steps * self.dt:g} s reached"
        if self.deadlock is not None:
            if feed:
                self._deadlocked = self.deadlock.update(self.t, self.base.v, self.distance,
                                                        self.active)
            if self._deadlocked:
                return f"deadlock: every robot under way stuck for {self.deadlock.hold:g} s"
        return None

    def trace(self) -> Trace:
        """The samples recorded so far."""
        return self.recorder.trace()


def run(scenario: Scenario, supervisor: bool | None = None, max_steps: int | None = None,
        stop_when_arrived: bool = True, stop_on_deadlock: float | None = None) -> RunResult:
    """Run a scenario to its end: all robots at their goals, or its duration.

    ``supervisor`` overrides the scenario's ``supervisor.enabled``. ``stop_on_deadlock``
    (seconds) also ends the run once every robot under way has been stuck that long.
    """
    use_supervisor = scenario.supervisor.enabled if supervisor is None else supervisor
    fleet = FleetController.for_scenario(scenario, use_supervisor)
    began = time.perf_counter()
    sim = Simulation(scenario, steps=max_steps, stop_when_arrived=stop_when_arrived,
                     stop_on_deadlock=stop_on_deadlock)
    while not sim.done:
        pose = sim.base.pose
        cmd = fleet.step(sim.t, pose, sim.goals, sim.active, seen=observe(pose),
                         speed=sim.base.v, distance=sim.distance)
        sim.step(cmd.v, cmd.w, cmd.v_nav, cmd.any_boosted)
    wall = time.perf_counter() - began
    return RunResult(scenario, use_supervisor, sim.trace(), wall, fleet.boosts, fleet.name,
                     fleet.strategy.added_obstacles)
