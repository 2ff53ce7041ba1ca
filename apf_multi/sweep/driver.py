"""One sweep from start to end: :func:`run_sweep` (typed; the command line is a layer on it).

Plans the runs ``results.csv`` lacks, runs them as chunks on an engine (this machine's
cores, or a Dask cluster), appends each chunk's rows as it finishes, then rewrites the
reports from the whole file. Progress goes to a callback; nothing here prints.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from apf_multi.core.families import FAMILIES, generate
from apf_multi.sweep.chunks import (
    Chunk,
    Row,
    default_chunk_seeds,
    plan_chunks,
    robot_count,
    strategy_names,
)
from apf_multi.sweep.engines import (
    ClusterError,
    DaskEngine,
    Engine,
    LocalEngine,
    available_cores,
    check_address,
)
from apf_multi.sweep.reports import Summary, write_reports
from apf_multi.sweep.results import (
    ResultsWriter,
    SweepError,
    prepare_folder,
    read_results,
    rewrite_results,
)

CONNECT_TIMEOUT = 10.0
"""Seconds to reach a Dask scheduler (and find a worker) before giving up."""


def parse_names(text: str, allowed: Sequence[str], what: str) -> tuple[str, ...]:
    """``a,b`` or ``all`` as names out of ``allowed`` (first occurrence kept)."""
    if text.strip() == "all":
        return tuple(allowed)
    items = [s.strip() for s in text.split(",") if s.strip()]
    bad = [s for s in items if s not in allowed]
    if bad or not items:
        raise SweepError(f"unknown {what} {', '.join(bad) or repr(text)} "
                         f"(one of {', '.join(allowed)}, or all)")
    return tuple(dict.fromkeys(items))


@dataclass(frozen=True)
class SweepSpec:
    """What to sweep and where: every family x strategy x seed ``0..seeds-1``."""

    families: tuple[str, ...]
    strategies: tuple[str, ...]
    seeds: int
    out: Path
    n: int | None = None
    """Robots per run (each family's default if None)."""
    workers: int | None = None
    """Local processes (all cores if None); not with ``scheduler``."""
    scheduler: str | None = None
    """A Dask scheduler (``tcp://HOST:PORT``) whose workers run the sweep."""
    chunk_seeds: int | None = None
    """Seeds per unit of work (sized from the workers if None)."""
    connect_timeout: float = CONNECT_TIMEOUT

    def check(self) -> None:
        """Refuse, with :class:`SweepError`, what cannot run (before any run or file)."""
        for family in self.families:
            if family not in FAMILIES:
                raise SweepError(f"unknown family {family} (one of {', '.join(FAMILIES)})")
        unknown = [s for s in self.strategies if s not in strategy_names()]
        if unknown or not self.strategies:
            raise SweepError(f"unknown strategy {', '.join(unknown) or '(none given)'} "
                             f"(one of {', '.join(strategy_names())})")
        if self.seeds < 1:
            raise SweepError(f"--seeds must be at least 1, got {self.seeds}")
        if self.workers is not None and self.workers < 1:
            raise SweepError(f"--workers must be at least 1, got {self.workers}")
        if self.workers is not None and self.scheduler is not None:
            raise SweepError("--workers is for local runs; with --scheduler the cluster's "
                             "workers run the sweep (start them with --nworkers/--nthreads)")
        if self.scheduler is not None:
            check_address(self.scheduler)
        if self.chunk_seeds is not None and self.chunk_seeds < 1:
            raise SweepError(f"chunk_seeds must be at least 1, got {self.chunk_seeds}")
        for family in self.families:  # a bad n fails here, before any run
            generate(family, n=self.n, seed=0)

    def command_line(self) -> str:
        """The ``apf-multi sweep`` command that makes (and resumes) this sweep."""
        parts = ["apf-multi sweep", ",".join(self.families), "--strategies",
                 ",".join(self.strategies), "--seeds", str(self.seeds)]
        if self.n is not None:
            parts += ["--n", str(self.n)]
        return " ".join(parts + ["--out", str(self.out)])


@dataclass(frozen=True)
class SweepProgress:
    """Where a sweep is: sent once before the first run and after every finished chunk."""

    todo: int
    """Runs this sweep has to do (those already in ``results.csv`` excluded)."""
    done: int
    """Runs of ``todo`` finished and written so far."""
    kept: int
    """Rows ``results.csv`` held when the sweep started."""
    engine: str
    """Where the runs go (``2 local processes``, ``Dask cluster at tcp://...``)."""
    results: Path


@dataclass(frozen=True)
class SweepResult:
    """How a sweep ended. ``complete``: every run is in ``results.csv``; ``interrupted``
    (Ctrl-C) and ``failed`` (the cluster went away, see ``detail``): what finished is kept
    and the same sweep resumes it."""

    status: Literal["complete", "interrupted", "failed"]
    todo: int
    done: int
    rows: int
    """Rows in ``results.csv`` at the end."""
    elapsed: float
    engine: str
    out: Path
    summary: Summary
    detail: str = ""

    @property
    def results(self) -> Path:
        return self.out / "results.csv"


Progress = Callable[[SweepProgress], None]


def open_engine(spec: SweepSpec) -> Engine:
    """The engine ``spec`` asks for (connected, for a cluster)."""
    if spec.scheduler is not None:
        return DaskEngine(spec.scheduler, timeout=spec.connect_timeout)
    return LocalEngine(spec.workers if spec.workers is not None else available_cores())


def run_sweep(spec: SweepSpec, progress: Progress | None = None) -> SweepResult:
    """Run (or resume) the sweep ``spec`` describes, then write its reports.

    Raises :class:`SweepError` for what cannot start (bad arguments, results folder,
    unreachable scheduler). Ctrl-C or a cluster lost mid-way is not an exception: the rows
    that finished are in ``results.csv``, the reports cover them, and the result says so.
    """
    spec.check()
    prepare_folder(spec.out)
    path = spec.out / "results.csv"
    kept = read_results(path)
    rewrite_results(path, kept)
    status: Literal["complete", "interrupted", "failed"] = "complete"
    detail = ""
    with ExitStack() as stack:
        engine = open_engine(spec)
        stack.callback(engine.close)
        writer = stack.enter_context(ResultsWriter(path, kept))
        done_keys = set(writer.keys)

        def plan(size: int) -> list[Chunk]:
            return plan_chunks(spec.families, spec.n, spec.seeds, spec.strategies, done_keys,
                               size)

        todo = sum(len(c) for c in plan(spec.seeds))
        robots = max(robot_count(f, spec.n) for f in spec.families)
        chunks = plan(spec.chunk_seeds or default_chunk_seeds(todo, engine.slots(), robots))

        def report() -> None:
            if progress is not None:
                progress(SweepProgress(todo, writer.written, len(kept), engine.description,
                                       path))

        def on_rows(rows: list[Row]) -> None:
            writer.add(rows)
            report()

        report()
        began = time.perf_counter()
        try:
            engine.run(chunks, on_rows)
        except KeyboardInterrupt:
            status = "interrupted"
        except ClusterError as exc:
            status, detail = "failed", str(exc)
        elapsed = time.perf_counter() - began
        done = writer.written
    rows = read_results(path)
    summary = write_reports(rows, spec.out, command=spec.command_line())
    return SweepResult(status, todo, done, len(rows), elapsed, engine.description, spec.out,
                       summary, detail)

