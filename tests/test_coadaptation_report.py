"""``coil reproduce coadaptation``: the study's plan and its report (milestone table, verdicts,
crossover, figures) from hand-made run directories; nothing is trained or evaluated."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from helpers import DEFAULT_2TO3, fake_run

from coil.io import sha256_file
from coil.reproduce import pipeline, recommend
from coil.reproduce import spec as rp


def test_the_study_plans_the_ceiling_first_on_its_pinned_body(tmp_path):
    specs = rp.plan_runs(rp.COADAPTATION, tmp_path)
    labels = [(s.dir.parent.name, s.seed) for s in specs]
    assert labels[:3] == [("sail-demonstrator-body", k) for k in range(3)]
    assert {label for label, _ in labels} == {"sail-demonstrator-body", "coil", "sail", "coil-rs"}
    ceiling, coil = specs[0].config, specs[3].config
    assert ceiling["method"] == "sail" and ceiling["morphology"] == "bshin=1e-06,fshin=1e-06"
    assert ceiling["schedule"]["total_steps"] == 60_000
    assert coil["schedule"]["total_steps"] == 150_000 and coil["morphology"] is None
    assert coil["schedule"]["episodes_per_morphology"] == 5  # the reproduction's schedule


@pytest.fixture
def study(tmp_path, monkeypatch):
    out = tmp_path / "runs"
    steps = np.arange(1, 16)  # evaluations every 10k up to 150k
    curves = {
        "coil": [1.0 - 0.05 * steps - 0.01 * s for s in range(3)],  # 0.25 .. 0.23 at 150k
        "sail": [np.full(15, 0.6 + 0.01 * s) for s in range(3)],
        "coil-rs": [1.0 - 0.03 * steps + 0.01 * s for s in range(3)],  # 0.55 .. 0.57
    }
    for label, per_seed in curves.items():
        for seed, curve in enumerate(per_seed):
            method = "coil" if label == "coil" else ("coil-rs" if label == "coil-rs" else "sail")
            fake_run(out / f"cheetah-2to3/{label}/s{seed}", "cheetah-2to3", method, seed,
                     list(curve), every=10_000)  # fmt: skip
    for seed in range(3):  # the ceiling: 60k steps, ends at 0.2
        fake_run(out / f"cheetah-2to3/sail-demonstrator-body/s{seed}", "cheetah-2to3", "sail",
                 seed, [0.5, 0.3, 0.2 + 0.01 * seed], body=DEFAULT_2TO3)  # fmt: skip
    monkeypatch.setattr(recommend, "evaluate_recommendations", lambda *a, **k: 1 / 0)
    return out


def test_report_gives_milestones_verdicts_and_figures(study, tmp_path):
    docs = tmp_path / "docs" / "coadaptation"
    result = pipeline.reproduce(
        "coadaptation", out=study, docs=docs, figures_only=True, log=lambda s: None
    )
    text = docs.with_suffix(".md").read_text()
    assert len(result["finished"]) == 12 and not result["missing"]
    coil_row = next(line for line in text.splitlines() if line.startswith("| coil |"))
    # coil at 60k: 1 - 0.3 - {0, .01, .02} -> 0.690 ± 0.008; at 150k 0.240 ± 0.008
    assert "0.690 ± 0.008 (n=3)" in coil_row and "0.240 ± 0.008 (n=3)" in coil_row
    ceiling_row = next(line for line in text.splitlines() if "| sail-demonstrator-body |" in line)
    assert "0.210 ± 0.008 (n=3)" in ceiling_row  # its final (60k) evaluation
    assert "**coil ends below sail** (W₁ at 150k): holds" in text
    assert "**BO beats random search** (W₁ at 150k): holds" in text
    # coil below sail once 1 - 0.05 k - 0.01 < 0.61: from k = 8 (80k) on
    assert "coil's mean is below sail's from 80000 steps to 150000" in text
    for stem in ("distance", "bo_vs_random_search", "bodies_coil", "bodies_coil-rs"):
        assert (docs / f"{stem}.png").stat().st_size > 10_000


def test_the_cheetah_claims_table_gains_the_study_verdicts(study, monkeypatch):
    monkeypatch.setattr(pipeline, "COADAPTATION", dataclasses.replace(rp.COADAPTATION, out=study))
    rows = {r["claim"].split(" (")[0]: r for r in pipeline.beside_claims(rp.CHEETAH)}
    below = rows["2to3 at 150k: coil ends below sail"]
    assert below["W1"] == "coil 0.240 ± 0.008 (n=3); sail 0.610 ± 0.008 (n=3)"
    assert below["verdict"] == "holds"
    rs = rows["2to3 at 150k: BO beats random search"]
    assert rs["W1"] == "coil 0.240 ± 0.008 (n=3); coil-rs 0.560 ± 0.008 (n=3)"
    assert rs["verdict"] == "holds"
    monkeypatch.setattr(
        pipeline, "COADAPTATION", dataclasses.replace(rp.COADAPTATION, out=study / "none")
    )
    assert not [r for r in pipeline.beside_claims(rp.CHEETAH) if "150k" in r["claim"]]


def test_random_search_tried_column_is_its_reported_body(study, tmp_path):
    """coil-rs has no GP box minimiser; its 10-episode score on its reported body (random
    search's best tried body) fills the tried column."""
    for seed in range(3):
        run = study / f"cheetah-2to3/coil-rs/s{seed}"
        body = {"rule": "random's best body", "W1": {"distance_stacked": 0.3 + 0.1 * seed}}
        (run / "recommendation.json").write_text(json.dumps({
            "summary_sha256": sha256_file(run / "summary.json"), "reported": "reported",
            "bodies": {"reported": body},
        }))  # fmt: skip
    docs = tmp_path / "docs" / "coadaptation"
    pipeline.reproduce("coadaptation", out=study, docs=docs, figures_only=True, log=lambda s: None)
    text = docs.with_suffix(".md").read_text()
    row = next(line for line in text.splitlines() if line.startswith("| coil-rs |"))
    assert row.endswith("| — | 0.400 ± 0.082 (n=3) |")


def test_the_report_splits_the_gap_with_the_found_body_controls(study, tmp_path):
    """Controls: sail on each coil seed's final body ends at 0.30 + 0.01 s (60k, every 20k);
    ceiling 0.210; coil at 60k 0.690 - 0.01 s, at 150k 0.250 - 0.01 s. So the body costs
    +0.09..0.11 and training on many bodies -0.05..-0.07: the found body dominates."""
    for seed in range(3):
        fake_run(study / f"cheetah-2to3/found-coil/s{seed}", "cheetah-2to3", "sail", seed,
                 [0.5, 0.4, 0.3 + 0.01 * seed], body=DEFAULT_2TO3)  # fmt: skip
    docs = tmp_path / "docs" / "coadaptation"
    pipeline.reproduce("coadaptation", out=study, docs=docs, figures_only=True, log=lambda s: None)
    text = docs.with_suffix(".md").read_text()
    assert "| coil s0 | 0.300 | +0.090 | 0.700 | +0.400 | 0.250 | -0.050 |" in text
    assert "| coil s2 | 0.320 | +0.110 | 0.680 | +0.360 | 0.230 | -0.090 |" in text
    assert (
        "- **coil's found bodies**: the found body dominates the gap to the ceiling — the found "
        "body costs 0.100 ± 0.008 (n=3)"
    ) in text
    assert "found-coil" not in text.split("## What the found bodies")[0]  # not a study arm


def test_without_found_body_controls_the_report_says_so(study, tmp_path):
    docs = tmp_path / "docs" / "coadaptation"
    pipeline.reproduce("coadaptation", out=study, docs=docs, figures_only=True, log=lambda s: None)
    assert "No found-body control has finished yet." in docs.with_suffix(".md").read_text()
