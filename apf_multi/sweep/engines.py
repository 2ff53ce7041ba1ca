"""Where the chunks of a sweep run: this machine's cores, or a Dask distributed cluster.

An engine takes chunks and hands each finished chunk's rows to a callback as soon as it
has them (in completion order); it never writes files or prints. Every engine executes
:func:`apf_multi.sweep.chunks.run_chunk` and nothing else.

- :class:`LocalEngine`: a multiprocessing pool (in-process for one worker). Measured
  against a Dask ``LocalCluster`` with the same processes (``benchmarks/bench_sweep.py
  --engines``), the pool was as fast or faster here (no scheduler round trips, no worker
  start-up), so it stays the engine without ``--scheduler``.
- :class:`DaskEngine`: a Dask scheduler at ``tcp://HOST:PORT`` and its workers. A worker
  that dies mid-chunk has that chunk rerun elsewhere by the scheduler (up to
  ``distributed.scheduler.allowed-failures`` times); a lost scheduler ends the sweep with
  :class:`ClusterError` after what finished was handed over.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import uuid
from collections.abc import Callable, Sequence
from types import TracebackType
from typing import Any, Protocol
from urllib.parse import urlsplit

from apf_multi.sweep.chunks import Chunk, Row, code_fingerprint, run_chunk
from apf_multi.sweep.results import SweepError

OnRows = Callable[[list[Row]], None]
"""Called in the calling thread with the rows of each chunk as it finishes."""


class ClusterError(RuntimeError):
    """The cluster went away or gave up mid-sweep (lost scheduler, a chunk that killed every
    worker it ran on). What finished before is kept; the sweep can be resumed."""


class Engine(Protocol):
    """Runs chunks somewhere and reports each chunk's rows as it finishes."""

    description: str
    """Where the runs go, for the progress line (e.g. ``2 local processes``)."""

    def slots(self) -> int:
        """Chunks it runs at once (to size the chunks)."""
        ...

    def run(self, chunks: Sequence[Chunk], on_rows: OnRows) -> None:
        """Run every chunk; ``on_rows`` gets each one's rows. Ctrl-C stops it at once."""
        ...

    def close(self) -> None:
        """Release processes and connections."""
        ...


def available_cores() -> int:
    """Cores this process may use (its CPU affinity where the OS reports it)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops the pool on Ctrl-C


class LocalEngine:
    """This machine's cores: a pool of ``workers`` processes (none for one worker)."""

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise SweepError(f"--workers must be at least 1, got {workers}")
        self.workers = workers
        self.description = f"{workers} local process{'es' if workers > 1 else ''}"

    def slots(self) -> int:
        return self.workers

    def run(self, chunks: Sequence[Chunk], on_rows: OnRows) -> None:
        if self.workers == 1 or len(chunks) <= 1:
            for chunk in chunks:
                on_rows(run_chunk(chunk))
            return
        method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
        pool = mp.get_context(method).Pool(self.workers, initializer=_ignore_sigint)
        try:
            for rows in pool.imap_unordered(run_chunk, chunks):
                on_rows(rows)
            pool.close()
        except BaseException:
            pool.terminate()
            raise
        finally:
            pool.join()

    def close(self) -> None:
        pass

    def __enter__(self) -> LocalEngine:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def run_chunk_checked(chunk: Chunk, fingerprint: str) -> list[Row]:
    """:func:`run_chunk` on a cluster worker, refusing to run other code than the client's."""
    here = code_fingerprint()
    if here != fingerprint:
        raise SweepError(f"a Dask worker runs other apf_multi code or numpy (fingerprint "
                         f"{here}, this machine {fingerprint}): install the same version "
                         "on every host")
    return run_chunk(chunk)


def check_address(address: str) -> str:
    """``tcp://HOST:PORT`` (``HOST:PORT`` means tcp; ``tls://`` too), or :class:`SweepError`
    saying why not."""
    if "://" not in address:
        address = f"tcp://{address}"
    parts = urlsplit(address)
    try:
        port = parts.port
    except ValueError:
        port = None
    if parts.scheme not in ("tcp", "tls") or not parts.hostname or port is None or (
            parts.path not in ("", "/")):
        raise SweepError(f"--scheduler {address!r} is not a Dask scheduler address "
                         "(tcp://HOST:PORT, as `dask scheduler` prints it)")
    return address


class DaskEngine:
    """A Dask distributed cluster: its scheduler at ``address`` and whatever workers it has.

    Connecting fails with :class:`SweepError` (one line) when the scheduler cannot be
    reached or has no worker within ``timeout`` seconds, or when a worker runs other code.
    """

    def __init__(self, address: str, timeout: float = 10.0) -> None:
        try:
            from distributed import Client
        except ImportError:
            raise SweepError("--scheduler needs dask and distributed: "
                             "pip install 'apf_multi[dask]'") from None
        self.address = check_address(address)
        try:
            self.client: Any = Client(  # type: ignore[no-untyped-call]
                self.address, timeout=timeout, set_as_default=False)
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            reason = " ".join(str(exc).split()) or type(exc).__name__
            raise SweepError(f"cannot reach the Dask scheduler at {address} within "
                             f"{timeout:g} s ({reason})") from None
        try:
            try:
                self.client.wait_for_workers(1, timeout=timeout)
            except (TimeoutError, OSError):
                raise SweepError(f"the Dask scheduler at {address} has no worker after "
                                 f"{timeout:g} s: start one with `dask worker {address}`"
                                 ) from None
            self.fingerprint = code_fingerprint()
            # a worker whose apf_multi lacks this function answers with the exception
            theirs = self.client.run(code_fingerprint, on_error="return")
            other = sorted(w for w, f in theirs.items() if f != self.fingerprint)
            if other:
                raise SweepError(f"Dask worker(s) {', '.join(other)} run other apf_multi "
                                 "code or numpy than this machine: install the same version "
                                 "on every host")
        except BaseException:
            self.close()
            raise
        self.description = f"Dask cluster at {self.address}"

    def slots(self) -> int:
        info = self.client.scheduler_info()
        return max(1, sum(int(w.get("nthreads", 1)) for w in info["workers"].values()))

    def run(self, chunks: Sequence[Chunk], on_rows: OnRows) -> None:
        from distributed import as_completed
        from distributed.client import FutureCancelledError
        from distributed.scheduler import KilledWorker

        token = uuid.uuid4().hex[:8]  # keys of this sweep only, never an earlier one's
        futures = [self.client.submit(run_chunk_checked, chunk, self.fingerprint,
                                      key=f"apf-sweep-{token}-{chunk.label()}")
                   for chunk in chunks]
        try:
            for future in as_completed(  # type: ignore[no-untyped-call]
                    futures, loop=self.client.loop):
                try:
                    rows = future.result()
                except FutureCancelledError as exc:
                    raise ClusterError(f"lost the Dask scheduler at {self.address} "
                                       f"({' '.join(str(exc).split())})") from None
                except KilledWorker as exc:
                    raise ClusterError(f"chunk {exc.task} killed every worker it ran on "
                                       f"({exc.allowed_failures + 1} times); see the "
                                       "workers' logs") from None
                future.release()
                on_rows(rows)
        finally:
            if self.client.status == "running":
                self.client.cancel([f for f in futures if not f.done()], force=True)

    def close(self) -> None:
        with contextlib.suppress(Exception):  # a client whose scheduler is gone
            self.client.close(timeout=5)

    def __enter__(self) -> DaskEngine:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
