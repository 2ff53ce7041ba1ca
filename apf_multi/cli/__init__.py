"""``apf-multi``: the command line, a layer over typed library functions (rosbags' way:
``cli`` -> commands -> library).

Each sub-command is a module here with ``add_arguments(parser)`` and ``run(args) -> int``
(set as the parser's ``func``); this package owns argparse and printing, the library never
sees a ``Namespace`` and never prints. Every sub-command reports a bad input as ONE line on
stderr (``apf-multi: error: ...``) and exits with status 2, never with a traceback.

Only the sub-command being run is imported and given its arguments: the others are listed
(name and help line, so ``apf-multi --help`` and argparse's errors are as with every parser
built) but not built, which keeps a command's start-up to its own imports.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable, Sequence

from apf_multi.cli.output import EXIT_BAD_INPUT, error_line
from apf_multi.errors import UsageError

COMMANDS: dict[str, str] = {  # sub-command (module apf_multi.cli.NAME): its help line
    "run": "run a scenario headless (no ROS) and print its summary",
    "analyze": "summarise a recorded bag (and plot it)",
    "bag": "bag maintenance",
    "scenario": "generate a scenario of a family (YAML on stdout)",
    "sweep": "run a family over many seeds and strategies",
    "replay": "publish a bag back onto the ROS graph with /clock",
}


def _chosen(argv: Sequence[str]) -> str | None:
    """The sub-command argparse will pick: the first argument that is not an option (the
    top-level parser has no option taking a value)."""
    return next((a for a in argv if not a.startswith("-")), None)


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The parser; with ``argv``, only the sub-command it names gets its arguments."""
    parser = argparse.ArgumentParser(
        prog="apf-multi", description="run scenarios headless, analyse and repair bags, "
        "replay them")
    sub = parser.add_subparsers(dest="command", required=True)
    chosen = None if argv is None else _chosen(argv)
    for name, help_line in COMMANDS.items():
        p = sub.add_parser(name, help=help_line)
        p.set_defaults(parser=p)  # its own usage line for what it refuses
        if argv is None or name == chosen:
            importlib.import_module(f"apf_multi.cli.{name}").add_arguments(p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    args, extra = parser.parse_known_args(argv)
    if extra and not getattr(args, "accepts_ros_args", False):
        args.parser.error(f"unrecognized arguments: {' '.join(extra)}")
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


__all__ = ["COMMANDS", "build_parser", "main"]
