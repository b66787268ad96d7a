"""The ``coil`` command line. Each subcommand lives beside the code it drives.

Subcommand modules expose ``add_*_parser(subparsers)`` and set ``func`` on their parser; this file
only assembles them, so ``coil --help`` lists everything and each module stays importable alone.
"""

from __future__ import annotations

import argparse
import os
import sys
import traceback
from collections.abc import Callable, Sequence

from coil.cli.args import positive_int, seed_int


def _add_rollout_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "rollout",
        help="build a robot at a morphology, roll out a random policy, print its markers",
        description="Build each robot (or one) at a random morphology, roll out random actions "
        "and print the marker feature table: a quick check that bodies, physics and "
        "markers work.",
    )
    from coil.robots import ROBOTS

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
    p.set_defaults(func=_run_rollout)


def _run_rollout(args: argparse.Namespace) -> int:
    from coil.envs.rollout import random_rollout_report
    from coil.robots import ROBOTS, robot_entry

    if args.body is not None:
        robot = None if args.robot == "all" else args.robot
        print(random_rollout_report(robot, steps=args.steps, seed=args.seed, body=args.body))
        return 0
    robots = list(ROBOTS) if args.robot == "all" else [robot_entry(args.robot).name]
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
    ("coil.cli.train", "add_experiment_parsers"),  # train, evaluate, imitate
    ("coil.cli.expert", "add_expert_parser"),  # expert train | record
    ("coil.cli.demos", "add_demos_parser"),  # demos mocap | preset | show | baseline
    ("coil.cli.results", "add_plot_parsers"),  # plot, video, sweep
    ("coil.reproduce.spec", "add_reproduce_parser"),  # reproduce
]


def build_parser() -> argparse.ArgumentParser:
    from coil.version import __version__

    parser = _Parser(
        prog="coil",
        description="Co-imitation: learn a robot's morphology and behaviour together from "
        "demonstrations of a differently-bodied demonstrator.",
    )
    parser.add_argument("--version", action="version", version=f"coil {__version__}")
    parser.add_argument(
        "--debug",
        action="store_true",
        help="show the traceback of an error (also: environment variable COIL_DEBUG=1)",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    _add_rollout_parser(subparsers)
    for module, function in SUBCOMMANDS:
        adder = _optional(module, function)
        if adder is not None:
            adder(subparsers)
    return parser


class _Parser(argparse.ArgumentParser):
    """Usage errors as one line (``coil train: error: argument --steps: ...``), status 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {fit_line(message)}\n")


def _debug(args: argparse.Namespace | None) -> bool:
    flag = os.environ.get("COIL_DEBUG", "").strip().lower() not in ("", "0", "false", "no")
    return flag or bool(getattr(args, "debug", False))


#: The longest error line (a message quoting a huge value is cut in its middle).
MAX_LINE = 1000


def _one_line(exc: BaseException) -> str:
    """An exception as one line: its message, whitespace folded, at most :data:`MAX_LINE`
    characters."""
    if isinstance(exc, KeyError) and len(exc.args) == 1:
        text = f"missing key {exc.args[0]!r}"
    elif isinstance(exc, OSError) and exc.strerror:  # no "[Errno 28]" prefix
        name = exc.filename
        text = f"{name}: {exc.strerror}" if name and str(name) not in exc.strerror else exc.strerror
    else:
        text = str(exc)
    return fit_line(text) or type(exc).__name__


def fit_line(text: str) -> str:
    """``text`` with whitespace folded, cut in its middle to at most :data:`MAX_LINE`."""
    size = len(text)
    if size > 4 * MAX_LINE:  # never fold a 100 MB message whole
        text = text[: 2 * MAX_LINE] + " " + text[-MAX_LINE:]
    line = " ".join(text.split())
    if len(line) > MAX_LINE:
        line = f"{line[: MAX_LINE - 200]} …[a message of {size:,} characters, cut]… {line[-150:]}"
    return line


def expected_failure(exc: BaseException) -> bool:
    """Failures of input and environment (reported in one line), as opposed to bugs."""
    from coil.errors import CoilError

    if isinstance(exc, CoilError | ValueError | FileNotFoundError | FileExistsError):
        return True
    if isinstance(exc, OSError):  # permissions, full disk, not a directory, ...
        return True
    return isinstance(exc, KeyError)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``coil``; expected failures are one line on stderr and status 2 (``--debug`` or
    ``COIL_DEBUG=1`` adds the traceback), anything else is reported as a bug with its
    traceback (status 1)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, usage errors
        return int(exc.code or 0) if not isinstance(exc.code, str) else 2
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    name = f"coil {args.command}"
    from coil.runs.manifest import accepting_unverified

    try:
        with accepting_unverified(getattr(args, "unverified", False)):  # --unverified
            return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if not expected_failure(exc):
            traceback.print_exc()
            print(
                f"{name}: internal error (a bug in coil, please report it with the traceback "
                f"above): {type(exc).__name__}: {_one_line(exc)}",
                file=sys.stderr,
            )
            return 1
        if _debug(args):
            traceback.print_exc()
        print(f"{name}: error: {_one_line(exc)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
