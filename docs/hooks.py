"""Generated parts of the documentation: the settings reference, the methods and tasks tables.

Used three ways, so that none of them can drift from the code:

- as a MkDocs hook (``mkdocs.yml``: ``hooks``): a page line ``<!-- generated: NAME -->`` is
  replaced by the table ``NAME`` at build time (``settings``, ``methods``, ``tasks``);
- by the tests (``tests/test_docs_site.py``, ``tests/test_readme.py``), which compare README.md's
  tables and the built settings page with the registries and the config schema;
- as a script: ``python docs/hooks.py`` rewrites the tables between
  ``<!-- generated: NAME -->`` and ``<!-- /generated -->`` in README.md (after adding a method or
  a task, run it and commit README.md).
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
MARKER = re.compile(r"^<!-- generated: (\w+) -->$", re.M)
BLOCK = re.compile(r"(<!-- generated: (\w+) -->\n)(.*?)(<!-- /generated -->)", re.S)


def _cell(text: Any) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def methods_table() -> str:
    """Every named method (``coil.tasks.METHODS``): rewarder, optimiser, whether it adapts."""
    from coil.tasks import METHODS

    rows = [
        "| method | rewarder | optimiser | adapts the body | what it is |",
        "|---|---|---|---|---|",
    ]
    for m in METHODS.values():
        adapts = "yes" if m.adapts_morphology else "no"
        rows.append(
            f"| `{m.name}` | `{m.rewarder}` | `{m.optimizer}` | {adapts} | {_cell(m.description)} |"
        )
    return "\n".join(rows) + "\n"


def tasks_table() -> str:
    """Every built-in task (``coil.tasks.TASKS``): the imitator, the demonstrator, its φ."""
    from coil.tasks import TASKS

    rows = [
        "| task | imitator | demonstrator | markers compared | falls end an episode |",
        "|---|---|---|---|---|",
    ]
    for t in TASKS.values():
        markers = ", ".join(t.markers) if t.markers else "all of the imitator's"
        falls = "yes" if t.absorbing else "no"
        rows.append(f"| `{t.name}` | `{t.env_id}` | {t.demonstrator} | {markers} | {falls} |")
    return "\n".join(rows) + "\n"


def settings_reference() -> str:
    """Every setting of ``RunConfig`` (``coil.config.keys.settings``), by section: its key, type,
    default, rule and description, as ``coil train --help`` gives them."""
    from coil.config.keys import settings
    from coil.config.parse import describe
    from coil.config.schema import RunConfig

    sections: dict[str, list[str]] = {}
    for key, s in settings(RunConfig).items():
        section = key.split(".")[0] if "." in key else "run"
        rule = s.rule.text if s.rule is not None else ""
        row = (
            f"| `{key}` | {_cell(describe(s.type))} | `{_cell(json.dumps(s.default))}` | "
            f"{_cell(rule)} | {_cell(s.help)} |"
        )
        sections.setdefault(section, []).append(row)
    out = []
    for section, rows in sections.items():
        title = "Run" if section == "run" else f"`{section}.*`"
        out += [
            f"### {title}",
            "",
            "| key | type | default | rule | description |",
            "|---|---|---|---|---|",
            *rows,
            "",
        ]
    return "\n".join(out)


GENERATORS = {"settings": settings_reference, "methods": methods_table, "tasks": tasks_table}


def on_page_markdown(markdown: str, **kwargs: Any) -> str:
    """MkDocs hook: each ``<!-- generated: NAME -->`` line becomes the table ``NAME``."""
    return MARKER.sub(lambda m: GENERATORS[m.group(1)](), markdown)


def refresh(text: str) -> str:
    """``text`` with every generated block (marker … ``<!-- /generated -->``) regenerated."""
    return BLOCK.sub(lambda m: m.group(1) + GENERATORS[m.group(2)]() + m.group(4), text)


if __name__ == "__main__":
    readme = ROOT / "README.md"
    old = readme.read_text(encoding="utf-8")
    new = refresh(old)
    if new != old:
        readme.write_text(new, encoding="utf-8")
    print("README.md: " + ("tables regenerated" if new != old else "tables up to date"))
    sys.exit(0)
