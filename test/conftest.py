"""Shared test plumbing: DDS isolation, the ``ros`` marker, and a colcon-built prefix.

* Every test session runs with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (no multicast off
  the machine) and its own ``ROS_DOMAIN_ID`` in 1..100, reserved with a lock file so two
  sessions on one machine never share a domain. ``APF_TEST_ROS_DOMAIN_ID`` pins it.
* ``@pytest.mark.ros`` skips a test, with the reason, when ``rclpy`` cannot be imported;
  with ``APF_TEST_REQUIRE_ROS=1`` (scripts/test.sh, whose env.sh installs ROS) it fails.
* ``colcon_prefix`` (session fixture) builds this package with colcon into a temp dir and
  returns where it landed, plus the environment of its ``setup.bash``, so tests can run
  ``<prefix>/lib/apf_multi/<exe>`` the way ``ros2 run apf_multi <exe>`` does.
"""

from __future__ import annotations

import fcntl
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = 'apf_multi'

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
