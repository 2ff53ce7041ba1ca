"""How many robots the one-process ROS bring-up (`sim`) holds in real time at 20 Hz control.

    python benchmarks/bench_ros_scale.py [--sizes 2 10 20 50] [--seconds 20]
        [--executor events|single] [--record] [--target 0.98] [--keep DIR]

For each fleet size N it writes a scenario of N robots on a circle, each heading for the
antipodal point (no obstacles; the swap crowds the centre, so every planner has neighbours
inside its field), runs ``python -m apf_multi.nodes.bringup`` with ``real_time_factor:=1``,
``control_rate:=20`` and a simulator step of 0.05 s for ``--seconds`` of sim time, and reads
the summary the bring-up prints. Columns:

* ``rtf``: sim seconds per wall second over the run (the simulator steps on a wall timer;
  when the process cannot keep up, steps come late and this drops below 1);
* ``cmd Hz``: commands per second the simulator received from the slowest robot's planner
  (20 means the planners held their control rate);
* ``cpu``: CPU seconds of the process per wall second (2 cores: at most 2);
* ``holds``: rtf >= target and cmd Hz >= 0.98 * 20.

The largest N that holds is printed at the end. Each run is a child process on loopback
DDS (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) in its own ROS_DOMAIN_ID.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

STEP = 0.05
RATE = 20.0


def fleet_scenario(n: int, seconds: float) -> str:
    """N robots on a circle swapping to the antipodal points, one master (robot0)."""
    radius = 0.5
    ring = max(8.0, n * (2 * radius + 2.0) / (2 * math.pi))
    lines = [f"name: fleet{n}", f"step: {STEP}", f"duration: {seconds:g}",
             "defaults: {radius: 0.5, v_max: 1.5, w_max: 2.0, a_max: 2.0, alpha_max: 4.0}",
             "gains: {rho0_robot: 2.0, eta_robot: 20.0}",
             "supervisor: {enabled: true, v_min: 0.3, d_min: 1.0}", "robots:"]
    for k in range(n):
        a = 2 * math.pi * k / n
        x, y = ring * math.cos(a), ring * math.sin(a)
        master = ", master: true" if k == 0 else ""
        lines.append(f"  - {{name: robot{k}, start: [{x:.4f}, {y:.4f}, {a + math.pi:.6f}], "
                     f"goal: [{-x:.4f}, {-y:.4f}]{master}}}")
    return "\n".join(lines) + "\n"


def run_one(n: int, seconds: float, executor: str, record: bool, work: Path,
            timeout: float) -> dict:
    path = work / f"fleet{n}.yaml"
    path.write_text(fleet_scenario(n, seconds), encoding="utf-8")
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_STATIC_PEERS", None)
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env["ROS_DOMAIN_ID"] = str(random.randint(1, 100))
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(
        [sys.prefix] + [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p])
    cmd = [sys.executable, "-m", "apf_multi.nodes.bringup", "--ros-args",
           "-p", f"scenario:={path}", "-p", "real_time_factor:=1.0",
           "-p", f"control_rate:={RATE}", "-p", f"executor:={executor}",
           "-p", f"record:={'true' if record else 'false'}",
           "-p", f"bag_dir:={work / f'bags_{n}_{time.time_ns()}'}",
           "-p", "exit_when_done:=true"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    began = time.monotonic()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout,
                          cwd=work)
    wall = time.monotonic() - began
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"N={n}: exit {proc.returncode}\n{proc.stderr[-3000:]}")
    summary = json.loads(proc.stdout)
    ros = summary["ros"]
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"n": n, "rtf": ros["real_time_factor"], "cmd_hz": ros["command_rate"],
            "sim_time": summary["sim_time"], "cpu": cpu / wall, "wall": wall,
            "arrived": sum(r["reached"] for r in summary["robots"].values())}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[2, 10, 20, 50])
    parser.add_argument("--seconds", type=float, default=20.0, help="sim seconds per run")
    parser.add_argument("--executor", choices=["events", "single"], default="events")
    parser.add_argument("--record", action="store_true", help="host the recorder too")
    parser.add_argument("--target", type=float, default=0.98)
    parser.add_argument("--keep", type=Path, help="keep scenarios (and bags) here")
    args = parser.parse_args(argv)
    work = args.keep or Path(tempfile.mkdtemp(prefix="bench_ros_scale_"))
    work.mkdir(parents=True, exist_ok=True)
    print(f"one-process bring-up, {RATE:g} Hz control, step {STEP} s, executor "
          f"{args.executor}, recorder {'on' if args.record else 'off'}, "
          f"{args.seconds:g} s sim time per run, {os.cpu_count()} CPUs")
    print(f"{'robots':>6} {'rtf':>6} {'cmd Hz':>7} {'cpu':>5} {'sim s':>6} {'wall s':>7} "
          f"{'arrived':>7}  holds")
    best = 0
    for n in args.sizes:
        r = run_one(n, args.seconds, args.executor, args.record, work,
                    timeout=args.seconds * 4 + 120)
        holds = r["rtf"] >= args.target and r["cmd_hz"] >= 0.98 * RATE
        if holds:
            best = max(best, n)
        print(f"{n:>6} {r['rtf']:>6.3f} {r['cmd_hz']:>7.2f} {r['cpu']:>5.2f} "
              f"{r['sim_time']:>6.1f} {r['wall']:>7.1f} {r['arrived']:>7}  "
              f"{'yes' if holds else 'NO'}", flush=True)
    print(f"largest fleet holding real-time factor >= {args.target} at {RATE:g} Hz: "
          f"{best or 'none'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
