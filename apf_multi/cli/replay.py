"""``apf-multi replay BAG [--rate R] [--wait-for TOPIC ...] [--wait-timeout S] [--quiet]``:
the ``replay`` executable's arguments (:func:`apf_multi.nodes.replay.add_arguments`), parsed
once, then :func:`apf_multi.nodes.replay.replay_bag`. ``--ros-args ...`` go to rclpy."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    from apf_multi.nodes.replay import add_arguments

    add_arguments(p)
    p.set_defaults(func=run, accepts_ros_args=True)


def run(args: argparse.Namespace) -> int:
    from apf_multi.nodes.replay import options_from, replay_bag

    return replay_bag(options_from(args), list(args.ros_args))
