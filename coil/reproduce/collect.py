"""A study's run directories: copying finished runs in (``--collect``) and reading them back.

Run directories are committed without their checkpoints, replays, TensorBoard events and
policies over 1 MB (:func:`copy_run`); ``summary.json`` stays, so the sweep still sees them as
finished. Everything here reads a run through :class:`~coil.runs.rundir.RunDir` (by way of
:func:`~coil.results.plots.load_run`), so its config and summary are verified.
"""

from __future__ import annotations

import dataclasses
import shutil
from collections.abc import Callable, Sequence
from pathlib import Path

from coil.errors import RunDirectoryError
from coil.results.plots import RunRecord, load_run
from coil.runs.rundir import RunDir
from coil.train.sweep import RunSpec

# What a committed run directory leaves out: regenerable or large, never read by the figures.
EXCLUDED_DIRS = ("checkpoint", "checkpoint.old", "checkpoint.tmp", "tensorboard", ".cache")
MAX_POLICY_BYTES = 1_000_000


# ----------------------------------------------------------------------------------- copying
def _excluded(path: Path) -> bool:
    if path.is_dir():
        return path.name in EXCLUDED_DIRS
    return path.name == "policy.pt" and path.stat().st_size > MAX_POLICY_BYTES


def copy_run(source: Path, dest: Path) -> list[str]:
    """Copy a finished run's files, leaving out checkpoints, replays, TensorBoard events and a
    policy over 1 MB; returns the names copied."""
    dest.mkdir(parents=True, exist_ok=True)
    copied = []
    for path in sorted(source.iterdir()):
        if _excluded(path):
            continue
        if path.is_dir():
            shutil.copytree(path, dest / path.name, dirs_exist_ok=True)
        else:
            shutil.copy2(path, dest / path.name)
        copied.append(path.name)
    return copied


def source_of(spec: RunSpec, source: str | Path) -> Path:
    """Where ``spec``'s run lies under ``source`` (the same ``TASK/METHOD/sSEED`` layout)."""
    return Path(source) / spec.dir.relative_to(spec.dir.parent.parent.parent)


def collect_runs(
    specs: Sequence[RunSpec], source: str | Path, log: Callable[[str], None] = print
) -> dict[str, list[str]]:
    """Copy the finished runs of ``specs`` found under ``source`` (:func:`source_of`) into their
    directories; a run already finished at its destination is kept.

    Returns ``{"copied": [...], "kept": [...], "unfinished": [...]}`` (destination paths)."""
    if not Path(source).is_dir():
        raise RunDirectoryError(f"--collect {source}: no such directory")
    out: dict[str, list[str]] = {"copied": [], "kept": [], "unfinished": []}
    for spec in specs:
        src = source_of(spec, source)
        if spec.status == "done":
            out["kept"].append(str(spec.dir))
        elif RunDir(src).status != "done":
            out["unfinished"].append(str(spec.dir))
        else:
            if spec.dir.exists():
                shutil.rmtree(spec.dir)  # an unfinished copy: replaced by the finished run
            copy_run(src, spec.dir)
            out["copied"].append(str(spec.dir))
            log(f"collected {src} -> {spec.dir}")
    return out


# ----------------------------------------------------------------------------------- reading
def finished_runs(specs: Sequence[RunSpec]) -> tuple[list[RunRecord], list[RunSpec]]:
    """The finished runs of ``specs`` (read) and the specs that are not finished."""
    done, missing = [], []
    for spec in specs:
        if spec.run.finished:
            done.append(load_run(spec.dir))
        else:
            missing.append(spec)
    return done, missing


def labelled_runs(specs: Sequence[RunSpec]) -> list[RunRecord]:
    """Every run of ``specs`` that has started (its config and first evaluation written), its
    ``method`` replaced by its folder's label (so a control arm, e.g. a sail run on a pinned
    body, is drawn and counted apart from its method's runs)."""
    runs = []
    for spec in specs:
        if (spec.dir / "config.json").exists() and (spec.dir / "evaluations.csv").exists():
            runs.append(dataclasses.replace(load_run(spec.dir), method=spec.dir.parent.name))
    return runs


def select(runs: Sequence[RunRecord], task: str, *methods: str) -> list[RunRecord]:
    """The runs of ``task`` (and of ``methods``, where named)."""
    return [r for r in runs if r.task == task and (not methods or r.method in methods)]
