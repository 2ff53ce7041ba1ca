"""The supervisor's status on ``/supervisor/status``: one ``diagnostic_msgs/DiagnosticStatus``
in a DiagnosticArray, its values the keys :data:`~apf_multi.wire.names.STATUS_KEYS` (strings,
as KeyValue carries them), level WARN while a robot is stuck (else OK), message ``boosting``
/ ``done`` / ``watching`` (``; stuck: NAMES`` appended), hardware_id the master's name.

The CDR of a DiagnosticArray is only a header and strings, so it is written and read here
without a message library (:func:`encode_status`, :func:`decode_status`).
"""

from __future__ import annotations

import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from apf_multi.wire.cdr import (
    CDR_LE_HEADER,
    Bytes,
    CdrError,
    align,
    byte_order,
    read_header,
    read_string,
    write_header,
    write_string,
)
from apf_multi.wire.checks import BadMessage
from apf_multi.wire.names import STATUS_KEYS, STATUS_NAME

OK, WARN, ERROR, STALE = 0, 1, 2, 3


def _flag(value: bool) -> str:
    return "true" if value else "false"


def status_values(*, master: str, enabled: bool, boosting: bool, boosts: int, done: bool,
                  stuck: Sequence[str] = (), reached: Sequence[str] = (),
                  no_progress: Sequence[str] = ()) -> dict[str, str]:
    """The status key/values in :data:`STATUS_KEYS` order."""
    values = {"master": master, "enabled": _flag(enabled), "boosting": _flag(boosting),
              "boosts": str(int(boosts)), "done": _flag(done), "stuck": ",".join(stuck),
              "reached": ",".join(reached), "no_progress": ",".join(no_progress)}
    assert tuple(values) == STATUS_KEYS
    return values


def status_level(values: Mapping[str, str]) -> int:
    return WARN if values.get("stuck") else OK


def status_message(values: Mapping[str, str], stale: bool = False) -> str:
    stuck = values.get("stuck", "")
    message = ("stale master odometry" if stale else "boosting" if values.get("boosting")
               == "true" else "done" if values.get("done") == "true" else "watching")
    return message + (f"; stuck: {stuck}" if stuck else "")


@dataclass(frozen=True)
class StatusMessage:
    stamp_ns: int
    name: str
    level: int
    message: str
    hardware_id: str
    values: dict[str, str]


def encode_status(stamp_ns: int, values: Mapping[str, str], frame_id: str = "",
                  stale: bool = False) -> bytes:
    """Little-endian CDR of a DiagnosticArray holding the supervisor's status."""
    body, off = write_header(stamp_ns, frame_id)
    pad = align(off, 4) - off
    body += b"\0" * pad + struct.pack("<I", 1)  # one DiagnosticStatus
    off += pad + 4
    body += bytes([status_level(values)])  # byte level
    off += 1
    for text in (STATUS_NAME, status_message(values, stale), values.get("master", "")):
        chunk, off = write_string(text, off)
        body += chunk
    pad = align(off, 4) - off
    body += b"\0" * pad + struct.pack("<I", len(values))
    off += pad + 4
    for key, value in values.items():
        for text in (key, str(value)):
            chunk, off = write_string(text, off)
            body += chunk
    return CDR_LE_HEADER + body


def decode_status(data: Bytes) -> list[StatusMessage]:
    """Every DiagnosticStatus of a serialized DiagnosticArray (raises :class:`BadMessage`)."""
    try:
        order = byte_order(data, "status")
        stamp, _, off = read_header(data, order)
        off = align(off, 4)
        (count,) = struct.unpack_from(order + "I", data, 4 + off)
        off += 4
        if count > 10_000:
            raise CdrError(f"{count} statuses")
        out = []
        for _ in range(count):
            level = data[4 + off]
            off += 1
            texts = []
            for _ in range(3):
                text, off = read_string(data, align(off, 4), order)
                texts.append(text)
            off = align(off, 4)
            (n_values,) = struct.unpack_from(order + "I", data, 4 + off)
            off += 4
            if n_values > 10_000:
                raise CdrError(f"{n_values} values")
            values = {}
            for _ in range(n_values):
                key, off = read_string(data, align(off, 4), order)
                value, off = read_string(data, align(off, 4), order)
                values[key] = value
            out.append(StatusMessage(stamp, texts[0], int(level), texts[1], texts[2], values))
        return out
    except (CdrError, struct.error, IndexError, UnicodeDecodeError) as exc:
        raise BadMessage(f"status: malformed ({exc})") from None


def supervisor_values(statuses: Sequence[StatusMessage]) -> dict[str, str] | None:
    """The values of the supervisor's status among ``statuses`` (None if absent)."""
    for status in statuses:
        if status.name == STATUS_NAME:
            return status.values
    return None
