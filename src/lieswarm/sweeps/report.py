"""A sweep's report: ``runs.csv``, its figures (:mod:`lieswarm.sweep_figures`) and ``index.html``,
a self-contained page with the figures embedded and the table of runs."""

from __future__ import annotations

import base64
import csv
import html
import json
from collections.abc import Sequence
from pathlib import Path

from lieswarm import sweep_figures
from lieswarm.sweeps.store import COLUMNS, Run, Store
from lieswarm.views import pyplot

__all__ = ["CSV_COLUMNS", "write_csv", "write_report"]

#: The columns of ``runs.csv`` besides one per parameter: the table's, without the summary text,
#: and three fields of the summary.
CSV_COLUMNS = (
    *(name for name in COLUMNS if name not in ("parameters", "summary")),
    "method",
    "iterations",
    "warm_start",
)


def _summary_fields(run: Run) -> dict:
    summary = json.loads(run.summary)
    return {
        "method": summary.get("method"),
        "iterations": summary.get("iterations"),
        "warm_start": (summary.get("sweep") or {}).get("warm_start"),
    }


def write_csv(runs: Sequence[Run], path: Path) -> None:
    """One row per run: its parameters (one column each, in the sweep's order) and :data:`CSV_COLUMNS`."""
    parameters = list(dict.fromkeys(name for run in runs for name in run.parameters))
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow([*parameters, *CSV_COLUMNS])
        for run in runs:
            fields = {**{name: getattr(run, name, None) for name in COLUMNS}, **_summary_fields(run)}
            writer.writerow(
                [*(run.parameters.get(name, "") for name in parameters), *(_cell(fields[name]) for name in CSV_COLUMNS)]
            )


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.12g}"
    return str(value)


def write_report(database: str | Path, out: str | Path) -> list[Path]:
    """Write ``runs.csv``, one figure per swept parameter (cost and minimum separation),
    ``certification.png``, ``solve_times.png`` and ``index.html`` into ``out``; returns the paths.

    Raises
    ------
    lieswarm.sweeps.store.StoreError
        When ``database`` is not a sweep's database.
    """
    with Store(database) as store:
        runs = store.runs()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = [out / "runs.csv"]
    write_csv(runs, written[0])
    plt = pyplot()
    figures = []
    if runs:
        for parameter in sweep_figures.swept_parameters(runs):
            name = "parameter_" + "".join(c if c.isalnum() else "_" for c in parameter) + ".png"
            figures.append((name, sweep_figures.plot_parameter(runs, parameter, out / name)))
        figures.append(("certification.png", sweep_figures.plot_certification(runs, out / "certification.png")))
        figures.append(("solve_times.png", sweep_figures.plot_solve_times(runs, out / "solve_times.png")))
    for name, figure in figures:
        plt.close(figure)
        written.append(out / name)
    page = out / "index.html"
    page.write_text(_html(Path(database).name, runs, [out / name for name, _ in figures]))
    written.append(page)
    return written


def _html(title: str, runs: Sequence[Run], images: Sequence[Path]) -> str:
    """The report page: counts, the figures (embedded PNGs) and the runs' table."""
    converged = sum(run.converged for run in runs)
    certified = sum(bool(run.certified) for run in runs)
    parameters = list(dict.fromkeys(name for run in runs for name in run.parameters))
    head = "".join(f"<th>{html.escape(name)}</th>" for name in [*parameters, "status", "cost", "min sep.", "time (s)"])
    rows = []
    for run in runs:
        cells = [run.parameters.get(name, "") for name in parameters]
        cells += [run.status, _cell(run.cost), _cell(run.min_separation), _cell(run.solve_time_s)]
        style = "" if run.converged else ' class="failed"'
        rows.append(f"<tr{style}>" + "".join(f"<td>{html.escape(str(cell))}</td>" for cell in cells) + "</tr>")
    pictures = "".join(
        f'<figure><img alt="{html.escape(path.stem)}" src="data:image/png;base64,'
        f'{base64.b64encode(path.read_bytes()).decode()}"><figcaption>{html.escape(path.stem)}</figcaption></figure>'
        for path in images
    )
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>sweep {html.escape(title)}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 2em; color: #222; }}
table {{ border-collapse: collapse; font-size: 0.85em; }}
td, th {{ border: 1px solid #ccc; padding: 0.2em 0.5em; text-align: right; }}
tr.failed td {{ background: #fde2e2; }}
figure {{ display: inline-block; margin: 0.5em; }} img {{ max-width: 100%; }}
</style></head><body>
<h1>Sweep {html.escape(title)}</h1>
<p>{len(runs)} runs: {converged} converged, {certified} certified, {len(runs) - converged} failed.
The runs' table is also in <code>runs.csv</code>; each run's files are in the folder named by its key.</p>
{pictures}
<h2>Runs</h2>
<table><thead><tr>{head}</tr></thead><tbody>
{"".join(rows)}
</tbody></table>
</body></html>
"""
