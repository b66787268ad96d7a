"""Every ``coil ... --help`` is written for users: no developer docstring text (``add_*_parser``,
``args.func``) and no reST markup (````literal````, ``:mod:`...```) in any command's help."""

from __future__ import annotations

import argparse
from collections.abc import Iterator

from coil.cli import build_parser, main

MARKS = ("``", ":mod:", ":func:", ":class:", ":meth:", ":data:", "args.func", "_parser(")


def _parsers(parser: argparse.ArgumentParser, path: str) -> Iterator[tuple[str, str]]:
    yield path, parser.format_help()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _parsers(sub, f"{path} {name}")


def test_coil_demos_help_is_for_users(capsys):
    assert main(["demos", "--help"]) == 0
    out = capsys.readouterr().out
    assert "demos export FILE --minari NAME" in out
    for mark in ("add_demos_parser", "args.func", "``", ":mod:"):
        assert mark not in out, mark


def test_no_help_shows_developer_text_or_markup():
    found = [
        (path, mark)
        for path, text in _parsers(build_parser(), "coil")
        for mark in MARKS
        if mark in text
    ]
    assert not found, found
