"""Argument types and options shared by every ``coil`` command (one definition each)."""

from __future__ import annotations

import argparse
from typing import Any

from coil.config import MAX_SEED


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} is not allowed; expected an integer ≥ 1")
    return value


def seed_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(
            f"{value} is not allowed; expected an integer in [0, {MAX_SEED}]"
        )
    return value


#: ``--unverified`` on the commands that read a finished run.
UNVERIFIED_HELP = (
    "read a run without a manifest (from before coil wrote them, or damaged), with a warning: "
    "its files cannot be verified"
)


def add_unverified(p: argparse.ArgumentParser, help: str = UNVERIFIED_HELP) -> None:
    """``--unverified``: :func:`coil.cli.main` accepts unverified runs while the command runs."""
    p.add_argument("--unverified", action="store_true", help=help)


def add_device(
    p: argparse.ArgumentParser, help: str | None = None, default: str | None = None
) -> None:
    """``--device``: checked (:func:`coil.config.check_device`) when the command runs, so a
    missing CUDA is one line naming the option."""
    p.add_argument("--device", default=default, help=help)


def add_morphology(p: argparse.ArgumentParser, help: str) -> None:
    """``--morphology NAME=VALUE,...``: a body, parsed by the task's morphology space."""
    p.add_argument("--morphology", default=None, metavar="NAME=VALUE,...", help=help)


def add_no_progress(p: argparse.ArgumentParser, help: str | None = None) -> None:
    """``--no-progress``: the run prints no progress bar."""
    p.add_argument("--no-progress", action="store_true", help=help)


def keywords(args: argparse.Namespace, *names: str, **renamed: str) -> dict[str, Any]:
    """Options of ``args`` as keyword arguments of the function a command calls: each of
    ``names`` under its own name, each ``keyword=option`` of ``renamed`` under ``keyword``."""
    return {
        **{n: getattr(args, n) for n in names},
        **{k: getattr(args, o) for k, o in renamed.items()},
    }
