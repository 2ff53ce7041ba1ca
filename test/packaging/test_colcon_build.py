"""A plain `colcon build` of apf_multi gives the layout `ros2 run` and launch files rely on."""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
import warnings
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
PACKAGE = 'apf_multi'
ROS_EXECUTABLES = ['sim', 'planner', 'supervisor', 'recorder', 'replay']
EXECUTABLES = ['apf-multi', *ROS_EXECUTABLES]

FIND_PREFIX = (
    'from ament_index_python.packages import get_package_prefix; '
    f'print(get_package_prefix({PACKAGE!r}))'
)


def _package_prefix_via_setup_bash(install_base: Path) -> Path:
    """`source install/setup.bash`, then ask the ament index, as a ROS user's shell would."""
    env = dict(os.environ)
    # The venv of the ROS wheels is an ament prefix that nothing else puts on the path.
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(
        [sys.prefix] + [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p])
    script = (f'source {shlex.quote(str(install_base / "setup.bash"))} && '
              f'{shlex.quote(sys.executable)} -c {shlex.quote(FIND_PREFIX)}')
    result = subprocess.run(['bash', '-c', script], env=env, capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr
    return Path(result.stdout.strip().splitlines()[-1])


def test_ament_index_finds_the_colcon_install(colcon_prefix) -> None:
    prefix = _package_prefix_via_setup_bash(colcon_prefix.install_base)
    assert prefix == colcon_prefix.prefix
    assert (prefix / 'share/ament_index/resource_index/packages' / PACKAGE).is_file()
    assert (prefix / 'share' / PACKAGE / 'package.xml').is_file()


def test_executables_are_where_ros2_run_looks(colcon_prefix) -> None:
    for name in EXECUTABLES:
        exe = colcon_prefix.exe(name)
        assert exe.is_file(), f'{exe} missing (setup.cfg install_scripts?)'
        assert os.access(exe, os.X_OK), f'{exe} not executable'
        # The entry-point script must run under this venv's interpreter (it has the deps).
        shebang = exe.read_text().splitlines()[0]
        assert shebang.startswith('#!') and Path(shebang[2:].split()[0]).is_relative_to(
            sys.prefix), shebang
    assert not (colcon_prefix.prefix / 'bin').exists(), 'scripts leaked into <prefix>/bin'
    installed = sorted(p.name for p in (colcon_prefix.prefix / 'lib' / PACKAGE).iterdir())
    assert installed == sorted(EXECUTABLES), installed  # ROS names only, no apf-multi-*


def test_venv_bin_has_only_apf_multi_names() -> None:
    """`pip install` (scripts/env.sh) puts `apf-multi` and `apf-multi-*` on the PATH, never
    a generic `sim` or `planner`."""
    from importlib.metadata import distribution

    scripts = sorted(ep.name for ep in distribution(PACKAGE).entry_points
                     if ep.group == 'console_scripts')
    assert scripts == sorted(['apf-multi', *(f'apf-multi-{n}' for n in ROS_EXECUTABLES)])
    bin_dir = Path(sys.executable).parent
    for name in scripts:
        assert os.access(bin_dir / name, os.X_OK), f'{bin_dir / name} missing'
    for name in ROS_EXECUTABLES:
        assert not (bin_dir / name).exists(), f'{bin_dir / name}: a generic name on the PATH'


def test_symlink_install_keeps_the_ros_names(tmp_path) -> None:
    """`colcon build --symlink-install` (setup.py develop) writes the same names into
    lib/apf_multi, and they run."""
    env = dict(os.environ)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(
        [sys.prefix] + [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p])
    install = tmp_path / 'install'
    cmd = [str(Path(sys.executable).parent / 'colcon'),
        '--log-base', str(tmp_path / 'log'), 'build', '--symlink-install',
        '--base-paths', str(REPO), '--packages-select', PACKAGE,
        '--build-base', str(tmp_path / 'build'), '--install-base', str(install)]
    result = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True,
                            text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]
    lib = install / PACKAGE / 'lib' / PACKAGE
    assert sorted(p.name for p in lib.iterdir()) == sorted(EXECUTABLES)
    help_text = subprocess.run([str(lib / 'replay'), '--help'], capture_output=True,
                               text=True, timeout=60, env=env)
    assert help_text.returncode == 0 and 'usage' in help_text.stdout, help_text.stderr


def test_config_and_launch_files_are_installed(colcon_prefix) -> None:
    share = colcon_prefix.prefix / 'share' / PACKAGE
    for sub, pattern in (('config', '*.yaml'), ('config/fleets', '*.yaml'), ('launch', '*.py')):
        source = sorted(p.name for p in (REPO / sub).glob(pattern))
        installed = sorted(p.name for p in (share / sub).glob(pattern))
        assert installed == source, f'share/{PACKAGE}/{sub}/{pattern} differs from {sub}/'
    if not any((REPO / 'config').glob('*.yaml')):
        warnings.warn('config/ has no *.yaml yet: nothing to check there', stacklevel=1)


def test_setup_bash_puts_the_install_on_the_python_path(colcon_prefix) -> None:
    code = f'import {PACKAGE}, sys; print({PACKAGE}.__file__)'
    # Not from the repo root: `python -c` puts the cwd (the source tree) first on sys.path.
    result = subprocess.run([sys.executable, '-c', code], env=colcon_prefix.env,
                            cwd=colcon_prefix.install_base, capture_output=True, text=True,
                            timeout=60, check=True)
    # The colcon install shadows the editable install in the venv.
    assert Path(result.stdout.strip()).is_relative_to(colcon_prefix.install_base)
