"""Scenario families: seeded generators of scenarios in the format of ``config/case2.yaml``.

``generate(family, n=None, seed=0, strategy=None, **params)`` returns plain data (dicts,
lists, floats and ints, ready for ``yaml.safe_dump``) that
:func:`apf_multi.core.scenario.parse_scenario` accepts. Each family draws its geometry from
``numpy.random.default_rng`` seeded by ``(family, seed)``: one seed always gives the same
scenario. ``params`` override the defaults in ``COMMON`` and ``DEFAULTS``
(``generate("corridor", seed=3, width=(5.0, 5.0))``): a ``(lo, hi)`` pair is drawn
uniformly, a number is used as is.

Scale and shape, not one size: the robot radius of a scenario is drawn log-uniformly from
0.2 to 2 m with a matching speed (``v_max = 2 m/s x sqrt(r / 1 m)``, +-20 %), acceleration
(0.7-1.5 ``v_max`` per second) and turn rate; sizes the robot must fit through are in radii,
lengths a robot cannot choose (walls, cups) in metres. Generated files carry **no gains, step
or duration**: the scale-free defaults of :mod:`apf_multi.core.scale` apply, as for any
hand-written file, so a family tests the defaults, not gains tuned to it.

Robot 0 (``robot1``) is always the master, the robot the paper's algorithm boosts.

- ``corridor``: a head-on swap in a straight corridor 4.5-9 radii wide (two robots side by
  side need 4) and 10-60 m long.
- ``antipodal``: ``n`` robots on a circle (6-14 radii, jittered) swap to the opposite points
  around a central pillar.
- ``door``: a wall 10-40 m long with a door 3-5 radii wide; ``n`` robots start on one side
  on an arc, goals above the opening, and reach the door together. The door is narrower
  than twice the default influence distance, so it stops even a lone robot under the
  plain field (Koren and Borenstein's closely spaced obstacles) besides the robots'
  mutual blocking of the paper's case 2.
- ``long_door``: the same with a wall 60-150 m long and the door off-centre (up to 40 % of
  the half length), robots starting far out on both sides.
- ``utrap``: a U-shaped cup 2-6 m deep open toward robot 0, its goal behind the bottom.
- ``deep_utrap``: the same, 6-15 m deep.
- ``clutter``: random circles and boxes in a square field 30-50 radii wide, ``n`` random
  start/goal pairs.
- ``room``: small robots (0.15-0.35 m, 0.3-0.7 m/s) in a furnished room 6-12 m wide, goals
  0.5-2 radii from the walls (the default influence distances shrink to fit them).
- ``crossing``: two streams of robots crossing at right angles (``n`` split between them).
- ``hetero``: a mixed fleet: each robot its own radius (0.2-2 m), speed, acceleration (weak
  brakes included: 0.3-1.5 ``v_max`` per second) in a cluttered field.
- ``case1``, ``case2``: the paper's two cases (``config/case1.yaml``, ``case2.yaml``, their
  gains as written); seed 0 is the file itself, other seeds move each start by up to 2 m
  and turn it by up to 0.2 rad.

Everything is sized so that failures are the APF's, not the generator's: goals keep one
default influence distance (``r + 2 d_r``, :class:`apf_multi.core.scale.RobotScale`) plus a
radius from obstacles (but in ``corridor`` and ``room``, where the defaults shrink to the
goal's clearance) and twice that apart, starts do not overlap anything.
"""

from __future__ import annotations

import math
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from apf_multi.core.scale import RobotScale
from apf_multi.errors import UsageError

Layout = tuple[list[dict[str, Any]], list[dict[str, Any]]]
"""What a family's maker returns: the robots and the obstacles, as scenario data."""

FAMILIES = ("corridor", "antipodal", "door", "long_door", "utrap", "deep_utrap", "clutter",
            "room", "crossing", "hetero", "case1", "case2")

UNGOVERNED = "-ungoverned"
"""A strategy label ``NAME-ungoverned`` is strategy ``NAME`` with ``governor: false``
(``paper-ungoverned`` is the paper's algorithm exactly as the paper states it)."""


class FamilyError(UsageError, ValueError):
    """An unknown family, a bad robot count or a bad family parameter."""


COMMON: dict[str, Any] = {
    "radius": (0.2, 2.0),  # m, log-uniform, one radius per scenario
    "speed": (0.8, 1.2),  # v_max = speed * 2 m/s * sqrt(r / 1 m)
    "braking": (0.7, 1.5),  # a_max = braking * v_max per second
    "w_max": (1.5, 3.0),  # rad/s (alpha_max = 2 w_max per second)
}

DEFAULTS: dict[str, dict[str, Any]] = {
    "corridor": {"n": 2, "length": (10.0, 60.0), "width": (4.5, 9.0), "offset": 0.2},
    "antipodal": {"n": 6, "circle": (6.0, 14.0), "angle_jitter": 0.08, "radial_jitter": 0.4,
                  "heading_noise": 0.05, "pillar": (0.25, 0.45)},
    "door": {"n": 2, "wall_length": (10.0, 40.0), "door": (3.0, 5.0), "door_offset": 0.0,
             "distance": (10.0, 16.0), "spread": (0.3, 0.9), "stagger": 0.05,
             "goal_depth": (6.0, 12.0), "goal_spread": (0.3, 1.0), "wall": 0.4},
    "long_door": {"n": 2, "wall_length": (60.0, 150.0), "door": (3.0, 5.0),
                  "door_offset": (-0.4, 0.4), "distance": (10.0, 16.0), "spread": (0.3, 0.9),
                  "stagger": 0.05, "goal_depth": (6.0, 12.0), "goal_spread": (0.3, 1.0),
                  "wall": 0.4},
    "utrap": {"n": 1, "inner_width": (3.5, 8.0), "depth": (2.0, 6.0), "wall": (0.3, 0.6),
              "approach": (6.0, 12.0), "beyond": (2.0, 6.0), "offset": (-1.2, 1.2)},
    "deep_utrap": {"n": 1, "inner_width": (3.5, 8.0), "depth": (6.0, 15.0),
                   "wall": (0.3, 0.6), "approach": (6.0, 12.0), "beyond": (2.0, 6.0),
                   "offset": (-1.2, 1.2)},
    "clutter": {"n": 4, "size": (30.0, 50.0), "obstacles": (6, 12),
                "obstacle_size": (0.8, 3.0), "box_share": 0.4, "min_travel": (8.0, 8.0)},
    "room": {"n": 4, "radius": (0.15, 0.35), "room": (6.0, 12.0), "aspect": (0.6, 1.0),
             "furniture": (2, 5), "furniture_size": (0.4, 2.0), "goal_clearance": (0.5, 2.0),
             "speed_room": (0.3, 0.7)},
    "crossing": {"n": 6, "approach": (8.0, 15.0), "lane": (1.0, 1.6), "stagger": (0.0, 3.0),
                 "pillar": (0.0, 1.5)},
    "hetero": {"n": 5, "size": (25.0, 40.0), "obstacles": (3, 7), "obstacle_size": (0.8, 2.5),
               "box_share": 0.4, "weak_braking": (0.3, 1.5)},
    "case1": {"n": 2, "jitter": 2.0, "turn": 0.2},
    "case2": {"n": 2, "jitter": 2.0, "turn": 0.2},
}

_MIN_N = {"corridor": 2, "antipodal": 2, "crossing": 2}
_FIXED_N = {"case1": 2, "case2": 2}
MAX_N = 64


def _draw(rng: np.random.Generator, value: Any) -> float:
    """A number, or a uniform draw from a ``(lo, hi)`` range (one draw either way)."""
    x = float(rng.uniform(0.0, 1.0))  # same stream position whether fixed or drawn
    if isinstance(value, (tuple, list)):
        lo, hi = float(value[0]), float(value[1])
        return lo + (hi - lo) * x
    return float(value)


def _draw_log(rng: np.random.Generator, value: Any) -> float:
    """A log-uniform draw from a ``(lo, hi)`` range (sizes: as many small as large)."""
    x = float(rng.uniform(0.0, 1.0))
    if isinstance(value, (tuple, list)):
        lo, hi = math.log(float(value[0])), math.log(float(value[1]))
        return math.exp(lo + (hi - lo) * x)
    return float(value)


def _count(rng: np.random.Generator, value: Any) -> int:
    span = value if isinstance(value, (tuple, list)) else (value, value)
    return int(rng.integers(int(span[0]), int(span[1]) + 1))


def _r(x: float) -> float:
    """Rounded to the millimetre, as a plain float: tidy YAML that re-parses identically."""
    return round(float(x), 3)


def _rng(family: str, seed: int) -> np.random.Generator:
    return np.random.default_rng([zlib.crc32(family.encode()), int(seed)])


def _box(cx: float, cy: float, lx: float, ly: float, yaw: float = 0.0) -> dict[str, Any]:
    box: dict[str, Any] = {"center": [_r(cx), _r(cy)], "size": [_r(lx), _r(ly)]}
    if yaw:
        box["yaw"] = _r(yaw)
    return {"box": box}


def _circle(cx: float, cy: float, radius: float) -> dict[str, Any]:
    return {"circle": {"center": [_r(cx), _r(cy)], "radius": _r(radius)}}


def _robot(i: int, start: tuple[float, float], theta: float, goal: tuple[float, float]
           ) -> dict[str, Any]:
    theta = math.remainder(theta, 2.0 * math.pi)
    robot: dict[str, Any] = {"name": f"robot{i + 1}",
                             "start": [_r(start[0]), _r(start[1]), _r(theta)],
                             "goal": [_r(goal[0]), _r(goal[1])]}
    if i == 0:
        robot["master"] = True
    return robot


def _heading(start: tuple[float, float], goal: tuple[float, float]) -> float:
    return math.atan2(goal[1] - start[1], goal[0] - start[0])


class Robot:
    """One drawn robot: its limits (as scenario keys) and its default influence distance."""

    def __init__(self, rng: np.random.Generator, p: dict[str, Any], radius: Any = None,
                 braking: Any = None, speed_room: Any = None) -> None:
        self.radius = _draw_log(rng, p["radius"] if radius is None else radius)
        if speed_room is not None:  # a small robot of its own speed range
            self.v_max = _draw(rng, speed_room)
            _draw(rng, p["speed"])
        else:
            self.v_max = _draw(rng, p["speed"]) * 2.0 * math.sqrt(self.radius)
        self.a_max = _draw(rng, p["braking"] if braking is None else braking) * self.v_max
        self.w_max = _draw(rng, p["w_max"])
        self.influence = RobotScale(self.radius, self.v_max, self.a_max, self.w_max).influence

    def limits(self) -> dict[str, float]:
        return {"radius": _r(self.radius), "v_max": _r(self.v_max), "a_max": _r(self.a_max),
                "w_max": _r(self.w_max), "alpha_max": _r(2.0 * self.w_max)}

    @property
    def goal_gap(self) -> float:
        """Centre distance two goals keep: both discs, twice the robot influence, a radius."""
        return 2.0 * self.radius + 2.0 * self.influence + self.radius

    @property
    def goal_clearance(self) -> float:
        """Clearance a goal keeps from obstacles: the influence distance and a radius."""
        return self.influence + self.radius


# ---------------------------------------------------------------------------------------
# the families: each returns (robots, obstacles) for the drawn robot ``b``


def _corridor(rng: np.random.Generator, n: int, b: Robot, p: dict[str, Any]) -> Layout:
    r = b.radius
    width = r * _draw(rng, p["width"])
    slots = (n + 1) // 2  # robots queued at each end
    spacing = b.goal_gap
    length = max(_draw(rng, p["length"]), 2.0 * (3.0 * r) + (2 * slots - 1) * spacing + 4 * r)
    wall = max(0.2, 0.5 * r)
    half = width / 2.0
    obstacles = [_box(length / 2.0, half + wall / 2.0, length + 8.0 * r, wall),
                 _box(length / 2.0, -half - wall / 2.0, length + 8.0 * r, wall)]
    lateral = min(float(p["offset"]) * r, max(half - r - 0.05 * r, 0.0))
    robots = []
    for i in range(n):
        slot = i // 2
        near, far = 3.0 * r + slot * spacing, length - 3.0 * r - slot * spacing
        x0, x1 = (near, far) if i % 2 == 0 else (far, near)
        y0, y1 = (float(v) for v in rng.uniform(-lateral, lateral, 2))
        theta = _heading((x0, y0), (x1, y1)) + float(rng.normal(0.0, 0.05))
        robots.append(_robot(i, (x0, y0), theta, (x1, y1)))
    return robots, obstacles


def _antipodal(rng: np.random.Generator, n: int, b: Robot, p: dict[str, Any]) -> Layout:
    r = b.radius
    circle = r * _draw(rng, p["circle"])
    share = _draw(rng, p["pillar"])
    jitter = float(p["radial_jitter"]) * r
    circle = max(circle, n * b.goal_gap / (2.0 * math.pi))
    pillar = share * circle
    if pillar > 0:
        circle = max(circle, pillar + r + b.goal_clearance + jitter)
    phase = float(rng.uniform(0.0, 2.0 * math.pi))
    angles = phase + 2.0 * math.pi * np.arange(n) / n
    angles = angles + rng.uniform(-1.0, 1.0, n) * float(p["angle_jitter"]) * 2.0 * math.pi / n
    robots = []
    for i, a in enumerate(angles):
        rs, rg = circle + rng.uniform(-1.0, 1.0, 2) * jitter
        start = (rs * math.cos(a), rs * math.sin(a))
        goal = (-rg * math.cos(a), -rg * math.sin(a))
        theta = _heading(start, goal) + float(rng.normal(0.0, 1.0)) * float(p["heading_noise"])
        robots.append(_robot(i, start, theta, goal))
    centre = rng.uniform(-0.3, 0.3, 2) * r
    return robots, ([_circle(centre[0], centre[1], pillar)] if pillar > 0 else [])


def _door(rng: np.random.Generator, n: int, b: Robot, p: dict[str, Any]) -> Layout:
    r = b.radius
    length = _draw(rng, p["wall_length"])
    door = r * _draw(rng, p["door"])
    wall = float(p["wall"])
    half = length / 2.0
    centre = _draw(rng, p["door_offset"]) * max(half - door, 0.0)
    left, right = -half, half
    obstacles = []
    if centre - door / 2.0 > left:
        seg = centre - door / 2.0 - left
        obstacles.append(_box(left + seg / 2.0, 0.0, seg, wall))
    if right > centre + door / 2.0:
        seg = right - centre - door / 2.0
        obstacles.append(_box(right - seg / 2.0, 0.0, seg, wall))
    base = r * _draw(rng, p["distance"])
    reach = min(half, 2.0 * base)  # how far out along the wall the robots start
    spread = reach * _draw(rng, p["spread"])
    goal_spread = max(door / 2.0 - r, 0.0) * _draw(rng, p["goal_spread"])
    depth = max(r * _draw(rng, p["goal_depth"]), wall / 2.0 + b.goal_clearance)
    xs = np.linspace(-1.0, 1.0, n) if n > 1 else np.zeros(1)
    robots = []
    for i, k in enumerate(rng.permutation(n)):
        # starts far out on both sides of the door (all reach it at about the same time):
        # the straight line to the goal meets the wall beside the door, and the robot
        # slides along the wall into the door, as in case 2
        x = centre + float(xs[k]) * spread
        d = base * (1.0 + float(rng.uniform(-1.0, 1.0)) * float(p["stagger"]))
        y = -max(math.sqrt(max(d * d - (x - centre) ** 2, 0.0)), 0.5 * d,
                 wall / 2.0 + 2.0 * r)
        goal = (centre + float(xs[k]) * goal_spread, depth + i * b.goal_gap)
        theta = _heading((x, y), goal) + float(rng.normal(0.0, 0.1))
        robots.append(_robot(i, (x, y), theta, goal))
    return robots, obstacles


def _utrap(rng: np.random.Generator, n: int, b: Robot, p: dict[str, Any]) -> Layout:
    r = b.radius
    inner = r * _draw(rng, p["inner_width"])
    depth = max(_draw(rng, p["depth"]), 2.0 * r)
    wall = r * _draw(rng, p["wall"])
    outer = inner + 2.0 * wall
    # the cup opens toward -x; the outside of its bottom is at x = wall
    obstacles = [
        _box(wall / 2.0, 0.0, wall, outer),
        _box(-depth / 2.0, inner / 2.0 + wall / 2.0, depth, wall),
        _box(-depth / 2.0, -inner / 2.0 - wall / 2.0, depth, wall),
    ]
    approach = r * _draw(rng, p["approach"])
    beyond = max(r * _draw(rng, p["beyond"]), b.goal_clearance)
    offset = _draw(rng, p["offset"]) * outer / 2.0
    y0, y1 = offset + rng.uniform(-0.3, 0.3, 2) * r
    start, goal = (-depth - approach, float(y0)), (wall + beyond, float(y1))
    robots = [_robot(0, start, _heading(start, goal) + float(rng.normal(0.0, 0.1)), goal)]
    # other robots in lanes clear of the cup's influence and of robot 0's goal
    edge = max(outer / 2.0 + b.goal_clearance, abs(offset) + b.goal_gap)
    for i in range(1, n):
        side = 1.0 if i % 2 else -1.0
        y = side * (edge + b.goal_gap * ((i - 1) // 2))
        s = (start[0] + float(rng.uniform(-2.0, 2.0)) * r, y)
        g = (goal[0] + float(rng.uniform(-2.0, 2.0)) * r, y)
        robots.append(_robot(i, s, _heading(s, g), g))
    return robots, obstacles


def _scatter(rng: np.random.Generator, size: float, count: int, sizes: Any, box_share: float,
             gap: float) -> tuple[list[tuple[float, float, float]], list[dict[str, Any]]]:
    """Non-overlapping circles and boxes in a ``size`` square: (bounding circles, specs)."""
    shapes: list[tuple[float, float, float]] = []
    obstacles = []
    for _ in range(100 * max(count, 1)):
        if len(shapes) == count:
            break
        s = _draw(rng, sizes)
        x, y = (float(v) for v in rng.uniform(-size / 2.0, size / 2.0, 2))
        is_box = bool(rng.uniform() < box_share)
        lx, ly = s * float(rng.uniform(0.8, 2.0)), s * float(rng.uniform(0.5, 1.0))
        yaw = float(rng.uniform(-math.pi / 2.0, math.pi / 2.0))
        bound = math.hypot(lx, ly) / 2.0 if is_box else s / 2.0
        if any(math.hypot(x - a, y - c) < bound + d + gap for a, c, d in shapes):
            continue
        shapes.append((x, y, bound))
        obstacles.append(_box(x, y, lx, ly, yaw) if is_box else _circle(x, y, s / 2.0))
    return shapes, obstacles


def _pairs(rng: np.random.Generator, family: str, half: float, robots: list[Robot],
           shapes: list[tuple[float, float, float]], min_travel: float
           ) -> list[dict[str, Any]]:
    """Random start/goal pairs in a ``2 half`` square: starts clear of obstacles and other
    starts, goals a goal clearance from obstacles and a goal gap from other goals."""
    starts: list[np.ndarray] = []
    goals: list[np.ndarray] = []
    n = len(robots)
    for _ in range(500 * n):
        if len(starts) == n:
            break
        b = robots[len(starts)]
        s_xy, g_xy = rng.uniform(-half, half, 2), rng.uniform(-half, half, 2)

        def free(point: np.ndarray, taken: list[np.ndarray], clearance: float,
                 gap: float, b: Robot = b) -> bool:
            if any(math.hypot(point[0] - a, point[1] - c) < d + b.radius + clearance
                   for a, c, d in shapes):
                return False
            return all(math.hypot(*(point - q)) >= gap for q in taken)

        widest = max(robots[: len(starts) + 1], key=lambda x: x.goal_gap)
        if (math.hypot(*(g_xy - s_xy)) >= min_travel
                and free(s_xy, starts, 0.5 * b.radius,
                         2.0 * max(x.radius for x in robots) + b.radius)
                and free(g_xy, goals, b.goal_clearance, widest.goal_gap)):
            starts.append(s_xy)
            goals.append(g_xy)
    if len(starts) < n:
        raise FamilyError(f"{family}: cannot place {n} robots; lower n or raise size")
    return [_robot(i, (float(s[0]), float(s[1])),
                   _heading(tuple(s), tuple(g)) + float(rng.normal(0.0, 0.3)),
                   (float(g[0]), float(g[1])))
            for i, (s, g) in enumerate(zip(starts, goals, strict=True))]


def _clutter(rng: np.random.Generator, n: int, b: Robot, p: dict[str, Any]) -> Layout:
    r = b.radius
    size = r * _draw(rng, p["size"])
    sizes = (r * float(p["obstacle_size"][0]), r * float(p["obstacle_size"][1]))
    shapes, obstacles = _scatter(rng, size, _count(rng, p["obstacles"]), sizes,
                                 float(p["box_share"]), 0.6 * r)
    travel = r * _draw(rng, p["min_travel"])
    return _pairs(rng, "clutter", size / 2.0 + 2.0 * r, [b] * n, shapes, travel), obstacles


def _hetero(rng: np.random.Generator, n: int, b: Robot, p: dict[str, Any]) -> Layout:
    fleet = [b] + [Robot(rng, p, braking=p["weak_braking"]) for _ in range(n - 1)]
    big = max(x.radius for x in fleet)
    size = big * _draw(rng, p["size"]) * max(1.0, math.sqrt(n / 5.0))
    sizes = (big * float(p["obstacle_size"][0]), big * float(p["obstacle_size"][1]))
    shapes, obstacles = _scatter(rng, size, _count(rng, p["obstacles"]), sizes,
                                 float(p["box_share"]), 0.6 * big)
    robots = _pairs(rng, "hetero", size / 2.0 + 2.0 * big, fleet, shapes, 8.0 * big)
    for robot, x in zip(robots, fleet, strict=True):
        robot.update(x.limits())
    return robots, obstacles


def _room(rng: np.random.Generator, n: int, b: Robot, p: dict[str, Any]) -> Layout:
    r = b.radius
    w = _draw(rng, p["room"])
    h = w * _draw(rng, p["aspect"])
    t = 0.1  # wall thickness, m
    obstacles = [_box(w / 2.0, -t / 2.0, w + 2 * t, t), _box(w / 2.0, h + t / 2.0, w + 2 * t, t),
                 _box(-t / 2.0, h / 2.0, t, h), _box(w + t / 2.0, h / 2.0, t, h)]
    # furniture away from the walls by a passage of three diameters
    passage = 6.0 * r
    shapes: list[tuple[float, float, float]] = []
    count = _count(rng, p["furniture"])
    for _ in range(200):
        if len(shapes) == count:
            break
        s = _draw(rng, p["furniture_size"])
        lx, ly = s, s * float(rng.uniform(0.4, 1.0))
        is_box = bool(rng.uniform() < 0.7)
        bound = math.hypot(lx, ly) / 2.0 if is_box else 0.25 * s
        x = float(rng.uniform(passage + bound, max(w - passage - bound, passage + bound)))
        y = float(rng.uniform(passage + bound, max(h - passage - bound, passage + bound)))
        if any(math.hypot(x - a, y - c) < bound + d + passage for a, c, d in shapes):
            continue
        shapes.append((x, y, bound))
        obstacles.append(_box(x, y, lx, ly) if is_box else _circle(x, y, 0.25 * s))
    # goals near the walls (on the perimeter, a goal clearance of 0.5-2 radii), starts on
    # the opposite side of the room
    robots: list[dict[str, Any]] = []
    goals: list[tuple[float, float]] = []
    starts: list[tuple[float, float]] = []
    for _ in range(500 * n):
        if len(robots) == n:
            break
        c = r + r * _draw(rng, p["goal_clearance"]) + t / 2.0
        side = int(rng.integers(4))
        u = float(rng.uniform(c + r, max(w, h)))
        goal = [(min(u, w - c), c), (min(u, w - c), h - c), (c, min(u, h - c)),
                (w - c, min(u, h - c))][side]
        start = (float(np.clip(w - goal[0] + rng.uniform(-1, 1) * r, 2 * r, w - 2 * r)),
                 float(np.clip(h - goal[1] + rng.uniform(-1, 1) * r, 2 * r, h - 2 * r)))
        if any(math.hypot(goal[0] - a, goal[1] - c2) < d + r + 0.5 * r for a, c2, d in shapes):
            continue
        if any(math.hypot(start[0] - a, start[1] - c2) < d + 1.5 * r for a, c2, d in shapes):
            continue
        if any(math.dist(goal, g) < 4.0 * r for g in goals):
            continue
        if any(math.dist(start, s) < 3.0 * r for s in starts):
            continue
        goals.append(goal)
        starts.append(start)
        robots.append(_robot(len(robots), start, _heading(start, goal), goal))
    if len(robots) < n:
        raise FamilyError(f"room: cannot place {n} robots; lower n")
    return robots, obstacles


def _crossing(rng: np.random.Generator, n: int, b: Robot, p: dict[str, Any]) -> Layout:
    r = b.radius
    east = (n + 1) // 2  # robots going +x; the rest go +y
    lane = b.goal_gap * _draw(rng, p["lane"])
    approach = r * _draw(rng, p["approach"]) + max(east, n - east) * lane / 2.0
    robots = []
    for i in range(n):
        k, stream = (i, 0) if i < east else (i - east, 1)
        size = east if stream == 0 else n - east
        across = (k - (size - 1) / 2.0) * lane
        along = approach + float(rng.uniform(0.0, 1.0)) * r * _draw(rng, p["stagger"])
        start, goal = (-along, across), (approach, across)
        if stream == 1:
            start, goal = (across, -along), (across, approach)
        robots.append(_robot(i, start, _heading(start, goal) + float(rng.normal(0.0, 0.05)),
                             goal))
    pillar = r * _draw(rng, p["pillar"])
    return robots, ([_circle(0.0, 0.0, pillar)] if pillar > 0.3 * r else [])


_MAKERS = {"corridor": _corridor, "antipodal": _antipodal, "door": _door,
           "long_door": _door, "utrap": _utrap, "deep_utrap": _utrap, "clutter": _clutter,
           "room": _room, "crossing": _crossing, "hetero": _hetero}


def _case_file(name: str) -> Path:
    """``config/NAME.yaml``: in the source tree, else in the installed share folder."""
    here = Path(__file__).resolve().parents[2] / "config" / f"{name}.yaml"
    if here.is_file():
        return here
    from ament_index_python.packages import get_package_share_directory

    return Path(get_package_share_directory("apf_multi")) / "config" / f"{name}.yaml"


def _paper_case(family: str, seed: int, p: dict[str, Any]) -> dict[str, Any]:
    """The paper's case file as data; seeds other than 0 move and turn every start."""
    data: dict[str, Any] = yaml.safe_load(_case_file(family).read_text(encoding="utf-8"))
    if seed:
        rng = _rng(family, seed)
        for robot in data["robots"]:
            x, y, theta = robot["start"]
            dx, dy = rng.uniform(-1.0, 1.0, 2) * float(p["jitter"])
            turn = float(rng.uniform(-1.0, 1.0)) * float(p["turn"])
            robot["start"] = [_r(x + dx), _r(y + dy), _r(theta + turn)]
    return data


def family_parameters(family: str) -> dict[str, Any]:
    """The defaults of ``family`` (common ones included)."""
    if family not in DEFAULTS:
        raise FamilyError(f"unknown family {family!r} (one of {', '.join(FAMILIES)})")
    return {**COMMON, **DEFAULTS[family]}


def strategy_label(label: str) -> tuple[str, bool]:
    """``(strategy, governor)`` of a label: ``NAME`` (governor on) or ``NAME-ungoverned``."""
    from apf_multi.core.strategies import names

    name, governor = label, True
    if label.endswith(UNGOVERNED):
        name, governor = label[: -len(UNGOVERNED)], False
    if name not in names():
        raise FamilyError(f"unknown strategy {label!r} (one of {', '.join(names())}, each "
                          f"also as NAME{UNGOVERNED})")
    return name, governor


def generate(family: str, n: int | None = None, seed: int = 0, strategy: str | None = None,
             **params: Any) -> dict[str, Any]:
    """Scenario data of ``family`` with ``n`` robots (family default if None) for ``seed``.

    ``strategy`` (a :func:`strategy_label`) goes to ``supervisor.strategy`` (``enabled``
    is ``strategy != 'none'``; ``NAME-ungoverned`` also writes ``governor: false``); without
    it the paper's algorithm is on, as in ``config/case2.yaml``.
    """
    p = family_parameters(family)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise FamilyError(f"seed must be a non-negative integer, got {seed!r}")
    for key, value in params.items():
        if key not in p or key == "n":
            raise FamilyError(f"{family}: unknown parameter {key!r} "
                              f"(known: {', '.join(sorted(k for k in p if k != 'n'))})")
        p[key] = value
    n = p["n"] if n is None else n
    low, high = _FIXED_N.get(family, (_MIN_N.get(family, 1))), _FIXED_N.get(family, MAX_N)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not low <= n <= high:
        raise FamilyError(f"{family}: n must be an integer in {low}..{high}, got {n!r}")
    n, seed = int(n), int(seed)
    name, governor = strategy_label("paper" if strategy is None else strategy)
    if family in _FIXED_N:
        data = _paper_case(family, seed, p)
        data["name"] = f"{family}_n{n}_s{seed}"
    else:
        rng = _rng(family, seed)
        robot = Robot(rng, p, speed_room=p.get("speed_room"))
        robots, obstacles = _MAKERS[family](rng, n, robot, p)
        data = {"name": f"{family}_n{n}_s{seed}", "defaults": robot.limits(),
                "robots": robots, "obstacles": obstacles, "supervisor": {}}
    supervisor = dict(data.get("supervisor") or {})
    supervisor.update({"enabled": name != "none", "strategy": name, "seed": seed})
    if not governor:
        supervisor["governor"] = False
    return {"name": data.pop("name"), "family": family, "seed": seed,
            **{k: v for k, v in data.items() if k != "supervisor"}, "supervisor": supervisor}


def to_yaml(data: dict[str, Any], header: str = "") -> str:
    """The scenario as YAML text (key order kept) under ``header`` as ``#`` comment lines."""
    body = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)
    lines = "".join("#\n" if not line.strip() else f"# {line}\n"
                    for line in header.splitlines())
    return lines + body


def header_for(family: str, n: int, seed: int, strategy: str | None) -> str:
    """The comment block on top of a generated file: what made it and how to rerun it."""
    command = f"apf-multi scenario {family} --n {n} --seed {seed}"
    if strategy is not None:
        command += f" --strategy {strategy}"
    return (f"family: {family}, n: {n}, seed: {seed}"
            f"{'' if strategy is None else f', strategy: {strategy}'}; robot1 is the master.\n"
            f"Generated by `{command}` (apf_multi.core.families).\n"
            "Run it: apf-multi run FILE [--no-supervisor] [--json] [--bag DIR]")


def scenario_text(family: str, n: int | None = None, seed: int = 0,
                  strategy: str | None = None) -> str:
    """The scenario file ``apf-multi scenario FAMILY --n N --seed S [--strategy X]`` writes:
    the YAML text with its header, parsed once so a bad file is never handed out.

    Raises :class:`FamilyError` (unknown family or strategy, bad ``n``)."""
    from apf_multi.core.scenario import parse_scenario

    if strategy is not None:
        strategy_label(strategy)  # a FamilyError naming the known ones
    data = generate(family, n=n, seed=seed, strategy=strategy)
    text = to_yaml(data, header_for(family, len(data["robots"]), seed, strategy))
    parse_scenario(yaml.safe_load(text), f"<{data['name']}>", text=text)
    return text
