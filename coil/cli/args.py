"""Argument types and options shared by every ``coil`` command (one definition each)."""

from __future__ import annotations

import argparse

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


def add_unverified(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--unverified",
        action="store_true",
        help="read a run without a manifest (from before coil wrote them, or damaged), with a "
        "warning: its files cannot be verified",
    )
