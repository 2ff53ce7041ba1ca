"""``apf-multi scenario FAMILY [--n N] [--seed S] [--strategy X]``: a generated scenario
file on stdout (:mod:`apf_multi.core.families`)."""

from __future__ import annotations

import argparse
import sys
from typing import Any


def add_parser(sub: Any) -> None:
    p = sub.add_parser("scenario", help="generate a scenario of a family (YAML on stdout)")
    from apf_multi.core.families import FAMILIES

    p.add_argument("family", help=", ".join(FAMILIES))
    p.add_argument("--n", type=int, default=None, help="number of robots")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--strategy", default=None, help="escape strategy written into the file")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from apf_multi.core import families

    sys.stdout.write(families.scenario_text(args.family, n=args.n, seed=args.seed,
                                            strategy=args.strategy))
    return 0
