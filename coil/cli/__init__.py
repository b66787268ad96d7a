"""The ``coil`` command line: assembles the commands' parsers and runs one.

Each command group is a module of this package whose ``add_*_parser(subparsers)`` adds its
parsers and sets ``func(args) -> int`` on them; :data:`COMMANDS` lists them in the order
``coil --help`` shows them. Failures are reported by :mod:`coil.cli.failures`.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
from collections.abc import Sequence

import coil.version
from coil.cli.failures import fit_line, report_failure
from coil.runs.manifest import accepting_unverified

#: (module, the function adding its parsers), in the order of ``coil --help``.
COMMANDS = [
    ("coil.cli.rollout", "add_rollout_parser"),  # rollout
    ("coil.cli.train", "add_train_parsers"),  # train, imitate
    ("coil.cli.evaluate", "add_evaluate_parser"),  # evaluate
    ("coil.cli.demo", "add_demo_parser"),  # demo
    ("coil.cli.expert", "add_expert_parser"),  # expert train | record
    ("coil.cli.demos", "add_demos_parser"),  # demos mocap | preset | show | baseline
    ("coil.cli.results", "add_plot_parsers"),  # plot, video, sweep
    ("coil.cli.reproduce", "add_reproduce_parser"),  # reproduce
]


class _Parser(argparse.ArgumentParser):
    """Usage errors as one line (``coil train: error: argument --steps: ...``), status 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {fit_line(message)}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="coil",
        description="Co-imitation: learn a robot's morphology and behaviour together from "
        "demonstrations of a differently-bodied demonstrator.",
    )
    parser.add_argument("--version", action="version", version=f"coil {coil.version.__version__}")
    parser.add_argument(
        "--debug",
        action="store_true",
        help="show the traceback of an error (also: environment variable COIL_DEBUG=1)",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module, adder in COMMANDS:
        getattr(importlib.import_module(module), adder)(subparsers)
    return parser


def _debug(args: argparse.Namespace) -> bool:
    flag = os.environ.get("COIL_DEBUG", "").strip().lower() not in ("", "0", "false", "no")
    return flag or bool(getattr(args, "debug", False))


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
    previous = _on_sigterm()
    try:
        with accepting_unverified(getattr(args, "unverified", False)):  # --unverified
            return int(args.func(args) or 0)
    except Terminated:
        print(f"{name}: terminated (SIGTERM)", file=sys.stderr)
        return 128 + signal.SIGTERM
    except KeyboardInterrupt:
        print(f"{name}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        return report_failure(name, exc, _debug(args))
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


class Terminated(KeyboardInterrupt):
    """SIGTERM (a scheduler's stop, ``docker stop``), raised where the process is so that it
    unwinds as Ctrl-C does: files closed, the run's lock released, then one line."""


def _raise_terminated(signum: int, frame: object) -> None:
    raise Terminated


def _on_sigterm() -> object:
    """Turn SIGTERM into :class:`Terminated` for this command; the previous handler, to put
    back (None where no handler can be set: not the main thread)."""
    try:
        return signal.signal(signal.SIGTERM, _raise_terminated)
    except ValueError:  # signal only works in the main thread
        return None
