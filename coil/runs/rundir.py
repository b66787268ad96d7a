"""A run directory and the files it owns, so each consumer loads only what it needs.

``coil evaluate``, ``coil video``, ``coil plot``, ``coil sweep`` and ``coil reproduce`` read a run
through this class: the body from ``final_morphology.json``, the policy from ``policy.pt`` (or the
checkpoint's agent while the run is unfinished), tables from their CSV files, the optimiser's
history from the checkpoint's ``state.json`` (exact) or ``morphologies.csv``. Every file is
checked against the run's manifest before it is used (a run without one is refused unless the
command accepts unverified runs, ``--unverified``); nothing here builds environments or networks
beyond the one asked for.
A run may be read while it is written (its writer renames whole files into place): readers say
so (:meth:`RunDir.unfinished_note`) and retry a checkpoint swapped away under them.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from coil.config import RunConfig
from coil.errors import IntegrityError, RunDirectoryError
from coil.io import load_torch, read_json_object, sha256_file
from coil.morpho.base import PROBE
from coil.rl.sac import SAC
from coil.robots.morphology import MorphologySpace
from coil.runs.checkpoint import decode
from coil.runs.lock import live_writer, unfinished_note
from coil.runs.logger import read_table
from coil.runs.manifest import CHECKPOINT_FORMAT, Manifest, verify_run

CHECKPOINTS = ("checkpoint", "checkpoint.old")


class RunDir:
    """The files of one run: ``config.json``, ``summary.json``, ``final_morphology.json``,
    ``policy.pt``, the CSV tables and ``checkpoint/``."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)

    def __fspath__(self) -> str:
        return str(self.path)

    def __truediv__(self, name: str) -> Path:
        return self.path / name

    def __repr__(self) -> str:
        return f"RunDir({str(self.path)!r})"

    # ------------------------------------------------------------------ status
    @property
    def finished(self) -> bool:
        return (self.path / "summary.json").exists()

    @property
    def checkpoint(self) -> Path | None:
        """The newest complete checkpoint directory, or ``None``."""
        for name in CHECKPOINTS:
            if (self.path / name / "state.json").exists():
                return self.path / name
        return None

    @property
    def writer(self) -> dict[str, Any] | None:
        """The process writing this run now (pid, host, command, started), or ``None``."""
        return live_writer(self.path)

    def unfinished_note(self) -> str | None:
        """What a reader says of a run it reads before it finished (live or interrupted)."""
        return unfinished_note(self.path, self.finished)

    @property
    def status(self) -> str:
        """``done`` (summary.json), ``resume`` (a checkpoint) or ``new``."""
        if self.finished:
            return "done"
        return "resume" if self.checkpoint is not None else "new"

    # ------------------------------------------------------------------ files
    def config(self) -> RunConfig:
        """``config.json``, verified against the run's manifest."""
        return RunConfig.load(self._verified_config())

    def config_json(self) -> dict[str, Any]:
        """``config.json`` as the run wrote it (verified): the settings it recorded, before
        :class:`RunConfig` fills in defaults that a run older than an option did not have."""
        return read_json_object(self._verified_config(), "run config")

    def _verified_config(self) -> Path:
        if not self.path.is_dir():
            raise RunDirectoryError(f"{self.path} is not a run directory (no such directory)")
        if not (self.path / "config.json").exists():
            raise RunDirectoryError(f"{self.path} is not a run directory (no config.json)")
        verify_run(self.path, ["config.json"])
        return self.path / "config.json"

    def summary(self) -> dict[str, Any] | None:
        """``summary.json`` of a finished run (verified), ``None`` while it runs."""
        if not self.finished:
            return None
        verify_run(self.path, ["summary.json"])
        return read_json_object(self.path / "summary.json", "run summary")

    def final_morphology(self, names: tuple[str, ...] | list[str]) -> np.ndarray | None:
        """The reported body ξ in ``names`` order (``final_morphology.json``); ``None`` while the
        run is unfinished."""
        path = self.path / "final_morphology.json"
        if not path.exists():
            return None
        verify_run(self.path, ["final_morphology.json"])
        values = read_json_object(path, "final morphology")
        missing = [n for n in names if n not in values]
        if missing:
            raise IntegrityError(f"{path} lacks parameters {missing} of this task's body")
        return np.array([float(values[n]) for n in names])

    def best_morphology(self, space: MorphologySpace) -> np.ndarray:
        """The run's best body ξ: ``final_morphology.json`` once it finished; while it runs, the
        body of its last evaluation (the loop evaluates its best body so far and logs it in the
        ``xi_*`` columns of ``evaluations.csv``, 6 significant digits); before its first
        evaluation, the body the config pins (else the default)."""
        final = self.final_morphology(space.names)
        if final is not None:
            return final
        evaluations = self.table("evaluations")
        if not evaluations:
            pinned = self.config().morphology
            return space.default if pinned is None else space.parse(pinned, "morphology")
        last = evaluations[-1]
        columns = [f"xi_{name}" for name in space.names]
        missing = [c for c in columns if not last.get(c)]
        if missing:
            raise IntegrityError(f"{self.path / 'evaluations.csv'} lacks {missing} of this body")
        return np.array([float(last[c]) for c in columns])

    def policy_path(self) -> Path:
        """``policy.pt`` (verified) when the run finished, else the newest checkpoint's
        ``agent.pt`` (verified against the checkpoint's manifest)."""
        policy = self.path / "policy.pt"
        if policy.exists():
            verify_run(self.path, ["policy.pt"])
            return policy
        checkpoint = self.checkpoint
        if checkpoint is None:
            raise RunDirectoryError(f"{self.path} has no policy.pt and no checkpoint yet")
        manifest = Manifest.require(checkpoint, CHECKPOINT_FORMAT)
        if manifest.exists:
            manifest.verify("agent.pt", required=True)
        return checkpoint / "agent.pt"

    def verified_copy(self, name: str, path: str | os.PathLike) -> Path:
        """``path``, a copy of this run's file ``name`` kept elsewhere (a run collected without
        its policy leaves it in the folder it came from), checked against this run's manifest
        where that records ``name``."""
        path = Path(path)
        entry = Manifest.read(self.path).files.get(name)
        if entry is not None and sha256_file(path) != entry["sha256"]:
            raise IntegrityError(f"{path} is not the {name} {self.path}/manifest.json records")
        return path

    def agent(self, device: str = "cpu") -> SAC:
        """The run's policy as a :class:`SAC` agent on ``device`` (see :meth:`policy_path`).

        While another process writes the run, a checkpoint it swaps away under this read is
        read again (a few tries)."""
        for attempt in range(5):
            try:
                path = self.policy_path()
                load_torch(path, device)  # a damaged file: one line naming it
                return self._sac(path, device)
            except (FileNotFoundError, IntegrityError, RunDirectoryError):
                if attempt == 4 or self.finished or self.writer is None:
                    raise
                time.sleep(0.2)
        raise AssertionError("unreachable")

    @staticmethod
    def _sac(path: Path, device: str) -> SAC:
        try:
            return SAC.load(path, device=device)
        except (KeyError, TypeError, ValueError) as exc:
            raise IntegrityError(f"{path}: not a coil policy ({exc})") from exc

    def table(self, name: str) -> list[dict[str, str]]:
        """Rows of ``<name>.csv`` (``episodes``, ``morphologies``, ``evaluations``, ``losses``);
        empty when the run has not written it yet."""
        path = self.path / f"{name}.csv"
        return read_table(path) if path.exists() else []

    def columns(self, name: str) -> dict[str, np.ndarray]:
        """``<name>.csv`` as float columns (see :func:`float_columns`); empty when the run has
        not written it yet."""
        return float_columns(self.table(name))

    def morphology_history(self, names: Sequence[str]) -> tuple[list[tuple], str]:
        """The optimiser's history as the loop handed it over (:func:`merged_history`): the
        blocks that measured their body, ``(ξ, y)`` (a block that did not is left out, as the
        loop leaves it out), each followed by the probes of the round after it,
        ``(ξ, y, "probe")``; and the file it was read from: the checkpoint's ``state.json``
        (exact) where it holds every block of ``morphologies.csv``, else that table and
        ``probes.csv`` (its ``used`` rows, placed by ``round``; ξ and y to 6 significant digits:
        a committed run carries no checkpoint). ``names``: ξ's order."""
        table = self.columns("morphologies")
        exact = self._checkpoint_history()
        if exact is not None and len(exact[0]) == len(table.get("index", ())):
            return merged_history(*exact), "checkpoint/state.json"
        blocks = _table_history(table, names, self.path / "morphologies.csv")
        probes = _table_probes(self.columns("probes"), names, self.path / "probes.csv")
        where = "morphologies.csv" + (" and probes.csv" if probes else "")
        return merged_history(blocks, probes), where

    def _checkpoint_history(self) -> tuple[list[Block], list[Probe]] | None:
        """Every block and probe of the newest checkpoint's ``state.json`` (verified), or None."""
        checkpoint = self.checkpoint
        if checkpoint is None:
            return None
        manifest = Manifest.require(checkpoint, CHECKPOINT_FORMAT)
        if manifest.exists:
            manifest.verify("state.json", required=True)
        path = checkpoint / "state.json"
        try:
            loop = decode(read_json_object(path, "checkpoint state"))["loop"]
            # [xi, y, measured]; checkpoints from before the flag: [xi, y], every block measured
            blocks = [
                (np.asarray(x, dtype=float), float(y), bool(m[0]) if m else True)
                for x, y, *m in loop["history"]
            ]
            probes = [
                (np.asarray(x, dtype=float), float(y), int(after))
                for x, y, after in loop.get("probes", [])
            ]
            return blocks, probes
        except (KeyError, TypeError, ValueError) as exc:
            raise IntegrityError(f"{path}: no optimiser history in it ({exc!r})") from exc


#: A block of the loop's history, ``(ξ, y, measured)``, and a probe, ``(ξ, y, after)``: ``after``
#: blocks (measured or not) came before the round that probed it.
Block = tuple[np.ndarray, float, bool]
Probe = tuple[np.ndarray, float, int]


def merged_history(blocks: Sequence[Block], probes: Sequence[Probe] = ()) -> list[tuple]:
    """The history an optimiser learns from: each block that measured its body as ``(ξ, y)``,
    and after the ``k``-th block the probes of the round that followed it, ``(ξ, y, "probe")``
    (probes with ``after`` 0 first). The one place that order is made: the loop's live history
    and every refit from a run's files (:meth:`RunDir.morphology_history`) go through it."""
    after: dict[int, list[tuple]] = {}
    for x, y, k in probes:
        after.setdefault(int(k), []).append((np.asarray(x), float(y), PROBE))
    out: list[tuple] = list(after.get(0, []))
    for i, (x, y, measured) in enumerate(blocks):
        if measured:
            out.append((np.asarray(x), float(y)))
        out += after.get(i + 1, [])
    return out


def _table_history(table: dict[str, np.ndarray], names: Sequence[str], path: Path) -> list[Block]:
    """The blocks of ``morphologies.csv`` (columns ``index, y, xi_*``, ``measured`` where the
    run wrote it) in their order."""
    if not table:
        return []
    wanted = ["index", "y", *(f"xi_{n}" for n in names)]
    missing = [c for c in wanted if c not in table]
    if missing:
        raise RunDirectoryError(f"{path}: no column {missing[0]} (expected {', '.join(wanted)})")
    order = np.argsort(table["index"])
    measured = table["measured"] == 1 if "measured" in table else np.ones(len(order), bool)
    x = np.stack([table[f"xi_{n}"] for n in names], axis=1)
    return [(x[i], float(table["y"][i]), bool(measured[i])) for i in order]


def _table_probes(table: dict[str, np.ndarray], names: Sequence[str], path: Path) -> list[Probe]:
    """The probes of ``probes.csv`` that joined the history (``used`` 1: a finite y), in their
    order, each with its ``round`` (the blocks before it)."""
    if not table:
        return []
    wanted = ["round", "y", "used", *(f"xi_{n}" for n in names)]
    missing = [c for c in wanted if c not in table]
    if missing:
        raise RunDirectoryError(f"{path}: no column {missing[0]} (expected {', '.join(wanted)})")
    x = np.stack([table[f"xi_{n}"] for n in names], axis=1)
    used = np.flatnonzero(table["used"] == 1)
    return [(x[i], float(table["y"][i]), int(table["round"][i])) for i in used]


def float_columns(rows: list[dict[str, str]]) -> dict[str, np.ndarray]:
    """Table rows (:meth:`RunDir.table`) as float columns; a blank or non-numeric cell is NaN."""

    def number(cell: str | None) -> float:
        try:
            return float(cell) if cell not in (None, "") else math.nan
        except ValueError:
            return math.nan

    columns = list(rows[0]) if rows else []
    return {c: np.array([number(r.get(c)) for r in rows], dtype=np.float64) for c in columns}
