"""Bad input to the command line and the analysis (issue 12's list): each is ONE line on
stderr naming the file, the field and the reason, exit status 2, never a traceback; a run
prints its summary before it fails to write an output, and says which output failed.

Cases (also in README's fault table): deeply nested YAML (RecursionError in PyYAML before),
in ``run``, ``analyze --scenario`` and ``sim -p scenario:=``; ``--trace`` into a missing
folder, onto a folder, onto /dev/full; ``--bag`` under /proc; ``--plots`` under a file; a
self-intersecting polygon (a pentagram) and a robot starting in one of its tips; a robot
name too long for ROS topic names; a newline in the scenario name; a NUL byte; garbage
metadata.yaml; a bag folder whose metadata.yaml names an .mcap that is not there.
"""

from __future__ import annotations

import io
import json
import os
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest
from faults_util import child_env, module_cmd, ros_args

from apf_multi.cli import main

SCENE = """\
name: small
step: 0.1
duration: 3.0
robots:
  - {name: r1, start: [0, 0, 0], goal: [4, 0], master: true}
"""
NESTED = "name: deep\nrobots: " + "[" * 500 + "\n"
PENTAGRAM = [[0, 10], [6, -8], [-9.5, 3], [9.5, 3], [-6, -8]]


def cli(*argv: object) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def one_line_exit_2(code: int, err: str, *words: str) -> bool:
    lines = err.strip().splitlines()
    return (code == 2 and len(lines) == 1 and lines[0].startswith("apf-multi: error: ")
            and "Traceback" not in err and all(w in lines[0] for w in words))


@pytest.fixture
def scene(tmp_path: Path) -> Path:
    path = tmp_path / "small.yaml"
    path.write_text(SCENE)
    return path


def test_nested_yaml_in_run_and_analyze(tmp_path: Path, scene: Path, faults) -> None:
    nested = tmp_path / "nested.yaml"
    nested.write_text(NESTED)
    code, out, err = cli("run", nested)
    ok = one_line_exit_2(code, err, str(nested), "line 2", "nested") and out == ""
    bag = tmp_path / "bag"
    assert cli("run", scene, "--bag", bag)[0] == 0
    code2, _, err2 = cli("analyze", bag, "--scenario", nested)
    ok2 = one_line_exit_2(code2, err2, str(nested), "nested")
    faults.fault(ok)
    faults.fault(ok2)
    assert ok, err
    assert ok2, err2


def test_nested_yaml_in_sim(procs, tmp_path: Path, faults) -> None:
    nested = tmp_path / "nested.yaml"
    nested.write_text(NESTED)
    proc = procs(module_cmd("bringup", *ros_args(scenario=nested)), child_env(), "sim")
    rc = proc.wait(60)
    ok = rc == 2 and "nested" in proc.stderr and "Traceback" not in proc.stderr
    faults.fault(ok)
    assert ok, proc.report()


@pytest.mark.parametrize("target", ["missing_dir", "a_dir", "dev_full"])
def test_trace_that_cannot_be_written(tmp_path: Path, scene: Path, target: str,
                                      faults) -> None:
    path = {"missing_dir": tmp_path / "nonexistent" / "x.csv", "a_dir": tmp_path,
            "dev_full": Path("/dev/full")}[target]
    if target == "dev_full" and not os.access("/dev/full", os.W_OK):
        pytest.skip("no writable /dev/full here")
    code, out, err = cli("run", scene, "--json", "--trace", path)
    summary = json.loads(out)  # printed before the output failed
    ok = one_line_exit_2(code, err, "--trace", str(path), "cannot be written") and (
        summary["scenario"] == "small")
    faults.fault(ok)
    assert ok, err


def test_bag_that_cannot_be_written(tmp_path: Path, scene: Path, faults) -> None:
    code, out, err = cli("run", scene, "--bag", "/proc/nope/")
    ok = one_line_exit_2(code, err, "--bag", "/proc/nope/") and out.startswith(
        "scenario small")
    faults.fault(ok)
    assert ok, err


def test_plots_under_a_file(tmp_path: Path, scene: Path, faults) -> None:
    bag = tmp_path / "bag"
    assert cli("run", scene, "--bag", bag)[0] == 0
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, out, err = cli("analyze", bag, "--plots", blocker / "plots")
    ok = one_line_exit_2(code, err, "--plots", str(blocker / "plots")) and out.startswith(
        "scenario small")
    faults.fault(ok)
    assert ok, err


def test_self_intersecting_polygon_is_refused(tmp_path: Path, faults) -> None:
    star = tmp_path / "star.yaml"
    star.write_text(SCENE.replace("start: [0, 0, 0]", "start: [0, 8.5, 0]") +
                    f"obstacles:\n  - polygon: {PENTAGRAM}\n")
    code, _, err = cli("run", star)
    ok = one_line_exit_2(code, err, str(star), "obstacles[0].polygon", "convex")
    faults.fault(ok)
    assert ok, err


@pytest.mark.parametrize("length,refused", [(234, False), (235, True)])
def test_robot_name_beyond_the_topic_limit(tmp_path: Path, length: int, refused: bool,
                                           faults) -> None:
    path = tmp_path / "long.yaml"
    path.write_text(SCENE.replace("name: r1", "name: " + "r" * length))
    code, _, err = cli("run", path, "--json")
    ok = one_line_exit_2(code, err, "robots[0].name", "234") if refused else code == 0
    faults.fault(ok)
    assert ok, err


@pytest.mark.parametrize("text,field", [
    ('name: "two\\nlines"\n' + SCENE.split("\n", 1)[1], "name"),
    (SCENE + "\0\n", "line 6"),
], ids=["newline_in_name", "nul_byte"])
def test_control_characters(tmp_path: Path, text: str, field: str, faults) -> None:
    path = tmp_path / "ctl.yaml"
    path.write_text(text)
    code, out, err = cli("run", path)
    ok = one_line_exit_2(code, err, str(path), field) and out == ""
    faults.fault(ok)
    assert ok, err


def test_garbage_metadata_and_a_missing_mcap(tmp_path: Path, scene: Path, faults) -> None:
    bag = tmp_path / "bag"
    assert cli("run", scene, "--bag", bag)[0] == 0
    garbage = tmp_path / "garbage"
    garbage.mkdir()
    (garbage / "metadata.yaml").write_bytes(b"\x00\xff{[: :\n\t- ]]")
    code, _, err = cli("analyze", garbage)
    ok = one_line_exit_2(code, err, str(garbage / "metadata.yaml"), "not rosbag2 metadata")
    for mcap in bag.glob("*.mcap"):
        mcap.unlink()
    code2, _, err2 = cli("analyze", bag)
    ok2 = one_line_exit_2(code2, err2, "metadata.yaml", "bag_0.mcap", "not in the bag folder"
                          ) and "killed" not in err2
    faults.fault(ok)
    faults.fault(ok2)
    assert ok, err
    assert ok2, err2
