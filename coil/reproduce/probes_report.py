"""The probe study's report (``coil reproduce probes``): does scoring candidate bodies
with the current policy let the body search reach the good body within 60 000 steps?

Three seeds of ``coil-probe`` (coil with 4 probe bodies after every block BO chooses after) on
``cheetah-2to3``, the reproduction's schedule, 60 000 steps, beside the co-adaptation study's
runs on the same schedule (``coil.reproduce.spec.COADAPTATION``): coil and sail at their
60 000-step evaluations, and the ceiling control (sail on the demonstrator-like body). Without
probes a run of today's code is the study's snapshot's bit for bit
(``tests/test_same_behaviour.py``), and nothing in the schedule depends on the step budget, so
a 150 000-step run's evaluation at 60 000 steps is the one a 60 000-step run would end with.

One rule for every run: its own evaluation at 60 000 steps (5 deterministic episodes of the
policy on the body BO's ``auto`` rule picks then; the pinned body for the ceiling), all frames
stacked, W₁. The 10-episode re-evaluation of coil-probe's box and tried bodies
(``recommendation.json``) is reported beside it. Written: ``DOCS.md`` and ``DOCS/`` (figures).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from coil.reproduce.claims import HOLDS, MIN_SEEDS, UNDECIDED, Stat, below_verdict, number
from coil.reproduce.coadaptation_report import (
    CEILING,
    TASK,
    best_bodies,
    ceiling_and_demonstrator_lines,
    distance_at,
    recommendation_stat,
    save_report,
    stat_at,
)
from coil.reproduce.collect import labelled_runs
from coil.reproduce.figures import BODIES_TITLE, morphology_best_figure, save_png
from coil.results.plots import RunRecord, distance_figure
from coil.runs.rundir import RunDir
from coil.train.sweep import RunSpec

METHOD = "coil-probe"
STEPS = 60_000
#: The issue's goal: coil-probe's mean W₁ within this of the ceiling control's.
GOAL_GAP = 0.1
BESIDE = ("coil", "sail", CEILING)  # the study's arms compared at STEPS


def up_to(run: RunRecord, steps: int) -> RunRecord:
    """The run as it was at ``steps``: its evaluations up to there (for the figure)."""
    ev = run.evaluations
    keep = ev.get("steps", np.array([])) <= steps
    return dataclasses.replace(run, evaluations={k: v[keep] for k, v in ev.items()})


def goal_verdict(probe: Stat, ceiling: Stat, gap: float = GOAL_GAP) -> str:
    """Whether coil-probe's mean is within ``gap`` of the ceiling's (or below it)."""
    if min(probe.n, ceiling.n) < MIN_SEEDS:
        return f"{UNDECIDED} yet (n < {MIN_SEEDS})"
    missed = probe.mean - ceiling.mean
    if missed <= gap:
        return f"{HOLDS} (coil-probe − ceiling = {missed:+.3f})"
    return f"does not hold (coil-probe − ceiling = {missed:+.3f}, more than {gap})"


def _minutes(seconds: float | None) -> str:
    return "—" if seconds is None or not math.isfinite(seconds) else f"{seconds / 60:.1f}"


def run_rows(probe_runs: Sequence[RunRecord]) -> list[str]:
    """Per coil-probe seed: its W₁ at 60k, probe count, and where its wall time went."""
    lines = [
        "| run | W₁ at 60k | bodies trained | probes | wall (min) | probe rounds (min, share) "
        "| GP fits and proposals (min) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in sorted(probe_runs, key=lambda r: r.seed):
        summary = r.summary or {}
        sections = summary.get("section_s", {})
        wall, probe = summary.get("wall_s"), sections.get("probe")
        share = f" ({probe / wall:.0%})" if wall and probe is not None else ""
        probes = _probe_count(r.path)
        lines.append(
            f"| {METHOD} s{r.seed} | {number(distance_at(r, STEPS))} | "
            f"{summary.get('morphologies', '—')} | {probes} | {_minutes(wall)} | "
            f"{_minutes(probe)}{share} | {_minutes(sections.get('morphology'))} |"
        )
    return lines


def _probe_count(run: Path) -> str:
    rows = RunDir(run).table("probes")
    if not rows:
        return "—"
    used = sum(row["used"] == "1" for row in rows)
    return f"{used}" if used == len(rows) else f"{used} of {len(rows)}"


def comparison_rows(probe_runs: Sequence[RunRecord], study: Sequence[RunRecord]) -> list[str]:
    """W₁ at 60k per method (mean ± std over seeds) and the wall time per 60 000 steps."""
    lines = [
        "| method | W₁ at 60k | W₁ box (10 ep.) | W₁ tried (10 ep.) "
        "| wall per 60 000 steps (min) |",
        "|---|---|---|---|---|",
    ]
    probe = stat_at(probe_runs, METHOD, STEPS)
    box, tried = (recommendation_stat(probe_runs, METHOD, b).text() for b in ("box", "tried"))
    walls = [r.summary["wall_s"] for r in probe_runs if r.finished]
    lines.append(f"| {METHOD} | {probe.text()} | {box} | {tried} | {_mean_minutes(walls)} |")
    for label in BESIDE:
        runs = [r for r in study if r.method == label]
        walls = [  # the study's runs are longer: their wall per step, times 60 000
            r.summary["wall_s"] * STEPS / r.summary["steps"] for r in runs if r.finished
        ]
        lines.append(
            f"| {label} (study) | {stat_at(study, label, STEPS).text()} | — | — | "
            f"{_mean_minutes(walls)} |"
        )
    return lines


def _mean_minutes(seconds: Sequence[float]) -> str:
    return f"{np.mean(seconds) / 60:.1f} (n={len(seconds)})" if seconds else "—"


def verdict_lines(probe_runs: Sequence[RunRecord], study: Sequence[RunRecord]) -> list[str]:
    probe = stat_at(probe_runs, METHOD, STEPS)
    coil, sail, ceiling = (stat_at(study, label, STEPS) for label in BESIDE)
    return [
        f"- **coil-probe within {GOAL_GAP} of the ceiling** (W₁ at 60k): "
        f"{goal_verdict(probe, ceiling)} — coil-probe {probe.text()}, ceiling {ceiling.text()}.",
        f"- **coil-probe ends below coil** (W₁ at 60k): {below_verdict(probe, coil)} — "
        f"coil {coil.text()}.",
        f"- **coil-probe ends below sail** (W₁ at 60k): {below_verdict(probe, sail)} — "
        f"sail {sail.text()}.",
        "",
        f"Rule: *within {GOAL_GAP} of the ceiling* holds when mean(coil-probe) − mean(ceiling) ≤ "
        f"{GOAL_GAP}; *A ends below B* holds when mean_A + std_A < mean_B − std_B (population "
        "std) and does not hold when mean_A ≥ mean_B, otherwise not decidable. Fewer than 3 "
        "seeds of either: not decidable yet. The distance is each run's own evaluation at "
        "60 000 steps: 5 deterministic episodes on the body BO's `auto` rule picks then (the "
        "pinned body for the ceiling), all frames stacked, W₁ (Euclidean ground cost).",
    ]


def probe_figures(
    probe_runs: Sequence[RunRecord],
    study: Sequence[RunRecord],
    folder: Path,
    check: dict[str, Any] | None,
) -> list[Path]:
    """Distance over the first 60 000 steps (coil-probe, coil, sail; the ceiling's final and the
    demonstrator's own policy as lines) and coil-probe's body over time per seed."""
    if not probe_runs:
        return []
    shown = [up_to(r, STEPS) for r in (*probe_runs, *study) if r.method in (METHOD, "coil", "sail")]
    fig = distance_figure(shown, title=f"{TASK}, 60 000 steps: coil with probes, coil and sail")
    ceiling_and_demonstrator_lines(fig.axes[0], study, check)
    written = [save_png(fig, folder / "distance.png")]
    fig = morphology_best_figure(sorted(probe_runs, key=lambda r: r.seed), TASK)
    fig.suptitle(f"{TASK}, {METHOD}: {BODIES_TITLE}", fontsize=10)
    written.append(save_png(fig, folder / f"bodies_{METHOD}.png"))
    return written


def render_probes(
    specs: Sequence[RunSpec],
    probe_runs: Sequence[RunRecord],
    study: Sequence[RunRecord],
    figures: Sequence[Path],
    demonstrator_like: dict[str, float],
) -> str:
    finished = sum(r.finished for r in probe_runs)
    bodies = best_bodies(probe_runs, demonstrator_like, labels=(METHOD,))
    return "\n".join(
        [
            "# Probe study: cheetah-2to3, 60 000 steps, coil with probes",
            "",
            "Generated by `coil reproduce probes` (do not edit by hand); trained by "
            "`experiments/probes/train.py` on a frozen code snapshot (see "
            "`experiments/probes/README.md`). Beside it: the co-adaptation study's runs "
            "(`docs/results/coadaptation.md`) at their 60 000-step evaluations, same schedule.",
            "",
            f"Finished coil-probe runs: {finished} of {len(specs)}; started: {len(probe_runs)}.",
            "",
            "## Distance to the demonstrations at 60 000 steps",
            "",
            *comparison_rows(probe_runs, study),
            "",
            "## Verdicts",
            "",
            *verdict_lines(probe_runs, study),
            "",
            "## Each coil-probe run",
            "",
            *run_rows(probe_runs),
            "",
            "Wall times are as measured on this 2-core machine with other runs beside (see "
            "`experiments/probes/README.md` for the load); the study's per 60 000 steps is its "
            "150 000-step wall scaled.",
            "",
            "## The body each coil-probe seed evaluates last",
            "",
            "| run | steps | body (half-lengths, m) | L1 to the demonstrator-like body (m) | W₁ |",
            "|---|---|---|---|---|",
            *bodies,
            "",
            "## Figures",
            "",
            *[f"![{p.stem}]({p})" for p in figures],
            "",
        ]
    )


def probe_claim(
    probe_runs: Sequence[RunRecord], study: Sequence[RunRecord]
) -> dict[str, str] | None:
    """The claims-table row of ``reproduction.md`` for the probe study (None without runs)."""
    if not probe_runs:
        return None
    probe = stat_at(probe_runs, METHOD, STEPS)
    ceiling = stat_at(study, CEILING, STEPS)
    box, tried = (recommendation_stat(probe_runs, METHOD, b).text() for b in ("box", "tried"))
    return {
        "claim": f"2to3 at 60k: coil-probe within {GOAL_GAP} of sail on the demonstrator-like "
        "body (each run's own 60k evaluation, `probes.md`)",
        "W1": f"coil-probe {probe.text()}; ceiling {ceiling.text()}",
        "box": f"{METHOD} {box}",  # the columns' numbers are coil-probe's: say so
        "tried": f"{METHOD} {tried}",
        "W2sq": "",
        "verdict": goal_verdict(probe, ceiling),
    }


def write_probes_report(
    specs: Sequence[RunSpec],
    study_specs: Sequence[RunSpec],
    docs: Path,
    check: dict[str, Any] | None,
    demonstrator_like: dict[str, float],
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Figures into ``docs/`` and the tables into ``docs.md``."""
    probe_runs, study = labelled_runs(specs), labelled_runs(study_specs)
    figures = probe_figures(probe_runs, study, docs, check)
    text = render_probes(
        specs,
        probe_runs,
        study,
        [p.relative_to(docs.parent) for p in figures],
        demonstrator_like,
    )
    return save_report(specs, probe_runs, figures, docs, text, lambda t: log(f"probe report: {t}"))
