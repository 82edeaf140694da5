"""Sweeps (issue 24): a sweep's throughput on Dask against a serial loop, and continuation against cold starts.

**Throughput.** A 24-point grid of the three-unicycle example (T in 8, 10, 12, 14 and σ in 0.5 ...
16; the indirect method on K = 200 with the built-in exploration, each point cold:
``continuation = false``) is swept by :func:`lieswarm.sweeps.run.run_sweep` on a local cluster of
``--workers`` single-threaded processes, and solved by a serial loop of
:func:`lieswarm.pipeline.solve` over the same points in this process, in the same run. The
cluster is started (and its workers have imported lieswarm) before the sweep's clock starts: the
runs per minute of a long sweep; the cluster's start-up is reported beside it. Target: at least
1.7x on 2 workers.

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


def throughput(workers: int) -> dict:
    """The sweep on ``workers`` processes against the serial loop over the same points."""
    folder = Path(tempfile.mkdtemp(prefix="lieswarm-sweep-"))
    sweep = load_sweep(write_sweep(folder, GRID))
    started = time.perf_counter()
    with local_client(workers) as client:
        client.run(_import_lieswarm)  # each worker imports lieswarm before the clock
        startup = time.perf_counter() - started
        began = time.perf_counter()
        result = run_sweep(sweep, folder / "runs.sqlite", client=client)
        parallel_s = time.perf_counter() - began
    with Store(folder / "runs.sqlite") as store:
        runs = {run.key: run for run in store.runs()}
    began = time.perf_counter()
    serial = [pipeline.solve(point.scenario) for point in sweep.points]
    serial_s = time.perf_counter() - began
    deviation = max(
        abs(runs[point.key].cost - solution.cost) / abs(solution.cost)
        for point, solution in zip(sweep.points, serial, strict=True)
        if solution.converged and runs[point.key].cost is not None
    )
    shutil.rmtree(folder, ignore_errors=True)
    points = len(sweep.points)
    return {
        "points": points,
        "workers": workers,
        "failed": result.failed,
        "cluster_start_s": startup,
        "sweep_s": parallel_s,
        "serial_s": serial_s,
        "sweep_runs_per_min": 60 * points / parallel_s,
        "serial_runs_per_min": 60 * points / serial_s,
        "ratio": serial_s / parallel_s,
        "ratio_with_start": serial_s / (parallel_s + startup),
        "max_cost_deviation": deviation,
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
    parser.add_argument("--only", choices=("throughput", "continuation"))
    arguments = parser.parse_args()
    results = {"machine": {"python": platform.python_version(), "processor": platform.processor()}}
    if arguments.only in (None, "throughput"):
        results["throughput"] = entry = throughput(arguments.workers)
        print(
            f"throughput: {entry['points']} points on {entry['workers']} workers {entry['sweep_s']:.1f} s "
            f"({entry['sweep_runs_per_min']:.1f} runs/min) against serial {entry['serial_s']:.1f} s "
            f"({entry['serial_runs_per_min']:.1f} runs/min): {entry['ratio']:.2f}x (target >= {THROUGHPUT_TARGET}x; "
            f"{entry['ratio_with_start']:.2f}x with the cluster's start of {entry['cluster_start_s']:.1f} s); "
            f"costs within {entry['max_cost_deviation']:.1e}; {entry['failed']} failed"
        )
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
