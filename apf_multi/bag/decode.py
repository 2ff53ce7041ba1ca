"""Raw batches (:mod:`apf_multi.bag.sources`) -> per-topic arrays, with the wire layer's
numpy decoders (:mod:`apf_multi.wire`). A message those decoders refuse (not plain CDR,
malformed) is deserialized with rosbags from the bag's own definition, or named in a
:class:`~apf_multi.errors.BagError`."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from apf_multi.bag.sources import Batch, Progress, Source, reason
from apf_multi.errors import BagError
from apf_multi.wire import odometry, twist
from apf_multi.wire.cdr import F64, I64, CdrError, byte_order
from apf_multi.wire.names import ODOMETRY, TWIST, TWIST_STAMPED

DECODABLE = (ODOMETRY, TWIST, TWIST_STAMPED)


@dataclass
class TopicArrays:
    """Decoded messages of one topic in recording order."""

    msgtype: str
    log_time: I64
    stamp_ns: I64
    linear: F64
    angular: F64
    position: F64 | None = None
    orientation: F64 | None = None

    def __len__(self) -> int:
        return len(self.log_time)


Columns = dict[str, np.ndarray]


def _decode(batch: Batch) -> tuple[Columns, np.ndarray]:
    """Columns ``stamp_ns``, ``twist`` (n, 6) and for Odometry ``pose`` (n, 7), as the wire
    decoders lay them out (one block each: merging batches copies whole rows)."""
    if batch.msgtype == ODOMETRY:
        o = odometry.decode_batch(batch.buf, batch.starts, batch.lengths)
        return {"stamp_ns": o.stamp_ns, "pose": o.pose, "twist": o.twist}, o.ok
    t = twist.decode_batch(batch.buf, batch.starts, batch.lengths,
                           batch.msgtype == TWIST_STAMPED)
    return {"stamp_ns": t.stamp_ns, "twist": t.twist}, t.ok


def _arrays(msgtype: str, cols: Columns) -> TopicArrays:
    pose, tw = cols.get("pose"), cols["twist"]
    return TopicArrays(msgtype, cols["log_time"], cols["stamp_ns"], tw[:, :3], tw[:, 3:6],
                       None if pose is None else pose[:, :3],
                       None if pose is None else pose[:, 3:7])


def _vec(v: object, names: str = "xyz") -> list[float]:
    return [float(getattr(v, k)) for k in names]


def _fallback(source: Source, batch: Batch, cols: Columns, ok: np.ndarray,
              wanted: set[str]) -> None:
    """Deserialize with rosbags the messages the wire decoders refused (in place)."""
    for i in np.flatnonzero(~ok):
        if batch.names[batch.topic[i]] not in wanted:
            continue
        s, n = int(batch.starts[i]), int(batch.lengths[i])
        raw = batch.buf[s:s + n].tobytes()
        try:
            byte_order(raw, f"a {batch.msgtype} message on {batch.names[batch.topic[i]]}")
        except CdrError as exc:  # never handed to a CDR deserializer: it would misread it
            raise BagError(f"{source.path}: {exc}") from None
        try:
            msg = source.deserialize(raw, batch.msgtype)
        except Exception as exc:  # noqa: BLE001 - rosbags raises several error types
            raise BagError(f"{source.path}: a {batch.msgtype} message on "
                           f"{batch.names[batch.topic[i]]} cannot be decoded "
                           f"({reason(exc)})") from None
        tw = msg if batch.msgtype == TWIST else msg.twist.twist if batch.msgtype == ODOMETRY \
            else msg.twist
        if batch.msgtype != TWIST:
            cols["stamp_ns"][i] = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        cols["twist"][i] = _vec(tw.linear) + _vec(tw.angular)
        if batch.msgtype == ODOMETRY:
            cols["pose"][i] = (_vec(msg.pose.pose.position)
                               + _vec(msg.pose.pose.orientation, "xyzw"))


RawMessages = dict[str, list[tuple[int, bytes]]]
_MAX_PRESIZED_ROWS = 1 << 24  # a bag's message count presizes a topic's arrays up to this


class _TopicColumns:
    """One topic's decoded columns, filled batch by batch into arrays sized by the bag's
    message count (grown if it holds more): each row is copied once, while it is still in
    the cache, instead of every batch being joined at the end."""

    def __init__(self, expected: int) -> None:
        self.expected = min(max(expected, 0), _MAX_PRESIZED_ROWS)
        self.cols: Columns = {}
        self.size = 0

    def add(self, part: Columns) -> None:
        rows = len(part["log_time"])
        room = len(self.cols["log_time"]) if self.cols else 0
        if self.size + rows > room:
            capacity = max(self.expected, 2 * room, self.size + rows)
            grown = {k: np.empty((capacity,) + v.shape[1:], v.dtype) for k, v in part.items()}
            for k, v in self.cols.items():
                grown[k][:self.size] = v[:self.size]
            self.cols = grown
        for k, v in part.items():
            self.cols[k][self.size:self.size + rows] = v
        self.size += rows

    def result(self) -> Columns:
        return {k: v[:self.size] for k, v in self.cols.items()}



def read_topics(source: Source, topics: Iterable[str], progress: Progress | None = None
                ) -> dict[str, TopicArrays]:
    """Decode every message of the given Odometry / Twist / TwistStamped topics."""
    arrays, _ = read_bag(source, topics, (), progress)
    return arrays


def read_bag(source: Source, topics: Iterable[str], raw_topics: Iterable[str],
             progress: Progress | None = None) -> tuple[dict[str, TopicArrays], RawMessages]:
    """One pass over the bag: ``topics`` (Odometry / Twist / TwistStamped) decoded into
    arrays, and the messages of ``raw_topics`` (any type; small topics such as goals,
    obstacles, status) as ``(log time, bytes)`` in recording order."""
    wanted = set(topics)
    raw_wanted = set(raw_topics) - wanted
    for topic in wanted:
        info = source.topics.get(topic)
        if info is not None and info.msgtype not in DECODABLE:
            raise BagError(f"{source.path}: topic {topic} has type {info.msgtype}, which the "
                           "analysis cannot read")
    collected: dict[str, _TopicColumns] = {}
    raw: RawMessages = {}
    decoded: dict[tuple[str, ...], NDArray[np.bool_]] = {}  # batch names -> decoded or not
    for batch in source.batches(wanted | raw_wanted, progress):
        which = batch.topic
        if batch.names not in decoded:
            decoded[batch.names] = np.array([t in wanted for t in batch.names], bool)
        if batch.msgtype not in DECODABLE or not decoded[batch.names][which].any():
            for i, s, n, t in zip(which.tolist(), batch.starts.tolist(),
                                  batch.lengths.tolist(), batch.log_time.tolist(),
                                  strict=True):
                if batch.names[i] in raw_wanted:
                    raw.setdefault(batch.names[i], []).append((t, batch.buf[s:s + n].tobytes()))
            continue
        if len(batch.names) > 1 and len(which) > 1 and np.any(which[1:] < which[:-1]):
            # decode in topic order: each topic's rows are then one slice (a view)
            order = np.argsort(which, kind="stable")
            batch = Batch(batch.msgtype, batch.names, which[order], batch.buf,
                          batch.starts[order], batch.lengths[order], batch.log_time[order])
            which = batch.topic
        bounds = np.searchsorted(which, np.arange(len(batch.names) + 1))
        extra = [i for i, t in enumerate(batch.names) if t in raw_wanted
                 and bounds[i + 1] > bounds[i]]
        for i in extra:  # a raw topic of a decodable type (e.g. a cmd_vel kept raw)
            for k in range(bounds[i], bounds[i + 1]):
                s, n = int(batch.starts[k]), int(batch.lengths[k])
                raw.setdefault(batch.names[i], []).append(
                    (int(batch.log_time[k]), batch.buf[s:s + n].tobytes()))
        cols, ok = _decode(batch)
        if not ok.all():
            _fallback(source, batch, cols, ok, wanted)
        cols["log_time"] = batch.log_time
        for i, topic in enumerate(batch.names):
            a, b = bounds[i], bounds[i + 1]
            if b > a and topic in wanted:
                if topic not in collected:
                    collected[topic] = _TopicColumns(source.topics[topic].count)
                collected[topic].add({k: v[a:b] for k, v in cols.items()})
    out: dict[str, TopicArrays] = {}
    for topic, columns in collected.items():
        merged = columns.result()
        log_time = merged["log_time"]
        if len(log_time) > 1 and np.any(log_time[1:] < log_time[:-1]):
            order = np.argsort(log_time, kind="stable")
            merged = {k: v[order] for k, v in merged.items()}
        out[topic] = _arrays(source.topics[topic].msgtype, merged)
    for messages in raw.values():
        messages.sort(key=lambda m: m[0])
    return out, raw
