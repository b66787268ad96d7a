"""Extending coil: a rewarder and an optimiser, each one file (``examples/extend/``), run through
the unchanged loop as the method ``nearest+coordinate``; and the name tests the loop must not do.
"""

from __future__ import annotations

import ast
import importlib.util
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch
from helpers import EPISODE, tiny_config

from coil.demos.format import Demonstrations
from coil.imitation import REWARDERS, RewarderContext, rewarder_names
from coil.morpho import OPTIMIZERS
from coil.runs.logger import read_table
from coil.tasks import get_method
from coil.train.loop import CoImitation

ROOT = Path(__file__).resolve().parents[1]
EXTEND = ROOT / "examples" / "extend"


def _load(name: str) -> None:
    if name in sys.modules:
        return
    spec = importlib.util.spec_from_file_location(name, EXTEND / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)


@pytest.fixture(scope="module", autouse=True)
def extensions() -> Iterator[None]:
    """Register the two example components for this module's tests, and only for them."""
    _load("nearest_rewarder")
    _load("coordinate_search")
    yield
    REWARDERS.pop("nearest", None)
    OPTIMIZERS.pop("coordinate", None)
    for name in ("nearest_rewarder", "coordinate_search"):
        sys.modules.pop(name, None)


def test_the_files_register_themselves_and_pair_as_a_method() -> None:
    assert "nearest" in rewarder_names() and "coordinate" in OPTIMIZERS
    method = get_method("nearest+coordinate")
    assert (method.rewarder, method.optimizer, method.adapts_morphology) == (
        "nearest",
        "coordinate",
        True,
    )
    with pytest.raises(ValueError, match="REWARDER\\+OPTIMISER"):
        get_method("nearest+nothing")


def test_the_rewarder_built_from_the_context_scores_demonstrations_highest() -> None:
    demo = np.random.default_rng(0).normal(size=(50, 4)).astype(np.float32)
    ctx = RewarderContext(feat_dim=4, act_dim=2, xi_dim=1, demo_feat=demo, demo_next=demo, seed=0)
    rewarder = REWARDERS["nearest"].build(ctx, scale=2.0)
    on_demo = rewarder.batch_reward({"feat": torch.tensor(demo), "next_feat": torch.tensor(demo)})
    assert torch.allclose(on_demo, torch.zeros(50), atol=1e-5)
    far = torch.tensor(demo) + 10.0
    away = rewarder.batch_reward({"feat": far, "next_feat": far})
    nearest = (far[:, None] - torch.tensor(demo)[None]).norm(dim=-1).min(dim=1).values
    assert torch.allclose(away, -2.0 * nearest, rtol=1e-5)


def test_a_new_method_runs_through_the_unchanged_loop(tmp_path, gait_demos) -> None:
    config = tiny_config("sail", steps=6 * EPISODE).replace(method="nearest+coordinate")
    run = CoImitation(config, tmp_path / "run", Demonstrations.load(gait_demos), progress=False)
    summary = run.run()
    assert np.isfinite(summary["final_distance"])
    rows = read_table(tmp_path / "run" / "morphologies.csv")
    names = run.space.names
    bodies = [np.array([float(r[f"xi_{n}"]) for n in names]) for r in rows]
    ys = [float(r["y"]) for r in rows]
    assert len(rows) == 6
    # after the random warm-up (3 bodies) each body moves one parameter of the best measured
    # so far (block 1 acted randomly and block 2 ran a policy with no training yet, the nearest
    # rewarder having no prior: logged, not the optimiser's)
    measured = [r["measured"] == "1" for r in rows]
    assert measured == [False, False] + [True] * (len(rows) - 2)
    for k in range(3, len(rows)):
        best = bodies[min((i for i in range(k) if measured[i]), key=lambda i: ys[i])]
        assert np.count_nonzero(~np.isclose(bodies[k], best)) <= 1, (k, bodies[k], best)


LOOP_FILES = [
    *(
        ROOT / "coil" / "train" / name
        for name in ("loop.py", "compiled_step.py", "problem.py", "callbacks.py")
    ),
    ROOT / "coil" / "runs" / "checkpoint.py",
]
COMPONENT_NAMES = {"sail", "gail", "pwil", "bo", "random", "cmaes", "qfunction", "fixed"}


@pytest.mark.parametrize("path", LOOP_FILES, ids=lambda p: p.name)
def test_the_loop_never_tests_a_component_name(path: Path) -> None:
    """No comparison of anything with a rewarder's or an optimiser's name in the loop."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Compare):
            for side in [node.left, *node.comparators]:
                names = {
                    c.value
                    for c in ast.walk(side)
                    if isinstance(c, ast.Constant) and isinstance(c.value, str)
                }
                assert not names & COMPONENT_NAMES, f"{path.name}:{node.lineno} tests {names}"


@pytest.mark.parametrize(
    "path", sorted((ROOT / "coil").rglob("*.py")), ids=lambda p: str(p.relative_to(ROOT / "coil"))
)
def test_no_function_in_coil_is_longer_than_60_lines(path: Path) -> None:
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            length = node.end_lineno - node.lineno + 1
            assert length <= 60, f"{path.name}: {node.name} has {length} lines"
