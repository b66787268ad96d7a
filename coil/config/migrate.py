"""Old-format settings onto today's sections.

Files written before the sections were typed (``"optimizer": {...}``,
``"rewarder": {"extra": {...}}``, as in docs/results/*/config.json) meant the selected method's
components: the optimiser's options go to its section, the rewarder's to its section, the
shared ones to ``rewarder`` and ``vae_scaler`` to ``prior``. A key the section lacks lists the
valid ones.
"""

from __future__ import annotations

import json
from collections.abc import Collection
from typing import Any

from coil.config.components import OPTIMIZER_SECTIONS
from coil.errors import ConfigError
from coil.tasks import get_method


def migrate(d: dict[str, Any], method: str, keys: Collection[str]) -> dict[str, Any]:
    """``d`` with its old-format settings moved onto ``method``'s sections (a new dict when
    anything moves); ``keys``: every dotted key of the config."""
    rewarder = d.get("rewarder")
    if "optimizer" not in d and not (isinstance(rewarder, dict) and "extra" in rewarder):
        return d
    d = {k: (dict(v) if isinstance(v, dict) else v) for k, v in d.items()}
    chosen = get_method(method)
    if "optimizer" in d:
        name = chosen.optimizer
        valid = _options(keys, name)
        for key, value in _json_object(d.pop("optimizer"), "optimizer").items():
            if key not in valid:
                raise ConfigError(_not_an_option(key, name, method, valid, keys))
            d.setdefault(name, {})[key] = value
    if isinstance(d.get("rewarder"), dict) and "extra" in d["rewarder"]:
        extra = _json_object(d["rewarder"].pop("extra"), "rewarder.extra")
        _move_rewarder_extra(d, extra, chosen.rewarder, keys)
    return d


def _not_an_option(
    key: str, name: str, method: str, valid: list[str], keys: Collection[str]
) -> str:
    """Why an old-format ``optimizer.KEY`` does not fit ``method``'s optimiser ``name``, and
    the key that sets it for the optimisers that have it (read only by their methods, so one
    file serves every method)."""
    owners = [s for s in OPTIMIZER_SECTIONS if key in _options(keys, s)]
    where = (
        f"; it is an option of {', '.join(owners)}: write it as "
        + " / ".join(f"{s}.{key}" for s in owners)
        + ", which a method without that optimiser ignores"
        if owners
        else ""
    )
    return (
        f"optimizer.{key} is not an option of the {name!r} optimiser; valid: "
        f"{', '.join(valid) or '(none)'} (the optimiser of method {method!r}){where}"
    )


def _move_rewarder_extra(
    d: dict[str, Any], extra: dict[str, Any], name: str, keys: Collection[str]
) -> None:
    own, shared = _options(keys, name), _options(keys, "rewarder")
    for key, value in extra.items():
        if key in own:
            d.setdefault(name, {})[key] = value
        elif key in shared:
            d["rewarder"][key] = value
        elif key == "vae_scaler":
            d.setdefault("prior", {})[key] = value
        else:
            raise ConfigError(
                f"rewarder.extra.{key} is not an option of the {name!r} rewarder; valid: "
                f"{', '.join(own + shared)} (set as {name}.<option> or rewarder.<option>)"
            )


def _options(keys: Collection[str], section: str) -> list[str]:
    """The option names of ``section`` among the dotted ``keys``, in order."""
    return [k.partition(".")[2] for k in keys if k.partition(".")[0] == section and "." in k]


def _json_object(value: Any, key: str) -> dict[str, Any]:
    """A mapping, or a string of a JSON object (as ``--set optimizer={...}`` gives)."""
    if isinstance(value, str):
        try:
            value = json.loads(value)
        except json.JSONDecodeError:
            raise ConfigError(f"{key}: expected a JSON object, got {value!r}") from None
    if not isinstance(value, dict):
        raise ConfigError(f"{key} must be a JSON object, got {value!r}")
    return value
