"""The sweep's SQLite store: one row per key, its folder moved in before its row, foreign files refused."""

from __future__ import annotations

import json
import sqlite3

import pytest

from lieswarm.sweeps.store import COLUMNS, Run, Store, StoreError


def run_of(key: str, position: int, converged: bool = True, cost: float = 1.0) -> Run:
    return Run(
        key=key,
        position=position,
        parameters={"formation.sigma": float(position), "horizon": 8.0},
        status="converged" if converged else "iteration_limit",
        converged=converged,
        certified=converged,
        cost=cost,
        min_separation=float("inf"),
        solve_time_s=0.5,
        worker="tcp://127.0.0.1:1",
        finished_at="2026-01-01T00:00:00+00:00",
        summary=json.dumps({"method": "indirect"}),
    )


def staged(store: Store, key: str, text: str):
    folder = store.staging(key)
    (folder / "summary.json").write_text(text)
    return folder


def test_a_run_is_stored_once_with_its_folder(tmp_path):
    with Store(tmp_path / "runs.sqlite") as store:
        assert store.folder == tmp_path / "runs.runs"
        store.record(run_of("b", 1, converged=False), staged(store, "b", "first"))
        store.record(run_of("a", 0), staged(store, "a", "a"))
        assert store.statuses() == {"a": True, "b": False}
        # The same key again (a failed run retried) replaces its row and its folder.
        store.record(run_of("b", 1, cost=2.0), staged(store, "b", "second"))
        runs = store.runs()
    assert [run.key for run in runs] == ["a", "b"]  # in the sweep's order
    assert runs[1].converged and runs[1].cost == 2.0
    assert runs[0].parameters == {"formation.sigma": 0.0, "horizon": 8.0}
    assert runs[0].min_separation is None  # no interacting pair: NULL, not infinity
    assert (tmp_path / "runs.runs" / "b" / "summary.json").read_text() == "second"
    assert sorted(path.name for path in (tmp_path / "runs.runs").iterdir()) == ["a", "b"]
    with sqlite3.connect(tmp_path / "runs.sqlite") as connection:
        assert connection.execute("SELECT COUNT(*) FROM runs").fetchone() == (2,)
        with pytest.raises(sqlite3.IntegrityError):
            connection.execute(
                "INSERT INTO runs (key, position, parameters, status, converged, finished_at, summary) "
                "VALUES ('a', 0, '{}', 'converged', 1, 'now', '{}')"
            )


def test_a_file_that_is_not_a_sweep_database_is_refused(tmp_path):
    other = tmp_path / "notes.sqlite"
    other.write_text("not a database at all, just some text that is long enough to be looked at " * 10)
    with pytest.raises(StoreError, match=r"notes\.sqlite: cannot use it as a sweep database"):
        Store(other)
    foreign = tmp_path / "foreign.sqlite"
    with sqlite3.connect(foreign) as connection:
        connection.execute("CREATE TABLE runs (key TEXT, value REAL)")
    with pytest.raises(StoreError, match=r"its table runs has other columns than a sweep's \(key, value\)"):
        Store(foreign)
    assert len(COLUMNS) == 12
