"""Printing: the human-readable run summary and the one-line error format."""

from __future__ import annotations

import sys
from collections.abc import Mapping
from typing import Any, TextIO

EXIT_BAD_INPUT = 2
PROG = "apf-multi"


def one_line(text: str) -> str:
    """``text`` with its line breaks and control characters made visible, on one line."""
    return " ".join(text.split("\n")).replace("\r", "\\r").replace("\0", "\\0")


def error_line(exc: BaseException | str) -> str:
    return f"{PROG}: error: {one_line(str(exc))}"


def _m(value: float | None, digits: int = 2) -> str:
    return "n/a" if value is None else f"{value:.{digits}f} m"


def print_summary(summary: Mapping[str, Any], out: TextIO | None = None) -> None:
    """A run summary as text (to ``out``, default the current stdout). ``None`` values (a
    bag that lacks what a metric needs) print as ``n/a`` with the reason under ``sources``."""
    out = sys.stdout if out is None else out
    sources = summary.get("sources") or {}

    def origin(key: str) -> str:
        where = sources.get(key)
        return f" ({where})" if where and not str(where).startswith(("bag", "run")) else ""

    sup = summary["supervisor"]
    sup_text = "unknown" if sup is None else "on" if sup else "off"
    print(f"scenario {one_line(str(summary['scenario']))}  supervisor {sup_text}"
          f"{origin('supervisor')}  sim {summary['sim_time']:.2f} s  wall "
          f"{summary['wall_time']:.3f} s", file=out)
    collisions = summary["collisions"]
    boosts = summary.get("boosts", 0)
    lm = summary["local_minimum"]
    print(f"collisions {'n/a' if collisions is None else collisions}  min separation "
          f"{_m(summary['min_separation'])}  local minimum "
          f"{'n/a' if lm is None else 'yes' if lm else 'no'}  boosts "
          f"{'n/a' if boosts is None else boosts}{origin('boosts')}", file=out)
    for dead in summary.get("deadlocks") or []:
        print(f"deadlock: {', '.join(dead['robots'])} stuck together "
              f"{dead['start']:.1f}-{dead['end']:.1f} s", file=out)
    for name, r in summary["robots"].items():
        ttg = ("not reached" if not r["reached"] else f"reached at {r['time_to_goal']:.2f} s")
        if r["reached"] is None:
            ttg = "goal unknown"
        stuck = ", ".join(f"{a:.1f}-{b:.1f} s" for a, b in r["stuck_intervals"]) or "never"
        print(f"  {name}{' (master)' if r['master'] else ''}: {ttg}, path "
              f"{r['path_length']:.1f} m, final distance {_m(r['final_distance_to_goal'])}, "
              f"min clearance {_m(r['min_obstacle_clearance'])}, stuck {stuck}", file=out)
    cut = summary.get("cut_short")
    if cut:
        print(f"cut short: the recording ends at {cut['ends_at']:.2f} s ({cut['reason']})",
              file=out)
