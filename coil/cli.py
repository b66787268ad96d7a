"""The ``coil`` command line. Each subcommand lives beside the code it drives.

Subcommand modules expose ``add_*_parser(subparsers)`` and set ``func`` on their parser; this file
only assembles them, so ``coil --help`` lists everything and each module stays importable alone.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence


def _add_rollout_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "rollout",
        help="build a robot at a morphology, roll out a random policy, print its markers",
        description="Build each robot (or one) at a random morphology, roll out random actions "
        "and print the marker feature table: a quick check that bodies, physics and "
        "markers work.",
    )
    p.add_argument("--robot", choices=["cheetah3", "cheetah2", "humanoid", "all"], default="all")
    p.add_argument("--steps", type=int, default=200, help="environment steps per robot")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_run_rollout)


def _run_rollout(args: argparse.Namespace) -> int:
    from coil.envs.rollout import random_rollout_report

    robots = ["cheetah3", "cheetah2", "humanoid"] if args.robot == "all" else [args.robot]
    for robot in robots:
        print(random_rollout_report(robot, steps=args.steps, seed=args.seed))
    return 0


def _optional(module: str, function: str) -> Callable | None:
    """Load a subcommand adder if its module is present (optional parts fail loudly later)."""
    import importlib

    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name and (module == exc.name or module.startswith(exc.name + ".")):
            return None  # that part of coil is not installed in this build
        raise
    return getattr(mod, function)


SUBCOMMANDS = [
    ("coil.experiment.cli", "add_experiment_parsers"),  # train, evaluate, imitate
    ("coil.rl.expert_cli", "add_expert_parser"),  # expert train | record
    ("coil.cli_demos", "add_demos_parser"),  # demos mocap | preset | show | baseline
    ("coil.experiment.plots_cli", "add_plot_parsers"),  # plot, video, sweep
]


def build_parser() -> argparse.ArgumentParser:
    from coil import __version__

    parser = argparse.ArgumentParser(
        prog="coil",
        description="Co-imitation: learn a robot's morphology and behaviour together from "
        "demonstrations of a differently-bodied demonstrator.",
    )
    parser.add_argument("--version", action="version", version=f"coil {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    _add_rollout_parser(subparsers)
    for module, function in SUBCOMMANDS:
        adder = _optional(module, function)
        if adder is not None:
            adder(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError, KeyError) as exc:
        print(f"coil {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
