"""Sweeps (issue 24): a sweep's throughput on Dask against a serial loop, and continuation against cold starts.

**Throughput.** A 24-point grid of the three-unicycle example (T in 8, 10, 12, 14 and σ in 0.5 ...
16; the indirect method on K = 200 with the built-in exploration, each point cold:
``continuation = false``) is swept by :func:`lieswarm.sweeps.run.run_sweep` on a local cluster of
``--workers`` single-threaded processes, and solved by a serial loop of
:func:`lieswarm.pipeline.solve` over the same points in a process of its own (a cluster's
threads in the loop's interpreter would slow it: they compete for its GIL), in ``--rounds``
alternating rounds of the same run; the median ratio is judged. Both sides have solved the first
point once before their clocks start, so every solver is built: the runs per minute of a long
sweep; the cluster's start-up is reported beside it. Target: at least 1.7x on 2 workers. Beside
them, the points split between two plain processes started together (no Dask): what two busy cores
of the machine give at best. The
CPU time of both sides (the loop's process; the tasks' ``cpu_s`` and the worker processes' own)
and the machine's steal time (``/proc/stat``: the hypervisor running other guests) are reported
too: on a shared host the wall times measure the share of the cores each side got as much as
the code.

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
    python benchmarks/sweep.py --only throughput --rounds 5
    python benchmarks/sweep.py --only continuation --sigmas 8
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import statistics
import subprocess
import sys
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


def warm_up(point) -> float:
    """Solve ``point`` once (the default solve: every solver of its structure built) and
    return the seconds it took; each side of the throughput runs it before its clock."""
    began = time.perf_counter()
    pipeline.solve(point.scenario)
    return time.perf_counter() - began


def cpu_counters() -> dict[str, float]:
    """The machine's CPU seconds since boot by kind (``/proc/stat``): ``steal`` is the time the
    hypervisor ran other guests while this one had work."""
    fields = ("user", "nice", "system", "idle", "iowait", "irq", "softirq", "steal")
    values = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
    ticks = os.sysconf("SC_CLK_TCK")
    return {name: int(value) / ticks for name, value in zip(fields, values, strict=False)}


def machine_share(before: dict[str, float], after: dict[str, float]) -> dict[str, float]:
    """The CPU seconds by kind between two :func:`cpu_counters`."""
    return {name: after[name] - before[name] for name in before}


def serial_loop(sweep_path: Path, part: int | None = None) -> dict:
    """The serial side, run in its own process (``--serial-loop``) so that no thread of the
    cluster shares its interpreter: every point solved with :func:`lieswarm.pipeline.solve`
    (with ``part`` 0 or 1, every other point from that one: half of the plain pair)."""
    points = load_sweep(sweep_path).points
    points = points if part is None else points[part::2]
    warm_up(points[0])
    counters = cpu_counters()
    began, cpu = time.perf_counter(), time.process_time()
    costs = [pipeline.solve(point.scenario).cost for point in points]
    return {
        "seconds": time.perf_counter() - began,
        "cpu_s": time.process_time() - cpu,
        "machine": machine_share(counters, cpu_counters()),
        "costs": {point.key: cost for point, cost in zip(points, costs, strict=True)},
    }


def plain_pair(command: list[str]) -> list[dict]:
    """The points split between two plain processes of :func:`serial_loop` started together (no
    Dask): what two busy cores of this machine give at best, beside the sweep."""
    children = [subprocess.Popen([*command, "--part", str(part)], stdout=subprocess.PIPE, text=True) for part in (0, 1)]
    halves = []
    for child in children:
        output, _ = child.communicate()
        if child.returncode:
            raise RuntimeError(f"a half of the plain pair exited with {child.returncode}")
        halves.append(json.loads(output))
    return halves


def _process_cpu() -> float:
    times = os.times()
    return times.user + times.system


def throughput(workers: int, rounds: int) -> dict:
    """The sweep on ``workers`` processes against the serial loop over the same points, in
    ``rounds`` alternating rounds (serial, sweep, serial, sweep ...: a change of the machine's
    load between them shows). Both sides have built their solvers before their clocks start
    (:func:`warm_up` on each worker and in the serial process): the runs per minute of a long
    sweep. Beside the wall times: the CPU time of both sides and the machine's steal time."""
    folder = Path(tempfile.mkdtemp(prefix="lieswarm-sweep-"))
    sweep_path = write_sweep(folder, GRID)
    sweep = load_sweep(sweep_path)
    points = len(sweep.points)
    started = time.perf_counter()
    entries = []
    with local_client(workers) as client:
        client.run(warm_up, sweep.points[0])
        startup = time.perf_counter() - started
        for round_ in range(rounds):
            command = [sys.executable, __file__, "--serial-loop", str(sweep_path)]
            serial = json.loads(subprocess.run(command, check=True, capture_output=True, text=True).stdout)
            halves = plain_pair(command)
            database = folder / f"runs-{round_}.sqlite"
            counters, workers_cpu = cpu_counters(), client.run(_process_cpu)
            began = time.perf_counter()
            result = run_sweep(sweep, database, client=client)
            sweep_s = time.perf_counter() - began
            machine = machine_share(counters, cpu_counters())
            workers_cpu = sum(client.run(_process_cpu)[address] - value for address, value in workers_cpu.items())
            with Store(database) as store:
                runs = {run.key: run for run in store.runs()}
            tasks_cpu = sum(json.loads(run.summary)["sweep"]["cpu_s"] or 0.0 for run in runs.values())
            deviation = max(
                abs(runs[key].cost - cost) / abs(cost)
                for key, cost in serial["costs"].items()
                if math.isfinite(cost) and runs[key].cost is not None
            )
            entries.append(
                {
                    "serial_s": serial["seconds"],
                    "sweep_s": sweep_s,
                    "ratio": serial["seconds"] / sweep_s,
                    "serial_runs_per_min": 60 * points / serial["seconds"],
                    "sweep_runs_per_min": 60 * points / sweep_s,
                    "serial_cpu_s": serial["cpu_s"],
                    "sweep_tasks_cpu_s": tasks_cpu,
                    "sweep_workers_cpu_s": workers_cpu,
                    "serial_steal_s": serial["machine"]["steal"],
                    "pair_s": max(half["seconds"] for half in halves),
                    "pair_ratio": serial["seconds"] / max(half["seconds"] for half in halves),
                    "pair_cpu_s": sum(half["cpu_s"] for half in halves),
                    "sweep_steal_s": machine["steal"],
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
        "median_ratio": statistics.median(entry["ratio"] for entry in entries),
        "median_pair_ratio": statistics.median(entry["pair_ratio"] for entry in entries),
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
    parser.add_argument("--rounds", type=int, default=3, help="alternating rounds of the serial loop and the sweep")
    parser.add_argument("--only", choices=("throughput", "continuation"))
    parser.add_argument("--serial-loop", type=Path, help=argparse.SUPPRESS)  # the serial side's own process
    parser.add_argument("--part", type=int, choices=(0, 1), help=argparse.SUPPRESS)  # half of the plain pair
    arguments = parser.parse_args()
    if arguments.serial_loop is not None:
        print(json.dumps(serial_loop(arguments.serial_loop, arguments.part)))
        return 0
    results = {"machine": {"python": platform.python_version(), "processor": platform.processor()}}
    if arguments.only in (None, "throughput"):
        results["throughput"] = report = throughput(arguments.workers, arguments.rounds)
        for number, entry in enumerate(report["rounds"], 1):
            print(
                f"throughput round {number}: {report['points']} points, serial {entry['serial_s']:.1f} s "
                f"({entry['serial_runs_per_min']:.1f} runs/min, CPU {entry['serial_cpu_s']:.1f} s, machine's steal "
                f"{entry['serial_steal_s']:.1f} s) against the sweep on {report['workers']} workers "
                f"{entry['sweep_s']:.1f} s ({entry['sweep_runs_per_min']:.1f} runs/min, CPU of the tasks "
                f"{entry['sweep_tasks_cpu_s']:.1f} s, of the workers {entry['sweep_workers_cpu_s']:.1f} s, steal "
                f"{entry['sweep_steal_s']:.1f} s): {entry['ratio']:.2f}x; two plain processes (no Dask) "
                f"{entry['pair_s']:.1f} s, CPU {entry['pair_cpu_s']:.1f} s: {entry['pair_ratio']:.2f}x; costs within "
                f"{entry['max_cost_deviation']:.1e}; {entry['failed']} failed"
            )
        print(
            f"  median ratio {report['median_ratio']:.2f}x (target >= {THROUGHPUT_TARGET}x), two plain processes "
            f"{report['median_pair_ratio']:.2f}x; the cluster's start "
            f"and warm-up: {report['cluster_start_s']:.1f} s (not in the sweep's time)"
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
