"""``apf-multi analyze``: the summary of a bag equals ``summarize`` of the headless run.

Bags are written with mcap-ros2-support's writer (a bare .mcap) and with rosbags' writer
(a sqlite3 rosbag2 folder), never with this package's recorder; when the package's own
headless bag writer exists, ``apf-multi run --bag`` + ``apf-multi analyze`` are checked
end to end too.
"""

from __future__ import annotations

import io
import json
import math
import os
import subprocess
import sys
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest
from analysis_bags import DEADLOCK_SCENARIO, TINY_SCENARIO, write_mcap_ros2, write_rosbags

from apf_multi.cli import main
from apf_multi.cli.output import print_summary as _print_summary
from apf_multi.core.metrics import summarize
from apf_multi.core.runner import run
from apf_multi.core.scenario import load_scenario, parse_scenario_text

SCENARIOS = {"tiny": TINY_SCENARIO, "deadlock": DEADLOCK_SCENARIO}


@pytest.fixture(scope="module")
def scenario_files(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("scenarios")
    out = {}
    for name, text in SCENARIOS.items():
        out[name] = folder / f"{name}.yaml"
        out[name].write_text(text)
    return out


@pytest.fixture(scope="module")
def runs(scenario_files):
    out = {}
    for name, path in scenario_files.items():
        scenario = load_scenario(path)
        result = run(scenario)
        out[name] = (result, summarize(result.trace, scenario, result.supervisor,
                                       result.wall_time))
    return out


def cli(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def assert_same_summary(got: dict, want: dict, path: str = "") -> None:
    """Every key equal (floats to 1e-9), ``wall_time`` excepted; a bag's summary also says
    where its keys came from (``sources``), which a headless run's does not."""
    if not path:
        assert "sources" in got and "sources" not in want
        got = {k: v for k, v in got.items() if k != "sources"}
    assert set(got) == set(want), f"{path}: keys {sorted(got)} != {sorted(want)}"
    for key in want:
        if key == "wall_time":
            continue
        a, b = got[key], want[key]
        where = f"{path}.{key}"
        if isinstance(b, dict):
            assert_same_summary(a, b, where)
        elif isinstance(b, list):
            assert len(a) == len(b), where
            for i, (x, y) in enumerate(zip(a, b, strict=True)):
                if isinstance(y, dict):  # e.g. a deadlock: robots, start, end
                    assert_same_summary(x, y, f"{where}[{i}]")
                elif isinstance(y, list):
                    assert x == pytest.approx(y, abs=1e-9), f"{where}[{i}]"
                else:
                    assert x == pytest.approx(y, abs=1e-9), f"{where}[{i}]"
        elif isinstance(b, float):
            assert isinstance(a, float), where
            assert math.isclose(a, b, rel_tol=0, abs_tol=1e-9), f"{where}: {a} != {b}"
        else:
            assert a == b and type(a) is type(b), f"{where}: {a!r} != {b!r}"


WRITERS = {
    "mcap_ros2": lambda d, r: write_mcap_ros2(d / "run.mcap", r),
    "rosbags_sqlite3": lambda d, r: write_rosbags(d / "run_bag", r, storage="sqlite3"),
}


@pytest.mark.parametrize("writer", sorted(WRITERS))
@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_bag_summary_equals_headless_summary(tmp_path, runs, writer, name):
    result, want = runs[name]
    bag = WRITERS[writer](tmp_path, result)
    code, out, err = cli("analyze", bag, "--json")
    assert code == 0, err
    got = json.loads(out)
    assert_same_summary(got, want)
    assert {k: v for k, v in got.items() if k != "sources"} == {
        **want, "wall_time": got["wall_time"]}  # in fact bit-identical
    assert 0 < got["wall_time"] < 30
    assert err == ""


def test_the_two_scenarios_cover_the_schema(runs):
    """The agreement test above is only as good as the runs: make sure they exercise it."""
    tiny, deadlock = runs["tiny"][1], runs["deadlock"][1]
    assert tiny["boosts"] > 0 and tiny["supervisor"]
    assert all(r["reached"] and r["time_to_goal"] for r in tiny["robots"].values())
    assert deadlock["local_minimum"] and not deadlock["supervisor"]
    assert all(r["stuck_intervals"] for r in deadlock["robots"].values())
    assert all(r["min_obstacle_clearance"] is not None for r in tiny["robots"].values())


def test_text_output_is_the_run_format(tmp_path, runs):
    result, want = runs["tiny"]
    bag = write_mcap_ros2(tmp_path / "t.mcap", result)
    code, out, err = cli("analyze", bag)
    assert code == 0, err
    got_json = json.loads(cli("analyze", bag, "--json")[1])
    expected = io.StringIO()
    _print_summary({**want, "wall_time": got_json["wall_time"]}, out=expected)
    strip = [line for line in out.splitlines() if "wall" not in line]
    assert strip == [line for line in expected.getvalue().splitlines() if "wall" not in line]
    assert out.splitlines()[0].startswith("scenario tiny  supervisor on")


def test_compare_prints_both(tmp_path, runs):
    a = write_mcap_ros2(tmp_path / "a.mcap", runs["tiny"][0])
    b = write_rosbags(tmp_path / "b", runs["deadlock"][0])
    code, out, err = cli("analyze", a, "--compare", b, "--json")
    assert code == 0, err
    lines = out.splitlines()
    assert len(lines) == 2
    assert_same_summary(json.loads(lines[0]), runs["tiny"][1])
    assert_same_summary(json.loads(lines[1]), runs["deadlock"][1])
    code, out, _ = cli("analyze", a, "--compare", b)
    assert f"== {a}" in out and f"== {b}" in out


def test_plots_option_writes_the_figures(tmp_path, runs):
    bag = write_mcap_ros2(tmp_path / "p.mcap", runs["deadlock"][0])
    code, _, err = cli("analyze", bag, "--plots", tmp_path / "figs")
    assert code == 0, err
    for name in ("trajectories.png", "speed.png", "separation.png", "plots.json"):
        assert (tmp_path / "figs" / name).stat().st_size > 1000 or name == "plots.json"
        assert name in err or name == "plots.json"


def test_scenario_option(tmp_path, runs, scenario_files):
    result, want = runs["tiny"]
    bare = write_mcap_ros2(tmp_path / "bare.mcap", result, metadata={})
    code, out, err = cli("analyze", bare, "--json", "--scenario", scenario_files["tiny"])
    assert code == 0, err
    assert_same_summary(json.loads(out), want)


def test_without_any_scenario_every_metric_that_needs_none(tmp_path, runs):
    """No scenario in the bag and none given: paths, speeds, separations (centre distances),
    stuck intervals from the bag; what needs a goal or a radius is null, saying why."""
    # long enough a stall for the default stuck window (5 s; the scenario's is 1 s)
    scenario = parse_scenario_text(DEADLOCK_SCENARIO.replace("duration: 12.0",
                                                             "duration: 20.0"), "long.yaml")
    result = run(scenario)
    want = summarize(result.trace, scenario, result.supervisor, result.wall_time)
    bare = write_mcap_ros2(tmp_path / "bare.mcap", result, metadata={})
    code, out, err = cli("analyze", bare, "--json")
    assert code == 0, err
    got = json.loads(out)
    assert set(got["robots"]) == set(want["robots"])
    for name, robot in got["robots"].items():
        ref = want["robots"][name]
        assert robot["path_length"] == pytest.approx(ref["path_length"], abs=1e-9)
        assert robot["reached"] is None and robot["final_distance_to_goal"] is None
        assert robot["min_obstacle_clearance"] is None
        assert robot["stuck_intervals"], name  # both robots stall head-on
        assert got["sources"]["robots"][name]["reached"].startswith("unknown")
    radii = sum(r.radius for r in result.scenario.robots)
    assert got["min_separation"] == pytest.approx(want["min_separation"] + radii, abs=1e-9)
    assert "centre distance" in got["sources"]["min_separation"]
    assert got["collisions"] is None and got["supervisor"] is None
    assert got["boosts"] == want["boosts"]  # cmd_vel_nav vs cmd_vel are in the bag
    assert got["local_minimum"] is True
    code, text, err = cli("analyze", bare)
    assert code == 0 and "supervisor unknown" in text and "goal unknown" in text


def test_no_command_topics_boosts_null_with_a_reason(tmp_path, runs):
    result, _ = runs["tiny"]
    bag = write_rosbags(tmp_path / "nocmd", result, storage="mcap",
                        drop={"/robot1/cmd_vel", "/robot1/cmd_vel_nav", "/robot2/cmd_vel"})
    code, out, err = cli("analyze", bag, "--json")
    assert code == 0, err
    got = json.loads(out)
    assert got["boosts"] is None and "unknown" in got["sources"]["boosts"]
    assert got["sources"]["supervisor"].startswith("bag custom_data")
    code, text, _ = cli("analyze", bag)
    assert "boosts n/a (unknown" in text


def test_bad_inputs_exit_2_without_traceback(tmp_path, runs):
    not_bag = tmp_path / "readme.txt"
    not_bag.write_text("not a bag")
    (tmp_path / "empty").mkdir()
    no_odom = write_rosbags(tmp_path / "no_odom", runs["tiny"][0], only={"/clock"})
    cases = {
        tmp_path / "missing": "no such bag",
        not_bag: "not a bag",
        tmp_path / "empty": "no metadata.yaml",
        no_odom: "no odometry for /robot1/odom",
    }
    for path, message in cases.items():
        code, out, err = cli("analyze", path)
        assert code == 2, path
        assert message in err
        assert "Traceback" not in err and len(err.splitlines()) == 1
    # the installed console script, as a user runs it
    exe = Path(sys.executable).parent / "apf-multi"
    command = [str(exe)] if exe.exists() else [sys.executable, "-m", "apf_multi.cli"]
    proc = subprocess.run([*command, "analyze", str(tmp_path / "missing")], capture_output=True,
                          text=True, timeout=60, env=dict(os.environ))
    assert proc.returncode == 2
    assert "no such bag" in proc.stderr and "Traceback" not in proc.stderr


def test_end_to_end_with_the_package_bag_writer(tmp_path, scenario_files):
    pytest.importorskip("apf_multi.bag.headless")
    for name, path in scenario_files.items():
        bag_dir = tmp_path / f"{name}_bag"
        code, out, err = cli("run", path, "--bag", bag_dir, "--json")
        assert code == 0, err
        want = json.loads(out)
        code, out, err = cli("analyze", bag_dir, "--json")
        assert code == 0, err
        assert_same_summary(json.loads(out), want)
