"""``apf-multi sweep FAMILY|all --strategies a,b|all --seeds N [--n N] [--workers N]
[--scheduler tcp://HOST:PORT] --out DIR``: the typed :func:`apf_multi.sweep.run_sweep` with a
progress bar.

Exit status: 0 complete, 130 Ctrl-C, 1 cluster lost mid-sweep (what finished is kept; the same
command resumes), 2 what cannot start (one line, no traceback).
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from apf_multi.sweep import SweepProgress


def add_arguments(p: argparse.ArgumentParser) -> None:
    from apf_multi.core.families import FAMILIES
    from apf_multi.sweep import strategy_names

    p.add_argument("family", help="comma-separated, or 'all': " + ", ".join(FAMILIES))
    p.add_argument("--strategies", default="none,paper",
                   help="comma-separated, or 'all': " + ", ".join(strategy_names()))
    p.add_argument("--seeds", type=int, default=100)
    p.add_argument("--n", type=int, default=None, help="number of robots")
    p.add_argument("--workers", type=int, default=None,
                   help="local processes (default: all cores)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT", default=None,
                   help="run on a Dask cluster: the address of its `dask scheduler`")
    p.add_argument("--out", required=True, help="results folder (resumes if it exists)")
    p.set_defaults(func=run)


def _quiet_distributed() -> None:
    """distributed logs every lost connection and retry (with tracebacks) itself; this command
    says it once. Its import sets its loggers' levels, so quiet them after."""
    with contextlib.suppress(ImportError):
        import distributed  # noqa: F401

    for name in ["distributed", *logging.root.manager.loggerDict]:
        if name.split(".")[0] == "distributed":  # some have levels of their own
            logging.getLogger(name).setLevel(logging.CRITICAL)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from apf_multi.core.families import FAMILIES
    from apf_multi.sweep import SweepSpec, parse_names, run_sweep, strategy_names

    spec = SweepSpec(parse_names(args.family, FAMILIES, "family"),
                     parse_names(args.strategies, strategy_names(), "strategy"),
                     args.seeds, Path(args.out), n=args.n, workers=args.workers,
                     scheduler=args.scheduler)
    if args.scheduler is not None:
        _quiet_distributed()
    bar: tqdm[Any] | None = None

    def progress(p: SweepProgress) -> None:
        nonlocal bar
        if bar is None:
            print(f"sweep: {p.todo} runs to do ({p.kept} already in {p.results}), "
                  f"{p.engine}", file=sys.stderr)
            bar = tqdm(total=p.todo, unit="run", file=sys.stderr, mininterval=0.5,
                       dynamic_ncols=True)
        bar.update(p.done - bar.n)

    try:
        result = run_sweep(spec, progress)
    finally:
        if bar is not None:
            bar.close()
    if result.status == "interrupted":
        print(f"sweep: interrupted after {result.elapsed:.0f} s; {result.rows} runs kept in "
              f"{result.results}; run the same command again to resume", file=sys.stderr)
        return 130
    if result.status == "failed":
        print(f"sweep: {result.detail}; {result.rows} runs kept in {result.results}; run the "
              "same command again (with a live --scheduler) to resume", file=sys.stderr)
        return 1
    print(f"sweep: {result.todo} runs in {result.elapsed:.1f} s "
          f"({result.todo / max(result.elapsed, 1e-9):.2f} runs/s); "
          f"results in {result.out / 'results.md'}", file=sys.stderr)
    return 0
