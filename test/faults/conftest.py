"""Fixtures of the fault-injection suite, and its end-of-run summary.

* ``ros`` / ``procs``: as in test/nodes (an rclpy context per test; child processes killed
  by group at the end), reused from ``test/nodes/nodes_util.py``.
* ``faults``: a per-test :class:`FaultLog`; a test says how many faults it injected, how
  many the system survived and how many messages were lost. The ``pytest_terminal_summary``
  hook prints them as a table (the one kept in README) after the run.
* the ``soak`` marker: the long run; ``.ci/run`` runs it (deselect with ``-m 'not soak'``).
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "nodes"))

from nodes_util import procs, ros  # noqa: E402, F401  (pytest fixtures)


@dataclass
class FaultLog:
    """What one case did: faults injected, faults survived, messages lost."""

    case: str
    injected: int = 0
    survived: int = 0
    lost: int = 0
    note: str = ""

    def fault(self, survived: bool = True, n: int = 1) -> None:
        self.injected += n
        self.survived += n if survived else 0


_LOGS: list[tuple[FaultLog, str]] = []


@pytest.fixture
def faults(request: pytest.FixtureRequest) -> Iterator[FaultLog]:
    log = FaultLog(request.node.name)
    yield log
    _LOGS.append((log, ""))


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "soak: long fault-free run (20 robots, ~30 sim min)")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo) -> Iterator[None]:
    outcome = yield
    report = outcome.get_result()
    if report.when == "call" or (report.when == "setup" and report.skipped):
        item.stash[_OUTCOME] = ("skipped" if report.skipped else
                                "passed" if report.passed else "failed")
        if report.skipped:
            item.stash[_REASON] = str(report.longrepr[2]) if isinstance(
                report.longrepr, tuple) else ""


_OUTCOME = pytest.StashKey[str]()
_REASON = pytest.StashKey[str]()
_ITEMS: list[pytest.Item] = []


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    _ITEMS.extend(i for i in items if "faults" in Path(str(i.fspath)).parts)


def pytest_terminal_summary(terminalreporter, exitstatus: int, config: pytest.Config) -> None:
    """The fault suite's table: case, faults injected/survived, messages lost, outcome."""
    by_name = {log.case: log for log, _ in _LOGS}
    rows = []
    for item in _ITEMS:
        outcome = item.stash.get(_OUTCOME, None)
        if outcome is None:
            continue
        log = by_name.get(item.name, FaultLog(item.name))
        note = item.stash.get(_REASON, "") if outcome == "skipped" else log.note
        survived = log.survived if outcome == "passed" else 0
        rows.append((item.name, log.injected, survived, log.lost, outcome, note))
    if not rows:
        return
    tr = terminalreporter
    tr.section("fault injection summary")
    tr.write_line("| case | faults injected | survived | messages lost | outcome | note |")
    tr.write_line("|---|---:|---:|---:|---|---|")
    for name, inj, surv, lost, outcome, note in rows:
        tr.write_line(f"| {name} | {inj} | {surv} | {lost} | {outcome} | {note} |")
    tried = len(rows)
    passed = sum(r[4] == "passed" for r in rows)
    tr.write_line(f"cases tried: {tried} (passed {passed}, skipped "
                  f"{sum(r[4] == 'skipped' for r in rows)}, failed "
                  f"{sum(r[4] == 'failed' for r in rows)}); faults injected: "
                  f"{sum(r[1] for r in rows)}, survived: {sum(r[2] for r in rows)}; "
                  f"messages lost: {sum(r[3] for r in rows)}")


