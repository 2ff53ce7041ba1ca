"""A run's samples: :class:`Trace` (what the summary, plots and bags read) and
:class:`TraceRecorder` (how a stepping loop fills one).

The headless runner, the simulator node and bag reading all produce a :class:`Trace`, so
:func:`apf_multi.core.metrics.summarize` reads one shape whatever made it.

The recorder's buffers grow geometrically with what ran, not with what a scenario allows: a
run that may last 1e8 steps but ends after 160 holds about 160 samples, not 1e8.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from apf_multi.core.types import BoolArray, FloatArray, IntArray

COMMAND_FIELDS = ("v_cmd", "w_cmd", "v_nav")


@dataclass
class Trace:
    """Every sample of a run: time, pose (x, y, theta) and actual (v, w) of each robot."""

    names: list[str]
    t: FloatArray  # (T,)
    pose: FloatArray  # (T, N, 3)
    v: FloatArray  # (T, N)
    w: FloatArray  # (T, N)
    boosted: BoolArray  # (T,) the strategy raised some robot's command at this sample
    v_cmd: FloatArray | None = None  # (T, N) command sent to the base (NaN at the last sample)
    w_cmd: FloatArray | None = None
    v_nav: FloatArray | None = None  # (T, N) planner's linear speed before the strategy

    def save(self, path: str | Path) -> None:
        """``.npz`` keeps arrays; any other suffix writes CSV (t, robot, x, y, theta, v, w)."""
        path = Path(path)
        if path.suffix == ".npz":
            extra = {k: a for k in COMMAND_FIELDS if (a := getattr(self, k)) is not None}
            np.savez_compressed(path, names=np.array(self.names), t=self.t, pose=self.pose,
                                v=self.v, w=self.w, boosted=self.boosted, **extra)
            return
        n = len(self.names)
        rows = np.column_stack([
            np.repeat(self.t, n), np.tile(np.arange(n), len(self.t)),
            self.pose[:, :, 0].ravel(), self.pose[:, :, 1].ravel(), self.pose[:, :, 2].ravel(),
            self.v.ravel(), self.w.ravel(),
        ])
        with path.open("w", encoding="utf-8") as fh:
            fh.write("t,robot,x,y,theta,v,w\n")
            for row in rows:
                fh.write(f"{row[0]:.6f},{self.names[int(row[1])]},{row[2]:.9g},{row[3]:.9g},"
                         f"{row[4]:.9g},{row[5]:.9g},{row[6]:.9g}\n")

    @staticmethod
    def load(path: str | Path) -> Trace:
        """A trace saved as ``.npz``."""
        with np.load(path) as data:
            extra = {k: data[k] for k in COMMAND_FIELDS if k in data}
            return Trace([str(s) for s in data["names"]], data["t"], data["pose"], data["v"],
                         data["w"], data["boosted"], **extra)


INITIAL_CAPACITY = 256
"""Samples a recorder holds before it first grows (then it doubles)."""


class TraceRecorder:
    """Appends samples to buffers that double when full; :meth:`trace` views what ran.

    A sample is the state (:meth:`add`), then, if the run goes on, the command answering it
    (:meth:`command`); a sample without a command keeps NaN commands and ``boosted`` False,
    as the last sample of every run does.

    ``runs``: the recorder of a batch of that many runs stepped together (their samples
    share the sample index, each run its own time; every array gets a run axis after the
    sample axis, and ``slots`` say which runs a sample or command is for, default all).
    :meth:`trace` of a run is then the samples up to ``size`` of its slot.
    """

    def __init__(self, names: list[str], *, v_nav: bool = True,
                 capacity: int | None = None, runs: int | None = None) -> None:
        self.names = list(names)
        self.n = len(self.names)
        self.size = 0
        self._with_nav = v_nav
        self._lead: tuple[int, ...] = () if runs is None else (runs,)
        self._alloc(max(1, INITIAL_CAPACITY if capacity is None else capacity))

    def _alloc(self, capacity: int) -> None:
        shape = (capacity, *self._lead, self.n)
        self._t = np.empty((capacity, *self._lead))
        self._pose = np.empty((*shape, 3))
        self._v = np.empty(shape)
        self._w = np.empty(shape)
        self._boosted = np.zeros(shape[:-1], dtype=bool)
        self._v_cmd = np.full(shape, np.nan)
        self._w_cmd = np.full(shape, np.nan)
        # without v_nav, no buffer (a read-only view of one NaN): no memory that never fills
        self._v_nav = (np.full(shape, np.nan) if self._with_nav
                       else np.broadcast_to(np.float64(np.nan), shape))

    def _buffers(self) -> tuple[np.ndarray, ...]:
        nav = (self._v_nav,) if self._with_nav else ()
        return (self._t, self._pose, self._v, self._w, self._boosted, self._v_cmd, self._w_cmd,
                *nav)

    def _grow(self) -> None:
        old = self._buffers()
        self._alloc(2 * len(self._t))
        for dst, src in zip(self._buffers(), old, strict=True):
            dst[: self.size] = src[: self.size]

    def add(self, t: float | FloatArray, pose: FloatArray, v: FloatArray, w: FloatArray,
            slots: IntArray | None = None) -> None:
        """Record sample ``size``: time, poses ``(N, 3)`` and actual speeds ``(N,)`` (of the
        runs ``slots`` of a batch: times ``(len(slots),)``, ``(len(slots), N, ...)``)."""
        if self.size == len(self._t):
            self._grow()
        k = self.size
        at = (k,) if slots is None else (k, slots)
        self._t[at] = t
        self._pose[at] = pose
        self._v[at] = v
        self._w[at] = w
        self.size = k + 1

    def command(self, v_cmd: FloatArray, w_cmd: FloatArray, v_nav: FloatArray | None = None,
                boosted: bool | BoolArray = False, slots: IntArray | None = None) -> None:
        """Record the command that answers the latest sample (of the runs ``slots``)."""
        at = (self.size - 1,) if slots is None else (self.size - 1, slots)
        self._v_cmd[at] = v_cmd
        self._w_cmd[at] = w_cmd
        if v_nav is not None and self._with_nav:
            self._v_nav[at] = v_nav
        self._boosted[at] = boosted

    def trace(self, slot: int | None = None, size: int | None = None) -> Trace:
        """The samples so far (views of the buffers: copy before recording more); of a
        batch's run ``slot``, its first ``size`` samples (default: all so far)."""
        m = self.size if size is None else size
        at = (slice(0, m),) if slot is None else (slice(0, m), slot)
        return Trace(self.names, self._t[at], self._pose[at], self._v[at], self._w[at],
                     self._boosted[at], self._v_cmd[at], self._w_cmd[at],
                     self._v_nav[at] if self._with_nav else None)
