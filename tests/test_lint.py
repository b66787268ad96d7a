"""The suite fails on a ruff finding: lint (``ruff check``) and layout (``ruff format --check``)
over everything the project writes in Python, with the settings of pyproject.toml."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS_PY = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "docs").glob("*.py"))
CHECKED = ["coil", "tests", "benchmarks", "experiments", *DOCS_PY]


def ruff(*args: str) -> subprocess.CompletedProcess:
    """``ruff ARGS CHECKED`` from the repository root (pyproject.toml's [tool.ruff] applies)."""
    return subprocess.run(
        [sys.executable, "-m", "ruff", *args, *CHECKED],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.mark.parametrize(
    "args",
    [("check", "--no-cache", "--output-format=concise"), ("format", "--check", "--no-cache")],
    ids=["check", "format"],
)
def test_ruff_finds_nothing(args):
    result = ruff(*args)
    assert result.returncode == 0, f"ruff {' '.join(args)}:\n{result.stdout}{result.stderr}"
