"""Build each robot (or one) at a random morphology, or one robot at the body --morphology names,
roll out random actions and print the marker feature table: a quick check that bodies, physics
and markers work."""

from __future__ import annotations

import argparse

from coil.cli.args import add_morphology, positive_int, seed_int
from coil.envs.rollout import random_rollout_report
from coil.errors import ConfigError
from coil.robots import ROBOTS, get_robot, robot_entry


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
    add_morphology(
        p,
        "roll out this body instead of a random one (one robot: --robot NAME or --body FILE): "
        "the parameters named take these values, the others their default",
    )
    p.set_defaults(func=_rollout)


def _rollout(args: argparse.Namespace) -> int:
    if args.body is not None:
        robot = None if args.robot == "all" else args.robot
        xi = _morphology(args, robot)
        print(random_rollout_report(robot, args.steps, args.seed, args.body, xi))
        return 0
    robots = list(ROBOTS) if args.robot == "all" else [robot_entry(args.robot).name]
    xi = _morphology(args, robots[0] if len(robots) == 1 else None)
    for robot in robots:
        print(random_rollout_report(robot, steps=args.steps, seed=args.seed, morphology=xi))
    return 0


def _morphology(args: argparse.Namespace, robot: str | None):
    """The body ``--morphology`` names (``None`` without it), parsed by the robot's space."""
    if args.morphology is None:
        return None
    if robot is None and args.body is None:
        raise ConfigError("--morphology needs one robot: --robot NAME or --body FILE.toml")
    return get_robot(robot, args.body).space.parse(args.morphology, "--morphology")
