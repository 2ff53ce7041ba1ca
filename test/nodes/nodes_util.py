"""Helpers of the ROS graph tests: an rclpy context per test, waiting on conditions while
spinning (never a bare sleep), tiny scenarios, and child processes killed by group.
(A module of its own, not conftest.py: test/conftest.py has that module name already.)"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

ONE_ROBOT = """\
name: {name}
step: 0.05
duration: {duration}
defaults: {{radius: 0.5, v_max: 1.0, w_max: 2.0, a_max: 2.0, alpha_max: 4.0}}
robots:
  - name: {name}
    start: [0.0, 0.0, 0.0]
    goal: [{gx}, {gy}]
    master: true
"""


def write_scenario(directory: Path, name: str, goal=(6.0, 0.0), duration: float = 60.0,
                   text: str | None = None) -> Path:
    """A one-robot scenario (or ``text``) in ``directory``; returns its path."""
    path = directory / f"{name}.yaml"
    path.write_text(text or ONE_ROBOT.format(name=name, gx=goal[0], gy=goal[1],
                                             duration=duration), encoding="utf-8")
    return path


class Ros:
    """One rclpy context with an executor; nodes added here are spun by :meth:`wait`."""

    def __init__(self, args: Sequence[str] = ()) -> None:
        import rclpy
        from rclpy.context import Context

        from apf_multi.nodes import make_executor

        self.context = Context()
        rclpy.init(args=["test", *args], context=self.context)
        self.executor = make_executor("events", self.context)
        self.nodes: list = []

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def node(self, name: str):
        from rclpy.node import Node

        return self.add(Node(name, context=self.context))

    def wait(self, condition: Callable[[], bool], timeout: float) -> bool:
        """Spin until ``condition()`` or ``timeout`` wall seconds; returns ``condition()``."""
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() >= deadline:
                return bool(condition())
            self.executor.spin_once(timeout_sec=0.02)
        return True

    def spin_for(self, seconds: float) -> None:
        """Keep spinning for ``seconds`` (time passing is what some tests wait for)."""
        end = time.monotonic() + seconds
        self.wait(lambda: time.monotonic() >= end, seconds + 1.0)

    def close(self) -> None:
        import rclpy

        for node in self.nodes:
            node.destroy_node()
        self.executor.shutdown(timeout_sec=1.0)
        rclpy.shutdown(context=self.context)


def reliable(depth: int = 10):
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


def odometry(x: float, y: float, yaw: float = 0.0, stamp_ns: int = 0, frame: str = "odom",
             v: float = 0.0):
    from apf_multi.core.frames import yaw_to_quaternion
    from apf_multi.nodes import conversions as conv

    msg = conv.make_odometry("test", frame)
    _, _, qz, qw = yaw_to_quaternion(yaw)
    conv.fill_odometry(msg, stamp_ns, float(x), float(y), float(qz), float(qw), float(v), 0.0)
    return msg


# -- child processes ----------------------------------------------------------------------


class Proc:
    """A child process in its own process group, output to files."""

    def __init__(self, cmd: Sequence[str], env: dict[str, str], log_dir: Path, name: str,
                 cwd: Path | None = None) -> None:
        self.name = name
        self.out_path = log_dir / f"{name}.out"
        self.err_path = log_dir / f"{name}.err"
        self._out = self.out_path.open("wb")
        self._err = self.err_path.open("wb")
        self.popen = subprocess.Popen(list(cmd), env=env, stdout=self._out, stderr=self._err,
                                      stdin=subprocess.DEVNULL, start_new_session=True,
                                      cwd=cwd or log_dir)

    def wait(self, timeout: float) -> int | None:
        try:
            return self.popen.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None

    def interrupt(self, timeout: float = 10.0) -> int | None:
        """SIGINT (Ctrl-C) to the group; returns the exit code, None if it hung."""
        if self.popen.poll() is None:
            os.killpg(self.popen.pid, signal.SIGINT)
        return self.wait(timeout)

    def kill(self) -> None:
        if self.popen.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.popen.pid, signal.SIGKILL)
            self.popen.wait(timeout=10)
        self._out.close()
        self._err.close()

    @property
    def stdout(self) -> str:
        self._out.flush()
        return self.out_path.read_text(errors="replace")

    @property
    def stderr(self) -> str:
        self._err.flush()
        return self.err_path.read_text(errors="replace")

    def report(self) -> str:
        return (f"--- {self.name} rc={self.popen.poll()} stdout ---\n{self.stdout[-3000:]}\n"
                f"--- {self.name} stderr ---\n{self.stderr[-5000:]}")


def python_module(module: str) -> list[str]:
    return [sys.executable, "-m", module]


def lockstep_sim(procs, scenario: Path, tmp_path: Path, timeout: float = 200.0,
                 **params) -> dict:
    """Run ``sim`` (the bring-up module) on ``scenario`` in lockstep, recorded into
    ``tmp_path/bag``; return its summary after checking it exited 0, with no lockstep
    timeout and no rejected message."""
    import json

    summary_file = tmp_path / "summary.json"
    args = {"scenario": scenario, "real_time_factor": 0.0, "record": True,
            "bag_dir": tmp_path / "bag", "summary_file": summary_file} | params
    cmd = [*python_module("apf_multi.nodes.bringup"), "--ros-args"]
    for name, value in args.items():
        cmd += ["-p", f"{name}:={str(value).lower() if isinstance(value, bool) else value}"]
    sim = procs(cmd, dict(os.environ), "sim")
    assert sim.wait(timeout) == 0, sim.report()
    got = json.loads(summary_file.read_text())
    assert got["ros"]["lockstep_timeouts"] == 0 and not got["ros"]["rejected"], sim.report()
    return got


@pytest.fixture
def ros() -> Iterator[Ros]:
    """An rclpy context + executor for this test only."""
    r = Ros()
    try:
        yield r
    finally:
        r.close()


@pytest.fixture
def procs(tmp_path: Path) -> Iterator[Callable[..., Proc]]:
    """``start(cmd, env, name)``: start a child; every child is killed (by group) at the end."""
    started: list[Proc] = []

    def start(cmd: Sequence[str], env: dict[str, str] | None = None, name: str = "proc",
              cwd: Path | None = None) -> Proc:
        p = Proc(cmd, dict(os.environ if env is None else env), tmp_path, name, cwd)
        started.append(p)
        return p

    try:
        yield start
    finally:
        # Ctrl-C first: a node that exits cleanly releases its Fast DDS shared-memory port;
        # a SIGKILLed one leaves it to the next process that takes its participant id
        # (README, "Faults"). SIGKILL only what has not exited after a grace period.
        running = [p for p in started if p.popen.poll() is None]
        for p in running:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.popen.pid, signal.SIGINT)
        deadline = time.monotonic() + 5.0
        for p in running:
            p.wait(max(0.0, deadline - time.monotonic()))
        for p in started:
            p.kill()
