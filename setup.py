"""Packaging for apf_multi (ROS 2 Jazzy, build type ament_python).

Two ways to install, both supported:

* ``colcon build`` (the ROS way): console scripts land in ``<prefix>/lib/apf_multi/``
  (where ``ros2 run apf_multi <exe>`` looks), data files under ``<prefix>/share/apf_multi``.
  That location comes from ``setup.cfg``.
* ``pip install -e .[test]`` (what ``scripts/env.sh`` does): console scripts land in the
  venv's ``bin/``. See the comment in ``setup.cfg`` and ``pyproject.toml`` for why the
  ``lib/apf_multi`` setting does not leak into the pip install.
"""

from glob import glob

from setuptools import find_packages, setup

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
    'ruff',
    'mypy',  # --strict on apf_multi/bag and apf_multi/wire (scripts/test.sh)
    'types-PyYAML',
    # colcon itself (colcon-core pins setuptools<80, which `setup.py install/develop` needs);
    # the common extensions bring colcon-ros (ament_python), colcon-bash (setup.bash), ...
    'colcon-common-extensions',
]

EXECUTABLES = {
    'apf-multi': 'apf_multi.cli:main',
    'sim': 'apf_multi.nodes.bringup:main',
    'planner': 'apf_multi.nodes.planner:main',
    'supervisor': 'apf_multi.nodes.supervisor:main',
    'recorder': 'apf_multi.nodes.recorder:main',
    'replay': 'apf_multi.nodes.replay:main',
}

setup(
    name=PACKAGE,
    version='0.1.0',
    description='Multi-robot artificial potential fields for ROS 2 Jazzy',
    license='Apache-2.0',
    maintainer='apf_multi maintainers',
    maintainer_email='apf_multi@example.com',
    python_requires='>=3.10',
    packages=find_packages(exclude=['test', 'test.*']),
    # Relative paths on purpose: colcon requires data_files sources relative to the package.
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', sorted(glob('config/*.yaml'))),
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
        'console_scripts': [f'{name} = {target}' for name, target in EXECUTABLES.items()],
    },
)
