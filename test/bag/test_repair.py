"""Repairing bags cut short: every finished chunk comes back, the result is a complete bag
that rosbags and mcap read, the original is kept; a SIGKILLed writer loses < 1 s."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from bag_read import bag_info, mcap_counts, metadata_counts, rosbags_counts
from mcap.reader import make_reader

from apf_multi.bag import messages as msgs
from apf_multi.bag.repair import repair_bag, scan_bag
from apf_multi.bag.writer import SCENARIO_KEY, BagWriter, run_custom_data
from apf_multi.errors import BagError
from apf_multi.wire.names import REPAIRED_KEY

PER_CHUNK = 40
CHUNKS = 12


def flushed_bag(path: Path) -> list[int]:
    """A bag whose writer 'died' after CHUNKS explicit flushes (never closed); returns the
    file size after each flush (the chunk boundaries)."""
    writer = BagWriter(path, custom_data=run_custom_data("name: cut\n", True),
                       flush_period=None, auto_flush=False)
    odom = writer.add_topic("/r1/odom", msgs.ODOMETRY)
    cmd = writer.add_topic("/r1/cmd_vel", msgs.TWIST)
    sizes = []
    for c in range(CHUNKS):
        for k in range(PER_CHUNK // 2):
            t = (c * PER_CHUNK + k) * 10_000_000
            writer.write(odom, t, msgs.odometry(t, k, c, 0.0, 1.0, 0.0))
            writer.write(cmd, t, msgs.twist(1.0, 0.1))
        writer.flush()
        sizes.append(writer.mcap_path.stat().st_size)
    return sizes  # the writer object is dropped unclosed, like a killed process


def copy_cut(src: Path, dst: Path, size: int) -> None:
    dst.mkdir()
    for f in src.iterdir():
        shutil.copy(f, dst / f.name.replace(src.name, dst.name))
    mcap = next(dst.glob("*.mcap"))
    with mcap.open("r+b") as fh:
        fh.truncate(size)


@pytest.fixture(scope="module")
def killed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[int]]:
    path = tmp_path_factory.mktemp("killed") / "bag"
    return path, flushed_bag(path)


def test_killed_bag_does_not_open_but_repairs(killed, tmp_path: Path) -> None:
    src, sizes = killed
    bag = tmp_path / "bag"
    copy_cut(src, bag, sizes[-1])
    with pytest.raises(Exception):  # noqa: B017 - rosbags refuses a file without a summary
        rosbags_counts(bag)
    report = repair_bag(bag)
    assert report.repaired and report.messages == PER_CHUNK * CHUNKS
    assert report.chunks == CHUNKS
    expected = {"/r1/odom": PER_CHUNK * CHUNKS // 2, "/r1/cmd_vel": PER_CHUNK * CHUNKS // 2}
    assert report.topics == expected
    assert rosbags_counts(bag) == expected
    assert mcap_counts(bag / "bag_0.mcap") == expected
    assert metadata_counts(bag) == expected
    # the original is kept OUTSIDE the bag folder; inside: the bag's two files only
    assert (tmp_path / "bag.broken" / "bag_0.mcap").stat().st_size == sizes[-1]
    assert sorted(p.name for p in bag.iterdir()) == ["bag_0.mcap", "metadata.yaml"]
    info = bag_info(bag)
    assert info["files"][0]["message_count"] == info["message_count"]
    assert info["custom_data"][SCENARIO_KEY] == "name: cut\n"
    assert "cut short" in info["custom_data"][REPAIRED_KEY]
    with (bag / "bag_0.mcap").open("rb") as fh:
        channels = make_reader(fh).get_summary().channels.values()
    assert all(c.metadata["offered_qos_profiles"].startswith("- history: keep_last")
               and c.metadata["topic_type_hash"].startswith("RIHS01_") for c in channels)
    again = repair_bag(bag)  # now complete: nothing to do
    assert not again.repaired and again.messages == PER_CHUNK * CHUNKS


@pytest.mark.parametrize("fraction", [0.03, 0.21, 0.5, 0.77, 0.999])
def test_every_finished_chunk_survives_any_cut(killed, tmp_path: Path, fraction: float) -> None:
    src, sizes = killed
    cut = int(sizes[-1] * fraction)
    bag = tmp_path / "bag"
    copy_cut(src, bag, cut)
    (bag / "metadata.yaml").unlink()  # custom_data must come from the MCAP record then
    report = repair_bag(bag)
    finished = sum(1 for s in sizes if s <= cut)
    # chunks that ended before the cut all come back; at most the one being cut may too
    # (when only its message index was lost)
    assert PER_CHUNK * finished <= report.messages <= PER_CHUNK * (finished + 1)
    assert rosbags_counts(bag) == report.topics or report.messages == 0
    info = bag_info(bag)
    assert info["message_count"] == report.messages
    assert info["custom_data"][SCENARIO_KEY] == "name: cut\n"


def test_errors(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(BagError, match="does not exist"):
        repair_bag(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError, match="no .mcap"):
        repair_bag(tmp_path / "empty")
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "junk.mcap").write_bytes(b"not an mcap at all")
    with pytest.raises(BagError, match="not an MCAP"):
        repair_bag(tmp_path / "junk")
    from apf_multi.cli import main

    assert main(["bag", "repair", str(tmp_path / "missing")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_repair_command_prints_the_recovery(killed, tmp_path: Path,
                                            capsys: pytest.CaptureFixture) -> None:
    src, sizes = killed
    copy_cut(src, tmp_path / "bag", sizes[4] + 3)
    from apf_multi.cli import main

    assert main(["bag", "repair", str(tmp_path / "bag")]) == 0
    out = capsys.readouterr().out
    assert f"recovered {5 * PER_CHUNK} messages on 2 topics from 5 chunks" in out


WRITER_SCRIPT = """
import sys, time
from apf_multi.bag import messages as msgs
from apf_multi.bag.writer import BagWriter
bag = BagWriter(sys.argv[1], flush_period=0.5)
ch = bag.add_topic("/clock", msgs.CLOCK)
print("writing", flush=True)
start = time.time()
k = 0
while True:  # 200 Hz until killed; log time = wall time, the message carries k
    target = start + k / 200
    if target > time.time():
        time.sleep(target - time.time())
    bag.write(ch, time.time_ns(), msgs.clock(k))
    k += 1
"""


def test_sigkill_loses_at_most_the_last_second(tmp_path: Path) -> None:
    """Messages carry their sequence number k: the recovered ones older than 1 s must be
    k = 0..K without a gap, and the newest recovered must be less than 1 s old."""
    from rosbags.highlevel import AnyReader

    bag = tmp_path / "bag"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(Path(__file__).resolve().parents[2]), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.Popen([sys.executable, "-c", WRITER_SCRIPT, str(bag)], env=env,
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "writing"
        deadline = time.monotonic() + 30
        while sum(scan_bag(bag)[0].values()) < 600:  # about 3 s on disk
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.05)
        kill_ns = time.time_ns()
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    report = repair_bag(bag)
    with AnyReader([bag]) as reader:
        rows = [(t, msgs.deserialize(raw, msgs.CLOCK).clock.nanosec)
                for _, t, raw in reader.messages()]
    early = sorted(k for t, k in rows if t < kill_ns - 1_000_000_000)
    published_early = early[-1] + 1  # k = 0..K were all written more than 1 s before
    newest = max(t for t, _ in rows)
    recovered = len(set(early)) / published_early
    print(f"\nSIGKILLed writer: {report.messages} messages recovered from {report.chunks} "
          f"chunks; {recovered:.2%} of the {published_early} written more than 1 s before "
          f"the kill; the newest recovered is {(kill_ns - newest) / 1e9:.2f} s old")
    assert newest >= kill_ns - 1_000_000_000  # so nothing older than 1 s is missing at the end
    assert recovered >= 0.99
