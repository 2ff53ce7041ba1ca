"""Recording under faults: disk full (a small tmpfs), the bag folder removed, SIGKILL of the
recorder. The run goes on driving the robots, the failure is reported, what was written
stays readable (directly or after ``apf-multi bag repair``)."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import time

import numpy as np
import pytest
from faults_util import LogWatch, child_env, drove_on, mark, module_cmd, ros_args, two_robots

pytestmark = [pytest.mark.ros, pytest.mark.timeout(90)]


def _p(name, value):
    from rclpy.parameter import Parameter

    return Parameter(name, value=value)


RTF = 4.0


def _run(ros, tmp_path, name: str, rtf: float = RTF):
    """Simulator + two planners in this process."""
    from apf_multi.nodes.planner import PlannerNode
    from apf_multi.nodes.simulator import SimulatorNode

    a, b = f"{name}a", f"{name}b"
    path = two_robots(tmp_path, name, a, b, goal_x=300.0, duration=900.0)
    common = [_p("scenario", str(path))]
    sim = ros.add(SimulatorNode(context=ros.context, parameter_overrides=common + [
        _p("real_time_factor", rtf), _p("startup_timeout", 20.0)]))
    for r in (a, b):
        ros.add(PlannerNode(namespace=f"/{r}", context=ros.context, parameter_overrides=common
                            + [_p("use_sim_time", False)]))
    return sim, path


def _run_goes_on(ros, sim, since: tuple[float, float, np.ndarray], rtf: float = RTF,
                 seconds: float = 4.0) -> None:
    """From ``since`` (the fault) on, the run keeps going for ``seconds`` of sim time: at a
    quarter of its real-time factor at least (nothing stalls it), each robot covering half
    the distance full speed would (one reading of v fails on a loaded machine, when a late
    command has the watchdog brake for a moment)."""
    wall0, t0, _ = since
    assert ros.wait(lambda: sim.sim_time > t0 + seconds, timeout=10 + 3 * seconds), "run stopped"
    kept = (sim.sim_time - t0) / (time.monotonic() - wall0)
    assert kept >= rtf / 4, f"the run stalled: real-time factor {kept:.2f} (asked {rtf:g})"
    drove_on(sim, since, seconds)
    assert not sim.finished


def _readable(bag) -> int:
    """Messages readable from ``bag`` (repairing it first if it needs it)."""
    from apf_multi.bag.repair import repair_bag, scan_bag

    counts, _ = scan_bag(bag)
    repair_bag(bag)
    from apf_multi.bag.reader import BagSource

    with BagSource(bag) as src:
        assert src.topics
    return sum(counts.values())


@contextlib.contextmanager
def _tmpfs(where, size: str):
    where.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        why = r.stderr.strip() or f"exit {r.returncode}"
        if not any(w in why.lower() for w in ("permission denied", "not permitted",
                                              "superuser")):
            pytest.fail(f"mount -t tmpfs failed: {why}")  # not a missing permission
        pytest.skip(f"cannot mount a tmpfs here ({why}); the disk-full case needs root or "
                    "CAP_SYS_ADMIN")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


def test_disk_full_stops_the_bag_not_the_run(ros, tmp_path, faults) -> None:
    """The bag's filesystem fills up (64 KiB tmpfs): the recorder reports it once and stops
    recording, the simulator and planners drive on, the chunks written stay readable."""
    from apf_multi.nodes.recorder import RecorderNode

    with _tmpfs(tmp_path / "small", "64k") as small:
        sim, path = _run(ros, tmp_path, "df")
        rec = ros.add(RecorderNode(scenario_path=str(path), bag_dir=str(small / "bag"),
                                   flush_period=0.2, context=ros.context))
        logs = LogWatch(ros.node("df_test"), {rec.get_logger().name})
        marks = []  # where the run was at each spin: the last one before the failure is seen
        assert ros.wait(lambda: marks.append(mark(sim)) or rec.failure is not None,
                        timeout=40), f"tmpfs never filled: {rec.counts()}"
        faults.inject()
        t_fail = sim.sim_time
        assert "No space" in rec.failure or "ENOSPC" in rec.failure \
            or "Errno 28" in rec.failure, rec.failure
        _run_goes_on(ros, sim, marks[-2] if len(marks) > 1 else marks[-1])
        errors = [m for _, _, m in logs.lines if "recording stopped" in m]
        assert len(errors) == 1, logs.lines
        rec.close()  # cannot finish the summary: reports, does not raise
        written = rec.counts()
        # free the space again (as an operator would) and repair what is there
        shutil.copytree(small / "bag", tmp_path / "copy")
    readable = _readable(tmp_path / "copy")
    faults.lost = int(sum(written.values()) - readable)
    assert readable > 0.5 * sum(written.values()), (readable, written)
    faults.survive()
    faults.note = f"failed at t={t_fail:.1f}s; {readable}/{sum(written.values())} readable"


def test_bag_folder_removed_mid_run(ros, tmp_path, faults) -> None:
    """``rm -rf`` of the bag folder while recording: reported, the run goes on."""
    from apf_multi.nodes.recorder import RecorderNode

    sim, path = _run(ros, tmp_path, "rm")
    rec = ros.add(RecorderNode(scenario_path=str(path), bag_dir=str(tmp_path / "bag"),
                               flush_period=0.2, context=ros.context))
    assert ros.wait(lambda: sum(rec.counts().values()) > 200, timeout=20)
    since = mark(sim)
    shutil.rmtree(tmp_path / "bag")
    faults.inject()
    assert ros.wait(lambda: rec.failure is not None, timeout=10), "removal never noticed"
    _run_goes_on(ros, sim, since)
    rec.close()
    faults.survive()
    faults.note = rec.failure[:70]


@pytest.mark.isolated  # this process hosts the simulator the SIGKILLed recorder listens to
def test_sigkilled_recorder_leaves_a_repairable_bag_and_the_run_goes_on(
        ros, procs, tmp_path, faults) -> None:
    """SIGKILL the recorder process mid-run: the robots keep driving, the bag is readable
    after repair, its loss is reported. (How much a repaired bag must hold is
    test/nodes/test_recorder.py's test: >= 99 % of what was published > 1 s before the kill.)"""
    sim, path = _run(ros, tmp_path, "sk")
    bag = tmp_path / "bag"
    rec = procs(module_cmd("recorder", *ros_args(scenario=path, bag_dir=bag,
                                                  flush_period=0.25)), child_env(), "recorder")
    assert ros.wait(lambda: (bag / "metadata.yaml").exists() and sim.sim_time > 6.0
                    and any(bag.glob("*.mcap")) and next(bag.glob("*.mcap")).stat().st_size
                    > 20000, timeout=40), rec.report()
    ros.spin_for(3 * 0.25)  # (the size grows at a flush: kill later, at any phase of them)
    since = mark(sim)
    os.killpg(rec.popen.pid, signal.SIGKILL)
    faults.inject()
    t_kill = sim.sim_time
    _run_goes_on(ros, sim, since)
    readable = _readable(bag)
    from apf_multi.bag.reader import BagSource, read_topics

    with BagSource(bag) as src:
        odom = read_topics(src, {"/ska/odom"})["/ska/odom"]
    assert len(odom) and np.all(np.isfinite(odom.position))
    # what the kill lost: the steps from the first recorded one (the recorder starts after the
    # simulator, later on a loaded machine) to the kill, less those in the bag
    steps = int(round(t_kill / sim.dt - odom.stamp_ns[0] * 1e-9 / sim.dt)) + 1
    faults.lost = max(0, steps - len(odom))  # (at rtf 4, a 0.25 s flush period is 20 steps)
    faults.survive()
    faults.note = f"{readable} messages readable after repair; odom {len(odom)}/{steps}"
