"""Shared fixtures. The expensive ones are session-scoped: computed once per test process.

Under pytest-xdist (``-n 2 --dist loadgroup`` in pyproject.toml) every worker is its own process
with its own session, so the tests sharing an expensive fixture carry the same
``@pytest.mark.xdist_group`` and land on one worker, which computes it once:

- ``tiny_runs`` (group ``tiny_runs``): finished tiny runs of coil-rs (seeds 0, 1) and sail
  (seed 0) on cheetah-2to3, shared by the plot, video and evaluate tests;
- the BO / random-search medians of ``test_morpho`` (group ``bo_medians``).
"""

import os
import shutil
from pathlib import Path

import pytest
import torch

# Tests use small networks: one thread is fastest and keeps parallel jobs from thrashing.
torch.set_num_threads(1)

os.environ.setdefault("MUJOCO_GL", "egl")

CMU_DIR = Path(__file__).resolve().parents[2] / "shared" / "data" / "cmu-mocap"
FIXTURES = Path(__file__).resolve().parent / "fixtures"


@pytest.fixture(scope="session")
def gait_demos(tmp_path_factory) -> Path:
    """Demonstrations of a 2-segment cheetah driven by a fixed open-loop gait (3 episodes)."""
    from helpers import record_gait_demos

    return record_gait_demos(tmp_path_factory.mktemp("gait_demos") / "cheetah2_gait.npz")


@pytest.fixture(scope="session")
def tiny_runs(tmp_path_factory, gait_demos) -> Path:
    """``ROOT/METHOD/sSEED`` for coil-rs s0, s1 (adapts the body, cheaper than BO) and sail s0
    (fixed body), each 6 episodes of 40 steps. Read-only: copy a run before changing it."""
    from helpers import tiny_run

    root = tmp_path_factory.mktemp("tiny_runs")
    for method, seed in (("coil-rs", 0), ("coil-rs", 1), ("sail", 0)):
        tiny_run(root / method / f"s{seed}", method, seed, gait_demos)
    return root


@pytest.fixture
def cmu_dir() -> Path:
    """The raw CMU mocap files beside the repository (skips where they are absent; the tests
    that only need a real skeleton and a few frames use ``tests/fixtures/cmu`` instead)."""
    if not CMU_DIR.is_dir():
        pytest.skip(f"CMU mocap files not found at {CMU_DIR}")
    return CMU_DIR


# ---- run_safety / run_identity: a finished tiny run and a private copy of it
@pytest.fixture(scope="module")
def ws(gait_demos, tmp_path_factory) -> Path:
    """``tiny.json`` (6 episodes), ``long.json`` (8), the demonstrations and a finished run."""
    from helpers import safety_config, train

    from coil.cli import main

    root = tmp_path_factory.mktemp("run_safety")
    safety_config(6).save(root / "tiny.json")
    safety_config(8).save(root / "long.json")
    shutil.copy(gait_demos, root / "demos.npz")
    assert main(train(root, "run")) == 0
    return root


@pytest.fixture
def copy(ws, tmp_path, monkeypatch) -> Path:
    """A private copy of the workspace (its run's manifest still names the module's demos)."""
    shutil.copytree(ws, tmp_path / "ws", symlinks=True)
    monkeypatch.chdir(tmp_path / "ws")
    return tmp_path / "ws"
