"""``apf-multi bag repair BAG``: make a bag cut short by SIGKILL readable again."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    bag_sub = p.add_subparsers(dest="bag_command", required=True)
    r = bag_sub.add_parser("repair", help="make a bag cut short by SIGKILL readable again")
    r.add_argument("bag", help="bag folder")
    r.set_defaults(func=repair)


def repair(args: argparse.Namespace) -> int:
    from apf_multi.bag.repair import repair_bag

    print(repair_bag(args.bag).describe())
    return 0
