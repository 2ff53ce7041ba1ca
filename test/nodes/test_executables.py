"""The node executables' own arguments: ``-h`` lists the parameters the node declares and
exits 0; any other argument outside ``--ros-args`` is one error line and exit 2, before
anything starts (a flag it does not know must not start a run and write a bag)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
from nodes_util import write_scenario

pytestmark = pytest.mark.ros

EXECUTABLES = ["bringup", "planner", "supervisor", "recorder"]
HELP_LINE = re.compile(r"^  (\w+) \(default ")
RCLPY_OWN = {"use_sim_time", "start_type_description_service"}  # every rclpy node has them


def run(module: str, *args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", f"apf_multi.nodes.{module}", *args],
                          capture_output=True, text=True, timeout=60, cwd=cwd)


def helped(module: str, cwd: Path) -> list[str]:
    """The parameter names ``MODULE -h`` lists."""
    out = run(module, "-h", cwd=cwd)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("usage: "), out.stdout[:200]
    return [m.group(1) for line in out.stdout.splitlines() if (m := HELP_LINE.match(line))]


@pytest.mark.parametrize("module", EXECUTABLES)
@pytest.mark.parametrize("args", [["--bogus"], ["-x", "--ros-args", "-p", "record:=false"],
                                  ["--ros-args", "-p", "a:=1", "--", "stray"]])
def test_an_unknown_argument_is_one_line_and_exit_2_before_anything_starts(
        module: str, args: list[str], tmp_path: Path) -> None:
    out = run(module, *args, cwd=tmp_path)
    assert out.returncode == 2, (out.stdout, out.stderr)
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "unrecognized arguments" in lines[0], out.stderr
    assert "-h lists them" in lines[0] and not out.stdout
    assert not list(tmp_path.iterdir()), "it started: it wrote " + str(list(tmp_path.iterdir()))


def test_help_lists_every_parameter_the_nodes_declare(ros, tmp_path: Path) -> None:
    """What ``-h`` prints is what the node declares (``ros2 param list``), so the two cannot
    drift apart."""
    from apf_multi.nodes.bringup import BRINGUP_PARAMS
    from apf_multi.nodes.planner import PlannerNode
    from apf_multi.nodes.recorder import RecorderNode
    from apf_multi.nodes.supervisor import SupervisorNode

    path = write_scenario(tmp_path, "hx")
    nodes = {
        "planner": ros.add(PlannerNode(namespace="/hx", context=ros.context)),
        "supervisor": ros.add(SupervisorNode(context=ros.context)),
        "recorder": ros.add(RecorderNode(scenario_path=str(path), bag_dir=str(tmp_path / "b"),
                                         context=ros.context)),
    }
    declared = {name: set(node._parameters) - RCLPY_OWN for name, node in nodes.items()}
    declared["bringup"] = {p.name for p in BRINGUP_PARAMS}  # all the sim node declares
    nodes["recorder"].close()
    for module in EXECUTABLES:
        listed = helped(module, tmp_path)
        assert len(listed) == len(set(listed)), (module, listed)
        assert set(listed) == declared[module], (
            module, set(listed) ^ declared[module])


@pytest.mark.parametrize("module", EXECUTABLES)
def test_ros_arguments_rcl_cannot_parse_are_one_line_and_exit_2(module: str,
                                                                tmp_path: Path) -> None:
    """A missing --params-file: our one line, before rcl_init (which logs an [ERROR] of its
    own besides)."""
    out = run(module, "--ros-args", "--params-file", str(tmp_path / "missing.yaml"),
              cwd=tmp_path)
    assert out.returncode == 2, (out.stdout, out.stderr)
    lines = out.stderr.strip().splitlines()
    assert lines == [lines[0]] and lines[0].startswith("error: ROS arguments: "), out.stderr
    assert "missing.yaml" in lines[0] and "[ERROR]" not in out.stderr, out.stderr
