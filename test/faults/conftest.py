"""Fixtures of the fault-injection suite, and its end-of-run summary.

* ``ros`` / ``procs``: as in test/nodes (an rclpy context per test; child processes killed
  by group at the end), reused from ``test/nodes/nodes_util.py``.
* ``faults``: a per-test :class:`FaultLog`. A test counts what it observed:
  ``faults.inject(n)`` when it puts faults in, ``faults.survive(n)`` after the assertions that
  show the system handled them (or ``faults.fault(ok)`` once the outcome ``ok`` is known),
  ``faults.lost`` for messages lost. The log travels with the
  test's teardown report (``user_properties``), so a test run in its own process
  (``@pytest.mark.isolated``, test/conftest.py) is counted the same way.
* ``pytest_terminal_summary`` prints one row per fault case: the counts as the test left
  them, whatever its outcome (a case that fails after 3 of 5 faults shows 5 injected, 3
  survived), and an outcome taken from all of its phases (an error in setup or teardown
  is a failure too). README's fault table is this table, grouped.
* the ``soak`` marker: the long run; ``.ci/run`` runs it (deselect with ``-m 'not soak'``).
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "nodes"))

from nodes_util import procs, ros  # noqa: E402, F401  (pytest fixtures)

_LOG_KEY = "fault_log"  # the user_properties entry of a fault case's teardown report


@dataclass
class FaultLog:
    """What one case observed: faults injected, faults it saw survived, messages lost."""

    case: str
    injected: int = 0
    survived: int = 0
    lost: int = 0
    note: str = ""

    def inject(self, n: int = 1) -> None:
        """``n`` faults were put in (count them before checking what they did)."""
        self.injected += n

    def survive(self, n: int = 1) -> None:
        """The test has seen the required behaviour after ``n`` of the injected faults."""
        if self.survived + n > self.injected:
            raise AssertionError(f"{self.case}: {self.survived + n} faults survived, "
                                 f"{self.injected} injected")
        self.survived += n

    def fault(self, survived: bool, n: int = 1) -> None:
        """``n`` faults put in whose outcome the test has already observed: ``survived``."""
        self.inject(n)
        if survived:
            self.survive(n)


@pytest.fixture
def faults(request: pytest.FixtureRequest) -> Iterator[FaultLog]:
    log = FaultLog(request.node.name)
    try:
        yield log
    finally:
        request.node.user_properties.append((_LOG_KEY, asdict(log)))


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "soak: long fault-free run (20 robots, ~30 sim min)")


@dataclass
class _Case:
    name: str
    outcome: str = "passed"  # passed | failed | error | skipped
    reason: str = ""  # why it was skipped
    log: dict | None = None


_CASES: dict[str, _Case] = {}  # by node id, in the order the cases ran


def _is_fault_case(nodeid: str) -> bool:
    return "faults" in Path(nodeid.split("::")[0]).parts


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    if not _is_fault_case(report.nodeid):
        return
    case = _CASES.setdefault(report.nodeid, _Case(report.nodeid.split("::")[-1]))
    if report.skipped and case.outcome == "passed":
        case.outcome = "skipped"
        longrepr = report.longrepr
        case.reason = str(longrepr[2]) if isinstance(longrepr, tuple) else ""
    elif report.failed:
        case.outcome = "failed" if report.when == "call" else (
            case.outcome if case.outcome == "failed" else "error")
    for key, value in report.user_properties:
        if key == _LOG_KEY:
            case.log = dict(value)


def pytest_terminal_summary(terminalreporter, exitstatus: int, config: pytest.Config) -> None:
    """The fault suite's table: case, faults injected/survived, messages lost, outcome."""
    if not _CASES:
        return
    rows = []
    for case in _CASES.values():
        log = case.log or {}
        note = case.reason if case.outcome == "skipped" else log.get("note", "")
        rows.append((case.name, log.get("injected", 0), log.get("survived", 0),
                     log.get("lost", 0), case.outcome, note))
    tr = terminalreporter
    tr.section("fault injection summary")
    tr.write_line("survived: faults after which the test saw the required behaviour (counted "
                  "by the test, whatever its outcome)")
    tr.write_line("| case | faults injected | survived | messages lost | outcome | note |")
    tr.write_line("|---|---:|---:|---:|---|---|")
    for name, inj, surv, lost, outcome, note in rows:
        tr.write_line(f"| {name} | {inj} | {surv} | {lost} | {outcome} | {note} |")
    count = {o: sum(r[4] == o for r in rows) for o in ("passed", "skipped", "failed", "error")}
    injected, survived = sum(r[1] for r in rows), sum(r[2] for r in rows)
    tr.write_line(f"cases tried: {len(rows)} (passed {count['passed']}, skipped "
                  f"{count['skipped']}, failed {count['failed']}, errors {count['error']}); "
                  f"faults injected: {injected}, survived: {survived}, not survived: "
                  f"{injected - survived}; messages lost: {sum(r[3] for r in rows)}")
