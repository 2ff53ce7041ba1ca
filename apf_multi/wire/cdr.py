"""CDR basics shared by every message layout: the encapsulation header, alignment, strings,
numpy gathers of fixed-size fields at many message offsets at once, and what every batch
decoder (:class:`Batch`, :func:`decode_batches`) and batch encoder (:func:`put_f64`, ...)
does the same way.

A serialized ROS 2 message starts with a 4-byte encapsulation header: two bytes naming the
representation (big-endian on the wire) and two option bytes. Only plain CDR is laid out the
way these decoders expect: ``CDR_LE`` (0x0001, what rmw_fastrtps_cpp and rmw_cyclonedds_cpp
send on little-endian hosts) and ``CDR_BE`` (0x0000). Parameter lists and XCDR2 (which
another vendor's robot base may send) place fields elsewhere; they are refused by name,
never decoded from the wrong offsets. Alignment is relative to the first byte after the
header (the body).
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

HEADER_SIZE = 4
CDR_BE = 0x0000
CDR_LE = 0x0001

# Representation identifiers of the DDS-RTPS 2.5 / DDS-XTypes 1.3 specifications.
REPRESENTATIONS = {
    0x0000: "CDR_BE", 0x0001: "CDR_LE", 0x0002: "PL_CDR_BE", 0x0003: "PL_CDR_LE",
    0x0004: "XML", 0x0006: "CDR2_BE", 0x0007: "CDR2_LE", 0x0008: "D_CDR2_BE",
    0x0009: "D_CDR2_LE", 0x000A: "PL_CDR2_BE", 0x000B: "PL_CDR2_LE", 0x0010: "CDR2_BE",
    0x0011: "CDR2_LE", 0x0012: "PL_CDR2_BE", 0x0013: "PL_CDR2_LE", 0x0014: "D_CDR2_BE",
    0x0015: "D_CDR2_LE",
}

CDR_LE_HEADER = b"\x00\x01\x00\x00"
CDR_BE_HEADER = b"\x00\x00\x00\x00"

Bytes = bytes | bytearray | memoryview
U8 = NDArray[np.uint8]
I64 = NDArray[np.int64]
F64 = NDArray[np.float64]
Mask = NDArray[np.bool_]


class CdrError(ValueError):
    """Bytes that are not plain CDR of the expected layout; ``str(exc)`` says why."""


def representation_name(rep: int) -> str:
    """``CDR_LE``, ``PL_CDR_BE``, ... or ``unknown 0x....``."""
    return REPRESENTATIONS.get(rep, f"unknown 0x{rep:04x}")


def byte_order(data: Bytes, what: str) -> str:
    """``'<'`` for CDR_LE, ``'>'`` for CDR_BE (struct prefixes); CdrError for anything else."""
    if len(data) < HEADER_SIZE:
        raise CdrError(f"{what}: {len(data)} bytes, shorter than the CDR header")
    rep = (data[0] << 8) | data[1]
    if rep == CDR_LE:
        return "<"
    if rep == CDR_BE:
        return ">"
    raise CdrError(f"{what}: encapsulation {representation_name(rep)} is not plain CDR "
                   "(CDR_LE or CDR_BE); refused rather than misread")


def align(offset: int, n: int) -> int:
    """``offset`` rounded up to a multiple of ``n``."""
    return (offset + n - 1) // n * n


def string_end(data: Bytes, offset: int, order: str = "<") -> int:
    """Body offset just past a CDR string whose uint32 length starts at body ``offset``."""
    (length,) = struct.unpack_from(order + "I", data, HEADER_SIZE + offset)
    return offset + 4 + int(length)


def read_string(data: Bytes, offset: int, order: str = "<") -> tuple[str, int]:
    """The CDR string at body ``offset`` (length with its NUL, then the bytes) and its end."""
    (length,) = struct.unpack_from(order + "I", data, HEADER_SIZE + offset)
    start = HEADER_SIZE + offset + 4
    if length < 1 or start + length > len(data):
        raise CdrError(f"string of length {length} at {offset} does not fit")
    return bytes(data[start:start + length - 1]).decode("utf-8"), offset + 4 + length


def write_string(value: str, offset: int) -> tuple[bytes, int]:
    """Little-endian bytes (padding to 4, length, chars, NUL) of a string at body ``offset``."""
    raw = value.encode("utf-8") + b"\0"
    pad = align(offset, 4) - offset
    return b"\0" * pad + struct.pack("<I", len(raw)) + raw, offset + pad + 4 + len(raw)


def write_header(stamp_ns: int, frame_id: str) -> tuple[bytes, int]:
    """Little-endian bytes of a std_msgs/Header at the body start (stamp: int32 sec, uint32
    nanosec; frame_id) and the body offset just past it."""
    chunk, end = write_string(frame_id, 8)
    return struct.pack("<iI", *split_stamp(stamp_ns)) + chunk, end


def read_header(data: Bytes, order: str) -> tuple[int, str, int]:
    """``(stamp_ns, frame_id, end)`` of the std_msgs/Header at the body start (``end``: the
    body offset just past it); :func:`batch_header` is the numpy counterpart."""
    sec, nanosec = struct.unpack_from(order + "iI", data, HEADER_SIZE)
    frame_id, end = read_string(data, 8, order)
    return sec * 1_000_000_000 + nanosec, frame_id, end


# ---------------------------------------------------------------------------------------
# many messages at once: a buffer, message starts (at the encapsulation header) and lengths


def gather(buf: U8, pos: I64, nbytes: int, dtype: str) -> NDArray[np.generic]:
    """``nbytes`` at each position of ``pos`` in ``buf`` viewed as ``dtype`` (one row each).

    ``buf`` is seen as overlapping ``nbytes``-wide void items, one starting at every byte
    (stride 1), so the gather is one fancy index copying ``nbytes`` per message."""
    rows = len(buf) - nbytes + 1
    if rows <= 0:
        raise IndexError("buffer shorter than a field")
    view: NDArray[np.void] = np.ndarray(shape=(rows,), dtype=f"V{nbytes}", buffer=buf,
                                        strides=(1,))
    items = view[pos]
    item = np.dtype(dtype).itemsize
    return items.view(dtype).reshape(len(pos), nbytes // item)


def take(buf: U8, pos: I64, ok: Mask, nbytes: int, dtype: str) -> NDArray[np.generic]:
    """Like :func:`gather` for the rows where ``ok`` (bounds already checked); zeros elsewhere."""
    if ok.all() and len(pos):
        return gather(buf, pos, nbytes, dtype)
    out = np.zeros((len(pos), nbytes // np.dtype(dtype).itemsize), dtype=dtype)
    if ok.any():
        out[ok] = gather(buf, pos[ok], nbytes, dtype)
    return out


HEAD_SIZE = 16  # encapsulation header, a std_msgs/Header's stamp and frame_id length


def batch_heads(buf: U8, starts: I64, lengths: I64) -> tuple[Mask, Mask, U8]:
    """Per message: (is CDR_LE, is CDR_BE - the other representations neither - and its
    first :data:`HEAD_SIZE` bytes), in one gather: the encapsulation header, then, for a
    message starting with a std_msgs/Header, its stamp and frame_id length (the bytes
    :func:`batch_header` reads); zeros past a shorter message's end."""
    ok = (lengths >= HEADER_SIZE) & (starts >= 0) & (starts + lengths <= len(buf))
    full = ok & (lengths >= HEAD_SIZE)
    head = np.ascontiguousarray(take(buf, starts, full, HEAD_SIZE, "u1"), np.uint8)
    short = ok & ~full
    if short.any():
        head[short, :HEADER_SIZE] = gather(buf, starts[short], HEADER_SIZE, "u1")
    little = ok & (head[:, 0] == 0) & (head[:, 1] == 1)
    big = ok & (head[:, 0] == 0) & (head[:, 1] == 0)
    return little, big, head


def batch_header(buf: U8, starts: I64, lengths: I64, ok: Mask, order: str,
                 heads: U8 | None = None) -> tuple[I64, I64, Mask]:
    """A std_msgs/Header at the body start: stamp (ns), end of ``frame_id`` (body offset) and
    the rows where it fits (within ``ok``). ``heads``: the messages' :func:`batch_heads`
    bytes, which hold the header's fields (no second gather)."""
    body_len = lengths - HEADER_SIZE
    ok = ok & (lengths >= HEADER_SIZE + 12)
    if heads is None:
        words = take(buf, starts + HEADER_SIZE, ok, 12, order + "u4")
    else:
        words = heads[:, HEADER_SIZE:HEAD_SIZE].view(order + "u4")
    head = words.astype(np.int64)
    sec = head[:, 0].astype(np.uint32).view(np.int32).astype(np.int64)
    end = 12 + head[:, 2]  # frame_id: uint32 length (with its NUL), then the characters
    ok &= (head[:, 2] >= 1) & (end <= body_len)
    return sec * 1_000_000_000 + head[:, 1], np.where(ok, end, 12), ok


def batch_string_end(buf: U8, starts: I64, lengths: I64, offset: I64, ok: Mask, order: str
                     ) -> tuple[I64, Mask]:
    """Body offset past a string whose length field is at the 4-aligned ``offset``."""
    rel = (offset + 3) & ~3
    body_len = lengths - HEADER_SIZE
    ok = ok & (rel + 4 <= body_len)
    n = take(buf, starts + HEADER_SIZE + rel, ok, 4, order + "u4")[:, 0].astype(np.int64)
    end = rel + 4 + n
    ok &= (n >= 1) & (end <= body_len)
    return np.where(ok, end, rel), ok


class Batch:
    """Many decoded messages: one numpy array per field, a row per message, and ``ok``,
    False where a message could not be taken (its row is zeros)."""

    stamp_ns: I64
    ok: Mask

    def put(self, rows: Mask, part: Batch) -> None:
        """``part``'s rows where ``rows`` copied into this batch (same class, length)."""
        for name, column in vars(part).items():
            getattr(self, name)[rows] = column[rows]

    def __len__(self) -> int:
        return len(self.stamp_ns)


B = TypeVar("B", bound=Batch)


def decode_batches(buf: U8, starts: ArrayLike, lengths: ArrayLike, zeros: Callable[[int], B],
                   decode: Callable[[U8, I64, I64, Mask, str, U8], B]) -> B:
    """The messages at ``starts`` (each ``lengths`` bytes, from the encapsulation header) in
    ``buf`` decoded by ``decode(buf, starts, lengths, rows, order, heads)``, called once per
    byte order present (``rows``: the messages in that order; ``heads``: their
    :func:`batch_heads` bytes), which returns a batch of all messages, ``ok`` where taken.
    CDR_LE and CDR_BE rows; anything else ``ok`` False and zeros (``zeros(n)``)."""
    s = np.asarray(starts, dtype=np.int64)
    n_ = np.asarray(lengths, dtype=np.int64)
    n = len(s)
    if n == 0:
        return zeros(0)
    out: B | None = None
    little, big, heads = batch_heads(buf, s, n_)
    for order, rows in (("<", little), (">", big)):
        if not rows.any():
            continue
        part = decode(buf, s, n_, rows, order, heads)
        if part.ok.all():  # the usual case: every message little-endian and well formed
            return part
        if out is None:  # rows of both orders, or refused rows: zeros where not decoded
            out = zeros(n)
        out.put(part.ok, part)
    return zeros(n) if out is None else out  # None: no plain CDR at all


def template_rows(template: Bytes, n: int) -> U8:
    """``n`` copies of a serialized message, a row each, to be patched column by column."""
    return np.tile(np.frombuffer(bytes(template), dtype=np.uint8), (n, 1))


def put_stamps(rows: U8, stamps_ns: ArrayLike) -> None:
    """The stamps (ns) into little-endian rows that start with a std_msgs/Header."""
    sec, nanosec = split_stamps(np.asarray(stamps_ns))
    n = len(rows)
    rows[:, 4:8] = sec.astype("<i4").view(np.uint8).reshape(n, 4)
    rows[:, 8:12] = nanosec.astype("<u4").view(np.uint8).reshape(n, 4)


def put_f64(rows: U8, at: int, values: ArrayLike) -> None:
    """A little-endian float64 at byte ``at`` of every row: ``values`` one per row, or one."""
    n = len(rows)
    column = np.ascontiguousarray(np.broadcast_to(np.asarray(values, dtype="<f8"), (n,)))
    rows[:, at:at + 8] = column.view(np.uint8).reshape(n, 8)


def split_stamp(stamp_ns: int) -> tuple[int, int]:
    """``(sec, nanosec)`` of integer nanoseconds (builtin_interfaces/Time)."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return sec, nanosec


def split_stamps(stamps_ns: NDArray[np.integer]) -> tuple[I64, I64]:
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    return stamps // 1_000_000_000, stamps % 1_000_000_000
