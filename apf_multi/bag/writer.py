"""A rosbag2 bag writer (MCAP storage, ros2 profile) whose chunks are bounded in time.

Why not ``rosbags``' writer: it holds a fixed 1 MiB chunk with no public setting (about 29 s
of one 50 Hz odometry topic), so a SIGKILL loses that much. This writer builds on the ``mcap``
library's :class:`mcap.writer.Writer` and closes the open chunk at least every
``flush_period`` seconds (wall clock), from :meth:`BagWriter.write` and from a small
background thread, so a killed recorder loses at most the last ``flush_period`` (+25 %) of
data; ``apf-multi bag repair`` recovers every finished chunk (:mod:`apf_multi.bag.repair`).

What a bag is (as ``ros2 bag record -s mcap`` on Jazzy writes it):

* a folder ``NAME/`` holding ``metadata.yaml`` (``rosbag2_bagfile_information`` version 9)
  and one ``NAME_0.mcap``;
* MCAP header profile ``ros2``; one schema per type, named ``pkg/msg/Type``, encoding
  ``ros2msg`` (the type's ``.msg`` text with its dependencies after lines of 80 ``=`` and
  ``MSG: pkg/msg/Type``); one channel per topic, message encoding ``cdr``, channel metadata
  ``offered_qos_profiles`` (the YAML list rosbag2 writes) and ``topic_type_hash`` (RIHS01);
* a metadata record ``rosbag2`` (``serialized_metadata``, ``ROS_DISTRO``) written at close.

This package adds ``custom_data`` (``apf_multi.scenario``: the scenario YAML text,
``apf_multi.supervisor``: ``"true"``/``"false"``) to metadata.yaml and, with the same keys,
an MCAP metadata record named ``apf_multi`` written right after the header, so even a killed
bag says what produced it. ``metadata.yaml`` is written at open (and again when the topic set
changed, at most once per flush) and rewritten with the true counts at close.

Channels are registered by :meth:`BagWriter.add_topic`; a topic appears in ``metadata.yaml``
from then on, with its message count (possibly 0).
"""

from __future__ import annotations

import os
import re
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from functools import cache
from pathlib import Path
from typing import Any, BinaryIO

import yaml
from mcap.writer import CompressionType, Writer

from apf_multi.errors import BagError
from apf_multi.wire.names import (
    MCAP_METADATA_NAME,
    SCENARIO_KEY,
    SCENARIO_NAME_KEY,
    SUPERVISOR_KEY,
)

__all__ = ["MCAP_METADATA_NAME", "SCENARIO_KEY", "SCENARIO_NAME_KEY", "SUPERVISOR_KEY",
           "BagWriter", "bag_information", "message_definition", "resolve_bag_path",
           "run_custom_data", "write_metadata_file"]

METADATA_VERSION = 9
ROS_DISTRO = "jazzy"
STORAGE_ID = "mcap"
METADATA_FILE = "metadata.yaml"

# rmw's RMW_DURATION_INFINITE as rosbag2 writes it ({sec, nsec} of 2**63 - 1 ns).
INFINITE = {"sec": 9223372036, "nsec": 854775807}

try:  # the C emitter is ~10x faster; fall back to pure Python
    _BaseDumper: type = yaml.CSafeDumper
except AttributeError:  # pragma: no cover - depends on how PyYAML was built
    _BaseDumper = yaml.SafeDumper


class _Dumper(_BaseDumper):  # type: ignore[misc]
    """Safe YAML dumper that prints multi-line strings (the scenario text) as ``|`` blocks
    and never writes anchors / aliases (rosbag2 writes every QoS profile out in full)."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def _str_representer(dumper: yaml.SafeDumper, value: str) -> yaml.Node:
    style = "|" if "\n" in value else None
    return dumper.represent_scalar("tag:yaml.org,2002:str", value, style=style)


_Dumper.add_representer(str, _str_representer)


def dump_yaml(data: Any) -> str:
    """YAML text in the key order given (rosbag2's order), block style."""
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=False,
                     allow_unicode=True, width=1 << 16)


# ---------------------------------------------------------------------------------------
# QoS profiles, as rosbag2 (metadata version 9) writes them


def qos_profile(*, reliability: str = "reliable", durability: str = "volatile", depth: int = 10,
                history: str = "keep_last", deadline: Mapping[str, int] = INFINITE,
                lifespan: Mapping[str, int] = INFINITE, liveliness: str = "automatic",
                liveliness_lease_duration: Mapping[str, int] = INFINITE,
                avoid_ros_namespace_conventions: bool = False) -> dict[str, Any]:
    """One offered QoS profile in rosbag2's v9 form (policies as lower-case names)."""
    return {
        "history": history,
        "depth": int(depth),
        "reliability": reliability,
        "durability": durability,
        "deadline": dict(deadline),
        "lifespan": dict(lifespan),
        "liveliness": liveliness,
        "liveliness_lease_duration": dict(liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(avoid_ros_namespace_conventions),
    }


DEFAULT_QOS = qos_profile()  # what this package's publishers offer (rclpy depth 10)
LATCHED_QOS = qos_profile(durability="transient_local", depth=1)  # /obstacles


def qos_yaml(profiles: Sequence[Mapping[str, Any]]) -> str:
    """The ``offered_qos_profiles`` channel metadata: a YAML list ('' when empty)."""
    return dump_yaml([dict(p) for p in profiles]).strip() if profiles else ""


# ---------------------------------------------------------------------------------------
# message definitions


_MSG_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = frozenset({"bool", "byte", "char", "float32", "float64", "int8", "uint8",
                         "int16", "uint16", "int32", "uint32", "int64", "uint64", "string",
                         "wstring"})


def _share_msg_file(msgtype: str) -> Path | None:
    """``<prefix>/share/pkg/msg/Type.msg`` from AMENT_PREFIX_PATH (``pkg/Type`` too)."""
    parts = msgtype.split("/")
    pkg, name = parts[0], parts[-1]
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        candidate = Path(prefix) / "share" / pkg / "msg" / f"{name}.msg"
        if prefix and candidate.is_file():
            return candidate
    return None


def _msg_dependencies(text: str, package: str) -> list[str]:
    """Field types of a .msg text, as rosbag2 finds them (sorted, package-qualified)."""
    deps = set()
    for match in _MSG_FIELD_TYPE.finditer(text):
        name = match.group(1)
        if name in _PRIMITIVES:
            continue
        deps.add(name if "/" in name else f"{package}/{name}")
    return sorted(deps)


def share_definition(msgtype: str) -> str | None:
    """The ``ros2msg`` text rosbag2 writes: the type's .msg file as is (comments included),
    then each dependency (depth first, sorted, each once) after a line of 80 ``=`` and
    ``MSG: pkg/Type``; None if a .msg file is not on AMENT_PREFIX_PATH."""
    seen: set[str] = set()

    def text_of(name: str) -> str | None:
        path = _share_msg_file(name)
        if path is None:
            return None
        text = path.read_text(encoding="utf-8")
        out = text
        for dep in _msg_dependencies(text, name.split("/")[0]):
            if dep in seen:
                continue
            seen.add(dep)
            sub = text_of(dep)
            if sub is None:
                return None
            out += "\n" + "=" * 80 + "\nMSG: " + dep + "\n" + sub
        return out

    return text_of(msgtype)


def _register_from_share(store: Any, msgtype: str, seen: set[str]) -> None:
    from rosbags.typesys import get_types_from_msg

    if msgtype in store.types or msgtype in seen:
        return
    seen.add(msgtype)
    path = _share_msg_file(msgtype)
    if path is None:
        raise BagError(f"unknown message type {msgtype!r}: not in rosbags' Jazzy typestore and "
                       "no share/<pkg>/msg/<Type>.msg on AMENT_PREFIX_PATH")
    types = get_types_from_msg(path.read_text(encoding="utf-8"), msgtype)
    # dependencies first, so the store can resolve every field type
    for _, fields in types.values():
        for _, desc in fields:
            for name in re.findall(r"[A-Za-z0-9_]+/msg/[A-Za-z0-9_]+", repr(desc)):
                _register_from_share(store, name, seen)
    store.register(types)


@cache
def message_definition(msgtype: str) -> tuple[str, str]:
    """``(ros2msg text with dependencies, RIHS01 type hash)`` of ``pkg/msg/Type``: the text
    as rosbag2 writes it from the installed .msg files (:func:`share_definition`), or, where
    they are not installed, rosbags' text of the same definitions (without comments)."""
    from apf_multi.bag.messages import typestore

    if msgtype.count("/") != 2:
        raise BagError(f"message type {msgtype!r} is not of the form pkg/msg/Type")
    store = typestore()
    if msgtype not in store.types:
        _register_from_share(store, msgtype, set())
    text = share_definition(msgtype)
    if text is None:
        text, _ = store.generate_msgdef(msgtype, ros_version=2)
    return text, store.hash_rihs01(msgtype)


# ---------------------------------------------------------------------------------------
# where a bag goes


def bag_name(scenario_name: str, when: datetime | None = None) -> str:
    """``<scenario>_<YYYYmmdd-HHMMSS>`` (the scenario name made filesystem-safe)."""
    when = when or datetime.now()
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", scenario_name).strip("._") or "run"
    return f"{safe}_{when:%Y%m%d-%H%M%S}"


def is_bag_folder(path: Path) -> bool:
    return (path / METADATA_FILE).is_file() or any(path.glob("*.mcap"))


def resolve_bag_path(bag_dir: str | os.PathLike[str], scenario_name: str,
                     when: datetime | None = None) -> Path:
    """Where a new bag goes, given ``--bag DIR`` / the recorder's ``bag_dir``.

    * an existing folder that is not a bag (``bags/``), or a path written with a trailing
      ``/``: the parent; the bag is ``DIR/<scenario>_<YYYYmmdd-HHMMSS>`` (``_2``, ``_3``, ...
      appended if that exists already, so sweeps never collide);
    * a path that does not exist: the bag folder itself;
    * an existing bag folder or a file: :class:`BagError` (never overwritten).
    """
    raw = os.fspath(bag_dir)
    path = Path(raw).expanduser()
    if path.is_file():
        raise BagError(f"{path}: is a file, not a folder for bags")
    as_parent = raw.endswith(("/", os.sep)) or path.is_dir()
    if not as_parent:
        return path
    if path.is_dir() and is_bag_folder(path):
        raise BagError(f"{path}: is already a bag; refusing to write into it "
                       "(give a new folder, or a parent folder for bags)")
    path.mkdir(parents=True, exist_ok=True)
    base = bag_name(scenario_name, when)
    candidate, n = path / base, 1
    while candidate.exists():
        n += 1
        candidate = path / f"{base}_{n}"
    return candidate


def run_custom_data(scenario_text: str, supervisor: bool,
                    scenario_name: str | None = None) -> dict[str, str]:
    """The ``custom_data`` (and ``apf_multi`` MCAP metadata) of a run. The name is kept
    because a scenario file without ``name:`` is named after the file, which a bag lacks."""
    data = {SCENARIO_KEY: scenario_text, SUPERVISOR_KEY: "true" if supervisor else "false"}
    if scenario_name:
        data[SCENARIO_NAME_KEY] = scenario_name
    return data


# ---------------------------------------------------------------------------------------
# the writer


@dataclass
class TopicRecord:
    """One channel of the bag."""

    topic: str
    msgtype: str
    offered_qos: list[dict[str, Any]]
    type_hash: str
    channel_id: int
    count: int = 0


@dataclass
class _Times:
    start: int | None = None
    end: int | None = None


@dataclass
class BagWriter:
    """Write one rosbag2 MCAP bag. Use as a context manager, or call :meth:`close`.

    ``path`` must not exist (:class:`BagError` otherwise); it is created with its parents.
    ``flush_period`` (s, wall clock; ``None``: chunks bounded by size only) bounds the age of
    the open chunk; ``chunk_size`` (bytes, uncompressed) bounds its size. ``auto_flush``
    runs a daemon thread that closes an aged chunk even when no message arrives. All public
    methods are thread-safe.
    """

    path: str | os.PathLike[str]
    custom_data: Mapping[str, str] | None = None
    flush_period: float | None = 0.5
    chunk_size: int = 1 << 20
    compression: str = "zstd"
    mcap_name: str | None = None
    auto_flush: bool = True
    library: str = "apf_multi"
    clock: Callable[[], float] = time.monotonic  # for the flush period (tests inject one)
    topics: dict[str, TopicRecord] = field(init=False, default_factory=dict)

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        if self.path.exists() or self.path.is_symlink():
            raise BagError(f"{self.path}: exists already; a bag is never written into an "
                           "existing folder")
        if self.flush_period is not None and not self.flush_period > 0:
            raise BagError(f"flush_period must be positive or None, got {self.flush_period}")
        try:
            compression = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                           "none": CompressionType.NONE, "": CompressionType.NONE}[
                self.compression]
        except KeyError:
            raise BagError(f"compression must be zstd, lz4 or none, got {self.compression!r}"
                           ) from None
        custom = dict(self.custom_data or {})
        for key, value in custom.items():
            if not isinstance(key, str) or not isinstance(value, str):
                raise BagError(f"custom_data must map str to str, got {key!r}: {value!r}")
        self.custom_data = custom
        self.path.mkdir(parents=True)
        self.mcap_path = self.path / (self.mcap_name or f"{self.path.name}_0.mcap")
        self._lock = threading.RLock()
        self._file: BinaryIO | None = self.mcap_path.open("xb")
        self._writer = Writer(self._file, chunk_size=self.chunk_size, compression=compression)
        self._writer.start(profile="ros2", library=self._library_id())
        if custom:
            self._writer.add_metadata(MCAP_METADATA_NAME, custom)
        self._writer.flush()
        self._schemas: dict[str, int] = {}
        self._by_id: dict[int, TopicRecord] = {}
        self._times = _Times()
        self._chunk_opened: float | None = None  # monotonic time of the open chunk's 1st msg
        self._metadata_dirty = False
        self.closed = False
        self.metadata: dict[str, Any] = {}
        self._write_metadata_file()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if self.auto_flush and self.flush_period is not None:
            self._thread = threading.Thread(target=self._flush_loop, name="bag-flush",
                                            daemon=True)
            self._thread.start()

    def _library_id(self) -> str:
        from mcap.writer import LIBRARY_IDENTIFIER

        return f"{self.library}; {LIBRARY_IDENTIFIER}"

    # -- topics and messages ------------------------------------------------------------

    def add_topic(self, topic: str, msgtype: str,
                  offered_qos: Sequence[Mapping[str, Any]] | None = None, *,
                  msgdef: str | None = None, type_hash: str | None = None,
                  qos_metadata: str | None = None) -> int:
        """Register ``topic`` of ``pkg/msg/Type``; returns the channel id for :meth:`write`.

        Registering the same topic with the same type again returns the same id; with
        another type it is a :class:`BagError` (one type per topic, as rosbag2 records it).
        ``msgdef``/``type_hash`` default to rosbags' Jazzy typestore (or the share/ .msg
        files); ``qos_metadata`` overrides the YAML written from ``offered_qos``.
        """
        with self._lock:
            self._check_open()
            known = self.topics.get(topic)
            if known is not None:
                if known.msgtype != msgtype:
                    raise BagError(f"topic {topic} is recorded as {known.msgtype}, "
                                   f"cannot add it again as {msgtype}")
                return known.channel_id
            if msgdef is None or type_hash is None:
                text, rihs = message_definition(msgtype)
                msgdef = text if msgdef is None else msgdef
                type_hash = rihs if type_hash is None else type_hash
            profiles = [dict(DEFAULT_QOS)] if offered_qos is None else [
                dict(p) for p in offered_qos]
            schema_id = self._schemas.get(msgtype)
            if schema_id is None:
                schema_id = self._writer.register_schema(msgtype, "ros2msg", msgdef.encode())
                self._schemas[msgtype] = schema_id
            metadata = {"offered_qos_profiles": qos_metadata if qos_metadata is not None
                        else qos_yaml(profiles), "topic_type_hash": type_hash}
            channel_id = self._writer.register_channel(topic, "cdr", schema_id, metadata)
            record = TopicRecord(topic, msgtype, profiles, type_hash, channel_id)
            self.topics[topic] = record
            self._by_id[channel_id] = record
            self._metadata_dirty = True
            return channel_id

    def write(self, channel_id: int, log_time: int, data: bytes | bytearray | memoryview,
              publish_time: int | None = None) -> None:
        """Append one serialized (CDR) message; times in ns (``publish_time`` = ``log_time``
        unless given)."""
        with self._lock:
            self._check_open()
            record = self._by_id.get(channel_id)
            if record is None:
                raise BagError(f"unknown channel id {channel_id}; call add_topic first")
            if self.flush_period is not None:
                now = self.clock()
                if self._chunk_opened is None:
                    self._chunk_opened = now
                elif now - self._chunk_opened >= self.flush_period:
                    self._flush_locked()  # the open chunk is old: this message starts anew
                    self._chunk_opened = now
            self._writer.add_message(channel_id, log_time,
                                     data if isinstance(data, bytes) else bytes(data),
                                     log_time if publish_time is None else publish_time,
                                     record.count)
            record.count += 1
            times = self._times
            if times.start is None or log_time < times.start:
                times.start = log_time
            if times.end is None or log_time > times.end:
                times.end = log_time

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        with self._lock:
            return {t.topic: t.count for t in self.topics.values()}

    # -- chunks ---------------------------------------------------------------------------

    def flush(self) -> None:
        """Close the open chunk (if it holds messages) and hand it to the OS."""
        with self._lock:
            if not self.closed:
                self._flush_locked()

    def maybe_flush(self) -> bool:
        """Flush if the open chunk is older than ``flush_period``; True if it did."""
        with self._lock:
            if (self.closed or self.flush_period is None or self._chunk_opened is None
                    or self.clock() - self._chunk_opened < self.flush_period):
                return False
            self._flush_locked()
            return True

    def _flush_locked(self) -> None:
        self._writer.flush()  # finishes the chunk, writes its message indexes, flushes
        self._chunk_opened = None
        if self._metadata_dirty:
            self._write_metadata_file()

    def _flush_loop(self) -> None:
        assert self.flush_period is not None
        period = self.flush_period / 4
        while not self._stop.wait(period):
            try:
                self.maybe_flush()
            except Exception:  # a failing disk surfaces again in write()/close()
                return

    # -- closing ----------------------------------------------------------------------------

    def close(self) -> dict[str, Any]:
        """Finish the MCAP (summary, indexes, ``rosbag2`` metadata record) and rewrite
        metadata.yaml with the true counts. Idempotent; returns the bag information."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5)
        with self._lock:
            if self.closed:
                return self.metadata
            info = self._bag_info()
            self._writer.add_metadata("rosbag2", {
                "serialized_metadata": dump_yaml(info).strip(), "ROS_DISTRO": ROS_DISTRO})
            self._writer.finish()
            assert self._file is not None
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            self._file = None
            self.closed = True
            self._write_metadata_file(info)
            return self.metadata

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _check_open(self) -> None:
        if self.closed:
            raise BagError(f"{self.path}: bag is closed")

    # -- metadata.yaml ------------------------------------------------------------------

    def _bag_info(self) -> dict[str, Any]:
        start = self._times.start or 0
        duration = 0 if self._times.end is None else self._times.end - start
        return bag_information(
            relative_file=self.mcap_path.name, start_ns=start, duration_ns=duration,
            topics=[(t.topic, t.msgtype, t.offered_qos, t.type_hash, t.count)
                    for t in self.topics.values()],
            custom_data=self.custom_data)

    def _write_metadata_file(self, info: dict[str, Any] | None = None) -> None:
        info = self._bag_info() if info is None else info
        self.metadata = {"rosbag2_bagfile_information": info}
        write_metadata_file(Path(self.path), self.metadata)
        self._metadata_dirty = False


def bag_information(*, relative_file: str, start_ns: int, duration_ns: int,
                    topics: Sequence[tuple[str, str, Sequence[Mapping[str, Any]], str, int]],
                    custom_data: Mapping[str, str] | None) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` (version 9) in the key order rosbag2 writes."""
    total = sum(t[4] for t in topics)
    return {
        "version": METADATA_VERSION,
        "storage_identifier": STORAGE_ID,
        "duration": {"nanoseconds": int(duration_ns)},
        "starting_time": {"nanoseconds_since_epoch": int(start_ns)},
        "message_count": int(total),
        "topics_with_message_count": [
            {"topic_metadata": {"name": name, "type": msgtype, "serialization_format": "cdr",
                                "offered_qos_profiles": [dict(p) for p in qos],
                                "type_description_hash": rihs},
             "message_count": int(count)}
            for name, msgtype, qos, rihs, count in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [relative_file],
        "files": [{"path": relative_file,
                   "starting_time": {"nanoseconds_since_epoch": int(start_ns)},
                   "duration": {"nanoseconds": int(duration_ns)},
                   "message_count": int(total)}],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ROS_DISTRO,
    }


def write_metadata_file(folder: Path, metadata: Mapping[str, Any]) -> None:
    """Atomically (write + rename) replace ``folder/metadata.yaml``."""
    tmp = folder / f".{METADATA_FILE}.tmp"
    tmp.write_text(dump_yaml(dict(metadata)), encoding="utf-8")
    tmp.replace(folder / METADATA_FILE)
