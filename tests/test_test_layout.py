"""No test module imports another: what tests share lives in ``tests/helpers.py`` (functions,
constants) and ``tests/conftest.py`` (fixtures), so a test file can be moved, renamed or run
alone without breaking the files that would otherwise lean on it."""

import ast
from pathlib import Path

TESTS = Path(__file__).resolve().parent


def imported_test_modules(path: Path) -> list[str]:
    """``line: module`` for every import (at any depth) of a ``test_*`` module in ``path``."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        elif isinstance(
            node, ast.ImportFrom
        ):  # relative: ``from . import test_x``, ``from .test_x``
            names = [node.module or "", *(alias.name for alias in node.names)]
        else:
            continue
        found += [f"{node.lineno}: {n}" for n in names if n.split(".")[-1].startswith("test_")]
    return found


def test_no_test_module_imports_another_test_module():
    files = [*TESTS.rglob("test_*.py"), *TESTS.rglob("helpers.py"), *TESTS.rglob("conftest.py")]
    offenders = {
        str(p.relative_to(TESTS)): hits for p in sorted(files) if (hits := imported_test_modules(p))
    }
    assert not offenders, f"move what these share into helpers.py or conftest.py: {offenders}"
