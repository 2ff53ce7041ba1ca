"""Raw batches (:mod:`apf_multi.bag.sources`) -> per-topic arrays, with the wire layer's
numpy decoders (:mod:`apf_multi.wire`). A message those decoders refuse (not plain CDR,
malformed) is deserialized with rosbags from the bag's own definition, or named in a
:class:`~apf_multi.errors.BagError`."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, fields

import numpy as np

from apf_multi.bag.sources import Batch, Progress, Source, reason
from apf_multi.errors import BagError
from apf_multi.wire import odometry, twist
from apf_multi.wire.cdr import F64, I64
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
    if batch.msgtype == ODOMETRY:
        o = odometry.decode_batch(batch.buf, batch.starts, batch.lengths)
        return ({"stamp_ns": o.stamp_ns, "position": o.position, "orientation": o.orientation,
                 "linear": o.linear, "angular": o.angular}, o.ok)
    t = twist.decode_batch(batch.buf, batch.starts, batch.lengths,
                           batch.msgtype == TWIST_STAMPED)
    return {"stamp_ns": t.stamp_ns, "linear": t.linear, "angular": t.angular}, t.ok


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
            msg = source.deserialize(raw, batch.msgtype)
        except Exception as exc:  # noqa: BLE001 - rosbags raises several error types
            raise BagError(f"{source.path}: a {batch.msgtype} message on "
                           f"{batch.names[batch.topic[i]]} cannot be decoded "
                           f"({reason(exc)})") from None
        tw = msg if batch.msgtype == TWIST else msg.twist.twist if batch.msgtype == ODOMETRY \
            else msg.twist
        if batch.msgtype != TWIST:
            cols["stamp_ns"][i] = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        cols["linear"][i] = _vec(tw.linear)
        cols["angular"][i] = _vec(tw.angular)
        if batch.msgtype == ODOMETRY:
            cols["position"][i] = _vec(msg.pose.pose.position)
            cols["orientation"][i] = _vec(msg.pose.pose.orientation, "xyzw")


RawMessages = dict[str, list[tuple[int, bytes]]]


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
    pieces: dict[str, list[Columns]] = {}
    raw: RawMessages = {}
    for batch in source.batches(wanted | raw_wanted, progress):
        which = batch.topic
        if batch.msgtype not in DECODABLE or not any(batch.names[i] in wanted
                                                     for i in np.unique(which)):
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
                pieces.setdefault(topic, []).append({k: v[a:b] for k, v in cols.items()})
    out: dict[str, TopicArrays] = {}
    names = {f.name for f in fields(TopicArrays)}
    for topic, parts in pieces.items():
        merged = {k: np.concatenate([c[k] for c in parts]) if len(parts) > 1 else parts[0][k]
                  for k in parts[0] if k in names}
        log_time = merged["log_time"]
        if len(log_time) > 1 and np.any(log_time[1:] < log_time[:-1]):
            order = np.argsort(log_time, kind="stable")
            merged = {k: v[order] for k, v in merged.items()}
        out[topic] = TopicArrays(source.topics[topic].msgtype, **merged)
    for messages in raw.values():
        messages.sort(key=lambda m: m[0])
    return out, raw
