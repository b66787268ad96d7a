"""The figures of ``coil reproduce`` (Matplotlib, Agg), from finished run records only.

Figs. 4, 5a and 5b (distance over steps, per method the mean over its finished seeds, ± std
where it has more than one), Fig. 8 (each body parameter over steps per seed) and the checks
behind a claim that does not hold; the studies' figures are built from the same pieces
(:func:`reference_line`). Colours, words and ticks are :mod:`coil.results.style`'s, as in
``coil plot``; titles say what is shown, the legends how many seeds.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from coil.reproduce.collect import select
from coil.results.plots import (
    RunRecord,
    distance_figure,
    new_figure,
    panel_legend,
    parameter_panels,
    reference_bodies,
)
from coil.results.style import (
    BASELINE_LABEL,
    SEED_MARKERS,
    SEED_STYLES,
    distance_label,
    method_colour,
    seed_colour,
    steps_axis,
    task_title,
)
from coil.runs.rundir import RunDir
from coil.tasks import get_method, task_space

PAPER_TASKS = ("cheetah-2to3", "cheetah-3to2")
DISTANCE_FIGURES = (
    (
        "fig4_3to2_gail_sail",
        "cheetah-3to2",
        ("gail", "sail"),
        "Fig. 4: cheetah-3to2, no adaptation",
    ),
    ("fig5a_2to3", "cheetah-2to3", ("coil", "sail"), "Fig. 5a: cheetah-2to3"),
    ("fig5b_3to2", "cheetah-3to2", ("coil", "sail", "gail"), "Fig. 5b: cheetah-3to2"),
)


def save_png(fig: Figure, path: Path) -> Path:
    """``fig`` as ``path`` (PNG, 130 dpi; its folder made where missing)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    return path


def reference_line(ax: Axes, value: float | None, style: str, label: str) -> None:
    """A labelled horizontal line at ``value`` (none where it is missing or not finite)."""
    if value is not None and math.isfinite(value):
        ax.axhline(value, color="0.3", ls=style, lw=1.2, label=label)
        ax.legend(fontsize=8)


def distance_figures(runs: Sequence[RunRecord], folder: Path) -> list[Path]:
    """Figs. 4, 5a, 5b: distance over steps of the finished seeds (their number in the legend)."""
    written = []
    for stem, task, methods, title in DISTANCE_FIGURES:
        chosen = select(runs, task, *methods)
        if not chosen:
            continue
        fig = distance_figure(chosen, title=title)
        written.append(save_png(fig, folder / f"{stem}.png"))
    return written


def morphology_best_figure(runs: Sequence[RunRecord], task: str) -> Figure:
    """Fig. 8: each parameter over steps per seed, BO's best so far (the GP-mean minimiser at
    each evaluation, ``evaluations.csv``) as lines, the proposals (``morphologies.csv``) as
    dots; the method's colour, a line style and a marker per seed; the default and the
    demonstrator's body marked."""
    space = task_space(task)
    fig, axes = parameter_panels(space, (3.6, 2.6), 0.6)
    ordered = sorted(runs, key=lambda r: (r.method, r.seed))
    for ax, name in zip(axes, space.names, strict=True):
        for j, r in enumerate(ordered):
            colour = seed_colour(r.method, j)
            style, marker = SEED_STYLES[j % len(SEED_STYLES)], SEED_MARKERS[j % len(SEED_MARKERS)]
            ev, mo = r.evaluations, r.morphologies
            if len(ev.get("steps", [])):
                ax.plot(
                    ev["steps"],
                    ev[f"xi_{name}"],
                    color=colour,
                    ls=style,
                    lw=1.5,
                    label=f"{r.method} s{r.seed}, best so far",
                )
            if len(mo.get("steps", [])):
                ax.plot(
                    mo["steps"],
                    mo[f"xi_{name}"],
                    marker,
                    color=colour,
                    ms=3,
                    alpha=0.45,
                    label=f"{r.method} s{r.seed}, proposed",
                )
    reference_bodies(axes, space, task)
    panel_legend(fig, axes)
    methods = ", ".join(sorted({r.method for r in runs}))
    fig.suptitle(
        f"Fig. 8: {task_title(task)}, {methods}: best body so far (BO's GP-mean minimiser, "
        "lines) and proposed bodies (dots)",
        fontsize=10,
    )
    return fig


#: What a body figure's lines and dots are (the legend's "best so far" and "proposed"): the
#: title of the studies' per-method body figures, after the task and the method.
BODIES_TITLE = (
    "best body so far (lines: the body each evaluation scored) and proposed bodies (dots)"
)


def morphology_figures(runs: Sequence[RunRecord], folder: Path) -> list[Path]:
    written = []
    for task in PAPER_TASKS:
        chosen = select(runs, task, "coil")
        if chosen:
            fig = morphology_best_figure(chosen, task)
            written.append(save_png(fig, folder / f"fig8_{task}_morphology.png"))
    return written


def _diagnostic_lines(run: RunRecord, ax_bo: Axes, ax_critic: Axes, ax_train: Axes) -> None:
    """One run's BO observations, SAIL critic estimate and training-episode distances."""
    colour, style = method_colour(run.method), SEED_STYLES[run.seed % len(SEED_STYLES)]
    label = f"{run.method} s{run.seed}"
    mo = run.morphologies
    if get_method(run.method).adapts_morphology and len(mo.get("steps", [])):
        ax_bo.plot(mo["steps"], mo["y"], style, marker="o", ms=3, color=colour, label=label)
    losses = RunDir(run.path).columns("losses")
    if "rewarder_critic_w_estimate" in losses:
        ax_critic.plot(
            losses["steps"],
            losses["rewarder_critic_w_estimate"],
            style,
            color=colour,
            label=label,
        )
    ep = run.episodes
    if len(ep.get("distance", [])) >= 5:
        smooth = np.convolve(ep["distance"], np.ones(5) / 5, mode="valid")
        ax_train.plot(ep["steps"][4:], smooth, style, color=colour, label=label)


def diagnostics_figure(
    runs: Sequence[RunRecord], task: str, check: Mapping[str, Any] | None
) -> Figure:
    """The checks behind a claim that does not hold, per run: BO's observations (the mean
    training distance of each body tried), the SAIL critic's Wasserstein estimate between agent
    and demonstrations (the imitation reward is standardised per batch, so its mean says
    nothing), and the distance of each training episode (5-episode running mean)."""
    fig = new_figure((13.0, 3.8))
    ax_bo, ax_critic, ax_train = fig.subplots(1, 3)
    for r in sorted(runs, key=lambda r: (r.method, r.seed)):
        _diagnostic_lines(r, ax_bo, ax_critic, ax_train)
    references = [(r.baseline, BASELINE_LABEL, "k") for r in runs[:1]]
    if check is not None:
        own = check["bodies"]["demonstrator"]["W1"]["distance_stacked"]
        references.append((own, "demonstrator's policy on the imitator at its body", "0.4"))
    for ax in (ax_bo, ax_train):
        for value, text, colour in references:
            ax.axhline(value, color=colour, ls="--", lw=1.0, label=text)
    ground, positions = runs[0].ground, runs[0].positions
    ax_bo.set_title("what BO observed: each body's training episodes", fontsize=9)
    ax_critic.set_title("SAIL critic's estimate, imitator against demonstrations", fontsize=9)
    ax_train.set_title("each training episode (running mean of 5)", fontsize=9)
    ax_bo.set_ylabel(distance_label(ground, positions), fontsize=9)
    ax_critic.set_ylabel("critic's Wasserstein estimate\n(its own features and scale)", fontsize=9)
    ax_train.set_ylabel(distance_label(ground, positions), fontsize=9)
    for ax in (ax_bo, ax_critic, ax_train):
        steps_axis(ax)
        ax.grid(alpha=0.3)
    handles, labels = ax_train.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=min(8, len(labels)), fontsize=8)
    fig.suptitle(f"{task_title(task)}: checks behind the claims, per run", fontsize=10)
    return fig


def diagnostics_figures(
    runs: Sequence[RunRecord], folder: Path, checks: Mapping[str, Mapping[str, Any] | None]
) -> list[Path]:
    """:func:`diagnostics_figure` per task, with its demonstrator check (``checks[task]``)."""
    written = []
    for task in PAPER_TASKS:
        chosen = select(runs, task)
        if not chosen:
            continue
        fig = diagnostics_figure(chosen, task, checks.get(task))
        written.append(save_png(fig, folder / f"checks_{task}.png"))
    return written
