"""The package's shape: layers that import one way, no circles, no room too big.

The layers, lowest first (docs/architecture.md draws them). A module may import from its own
layer's package and from any lower layer, never from a higher one; imports inside functions
count the same (they hide a dependency, they do not remove it). ``coil`` itself (the package's
``__init__``: the public names, imported on first use) sits above everything.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "coil"

#: lowest first; a module's layer is the longest prefix of its dotted name listed here
LAYERS: tuple[tuple[str, ...], ...] = (
    ("coil.errors", "coil.io", "coil.registry", "coil.version"),
    ("coil.robots",),
    ("coil.markers",),
    ("coil.envs",),
    ("coil.metrics",),
    ("coil.rl",),
    ("coil.imitation",),
    ("coil.morpho",),
    ("coil.demos",),
    ("coil.tasks",),
    ("coil.config",),
    ("coil.runs",),
    ("coil.train",),
    ("coil.results",),
    ("coil.reproduce",),
    ("coil.cli",),
)


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def imports_of(path: Path, known: set[str]) -> set[str]:
    """The coil modules ``path`` imports anywhere in its body (``from a import b`` counts as
    ``a.b`` where that is a module)."""
    found: set[str] = set()
    this = module_name(path)
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("coil")}
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("coil"):
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                found.add(sub if sub in known else node.module)
    found.discard(this)
    return found


def layer(module: str) -> int:
    best, rank = -1, None
    for i, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best:
                best, rank = len(prefix), i
    if module == "coil":
        return len(LAYERS)
    assert rank is not None, f"{module} is in no layer: add it to LAYERS (and the architecture doc)"
    return rank


GRAPH = {m: imports_of(p, set(modules())) for m, p in modules().items()}


@pytest.mark.parametrize("module", sorted(GRAPH))
def test_no_import_from_a_higher_layer(module: str) -> None:
    upward = sorted(
        f"{target} (layer {layer(target)})"
        for target in GRAPH[module]
        if target != "coil" and layer(target) > layer(module)
    )
    assert not upward, f"{module} (layer {layer(module)}) imports upward: {', '.join(upward)}"


def test_only_the_package_facade_imports_coil_itself() -> None:
    """``import coil`` / ``from coil import x`` inside the package would reach the top layer;
    ``__version__`` and ``versions()`` live in :mod:`coil.version`."""
    offenders = sorted(m for m, targets in GRAPH.items() if "coil" in targets and m != "coil")
    assert not offenders, offenders


def test_the_import_graph_has_no_circles() -> None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for target in sorted(GRAPH.get(node, ())):
            if target not in GRAPH:
                continue
            if state.get(target) == 1:
                cycle = stack[stack.index(target) :] + [target]
                pytest.fail("import circle: " + " -> ".join(cycle))
            if target not in state:
                visit(target)
        stack.pop()
        state[node] = 2

    for module in sorted(GRAPH):
        if module not in state and module != "coil":
            visit(module)


def test_no_module_imports_another_modules_private_names() -> None:
    offenders = []
    for module, path in modules().items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("coil"):
                private = [
                    a.name
                    for a in node.names
                    if a.name.startswith("_") and not a.name.endswith("__")  # __version__ is public
                ]
                if private and node.module != module:
                    offenders.append(f"{module}: from {node.module} import {', '.join(private)}")
    assert not offenders, "\n".join(offenders)


def _lines(paths) -> int:
    return sum(len(p.read_text().splitlines()) for p in paths)


def test_no_folder_or_file_holds_more_than_15_percent_of_the_package() -> None:
    files = sorted(PACKAGE.rglob("*.py"))
    total = _lines(files)
    rooms = {p: _lines([p]) for p in files}
    rooms |= {d: _lines(d.rglob("*.py")) for d in PACKAGE.iterdir() if d.is_dir()}
    too_big = {str(p.relative_to(ROOT)): n for p, n in rooms.items() if n > 0.15 * total}
    assert not too_big, f"over 15 % of {total} lines: {too_big}"


def test_every_package_is_in_the_architecture_doc() -> None:
    architecture = (ROOT / "docs" / "architecture.md").read_text()
    what_is_here = architecture.split("## What is here", 1)[1]
    for d in sorted(PACKAGE.iterdir()):
        if (d / "__init__.py").exists():
            name = f"coil/{d.name}/"
            assert name in what_is_here, f"{name} is missing from docs/architecture.md's table"
            assert name in architecture.split("## What is here", 1)[0], (
                f"{name} is missing from docs/architecture.md's layers"
            )


def test_no_reference_to_a_file_outside_the_repository() -> None:
    """DESIGN.md, the paper and the CMU files live beside the repository, not in it: a
    docstring that cites them sends a reader of a clone nowhere."""
    for path in sorted(PACKAGE.rglob("*.py")):
        text = path.read_text()
        assert "DESIGN.md" not in text, f"{path.relative_to(ROOT)} cites DESIGN.md"
        assert "../shared" not in text, f"{path.relative_to(ROOT)} points at ../shared"
