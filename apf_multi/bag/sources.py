"""Where a bag's messages come from: storage classes behind one protocol, as rosbags does.

:func:`open_bag` identifies a bag (a rosbag2 folder with ``metadata.yaml``, a bare ``.mcap``,
a bare sqlite3 ``.db3``) and returns a :class:`Source`:

* :class:`McapSource` - the fast path, for indexed MCAP files (chunked, uncompressed or
  zstd / lz4 chunks, as rosbag2, rosbags and ``mcap``'s writers make them, whatever the chunk
  size): the summary (channels, schemas, counts, chunk indexes, metadata) is read once per
  file with ``struct``; the chunks' Message Index records of the wanted channels give every
  message's place, all chunks at once, with numpy (files without them: the records of a
  group's chunks are walked in lockstep, one vector step per record position); the chunks
  are decompressed, a group of them (:data:`GROUP_BYTES`) at a time, into one reused buffer,
  so there is no Python step per message, and a bag chunked every 0.5 s costs about what a
  bag of 1 MiB chunks costs;
* :class:`RosbagsSource` - the generic path (sqlite3, rosbag2 file/message compression,
  unindexed or unsummarised MCAP): ``rosbags.highlevel.AnyReader``, raw bytes batched.

Both yield :class:`Batch` es of raw CDR (one message type each) that the decoders in
:mod:`apf_multi.bag.decode` turn into arrays; neither deserializes a message.
"""

from __future__ import annotations

import mmap
import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple, Protocol

import numpy as np
import yaml

from apf_multi.errors import BagError
from apf_multi.wire.cdr import I64, U8, gather
from apf_multi.wire.names import (
    MCAP_MAGIC,
    MCAP_METADATA_NAME,
    ROSBAG2_METADATA_NAME,
    SQLITE_MAGIC,
)

Progress = Callable[[int], None]
GROUP_BYTES = 4 << 20  # decompressed bytes decoded at once by the MCAP fast path (one
# buffer, reused: its pages are touched once, and the decoders' gathers hit the cache)
_BATCH = 8192  # generic path: messages joined per batch
USE_MESSAGE_INDEXES = True  # False: find messages by walking the chunks' records (tests)
_OP_MESSAGE = 0x05
_OP_MESSAGE_INDEX = 0x07
# Message record: opcode u8, record length u64, channel_id u16, sequence u32, log_time u64,
# publish_time u64, then the data
_MESSAGE_HEAD = np.dtype([("op", "u1"), ("length", "<u8"), ("channel", "<u2"),
                          ("sequence", "<u4"), ("log_time", "<u8"), ("publish_time", "<u8")])
# Message Index record: opcode u8, record length u64, channel_id u16, records length u32,
# then (log_time u64, offset u64) pairs
_INDEX_HEAD = np.dtype([("op", "u1"), ("length", "<u8"), ("channel", "<u2"),
                        ("bytes", "<u4")])


@dataclass
class Batch:
    """Raw messages of one type: CDR data at ``starts`` (``lengths`` bytes) in ``buf``;
    message ``i`` is on topic ``names[topic[i]]``, received at ``log_time[i]`` (ns)."""

    msgtype: str
    names: tuple[str, ...]
    topic: I64
    buf: U8
    starts: I64
    lengths: I64
    log_time: I64


@dataclass(frozen=True)
class TopicInfo:
    msgtype: str
    count: int


class Source(Protocol):
    """An opened bag."""

    path: Path
    topics: dict[str, TopicInfo]
    custom: dict[str, str]
    """``metadata.yaml`` custom_data, then the ``rosbag2`` and ``apf_multi`` MCAP metadata
    records (later ones win)."""

    def batches(self, topics: set[str], progress: Progress | None = None) -> Iterator[Batch]:
        """Raw messages of ``topics`` in batches of one type; within a topic in recording
        order. ``names`` of every batch = ``sorted(topics in the bag)``."""
        ...

    def messages(self, topics: set[str]) -> Iterator[tuple[str, int, bytes]]:
        """``(topic, log time ns, raw bytes)`` of small topics, in time order."""
        ...

    def deserialize(self, data: bytes, msgtype: str) -> Any:
        """A message object (rosbags) of the bag's definition of ``msgtype``."""
        ...

    def close(self) -> None: ...


def reason(exc: BaseException) -> str:
    text = " ".join(str(a) for a in exc.args) or type(exc).__name__
    return " ".join(text.split())


# ---------------------------------------------------------------------------------------
# identifying a bag


@dataclass
class BagFiles:
    kind: str  # "mcap", "sqlite3", or the metadata's storage_identifier
    files: list[Path]
    meta: dict[str, Any] | None  # rosbag2_bagfile_information

    @property
    def compression_mode(self) -> str:
        return str((self.meta or {}).get("compression_mode", "") or "").lower()

    @property
    def custom_data(self) -> dict[str, str]:
        raw = (self.meta or {}).get("custom_data") or {}
        return {str(k): str(v) for k, v in raw.items()} if isinstance(raw, dict) else {}


def identify(path: Path) -> BagFiles:
    """Kind of bag, its storage files and its metadata (BagError naming what is wrong)."""
    if not path.exists():
        raise BagError(f"{path}: no such bag (file or folder does not exist)")
    if path.is_dir():
        meta_path = path / "metadata.yaml"
        storage = sorted(p.name for p in path.iterdir() if p.suffix in (".mcap", ".db3"))
        if not meta_path.is_file():
            hint = (f" (it holds {', '.join(storage)}: a recording that was killed before it "
                    "closed? try `apf-multi bag repair`, or pass the file itself)"
                    ) if storage else ""
            raise BagError(f"{path}: not a rosbag2 bag: no metadata.yaml{hint}")
        try:
            meta = yaml.safe_load(meta_path.read_text(encoding="utf-8"))
            info = meta["rosbag2_bagfile_information"]
            names = info.get("relative_file_paths") or []
            if not isinstance(names, list):
                raise TypeError("relative_file_paths is not a list")
            files = [path / Path(str(p)).name for p in names]
            kind = str(info.get("storage_identifier", "") or "rosbag2")
        except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError,
                AttributeError) as exc:
            why = "no rosbag2_bagfile_information" if isinstance(exc, KeyError) else reason(exc)
            raise BagError(f"{meta_path}: not rosbag2 metadata ({why})") from None
        missing = [f.name for f in files if not f.is_file()]
        if missing:
            raise BagError(f"{meta_path}: relative_file_paths names {', '.join(missing)}, "
                           "which is not in the bag folder")
        if not files:
            raise BagError(f"{meta_path}: relative_file_paths is empty")
        return BagFiles(kind, files, info)
    try:
        with path.open("rb") as fh:
            head = fh.read(16)
    except OSError as exc:
        raise BagError(f"{path}: cannot be read ({reason(exc)})") from None
    if head.startswith(MCAP_MAGIC):
        if path.suffix != ".mcap":
            raise BagError(f"{path}: an MCAP file must be named *.mcap to be opened")
        return BagFiles("mcap", [path], None)
    if head.startswith(SQLITE_MAGIC):
        if path.suffix != ".db3":
            raise BagError(f"{path}: a sqlite3 bag must be named *.db3 to be opened")
        return BagFiles("sqlite3", [path], None)
    raise BagError(f"{path}: not a bag (neither a rosbag2 folder, an MCAP nor a sqlite3 file)")


def mcap_complete(path: Path) -> bool:
    """The file ends with the MCAP magic (a killed writer leaves no footer)."""
    try:
        with path.open("rb") as fh:
            fh.seek(-len(MCAP_MAGIC), 2)
            return fh.read(len(MCAP_MAGIC)) == MCAP_MAGIC
    except OSError:
        return False


def mcap_summary(path: Path) -> Any:
    """``mcap``'s Summary of a complete file, or None (no footer, no summary, unreadable)."""
    from mcap.reader import make_reader

    if not mcap_complete(path):
        return None
    try:
        with path.open("rb") as fh:
            return make_reader(fh).get_summary()
    except Exception:  # noqa: BLE001 - any parse problem: the generic path reports it
        return None


class SchemaRecord(NamedTuple):
    id: int
    name: str
    encoding: str
    data: bytes


class ChannelRecord(NamedTuple):
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass
class McapIndex:
    """What the fast path needs from an MCAP file's summary section, read once.

    Chunk indexes (one per chunk: thousands in a bag chunked every 0.5 s) are unpacked with
    ``struct`` here, about 30x faster than ``mcap``'s record reader, which spends ~30 us of
    Python per chunk index; schemas, channels, statistics and metadata records (a few)
    are read by ``mcap``'s own record classes."""

    schemas: dict[int, SchemaRecord]
    channels: dict[int, ChannelRecord]
    counts: dict[int, int]  # messages per channel id (the Statistics record)
    metadata: dict[str, dict[str, str]]
    chunk_start: I64  # file offset of each Chunk record
    chunk_compression: list[str]
    compressed_size: I64
    uncompressed_size: I64
    entry_chunk: I64  # the chunks' message_index_offsets, all chunks: chunk number,
    entry_channel: I64  # channel id
    entry_offset: I64  # and file offset of the Message Index record
    entries: I64  # per chunk: how many (0: the chunk has no message indexes)


_FOOTER_SIZE = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, crc
_U32, _U64 = struct.Struct("<I"), struct.Struct("<Q")
_INDEX_ENTRY = np.dtype([("channel", "<u2"), ("offset", "<u8")])  # message_index_offsets
_COUNT_ENTRY = np.dtype([("channel", "<u2"), ("count", "<u8")])  # channel_message_counts


class _Fields:
    """An MCAP record body read field by field (little endian, as the format is), with
    ``struct``: the few summary records the fast path needs, without importing mcap's
    record classes (~30 ms of every analyze)."""

    __slots__ = ("at", "data", "end")

    def __init__(self, data: Any, at: int, end: int) -> None:
        self.data, self.at, self.end = data, at, end

    def _take(self, n: int) -> int:
        at = self.at
        if n < 0 or at + n > self.end:
            raise ValueError("an MCAP summary record is shorter than its fields")
        self.at = at + n
        return at

    def u16(self) -> int:
        return int(struct.unpack_from("<H", self.data, self._take(2))[0])

    def u64(self) -> int:
        return int(_U64.unpack_from(self.data, self._take(8))[0])

    def raw(self) -> bytes:
        (n,) = _U32.unpack_from(self.data, self._take(4))
        at = self._take(n)
        return bytes(self.data[at:at + n])

    def string(self) -> str:
        return self.raw().decode("utf-8")

    def string_map(self) -> dict[str, str]:
        (n,) = _U32.unpack_from(self.data, self._take(4))
        end, out = self.at + n, {}
        while self.at < end:
            key = self.string()
            out[key] = self.string()
        return out


def read_mcap_index(path: Path) -> McapIndex | None:
    """The summary of a complete, summarised MCAP file; None otherwise."""
    try:
        with path.open("rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mm:
            size = len(mm)
            if size < 2 * len(MCAP_MAGIC) + _FOOTER_SIZE or \
                    mm[size - len(MCAP_MAGIC):] != MCAP_MAGIC:
                return None
            foot = size - len(MCAP_MAGIC) - _FOOTER_SIZE
            if mm[foot] != 0x02:
                return None
            (start,) = _U64.unpack_from(mm, foot + 9)
            if not 0 < start <= foot:
                return None
            schemas: dict[int, SchemaRecord] = {}
            channels: dict[int, ChannelRecord] = {}
            counts: dict[int, int] = {}
            metadata_at: list[tuple[int, int]] = []  # (offset, length) of Metadata records
            starts, comps, csizes, usizes = [], [], [], []
            maps: list[bytes] = []
            pos = start
            while pos + 9 <= foot:
                op = mm[pos]
                (length,) = _U64.unpack_from(mm, pos + 1)
                body = pos + 9
                if op == 0x08:  # ChunkIndex
                    starts.append(_U64.unpack_from(mm, body + 16)[0])
                    (map_len,) = _U32.unpack_from(mm, body + 32)
                    maps.append(mm[body + 36:body + 36 + map_len - map_len % 10])
                    at = body + 36 + map_len + 8  # past message_index_length
                    (clen,) = _U32.unpack_from(mm, at)
                    comps.append(mm[at + 4:at + 4 + clen].decode())
                    csizes.append(_U64.unpack_from(mm, at + 4 + clen)[0])
                    usizes.append(_U64.unpack_from(mm, at + 12 + clen)[0])
                elif op in (0x03, 0x04, 0x0B, 0x0D):
                    f = _Fields(mm, body, body + length)
                    if op == 0x03:  # Schema
                        schema = SchemaRecord(f.u16(), f.string(), f.string(), f.raw())
                        schemas[schema.id] = schema
                    elif op == 0x04:  # Channel
                        channel = ChannelRecord(f.u16(), f.u16(), f.string(), f.string(),
                                                f.string_map())
                        channels[channel.id] = channel
                    elif op == 0x0B:  # Statistics: counts, then the per-channel map
                        f._take(8 + 2 + 4 * 4 + 8 + 8)  # message, schema ... chunk counts, times
                        (n,) = _U32.unpack_from(mm, f._take(4))
                        pairs = mm[f._take(n):f.at][:n - n % 10]
                        table = np.frombuffer(pairs, _COUNT_ENTRY)
                        counts = dict(zip(table["channel"].tolist(), table["count"].tolist(),
                                          strict=True))
                    else:  # MetadataIndex: offset, length (of the whole record), name
                        metadata_at.append((f.u64(), f.u64()))
                pos = body + length
            metadata: dict[str, dict[str, str]] = {}
            for offset, length in metadata_at:
                if mm[offset] != 0x0C:
                    return None
                f = _Fields(mm, offset + 9, offset + length)
                name = f.string()
                metadata[name] = f.string_map()
    except (OSError, ValueError, struct.error, UnicodeDecodeError, IndexError):
        return None
    if not starts:
        return None
    if not metadata_at:  # written without a metadata index: read the records in order
        metadata = mcap_metadata(path)
    entries = np.array([len(m) // 10 for m in maps], np.int64)
    table = np.frombuffer(b"".join(maps), _INDEX_ENTRY)
    return McapIndex(schemas, channels, counts, metadata, np.array(starts, np.int64), comps,
                     np.array(csizes, np.int64), np.array(usizes, np.int64),
                     np.repeat(np.arange(len(maps), dtype=np.int64), entries),
                     table["channel"].astype(np.int64), table["offset"].astype(np.int64),
                     entries)


def mcap_metadata(path: Path, summary: Any = None) -> dict[str, dict[str, str]]:
    """Metadata records of an MCAP file by name: through the summary's metadata index, or,
    without one, read front to back by ``mcap``'s StreamReader (chunks not decompressed)."""
    from mcap.reader import make_reader
    from mcap.records import Metadata
    from mcap.stream_reader import StreamReader

    out: dict[str, dict[str, str]] = {}
    try:
        with path.open("rb") as fh:
            if summary is not None and summary.metadata_indexes:
                for record in make_reader(fh).iter_metadata():
                    out[record.name] = dict(record.metadata)
                return out
            for item in StreamReader(fh, skip_magic=False, emit_chunks=True).records:
                if isinstance(item, Metadata):
                    out[item.name] = dict(item.metadata)
    except Exception:  # noqa: BLE001 - a cut or corrupt file: keep what was read
        pass
    return out


def _custom_from_records(records: dict[str, dict[str, str]]) -> dict[str, str]:
    custom: dict[str, str] = {}
    rosbag2 = records.get(ROSBAG2_METADATA_NAME, {})
    if "serialized_metadata" in rosbag2:
        try:
            meta = yaml.safe_load(rosbag2["serialized_metadata"]) or {}
            info = meta.get("rosbag2_bagfile_information", meta) or {}
            custom.update({str(k): str(v) for k, v in (info.get("custom_data") or {}).items()})
        except (yaml.YAMLError, AttributeError):
            pass
    custom.update(records.get(MCAP_METADATA_NAME, {}))
    return custom


def open_bag(path: str | Path) -> Source:
    """The source for the bag at ``path``: :class:`McapSource` when every file is an indexed
    MCAP without rosbag2 compression, else :class:`RosbagsSource`."""
    bag = identify(Path(path))
    if bag.files and all(p.suffix == ".mcap" for p in bag.files) and \
            bag.compression_mode in ("", "none"):
        indexes = [read_mcap_index(p) for p in bag.files]
        if all(i is not None for i in indexes):
            return McapSource(Path(path), bag, [i for i in indexes if i is not None])
    return RosbagsSource(Path(path), bag)


# ---------------------------------------------------------------------------------------
# the MCAP fast path


def _decompress(raw: memoryview, compression: str, size: int) -> bytes | memoryview:
    if compression == "":
        return raw
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(raw, max_output_size=size)
    if compression == "lz4":
        import lz4.frame

        return bytes(lz4.frame.decompress(raw))
    raise BagError(f"unsupported MCAP chunk compression {compression!r}")


def _decompress_zstd_group(mm: mmap.mmap, index: McapIndex, group: I64, buf: U8
                           ) -> int | None:
    """Decompress the zstd chunks of ``group`` straight into ``buf`` with one zstd stream
    over their frames (no bytes object per chunk, no copy); the total size. None when a
    chunk is not zstd, a frame does not state its size or states another than the chunk
    index, or zstd fails: then the chunks go one by one (which names the bad one)."""
    import zstandard

    if any(index.chunk_compression[k] != "zstd" for k in group.tolist()):
        return None
    sizes = index.uncompressed_size[group]
    total = int(sizes.sum())
    frames: list[memoryview] = []
    with memoryview(mm) as view:
        try:
            for off, csize, n in zip(index.chunk_start[group].tolist(),
                                     index.compressed_size[group].tolist(), sizes.tolist(),
                                     strict=True):
                records = off + 41 + 4 + 8  # past the chunk's header fields ("zstd")
                frames.append(view[records:records + csize])
                if zstandard.frame_content_size(frames[-1]) != n:
                    return None
            joined = b"".join(frames)  # the compressed frames: a small copy
        except zstandard.ZstdError:
            return None
        finally:
            for frame in frames:  # no view of the map may outlive this call
                frame.release()
    try:
        with zstandard.ZstdDecompressor().stream_reader(joined,
                                                        read_across_frames=True) as reader:
            got = reader.readinto(buf.data[:total])
    except zstandard.ZstdError:
        return None
    return total if got == total else None


def walk_records(buf: U8, begins: I64, ends: I64) -> tuple[I64, I64]:
    """Positions and lengths of every record in the regions ``[begins[k], ends[k])`` of
    ``buf`` (each a sequence of MCAP records: opcode u8, length u64, body), in file order.

    All regions advance together, one numpy step per record index, so the Python work is
    the number of records of the longest region, not the number of records."""
    p = begins.copy()
    rows_pos: list[I64] = []
    rows_len: list[I64] = []
    active = np.flatnonzero(p + 9 <= ends)
    while len(active):
        at = p[active]
        length = gather(buf, at + 1, 8, "<u8")[:, 0].astype(np.int64)
        nxt = at + 9 + length
        bad = (length < 0) | (nxt > ends[active])
        if bad.any():
            raise BagError("a record runs past the end of its MCAP chunk (corrupt chunk)")
        pos_row = np.full(len(p), -1, np.int64)
        len_row = np.zeros(len(p), np.int64)
        pos_row[active] = at
        len_row[active] = length
        rows_pos.append(pos_row)
        rows_len.append(len_row)
        p[active] = nxt
        active = active[nxt + 9 <= ends[active]]
    if not rows_pos:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    pos = np.stack(rows_pos, 1).ravel()  # region-major = file order
    lengths = np.stack(rows_len, 1).ravel()
    keep = pos >= 0
    return pos[keep], lengths[keep]


@dataclass
class IndexedMessages:
    """The messages of some channels, from the Message Index records of a file: chunk
    number, offset in the decompressed chunk, channel id; chunks in file order, each
    channel's messages in file order."""

    chunk: I64
    offset: I64
    channel: I64


def read_message_indexes(mm: mmap.mmap, path: Path, index: McapIndex, channels: I64
                         ) -> IndexedMessages:
    """Every Message Index record of ``channels`` (all chunks at once: numpy gathers from
    the mapped file, no Python step per chunk or per message); BagError if one is not
    where the chunk index says or runs past the file."""
    file = np.frombuffer(mm, np.uint8)
    try:
        found = _message_indexes(file, index, channels)
    finally:
        del file  # no view of the map may outlive this call (it could not be closed)
    if isinstance(found, str):
        raise BagError(f"{path}: {found}")
    return found


def _message_indexes(file: U8, index: McapIndex, channels: I64) -> IndexedMessages | str:
    pick = np.isin(index.entry_channel, channels)
    offset = index.entry_offset[pick]
    chunk = index.entry_chunk[pick]
    if not len(offset):
        empty = np.zeros(0, np.int64)
        return IndexedMessages(empty, empty, empty)
    if offset.min() < 0 or offset.max() + _INDEX_HEAD.itemsize > len(file):
        return "an MCAP message index offset points outside the file"
    head = gather(file, offset, _INDEX_HEAD.itemsize, "u1").view(_INDEX_HEAD)[:, 0]
    nbytes = head["bytes"].astype(np.int64)
    if np.any(head["op"] != _OP_MESSAGE_INDEX) or \
            np.any(head["channel"] != index.entry_channel[pick]) or np.any(nbytes % 16) or \
            np.any(offset + _INDEX_HEAD.itemsize + nbytes > len(file)):
        return ("an MCAP message index offset points at no message index (or the index "
                "runs past the file)")
    counts = nbytes // 16
    total = int(counts.sum())
    first = np.cumsum(counts) - counts
    # the offset (second u64) of each (log_time, offset) pair; arrays of a million entries
    # are made once and changed in place (each new one costs its page faults)
    at = np.repeat(offset + (_INDEX_HEAD.itemsize + 8) - 16 * first, counts)
    at += np.arange(0, 16 * total, 16, dtype=np.int64)
    where = gather(file, at, 8, "<u8").view(np.int64)[:, 0]  # offsets in the chunk
    del at
    rank = np.empty(len(index.chunk_start), np.int64)
    rank[np.argsort(index.chunk_start, kind="stable")] = np.arange(len(index.chunk_start))
    channel = np.repeat(head["channel"].astype(np.int64), counts)
    # As writers write them, chunk indexes come in file order and each message index lists
    # its messages in file order: then the entries in turn are in file order per channel
    # (what the batches promise), and no sort is needed.
    rising = where[1:] > where[:-1]
    rising[first[counts > 0][1:] - 1] = True  # where one message index ends, another begins
    chunk = np.repeat(chunk, counts)
    if np.all(np.diff(rank[index.entry_chunk[pick]]) >= 0) and rising.all():
        return IndexedMessages(chunk, where, channel)
    order = np.lexsort((where, rank[chunk]))  # file order
    return IndexedMessages(chunk[order], where[order], channel[order])


class McapSource:
    """Indexed MCAP files read with their summary and numpy (see the module doc)."""

    def __init__(self, path: Path, bag: BagFiles, indexes: list[McapIndex]) -> None:
        self.path = path
        self.files = bag.files
        self._indexes = indexes
        self._schema_text: dict[str, str] = {}
        counts: dict[str, int] = {}
        types: dict[str, str] = {}
        for index in indexes:
            for cid, ch in index.channels.items():
                schema = index.schemas.get(ch.schema_id)
                msgtype = schema.name if schema is not None else ""
                if schema is not None and schema.encoding == "ros2msg":
                    self._schema_text.setdefault(msgtype, schema.data.decode("utf-8", "replace"))
                counts[ch.topic] = counts.get(ch.topic, 0) + index.counts.get(cid, 0)
                types.setdefault(ch.topic, msgtype)
        self.topics = {t: TopicInfo(types[t], counts[t]) for t in types}
        self.custom = dict(bag.custom_data)
        for index in indexes:
            self.custom.update(_custom_from_records(index.metadata))
        self._store: Any = None

    def close(self) -> None:
        pass

    def __enter__(self) -> McapSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def batches(self, topics: set[str], progress: Progress | None = None) -> Iterator[Batch]:
        """As :meth:`Source.batches`; a batch's ``buf`` is valid until the next batch."""
        names = tuple(sorted(t for t in topics if t in self.topics))
        if not names:
            return
        for path, index in zip(self.files, self._indexes, strict=True):
            yield from self._file_batches(path, index, names, progress)

    def _file_batches(self, path: Path, index: McapIndex, names: tuple[str, ...],
                      progress: Progress | None) -> Iterator[Batch]:
        slot = {t: i for i, t in enumerate(names)}
        lookup = np.full(max(index.channels, default=0) + 1, -1, np.int64)
        types: dict[int, str] = {}
        for cid, ch in index.channels.items():
            if ch.topic in slot:
                lookup[cid] = slot[ch.topic]
                types[slot[ch.topic]] = self.topics[ch.topic].msgtype
        wanted = np.array(sorted(cid for cid, ch in index.channels.items()
                                 if ch.topic in slot), np.int64)
        # messages found by the chunks' Message Index records when every chunk has them
        # (rosbag2, rosbags and mcap's writers write them), else by walking the records
        indexed = USE_MESSAGE_INDEXES and bool(np.all(index.entries > 0))
        with path.open("rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mm:
            found = read_message_indexes(mm, path, index, wanted) if indexed else None
            if found is not None:
                per_chunk = np.bincount(found.chunk, minlength=len(index.chunk_start))
                keep = np.flatnonzero(per_chunk)
            else:  # chunks whose index lists a wanted channel, or lists none
                listed = np.isin(index.entry_channel, wanted)
                hits = np.bincount(index.entry_chunk[listed], minlength=len(index.entries))
                keep = np.flatnonzero((hits > 0) | (index.entries == 0))
            order = keep[np.argsort(index.chunk_start[keep], kind="stable")]
            sizes = index.uncompressed_size[order]
            groups: list[I64] = []
            first, size = 0, 0
            for k, n in enumerate(sizes.tolist()):
                if size >= GROUP_BYTES:
                    groups.append(order[first:k])
                    first, size = k, 0
                size += n
            if first < len(order):
                groups.append(order[first:])
            largest = max((int(index.uncompressed_size[g].sum()) for g in groups), default=0)
            buf = np.empty(largest, np.uint8)
            if found is not None:  # a chunk's place in its group
                place = np.zeros(len(index.chunk_start), np.int64)
                for group in groups:
                    place[group] = np.arange(len(group))
            done = 0
            for group in groups:
                part = None
                if found is not None:  # chunks in file order: a group's messages are one slice
                    stop = done + int(per_chunk[group].sum())
                    part = IndexedMessages(place[found.chunk[done:stop]],
                                           found.offset[done:stop], found.channel[done:stop])
                    done = stop
                yield from self._group(mm, index, group, buf, names, lookup, types,
                                       progress, part)

    def _group(self, mm: mmap.mmap, index: McapIndex, group: I64, buf: U8,
               names: tuple[str, ...], lookup: I64, types: dict[int, str],
               progress: Progress | None, found: IndexedMessages | None) -> Iterator[Batch]:
        """Decompress the chunks of ``group`` into ``buf`` and yield their messages of the
        wanted topics (``found``: where the message indexes put them, ``chunk`` = place in
        the group; None: walk the records)."""
        at = _decompress_zstd_group(mm, index, group, buf)
        if at is None:  # not all zstd with their sizes in the frames, or an error: by chunk
            at = self._decompress_chunks(mm, index, group, buf)
        begins = np.concatenate([[0], np.cumsum(index.uncompressed_size[group])[:-1]])
        ends = np.append(begins[1:], at)
        if found is not None:  # found.chunk: the chunk's place in the group
            pos = begins[found.chunk] + found.offset
            end = ends[found.chunk]
            if len(pos) and (pos.min() < 0 or np.any(pos + _MESSAGE_HEAD.itemsize > end)):
                raise BagError(f"{self.path}: an MCAP message index points outside its chunk")
            head = gather(buf, pos, _MESSAGE_HEAD.itemsize, "u1").view(_MESSAGE_HEAD)[:, 0]
            length = head["length"].astype(np.int64)
            if np.any(head["op"] != _OP_MESSAGE) or np.any(head["channel"] != found.channel) \
                    or np.any(length < 22) or np.any(pos + 9 + length > end):
                raise BagError(f"{self.path}: an MCAP message index points at no message")
            topic = lookup[found.channel]  # the indexes of wanted channels only were read
        else:
            pos, length = walk_records(buf, begins, ends)
            is_msg = (buf[pos] == _OP_MESSAGE) & (length >= 22)
            pos, length = pos[is_msg], length[is_msg]
            head = gather(buf, pos, _MESSAGE_HEAD.itemsize, "u1").view(_MESSAGE_HEAD)[:, 0]
            cid = head["channel"].astype(np.int64)
            known = cid < len(lookup)
            topic = np.where(known, lookup[np.where(known, cid, 0)], -1)
            keep = topic >= 0
            if not keep.all():
                pos, length, topic, head = pos[keep], length[keep], topic[keep], head[keep]
        log_time = head["log_time"].astype(np.int64)
        by_type: dict[str, list[int]] = {}
        for t, msgtype in types.items():
            by_type.setdefault(msgtype, []).append(t)
        for msgtype, members in by_type.items():
            if len(by_type) > 1:
                rows = np.isin(topic, members)
                yield Batch(msgtype, names, topic[rows], buf, pos[rows] + 31,
                            length[rows] - 22, log_time[rows])
                count = int(np.count_nonzero(rows))
            else:
                yield Batch(msgtype, names, topic, buf, pos + 31, length - 22, log_time)
                count = len(pos)
            if progress:
                progress(count)

    def _decompress_chunks(self, mm: mmap.mmap, index: McapIndex, group: I64, buf: U8
                           ) -> int:
        """Decompress the chunks of ``group`` one by one into ``buf``; their total size.
        BagError naming the chunk that cannot be decompressed or has another size."""
        import zstandard

        dctx = zstandard.ZstdDecompressor()
        starts = index.chunk_start[group].tolist()
        csizes = index.compressed_size[group].tolist()
        usizes = index.uncompressed_size[group].tolist()
        at = 0
        problem = ""
        with memoryview(mm) as view:  # released before any error leaves (else the map
            for k, off, csize, n in zip(  # could not be closed)
                    group.tolist(), starts, csizes, usizes, strict=True):
                comp = index.chunk_compression[k]
                records = off + 41 + len(comp) + 8  # past the chunk's header fields
                with view[records:records + csize] as raw:
                    try:
                        data = (dctx.decompress(raw, max_output_size=n) if comp == "zstd"
                                else _decompress(raw, comp, n))
                    except BagError as exc:
                        problem = str(exc)
                    except Exception as exc:  # noqa: BLE001 - zstd / lz4 errors
                        problem = (f"an MCAP chunk at byte {off} cannot be decompressed "
                                   f"({reason(exc)})")
                    else:
                        if len(data) == n:
                            buf[at:at + n] = np.frombuffer(data, np.uint8)
                        else:
                            problem = (f"an MCAP chunk at byte {off} holds {len(data)} "
                                       f"bytes, its index says {n}")
                    data = b""
                if problem:
                    break
                at += n
        if problem:
            raise BagError(f"{self.path}: {problem}")
        return at

    def _typestore(self) -> Any:
        if self._store is None:
            from apf_multi.bag.messages import typestore

            self._store = typestore()
        return self._store

    def deserialize(self, data: bytes, msgtype: str) -> Any:
        store = self._typestore()
        if msgtype not in store.types and msgtype in self._schema_text:
            from rosbags.typesys import get_types_from_msg

            store.register(get_types_from_msg(self._schema_text[msgtype], msgtype))
        return store.deserialize_cdr(data, msgtype)

    def messages(self, topics: set[str]) -> Iterator[tuple[str, int, bytes]]:
        from mcap.reader import make_reader

        wanted = [t for t in topics if t in self.topics]
        if not wanted:
            return
        for path in self.files:
            with path.open("rb") as fh:
                for _, channel, message in make_reader(fh).iter_messages(topics=wanted):
                    yield channel.topic, message.log_time, bytes(message.data)


# ---------------------------------------------------------------------------------------
# the generic path


class RosbagsSource:
    """Any bag rosbags reads (``AnyReader``), raw bytes batched."""

    def __init__(self, path: Path, bag: BagFiles) -> None:
        from rosbags.highlevel import AnyReader, AnyReaderError
        from rosbags.rosbag2.errors import ReaderError

        from apf_multi.bag.messages import typestore

        self.path = path
        self.files = bag.files
        try:
            self.reader: Any = AnyReader([path], default_typestore=typestore())
            self.reader.open()
        except (AnyReaderError, ReaderError, OSError, KeyError, ValueError, TypeError,
                AttributeError) as exc:
            hint = ""
            if any(p.suffix == ".mcap" and not mcap_complete(p) for p in bag.files):
                hint = ("; an MCAP file has no footer (recording killed?): try "
                        "`apf-multi bag repair`")
            raise BagError(f"{path}: cannot be read as a bag ({reason(exc)}){hint}") from None
        self.topics = {name: TopicInfo(info.msgtype or "", int(info.msgcount))
                       for name, info in self.reader.topics.items()}
        self.custom = dict(bag.custom_data)
        for p in bag.files:
            if p.suffix == ".mcap":
                self.custom.update(_custom_from_records(mcap_metadata(p, mcap_summary(p))))

    def close(self) -> None:
        if self.reader is not None:
            self.reader.close()
            self.reader = None

    def __enter__(self) -> RosbagsSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def deserialize(self, data: bytes, msgtype: str) -> Any:
        return self.reader.deserialize(data, msgtype)

    def messages(self, topics: set[str]) -> Iterator[tuple[str, int, bytes]]:
        conns = [c for c in self.reader.connections if c.topic in topics]
        if not conns:
            return
        for conn, t_ns, data in self.reader.messages(connections=conns):
            yield conn.topic, t_ns, data

    def batches(self, topics: set[str], progress: Progress | None = None) -> Iterator[Batch]:
        names = tuple(sorted(t for t in topics if t in self.topics))
        if not names:
            return
        index = {t: i for i, t in enumerate(names)}
        conns = [c for c in self.reader.connections if c.topic in index]
        pending: dict[str, tuple[list[bytes], list[int], list[int]]] = {}
        for conn, t_ns, data in self.reader.messages(connections=conns):
            msgtype = self.topics[conn.topic].msgtype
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


def _join(msgtype: str, names: tuple[str, ...], datas: list[bytes], times: list[int],
          which: list[int]) -> Batch:
    lengths = np.fromiter((len(d) for d in datas), dtype=np.int64, count=len(datas))
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    buf = np.frombuffer(b"".join(datas), dtype=np.uint8)
    return Batch(msgtype, names, np.array(which, np.int64), buf, starts, lengths,
                 np.array(times, dtype=np.int64))
