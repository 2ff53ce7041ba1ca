"""The bag writer: real rosbag2 MCAP bags that rosbags and mcap both read, time-bounded
chunks, bag folders that are never overwritten; and the CDR message builders."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from bag_read import bag_info, mcap_counts, metadata_counts, rosbags_counts, topic_metadata
from mcap.reader import make_reader

from apf_multi.bag import messages as msgs
from apf_multi.bag.repair import scan_bag
from apf_multi.bag.writer import (
    LATCHED_QOS,
    MCAP_METADATA_NAME,
    SCENARIO_KEY,
    SUPERVISOR_KEY,
    BagWriter,
    message_definition,
    resolve_bag_path,
    run_custom_data,
)
from apf_multi.errors import BagError

SCENARIO_TEXT = "name: demo\nrobots:\n  - {name: r1, start: [0, 0], goal: [1, 1]}\n"
OBSTACLES = [{"circle": {"center": [1.0, 2.0], "radius": 0.5}},
             {"polygon": [[0.0, 0.0], [2.0, 0.0], [2.0, 1.0]]}]


def write_sample_bag(path: Path, n: int = 50) -> dict[str, int]:
    """One message of every type this package writes; returns per-topic counts."""
    with BagWriter(path, custom_data=run_custom_data(SCENARIO_TEXT, True)) as bag:
        odom = bag.add_topic("/r1/odom", msgs.ODOMETRY)
        cmd = bag.add_topic("/r1/cmd_vel", msgs.TWIST)
        nav = bag.add_topic("/r1/cmd_vel_nav", msgs.TWIST_STAMPED)
        goal = bag.add_topic("/r1/goal_pose", msgs.POSE_STAMPED)
        obst = bag.add_topic("/obstacles", msgs.MARKER_ARRAY, [LATCHED_QOS])
        clock = bag.add_topic("/clock", msgs.CLOCK)
        status = bag.add_topic("/supervisor/status", msgs.DIAGNOSTIC_ARRAY)
        values = msgs.status_values(master="r1", enabled=True, boosting=True, boosts=2,
                                    done=False, stuck=["r1"], reached=[])
        bag.write(obst, 0, msgs.obstacle_markers(OBSTACLES))
        bag.write(goal, 0, msgs.pose_stamped(0, 5.0, 6.0, 0.3))
        for k in range(n):
            t = k * 50_000_000
            bag.write(clock, t, msgs.clock(t))
            bag.write(odom, t, msgs.odometry(t, 0.1 * k, -0.2 * k, 0.01 * k, 1.0, 0.5,
                                             "odom", "r1/base_link"))
            bag.write(cmd, t, msgs.twist(1.0, -0.5))
            bag.write(nav, t, msgs.twist_stamped(t, 0.7, -0.5))
            bag.write(status, t, msgs.supervisor_status(t, values))
    return {"/r1/odom": n, "/r1/cmd_vel": n, "/r1/cmd_vel_nav": n, "/r1/goal_pose": 1,
            "/obstacles": 1, "/clock": n, "/supervisor/status": n}


def test_bag_reads_with_rosbags_and_mcap(tmp_path: Path) -> None:
    bag = tmp_path / "run"
    expected = write_sample_bag(bag)
    assert rosbags_counts(bag) == expected
    assert mcap_counts(bag / "run_0.mcap") == expected
    assert metadata_counts(bag) == expected
    info = bag_info(bag)
    assert info["files"][0]["message_count"] == info["message_count"]


def test_format_is_rosbag2_jazzy(tmp_path: Path) -> None:
    bag = tmp_path / "run"
    write_sample_bag(bag)
    info = bag_info(bag)
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["run_0.mcap"]
    assert info["ros_distro"] == "jazzy"
    assert info["custom_data"] == {SCENARIO_KEY: SCENARIO_TEXT, SUPERVISOR_KEY: "true"}
    assert info["duration"]["nanoseconds"] == 49 * 50_000_000
    topics = topic_metadata(info)
    obst = topics["/obstacles"]["offered_qos_profiles"]
    assert obst[0]["durability"] == "transient_local" and obst[0]["depth"] == 1
    assert topics["/r1/odom"]["offered_qos_profiles"][0]["reliability"] == "reliable"
    with (bag / "run_0.mcap").open("rb") as fh:
        reader = make_reader(fh)
        header = reader.get_header()
        summary = reader.get_summary()
        records = {m.name: m.metadata for m in reader.iter_metadata()}
    assert header.profile == "ros2"
    assert records[MCAP_METADATA_NAME] == info["custom_data"]
    assert records["rosbag2"]["ROS_DISTRO"] == "jazzy"
    assert yaml.safe_load(records["rosbag2"]["serialized_metadata"])["message_count"] == (
        info["message_count"])
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        assert channel.message_encoding == "cdr" and schema.encoding == "ros2msg"
        assert topics[channel.topic]["type"] == schema.name
        qos = yaml.safe_load(channel.metadata["offered_qos_profiles"])
        assert qos == topics[channel.topic]["offered_qos_profiles"]
        assert channel.metadata["topic_type_hash"] == (
            topics[channel.topic]["type_description_hash"])
        assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
    odom_schema = next(s for s in summary.schemas.values() if s.name == msgs.ODOMETRY)
    text = odom_schema.data.decode()
    # rosbag2's text: the installed .msg files as they are (comments included), each
    # dependency after a line of 80 '=' and "MSG: pkg/Type", as rosbag2 names it
    share = Path(sys.prefix) / "share"
    odom_msg = share / "nav_msgs" / "msg" / "Odometry.msg"
    if odom_msg.is_file():
        assert text.startswith(odom_msg.read_text())
        assert text.startswith("# This represents an estimate of a position")
        pose = (share / "geometry_msgs" / "msg" / "Pose.msg").read_text()
        assert "=" * 80 + "\nMSG: geometry_msgs/Pose\n" + pose in text
        assert text.count("\nMSG: ") == 9 and "MSG: std_msgs/Header\n" in text
    else:  # no installed interfaces: rosbags' text of the same definitions
        assert "=" * 80 + "\nMSG: geometry_msgs/Pose\n" in text
    # no YAML anchors / aliases, which rosbag2 never writes
    for raw in ((bag / "metadata.yaml").read_text(),
                records["rosbag2"]["serialized_metadata"]):
        assert "&id" not in raw and "*id" not in raw


@pytest.mark.ros  # skipped, with the reason, where no ROS 2 is installed at all
def test_type_hash_matches_the_installed_interface(tmp_path: Path) -> None:
    """rosbags' RIHS01 is the hash the real Jazzy interface packages ship (share/*.json):
    wherever rclpy is, so are they (a ROS install or the venv of the ROS wheels)."""
    import os
    import sys

    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
                if p] + [Path(sys.prefix)]
    for msgtype in (msgs.ODOMETRY, msgs.TWIST, msgs.MARKER_ARRAY, msgs.CLOCK):
        pkg, _, name = msgtype.split("/")
        found = [d for p in prefixes if (d := p / "share" / pkg / "msg" / f"{name}.json").exists()]
        assert found, f"no share/{pkg}/msg/{name}.json under {prefixes}"
        shipped = json.loads(found[0].read_text())["type_hashes"][0]["hash_string"]
        assert message_definition(msgtype)[1] == shipped, msgtype


def test_refuses_existing_folder(tmp_path: Path) -> None:
    bag = tmp_path / "run"
    bag.mkdir()
    with pytest.raises(BagError, match="exists already"):
        BagWriter(bag)
    assert list(bag.iterdir()) == []


def test_add_topic_twice_with_another_type_fails(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "run") as bag:
        first = bag.add_topic("/a", msgs.TWIST)
        assert bag.add_topic("/a", msgs.TWIST) == first
        with pytest.raises(BagError, match="recorded as"):
            bag.add_topic("/a", msgs.TWIST_STAMPED)
        with pytest.raises(BagError, match="unknown channel"):
            bag.write(first + 100, 0, b"")


def test_metadata_exists_while_open(tmp_path: Path) -> None:
    """A killed writer still leaves metadata.yaml with custom_data."""
    bag = BagWriter(tmp_path / "run", custom_data=run_custom_data(SCENARIO_TEXT, False))
    try:
        info = yaml.safe_load((tmp_path / "run" / "metadata.yaml").read_text())
        assert info["rosbag2_bagfile_information"]["custom_data"][SUPERVISOR_KEY] == "false"
    finally:
        bag.close()
    assert bag.close() == bag.metadata  # idempotent


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_chunks_are_bounded_in_time(tmp_path: Path) -> None:
    """With a 0.5 s flush period, 10 s of messages at 20 Hz give ~20 chunks (size alone
    would give one), each spanning at most 0.5 s."""
    clock = FakeClock()
    bag = tmp_path / "run"
    with BagWriter(bag, flush_period=0.5, auto_flush=False, clock=clock) as writer:
        ch = writer.add_topic("/r1/odom", msgs.ODOMETRY)
        for k in range(200):
            clock.now = k * 0.05
            writer.write(ch, k * 50_000_000, msgs.odometry(k * 50_000_000, k, 0, 0, 0, 0))
    with (bag / "run_0.mcap").open("rb") as fh:
        summary = make_reader(fh).get_summary()
    spans = [(c.message_end_time - c.message_start_time) / 1e9 for c in summary.chunk_indexes]
    assert 19 <= len(spans) <= 21
    assert max(spans) <= 0.5 + 1e-9


def test_flush_thread_closes_an_idle_chunk(tmp_path: Path) -> None:
    """One message and then silence: the background thread still puts it on disk."""
    bag = tmp_path / "run"
    writer = BagWriter(bag, flush_period=0.1)
    try:
        ch = writer.add_topic("/clock", msgs.CLOCK)
        writer.write(ch, 1, msgs.clock(1))
        began = time.monotonic()
        deadline = began + 5.0
        while scan_bag(bag)[0].get("/clock", 0) < 1:
            assert time.monotonic() < deadline, "the open chunk was never flushed"
            time.sleep(0.02)
        assert time.monotonic() - began < 2.0
    finally:
        writer.close()


def test_resolve_bag_path(tmp_path: Path) -> None:
    from datetime import datetime

    when = datetime(2025, 1, 2, 3, 4, 5)
    fresh = tmp_path / "new_bag"
    assert resolve_bag_path(fresh, "case2", when) == fresh  # a new path is the bag itself
    parent = tmp_path / "bags"
    first = resolve_bag_path(str(parent) + "/", "case2", when)  # trailing slash: a parent
    assert first == parent / "case2_20250102-030405" and parent.is_dir()
    first.mkdir()
    assert resolve_bag_path(parent, "case2", when) == parent / "case2_20250102-030405_2"
    write_sample_bag(tmp_path / "done", n=1)
    with pytest.raises(BagError, match="already a bag"):
        resolve_bag_path(tmp_path / "done", "case2", when)
    (tmp_path / "file").write_text("x")
    with pytest.raises(BagError, match="is a file"):
        resolve_bag_path(tmp_path / "file", "case2", when)
    assert resolve_bag_path(parent, "a b/c", when).name == "a_b_c_20250102-030405"


# ---------------------------------------------------------------------------------------
# messages


def test_batches_equal_one_at_a_time() -> None:
    rng = np.random.default_rng(1)
    n = 64
    stamps = rng.integers(0, 2 * 10**18, n)  # sec is an int32
    x, y, yaw, v, w = rng.normal(scale=50.0, size=(5, n))
    assert msgs.odometry_batch(stamps, x, y, yaw, v, w, "odom", "r9/base_link") == [
        msgs.odometry(s, *vals, "odom", "r9/base_link")
        for s, *vals in zip(stamps, x, y, yaw, v, w, strict=True)]
    assert msgs.twist_batch(v, w) == [msgs.twist(a, b) for a, b in zip(v, w, strict=True)]
    assert msgs.twist_stamped_batch(stamps, v, w) == [
        msgs.twist_stamped(s, a, b) for s, a, b in zip(stamps, v, w, strict=True)]
    assert msgs.clock_batch(stamps) == [msgs.clock(s) for s in stamps]


def test_messages_decode_to_the_numbers() -> None:
    odom = msgs.deserialize(msgs.odometry(1_500_000_000, 1.0, 2.0, 0.5, 0.7, -0.1, "odom",
                                          "r1/base_link"), msgs.ODOMETRY)
    assert (odom.header.stamp.sec, odom.header.stamp.nanosec) == (1, 500_000_000)
    assert odom.header.frame_id == "odom" and odom.child_frame_id == "r1/base_link"
    assert odom.pose.pose.position.x == 1.0 and odom.pose.pose.position.y == 2.0
    q = odom.pose.pose.orientation
    assert np.isclose(2 * np.arctan2(q.z, q.w), 0.5)
    assert odom.twist.twist.linear.x == 0.7 and odom.twist.twist.angular.z == -0.1
    arr = msgs.deserialize(msgs.obstacle_markers(OBSTACLES), msgs.MARKER_ARRAY)
    circle, poly = arr.markers
    assert (circle.ns, circle.id, circle.type) == ("circles", 0, 3)
    assert (circle.scale.x, circle.scale.y, circle.scale.z) == (1.0, 1.0, 1.0)
    assert (circle.pose.position.x, circle.pose.position.y) == (1.0, 2.0)
    assert (poly.ns, poly.id, poly.type) == ("polygons", 1, 4) and poly.scale.x == 0.2
    assert [(p.x, p.y) for p in poly.points] == [(0, 0), (2, 0), (2, 1), (0, 0)]
    assert circle.header.frame_id == "odom" and circle.color.a == 1.0
    values = msgs.status_values(master="r1", enabled=True, boosting=False, boosts=4,
                                done=True, stuck=["r1", "r2"], reached=["r2"])
    status = msgs.deserialize(msgs.supervisor_status(0, values), msgs.DIAGNOSTIC_ARRAY)
    assert {kv.key: kv.value for kv in status.status[0].values} == {
        "master": "r1", "enabled": "true", "boosting": "false", "boosts": "4",
        "done": "true", "stuck": "r1,r2", "reached": "r2", "no_progress": ""}
    assert [kv.key for kv in status.status[0].values] == list(msgs.STATUS_KEYS)
    assert status.status[0].level == 1 and status.status[0].message == "done; stuck: r1,r2"
    with pytest.raises(TypeError, match="no field"):
        msgs.make(msgs.TWIST, nonsense=1)


def test_definition_of_a_type_rosbags_lacks(tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """Custom interfaces come from share/<pkg>/msg/*.msg on AMENT_PREFIX_PATH."""
    msg_dir = tmp_path / "share" / "apf_test_msgs" / "msg"
    msg_dir.mkdir(parents=True)
    (msg_dir / "Probe.msg").write_text("geometry_msgs/Point where\napf_test_msgs/Tag tag\n")
    (msg_dir / "Tag.msg").write_text("string name\nint32 level\n")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path))
    text, rihs = message_definition("apf_test_msgs/msg/Probe")
    assert text.startswith("geometry_msgs/Point where\napf_test_msgs/Tag tag\n")
    assert "MSG: apf_test_msgs/Tag\nstring name\nint32 level" in text
    assert rihs.startswith("RIHS01_")
    with pytest.raises(BagError, match="unknown message type"):
        message_definition("apf_test_msgs/msg/Missing")
