"""A fleet's bag (odometry in each robot's own frame, as real bases publish it) is read in
the fleet frame by the fleet's pose source, so its summary is the run's: for each of the
three fleet files, a headless run written as its real robots would publish it is analyzed,
from the fleet file the bag carries and from ``--scenario FLEET_FILE``."""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from apf_multi.bag import messages as msgs
from apf_multi.bag import placement
from apf_multi.bag.run import read_run, summarize_run
from apf_multi.bag.writer import DEFAULT_QOS, BagWriter, run_custom_data
from apf_multi.core.runner import RunResult, run
from apf_multi.fleet import load_fleet, se2
from apf_multi.fleet.fleetfile import FleetConfig
from apf_multi.wire.names import POSE_ARRAY, POSE_WITH_COVARIANCE
from apf_multi.wire.poses import encode_pose_array, encode_pose_stamped

FLEETS = Path(__file__).resolve().parents[2] / "config" / "fleets"
DRIFT = np.array([0.7, -0.4, 0.3])  # where a localized robot's odometry frame really is


EVERY = 3  # a localization pose at samples 1, 4, 7, ...


def _odometry_frames(fleet: FleetConfig, samples: int) -> np.ndarray:
    """``(T, N, 3)``: where each robot's odometry frame sits in the fleet frame at each
    sample: its odom_origin (pose source odom), else somewhere else (mocap), moving at
    each localization pose (odometry drifts; each pose says where it has got to)."""
    origins = np.array([r.odom_origin for r in fleet.robots], dtype=float)
    frames = np.repeat(origins[None], samples, axis=0)
    if fleet.pose_source == "mocap":
        frames += DRIFT
    if fleet.pose_source == "localization":
        since = np.maximum(np.arange(samples) - 1, 0) // EVERY  # poses so far, less one
        frames += DRIFT * (1.0 + 0.2 * since[:, None, None])
    return frames


def _fleet_bag(path: Path, fleet: FleetConfig, result: RunResult, carry: bool,
               stamped: bool = True) -> Path:
    """``result`` as the fleet's robots publish it: odometry on each robot's topic in its own
    frames, its commands, and its pose source's topics (every 3rd sample localized); not
    ``stamped``: every header stamp zero (the bag's receive times then time the run)."""
    trace = result.trace
    stamps = np.round(trace.t * 1e9).astype(np.int64)
    header = stamps if stamped else np.zeros_like(stamps)
    frames = _odometry_frames(fleet, len(stamps))
    custom = (run_custom_data(fleet.scenario.text, result.supervisor, fleet.scenario.name)
              if carry else {})
    with BagWriter(path, custom_data=custom, flush_period=None, auto_flush=False) as bag:
        for i, r in enumerate(fleet.robots):
            own = se2.relative(frames[:, i], trace.pose[:, i])
            odom = msgs.odometry_batch(header, own[:, 0], own[:, 1], own[:, 2], trace.v[:, i],
                                       trace.w[:, i], r.odom_frame, r.base_frame)
            ch = bag.add_topic(r.odom_topic, msgs.ODOMETRY, [DEFAULT_QOS])
            for t, data in zip(stamps.tolist(), odom, strict=True):
                bag.write(ch, t, data)
            assert trace.v_cmd is not None and trace.w_cmd is not None
            v, w = trace.v_cmd[:-1, i], trace.w_cmd[:-1, i]
            cmds = (msgs.twist_stamped_batch(stamps[:-1], v, w) if r.stamped
                    else msgs.twist_batch(v, w))
            ch = bag.add_topic(r.cmd_vel_topic,
                               msgs.TWIST_STAMPED if r.stamped else msgs.TWIST, [DEFAULT_QOS])
            for t, data in zip(stamps[:-1].tolist(), cmds, strict=True):
                bag.write(ch, t, data)
            if fleet.pose_source == "localization":
                ch = bag.add_topic(r.pose_topic, POSE_WITH_COVARIANCE, [DEFAULT_QOS])
                for k in range(1, len(stamps), EVERY):  # now and then, not at the start
                    x, y, yaw = trace.pose[k, i]
                    pose = encode_pose_stamped(int(header[k]), x, y, yaw, fleet.frame)
                    bag.write(ch, int(stamps[k]), pose + struct.pack("<36d", *([0.01] * 36)))
        if fleet.pose_source == "mocap":
            ch = bag.add_topic(fleet.poses_topic, POSE_ARRAY, [DEFAULT_QOS])
            for k, t in enumerate(stamps.tolist()):
                bag.write(ch, t, encode_pose_array(trace.pose[k], int(header[k]), fleet.frame))
    return path


def _placed(summary: dict[str, Any]) -> dict[str, Any]:
    """The keys the robots' placement decides."""
    robots = {name: {key: r[key] for key in ("reached", "time_to_goal", "path_length",
                                              "final_distance_to_goal",
                                              "min_obstacle_clearance")}
              for name, r in summary["robots"].items()}
    return {"min_separation": summary["min_separation"],
            "collisions": summary["collisions"], "robots": robots}


def _close(a: Any, b: Any) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k]) for k in a)
    if isinstance(a, float) and isinstance(b, float):
        return abs(a - b) <= 1e-9
    return bool(a == b)


@pytest.mark.parametrize("name", ["diff_drive", "nav2", "mocap"])
def test_a_fleet_bag_is_read_in_the_fleet_frame(tmp_path: Path, name: str,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """Each pose source: the summary of the bag equals the run's on every key the placement
    decides (1e-9: a frame change and back rounds), from the fleet file the bag carries and
    from the file given. Read without placing (broken: the odometry as it is) the same bag
    gives other numbers, so the comparison can fail."""
    fleet = load_fleet(FLEETS / f"{name}.yaml")
    result = run(fleet.scenario)
    expected = _placed(result.summary().to_dict())
    assert expected["robots"] and any(r["reached"] for r in expected["robots"].values())

    carried = read_run(_fleet_bag(tmp_path / "carried", fleet, result, carry=True))
    assert _close(_placed(summarize_run(carried)), expected), carried.notes
    assert fleet.frame in summarize_run(carried)["sources"]["poses"]

    given = read_run(_fleet_bag(tmp_path / "given", fleet, result, carry=False),
                     scenario=FLEETS / f"{name}.yaml")
    assert _close(_placed(summarize_run(given)), expected), given.notes

    monkeypatch.setattr(placement, "place", lambda *args, **kwargs: "not placed")
    unplaced = read_run(tmp_path / "carried")
    assert not _close(_placed(summarize_run(unplaced)), expected)


def test_a_localized_bag_without_poses_says_how_it_placed_the_robots(tmp_path: Path) -> None:
    """A localization fleet whose bag has no poses: each robot is placed by its odom_origin,
    and a note says so for every robot."""
    fleet = load_fleet(FLEETS / "nav2.yaml")
    result = run(fleet.scenario)
    local = type(fleet)(**{**fleet.__dict__, "pose_source": "odom"})
    bag = _fleet_bag(tmp_path / "bag", local, result, carry=False)
    recorded = read_run(bag, scenario=FLEETS / "nav2.yaml")
    assert sum("no localization pose" in n for n in recorded.notes) == len(fleet.robots)
    assert _close(_placed(summarize_run(recorded)), _placed(result.summary().to_dict()))


@pytest.mark.parametrize("name", ["nav2", "mocap"])
def test_an_unstamped_fleet_bag_is_placed_by_receive_times(tmp_path: Path, name: str) -> None:
    """Every header stamp zero (an unstamped driver): the run is timed by the bag's receive
    times, the poses too, and the numbers are the run's. Broken once (the poses timed by
    their zero stamps): fails."""
    fleet = load_fleet(FLEETS / f"{name}.yaml")
    result = run(fleet.scenario)
    recorded = read_run(_fleet_bag(tmp_path / "bag", fleet, result, carry=True,
                                   stamped=False))
    assert summarize_run(recorded)["sources"]["sim_time"] == "bag odometry receive times"
    assert _close(_placed(summarize_run(recorded)), _placed(result.summary().to_dict()))


def test_a_localized_bag_read_without_its_fleet_file_says_so(tmp_path: Path) -> None:
    """A bag with localization poses (a fleet's) read without a fleet file: one note says the
    odometry is read as one frame and to give the fleet file; a bag without such poses has
    no such note. Broken once (the note never given): fails."""
    fleet = load_fleet(FLEETS / "nav2.yaml")
    result = run(fleet.scenario)
    hint = "give the fleet file (--scenario FLEET_FILE)"
    unplaced = read_run(_fleet_bag(tmp_path / "nav2", fleet, result, carry=False))
    assert sum(hint in n and "/robot1/amcl_pose" in n for n in unplaced.notes) == 1, (
        unplaced.notes)
    odom_only = load_fleet(FLEETS / "mocap.yaml")
    plain = read_run(_fleet_bag(tmp_path / "mocap", odom_only, run(odom_only.scenario),
                                carry=False))
    assert not any(hint in n for n in plain.notes), plain.notes


def test_a_pose_just_after_an_odometry_sample_is_after_it(tmp_path: Path) -> None:
    """Wall-clock stamps (~1.7e18 ns, which float64 rounds to 256 ns): a localization pose
    100 ns after an odometry sample places the samples after it, not that sample, and its
    offset is the odometry's 100 ns later (interpolated). A robot in its own odometry frame
    driving along x at 1 m/s (10 Hz), a first pose at its first sample, a second, with
    another offset, 100 ns after sample 5: samples 0..5 by the first, 6.. by the second.
    Broken once (the stamps as float64): sample 5 is placed by the second pose, fails;
    only the interpolation in wall-clock float ns: the later samples are 1e-7 m off, fails."""
    fleet = load_fleet(FLEETS / "nav2.yaml")
    wall, step, samples, j = 1_700_000_000 * 10**9, 10**8, 10, 5
    stamps = wall + step * np.arange(samples, dtype=np.int64)
    x = 0.1 * np.arange(samples)  # m in the odometry frame: 1 m/s
    odom = np.column_stack([x, np.zeros(samples), np.zeros(samples)])
    first, second = np.array([1.0, 2.0, 0.3]), np.array([1.5, 1.8, 0.35])
    later = np.array([x[j] + 1e-7, 0.0, 0.0])  # the odometry 100 ns after sample j
    poses = [(int(stamps[0]), se2.compose(first, odom[0])),
             (int(stamps[j]) + 100, se2.compose(second, later))]
    with BagWriter(tmp_path / "bag", flush_period=None, auto_flush=False) as bag:
        for r in fleet.robots:
            ch = bag.add_topic(r.odom_topic, msgs.ODOMETRY, [DEFAULT_QOS])
            data = msgs.odometry_batch(stamps, x, odom[:, 1], odom[:, 2], np.ones(samples),
                                       np.zeros(samples), r.odom_frame, r.base_frame)
            for t, message in zip(stamps.tolist(), data, strict=True):
                bag.write(ch, t, message)
            ch = bag.add_topic(r.pose_topic, POSE_WITH_COVARIANCE, [DEFAULT_QOS])
            for t, (px, py, pyaw) in poses:
                pose = encode_pose_stamped(t, px, py, pyaw, fleet.frame)
                bag.write(ch, t, pose + struct.pack("<36d", *([0.01] * 36)))
    recorded = read_run(tmp_path / "bag", scenario=FLEETS / "nav2.yaml")
    want = np.concatenate([se2.compose(first, odom[:j + 1]), se2.compose(second, odom[j + 1:])])
    for i in range(len(fleet.robots)):
        np.testing.assert_allclose(recorded.trace.pose[:, i], want, rtol=0, atol=1e-9)
    assert not any("before its first localization pose" in n for n in recorded.notes), (
        recorded.notes)
