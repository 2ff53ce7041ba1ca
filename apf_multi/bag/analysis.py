"""Bag analysis: the summary of a recorded run, computed with the same function as the
headless run (:func:`apf_multi.core.metrics.summarize`), so keys and meanings agree.

:func:`analyze_bag` reads one bag (:func:`apf_multi.bag.run.read_run`) and returns an
:class:`Analysis` (the rebuilt run, its summary, the notes to show). Only ``wall_time``
differs in meaning from ``apf-multi run``: here it is the time spent analysing the bag
(opening, reading, decoding, summarising; plots excluded). The summary's ``sources`` says
where each input came from (the bag, the scenario file, nowhere). :func:`write_run_plots`
draws analyses (:mod:`apf_multi.bag.plots`). Nothing here prints; the command line
(:mod:`apf_multi.cli.analyze`) does.
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from apf_multi.bag.run import RecordedRun, read_run, summarize_run
from apf_multi.core.scenario import Scenario
from apf_multi.fleet.fleetfile import FleetConfig


@dataclass
class Analysis:
    """One analysed bag."""

    run: RecordedRun
    summary: dict[str, Any]

    def __iter__(self) -> Iterator[Any]:
        """``run, summary = analyze_bag(...)`` unpacks."""
        return iter((self.run, self.summary))

    @property
    def notes(self) -> list[str]:
        return self.run.notes

    @property
    def label(self) -> str:
        path = self.run.path
        name = path.name[:-len(path.suffix)] if path.suffix else path.name
        sup = self.summary["supervisor"]
        return f"{name} (supervisor {'unknown' if sup is None else 'on' if sup else 'off'})"


def analyze_bag(path: str | Path, scenario: Scenario | FleetConfig | None = None,
                progress: bool | None = None) -> Analysis:
    """Read one bag and summarise it; ``wall_time`` = seconds this took."""
    began = time.perf_counter()
    run = read_run(path, scenario, progress=progress)
    summary = summarize_run(run)
    summary["wall_time"] = time.perf_counter() - began
    return Analysis(run, summary)


def write_run_plots(analyses: Sequence[Analysis], out_dir: str | Path) -> list[Path]:
    """The figures of one run (or two side by side) in ``out_dir``; returns the files."""
    from apf_multi.bag.plots import RunView, write_plots

    views: list[RunView] = []
    for a in analyses:
        label = a.label
        if any(v.label == label for v in views):
            label += f" #{len(views) + 1}"
        views.append(RunView(label, a.run.trace, a.run.scenario, a.run.goals, a.summary))
    return [Path(info.path) for info in write_plots(views, out_dir)]
