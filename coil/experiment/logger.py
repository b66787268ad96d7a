"""Run metrics: CSV tables (one per kind of row) and TensorBoard scalars.

Rows carry the episode they belong to, so a resumed run can cut every table back to its last
checkpoint and continue without lost or duplicated episodes.
"""

from __future__ import annotations

import csv
from collections.abc import Callable
from pathlib import Path
from typing import Any

TABLES = ("episodes", "morphologies", "evaluations", "losses")


class RunLogger:
    def __init__(
        self, run_dir: Path, tensorboard: bool = True, purge_step: int | None = None
    ) -> None:
        self.dir = Path(run_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self._columns: dict[str, list[str]] = {}
        self._tb = None
        if tensorboard:
            try:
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
            if path.exists() and path.stat().st_size > 0:
                with path.open() as f:
                    self._columns[table] = next(csv.reader(f))
            else:
                self._columns[table] = list(values)
                with path.open("w", newline="") as f:
                    csv.writer(f).writerow(self._columns[table])
        columns = self._columns[table]
        unknown = set(values) - set(columns)
        if unknown and not lenient:
            raise KeyError(f"{table}.csv has no columns {sorted(unknown)}")
        with path.open("a", newline="") as f:
            csv.writer(f).writerow([_fmt(values.get(c, "")) for c in columns])

    def scalars(self, step: int, prefix: str, values: dict[str, float]) -> None:
        if self._tb is None:
            return
        for key, value in values.items():
            self._tb.add_scalar(f"{prefix}/{key}", value, step)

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
        with path.open() as f:
            rows = list(csv.reader(f))
        if not rows:
            return
        header, body = rows[0], rows[1:]
        col = header.index("episode")
        kept = [r for r in body if r and keep(int(float(r[col])))]
        with path.open("w", newline="") as f:
            csv.writer(f).writerows([header, *kept])

    def close(self) -> None:
        if self._tb is not None:
            self._tb.flush()
            self._tb.close()


def read_table(path: Path) -> list[dict[str, str]]:
    with Path(path).open() as f:
        return list(csv.DictReader(f))


def _fmt(value: Any) -> Any:
    if isinstance(value, float):
        return f"{value:.6g}"
    return value
