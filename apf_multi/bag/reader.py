"""Read a recorded run back out of a bag: per-robot odometry as a core ``Trace``, fast.

A bag is a rosbag2 folder (``metadata.yaml`` + ``.mcap`` or ``.db3`` files), a bare ``.mcap``
or a bare sqlite3 ``.db3``. Every bag is opened with ``rosbags.highlevel.AnyReader`` (topics,
types, counts, message definitions). Message bytes come from one of two paths:

* **MCAP fast path** (indexed MCAP files, uncompressed or chunk-compressed, as rosbag2,
  ``rosbags`` and ``mcap``'s writers make them): each chunk is decompressed once and its
  Message Index records give the offset of every message of a wanted channel, so no Python
  code runs per message;
* **generic path** (sqlite3, rosbag2 file/message compression, unindexed MCAP):
  ``AnyReader.messages`` yields raw bytes, batched.

Nothing is deserialized with ``rosbags`` on the hot path: ``nav_msgs/Odometry`` and
``geometry_msgs/Twist[Stamped]`` have a fixed CDR layout apart from their strings, so the
fields are gathered with numpy straight from the bytes (:func:`decode_odometry`). Messages
the fast decoder cannot take (big-endian CDR, for instance) fall back to ``rosbags``.

How a trace is made (:func:`read_run`):

* robots and their order come from the scenario; robot ``NAME`` needs ``/NAME/odom``;
* samples are grouped by ``header.stamp`` across robots. When every robot has the same set
  of stamps (the simulator stamps all robots with the same sim time, headless or through
  ROS), those are the samples. Otherwise (a real ``ros2 bag record`` of robots with their
  own clocks, or dropped messages) every robot is **resampled by linear interpolation**
  onto a common grid, from the latest first stamp to the earliest last stamp, spaced by the
  median stamp interval; headings are interpolated unwrapped. ``RecordedRun.resampled``
  and a note say when that happened. A stamp repeated on one robot keeps its first message;
* stamps within 1 us of a multiple of the scenario step are snapped to ``k * step`` (the
  value the headless runner uses; nanosecond stamps cannot hold it exactly). Stamps that
  look like wall-clock time (over 1e8 s) are made relative to the first sample;
* goals are the scenario's, each replaced by the LAST ``/NAME/goal_pose`` (frame ``odom``)
  in the bag. Limitation: a goal changed mid-run is applied to the whole run, so the
  metrics before the change are measured against the new goal;
* boosts = number of master ``/MASTER/cmd_vel`` messages whose ``linear.x`` differs from
  the matching ``/MASTER/cmd_vel_nav`` (matched by order of recording; the supervisor
  answers every ``cmd_vel_nav`` with one ``cmd_vel``). If several robots have a
  ``cmd_vel_nav`` (a strategy boosting every robot), the number of samples at which any
  robot's differs, as ``apf-multi run --json`` counts. Commands are placed on samples by
  stamp (TwistStamped) or by order (Twist).
"""

from __future__ import annotations

import struct
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from apf_multi.core.frames import quaternion_to_yaw
from apf_multi.core.scenario import Scenario, load_scenario, parse_scenario_text
from apf_multi.core.trace import Trace
from apf_multi.errors import BagError, UsageError

ODOMETRY = "nav_msgs/msg/Odometry"
TWIST = "geometry_msgs/msg/Twist"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"

SCENARIO_KEY = "apf_multi.scenario"
SUPERVISOR_KEY = "apf_multi.supervisor"
SCENARIO_NAME_KEY = "apf_multi.scenario_name"  # optional: name when the YAML has none
MCAP_METADATA_NAME = "apf_multi"

SNAP_TOLERANCE_NS = 1000
WALL_CLOCK_S = 1e8
LONG_READ = 200_000  # messages; a progress bar is shown beyond this even without a tty
_BATCH = 8192  # generic path: messages joined per decode batch
_MCAP_MAGIC = b"\x89MCAP0\r\n"
_SQLITE_MAGIC = b"SQLite format 3\x00"
_ODOM_FIXED = 680  # 85 float64: pose (7 + 36 covariance) + twist (6 + 36 covariance)


# ---------------------------------------------------------------------------------------
# CDR decoding with numpy


def _gather(buf: np.ndarray, pos: np.ndarray, nbytes: int, dtype: str) -> np.ndarray:
    """``nbytes`` at each position of ``pos`` in ``buf``, viewed as ``dtype`` (one row each).

    ``buf`` is seen through a view whose row ``i`` is the ``nbytes`` starting at byte ``i``
    (stride 1, unaligned), so the gather indexes one row per message.
    """
    item = np.dtype(dtype).itemsize
    rows = len(buf) - nbytes + 1
    if rows <= 0:
        raise IndexError("buffer shorter than a field")
    view = np.ndarray(shape=(rows, nbytes // item), dtype=dtype, buffer=buf, strides=(1, item))
    return view[pos]


def _take(buf: np.ndarray, pos: np.ndarray, ok: np.ndarray, nbytes: int, dtype: str
          ) -> np.ndarray:
    """Like :func:`_gather` for the rows where ``ok`` (bounds already checked); zeros elsewhere."""
    out = np.zeros((len(pos), nbytes // np.dtype(dtype).itemsize), dtype=dtype)
    if ok.all():
        return _gather(buf, pos, nbytes, dtype)
    if ok.any():
        out[ok] = _gather(buf, pos[ok], nbytes, dtype)
    return out


def _header_layout(buf: np.ndarray, starts: np.ndarray, lengths: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stamp (ns), end of ``header.frame_id`` (relative to the CDR body) and a validity mask.

    ``starts`` point at the 4-byte encapsulation header; CDR alignment is relative to the
    byte after it (the body). Only little-endian CDR is taken here.
    """
    body = starts + 4
    body_len = lengths - 4
    ok = (lengths >= 16) & (starts >= 0) & (starts + lengths <= len(buf))
    enc = _take(buf, starts, ok, 2, "u1")
    ok &= (enc[:, 0] == 0) & (enc[:, 1] == 1)  # CDR_LE
    head = _take(buf, body, ok, 12, "<u4").astype(np.int64)
    sec = head[:, 0].astype(np.uint32).view(np.int32).astype(np.int64)
    end1 = 12 + head[:, 2]  # frame_id: uint32 length (with its NUL), then the characters
    ok &= (head[:, 2] >= 1) & (end1 <= body_len)
    return sec * 1_000_000_000 + head[:, 1], np.where(ok, end1, 12), ok


def decode_odometry(buf: np.ndarray, starts: np.ndarray, lengths: np.ndarray
                    ) -> dict[str, np.ndarray]:
    """Decode ``nav_msgs/Odometry`` messages at ``starts`` (each ``lengths`` bytes) in ``buf``.

    Layout after the encapsulation header: stamp (int32 sec, uint32 nanosec), frame_id
    (uint32 length + chars), child_frame_id (4-aligned uint32 length + chars), then, 8-aligned,
    85 float64: position xyz, orientation xyzw, 36 covariance, twist linear xyz, angular xyz,
    36 covariance. Returns ``stamp_ns`` (n,), ``position`` (n, 3), ``orientation`` (n, 4,
    xyzw), ``linear`` (n, 3), ``angular`` (n, 3) and ``ok`` (n,): False where this decoder
    could not take the message (big-endian, malformed: the caller falls back to rosbags).
    """
    starts = np.asarray(starts, dtype=np.int64)
    lengths = np.asarray(lengths, dtype=np.int64)
    if len(starts) == 0:
        return _empty_odometry()
    stamp, end1, ok = _header_layout(buf, starts, lengths)
    body = starts + 4
    body_len = lengths - 4
    rel2 = (end1 + 3) & ~3
    ok &= rel2 + 4 <= body_len
    len2 = _take(buf, body + rel2, ok, 4, "<u4")[:, 0].astype(np.int64)
    rel_pose = (rel2 + 4 + len2 + 7) & ~7
    ok &= (len2 >= 1) & (rel_pose + _ODOM_FIXED <= body_len)
    pose = _take(buf, body + rel_pose, ok, 56, "<f8")
    twist = _take(buf, body + rel_pose + 344, ok, 48, "<f8")  # after 36 pose covariances
    return {
        "stamp_ns": stamp, "position": pose[:, :3], "orientation": pose[:, 3:7],
        "linear": twist[:, :3], "angular": twist[:, 3:6], "ok": ok,
    }


def decode_twist(buf: np.ndarray, starts: np.ndarray, lengths: np.ndarray, stamped: bool
                 ) -> dict[str, np.ndarray]:
    """Decode ``geometry_msgs/Twist`` or ``TwistStamped`` (header, then 8-aligned twist):
    ``stamp_ns`` (zeros if unstamped), ``linear``, ``angular`` (n, 3) and ``ok``."""
    starts = np.asarray(starts, dtype=np.int64)
    lengths = np.asarray(lengths, dtype=np.int64)
    n = len(starts)
    if n == 0:
        return {"stamp_ns": np.zeros(0, np.int64), "linear": np.zeros((0, 3)),
                "angular": np.zeros((0, 3)), "ok": np.zeros(0, bool)}
    body = starts + 4
    body_len = lengths - 4
    if stamped:
        stamp, end1, ok = _header_layout(buf, starts, lengths)
        rel = (end1 + 7) & ~7
    else:
        ok = (lengths >= 4) & (starts >= 0) & (starts + lengths <= len(buf))
        enc = _take(buf, starts, ok, 2, "u1")
        ok &= (enc[:, 0] == 0) & (enc[:, 1] == 1)
        stamp = np.zeros(n, np.int64)
        rel = np.zeros(n, np.int64)
    ok &= rel + 48 <= body_len
    vals = _take(buf, body + rel, ok, 48, "<f8")
    return {"stamp_ns": stamp, "linear": vals[:, :3], "angular": vals[:, 3:6], "ok": ok}


def _empty_odometry() -> dict[str, np.ndarray]:
    return {"stamp_ns": np.zeros(0, np.int64), "position": np.zeros((0, 3)),
            "orientation": np.zeros((0, 4)), "linear": np.zeros((0, 3)),
            "angular": np.zeros((0, 3)), "ok": np.zeros(0, bool)}


def _from_message(msg: Any, msgtype: str) -> dict[str, np.ndarray]:
    """One deserialized (rosbags) message as a one-row decode result."""
    def vec(v, names="xyz"):
        return np.array([[getattr(v, k) for k in names]], dtype=float)

    if msgtype == TWIST:
        return {"stamp_ns": np.zeros(1, np.int64), "linear": vec(msg.linear),
                "angular": vec(msg.angular), "ok": np.ones(1, bool)}
    stamp = np.array([msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec])
    if msgtype == TWIST_STAMPED:
        return {"stamp_ns": stamp, "linear": vec(msg.twist.linear),
                "angular": vec(msg.twist.angular), "ok": np.ones(1, bool)}
    pose, twist = msg.pose.pose, msg.twist.twist
    return {"stamp_ns": stamp, "position": vec(pose.position),
            "orientation": vec(pose.orientation, "xyzw"), "linear": vec(twist.linear),
            "angular": vec(twist.angular), "ok": np.ones(1, bool)}


# ---------------------------------------------------------------------------------------
# opening bags


@dataclass
class Batch:
    """Raw messages of one type: CDR data at ``starts`` (``lengths`` bytes) in ``buf``;
    message ``i`` is on topic ``names[topic[i]]``."""

    msgtype: str
    names: tuple[str, ...]
    topic: np.ndarray  # int64 index into names
    buf: np.ndarray  # uint8
    starts: np.ndarray  # int64
    lengths: np.ndarray  # int64
    log_time: np.ndarray  # int64, the bag's receive timestamps


@dataclass
class TopicInfo:
    msgtype: str
    count: int


class BagSource:
    """An opened bag: its topics, custom metadata and raw message batches.

    Use as a context manager. ``custom`` merges ``metadata.yaml`` ``custom_data``, the
    ``rosbag2`` MCAP metadata record's ``custom_data`` and the ``apf_multi`` MCAP metadata
    record (later ones win).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.kind, self.files, self.meta = _identify(self.path)
        self._reader: Any = None
        self.topics: dict[str, TopicInfo] = {}
        self.custom: dict[str, str] = {}

    def __enter__(self) -> BagSource:
        from rosbags.highlevel import AnyReader, AnyReaderError
        from rosbags.rosbag2.errors import ReaderError
        from rosbags.typesys import Stores, get_typestore

        try:
            self._reader = AnyReader([self.path],
                                     default_typestore=get_typestore(Stores.ROS2_JAZZY))
            self._reader.open()
        except (AnyReaderError, ReaderError, OSError, KeyError, ValueError, TypeError) as exc:
            self._reader = None
            raise BagError(f"{self.path}: cannot be read as a bag ({_reason(exc)})"
                           f"{_repair_hint(self)}") from None
        for name, info in self._reader.topics.items():
            self.topics[name] = TopicInfo(info.msgtype or "", int(info.msgcount))
        self.custom = self._custom_data()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    @property
    def reader(self) -> Any:
        """The open ``rosbags`` AnyReader."""
        return self._reader

    def _custom_data(self) -> dict[str, str]:
        custom: dict[str, str] = {}
        info = (self.meta or {}).get("rosbag2_bagfile_information", {}) or {}
        custom.update({str(k): str(v) for k, v in (info.get("custom_data") or {}).items()})
        for mcap_path in self.files:
            if mcap_path.suffix == ".mcap":
                custom.update(_mcap_custom(mcap_path))
        return custom

    def batches(self, topics: set[str], progress: Callable[[int], None] | None = None
                ) -> Iterator[Batch]:
        """Raw messages of ``topics`` in batches of one message type; within a topic the
        batches come in recording order. ``names`` of every batch = ``sorted(topics in bag)``."""
        names = tuple(sorted(t for t in topics if t in self.topics))
        if not names:
            return
        types = {t: self.topics[t].msgtype for t in names}
        if self._fast_mcap_ok():
            for path in self.files:
                yield from _mcap_batches(path, names, types, progress)
            return
        yield from self._generic_batches(names, types, progress)

    def _fast_mcap_ok(self) -> bool:
        if not self.files or any(p.suffix != ".mcap" for p in self.files):
            return False
        info = (self.meta or {}).get("rosbag2_bagfile_information", {}) or {}
        mode = str(info.get("compression_mode", "") or "").lower()
        if mode not in ("", "none"):
            return False
        return all(_mcap_indexed(p) for p in self.files)

    def _generic_batches(self, names: tuple[str, ...], types: dict[str, str],
                         progress: Callable[[int], None] | None) -> Iterator[Batch]:
        index = {t: i for i, t in enumerate(names)}
        conns = [c for c in self._reader.connections if c.topic in index]
        pending: dict[str, tuple[list[bytes], list[int], list[int]]] = {}
        for conn, t_ns, data in self._reader.messages(connections=conns):
            msgtype = types[conn.topic]
            datas, times, which = pending.setdefault(msgtype, ([], [], []))
            datas.append(data)
            times.append(t_ns)
            which.append(index[conn.topic])
            if len(datas) >= _BATCH:
                yield _join(msgtype, names, datas, times, which)
                if progress:
                    progress(len(datas))
                del pending[msgtype]
        for msgtype, (datas, times, which) in pending.items():
            yield _join(msgtype, names, datas, times, which)
            if progress:
                progress(len(datas))

    def deserialize(self, data: bytes, msgtype: str) -> Any:
        return self._reader.deserialize(data, msgtype)

    def messages(self, topics: set[str]) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time ns, raw bytes) of ``topics`` in time order (small topics)."""
        conns = [c for c in self._reader.connections if c.topic in topics]
        if not conns:
            return
        for conn, t_ns, data in self._reader.messages(connections=conns):
            yield conn.topic, t_ns, data


def _reason(exc: BaseException) -> str:
    text = " ".join(str(a) for a in exc.args) or type(exc).__name__
    return text.strip()


def _repair_hint(source: BagSource) -> str:
    if any(p.suffix == ".mcap" and not _mcap_complete(p) for p in source.files):
        return "; an MCAP file has no footer (recording killed?): try `apf-multi bag repair`"
    return ""


def _identify(path: Path) -> tuple[str, list[Path], dict | None]:
    """Kind of bag, its storage files and its parsed metadata.yaml (BagError if none)."""
    if not path.exists():
        raise BagError(f"{path}: no such bag (file or folder does not exist)")
    if path.is_dir():
        meta_path = path / "metadata.yaml"
        if not meta_path.is_file():
            found = sorted(p.name for p in path.iterdir() if p.suffix in (".mcap", ".db3"))
            hint = (f" (it holds {', '.join(found)}: a recording that was killed before it "
                    "closed? try `apf-multi bag repair`, or pass the file itself)") if found else ""
            raise BagError(f"{path}: not a rosbag2 bag: no metadata.yaml{hint}")
        try:
            meta = yaml.safe_load(meta_path.read_text(encoding="utf-8"))
            info = meta["rosbag2_bagfile_information"]
            files = [path / Path(p).name for p in info.get("relative_file_paths", [])]
            storage = str(info.get("storage_identifier", ""))
        except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError) as exc:
            raise BagError(f"{meta_path}: not rosbag2 metadata ({_reason(exc)})") from None
        return storage or "rosbag2", files, meta
    with path.open("rb") as fh:
        head = fh.read(16)
    if head.startswith(_MCAP_MAGIC):
        if path.suffix != ".mcap":
            raise BagError(f"{path}: an MCAP file must be named *.mcap to be opened")
        return "mcap", [path], None
    if head.startswith(_SQLITE_MAGIC):
        if path.suffix != ".db3":
            raise BagError(f"{path}: a sqlite3 bag must be named *.db3 to be opened")
        return "sqlite3", [path], None
    raise BagError(f"{path}: not a bag (neither a rosbag2 folder, an MCAP nor a sqlite3 file)")


# ---------------------------------------------------------------------------------------
# MCAP fast path


def _mcap_complete(path: Path) -> bool:
    try:
        with path.open("rb") as fh:
            fh.seek(-8, 2)
            return fh.read(8) == _MCAP_MAGIC
    except OSError:
        return False


def _mcap_summary(path: Path) -> Any:
    from mcap.reader import make_reader

    with path.open("rb") as fh:
        return make_reader(fh).get_summary()


def _mcap_indexed(path: Path) -> bool:
    """The file has a summary with chunk indexes (messages live in indexed chunks)."""
    try:
        summary = _mcap_summary(path)
    except Exception:  # noqa: BLE001 - any parse problem: let the generic path report it
        return False
    return summary is not None and bool(summary.chunk_indexes)


def _mcap_custom(path: Path) -> dict[str, str]:
    """``custom_data`` of the ``rosbag2`` metadata record and the ``apf_multi`` record."""
    out: dict[str, str] = {}
    try:
        records = _mcap_metadata(path)
    except (OSError, ValueError, struct.error, UnicodeDecodeError):
        return out  # a file without readable metadata has none
    for name, data in records:
        if name == "rosbag2" and "serialized_metadata" in data:
            try:
                meta = yaml.safe_load(data["serialized_metadata"]) or {}
                info = meta.get("rosbag2_bagfile_information", meta)
                out.update({str(k): str(v) for k, v in (info.get("custom_data") or {}).items()})
            except (yaml.YAMLError, AttributeError):
                pass
    for name, data in records:
        if name == MCAP_METADATA_NAME:
            out.update(data)
    return out


def _mcap_metadata(path: Path) -> list[tuple[str, dict[str, str]]]:
    """Every Metadata record of an MCAP file, found by walking its top-level records
    (chunks are skipped, not read: the summary's metadata index is optional)."""
    records = []
    with path.open("rb") as fh:
        if fh.read(8) != _MCAP_MAGIC:
            return records
        size = path.stat().st_size
        pos = 8
        while pos + 9 <= size:
            fh.seek(pos)
            op, length = struct.unpack("<BQ", fh.read(9))
            if op == 0x02:  # footer
                break
            if op == 0x0C:
                body = fh.read(length)
                name_len = struct.unpack_from("<I", body, 0)[0]
                name = body[4:4 + name_len].decode()
                at = 4 + name_len
                map_len = struct.unpack_from("<I", body, at)[0]
                at += 4
                end = at + map_len
                data = {}
                while at < end:
                    k_len = struct.unpack_from("<I", body, at)[0]
                    key = body[at + 4:at + 4 + k_len].decode()
                    at += 4 + k_len
                    v_len = struct.unpack_from("<I", body, at)[0]
                    data[key] = body[at + 4:at + 4 + v_len].decode()
                    at += 4 + v_len
                records.append((name, data))
            pos += 9 + length
    return records


def _decompress(data: bytes, compression: str, size: int) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    raise BagError(f"unsupported MCAP chunk compression {compression!r}")


def _mcap_batches(path: Path, names: tuple[str, ...], types: dict[str, str],
                  progress: Callable[[int], None] | None) -> Iterator[Batch]:
    """Per chunk and message type: the messages' offsets from the chunk's message indexes."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Chunk

    summary = _mcap_summary(path)
    index = {t: i for i, t in enumerate(names)}
    wanted = {cid: (index[ch.topic], types[ch.topic]) for cid, ch in summary.channels.items()
              if ch.topic in index}
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    with path.open("rb") as fh:
        for ci in chunks:
            cids = [c for c in ci.message_index_offsets if c in wanted]
            if not cids and ci.message_index_offsets:
                continue
            fh.seek(ci.chunk_start_offset + 9)
            chunk = Chunk.read(ReadDataStream(fh))
            data = _decompress(chunk.data, chunk.compression, chunk.uncompressed_size)
            buf = np.frombuffer(data, dtype=np.uint8)
            if not ci.message_index_offsets:  # chunk without message indexes: scan it
                yield from _scan_chunk(data, buf, names, wanted, progress)
                continue
            index_start = ci.chunk_start_offset + ci.chunk_length
            fh.seek(index_start)
            region = fh.read(ci.message_index_length)
            groups: dict[str, tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]] = {}
            for cid in cids:
                rel = ci.message_index_offsets[cid] - index_start
                if not 0 <= rel < len(region) or region[rel] != 0x07:
                    raise BagError(f"{path}: corrupt MCAP message index")
                nbytes = struct.unpack_from("<I", region, rel + 11)[0]
                recs = np.frombuffer(region, dtype="<u8", count=nbytes // 8, offset=rel + 15)
                recs = recs.reshape(-1, 2).astype(np.int64)
                topic, msgtype = wanted[cid]
                offsets, times, which = groups.setdefault(msgtype, ([], [], []))
                offsets.append(recs[:, 1])
                times.append(recs[:, 0])
                which.append(np.full(len(recs), topic, dtype=np.int64))
            for msgtype, (offsets, times, which) in groups.items():
                off = np.concatenate(offsets)
                which_all = np.concatenate(which)
                order = np.lexsort((off, which_all))  # by topic, then file (recording) order
                off = off[order]
                if len(off) and (off.min() < 0 or off.max() + 31 > len(buf)):
                    raise BagError(f"{path}: MCAP message index points outside its chunk")
                reclen = _gather(buf, off + 1, 8, "<u8")[:, 0].astype(np.int64)
                yield Batch(msgtype, names, which_all[order], buf, off + 31,
                            reclen - 22, np.concatenate(times)[order])
                if progress:
                    progress(len(off))


def _scan_chunk(data: bytes, buf: np.ndarray, names: tuple[str, ...],
                wanted: dict[int, tuple[int, str]], progress: Callable[[int], None] | None
                ) -> Iterator[Batch]:
    """Walk the records of a chunk that has no message index (one Python step per record)."""
    pos, size = 0, len(data)
    found: dict[str, tuple[list[int], list[int], list[int], list[int]]] = {}
    head = struct.Struct("<BQ").unpack_from
    message = struct.Struct("<HIQ").unpack_from  # channel, sequence, log time
    while pos + 9 <= size:
        op, length = head(data, pos)
        if op == 0x05 and length >= 22 and pos + 31 <= size:
            cid, _, log_time = message(data, pos + 9)
            if cid in wanted:
                topic, msgtype = wanted[cid]
                entry = found.setdefault(msgtype, ([], [], [], []))
                entry[0].append(pos + 31)
                entry[1].append(length - 22)
                entry[2].append(log_time)
                entry[3].append(topic)
        pos += 9 + length
    for msgtype, (starts, lengths, times, which) in found.items():
        yield Batch(msgtype, names, np.array(which, np.int64), buf, np.array(starts, np.int64),
                    np.array(lengths, np.int64), np.array(times, np.int64))
        if progress:
            progress(len(starts))


def _join(msgtype: str, names: tuple[str, ...], datas: list[bytes], times: list[int],
          which: list[int]) -> Batch:
    lengths = np.fromiter((len(d) for d in datas), dtype=np.int64, count=len(datas))
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    buf = np.frombuffer(b"".join(datas), dtype=np.uint8)
    return Batch(msgtype, names, np.array(which, np.int64), buf, starts, lengths,
                 np.array(times, dtype=np.int64))


# ---------------------------------------------------------------------------------------
# reading topics


@dataclass
class TopicArrays:
    """Decoded messages of one topic in recording order."""

    msgtype: str
    log_time: np.ndarray
    stamp_ns: np.ndarray
    linear: np.ndarray
    angular: np.ndarray
    position: np.ndarray | None = None
    orientation: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.log_time)


def read_topics(source: BagSource, topics: set[str],
                progress: Callable[[int], None] | None = None) -> dict[str, TopicArrays]:
    """Decode every message of the given Odometry / Twist / TwistStamped topics."""
    for topic in topics:
        msgtype = source.topics[topic].msgtype if topic in source.topics else ODOMETRY
        if msgtype not in (ODOMETRY, TWIST, TWIST_STAMPED):
            raise BagError(f"{source.path}: topic {topic} has type {msgtype}, which the "
                           "analysis cannot read")
    pieces: dict[str, list[dict[str, np.ndarray]]] = {}
    for batch in source.batches(topics, progress):
        if batch.msgtype == ODOMETRY:
            dec = decode_odometry(batch.buf, batch.starts, batch.lengths)
        else:
            dec = decode_twist(batch.buf, batch.starts, batch.lengths,
                               batch.msgtype == TWIST_STAMPED)
        if not dec["ok"].all():
            dec = _fallback(source, batch, dec)
        dec.pop("ok")
        dec["log_time"] = batch.log_time
        which = batch.topic
        if len(which) > 1 and np.any(which[1:] < which[:-1]):
            order = np.argsort(which, kind="stable")
            which = which[order]
            dec = {k: v[order] for k, v in dec.items()}
        bounds = np.searchsorted(which, np.arange(len(batch.names) + 1))
        for i, topic in enumerate(batch.names):
            a, b = bounds[i], bounds[i + 1]
            if b > a:
                pieces.setdefault(topic, []).append({k: v[a:b] for k, v in dec.items()})
    out: dict[str, TopicArrays] = {}
    for topic, parts in pieces.items():
        merged = {k: np.concatenate([c[k] for c in parts]) for k in parts[0]}
        log_time = merged["log_time"]
        if len(log_time) > 1 and np.any(log_time[1:] < log_time[:-1]):
            order = np.argsort(log_time, kind="stable")
            merged = {k: v[order] for k, v in merged.items()}
        out[topic] = TopicArrays(source.topics[topic].msgtype, **merged)
    return out


def _fallback(source: BagSource, batch: Batch, dec: dict[str, np.ndarray]
              ) -> dict[str, np.ndarray]:
    """Deserialize with rosbags the messages the fixed-layout decoder refused."""
    dec = {k: v.copy() for k, v in dec.items()}
    for i in np.flatnonzero(~dec["ok"]):
        s, n = int(batch.starts[i]), int(batch.lengths[i])
        raw = batch.buf[s:s + n].tobytes()
        try:
            row = _from_message(source.deserialize(raw, batch.msgtype), batch.msgtype)
        except Exception as exc:  # noqa: BLE001 - rosbags raises several error types
            raise BagError(f"{source.path}: a {batch.msgtype} message on "
                           f"{batch.names[batch.topic[i]]} cannot be decoded "
                           f"({_reason(exc)})") from None
        for key, value in row.items():
            dec[key][i] = value[0]
    return dec


# ---------------------------------------------------------------------------------------
# the recorded run


@dataclass
class RecordedRun:
    """What a bag says about a run, ready for ``summarize``."""

    path: Path
    scenario: Scenario
    supervisor: bool
    trace: Trace
    goals: np.ndarray  # (N, 2): scenario goals with the last goal_pose overrides
    boosts: int
    resampled: bool
    odometry_messages: int
    scenario_from: str  # "bag" or the path given
    notes: list[str] = field(default_factory=list)


def _scenario_for(source: BagSource, scenario: Scenario | str | Path | None
                  ) -> tuple[Scenario, str, list[str]]:
    notes: list[str] = []
    embedded = source.custom.get(SCENARIO_KEY)
    if scenario is not None:
        chosen = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        if embedded and embedded.strip() != chosen.text.strip():
            notes.append("the bag carries a different scenario; using the one given")
        return chosen, str(chosen.source), notes
    if not embedded:
        raise BagError(f"{source.path}: the bag carries no scenario (custom_data "
                       f"{SCENARIO_KEY!r} or MCAP metadata {MCAP_METADATA_NAME!r}); "
                       "pass --scenario FILE")
    name = source.custom.get(SCENARIO_NAME_KEY) or "scenario"
    try:
        parsed = parse_scenario_text(embedded, f"{source.path}[{SCENARIO_KEY}]",
                                     default_name=name)
    except UsageError as exc:
        raise BagError(f"the scenario stored in the bag is invalid: {exc}") from None
    return parsed, "bag", notes


def _supervisor_flag(source: BagSource, scenario: Scenario) -> bool:
    raw = source.custom.get(SUPERVISOR_KEY)
    if raw is None:
        return bool(scenario.supervisor.enabled)
    return raw.strip().lower() in ("true", "1", "yes", "on")


def _progress_bar(total: int, label: str) -> tuple[Callable[[int], None] | None, Any]:
    if not (sys.stderr.isatty() or total >= LONG_READ):
        return None, None
    from tqdm import tqdm

    bar = tqdm(total=total, unit="msg", unit_scale=True, desc=label, file=sys.stderr,
               leave=False, dynamic_ncols=True)
    return bar.update, bar


def read_run(path: str | Path, scenario: Scenario | str | Path | None = None,
             progress: bool | None = None) -> RecordedRun:
    """Open a bag and rebuild the run's trace (see the module docstring for the rules).

    ``scenario`` (a Scenario or a file) overrides the one the bag carries. ``progress``:
    None = a tqdm bar on stderr if it is a tty or the read is long; False = never.
    """
    with BagSource(path) as source:
        chosen, origin, notes = _scenario_for(source, scenario)
        names = chosen.names
        odom_topics = [f"/{n}/odom" for n in names]
        missing = [t for t in odom_topics if t not in source.topics]
        if missing:
            have = sorted(t for t, i in source.topics.items() if i.msgtype == ODOMETRY)
            raise BagError(f"{source.path}: no odometry for {', '.join(missing)} "
                           f"(odometry topics in the bag: {', '.join(have) or 'none'})")
        for t in odom_topics:
            if source.topics[t].msgtype != ODOMETRY:
                raise BagError(f"{source.path}: {t} has type {source.topics[t].msgtype}, "
                               f"expected {ODOMETRY}")
        cmd_topics = {f"/{n}/{kind}" for n in names for kind in ("cmd_vel", "cmd_vel_nav")}
        cmd_topics = {t for t in cmd_topics
                      if source.topics.get(t, TopicInfo("", 0)).msgtype in (TWIST, TWIST_STAMPED)}
        wanted = set(odom_topics) | cmd_topics
        total = sum(source.topics[t].count for t in wanted)
        update, bar = (None, None) if progress is False else _progress_bar(total, "reading")
        try:
            arrays = read_topics(source, wanted, update)
        finally:
            if bar is not None:
                bar.close()
        goals, goal_notes = _goals(source, chosen)
        notes += goal_notes
        supervisor = _supervisor_flag(source, chosen)
        n_odom = sum(len(arrays[t]) if t in arrays else 0 for t in odom_topics)
        empty = [t for t in odom_topics if t not in arrays or not len(arrays[t])]
        if empty:
            raise BagError(f"{source.path}: no odometry messages on {', '.join(empty)}")
        trace, resampled, stamps = _build_trace(chosen, [arrays[t] for t in odom_topics])
        if resampled:
            notes.append("robots' odometry stamps do not align: resampled onto a common "
                         f"grid of {len(trace.t)} samples by linear interpolation")
        boosts = _attach_commands(trace, stamps, chosen, arrays)
        return RecordedRun(Path(path), chosen, supervisor, trace, goals, boosts, resampled,
                           n_odom, origin, notes)


def _goals(source: BagSource, scenario: Scenario) -> tuple[np.ndarray, list[str]]:
    goals = scenario.goals.copy()
    notes: list[str] = []
    topics = {f"/{n}/goal_pose": i for i, n in enumerate(scenario.names)}
    present = {t for t in topics if source.topics.get(t, TopicInfo("", 0)).msgtype
               == POSE_STAMPED}
    last: dict[str, Any] = {}
    for topic, _, data in source.messages(present):
        try:
            msg = source.deserialize(data, POSE_STAMPED)
        except Exception as exc:  # noqa: BLE001
            raise BagError(f"{source.path}: a goal on {topic} cannot be decoded "
                           f"({_reason(exc)})") from None
        if msg.header.frame_id not in ("odom", ""):
            notes.append(f"ignored a goal on {topic} in frame {msg.header.frame_id!r} "
                         "(goals must be in 'odom')")
            continue
        last[topic] = msg
    for topic, msg in last.items():
        i = topics[topic]
        goals[i] = (msg.pose.position.x, msg.pose.position.y)
        notes.append(f"goal of {scenario.names[i]} taken from the last {topic}: "
                     f"({goals[i, 0]:.3f}, {goals[i, 1]:.3f}) (applied to the whole run)")
    return goals, notes


def _dedupe_sorted(stamps: np.ndarray) -> np.ndarray:
    """Indices that sort by stamp, keeping the first message of each stamp."""
    order = np.argsort(stamps, kind="stable")
    s = stamps[order]
    keep = np.concatenate([[True], s[1:] != s[:-1]])
    return order[keep]


def _times(stamps_ns: np.ndarray, step: float) -> np.ndarray:
    """Seconds; snapped to ``k * step`` (as the runner computes it) when every stamp is
    within SNAP_TOLERANCE_NS of that grid."""
    step_ns = step * 1e9
    k = np.rint(stamps_ns / step_ns)
    if np.all(np.abs(stamps_ns - k * step_ns) <= SNAP_TOLERANCE_NS):
        return k * step
    return (stamps_ns // 1_000_000_000) + (stamps_ns % 1_000_000_000) / 1e9


def _build_trace(scenario: Scenario, odoms: list[TopicArrays]
                 ) -> tuple[Trace, bool, np.ndarray]:
    """The trace of the robots' odometry; also the sample stamps (ns) it uses."""
    per_robot = []
    for arr in odoms:
        idx = _dedupe_sorted(arr.stamp_ns)
        per_robot.append((arr.stamp_ns[idx], arr.position[idx], arr.orientation[idx],
                          arr.linear[idx, 0], arr.angular[idx, 2]))
    first = per_robot[0][0]
    aligned = all(len(r[0]) == len(first) and np.array_equal(r[0], first) for r in per_robot)
    if aligned:
        stamps = first
        pose = np.stack([np.column_stack([r[1][:, 0], r[1][:, 1],
                                          quaternion_to_yaw(*r[2].T)]) for r in per_robot], 1)
        v = np.stack([r[3] for r in per_robot], 1)
        w = np.stack([r[4] for r in per_robot], 1)
    else:
        stamps, pose, v, w = _resample(per_robot)
    base = stamps[0] if len(stamps) and stamps[0] / 1e9 > WALL_CLOCK_S else 0
    t = _times(stamps - base, scenario.step)
    trace = Trace(scenario.names, t, pose, v, w, np.zeros(len(t), dtype=bool))
    return trace, not aligned, stamps


def _resample(per_robot: list[tuple]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    start = max(int(r[0][0]) for r in per_robot)
    stop = min(int(r[0][-1]) for r in per_robot)
    diffs = np.concatenate([np.diff(r[0]) for r in per_robot if len(r[0]) > 1] or [[0]])
    diffs = diffs[diffs > 0]
    if stop < start or not len(diffs):
        raise BagError("the robots' odometry does not overlap in time; cannot align samples")
    dt = int(np.median(diffs))
    grid = start + dt * np.arange((stop - start) // dt + 1, dtype=np.int64)
    tg = (grid - start) / 1e9
    cols = []
    for stamps, pos, quat, lin, ang in per_robot:
        ts = (stamps - start) / 1e9
        yaw = np.unwrap(quaternion_to_yaw(*quat.T))
        cols.append((np.interp(tg, ts, pos[:, 0]), np.interp(tg, ts, pos[:, 1]),
                     np.arctan2(np.sin(np.interp(tg, ts, yaw)), np.cos(np.interp(tg, ts, yaw))),
                     np.interp(tg, ts, lin), np.interp(tg, ts, ang)))
    pose = np.stack([np.column_stack(c[:3]) for c in cols], 1)
    v = np.stack([c[3] for c in cols], 1)
    w = np.stack([c[4] for c in cols], 1)
    return grid, pose, v, w


def _place(values: np.ndarray, msgtype: str, msg_stamps: np.ndarray, stamps: np.ndarray
           ) -> np.ndarray:
    """Commands on samples: by stamp (TwistStamped, nearest sample) or by order (Twist)."""
    out = np.full(len(stamps), np.nan)
    if not len(values) or not len(stamps):
        return out
    if msgtype == TWIST_STAMPED:
        pos = np.clip(np.searchsorted(stamps, msg_stamps), 0, len(stamps) - 1)
        prev = np.clip(pos - 1, 0, len(stamps) - 1)
        nearer = np.abs(stamps[prev] - msg_stamps) < np.abs(stamps[pos] - msg_stamps)
        out[np.where(nearer, prev, pos)] = values
        return out
    n = min(len(values), len(stamps))
    out[:n] = values[:n]
    return out


def _attach_commands(trace: Trace, stamps: np.ndarray, scenario: Scenario,
                     arrays: dict[str, TopicArrays]) -> int:
    """Fill ``v_cmd``/``w_cmd``/``v_nav``/``boosted`` from the command topics; return boosts."""
    names = scenario.names
    n_t = len(trace.t)
    cmds = [arrays.get(f"/{n}/cmd_vel") for n in names]
    if any(c is not None for c in cmds):
        trace.v_cmd = np.full((n_t, len(names)), np.nan)
        trace.w_cmd = np.full((n_t, len(names)), np.nan)
        for i, c in enumerate(cmds):
            if c is not None:
                trace.v_cmd[:, i] = _place(c.linear[:, 0], c.msgtype, c.stamp_ns, stamps)
                trace.w_cmd[:, i] = _place(c.angular[:, 2], c.msgtype, c.stamp_ns, stamps)
        trace.v_nav = trace.v_cmd.copy()
    # robots whose planner output (cmd_vel_nav) the bag has: the master (paper strategies),
    # or every robot (a strategy that boosts all, e.g. vmin_all)
    flags = np.zeros(n_t, dtype=bool)
    differing = 0
    pairs = 0
    for i, name in enumerate(names):
        nav, cmd = arrays.get(f"/{name}/cmd_vel_nav"), cmds[i]
        if nav is None or cmd is None:
            continue
        pairs += 1
        n = min(len(nav), len(cmd))
        a, b = cmd.linear[:n, 0], nav.linear[:n, 0]
        differs = (a != b) & ~(np.isnan(a) & np.isnan(b))
        differing += int(np.count_nonzero(differs))
        if trace.v_nav is not None:
            trace.v_nav[:, i] = _place(nav.linear[:, 0], nav.msgtype, nav.stamp_ns, stamps)
        placed = _place(differs.astype(float), cmd.msgtype, cmd.stamp_ns[:n], stamps)
        flags |= np.nan_to_num(placed, nan=0.0) > 0
    trace.boosted = flags
    # one robot: the number of its differing messages; several: samples with any boost
    # (what ``apf-multi run --json`` counts, ``trace.boosted.sum()``)
    return differing if pairs <= 1 else int(flags.sum())
