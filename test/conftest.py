"""Shared test plumbing: DDS isolation, the ``ros`` marker, and a colcon-built prefix.

* Every test session runs with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (no multicast off
  the machine) and its own ``ROS_DOMAIN_ID`` in 1..100, reserved with a lock file so two
  sessions on one machine never share a domain. ``APF_TEST_ROS_DOMAIN_ID`` pins it.
* ``@pytest.mark.ros`` skips a test, with the reason, when ``rclpy`` cannot be imported;
  with ``APF_TEST_REQUIRE_ROS=1`` (scripts/test.sh, whose env.sh installs ROS) it fails.
* ``colcon_prefix`` (session fixture) builds this package with colcon into a temp dir and
  returns where it landed, plus the environment of its ``setup.bash``, so tests can run
  ``<prefix>/lib/apf_multi/<exe>`` the way ``ros2 run apf_multi <exe>`` does.
* ``@pytest.mark.isolated``: the test runs in a pytest process of its own, and its reports
  come back here as if it had run in this one. For tests that SIGKILL DDS peers of nodes they
  host: whatever the native code does in that process (a segfault, a hang) fails that test,
  with the process's output, and never takes the pytest run down. Processes the child leaves
  behind are stopped too.
"""

from __future__ import annotations

import contextlib
import faulthandler
import fcntl
import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import uuid
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = 'apf_multi'

# rclpy's EventsExecutor() calls faulthandler.enable(), which writes to sys.stderr: inside a
# test that is pytest's capture file, lost when a native crash ends the process. Such calls
# go to the real stderr instead (a copy made in pytest_configure, when capture is off), so a
# crash's Python stacks are seen.
_stderr_copy = None
_enable_faulthandler = faulthandler.enable


def _faulthandler_to_stderr(file=None, all_threads: bool = True) -> None:
    _enable_faulthandler(file=file or _stderr_copy or sys.stderr, all_threads=all_threads)

_domain_lock = None  # keeps the lock file open (and so the domain reserved) for the session


def _reserve_domain_id() -> int:
    """Pick a ROS_DOMAIN_ID in 1..100 starting from the pid; skip ids another session holds."""
    global _domain_lock
    pinned = os.environ.get('APF_TEST_ROS_DOMAIN_ID')
    if pinned:
        return int(pinned)
    start = os.getpid() % 100
    for i in range(100):
        domain = (start + i) % 100 + 1
        lock = open(Path(tempfile.gettempdir()) / f'apf_multi_ros_domain_{domain}.lock', 'w')  # noqa: SIM115
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        _domain_lock = lock
        return domain
    raise RuntimeError('all ROS domain ids 1..100 are held by other test sessions')


def pytest_configure(config: pytest.Config) -> None:
    global _stderr_copy
    _stderr_copy = os.fdopen(os.dup(2), 'w')
    faulthandler.enable = _faulthandler_to_stderr
    # Runs before collection, so even a test module that initialises rclpy at import time
    # sees these. Tests never use the user's discovery setting.
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_STATIC_PEERS', None)
    os.environ['ROS_DOMAIN_ID'] = str(_reserve_domain_id())
    os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    # a venv of the ROS wheels is an ament prefix that nothing puts on the path (env.sh does;
    # a bare `pytest` run should work the same)
    index = Path(sys.prefix) / 'share' / 'ament_index' / 'resource_index' / 'packages'
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    if index.is_dir() and sys.prefix not in prefixes:
        os.environ['AMENT_PREFIX_PATH'] = os.pathsep.join([sys.prefix, *prefixes])
    config.addinivalue_line('markers', 'ros: needs rclpy (skipped when it cannot be imported)')
    config.addinivalue_line('markers', 'isolated: runs in a pytest process of its own (a '
                            'native crash there fails this test, not the run)')
    global _CONFIG
    _CONFIG = config


def pytest_report_header(config: pytest.Config) -> str:
    return (f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')} "
            f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')}")


@cache
def _rclpy_import_error() -> str | None:
    try:
        import rclpy  # noqa: F401
    except Exception as exc:  # ImportError, or a broken C extension / missing rmw
        return f'{type(exc).__name__}: {exc}'
    return None


def pytest_runtest_setup(item: pytest.Item) -> None:
    if item.get_closest_marker('ros') is not None:
        error = _rclpy_import_error()
        if error is not None:
            why = f'rclpy cannot be imported ({error})'
            if os.environ.get('APF_TEST_REQUIRE_ROS') == '1':
                # scripts/test.sh has set ROS up (env.sh): a broken rclpy is a failure there
                pytest.fail(f'{why}; APF_TEST_REQUIRE_ROS=1', pytrace=False)
            pytest.skip(f'{why}; source scripts/env.sh')


@pytest.fixture(scope='session', autouse=True)
def ros_domain_id() -> int:
    """The session's ROS_DOMAIN_ID (set, with LOCALHOST discovery, before collection)."""
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    return int(os.environ['ROS_DOMAIN_ID'])


@dataclass(frozen=True)
class ColconPrefix:
    install_base: Path  # what --install-base got; holds setup.bash
    prefix: Path  # the package prefix, i.e. get_package_prefix('apf_multi')
    env: dict[str, str] = field(repr=False)  # os.environ after `source setup.bash`

    def exe(self, name: str) -> Path:
        """Where `ros2 run apf_multi <name>` finds the executable."""
        return self.prefix / 'lib' / PACKAGE / name


def ament_env(base: dict[str, str] | None = None) -> dict[str, str]:
    """``base`` (default os.environ) with this venv (an ament prefix of the ROS wheels) first
    on AMENT_PREFIX_PATH, as scripts/env.sh sets it."""
    env = dict(os.environ if base is None else base)
    paths = [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    if sys.prefix not in paths:
        paths.insert(0, sys.prefix)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(paths)
    return env


def _colcon_command() -> list[str]:
    colcon = Path(sys.executable).parent / 'colcon'
    if not colcon.exists():
        found = shutil.which('colcon')
        if found is None:
            pytest.fail("colcon not found: run `source scripts/env.sh` (installs '.[test]')")
        colcon = Path(found)
    return [str(colcon)]


@pytest.fixture(scope='session')
def colcon_prefix(tmp_path_factory: pytest.TempPathFactory) -> ColconPrefix:
    """Build the package with a plain (copying) ``colcon build`` once per session."""
    work = tmp_path_factory.mktemp('colcon')
    build, install, log = work / 'build', work / 'install', work / 'log'
    cmd = _colcon_command() + [
        '--log-base', str(log), 'build',
        '--base-paths', str(REPO), '--packages-select', PACKAGE,
        '--build-base', str(build), '--install-base', str(install),
        '--event-handlers', 'console_direct+',
    ]
    env = ament_env()
    result = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, (
        f'colcon build failed ({result.returncode}): {shlex.join(cmd)}\n'
        f'--- stdout ---\n{result.stdout[-8000:]}\n--- stderr ---\n{result.stderr[-8000:]}')
    # Capture the environment `source install/setup.bash` gives, NUL-separated.
    dump = subprocess.run(
        ['bash', '-c', f'source {shlex.quote(str(install / "setup.bash"))} && env -0'],
        env=env, capture_output=True, timeout=60, check=True).stdout
    setup_env = dict(item.split('=', 1) for item in dump.decode().split('\0') if '=' in item)
    return ColconPrefix(install_base=install, prefix=install / PACKAGE, env=setup_env)


# -- @pytest.mark.isolated: a test in a pytest process of its own ------------------------

_CONFIG: pytest.Config | None = None
_CHILD_REPORTS = 'APF_TEST_ISOLATED_REPORTS'  # in the child: the file its reports go to
_RUN_TOKEN = 'APF_TEST_ISOLATED_RUN'  # inherited by everything the child starts
# seconds the child gets beyond its own per-test timeout before it is interrupted (and as
# long again before it is killed)
_MARGIN = float(os.environ.get('APF_TEST_ISOLATED_MARGIN', '60'))


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    path = os.environ.get(_CHILD_REPORTS)
    if path and _CONFIG is not None:  # the child: each report as one JSON line, at once
        data = _CONFIG.hook.pytest_report_to_serializable(config=_CONFIG, report=report)
        with open(path, 'a', encoding='utf-8') as out:
            out.write(json.dumps(data) + '\n')


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> bool | None:
    if item.get_closest_marker('isolated') is None or os.environ.get(_CHILD_REPORTS):
        return None
    item.ihook.pytest_runtest_logstart(nodeid=item.nodeid, location=item.location)
    reports = _run_isolated(item)
    # this process set nothing up for the item, but an earlier item of its module may have
    # left the module's (or package's) setup for it: tear down to what ``nextitem`` needs, as
    # the teardown phase here would
    start = time.time()
    try:
        item.session._setupstate.teardown_exact(nextitem)
    except Exception as exc:  # a fixture finalizer of an earlier item failed
        reports = _one_per_phase([*reports, _failure(
            item, 'teardown', f'tearing down what earlier items set up: {exc!r}', start)])
    for report in reports:
        item.ihook.pytest_runtest_logreport(report=report)
    item.ihook.pytest_runtest_logfinish(nodeid=item.nodeid, location=item.location)
    return True


def _timeout(item: pytest.Item) -> float | None:
    """The per-test timeout pytest-timeout gives ``item`` (None: none)."""
    config = item.config
    if not config.pluginmanager.hasplugin('timeout'):
        return None
    marker = item.get_closest_marker('timeout')
    value = None
    if marker is not None:
        value = marker.args[0] if marker.args else marker.kwargs.get('timeout')
    if value is None:
        value = config.getoption('timeout') or config.getini('timeout')
    return float(value) if value else None


def _run_isolated(item: pytest.Item) -> list[pytest.TestReport]:
    """Run ``item`` in ``python -m pytest`` of its own; its reports, or failures saying how
    the process ended when it did not report every phase or died by a signal."""
    config = item.config
    if config.pluginmanager.hasplugin('timeout'):
        # pytest-timeout armed its timer around this hook: the child keeps its own
        config.hook.pytest_timeout_cancel_timer(item=item)
    timeout = _timeout(item)
    work = Path(tempfile.mkdtemp(prefix='apf_isolated_'))
    reports_file, output_file = work / 'reports.jsonl', work / 'output.txt'
    token = uuid.uuid4().hex
    cmd = [sys.executable, '-X', 'faulthandler', '-m', 'pytest',
           f"{item.path}::{item.nodeid.split('::', 1)[1]}", '-q', '-p', 'no:cacheprovider',
           f'--rootdir={config.rootpath}', f'--basetemp={work / "tmp"}',
           # no capture: a native crash's faulthandler dump (and every log line) reaches the
           # output file, not a capture buffer that dies with the process
           '--capture=no']
    if config.inipath is not None:
        cmd.append(f'-c={config.inipath}')
    if timeout is not None:
        cmd.append(f'--timeout={timeout:g}')
    env = dict(os.environ, **{_CHILD_REPORTS: str(reports_file), _RUN_TOKEN: token,
                              # the child uses this session's domain: nothing else runs now
                              'APF_TEST_ROS_DOMAIN_ID': os.environ['ROS_DOMAIN_ID']})
    start = time.time()
    with output_file.open('wb') as out:
        child = subprocess.Popen(cmd, cwd=work, env=env, stdout=out, stderr=subprocess.STDOUT,
                                 stdin=subprocess.DEVNULL, start_new_session=True)
        try:
            ended = _wait(child, None if timeout is None else timeout + _MARGIN)
        except KeyboardInterrupt:  # Ctrl-C here: the child (a session of its own) stops too
            with contextlib.suppress(ProcessLookupError):
                os.killpg(child.pid, signal.SIGINT)
            with contextlib.suppress(subprocess.TimeoutExpired):
                child.wait(timeout=10)
            with contextlib.suppress(ProcessLookupError):
                os.killpg(child.pid, signal.SIGKILL)
            _stop_left_behind(token)
            raise
    left = _stop_left_behind(token)
    reports = [config.hook.pytest_report_from_serializable(config=config, data=data)
               for data in _json_lines(reports_file)]
    output = output_file.read_text(encoding='utf-8', errors='replace')
    code = child.returncode
    problem = None
    if ended != 'exited':
        problem = f'the test process hung ({ended} after {time.time() - start:.0f} s)'
    elif code < 0:
        try:
            problem = f'the test process died by {signal.Signals(-code).name}'
        except ValueError:
            problem = f'the test process died by signal {-code}'
    elif code not in (0, 1) or not any(r.when == 'teardown' for r in reports):
        problem = f'the test process exited {code} without reporting every phase'
    if problem is not None:
        reported = {r.when: r for r in reports}
        when = ('setup' if 'setup' not in reported else
                'call' if reported['setup'].passed and 'call' not in reported else 'teardown')
        reports.append(_failure(item, when, f'{problem} (isolated run in {work})', start))
    if left:
        reports.append(_failure(item, 'teardown', f'the test process left {len(left)} '
                                f'process(es) running, stopped now: {left}', start))
    if any(r.failed for r in reports):  # the child ran with -s: its output, for the reader
        reports = _one_per_phase(reports)
        next(r for r in reports if r.failed).sections.append(
            ('isolated test process output (last 30 000 characters)', output[-30000:]))
    else:
        shutil.rmtree(work, ignore_errors=True)
    return reports


def _json_lines(path: Path) -> list[dict]:
    """The reports the child wrote (a line cut short by its death is not one)."""
    if not path.exists():
        return []
    out = []
    for line in path.read_text(encoding='utf-8').splitlines():
        with contextlib.suppress(json.JSONDecodeError):
            out.append(json.loads(line))
    return out


def _wait(child: subprocess.Popen, timeout: float | None) -> str:
    """Wait for ``child``; past ``timeout`` Ctrl-C its group (its fixtures' teardown stops
    what it started), then SIGKILL it. How it ended: exited, interrupted or killed."""
    try:
        child.wait(timeout=timeout)
        return 'exited'
    except subprocess.TimeoutExpired:
        pass
    with contextlib.suppress(ProcessLookupError):
        os.killpg(child.pid, signal.SIGINT)
    try:
        child.wait(timeout=_MARGIN)
        return 'interrupted'
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(child.pid, signal.SIGKILL)
        child.wait()
        return 'killed'


def _stop_left_behind(token: str) -> list[str]:
    """Stop (Ctrl-C, then SIGKILL) every process whose environment carries ``token``: what
    the child started and did not stop (all of it, if the child died). Their command lines."""
    def running() -> dict[int, str]:
        found = {}
        for proc in Path('/proc').iterdir():
            if not proc.name.isdigit():
                continue
            try:
                if f'{_RUN_TOKEN}={token}'.encode() in (proc / 'environ').read_bytes().split(b'\0'):
                    cmd = (proc / 'cmdline').read_bytes().replace(b'\0', b' ').decode(
                        errors='replace').strip()
                    if cmd:  # (a zombie has none: nothing to stop)
                        found[int(proc.name)] = cmd
            except OSError:
                continue
        return found

    left = running()
    for sig, grace in ((signal.SIGINT, 5.0), (signal.SIGKILL, 5.0)):
        for pid in running():
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, sig)
        deadline = time.monotonic() + grace
        while running() and time.monotonic() < deadline:
            time.sleep(0.1)
    return [f'{pid}: {cmd[:120]}' for pid, cmd in left.items()]


def _failure(item: pytest.Item, when: str, text: str, start: float) -> pytest.TestReport:
    return pytest.TestReport(item.nodeid, item.location, {k: 1 for k in item.keywords},
                             'failed', text, when, [], time.time() - start, start, time.time())


def _one_per_phase(reports: list[pytest.TestReport]) -> list[pytest.TestReport]:
    """One report per phase in setup, call, teardown order (a synthesized failure replaces a
    report of the same phase, or the phase's passing report): what the terminal expects."""
    by_when: dict[str, pytest.TestReport] = {}
    for report in reports:
        kept = by_when.get(report.when)
        if kept is None or (report.failed and not kept.failed):
            if kept is not None:  # (what the test recorded, e.g. its fault counts, stays)
                report.user_properties = [*kept.user_properties, *report.user_properties]
            by_when[report.when] = report
        elif report.failed and kept.failed:
            kept.longrepr = f'{kept.longrepr}\n\n{report.longrepr}'
            kept.sections.extend(report.sections)
    return [by_when[w] for w in ('setup', 'call', 'teardown') if w in by_when]
