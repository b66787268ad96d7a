"""Figures from run directories, in the style of the paper's Fig. 4–8.

- :func:`distance_figure`: the Wasserstein distance to the demonstrations (``evaluations.csv``)
  against environment steps, one line per method (the mean over its seeds, ± std shaded where
  it has more than one), the demonstrations baseline dashed (Fig. 4–7).
- :func:`morphology_figure`: each morphology parameter against environment steps, one panel per
  parameter in words with its unit, one line per seed, the default and (where the task's
  demonstrations say it) the demonstrator's body marked (Fig. 8).
- :func:`episode_length_figure`: training episode length against environment steps (a moving
  mean over episodes), for terminating tasks: does the imitator learn to stay up?

Runs are grouped by (task, method); runs of different tasks never share a panel, because their
distances live in different feature spaces. Functions return Matplotlib figures (drawn on the Agg
canvas, no display needed) so callers and tests can inspect them; :func:`save_figure` writes PNG
and PDF. Colours, words and ticks come from :mod:`coil.results.style`, the same in every figure;
titles say what is shown, never how far the runs are (``coil plot`` prints that).
"""

from __future__ import annotations

import contextlib
import functools
import io
import math
import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from coil.errors import CoilError
from coil.results.style import (
    BASELINE_LABEL,
    DEFAULT_BODY_LABEL,
    SEED_STYLES,
    distance_label,
    method_colour,
    parameter_label,
    seed_colour,
    seeds_text,
    steps_axis,
    task_title,
)
from coil.robots.morphology import MorphologySpace
from coil.runs.manifest import run_demonstrations
from coil.runs.rundir import RunDir
from coil.tasks import TASKS, get_method, task_space

METRICS = ("distance_stacked", "distance_mean")


def adapts_morphology(method: str) -> bool:
    """Whether ``method`` adapts the body (an unknown one, a run of an older coil, is shown as
    one that does)."""
    try:
        return get_method(method).adapts_morphology
    except ValueError:
        return True


@dataclass
class RunRecord:
    """What the figures need from one run directory."""

    path: Path
    task: str
    method: str
    seed: int
    ground: str
    positions: str
    summary: dict[str, Any] | None
    evaluations: dict[str, np.ndarray] = field(default_factory=dict)
    morphologies: dict[str, np.ndarray] = field(default_factory=dict)
    episodes: dict[str, np.ndarray] = field(default_factory=dict)
    time_limit: int | None = None  # the run's schedule.max_episode_steps (None: its task's)

    @property
    def finished(self) -> bool:
        return self.summary is not None

    @property
    def baseline(self) -> float:
        """The demonstrations baseline: mean W between demonstration episodes."""
        if self.summary is not None and _finite(self.summary.get("demonstrations_baseline")):
            return float(self.summary["demonstrations_baseline"])
        values = self.evaluations.get("baseline", np.array([]))
        values = values[np.isfinite(values)]
        return float(values[-1]) if len(values) else math.nan


def _finite(x: Any) -> bool:
    return isinstance(x, int | float) and math.isfinite(x)


def load_run(path: str | os.PathLike) -> RunRecord:
    """Read a run directory's config, summary and metric tables (config and summary verified
    against the run's manifest)."""
    run = RunDir(path)
    config = run.config()
    return RunRecord(
        path=run.path,
        task=config.task,
        method=config.method,
        seed=config.seed,
        ground=config.metric.ground,
        positions=config.metric.positions,
        summary=run.summary(),
        evaluations=run.columns("evaluations"),
        morphologies=run.columns("morphologies"),
        episodes=run.columns("episodes"),
        time_limit=config.schedule.max_episode_steps,
    )


def find_runs(paths: Iterable[str | os.PathLike]) -> list[Path]:
    """Run directories in ``paths``: each path is a run, or a folder searched for runs (a sweep's
    ``OUT`` or ``OUT/TASK``). Sorted, without duplicates."""
    found: set[Path] = set()
    for p in map(Path, paths):
        if (p / "config.json").exists():
            found.add(p)
            continue
        if not p.is_dir():
            raise FileNotFoundError(f"{p} is neither a run directory nor a folder of runs")
        inner = {
            c.parent
            for c in p.rglob("config.json")
            if not any(part.startswith(".") for part in c.relative_to(p).parts)
        }
        if not inner:
            raise FileNotFoundError(f"no run directories (with config.json) under {p}")
        found |= inner
    return sorted(found)


def load_runs(paths: Iterable[str | os.PathLike]) -> list[RunRecord]:
    return [load_run(p) for p in find_runs(paths)]


def check_one_task(runs: Sequence[RunRecord]) -> str:
    """The task all ``runs`` share; a ValueError naming the tasks when they differ."""
    if not runs:
        raise ValueError("no runs to plot")
    tasks: dict[str, list[str]] = {}
    for r in runs:
        tasks.setdefault(r.task, []).append(str(r.path))
    if len(tasks) > 1:
        detail = "; ".join(f"{t}: {', '.join(p)}" for t, p in sorted(tasks.items()))
        raise ValueError(
            f"runs of different tasks ({', '.join(sorted(tasks))}) cannot share a "
            f"panel: their distances are in different feature spaces. Plot each "
            f"task separately ({detail})"
        )
    return next(iter(tasks))


def group_runs(runs: Sequence[RunRecord]) -> dict[tuple[str, str], list[RunRecord]]:
    """(task, method) → runs (the seeds), in seed order."""
    groups: dict[tuple[str, str], list[RunRecord]] = {}
    for r in sorted(runs, key=lambda r: (r.task, r.method, r.seed)):
        groups.setdefault((r.task, r.method), []).append(r)
    return groups


def mean_std_over_seeds(
    curves: Sequence[tuple[np.ndarray, np.ndarray]],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and (population) std of curves ``(steps, values)`` on their shared step range.

    Seeds are evaluated at the same episodes, but episodes may end early (humanoid), so steps can
    differ: curves are linearly interpolated onto the union of their steps within the range every
    curve covers (where there is no such range, each step uses the seeds that reach it).
    """
    clean = []
    for steps, values in curves:
        ok = np.isfinite(steps) & np.isfinite(values)
        if ok.any():
            clean.append((steps[ok], values[ok]))
    if not clean:
        return np.array([]), np.array([]), np.array([])
    lo, hi = max(s[0] for s, _ in clean), min(s[-1] for s, _ in clean)
    grid = np.unique(np.concatenate([s for s, _ in clean]))
    if lo <= hi:
        grid = grid[(grid >= lo) & (grid <= hi)]
    stack = np.full((len(clean), len(grid)), np.nan)
    for k, (s, v) in enumerate(clean):
        inside = (grid >= s[0]) & (grid <= s[-1])
        stack[k, inside] = np.interp(grid[inside], s, v)
    return grid, np.nanmean(stack, axis=0), np.nanstd(stack, axis=0)


def new_figure(figsize: tuple[float, float]) -> Figure:
    """A figure of ``figsize`` inches on the Agg canvas (no display needed), laid out to fit."""
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def distance_figure(
    runs: Sequence[RunRecord], metric: str = "distance_stacked", title: str | None = None
) -> Figure:
    """Distance to the demonstrations vs environment steps: one line per method (the mean over
    its seeds, ± std shaded where it has more than one), the demonstrations baseline dashed.
    ``runs`` must share a task."""
    if metric not in METRICS:
        raise ValueError(f"metric is {metric!r}; expected one of {', '.join(METRICS)}")
    task = check_one_task(runs)
    ground, positions = _one_distance(runs)
    fig = new_figure((7.0, 4.2))
    ax = fig.add_subplot()
    _method_lines(
        ax, runs, lambda r: (_column(r.evaluations, "steps"), _column(r.evaluations, metric)), 1.8
    )
    baselines = [r.baseline for r in runs if math.isfinite(r.baseline)]
    if baselines:
        ax.axhline(
            float(np.mean(baselines)),
            color="k",
            ls="--",
            lw=1.4,
            label=BASELINE_LABEL,
        )
    which = {
        "distance_stacked": "all evaluation frames stacked",
        "distance_mean": "mean over evaluation episodes",
    }[metric]
    _steps_axes(
        ax,
        distance_label(ground, positions),
        title or f"{task_title(task)}: distance to the demonstrations ({which})",
    )
    return fig


def _one_distance(runs: Sequence[RunRecord]) -> tuple[str, str]:
    """The ground cost and position features all ``runs`` measure their distance with."""
    costs = {(r.ground, r.positions) for r in runs}
    if len(costs) > 1:
        raise ValueError(
            f"runs measure distance differently ({sorted(costs)}: ground cost, "
            "position features): they cannot share an axis"
        )
    return costs.pop()


def _column(table: dict[str, np.ndarray], name: str) -> np.ndarray:
    return table.get(name, np.array([]))


def _method_lines(
    ax: Axes,
    runs: Sequence[RunRecord],
    curve: Callable[[RunRecord], tuple[np.ndarray, np.ndarray]],
    lw: float,
) -> None:
    """One line per method: the mean over its seeds of ``curve(run)`` (steps, values), ± the
    std shaded where it has more than one seed; markers on a short line."""
    for (_, method), group in group_runs(runs).items():
        steps, mean, std = mean_std_over_seeds([curve(r) for r in group])
        if not len(steps):
            continue
        colour, seeds = method_colour(method), len(group)
        label = f"{method} ({seeds_text(seeds)})"
        marker = "o" if len(steps) < 15 else None
        ax.plot(steps, mean, color=colour, lw=lw, marker=marker, ms=3, label=label)
        if seeds > 1:
            ax.fill_between(steps, mean - std, mean + std, color=colour, alpha=0.2, lw=0)


def _steps_axes(ax: Axes, ylabel: str, title: str) -> None:
    """Label a quantity-vs-environment-steps axes: from 0, grid, legend, title."""
    steps_axis(ax)
    ax.set_ylabel(ylabel)
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title(title, fontsize=10)


def _time_limit(run: RunRecord) -> int | None:
    """The run's episode time limit: its ``schedule.max_episode_steps`` or its task's."""
    if run.time_limit is not None:
        return int(run.time_limit)
    try:
        return gym.spec(TASKS[run.task].env_id).max_episode_steps
    except gym.error.Error:  # environments not registered in this process
        return None


def moving_mean(values: np.ndarray, window: int) -> np.ndarray:
    """Mean of the last ``window`` values at each index (fewer at the start)."""
    if not len(values):
        return values
    csum = np.cumsum(np.insert(np.asarray(values, dtype=np.float64), 0, 0.0))
    idx = np.arange(1, len(values) + 1)
    start = np.maximum(idx - window, 0)
    return (csum[idx] - csum[start]) / (idx - start)


def episode_length_figure(
    runs: Sequence[RunRecord], window: int = 20, max_length: int | None = None
) -> Figure:
    """Training episode length vs environment steps: a moving mean over ``window`` episodes per
    run, mean ± std over seeds per method; ``max_length`` (the time limit) dotted."""
    task = check_one_task(runs)
    fig = new_figure((7.0, 3.6))
    ax = fig.add_subplot()
    _method_lines(
        ax,
        runs,
        lambda r: (
            _column(r.episodes, "steps"),
            moving_mean(_column(r.episodes, "length"), window),
        ),
        1.5,
    )
    if max_length is not None:
        ax.axhline(max_length, color="k", ls=":", lw=1.2, label=f"time limit ({max_length})")
    _steps_axes(
        ax,
        f"episode length (steps; moving mean\nover {window} training episodes)",
        f"{task_title(task)}: training episode length",
    )
    return fig


def morphology_figure(runs: Sequence[RunRecord], title: str | None = None) -> Figure:
    """Each morphology parameter ξ_i against environment steps: one panel per parameter (in
    words with its unit, bounds as limits), one line per seed (colour per method, style per
    seed), the default body dotted and the demonstrator's, where known, dash-dotted.

    The value at each logged step is the body used for the block of episodes ending there.
    """
    task = check_one_task(runs)
    space = task_space(task)
    fig, axes = parameter_panels(space, (3.6, 2.6), 0.4)
    groups = group_runs(runs)
    for i, ax in enumerate(axes):
        for (_, method), group in groups.items():
            for j, r in enumerate(group):
                style = SEED_STYLES[j % len(SEED_STYLES)]
                _morphology_line(ax, r, space.names[i], seed_colour(method, j), style)
    reference_bodies(axes, space, task, runs[0].path if runs else None)
    panel_legend(fig, axes)
    fig.suptitle(
        title or f"{task_title(task)}: morphology parameters over training (one line per seed)",
        fontsize=11,
    )
    return fig


def panel_legend(fig: Figure, axes: Sequence[Axes]) -> None:
    """One legend below the panels, from the first panel's labelled lines."""
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=min(4, len(labels)), fontsize=8)


@functools.lru_cache(maxsize=8)
def demonstrator_body(
    task: str, run_dir: str | os.PathLike | None = None
) -> tuple[str, dict[str, float]] | None:
    """The demonstrator and its body by parameter name, as the demonstrations' provenance
    records it: those ``run_dir`` trained on (its manifest; a robot given by files records its
    demonstrator there), else built-in ``task``'s shipped ones; ``None`` where that is not known
    (human motion capture, demonstrations not at hand)."""
    provenance = None
    if run_dir is not None:
        with contextlib.suppress(OSError, CoilError), contextlib.redirect_stderr(io.StringIO()):
            demos = run_demonstrations(run_dir)
            provenance = demos.provenance if demos is not None else None
    if provenance is None and task in TASKS:
        with contextlib.suppress(OSError, ValueError):
            provenance = TASKS[task].demos().provenance
    if not provenance:
        return None
    names, values = provenance.get("morphology_names"), provenance.get("morphology")
    if not names or values is None or len(names) != len(values):
        return None
    who = TASKS[task].demonstrator if task in TASKS else provenance.get("body", "demonstrator")
    return who, dict(zip(names, map(float, values), strict=True))


def reference_bodies(
    axes: Sequence[Axes],
    space: MorphologySpace,
    task: str,
    run_dir: str | os.PathLike | None = None,
) -> None:
    """The default body (dotted) and the demonstrator's (dash-dotted, where known: see
    :func:`demonstrator_body`) on each parameter's panel. A segment the demonstrator lacks is
    drawn at the parameter's lower bound (the nearest the imitator comes to not having it)."""
    known = demonstrator_body(task, run_dir)
    for i, ax in enumerate(axes):
        ax.axhline(space.defaults[i], color="0.5", ls=":", lw=1.0, label=DEFAULT_BODY_LABEL)
        if known is not None:
            who, body = known
            lacks = any(n not in body for n in space.names)
            label = f"demonstrator's body ({who}{'; segments it lacks at 0' if lacks else ''})"
            value = body.get(space.names[i], space.lower[i])
            ax.axhline(value, color="k", ls="-.", lw=1.1, label=label)


def panel_grid(n: int, max_cols: int = 4) -> tuple[int, int]:
    """``(rows, cols)`` for ``n`` panels: few empty places and rows about 1.5 × as wide as tall
    (4: 2 × 2, 6: 2 × 3, 7: 2 × 4)."""

    def cost(cols: int) -> float:
        rows = math.ceil(n / cols)
        return rows * cols - n + abs(cols - 1.5 * rows)

    cols = min(range(1, min(n, max_cols) + 1), key=cost)
    return math.ceil(n / cols), cols


def parameter_panels(
    space: MorphologySpace, panel: tuple[float, float], legend_inches: float
) -> tuple[Figure, list[Axes]]:
    """A figure of one panel (``panel`` inches) per morphology parameter (:func:`panel_grid`),
    sharing the steps axis: each labelled with its parameter in words and its unit, limited to
    its bounds (3 % margin); the lowest panel of each column carries the steps ticks and label;
    ``legend_inches`` below for a legend."""
    n = space.dim
    rows, cols = panel_grid(n)
    fig = new_figure((panel[0] * cols, panel[1] * rows + legend_inches))
    axes = list(np.atleast_1d(fig.subplots(rows, cols, sharex=True, squeeze=False)).ravel())
    for ax in axes[n:]:
        ax.remove()
    for i, ax in enumerate(axes[:n]):
        span = space.upper[i] - space.lower[i]
        ax.set_ylim(space.lower[i] - 0.03 * span, space.upper[i] + 0.03 * span)
        ax.set_ylabel(parameter_label(space, i), fontsize=9)
        steps_axis(ax)
        bottom = i + cols >= n  # nothing below it
        ax.tick_params(axis="x", labelbottom=bottom)
        if not bottom:
            ax.set_xlabel("")
        ax.grid(alpha=0.3)
    return fig, axes[:n]


def _morphology_line(ax: Axes, run: RunRecord, name: str, colour, style: str) -> None:
    """Parameter ``name`` of ``run``'s bodies over steps, each held until its block ended."""
    steps, values = _column(run.morphologies, "steps"), _column(run.morphologies, f"xi_{name}")
    if not len(steps):
        return
    x = np.concatenate([[0.0], steps])
    y = np.concatenate([values[:1], values])
    label = f"{run.method} s{run.seed}"
    ax.plot(x, y, drawstyle="steps-pre", color=colour, ls=style, lw=1.3, label=label)


def save_figure(fig: Figure, prefix: str | os.PathLike, dpi: int = 150) -> list[Path]:
    """Write ``prefix.png`` and ``prefix.pdf``; returns both paths."""
    prefix = Path(prefix)
    prefix.parent.mkdir(parents=True, exist_ok=True)
    paths = [prefix.with_name(prefix.name + ext) for ext in (".png", ".pdf")]
    for path in paths:
        fig.savefig(path, dpi=dpi)
    return paths


def default_prefix(runs: Sequence[RunRecord]) -> Path:
    """``<common folder of the runs>/<task>``: beside the runs, named by task."""
    common = Path(os.path.commonpath([str(r.path.resolve()) for r in runs]))
    if len(runs) == 1:
        common = runs[0].path
    return common / runs[0].task


def plot_runs(
    paths: Iterable[str | os.PathLike],
    out_prefix: str | os.PathLike | None = None,
    metric: str = "distance_stacked",
    note: Callable[[str], None] | None = None,
) -> list[Path]:
    """The distance figure (and, where a method adapts the body, the morphology figure; on a
    terminating task, the episode-length figure) of the runs in ``paths`` (one task), saved as
    ``PREFIX_distance``, ``PREFIX_morphology`` and ``PREFIX_episode_length`` (PNG + PDF).
    ``note`` hears of each run that is unfinished (live or interrupted): it shows its rows so
    far. Returns the files written."""
    runs = load_runs(paths)
    for run in runs:
        text = RunDir(run.path).unfinished_note() if note is not None else None
        if text is not None:
            note(f"{text}; plotting its rows so far")
    task = check_one_task(runs)
    prefix = Path(out_prefix) if out_prefix is not None else default_prefix(runs)
    written = save_figure(distance_figure(runs, metric), f"{prefix}_distance")
    adapting = [r for r in runs if adapts_morphology(r.method)]
    if adapting:
        written += save_figure(morphology_figure(adapting), f"{prefix}_morphology")
    if task in TASKS and TASKS[task].absorbing:  # episodes end early: show whether they last
        limits = {_time_limit(r) for r in runs} - {None}
        written += save_figure(
            episode_length_figure(runs, max_length=limits.pop() if len(limits) == 1 else None),
            f"{prefix}_episode_length",
        )
    return written
