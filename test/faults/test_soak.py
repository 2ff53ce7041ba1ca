"""Soak: 20 robots in lockstep at full speed for 30 simulated minutes, each given random
goals one after another. Memory stays flat, no message counter drifts, every goal is reached
or reported by the supervisor (status ``stuck``: slow, the core's StuckDetector; or
``no_progress``: no 0.5 m closer for ``progress_window``). Marked ``soak`` (``.ci/run``
runs it; deselect with ``-m 'not soak'``); ``APF_SOAK_SIM_SECONDS`` shortens it (to no less
than ~300 s: the second half of a shorter run still holds the process's start-up growth,
e.g. +0.6 MB/sim-min at 120 s, against -0.06 at 300 s and 0.00 at 600 and 1800 s).

Memory, measured two ways every :data:`SAMPLE` sim seconds (a sim minute of the full run):

* the process's RSS less the resident pages of the simulator's trace buffers (the trace
  grows by design; ``mincore`` says which of their pages are in memory, so the buffers'
  doublings and lazily touched pages are subtracted as they are, not as an estimate): its
  slope over the second half must stay under :data:`MARGIN` MB/sim-min;
* each node's own state (what its Python objects and arrays hold, the simulator's trace
  buffers excepted): it may not grow by more than :data:`NODE_GROWTH` bytes over the
  second half, so a list or dict that gains an entry per message fails here by name."""

from __future__ import annotations

import ctypes
import os
import sys
import time
import types
from collections import deque

import numpy as np
import pytest
from numpy.lib.array_utils import byte_bounds

WALL = 1200.0  # wall s the run may take: its checks are in sim time (~740 s at load 9-12)
# isolated (a pytest process of its own): the memory measured is this run's, not what the
# hundreds of tests before it left in the process (in the full suite's process CI measured
# +0.46-0.47 MB/sim-min, near MARGIN, against -0.00 alone)
pytestmark = [pytest.mark.ros, pytest.mark.soak, pytest.mark.timeout(WALL + 60),
              pytest.mark.isolated]

N = 20
STEP = 0.1
SIM_SECONDS = float(os.environ.get("APF_SOAK_SIM_SECONDS", "1800"))
GOAL_TIMEOUT = 120.0  # sim s for one goal before it must have been reported stuck
ARENA = ((-4.0, 34.0), (-4.0, 22.0))
MARGIN = 0.5  # MB/sim-min the process may grow besides the simulator's trace
NODE_GROWTH = 64 * 1024  # bytes a node's own state may grow over the second half
SAMPLE = SIM_SECONDS / 30.0  # sim s between memory samples (a minute of the full run)


def _p(name, value):
    from rclpy.parameter import Parameter

    return Parameter(name, value=value)


def _scenario(directory) -> str:
    rows = []
    for i in range(N):
        x, y = 7.0 * (i % 5), 6.0 * (i // 5)
        rows.append(f"  - {{name: s{i:02d}, start: [{x}, {y}, 0.0], goal: [{x + 1.5}, {y}]"
                    f"{', master: true' if i == 0 else ''}}}\n")
    text = (f"name: soak\nstep: {STEP}\nduration: {SIM_SECONDS}\n"
            "defaults: {radius: 0.4, v_max: 1.0, w_max: 2.0, a_max: 2.0, alpha_max: 4.0}\n"
            "supervisor: {enabled: true, v_min: 0.2, d_min: 1.0}\n"
            "obstacles:\n  - circle: {center: [10.5, 9.0], radius: 1.0}\n"
            "  - circle: {center: [24.5, 3.0], radius: 1.0}\n"
            "robots:\n" + "".join(rows))
    path = directory / "soak.yaml"
    path.write_text(text, encoding="utf-8")
    return str(path)


def _rss_mb() -> float:
    with open("/proc/self/status", encoding="ascii") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def _walk(obj, seen: set[int], arrays: list) -> int:
    """Bytes of the Python objects reachable from ``obj`` (not through rclpy's, functions,
    classes or modules; each object once over ``seen``); numpy arrays go to ``arrays``."""
    if id(obj) in seen:
        return 0
    seen.add(id(obj))
    if isinstance(obj, (types.FunctionType, types.MethodType, types.BuiltinFunctionType,
                        types.ModuleType, type)) or \
            (type(obj).__module__ or "").startswith(("rclpy", "_rclpy")):
        return 0
    if isinstance(obj, np.ndarray):
        arrays.append(obj)
        return 0
    size = sys.getsizeof(obj)
    if isinstance(obj, dict):
        size += sum(_walk(k, seen, arrays) + _walk(v, seen, arrays) for k, v in obj.items())
    elif isinstance(obj, (list, tuple, set, frozenset, deque)):
        size += sum(_walk(v, seen, arrays) for v in obj)
    elif hasattr(obj, "__dict__"):
        size += _walk(vars(obj), seen, arrays)
    elif hasattr(type(obj), "__slots__"):
        size += sum(_walk(getattr(obj, a), seen, arrays)
                    for a in type(obj).__slots__ if hasattr(obj, a))
    return size


def _own_bytes(node, shared: set[int], rows: int = -1) -> tuple[int, list]:
    """A node's own state in bytes (objects in ``shared``, e.g. the scenario, not counted)
    and, left out of the count, its arrays of ``rows`` rows: the simulator's trace buffers
    (``rows`` their capacity; -1: none)."""
    arrays: list = []
    size = _walk(vars(node), set(shared), arrays)
    trace = [a for a in arrays if a.ndim and a.shape[0] == rows]
    return size + sum(a.nbytes for a in arrays if not (a.ndim and a.shape[0] == rows)), trace


def _trace_rows(sim) -> int:
    """The capacity of the simulator's trace buffers (its trace is a view of them)."""
    t = sim.trace().t
    return len(t if t.base is None else t.base)


def _resident_mb(arrays) -> float:
    """MB of the pages of ``arrays`` that are resident (``mincore``; shared pages once)."""
    libc = ctypes.CDLL(None, use_errno=True)
    page = os.sysconf("SC_PAGE_SIZE")
    pages = []
    for a in arrays:
        # the bytes the array spans, not nbytes: a broadcast view (the trace's NaN v_nav of
        # a run without a navigation command) spans one element however large its shape,
        # and [data, data + nbytes) then runs into unmapped memory (mincore: ENOMEM)
        low, high = byte_bounds(a)
        start = low // page * page
        n = (high - start + page - 1) // page
        vec = (ctypes.c_ubyte * n)()
        if libc.mincore(ctypes.c_void_p(start), ctypes.c_size_t(n * page), vec) != 0:
            raise OSError(ctypes.get_errno(), "mincore failed")
        pages.append(start // page + np.flatnonzero(np.frombuffer(vec, np.uint8) & 1))
    return len(np.unique(np.concatenate(pages))) * page / 2**20 if pages else 0.0


def test_soak_20_robots_30_sim_minutes(ros, tmp_path, faults) -> None:
    from geometry_msgs.msg import PoseStamped
    from nodes_util import reliable

    from apf_multi.nodes import conversions as conv
    from apf_multi.nodes.bringup import neighbour_radius
    from apf_multi.nodes.params import load_scenario_param
    from apf_multi.nodes.planner import PlannerNode
    from apf_multi.nodes.simulator import SimulatorNode
    from apf_multi.nodes.supervisor import SupervisorNode

    path = _scenario(tmp_path)
    scenario = load_scenario_param(path)
    common = [_p("scenario", path)]
    sim = ros.add(SimulatorNode(context=ros.context, scenario=scenario, parameter_overrides=
                                common + [_p("real_time_factor", 0.0),
                                          _p("exit_when_done", True),
                                          _p("publish_robot_poses", True),
                                          _p("lockstep_timeout", 5.0)]))
    names = scenario.names
    planners = [ros.add(PlannerNode(namespace=f"/{n}", context=ros.context, scenario=scenario,
                                    parameter_overrides=common + [
        _p("use_sim_time", True), _p("lockstep", True), _p("robot_poses_topic", "/robot_poses"),
        _p("neighbour_radius", neighbour_radius(scenario)),
        _p("cmd_vel_topic", "cmd_vel_nav" if i == 0 else "cmd_vel")]))
                for i, n in enumerate(names)]
    sup = ros.add(SupervisorNode(context=ros.context, scenario=scenario,
                                 parameter_overrides=common + [_p("use_sim_time", True)]))
    test = ros.node("soak_test")
    goal_pubs = [test.create_publisher(PoseStamped, f"/{n}/goal_pose", reliable())
                 for n in names]
    rng = np.random.default_rng(7)
    given = np.zeros(N, dtype=int)
    reached = np.zeros(N, dtype=int)
    stuck_reported = np.zeros(N, dtype=int)
    unaccounted: list[str] = []
    near_blocked: list[str] = []
    since = np.zeros(N)
    was_stuck = np.zeros(N, dtype=bool)
    pending = np.zeros(N, dtype=bool)  # a goal sent, the simulator has not taken it yet
    rss: list[tuple[float, float, float]] = []  # sim s, RSS MB, trace resident MB
    own: list[list[int]] = []  # per sample, each node's own bytes (sim, supervisor, planners)
    nodes = [sim, sup, *planners]
    shared: set[int] = set()
    _walk(scenario, shared, [])  # every node holds the scenario: it is not theirs
    sim.exit_when_done = False  # goals keep coming; the run ends at the duration
    t_wall = time.monotonic()

    def new_goal(i: int) -> None:
        x = rng.uniform(*ARENA[0])
        y = rng.uniform(*ARENA[1])
        goal_pubs[i].publish(conv.make_goal(x, y, "odom"))
        given[i] += 1
        since[i] = sim.sim_time
        was_stuck[i] = False
        pending[i] = True

    def drive() -> bool:
        t = sim.sim_time
        if sim.finished or t >= SIM_SECONDS:
            return True
        if not sim.started:
            return False
        was_stuck[:] |= sup.stuck | sup.no_progress
        pending[:] &= ~sim.active | (t - since < 0.0)
        for i in np.flatnonzero(~sim.active & ~pending):
            reached[i] += given[i] > 0
            new_goal(i)
        for i in np.flatnonzero(sim.active & ~pending & (t - since > GOAL_TIMEOUT)):
            d = float(np.hypot(*(sim.base.pose[i, :2] - sim.goals[i])))
            if was_stuck[i]:
                stuck_reported[i] += 1
            elif d <= scenario.supervisor.d_min:
                # within d_min the core's StuckDetector does not look (the paper's rule
                # ends there too): blocked next to its goal, e.g. by a robot parked on it
                near_blocked.append(f"{names[i]} goal {given[i]} at t={t:.0f} d={d:.2f}")
            else:
                unaccounted.append(f"{names[i]} goal {given[i]} at t={t:.0f}")
            new_goal(i)
        if not rss or t - rss[-1][0] >= SAMPLE:
            mb = _rss_mb()  # before walking the nodes (the walk allocates a little)
            rows = _trace_rows(sim)
            sizes = [_own_bytes(n, shared, rows if n is sim else -1) for n in nodes]
            own.append([size for size, _ in sizes])
            rss.append((t, mb, _resident_mb([a for _, trace in sizes for a in trace])))
        return False

    for pub in goal_pubs:
        assert ros.wait(lambda pub=pub: pub.get_subscription_count() >= 3, 20)
    assert ros.wait(drive, timeout=WALL), \
        f"soak did not finish in {WALL:g} s wall: t={sim.sim_time:.0f} of {SIM_SECONDS:g} sim s"
    wall = time.monotonic() - t_wall
    steps = sim.k
    # (a soak injects no fault: its table row shows the figures in the note)
    # counters: one command per robot per step (the master's through the supervisor)
    drift = np.abs(sim.cmd_count - steps)
    sent = np.array([p.commands_sent for p in planners])
    rejected = sum(sum(n.rejected.values()) for n in [sim, sup, *planners])
    t_rss = np.array(rss)
    second = t_rss[:, 0] >= SIM_SECONDS / 2
    half = t_rss[second]
    assert len(half) >= 3, f"too few memory samples: {len(half)}"
    slope = np.polyfit(half[:, 0] / 60.0, half[:, 1], 1)[0]
    # the process less the simulator's trace (resident pages as measured), MB/sim-min
    rest = np.polyfit(half[:, 0] / 60.0, half[:, 1] - half[:, 2], 1)[0]
    own_b = np.array(own)
    grew = own_b[-1] - own_b[np.flatnonzero(second)[0]]
    labels = ["simulator", "supervisor", *(f"planner {n}" for n in names)]
    faults.lost = int(drift.max())
    faults.note = (f"{steps} steps in {wall:.0f}s wall; goals given {given.sum()}, reached "
                   f"{reached.sum()}, stuck-reported {stuck_reported.sum()}, blocked within d_min "
                   f"(unreported) {len(near_blocked)}; RSS "
                   f"{t_rss[0, 1]:.0f}->{t_rss[-1, 1]:.0f} MB, 2nd half {slope:+.2f} MB/sim-min, "
                   f"less the sim trace ({t_rss[-1, 2]:.1f} MB resident, by design) "
                   f"{rest:+.2f}; nodes' own state {own_b[-1, 0] / 1024:.0f} KB sim, "
                   f"{own_b[-1, 1] / 1024:.0f} KB supervisor, "
                   f"{own_b[-1, 2:].mean() / 1024:.0f} KB per planner, 2nd half growth at most "
                   f"{grew.max() / 1024:+.1f} KB ({labels[int(np.argmax(grew))]}); "
                   f"counter drift {drift.max()}")
    print("\nsoak:", faults.note)
    assert sim.sim_time >= SIM_SECONDS - STEP
    assert sim.lockstep_timeouts == 0
    assert drift.max() <= 1, f"cmd_vel counters drifted: {drift}"
    assert np.all(np.abs(sent - steps) <= 1), sent
    assert rejected == 0, "valid traffic rejected"
    assert not unaccounted, unaccounted[:5]
    assert reached.sum() >= N, "hardly any goal reached"
    # flat: what grows is only the simulator's own trace (by design). No node's own state
    # grows, and the process besides the trace stays within MARGIN
    assert grew.max() <= NODE_GROWTH, \
        {label: int(g) for label, g in zip(labels, grew, strict=True) if g > NODE_GROWTH}
    assert rest <= MARGIN, f"memory besides the sim trace grows {rest:.2f} MB/sim-min"
