"""Sweeps: every task × method × seed as a Ray task, resumable, summarised in a table.

Each run is one ``@ray.remote(num_cpus=1)`` task writing ``OUT/TASK/METHOD/sSEED``. Runs use one
thread each (``OMP_NUM_THREADS=1`` in the workers' environment and ``RunConfig.threads = 1``) so
that Ray's one-CPU-per-run bookkeeping matches what a run really uses: more threads per run on a
shared core only slow every run down.

Resuming is by the run directories alone: a run with ``summary.json`` is finished and left alone;
one with a checkpoint continues from it (``CoImitation.run(resume=True)``, with the config it was
started with); anything else is started from scratch (a run killed before its first checkpoint
has nothing to resume, so the files it wrote are removed; other files there are kept).
Re-running the same ``coil sweep`` command after an interruption therefore repeats no finished
work.

While runs train, the driver shows runs done, running and left, each running run's steps and
last W₁ and an ETA (:class:`SweepProgress`, read from the run directories' tables): redrawn on a
terminal, plain lines in a log; each run's own plain progress lines go to its ``sweep.log``.

On a cluster (``address``), every node needs coil installed and ``OUT`` on a filesystem they
all see; the driver only schedules and reads the run directories.

At the end the sweep writes ``OUT/results.md`` and ``OUT/results.csv`` (task × method: final
distance mean ± std over seeds, best morphology) and, given a plotting function (``coil sweep``
passes :func:`coil.results.plots.plot_runs`, a layer above this one), the figures per task under
``OUT/figures/``.
"""

from __future__ import annotations

import contextlib
import csv
import itertools
import json
import math
import os
import shutil
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from coil.config import RunConfig, run_threads
from coil.config.device import apply_threads
from coil.demos.format import Demonstrations
from coil.errors import require_module
from coil.runs.lock import refuse_if_live
from coil.runs.manifest import clear_run_files
from coil.runs.rundir import RunDir
from coil.tasks import get_method, get_task, task_space
from coil.train.callbacks import duration, interactive
from coil.train.loop import CoImitation

#: Makes one task's figures from its run directories in a folder; returns the files written.
Plot = Callable[[list[Path], Path], list[Path]]

#: What to install for a sweep (coil sweep, coil reproduce): coil's [ray] extra.
RAY_PIP = '"coil-coimitation[ray]"'

WORKER_ENV = {
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
}


@dataclass
class RunSpec:
    """One run of the sweep: where it lives and the config it starts with."""

    task: str
    method: str
    seed: int
    dir: Path
    config: dict[str, Any]
    demos: str | None = None

    @property
    def run(self) -> RunDir:
        return RunDir(self.dir)

    @property
    def status(self) -> str:
        """``done`` (summary.json), ``resume`` (a checkpoint) or ``new``: :attr:`RunDir.status`."""
        return self.run.status


def run_status(run_dir: str | os.PathLike) -> str:
    """:attr:`RunDir.status` of ``run_dir`` (``done``, ``resume`` or ``new``)."""
    return RunDir(run_dir).status


def plan(
    tasks: Sequence[str],
    methods: Sequence[str],
    seeds: Sequence[int],
    out: str | Path,
    steps: int | None = None,
    overrides: dict[str, Any] | None = None,
    base: RunConfig | None = None,
    demos: dict[str, str] | None = None,
) -> list[RunSpec]:
    """The runs of a sweep, validated before anything starts (a bad task, method or key fails
    here, not hours later on a worker)."""
    if not tasks or not methods or not seeds:
        raise ValueError("a sweep needs at least one task, one method and one seed")
    for name in tasks:
        get_task(name)
    for name in methods:
        get_method(name)
    unknown = set(demos or {}) - set(tasks)
    if unknown:
        raise ValueError(f"demonstrations given for tasks not in the sweep: {sorted(unknown)}")
    budget = {"schedule.total_steps": int(steps)} if steps is not None else {}
    base = base if base is not None else RunConfig()
    specs = []
    for task, method, seed in itertools.product(tasks, methods, map(int, seeds)):
        run = {"task": task, "method": method, "seed": seed, **budget, **(overrides or {})}
        config = base.with_overrides(run).replace(threads=1)  # one Ray CPU: one thread per run
        path = Path(out) / task / method / f"s{seed}"
        specs.append(RunSpec(task, method, seed, path, config.to_dict(), (demos or {}).get(task)))
    return specs


def execute(spec: RunSpec) -> dict[str, Any]:
    """Run (or resume) one spec in this process; its output goes to ``RUN_DIR/sweep.log``."""
    for key, value in WORKER_ENV.items():  # for what reads them later (threads, rendering)
        os.environ.setdefault(key, value)
    apply_threads(1)
    status = spec.status
    if status == "done":
        return spec.run.summary()
    if spec.dir.exists():
        refuse_if_live(spec.dir, f"{'restart' if status == 'new' else 'resume'} it")
    if status == "new" and spec.dir.exists():
        clear_run_files(spec.dir)  # killed before its first checkpoint: nothing to resume
    spec.dir.mkdir(parents=True, exist_ok=True)
    config = spec.run.config() if status == "resume" else RunConfig.from_dict(spec.config)
    config = config.replace(threads=1)
    apply_threads(run_threads(config))  # sac.num_threads, where set, as the loop's SAC had it
    demos = Demonstrations.load(spec.demos) if spec.demos else None
    with (
        (spec.dir / "sweep.log").open("a") as log,
        contextlib.redirect_stdout(log),
        contextlib.redirect_stderr(log),
    ):
        print(
            f"[{time.strftime('%Y-%m-%d %H:%M:%S')}] {status}: {spec.task} {spec.method} "
            f"s{spec.seed}",
            flush=True,
        )
        try:
            # progress on: stderr is sweep.log, not a terminal, so plain lines every minute
            run = CoImitation(config, spec.dir, demos=demos, progress=True)
            return run.run(resume=status == "resume")
        except Exception:
            traceback.print_exc()  # into sweep.log, where the driver's message points
            raise


def _remote_execute():
    """``execute`` as a Ray task (created lazily so importing this module needs no Ray)."""
    import ray  # optional (coil's [ray] extra): imported where a sweep runs

    @ray.remote(num_cpus=1, max_retries=0)
    def run_remote(spec: RunSpec) -> dict[str, Any]:
        try:
            return {"ok": True, "summary": execute(spec)}
        except Exception:
            return {"ok": False, "error": traceback.format_exc()}

    return run_remote


def _start_ray(address: str | None, num_cpus: int | None) -> bool:
    """Connect to ``address`` or start a local Ray; returns whether this call started it."""
    import ray  # optional, as above

    if ray.is_initialized():
        return False
    runtime_env = {"env_vars": dict(WORKER_ENV)}
    if address:
        ray.init(address=address, runtime_env=runtime_env, log_to_driver=False)
    else:
        ray.init(
            num_cpus=num_cpus or os.cpu_count(),
            include_dashboard=False,
            runtime_env=runtime_env,
            log_to_driver=False,
        )
    return True


def run_sweep(
    specs: Sequence[RunSpec],
    address: str | None = None,
    num_cpus: int | None = None,
    log: Callable[[str], None] = print,
    gpus_per_run: float = 0.0,
    plot: Plot | None = None,
    progress: TextIO | None = None,
    progress_interval_s: float = 60.0,
) -> dict[str, Any]:
    """Run every unfinished spec on Ray, then write the results table and, with ``plot``, the
    figures of each task (``plot(run_dirs, folder)``; the CLI passes
    :func:`coil.results.plots.plot_runs`, which sits above this package).

    While runs train, :class:`SweepProgress` shows them on ``progress`` (default: stdout when
    the sweep starts): redrawn in place on a terminal, else plain lines every
    ``progress_interval_s`` seconds and whenever a run ends.

    ``gpus_per_run`` (e.g. 0.25: four runs share a GPU) only tells Ray's scheduler; the runs use
    the GPU when their config says ``device=cuda``.

    Returns ``{"skipped": [...], "ran": [...], "failed": {dir: traceback}, "table": path,
    "figures": [...]}``. A failed run does not stop the others; the table covers the runs that
    finished.
    """
    if not specs:
        raise ValueError("no runs to sweep")
    out = _sweep_root(specs)
    out.mkdir(parents=True, exist_ok=True)
    write_plan(specs, out)
    todo = [s for s in specs if s.status != "done"]
    skipped = [str(s.dir) for s in specs if s.status == "done"]
    for path in skipped:
        log(f"finished already: {path}")
    ran, failed = [], {}
    if todo:
        shown = SweepProgress(todo, len(skipped), progress, progress_interval_s)
        ran, failed = run_on_ray(todo, address, num_cpus, gpus_per_run, log, shown)
    table = write_results(specs, out)
    figures = write_figures(specs, out / "figures", plot, log) if plot is not None else []
    log(f"results: {table[0]} and {table[1]}")
    return {
        "skipped": skipped,
        "ran": ran,
        "failed": failed,
        "table": [str(p) for p in table],
        "figures": [str(p) for p in figures],
    }


def write_plan(specs: Sequence[RunSpec], out: Path) -> Path:
    """``OUT/sweep.json``: the sweep's runs (task, method, seed, directory, demonstrations)."""
    keys = ("task", "method", "seed", "dir", "demos")
    runs = [{k: str(s.dir) if k == "dir" else getattr(s, k) for k in keys} for s in specs]
    path = out / "sweep.json"
    path.write_text(json.dumps({"runs": runs}, indent=1))
    return path


def run_on_ray(
    todo: Sequence[RunSpec],
    address: str | None,
    num_cpus: int | None,
    gpus_per_run: float,
    log: Callable[[str], None],
    progress: SweepProgress,
) -> tuple[list[str], dict[str, str]]:
    """Each spec as a Ray task (starting a local Ray unless one runs or ``address`` names a
    cluster), logged as each ends, ``progress`` shown while they run; returns the directories
    that finished and ``{directory: traceback}`` of those that failed."""
    ray = require_module("ray", "running a sweep", RAY_PIP)
    started = _start_ray(address, num_cpus)
    try:
        remote = _remote_execute()
        if gpus_per_run:
            remote = remote.options(num_gpus=gpus_per_run)
        pending = {}
        for spec in todo:
            log(f"{'resuming' if spec.status == 'resume' else 'starting'}: {spec.dir}")
            pending[remote.remote(spec)] = spec
        ran, failed = [], {}
        t0 = time.perf_counter()
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1, timeout=POLL_S)
            if not done:
                progress.update()
                continue
            spec, result = pending.pop(done[0]), ray.get(done[0])
            progress.ended(spec, result["ok"])
            progress.say(log, _outcome(spec, result, (time.perf_counter() - t0) / 60))
            if result["ok"]:
                ran.append(str(spec.dir))
            else:
                failed[str(spec.dir)] = result["error"]
        return ran, failed
    finally:
        progress.close()
        if started:
            ray.shutdown()


# ------------------------------------------------------------------------------- progress
#: Seconds between looks at the running runs' tables (the terminal's redraw rate too).
POLL_S = 5.0


@dataclass
class RunProgress:
    """How far one run is, as its own tables say: steps done, of ``total``, and the distance
    (W₁, all frames stacked) of its last evaluation (None before the first)."""

    steps: int
    total: int
    distance: float | None


def run_progress(spec: RunSpec) -> RunProgress:
    """:class:`RunProgress` from the last rows of the run's ``episodes.csv`` and
    ``evaluations.csv`` (appended row by row as the run goes, so a live run's are current)."""
    steps = _last_cell(spec.dir / "episodes.csv", "steps")
    distance = _last_cell(spec.dir / "evaluations.csv", "distance_stacked")
    total = int(spec.config["schedule"]["total_steps"])
    return RunProgress(int(steps) if steps is not None else 0, total, distance)


def _last_cell(path: Path, column: str, tail: int = 16_384) -> float | None:
    """``column`` of the last complete row of the CSV table ``path`` (its last ``tail`` bytes
    only: a long run's table is megabytes); None without a row or a number there."""
    try:
        with path.open("rb") as f:
            header = next(csv.reader([f.readline().decode()]), [])
            rows_start = f.tell()
            start = max(rows_start, f.seek(0, os.SEEK_END) - tail)
            f.seek(start)
            lines = f.read().decode(errors="replace").split("\n")[:-1]  # complete lines
    except (FileNotFoundError, UnicodeDecodeError):
        return None
    for line in reversed(lines if start == rows_start else lines[1:]):  # no cut first line
        row = next(csv.reader([line]), [])
        if len(row) == len(header) and column in header:
            try:
                value = float(row[header.index(column)])
            except ValueError:
                return None
            return value if math.isfinite(value) else None
    return None


class SweepProgress:
    """What a sweep shows while its runs train: runs done, running and left, each running
    run's steps and last W₁, and an ETA from the steps per second the sweep has made so far.

    On a terminal the block is redrawn in place; anywhere else (a log file, a pipe) it is
    written as plain lines at most every ``interval_s`` seconds and when a run ends, never a
    redraw. A run counts as running once its ``sweep.log`` was written after the sweep began
    (:func:`execute` writes its first line there as it starts): the driver needs nothing from
    Ray's workers beyond the run directories, on a cluster too."""

    def __init__(
        self,
        todo: Sequence[RunSpec],
        finished_before: int = 0,
        stream: TextIO | None = None,
        interval_s: float = 60.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.todo, self.finished_before = list(todo), finished_before
        self.stream = stream if stream is not None else sys.stdout
        self.interval_s, self.clock = interval_s, clock
        self.terminal = interactive(self.stream)
        self.began, self.began_wall = clock(), time.time()
        self.first = {s.dir: run_progress(s).steps for s in self.todo}  # resumed runs' start
        self.outcome: dict[Path, bool] = {}  # ended runs: finished (True) or failed
        self._drawn, self._last = 0, -math.inf

    def ended(self, spec: RunSpec, ok: bool) -> None:
        self.outcome[spec.dir] = ok

    def running(self, spec: RunSpec) -> bool:
        """Started in this sweep (its ``sweep.log`` written since) and not ended."""
        if spec.dir in self.outcome:
            return False
        try:
            return (spec.dir / "sweep.log").stat().st_mtime >= self.began_wall - 1.0
        except FileNotFoundError:
            return False

    def lines(self) -> list[str]:
        """The summary line and one line per running run."""
        now = {s.dir: run_progress(s) for s in self.todo}
        running = [s for s in self.todo if self.running(s)]
        failed = sum(not ok for ok in self.outcome.values())
        done = self.finished_before + len(self.outcome) - failed
        left = len(self.todo) - len(self.outcome) - len(running)
        head = f"sweep: {done} done, {len(running)} running, {left} left"
        head += f" ({failed} failed)" if failed else ""
        head += f" of {len(self.todo) + self.finished_before}; {self._eta(now)}"
        return [head] + [f"  {_run_name(s)}: {_run_line(now[s.dir])}" for s in running]

    def _eta(self, now: dict[Path, RunProgress]) -> str:
        """The steps still to go over the steps per second made since the sweep began."""
        gained = remaining = 0
        for s in self.todo:
            p = now[s.dir]
            steps = p.total if self.outcome.get(s.dir) else p.steps
            gained += max(steps - self.first[s.dir], 0)
            remaining += 0 if s.dir in self.outcome else max(p.total - p.steps, 0)
        elapsed = self.clock() - self.began
        if remaining == 0:
            return "ETA 0:00:00"
        if gained == 0 or elapsed <= 0:
            return "ETA unknown (no steps yet)"
        rate = gained / elapsed
        return f"{rate:.1f} steps/s, ETA {duration(remaining / rate)}"

    def update(self, force: bool = False) -> None:
        """Redraw (a terminal), or write the lines when ``interval_s`` has passed (``force``:
        now)."""
        if not self.terminal and not force and self.clock() - self._last < self.interval_s:
            return
        self._last = self.clock()
        lines = self.lines()
        if self.terminal:
            width = max(shutil.get_terminal_size().columns - 1, 20)  # no wrap: redraw counts
            lines = [line[:width] for line in lines]
            self.clear()
            self._drawn = len(lines)
        self.stream.write("\n".join(lines) + "\n")
        self.stream.flush()

    def clear(self) -> None:
        """Remove the block drawn on a terminal (before other output)."""
        if self.terminal and self._drawn:
            self.stream.write(f"\x1b[{self._drawn}F\x1b[J")
            self._drawn = 0

    def say(self, log: Callable[[str], None], text: str) -> None:
        """``log(text)`` (a run ended) above the block, then the block as it is now."""
        self.clear()
        self.stream.flush()
        log(text)
        self.update(force=True)

    def close(self) -> None:
        """Leave the last block on a terminal as it is (it says how the sweep ended)."""
        self._drawn = 0


def _run_name(spec: RunSpec) -> str:
    return f"{spec.task}/{spec.method}/s{spec.seed}"


def _run_line(p: RunProgress) -> str:
    distance = "none yet" if p.distance is None else f"{p.distance:.3f}"
    return f"step {p.steps}/{p.total} ({100 * p.steps / max(p.total, 1):.1f} %), last W₁ {distance}"


def _outcome(spec: RunSpec, result: dict[str, Any], minutes: float) -> str:
    """The log line of a run that ended: its final distance, or its error's last line."""
    if result["ok"]:
        final = result["summary"].get("final_distance")
        return f"done ({minutes:.1f} min): {spec.dir} final distance {final}"
    last = result["error"].strip().splitlines()[-1]
    return f"FAILED ({minutes:.1f} min): {spec.dir}: {last} (see {spec.dir / 'sweep.log'})"


def _sweep_root(specs: Sequence[RunSpec]) -> Path:
    """``OUT`` of ``OUT/TASK/METHOD/sSEED``."""
    roots = {s.dir.parent.parent.parent for s in specs}
    if len(roots) != 1:
        raise ValueError(f"runs of one sweep must share one output folder, got {sorted(roots)}")
    return roots.pop()


def _fmt(x: float | None, digits: int = 4) -> str:
    return "" if x is None or not math.isfinite(x) else f"{x:.{digits}g}"


def results_rows(specs: Sequence[RunSpec]) -> list[dict[str, Any]]:
    """Per (task, method): finished seeds, final distance mean ± std (population std over
    seeds), the demonstrations baseline, and the best morphology: that of the seed with the
    lowest final distance (seeds can settle on different bodies, so no mean is taken)."""
    groups: dict[tuple[str, str], list[RunSpec]] = {}
    for s in specs:
        groups.setdefault((s.task, s.method), []).append(s)
    rows = []
    for (task, method), group in groups.items():
        summaries = [x for x in (s.run.summary() for s in group) if _scored(x)]
        finals = np.array([float(x["final_distance"]) for x in summaries], dtype=np.float64)
        row: dict[str, Any] = {
            "task": task,
            "method": method,
            "seeds": len(summaries),
            "seeds_planned": len(group),
        }
        row["final_distance_mean"] = float(finals.mean()) if len(finals) else None
        row["final_distance_std"] = float(finals.std()) if len(finals) else None
        baselines = [
            x["demonstrations_baseline"]
            for x in summaries
            if isinstance(x.get("demonstrations_baseline"), int | float)
        ]
        row["baseline"] = float(np.mean(baselines)) if baselines else None
        row["ground"] = summaries[0]["ground"] if summaries else ""
        if len(finals):
            best = summaries[int(np.argmin(finals))]
            row["best_seed"] = best["seed"]
            row["best_distance"] = float(best["final_distance"])
            morphology = best["best_morphology"]
            if get_method(method).adapts_morphology:
                row["best_morphology"] = _describe(task, morphology)
            else:
                row["best_morphology"] = "default body (not adapted)"
            row.update({f"xi_{k}": v for k, v in morphology.items()})
        rows.append(row)
    return rows


def _scored(summary: dict[str, Any] | None) -> bool:
    """A finished run with a final distance (a run too short to evaluate has none)."""
    return summary is not None and summary.get("final_distance") is not None


def _describe(task: str, morphology: dict[str, float]) -> str:
    space = task_space(task)
    return space.describe(np.array([morphology[n] for n in space.names]))


def write_results(specs: Sequence[RunSpec], out: Path) -> tuple[Path, Path]:
    """``results.csv`` (every column) and ``results.md`` (the readable table)."""
    rows = results_rows(specs)
    columns: list[str] = []
    for row in rows:
        columns += [k for k in row if k not in columns]
    csv_path, md_path = out / "results.csv", out / "results.md"
    with csv_path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        writer.writerows({k: ("" if v is None else v) for k, v in row.items()} for row in rows)
    lines = [
        "| task | method | seeds | final distance (mean ± std) | demonstrations | "
        "best morphology (seed) |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        mean, std = r["final_distance_mean"], r["final_distance_std"]
        dist = f"{_fmt(mean)} ± {_fmt(std, 2)}" if mean is not None else "—"
        if "best_seed" not in r:
            morph = "—"
        elif get_method(r["method"]).adapts_morphology:
            morph = f"{r['best_morphology']} (s{r['best_seed']})"
        else:
            morph = r["best_morphology"]
        lines.append(
            f"| {r['task']} | {r['method']} | {r['seeds']}/{r['seeds_planned']} | "
            f"{dist} | {_fmt(r['baseline'])} | {morph} |"
        )
    grounds = sorted({r["ground"] for r in rows if r["ground"]})
    note = (
        f"\nFinal distance: the last evaluation's Wasserstein distance (all evaluation frames "
        f"stacked; ground cost {', '.join(grounds) or 'n/a'}), mean ± std over the finished "
        "seeds. Demonstrations: the mean distance between demonstration episodes. Best "
        "morphology: that of the seed with the lowest final distance.\n"
    )
    md_path.write_text("\n".join(lines) + "\n" + note)
    return csv_path, md_path


def write_figures(
    specs: Sequence[RunSpec], folder: Path, plot: Plot, log: Callable[[str], None] = print
) -> list[Path]:
    """Per task, ``plot``'s figures of its runs that have evaluations, in ``folder/TASK``."""
    written: list[Path] = []
    for task in dict.fromkeys(s.task for s in specs):
        dirs = [s.dir for s in specs if s.task == task and (s.dir / "evaluations.csv").exists()]
        if not dirs:
            continue
        try:
            written += plot(dirs, folder / task)
        except Exception as exc:  # a figure must not cost the table
            log(f"figures for {task} failed: {exc}")
            print(traceback.format_exc(), file=sys.stderr)
    return written
