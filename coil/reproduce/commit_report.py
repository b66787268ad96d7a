"""The report of the searches that commit (``coil reproduce commit-pilot``): do ``coil-pop`` and
``coil-commit`` find a body near the demonstrator's and train on it?

Each run is read from what it keeps (its own periodic evaluations, ``morphologies.csv``'s
``committed`` column, ``summary.json``), beside the co-adaptation study's runs on the same
schedule (coil and sail at the same seeds, and the ceiling control: sail on the demonstrator-like
body, 60 000 steps). Claims between methods are paired by seed (:mod:`coil.reproduce.paired`).
Written: ``DOCS.md`` and ``DOCS/`` (figures).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from coil.reproduce.claims import number
from coil.reproduce.coadaptation_report import (
    CEILING,
    TASK,
    ceiling_and_demonstrator_lines,
    distance_at,
    of_label,
    save_report,
    stat_at,
)
from coil.reproduce.collect import labelled_runs
from coil.reproduce.figures import BODIES_TITLE, morphology_best_figure, save_png
from coil.reproduce.paired import paired_below
from coil.results.plots import RunRecord, distance_figure
from coil.train.sweep import RunSpec

METHODS = ("coil-pop", "coil-commit")
BESIDE = ("coil", "sail")  # the study's methods at the same seeds
MILESTONES = (60_000, 100_000, 150_000)
#: The goal: the mean W₁ at the end within this of the ceiling's.
GOAL_GAP = 0.1


def per_seed(runs: Sequence[RunRecord], label: str, steps: int) -> dict[int, float]:
    """``{seed: W₁}`` of ``label``'s runs at ``steps`` (those that got there)."""
    values = {r.seed: distance_at(r, steps) for r in of_label(runs, label)}
    return {s: v for s, v in values.items() if v is not None}


def commit_point(run: RunRecord) -> tuple[int | None, dict[str, float] | None]:
    """The step of the first block on the committed body and that body (None: no commit)."""
    mo = run.morphologies
    on = np.flatnonzero(mo.get("committed", np.zeros(0)) == 1)
    if not len(on):
        return None, None
    i = int(on[0])
    body = {k.removeprefix("xi_"): float(v[i]) for k, v in mo.items() if k.startswith("xi_")}
    return int(mo["steps"][i]), body


def milestone_table(runs: Sequence[RunRecord], labels: Sequence[str], end: int) -> list[str]:
    steps = [s for s in MILESTONES if s <= end]
    lines = [
        "| method | " + " | ".join(f"W₁ at {s // 1000}k" for s in steps) + " | seeds at the end |",
        "|---|" + "---|" * (len(steps) + 1),
    ]
    for label in labels:
        cells = [stat_at(runs, label, s).text() for s in steps]
        seeds = ", ".join(f"s{k} {v:.3f}" for k, v in per_seed(runs, label, end).items())
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {seeds or '—'} |")
    ceiling = stat_at(runs, CEILING, MILESTONES[0])
    lines.append(
        f"| ceiling (sail, demonstrator-like body, 60k) | {ceiling.text()} |" + " |" * len(steps)
    )
    return lines


def commit_rows(
    runs: Sequence[RunRecord], labels: Sequence[str], demonstrator_like: dict[str, float]
) -> list[str]:
    lines = [
        "| run | committed at | committed body (half-lengths, m) | L1 to the demonstrator-like "
        "body (m) | final W₁ |",
        "|---|---|---|---|---|",
    ]
    for label in labels:
        for r in of_label(runs, label):
            at, body = commit_point(r)
            if body is None:
                lines.append(f"| {label} s{r.seed} | not yet | — | — | — |")
                continue
            gap = sum(abs(body[n] - v) for n, v in demonstrator_like.items())
            text = ", ".join(f"{n} {v:.3f}" for n, v in body.items())
            final = float(r.evaluations["distance_stacked"][-1]) if r.finished else math.nan
            lines.append(f"| {label} s{r.seed} | {at} | {text} | {gap:.3f} | {number(final)} |")
    return lines


def verdicts(runs: Sequence[RunRecord], claims: Sequence[tuple[str, str]], end: int) -> list[str]:
    """One line per claim "A ends below B", decided on the seeds both have at ``end``."""
    return [
        f"- **{a} ends below {b}** (W₁ at {end // 1000}k): "
        + paired_below(per_seed(runs, a, end), per_seed(runs, b, end)).describe()
        for a, b in claims
    ]


def goal_line(runs: Sequence[RunRecord], label: str, end: int) -> str:
    own, ceiling = stat_at(runs, label, end), stat_at(runs, CEILING, MILESTONES[0])
    if not own.n or not ceiling.n:
        return f"- Goal ({label} within {GOAL_GAP} of the ceiling): not decidable yet."
    gap = own.mean - ceiling.mean
    holds = "holds" if gap <= GOAL_GAP else "does not hold"
    return (
        f"- Goal ({label}'s mean W₁ at {end // 1000}k within {GOAL_GAP} of the ceiling's "
        f"{number(ceiling.mean)}): {holds} ({label} − ceiling = {gap:+.3f}, n = {own.n})."
    )


def pick(runs: Sequence[RunRecord], labels: Sequence[str], end: int) -> str | None:
    """The method with the lowest mean W₁ at ``end`` among those with every run there."""
    stats = {label: stat_at(runs, label, end) for label in labels}
    ready = {k: s for k, s in stats.items() if s.n and s.n == len(of_label(runs, k))}
    return min(ready, key=lambda k: ready[k].mean) if len(ready) == len(labels) else None


def figures(
    runs: Sequence[RunRecord],
    beside: Sequence[RunRecord],
    folder: Path,
    check: dict[str, Any] | None,
    end: int,
) -> list[Path]:
    written = []
    seeds = {r.seed for r in runs}
    chosen = [*runs, *(r for r in beside if r.method in BESIDE and r.seed in seeds)]
    if chosen:
        fig = distance_figure(chosen, title=f"{TASK}, {end // 1000}k steps: searches that commit")
        ceiling_and_demonstrator_lines(fig.axes[0], beside, check)
        written.append(save_png(fig, folder / "distance.png"))
    for label in METHODS:
        mine = of_label(runs, label)
        if mine:
            fig = morphology_best_figure(mine, TASK)
            fig.suptitle(f"{TASK}, {label}: {BODIES_TITLE}", fontsize=10)
            written.append(save_png(fig, folder / f"bodies_{label}.png"))
    return written


def write_commit_report(
    specs: Sequence[RunSpec],
    study_specs: Sequence[RunSpec],
    docs: Path,
    end: int,
    check: dict[str, Any] | None,
    demonstrator_like: dict[str, float],
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Figures into ``docs/`` and the tables into ``docs.md``."""
    runs, study = labelled_runs(specs), labelled_runs(study_specs)
    seeds = sorted({s.seed for s in specs})
    beside = [r for r in study if r.method == CEILING or r.seed in seeds]
    both = [*runs, *beside]
    written = figures(runs, study, docs, check, end)
    best = pick(runs, METHODS, end)
    claims = [(m, b) for m in METHODS for b in BESIDE]
    text = "\n".join(
        [
            f"# Searches that commit: {TASK}, {end // 1000}k steps, seeds "
            f"{', '.join(map(str, seeds))}",
            "",
            "Generated by `coil reproduce commit-pilot` (do not edit by hand); trained by "
            "`experiments/commit_pilot/train.py` on a frozen code snapshot (see its README).",
            "",
            f"Finished runs: {sum(r.finished for r in runs)} of {len(specs)}; "
            f"started: {len(runs)}.",
            "",
            "## Distance to the demonstrations",
            "",
            *milestone_table(both, [*METHODS, *BESIDE], end),
            "",
            "Each cell is the run's own evaluation at that step (5 deterministic episodes on the "
            "body it reports then, all frames stacked, W₁), mean ± population std over seeds; "
            "coil and sail are the co-adaptation study's runs at the same seeds.",
            "",
            "## Verdicts",
            "",
            *[goal_line(both, m, end) for m in METHODS],
            *verdicts(both, claims, end),
            f"- Chosen by the pilot (lowest mean W₁ at {end // 1000}k): "
            f"{best or 'not yet (runs unfinished)'}.",
            "",
            "Rule: *A ends below B* holds when the one-sided Wilcoxon signed-rank test of the "
            "per-seed differences gives p < 0.05 and the 95 % BCa bootstrap interval of their mean "
            "lies below 0; it does not hold when that interval lies above 0; otherwise it is not "
            "decidable (fewer than 5 paired seeds: not decidable).",
            "",
            "## Where each run committed",
            "",
            *commit_rows(runs, METHODS, demonstrator_like),
            "",
            "## Figures",
            "",
            *[f"![{p.stem}]({p.relative_to(docs.parent)})" for p in written],
            "",
        ]
    )
    return save_report(specs, runs, written, docs, text, lambda t: log(f"commit report: {t}"))
