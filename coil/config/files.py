"""Reading a file of settings: a ``--config`` file (JSON, TOML or YAML) or a run's config.json."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from coil.errors import CoilError, ConfigError
from coil.io import BoundedYamlLoader, parse_json_bounded, parse_toml_bounded, parse_yaml_bounded

#: The largest ``--config`` file read: settings are a few KiB, so a bigger file is a mistake.
MAX_CONFIG_BYTES = 1 << 20


def read_config_file(path: str | Path) -> dict[str, Any]:
    """The JSON (or, for ``.toml``, TOML; for ``.yaml``/``.yml``, YAML) object of a ``--config``
    file or a run's ``config.json``, unconverted.

    Not :func:`coil.io.read_json_object`: a file of settings is read at most
    :data:`MAX_CONFIG_BYTES` (``--config /dev/zero`` is not read to the end), in three formats,
    and its errors are :class:`ConfigError` lines about settings, not about a damaged run file.
    """
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{path} is a directory; expected a JSON file of settings")
    try:
        with path.open("rb") as f:
            raw = f.read(MAX_CONFIG_BYTES + 1)
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such configuration file") from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError(
            f"{path}: larger than {MAX_CONFIG_BYTES // 1024} KiB; a file of settings is a few "
            "KiB (is this the right file?)"
        )
    try:
        text = raw.decode()
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a text (JSON) file") from None
    try:  # coil.io's limits: nesting, duplicate keys, integer range, YAML without aliases
        if path.suffix.lower() in (".yaml", ".yml"):
            return _yaml_object(text, path)
        if path.suffix.lower() == ".toml":
            return parse_toml_bounded(text, str(path))
        data = parse_json_bounded(text, str(path))
    except ConfigError:
        raise
    except CoilError as exc:
        raise ConfigError(str(exc)) from None
    return _settings_mapping(data, path, "a JSON object")


def _settings_mapping(data: Any, path: Path, expected: str) -> dict[str, Any]:
    """``data`` if a file's top level is a mapping of settings, else one line naming the file."""
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected {expected} of settings, got a {type(data).__name__}")
    return data


_YAML11_TAGS = ("tag:yaml.org,2002:bool", "tag:yaml.org,2002:float")


class _Yaml12Loader(BoundedYamlLoader):
    """PyYAML's safe loader with YAML 1.2 core-schema plain scalars.

    PyYAML implements YAML 1.1, where ``compile: off`` is the bool ``False`` (not the setting's
    ``"off"``) and ``1e-6`` is a string (no dot); here only true/false are bools and every
    number JSON spells is a number, so a file means what its JSON twin means.
    """

    yaml_implicit_resolvers = {
        first: [(tag, rx) for tag, rx in resolvers if tag not in _YAML11_TAGS]
        for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
    }


_Yaml12Loader.add_implicit_resolver(
    "tag:yaml.org,2002:bool", re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$"), list("tTfF")
)
_Yaml12Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
               r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"),
    list("-+0123456789."),
)  # fmt: skip


def _yaml_object(text: str, path: Path) -> dict[str, Any]:
    """A YAML file's mapping of settings, its plain scalars read as YAML 1.2's core schema."""
    data = parse_yaml_bounded(text, str(path), _Yaml12Loader)
    return _settings_mapping(data, path, "a YAML mapping")
