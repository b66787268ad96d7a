"""Build each robot (or one) at a random morphology, roll out random actions and print the marker
feature table: a quick check that bodies, physics and markers work."""

from __future__ import annotations

import argparse

from coil.cli.args import positive_int, seed_int
from coil.envs.rollout import random_rollout_report
from coil.robots import ROBOTS, robot_entry


def add_rollout_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "rollout",
        help="build a robot at a morphology, roll out a random policy, print its markers",
        description=__doc__,
    )
    p.add_argument(
        "--robot",
        default="all",
        metavar="ROBOT",
        help=f"one of {', '.join(ROBOTS)}, all (default), or an MJCF file (.xml, "
        "gymnasium:FILE.xml) with --body",
    )
    p.add_argument(
        "--body",
        default=None,
        metavar="BODY.toml",
        help="the body file of a robot given by files (see examples/walker/walker.toml)",
    )
    p.add_argument(
        "--steps", type=positive_int, default=200, help="environment steps per robot (≥ 1)"
    )
    p.add_argument("--seed", type=seed_int, default=0)
    p.set_defaults(func=_rollout)


def _rollout(args: argparse.Namespace) -> int:
    if args.body is not None:
        robot = None if args.robot == "all" else args.robot
        print(random_rollout_report(robot, steps=args.steps, seed=args.seed, body=args.body))
        return 0
    robots = list(ROBOTS) if args.robot == "all" else [robot_entry(args.robot).name]
    for robot in robots:
        print(random_rollout_report(robot, steps=args.steps, seed=args.seed))
    return 0
