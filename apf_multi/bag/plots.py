"""The paper's figures for any run, as PNG (matplotlib Agg, no pyplot state).

* ``trajectories.png`` (paper figs 7, 8, 11): every robot's path over the obstacles, its
  start (circle) and goal (star), its disc at the end, on the contours of the potential the
  master (else the first robot) feels on its way to its goal (``potential_grid``);
* ``speed.png`` (figs 9, 10, 12, 13): each robot's actual speed against time, its command if
  the bag has one, the supervisor's ``v_min`` on the robots it boosts (the master; every
  robot with strategy ``vmin_all``), the stuck threshold, and the stuck intervals shaded;
* ``separation.png``: the disc-to-disc gap of every robot pair against time (the smallest
  gap over all pairs beyond 6 robots), with contact (gap 0) marked.

With two runs (``--compare``) every figure shows them side by side, same scales.

:func:`write_plots` returns, and writes to ``plots.json`` beside the PNGs, what each axes
actually holds (read back from the drawn artists): limits, and per artist id (``gid``,
e.g. ``trajectory:robot1``) the number of points and the data range, so tests can check
that a figure shows what it claims.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon

from apf_multi.core.fields import potential_grid
from apf_multi.core.runner import Trace
from apf_multi.core.scenario import Scenario

PAIR_LINES_UP_TO = 6  # robots; beyond, the separation figure shows the minimum over pairs
GRID = 160  # potential contour grid points per side
COLORS = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
          "tab:pink", "tab:olive", "tab:cyan", "tab:gray"]


@dataclass
class RunView:
    """One run as the plots need it."""

    label: str
    trace: Trace
    scenario: Scenario
    goals: np.ndarray
    summary: dict[str, Any]


@dataclass
class AxesInfo:
    run: str
    kind: str
    title: str
    xlim: list[float]
    ylim: list[float]
    artists: dict[str, dict[str, Any]] = field(default_factory=dict)  # gid -> n, x, y ranges
    counts: dict[str, int] = field(default_factory=dict)  # gid prefix -> number of artists


@dataclass
class FigureInfo:
    path: str
    kind: str
    axes: list[AxesInfo]


def write_plots(runs: list[RunView], out_dir: str | Path, dpi: int = 110) -> list[FigureInfo]:
    """Write the three figures of one run (or two side by side); return what they show."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    infos = [
        _save(_trajectories(runs), out / "trajectories.png", "trajectories", runs, dpi),
        _save(_speeds(runs), out / "speed.png", "speed", runs, dpi),
        _save(_separation(runs), out / "separation.png", "separation", runs, dpi),
    ]
    sidecar = {"runs": [r.label for r in runs], "figures": [asdict(i) for i in infos]}
    (out / "plots.json").write_text(json.dumps(sidecar, indent=1) + "\n", encoding="utf-8")
    return infos


# ---------------------------------------------------------------------------------------


def _color(i: int) -> str:
    return COLORS[i % len(COLORS)]


def _extent(runs: list[RunView]) -> tuple[float, float, float, float]:
    """A box holding every trajectory, start, goal, robot disc and obstacle, with margin."""
    xs, ys = [], []
    for r in runs:
        pos = r.trace.pose[:, :, :2]
        rad = float(r.scenario.radii.max())
        xs += [pos[..., 0].min() - rad, pos[..., 0].max() + rad]
        ys += [pos[..., 1].min() - rad, pos[..., 1].max() + rad]
        xs += [r.goals[:, 0].min() - rad, r.goals[:, 0].max() + rad]
        ys += [r.goals[:, 1].min() - rad, r.goals[:, 1].max() + rad]
        obs = r.scenario.obstacles
        if obs.n_circles:
            c, rr = obs.circle_centers, obs.circle_radii
            xs += [(c[:, 0] - rr).min(), (c[:, 0] + rr).max()]
            ys += [(c[:, 1] - rr).min(), (c[:, 1] + rr).max()]
        for poly in r.scenario.obstacles.polygons():
            xs += [poly[:, 0].min(), poly[:, 0].max()]
            ys += [poly[:, 1].min(), poly[:, 1].max()]
    x0, x1, y0, y1 = min(xs), max(xs), min(ys), max(ys)
    pad = 0.08 * max(x1 - x0, y1 - y0, 1.0)
    return x0 - pad, x1 + pad, y0 - pad, y1 + pad


def _field_robot(scenario: Scenario) -> int:
    master = scenario.master_index
    return 0 if master is None else master


def _trajectories(runs: list[RunView]) -> Figure:
    x0, x1, y0, y1 = _extent(runs)
    aspect = (y1 - y0) / max(x1 - x0, 1e-9)
    width = 6.0 * len(runs)
    fig = Figure(figsize=(width, max(3.5, min(8.0, 6.0 * aspect + 0.8))), layout="constrained")
    axes = fig.subplots(1, len(runs), squeeze=False)[0]
    xs, ys = np.linspace(x0, x1, GRID), np.linspace(y0, y1, GRID)
    for ax, r in zip(axes, runs, strict=True):
        sc, tr = r.scenario, r.trace
        k = _field_robot(sc)
        u = potential_grid(xs, ys, r.goals[k], float(sc.radii[k]), sc.obstacles, sc.gains)
        level = np.log10(1.0 + np.minimum(u, np.nanpercentile(u, 97)))
        filled = ax.contourf(xs, ys, level, levels=18, cmap="Greys", alpha=0.35)
        filled.set_gid("potential")
        lines = ax.contour(xs, ys, level, levels=18, colors="0.45", linewidths=0.4)
        lines.set_gid("potential_contours")
        for c, rad in zip(sc.obstacles.circle_centers, sc.obstacles.circle_radii, strict=True):
            ax.add_patch(Circle(tuple(c), float(rad), color="0.25", gid="obstacle"))
        for poly in sc.obstacles.polygons():
            ax.add_patch(Polygon(poly, closed=True, color="0.25", gid="obstacle"))
        for i, name in enumerate(tr.names):
            color = _color(i)
            label = name + (" (master)" if sc.master_index == i else "")
            ax.plot(tr.pose[:, i, 0], tr.pose[:, i, 1], color=color, lw=1.6, label=label,
                    gid=f"trajectory:{name}")
            ax.plot([tr.pose[0, i, 0]], [tr.pose[0, i, 1]], "o", color=color, ms=7,
                    gid=f"start:{name}")
            ax.plot([r.goals[i, 0]], [r.goals[i, 1]], "*", color=color, ms=13, mec="k",
                    gid=f"goal:{name}")
            ax.add_patch(Circle(tuple(tr.pose[-1, i, :2]), float(sc.radii[i]), fill=False,
                                ec=color, ls="--", lw=1.0, gid=f"robot:{name}"))
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(f"{r.label}\ntrajectories over the potential of {tr.names[k]}", fontsize=9)
        ax.legend(loc="best", fontsize=7)
    return fig


def _speeds(runs: list[RunView]) -> Figure:
    n = max(len(r.trace.names) for r in runs)
    fig = Figure(figsize=(6.0 * len(runs), 1.0 + 2.0 * n), layout="constrained")
    grid = fig.subplots(n, len(runs), squeeze=False, sharex="col")
    t_max = max(float(r.trace.t[-1]) for r in runs)
    t_min = min(float(r.trace.t[0]) for r in runs)
    for col, r in enumerate(runs):
        sc, tr, summary = r.scenario, r.trace, r.summary
        v_max = sc.limits.v_max
        for i in range(n):
            ax = grid[i, col]
            if i >= len(tr.names):
                ax.set_visible(False)
                continue
            name = tr.names[i]
            for a, b in summary["robots"][name]["stuck_intervals"]:
                ax.axvspan(a, b, color="tab:red", alpha=0.2, lw=0, gid="stuck")
            if tr.v_cmd is not None and np.isfinite(tr.v_cmd[:, i]).any():
                ax.plot(tr.t, tr.v_cmd[:, i], color="0.5", lw=0.7, label="command",
                        gid=f"command:{name}")
            ax.plot(tr.t, tr.v[:, i], color=_color(i), lw=1.4, label="speed",
                    gid=f"speed:{name}")
            if i in _boosted_robots(sc, summary["supervisor"]):
                ax.axhline(sc.supervisor.v_min, color="tab:green", ls="--", lw=1.0,
                           label="v_min", gid="v_min")
            ax.axhline(sc.stuck.speed_fraction * v_max[i], color="tab:red", ls=":", lw=0.8,
                       label="stuck below", gid="stuck_threshold")
            top = max(float(v_max[i]), float(np.nanmax(tr.v[:, i])))
            bottom = min(0.0, float(np.nanmin(tr.v[:, i])))
            ax.set_ylim(bottom - 0.05 * top, 1.08 * top)
            ax.set_xlim(t_min, t_max)
            master = " (master)" if sc.master_index == i else ""
            ax.set_title(f"{r.label}: {name}{master}", fontsize=9)
            ax.set_ylabel("v (m/s)")
            if i == len(tr.names) - 1:
                ax.set_xlabel("t (s)")
            ax.legend(loc="upper right", fontsize=7)
    return fig


def _boosted_robots(scenario: Scenario, supervisor: bool) -> set[int]:
    """Robots whose speed the supervisor keeps at v_min or above (v_min line drawn)."""
    if not supervisor:
        return set()
    strategy = getattr(scenario.supervisor, "strategy", "paper")
    if strategy == "vmin_all":
        return set(range(len(scenario.robots)))
    master = scenario.master_index
    return {master} if strategy in ("paper", "paper_safe") and master is not None else set()


def pair_gaps(trace: Trace, radii: np.ndarray) -> tuple[list[str], np.ndarray]:
    """Labels and disc-to-disc gaps (T, P) of every robot pair (or the minimum, P = 1)."""
    n = len(trace.names)
    i, j = np.triu_indices(n, k=1)
    if not len(i):
        return [], np.zeros((len(trace.t), 0))
    pos = trace.pose[:, :, :2]
    if n <= PAIR_LINES_UP_TO:
        gap = np.linalg.norm(pos[:, i] - pos[:, j], axis=2) - radii[i] - radii[j]
        return [f"{trace.names[a]}-{trace.names[b]}" for a, b in zip(i, j, strict=True)], gap
    best = np.full(len(trace.t), np.inf)
    for start in range(0, len(i), 4096):
        a, b = i[start:start + 4096], j[start:start + 4096]
        gap = np.linalg.norm(pos[:, a] - pos[:, b], axis=2) - radii[a] - radii[b]
        best = np.minimum(best, gap.min(axis=1))
    return ["min"], best[:, None]


def _separation(runs: list[RunView]) -> Figure:
    fig = Figure(figsize=(6.0 * len(runs), 3.6), layout="constrained")
    axes = fig.subplots(1, len(runs), squeeze=False, sharey="row")[0]
    t_max = max(float(r.trace.t[-1]) for r in runs)
    t_min = min(float(r.trace.t[0]) for r in runs)
    all_gaps = []
    for ax, r in zip(axes, runs, strict=True):
        labels, gaps = pair_gaps(r.trace, r.scenario.radii)
        all_gaps.append(gaps)
        if not labels:
            ax.text(0.5, 0.5, "one robot: no separation", ha="center", transform=ax.transAxes)
        for p, label in enumerate(labels):
            ax.plot(r.trace.t, gaps[:, p], lw=1.3, color=_color(p), label=label,
                    gid=f"separation:{label}")
        ax.axhline(0.0, color="k", lw=0.8, ls="--", label="contact", gid="contact")
        ax.set_xlim(t_min, t_max)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("gap between discs (m)")
        sep = r.summary.get("min_separation")
        text = "n/a" if sep is None else f"{sep:.2f} m"
        ax.set_title(f"{r.label}: separation (min {text})", fontsize=9)
        if labels:
            ax.legend(loc="best", fontsize=7)
    finite = [g for g in all_gaps if g.size]
    if finite:
        lo = min(0.0, min(float(g.min()) for g in finite))
        hi = max(float(g.max()) for g in finite)
        pad = 0.05 * max(hi - lo, 1.0)
        axes[0].set_ylim(lo - pad, hi + pad)
    return fig


def _save(fig: Figure, path: Path, kind: str, runs: list[RunView], dpi: int) -> FigureInfo:
    fig.savefig(path, dpi=dpi)
    visible = [ax for ax in fig.axes if ax.get_visible()]
    return FigureInfo(str(path), kind, [_describe(ax, _run_of(ax, runs), kind) for ax in visible])


def _run_of(ax: Any, runs: list[RunView]) -> str:
    """Axes titles start with their run's label (then ': ' or a new line)."""
    title = ax.get_title()
    return next((r.label for r in runs
                 if title.startswith((f"{r.label}: ", f"{r.label}\n"))), runs[0].label)


def _describe(ax: Any, run: str, kind: str) -> AxesInfo:
    """What the axes holds, read back from its artists."""
    info = AxesInfo(run, kind, ax.get_title(), [float(v) for v in ax.get_xlim()],
                    [float(v) for v in ax.get_ylim()])
    artists = list(ax.lines) + list(ax.patches) + list(ax.collections)
    for artist in artists:
        gid = artist.get_gid()
        if not gid:
            continue
        prefix = gid.split(":", 1)[0]
        info.counts[prefix] = info.counts.get(prefix, 0) + 1
        if hasattr(artist, "get_data"):
            x, y = (np.asarray(d, dtype=float) for d in artist.get_data())
            if kind != "trajectories" and gid in ("v_min", "stuck_threshold", "contact"):
                x = np.asarray(ax.get_xlim())
            entry: dict[str, Any] = {"n": int(len(x))}
            if len(x):
                entry.update(x=[float(np.nanmin(x)), float(np.nanmax(x))],
                             y=[float(np.nanmin(y)), float(np.nanmax(y))])
            info.artists[gid] = entry
        elif hasattr(artist, "get_extents") and gid != "potential":
            info.artists.setdefault(gid, {"n": 0})["n"] += 1
    return info
