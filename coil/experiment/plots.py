"""Figures from run directories, in the style of the paper's Fig. 4–8.

- :func:`distance_figure`: the Wasserstein distance to the demonstrations (``evaluations.csv``)
  against environment steps, mean ± std over seeds, one line per method, the demonstrations
  baseline dashed (Fig. 4–7).
- :func:`morphology_figure`: each morphology parameter against environment steps, one panel per
  parameter with its unit, one line per seed (Fig. 8).
- :func:`episode_length_figure`: training episode length against environment steps (a moving
  mean over episodes), for terminating tasks: does the imitator learn to stay up?

Runs are grouped by (task, method); runs of different tasks never share a panel, because their
distances live in different feature spaces. Functions return Matplotlib figures (drawn on the Agg
canvas, no display needed) so callers and tests can inspect them; :func:`save_figure` writes PNG
and PDF.
"""

from __future__ import annotations

import csv
import functools
import json
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import EngFormatter

from coil.robots.morphology import MorphologySpace

METRICS = ("distance_stacked", "distance_mean")
# Fixed colours so a method looks the same in every figure (CoIL blue and SAIL green, as in
# the paper's Fig. 5–6).
METHOD_COLOURS = {
    "coil": "C0",
    "sail": "C2",
    "gail": "C3",
    "coil-gail": "C4",
    "coil-pwil": "C5",
    "coil-rs": "C1",
    "coil-cmaes": "C6",
    "qfunc": "C8",
    "pwil": "C9",
}
UNIT_TEXT = {"m": "m", "x": "× default"}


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


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    """A CSV table as float columns (blank cells become NaN); missing file → empty."""
    if not path.exists():
        return {}
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        return {}
    header, body = rows[0], [r for r in rows[1:] if r]
    out = {}
    for k, name in enumerate(header):
        values = []
        for r in body:
            try:
                values.append(float(r[k]) if k < len(r) and r[k] != "" else math.nan)
            except ValueError:
                values.append(math.nan)
        out[name] = np.asarray(values, dtype=np.float64)
    return out


def load_run(path: str | os.PathLike) -> RunRecord:
    """Read a run directory's config, summary and metric tables."""
    path = Path(path)
    config_file = path / "config.json"
    if not config_file.exists():
        raise FileNotFoundError(f"{path} is not a run directory (no config.json)")
    config = json.loads(config_file.read_text())
    summary_file = path / "summary.json"
    summary = json.loads(summary_file.read_text()) if summary_file.exists() else None
    metric = config.get("metric", {})
    return RunRecord(
        path=path,
        task=config["task"],
        method=config["method"],
        seed=int(config["seed"]),
        ground=metric.get("ground", "euclidean"),
        positions=metric.get("positions", "norm"),
        summary=summary,
        evaluations=_read_csv(path / "evaluations.csv"),
        morphologies=_read_csv(path / "morphologies.csv"),
        episodes=_read_csv(path / "episodes.csv"),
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


def distance_label(ground: str, positions: str) -> str:
    """Axis label naming the distance, its ground cost and its unit."""
    symbol, cost, power = {
        "euclidean": ("W₁", "Euclidean ground cost", ""),
        "sqeuclidean": ("W₂²", "squared Euclidean ground cost", "²"),
    }.get(ground, ("W", f"{ground} ground cost", ""))
    unit = "unitless" if positions == "norm" else f"m{power}"
    return f"Wasserstein distance {symbol}\n({cost}, pos_{positions} markers; {unit})"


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


def _new_figure(figsize: tuple[float, float]) -> Figure:
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def distance_figure(
    runs: Sequence[RunRecord], metric: str = "distance_stacked", title: str | None = None
) -> Figure:
    """Distance to the demonstrations vs environment steps: one line per method (mean ± std over
    seeds, shaded), the demonstrations baseline dashed. ``runs`` must share a task."""
    if metric not in METRICS:
        raise ValueError(f"metric is {metric!r}; expected one of {', '.join(METRICS)}")
    task = check_one_task(runs)
    costs = {(r.ground, r.positions) for r in runs}
    if len(costs) > 1:
        raise ValueError(
            f"runs measure distance differently ({sorted(costs)}: ground cost, "
            "position features): they cannot share an axis"
        )
    ground, positions = costs.pop()
    fig = _new_figure((7.0, 4.2))
    ax = fig.add_subplot()
    for k, ((_, method), group) in enumerate(group_runs(runs).items()):
        curves = [
            (r.evaluations.get("steps", np.array([])), r.evaluations.get(metric, np.array([])))
            for r in group
        ]
        steps, mean, std = mean_std_over_seeds(curves)
        if not len(steps):
            continue
        colour = METHOD_COLOURS.get(method, f"C{(k + 3) % 10}")
        seeds = len(group)
        ax.plot(
            steps,
            mean,
            color=colour,
            lw=1.8,
            marker="o" if len(steps) < 15 else None,
            ms=3,
            label=f"{method} ({seeds} seed{'s' if seeds != 1 else ''})",
        )
        if seeds > 1:
            ax.fill_between(steps, mean - std, mean + std, color=colour, alpha=0.2, lw=0)
    baselines = [r.baseline for r in runs if math.isfinite(r.baseline)]
    if baselines:
        ax.axhline(
            float(np.mean(baselines)),
            color="k",
            ls="--",
            lw=1.4,
            label="demonstrations (between episodes)",
        )
    ax.set_xlabel("environment steps")
    ax.set_ylabel(distance_label(ground, positions))
    ax.xaxis.set_major_formatter(EngFormatter(sep=""))
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    which = (
        "all evaluation frames stacked"
        if metric == "distance_stacked"
        else "mean over evaluation episodes"
    )
    ax.set_title(
        title or f"{task}: distance to the demonstrations\n({which}; mean ± std over seeds)",
        fontsize=10,
    )
    return fig


def _time_limit(run: RunRecord) -> int | None:
    """The run's episode time limit: its ``schedule.max_episode_steps`` or its task's."""
    config = json.loads((run.path / "config.json").read_text())
    limit = config.get("schedule", {}).get("max_episode_steps")
    if limit is not None:
        return int(limit)
    import gymnasium as gym

    from coil.experiment.tasks import TASKS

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
    fig = _new_figure((7.0, 3.6))
    ax = fig.add_subplot()
    for k, ((_, method), group) in enumerate(group_runs(runs).items()):
        curves = [
            (
                r.episodes.get("steps", np.array([])),
                moving_mean(r.episodes.get("length", []), window),
            )
            for r in group
        ]
        steps, mean, std = mean_std_over_seeds(curves)
        if not len(steps):
            continue
        colour = METHOD_COLOURS.get(method, f"C{(k + 3) % 10}")
        ax.plot(steps, mean, color=colour, lw=1.5, label=f"{method} ({len(group)} seed(s))")
        if len(group) > 1:
            ax.fill_between(steps, mean - std, mean + std, color=colour, alpha=0.2, lw=0)
    if max_length is not None:
        ax.axhline(max_length, color="k", ls=":", lw=1.2, label=f"time limit ({max_length})")
    ax.set_xlabel("environment steps")
    ax.set_ylabel(f"episode length (mean of {window})")
    ax.xaxis.set_major_formatter(EngFormatter(sep=""))
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"{task}: training episode length", fontsize=10)
    return fig


@functools.lru_cache(maxsize=8)
def task_space(task: str) -> MorphologySpace:
    """The imitator's morphology space of ``task`` (names, units, bounds, defaults)."""
    from coil.experiment.tasks import get_task

    env = get_task(task).make_env()
    try:
        return env.unwrapped.robot.space
    finally:
        env.close()


def morphology_figure(runs: Sequence[RunRecord], title: str | None = None) -> Figure:
    """Each morphology parameter ξ_i against environment steps: one panel per parameter (its unit,
    bounds as limits, the default dotted), one line per seed (colour per method, style per seed).

    The value at each logged step is the body used for the block of episodes ending there.
    """
    task = check_one_task(runs)
    space = task_space(task)
    n = space.dim
    cols = min(3, n)
    rows = math.ceil(n / cols)
    fig = _new_figure((3.6 * cols, 2.6 * rows + 0.4))
    axes = np.atleast_1d(fig.subplots(rows, cols, sharex=True, squeeze=False)).ravel()
    styles = ("-", "--", ":", "-.")
    groups = group_runs(runs)
    for i, (name, unit) in enumerate(zip(space.names, space.units, strict=True)):
        ax = axes[i]
        for k, ((_, method), group) in enumerate(groups.items()):
            colour = METHOD_COLOURS.get(method, f"C{(k + 3) % 10}")
            for j, r in enumerate(group):
                steps = r.morphologies.get("steps", np.array([]))
                values = r.morphologies.get(f"xi_{name}", np.array([]))
                if not len(steps):
                    continue
                x = np.concatenate([[0.0], steps])
                y = np.concatenate([values[:1], values])
                ax.plot(
                    x,
                    y,
                    drawstyle="steps-pre",
                    color=colour,
                    ls=styles[j % len(styles)],
                    lw=1.3,
                    label=f"{method} s{r.seed}",
                )
        ax.axhline(space.defaults[i], color="0.5", ls=":", lw=1.0, label="default")
        span = space.upper[i] - space.lower[i]
        ax.set_ylim(space.lower[i] - 0.03 * span, space.upper[i] + 0.03 * span)
        ax.set_ylabel(f"{name} ({UNIT_TEXT.get(unit, unit)})")
        ax.xaxis.set_major_formatter(EngFormatter(sep=""))
        ax.grid(alpha=0.3)
    for ax in axes[n:]:
        ax.set_visible(False)
    for ax in axes[max(0, n - cols) : n]:
        ax.set_xlabel("environment steps")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=min(6, len(labels)), fontsize=8)
    fig.suptitle(
        title or f"{task}: morphology parameters over training (one line per seed)", fontsize=11
    )
    return fig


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
) -> list[Path]:
    """The distance figure (and, where a method adapts the body, the morphology figure) of the
    runs in ``paths`` (one task), saved as ``PREFIX_distance`` and ``PREFIX_morphology``
    (PNG + PDF). Returns the files written."""
    from coil.experiment.tasks import METHODS

    runs = load_runs(paths)
    check_one_task(runs)
    prefix = Path(out_prefix) if out_prefix is not None else default_prefix(runs)
    written = save_figure(distance_figure(runs, metric), f"{prefix}_distance")
    adapting = [r for r in runs if r.method not in METHODS or METHODS[r.method].adapts_morphology]
    if adapting:
        written += save_figure(morphology_figure(adapting), f"{prefix}_morphology")
    from coil.experiment.tasks import TASKS

    task = runs[0].task
    if task in TASKS and TASKS[task].absorbing:  # episodes end early: show whether they last
        limits = {_time_limit(r) for r in runs} - {None}
        written += save_figure(
            episode_length_figure(runs, max_length=limits.pop() if len(limits) == 1 else None),
            f"{prefix}_episode_length",
        )
    return written
