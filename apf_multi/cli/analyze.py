"""``apf-multi analyze BAG [--json] [--plots DIR] [--compare BAG2] [--scenario FILE]``.

``--scenario FILE`` supplies what the bag lacks (it carries no scenario, or lacks obstacles,
goals, radii...) and overrides the scenario the bag carries (a note says so when they
differ). ``--json`` prints one JSON object per bag, one per line (BAG first). Notes
(resampling, stamps, goals, a cut-short recording) go to stderr. The summaries are printed
before the plots are written: a plot folder that cannot be written is one error line
naming it (exit 2).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from apf_multi.cli.output import EXIT_BAD_INPUT, error_line, one_line, print_summary


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", help="bag folder or .mcap / .db3 file")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plots", metavar="DIR", help="write PNG figures here")
    p.add_argument("--compare", metavar="BAG2", help="a second bag drawn beside the first")
    p.add_argument("--scenario", metavar="FILE",
                   help="scenario file for what the bag lacks (overrides the bag's)")
    p.set_defaults(func=run)


def _import_numpy_without_huge_pages() -> None:
    """Import numpy with its transparent-huge-page advice off (``NUMPY_MADVISE_HUGEPAGE=0``,
    numpy's own switch; not when the user set it or numpy is already imported). Analysis
    touches each of its ~200 MB of arrays (1M messages) about once, so huge pages save
    little, while on a busy machine the kernel compacts memory for them at the page fault:
    measured here at load 7-10, 0.1-0.2 s more system time per analyze. Only this process
    is affected: the environment is restored after the import."""
    if "numpy" in sys.modules or "NUMPY_MADVISE_HUGEPAGE" in os.environ:
        return
    os.environ["NUMPY_MADVISE_HUGEPAGE"] = "0"
    try:
        import numpy  # noqa: F401 - read at import
    finally:
        del os.environ["NUMPY_MADVISE_HUGEPAGE"]


def run(args: argparse.Namespace) -> int:
    _import_numpy_without_huge_pages()
    from apf_multi.bag.analysis import analyze_bag, write_run_plots
    from apf_multi.fleet.fleetfile import load_scenario_or_fleet_config

    scenario = load_scenario_or_fleet_config(args.scenario) if args.scenario else None
    bags = [args.bag] + ([args.compare] if args.compare else [])
    analyses = [analyze_bag(bag, scenario) for bag in bags]
    for a in analyses:
        for note in a.notes:
            print(f"apf-multi analyze: {a.run.path}: note: {one_line(note)}", file=sys.stderr)
    if args.json:
        for a in analyses:
            json.dump(a.summary, sys.stdout)
            sys.stdout.write("\n")
    else:
        for k, a in enumerate(analyses):
            if len(analyses) > 1:
                print(("" if k == 0 else "\n") + f"== {a.run.path}")
            print_summary(a.summary)
    sys.stdout.flush()
    if args.plots:
        try:
            written = write_run_plots(analyses, args.plots)
        except OSError as exc:
            print(error_line(f"--plots {args.plots}: cannot be written "
                             f"({exc.strerror or exc})"), file=sys.stderr)
            return EXIT_BAD_INPUT
        for path in written:
            print(f"apf-multi analyze: wrote {path}", file=sys.stderr)
    return 0
