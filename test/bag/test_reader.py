"""apf_multi.bag.reader: numpy CDR decoding, bag kinds, trace rebuilding, errors.

The bags are written here with mcap-ros2-support's writer and with rosbags' writer
(sqlite3 and MCAP storage), never with this package's recorder, from headless runs.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest
from analysis_bags import (
    DEADLOCK_SCENARIO,
    TINY_SCENARIO,
    _build,
    run_messages,
    write_mcap_ros2,
    write_rosbags,
)

from apf_multi.bag import headless
from apf_multi.bag import reader as R
from apf_multi.core.runner import run
from apf_multi.core.scenario import parse_scenario_text
from apf_multi.errors import BagError
from apf_multi.wire.names import ODOMETRY


@pytest.fixture(scope="module")
def store():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


@pytest.fixture(scope="module")
def tiny():
    return run(parse_scenario_text(TINY_SCENARIO, "tiny.yaml"))


@pytest.fixture(scope="module")
def deadlock():
    return run(parse_scenario_text(DEADLOCK_SCENARIO, "deadlock.yaml"))


def _check_trace(rec: R.RecordedRun, result) -> None:
    ref = result.trace
    tr = rec.trace
    assert tr.names == ref.names
    assert np.array_equal(tr.t, ref.t)  # snapped to k * step: bit-identical
    assert np.array_equal(tr.pose[:, :, :2], ref.pose[:, :, :2])
    heading = np.angle(np.exp(1j * (tr.pose[:, :, 2] - ref.pose[:, :, 2])))
    assert np.abs(heading).max() < 1e-12
    assert np.array_equal(tr.v, ref.v)
    assert np.array_equal(tr.w, ref.w)
    assert np.array_equal(tr.boosted, ref.boosted)
    assert rec.boosts == result.boosts
    assert not rec.resampled
    assert np.array_equal(rec.goals, result.scenario.goals)
    last = len(ref.t) - 1
    assert np.array_equal(tr.v_cmd[:last], ref.v_cmd[:last])
    # the planner's speed before the strategy is in the bag for the master only (its
    # /MASTER/cmd_vel_nav); another robot's (before a governor capped it, say) is not, so
    # there the bag's v_nav is what was sent
    m = result.scenario.master_index
    assert np.array_equal(tr.v_nav[:last, m], ref.v_nav[:last, m])
    others = [i for i in range(len(tr.names)) if i != m]
    assert np.array_equal(tr.v_nav[:last, others], tr.v_cmd[:last, others])


@pytest.mark.parametrize("fixture", ["tiny", "deadlock"])
def test_mcap_ros2_writer_bag_gives_the_headless_trace(tmp_path, request, fixture):
    result = request.getfixturevalue(fixture)
    bag = write_mcap_ros2(tmp_path / "run.mcap", result)
    rec = R.read_run(bag)
    assert rec.scenario.text == result.scenario.text
    assert rec.scenario_from == "bag"
    assert rec.supervisor == result.supervisor
    assert rec.odometry_messages == 2 * len(result.trace.t)
    _check_trace(rec, result)


def test_sqlite3_rosbags_bag_gives_the_headless_trace(tmp_path, tiny):
    bag = write_rosbags(tmp_path / "sqlite_bag", tiny, storage="sqlite3")
    assert list(bag.glob("*.db3"))
    _check_trace(R.read_run(bag), tiny)
    # the bare .db3 of the same bag (no metadata.yaml, so no custom_data: scenario given)
    db3 = next(bag.glob("*.db3"))
    rec = R.read_run(db3, scenario=tiny.scenario)
    assert rec.scenario_from == tiny.scenario.source
    _check_trace(rec, tiny)


def test_rosbags_mcap_folder_fast_and_generic_paths_agree(tmp_path, tiny, monkeypatch):
    bag = write_rosbags(tmp_path / "mcap_bag", tiny, storage="mcap", stamped_cmd=True)
    topics = {"/robot1/odom", "/robot2/odom", "/robot1/cmd_vel", "/robot1/cmd_vel_nav"}
    with R.open_bag(bag) as source:
        assert isinstance(source, R.McapSource)
        fast = R.read_topics(source, topics)
    from apf_multi.bag.sources import identify

    with R.RosbagsSource(bag, identify(bag)) as source:
        generic = R.read_topics(source, topics)
    assert set(fast) == topics == set(generic)
    for topic in topics:
        for key in ("log_time", "stamp_ns", "linear", "angular"):
            assert np.array_equal(getattr(fast[topic], key), getattr(generic[topic], key))
    monkeypatch.undo()
    _check_trace(R.read_run(bag), tiny)


def test_mcap_without_message_indexes_is_scanned(tmp_path, tiny, store):
    from mcap.writer import IndexType, Writer

    path = tmp_path / "chunk_index_only.mcap"
    schemas, channels = {}, {}
    with path.open("wb") as fh:
        w = Writer(fh, index_types=IndexType.CHUNK, chunk_size=4096)
        w.start(profile="ros2", library="test")
        for topic, msgtype, log, msg in run_messages(tiny):
            if msgtype not in schemas:
                schemas[msgtype] = w.register_schema(
                    msgtype, "ros2msg", store.generate_msgdef(msgtype, ros_version=2)[0].encode())
            if topic not in channels:
                channels[topic] = w.register_channel(topic, "cdr", schemas[msgtype])
            raw = bytes(store.serialize_cdr(_build(store, msgtype, msg), msgtype))
            w.add_message(channels[topic], log, raw, log)
        w.add_metadata("apf_multi", {"apf_multi.scenario": tiny.scenario.text,
                                     "apf_multi.supervisor": "true"})
        w.finish()
    from apf_multi.bag.sources import mcap_summary

    summary = mcap_summary(path)
    assert summary.chunk_indexes and not any(c.message_index_offsets
                                             for c in summary.chunk_indexes)
    _check_trace(R.read_run(path), tiny)


def test_big_endian_messages_fall_back_to_rosbags(tmp_path, tiny, store):
    def to_big_endian(topic: str, raw: bytes) -> bytes:
        if topic != "/robot2/odom":
            return raw
        msg = store.deserialize_cdr(raw, ODOMETRY)
        return bytes(store.serialize_cdr(msg, ODOMETRY, little_endian=False))

    bag = write_rosbags(tmp_path / "be", tiny, storage="mcap", transform=to_big_endian)
    _check_trace(R.read_run(bag), tiny)


def test_malformed_odometry_is_a_bag_error(tmp_path, tiny):
    def cut(topic: str, raw: bytes) -> bytes:
        return raw[:100] if topic == "/robot1/odom" else raw

    bag = write_rosbags(tmp_path / "cut", tiny, storage="mcap", transform=cut)
    with pytest.raises(BagError, match="Odometry message on /robot1/odom cannot be decoded"):
        R.read_run(bag)


def test_unaligned_stamps_are_resampled(tmp_path, tiny):
    bag = write_mcap_ros2(tmp_path / "skew.mcap", tiny, stamp_offsets={"robot2": 0.02})
    rec = R.read_run(bag)
    assert rec.resampled
    assert any("resampled" in n for n in rec.notes)
    ref = tiny.trace
    # the grid runs from robot2's first stamp (0.02 s) to robot2's last one (the latest),
    # 50 ms apart: every robot's last sample is on it
    assert rec.trace.t[0] == pytest.approx(0.02, abs=1e-9)
    assert np.allclose(np.diff(rec.trace.t), 0.05, atol=1e-9)
    n = len(rec.trace.t)
    assert n == len(ref.t)
    assert rec.trace.t[-1] == pytest.approx(ref.t[-1] + 0.02, abs=1e-9)
    # robot2 is sampled at its own stamps; robot1 interpolated 40 % of the way to the next,
    # and held at its last pose for the final 20 ms
    assert np.allclose(rec.trace.pose[:, 1, :2], ref.pose[:, 1, :2], atol=1e-7)
    mid = 0.6 * ref.pose[:-1, 0, :2] + 0.4 * ref.pose[1:, 0, :2]
    assert np.allclose(rec.trace.pose[:-1, 0, :2], mid, atol=1e-7)
    assert np.array_equal(rec.trace.pose[-1, 0, :2], ref.pose[-1, 0, :2])
    assert np.allclose(rec.trace.v[:-1, 0], 0.6 * ref.v[:-1, 0] + 0.4 * ref.v[1:, 0],
                       atol=1e-7)
    assert any("robot1's odometry ends 0.020 s before the last sample" in n
               for n in rec.notes)


def test_goal_pose_overrides_the_scenario_goal(tmp_path, tiny):
    bag = write_mcap_ros2(tmp_path / "goal.mcap", tiny, goal_poses={"robot2": (1.0, 2.0)})
    rec = R.read_run(bag)
    assert rec.goals.tolist() == [list(tiny.scenario.goals[0]), [1.0, 2.0]]
    assert any("goal of robot2" in n for n in rec.notes)


def test_scenario_sources_and_missing_scenario(tmp_path, tiny):
    bare = write_mcap_ros2(tmp_path / "bare.mcap", tiny, metadata={})
    alone = R.read_run(bare)  # no scenario: the bag's own data only
    assert alone.scenario_from is None and alone.supervisor is None
    other = tiny.scenario.text.replace("name: tiny", "name: renamed")
    scenario_file = tmp_path / "renamed.yaml"
    scenario_file.write_text(other)
    rec = R.read_run(bare, scenario=scenario_file)
    assert rec.scenario.name == "renamed"
    assert rec.supervisor is True  # from the scenario when the bag does not say
    rec = R.read_run(write_mcap_ros2(tmp_path / "full.mcap", tiny), scenario=scenario_file)
    assert rec.scenario.name == "renamed"
    assert any("different scenario" in n for n in rec.notes)
    rec = R.read_run(write_rosbags(tmp_path / "off", tiny, custom={
        "apf_multi.scenario": tiny.scenario.text, "apf_multi.supervisor": "false"}))
    assert rec.supervisor is False


def test_errors(tmp_path, tiny):
    with pytest.raises(BagError, match="no such bag"):
        R.read_run(tmp_path / "missing")
    text = tmp_path / "notes.mcap"
    text.write_text("hello")
    with pytest.raises(BagError, match="not a bag"):
        R.read_run(text)
    empty = tmp_path / "folder"
    empty.mkdir()
    with pytest.raises(BagError, match="no metadata.yaml"):
        R.read_run(empty)
    killed = tmp_path / "killed.mcap"
    killed.write_bytes(write_mcap_ros2(tmp_path / "whole.mcap", tiny).read_bytes()[:5000])
    with pytest.raises(BagError, match="bag repair"):
        R.read_run(killed)
    bad_sqlite = tmp_path / "other.db3"
    sqlite3.connect(bad_sqlite).execute("create table x (a)").connection.commit()
    with pytest.raises(BagError, match="cannot be read as a bag"):
        R.read_run(bad_sqlite)


def test_bag_without_odometry(tmp_path, tiny):
    bag = write_rosbags(tmp_path / "no_odom", tiny, storage="mcap", only={"/clock"})
    with pytest.raises(BagError, match=r"no odometry for /robot1/odom, /robot2/odom "
                                       r"\(odometry topics in the bag: none\)"):
        R.read_run(bag)
    # a scenario naming a robot the bag has no odometry for
    bag = write_rosbags(tmp_path / "odom", tiny, storage="mcap")
    path = tmp_path / "robot9.yaml"
    path.write_text(tiny.scenario.text.replace("robot2", "robot9"))
    with pytest.raises(BagError, match=r"no odometry for /robot9/odom \(odometry topics in "
                                       r"the bag: /robot1/odom, /robot2/odom\)"):
        R.read_run(bag, scenario=path)


def test_progress_bar_only_when_asked_for(tmp_path, tiny, capsys, monkeypatch):
    bag = write_mcap_ros2(tmp_path / "p.mcap", tiny)
    R.read_run(bag)
    assert capsys.readouterr().err == ""  # not a tty, short read
    monkeypatch.setattr("apf_multi.bag.run.LONG_READ", 10)
    monkeypatch.setattr("apf_multi.bag.run.BAR_DELAY", 0.0)
    R.read_run(bag)
    assert "reading" in capsys.readouterr().err
    R.read_run(bag, progress=False)
    assert capsys.readouterr().err == ""


def test_progress_bar_waits_for_a_slow_read(tmp_path, tiny, capsys, monkeypatch):
    """A long read's bar appears only once the read has lasted BAR_DELAY: a read over
    sooner prints nothing (and tqdm is not even imported)."""
    bag = write_mcap_ros2(tmp_path / "p.mcap", tiny)
    monkeypatch.setattr("apf_multi.bag.run.LONG_READ", 10)
    monkeypatch.setattr("apf_multi.bag.run.BAR_DELAY", 3600.0)
    R.read_run(bag)
    assert capsys.readouterr().err == ""
    clock = iter(range(0, 10**6, 10))  # every look at the clock: 10 s later
    monkeypatch.setattr("apf_multi.bag.run.time.perf_counter", lambda: float(next(clock)))
    monkeypatch.setattr("apf_multi.bag.run.BAR_DELAY", 5.0)
    R.read_run(bag)
    assert "reading" in capsys.readouterr().err


def test_bag_written_by_this_package(tmp_path, deadlock):
    bag = headless.write_run_bag(deadlock, tmp_path / "pkg_bag")
    _check_trace(R.read_run(Path(bag)), deadlock)


@pytest.mark.parametrize("chunk_size", [2048, 1 << 20])
def test_fast_path_both_ways_of_finding_messages_agree(tmp_path, tiny, monkeypatch,
                                                       chunk_size):
    """Small chunks (a chunk every few messages, as a live recording) and one big chunk;
    the lockstep record walk and the message-index lookup find the same messages as
    rosbags."""
    from apf_multi.bag import sources

    bag = _small_chunk_bag(tmp_path, tiny, chunk_size)
    topics = {"/r1/odom", "/r2/odom", "/r1/cmd_vel", "/r1/cmd_vel_nav", "/r2/cmd_vel"}
    topics = {t.replace("/r", "/robot") for t in topics}
    with sources.RosbagsSource(bag, sources.identify(bag)) as src:
        want = R.read_topics(src, topics)
    for indexes in (True, False):  # the message indexes / the record walk
        monkeypatch.setattr(sources, "USE_MESSAGE_INDEXES", indexes)
        with sources.open_bag(bag) as src:
            assert isinstance(src, sources.McapSource)
            got = R.read_topics(src, topics)
        assert set(got) == set(want) == topics
        for topic in topics:
            for key in ("log_time", "stamp_ns", "linear", "angular"):
                assert np.array_equal(getattr(got[topic], key), getattr(want[topic], key))


def test_other_encapsulations_are_refused_by_name_not_misread(tmp_path, tiny):
    """A robot base sending PL_CDR_LE (parameter lists) on /robot2/odom: the analysis names
    the representation and stops; it never hands the bytes to a CDR deserializer."""
    def to_pl_cdr(topic: str, raw: bytes) -> bytes:
        return b"\x00\x03" + raw[2:] if topic == "/robot2/odom" else raw

    bag = write_rosbags(tmp_path / "pl", tiny, storage="mcap", transform=to_pl_cdr)
    with pytest.raises(BagError, match="/robot2/odom: encapsulation PL_CDR_LE is not plain"):
        R.read_run(bag)


def _small_chunk_bag(tmp_path: Path, result, chunk_size: int = 2048,
                     compression: str = "zstd") -> Path:
    """The headless run re-recorded with small chunks (as a live recording has them)."""
    from apf_multi.bag import sources
    from apf_multi.bag.headless import write_run_bag
    from apf_multi.bag.writer import BagWriter

    ref = write_run_bag(result, tmp_path / "ref")
    bag = tmp_path / f"bag_{compression}"
    with sources.RosbagsSource(ref, sources.identify(ref)) as src, \
            BagWriter(bag, custom_data=src.custom, flush_period=None,
                      chunk_size=chunk_size, compression=compression) as w:
        ids = {c.topic: w.add_topic(c.topic, c.msgtype) for c in src.reader.connections}
        for conn, t, raw in src.reader.messages():
            w.write(ids[conn.topic], t, raw)
    return bag


def _message_index_records(path: Path) -> list[tuple[int, int]]:
    """(file offset of the pairs, their byte length) of every Message Index record."""
    import struct

    from apf_multi.bag.sources import read_mcap_index

    index = read_mcap_index(path)
    data = path.read_bytes()
    out = []
    for off in index.entry_offset.tolist():
        assert data[off] == 0x07
        (nbytes,) = struct.unpack_from("<I", data, off + 11)
        out.append((off + 15, nbytes))
    return out


def _batch_rows(bag: Path, topics: set[str]) -> dict[str, list[tuple[int, bytes]]]:
    """Per topic, (log time, bytes) of every message in the order the batches give them."""
    rows: dict[str, list[tuple[int, bytes]]] = {}
    with R.open_bag(bag) as src:
        assert isinstance(src, R.McapSource)
        for batch in src.batches(topics):
            for i, s, n, t in zip(batch.topic.tolist(), batch.starts.tolist(),
                                  batch.lengths.tolist(), batch.log_time.tolist(),
                                  strict=True):
                rows.setdefault(batch.names[i], []).append((t, batch.buf[s:s + n].tobytes()))
    return rows


def test_message_indexes_in_any_order_give_the_recording_order(tmp_path, tiny, monkeypatch):
    """A writer may list a chunk's messages in another order (by log time, say): the index
    path gives each topic's messages in recording order, as the record walk does."""
    from apf_multi.bag import sources

    bag = _small_chunk_bag(tmp_path, tiny, chunk_size=32768)
    path = next(bag.glob("*.mcap"))
    topics = {"/robot1/odom", "/robot2/odom", "/robot1/cmd_vel", "/robot1/cmd_vel_nav"}
    monkeypatch.setattr(sources, "USE_MESSAGE_INDEXES", False)
    want = _batch_rows(bag, topics)
    monkeypatch.setattr(sources, "USE_MESSAGE_INDEXES", True)
    assert _batch_rows(bag, topics) == want
    data = bytearray(path.read_bytes())
    reversed_any = False
    for at, nbytes in _message_index_records(path):
        pairs = np.frombuffer(bytes(data[at:at + nbytes]), "<u8").reshape(-1, 2)
        reversed_any |= len(pairs) > 1
        data[at:at + nbytes] = pairs[::-1].tobytes()
    assert reversed_any
    path.write_bytes(bytes(data))
    got = _batch_rows(bag, topics)
    assert set(got) == set(want) == topics
    assert got == want


def test_a_message_index_pointing_at_no_message_is_a_bag_error(tmp_path, tiny):
    bag = _small_chunk_bag(tmp_path, tiny)
    path = next(bag.glob("*.mcap"))
    data = bytearray(path.read_bytes())
    at, nbytes = _message_index_records(path)[3]
    pairs = np.frombuffer(bytes(data[at:at + nbytes]), "<u8").reshape(-1, 2).copy()
    pairs[-1, 1] += 1  # the last message's offset one byte off
    data[at:at + nbytes] = pairs.tobytes()
    path.write_bytes(bytes(data))
    with pytest.raises(BagError, match="message index points at no message"):
        R.read_run(bag)


@pytest.mark.parametrize("count", [0, 1, 10**12])
def test_a_wrong_message_count_in_the_summary_changes_nothing(tmp_path, tiny, count,
                                                             monkeypatch):
    """The arrays are presized by the bag's message counts; a summary that says fewer
    messages (or absurdly many) than the bag holds gives the same arrays (each chunk is
    a batch here, so the arrays grow many times)."""
    from apf_multi.bag import sources
    from apf_multi.bag.sources import TopicInfo

    monkeypatch.setattr(sources, "GROUP_BYTES", 1)

    bag = _small_chunk_bag(tmp_path, tiny)
    topics = {"/robot1/odom", "/robot2/odom", "/robot1/cmd_vel", "/robot1/cmd_vel_nav"}
    with R.open_bag(bag) as src:
        want = R.read_topics(src, topics)
    with R.open_bag(bag) as src:
        src.topics = {t: TopicInfo(i.msgtype, count) for t, i in src.topics.items()}
        got = R.read_topics(src, topics)
    for topic in topics:
        for key in ("log_time", "stamp_ns", "linear", "angular", "position", "orientation"):
            a, b = getattr(got[topic], key), getattr(want[topic], key)
            assert (a is None and b is None) or np.array_equal(a, b)


def test_chunks_zstd_lz4_or_uncompressed_read_alike(tmp_path, tiny, monkeypatch):
    """zstd groups are decompressed in one stream, lz4 and uncompressed chunks one by one;
    in groups of one chunk or of many, the same messages come out."""
    from apf_multi.bag import sources

    topics = {"/robot1/odom", "/robot2/odom", "/robot1/cmd_vel", "/robot1/cmd_vel_nav"}
    ref = tmp_path / "ref"
    ref.mkdir()
    want = _batch_rows(_small_chunk_bag(ref, tiny, compression="none"), topics)
    assert sum(len(v) for v in want.values()) > 100
    for group_bytes in (1, 4 << 20):
        monkeypatch.setattr(sources, "GROUP_BYTES", group_bytes)
        for compression in ("zstd", "lz4", "none"):
            folder = tmp_path / f"{compression}_{group_bytes}"
            folder.mkdir()
            assert _batch_rows(_small_chunk_bag(folder, tiny, compression=compression),
                               topics) == want


def _chunk_records(path: Path) -> list[tuple[int, int, int]]:
    """(file offset of the compressed records, their length, the Chunk record's offset)."""
    from apf_multi.bag.sources import read_mcap_index

    index = read_mcap_index(path)
    return [(off + 41 + len(comp) + 8, csize, off) for off, comp, csize in zip(
        index.chunk_start.tolist(), index.chunk_compression,
        index.compressed_size.tolist(), strict=True)]


def test_a_chunk_that_cannot_be_decompressed_is_one_bag_error(tmp_path, tiny):
    bag = _small_chunk_bag(tmp_path, tiny)
    path = next(bag.glob("*.mcap"))
    data = bytearray(path.read_bytes())
    at, size, chunk = _chunk_records(path)[5]
    data[at + 14:at + size] = b"\xff" * (size - 14)  # the frame header kept, its blocks not
    path.write_bytes(bytes(data))
    with pytest.raises(BagError, match=f"an MCAP chunk at byte {chunk} cannot be "
                                       "decompressed"):
        R.read_run(bag)


def test_a_chunk_of_another_size_than_its_index_says_is_one_bag_error(tmp_path, tiny):
    """The chunk index says one byte more than the chunk holds (its frame says the truth):
    never decompressed into the wrong place of the group's buffer."""
    import struct

    from apf_multi.bag.sources import read_mcap_index

    bag = _small_chunk_bag(tmp_path, tiny)
    path = next(bag.glob("*.mcap"))
    index = read_mcap_index(path)
    data = bytearray(path.read_bytes())
    (start,) = struct.unpack_from("<Q", data, len(data) - 8 - 29 + 9)  # footer summary_start
    pos, found = start, None
    while found is None:
        op, length = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        body = pos + 9
        if op == 0x08 and struct.unpack_from("<Q", data, body + 16)[0] == \
                int(index.chunk_start[3]):
            found = body
        pos = body + length
    (map_len,) = struct.unpack_from("<I", data, found + 32)
    at = found + 36 + map_len + 8 + 4 + 4 + 8  # uncompressed_size (compression "zstd")
    (size,) = struct.unpack_from("<Q", data, at)
    struct.pack_into("<Q", data, at, size + 1)
    path.write_bytes(bytes(data))
    with pytest.raises(BagError, match=f"holds {size} bytes, its index says {size + 1}"):
        R.read_run(bag)
