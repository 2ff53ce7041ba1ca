"""Sweep speed, side by side in one run: old code against current, pool against Dask,
the headless core against ir-sim. A script that prints ratios, not a timed test.

    python benchmarks/bench_sweep.py [--family door] [--seeds 100] [--workers N]
        [--old fd64105] [--repeat 1] [--skip old,strategies,engines,irsim]
        [--chunk-seeds 64] [--strategies A,B] [--irsim-venv DIR] [--robots 2,20,100]
        [--steps 500]

1. **old vs current**: ``apf-multi sweep FAMILY --strategies all --seeds N --workers W``
   with the code of commit ``--old`` (``git archive`` into a temporary folder, imported
   through ``PYTHONPATH``, same venv and dependencies) and with this checkout's, each in a
   fresh process into a fresh folder; runs/s of each, the ratio (current / old; the target
   of issue 13 is >= 10; also runs per CPU second of the process and its workers, steadier
   on a loaded machine), and whether the rows agree (every column but ``wall_time``). The
   families changed since (scale-free steps and durations: more steps a run), so it also
   prints the steps each side simulated and the ratio of steps per CPU second.
1b. **per strategy**: one sweep chunk (``--chunk-seeds`` seeds of ``--family``, stepped as
   one batch) per strategy, timed in a fresh process with the old code and the current one
   alternating (the best of ``--repeat`` each): CPU seconds of each, their ratio and
   whether the rows agree. It needs an old
   code that has ``sweep.chunks.run_chunk`` (2026-12-17 on: not fd64105, where it says so
   and goes on; compare with a later ``--old``).
2. **engines**: the current code on the local pool and on a Dask ``LocalCluster`` with the
   same worker processes (one thread each, on 127.0.0.1), same sweep: which is faster here.
3. **headless core vs ir-sim** (2.12.0, installed by this script into its own venv, not a
   dependency of the package): the same world, robots on a circle swapping sides with a
   0.02 s step, 2 / 20 / 100 robots; steps/s of each and the ratio per size. ir-sim's robots
   (diff drive, its default world settings otherwise) use its ``dash`` behaviour (straight
   to the goal) and its ``rvo`` one (reciprocal velocity obstacles: the robots avoid each
   other, as ours do); ours are the headless runner (field, control, limits, unicycle,
   trace) with the supervisor off. The old code's core is timed too (current / old).

Every timed job runs at the priority of this script (run it with ``nice -n 19`` on a shared
machine) and prints the load average: on a loaded machine the ratios hold better than the
absolute figures.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import resource
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
OLD = "fd64105"
IRSIM_VERSION = "2.12.0"
STEP = 0.02
BEHAVIOURS = ("dash", "rvo")
"""ir-sim behaviours timed: ``dash`` (straight to the goal, no avoidance: ir-sim's cheapest
step) and ``rvo`` (reciprocal velocity obstacles: robots avoid each other, as ours do)."""


def load() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "n/a"


def checkout(commit: str, into: Path) -> Path:
    """The tree of ``commit`` under ``into`` (``git archive``: no worktree to clean up)."""
    archive = subprocess.run(["git", "-C", str(REPO), "archive", "--format=tar", commit],
                             check=True, capture_output=True).stdout
    into.mkdir(parents=True)
    tar_path = into.with_suffix(".tar")
    tar_path.write_bytes(archive)
    with tarfile.open(tar_path) as tar:
        tar.extractall(into, filter="data")
    tar_path.unlink()
    return into


NEUTRAL = Path(tempfile.gettempdir())
"""Where the timed processes start: ``python -c`` and ``-m`` put their working directory
first on ``sys.path``, so started in a checkout they would import that checkout's code."""


def env_for(code: Path) -> dict[str, str]:
    """An environment in which ``import apf_multi`` is the package under ``code`` (for a
    process started in :data:`NEUTRAL`)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(code), *filter(None, [env.get("PYTHONPATH")])])
    return env


def which_code(env: dict[str, str]) -> str:
    return subprocess.run([sys.executable, "-c", "import apf_multi; print(apf_multi.__file__)"],
                          env=env, check=True, capture_output=True, text=True,
                          cwd=NEUTRAL).stdout.strip()


def rows_of(out: Path) -> list[tuple[str, ...]]:
    with (out / "results.csv").open(newline="") as fh:
        return sorted(tuple(v for k, v in r.items() if k != "wall_time")
                      for r in csv.DictReader(fh))


def differing_columns(a: Path, b: Path) -> dict[str, int]:
    """Per column (wall_time aside), how many runs of ``a`` and ``b`` differ in it."""
    def by_key(out: Path) -> dict[tuple[str, ...], dict[str, str]]:
        with (out / "results.csv").open(newline="") as fh:
            return {(r["family"], r["n"], r["strategy"], r["seed"]): r
                    for r in csv.DictReader(fh)}

    rows_a, rows_b = by_key(a), by_key(b)
    counts: dict[str, int] = {}
    for key in rows_a.keys() & rows_b.keys():
        for column, value in rows_a[key].items():
            if column != "wall_time" and rows_b[key][column] != value:
                counts[column] = counts.get(column, 0) + 1
    return dict(sorted(counts.items(), key=lambda kv: -kv[1]))


STEPS_OF_ROWS = r"""
import csv, sys
from apf_multi.core.families import generate
from apf_multi.core.scenario import parse_scenario

steps, total = {}, 0
with open(sys.argv[1], newline="") as fh:
    for r in csv.DictReader(fh):
        key = (r["family"], r["n"], r["seed"], r["strategy"])
        if key not in steps:
            data = generate(r["family"], n=int(r["n"]), seed=int(r["seed"]),
                            strategy=r["strategy"])
            steps[key] = parse_scenario(data).step
        total += round(float(r["sim_time"]) / steps[key])
print(total)
"""
"""Prints the steps simulated by the runs of a ``results.csv`` (each run's ``sim_time`` over
its scenario's step, the scenario made by the code imported)."""


def simulated_steps(code: Path, out: Path) -> int:
    """Steps the runs of a sweep into ``out`` simulated, by the code under ``code`` (its
    family generator and scenario parser: the old code's steps are its own)."""
    proc = subprocess.run([sys.executable, "-c", STEPS_OF_ROWS, str(out / "results.csv")],
                          env=env_for(code), check=True, capture_output=True, text=True,
                          cwd=NEUTRAL)
    return int(proc.stdout.strip())


def children_cpu() -> float:
    """CPU seconds (user + system) of every finished child process so far (a sweep's pool
    workers are counted in its own process once it has waited for them)."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def cli_sweep(code: Path, family: str, seeds: int, workers: int, out: Path
              ) -> tuple[float, float]:
    """Wall time and CPU seconds (the process and its workers) of ``apf-multi sweep`` with
    the code under ``code`` (a fresh process)."""
    cmd = [sys.executable, "-m", "apf_multi.cli", "sweep", family, "--strategies", "all",
           "--seeds", str(seeds), "--workers", str(workers), "--out", str(out)]
    cpu0, began = children_cpu(), time.perf_counter()
    proc = subprocess.run(cmd, env=env_for(code), capture_output=True, text=True,
                          cwd=out.parent)
    wall, cpu = time.perf_counter() - began, children_cpu() - cpu0
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr}")
    return wall, cpu


# ---------------------------------------------------------------------------------------
# 1. old vs current


def old_vs_current(args: argparse.Namespace, tmp: Path, old_code: Path) -> None:
    print(f"\n== 1. the same sweep, code of {args.old} vs current: {args.family}, "
          f"{args.seeds} seeds x all strategies, {args.workers} workers")
    imported = {name: which_code(env_for(code)) for name, code in
                (("old", old_code), ("current", REPO))}
    print(f"   old code: {imported['old']}\n   current:  {imported['current']}")
    if not imported["old"].startswith(str(old_code)):
        raise SystemExit("the old code is not the one imported: " + imported["old"])
    best: dict[str, float] = {}
    best_cpu: dict[str, float] = {}
    outs: dict[str, Path] = {}
    codes = {"old": old_code, "current": REPO}
    for i in range(args.repeat):
        for name, code in (("old", old_code), ("current", REPO)):
            out = tmp / f"sweep_{name}_{i}" / "out"
            out.parent.mkdir()
            wall, cpu = cli_sweep(code, args.family, args.seeds, args.workers, out)
            runs = len(rows_of(out))
            print(f"   {name:8s} run {i + 1}: {runs} runs in {wall:6.1f} s = "
                  f"{runs / wall:6.2f} runs/s, {cpu:6.1f} CPU s   (load {load()})")
            if wall < best.get(name, float("inf")):
                best[name], outs[name] = wall, out
            best_cpu[name] = min(best_cpu.get(name, float("inf")), cpu)
    same = rows_of(outs["old"]) == rows_of(outs["current"])
    differ = differing_columns(outs["old"], outs["current"])
    runs = {name: len(rows_of(out)) for name, out in outs.items()}  # all strategies of each
    rate = {name: runs[name] / best[name] for name in outs}
    cpu_rate = {name: runs[name] / best_cpu[name] for name in outs}
    print(f"   old {rate['old']:.2f} runs/s, current {rate['current']:.2f} runs/s: current / "
          f"old = {rate['current'] / rate['old']:.2f}x runs per wall second (target >= 10x), "
          f"{cpu_rate['current'] / cpu_rate['old']:.2f}x runs per CPU second (the steadier "
          f"figure on a loaded machine)")
    steps = {name: simulated_steps(codes[name], out) for name, out in outs.items()}
    step_rate = {name: steps[name] / best_cpu[name] for name in outs}
    print(f"   simulated steps: old {steps['old']} ({steps['old'] / runs['old']:.0f} a run), "
          f"current {steps['current']} ({steps['current'] / runs['current']:.0f} a run; the "
          f"families' steps and durations changed since): current / old = "
          f"{step_rate['current'] / step_rate['old']:.2f}x steps per CPU second")
    print(f"   rows equal (all columns but wall_time): {'yes' if same else 'NO'}"
          + ("" if same else " (rows differing per column: "
             + ", ".join(f"{c} {k}" for c, k in differ.items()) + ")"))


# ---------------------------------------------------------------------------------------
# 1b. one chunk per strategy, old vs current

CHUNK_TIMER = r"""
import json, sys, time
from apf_multi.sweep.chunks import Chunk, robot_count, run_chunk

family, strategy, seeds = sys.argv[1], sys.argv[2], int(sys.argv[3])
chunk = Chunk(family, robot_count(family, None), strategy, tuple(range(seeds)))
cpu0 = time.process_time()
rows = run_chunk(chunk)
cpu = time.process_time() - cpu0
print(json.dumps({"cpu": cpu, "rows": [{k: v for k, v in r.items() if k != "wall_time"}
                                       for r in rows]}))
"""
"""Times one sweep chunk (its runs stepped as one batch) in a fresh process: CPU seconds of
:func:`apf_multi.sweep.chunks.run_chunk` and the rows (``wall_time`` aside)."""


def per_strategy(args: argparse.Namespace, old_code: Path) -> None:
    """One chunk of ``--chunk-seeds`` seeds per strategy, old code and current alternating
    (fresh processes): where a change of the core gains and where not. Needs an old code
    with ``sweep.chunks.run_chunk`` (2026-12-17 on), so not fd64105."""
    from apf_multi.sweep import strategy_names

    print(f"\n== 1b. one chunk per strategy, code of {args.old} vs current: {args.family}, "
          f"seeds 0-{args.chunk_seeds - 1} as one batch, CPU s of run_chunk")
    probe = subprocess.run([sys.executable, "-c", "import apf_multi.sweep.chunks as c; "
                            "c.run_chunk, c.robot_count"], env=env_for(old_code),
                           capture_output=True, text=True, cwd=NEUTRAL)
    if probe.returncode != 0:
        print(f"   skipped: the code of {args.old} has no sweep.chunks.run_chunk "
              f"(compare with a later --old)")
        return
    for strategy in args.strategies or strategy_names():
        timed: dict[str, dict[str, Any]] = {}
        for _ in range(args.repeat):
            for name, code in (("old", old_code), ("current", REPO)):
                proc = subprocess.run([sys.executable, "-c", CHUNK_TIMER, args.family,
                                       strategy, str(args.chunk_seeds)], env=env_for(code),
                                      capture_output=True, text=True, cwd=NEUTRAL)
                if proc.returncode != 0:
                    last = (proc.stderr.strip().splitlines() or ["?"])[-1]
                    raise SystemExit(f"the {name} code cannot time a chunk: {last}")
                result = json.loads(proc.stdout)
                if name not in timed or result["cpu"] < timed[name]["cpu"]:
                    timed[name] = result  # the best of --repeat
        old_cpu, cpu = timed["old"]["cpu"], timed["current"]["cpu"]
        same = timed["old"]["rows"] == timed["current"]["rows"]
        print(f"   {strategy:18s} old {old_cpu:6.2f} s, current {cpu:6.2f} s: "
              f"{old_cpu / cpu:5.2f}x   rows equal: {'yes' if same else 'NO'}   "
              f"(load {load()})")


# ---------------------------------------------------------------------------------------
# 2. pool vs Dask LocalCluster


def engines(args: argparse.Namespace, tmp: Path) -> None:
    from distributed import LocalCluster

    from apf_multi.core.families import FAMILIES
    from apf_multi.sweep import SweepSpec, run_sweep, strategy_names

    assert args.family in FAMILIES
    print(f"\n== 2. engines, current code: {args.family}, {args.seeds} seeds x all "
          f"strategies, {args.workers} worker processes")

    def spec(out: Path, **where: object) -> SweepSpec:
        return SweepSpec((args.family,), strategy_names(), args.seeds, out,
                         **where)  # type: ignore[arg-type]

    walls: dict[str, float] = {}
    for i in range(args.repeat):
        out = tmp / f"engine_pool_{i}"
        result = run_sweep(spec(out, workers=args.workers))
        walls["pool"] = min(walls.get("pool", float("inf")), result.elapsed)
        print(f"   pool       run {i + 1}: {result.done} runs in {result.elapsed:6.1f} s = "
              f"{result.done / result.elapsed:6.2f} runs/s   (load {load()})")
        began = time.perf_counter()
        with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                          host="127.0.0.1", dashboard_address="127.0.0.1:0") as cluster:
            started = time.perf_counter() - began
            result = run_sweep(spec(tmp / f"engine_dask_{i}",
                                    scheduler=cluster.scheduler_address))
        walls["dask"] = min(walls.get("dask", float("inf")), result.elapsed + started)
        print(f"   dask local run {i + 1}: {result.done} runs in {result.elapsed:6.1f} s "
              f"+ {started:.1f} s cluster start = "
              f"{result.done / (result.elapsed + started):6.2f} runs/s   (load {load()})")
    faster = "pool" if walls["pool"] <= walls["dask"] else "Dask LocalCluster"
    print(f"   pool / Dask wall time = {walls['pool'] / walls['dask']:.2f} "
          f"(below 1: the pool is faster); faster here: {faster}")


# ---------------------------------------------------------------------------------------
# 3. headless core vs ir-sim on robots swapping sides on a circle


def circle(n: int) -> tuple[float, float, float]:
    """Circle radius (m) for ``n`` robots of radius 0.2 m about 1.5 m apart, the centre."""
    radius = max(3.0, 1.5 * n / (2 * 3.141592653589793))
    return radius, radius + 2.0, radius + 2.0


CORE_TIMER = r"""
import json, math, sys, time
from apf_multi.core.runner import run
from apf_multi.core.scenario import parse_scenario

n, steps, step, radius, cx, cy, _ = json.loads(sys.argv[1])
robots = []
for i in range(n):  # as ir-sim's 'circle' distribution: start at angle i, goal opposite
    th = 2 * math.pi * i / n
    robots.append({"name": f"robot{i + 1}",
                   "start": [cx + radius * math.cos(th), cy + radius * math.sin(th), th - math.pi],
                   "goal": [cx - radius * math.cos(th), cy - radius * math.sin(th)]})
data = {"name": f"circle{n}", "step": step, "duration": steps * step,
        "gains": {"k_att": 1.0, "eta_obstacle": 1.0, "rho0_obstacle": 1.0, "eta_robot": 1.0,
                  "rho0_robot": 1.0},
        "control": {"k_v": 0.5, "k_w": 2.0, "goal_tolerance": 0.1},
        "defaults": {"radius": 0.2, "v_max": 1.0, "w_max": 2.0, "a_max": 2.0,
                     "alpha_max": 4.0},
        "robots": robots, "obstacles": [], "supervisor": {"enabled": False}}
scenario = parse_scenario(data, "<circle>")
run(scenario, supervisor=False, max_steps=20, stop_when_arrived=False)  # warm up
best, total, reps = math.inf, 0.0, 0
while reps < 3 and (reps == 0 or total < 3.0):  # best of 3, or of what fits in ~3 s
    began = time.perf_counter()
    run(scenario, supervisor=False, max_steps=steps, stop_when_arrived=False)
    took = time.perf_counter() - began
    best, total, reps = min(best, took), total + took, reps + 1
print(json.dumps({"steps_per_s": steps / best}))
"""

IRSIM_TIMER = r"""
import json, math, sys, time, tempfile, os
import irsim

n, steps, step, radius, cx, cy, behavior = json.loads(sys.argv[1])
extra = ", vxmax: 1.0, vymax: 1.0, acce: 2.0" if behavior == "rvo" else ""
world = f'''
world:
  height: {2 * cy}
  width: {2 * cx}
  step_time: {step}
  sample_time: {step}
robot:
  - number: {n}
    distribution: {{name: 'circle', radius: {radius}, center: [{cx}, {cy}, 0]}}
    kinematics: {{name: 'diff'}}
    shape: {{name: 'circle', radius: 0.2}}
    vel_max: [1.0, 2.0]
    behavior: {{name: '{behavior}'{extra}}}
    goal_threshold: 0.1
'''
with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as fh:
    fh.write(world)
env = irsim.make(fh.name, display=False, disable_all_plot=True, log_level="WARNING")
for _ in range(20):  # warm up
    env.step()
env.reset()
best, total, reps = math.inf, 0.0, 0
while reps < 3 and (reps == 0 or total < 3.0):  # best of 3, or of what fits in ~3 s
    env.reset()
    began = time.perf_counter()
    for _ in range(steps):
        env.step()
    took = time.perf_counter() - began
    best, total, reps = min(best, took), total + took, reps + 1
os.unlink(fh.name)
print(json.dumps({"steps_per_s": steps / best, "robots": len(env.robot_list),
                  "version": irsim.__version__}))
"""


def irsim_python(venv: Path) -> Path:
    """The python of a venv with ir-sim ``IRSIM_VERSION`` (made on first use)."""
    python = venv / "bin" / "python"
    probe = [str(python), "-c", "import irsim; print(irsim.__version__)"]
    if python.exists() and subprocess.run(
            probe, capture_output=True, text=True, env=irsim_env()
            ).stdout.strip().splitlines()[-1:] == [IRSIM_VERSION]:
        return python
    print(f"   installing ir-sim {IRSIM_VERSION} into {venv} (once)", flush=True)
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    subprocess.run([str(python), "-m", "pip", "install", "-q", "--disable-pip-version-check",
                    f"ir-sim=={IRSIM_VERSION}"], check=True)
    return python


def irsim_env() -> dict[str, str]:
    """ir-sim's own venv, headless: none of this checkout's PYTHONPATH, matplotlib on Agg."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["MPLBACKEND"] = "Agg"
    return env


def timed(python: str | Path, script: str, params: list, env: dict[str, str]) -> dict:
    proc = subprocess.run([str(python), "-c", script, json.dumps(params)], env=env,
                          capture_output=True, text=True, cwd=NEUTRAL)
    if proc.returncode != 0:
        raise SystemExit(f"timing failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def core_vs_irsim(args: argparse.Namespace, old_code: Path | None) -> None:
    python = irsim_python(args.irsim_venv)
    print(f"\n== 3. headless core vs ir-sim {IRSIM_VERSION}: robots on a circle swap "
          f"sides, {STEP} s step, {args.steps} steps from the start (best of up to 3)")
    print(f"   {'robots':>6}  {'core steps/s':>12}  {'x real time':>11}  "
          + "".join(f"{'ir-sim ' + b:>11}  {'core / it':>9}  " for b in BEHAVIOURS)
          + (f"{'old core':>9}  {'cur / old':>9}" if old_code else ""))
    for n in args.robots:
        params = [n, args.steps, STEP, *circle(n)]
        ours = timed(sys.executable, CORE_TIMER, [*params, None], env_for(REPO))["steps_per_s"]
        line = f"   {n:>6}  {ours:>12.0f}  {ours * STEP:>11.0f}  "
        for behaviour in BEHAVIOURS:
            theirs = timed(python, IRSIM_TIMER, [*params, behaviour], irsim_env())
            assert theirs["robots"] == n and theirs["version"] == IRSIM_VERSION, theirs
            line += f"{theirs['steps_per_s']:>11.0f}  {ours / theirs['steps_per_s']:>8.1f}x  "
        if old_code is not None:
            old = timed(sys.executable, CORE_TIMER, [*params, None],
                        env_for(old_code))["steps_per_s"]
            line += f"{old:>9.0f}  {ours / old:>8.2f}x"
        print(line + f"   (load {load()})", flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--family", default="door")
    parser.add_argument("--seeds", type=int, default=100)
    parser.add_argument("--workers", type=int, default=None,
                        help="processes (default: all cores)")
    parser.add_argument("--old", default=OLD, help=f"commit to compare with (default {OLD})")
    parser.add_argument("--repeat", type=int, default=1,
                        help="runs of each sweep, alternating; the best counts")
    parser.add_argument("--skip", default="",
                        help="comma-separated: old, strategies, engines, irsim")
    parser.add_argument("--chunk-seeds", type=int, default=64,
                        help="seeds of the chunk each strategy is timed on (section 1b)")
    parser.add_argument("--strategies", default="",
                        help="comma-separated: the strategies of section 1b (default: all)")
    parser.add_argument("--irsim-venv", type=Path,
                        default=Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
                        / "apf_multi" / f"irsim-{IRSIM_VERSION}-venv")
    parser.add_argument("--robots", default="2,20,100")
    parser.add_argument("--steps", type=int, default=250, help="steps per timed run")
    args = parser.parse_args(argv)
    from apf_multi.sweep import available_cores

    args.workers = args.workers or available_cores()
    args.robots = [int(x) for x in args.robots.split(",")]
    args.strategies = [x.strip() for x in args.strategies.split(",") if x.strip()]
    skip = {s.strip() for s in args.skip.split(",") if s.strip()}
    print(f"python {platform.python_version()} on {platform.machine()}, {os.cpu_count()} "
          f"cores, load {load()}")
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp_name:
        tmp = Path(tmp_name)
        needs_old = not {"old", "strategies", "irsim"} <= skip
        old_code = checkout(args.old, tmp / "old") if needs_old else None
        if "old" not in skip:
            assert old_code is not None
            old_vs_current(args, tmp, old_code)
        if "strategies" not in skip:
            assert old_code is not None
            per_strategy(args, old_code)
        if "engines" not in skip:
            engines(args, tmp)
        if "irsim" not in skip:
            core_vs_irsim(args, old_code)
    return 0


if __name__ == "__main__":
    sys.exit(main())
