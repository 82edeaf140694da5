"""The sweep report: runs.csv, a figure per swept parameter, the certification rate, the solve times, index.html."""

from __future__ import annotations

import csv
import json

from lieswarm.sweeps.report import CSV_COLUMNS, write_report
from lieswarm.sweeps.store import Run, Store


def fill(database):
    """Six runs of a 2 x 3 grid, the fifth failed and the sixth not certified."""
    with Store(database) as store:
        position = 0
        for horizon in (8.0, 10.0):
            for sigma in (0.5, 1.0, 2.0):
                key = f"k{position}"
                folder = store.staging(key)
                failed = position == 4
                store.record(
                    Run(
                        key=key,
                        position=position,
                        parameters={"horizon": horizon, "formation.sigma": sigma},
                        status="iteration_limit" if failed else "converged",
                        converged=not failed,
                        certified=not failed and position != 5,
                        cost=10.0 + sigma - horizon / 10,
                        min_separation=1.0 + sigma / 10,
                        solve_time_s=0.1 * (position + 1),
                        worker="tcp://127.0.0.1:1",
                        finished_at="2026-01-01T00:00:00+00:00",
                        summary=json.dumps(
                            {"method": "indirect", "iterations": 7, "sweep": {"warm_start": position % 3 > 0}}
                        ),
                    ),
                    folder,
                )
                position += 1


def test_the_report_of_a_two_parameter_grid(tmp_path):
    database = tmp_path / "runs.sqlite"
    fill(database)
    written = write_report(database, tmp_path / "report")
    names = [path.name for path in written]
    assert names == [
        "runs.csv",
        "parameter_horizon.png",
        "parameter_formation_sigma.png",
        "certification.png",
        "solve_times.png",
        "index.html",
    ]
    with (tmp_path / "report" / "runs.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert list(rows[0]) == ["horizon", "formation.sigma", *CSV_COLUMNS]
    assert [row["status"] for row in rows].count("iteration_limit") == 1
    assert rows[1]["warm_start"] == "true" and rows[0]["warm_start"] == "false" and rows[1]["iterations"] == "7"
    page = (tmp_path / "report" / "index.html").read_text()
    # Self-contained: every figure embedded, no file referenced.
    assert page.count('src="data:image/png;base64,') == 4 and "6 runs: 5 converged, 4 certified, 1 failed" in page
    assert all(path.stat().st_size > 1000 for path in written if path.suffix == ".png")


def test_the_command_line_writes_the_report_beside_the_database(tmp_path, capsys):
    from lieswarm.cli import main

    assert main(["sweep-report", str(tmp_path / "none.sqlite")]) == 2
    assert capsys.readouterr().err == f"database: {str(tmp_path / 'none.sqlite')!r} does not exist\n"
    assert not (tmp_path / "none.sqlite").exists()
    fill(tmp_path / "runs.sqlite")
    assert main(["sweep-report", str(tmp_path / "runs.sqlite")]) == 0
    assert "wrote" in capsys.readouterr().out and (tmp_path / "runs-report" / "index.html").is_file()
    (tmp_path / "text.sqlite").write_text("plain text, not a database " * 20)
    assert main(["sweep-report", str(tmp_path / "text.sqlite")]) == 2
    assert capsys.readouterr().err.startswith("database: ")
