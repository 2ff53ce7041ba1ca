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

from apf_multi.core.types import BoolArray, FloatArray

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
    """

    def __init__(self, names: list[str], *, v_nav: bool = True,
                 capacity: int | None = None) -> None:
        self.names = list(names)
        self.n = len(self.names)
        self.size = 0
        self._with_nav = v_nav
        self._alloc(max(1, INITIAL_CAPACITY if capacity is None else capacity))

    def _alloc(self, capacity: int) -> None:
        n = self.n
        self._t = np.empty(capacity)
        self._pose = np.empty((capacity, n, 3))
        self._v = np.empty((capacity, n))
        self._w = np.empty((capacity, n))
        self._boosted = np.zeros(capacity, dtype=bool)
        self._v_cmd = np.full((capacity, n), np.nan)
        self._w_cmd = np.full((capacity, n), np.nan)
        self._v_nav = np.full((capacity, n), np.nan)

    def _grow(self) -> None:
        old = (self._t, self._pose, self._v, self._w, self._boosted, self._v_cmd, self._w_cmd,
               self._v_nav)
        self._alloc(2 * len(self._t))
        new = (self._t, self._pose, self._v, self._w, self._boosted, self._v_cmd, self._w_cmd,
               self._v_nav)
        for dst, src in zip(new, old, strict=True):
            dst[: self.size] = src[: self.size]

    def add(self, t: float, pose: FloatArray, v: FloatArray, w: FloatArray) -> None:
        """Record sample ``size``: time, poses ``(N, 3)`` and actual speeds ``(N,)``."""
        if self.size == len(self._t):
            self._grow()
        k = self.size
        self._t[k] = t
        self._pose[k] = pose
        self._v[k] = v
        self._w[k] = w
        self.size = k + 1

    def command(self, v_cmd: FloatArray, w_cmd: FloatArray, v_nav: FloatArray | None = None,
                boosted: bool = False) -> None:
        """Record the command that answers the latest sample."""
        k = self.size - 1
        self._v_cmd[k] = v_cmd
        self._w_cmd[k] = w_cmd
        if v_nav is not None:
            self._v_nav[k] = v_nav
        self._boosted[k] = boosted

    def trace(self) -> Trace:
        """The samples so far (views of the buffers: copy before recording more)."""
        m = self.size
        return Trace(self.names, self._t[:m], self._pose[:m], self._v[:m], self._w[:m],
                     self._boosted[:m], self._v_cmd[:m], self._w_cmd[:m],
                     self._v_nav[:m] if self._with_nav else None)
