"""``apf-multi``: the command line, a layer over typed library functions (rosbags' way:
``cli`` -> commands -> library).

Each sub-command is a module here with ``add_parser(subparsers)`` and ``run(args) -> int``;
this package owns argparse and printing, the library never sees a ``Namespace`` and never
prints. Every sub-command reports a bad input as ONE line on stderr (``apf-multi: error:
...``) and exits with status 2, never with a traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from apf_multi.cli import analyze, bag, replay, run, scenario, sweep
from apf_multi.cli.output import EXIT_BAD_INPUT, error_line
from apf_multi.errors import UsageError

COMMANDS = (run, analyze, bag, scenario, sweep, replay)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="apf-multi", description="run scenarios headless, analyse and repair bags, "
        "replay them")
    sub = parser.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra and not getattr(args, "accepts_ros_args", False):
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    args.ros_args = extra
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except UsageError as exc:
        print(error_line(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 0


__all__ = ["build_parser", "main"]
