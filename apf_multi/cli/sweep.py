"""``apf-multi sweep FAMILY|all --strategies a,b|all --seeds N [--n N] [--workers N] --out DIR``
(:mod:`apf_multi.sweep`)."""

from __future__ import annotations

import argparse
from typing import Any


def add_parser(sub: Any) -> None:
    p = sub.add_parser("sweep", help="run a family over many seeds and strategies")
    p.add_argument("family")
    p.add_argument("--strategies", default="none,paper", help="comma-separated, or 'all'")
    p.add_argument("--seeds", type=int, default=100)
    p.add_argument("--n", type=int, default=None, help="number of robots")
    p.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    p.add_argument("--out", required=True, help="results folder (resumes if it exists)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from apf_multi import sweep

    code: int = sweep.sweep_command(args)
    return code
