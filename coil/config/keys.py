"""The dotted keys of a config tree (``sac.batch_size``): each setting's type, default, help and
rule, read once from the dataclasses; and nested ↔ flat dicts of settings.

A field's help is its ``help`` metadata (:func:`coil.config.validate.setting`), else its line in
its class's ``Args:``/``Attributes:`` docstring, else in that of the class the parent field's
``docs`` metadata names (a component section's options are described by the component). Its
rule is its ``rule`` metadata, or the parent field's ``rules`` entry (for ``sac``, a section
declared outside this package).
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import typing
from dataclasses import dataclass
from typing import Any

import docstring_parser


@dataclass(frozen=True)
class Setting:
    """One settable key of a config."""

    key: str
    type: Any
    default: Any
    help: str
    rule: Any  # a coil.config.validate.Rule, or None


@functools.cache
def settings(cls: type) -> dict[str, Setting]:
    """Dotted key → :class:`Setting` for every leaf of the dataclass tree ``cls``, in order."""
    out: dict[str, Setting] = {}
    _walk(cls, "", None, out)
    return out


def _walk(cls: type, prefix: str, parent: Any, out: dict[str, Setting]) -> None:
    hints = typing.get_type_hints(cls)
    docs = field_docs(parent.metadata.get("docs"), cls) if parent else field_docs(cls)
    rules = parent.metadata.get("rules", {}) if parent else {}
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        if dataclasses.is_dataclass(hint):
            _walk(hint, f"{prefix}{f.name}.", f, out)
            continue
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        help_ = f.metadata.get("help") or docs.get(f.name, "")
        rule = f.metadata.get("rule", rules.get(f.name))
        out[prefix + f.name] = Setting(prefix + f.name, hint, default, help_, rule)


def field_docs(*sources: type | None) -> dict[str, str]:
    """``name: description`` of the ``Args:``/``Attributes:`` of the ``sources``' docstrings
    (``a, b: ...`` describes both; a later source wins)."""
    out: dict[str, str] = {}
    for source in sources:
        for p in docstring_parser.parse(inspect.getdoc(source) or "").params if source else ():
            for name in p.arg_name.split(","):
                out[name.strip()] = " ".join((p.description or "").split())
    return out


def get(config: Any, key: str) -> Any:
    """The value of dotted ``key`` in ``config``."""
    for part in key.split("."):
        config = getattr(config, part)
    return config


def nest(flat: dict[str, Any]) -> dict[str, Any]:
    """``{"a.b": 1}`` → ``{"a": {"b": 1}}``."""
    out: dict[str, Any] = {}
    for key, value in flat.items():
        set_nested(out, key, value)
    return out


def set_nested(d: dict[str, Any], key: str, value: Any) -> None:
    """Set dotted ``key`` in the nested dict ``d`` (a non-dict on the way is replaced)."""
    parts = key.split(".")
    for part in parts[:-1]:
        if not isinstance(d.get(part), dict):
            d[part] = {}
        d = d[part]
    d[parts[-1]] = value


def flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": 1}}`` → ``{"a.b": 1}``."""
    out: dict[str, Any] = {}
    for key, value in d.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, name + "."))
        else:
            out[name] = value
    return out
