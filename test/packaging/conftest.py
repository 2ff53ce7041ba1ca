"""``ros`` / ``procs`` for the launch-file test, reused from ``test/nodes/nodes_util.py``."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "nodes"))

from nodes_util import procs, ros  # noqa: E402, F401  (pytest fixtures)
