"""Packaging for apf_multi (ROS 2 Jazzy, build type ament_python).

Two ways to install, both supported:

* ``colcon build`` (the ROS way): console scripts land in ``<prefix>/lib/apf_multi/``
  (where ``ros2 run apf_multi <exe>`` looks) under their ROS names (``sim``, ``planner``,
  ``supervisor``, ``recorder``, ``replay``, and ``apf-multi``), data files under
  ``<prefix>/share/apf_multi``. That location comes from ``setup.cfg``.
* ``pip install -e .[test]`` (what ``scripts/env.sh`` does): console scripts land in the
  venv's ``bin/``, only ``apf-multi`` and ``apf-multi-*`` (``apf-multi-sim``, ...), no
  generic names on the PATH. See the comment in ``setup.cfg`` and ``pyproject.toml`` for why
  the ``lib/apf_multi`` setting does not leak into the pip install.
"""

import os
from glob import glob

from setuptools import find_packages, setup
from setuptools.command.develop import develop
from setuptools.command.install_scripts import install_scripts

PACKAGE = 'apf_multi'

# The ROS 2 Jazzy Python libraries as PyPI wheels (ros-jazzy-* meta wheels). Only installed
# where no system ROS 2 provides rclpy (scripts/env.sh decides). There is no
# ros-jazzy-launch / ros-jazzy-launch-ros wheel on PyPI, so launch files need a real Jazzy.
ROS_WHEELS = [
    'ros-jazzy-rclpy',
    # rclpy alone has no middleware: without an rmw implementation rclpy.init() fails.
    'ros-jazzy-rmw-fastrtps-cpp',
    'ros-jazzy-geometry-msgs',
    'ros-jazzy-nav-msgs',
    'ros-jazzy-sensor-msgs',
    'ros-jazzy-visualization-msgs',
    'ros-jazzy-diagnostic-msgs',
    'ros-jazzy-rosgraph-msgs',
    'ros-jazzy-std-msgs',
    'ros-jazzy-builtin-interfaces',
    'ros-jazzy-rcl-interfaces',
    'ros-jazzy-ament-index-python',
]

# `apf-multi sweep --scheduler tcp://HOST:PORT` (a Dask distributed cluster) and the local
# Dask engine; optional: without it the sweep runs on a multiprocessing pool.
DASK_REQUIRES = [
    'dask',
    'distributed',
]

TEST_REQUIRES = [
    *DASK_REQUIRES,
    'pytest',
    'pytest-timeout',
    'hypothesis',
    'ruff>=0.17,<0.18',  # linters pinned to a minor: a new release's rules must not fail CI
    'mypy>=2.5,<2.6',  # --strict on apf_multi/core, bag and wire (scripts/test.sh)
    'types-PyYAML',
    # colcon itself (colcon-core pins setuptools<80, which `setup.py install/develop` needs);
    # the common extensions bring colcon-ros (ament_python), colcon-bash (setup.bash), ...
    'colcon-common-extensions',
    # robot bases on Eclipse Cyclone DDS (test/fleet/test_fleet_cyclone.py, interop with Fast
    # DDS). Its 11.x wheels (with the C library) are CPython 3.10-3.13 x86_64 Linux; elsewhere
    # pip would build the C library from source and fail, so not there: that test then skips.
    'cyclonedds>=11,<12; sys_platform == "linux" and platform_machine == "x86_64"'
    ' and python_version >= "3.10" and python_version < "3.14"',
]

CLI = {'apf-multi': 'apf_multi.cli:main'}

# The node executables under their ROS names, as `ros2 run apf_multi NAME` and launch files
# know them. Generic names like these must not land on a venv's PATH, so the console scripts
# are called `apf-multi-NAME`; installed into <prefix>/lib/apf_multi/ (colcon: setup.cfg)
# they get the ROS name back (the commands below).
NODES = {
    'sim': 'apf_multi.nodes.bringup:main',
    'planner': 'apf_multi.nodes.planner:main',
    'supervisor': 'apf_multi.nodes.supervisor:main',
    'recorder': 'apf_multi.nodes.recorder:main',
    'replay': 'apf_multi.nodes.replay:main',
}
ROS_NAMES = {f'apf-multi-{name}': name for name in NODES}
ROS_EXEC_DIR = ('lib', PACKAGE)
"""Where `ros2 run` looks (`<prefix>/lib/<package>/`): scripts there get their ROS names."""


def ros_script_name(script_name: str, directory: str) -> str:
    """``apf-multi-sim`` -> ``sim`` when the script goes to ``<prefix>/lib/apf_multi``;
    any other name or place is kept (a venv's bin/ keeps ``apf-multi-sim``)."""
    if tuple(os.path.normpath(directory).split(os.sep)[-2:]) == ROS_EXEC_DIR:
        return ROS_NAMES.get(script_name, script_name)
    return script_name


class InstallScripts(install_scripts):
    """`setup.py install` (colcon build): ROS names in lib/apf_multi."""

    def write_script(self, script_name, *args, **kwargs):
        return super().write_script(ros_script_name(script_name, self.install_dir),
                                    *args, **kwargs)


class Develop(develop):
    """`setup.py develop` (colcon build --symlink-install): ROS names in lib/apf_multi."""

    def write_script(self, script_name, *args, **kwargs):
        return super().write_script(ros_script_name(script_name, self.script_dir),
                                    *args, **kwargs)


setup(
    name=PACKAGE,
    version='0.1.0',
    description='Multi-robot artificial potential fields for ROS 2 Jazzy',
    license='Apache-2.0',
    maintainer='apf_multi maintainers',
    maintainer_email='apf_multi@example.com',
    python_requires='>=3.10',
    packages=find_packages(exclude=['test', 'test.*']),
    package_data={PACKAGE: ['py.typed']},  # PEP 561: the package ships its type hints
    # Relative paths on purpose: colcon requires data_files sources relative to the package.
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', sorted(glob('config/*.yaml'))),
        ('share/' + PACKAGE + '/config/fleets', sorted(glob('config/fleets/*.yaml'))),
        ('share/' + PACKAGE + '/launch', sorted(glob('launch/*.py'))),
    ],
    install_requires=[
        'numpy',
        'pyyaml',
        'mcap',
        'mcap-ros2-support',
        'rosbags',
        'matplotlib',
        'tqdm',
        # MCAP chunk compressions, read directly by apf_multi.bag.reader (mcap brings them)
        'zstandard',
        'lz4',
    ],
    extras_require={
        'ros': ROS_WHEELS,
        'dask': DASK_REQUIRES,
        'test': TEST_REQUIRES,
    },
    entry_points={
        'console_scripts': [f'{name} = {target}' for name, target in CLI.items()]
        + [f'apf-multi-{name} = {target}' for name, target in NODES.items()],
    },
    cmdclass={'install_scripts': InstallScripts, 'develop': Develop},
)
