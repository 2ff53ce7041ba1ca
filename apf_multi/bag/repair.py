"""``apf-multi bag repair BAG``: make a bag cut short (SIGKILL, power loss) readable again.

A killed writer leaves an MCAP without its summary and footer, which neither ``rosbags``
nor ``mcap``'s seeking reader opens. Its finished chunks are intact, though: this module
reads the file front to back with ``mcap``'s non-seeking :class:`~mcap.stream_reader.
StreamReader`, keeps every chunk whose CRC checks out (the one being written when the
process died is dropped), and writes a new, complete ``.mcap`` plus a ``metadata.yaml``
with the true counts. The original files are kept OUTSIDE the bag folder, in a sibling
folder ``<bag>.broken/`` (``ros2 bag info`` counts everything inside a bag folder), and the
repaired bag's ``custom_data`` says it was cut short (``apf_multi.repaired``: why, and the
time of its last message), which ``apf-multi analyze`` reports. Schemas, channel metadata
(``offered_qos_profiles``, ``topic_type_hash``), message times and sequence numbers are kept;
``custom_data`` comes from the old metadata.yaml or, failing that, from the ``apf_multi``
MCAP metadata record, which the writer puts right after the header.
"""

from __future__ import annotations

import os
import shutil
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import yaml
from mcap.exceptions import McapError
from mcap.records import Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from apf_multi.bag.writer import (
    METADATA_FILE,
    BagWriter,
    message_definition,
    write_metadata_file,
)
from apf_multi.errors import BagError
from apf_multi.wire.names import MCAP_MAGIC as _MAGIC
from apf_multi.wire.names import MCAP_METADATA_NAME, REPAIRED_KEY

BROKEN_SUFFIX = ".broken"


@dataclass
class RepairReport:
    """What :func:`repair_bag` found and did."""

    bag: Path
    mcap: Path
    repaired: bool  # False: the bag was complete and consistent, nothing was touched
    broken: Path | None = None  # the folder (outside the bag) where the originals were kept
    messages: int = 0
    topics: dict[str, int] = field(default_factory=dict)
    chunks: int = 0
    bad_chunks: int = 0
    start_ns: int | None = None
    end_ns: int | None = None
    stop_reason: str = ""
    bytes_read: int = 0
    file_size: int = 0

    def describe(self) -> str:
        span = ("" if self.start_ns is None or self.end_ns is None
                else f", {(self.end_ns - self.start_ns) / 1e9:.2f} s")
        if not self.repaired:
            return f"{self.bag}: complete, nothing to repair ({self.messages} messages)"
        kept = f"; original kept as {self.broken}" if self.broken else ""
        return (f"{self.bag}: recovered {self.messages} messages on {len(self.topics)} topics "
                f"from {self.chunks} chunks{span} ({self.stop_reason}){kept}")


@dataclass
class ScanState:
    """Everything read so far from a (possibly truncated) MCAP."""

    profile: str = ""
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    chunks: int = 0
    bad_chunks: int = 0
    stop_reason: str = ""
    bytes_read: int = 0
    complete: bool = False


class _CountingFile:
    """A read-only file wrapper that tracks the position (StreamReader does not expose it)."""

    def __init__(self, fh: BinaryIO) -> None:
        self._fh = fh
        self.pos = 0

    def read(self, n: int = -1) -> bytes:
        data: bytes = self._fh.read(n)
        self.pos += len(data)
        return data


def iter_recoverable(path: Path, state: ScanState) -> Iterator[tuple[Channel, Message]]:
    """Yield ``(channel, message)`` of every complete, CRC-valid chunk of ``path``, in file
    order; ``state`` collects schemas, channels, metadata and why reading stopped."""
    size = path.stat().st_size
    with path.open("rb") as fh:
        if fh.read(len(_MAGIC)) != _MAGIC:
            raise BagError(f"{path}: not an MCAP file (bad magic)")
        fh.seek(0)
        counting = _CountingFile(fh)
        state.bytes_read = len(_MAGIC)
        reader = StreamReader(counting,  # type: ignore[arg-type]  # a duck-typed read()
                              emit_chunks=True, validate_crcs=False,
                              record_size_limit=max(size, 1024))
        records = reader.records
        while True:
            try:
                record = next(records)
            except StopIteration:
                state.stop_reason = "complete file"
                state.complete = True
                break
            except (McapError, struct.error, ValueError, UnicodeDecodeError) as exc:
                cut = counting.pos - state.bytes_read
                state.stop_reason = (f"file cut {cut} bytes into a record" if cut
                                     else "file ends without its summary") + (
                    "" if isinstance(exc, McapError) else f" ({type(exc).__name__})")
                break
            state.bytes_read = counting.pos
            if isinstance(record, Chunk):
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except Exception as exc:  # CRC, decompression, or truncated chunk data
                    state.bad_chunks += 1
                    state.stop_reason = f"last chunk incomplete ({type(exc).__name__})"
                    break
                state.chunks += 1
                for item in inner:
                    yield from _take(item, state)
            elif isinstance(record, Footer):
                state.complete = True
                state.stop_reason = "complete file"
                break
            else:
                yield from _take(record, state)
        if not state.stop_reason:
            state.stop_reason = "end of file"


def _take(record: Any, state: ScanState) -> Iterator[tuple[Channel, Message]]:
    if isinstance(record, Message):
        channel = state.channels.get(record.channel_id)
        if channel is None:
            raise BagError(f"message on unknown channel {record.channel_id}: not a valid MCAP")
        yield channel, record
    elif isinstance(record, Schema):
        state.schemas.setdefault(record.id, record)
    elif isinstance(record, Channel):
        state.channels.setdefault(record.id, record)
    elif isinstance(record, Metadata):
        state.metadata.setdefault(record.name, dict(record.metadata))
    elif type(record).__name__ == "Header":
        state.profile = record.profile


def _find_mcap(path: Path) -> tuple[Path, Path]:
    """``(bag folder, .mcap file)`` for a bag folder or an .mcap file inside one."""
    if not path.exists():
        raise BagError(f"{path}: does not exist")
    if path.is_file():
        if path.suffix != ".mcap":
            raise BagError(f"{path}: not a bag folder or .mcap file")
        return path.parent, path
    meta = _read_metadata(path)
    if meta is not None:
        files = meta.get("relative_file_paths") or []
        mcaps = [path / f for f in files if str(f).endswith(".mcap")]
        if len(mcaps) == 1 and mcaps[0].is_file():
            return path, mcaps[0]
    mcaps = sorted(path.glob("*.mcap"))
    if not mcaps:
        raise BagError(f"{path}: no .mcap file in this folder")
    if len(mcaps) > 1:
        raise BagError(f"{path}: several .mcap files ({', '.join(m.name for m in mcaps)}); "
                       "give the one to repair")
    return path, mcaps[0]


def _read_metadata(folder: Path) -> dict[str, Any] | None:
    try:
        text = (folder / METADATA_FILE).read_text(encoding="utf-8")
        data = yaml.safe_load(text)
        info = data["rosbag2_bagfile_information"]
        return info if isinstance(info, dict) else None
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return None


def _summary_counts(mcap: Path) -> dict[str, int] | None:
    """Per-topic counts from a complete MCAP's summary, or None if it has none."""
    from mcap.reader import SeekingReader

    with mcap.open("rb") as fh:
        fh.seek(0, os.SEEK_END)
        if fh.tell() < 2 * len(_MAGIC):
            return None
        fh.seek(-len(_MAGIC), os.SEEK_END)
        if fh.read(len(_MAGIC)) != _MAGIC:
            return None
        fh.seek(0)
        try:
            summary = SeekingReader(fh).get_summary()
        except (McapError, struct.error, ValueError):
            return None
        if summary is None or summary.statistics is None:
            return None
        counts: dict[str, int] = {}
        for cid, n in summary.statistics.channel_message_counts.items():
            topic = summary.channels[cid].topic
            counts[topic] = counts.get(topic, 0) + n
        return counts


def _metadata_counts(meta: dict[str, Any] | None) -> dict[str, int] | None:
    if meta is None:
        return None
    try:
        return {t["topic_metadata"]["name"]: int(t["message_count"])
                for t in meta.get("topics_with_message_count") or []}
    except (KeyError, TypeError, ValueError):
        return None


def _qos_list(text: str) -> list[dict[str, Any]]:
    try:
        value = yaml.safe_load(text) if text else []
    except yaml.YAMLError:
        return []
    return value if isinstance(value, list) else []


def _type_hash(channel: Channel, msgtype: str) -> str:
    if channel.metadata.get("topic_type_hash"):
        return channel.metadata["topic_type_hash"]
    try:
        return message_definition(msgtype)[1]
    except BagError:
        return ""


_REPAIRED = "recording cut short (its MCAP had no summary); repaired by apf-multi bag repair"


def repair_bag(path: str | os.PathLike[str]) -> RepairReport:
    """Repair the bag at ``path`` (folder, or its .mcap) in place; see the module doc."""
    folder, mcap = _find_mcap(Path(path))
    meta = _read_metadata(folder)
    report = RepairReport(bag=folder, mcap=mcap, repaired=False,
                          file_size=mcap.stat().st_size)
    complete_counts = _summary_counts(mcap)
    if complete_counts is not None:
        report.topics = complete_counts
        report.messages = sum(complete_counts.values())
        if _metadata_counts(meta) == complete_counts:
            report.stop_reason = "complete file"
            return report
    broken = folder.parent / (folder.name + BROKEN_SUFFIX)
    if broken.exists():
        raise BagError(f"{broken}: exists (left by an earlier repair); move it away first")

    tmp = folder.parent / f".{folder.name}.repair-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    state = ScanState()
    custom = dict((meta or {}).get("custom_data") or {})
    writer: BagWriter | None = None
    channel_map: dict[int, int] = {}
    try:
        for channel, message in iter_recoverable(mcap, state):
            if writer is None:
                # the apf_multi record is right after the header: known by the first message
                custom = custom or dict(state.metadata.get(MCAP_METADATA_NAME, {}))
                custom[REPAIRED_KEY] = _REPAIRED
                writer = BagWriter(tmp, custom_data=custom, flush_period=None,
                                   auto_flush=False, mcap_name=mcap.name,
                                   library="apf_multi bag repair")
            new_id = channel_map.get(channel.id)
            if new_id is None:
                schema = state.schemas.get(channel.schema_id)
                if schema is None:
                    raise BagError(f"{mcap}: channel {channel.topic} has no schema")
                qos_text = channel.metadata.get("offered_qos_profiles", "")
                new_id = writer.add_topic(
                    channel.topic, schema.name, _qos_list(qos_text),
                    msgdef=schema.data.decode("utf-8"), type_hash=_type_hash(channel, schema.name),
                    qos_metadata=qos_text)
                channel_map[channel.id] = new_id
            writer.write(new_id, message.log_time, message.data, message.publish_time)
        if writer is None:  # not a single message survived: still a valid, empty bag
            custom = custom or dict(state.metadata.get(MCAP_METADATA_NAME, {}))
            custom[REPAIRED_KEY] = _REPAIRED
            writer = BagWriter(tmp, custom_data=custom, flush_period=None, auto_flush=False,
                               mcap_name=mcap.name, library="apf_multi bag repair")
        info = writer.close()["rosbag2_bagfile_information"]
    except BaseException:
        if writer is not None and not writer.closed:
            writer.close()
        shutil.rmtree(tmp, ignore_errors=True)
        raise

    broken.mkdir()
    os.replace(mcap, broken / mcap.name)
    if (folder / METADATA_FILE).exists():
        os.replace(folder / METADATA_FILE, broken / METADATA_FILE)
    os.replace(tmp / mcap.name, mcap)
    write_metadata_file(folder, {"rosbag2_bagfile_information": info})
    shutil.rmtree(tmp, ignore_errors=True)

    report.repaired = True
    report.broken = broken
    report.topics = {t["topic_metadata"]["name"]: t["message_count"]
                     for t in info["topics_with_message_count"]}
    report.messages = info["message_count"]
    report.chunks = state.chunks
    report.bad_chunks = state.bad_chunks
    report.stop_reason = state.stop_reason
    report.bytes_read = state.bytes_read
    if report.messages:
        report.start_ns = info["starting_time"]["nanoseconds_since_epoch"]
        report.end_ns = report.start_ns + info["duration"]["nanoseconds"]
    return report


def scan_bag(path: str | os.PathLike[str]) -> tuple[dict[str, int], ScanState]:
    """Count the recoverable messages per topic without writing anything (also works on a
    bag that is still being recorded: everything up to the last finished chunk)."""
    _, mcap = _find_mcap(Path(path))
    state = ScanState()
    counts: dict[str, int] = {}
    for channel, _ in iter_recoverable(mcap, state):
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts, state


__all__ = ["RepairReport", "ScanState", "iter_recoverable", "repair_bag", "scan_bag"]
