"""Instructions a workload executes, old code against current: a count, not a time, so
it holds on a loaded machine (a script that prints ratios, not a test).

    python benchmarks/bench_instructions.py [--old a4b9418] [--workloads case2,none,...]

Each workload runs under ``valgrind --tool=callgrind`` (on every machine of this kind;
it counts the instructions the CPU executes, the same count for the same binary and
inputs whatever else runs) once with one repetition and once with two; the difference is
one repetition's instructions, imports and start-up left out. The old code is
``git archive`` of ``--old`` imported through ``PYTHONPATH`` (the same venv and numpy).
Under valgrind numpy may take other SIMD paths than on the bare CPU, so a count is not a
time: the ratios, old / current, are the figures to read. Workloads:

- ``case2``: headless case 2 (2 robots), supervisor off, 1,000 steps, a run alone;
- any strategy (``none``, ``paper``, ``vortex_follow``, ...): one batch of 64 door seeds
  under it, 300 steps (``core.runner.run_batch``, as a sweep chunk steps them).
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_sweep import NEUTRAL, checkout, env_for, load, which_code  # noqa: E402

REPO = Path(__file__).resolve().parents[1]

WORKLOAD = r"""
import sys
from pathlib import Path
from apf_multi.core import runner
what, reps, repo = sys.argv[1], int(sys.argv[2]), Path(sys.argv[3])
if what == "case2":
    from apf_multi.core.scenario import load_scenario
    scenario = load_scenario(repo / "config" / "case2.yaml")
    for _ in range(reps):
        runner.run(scenario, supervisor=False, max_steps=1000)
else:
    from apf_multi.sweep.chunks import DEADLOCK_HOLD, _scenario
    scenarios = [_scenario("door", None, seed, what) for seed in range(64)]
    for _ in range(reps):
        runner.run_batch(scenarios, max_steps=300, stop_on_deadlock=DEADLOCK_HOLD)
"""


def instructions(code: Path, workload: str, reps: int) -> int:
    """Instructions of ``reps`` repetitions of ``workload`` with the package under
    ``code`` (start-up included)."""
    out = subprocess.run(
        ["valgrind", "--tool=callgrind", "--trace-children=yes",
         "--callgrind-out-file=/dev/null", sys.executable, "-c", WORKLOAD, workload,
         str(reps), str(REPO)],
        env=env_for(code), cwd=NEUTRAL, capture_output=True, text=True, check=True)
    counts = [int(n) for n in re.findall(r"Collected : (\d+)", out.stderr)]
    if not counts:
        raise RuntimeError(f"callgrind printed no count:\n{out.stderr[-2000:]}")
    return sum(counts)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", default="a4b9418", help="commit to compare with")
    parser.add_argument("--workloads", default="case2,none,paper,vortex_follow")
    args = parser.parse_args(argv)
    if shutil.which("valgrind") is None:
        print("valgrind is not installed (Debian: apt install valgrind)")
        return 2
    workloads = [w.strip() for w in args.workloads.split(",") if w.strip()]
    with tempfile.TemporaryDirectory(prefix="bench_instructions_") as tmp:
        old = checkout(args.old, Path(tmp) / "old")
        print(f"old code: {which_code(env_for(old))}\ncurrent:  "
              f"{which_code(env_for(REPO))}\nload {load()}")
        print(f"| workload | {args.old} (M instructions) | current | old / current |")
        print("|---|---:|---:|---:|")
        for workload in workloads:
            per_code = []
            for code in (old, REPO):
                one, two = (instructions(code, workload, reps) for reps in (1, 2))
                per_code.append((two - one) / 1e6)
            print(f"| {workload} | {per_code[0]:,.0f} | {per_code[1]:,.0f} | "
                  f"{per_code[0] / per_code[1]:.2f}x |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
