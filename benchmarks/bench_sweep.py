"""Sweep speed: ``--seeds`` seeds x every strategy of one family, on all cores.

    python benchmarks/bench_sweep.py [--family door] [--seeds 500] [--workers N]
                                     [--out DIR] [--profile RUNS]

Runs :func:`apf_multi.sweep.sweep_command` exactly as ``apf-multi sweep FAMILY --strategies
all --seeds N`` does (into a fresh temporary folder unless ``--out`` is given, so nothing
is resumed) and prints the wall time, runs/s, simulated steps/s, the machine's load before
and after (the machine may be shared) and whether the target (< 600 s) is met.

``--profile RUNS`` also profiles RUNS runs in this process (one core) with cProfile and
prints where the time goes, grouped by module: the field, the runner loop, the summary,
scenario generation and parsing.
"""

from __future__ import annotations

import argparse
import cProfile
import csv
import os
import platform
import pstats
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

TARGET_S = 600.0


def _load() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "n/a"


def bench(family: str, seeds: int, workers: int | None, out: Path) -> dict:
    from apf_multi.core.strategies import names
    from apf_multi.sweep import available_cores, sweep_command

    args = argparse.Namespace(family=family, strategies="all", seeds=seeds, n=None,
                              workers=workers, out=str(out))
    load_before = _load()
    began = time.perf_counter()
    code = sweep_command(args)
    wall = time.perf_counter() - began
    if code != 0:
        raise SystemExit(f"sweep failed with status {code}")
    with (out / "results.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    steps = sum(float(r["sim_time"]) for r in rows) / 0.05
    return {"family": family, "seeds": seeds, "strategies": len(names()),
            "runs": len(rows), "wall": wall, "workers": workers or available_cores(),
            "steps": steps, "cpu_in_runs": sum(float(r["wall_time"]) for r in rows),
            "load_before": load_before, "load_after": _load()}


def profile(family: str, runs: int) -> None:
    from apf_multi.core.strategies import names
    from apf_multi.sweep import run_one

    jobs = [(seed, s) for seed in range(runs) for s in names()][:runs]
    prof = cProfile.Profile()
    prof.enable()
    for seed, strategy in jobs:
        run_one(family, None, seed, strategy)
    prof.disable()
    stats = pstats.Stats(prof)
    total = stats.total_tt
    by_module: dict[str, float] = defaultdict(float)
    for (filename, _, _), (_, _, tottime, _, _) in stats.stats.items():
        name = Path(filename).name if "apf_multi" in filename else (
            "numpy" if "numpy" in filename else ("yaml" if "yaml" in filename else
                                                 ("builtins/C" if filename == "~" else "other")))
        by_module[name] += tottime
    print(f"\nprofile of {len(jobs)} runs in one process: {total:.2f} s "
          f"({total / len(jobs) * 1000:.1f} ms/run); own time by module:")
    for name, t in sorted(by_module.items(), key=lambda kv: -kv[1])[:12]:
        print(f"  {name:24s} {t:7.2f} s  {100 * t / total:5.1f} %")
    print("\ntop functions by own time:")
    stats.sort_stats("tottime").print_stats(12)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--family", default="door")
    parser.add_argument("--seeds", type=int, default=500)
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--out", type=Path, default=None, help="keep the results here")
    parser.add_argument("--profile", type=int, default=0, metavar="RUNS")
    args = parser.parse_args(argv)
    print(f"python {platform.python_version()} on {platform.machine()}, "
          f"{os.cpu_count()} cores", file=sys.stderr)
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp:
        out = args.out or Path(tmp) / "out"
        r = bench(args.family, args.seeds, args.workers, out)
    print(f"\n{r['family']}: {r['seeds']} seeds x {r['strategies']} strategies = {r['runs']} runs"
          f" on {r['workers']} workers")
    print(f"wall time      {r['wall']:.1f} s  (target < {TARGET_S:.0f} s: "
          f"{'met' if r['wall'] < TARGET_S else 'NOT met'})")
    print(f"runs/s         {r['runs'] / r['wall']:.2f}")
    print(f"sim steps/s    {r['steps'] / r['wall']:.0f} (all workers; "
          f"{r['steps'] / max(r['cpu_in_runs'], 1e-9):.0f} per busy worker)")
    print(f"worker time    {r['cpu_in_runs']:.1f} s in runs "
          f"({100 * r['cpu_in_runs'] / (r['wall'] * r['workers']):.0f} % of workers x wall)")
    print(f"load average   before {r['load_before']}, after {r['load_after']}")
    if args.profile:
        profile(args.family, args.profile)
    return 0 if r["wall"] < TARGET_S else 1


if __name__ == "__main__":
    sys.exit(main())
