"""How often the default and ``--explore 8`` reach the cheapest optimum (issue 5).

30 random scenarios (2 to 5 SE(2) agents, seeded) plus the circle swaps with N = 6 and 10. For
each, the best cost of three broad searches (``explore(count=64)``, with and without its local
search over classes, and with it on a 30-interval exploration grid), then the cost of the default
``solve`` (its small built-in exploration), of ``explore(count=8)`` and of a single solve
(``explore=0``), with their times. A method "reaches" the best when its cost is within 1e-6
(relative) of it.

Usage::

    python benchmarks/optima.py [--intervals 60] [--broad 64] [--fine-grid 30] [--seed 7] [--scenarios 30]

``--seed`` draws another set of random scenarios (the figures in RESULTS.md are for seed 7
unless they say otherwise).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from lieswarm import Agent, Formation, FormationProblem, pipeline
from lieswarm.explore import explore
from lieswarm.groups import SE2
from lieswarm.testing import circle_swap

SEED = 7
TOLERANCE = 1e-6


def random_scenario(rng: np.random.Generator, number: int) -> FormationProblem:
    """Agents that cross: starts on a circle, goals near the antipodes, uneven σ and horizon."""
    while True:
        count = int(rng.integers(2, 6))
        radius = rng.uniform(2.5, 5.0)
        angles = np.sort(rng.uniform(0, 2 * np.pi, size=count))
        agents = []
        for index, angle in enumerate(angles):
            start = radius * np.array([np.cos(angle), np.sin(angle)]) + rng.normal(scale=0.3, size=2)
            goal = -radius * np.array([np.cos(angle), np.sin(angle)]) + rng.normal(scale=0.6, size=2)
            heading = np.arctan2(*(goal - start)[::-1]) + rng.normal(scale=0.3)
            agents.append(
                Agent(
                    f"r{number}_{index}",
                    SE2(),
                    np.array([*start, heading]),
                    np.array([*goal, heading + rng.normal(scale=0.3)]),
                    sigma=float(rng.uniform(0.5, 3.0)),
                )
            )
        problem = FormationProblem(
            agents, float(rng.uniform(6.0, 12.0)), Formation.complete([a.name for a in agents], safety_distance=1.0)
        )
        if not problem.validate():
            starts = np.array([a.start_pose[:2] for a in agents])
            goals = np.array([a.goal_pose[:2] for a in agents])
            gaps = [
                np.linalg.norm(p[i] - p[j]) for p in (starts, goals) for i in range(count) for j in range(i + 1, count)
            ]
            if min(gaps) > 1.5:
                return problem


def timed(function, *arguments, **keywords):
    started = time.perf_counter()
    value = function(*arguments, **keywords)
    return value, time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--intervals", type=int, default=60)
    parser.add_argument("--broad", type=int, default=64)
    parser.add_argument("--fine-grid", type=int, default=30)
    parser.add_argument("--scenarios", type=int, default=30)
    parser.add_argument("--seed", type=int, default=SEED)
    parser.add_argument("--output", default="optima.json", help="file name in benchmarks/_out/")
    arguments = parser.parse_args()
    rng = np.random.default_rng(arguments.seed)
    cases = [(f"random {k + 1}", random_scenario(rng, k + 1)) for k in range(arguments.scenarios)]
    cases += [("circle swap N=6", circle_swap(6)), ("circle swap N=10", circle_swap(10))]
    K = arguments.intervals
    rows = []
    for name, problem in cases:
        # The reference: the cheaper of two broad searches, one with the local search over
        # classes and one that solves every guess of its list (side assignments in price order,
        # then all-left, all-right and random ones, prioritized plans, random perturbations). A
        # single broad search is a weaker reference than it looks: on random 18 and the N = 6
        # circle swap one of the two missed the other's best in some versions of the code.
        broad, broad_s = timed(explore, problem, count=arguments.broad, intervals=K)
        diverse, diverse_s = timed(explore, problem, count=arguments.broad, intervals=K, local_search=False)
        # And the first on a finer exploration grid (30 intervals, half of K = 60, against the
        # 12-24 of the rule): the coarse grid shapes which optimum a guess falls into, and on it
        # the circle swaps reach optima 2 % (N = 6) and 0.2 % (N = 10) below the other two's.
        fine, fine_s = timed(
            explore, problem, count=arguments.broad, intervals=K, coarse_intervals=min(K, arguments.fine_grid)
        )
        searches = (broad, diverse, fine)
        costs = [search.best.cost for search in searches if search.best is not None]
        best = min(costs) if costs else float("nan")
        default, default_s = timed(pipeline.solve, problem, method="direct", intervals=K)
        eight, eight_s = timed(pipeline.solve, problem, method="direct", intervals=K, explore=8)
        single, single_s = timed(pipeline.solve, problem, method="direct", intervals=K, explore=0)

        def reaches(solution, best=best):
            return bool(solution.converged and solution.cost <= best * (1 + TOLERANCE))

        row = {
            "case": name,
            "agents": problem.size,
            "best": best,
            "distinct_optima": len({optimum.classes for search in searches for optimum in search.optima}),
            "broad_s": broad_s,
            "diverse_s": diverse_s,
            "fine_s": fine_s,
            "broad_best": broad.best.cost if broad.best else None,
            "diverse_best": diverse.best.cost if diverse.best else None,
            "fine_best": fine.best.cost if fine.best else None,
            "default": {"cost": default.cost, "reaches": reaches(default), "time_s": default_s},
            "explore8": {"cost": eight.cost, "reaches": reaches(eight), "time_s": eight_s},
            "single": {"cost": single.cost, "reaches": reaches(single), "time_s": single_s},
        }
        rows.append(row)
        print(
            f"{name:>18} N={problem.size} optima={row['distinct_optima']:3d} best={best:.8g}  "
            f"default {'ok ' if row['default']['reaches'] else 'MISS'} ({default_s:.2f} s)  "
            f"explore8 {'ok ' if row['explore8']['reaches'] else 'MISS'} ({eight_s:.2f} s)  "
            f"single {'ok ' if row['single']['reaches'] else 'miss'} ({single_s:.2f} s)",
            flush=True,
        )
    summary = {
        "cases": len(rows),
        "seed": arguments.seed,
        "default_fraction": sum(r["default"]["reaches"] for r in rows) / len(rows),
        "explore8_fraction": sum(r["explore8"]["reaches"] for r in rows) / len(rows),
        "single_fraction": sum(r["single"]["reaches"] for r in rows) / len(rows),
        "median_time_s": {
            "default": statistics.median(r["default"]["time_s"] for r in rows),
            "explore8": statistics.median(r["explore8"]["time_s"] for r in rows),
            "single": statistics.median(r["single"]["time_s"] for r in rows),
        },
        "median_time_ratio_to_single": {
            "default": statistics.median(r["default"]["time_s"] / r["single"]["time_s"] for r in rows),
            "explore8": statistics.median(r["explore8"]["time_s"] / r["single"]["time_s"] for r in rows),
        },
    }
    print(json.dumps(summary, indent=2))
    out = Path(__file__).resolve().parent / "_out"
    out.mkdir(exist_ok=True)
    (out / arguments.output).write_text(json.dumps({"summary": summary, "rows": rows}, indent=2, default=float))


if __name__ == "__main__":
    main()
