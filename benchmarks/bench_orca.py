"""An outside baseline: the scenario families in ir-sim with its RVO behaviour, beside ours.

    python benchmarks/bench_orca.py [--families all] [--seeds 12] [--workers N]
        [--strategies vortex_follow,paper] [--irsim-venv DIR] [--out results/orca]

Every (family, seed) of :mod:`apf_multi.core.families` (the paper's ``case1``/``case2`` rows
included) runs twice: with our strategies, by :func:`apf_multi.sweep.run_sweep` (the sweep of
``apf-multi sweep``, the runs of README's table), and in ir-sim 2.12 (installed by this
script into its own venv, as ``bench_sweep.py`` does: not a dependency of the package) with
its ``rvo`` behaviour on every robot. Both are scored by the same code: the ir-sim run's
samples become a :class:`~apf_multi.core.trace.Trace`, summarised by
:func:`apf_multi.core.metrics.summarize` against the scenario's own geometry and turned into
a ``results.csv`` row by the sweep's row function, so *success* (every robot within
``control.goal_tolerance`` of its goal before the duration), *collision* (any robot disc
overlapping an obstacle or another robot's disc, at any sample) and *time to goal* (when the
last robot arrived) mean the same on both sides. Rates get 95 % Wilson intervals, time to
goal a 95 % Student-t interval (:func:`apf_multi.sweep.summarize_rows`).

The conversion (:func:`irsim_world`), scenario -> ir-sim world:

- every robot: ``kinematics: diff`` (ours are unicycles too), ``shape: circle`` of its
  radius, ``vel_max [v_max, w_max]``, ``vel_min [-v_max, -w_max]``, ``acce [a_max,
  alpha_max]`` (ir-sim clips each step's command to these), start pose, goal,
  ``goal_threshold`` = our ``goal_tolerance``; ``behavior: rvo`` with ``vxmax = vymax =
  v_max``, ``mode: rvo``, ``factor: 1``, ``neighbor_threshold`` = ``rho0_robot`` + the
  largest robot radius + the largest circle radius (RVO considers every disc whose centre is
  that close: every disc our field feels; ir-sim's default is 3 m whatever the size) and
  ``acce`` (the half-width of RVO's velocity grid, a velocity change per step, not per
  second) = ``a_max * step`` but at least two cells of ir-sim's fixed 0.05 m/s grid;
- every circle obstacle: an ir-sim ``circle`` (RVO: a static disc, inside the neighbour
  threshold);
- every polygon (walls, boxes, furniture): a closed ``linestring`` of its outline. ir-sim's
  RVO treats a ``polygon``/``rectangle`` obstacle as the disc around it (centroid and
  circumscribed radius: a 40 m wall would be a 20 m disc closing the door), and a
  ``linestring`` as line segments with their own velocity-obstacle cones, which it always
  considers (no distance threshold). So static obstacles are *not* ignored: walls through
  their segments, circles as discs;
- the world: ``step_time`` = the scenario's step, ``collision_mode: unobstructed`` (ir-sim
  does not stop a robot that touches something; our simulator does not either, and the
  metric counts the contact), bounds around everything.

Where it cannot map, or maps loosely (said in README too):

- ir-sim's RVO is the sampling RVO of RVO_Py_MAS (a 0.05 m/s grid of velocities around the
  current one, the one nearest the goal velocity outside every cone, else a penalty on time
  to collision), *not* ORCA's linear program; the cones have an infinite time horizon;
- ir-sim inflates every disc by a fixed 0.1 m in RVO (``radius_extend``): for a 0.2 m robot
  that is half its radius, for a 2 m one 5 %;
- its diff conversion turns at most 1.5 rad/s toward the chosen velocity (its own
  ``vel_world2diff`` default, whatever ``vel_max``) and never reverses;
- a robot that arrives is frozen where it is (``stop_flag``): ours brake and stay; either
  way it stays in the world as an obstacle for the others;
- there is no paper boost or escape strategy: RVO avoids collisions, it does not plan, so a
  wall between a robot and its goal (door, U-trap) is a local minimum for it too;
- the run ends as ours do in a sweep: all arrived, the duration, or every robot under way
  stuck for ``DEADLOCK_HOLD`` s (:class:`apf_multi.core.supervisor.DeadlockWatch`, same
  parameters).

The same file is the worker: ``IRSIM_PYTHON bench_orca.py --worker`` takes jobs (scenario
data as JSON lines) on stdin, runs each in ir-sim and writes its samples to an npz file; it
imports ``apf_multi.core`` (pure numpy) from this checkout through ``PYTHONPATH``. Jobs go
to whichever worker is free.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench_sweep import IRSIM_VERSION, NEUTRAL, irsim_env, irsim_python, load

REPO = Path(__file__).resolve().parents[1]
DEFAULT_VENV = (Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "apf_multi"
                / f"irsim-{IRSIM_VERSION}-venv")
"""bench_sweep.py's ir-sim venv (same version): one install serves both scripts."""
IRSIM_LABEL = "irsim-rvo"
RVO_GRID = 0.05
"""ir-sim's RVO velocity grid spacing (m/s, ``reciprocal_vel_obs._axis_candidates``)."""
RVO_BUFFER = 0.1
"""ir-sim's fixed inflation of every disc in RVO (m, ``ObjectBase.radius_extend``)."""


# ---------------------------------------------------------------------------------------
# the conversion (pure: runs in either venv)


def irsim_world(scenario: Any, window: float = 2.0) -> dict[str, Any]:
    """The ir-sim 2.12 world (YAML data) of a parsed :class:`Scenario` (see the module
    docstring for each key and what it cannot carry over); ``window``: the half-width of
    RVO's velocity grid around the current velocity, in ``v_max`` (2: every velocity the
    robot may have, as ORCA chooses from)."""
    robots = scenario.robots
    obstacles = scenario.obstacles
    circles = [(tuple(map(float, c)), float(r))
               for c, r in zip(obstacles.circle_centers, obstacles.circle_radii, strict=True)]
    polygons = [[[float(x), float(y)] for x, y in p] for p in obstacles.polygons()]
    largest_disc = max((r for _, r in circles), default=0.0)
    threshold = (scenario.gains.rho0_robot + max(r.radius for r in robots) + largest_disc)
    points = ([r.start[:2] for r in robots] + [r.goal for r in robots]
              + [v for p in polygons for v in p])
    margin = 2.0 * max(r.radius for r in robots) + 1.0
    xs = [p[0] for p in points] + [c[0] - r for c, r in circles] + [c[0] + r for c, r in circles]
    ys = [p[1] for p in points] + [c[1] - r for c, r in circles] + [c[1] + r for c, r in circles]
    x0, y0 = min(xs) - margin, min(ys) - margin
    world = {"height": max(ys) + margin - y0, "width": max(xs) + margin - x0,
             "offset": [x0, y0], "step_time": scenario.step, "sample_time": scenario.step,
             "collision_mode": "unobstructed"}
    tol = scenario.control.goal_tolerance
    robot_list = [{
        "number": 1,
        "kinematics": {"name": "diff"},
        "shape": {"name": "circle", "radius": r.radius},
        "state": [r.start[0], r.start[1], r.start[2]],
        "goal": [r.goal[0], r.goal[1], 0.0],
        "vel_max": [r.v_max, r.w_max],
        "vel_min": [-r.v_max, -r.w_max],
        "acce": [r.a_max, r.alpha_max],
        "goal_threshold": tol,
        "behavior": {"name": "rvo", "vxmax": r.v_max, "vymax": r.v_max,
                     "acce": max(window * r.v_max, 2.0 * RVO_GRID), "factor": 1.0,
                     "mode": "rvo", "neighbor_threshold": threshold},
    } for r in robots]
    obstacle_list = [{"number": 1, "shape": {"name": "circle", "radius": radius},
                      "state": [c[0], c[1], 0.0]} for c, radius in circles]
    obstacle_list += [{"number": 1, "shape": {"name": "linestring",
                                              "vertices": [*p, p[0]]},
                       "state": [0.0, 0.0, 0.0]} for p in polygons]
    return {"world": world, "robot": robot_list, "obstacle": obstacle_list}


def obstacles_count(scenario: Any) -> int:
    """Obstacles of the scenario (each one ir-sim object)."""
    return int(scenario.obstacles.n_circles + scenario.obstacles.n_polygons)


# ---------------------------------------------------------------------------------------
# the worker (ir-sim's venv)


def run_in_irsim(data: dict[str, Any], hold: float, window: float, workdir: Path
                 ) -> dict[str, Any]:
    """Run scenario ``data`` in ir-sim until all arrived, the duration or a deadlock
    (``hold`` s); its samples as arrays (t, pose, v, w) and how it ended."""
    import irsim
    import numpy as np
    import yaml

    from apf_multi.core.scenario import parse_scenario
    from apf_multi.core.supervisor import DeadlockWatch

    scenario = parse_scenario(data, f"<{data['name']}>")
    world_file = workdir / f"{data['name']}.yaml"
    world_file.write_text(yaml.safe_dump(irsim_world(scenario, window), sort_keys=False),
                          encoding="utf-8")
    env = irsim.make(str(world_file), display=False, disable_all_plot=True,
                     log_level="ERROR")
    robots = env.robot_list
    names = scenario.names
    if len(robots) != len(names):
        raise RuntimeError(f"{data['name']}: ir-sim made {len(robots)} robots, not "
                           f"{len(names)}")
    goals = scenario.goals
    tol = scenario.control.goal_tolerance
    v_max = scenario.limits.v_max
    watch = DeadlockWatch(scenario.stuck, v_max, scenario.supervisor.d_min, hold)
    steps = int(round(scenario.duration / scenario.step))
    poses, speeds, turns = [], [], []

    def sample() -> tuple[Any, Any]:
        pose = np.array([r.state[:3, 0] for r in robots], dtype=float)
        vel = np.array([r.velocity[:2, 0] for r in robots], dtype=float)
        poses.append(pose)
        speeds.append(vel[:, 0])
        turns.append(vel[:, 1])
        return pose, np.hypot(*(pose[:, :2] - goals).T)

    pose, distance = sample()
    if not np.allclose(pose, scenario.starts, atol=1e-9):
        raise RuntimeError(f"{data['name']}: ir-sim's start poses are not the scenario's")
    if len(env.obstacle_list) != obstacles_count(scenario):
        raise RuntimeError(f"{data['name']}: ir-sim made {len(env.obstacle_list)} obstacles")
    active = distance > tol
    end = "duration"
    began = time.perf_counter()
    for k in range(1, steps + 1):
        for robot, under_way in zip(robots, active, strict=True):
            if not under_way:
                robot.stop_flag = True  # parked at its goal, still an obstacle
        env.step()
        pose, distance = sample()
        active &= distance > tol
        if not active.any():
            end = "arrived"
            break
        if watch.update(k * scenario.step, speeds[-1], distance, active):
            end = "deadlock"
            break
    env.end(0)
    return {"t": np.arange(len(poses)) * scenario.step, "pose": np.stack(poses),
            "v": np.stack(speeds), "w": np.stack(turns), "end": end,
            "wall": time.perf_counter() - began}


DONE = "bench_orca-done "
"""How a worker's stdout line starts that answers a job (ir-sim may print other lines)."""


def worker() -> int:
    """Jobs from stdin, one JSON line each (``{"job": ..., "out": path}``): run each in
    ir-sim, its samples to ``out`` (npz), then one :data:`DONE` line on stdout."""
    import numpy as np

    with tempfile.TemporaryDirectory(prefix="bench_orca_world_") as tmp:
        for line in sys.stdin:
            request = json.loads(line)
            job = request["job"]
            result = run_in_irsim(job["data"], job["hold"], job["window"], Path(tmp))
            np.savez_compressed(request["out"],
                                **{k: result[k] for k in ("t", "pose", "v", "w")})
            print(DONE + json.dumps({"end": result["end"], "wall": result["wall"]}),
                  flush=True)
    return 0


# ---------------------------------------------------------------------------------------
# the driver (this checkout's venv)


class _Summarised:
    """What the sweep's row function reads of a run: its summary."""

    def __init__(self, summary: Any) -> None:
        self._summary = summary

    def summary(self) -> Any:
        return self._summary


def our_rows(args: argparse.Namespace) -> list[dict[str, str]]:
    """Our strategies on the families and seeds: ``apf-multi sweep``'s own function, into
    a fresh folder (nothing resumed from another checkout's rows)."""
    from apf_multi.sweep import SweepSpec, read_results, run_sweep

    with tempfile.TemporaryDirectory(prefix="bench_orca_sweep_") as tmp:
        spec = SweepSpec(tuple(args.families), tuple(args.strategies), args.seeds,
                         Path(tmp) / "sweep", workers=args.workers)
        began = time.perf_counter()
        result = run_sweep(spec)
        if result.status != "complete":
            raise SystemExit(f"our sweep ended {result.status}: {result.detail}")
        print(f"   ours: {result.done} runs in {time.perf_counter() - began:.0f} s "
              f"(the runs of `{spec.command_line().replace(tmp, 'DIR')}`; load {load()})",
              flush=True)
        return read_results(result.results)


def irsim_rows(args: argparse.Namespace, python: Path) -> list[dict[str, str]]:
    """Every (family, seed) in ir-sim with RVO, on ``args.workers`` worker processes,
    scored by our summary and the sweep's row function."""
    import numpy as np

    from apf_multi.core.families import generate
    from apf_multi.core.metrics import summarize
    from apf_multi.core.scenario import parse_scenario
    from apf_multi.core.trace import Trace
    from apf_multi.sweep import COLUMNS, DEADLOCK_HOLD
    from apf_multi.sweep.chunks import _row, format_value

    jobs = [{"family": f, "seed": s, "hold": DEADLOCK_HOLD, "window": args.rvo_window,
             "data": generate(f, seed=s, strategy="none")}
            for s in range(args.seeds) for f in args.families]
    env = irsim_env()
    env["PYTHONPATH"] = str(REPO)  # apf_multi.core (numpy only) for parsing, DeadlockWatch
    began = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bench_orca_") as tmp_name:
        tmp = Path(tmp_name)
        metas = dispatch(jobs, python, env, tmp, args.workers)
        rows = []
        for i, (job, meta) in enumerate(zip(jobs, metas, strict=True)):
            scenario = parse_scenario(job["data"], f"<{job['data']['name']}>")
            with np.load(tmp / f"run{i}.npz") as got:
                trace = Trace(scenario.names, got["t"], got["pose"], got["v"], got["w"],
                              np.zeros(len(got["t"]), dtype=bool))
            summary = summarize(trace, scenario, False, meta["wall"])
            row = _row(job["family"], job["seed"], IRSIM_LABEL, scenario,
                       _Summarised(summary))
            row["wall_time"] = meta["wall"]
            rows.append({k: format_value(row[k]) for k in COLUMNS})
    print(f"   ir-sim {IRSIM_VERSION} rvo: {len(rows)} runs in "
          f"{time.perf_counter() - began:.0f} s on {args.workers} processes (load {load()})",
          flush=True)
    return rows


def dispatch(jobs: list[dict[str, Any]], python: Path, env: dict[str, str], tmp: Path,
             workers: int) -> list[dict[str, Any]]:
    """Run ``jobs`` on ``workers`` ir-sim worker processes, each taking the next job when
    it is free (run times differ 100-fold); job ``i``'s samples in ``tmp/run{i}.npz``, its
    ``{"end", "wall"}`` in the returned list (job order)."""
    import queue
    import threading

    todo: queue.Queue[int] = queue.Queue()
    for i in range(len(jobs)):
        todo.put(i)
    metas: list[dict[str, Any] | None] = [None] * len(jobs)
    failures: list[str] = []
    procs = []

    def serve(k: int) -> None:
        log = tmp / f"worker{k}.log"
        with log.open("w", encoding="utf-8") as err:
            proc = subprocess.Popen([str(python), str(Path(__file__).resolve()), "--worker"],
                                    env=env, cwd=NEUTRAL, stdin=subprocess.PIPE,
                                    stdout=subprocess.PIPE, stderr=err, text=True)
            procs.append(proc)
            assert proc.stdin is not None and proc.stdout is not None
            try:
                while not failures:
                    try:
                        i = todo.get_nowait()
                    except queue.Empty:
                        break
                    proc.stdin.write(json.dumps({"job": jobs[i],
                                                 "out": str(tmp / f"run{i}.npz")}) + "\n")
                    proc.stdin.flush()
                    for line in proc.stdout:
                        if line.startswith(DONE):
                            metas[i] = json.loads(line[len(DONE):])
                            break
                    else:
                        failures.append(f"worker {k} died on {jobs[i]['data']['name']}:\n"
                                        + log.read_text(encoding="utf-8")[-3000:])
            finally:
                proc.stdin.close()
                proc.wait()

    threads = [threading.Thread(target=serve, args=(k,), daemon=True)
               for k in range(max(1, min(workers, len(jobs))))]
    try:
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
    if failures:
        raise SystemExit(failures[0])
    assert all(m is not None for m in metas)
    return [m for m in metas if m is not None]


def table(summary: list[dict[str, Any]], methods: list[str]) -> str:
    """README's table: per family, each method's success and collision rates (%, 95 %
    Wilson interval) and time to goal (s, mean over successful runs, 95 % t interval)."""
    by = {(e["family"], e["strategy"]): e for e in summary}

    def pct(e: dict[str, Any], rate: str) -> str:
        return (f"{100 * e[rate]:.0f} [{100 * e[rate + '_lo']:.0f}, "
                f"{100 * e[rate + '_hi']:.0f}]")

    def mean(e: dict[str, Any]) -> str:
        m, lo, hi = e["time_to_goal"], e["time_to_goal_lo"], e["time_to_goal_hi"]
        if not math.isfinite(m):
            return "–"
        return f"{m:.0f}" if not math.isfinite(lo) else f"{m:.0f} [{lo:.0f}, {hi:.0f}]"

    lines = ["| family (robots) | method | success % | collision % | time to goal s |",
             "|---|---|---:|---:|---:|"]
    families = list(dict.fromkeys(e["family"] for e in summary))
    for family in families:
        first = True
        for method in methods:
            e = by.get((family, method))
            if e is None:
                continue
            name, first = (f"{family} ({e['n']})" if first else ""), False
            lines.append(f"| {name} | {method} | {pct(e, 'success')} | "
                         f"{pct(e, 'collision')} | {mean(e)} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--families", default="all",
                        help="comma-separated, or all (the generated ones and case1, case2)")
    parser.add_argument("--seeds", type=int, default=12, help="seeds 0..N-1 per family")
    parser.add_argument("--strategies", default="vortex_follow,paper",
                        help="ours, beside ir-sim's RVO (sweep labels)")
    parser.add_argument("--workers", type=int, default=None,
                        help="processes for each side (default: all cores)")
    parser.add_argument("--rvo-window", type=float, default=2.0,
                        help="half-width of RVO's velocity grid around the current velocity,"
                             " in v_max (default 2: every velocity the robot may have)")
    parser.add_argument("--skip-ours", action="store_true", help="ir-sim runs only")
    parser.add_argument("--irsim-venv", type=Path, default=DEFAULT_VENV)
    parser.add_argument("--out", type=Path, default=REPO / "results" / "orca")
    args = parser.parse_args(argv)
    if args.worker:
        return worker()
    from apf_multi.core.families import FAMILIES
    from apf_multi.sweep import available_cores, parse_names, strategy_names, write_reports

    args.families = list(parse_names(args.families, FAMILIES, "family"))
    args.strategies = list(parse_names(args.strategies, strategy_names(), "strategy"))
    args.workers = args.workers or available_cores()
    if args.seeds < 1:
        raise SystemExit("--seeds must be at least 1")
    print(f"python {platform.python_version()}, {os.cpu_count()} cores, load {load()}; "
          f"{len(args.families)} families x {args.seeds} seeds; ours: "
          f"{', '.join(args.strategies)}; ir-sim {IRSIM_VERSION} rvo", flush=True)
    python = irsim_python(args.irsim_venv)
    args.out.mkdir(parents=True, exist_ok=True)
    rows = ([] if args.skip_ours else our_rows(args)) + irsim_rows(args, python)
    command = "python benchmarks/bench_orca.py " + " ".join(
        argv if argv is not None else sys.argv[1:])
    summary = write_reports(rows, args.out, command=command.strip())
    write_rows(rows, args.out / "results.csv")
    print(f"\n{table(summary, [*args.strategies, IRSIM_LABEL])}\n")
    print(f"(rows: {args.out / 'results.csv'}; every rate with deadlock/timeout split: "
          f"{args.out / 'results.md'}; load at the end {load()})")
    return 0


def write_rows(rows: list[dict[str, str]], path: Path) -> None:
    import csv

    from apf_multi.sweep import COLUMNS

    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)


if __name__ == "__main__":
    sys.exit(main())
