"""Sweeps (issue 24): a sweep's throughput on Dask against a serial loop, and continuation against cold starts.

**Throughput.** A 24-point grid of the three-unicycle example (T in 8, 10, 12, 14 and σ in 0.5 ...
16; the indirect method on K = 200 with the built-in exploration, each point cold:
``continuation = false``) is swept by :func:`lieswarm.sweeps.run.run_sweep` on a local cluster of
``--workers`` single-threaded processes, and solved by a serial loop of
:func:`lieswarm.pipeline.solve` over the same points in this process, in ``--rounds``
alternating rounds of the same run. The cluster is started (and its workers have imported
lieswarm) before the sweep's clock starts: the runs per minute of a long sweep; the cluster's
start-up is reported beside it. Target: at least 1.7x on 2 workers. The CPU time of both sides
(this process's for the loop, the tasks' ``cpu_s`` for the sweep) and the load average before
each side are reported too: on a machine shared with other jobs the wall times measure the
share of the cores each side got as much as the code.

**Continuation.** Along a σ grid of ``--sigmas`` values (0.25 to 16, geometric) of the same
example, each point solved cold and warm-started from its neighbour's solution (what a sweep's
chain does), serially in this process: the NLP iterations and the time, summed over the points,
and their ratios, (a) with ``explore = 0`` on both sides (the warm start against the default
guess) and (b) cold with the built-in exploration, which a warm-started point skips (a sweep's
default). The costs of both sides are compared: continuation follows one class, and a cold start
may find another.

Writes ``benchmarks/_out/sweep.json``.

Usage::

    python benchmarks/sweep.py                  # both, 2 workers
    python benchmarks/sweep.py --only continuation --sigmas 8
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from lieswarm import pipeline
from lieswarm.parallel import local_client
from lieswarm.sweeps.run import run_sweep
from lieswarm.sweeps.spec import load_sweep
from lieswarm.sweeps.store import Store

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "three_unicycles.toml"
OUT = ROOT / "benchmarks" / "_out" / "sweep.json"
THROUGHPUT_TARGET = 1.7
GRID = """scenario = "three_unicycles.toml"
continuation = false
[grid]
horizon = [8.0, 10.0, 12.0, 14.0]
"formation.sigma" = [0.5, 1.0, 2.0, 4.0, 8.0, 16.0]
[solver]
method = "indirect"
intervals = 200
"""


def write_sweep(folder: Path, text: str) -> Path:
    shutil.copy(EXAMPLE, folder / EXAMPLE.name)
    path = folder / "sweep.toml"
    path.write_text(text)
    return path


def _import_lieswarm() -> bool:
    import lieswarm.pipeline  # noqa: F401 (what the first task of a worker would import)

    return True


def throughput(workers: int, rounds: int) -> dict:
    """The sweep on ``workers`` processes against the serial loop over the same points, in
    ``rounds`` alternating rounds (serial, sweep, serial, sweep ...: a change of the machine's
    load between them shows), with the CPU time of both sides beside the wall times."""
    folder = Path(tempfile.mkdtemp(prefix="lieswarm-sweep-"))
    sweep = load_sweep(write_sweep(folder, GRID))
    points = len(sweep.points)
    started = time.perf_counter()
    entries = []
    with local_client(workers) as client:
        client.run(_import_lieswarm)  # each worker imports lieswarm before the clock
        startup = time.perf_counter() - started
        for round_ in range(rounds):
            load = os.getloadavg()[0]
            began, cpu = time.perf_counter(), time.process_time()
            serial = [pipeline.solve(point.scenario) for point in sweep.points]
            serial_s, serial_cpu = time.perf_counter() - began, time.process_time() - cpu
            middle = os.getloadavg()[0]
            database = folder / f"runs-{round_}.sqlite"
            began = time.perf_counter()
            result = run_sweep(sweep, database, client=client)
            sweep_s = time.perf_counter() - began
            with Store(database) as store:
                runs = {run.key: run for run in store.runs()}
            sweep_cpu = sum(json.loads(run.summary)["sweep"]["cpu_s"] or 0.0 for run in runs.values())
            deviation = max(
                abs(runs[point.key].cost - solution.cost) / abs(solution.cost)
                for point, solution in zip(sweep.points, serial, strict=True)
                if solution.converged and runs[point.key].cost is not None
            )
            entries.append(
                {
                    "serial_s": serial_s,
                    "sweep_s": sweep_s,
                    "ratio": serial_s / sweep_s,
                    "serial_runs_per_min": 60 * points / serial_s,
                    "sweep_runs_per_min": 60 * points / sweep_s,
                    "serial_cpu_s": serial_cpu,
                    "sweep_worker_cpu_s": sweep_cpu,
                    "load_before_serial": load,
                    "load_before_sweep": middle,
                    "load_after": os.getloadavg()[0],
                    "failed": result.failed,
                    "max_cost_deviation": deviation,
                }
            )
    shutil.rmtree(folder, ignore_errors=True)
    return {
        "points": points,
        "workers": workers,
        "cluster_start_s": startup,
        "rounds": entries,
        "target": THROUGHPUT_TARGET,
    }


def continuation(count: int) -> dict:
    """Cold and warm-started solves along a σ grid of ``count`` values, with and without the exploration."""
    folder = Path(tempfile.mkdtemp(prefix="lieswarm-sweep-"))
    sigmas = [float(value) for value in np.geomspace(0.25, 16.0, count)]
    grid = f'scenario = "three_unicycles.toml"\n[grid]\n"formation.sigma" = {sigmas}\n[solver]\nmethod = "indirect"\n'
    points = load_sweep(write_sweep(folder, grid)).points
    shutil.rmtree(folder, ignore_errors=True)
    pipeline.solve(points[0].scenario, explore=0)  # the solvers built once, before any clock
    report = {"sigmas": sigmas}
    for label, explore in (("explore_0", 0), ("builtin_exploration", None)):
        cold = [_timed(point.scenario, explore=explore) for point in points]
        warm, previous = [], None
        for point in points:
            solution, seconds = _timed(point.scenario, explore=explore, warm_start=previous)
            warm.append((solution, seconds))
            previous = solution if solution.converged else None
        report[label] = {
            "cold_iterations": sum(solution.iterations for solution, _ in cold),
            "warm_iterations": sum(solution.iterations for solution, _ in warm),
            "cold_s": sum(seconds for _, seconds in cold),
            "warm_s": sum(seconds for _, seconds in warm),
            "cold_certified": sum(solution.certified for solution, _ in cold),
            "warm_certified": sum(solution.certified for solution, _ in warm),
            "cost_ratios": [w.cost / c.cost for (w, _), (c, _) in zip(warm, cold, strict=True)],
        }
        entry = report[label]
        entry["iteration_ratio"] = entry["warm_iterations"] / entry["cold_iterations"]
        entry["time_ratio"] = entry["warm_s"] / entry["cold_s"]
    return report


def _timed(scenario, **options):
    began = time.perf_counter()
    solution = pipeline.solve(scenario, **options)
    return solution, time.perf_counter() - began


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--sigmas", type=int, default=12, help="values on the continuation's σ grid")
    parser.add_argument("--rounds", type=int, default=2, help="alternating rounds of the serial loop and the sweep")
    parser.add_argument("--only", choices=("throughput", "continuation"))
    arguments = parser.parse_args()
    results = {"machine": {"python": platform.python_version(), "processor": platform.processor()}}
    if arguments.only in (None, "throughput"):
        results["throughput"] = report = throughput(arguments.workers, arguments.rounds)
        for number, entry in enumerate(report["rounds"], 1):
            print(
                f"throughput round {number}: {report['points']} points, serial {entry['serial_s']:.1f} s "
                f"({entry['serial_runs_per_min']:.1f} runs/min, CPU {entry['serial_cpu_s']:.1f} s, load "
                f"{entry['load_before_serial']:.1f}) against the sweep on {report['workers']} workers "
                f"{entry['sweep_s']:.1f} s ({entry['sweep_runs_per_min']:.1f} runs/min, workers' CPU "
                f"{entry['sweep_worker_cpu_s']:.1f} s, load {entry['load_before_sweep']:.1f}): {entry['ratio']:.2f}x "
                f"(target >= {THROUGHPUT_TARGET}x); costs within {entry['max_cost_deviation']:.1e}; "
                f"{entry['failed']} failed"
            )
        print(f"  the cluster's start: {report['cluster_start_s']:.1f} s (not in the sweep's time)")
    if arguments.only in (None, "continuation"):
        results["continuation"] = report = continuation(arguments.sigmas)
        for label in ("explore_0", "builtin_exploration"):
            entry = report[label]
            spread = max(abs(ratio - 1) for ratio in entry["cost_ratios"])
            print(
                f"continuation ({label}): iterations {entry['warm_iterations']} warm / {entry['cold_iterations']} cold "
                f"= {entry['iteration_ratio']:.2f}; time {entry['warm_s']:.1f} s / {entry['cold_s']:.1f} s = "
                f"{entry['time_ratio']:.2f}; certified {entry['warm_certified']} / {entry['cold_certified']}; "
                f"largest |J_warm / J_cold - 1| = {spread:.1e}"
            )
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
