"""Static obstacles (issue 22): the warehouse example (or a hall of six lanes), lieswarm's direct
and indirect methods against the peer baseline with the same obstacles, in the same run.

The default case is ``examples/warehouse.toml`` (six unicycles on crossing lanes, three pillars of
radius 0.6, d = 0.8). ``--case hall``: six unicycles crossing a hall in six lanes 1.5 apart (d = 1), in alternate directions,
with four pillars (r = 0.3, σ = 1) between the lanes, each an agent's neighbour as it passes. The
baseline (``opti_baseline.py``: a scalar-by-scalar ``casadi.Opti`` transcription of the same
discrete problem, obstacles included) and lieswarm's ``direct.solve`` start from the same initial
guess (lieswarm's default guess on the requested grid, which stays clear of the pillars here), so
that both reach the same local optimum; lieswarm is timed cold (its solver cache cleared: build
plus solve), once with its own mesh sequencing and once like for like from that very guess. The
indirect method (direct at K and 2K, the boundary-value problem, the certificate) is timed too.
Reports medians over repeats and the ratio baseline / lieswarm, and appends a table to
``benchmarks/_out/obstacles.json``.

Usage::

    python benchmarks/obstacles.py                 # K = 200, 5 repeats (3 of the indirect method)
    python benchmarks/obstacles.py --repeats 1     # one quick run
    python benchmarks/obstacles.py --case hall     # the six-lane hall with four pillars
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

from lieswarm import Agent, Formation, FormationProblem, Obstacle, load_scenario
from lieswarm.groups import SE2
from lieswarm.solvers import direct, indirect
from lieswarm.solvers.common import poses_of
from opti_baseline import solve_opti
from timing import repeat_timed

#: Lanes of the hall (y), one agent each, alternately driving +x and -x.
LANES = (-3.75, -2.25, -0.75, 0.75, 2.25, 3.75)
#: Pillars between lanes: 0.75 from the lanes beside them, a clearance of 0.45 on the straight line.
PILLARS = ((-2.0, -1.5), (2.0, 1.5), (0.0, -3.0), (0.0, 3.0))


def warehouse(horizon: float = 8.0) -> FormationProblem:
    """Six unicycles crossing a 12 m hall among four pillars (see the module docstring)."""
    group = SE2()
    agents = []
    for index, lane in enumerate(LANES):
        east = index % 2 == 0
        start, goal = (-6.0, 6.0) if east else (6.0, -6.0)
        heading = 0.0 if east else np.pi
        agents.append(Agent(f"u{index + 1}", group, np.array([start, lane, heading]), np.array([goal, lane, heading])))
    names = [agent.name for agent in agents]
    pillars = [Obstacle.ball(f"pillar-{k + 1}", center, 0.3) for k, center in enumerate(PILLARS)]
    return FormationProblem(agents, horizon, Formation.complete(names, safety_distance=1.0), pillars)


#: The warehouse example, in the repository's examples folder.
EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "warehouse.toml"
CASES = {
    "example": ("warehouse example, 6 unicycles, 3 pillars", lambda: load_scenario(EXAMPLE).problem),
    "hall": ("hall of six lanes, 6 unicycles, 4 pillars", warehouse),
}


def measure_baseline(problem, intervals, guess, repeats, max_wall):
    h = problem.horizon / intervals
    poses = np.stack(poses_of(problem.agents, guess.configurations))
    controls = np.stack(direct.controls_from_configurations(problem.agents, guess.configurations, h))
    return [
        solve_opti(
            problem,
            intervals,
            poses,
            controls,
            goal_headings=list(poses[:, -1, 2]),
            ipopt_options={"max_wall_time": max_wall},
        )
        for _ in range(repeats)
    ]


def run(case: str, intervals: int, repeats: int, indirect_repeats: int, max_wall: float) -> dict:
    label, build = CASES[case]
    problem = build()
    problem.check()
    times = np.linspace(0.0, problem.horizon, intervals + 1)
    guess = direct.default_guess(problem, times)
    ours, our_times = repeat_timed(lambda: direct.solve(problem, intervals=intervals), repeats)
    same, same_times = repeat_timed(
        lambda: direct.solve(problem, intervals=intervals, guess=guess, coarse_intervals=0), repeats
    )
    continuous, continuous_times = repeat_timed(lambda: indirect.solve(problem, intervals=intervals), indirect_repeats)
    baseline = measure_baseline(problem, intervals, guess, repeats, max_wall)
    baseline_times = [item["total_s"] for item in baseline]
    ratio = statistics.median(baseline_times) / statistics.median(our_times)
    record = {
        "case": label,
        "agents": problem.size,
        "obstacles": len(problem.obstacles),
        "intervals": intervals,
        "lieswarm_direct": {
            "median_s": statistics.median(our_times),
            "times_s": our_times,
            "cost": ours.cost,
            "status": ours.status.value,
            "iterations": ours.iterations,
            "min_clearance": ours.stats.get("obstacle_min_clearance"),
        },
        "lieswarm_direct_same_guess": {
            "median_s": statistics.median(same_times),
            "cost": same.cost,
            "status": same.status.value,
            "iterations": same.iterations,
        },
        "lieswarm_indirect": {
            "median_s": statistics.median(continuous_times),
            "times_s": continuous_times,
            "cost": continuous.cost,
            "status": continuous.status.value,
            "certified": continuous.certified,
            "min_obstacle_margin": None
            if continuous.certificate is None
            else continuous.certificate.min_obstacle_margin,
        },
        "baseline": {
            "median_s": statistics.median(baseline_times),
            "times_s": baseline_times,
            "build_s": statistics.median(item["build_s"] for item in baseline),
            "cost": baseline[0]["cost"],
            "status": baseline[0]["status"],
            "iterations": baseline[0]["iterations"],
        },
        "ratio_baseline_over_lieswarm_direct": ratio,
        "ratio_baseline_over_lieswarm_same_guess": statistics.median(baseline_times) / statistics.median(same_times),
        "same_guess_relative_cost_difference": abs(same.cost - baseline[0]["cost"]) / abs(baseline[0]["cost"]),
    }
    print(
        f"{label}, K={intervals}: lieswarm direct {record['lieswarm_direct']['median_s']:.3f} s (J={ours.cost:.10g}, "
        f"{ours.status.value}), from the baseline's guess {record['lieswarm_direct_same_guess']['median_s']:.3f} s; "
        f"indirect {record['lieswarm_indirect']['median_s']:.3f} s (J={continuous.cost:.10g}, certified "
        f"{continuous.certified}); baseline {record['baseline']['median_s']:.3f} s (J={baseline[0]['cost']:.10g}, "
        f"{baseline[0]['status']}); ratio {ratio:.1f}x (same guess "
        f"{record['ratio_baseline_over_lieswarm_same_guess']:.1f}x, |ΔJ|/J "
        f"{record['same_guess_relative_cost_difference']:.1e})",
        flush=True,
    )
    return record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", choices=sorted(CASES), default="example")
    parser.add_argument("--intervals", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--max-wall", type=float, default=900.0, help="baseline IPOPT wall-time cap (s)")
    arguments = parser.parse_args()
    record = run(arguments.case, arguments.intervals, arguments.repeats, min(arguments.repeats, 3), arguments.max_wall)
    out = Path(__file__).resolve().parent / "_out"
    out.mkdir(exist_ok=True)
    machine = {"python": platform.python_version(), "machine": platform.machine(), "processor": platform.processor()}
    path = out / "obstacles.json"
    previous = json.loads(path.read_text()) if path.exists() else []
    previous.append({"machine": machine, "time": time.strftime("%Y-%m-%d %H:%M:%S"), "records": [record]})
    path.write_text(json.dumps(previous, indent=2))


if __name__ == "__main__":
    main()
