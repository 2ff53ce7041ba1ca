"""Core speed, as ratios measured in one run (a script, not a test).

1. vectorized forces vs. a per-pair loop written the textbook way, 50 robots x 50 obstacles;
2. headless case 2: simulated seconds per wall-clock second;
3. large fleets in random clutter at a 0.02 s step: 200 robots x 100 obstacles and
   1000 robots x 200 obstacles, in multiples of real time, with the braking governor on (the
   default of every strategy) and off (the field, control and base alone); a batch of
   four 200-robot fleets with the pair searches kept for their governors
   (``geometry.SHARED_SEARCHES``) against two kept (one of each kind: the last run's);
4. a sweep's runs (door family, 2 robots, 32 seeds, strategy ``none``): stepped together
   by :func:`~apf_multi.core.runner.run_batch` against one after the other with
   :func:`~apf_multi.core.runner.run` (the traces are checked equal to the bit).

Targets are issue 13's (case 2 at 2000x real time, 1000 robots x 200 obstacles at 20x); a
row below its target says so. Each row also gives the ratio in CPU seconds of this process
("by CPU"), the steadier figure on a loaded machine. The ir-sim comparison is
``benchmarks/bench_sweep.py``'s.

Run: ``python benchmarks/bench_core.py`` (``--quick`` for fewer repetitions).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from pathlib import Path

import numpy as np

from apf_multi.core import geometry
from apf_multi.core.families import generate
from apf_multi.core.fields import Gains, forces
from apf_multi.core.geometry import Obstacles, box_polygon
from apf_multi.core.runner import run, run_batch
from apf_multi.core.scenario import load_scenario, parse_scenario

REPO = Path(__file__).resolve().parents[1]


def textbook_forces(pos, goals, radii, circles, polygons, gains: Gains) -> np.ndarray:
    """The straightforward way: a Python loop over every robot and every obstacle/robot."""
    out = np.zeros_like(pos)
    for i in range(len(pos)):
        fx = -gains.k_att * (pos[i, 0] - goals[i, 0])
        fy = -gains.k_att * (pos[i, 1] - goals[i, 1])
        for (cx, cy), r in circles:
            dx, dy = pos[i, 0] - cx, pos[i, 1] - cy
            d = math.hypot(dx, dy)
            rho = d - r - radii[i]
            if rho <= gains.rho0_obstacle:
                rho = max(rho, 1e-3)
                m = gains.eta_obstacle * (1 / rho - 1 / gains.rho0_obstacle) / rho**2
                fx += m * dx / d
                fy += m * dy / d
        for poly in polygons:
            best, bx, by = math.inf, 0.0, 0.0
            inside = True
            for k in range(len(poly)):
                ax, ay = poly[k]
                ex, ey = poly[(k + 1) % len(poly)] - poly[k]
                rx, ry = pos[i, 0] - ax, pos[i, 1] - ay
                t = min(max((rx * ex + ry * ey) / (ex * ex + ey * ey), 0.0), 1.0)
                dx, dy = rx - t * ex, ry - t * ey
                d = math.hypot(dx, dy)
                if d < best:
                    best, bx, by = d, dx, dy
                inside &= ex * ry - ey * rx >= 0
            sign = -1.0 if inside else 1.0
            rho = sign * best - radii[i]
            if rho <= gains.rho0_obstacle:
                r = max(rho, 1e-3)
                m = gains.eta_obstacle * (1 / r - 1 / gains.rho0_obstacle) / r**2
                fx += m * sign * bx / best
                fy += m * sign * by / best
        for j in range(len(pos)):
            if j == i:
                continue
            dx, dy = pos[i, 0] - pos[j, 0], pos[i, 1] - pos[j, 1]
            d = math.hypot(dx, dy)
            rho = d - radii[i] - radii[j]
            if rho <= gains.rho0_robot:
                r = max(rho, 1e-3)
                m = gains.eta_robot * (1 / r - 1 / gains.rho0_robot) / r**2
                fx += m * dx / d
                fy += m * dy / d
        out[i] = fx, fy
    return out


def clutter(n_robots: int, n_obstacles: int, seed: int, step: float, duration: float,
            governor: bool = True) -> dict:
    """A random-clutter scenario: robots on a grid swap to shuffled goals among obstacles."""
    rng = np.random.default_rng(seed)
    side = math.sqrt((n_robots + n_obstacles) * 60.0)
    cells = int(math.ceil(math.sqrt(n_robots + n_obstacles)))
    pitch = side / cells
    slots = [(pitch * (i + 0.5), pitch * (j + 0.5)) for i in range(cells) for j in range(cells)]
    order = rng.permutation(len(slots))
    robot_slots = [slots[k] for k in order[:n_robots]]
    obstacle_slots = [slots[k] for k in order[n_robots : n_robots + n_obstacles]]
    goal_order = rng.permutation(n_robots)
    robots = [{"name": f"r{i}", "start": [*robot_slots[i], float(rng.uniform(-3, 3))],
               "goal": list(robot_slots[goal_order[i]])} for i in range(n_robots)]
    obstacles = []
    for k, (x, y) in enumerate(obstacle_slots):
        if k % 2:
            obstacles.append({"circle": {"center": [x, y], "radius": 0.3 * pitch}})
        else:
            obstacles.append({"box": {"center": [x, y], "size": [0.5 * pitch, 0.3 * pitch],
                                      "yaw": float(rng.uniform(0, 3))}})
    return {"name": f"clutter_{n_robots}x{n_obstacles}", "step": step, "duration": duration,
            "gains": {"rho0_obstacle": 1.0, "rho0_robot": 1.5, "eta_obstacle": 20.0,
                      "eta_robot": 20.0},
            "defaults": {"radius": 0.5, "v_max": 1.0},
            "robots": robots, "obstacles": obstacles,
            "supervisor": {"enabled": False, "governor": governor}}


def timed_run(scenario, **kwargs):
    """A run and the CPU seconds of this process it took (steadier than wall time on a
    loaded machine)."""
    cpu0 = time.process_time()
    result = run(scenario, **kwargs)
    return result, time.process_time() - cpu0


def best_of(repeats: int, func) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        func()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--repeat", type=int, default=0,
                        help="runs of each large-fleet row, the best counted (default 3, "
                             "5 without --quick): more on a noisy machine")
    args = parser.parse_args()
    reps = 2 if args.quick else 5
    rows = []

    # 1. forces, 50 robots x 50 obstacles (25 circles, 25 boxes)
    rng = np.random.default_rng(1)
    pos = rng.uniform(0, 100, (50, 2))
    goals = rng.uniform(0, 100, (50, 2))
    radii = np.full(50, 0.5)
    xs, ys, rs = rng.uniform(0, 100, 25), rng.uniform(0, 100, 25), rng.uniform(0.5, 2, 25)
    circles = [((float(x), float(y)), float(r)) for x, y, r in zip(xs, ys, rs, strict=True)]
    polygons = [box_polygon(tuple(rng.uniform(0, 100, 2)), tuple(rng.uniform(1, 4, 2)),
                            float(rng.uniform(0, 3))) for _ in range(25)]
    obstacles = Obstacles.build(circles, polygons)
    gains = Gains(rho0_obstacle=10.0, rho0_robot=10.0)
    vec = forces(pos, goals, radii, obstacles, gains).total
    ref = textbook_forces(pos, goals, radii, circles, obstacles.polygons(), gains)
    assert np.allclose(vec, ref, rtol=1e-9, atol=1e-9), "vectorized and textbook forces differ"
    t_loop = best_of(reps, lambda: textbook_forces(pos, goals, radii, circles,
                                                   obstacles.polygons(), gains))
    t_vec = best_of(reps * 20, lambda: forces(pos, goals, radii, obstacles, gains))
    rows.append(("forces 50 robots x 50 obstacles: textbook loop / vectorized",
                 f"{t_loop * 1e3:.1f} ms / {t_vec * 1e3:.3f} ms", t_loop / t_vec, 30.0, None))

    # 2. headless case 2 (supervisor on and off): a run takes 0.1-0.4 s, so the best of 3x as
    # many repetitions (timeit's estimator: the run least disturbed by other load)
    for sup in (False, True):
        scenario = load_scenario(REPO / "config" / "case2.yaml")
        best, cpu = min((timed_run(scenario, supervisor=sup) for _ in range(3 * reps)),
                        key=lambda rc: rc[0].wall_time)
        sim = float(best.trace.t[-1])
        rows.append((f"headless case 2, supervisor {'on' if sup else 'off'}: sim / wall",
                     f"{sim:.1f} s / {best.wall_time:.3f} s (CPU {cpu:.3f} s)",
                     sim / best.wall_time, 2000.0, sim / cpu))

    # 3. large fleets in clutter at 0.02 s (the best of at least 3: a run of 0.1 s is within
    # this machine's noise)
    for n_r, n_o, target, steps, governor in ((200, 100, 20.0, 500, True),
                                              (200, 100, 20.0, 500, False),
                                              (1000, 200, 20.0, 100, True),
                                              (1000, 200, 20.0, 250, False)):
        scenario = parse_scenario(clutter(n_r, n_o, seed=7, step=0.02, duration=steps * 0.02,
                                          governor=governor))
        result, cpu = min((timed_run(scenario, stop_when_arrived=False)
                           for _ in range(args.repeat or max(3, reps))),
                          key=lambda rc: rc[0].wall_time)
        sim = float(result.trace.t[-1])
        rows.append((f"{n_r} robots x {n_o} obstacles, governor {'on' if governor else 'off'}"
                     ": sim / wall",
                     f"{sim:.1f} s / {result.wall_time:.3f} s (CPU {cpu:.3f} s)",
                     sim / result.wall_time, target, sim / cpu))

    # 3b. a batch of large fleets, its governors served by the searches kept
    # (geometry.SHARED_SEARCHES) against two kept (the last of each kind alone: only the
    # last run's governor is served); the same traces
    fleets = [parse_scenario(clutter(200, 100, seed=seed, step=0.02, duration=100 * 0.02))
              for seed in range(4)]
    kept = geometry.SHARED_SEARCHES
    times = {kept: (math.inf, math.inf), 2: (math.inf, math.inf)}
    traces = {}
    for _ in range(args.repeat or max(3, reps)):
        for keep in (kept, 2):
            geometry.SHARED_SEARCHES = keep
            t0, c0 = time.perf_counter(), time.process_time()
            traces[keep] = run_batch(fleets, stop_when_arrived=False)
            times[keep] = (min(times[keep][0], time.perf_counter() - t0),
                           min(times[keep][1], time.process_time() - c0))
    geometry.SHARED_SEARCHES = kept
    for a, b in zip(traces[kept], traces[2], strict=True):
        assert np.array_equal(a.trace.pose, b.trace.pose), "kept searches changed a run"
    rows.append((f"4 x (200 x 100) governed, batched: {kept} searches kept / 2",
                 f"{times[2][0]:.3f} s / {times[kept][0]:.3f} s (wall, 100 steps)",
                 times[2][0] / times[kept][0], 1.0, times[2][1] / times[kept][1]))

    # 4. a sweep's runs, batched against one by one (best of a few; the same traces)
    scenarios = [parse_scenario(generate("door", seed=seed, strategy="none"))
                 for seed in range(32)]
    t_alone = t_batch = c_alone = c_batch = math.inf
    for _ in range(max(1, reps // 2)):
        t0, c0 = time.perf_counter(), time.process_time()
        alone = [run(s, stop_on_deadlock=10.0) for s in scenarios]
        t_alone, c_alone = (min(t_alone, time.perf_counter() - t0),
                            min(c_alone, time.process_time() - c0))
        t0, c0 = time.perf_counter(), time.process_time()
        batched = run_batch(scenarios, stop_on_deadlock=10.0)
        t_batch, c_batch = (min(t_batch, time.perf_counter() - t0),
                            min(c_batch, time.process_time() - c0))
    for a, b in zip(alone, batched, strict=True):
        assert np.array_equal(a.trace.pose, b.trace.pose), "batched and alone runs differ"
    steps = sum(len(r.trace.t) for r in alone)
    rows.append(("door, 32 seeds, none: one by one / batched (run_batch)",
                 f"{t_alone:.2f} s / {t_batch:.2f} s ({steps} steps)", t_alone / t_batch, 1.0,
                 c_alone / c_batch))

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, numpy {np.__version__}")
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"| {'measure':62s} | {'times':46s} | ratio | by CPU | target |")
    print(f"|{'-' * 64}|{'-' * 48}|------:|-------:|-------:|")
    for name, times, ratio, target, by_cpu in rows:
        mark = "" if ratio >= target else " (below target)"
        cpu = "" if by_cpu is None else f"{by_cpu:5.1f}x"
        print(f"| {name:62s} | {times:46s} | {ratio:5.1f}x | {cpu:>6s} | {target:5.0f}x |{mark}")


if __name__ == "__main__":
    main()
