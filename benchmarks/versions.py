"""Two source trees of lieswarm side by side: the same cases, costs, iterations and times.

A refactor must not change what the solvers compute. This script solves every case with both trees,
each solve in its own fresh process (so every time is cold: building included), alternating old and
new so that the machine's drift hits both alike, and reports per case the two costs, their relative
difference, the iterations and the median times with their ratio.

The cases are scenario files (the examples, circle swaps and the random crossings of
``benchmarks/optima.py``), written once by the new tree and read by both through ``load_scenario``,
so that both solve the very same problem. Solves go through ``pipeline.solve`` (present in both).

Usage::

    python benchmarks/versions.py --old /path/to/old/checkout --new . [--repeats 3] [--cases all|small] [--only NAME ...]

Writes ``benchmarks/_out/versions.json`` and prints a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: Relative cost difference accepted as "the same optimum" (the issue's 1e-9).
SAME_COST = 1e-9


def scenario_text(problem, name: str, safety_distance: float) -> str:
    """A scenario file for an SE(2) team whose agents all use the trace metric (the benchmark teams)."""
    lines = [
        f'name = "{name}"',
        'group = "SE2"',
        f"horizon = {problem.horizon!r}",
        'metric = "trace"',
        "",
        "[formation]",
        f"safety_distance = {safety_distance!r}",
    ]
    for agent in problem.agents:
        start = ", ".join(repr(float(value)) for value in agent.start_pose)
        goal = ", ".join(repr(float(value)) for value in agent.goal_pose)
        lines += ["", "[[agent]]", f'name = "{agent.name}"', f"start = [{start}]", f"goal = [{goal}]"]
        lines.append(f"sigma = {agent.sigma!r}")
    return "\n".join(lines) + "\n"


def write_cases(folder: Path, selection: str) -> list[dict]:
    """The cases as scenario files in ``folder``: a list of ``{"name", "file", "options"}``."""
    sys.path.insert(0, str(HERE))
    import numpy as np

    from lieswarm.testing import circle_swap
    from optima import SEED, random_scenario

    cases = []
    # sweep_*.toml are sweep files, not scenarios (lieswarm.io.examples.SWEEP_PREFIX).
    examples = sorted(path for path in (HERE.parent / "examples").glob("*.toml") if not path.name.startswith("sweep_"))
    for path in examples:
        for method in ("direct", "indirect"):
            cases.append({"name": f"{path.stem} {method}", "file": str(path), "options": {"method": method}})
    swaps = {6: 60, 10: 100, 25: 100}
    for count, intervals in swaps.items():
        path = folder / f"circle{count}.toml"
        path.write_text(scenario_text(circle_swap(count), f"circle-{count}", 1.0))
        cases.append(
            {
                "name": f"circle N={count} single",
                "file": str(path),
                "options": {"method": "direct", "intervals": intervals, "explore": 0},
            }
        )
        if count <= 10:
            cases.append(
                {
                    "name": f"circle N={count} default",
                    "file": str(path),
                    "options": {"method": "direct", "intervals": 60},
                }
            )
    if selection == "all":
        rng = np.random.default_rng(SEED)
        for number in range(30):
            problem = random_scenario(rng, number)
            path = folder / f"random{number}.toml"
            path.write_text(scenario_text(problem, f"random-{number}", 1.0))
            for label, explore in (("default", None), ("explore 8", 8), ("single", 0)):
                options = {"method": "direct", "intervals": 60}
                if explore is not None:
                    options["explore"] = explore
                cases.append({"name": f"random {number} {label}", "file": str(path), "options": options})
    return cases


def worker(case: dict) -> dict:
    """Solve one case with the lieswarm on ``sys.path`` and return what the table needs."""
    import importlib
    import time

    import lieswarm
    from lieswarm import pipeline

    # Both trees' solver modules imported before the clock starts (one tree imports them with
    # the package, the other on its first solve): the times are of solving only.
    for name in ("lieswarm.solvers.direct", "lieswarm.solvers.indirect", "lieswarm.explore"):
        importlib.import_module(name)
    problem = lieswarm.load_scenario(case["file"]).problem
    started = time.perf_counter()
    solution = pipeline.solve(problem, **case["options"])
    elapsed = time.perf_counter() - started
    return {
        "cost": float(solution.cost),
        "iterations": int(solution.iterations),
        "status": solution.status.name,
        "certified": bool(solution.certified) if solution.certificate is not None else None,
        "time_s": elapsed,
    }


def run_in(tree: Path, case: dict) -> dict:
    environment = dict(os.environ, PYTHONPATH=str(tree / "src"))
    command = [sys.executable, __file__, "--worker", json.dumps(case)]
    finished = subprocess.run(command, env=environment, capture_output=True, text=True, check=False)
    if finished.returncode != 0:
        return {"error": finished.stderr.strip().splitlines()[-1] if finished.stderr.strip() else "failed"}
    return json.loads(finished.stdout.strip().splitlines()[-1])


def compare(old: Path, new: Path, cases: list[dict], repeats: int) -> list[dict]:
    rows = []
    for case in cases:
        runs = {"old": [], "new": []}
        for _ in range(repeats):
            for label, tree in (("old", old), ("new", new)):
                runs[label].append(run_in(tree, case))
        row = {"case": case["name"]}
        for label in ("old", "new"):
            good = [run for run in runs[label] if "error" not in run]
            if not good:
                row[label] = runs[label][0]
                continue
            row[label] = dict(good[-1], time_s=statistics.median(run["time_s"] for run in good))
        if "cost" in row["old"] and "cost" in row["new"]:
            row["relative"] = abs(row["new"]["cost"] - row["old"]["cost"]) / max(abs(row["old"]["cost"]), 1e-300)
            row["time_ratio"] = row["new"]["time_s"] / row["old"]["time_s"]
        rows.append(row)
        print(table_row(row), flush=True)
    return rows


def table_row(row: dict) -> str:
    old, new = row["old"], row["new"]
    if "relative" not in row:
        return f"| {row['case']} | {old.get('error', '')} | {new.get('error', '')} | | | | | |"
    same = "yes" if row["relative"] <= SAME_COST else "**no**"
    return (
        f"| {row['case']} | {old['cost']:.9f} | {new['cost']:.9f} | {row['relative']:.1e} | {same} "
        f"| {old['iterations']} / {new['iterations']} | {old['time_s']:.3f} / {new['time_s']:.3f} s "
        f"| {row['time_ratio']:.2f} |"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", type=Path, help="checkout of the old tree (its src/ is used)")
    parser.add_argument("--new", type=Path, default=HERE.parent, help="checkout of the new tree")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--cases", choices=("all", "small"), default="all")
    parser.add_argument("--only", nargs="*", help="case names to run (default: every case of --cases)")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    arguments = parser.parse_args()
    if arguments.worker:
        print(json.dumps(worker(json.loads(arguments.worker))))
        return
    if arguments.old is None:
        parser.error("--old: expected the path of the old checkout")
    with tempfile.TemporaryDirectory() as folder:
        cases = write_cases(Path(folder), arguments.cases)
        if arguments.only:
            cases = [case for case in cases if case["name"] in arguments.only]
        print("| case | old J | new J | ΔJ/J | same | its old / new | time old / new | ratio |")
        print("|---|---|---|---|---|---|---|---|")
        rows = compare(arguments.old.resolve(), arguments.new.resolve(), cases, arguments.repeats)
    output = HERE / "_out" / "versions.json"
    output.parent.mkdir(exist_ok=True)
    output.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
