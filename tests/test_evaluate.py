"""``coil evaluate`` reads a run through its files alone: a finished run needs no checkpoint/
(committed results carry none), an unfinished one is scored on the body it last evaluated."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import pytest

from coil.cli import main

pytestmark = pytest.mark.xdist_group("tiny_runs")


def _evaluate(run_dir: Path, capsys) -> dict:
    capsys.readouterr()
    assert main(["evaluate", str(run_dir), "--episodes", "2", "--seed", "7"]) == 0
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


@pytest.fixture
def run_dir(tiny_runs, tmp_path) -> Path:
    """A copy of the session's finished coil-rs run (it adapts the body)."""
    copy = tmp_path / "run"
    shutil.copytree(tiny_runs / "coil-rs" / "s0", copy)
    return copy


def test_a_finished_run_without_its_checkpoint_evaluates_the_same(run_dir, capsys):
    before = _evaluate(run_dir, capsys)
    for name in ("checkpoint", "checkpoint.old"):
        shutil.rmtree(run_dir / name, ignore_errors=True)
    assert not (run_dir / "checkpoint").exists()
    after = _evaluate(run_dir, capsys)
    assert after == {**before, "run": str(run_dir)}  # the same distances, body and baseline
    final = json.loads((run_dir / "final_morphology.json").read_text())
    assert after["xi"] == list(final.values())  # the reported body, as the run wrote it


def test_an_unfinished_run_is_scored_on_its_last_evaluated_body(run_dir, capsys):
    """Before the run finishes: the checkpoint's agent, and the body of the last row of
    ``evaluations.csv`` (the loop evaluates its best body so far)."""
    for name in ("policy.pt", "final_morphology.json", "summary.json"):
        (run_dir / name).unlink()
    report = _evaluate(run_dir, capsys)
    with (run_dir / "evaluations.csv").open() as f:
        last = list(csv.DictReader(f))[-1]
    names = [c.removeprefix("xi_") for c in last if c.startswith("xi_")]
    assert report["xi"] == [float(last[f"xi_{n}"]) for n in names]
    assert report["distance_mean"] > 0
