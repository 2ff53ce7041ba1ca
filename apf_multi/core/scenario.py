"""Scenario files: the robots, obstacles, gains and run settings of one experiment.

A scenario is YAML read with ``yaml.safe_load`` (no object-constructing tags) and checked
field by field; every problem is a :class:`ScenarioError` naming the file, the field and
the reason. Defaults are documented on the dataclasses below.
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import yaml

from apf_multi.core import feasibility, strategies
from apf_multi.core.control import ControlGains, Limits
from apf_multi.core.feasibility import ScenarioWarning
from apf_multi.core.fields import Gains
from apf_multi.core.geometry import (
    Obstacles,
    box_polygon,
    obstacle_clearance_matrix,
    robot_pairs,
)
from apf_multi.core.scale import default_duration, fleet_parameters
from apf_multi.core.strategies import Knob, StrategyParams
from apf_multi.core.supervisor import StuckParams
from apf_multi.core.types import FloatArray
from apf_multi.errors import UsageError
from apf_multi.wire.names import MAX_ROBOT_NAME_LENGTH

_T = TypeVar("_T")


class ScenarioError(UsageError, ValueError):
    """A scenario that cannot be used: ``source: field: reason``."""

    def __init__(self, source: str, field_name: str, reason: str) -> None:
        self.source, self.field, self.reason = source, field_name, reason
        super().__init__(f"{source}: {field_name}: {reason}")


@dataclass(frozen=True)
class RobotSpec:
    """One robot. Limits default to the scenario's ``defaults`` section."""

    name: str
    start: tuple[float, float, float]  # x, y, theta
    goal: tuple[float, float]
    radius: float = 1.0
    v_max: float = 2.0
    w_max: float = 2.0
    a_max: float = 1.0
    alpha_max: float = 4.0
    master: bool = False


@dataclass(frozen=True)
class SupervisorSpec:
    """How robots get out of local minima: the ``supervisor:`` block.

    ``strategy`` names one of :func:`apf_multi.core.strategies.names`; ``values`` are the
    block's other keys (every strategy's parameters, :func:`strategies.knobs`) as given,
    else the scale-free defaults (:mod:`apf_multi.core.scale`); :meth:`params` builds a
    strategy's frozen parameters from them, the knobs' own defaults for the rest.
    """

    enabled: bool = False
    strategy: str = "paper"
    values: dict[str, float] = field(default_factory=dict)

    def params(self, strategy: str | None = None) -> StrategyParams:
        """The parameters of ``strategy`` (default: this block's) from these values."""
        info = strategies.get(self.strategy if strategy is None else strategy)
        return info.params.from_values(self.values)

    def value(self, key: str) -> float:
        """A ``supervisor:`` key's value, given or its default."""
        return self.values.get(key, strategies.knob_default(key))

    @property
    def v_min(self) -> float:
        """The paper's minimum speed (m/s)."""
        return self.value("v_min")

    @property
    def d_min(self) -> float:
        """Within this distance of its goal (m) the rule ends and stuck is not counted."""
        return self.value("d_min")

    @property
    def governor(self) -> bool:
        """Is the braking governor on (every strategy, ``none`` included)?"""
        return bool(self.value("governor"))


@dataclass(frozen=True)
class Scenario:
    name: str
    robots: tuple[RobotSpec, ...]
    obstacles: Obstacles
    obstacle_specs: tuple[dict[str, Any], ...] = ()  # as validated (JSON-like)
    gains: Gains = Gains()
    control: ControlGains = ControlGains()
    supervisor: SupervisorSpec = SupervisorSpec()
    stuck: StuckParams = StuckParams()
    step: float = 0.05
    duration: float = 300.0
    source: str = "<scenario>"
    text: str = ""
    extras: dict[str, Any] = field(default_factory=dict)  # seed, family
    warnings: tuple[str, ...] = ()  # why it cannot succeed (load_scenario; see feasibility)

    @property
    def names(self) -> list[str]:
        return [r.name for r in self.robots]

    @property
    def starts(self) -> np.ndarray:
        return np.array([r.start for r in self.robots], dtype=float).reshape(-1, 3)

    @property
    def goals(self) -> np.ndarray:
        return np.array([r.goal for r in self.robots], dtype=float).reshape(-1, 2)

    @property
    def radii(self) -> np.ndarray:
        return np.array([r.radius for r in self.robots], dtype=float)

    @property
    def limits(self) -> Limits:
        return Limits(
            np.array([r.v_max for r in self.robots], dtype=float),
            np.array([r.w_max for r in self.robots], dtype=float),
            np.array([r.a_max for r in self.robots], dtype=float),
            np.array([r.alpha_max for r in self.robots], dtype=float),
        )

    @property
    def master_index(self) -> int | None:
        return next((i for i, r in enumerate(self.robots) if r.master), None)

    def with_supervisor(self, enabled: bool) -> Scenario:
        return replace(self, supervisor=replace(self.supervisor, enabled=enabled))


# ---------------------------------------------------------------------------------------
# parsing

_TOP_KEYS = {
    "name", "step", "duration", "gains", "control", "defaults", "robots", "obstacles",
    "supervisor", "stuck", "seed", "family",
}
_ROBOT_KEYS = {"name", "start", "goal", "radius", "v_max", "w_max", "a_max", "alpha_max", "master"}
_LIMIT_KEYS = {"radius", "v_max", "w_max", "a_max", "alpha_max"}
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*\Z")

MAX_STEPS = 10**8
MAX_ROBOTS = 10000
MAX_OBSTACLES = 100000
MAX_COORD = 1e6


class _Checker:
    """Reads typed values out of the YAML tree, raising ScenarioError on the first problem."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, where: str, reason: str) -> ScenarioError:
        return ScenarioError(self.source, where, reason)

    def mapping(self, value: Any, where: str, allowed: set[str]) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(where, f"must be a mapping, got {type(value).__name__}")
        for key in value:
            if key not in allowed:
                raise self.fail(f"{where}.{key}" if where else str(key),
                                f"unknown key (allowed: {', '.join(sorted(allowed))})")
        return value

    def number(self, value: Any, where: str, *, positive: bool = False,
               non_negative: bool = False, limit: float = MAX_COORD) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(where, f"must be a number, got {value!r}")
        x = float(value)
        if not math.isfinite(x):
            raise self.fail(where, f"must be finite, got {value!r}")
        if abs(x) > limit:
            raise self.fail(where, f"must be at most {limit:g} in magnitude, got {value!r}")
        if positive and x <= 0:
            raise self.fail(where, f"must be positive, got {value!r}")
        if non_negative and x < 0:
            raise self.fail(where, f"must not be negative, got {value!r}")
        return x

    def boolean(self, value: Any, where: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(where, f"must be true or false, got {value!r}")
        return value

    def vector(self, value: Any, where: str, sizes: tuple[int, ...]) -> tuple[float, ...]:
        if not isinstance(value, (list, tuple)) or len(value) not in sizes:
            raise self.fail(where, f"must be a list of {' or '.join(map(str, sizes))} numbers, "
                                   f"got {value!r}")
        return tuple(self.number(v, f"{where}[{i}]") for i, v in enumerate(value))

    def section(self, data: dict[str, Any], key: str, cls: type[_T],
                numbers: dict[str, dict[str, bool]],
                defaults: dict[str, Any] | None = None) -> _T:
        """``cls`` from section ``key``; keys the file leaves out come from ``defaults``
        (the scale-free ones, see :func:`_scaled_defaults`), else from ``cls``."""
        raw = self.mapping(data.get(key, {}) or {}, key, set(numbers))
        values = {k: self.number(v, f"{key}.{k}", **numbers[k]) for k, v in raw.items()}
        return cls(**{**(defaults or {}), **values})


def read_scenario_file(path: str | Path) -> str:
    """The text of a scenario-format file (scenario or fleet file); ScenarioError naming the
    file when it is missing or unreadable."""
    source = str(path)
    try:
        return Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(source, "file", "does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(source, "file", f"cannot be read ({exc})") from None


def with_feasibility_warnings(scenario: Scenario, source: str) -> Scenario:
    """The scenario carrying its load-time warnings, each also issued as a ScenarioWarning
    naming ``source`` (what ``apf-multi run`` prints)."""
    found = feasibility_warnings(scenario)
    for message in found:
        warnings.warn(f"{source}: {message}", ScenarioWarning, stacklevel=3)
    return replace(scenario, warnings=found)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file."""
    text = read_scenario_file(path)
    scenario = parse_scenario_text(text, str(path), default_name=Path(path).stem)
    return with_feasibility_warnings(scenario, str(path))


def feasibility_warnings(s: Scenario) -> tuple[str, ...]:
    """Why this scenario cannot succeed as written, one sentence per problem, naming the
    robots (:mod:`apf_multi.core.feasibility`): shared goals, goals the field holds short,
    goals a robot cannot get to. Empty when none is found."""
    names, goals, radii = s.names, s.goals, s.radii
    return tuple(
        feasibility.shared_goals(names, goals, radii)
        + feasibility.held_short(names, goals, radii, s.obstacles, s.gains,
                                 s.control.goal_tolerance)
        + feasibility.unreachable(names, s.starts, goals, radii, s.obstacles))


class _StrictLoader(yaml.SafeLoader):
    """``yaml.safe_load`` (no object-constructing tags) that also refuses duplicate keys and
    reads ``1e5`` / ``1.0e308`` as numbers (YAML 1.1 wants a sign in the exponent)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r}", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


_StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


MAX_NESTING = 32
"""Deepest list / mapping nesting a scenario may have (the deepest real field is 4)."""


def _nesting_depth(text: str) -> tuple[int, int]:
    """Deepest flow-collection nesting (``[`` / ``{``) of ``text`` and the line where it is
    first reached, ignoring quoted strings and comments (checked before YAML parses it:
    PyYAML's parser recurses once per level and dies of RecursionError)."""
    depth = deepest = 0
    line = at = 1
    quote = ""
    comment = False
    for ch in text:
        if ch == "\n":
            line += 1
            comment = False
            continue
        if comment:
            continue
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch == "#":
            comment = True
        elif ch in "[{":
            depth += 1
            if depth > deepest:
                deepest, at = depth, line
        elif ch in "]}":
            depth = max(0, depth - 1)
    return deepest, at


def load_yaml_text(text: str, source: str = "<scenario>") -> Any:
    """YAML text as plain data, the way scenario files are read (a SafeLoader that refuses
    duplicate keys; NUL bytes and nesting deeper than :data:`MAX_NESTING` refused); every
    problem is one :class:`ScenarioError` line (file, where, why)."""
    if "\0" in text:
        raise ScenarioError(source, f"line {text[:text.index(chr(0))].count(chr(10)) + 1}",
                            "not valid YAML (a NUL byte)")
    deepest, line = _nesting_depth(text)
    if deepest > MAX_NESTING:
        raise ScenarioError(source, f"line {line}", f"nested more than {MAX_NESTING} levels "
                            "deep (no scenario field is)")
    try:
        return yaml.load(text, Loader=_StrictLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "yaml"
        problem = " ".join(str(getattr(exc, "problem", exc)).split())
        raise ScenarioError(source, where, f"not valid YAML ({problem})") from None
    except RecursionError:  # block-style nesting deep enough to exhaust the stack
        raise ScenarioError(source, "yaml", "nested too deeply") from None


def parse_scenario_text(text: str, source: str = "<scenario>", default_name: str = "scenario"
                        ) -> Scenario:
    data = load_yaml_text(text, source)
    return parse_scenario(data, source, text=text, default_name=default_name)


def parse_scenario(data: Any, source: str = "<scenario>", text: str = "",
                   default_name: str = "scenario") -> Scenario:
    """Validate a scenario already loaded as plain data."""
    c = _Checker(source)
    if data is None:
        raise c.fail("file", "is empty")
    data = c.mapping(data, "", _TOP_KEYS)
    name = data.get("name", default_name)
    if not isinstance(name, str) or not name:
        raise c.fail("name", f"must be a non-empty string, got {name!r}")
    if not name.isprintable():
        raise c.fail("name", f"must be one line of printable characters, got {name!r}")

    defaults_raw = c.mapping(data.get("defaults", {}) or {}, "defaults", _LIMIT_KEYS)
    defaults = {k: c.number(v, f"defaults.{k}", positive=True) for k, v in defaults_raw.items()}

    robots_raw = data.get("robots")
    if not isinstance(robots_raw, list) or not robots_raw:
        raise c.fail("robots", "must be a non-empty list")
    if len(robots_raw) > MAX_ROBOTS:
        raise c.fail("robots", f"at most {MAX_ROBOTS} robots, got {len(robots_raw)}")
    robots = tuple(_robot(c, raw, i, defaults) for i, raw in enumerate(robots_raw))

    obstacles_raw = data.get("obstacles", []) or []
    if not isinstance(obstacles_raw, list):
        raise c.fail("obstacles", "must be a list")
    if len(obstacles_raw) > MAX_OBSTACLES:
        raise c.fail("obstacles", f"at most {MAX_OBSTACLES} obstacles, got {len(obstacles_raw)}")
    specs, circles, polygons = [], [], []
    for i, raw in enumerate(obstacles_raw):
        spec = _obstacle(c, raw, f"obstacles[{i}]")
        specs.append(spec)
        if "circle" in spec:
            circles.append((tuple(spec["circle"]["center"]), spec["circle"]["radius"]))
    # polygons after circles, in file order: obstacle index = circles first, then polygons
    for spec in specs:
        if "polygon" in spec:
            polygons.append(np.array(spec["polygon"], dtype=float))
    obstacles = Obstacles.build(circles, polygons)

    scaled = _scaled_defaults(robots, obstacles)
    step = c.number(data.get("step", scaled["step"]), "step", positive=True, limit=10.0)
    duration = c.number(data.get("duration", scaled["duration"]), "duration", positive=True,
                        limit=1e7)
    if duration < step:
        raise c.fail("duration", f"must be at least one step ({step}), got {duration}")
    if duration / step > MAX_STEPS:
        raise c.fail("step", f"duration / step must be at most {MAX_STEPS:.0e} steps, got "
                             f"{duration / step:.3g}")
    pos = {"positive": True}
    gains = c.section(data, "gains", Gains, {
        "k_att": pos, "eta_obstacle": pos, "rho0_obstacle": pos, "eta_robot": pos,
        "rho0_robot": pos}, scaled["gains"])
    control = c.section(data, "control", ControlGains, {
        "k_v": pos, "k_w": pos, "goal_tolerance": pos}, scaled["control"])
    stuck = c.section(data, "stuck", StuckParams, {"speed_fraction": pos, "window": pos},
                      scaled["stuck"])
    if stuck.speed_fraction >= 1:
        raise c.fail("stuck.speed_fraction", f"must be below 1, got {stuck.speed_fraction}")

    supervisor = _supervisor(c, data.get("supervisor", {}) or {}, scaled["supervisor"])
    scenario = Scenario(
        name=name, robots=robots, obstacles=obstacles, obstacle_specs=tuple(specs), gains=gains,
        control=control, supervisor=supervisor, stuck=stuck, step=step, duration=duration,
        source=source, text=text,
        extras={k: data[k] for k in ("seed", "family") if k in data},
    )
    _check_consistency(c, scenario)
    return scenario


def _scaled_defaults(robots: tuple[RobotSpec, ...], obstacles: Obstacles) -> dict[str, Any]:
    """What a file leaves out, derived from its robots and goals by
    :func:`apf_multi.core.scale.fleet_parameters` (never a fixed number of metres or
    seconds): the values of the sections ``gains``, ``control``, ``stuck``, ``supervisor``
    and the ``step`` and ``duration``."""
    radii = np.array([r.radius for r in robots])
    goals = np.array([r.goal for r in robots], dtype=float).reshape(-1, 2)
    clearance = None
    if obstacles.count:
        clearance = float(obstacle_clearance_matrix(goals, radii, obstacles).min())
    gap = None
    if len(robots) > 1:
        delta = np.linalg.norm(goals[:, None, :] - goals[None, :, :], axis=2)
        gaps = delta - radii[:, None] - radii[None, :]
        gaps[np.diag_indices(len(robots))] = np.inf
        gap = float(gaps.min())
    p = fleet_parameters(radii, [r.v_max for r in robots], [r.a_max for r in robots],
                         [r.w_max for r in robots], goal_clearance=clearance, goal_gap=gap)
    travel = max(math.dist(r.start[:2], r.goal) / r.v_max for r in robots)
    return {
        "gains": asdict(p.gains), "control": asdict(p.control), "stuck": asdict(p.stuck),
        "supervisor": p.strategy.supervisor_fields(), "step": p.step,
        "duration": default_duration(travel, p.scale),
    }


def _supervisor(c: _Checker, raw: Any, defaults: dict[str, float] | None = None
                ) -> SupervisorSpec:
    """The ``supervisor:`` block: its keys and their ranges are the strategies' knobs; keys
    it leaves out take ``defaults`` (the scale-free ones), else the knob's default."""
    knobs = strategies.knobs()
    raw = c.mapping(raw, "supervisor", {"enabled", "strategy", *knobs})
    given = {key: _knob(c, raw[key], f"supervisor.{key}", spec)
             for key, (_, spec) in knobs.items() if key in raw}
    enabled = c.boolean(raw["enabled"], "supervisor.enabled") if "enabled" in raw else False
    strategy = raw.get("strategy", "paper")
    if strategy not in strategies.names():
        raise c.fail("supervisor.strategy", f"unknown strategy {strategy!r} "
                                            f"(one of {', '.join(strategies.names())})")
    return SupervisorSpec(enabled=enabled, strategy=strategy,
                          values={**(defaults or {}), **given})


def _knob(c: _Checker, value: Any, where: str, spec: Knob) -> float:
    if spec.kind == "flag":
        return c.boolean(value, where)
    if spec.kind == "count":
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 2**63:
            raise c.fail(where, f"must be a non-negative integer, got {value!r}")
        return value
    return c.number(value, where, positive=True)


def _robot(c: _Checker, raw: Any, i: int, defaults: dict[str, float]) -> RobotSpec:
    where = f"robots[{i}]"
    raw = c.mapping(raw, where, _ROBOT_KEYS)
    for key in ("name", "start", "goal"):
        if key not in raw:
            raise c.fail(f"{where}.{key}", "is required")
    name = raw["name"]
    if not isinstance(name, str) or not _NAME.match(name):
        raise c.fail(f"{where}.name", f"must be a ROS name ([A-Za-z][A-Za-z0-9_]*), got {name!r}")
    if len(name) > MAX_ROBOT_NAME_LENGTH:
        raise c.fail(f"{where}.name", f"{len(name)} characters, at most "
                     f"{MAX_ROBOT_NAME_LENGTH} (its longest topic, /NAME/cmd_vel_nav, must "
                     "fit ROS 2's topic name limit)")
    xy_yaw = c.vector(raw["start"], f"{where}.start", (2, 3))
    start = (xy_yaw[0], xy_yaw[1], xy_yaw[2] if len(xy_yaw) == 3 else 0.0)
    goal = _pair(c.vector(raw["goal"], f"{where}.goal", (2,)))
    limits = {k: c.number(raw[k], f"{where}.{k}", positive=True) if k in raw
              else defaults.get(k, getattr(RobotSpec, k)) for k in _LIMIT_KEYS}
    master = c.boolean(raw.get("master", False), f"{where}.master")
    return RobotSpec(name=name, start=start, goal=goal, master=master, **limits)


def _obstacle(c: _Checker, raw: Any, where: str) -> dict[str, Any]:
    raw = c.mapping(raw, where, {"circle", "polygon", "box", "wall"})
    if len(raw) != 1:
        raise c.fail(where, "must have exactly one of circle, polygon, box, wall")
    kind, body = next(iter(raw.items()))
    if kind == "circle":
        body = c.mapping(body, f"{where}.circle", {"center", "radius"})
        if "center" not in body or "radius" not in body:
            raise c.fail(f"{where}.circle", "needs center and radius")
        return {"circle": {"center": list(c.vector(body["center"], f"{where}.circle.center", (2,))),
                           "radius": c.number(body["radius"], f"{where}.circle.radius",
                                              positive=True)}}
    if kind == "box":
        body = c.mapping(body, f"{where}.box", {"center", "size", "yaw"})
        if "center" not in body or "size" not in body:
            raise c.fail(f"{where}.box", "needs center and size")
        center = _pair(c.vector(body["center"], f"{where}.box.center", (2,)))
        size = _pair(c.vector(body["size"], f"{where}.box.size", (2,)))
        if min(size) <= 0:
            raise c.fail(f"{where}.box.size", f"must be positive, got {list(size)}")
        yaw = c.number(body.get("yaw", 0.0), f"{where}.box.yaw")
        return {"polygon": box_polygon(center, size, yaw).tolist(), "box": {
            "center": list(center), "size": list(size), "yaw": yaw}}
    if kind == "wall":
        body = c.mapping(body, f"{where}.wall", {"from", "to", "thickness"})
        if "from" not in body or "to" not in body:
            raise c.fail(f"{where}.wall", "needs from and to")
        a = np.array(c.vector(body["from"], f"{where}.wall.from", (2,)))
        b = np.array(c.vector(body["to"], f"{where}.wall.to", (2,)))
        thickness = c.number(body.get("thickness", 1.0), f"{where}.wall.thickness", positive=True)
        length = float(np.hypot(*(b - a)))
        if length <= 0:
            raise c.fail(f"{where}.wall", "from and to must differ")
        yaw = float(np.arctan2(b[1] - a[1], b[0] - a[0]))
        center = _pair(tuple((a + b) / 2.0))
        return {"polygon": box_polygon(center, (length, thickness), yaw).tolist(),
                "wall": {"from": a.tolist(), "to": b.tolist(), "thickness": thickness}}
    if not isinstance(body, list) or len(body) < 3:
        raise c.fail(f"{where}.polygon", "must be a list of at least 3 [x, y] vertices")
    verts = np.array([c.vector(v, f"{where}.polygon[{k}]", (2,)) for k, v in enumerate(body)])
    if not is_convex_polygon(verts):
        raise c.fail(f"{where}.polygon", "must be convex with non-zero area")
    return {"polygon": verts.tolist()}


def _pair(values: tuple[float, ...]) -> tuple[float, float]:
    """A validated 2-vector as a pair."""
    return values[0], values[1]


def is_convex_polygon(verts: FloatArray) -> bool:
    """True for a simple convex polygon of non-zero area (either orientation).

    Every turn must go the same way AND the turns must add up to one full turn: a
    pentagram turns the same way at every vertex but winds twice, so it is refused.
    """
    edges = np.roll(verts, -1, axis=0) - verts
    nxt = np.roll(edges, -1, axis=0)
    cross = edges[:, 0] * nxt[:, 1] - edges[:, 1] * nxt[:, 0]
    dot = edges[:, 0] * nxt[:, 0] + edges[:, 1] * nxt[:, 1]
    turning = np.abs(cross) > 1e-12
    if np.count_nonzero(turning) < 3:
        return False
    if not (np.all(cross[turning] > 0) or np.all(cross[turning] < 0)):
        return False
    if np.any(~turning & (dot < 0)):  # a vertex where the outline doubles back
        return False
    total = float(np.sum(np.arctan2(cross, dot)))
    return abs(abs(total) - 2 * np.pi) < 1e-6


def _check_consistency(c: _Checker, s: Scenario) -> None:
    names = s.names
    for i, name in enumerate(names):
        if names.index(name) != i:
            raise c.fail(f"robots[{i}].name", f"duplicate name {name!r}")
    masters = [i for i, r in enumerate(s.robots) if r.master]
    if len(masters) > 1:
        raise c.fail(f"robots[{masters[1]}].master",
                     f"only one master allowed, {names[masters[0]]!r} already is")
    info = strategies.get(s.supervisor.strategy)
    on_master = info.boosts == "master"
    needs_master = info.needs_master
    if s.supervisor.enabled and needs_master and not masters:
        raise c.fail("supervisor.enabled", "the supervisor needs one robot with master: true")
    boosted = ([s.robots[i] for i in masters] if on_master and masters
               else list(s.robots))
    slowest = min(boosted, key=lambda r: r.v_max, default=None)
    if slowest is not None and s.supervisor.v_min >= slowest.v_max:
        raise c.fail("supervisor.v_min", f"must be below the boosted robot's v_max "
                                         f"({slowest.v_max}, {slowest.name})")
    if s.supervisor.d_min < s.control.goal_tolerance:
        raise c.fail("supervisor.d_min",
                     f"must be at least control.goal_tolerance ({s.control.goal_tolerance}) so "
                     "the boost ends before the master stops at its goal")
    if s.obstacles.count:
        starts = s.starts[:, :2]
        clear = obstacle_clearance_matrix(starts, s.radii, s.obstacles)
        bad = np.argwhere(clear < 0)
        if len(bad):
            i, o = bad[0]
            raise c.fail(f"robots[{i}].start", f"robot {names[i]!r} starts inside obstacle {o}")
        goal_clear = obstacle_clearance_matrix(s.goals, s.radii, s.obstacles)
        bad = np.argwhere(goal_clear < 0)
        if len(bad):
            i, o = bad[0]
            raise c.fail(f"robots[{i}].goal", f"goal of {names[i]!r} lies inside obstacle {o}")
    pairs = robot_pairs(s.starts[:, :2], s.radii, 0.0)
    if len(pairs.i):
        i, j = int(pairs.i[0]), int(pairs.j[0])
        raise c.fail(f"robots[{j}].start", f"robot {names[j]!r} overlaps {names[i]!r} at start")
