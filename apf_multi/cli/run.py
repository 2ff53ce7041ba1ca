"""``apf-multi run SCENARIO [--no-supervisor|--supervisor] [--json] [--trace FILE] [--bag DIR]``.

The summary is printed first; then the outputs are written, and an output that cannot be
written is one error line naming it (exit 2): what ran is never lost to a bad path.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING

from apf_multi.cli.output import EXIT_BAD_INPUT, error_line, one_line, print_summary
from apf_multi.errors import UsageError

if TYPE_CHECKING:
    from apf_multi.core.scenario import Scenario


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario YAML file (or a fleet file: its scenario, in "
                   "the fleet frame; the fleet: section is the ROS nodes' wiring)")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--no-supervisor", dest="supervisor", action="store_false", default=None,
                       help="switch the master supervisor off")
    group.add_argument("--supervisor", dest="supervisor", action="store_true",
                       help="switch the master supervisor on")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--trace", metavar="FILE", help="write every step (.npz, or CSV otherwise)")
    p.add_argument("--bag", metavar="DIR", help="also write the run as a rosbag2 MCAP bag")
    p.set_defaults(func=run)


def load_with_warnings(path: str) -> Scenario:
    """The scenario, its load-time warnings (why it cannot succeed) said once each on
    stderr as ``apf-multi: warning: ...``."""
    import warnings

    from apf_multi.core.feasibility import ScenarioWarning
    from apf_multi.fleet.fleetfile import load_scenario_or_fleet

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ScenarioWarning)
        scenario = load_scenario_or_fleet(path)
    for message in scenario.warnings:
        print(f"apf-multi: warning: {one_line(f'{path}: {message}')}", file=sys.stderr)
    return scenario


def run(args: argparse.Namespace) -> int:
    from apf_multi.core.runner import run as run_scenario
    scenario = load_with_warnings(args.scenario)
    result = run_scenario(scenario, supervisor=args.supervisor)
    summary = result.summary().to_dict()
    if args.json:
        json.dump(summary, sys.stdout)
        sys.stdout.write("\n")
    else:
        print_summary(summary)
    sys.stdout.flush()
    failed = False
    if args.trace:
        try:
            result.trace.save(args.trace)
        except OSError as exc:
            print(error_line(f"--trace {args.trace}: cannot be written "
                             f"({exc.strerror or exc})"), file=sys.stderr)
            failed = True
    if args.bag:
        from apf_multi.bag.headless import write_run_bag

        try:
            path = write_run_bag(result, args.bag)
        except UsageError as exc:
            print(error_line(f"--bag {args.bag}: {exc}"), file=sys.stderr)
            failed = True
        except OSError as exc:
            print(error_line(f"--bag {args.bag}: cannot be written ({exc.strerror or exc})"),
                  file=sys.stderr)
            failed = True
        else:
            print(f"bag written to {path}", file=sys.stderr)
    return EXIT_BAD_INPUT if failed else 0
