"""Settings from strings and nested dicts: ``--set`` pairs, their coercion, and jsonargparse.

Parsing comes from **jsonargparse** (chosen over tyro): it is argparse underneath, so it fits
the existing ``coil`` sub-commands, and with ``exit_on_error=False`` it raises an exception we
turn into coil's one-line errors, where tyro prints its own multi-line report and exits; its
nested keys are our dotted keys with underscores kept (``--sac.batch_size``, what
``--set sac.batch_size=...`` already said; tyro hyphenates and takes lists as several tokens);
and it loads whole nested dicts (``parse_object``, for config.json files). ``--set a.b=c`` is
translated onto its ``--a.b c`` arguments, in its (YAML) spelling of values.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import re
import types
import typing
import warnings
from typing import Any, TypeVar

from jsonargparse import ArgumentError, ArgumentParser

from coil.config.keys import set_nested, settings
from coil.errors import CoilError, ConfigError, quote
from coil.io import limit, parse_yaml_bounded

C = TypeVar("C")
_PLAIN = (bool, int, float, str)


def parse_set_arguments(pairs: list[str] | None) -> dict[str, str]:
    """``["a.b=1", ...]`` (repeated ``--set``) → ``{"a.b": "1", ...}``."""
    out = {}
    for pair in pairs or []:
        key, sep, value = pair.partition("=")
        if not sep:
            raise ConfigError(f"--set expects key=value, got {pair!r}")
        out[key.strip()] = value.strip()
    return out


def parse_settings(config: C, flat: dict[str, Any]) -> C:
    """A new config: ``config`` with the dotted settings ``flat`` applied. A string is read as
    on the command line (``"true"``, ``"none"``, ``"64,64"``, ``"1e5"``) unless the setting is
    a string; other values are taken as they are. An unknown key lists the valid ones; a value
    of the wrong type is one line naming key, type and value."""
    known = settings(type(config))
    for key in flat:
        if key not in known:
            raise ConfigError(f"unknown configuration key {key!r}; valid keys: {', '.join(known)}")
    base = dataclasses.asdict(config)
    argv: list[str] = []
    for key, value in flat.items():
        hint = known[key].type
        if isinstance(value, str) and hint is not str:
            _check_bounded(key, value)
            argv += [f"--cfg.{key}", _cli_value(value, hint)]
        else:
            set_nested(base, key, value)
    parser = _parser(type(config))
    try:
        ns = parser.parse_object({"cfg": base})
        if argv:
            ns = parser.parse_args(argv, namespace=ns)
        # jsonargparse before 4.49 (the floor is 4.40) names it instantiate_classes
        instantiate = getattr(parser, "instantiate", None) or parser.instantiate_classes
        return instantiate(ns).cfg
    except ArgumentError as exc:
        raise _type_error(str(exc), flat, known) from None
    except (TypeError, ValueError) as exc:  # a component config's own check
        raise ConfigError(" ".join(str(exc).split())) from None


def _check_bounded(key: str, text: str) -> None:
    """Refuse a ``--set`` value that the library's YAML reading would expand without bound:
    longer than ``COIL_MAX_TEXT_BYTES``, nested deeper than ``COIL_MAX_DEPTH``, an alias, a
    5 000-digit integer. Other YAML errors are left to the library (it reads them as strings)."""
    if len(text) > limit("TEXT_BYTES"):
        raise ConfigError(f"{key}: a value of {len(text):,} characters is longer than allowed")
    try:
        parse_yaml_bounded(text, key)
    except ConfigError:
        raise
    except CoilError as exc:
        if "not valid YAML" not in str(exc):
            raise ConfigError(str(exc)) from None


@functools.cache
def _parser(cls: type) -> ArgumentParser:
    """The jsonargparse parser of ``cls`` under ``cfg`` (built once)."""
    parser = ArgumentParser(exit_on_error=False, prog="coil")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        parser.add_class_arguments(cls, "cfg", as_group=True)
    return parser


def _type_error(message: str, given: dict[str, Any], known: dict) -> ConfigError:
    """The library's (multi-line) error as coil's one line: key, expected type, value."""
    match = re.search(r'key "cfg\.([\w.]+)"', message)
    if match and match.group(1) in given:
        key = match.group(1)
        return ConfigError(f"{key}: expected {describe(known[key].type)}, got {quote(given[key])}")
    return ConfigError(f"invalid settings: {' '.join(message.split())[:300]}")


def describe(hint: Any) -> str:
    """A type in words: ``int or none``, ``a list of float, float``, ``true or false``."""
    if hint is bool:
        return "true or false"
    if hint in _PLAIN:
        return hint.__name__
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        rest = [a for a in args if a is not type(None)]
        return f"{describe(rest[0])} or none"
    if origin is tuple:
        return "a list of " + ", ".join(describe(a) for a in args if a is not Ellipsis)
    return str(hint)


def _cli_value(text: str, hint: Any) -> str:
    """A ``--set`` string in the library's (YAML) spelling: none → null, 1e5 → 100000 for an
    integer, 64,64 → [64,64] for a list, yes/on/1 → true for a flag."""
    text = text.strip()
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if text.lower() in ("none", "null"):
            return "null"
        hint = next(a for a in args if a is not type(None))
        origin = typing.get_origin(hint)
    if hint is bool:
        low = text.lower()
        if low in ("true", "1", "yes", "on"):
            return "true"
        if low in ("false", "0", "no", "off"):
            return "false"
        return json.dumps(text)  # a string: refused as not a bool
    if hint is int:
        try:
            number = float(text)  # accepts "1e5" and "100_000"
        except ValueError:
            return json.dumps(text)
        return str(int(number)) if number.is_integer() else text
    if origin is tuple and not text.startswith("["):
        items = [v.strip() for v in text.replace("(", "").replace(")", "").split(",")]
        return "[" + ",".join(v for v in items if v) + "]"
    return text
