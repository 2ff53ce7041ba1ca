"""Scale-free parameters: every gain, distance and time derived from the robot and the task.

A potential field has no natural size: the same gains that stop a 2 m robot 1.6 m from a
wall hold a 0.2 m robot 1.6 m short of every goal in a 10 m room. Here every parameter of
the field, the control, the stuck detector and every escape strategy is a dimensionless
constant times a quantity of the robot:

- ``r``: its radius;
- ``d_s = v_max^2 / (2 a_max)``: the distance it needs to stop from full speed;
- ``R_t = v_max / w_max``: its turning radius at full speed;
- ``d_r = min(d_s, R_t)``: its *reaction distance*, the shorter way out of a collision
  course (brake, or swerve);
- ``t_r = 2 r / v_max``: the time it takes to drive its own diameter;
- ``v_max / a_max``: the time it takes to stop.

and of the task (the paper's rule for ``rho0``: "less than ... the shortest length from the
destination to the obstacles"): the smallest clearance from a goal to an obstacle, and the
smallest gap between two robots parked at their goals, cap the influence distances, so no
goal lies inside a repulsion the defaults create.

The dimensionless constants are calibrated once, on the paper's robot (``r = 1 m``,
``v_max = 2 m/s``, ``a_max = 2 m/s^2``, ``w_max = 2 rad/s``): for it every default equals
the value written in ``config/case2.yaml`` (and the former fixed defaults of the strategy
knobs), which is what makes the paper's outcomes come out of the defaults.

Invariance (exact, and tested in ``test/core/test_scale.py``). Take any length factor
``s > 0`` and time factor ``tau > 0`` and map a scenario to another one by

============================================  ==================
lengths (positions, radii, obstacles,          x ``s``
``rho0``, tolerances, ``d_min``, strategy
distances)
times (``step``, ``duration``, windows,        x ``tau``
horizons)
speeds (``v_max``, ``v_min``)                  x ``s / tau``
accelerations (``a_max``)                      x ``s / tau^2``
angular rates (``w_max``, ``k_w``)             x ``1 / tau``
angular accelerations (``alpha_max``)          x ``1 / tau^2``
``eta`` (with ``k_att`` fixed at 1)            x ``s^4``
``k_v``                                        x ``1 / tau``
shares (vortex, ``speed_fraction``, ...)       unchanged
============================================  ==================

Then every step of the run (field, command, limits, integration, strategies, metrics)
commutes with the map, so the scaled run is the original one with positions x ``s`` at
times x ``tau``: the same outcomes, collisions and stuck intervals (times x ``tau``). And
:func:`default_parameters` is homogeneous: the defaults of the scaled robot are the scaled
defaults. So a scenario without gains keeps its outcome at every scale. Useful special
cases: ``tau = s`` ("lengths x s, times x s at equal speed": accelerations / s, angular
rates / s), ``tau = sqrt(s)`` (equal accelerations), ``tau = 1`` (speeds x s).

What is *not* invariant: real robots are not scaled copies of each other (a 0.2 m robot at
0.5 m/s turns and brakes differently from a 2 m robot at 2 m/s), so two real robots share
the defaults' *construction*, not their trajectories; and a fixed control rate (a step not
scaled with ``tau``) is coarser for a small fast robot (:func:`default_step` shrinks it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from apf_multi.core.control import ControlGains
from apf_multi.core.fields import Gains
from apf_multi.core.supervisor import StuckParams

# ---------------------------------------------------------------------------------------
# the dimensionless constants (calibrated on the paper's robot, see the module docstring)

INFLUENCE_REACH = 2.0
"""rho0_obstacle = r + INFLUENCE_REACH * d_r: the field sees a wall twice the reaction
distance beyond the robot's disc (3 m for the paper's robot)."""
ROBOT_REACH = 2.0
"""rho0_robot = ROBOT_REACH * rho0_obstacle: both robots of a pair move toward each other."""
ETA_OBSTACLE_SHARE = 100.0 / 27.0
"""eta_obstacle = share * k_att * rho0_obstacle^4 (300 for the paper's robot)."""
ETA_ROBOT_SHARE = 125.0 / 162.0
"""eta_robot = share * k_att * rho0_robot^4 (1000 for the paper's robot)."""
APPROACH_DECELERATION = 0.5
"""k_v k_att = APPROACH_DECELERATION * a_max / v_max: near its goal the robot's speed is
proportional to its distance, at a rate that asks half its braking acceleration."""
HEADING_GAIN = 1.0
"""k_w = HEADING_GAIN * w_max (per radian of heading error)."""
TOLERANCE_SHARE = 0.5
"""goal_tolerance = TOLERANCE_SHARE * r."""
MIN_SPEED_SHARE = 0.4
"""v_min of the paper's rule = MIN_SPEED_SHARE * v_max (0.8 m/s in case 2)."""
INFLUENCE_FLOOR = 0.5
"""A goal closer to an obstacle than this share of r does not shrink rho0_obstacle further
(the field would stop seeing walls); the scenario then warns about that goal."""
ROBOT_INFLUENCE_FLOOR = 1.0
"""The same floor, in radii, for rho0_robot and the gaps between goals."""


@dataclass(frozen=True)
class RobotScale:
    """The characteristic lengths and times of one robot (or a fleet's reference robot)."""

    radius: float
    v_max: float
    a_max: float
    w_max: float

    def __post_init__(self) -> None:
        for name in ("radius", "v_max", "a_max", "w_max"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")

    @property
    def stopping_distance(self) -> float:
        """``v_max^2 / (2 a_max)``: braking distance from full speed."""
        return self.v_max * self.v_max / (2.0 * self.a_max)

    @property
    def turning_radius(self) -> float:
        """``v_max / w_max``."""
        return self.v_max / self.w_max

    @property
    def reaction_distance(self) -> float:
        """The shorter of braking and swerving: ``min(d_s, R_t)``."""
        return min(self.stopping_distance, self.turning_radius)

    @property
    def diameter_time(self) -> float:
        """``2 r / v_max``: seconds to drive one diameter at full speed."""
        return 2.0 * self.radius / self.v_max

    @property
    def stopping_time(self) -> float:
        """``v_max / a_max``."""
        return self.v_max / self.a_max

    @property
    def influence(self) -> float:
        """rho0_obstacle before any task cap: ``r + 2 d_r``."""
        return self.radius + INFLUENCE_REACH * self.reaction_distance


@dataclass(frozen=True)
class StrategyScale:
    """Distances and times of the escape strategies (the ``supervisor:`` knobs), in the
    robot's units. Field names are the scenario's ``supervisor`` keys."""

    v_min: float  # the paper's non-minimum speed, m/s
    d_min: float  # the paper's end distance, m
    safety_distance: float  # paper_safe: clearance a boost keeps, m
    horizon: float  # paper_safe: look-ahead, s
    perturbation_time: float  # random: kick duration, s
    virtual_radius: float  # virtual_obstacle: radius of a dropped obstacle, m
    follow_window: float  # vortex_follow: s without progress before following
    follow_progress: float  # vortex_follow: m of goal distance that counts as progress
    follow_leave: float  # vortex_follow: m closer than where following began
    follow_distance: float  # vortex_follow: m, first leg of boundary following
    governor_margin: float  # braking governor: clearance kept in reserve, m

    def supervisor_fields(self) -> dict[str, float]:
        """The knobs as ``supervisor:`` keys."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True)
class DefaultParameters:
    """Everything :func:`default_parameters` derives for one robot (or fleet) and task."""

    scale: RobotScale
    gains: Gains
    control: ControlGains
    strategy: StrategyScale
    stuck: StuckParams
    step: float  # s, a control period fine enough for the robot (:func:`default_step`)
    notes: tuple[str, ...] = field(default=())  # which task caps applied, in words


def default_step(scale: RobotScale, nominal: float = 0.05) -> float:
    """The control period: ``nominal`` (20 Hz, the usual ROS controller rate) or shorter, so
    a robot never drives more than a tenth of its radius in one step."""
    return min(nominal, 0.1 * scale.radius / scale.v_max)


def default_parameters(radius: float, v_max: float, a_max: float, w_max: float | None = None,
                       alpha_max: float | None = None, *, goal_clearance: float | None = None,
                       goal_gap: float | None = None) -> DefaultParameters:
    """Gains, control gains, strategy knobs and stuck settings for a robot of this size and
    speed (PLAN.md contract 4).

    ``w_max`` defaults to ``v_max / r`` (a turning radius of one radius). ``alpha_max`` is
    accepted for symmetry with a robot's limits and does not enter the defaults (it limits
    the base, not the field). ``goal_clearance`` (smallest clearance from a robot's disc at
    its goal to an obstacle's surface) and ``goal_gap`` (smallest gap between two robots'
    discs at their goals) are the task: they cap ``rho0_obstacle`` and ``rho0_robot`` so no
    goal lies inside a repulsion (the paper's rule for ``rho0``), down to a floor of half a
    radius and one radius.
    """
    del alpha_max  # the base's limit, not the field's
    w = v_max / radius if w_max is None else w_max
    scale = RobotScale(float(radius), float(v_max), float(a_max), float(w))
    return _derive(scale, scale.radius, goal_clearance, goal_gap)


def fleet_parameters(radii: Sequence[float] | np.ndarray, v_max: Sequence[float] | np.ndarray,
                     a_max: Sequence[float] | np.ndarray, w_max: Sequence[float] | np.ndarray,
                     *, goal_clearance: float | None = None, goal_gap: float | None = None
                     ) -> DefaultParameters:
    """:func:`default_parameters` for a fleet whose robots differ (field and control gains
    are shared by the fleet): influence distances cover the robot that needs the most room,
    the approach rate suits the robot that brakes the hardest to stop, the goal tolerance
    and the strategies' distances the smallest robot, their times the slowest."""
    r = np.asarray(radii, dtype=float)
    v = np.asarray(v_max, dtype=float)
    a = np.asarray(a_max, dtype=float)
    w = np.asarray(w_max, dtype=float)
    if not (len(r) and len(r) == len(v) == len(a) == len(w)):
        raise ValueError("radii, v_max, a_max and w_max need one entry per robot")
    each = [RobotScale(float(ri), float(vi), float(ai), float(wi))
            for ri, vi, ai, wi in zip(r, v, a, w, strict=True)]
    widest = max(each, key=lambda e: e.influence)
    if len(each) == 1:
        return _derive(widest, widest.radius, goal_clearance, goal_gap)
    # reference robot: the widest influence; the rest is combined per quantity below
    base = _derive(widest, float(r.min()), goal_clearance, goal_gap)
    rate = min(APPROACH_DECELERATION * e.a_max / e.v_max for e in each)
    k_w = min(HEADING_GAIN * e.w_max for e in each)
    smallest = min(each, key=lambda e: e.radius)
    slowest_time = max(e.diameter_time for e in each)
    stop_time = max(e.stopping_time for e in each)
    strategy = _strategy(smallest.radius, min(e.v_max for e in each), slowest_time,
                         stop_time)
    stuck = _stuck(max(slowest_time, smallest.diameter_time), min(e.w_max for e in each))
    control = ControlGains(k_v=rate / base.gains.k_att, k_w=k_w,
                           goal_tolerance=TOLERANCE_SHARE * smallest.radius)
    step = min(default_step(e) for e in each)
    return DefaultParameters(widest, base.gains, control, strategy, stuck, step, base.notes)


def _derive(scale: RobotScale, small_radius: float, goal_clearance: float | None,
            goal_gap: float | None) -> DefaultParameters:
    notes: list[str] = []
    rho0_obstacle = scale.influence
    rho0_robot = ROBOT_REACH * scale.influence
    if goal_clearance is not None and goal_clearance < rho0_obstacle:
        capped = max(goal_clearance, INFLUENCE_FLOOR * small_radius)
        if capped < rho0_obstacle:
            notes.append(f"rho0_obstacle {rho0_obstacle:.3g} -> {capped:.3g} m: a goal is "
                         f"{goal_clearance:.3g} m from an obstacle")
            rho0_obstacle = capped
    if goal_gap is not None and goal_gap < rho0_robot:
        capped = max(goal_gap, ROBOT_INFLUENCE_FLOOR * small_radius)
        if capped < rho0_robot:
            notes.append(f"rho0_robot {rho0_robot:.3g} -> {capped:.3g} m: two goals leave a "
                         f"{goal_gap:.3g} m gap")
            rho0_robot = capped
    k_att = 1.0
    gains = Gains(k_att=k_att,
                  eta_obstacle=ETA_OBSTACLE_SHARE * k_att * rho0_obstacle ** 4,
                  rho0_obstacle=rho0_obstacle,
                  eta_robot=ETA_ROBOT_SHARE * k_att * rho0_robot ** 4,
                  rho0_robot=rho0_robot)
    control = ControlGains(k_v=APPROACH_DECELERATION * scale.a_max / scale.v_max / k_att,
                           k_w=HEADING_GAIN * scale.w_max,
                           goal_tolerance=TOLERANCE_SHARE * small_radius)
    strategy = _strategy(small_radius, scale.v_max, scale.diameter_time, scale.stopping_time)
    stuck = _stuck(scale.diameter_time, scale.w_max)
    return DefaultParameters(scale, gains, control, strategy, stuck, default_step(scale),
                             tuple(notes))


def _strategy(radius: float, v_max: float, diameter_time: float, stopping_time: float
              ) -> StrategyScale:
    return StrategyScale(
        v_min=MIN_SPEED_SHARE * v_max,
        d_min=radius,
        safety_distance=0.5 * radius,
        horizon=stopping_time,
        perturbation_time=2.0 * diameter_time,
        virtual_radius=0.5 * radius,
        follow_window=3.0 * diameter_time,
        follow_progress=0.25 * radius,
        follow_leave=0.5 * radius,
        follow_distance=20.0 * radius,
        governor_margin=0.1 * radius,
    )


def _stuck(diameter_time: float, w_max: float) -> StuckParams:
    """Stuck: slower than 5 % of v_max for longer than it takes to drive five diameters or
    to turn a full circle in place (a robot turning in place is not stuck)."""
    return StuckParams(speed_fraction=0.05, window=max(5.0 * diameter_time, 2.0 * math.pi / w_max))


def default_duration(travel_time: float, scale: RobotScale) -> float:
    """Run length when a scenario gives none: five times the longest straight-line travel
    time (``|goal - start| / v_max``) plus the time to drive 100 diameters, in whole
    seconds."""
    return float(math.ceil(5.0 * travel_time + 100.0 * scale.diameter_time))


# ---------------------------------------------------------------------------------------
# the similarity map of the module docstring, on scenario data


_LENGTH_KEYS = {"radius", "rho0_obstacle", "rho0_robot", "goal_tolerance", "d_min",
                "safety_distance", "virtual_radius", "follow_progress", "follow_leave",
                "governor_margin", "follow_distance"}
_TIME_KEYS = {"step", "duration", "window", "horizon", "perturbation_time", "follow_window"}
_SPEED_KEYS = {"v_max", "v_min"}
_RATE_KEYS = {"w_max", "k_w", "k_v"}


def scale_scenario_data(data: dict[str, Any], length: float, time: float | None = None
                        ) -> dict[str, Any]:
    """Scenario data (as :func:`apf_multi.core.scenario.parse_scenario` takes it) mapped by
    the similarity of the module docstring: lengths x ``length``, times x ``time`` (default
    ``length``: equal speeds). Keys it does not know are copied as they are."""
    s = float(length)
    tau = s if time is None else float(time)
    if not (s > 0 and tau > 0 and math.isfinite(s) and math.isfinite(tau)):
        raise ValueError(f"scale factors must be positive, got {length!r}, {time!r}")

    def value(key: str, x: object) -> object:
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            return x
        if key in _LENGTH_KEYS:
            return x * s
        if key in _TIME_KEYS:
            return x * tau
        if key in _SPEED_KEYS:
            return x * s / tau
        if key in _RATE_KEYS:
            return x / tau
        if key == "a_max":
            return x * s / tau ** 2
        if key == "alpha_max":
            return x / tau ** 2
        if key in ("eta_obstacle", "eta_robot"):
            return x * s ** 4
        return x

    def section(body: Any) -> Any:
        return {k: value(k, v) for k, v in body.items()} if isinstance(body, dict) else body

    def point(p: list[float]) -> list[float]:
        return [p[0] * s, p[1] * s, *p[2:]]  # a heading (start's third entry) is an angle

    out = dict(data)
    for key in ("step", "duration"):
        if key in out:
            out[key] = value(key, out[key])
    for key in ("gains", "control", "defaults", "supervisor", "stuck"):
        if key in out:
            out[key] = section(out[key])
    out["robots"] = [{**section(r), "start": point(r["start"]), "goal": point(r["goal"])}
                     for r in data.get("robots", [])]
    obstacles = []
    for ob in data.get("obstacles", []) or []:
        (kind, body), = ob.items()
        if kind == "circle":
            body = {"center": point(body["center"]), "radius": body["radius"] * s}
        elif kind == "box":
            body = {**body, "center": point(body["center"]), "size": point(body["size"])}
        elif kind == "wall":
            body = {**body, "from": point(body["from"]), "to": point(body["to"]),
                    "thickness": body.get("thickness", 1.0) * s}
        else:
            body = [point(v) for v in body]
        obstacles.append({kind: body})
    if "obstacles" in data:
        out["obstacles"] = obstacles
    return out
