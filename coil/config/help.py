"""The settings list of ``coil train --help``: every key with its type, default and help."""

from __future__ import annotations

import json

from coil.config.keys import settings
from coil.config.parse import describe
from coil.config.schema import RunConfig


def settings_help() -> str:
    """Every setting with its type, default and description (the field's help, or its class's
    or component's docstring)."""
    lines = [
        "settings (--set KEY=VALUE, repeatable; or the same keys nested in a --config "
        "JSON, TOML or YAML file):"
    ]
    for key, s in settings(RunConfig).items():
        text = f"  {key}={describe(s.type).upper().replace(' ', '_')}  (default "
        lines.append(text + json.dumps(s.default) + ")" + (f"  {s.help}" if s.help else ""))
    return "\n".join(lines)
