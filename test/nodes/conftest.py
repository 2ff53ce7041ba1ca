"""Fixtures of the ROS graph tests: ``ros`` and ``procs`` live in nodes_util.py, shared with
test/faults."""

from nodes_util import procs, ros  # noqa: F401  (pytest fixtures)
