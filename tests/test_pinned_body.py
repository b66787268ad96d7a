"""A pinned body: a method without adaptation trains, reports and is evaluated on the body
``morphology`` (``coil train --morphology``) names; ``coil evaluate --morphology`` scores any."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from helpers import EPISODE, tiny_config

from coil.cli import main
from coil.demos.format import Demonstrations
from coil.errors import ConfigError
from coil.runs.rundir import RunDir
from coil.train.loop import CoImitation

PINNED = "bshin=1e-06,fshin=1e-06"


def test_sail_on_a_pinned_body_trains_reports_and_evaluates_there(tmp_path, gait_demos, capsys):
    config = tiny_config("sail", 3 * EPISODE).with_overrides({"morphology": PINNED})
    run = tmp_path / "run"
    summary = CoImitation(config, run, Demonstrations.load(gait_demos), progress=False).run()
    cfg = RunDir(run).config()
    assert json.loads((run / "config.json").read_text())["morphology"] == PINNED
    expected = {"bthigh": 0.145, "bshin": 1e-6, "bfoot": 0.094,
                "fthigh": 0.133, "fshin": 1e-6, "ffoot": 0.07}  # fmt: skip
    assert summary["best_morphology"] == pytest.approx(expected)
    with (run / "episodes.csv").open() as f:
        for row in csv.DictReader(f):
            assert float(row["xi_bshin"]) == pytest.approx(1e-6)
            assert float(row["xi_bthigh"]) == pytest.approx(0.145)
    assert cfg.morphology == PINNED
    capsys.readouterr()
    assert main(["evaluate", str(run), "--episodes", "1"]) == 0
    pinned = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert pinned["xi"] == pytest.approx(list(expected.values()))
    assert main(["evaluate", str(run), "--episodes", "1", "--morphology", "bshin=0.3"]) == 0
    other = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert other["xi"][1] == 0.3 and other["xi"][0] == 0.145
    assert other["distance_stacked"] != pinned["distance_stacked"]


def test_pinned_body_refusals(tmp_path, capsys):
    base = tiny_config("sail", 2 * EPISODE)
    with pytest.raises(ConfigError, match="adapts"):
        base.with_overrides({"method": "coil", "morphology": PINNED}).validate()
    with pytest.raises(ConfigError, match="'knee=1' is not NAME=VALUE.*bthigh"):
        base.with_overrides({"morphology": "knee=1"}).validate()
    with pytest.raises(ConfigError, match="bshin.*outside its bounds"):
        base.with_overrides({"morphology": "bshin=5"}).validate()
    assert main(["train", "--method", "coil", "--morphology", PINNED, "--steps", "10",
                 "--out", str(tmp_path / "x")]) == 2  # fmt: skip
    assert "adapts" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_parse_and_format_round_trip():
    from coil.tasks import get_task

    space = get_task("cheetah-2to3").space
    xi = space.parse(PINNED)
    np.testing.assert_array_equal(space.parse(space.format(xi)), xi)
