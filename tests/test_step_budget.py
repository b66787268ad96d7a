"""``--steps`` is a budget: ``coil expert train`` and ``coil train`` take exactly that many
environment steps on robots whose episodes end early (the Ant, the hopper), the episode under
way at the budget ends there as a time limit ends one, and the progress line never passes
100 %."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np
import pytest
from helpers import TINY_TRAIN_SETS

from coil.cli import main
from coil.demos.recorder import record
from coil.envs import make

ROOT = Path(__file__).resolve().parents[1]
ANT = str(ROOT / "examples" / "ant" / "ant.toml")
HOPPER = str(ROOT / "examples" / "hopper" / "hopper.toml")


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def _percents(log: str) -> list[float]:
    return [float(part.split("(")[1].split(" %")[0]) for part in log.split("step ")[1:]]


def test_expert_train_takes_exactly_its_steps(tmp_path, monkeypatch):
    # the command: random-action Ant episodes end early (it fell), at any step count
    log = io.StringIO()
    monkeypatch.setattr("sys.stderr", log)
    out = tmp_path / "ant"
    argv = ["expert", "train", "--body", ANT, "--steps", "3000", "--out", str(out)]
    assert main([*argv, "--threads", "1"]) == 0
    state = json.loads((out / "state.json").read_text())
    rows = _rows(out / "episodes.csv")
    assert state["steps"] == 3000 and int(rows[-1]["steps"]) == 3000
    assert sum(int(r["length"]) for r in rows) == 3000
    assert any(int(r["length"]) < 1000 for r in rows[:-1])  # episodes that ended early
    assert "step 3000/3000 (100.0 %)" in log.getvalue()
    assert max(_percents(log.getvalue())) <= 100.0


@pytest.fixture(scope="module")
def hopper_demos(tmp_path_factory) -> Path:
    """Three short random-action hopper episodes (they fall within a few dozen steps)."""
    env = make(HOPPER, max_episode_steps=40)
    rng = np.random.default_rng(0)
    demos = record(env, lambda obs: rng.uniform(-1, 1, 3).astype(np.float32), 3, seed=0)
    path = tmp_path_factory.mktemp("hopper") / "hopper_demos.npz"
    demos.save(path)
    return path


def test_train_takes_exactly_its_steps(hopper_demos, tmp_path, monkeypatch):
    log = io.StringIO()
    monkeypatch.setattr("sys.stderr", log)
    out = tmp_path / "run"
    argv = ["train", "--body", HOPPER, "--demos", str(hopper_demos), "--method", "sail"]
    argv += ["--steps", "150", "--out", str(out), *TINY_TRAIN_SETS]
    assert main(argv) == 0
    rows = _rows(out / "episodes.csv")
    summary = json.loads((out / "summary.json").read_text())
    assert int(rows[-1]["steps"]) == 150 and sum(int(r["length"]) for r in rows) == 150
    assert summary["steps"] == 150
    assert max(_percents(log.getvalue())) <= 100.0
