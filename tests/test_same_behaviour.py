"""Refactoring keeps behaviour: tiny runs of six methods give the tables, the reported body and
the policy tensors that were recorded before.

``tests/fixtures/behaviour/METHOD.json`` holds, for one tiny run each (8 episodes of 40 steps,
seed 3, ``helpers.tiny_config``), the episodes, morphologies, evaluations and losses
tables (wall-clock columns aside), the sha256 of every tensor of ``policy.pt`` and
``final_morphology.json``. coil and coil-cmaes were recorded by commit 5acb458 (the last loop
before probes), sail, gail, pwil and qfunc by 0f85a7d (the last before the layout rebuild of
issue 24); 0f85a7d gives the same files for coil and coil-cmaes. The fixtures are this
machine's float arithmetic (torch 2.13 CPU); a run without probes runs no probe code.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest
import torch
from helpers import EPISODE, csv_without_wall, tiny_config

from coil.demos.format import Demonstrations
from coil.train import loop
from coil.train.loop import CoImitation

FIXTURES = Path(__file__).resolve().parent / "fixtures" / "behaviour"
METHODS = ["coil", "sail", "gail", "pwil", "qfunc", "coil-cmaes"]


def tensor_hashes(obj, where: str) -> dict[str, str]:
    """``where.key[i]...`` -> sha256 of each tensor in a nested state (other leaves by repr)."""
    if isinstance(obj, torch.Tensor):
        return {where: hashlib.sha256(obj.numpy().tobytes()).hexdigest()}
    found: dict[str, str] = {}
    if isinstance(obj, dict):
        for key in obj:
            found.update(tensor_hashes(obj[key], f"{where}.{key}"))
    elif isinstance(obj, list | tuple):
        for i, value in enumerate(obj):
            found.update(tensor_hashes(value, f"{where}[{i}]"))
    else:
        found[where] = repr(obj)
    return found


def run_outputs(run: Path) -> dict:
    """What a fixture holds of a finished run."""
    out: dict = {name: csv_without_wall(run / f"{name}.csv")
                 for name in ("episodes", "morphologies", "evaluations", "losses")}  # fmt: skip
    out["policy"] = tensor_hashes(torch.load(run / "policy.pt", weights_only=True), "policy")
    out["final_morphology"] = json.loads((run / "final_morphology.json").read_text())
    return out


@pytest.mark.parametrize("method", METHODS)
def test_a_tiny_run_is_the_run_recorded_before(method, tmp_path, gait_demos, monkeypatch):
    def never(*args, **kwargs):
        raise AssertionError("a probe round ran in a run without probes")

    monkeypatch.setattr(loop, "probe_round", never)
    config = tiny_config(method, 8 * EPISODE)
    assert config.probe_bodies() == 0
    run = tmp_path / method
    CoImitation(config, run, Demonstrations.load(gait_demos), progress=False).run()
    expected = json.loads((FIXTURES / f"{method}.json").read_text())
    got = run_outputs(run)
    assert got.keys() == expected.keys()
    for key in expected:
        assert got[key] == expected[key], f"{method}: {key} differs from the recorded run"
    assert not (run / "probes.csv").exists()


def test_a_longer_budget_runs_the_shorter_run_first(tmp_path, gait_demos):
    """The step budget changes nothing before it is reached (the replay's capacity follows it,
    but sampling depends on the filled size only), so a long run's evaluation at N steps is the
    one a run of N steps ends with: the probe study's 60 000-step runs stand beside the
    co-adaptation study's 150 000-step runs at 60 000 (docs/results/probes.md)."""
    demos = Demonstrations.load(gait_demos)
    short, long = tmp_path / "short", tmp_path / "long"
    CoImitation(tiny_config("coil", 6 * EPISODE), short, demos, progress=False).run()
    CoImitation(tiny_config("coil", 10 * EPISODE), long, demos, progress=False).run()
    for name in ("episodes", "morphologies", "evaluations", "losses"):
        a = csv_without_wall(short / f"{name}.csv")
        b = [r for r in csv_without_wall(long / f"{name}.csv") if int(r["steps"]) <= 6 * EPISODE]
        assert a and a == b, name
