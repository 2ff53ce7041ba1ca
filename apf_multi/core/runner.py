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
from dataclasses import dataclass, field, replace

import numpy as np

from apf_multi.core.control import ControlGains, Limits, force_to_command, limit_command
from apf_multi.core.escape import Escape, make_escape
from apf_multi.core.fields import Gains, field_force
from apf_multi.core.frames import observed_yaw
from apf_multi.core.geometry import Obstacles
from apf_multi.core.kinematics import integrate_unicycle
from apf_multi.core.metrics import RunSummary, summarize
from apf_multi.core.scenario import Scenario
from apf_multi.core.supervisor import StuckDetector
from apf_multi.core.trace import Trace, TraceRecorder
from apf_multi.core.types import FloatArray


def plan(
    pose: FloatArray,
    goals: FloatArray,
    radii: FloatArray,
    obstacles: Obstacles,
    gains: Gains,
    control: ControlGains,
    limits: Limits,
    active: FloatArray,
    extra_force: np.ndarray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """APF command ``(v, w)`` for every robot; inactive robots (at their goal) get zero.

    ``extra_force`` (complex, one per robot) is added to the field force first.
    """
    force = field_force(pose[:, :2], goals, radii, obstacles, gains)
    if extra_force is not None:
        force = force + extra_force
    v, w = force_to_command(force, pose[:, 2], control, limits)
    return v * active, w * active


PLANNER_STRATEGIES = ("vmin_all", "vortex", "vortex_follow")
"""Strategies a ROS planner node runs itself, from the fleet's poses, with the same results
as this runner (each robot's command depends on the robots' poses and goals only). ``paper``
runs in the supervisor node; ``paper_safe``, ``random`` and ``virtual_obstacle`` need state
(obstacle knowledge at the master's relay, every robot's speed, shared virtual obstacles)
that the nodes do not have, and stay headless."""


def strategy_gains(gains: Gains, strategy: str, vortex: float) -> Gains:
    """The field gains a strategy plans with (``vortex`` adds its tangential field)."""
    return replace(gains, vortex=vortex) if strategy == "vortex" else gains


def fleet_step(escape: Escape, t: float, pose: FloatArray, speed: FloatArray,
               seen: FloatArray, goals: FloatArray, radii: FloatArray, gains: Gains,
               control: ControlGains, limits: Limits, active: FloatArray,
               distance: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, bool]:
    """One control step of every robot under ``escape``: ``(v_nav, v, w, boosted)``.

    ``pose``/``speed`` are the true state (the strategy's bookkeeping), ``seen`` the poses
    as planners receive them; ``v_nav`` is the field's command before the strategy's speed
    rules, ``v``/``w`` after them. A planner node calls this with its view of the fleet and
    keeps its own row.
    """
    escape.before_plan(t, pose, speed, distance)
    v, w = plan(seen, goals, radii, escape.obstacles, gains, control, limits, active,
                escape.extra_force(t, distance, gains.k_att))
    v_nav = v.copy()
    boosted = escape.command(v, w, seen, distance, active)
    return v_nav, v, w, boosted


def observe(pose: FloatArray) -> FloatArray:
    """Poses as planners receive them: headings round-tripped through a quaternion."""
    seen = pose.copy()
    seen[:, 2] = observed_yaw(pose[:, 2])
    return seen


def goal_distances(pose: FloatArray, goals: FloatArray) -> FloatArray:
    d = pose[:, :2] - goals
    return np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2)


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
    radii = scenario.radii
    limits = scenario.limits
    escape = make_escape(scenario, use_supervisor)
    gains = strategy_gains(scenario.gains, escape.strategy, scenario.supervisor.vortex)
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
        v_nav, v_cmd, w_cmd, boosted = fleet_step(
            escape, t, base.pose, base.v, observe(base.pose), goals, radii, gains,
            scenario.control, limits, active, distance)
        recorder.command(v_cmd, w_cmd, v_nav, boosted)
        base.step(v_cmd, w_cmd, dt)
        k += 1
    wall = time.perf_counter() - began
    trace = recorder.trace()
    return RunResult(scenario, use_supervisor, trace, wall, escape.boosts,
                     escape.strategy, escape.virtual)


def _deadlocked(detector: StuckDetector, t: float, speed: FloatArray, distance: FloatArray,
                active: np.ndarray, hold: float) -> bool:
    """Every robot still under way has been stuck for ``hold`` seconds (sweeps stop here)."""
    stuck = detector.update(t, speed, distance)
    since = detector.slow_since[active]
    return bool(active.any() and stuck[active].all() and np.all(t - since >= hold))
