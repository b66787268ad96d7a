"""The settings list of ``coil train --help``: every key with its type, default and help."""

from __future__ import annotations

import json
import re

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
    return plain("\n".join(lines))


def plain(text: str) -> str:
    """Docstring text as ``--help`` shows it: reST roles (``:mod:`coil.x```) and literal
    quotes (````x````) dropped, so a terminal shows the words, not the markup."""
    text = re.sub(r":(?:mod|func|class|meth|data|attr):`~?([^`]+)`", r"\1", text)
    return text.replace("``", "")
