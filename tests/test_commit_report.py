"""``coil reproduce commit-pilot``: the plan (each method's own settings on the study's schedule)
and the report (milestones, paired verdicts, commit points, the pick) from hand-made runs."""

from __future__ import annotations

import pytest
from helpers import DEFAULT_2TO3, fake_run

from coil.reproduce import pipeline, recommend
from coil.reproduce import spec as rp


def test_the_pilot_plans_each_method_with_its_own_settings(tmp_path):
    specs = rp.plan_runs(rp.COMMIT_PILOT, tmp_path)
    assert {(s.method, s.seed) for s in specs} == {
        ("coil-pop", 1), ("coil-pop", 2), ("coil-commit", 1), ("coil-commit", 2)
    }  # fmt: skip
    pop = next(s.config for s in specs if s.method == "coil-pop")
    assert pop["schedule"]["episodes_per_morphology"] == 1
    assert pop["schedule"]["total_steps"] == 100_000 and pop["commit"]["fraction"] == 0.6
    assert pop["schedule"]["morphology_warmup_steps"] == 20_000  # the study's schedule


def _committed(path, body, at):
    """Rewrite the fake run's morphologies.csv: 3 search blocks, then the body from ``at``."""
    names = list(body)
    rows = ["episode,steps,index,y,measured,committed," + ",".join(f"xi_{n}" for n in names)]
    for k, steps in enumerate((20_000, 40_000, at, at + 20_000)):
        on = int(steps >= at)
        xi = ",".join(str(body[n] if on else body[n] * 1.5) for n in names)
        rows.append(f"{k + 1},{steps},{k + 1},0.5,1,{on},{xi}")
    (path / "morphologies.csv").write_text("\n".join(rows) + "\n")


@pytest.fixture
def pilot(tmp_path, monkeypatch):
    results = tmp_path / "results"
    study = results / "coadaptation" / "cheetah-2to3"
    for seed in range(3):  # the study: coil 0.40 + .01 s, sail 0.60 + .01 s at 100k (every 20k)
        fake_run(study / f"coil/s{seed}", "cheetah-2to3", "coil", seed,
                 [0.8, 0.6, 0.5, 0.45, 0.40 + 0.01 * seed, 0.4], every=20_000)  # fmt: skip
        fake_run(study / f"sail/s{seed}", "cheetah-2to3", "sail", seed,
                 [0.7, 0.65, 0.6, 0.6, 0.60 + 0.01 * seed, 0.6], every=20_000)  # fmt: skip
        fake_run(study / f"sail-demonstrator-body/s{seed}", "cheetah-2to3", "sail", seed,
                 [0.5, 0.3, 0.12], body=DEFAULT_2TO3)  # fmt: skip
    body = dict(DEFAULT_2TO3, bshin=1e-6, fshin=1e-6)
    for seed in (1, 2):
        for method, end in (("coil-pop", 0.30), ("coil-commit", 0.20)):
            run = results / f"commit-pilot/cheetah-2to3/{method}/s{seed}"
            fake_run(run, "cheetah-2to3", method, seed,
                     [0.8, 0.6, 0.5, 0.4, end + 0.01 * seed], every=20_000, body=body)  # fmt: skip
            _committed(run, body, 60_000)
    monkeypatch.setattr(recommend, "evaluate_recommendations", lambda *a, **k: 1 / 0)
    return results


def test_the_report_tables_the_pilot_beside_the_study_and_picks_the_lower(pilot):
    pipeline.reproduce("commit-pilot", figures_only=True, results=pilot, log=lambda s: None)
    text = (pilot / "commit-pilot.md").read_text()
    row = next(line for line in text.splitlines() if line.startswith("| coil-commit |"))
    assert "0.215 ± 0.005 (n=2)" in row and "s1 0.210, s2 0.220" in row
    coil = next(line for line in text.splitlines() if line.startswith("| coil |"))
    assert "0.415 ± 0.005 (n=2)" in coil  # the study's coil at seeds 1 and 2 only, at 100k
    assert "| ceiling (sail, demonstrator-like body, 60k) | 0.120 ± 0.000 (n=3) |" in text
    assert "Chosen by the pilot (lowest mean W₁ at 100k): coil-commit." in text
    assert "- Goal (coil-commit's mean W₁ at 100k within 0.1 of the ceiling's 0.120): holds" in text
    assert "- Goal (coil-pop's mean W₁ at 100k within 0.1 of the ceiling's 0.120): does not" in text
    # two pairs only: the paired rule needs five
    assert "**coil-commit ends below sail** (W₁ at 100k): not decidable (2 paired seeds" in text
    commit = next(line for line in text.splitlines() if line.startswith("| coil-pop s1 |"))
    assert "| 60000 |" in commit and "| 0.000 |" in commit  # on the demonstrator-like body
    for stem in ("distance", "bodies_coil-pop", "bodies_coil-commit"):
        assert (pilot / "commit-pilot" / f"{stem}.png").stat().st_size > 10_000
