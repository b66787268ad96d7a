"""The body-file key reference lives in the documentation (``docs/robots.md``), not in a
docstring: every key the body-file reader accepts (``coil.robots.mjcf``'s key sets) is in it,
so a new key fails here until it is documented."""

from __future__ import annotations

import re
from pathlib import Path

from coil.robots import mjcf

ROOT = Path(__file__).resolve().parents[1]


def _reference() -> str:
    page = (ROOT / "docs" / "robots.md").read_text(encoding="utf-8")
    return page.split("### Body file reference", 1)[1].split("\n### ", 1)[0]


def test_every_body_file_key_is_in_the_reference():
    reference = _reference()
    key_sets = {name: value for name, value in vars(mjcf).items() if name.endswith("_KEYS")}
    assert {"_TOP_KEYS", "_PARAM_KEYS", "_TASK_KEYS", "_HEALTHY_KEYS"} <= set(key_sets)
    missing = [
        f"{name}: {key}"
        for name, keys in key_sets.items()
        for key in sorted(keys)
        if not re.search(rf"(^|[\[\s.]){re.escape(key)}( =|\]|\.)", reference, re.M)
    ]
    assert not missing, "document these body-file keys in docs/robots.md: " + ", ".join(missing)


def test_the_reference_is_not_in_the_docstring():
    assert "[parameters." not in (mjcf.__doc__ or "")
    assert "docs/robots.md" in (mjcf.__doc__ or "")
