"""A run directory and the files it owns, so each consumer loads only what it needs.

``coil evaluate``, ``coil video``, ``coil plot`` and ``coil sweep`` read a run through this class:
the body from ``final_morphology.json``, the policy from ``policy.pt`` (or the checkpoint's agent
while the run is unfinished), tables from their CSV files. Every file is checked against the run's
manifest before it is used (a run without one is refused unless the command accepts unverified
runs, ``--unverified``); nothing here builds environments or networks beyond the one asked for.
A run may be read while it is written (its writer renames whole files into place): readers say
so (:meth:`RunDir.unfinished_note`) and retry a checkpoint swapped away under them.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from coil.errors import IntegrityError, RunDirectoryError
from coil.config import RunConfig
from coil.runs.logger import read_table
from coil.runs.manifest import CHECKPOINT_FORMAT, Manifest, verify_run
from coil.io import load_torch, read_json_object
from coil.runs.lock import live_writer, unfinished_note
from coil.rl.sac import SAC
from coil.robots.morphology import MorphologySpace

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
        if not self.path.is_dir():
            raise RunDirectoryError(f"{self.path} is not a run directory (no such directory)")
        if not (self.path / "config.json").exists():
            raise RunDirectoryError(f"{self.path} is not a run directory (no config.json)")
        verify_run(self.path, ["config.json"])
        return RunConfig.load(self.path / "config.json")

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
