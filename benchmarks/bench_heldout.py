"""Held-out evaluation: every strategy on hand-written scenes the family generator did not make.

``benchmarks/heldout/*.yaml`` are written by hand (see each file's header): the paper's
cases, narrow corridors, mixed-size fleets, weak brakes, 16-50 robot crowds, 5 Hz control,
long walls with doors (10-150 m), cups 2-15 m deep, small robots in furnished rooms with
goals near walls, crossing traffic. Most carry no gains (the scale-free defaults apply).
Every strategy change is judged here, on geometry nobody tuned for.

    python benchmarks/bench_heldout.py [--strategies a,b|all] [--scenes GLOB] [--workers N]
                                       [--json FILE]

prints one row per scene and strategy (``paper-ungoverned``: ``paper`` with ``governor:
false``, the paper's rule as written; the others with the braking governor, the default):
robots arrived, collisions, deadlocks (groups stuck together).
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import sys
import time
import warnings
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "benchmarks" / "heldout"
PAPER = (ROOT / "config" / "case1.yaml", ROOT / "config" / "case2.yaml")


def scene_paths(pattern: str = "*") -> list[Path]:
    """The paper's two case files, then the held-out scenes matching ``pattern``."""
    paths = [p for p in PAPER if p.match(f"{pattern}.yaml") or pattern == "*"]
    return paths + sorted(SCENES.glob(f"{pattern}.yaml"))


def strategy_names() -> list[str]:
    """The sweep's labels: every registered strategy (governor on) and paper-ungoverned."""
    from apf_multi.sweep import strategy_names as labels

    return list(labels())


def run_scene(job: tuple[str, str]) -> dict:
    """One scene under one strategy (``none``: supervisor off) -> its outcome."""
    from apf_multi.core.families import strategy_label
    from apf_multi.core.metrics import summarize
    from apf_multi.core.runner import run
    from apf_multi.core.scenario import load_scenario

    path, strategy = job
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = load_scenario(path)
    name, governor = strategy_label(strategy)
    s = replace(s, supervisor=replace(s.supervisor, strategy=name, enabled=name != "none",
                                      values={**s.supervisor.values, "governor": governor}))
    began = time.perf_counter()
    r = run(s)
    m = summarize(r.trace, s, r.supervisor, r.wall_time).to_dict()
    robots = m["robots"].values()
    reached = sum(x["reached"] for x in robots)
    return {
        "scene": Path(path).stem, "strategy": strategy, "robots": len(s.robots),
        "reached": reached, "success": reached == len(s.robots),
        "collisions": m["collisions"], "deadlocks": m["deadlocks"],
        "local_minimum": m["local_minimum"],
        "makespan": max(x["time_to_goal"] for x in robots) if reached == len(s.robots)
        else None,
        "sim_time": m["sim_time"], "duration": s.duration,
        "min_clearance": min((x["min_obstacle_clearance"] for x in robots
                              if x["min_obstacle_clearance"] is not None), default=None),
        "min_separation": m["min_separation"], "warnings": list(s.warnings),
        "wall": time.perf_counter() - began,
    }


def table(rows: list[dict], strategies: list[str]) -> str:
    """A scene x strategy grid: ``arrived/n`` (``!k`` collisions, ``Dk`` deadlocks)."""
    scenes = list(dict.fromkeys(r["scene"] for r in rows))
    by = {(r["scene"], r["strategy"]): r for r in rows}
    out = ["| scene | " + " | ".join(strategies) + " |", "|---|" + "---:|" * len(strategies)]
    for scene in scenes:
        cells = []
        for st in strategies:
            r = by.get((scene, st))
            if r is None:
                cells.append("")
                continue
            cell = f"{r['reached']}/{r['robots']}"
            if r["collisions"]:
                cell += f" !{r['collisions']}"
            if r["deadlocks"]:
                cell += f" D{len(r['deadlocks'])}"
            cells.append(f"**{cell}**" if r["success"] and not r["collisions"] else cell)
        out.append(f"| {scene} | " + " | ".join(cells) + " |")
    totals = []
    for st in strategies:
        mine = [r for r in rows if r["strategy"] == st]
        ok = sum(r["success"] and not r["collisions"] for r in mine)
        hits = sum(r["collisions"] for r in mine)
        totals.append(f"{ok}/{len(mine)} ({hits} coll.)")
    out.append("| **solved, collision-free** | " + " | ".join(totals) + " |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--strategies", default="all")
    parser.add_argument("--scenes", default="*", help="glob over scene names")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--json", metavar="FILE", help="write every row as JSON")
    args = parser.parse_args(argv)
    known = strategy_names()
    strategies = known if args.strategies == "all" else args.strategies.split(",")
    bad = [s for s in strategies if s not in known]
    if bad:
        parser.error(f"unknown strategies {bad} (known: {', '.join(known)})")
    jobs = [(str(p), s) for p in scene_paths(args.scenes) for s in strategies]
    if not jobs:
        parser.error(f"no scene matches {args.scenes!r}")
    began = time.perf_counter()
    if args.workers > 1:
        with mp.get_context("fork").Pool(args.workers) as pool:
            rows = pool.map(run_scene, jobs, chunksize=1)
    else:
        rows = [run_scene(j) for j in jobs]
    print(table(rows, strategies))
    print(f"\n{len(rows)} runs in {time.perf_counter() - began:.0f} s wall (under load: "
          "not a timing)", file=sys.stderr)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1, default=lambda x: None
                                              if isinstance(x, float) and math.isnan(x)
                                              else x), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
