"""The declared dependency floors are true: coil installs and works with every direct dependency
at the lowest version ``pyproject.toml`` allows (issue 25).

The floors are read from ``pyproject.toml`` itself, so a raised or lowered floor is what gets
tested. The slow test installs coil's wheel into a fresh venv with each of ``[project]``'s
dependencies (and the test tools the smoke run needs) pinned to its floor, then runs a smoke
subset there: ``coil --version``, ``coil rollout`` on every built-in robot (marker tables
compared with this venv's), a ``coil train`` of 200 steps, and the fast test files that cover
MjSpec bodies, OT distances (POT), BO (BoTorch/GPyTorch) and config parsing. Only an unreachable
package index skips it. The extras' floors are not installed here (Ray alone would double the
time); they were checked by hand (``pip install --dry-run`` with the floors as constraints).
"""

from __future__ import annotations

import json
import math
import os
import re
import sys
import tomllib
import urllib.error
import urllib.request
from pathlib import Path

import pytest
from helpers import ROOT, TINY_TRAIN_SETS, build_wheel, fresh_venv, run_clean
from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet
from packaging.utils import canonicalize_name

import coil

DISTRIBUTION = "coil-coimitation"
TEST_TOOLS = ("pytest", "pytest-xdist")  # [test] tools the smoke run needs (the project's addopts)
SMOKE_TESTS = (
    "test_morphology.py",  # MjSpec bodies
    "test_cheetah.py",
    "test_humanoid.py",
    "test_wasserstein.py",  # POT
    "test_bo_recommend.py",  # BoTorch, GPyTorch
    "test_config.py",  # jsonargparse, docstring-parser, PyYAML
)
SMOKE_PASSED = 110  # their fast tests: 115 on 2026-12-17 (more may come)
ROW = re.compile(r"^\s+(\S+/\S+)((?:\s+-?\d+\.\d+){4})$")  # a feature row of `coil rollout`


def _requirements(group: str) -> list[Requirement]:
    """``[project].dependencies`` (group ``"project"``) or one extra's requirements, without the
    extras' references to coil itself."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    lines = (
        project["dependencies"] if group == "project" else project["optional-dependencies"][group]
    )
    return [r for r in map(Requirement, lines) if canonicalize_name(r.name) != DISTRIBUTION]


def declared_floors(group: str) -> dict[str, str]:
    """Each requirement's declared floor (its ``>=`` bound) by canonical name."""
    return {
        canonicalize_name(r.name): s.version
        for r in _requirements(group)
        for s in r.specifier
        if s.operator == ">="
    }


def _index_unreachable() -> str | None:
    """Why the package index cannot be reached, or None. pip here uses PyPI unless
    ``PIP_INDEX_URL`` names another index (local wheel folders are only extras)."""
    url = os.environ.get("PIP_INDEX_URL", "https://pypi.org/simple/").rstrip("/") + "/pip/"
    try:
        with urllib.request.urlopen(url, timeout=30):
            return None
    except (urllib.error.URLError, OSError) as exc:
        return f"the package index {url} cannot be reached ({exc})"


def _rollout_tables(out: str) -> dict[str, dict[str, list[float]]]:
    """``coil rollout``'s marker tables: robot -> feature -> (mean, std, min, max)."""
    tables: dict[str, dict[str, list[float]]] = {}
    for line in out.splitlines():
        if line.startswith("== "):
            robot = tables.setdefault(line[3:].split(":")[0], {})
        elif m := ROW.match(line):
            robot[m[1]] = [float(v) for v in m[2].split()]
    return tables


def test_every_dependency_declares_a_floor():
    for group in (
        "project",
        *tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"],
    ):
        for r in _requirements(group):
            assert any(s.operator == ">=" for s in r.specifier), f"{group}: {r} has no floor"
    floors = declared_floors("project")
    assert {"torch", "mujoco", "gymnasium", "pot", "botorch", "jsonargparse"} <= set(floors)
    # any other torch is a multi-GB CUDA download: the one CPU build tested is the README's
    assert floors["torch"] == "2.13", "torch's floor: 2.13, the CPU build the README installs"


def _install_at_floors(tmp_path: Path, pins: dict[str, str], *extra: str) -> Path:
    """A fresh venv holding coil's wheel, ``extra`` and their dependencies with ``pins``
    (name -> floor) as constraints; returns its python."""
    (tmp_path / "floors.txt").write_text("".join(f"{n}=={v}\n" for n, v in pins.items()))
    wheel = build_wheel(tmp_path)
    python = fresh_venv(tmp_path / "venv")
    run_clean([sys.executable, "-m", "pip", "--python", str(python), "install", "-q",
               "-c", str(tmp_path / "floors.txt"), str(wheel), *extra],
              cwd=tmp_path, timeout=1200)  # fmt: skip
    probe = (
        "import importlib.metadata as m, json, sys\n"
        "print(json.dumps({n: m.version(n) for n in sys.argv[1:]}))"
    )
    installed = json.loads(run_clean([str(python), "-c", probe, *pins], cwd=tmp_path))
    off = {n: v for n, v in installed.items() if v not in SpecifierSet(f"=={pins[n]}")}
    assert not off, f"not at the floor: {off} (floors {pins})"
    return python


def _assert_rollouts_match(coil_cmd: str, work: Path) -> None:
    """Every built-in robot builds and steps, and its markers move as on this venv's versions
    (20 random steps; MuJoCo versions differ in the last digits of the humanoid's contacts)."""
    rollout = ["rollout", "--steps", "20", "--seed", "0"]
    at_floor = _rollout_tables(run_clean([coil_cmd, *rollout], cwd=work))
    here = _rollout_tables(
        run_clean([str(Path(sys.executable).parent / "coil"), *rollout], cwd=work)
    )
    assert set(at_floor) == set(here) == {"cheetah3", "cheetah2", "humanoid"}
    for robot, table in here.items():
        assert table.keys() == at_floor[robot].keys(), robot
        for feature, stats in table.items():
            for a, b in zip(stats, at_floor[robot][feature], strict=True):
                assert math.isclose(a, b, rel_tol=0.02, abs_tol=0.02), (robot, feature, a, b)


@pytest.mark.slow
def test_coil_works_with_every_dependency_at_its_declared_floor(tmp_path, gait_demos):
    if reason := _index_unreachable():
        pytest.skip(reason)
    floors = declared_floors("project")
    tools = {name: declared_floors("test")[name] for name in TEST_TOOLS}
    python = _install_at_floors(tmp_path, {**floors, **tools}, *TEST_TOOLS)
    work = tmp_path / "work"
    work.mkdir()
    coil_cmd = str(python.parent / "coil")
    assert run_clean([coil_cmd, "--version"], cwd=work).strip() == f"coil {coil.__version__}"
    _assert_rollouts_match(coil_cmd, work)

    out = run_clean([coil_cmd, "train", "--task", "cheetah-2to3", "--method", "coil",
                     "--steps", "200", "--demos", str(gait_demos), "--out", "run",
                     "--no-progress", *TINY_TRAIN_SETS], cwd=work, timeout=1200)  # fmt: skip
    assert "results: run/summary.json" in out
    summary = json.loads((work / "run" / "summary.json").read_text())
    assert summary["steps"] == 200 and summary["morphologies"] >= 2
    assert 0 < summary["final_distance"] < math.inf
    assert summary["versions"]["mujoco"] in SpecifierSet(f"=={floors['mujoco']}")

    # the project's own pytest settings (addopts: xdist), run from outside the checkout
    tests = [str(ROOT / "tests" / name) for name in SMOKE_TESTS]
    out = run_clean([str(python), "-m", "pytest", "-c", str(ROOT / "pyproject.toml"), "--rootdir",
                     str(ROOT), "-p", "no:cacheprovider", "-m", "not slow", "-q",
                     "--disable-warnings", *tests], cwd=work, timeout=1200)  # fmt: skip
    counts = {kind: int(n) for n, kind in re.findall(r"(\d+) (passed|failed|errors?)\b", out)}
    assert set(counts) == {"passed"} and counts["passed"] >= SMOKE_PASSED, out[-2000:]
