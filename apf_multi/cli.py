"""apf-multi: run scenarios headless, analyse and repair bags, replay them.

Every sub-command reports a bad input as one line on stderr and exits with status 2,
never with a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence

from apf_multi.errors import UsageError

EXIT_BAD_INPUT = 2


def _print_summary(summary: dict, out=None) -> None:
    """Human-readable form of a run summary (to ``out``, default the current stdout)."""
    out = sys.stdout if out is None else out
    print(f"scenario {summary['scenario']}  supervisor {'on' if summary['supervisor'] else 'off'}"
          f"  sim {summary['sim_time']:.2f} s  wall {summary['wall_time']:.3f} s", file=out)
    sep = summary["min_separation"]
    print(f"collisions {summary['collisions']}  min separation "
          f"{'n/a' if sep is None else f'{sep:.2f} m'}  local minimum "
          f"{'yes' if summary['local_minimum'] else 'no'}  boosts {summary.get('boosts', 0)}",
          file=out)
    for name, r in summary["robots"].items():
        ttg = ("not reached" if r["time_to_goal"] is None
               else f"reached at {r['time_to_goal']:.2f} s")
        clear = r["min_obstacle_clearance"]
        stuck = ", ".join(f"{a:.1f}-{b:.1f} s" for a, b in r["stuck_intervals"]) or "never"
        print(f"  {name}{' (master)' if r['master'] else ''}: {ttg}, path {r['path_length']:.1f} m,"
              f" final distance {r['final_distance_to_goal']:.2f} m, min clearance "
              f"{'n/a' if clear is None else f'{clear:.2f} m'}, stuck {stuck}", file=out)


def cmd_run(args: argparse.Namespace) -> int:
    from apf_multi.core.runner import run
    from apf_multi.core.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    supervisor = None if args.supervisor is None else args.supervisor
    result = run(scenario, supervisor=supervisor)
    summary = result.summary().to_dict()
    if args.trace:
        result.trace.save(args.trace)
    if args.bag:
        from apf_multi.bag.headless import write_run_bag

        path = write_run_bag(result, args.bag)
        print(f"bag written to {path}", file=sys.stderr)
    if args.json:
        json.dump(summary, sys.stdout)
        sys.stdout.write("\n")
    else:
        _print_summary(summary)
    return 0


def cmd_analyze(args: argparse.Namespace) -> int:
    from apf_multi.bag.analysis import analyze_command

    return analyze_command(args)


def cmd_bag_repair(args: argparse.Namespace) -> int:
    from apf_multi.bag.repair import repair_command

    return repair_command(args)


def cmd_replay(args: argparse.Namespace) -> int:
    from apf_multi.nodes.replay import main as replay_main

    return replay_main([args.bag, *(["--rate", str(args.rate)] if args.rate else [])])


def cmd_scenario(args: argparse.Namespace) -> int:
    from apf_multi.core.families import scenario_command

    return scenario_command(args)


def cmd_sweep(args: argparse.Namespace) -> int:
    from apf_multi.sweep import sweep_command

    return sweep_command(args)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="apf-multi", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="run a scenario headless (no ROS) and print its summary")
    p.add_argument("scenario", help="scenario YAML file")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--no-supervisor", dest="supervisor", action="store_false", default=None,
                       help="switch the master supervisor off")
    group.add_argument("--supervisor", dest="supervisor", action="store_true",
                       help="switch the master supervisor on")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--trace", metavar="FILE", help="write every step (.npz, or CSV otherwise)")
    p.add_argument("--bag", metavar="DIR", help="also write the run as a rosbag2 MCAP bag")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("analyze", help="summarise a recorded bag (and plot it)")
    p.add_argument("bag", help="bag folder or .mcap / .db3 file")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plots", metavar="DIR", help="write PNG figures here")
    p.add_argument("--compare", metavar="BAG2", help="a second bag drawn beside the first")
    p.add_argument("--scenario", metavar="FILE",
                   help="scenario file to use instead of the one the bag carries")
    p.set_defaults(func=cmd_analyze)

    p = sub.add_parser("bag", help="bag maintenance")
    bag_sub = p.add_subparsers(dest="bag_command", required=True)
    r = bag_sub.add_parser("repair", help="make a bag cut short by SIGKILL readable again")
    r.add_argument("bag", help="bag folder")
    r.set_defaults(func=cmd_bag_repair)

    p = sub.add_parser("scenario", help="generate a scenario of a family (YAML on stdout)")
    p.add_argument("family", help="corridor, antipodal, door, utrap or clutter")
    p.add_argument("--n", type=int, default=None, help="number of robots")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--strategy", default=None, help="escape strategy written into the file")
    p.set_defaults(func=cmd_scenario)

    p = sub.add_parser("sweep", help="run a family over many seeds and strategies")
    p.add_argument("family")
    p.add_argument("--strategies", default="none,paper", help="comma-separated, or 'all'")
    p.add_argument("--seeds", type=int, default=100)
    p.add_argument("--n", type=int, default=None, help="number of robots")
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    p.add_argument("--out", required=True, help="results folder (resumes if it exists)")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("replay", help="publish a bag back onto the ROS graph with /clock")
    p.add_argument("bag", help="bag folder")
    p.add_argument("--rate", type=float, default=None, help="playback rate (1.0 = recorded)")
    p.set_defaults(func=cmd_replay)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except UsageError as exc:
        print(f"apf-multi: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
