"""The co-adaptation study's report (``coil reproduce coadaptation``): does the body search pay?

Three seeds each of coil (SAIL + BO), sail (default body) and coil-rs (SAIL + random search) on
``cheetah-2to3`` for 150 000 steps, and the ceiling control: sail on the demonstrator-like body
(both shins at the lower bound) for 60 000 steps. Every run uses the same code snapshot, the
reproduction's schedule and BO's default ``auto`` recommendation rule, so the runs' own periodic
evaluations (5 deterministic episodes of the policy on the body the rule picks at that moment)
compare like with like; the 10-episode re-evaluation of each finished run's box and tried bodies
(``recommendation.json``) is reported beside them.

Written: ``DOCS.md`` (tables and verdicts) and ``DOCS/`` (figures). Unfinished runs are drawn up
to where they are and counted as missing in the tables.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes

from coil.reproduce.claims import Stat, below_verdict, body_of, crossover, number
from coil.reproduce.collect import labelled_runs
from coil.reproduce.figures import (
    BODIES_TITLE,
    morphology_best_figure,
    reference_line,
    save_png,
)
from coil.results.plots import RunRecord, distance_figure
from coil.train.sweep import RunSpec

TASK = "cheetah-2to3"
STUDY = ("coil", "sail", "coil-rs")
CEILING = "sail-demonstrator-body"
MILESTONES = (60_000, 100_000, 150_000)
#: The found-body controls: sail pinned on an adaptive run's final body, the ceiling's schedule
#: (60 000 steps) and the run's seed, in ``OUT/TASK/found-METHOD/sSEED``
#: (``experiments/found_bodies/train.py``).
FOUND = "found-"
FOUND_OF = ("coil", "coil-rs")


# ----------------------------------------------------------------------------------- inputs
def of_label(runs: Sequence[RunRecord], label: str) -> list[RunRecord]:
    """The runs of ``label`` (a method or a control arm's folder), by seed."""
    return sorted((r for r in runs if r.method == label), key=lambda r: r.seed)


def distance_at(run: RunRecord, steps: int) -> float | None:
    """The run's evaluation at ``steps`` (None if it has not got there)."""
    ev = run.evaluations
    hits = np.flatnonzero(ev.get("steps", np.array([])) == steps)
    return float(ev["distance_stacked"][hits[-1]]) if len(hits) else None


def stat_at(runs: Sequence[RunRecord], label: str, steps: int) -> Stat:
    values = [distance_at(r, steps) for r in of_label(runs, label)]
    return Stat([v for v in values if v is not None])


def recommendation_stat(runs: Sequence[RunRecord], label: str, body: str) -> Stat:
    """10-episode W₁ of each finished run's ``body`` (``box``, ``tried``, ``default``)."""
    values = []
    for r in of_label(runs, label):
        entry = body_of(r, body)
        if "W1" in entry:
            values.append(float(entry["W1"]["distance_stacked"]))
    return Stat(values)


# ----------------------------------------------------------------------------------- analysis
def crossover_steps(runs: Sequence[RunRecord], a: str = "coil", b: str = "sail") -> str:
    """Where ``a``'s mean over seeds first falls below ``b``'s and stays below
    (:func:`~coil.reproduce.claims.crossover`, in the study's words)."""
    cross = crossover(runs, TASK, a, b)
    if "last_step" not in cross:
        return cross["text"]
    first, stays, last = cross["first_below"], cross["below_from"], cross["last_step"]
    if first is None:
        return f"{a}'s mean is never below {b}'s up to {last} steps"
    if stays is None:
        return f"{a}'s mean first falls below {b}'s at {first} steps, but is above at {last}"
    return f"{a}'s mean is below {b}'s from {stays} steps to {last} (first at {first})"


def best_bodies(
    runs: Sequence[RunRecord],
    demonstrator_like: dict[str, float],
    labels: Sequence[str] = ("coil", "coil-rs"),
) -> list[str]:
    """Per seed of each adaptive ``labels``: the body its last evaluation used and its distance
    (m, summed over the parameters) to the demonstrator-like body."""
    lines = []
    for label in labels:
        for r in of_label(runs, label):
            ev = r.evaluations
            xi = {n: float(ev[f"xi_{n}"][-1]) for n in demonstrator_like}
            gap = sum(abs(xi[n] - v) for n, v in demonstrator_like.items())
            body = ", ".join(f"{n} {v:.3f}" for n, v in xi.items())
            lines.append(
                f"| {label} s{r.seed} | {int(ev['steps'][-1])} | {body} | {gap:.3f} | "
                f"{number(float(ev['distance_stacked'][-1]))} |"
            )
    return lines


# ----------------------------------------------------------------------------------- figures
def ceiling_and_demonstrator_lines(
    ax: Axes, runs: Sequence[RunRecord], check: dict[str, Any] | None
) -> None:
    """The ceiling control's mean at 60k (from ``runs``) and the demonstrator's own policy on
    the demonstrator-like body (from ``check``), as labelled lines."""
    ceiling = stat_at(runs, CEILING, MILESTONES[0])
    ceiling_text = f"ceiling: sail on the demonstrator-like body at 60k (n={ceiling.n})"
    reference_line(ax, ceiling.mean if ceiling.n else None, "-.", ceiling_text)
    own = ((check or {}).get("bodies") or {}).get("demonstrator", {}).get("W1", {})
    own_text = "demonstrator's own policy on the demonstrator-like body"
    reference_line(ax, own.get("distance_stacked"), ":", own_text)


def study_figures(
    runs: Sequence[RunRecord], folder: Path, check: dict[str, Any] | None
) -> list[Path]:
    """Distance over steps (the study's methods, ceiling and demonstrator lines), BO against
    random search, and the best body over time per seed."""
    written = []
    for stem, labels, title in (
        ("distance", STUDY, "cheetah-2to3, 150 000 steps: coil, sail and coil-rs"),
        ("bo_vs_random_search", ("coil", "coil-rs"), "cheetah-2to3: BO against random search"),
    ):
        chosen = [r for r in runs if r.method in labels]
        if not chosen:
            continue
        fig = distance_figure(chosen, title=title)  # the legend says how many seeds
        ceiling_and_demonstrator_lines(fig.axes[0], runs, check)
        written.append(save_png(fig, folder / f"{stem}.png"))
    for label in ("coil", "coil-rs"):
        chosen = of_label(runs, label)
        if chosen:
            fig = morphology_best_figure(chosen, TASK)
            fig.suptitle(f"{TASK}, {label}: {BODIES_TITLE}", fontsize=10)
            written.append(save_png(fig, folder / f"bodies_{label}.png"))
    return written


# ------------------------------------------------------------------------ found-body controls
def found_body_specs(out: Path, seeds: Sequence[int] = (0, 1, 2)) -> list[RunSpec]:
    """Where the found-body controls of the study in ``out`` live (one per adaptive run)."""
    return [
        RunSpec(TASK, "sail", seed, out / TASK / f"{FOUND}{label}" / f"s{seed}", {})
        for label in FOUND_OF
        for seed in seeds
    ]


def found_body_split(runs: Sequence[RunRecord]) -> list[dict[str, Any]]:
    """Per adaptive run with a finished control: the control's W₁ at 60k, the ceiling's mean
    there, and the run's own W₁ at each milestone. ``body`` = control − ceiling (how far the
    found body is from a good one); ``many`` = run − control (what training on many bodies
    costs), at 60k and at the last milestone."""
    ceiling = stat_at(runs, CEILING, MILESTONES[0])
    rows = []
    for label in FOUND_OF:
        runs_of = {r.seed: r for r in of_label(runs, label)}
        for control in of_label(runs, f"{FOUND}{label}"):
            run = runs_of.get(control.seed)
            w_control = distance_at(control, MILESTONES[0])
            if run is None or w_control is None or not control.finished:
                continue
            own = {s: distance_at(run, s) for s in (MILESTONES[0], MILESTONES[-1])}
            rows.append(
                {
                    "run": f"{label} s{control.seed}",
                    "label": label,
                    "control": w_control,
                    "ceiling": ceiling.mean,
                    "own": own,
                    "body": w_control - ceiling.mean,
                    "many": {s: None if w is None else w - w_control for s, w in own.items()},
                }
            )
    return rows


def found_body_lines(runs: Sequence[RunRecord]) -> list[str]:
    """The split table, each part's mean per method, and which part dominates."""
    rows = found_body_split(runs)
    if not rows:
        return ["No found-body control has finished yet."]
    start, end = MILESTONES[0] // 1000, MILESTONES[-1] // 1000
    lines = [
        f"| run | control W₁ (60k) | control − ceiling | run W₁ ({start}k) | run − control "
        f"({start}k) | run W₁ ({end}k) | run − control ({end}k) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        a, b = MILESTONES[0], MILESTONES[-1]
        lines.append(
            f"| {r['run']} | {number(r['control'])} | {r['body']:+.3f} | {number(r['own'][a])} "
            f"| {_signed(r['many'][a])} | {number(r['own'][b])} | {_signed(r['many'][b])} |"
        )
    lines += [
        "",
        f"Ceiling (sail on the demonstrator-like body, 60k): {number(rows[0]['ceiling'])}.",
    ]
    for label in FOUND_OF:
        mine = [r for r in rows if r["label"] == label]
        if not mine:
            continue
        body = Stat([r["body"] for r in mine])
        many = Stat(
            [r["many"][MILESTONES[-1]] for r in mine if r["many"][MILESTONES[-1]] is not None]
        )
        part = "the found body" if body.mean > many.mean else "training on many bodies"
        lines.append(
            f"- **{label}'s found bodies**: {part} dominates the gap to the ceiling — the found "
            f"body costs {body.text()} (control − ceiling), training on many bodies "
            f"{many.text()} (run at {end}k − control)."
        )
    return lines


def _signed(x: float | None) -> str:
    return "—" if x is None or not math.isfinite(x) else f"{x:+.3f}"


# ----------------------------------------------------------------------------------- report
def milestone_rows(runs: Sequence[RunRecord]) -> list[str]:
    lines = [
        "| method | "
        + " | ".join(f"W₁ at {s // 1000}k" for s in MILESTONES)
        + " | W₁ box (10 ep.) | W₁ tried (10 ep.) |",
        "|---|" + "---|" * (len(MILESTONES) + 2),
    ]
    for label in (*STUDY, CEILING):
        cells = [stat_at(runs, label, s).text() for s in MILESTONES]
        box, tried = (recommendation_stat(runs, label, b).text() for b in ("box", "tried"))
        if label in ("sail", CEILING):
            box = tried = "—"
        elif label == "coil-rs":  # no GP, so no box minimiser: its reported body is its best tried
            box, tried = "—", recommendation_stat(runs, label, "reported").text()
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {box} | {tried} |")
    return lines


#: The study's claims: coil ends below each of these, at the last milestone.
END_CLAIMS = (("sail", "coil ends below sail"), ("coil-rs", "BO beats random search"))


def end_verdicts(runs: Sequence[RunRecord]) -> list[tuple[str, str, Stat, Stat, str]]:
    """Per claim of :data:`END_CLAIMS`: the other method, the claim, coil's and its W₁ at the
    last milestone, and the verdict."""
    end = MILESTONES[-1]
    coil = stat_at(runs, "coil", end)
    out = []
    for other, claim in END_CLAIMS:
        against = stat_at(runs, other, end)
        out.append((other, claim, coil, against, below_verdict(coil, against)))
    return out


def verdict_lines(runs: Sequence[RunRecord]) -> list[str]:
    end = MILESTONES[-1]
    return [
        *[
            f"- **{claim}** (W₁ at {end // 1000}k): {verdict} — coil {coil.text()}, "
            f"{other} {against.text()}."
            for other, claim, coil, against, verdict in end_verdicts(runs)
        ],
        f"- Where coil overtakes sail: {crossover_steps(runs)}.",
        f"- Where coil overtakes coil-rs: {crossover_steps(runs, 'coil', 'coil-rs')}.",
        "",
        "Rule: *A ends below B* holds when mean_A + std_A < mean_B − std_B (population std over "
        "the 3 seeds) and does not hold when mean_A ≥ mean_B; otherwise not decidable (the "
        "spreads overlap). Fewer than 3 seeds at that step: not decidable yet. The distance is "
        "each run's own evaluation at that step: 5 deterministic episodes of its policy on the "
        "body BO's `auto` rule picks then (the tried body with the lowest GP mean below 60 "
        "observations), all frames stacked, W₁ (Euclidean ground cost).",
    ]


def study_claims(runs: Sequence[RunRecord]) -> list[dict[str, str]]:
    """The study's rows for ``reproduction.md``'s claims table: its verdicts at the last
    milestone, with coil's 10-episode box and tried bodies (none without finished runs)."""
    if not runs:
        return []
    end = MILESTONES[-1] // 1000
    box, tried = (recommendation_stat(runs, "coil", b).text() for b in ("box", "tried"))
    return [
        {
            "claim": f"2to3 at {end}k: {claim} (each run's own {end}k evaluation, "
            "`coadaptation.md`)",
            "W1": f"coil {coil.text()}; {other} {against.text()}",
            "box": f"coil {box}",  # the columns' numbers are coil's: say so, as the W1 column
            "tried": f"coil {tried}",
            "W2sq": "",
            "verdict": verdict,
        }
        for other, claim, coil, against, verdict in end_verdicts(runs)
    ]


def render_study(
    specs: Sequence[RunSpec],
    runs: Sequence[RunRecord],
    figures: Sequence[Path],
    check: dict[str, Any] | None,
    demonstrator_like: dict[str, float],
    found: Sequence[RunRecord] = (),
) -> str:
    finished = sum(r.finished for r in runs)
    own = ((check or {}).get("bodies") or {}).get("demonstrator", {}).get("W1", {})
    baseline = next((r.baseline for r in runs if math.isfinite(r.baseline)), math.nan)
    return "\n".join(
        [
            "# Co-adaptation study: cheetah-2to3, 150 000 steps",
            "",
            "Generated by `coil reproduce coadaptation` (do not edit by hand); trained by "
            "`experiments/coadaptation/train.py` on a frozen code snapshot (see "
            "`experiments/coadaptation/README.md`).",
            "",
            f"Finished runs: {finished} of {len(specs)}; started: {len(runs)}.",
            "",
            "## Distance to the demonstrations at 60k, 100k and 150k steps",
            "",
            *milestone_rows(runs),
            "",
            f"Demonstrations baseline W₁ {number(baseline)}; the demonstrator's own policy on the "
            f"demonstrator-like body W₁ {number(own.get('distance_stacked'))} (10 episodes).",
            "",
            "## Verdicts",
            "",
            *verdict_lines(runs),
            "",
            "## What the found bodies are worth",
            "",
            "Sail trained on each adaptive run's final body, the ceiling's schedule (60 000 steps) "
            "and the run's seed (`experiments/found_bodies/train.py`), splits the gap to the "
            "ceiling in two: how far the found body is from a good one (control − ceiling) and "
            "what training on many bodies costs (the run − its control).",
            "",
            *found_body_lines([*runs, *found]),
            "",
            "## The body each adaptive seed evaluates last",
            "",
            "| run | steps | body (half-lengths, m) | L1 to the demonstrator-like body (m) | W₁ |",
            "|---|---|---|---|---|",
            *best_bodies(runs, demonstrator_like),
            "",
            "## Figures",
            "",
            *[f"![{p.stem}]({p})" for p in figures],
            "",
        ]
    )


def write_study_report(
    specs: Sequence[RunSpec],
    docs: Path,
    check: dict[str, Any] | None,
    demonstrator_like: dict[str, float],
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Figures into ``docs/`` and the tables into ``docs.md`` (with the found-body controls
    beside the study's runs, where they exist)."""
    out = specs[0].dir.parents[2] if specs else Path(".")
    runs = labelled_runs(specs)
    found = labelled_runs(found_body_specs(out))
    figures = study_figures(runs, docs, check)
    text = render_study(
        specs,
        runs,
        [p.relative_to(docs.parent) for p in figures],
        check,
        demonstrator_like,
        found,
    )
    return save_report(specs, runs, figures, docs, text, lambda t: log(f"study report: {t}"))


def save_report(
    specs: Sequence[RunSpec],
    runs: Sequence[RunRecord],
    figures: Sequence[Path],
    docs: Path,
    text: str,
    log: Callable[[Path], None],
) -> dict[str, Any]:
    """``text`` as ``docs.md``; what was finished, missing and written."""
    table = docs.with_suffix(".md")
    table.parent.mkdir(parents=True, exist_ok=True)
    table.write_text(text)
    log(table)
    done = {str(r.path) for r in runs if r.finished}
    return {
        "finished": sorted(done),
        "missing": [str(s.dir) for s in specs if str(s.dir) not in done],
        "figures": [str(p) for p in figures],
        "table": str(table),
    }
