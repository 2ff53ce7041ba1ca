"""Fixtures of the fleet tests: ``ros`` and ``procs`` from test/nodes/nodes_util.py (as in
test/faults)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "nodes"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "faults"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from nodes_util import procs, ros  # noqa: E402, F401  (pytest fixtures)
