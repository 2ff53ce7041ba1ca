"""Scenario families: seeded generators of scenarios in the format of ``config/case2.yaml``.

``generate(family, n=None, seed=0, strategy=None, **params)`` returns plain data (dicts,
lists, floats and ints, ready for ``yaml.safe_dump``) that
:func:`apf_multi.core.scenario.parse_scenario` accepts. Each family draws its geometry from
``numpy.random.default_rng`` seeded by ``(family, seed)``: one seed always gives the same
scenario, and seeds differ in robot radius, positions, sizes and clearances. ``params``
override the defaults in ``COMMON`` and ``DEFAULTS`` (``generate("corridor", seed=3,
width=(3.0, 3.0))``): a ``(lo, hi)`` pair is drawn uniformly, a number is used as is.

Robot 0 (``robot1``) is always the master, the robot the paper's algorithm boosts.

- ``corridor``: a head-on swap in a straight corridor between two walls. Robots start at
  both ends (alternating, queued behind each other when ``n > 2``) with small lateral
  offsets. Two robots fit side by side with ``width`` metres to spare, but their mutual
  repulsion and the walls' stop the plain field nose to nose in most seeds.
- ``antipodal``: ``n`` robots on a circle (angles and radii jittered) swap to the
  diametrically opposite points around a central pillar. Without the pillar the plain field
  resolves the swap in every seed we tried, even with exact symmetry (the meeting ring is
  dynamically unstable), so the pillar (``pillar`` x circle radius, ``0`` removes it) is
  what makes this family hard: robots going round it both ways meet and jam or oscillate.
- ``door``: a wall of two boxes with a door between them (Koren and Borenstein's closely
  spaced obstacles, the paper's sec. III.2). One robot alone passes in almost every seed
  (``door`` metres of clearance each side). ``n`` robots start on one side, far out left
  and right on an arc around the door, goals above the opening (stacked one repulsion
  reach apart): each slides along the wall into the door, they reach it together and
  close it to each other - the paper's case 2 in small.
- ``utrap``: a U-shaped cup (three boxes) open toward robot 0, its goal behind the cup's
  bottom: a single-robot minimum. The lateral ``offset`` of start and goal makes the robot
  miss the cup in some seeds. Other robots (``n > 1``) travel in lanes beside the cup.
- ``clutter``: random circles and boxes (not overlapping) in a square field, ``n`` random
  start/goal pairs at least ``min_travel`` apart.

Everything is sized so that failures are the APF's, not the generator's: goals keep
``rho0_obstacle + margin`` to obstacles and ``rho0_robot + margin`` between robots (a goal
inside another repulsion is unreachable, Koren and Borenstein's "goals non-reachable with
obstacles nearby"), starts do not overlap anything, and the gains stop a robot at
``v_max`` before it hits a robot or a wall head-on (braking distance ``v_max^2 / 2 a_max``
= 0.56 m, less than the gap at which repulsion overtakes an attraction of 20: about
1.7 m to a robot, 1.0 m to a wall). The gains are case 2's scaled down: case 2 is a 140 m
field (attractions up to ~70) with repulsion reaching 3 m from walls and 6 m from robots,
robot gain 3.3 x the wall gain; these fields are 15-25 m (attractions up to ~20), so walls
reach 2 m and robots 4 m (the same ratio of 2) and the robot gain is 3.75 x the wall gain.
``duration`` is ``time_factor`` (2.5) x the longest straight-line travel time + 20 s.
"""

from __future__ import annotations

import argparse
import math
import sys
import zlib
from typing import Any

import numpy as np
import yaml

from apf_multi.errors import UsageError

Layout = tuple[list[dict[str, Any]], list[dict[str, Any]]]
"""What a family's maker returns: the robots and the obstacles, as scenario data."""

FAMILIES = ("corridor", "antipodal", "door", "utrap", "clutter")


class FamilyError(UsageError, ValueError):
    """An unknown family, a bad robot count or a bad family parameter."""


COMMON: dict[str, Any] = {
    "step": 0.05,  # s
    "radius": (0.5, 0.8),  # m, one radius per scenario
    "v_max": 1.5,  # m/s
    "w_max": 2.0,  # rad/s
    "a_max": 2.0,  # m/s^2
    "alpha_max": 4.0,  # rad/s^2
    "k_att": 1.0,
    "eta_obstacle": 40.0,
    "rho0_obstacle": 2.0,  # m
    "eta_robot": 150.0,
    "rho0_robot": 4.0,  # m
    "margin": 0.5,  # m beyond an influence distance for goals
    "v_min": 0.6,  # m/s, the paper's non-minimum speed (0.4 v_max, as case 2)
    "d_min": 1.0,  # m
    # the other strategies' knobs (see apf_multi.core.strategies)
    "safety_distance": 0.5,  # m, paper_safe
    "horizon": 1.0,  # s, paper_safe
    "perturbation_gain": 1.0,  # random
    "perturbation_time": 2.0,  # s, random
    "virtual_radius": 0.5,  # m, virtual_obstacle
    "vortex": 1.0,  # vortex
    # duration = time_factor * longest straight start-goal distance / v_max + slack
    "time_factor": 2.5,
    "slack": 20.0,  # s
}

DEFAULTS: dict[str, dict[str, Any]] = {
    "corridor": {"n": 2, "length": (16.0, 22.0), "width": (2.0, 4.0), "offset": 0.2,
                 "wall": 0.5},
    "antipodal": {"n": 6, "circle": (7.0, 9.0), "angle_jitter": 0.08, "radial_jitter": 0.4,
                  "heading_noise": 0.05, "pillar": (0.25, 0.45)},
    "door": {"n": 2, "door": (1.0, 1.5), "distance": (8.0, 11.0), "spread": (5.0, 8.0),
             "stagger": 0.8, "goal_depth": (5.0, 8.0), "goal_spread": (0.3, 1.0), "wall": 0.5,
             "half_length": 25.0},
    "utrap": {"n": 1, "inner_width": (3.0, 5.0), "depth": (3.0, 5.0), "wall": (0.4, 0.7),
              "approach": (6.0, 10.0), "beyond": (3.5, 7.0), "offset": (-1.2, 1.2),
              "lane": 8.0},
    "clutter": {"n": 4, "size": (16.0, 22.0), "obstacles": (6, 12),
                "obstacle_size": (0.6, 2.0), "box_share": 0.4, "start_clearance": 0.5,
                "min_travel": 8.0},
}

_KNOBS = ("safety_distance", "horizon", "perturbation_gain", "perturbation_time",
          "virtual_radius", "vortex")
_MIN_N = {"corridor": 2, "antipodal": 2, "door": 1, "utrap": 1, "clutter": 1}
MAX_N = 64


def _draw(rng: np.random.Generator, value: Any) -> float:
    """A number, or a uniform draw from a ``(lo, hi)`` range (one draw either way)."""
    if isinstance(value, (tuple, list)):
        lo, hi = float(value[0]), float(value[1])
        x = float(rng.uniform(0.0, 1.0))
        return lo + (hi - lo) * x
    rng.uniform(0.0, 1.0)  # same stream position whether a knob is fixed or drawn
    return float(value)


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


# ---------------------------------------------------------------------------------------
# the families: each returns (robots, obstacles) for the drawn radius ``r``


def _corridor(rng: np.random.Generator, n: int, r: float, p: dict[str, Any]) -> Layout:
    length = _draw(rng, p["length"])
    # queued robots keep a goal spacing outside each other's repulsion
    spacing = 2.0 * r + p["rho0_robot"] + p["margin"]
    slots = (n + 1) // 2  # robots queued at each end
    length = max(length, 2.0 * (r + 2.0) + (2 * slots - 1) * spacing)
    width = 4.0 * r + _draw(rng, p["width"])
    wall = float(p["wall"])
    half = width / 2.0
    obstacles = [_box(length / 2.0, half + wall / 2.0, length + 8.0, wall),
                 _box(length / 2.0, -half - wall / 2.0, length + 8.0, wall)]
    lateral = min(float(p["offset"]), max(half - r - 0.05, 0.0))
    robots = []
    for i in range(n):
        slot = i // 2
        near, far = r + 2.0 + slot * spacing, length - r - 2.0 - slot * spacing
        x0, x1 = (near, far) if i % 2 == 0 else (far, near)
        y0, y1 = (float(v) for v in rng.uniform(-lateral, lateral, 2))
        theta = _heading((x0, y0), (x1, y1)) + float(rng.normal(0.0, 0.05))
        robots.append(_robot(i, (x0, y0), theta, (x1, y1)))
    return robots, obstacles


def _antipodal(rng: np.random.Generator, n: int, r: float, p: dict[str, Any]) -> Layout:
    circle = _draw(rng, p["circle"])
    share = _draw(rng, p["pillar"])
    jitter = float(p["radial_jitter"])
    # goals spaced outside each other's repulsion, and outside the pillar's
    circle = max(circle, n * (2.0 * r + p["rho0_robot"] + p["margin"]) / (2.0 * math.pi))
    pillar = share * circle
    if pillar > 0:
        circle = max(circle, pillar + r + p["rho0_obstacle"] + p["margin"] + jitter)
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
    centre = rng.uniform(-0.3, 0.3, 2)
    return robots, ([_circle(centre[0], centre[1], pillar)] if pillar > 0 else [])


def _door(rng: np.random.Generator, n: int, r: float, p: dict[str, Any]) -> Layout:
    door = 2.0 * (_draw(rng, p["door"]) + r)
    wall = float(p["wall"])
    seg = float(p["half_length"]) - door / 2.0
    obstacles = [_box(-door / 2.0 - seg / 2.0, 0.0, seg, wall),
                 _box(door / 2.0 + seg / 2.0, 0.0, seg, wall)]
    spread = _draw(rng, p["spread"])
    spacing = 2.0 * r + p["rho0_robot"] + p["margin"]
    # goals above the opening (a goal above a wall would trap its robot on the wall alone),
    # stacked one repulsion reach apart
    goal_spread = max(door / 2.0 - r - 0.2, 0.0) * _draw(rng, p["goal_spread"])
    depth = max(_draw(rng, p["goal_depth"]), wall / 2.0 + r + p["rho0_obstacle"] + p["margin"])
    base = _draw(rng, p["distance"])
    xs = np.linspace(-1.0, 1.0, n) if n > 1 else np.zeros(1)
    robots = []
    for i, k in enumerate(rng.permutation(n)):
        # starts far out on both sides, on an arc around the door (all reach it at about
        # the same time): the straight line to the goal meets the wall beside the door and
        # the robot slides along the wall into the door, as in case 2
        x = float(xs[k]) * spread
        d = base + float(rng.uniform(-1.0, 1.0)) * float(p["stagger"])
        y = -math.sqrt(max(d * d - x * x, (0.5 * d) ** 2, (wall / 2.0 + r + 1.0) ** 2))
        goal = (float(xs[k]) * goal_spread, depth + i * spacing)
        theta = _heading((x, y), goal) + float(rng.normal(0.0, 0.1))
        robots.append(_robot(i, (x, y), theta, goal))
    return robots, obstacles


def _utrap(rng: np.random.Generator, n: int, r: float, p: dict[str, Any]) -> Layout:
    inner = max(_draw(rng, p["inner_width"]), 2.0 * r + 1.0)
    depth = _draw(rng, p["depth"])
    wall = _draw(rng, p["wall"])
    outer = inner + 2.0 * wall
    # the cup opens toward -x; the outside of its bottom is at x = wall
    obstacles = [
        _box(wall / 2.0, 0.0, wall, outer),
        _box(-depth / 2.0, inner / 2.0 + wall / 2.0, depth, wall),
        _box(-depth / 2.0, -inner / 2.0 - wall / 2.0, depth, wall),
    ]
    approach = _draw(rng, p["approach"])
    beyond = max(_draw(rng, p["beyond"]), r + p["rho0_obstacle"] + p["margin"])
    offset = _draw(rng, p["offset"]) * outer / 2.0
    y0, y1 = offset + rng.uniform(-0.3, 0.3, 2)
    start, goal = (-depth - approach, float(y0)), (wall + beyond, float(y1))
    robots = [_robot(0, start, _heading(start, goal) + float(rng.normal(0.0, 0.1)), goal)]
    # lanes clear of the cup's repulsion and of robot 0's goal, one reach (+ jitter) apart
    reach = 2.0 * r + p["rho0_robot"] + p["margin"] + 1.0
    lane = max(float(p["lane"]), reach)
    edge = max(outer / 2.0 + p["rho0_obstacle"] + r, abs(offset) + 0.3 + reach)
    for i in range(1, n):
        side = 1.0 if i % 2 else -1.0
        y = side * (edge + p["margin"] + lane * ((i - 1) // 2))
        s = (start[0] + float(rng.uniform(-2.0, 2.0)), y + float(rng.uniform(-0.5, 0.5)))
        g = (goal[0] + float(rng.uniform(-2.0, 2.0)), y + float(rng.uniform(-0.5, 0.5)))
        robots.append(_robot(i, s, _heading(s, g), g))
    return robots, obstacles


def _clutter(rng: np.random.Generator, n: int, r: float, p: dict[str, Any]) -> Layout:
    size = _draw(rng, p["size"])
    span = p["obstacles"] if isinstance(p["obstacles"], (tuple, list)) else (p["obstacles"],) * 2
    count = int(rng.integers(int(span[0]), int(span[1]) + 1))
    # obstacles: bounding circles (x, y, radius) that do not overlap, boxes inside theirs
    shapes: list[tuple[float, float, float]] = []
    obstacles = []
    for _ in range(100 * max(count, 1)):
        if len(shapes) == count:
            break
        s = _draw(rng, p["obstacle_size"])
        x, y = (float(v) for v in rng.uniform(-size / 2.0, size / 2.0, 2))
        is_box = bool(rng.uniform() < float(p["box_share"]))
        lx, ly = s * float(rng.uniform(0.8, 2.0)), s * float(rng.uniform(0.5, 1.0))
        yaw = float(rng.uniform(-math.pi / 2.0, math.pi / 2.0))
        bound = math.hypot(lx, ly) / 2.0 if is_box else s / 2.0
        if any(math.hypot(x - a, y - b) < bound + c + 0.3 for a, b, c in shapes):
            continue
        shapes.append((x, y, bound))
        obstacles.append(_box(x, y, lx, ly, yaw) if is_box else _circle(x, y, s / 2.0))
    robot_gap = 2.0 * r + p["rho0_robot"] + p["margin"]

    def free(point: np.ndarray, taken: list[np.ndarray], clearance: float, gap: float) -> bool:
        if any(math.hypot(point[0] - a, point[1] - b) < c + r + clearance for a, b, c in shapes):
            return False
        return all(math.hypot(*(point - q)) >= gap for q in taken)

    starts: list[np.ndarray] = []
    goals: list[np.ndarray] = []
    half = size / 2.0 + 2.0
    for _ in range(500 * n):
        if len(starts) == n:
            break
        s_xy, g_xy = rng.uniform(-half, half, 2), rng.uniform(-half, half, 2)
        if (math.hypot(*(g_xy - s_xy)) >= float(p["min_travel"])
                and free(s_xy, starts, float(p["start_clearance"]), 2.0 * r + 1.0)
                and free(g_xy, goals, p["rho0_obstacle"] + p["margin"], robot_gap)):
            starts.append(s_xy)
            goals.append(g_xy)
    if len(starts) < n:
        raise FamilyError(f"clutter: cannot place {n} robots in a {size:.0f} m field; "
                          "lower n or raise size")
    robots = [_robot(i, (float(s[0]), float(s[1])),
                     _heading(tuple(s), tuple(g)) + float(rng.normal(0.0, 0.3)),
                     (float(g[0]), float(g[1])))
              for i, (s, g) in enumerate(zip(starts, goals, strict=True))]
    return robots, obstacles


_MAKERS = {"corridor": _corridor, "antipodal": _antipodal, "door": _door, "utrap": _utrap,
           "clutter": _clutter}


def family_parameters(family: str) -> dict[str, Any]:
    """The defaults of ``family`` (common ones included)."""
    if family not in DEFAULTS:
        raise FamilyError(f"unknown family {family!r} (one of {', '.join(FAMILIES)})")
    return {**COMMON, **DEFAULTS[family]}


def generate(family: str, n: int | None = None, seed: int = 0, strategy: str | None = None,
             **params: Any) -> dict[str, Any]:
    """Scenario data of ``family`` with ``n`` robots (family default if None) for ``seed``.

    ``strategy`` goes to ``supervisor.strategy`` (``enabled`` is ``strategy != 'none'``);
    without it the paper's algorithm is on, as in ``config/case2.yaml``.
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
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not (
            _MIN_N[family] <= n <= MAX_N):
        raise FamilyError(f"{family}: n must be an integer in {_MIN_N[family]}..{MAX_N}, "
                          f"got {n!r}")
    n, seed = int(n), int(seed)
    rng = _rng(family, seed)
    r = _draw(rng, p["radius"])
    gains = {k: _r(_draw(rng, p[k])) for k in ("k_att", "eta_obstacle", "rho0_obstacle",
                                                "eta_robot", "rho0_robot")}
    p.update({k: gains[k] for k in ("rho0_obstacle", "rho0_robot")})
    robots, obstacles = _MAKERS[family](rng, n, r, p)
    v_max = float(p["v_max"])
    longest = max(math.dist(b["start"][:2], b["goal"]) for b in robots)
    duration = math.ceil(float(p["time_factor"]) * longest / v_max + float(p["slack"]))
    strategy = "paper" if strategy is None else strategy
    return {
        "name": f"{family}_n{n}_s{seed}",
        "family": family,
        "seed": seed,
        "step": float(p["step"]),
        "duration": float(duration),
        "gains": gains,
        "control": {"k_v": 0.5, "k_w": 2.0, "goal_tolerance": 0.5},
        "defaults": {"radius": _r(r), "v_max": v_max, "w_max": float(p["w_max"]),
                     "a_max": float(p["a_max"]), "alpha_max": float(p["alpha_max"])},
        "robots": robots,
        "obstacles": obstacles,
        "supervisor": {"enabled": strategy != "none", "strategy": strategy,
                       "v_min": float(p["v_min"]), "d_min": float(p["d_min"]),
                       **{k: float(p[k]) for k in _KNOBS}, "seed": seed},
        "stuck": {"speed_fraction": 0.05, "window": 5.0},
    }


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


def scenario_command(args: argparse.Namespace) -> int:
    """``apf-multi scenario FAMILY --n N --seed S [--strategy X]``: YAML on stdout."""
    from apf_multi.core.scenario import parse_scenario
    from apf_multi.core.strategies import names as strategy_names

    strategy = getattr(args, "strategy", None)
    if strategy is not None and strategy not in strategy_names():
        raise FamilyError(f"unknown strategy {strategy!r} "
                          f"(one of {', '.join(strategy_names())})")
    data = generate(args.family, n=args.n, seed=args.seed, strategy=strategy)
    text = to_yaml(data, header_for(args.family, len(data["robots"]), args.seed, strategy))
    parse_scenario(yaml.safe_load(text), f"<{data['name']}>", text=text)  # never write a bad file
    sys.stdout.write(text)
    return 0
