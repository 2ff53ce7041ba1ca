"""``apf-multi analyze BAG [--json] [--plots DIR] [--compare BAG2] [--scenario FILE]``.

Reads the run out of a bag (:func:`apf_multi.bag.reader.read_run`) and computes the summary
with the same function as ``apf-multi run`` (:func:`apf_multi.core.metrics.summarize`), so
the keys and their meaning are the same; the numbers of a headless run and of its bag agree.
Only ``wall_time`` differs in meaning: here it is the time spent analysing the bag (opening,
reading, decoding, summarising; plots excluded), not the run's compute time.

``--scenario FILE`` is used when the bag carries no scenario, and overrides the one it
carries otherwise (a note says so when they differ). ``--json`` prints one JSON object per
bag, one per line (two lines with ``--compare``: BAG first). Notes (resampling, goal
overrides) go to stderr. Bad input raises :class:`~apf_multi.errors.BagError`: exit 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from apf_multi.bag.reader import RecordedRun, read_run
from apf_multi.core.metrics import summarize
from apf_multi.core.scenario import Scenario, load_scenario


def analyze_bag(path: str | Path, scenario: Scenario | None = None,
                progress: bool | None = None) -> tuple[RecordedRun, dict[str, Any]]:
    """Read one bag and summarise it; ``wall_time`` = seconds this took."""
    began = time.perf_counter()
    run = read_run(path, scenario, progress=progress)
    summary = summarize(run.trace, run.scenario, run.supervisor, 0.0, goals=run.goals,
                        boosts=run.boosts).to_dict()
    summary["wall_time"] = time.perf_counter() - began
    return run, summary


def _label(run: RecordedRun, summary: dict[str, Any]) -> str:
    name = run.path.name[:-len(run.path.suffix)] if run.path.suffix else run.path.name
    return f"{name} (supervisor {'on' if summary['supervisor'] else 'off'})"


def analyze_command(args: argparse.Namespace) -> int:
    """The ``analyze`` sub-command; returns the exit status (errors raise BagError)."""
    from apf_multi.cli import _print_summary

    scenario_file = getattr(args, "scenario", None)
    scenario = load_scenario(scenario_file) if scenario_file else None
    bags = [args.bag] + ([args.compare] if getattr(args, "compare", None) else [])
    results = [analyze_bag(bag, scenario) for bag in bags]
    for run, _ in results:
        for note in run.notes:
            print(f"apf-multi analyze: {run.path}: note: {note}", file=sys.stderr)
    if getattr(args, "json", False):
        for _, summary in results:
            json.dump(summary, sys.stdout)
            sys.stdout.write("\n")
    else:
        for k, (run, summary) in enumerate(results):
            if len(results) > 1:
                print(("" if k == 0 else "\n") + f"== {run.path}")
            _print_summary(summary, out=sys.stdout)
    plots_dir = getattr(args, "plots", None)
    if plots_dir:
        from apf_multi.bag.plots import RunView, write_plots

        views = []
        for run, summary in results:
            label = _label(run, summary)
            if any(v.label == label for v in views):
                label += f" #{len(views) + 1}"
            views.append(RunView(label, run.trace, run.scenario, run.goals, summary))
        for info in write_plots(views, plots_dir):
            print(f"apf-multi analyze: wrote {info.path}", file=sys.stderr)
    return 0
