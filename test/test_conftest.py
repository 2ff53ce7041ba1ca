"""The test plumbing itself (test/conftest.py): ``@pytest.mark.isolated`` turns a native
crash, a hang or a process left behind into a failure of that one test, with the process's
output, while the run goes on; passing and failing isolated tests report as if run here."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

pytest_plugins = ["pytester"]

CASES = textwrap.dedent("""\
    import ctypes, os, signal, subprocess, sys, time
    import pytest

    isolated = pytest.mark.isolated

    @pytest.fixture(scope="module")
    def module_state():
        yield "set up here"

    def test_here_first(module_state):  # (leaves the module set up for the next item)
        assert "APF_TEST_ISOLATED_REPORTS" not in os.environ

    @isolated
    def test_passes():
        assert os.environ["APF_TEST_ISOLATED_REPORTS"]  # it ran in a child

    @isolated
    def test_fails():
        assert 1 + 1 == 3, "plain failure"

    @isolated
    def test_segfaults():
        print("about to crash", flush=True)
        ctypes.string_at(0)

    @isolated
    @pytest.mark.timeout(1)
    def test_hangs_in_native_code():
        # neither pytest-timeout's SIGALRM nor the Ctrl-C that follows can end it
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM, signal.SIGINT})
        time.sleep(600)

    @isolated
    def test_leaves_a_process():
        proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"],
                                start_new_session=True)
        with open(os.environ["ORPHAN_PID_FILE"], "w") as out:
            out.write(str(proc.pid))

    @isolated
    def test_after_the_others():
        pass
    """)


def _alive(pid: int) -> bool:
    """Is ``pid`` a live process? A killed orphan can stay a zombie for a moment, until
    init reaps it: dead, not running (``kill -0`` still finds a zombie)."""
    try:
        state = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return False
    return "\nState:\tZ" not in state


def test_isolated_crash_hang_and_orphan_fail_one_test_each(pytester: pytest.Pytester,
                                                           monkeypatch, tmp_path) -> None:
    pytester.makeconftest(Path(__file__).with_name("conftest.py").read_text())
    pytester.makepyfile(test_cases=CASES, test_zz_next_module="def test_next_module():\n"
                        "    pass\n")
    pytester.makeini("[pytest]\ntimeout = 30\n")
    orphan = tmp_path / "orphan.pid"
    monkeypatch.setenv("ORPHAN_PID_FILE", str(orphan))
    monkeypatch.setenv("APF_TEST_ISOLATED_MARGIN", "3")  # the hang ends in 1 + 3 + 3 s
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", timeout=300)
    text = result.stdout.str()
    # the run itself finished (no crash took it down), with an outcome for every test (the
    # process left behind: an error in that test's teardown)
    result.assert_outcomes(passed=5, failed=3, errors=1)
    assert result.ret == pytest.ExitCode.TESTS_FAILED, text
    assert "plain failure" in text
    assert "the test process died by SIGSEGV" in text and "about to crash" in text
    assert "Fatal Python error: Segmentation fault" in text  # faulthandler's dump is kept
    assert "the test process hung (killed after" in text
    assert "left 1 process(es) running, stopped now" in text and "time.sleep(600)" in text
    assert not _alive(int(orphan.read_text()))  # the orphan was stopped, not left running
