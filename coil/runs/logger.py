"""Run metrics: CSV tables (one per kind of row), TensorBoard scalars and hyper-parameters.

Rows carry the episode they belong to, so a resumed run can cut every table back to its last
checkpoint and continue without lost or duplicated episodes. Every rewrite (the cut, a table's
header) goes to a temporary file renamed over the table, so a kill at any moment leaves the old
table or the new one; rows are appended to a table opened without following links, and a table
with another hard link is copied first (the other name keeps its content). A row cut short by a
kill is dropped when the table is read or cut.

On close, TensorBoard also gets the run's hyper-parameters (its ``config.json``, flattened to
``section.key``) with the evaluation distance as their metric (``eval/distance_stacked``, whose
last value the HPARAMS tab shows), so runs of a sweep can be compared by their settings.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from coil.config.keys import flatten
from coil.io import NO_SPACE, read_json_object, write_bytes_atomic

TABLES = ("episodes", "morphologies", "evaluations", "losses")
HPARAMS_METRIC = "eval/distance_stacked"  # the scalar TensorBoard's HPARAMS tab reports


class RunLogger:
    def __init__(
        self, run_dir: Path, tensorboard: bool = True, purge_step: int | None = None
    ) -> None:
        self.dir = Path(run_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self._columns: dict[str, list[str]] = {}
        self._tb = None
        self._metric_step: int | None = None  # the step of this session's last HPARAMS_METRIC
        if tensorboard:
            try:  # optional, and slow to import: only when TensorBoard scalars are asked for
                from torch.utils.tensorboard import SummaryWriter
            except ImportError:  # tensorboard not installed: CSV only
                SummaryWriter = None
            if SummaryWriter is not None:
                self._tb = SummaryWriter(str(self.dir / "tensorboard"), purge_step=purge_step)

    def path(self, table: str) -> Path:
        return self.dir / f"{table}.csv"

    def row(self, table: str, lenient: bool = False, **values: Any) -> None:
        """Append a row; the first row of a table fixes its columns.

        With ``lenient``, values for columns the table lacks are dropped (loss tables whose keys
        vary), otherwise they are an error.
        """
        path = self.path(table)
        if table not in self._columns:
            header = _complete_rows(path)[:1] if path.exists() else []
            if header:
                self._columns[table] = header[0]
            else:
                self._columns[table] = list(values)
                write_bytes_atomic(path, _csv_bytes([self._columns[table]]))
        columns = self._columns[table]
        unknown = set(values) - set(columns)
        if unknown and not lenient:
            raise KeyError(f"{table}.csv has no columns {sorted(unknown)}")
        _append(path, _csv_bytes([[_fmt(values.get(c, "")) for c in columns]]))

    def scalars(self, step: int, prefix: str, values: dict[str, float]) -> None:
        if self._tb is None:
            return
        for key, value in values.items():
            self._tb.add_scalar(f"{prefix}/{key}", value, step)
            if f"{prefix}/{key}" == HPARAMS_METRIC:
                self._metric_step = step

    def truncate_after(self, episode: int) -> None:
        """Drop rows of episodes after ``episode`` (work lost to an interruption)."""
        for table in TABLES:
            self._keep_rows(table, lambda e: e <= episode)

    def drop_rows(self, table: str, episodes: set[int]) -> None:
        """Drop the rows of ``table`` that belong to ``episodes``."""
        if episodes:
            self._keep_rows(table, lambda e: e not in episodes)

    def _keep_rows(self, table: str, keep: Callable[[int], bool]) -> None:
        """Rewrite ``table`` with the rows whose episode ``keep`` accepts."""
        path = self.path(table)
        if not path.exists():
            return
        rows = _complete_rows(path)
        if not rows:
            return
        header, body = rows[0], rows[1:]
        col = header.index("episode")
        kept = [r for r in body if len(r) == len(header) and keep(int(float(r[col])))]
        write_bytes_atomic(path, _csv_bytes([header, *kept]))  # the old table until renamed

    def close(self) -> None:
        """Write the hyper-parameters (where this session evaluated and the run has its
        ``config.json``), flush and close TensorBoard."""
        if self._tb is not None:
            config = self.dir / "config.json"
            if self._metric_step is not None and config.exists():
                self.hparams(read_json_object(config, "run config"), self._metric_step)
            self._tb.flush()
            self._tb.close()

    def hparams(self, config: Mapping[str, Any], step: int) -> None:
        """``config`` flattened as TensorBoard hyper-parameters of this run, at ``step``, with
        :data:`HPARAMS_METRIC` as their metric; in the run's own event file (SummaryWriter's
        ``add_hparams`` would start a second run beside it)."""
        if self._tb is None:
            return
        from torch.utils.tensorboard.summary import hparams

        values = {k: _hparam_value(v) for k, v in flatten(dict(config)).items()}
        writer = self._tb.file_writer
        for summary in hparams(values, {HPARAMS_METRIC: math.nan}):
            writer.add_summary(summary, step)


def read_table(path: Path) -> list[dict[str, str]]:
    """The rows of a table, without a last row cut short (a kill, or a writer still at it)."""
    rows = _complete_rows(Path(path))
    if not rows:
        return []
    header = rows[0]
    return [dict(zip(header, r, strict=True)) for r in rows[1:] if len(r) == len(header)]


def _complete_rows(path: Path) -> list[list[str]]:
    """The CSV rows of ``path`` up to its last complete line."""
    text = path.read_text()
    if not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]  # a last line without its newline was cut short
    return [r for r in csv.reader(io.StringIO(text)) if r]


def _csv_bytes(rows: list[list[Any]]) -> bytes:
    buf = io.StringIO()
    csv.writer(buf).writerows(rows)
    return buf.getvalue().encode()


def _append(path: Path, data: bytes) -> None:
    """Append ``data`` to ``path`` (which exists), never through a symbolic link; a file with
    other hard links is first replaced by a copy of its own, so they keep their content."""
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_NOFOLLOW | os.O_CLOEXEC)
    try:
        if os.fstat(fd).st_nlink > 1:
            os.close(fd)
            fd = -1
            write_bytes_atomic(path, path.read_bytes())  # a file of its own, same content
            fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_NOFOLLOW | os.O_CLOEXEC)
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view) :]
    except OSError as exc:
        if exc.errno in NO_SPACE:
            raise OSError(exc.errno, f"no space left writing {path} ({exc.strerror})") from None
        raise
    finally:
        if fd >= 0:
            os.close(fd)


def _hparam_value(value: Any) -> bool | int | float | str:
    """A config value as TensorBoard takes a hyper-parameter: numbers, booleans and strings
    as they are, anything else (a list, ``None``) as its JSON text."""
    if isinstance(value, bool | int | float | str):
        return value
    return json.dumps(value)


def _fmt(value: Any) -> Any:
    if isinstance(value, float):
        return f"{value:.6g}"
    return value
