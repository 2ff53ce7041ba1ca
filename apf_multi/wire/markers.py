"""The obstacle convention of ``/obstacles`` (``visualization_msgs/MarkerArray``), once.

A circle is a CYLINDER in ns ``circles`` (position = centre, scale.x = scale.y = 2 r,
scale.z = 1, grey); a polygon is a closed LINE_STRIP in ns ``polygons`` (the vertices with
the first repeated at the end, scale.x = 0.2, orange); marker id = the obstacle's index in
the scenario's ``obstacle_specs``; frame ``odom``, ``frame_locked``. A world without
obstacles is one DELETEALL marker: an array with no markers at all is ambiguous (a broken
publisher looks the same) and is refused.

:func:`obstacle_markers` gives the markers as plain :class:`MarkerFields`, which the rclpy
adapter (:mod:`apf_multi.nodes.conversions`) and the bag writer turn into messages;
:func:`specs_from_markers` reads any marker objects with the message's attribute names
(rclpy's or rosbags') back into scenario-style obstacle specs.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from apf_multi.core.geometry import Obstacles
from apf_multi.core.scenario import is_convex_polygon
from apf_multi.wire.checks import MAX_COORDINATE, BadMessage, check_finite, check_frame

CIRCLES_NS = "circles"
POLYGONS_NS = "polygons"
CYLINDER = 3
LINE_STRIP = 4
ADD = 0
DELETE = 2
DELETEALL = 3
POLYGON_LINE_WIDTH = 0.2
CYLINDER_HEIGHT = 1.0
CIRCLE_COLOR = (0.5, 0.5, 0.5, 1.0)
POLYGON_COLOR = (0.8, 0.3, 0.1, 1.0)
MAX_OBSTACLES = 4096
"""Most markers an obstacle MarkerArray may hold (more: refused, the last ones are kept)."""

ObstacleSpec = dict[str, Any]


@dataclass(frozen=True)
class MarkerFields:
    """One marker of the convention, as plain values."""

    ns: str
    id: int
    type: int
    action: int = ADD
    position: tuple[float, float] = (0.0, 0.0)
    scale: tuple[float, float, float] = (0.0, 0.0, 0.0)
    color: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    points: tuple[tuple[float, float], ...] = field(default_factory=tuple)
    frame_locked: bool = True


def obstacle_markers(specs: Sequence[Mapping[str, Any]]) -> list[MarkerFields]:
    """The markers of a scenario's ``obstacle_specs`` (one DELETEALL marker for none)."""
    if not specs:
        return [MarkerFields("", 0, 0, action=DELETEALL, frame_locked=False)]
    out = []
    for index, spec in enumerate(specs):
        if "circle" in spec:
            (cx, cy), r = spec["circle"]["center"], float(spec["circle"]["radius"])
            out.append(MarkerFields(CIRCLES_NS, index, CYLINDER, position=(float(cx), float(cy)),
                                    scale=(2.0 * r, 2.0 * r, CYLINDER_HEIGHT),
                                    color=CIRCLE_COLOR))
        elif "polygon" in spec:
            verts = [(float(x), float(y)) for x, y in spec["polygon"]]
            out.append(MarkerFields(POLYGONS_NS, index, LINE_STRIP,
                                    scale=(POLYGON_LINE_WIDTH, 0.0, 0.0), color=POLYGON_COLOR,
                                    points=(*verts, verts[0])))
        else:
            raise ValueError(f"obstacle {index}: neither circle nor polygon: {spec!r}")
    return out


def specs_of(obstacles: Obstacles) -> list[ObstacleSpec]:
    """Specs of core obstacles (circles first, then polygons) when no scenario order is known."""
    specs: list[ObstacleSpec] = [
        {"circle": {"center": [float(c[0]), float(c[1])], "radius": float(r)}}
        for c, r in zip(obstacles.circle_centers, obstacles.circle_radii, strict=True)]
    specs += [{"polygon": p.tolist()} for p in obstacles.polygons()]
    return specs


def specs_from_markers(markers: Iterable[Any], frame: str | None = None) -> list[ObstacleSpec]:
    """Checked obstacles of marker objects as scenario-style specs, in marker id order:
    ``{"circle": {"center": [x, y], "radius": r}}`` or ``{"polygon": [[x, y], ...]}``."""
    markers = list(markers)
    if not markers:
        raise BadMessage("obstacles: empty marker list (send one DELETEALL marker for none)")
    if len(markers) > MAX_OBSTACLES:
        raise BadMessage(f"obstacles: {len(markers)} markers, more than {MAX_OBSTACLES} "
                         "(every planner step would slow to a crawl)")
    found: dict[int, ObstacleSpec] = {}
    for m in markers:
        if m.action == DELETEALL:
            found.clear()
            continue
        if m.action == DELETE:
            found.pop(int(m.id), None)
            continue
        if m.action != ADD:
            continue
        where = f"obstacles: marker {m.ns}/{m.id}"
        if frame is not None:
            check_frame(m.header.frame_id, frame, where)
        if m.ns == CIRCLES_NS and m.type == CYLINDER:
            p, s = m.pose.position, m.scale
            check_finite((p.x, p.y, s.x, s.y), where, MAX_COORDINATE)
            if s.x <= 0 or abs(s.x - s.y) > 1e-9 * max(1.0, s.x):
                raise BadMessage(f"{where}: scale.x = scale.y > 0 required, got "
                                 f"{s.x}, {s.y}")
            found[int(m.id)] = {"circle": {"center": [float(p.x), float(p.y)],
                                           "radius": float(s.x) / 2.0}}
        elif m.ns == POLYGONS_NS and m.type == LINE_STRIP:
            pts = np.array([(q.x, q.y) for q in m.points], dtype=float).reshape(-1, 2)
            check_finite(pts, where, MAX_COORDINATE)
            if len(pts) > 1 and np.array_equal(pts[0], pts[-1]):
                pts = pts[:-1]
            if len(pts) < 3 or not is_convex_polygon(pts):
                raise BadMessage(f"{where}: needs at least 3 vertices of a convex polygon")
            found[int(m.id)] = {"polygon": pts.tolist()}
        else:
            raise BadMessage(f"{where}: unknown ns/type (expected {CIRCLES_NS}/CYLINDER or "
                             f"{POLYGONS_NS}/LINE_STRIP)")
    return [found[k] for k in sorted(found)]


def specs_to_obstacles(specs: Sequence[Mapping[str, Any]]) -> Obstacles:
    """Core obstacles of specs (circles first, then polygons, as a scenario orders them)."""
    circles = [(tuple(s["circle"]["center"]), s["circle"]["radius"]) for s in specs
               if "circle" in s]
    polygons = [np.array(s["polygon"], dtype=float) for s in specs if "polygon" in s]
    return Obstacles.build(circles, polygons)
