"""``coil reproduce probes`` (issue 23): the probe study's plan, its report beside the
co-adaptation study's runs at 60 000 steps (comparison, goal verdict, per-run times, bodies,
figures) and its row in the cheetah claims table, from hand-made run directories."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers import DEFAULT_2TO3, fake_run

from coil.reproduce import pipeline, recommend
from coil.reproduce import spec as rp
from coil.reproduce.claims import Stat
from coil.reproduce.probes_report import goal_verdict


def test_the_probe_study_runs_coil_probe_on_the_studys_schedule(tmp_path):
    specs = rp.plan_runs(rp.PROBES, tmp_path)
    assert [(s.dir.parent.name, s.seed) for s in specs] == [("coil-probe", k) for k in range(3)]
    probe = specs[0].config
    study = next(s for s in rp.plan_runs(rp.COADAPTATION, tmp_path) if s.method == "coil").config
    assert probe["method"] == "coil-probe" and probe["schedule"]["total_steps"] == 60_000
    # the same schedule as the study's coil, but for the budget: nothing else differs
    same = {**study, "method": "coil-probe", "seed": probe["seed"]}
    same["schedule"] = {**study["schedule"], "total_steps": 60_000}
    assert probe == same


@pytest.fixture
def probe_study(tmp_path, monkeypatch):
    """coil-probe s0-s2 ending at 0.25/0.27/0.29 (60k), beside a study whose coil is at
    0.69 ± 0.008 and sail at 0.61 ± 0.008 at 60k, and whose ceiling ends at 0.21 ± 0.008."""
    probes, study = tmp_path / "probes", tmp_path / "study"
    near = {**DEFAULT_2TO3, "bshin": 1e-6, "fshin": 0.01}
    for seed in range(3):
        sections = {"learn": 1500.0, "probe": 300.0 + seed, "morphology": 120.0}
        run = fake_run(probes / f"cheetah-2to3/coil-probe/s{seed}", "cheetah-2to3",
                       "coil-probe", seed, [0.8, 0.5, 0.25 + 0.02 * seed], body=near,
                       summary_extra={"section_s": sections})  # fmt: skip
        rows = ["episode,steps,round,probe,y,used,return_mean,length_mean"]
        rows += [f"{5 * k},{5000 * k},{k},{p},0.5,{int(k < 9 or p < 3)},1.0,1000"
                 for k in range(5, 10) for p in range(4)]  # fmt: skip
        (run / "probes.csv").write_text("\n".join(rows) + "\n")
    steps = np.arange(1, 16)
    for seed in range(3):
        fake_run(study / f"cheetah-2to3/coil/s{seed}", "cheetah-2to3", "coil", seed,
                 list(1.0 - 0.05 * steps - 0.01 * seed), every=10_000)  # fmt: skip
        fake_run(study / f"cheetah-2to3/sail/s{seed}", "cheetah-2to3", "sail", seed,
                 list(np.full(15, 0.6 + 0.01 * seed)), every=10_000)  # fmt: skip
        fake_run(study / f"cheetah-2to3/sail-demonstrator-body/s{seed}", "cheetah-2to3", "sail",
                 seed, [0.5, 0.3, 0.2 + 0.01 * seed])  # fmt: skip
    monkeypatch.setattr(
        pipeline, "study_specs", lambda results=".": rp.plan_runs(rp.COADAPTATION, study)
    )
    monkeypatch.setattr(recommend, "evaluate_recommendations", lambda *a, **k: 1 / 0)
    return probes


def _row(text: str, start: str) -> str:
    return next(line for line in text.splitlines() if line.startswith(start))


def test_report_compares_at_60k_and_gives_the_goal_verdict(probe_study, tmp_path):
    docs = tmp_path / "docs" / "probes"
    result = pipeline.reproduce(
        "probes", out=probe_study, docs=docs, figures_only=True, log=lambda s: None
    )
    text = docs.with_suffix(".md").read_text()
    assert len(result["finished"]) == 3 and not result["missing"]
    assert "0.270 ± 0.016 (n=3)" in _row(text, "| coil-probe |")
    assert "0.690 ± 0.008 (n=3)" in _row(text, "| coil (study) |")  # its 60k, not its 150k
    assert "0.610 ± 0.008 (n=3)" in _row(text, "| sail (study) |")
    assert "0.210 ± 0.008 (n=3)" in _row(text, "| sail-demonstrator-body (study) |")
    assert "within 0.1 of the ceiling** (W₁ at 60k): holds (coil-probe − ceiling = +0.060)" in text
    assert "**coil-probe ends below coil** (W₁ at 60k): holds" in text
    assert "**coil-probe ends below sail** (W₁ at 60k): holds" in text
    # per run: 19 of the 20 probes had a distance; wall 2100 s, of it the probe section 300 s
    s0 = _row(text, "| coil-probe s0 |")
    assert "| 19 of 20 |" in s0 and "| 35.0 | 5.0 (14%) | 2.0 |" in s0
    # the body evaluated last: both shins near zero -> L1 0.010 m to the demonstrator-like body
    assert "| 0.010 |" in _row(text, "| coil-probe s1 | 60000 |")
    for stem in ("distance", "bodies_coil-probe"):
        assert (docs / f"{stem}.png").stat().st_size > 10_000


def test_goal_verdict_needs_three_seeds_and_the_gap():
    ceiling = Stat([0.12, 0.13, 0.14])
    assert goal_verdict(Stat([0.2, 0.25]), ceiling).startswith("not decidable yet")
    assert goal_verdict(Stat([0.20, 0.22, 0.24]), ceiling).startswith("holds (")
    assert goal_verdict(Stat([0.05, 0.06, 0.07]), ceiling).startswith("holds (")  # below it
    missed = goal_verdict(Stat([0.30, 0.35, 0.40]), ceiling)
    assert missed == "does not hold (coil-probe − ceiling = +0.220, more than 0.1)"


def test_the_cheetah_claims_table_gains_the_probe_row(probe_study, monkeypatch):
    monkeypatch.setattr(pipeline, "PROBES", dataclasses.replace(rp.PROBES, out=probe_study))
    (row,) = [r for r in pipeline.beside_claims(rp.CHEETAH) if "coil-probe" in r["claim"]]
    assert row["claim"].startswith("2to3 at 60k: coil-probe within 0.1 of sail")
    assert row["W1"] == "coil-probe 0.270 ± 0.016 (n=3); ceiling 0.210 ± 0.008 (n=3)"
    assert row["verdict"].startswith("holds")
    assert pipeline.beside_claims(rp.COADAPTATION) == []
    monkeypatch.setattr(pipeline, "PROBES", dataclasses.replace(rp.PROBES, out=probe_study / "x"))
    rows = pipeline.beside_claims(rp.CHEETAH)  # no probe runs: no probe row
    assert not [r for r in rows if "coil-probe" in r["claim"]]
