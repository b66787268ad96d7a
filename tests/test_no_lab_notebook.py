"""The package is not a lab notebook: no issue numbers or dates in ``coil/`` (code, docstrings,
CLI text, generated report titles). Measured results live in the ``docs/results`` reports."""

import re
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "coil"
#: The acceptance check: ``grep -rnE "issue [0-9]+|20[0-9]{2}-[0-9]{2}-[0-9]{2}" coil/``.
LAB_NOTE = re.compile(r"issue [0-9]+|20[0-9]{2}-[0-9]{2}-[0-9]{2}")


def test_no_issue_numbers_or_dates_in_the_package():
    found = []
    for path in sorted(PACKAGE.rglob("*")):
        if not path.is_file() or "__pycache__" in path.parts:
            continue
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue  # binary data (experts, demonstrations)
        found += [
            f"{path.relative_to(PACKAGE.parent)}:{n}: {line.strip()}"
            for n, line in enumerate(text.splitlines(), 1)
            if LAB_NOTE.search(line)
        ]
    assert not found, "issue numbers or dates in coil/:\n" + "\n".join(found)


def test_the_check_finds_what_it_looks_for():
    assert LAB_NOTE.search("Probe episodes (issue 23)")
    assert LAB_NOTE.search("last run 2026-12-17")
    assert not LAB_NOTE.search("150 000 steps, three seeds")
