"""Analysis that follows the data (issue 12): bags of other writers (rosbags MCAP and
sqlite3, mcap_ros2, rosbags-convert copies), jittered, lagging, missing and zero stamps,
with and without /obstacles, a repaired (cut-short) bag. Never written by this package's
recorder; the headless run is the reference."""

from __future__ import annotations

import io
import json
import shutil
import subprocess
import sys
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import numpy as np
import pytest
from analysis_bags import TINY_SCENARIO, write_mcap_ros2, write_rosbags

from apf_multi.bag.run import read_run
from apf_multi.cli import main
from apf_multi.core.metrics import summarize
from apf_multi.core.runner import run
from apf_multi.core.scenario import parse_scenario_text


@pytest.fixture(scope="module")
def tiny():
    return run(parse_scenario_text(TINY_SCENARIO, "tiny.yaml"))


@pytest.fixture(scope="module")
def want(tiny):
    return summarize(tiny.trace, tiny.scenario, tiny.supervisor, tiny.wall_time)


def analyze(*argv: object) -> tuple[int, dict, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        code = main(["analyze", *map(str, argv), "--json"])
    return code, json.loads(out.getvalue()) if code == 0 else {}, err.getvalue()


def test_a_1_ms_lag_keeps_every_robots_last_sample(tmp_path, tiny, want):
    """Robot 2's stamps 1 ms behind robot 1's (any real recording): its final sample, the
    one at its goal, stays on the grid, so it is reached as in the headless run."""
    bag = write_rosbags(tmp_path / "lag", tiny, storage="mcap",
                        stamp_offsets={"robot2": 0.001})
    code, got, err = analyze(bag)
    assert code == 0, err
    for name, robot in want["robots"].items():
        assert got["robots"][name]["reached"] == robot["reached"] is True, name
        assert got["robots"][name]["final_distance_to_goal"] == pytest.approx(
            robot["final_distance_to_goal"], abs=1e-6)
        assert got["robots"][name]["time_to_goal"] == pytest.approx(
            robot["time_to_goal"], abs=0.002)
    assert "resampled" in err


def test_jittered_stamps_give_the_headless_outcome(tmp_path, tiny, want):
    """Random 0-20 ms on every odometry stamp of both robots (seeded)."""
    bag = write_mcap_ros2(tmp_path / "jitter.mcap", tiny,
                          jitter={"robot1": 0.02, "robot2": 0.02}, seed=3)
    code, got, err = analyze(bag)
    assert code == 0, err
    assert got["collisions"] == want["collisions"]
    for name, robot in want["robots"].items():
        mine = got["robots"][name]
        assert mine["reached"] == robot["reached"], name
        assert mine["time_to_goal"] == pytest.approx(robot["time_to_goal"], abs=0.06)
        assert mine["path_length"] == pytest.approx(robot["path_length"], rel=0.01)
        assert mine["final_distance_to_goal"] == pytest.approx(
            robot["final_distance_to_goal"], abs=1e-6)


@pytest.mark.parametrize("writer", ["mcap_ros2", "rosbags_sqlite3"])
def test_zero_stamps_fall_back_to_receive_times_said_once(tmp_path, tiny, want, writer):
    """Header stamps all 0 (an unstamped driver), receive times fine: every message kept,
    the run's times from the receive times, one note."""
    kw = {"zero_stamps": {"robot1", "robot2"}}
    bag = (write_mcap_ros2(tmp_path / "zero.mcap", tiny, **kw) if writer == "mcap_ros2"
           else write_rosbags(tmp_path / "zero", tiny, storage="sqlite3", **kw))
    rec = read_run(bag)
    assert len(rec.trace.t) == len(tiny.trace.t)  # not one sample
    notes = [n for n in rec.notes if "receive times" in n]
    assert len(notes) == 1 and "/robot1/odom: 438 zero of 438" in notes[0]
    code, got, err = analyze(bag)
    assert code == 0 and err.count("receive times") == 1, err
    assert got["sim_time"] == pytest.approx(want["sim_time"], abs=1e-9)
    assert got["sources"]["sim_time"] == "bag odometry receive times"
    for name, robot in want["robots"].items():
        assert got["robots"][name]["reached"] == robot["reached"]
        assert got["robots"][name]["path_length"] == pytest.approx(robot["path_length"],
                                                                   abs=1e-9)


def test_obstacles_come_from_the_bag_when_it_has_them(tmp_path, tiny, want):
    """/obstacles in the bag decides; without it the scenario's obstacles are used, and the
    summary says which."""
    moved = [{"circle": {"center": [5.0, 2.0], "radius": 1.0}}]  # 1 m closer to the path
    bag = write_rosbags(tmp_path / "moved", tiny, storage="mcap", obstacles=moved)
    _, got, _ = analyze(bag)
    assert got["sources"]["robots"]["robot1"]["min_obstacle_clearance"].startswith(
        "obstacles: bag /obstacles")
    from dataclasses import replace

    from apf_multi.wire.markers import specs_to_obstacles

    there = replace(tiny.scenario, obstacles=specs_to_obstacles(moved),
                    obstacle_specs=tuple(moved))
    expected = summarize(tiny.trace, there, tiny.supervisor, 0.0)
    for name, robot in want["robots"].items():
        clearance = got["robots"][name]["min_obstacle_clearance"]
        assert clearance == expected["robots"][name]["min_obstacle_clearance"], name
        assert clearance < robot["min_obstacle_clearance"] - 0.5, name
    bare = write_rosbags(tmp_path / "none", tiny, storage="mcap", obstacles=False)
    _, got, _ = analyze(bare)
    assert got["sources"]["robots"]["robot1"]["min_obstacle_clearance"].startswith(
        "obstacles: scenario")
    for name, robot in want["robots"].items():
        assert got["robots"][name]["min_obstacle_clearance"] == pytest.approx(
            robot["min_obstacle_clearance"], abs=1e-9)


def test_goal_from_goal_pose_and_sources(tmp_path, tiny):
    bag = write_mcap_ros2(tmp_path / "goal.mcap", tiny, goal_poses={"robot2": (1.0, 2.0)})
    _, got, err = analyze(bag)
    assert got["sources"]["robots"]["robot2"]["reached"] == (
        "goal: bag /robot2/goal_pose (the last one)")
    assert got["sources"]["robots"]["robot1"]["reached"] == "goal: scenario"
    assert "goal of robot2 taken from the last /robot2/goal_pose" in err


def test_rosbags_convert_copies(tmp_path, tiny, want):
    """rosbags-convert of a headless bag: to sqlite3 with zstd message compression, and to
    ROS 1 and back; the copies (custom_data not carried) are analysed with --scenario."""
    scenario = tmp_path / "tiny.yaml"
    scenario.write_text(TINY_SCENARIO)
    src = tmp_path / "src"
    assert main(["run", str(scenario), "--bag", str(src)]) == 0
    exe = shutil.which("rosbags-convert") or str(Path(sys.executable).parent /
                                                  "rosbags-convert")
    copies = {
        "sqlite3_zstd": [["--src", src, "--dst", tmp_path / "c1", "--dst-storage", "sqlite3",
                          "--compress", "zstd", "--compress-mode", "message"]],
        "ros1_and_back": [["--src", src, "--dst", tmp_path / "c2.bag"],
                          ["--src", tmp_path / "c2.bag", "--dst", tmp_path / "c2",
                           "--dst-storage", "mcap"]],
    }
    for name, steps in copies.items():
        for step in steps:
            proc = subprocess.run([exe, *map(str, step)], capture_output=True, text=True,
                                  timeout=120)
            assert proc.returncode == 0, proc.stderr
        dst = tmp_path / ("c1" if name == "sqlite3_zstd" else "c2")
        code, got, err = analyze(dst, "--scenario", scenario)
        assert code == 0, (name, err)
        for key in ("collisions", "min_separation", "local_minimum", "boosts", "sim_time"):
            assert got[key] == pytest.approx(want[key], abs=1e-9), (name, key)
        for robot, values in want["robots"].items():
            for key, value in values.items():
                assert got["robots"][robot][key] == pytest.approx(value, abs=1e-9), (
                    name, robot, key)


def test_a_repaired_bag_says_it_was_cut_short(tmp_path, tiny):
    """A headless bag cut in the middle of its file (a killed recorder), repaired: the
    summary and the text say the recording ends early, with the time it ends."""
    from mcap.reader import make_reader

    from apf_multi.bag.headless import write_run_bag
    from apf_multi.bag.writer import BagWriter

    whole = write_run_bag(tiny, tmp_path / "whole")
    # the same messages in small chunks (a recorder flushes every 0.5 s)
    small = tmp_path / "small"
    with next(whole.glob("*.mcap")).open("rb") as fh:
        reader = make_reader(fh)
        custom = next(m.metadata for m in reader.iter_metadata() if m.name == "apf_multi")
        with BagWriter(small, custom_data=custom, flush_period=None, chunk_size=8192) as w:
            ids: dict[str, int] = {}
            for schema, channel, message in reader.iter_messages():
                if channel.topic not in ids:
                    ids[channel.topic] = w.add_topic(channel.topic, schema.name)
                w.write(ids[channel.topic], message.log_time, message.data)
    cut = tmp_path / "cut"
    cut.mkdir()
    data = next(small.glob("*.mcap")).read_bytes()
    (cut / "cut_0.mcap").write_bytes(data[:len(data) // 2])
    assert main(["bag", "repair", str(cut)]) == 0
    code, got, err = analyze(cut)
    assert code == 0, err
    ends = got["cut_short"]["ends_at"]
    assert 0 < ends < tiny.trace.t[-1]
    assert "cut short" in got["cut_short"]["reason"] and "cut short" in err
    out = io.StringIO()
    with redirect_stdout(out), redirect_stderr(io.StringIO()):
        main(["analyze", str(cut)])
    assert f"cut short: the recording ends at {ends:.2f} s" in out.getvalue()
    # the whole bag: not cut
    _, whole_summary, _ = analyze(whole)
    assert "cut_short" not in whole_summary


def test_a_bag_that_ends_before_the_run_did_says_so(tmp_path, tiny):
    """The bag carries its scenario, ends before its duration, robots short of their goals
    (a recorder stopped early, without a repair): cut short, with the end time."""
    short = np.flatnonzero(tiny.trace.t <= 5.0)
    topics = None
    del topics
    from dataclasses import replace

    trace = tiny.trace
    cut_trace = replace(trace, t=trace.t[short], pose=trace.pose[short], v=trace.v[short],
                        w=trace.w[short], boosted=trace.boosted[short],
                        v_cmd=trace.v_cmd[short], w_cmd=trace.w_cmd[short],
                        v_nav=trace.v_nav[short])
    bag = write_mcap_ros2(tmp_path / "early.mcap", replace(tiny, trace=cut_trace))
    _, got, err = analyze(bag)
    assert got["cut_short"]["ends_at"] == pytest.approx(5.0, abs=1e-9)
    assert "before the scenario's duration" in got["cut_short"]["reason"]
