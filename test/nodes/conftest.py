"""Fixtures of the ROS graph tests (helpers: nodes_util.py)."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import pytest
from nodes_util import Proc, Ros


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
        for p in started:
            p.kill()
