"""``results.csv``: read what a sweep kept, append rows as chunks finish, each run once.

The file is the sweep's only state: a sweep resumes from it, and a kill at any moment costs
at most the line being written (a torn last line is dropped on reading, and the file is
rewritten clean before appending again).
"""

from __future__ import annotations

import csv
import os
from collections.abc import Iterable
from pathlib import Path
from types import TracebackType

from apf_multi.errors import UsageError
from apf_multi.sweep.chunks import COLUMNS, Row, RunKey, failure_stem, failure_yaml, run_key


class SweepError(UsageError):
    """A sweep that cannot start: bad family, strategy, count, results folder or cluster."""


FAILURES_IGNORE = ("# one scenario file per failed sweep run: regenerable, not committed\n"
                   "*\n!.gitignore\n")


def read_results(path: Path) -> list[Row]:
    """The complete rows of a results.csv (a torn last line from a kill is dropped)."""
    if not path.exists():
        return []
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None:
            return []
        if tuple(header) != COLUMNS:
            raise SweepError(f"{path}: columns differ from this version's "
                             f"({','.join(COLUMNS)}); use a new --out folder")
        rows = [dict(zip(COLUMNS, r, strict=True)) for r in reader if len(r) == len(COLUMNS)]
    return [r for r in rows if r["success"] in ("0", "1")]


def rewrite_results(path: Path, rows: list[Row]) -> None:
    """Write ``rows`` atomically, so appending after a torn line starts on a clean one."""
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    os.replace(tmp, path)


def prepare_folder(out: Path) -> None:
    """Create ``out`` and ``out/failures`` (with its ``.gitignore``)."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        failures = out / "failures"
        failures.mkdir(exist_ok=True)
        ignore = failures / ".gitignore"
        if not ignore.exists():
            ignore.write_text(FAILURES_IGNORE, encoding="utf-8")
    except OSError as exc:
        raise SweepError(f"{out}: cannot create the results folder ({exc})") from None


class ResultsWriter:
    """Appends rows to ``results.csv`` (flushed per batch) and each failed run's scenario
    to ``failures/``; a run whose key the file already holds is not written again."""

    def __init__(self, path: Path, kept: Iterable[Row]) -> None:
        self.path = path
        self.failures = path.parent / "failures"
        self.keys: set[RunKey] = {run_key(r) for r in kept}
        self.written = 0
        self.repeated = 0
        self._fh = path.open("a", newline="", encoding="utf-8")
        self._writer = csv.DictWriter(self._fh, fieldnames=COLUMNS)

    def add(self, rows: Iterable[Row]) -> int:
        """Append the rows of runs not yet in the file; how many were new."""
        new = []
        for row in rows:
            key = run_key(row)
            if key in self.keys:
                self.repeated += 1
                continue
            self.keys.add(key)
            new.append(row)
        for row in new:  # scenario files first: a kill in between leaves no row without one
            if row["success"] == "0":
                (self.failures / f"{failure_stem(row)}.yaml").write_text(
                    failure_yaml(row), encoding="utf-8")
        self._writer.writerows(new)
        self._fh.flush()
        self.written += len(new)
        return len(new)

    def close(self) -> None:
        self._fh.close()

    def __enter__(self) -> ResultsWriter:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
