"""A sweep's runs: one SQLite table, and a folder per run beside the database.

Only the process that drives the sweep writes here (the Dask client), one transaction per
finished run. A run's folder (``summary.json``, ``trajectory.csv``, ``solution.npz``,
``scenario.toml``, as ``lieswarm solve`` writes them) is moved into place under its key before
its row is committed, so that every row has its folder; a folder without a row is a run that was
in flight when the client stopped, and is replaced when the point is solved again. ``key`` is
the table's primary key: a point is never stored twice.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import sqlite3
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["COLUMNS", "SCHEMA", "Run", "Store", "StoreError"]

#: The ``runs`` table (docs/sweeps.md lists what each column holds).
SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    key TEXT PRIMARY KEY,
    position INTEGER NOT NULL,
    parameters TEXT NOT NULL,
    status TEXT NOT NULL,
    converged INTEGER NOT NULL,
    certified INTEGER,
    cost REAL,
    min_separation REAL,
    solve_time_s REAL,
    worker TEXT,
    finished_at TEXT NOT NULL,
    summary TEXT NOT NULL
)
"""
COLUMNS = (
    "key",
    "position",
    "parameters",
    "status",
    "converged",
    "certified",
    "cost",
    "min_separation",
    "solve_time_s",
    "worker",
    "finished_at",
    "summary",
)


class StoreError(ValueError):
    """A database that cannot be used as a sweep's store (one line, naming the file)."""


@dataclass(frozen=True)
class Run:
    """One row of ``runs``: the point's key and place in the sweep, its parameters, and what its
    run gave (``certified`` None where no certificate was due: the direct method)."""

    key: str
    position: int
    parameters: dict[str, Any]
    status: str
    converged: bool
    certified: bool | None
    cost: float | None
    min_separation: float | None
    solve_time_s: float | None
    worker: str | None
    finished_at: str
    summary: str

    @property
    def failed(self) -> bool:
        """Whether the run did not converge (``--retry-failed`` solves it again)."""
        return not self.converged


class Store:
    """The SQLite database at ``path`` and the run folders in ``<path without suffix>.runs/``.

    Raises
    ------
    StoreError
        When ``path`` cannot be opened or created, or is not a sweep's database.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.folder = self.path.with_suffix(".runs")
        try:
            self.connection = sqlite3.connect(self.path, timeout=30.0)
            with self.connection:
                self.connection.execute(SCHEMA)
            found = [row[1] for row in self.connection.execute("PRAGMA table_info(runs)")]
        except sqlite3.Error as error:
            raise StoreError(f"{self.path}: cannot use it as a sweep database: {error}") from None
        if tuple(found) != COLUMNS:
            self.connection.close()
            raise StoreError(f"{self.path}: its table runs has other columns than a sweep's ({', '.join(found)})")

    def close(self) -> None:
        self.connection.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @classmethod
    def stored(cls, path: str | Path) -> dict[str, bool]:
        """:meth:`statuses` of the database at ``path``, without creating it when missing."""
        if not Path(path).exists():
            return {}
        with cls(path) as store:
            return store.statuses()

    def statuses(self) -> dict[str, bool]:
        """Each stored key and whether its run converged."""
        return {key: bool(converged) for key, converged in self.connection.execute("SELECT key, converged FROM runs")}

    def runs(self) -> list[Run]:
        """Every stored run, in the order of the sweep's points."""
        rows = self.connection.execute(f"SELECT {', '.join(COLUMNS)} FROM runs ORDER BY position, key")
        return [_run(dict(zip(COLUMNS, row, strict=True))) for row in rows]

    def run_folder(self, key: str) -> Path:
        """Where the run of ``key`` keeps its files."""
        return self.folder / key

    def staging(self, key: str) -> Path:
        """An empty folder to write the run of ``key`` into, before :meth:`record` moves it."""
        staging = self.folder / f".staging-{key}"
        shutil.rmtree(staging, ignore_errors=True)
        staging.mkdir(parents=True)
        return staging

    def record(self, run: Run, staged: Path) -> None:
        """Move the folder ``staged`` to the run's key, then write its row in one transaction
        (replacing an earlier row of the same key: a failed run solved again)."""
        target = self.run_folder(run.key)
        old = self.folder / f".old-{run.key}"
        if target.exists():
            shutil.rmtree(old, ignore_errors=True)
            os.replace(target, old)
        os.replace(staged, target)
        shutil.rmtree(old, ignore_errors=True)
        values = [_column(getattr(run, name)) for name in COLUMNS]
        with self.connection:
            self.connection.execute(
                f"INSERT OR REPLACE INTO runs ({', '.join(COLUMNS)}) VALUES ({', '.join('?' * len(COLUMNS))})",
                values,
            )


def _column(value: Any) -> Any:
    """A run's field as SQLite stores it: JSON for the parameters, NULL for a NaN."""
    if isinstance(value, dict):
        return json.dumps(value)
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _run(row: dict[str, Any]) -> Run:
    row["parameters"] = json.loads(row["parameters"])
    row["converged"] = bool(row["converged"])
    row["certified"] = None if row["certified"] is None else bool(row["certified"])
    return Run(**row)
