"""Ctrl-C, once or twice, on every node executable (real processes over DDS).

A terminal under a launcher, or ``timeout -s INT``, often delivers SIGINT twice in quick
succession. Whichever arrives when, each executable sends its robot one zero command (the
planner and the supervisor: a zero cmd_vel after their last real one), exits 0 and prints
no traceback. The executables are the venv's console scripts (``apf-multi-*``), the names
``pip install`` puts on the PATH.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path

import pytest
from nodes_util import reliable, write_scenario

pytestmark = pytest.mark.ros

BIN = Path(sys.executable).parent


def _exe(name: str) -> str:
    return str(BIN / f"apf-multi-{name}")


def _ros_args(**params) -> list[str]:
    out = ["--ros-args"]
    for name, value in params.items():
        text = str(value).lower() if isinstance(value, bool) else str(value)
        out += ["-p", f"{name}:={text}"]
    return out


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _ctrl_c_twice(proc, gap: float, first: int = signal.SIGINT) -> int | None:
    """``first`` (SIGINT) to the process group, SIGINT ``gap`` s later; the exit code
    (None: hung)."""
    os.killpg(proc.popen.pid, first)
    time.sleep(gap)
    if proc.popen.poll() is None:
        os.killpg(proc.popen.pid, signal.SIGINT)
    return proc.wait(20)


def _last_is_zero(ros, seen: list[tuple[float, float]]) -> bool:
    """The node has exited: its zero, sent on the way out, is the last command here once it
    has come (a fixed 0.5 s spin was a guess at when; on a loaded machine this process may
    take longer to be scheduled). Nothing sends on the topic any more, so the last one
    heard is the last one sent."""
    return ros.wait(lambda: bool(seen) and seen[-1] == (0.0, 0.0), 10)


def _assert_clean(proc, code: int | None) -> None:
    assert code == 0, proc.report()
    assert "Traceback" not in proc.stderr, proc.report()
    assert "KeyboardInterrupt" not in proc.stderr, proc.report()


def _commands(ros, topic: str) -> list[tuple[float, float]]:
    from geometry_msgs.msg import Twist

    seen: list[tuple[float, float]] = []
    watch = ros.node("ctrl_c_watch")
    watch.create_subscription(Twist, topic, lambda m: seen.append((m.linear.x, m.angular.z)),
                              reliable(100))
    return seen


def _bare_sim(procs, scenario: Path):
    """The simulator alone (real time), so a planner has odometry to answer."""
    return procs([_exe("sim"), *_ros_args(scenario=scenario, planners=False,
                                          supervisor=False, record=False,
                                          exit_when_done=False)], _env(), "sim")


# the second signal: at once (still in the spin loop), while the node cleans up, or while
# Python finalizes;
# SIGTERM first: what `timeout` sends by default
SIGNALS = [(signal.SIGINT, 0.0), (signal.SIGINT, 0.05), (signal.SIGINT, 0.3), (signal.SIGINT, 0.7),
           (signal.SIGTERM, 0.05)]


@pytest.mark.timeout(120)
@pytest.mark.parametrize(("first", "gap"), SIGNALS,
                         ids=[f"{s.name}-{g}" for s, g in SIGNALS])
def test_planner_sends_zero_and_exits_0(procs, ros, tmp_path, first, gap) -> None:
    scenario = write_scenario(tmp_path, "solo", goal=(40.0, 0.0))
    seen = _commands(ros, "/solo/cmd_vel")
    _bare_sim(procs, scenario)
    planner = procs([_exe("planner"), *_ros_args(scenario=scenario, use_sim_time=True),
                     "-r", "__ns:=/solo"], _env(), "planner")
    assert ros.wait(lambda: sum(v > 0.1 for v, _ in seen) >= 5, 60), planner.report()
    code = _ctrl_c_twice(planner, gap, first)
    _assert_clean(planner, code)
    assert _last_is_zero(ros, seen), seen[-5:]


@pytest.mark.timeout(120)
def test_supervisor_sends_zero_and_exits_0(procs, ros, tmp_path) -> None:
    scenario = write_scenario(tmp_path, "solo", goal=(40.0, 0.0))
    seen = _commands(ros, "/solo/cmd_vel")
    _bare_sim(procs, scenario)
    procs([_exe("planner"), *_ros_args(scenario=scenario, use_sim_time=True,
                                       cmd_vel_topic="cmd_vel_nav"),
           "-r", "__ns:=/solo"], _env(), "planner")
    supervisor = procs([_exe("supervisor"), *_ros_args(scenario=scenario, use_sim_time=True)],
                       _env(), "supervisor")
    assert ros.wait(lambda: sum(v > 0.1 for v, _ in seen) >= 5, 60), supervisor.report()
    code = _ctrl_c_twice(supervisor, 0.05)
    _assert_clean(supervisor, code)
    assert _last_is_zero(ros, seen), seen[-5:]


@pytest.mark.timeout(120)
@pytest.mark.parametrize("gap", [0.0, 0.3])
def test_sim_stops_and_exits_0(procs, ros, tmp_path, gap) -> None:
    """``sim`` with its hosted planners and recorder: stepping stops, the bag is closed."""
    from nav_msgs.msg import Odometry

    scenario = write_scenario(tmp_path, "solo", goal=(40.0, 0.0))
    odom: list[int] = []
    ros.node("ctrl_c_odom").create_subscription(
        Odometry, "/solo/odom", lambda m: odom.append(m.header.stamp.sec), reliable(100))
    sim = procs([_exe("sim"), *_ros_args(scenario=scenario, bag_dir=tmp_path / "bag")],
                _env(), "sim")
    assert ros.wait(lambda: len(odom) >= 20, 60), sim.report()
    code = _ctrl_c_twice(sim, gap)
    _assert_clean(sim, code)
    summary = json.loads(sim.stdout)  # the summary of what ran, printed on the way out
    assert summary["ros"]["finish_reason"] == "interrupted", summary["ros"]
    assert (tmp_path / "bag" / "metadata.yaml").is_file(), sim.report()


@pytest.mark.timeout(120)
def test_recorder_exits_0(procs, ros, tmp_path) -> None:
    scenario = write_scenario(tmp_path, "solo")
    rec = procs([_exe("recorder"), *_ros_args(scenario=scenario, bag_dir=tmp_path / "bag")],
                _env(), "recorder")
    assert ros.wait(lambda: "recording" in rec.stderr.lower(), 30), rec.report()
    _assert_clean(rec, _ctrl_c_twice(rec, 0.05))
    assert (tmp_path / "bag" / "metadata.yaml").is_file(), rec.report()


@pytest.mark.timeout(60)
@pytest.mark.parametrize("name", ["sim", "planner", "replay"])
def test_bad_ros_arguments_exit_2_in_one_line(tmp_path, name) -> None:
    """ROS arguments rcl cannot parse (``-p scenario:=``: no value) are bad input: one
    line, exit 2, no traceback."""
    import subprocess

    args = []
    if name == "replay":
        from test_replay import write_bag

        write_bag(tmp_path / "bag", steps=10)
        args = [str(tmp_path / "bag")]
    proc = subprocess.run([_exe(name), *args, "--ros-args", "-p", "scenario:="], env=_env(),
                          capture_output=True, text=True, timeout=50)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and "ROS arguments" in proc.stderr, proc.stderr
