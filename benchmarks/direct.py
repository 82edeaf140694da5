"""Direct solver against the peer baseline (issue 3), in the same run.

For each case the baseline (``opti_baseline.py``: a scalar-by-scalar ``casadi.Opti``
transcription of the same discrete problem) and lieswarm's ``direct.solve`` start from the same
initial guess (lieswarm's default guess on the requested grid), so that both reach the same local
optimum; lieswarm's solve is timed cold (its solver cache cleared: build plus solve). Reports
medians over repeats and the ratio, and appends a table to ``benchmarks/_out/direct.json``.

Usage::

    python benchmarks/direct.py                    # three unicycles K=200 and N = 10
    python benchmarks/direct.py --cases 25 50      # larger circle swaps (slow)
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from lieswarm.solvers import direct
from lieswarm.solvers.common import poses_of
from lieswarm.testing import circle_swap, three_unicycles
from opti_baseline import solve_opti
from timing import repeat_timed


def measure_lieswarm(problem, intervals, repeats, **options):
    return repeat_timed(lambda: direct.solve(problem, intervals=intervals, **options), repeats)


def measure_baseline(problem, intervals, guess, repeats, max_wall):
    h = problem.horizon / intervals
    poses = np.stack(poses_of(problem.agents, guess.configurations))
    controls = np.stack(direct.controls_from_configurations(problem.agents, guess.configurations, h))
    results = []
    for _ in range(repeats):
        results.append(
            solve_opti(
                problem,
                intervals,
                poses,
                controls,
                goal_headings=list(poses[:, -1, 2]),
                ipopt_options={"max_wall_time": max_wall},
            )
        )
    return results


def run_case(name, problem, intervals, repeats, baseline_repeats, max_wall, same_guess=True):
    times = np.linspace(0.0, problem.horizon, intervals + 1)
    guess = direct.default_guess(problem, times)
    ours, our_times = measure_lieswarm(problem, intervals, repeats)
    # Like for like: lieswarm from the very guess the baseline gets, on the same grid.
    if same_guess:
        same_start, same_times = measure_lieswarm(problem, intervals, repeats, guess=guess, coarse_intervals=0)
    else:
        same_start, same_times = ours, [float("nan")]
    baseline = measure_baseline(problem, intervals, guess, baseline_repeats, max_wall)
    baseline_times = [item["total_s"] for item in baseline]
    ratio = statistics.median(baseline_times) / statistics.median(our_times)
    record = {
        "case": name,
        "agents": problem.size,
        "intervals": intervals,
        "lieswarm": {
            "median_s": statistics.median(our_times),
            "times_s": our_times,
            "cost": ours.cost,
            "status": ours.status.value,
            "iterations": ours.iterations,
            "min_separation": ours.smallest_separation,
        },
        "lieswarm_same_guess": None
        if not same_guess
        else {
            "median_s": statistics.median(same_times),
            "cost": same_start.cost,
            "status": same_start.status.value,
            "iterations": same_start.iterations,
        },
        "baseline": {
            "median_s": statistics.median(baseline_times),
            "times_s": baseline_times,
            "build_s": statistics.median(item["build_s"] for item in baseline),
            "cost": baseline[0]["cost"],
            "status": baseline[0]["status"],
            "iterations": baseline[0]["iterations"],
        },
        "ratio_baseline_over_lieswarm": ratio,
        "same_guess_relative_cost_difference": (
            abs(same_start.cost - baseline[0]["cost"]) / abs(baseline[0]["cost"]) if same_guess else None
        ),
        "lieswarm_cost_minus_baseline": ours.cost - baseline[0]["cost"],
    }
    print(
        f"{name:>16}  lieswarm {record['lieswarm']['median_s']:8.3f} s (J={ours.cost:.10g}, {ours.status.value})  "
        f"baseline {record['baseline']['median_s']:8.3f} s (J={baseline[0]['cost']:.10g}, {baseline[0]['status']})  "
        f"ratio {ratio:6.1f}x  same-guess |ΔJ|/J "
        f"{record['same_guess_relative_cost_difference'] if same_guess else float('nan'):.1e}",
        flush=True,
    )
    return record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="*", default=["three", "10"], help="'three' and/or circle-swap sizes")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--max-wall", type=float, default=900.0, help="baseline IPOPT wall-time cap (s)")
    parser.add_argument(
        "--no-same-guess",
        action="store_true",
        help="skip lieswarm's like-for-like solve from the baseline's guess (slow at N = 50)",
    )
    arguments = parser.parse_args()
    records = []
    for case in arguments.cases:
        if case == "three":
            records.append(
                run_case(
                    "three unicycles", three_unicycles(), 200, arguments.repeats, arguments.repeats, arguments.max_wall
                )
            )
        else:
            count = int(case)
            # Large teams: three repeats of lieswarm (a solve of 5-25 s), one of the baseline (minutes).
            repeats = arguments.repeats if count <= 10 else min(arguments.repeats, 3)
            records.append(
                run_case(
                    f"circle swap N={count}",
                    circle_swap(count),
                    100,
                    repeats,
                    1 if count > 10 else repeats,
                    arguments.max_wall,
                    same_guess=not arguments.no_same_guess,
                )
            )
    out = Path(__file__).resolve().parent / "_out"
    out.mkdir(exist_ok=True)
    machine = {"python": platform.python_version(), "machine": platform.machine(), "processor": platform.processor()}
    path = out / "direct.json"
    previous = json.loads(path.read_text()) if path.exists() else []
    previous.append({"machine": machine, "time": time.strftime("%Y-%m-%d %H:%M:%S"), "records": records})
    path.write_text(json.dumps(previous, indent=2))


if __name__ == "__main__":
    main()
