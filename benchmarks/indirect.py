"""The indirect pipeline (issue 4), with its baseline in the same run.

1. The example, ``method="indirect"`` (direct at K and 2K, boundary-value problem, certificate),
   timed cold (solver cache cleared) and warm, medians over repeats.
2. The indirect stage alone (``indirect.refine``: exact CasADi Jacobians and a mesh predicted
   from the first collocation round) against plain ``solve_bvp`` with its default
   finite-difference Jacobians and its own mesh refinement, on the same warm start (the direct
   solution at 2K) and the same tolerance; median times and the ratio. Beside it, the same stage
   with finite differences: the share of the Jacobians alone.
3. The N = 10 circle swap: certified or not, and the time.

Usage::

    python benchmarks/indirect.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import scipy.integrate

sys.path.insert(0, str(Path(__file__).resolve().parent))

from lieswarm.solvers import indirect
from lieswarm.solvers.euler_poincare import EulerPoincare
from lieswarm.testing import circle_swap, three_unicycles
from timing import repeat_timed


def pipeline_times(problem, intervals, repeats, cold):
    return repeat_timed(lambda: indirect.solve(problem, intervals=intervals), repeats, cold)


def plain_bvp(problem, warm):
    """The baseline: solve_bvp with its default finite differences and its own mesh refinement."""
    conditions = EulerPoincare(problem)
    y0 = conditions.stack(
        warm.configurations, indirect.initial_costates(warm), indirect.running_cost(problem, conditions, warm, None)
    )

    def fun(t, y):
        return conditions.evaluate(y)[0]

    def bc(ya, yb):
        return conditions.boundary(ya, yb, problem)[0]

    started = time.perf_counter()
    result = scipy.integrate.solve_bvp(
        fun, bc, warm.times, y0, tol=indirect.BVP_TOLERANCE, max_nodes=200000, bc_tol=indirect.BC_TOLERANCE
    )
    return time.perf_counter() - started, result


def lieswarm_stage(problem, warm, exact_jacobians=True):
    """lieswarm's indirect stage: warm start, collocation, predicted mesh (conditions built before, as for
    the baseline; the warm start's costates and running cost are timed here, not in the baseline)."""
    conditions = EulerPoincare(problem)
    started = time.perf_counter()
    _, result = indirect.refine(problem, warm, conditions=conditions, exact_jacobians=exact_jacobians)
    return time.perf_counter() - started, result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    arguments = parser.parse_args()
    problem = three_unicycles()
    record = {}

    solution, cold = pipeline_times(problem, 200, arguments.repeats, cold=True)
    _, warm = pipeline_times(problem, 200, arguments.repeats, cold=False)
    record["example_indirect"] = {
        "certified": solution.certified,
        "cost": solution.cost,
        "median_cold_s": statistics.median(cold),
        "median_warm_s": statistics.median(warm),
        "times_cold_s": cold,
        "certificate": solution.certificate.to_dict() if solution.certificate else None,
    }
    print(
        f"example, indirect: certified={solution.certified}, J={solution.cost:.12g}, "
        f"median {statistics.median(cold):.3f} s (cold cache), {statistics.median(warm):.3f} s (warm)",
        flush=True,
    )

    swap = circle_swap(10)
    started = time.perf_counter()
    swap_solution = indirect.solve(swap, intervals=100)
    elapsed = time.perf_counter() - started

    record["bvp_stage"] = {}
    for label, case, result in (("example", problem, solution), ("circle_swap_10", swap, swap_solution)):
        fine = result.stages["direct_2K"]
        exact, finite, same_mesh = [], [], []
        for _ in range(arguments.repeats if label == "example" else max(1, arguments.repeats // 2)):
            seconds, exact_result = lieswarm_stage(case, fine)
            exact.append(seconds)
            seconds, finite_result = plain_bvp(case, fine)
            finite.append(seconds)
            seconds, same_mesh_result = lieswarm_stage(case, fine, exact_jacobians=False)
            same_mesh.append(seconds)
        ratio = statistics.median(finite) / statistics.median(exact)
        jacobian_ratio = statistics.median(same_mesh) / statistics.median(exact)
        record["bvp_stage"][label] = {
            "state_dimension": int(exact_result.y.shape[0]),
            "lieswarm_stage_median_s": statistics.median(exact),
            "plain_solve_bvp_finite_differences_median_s": statistics.median(finite),
            "ratio": ratio,
            "lieswarm_stage_finite_differences_median_s": statistics.median(same_mesh),
            "jacobians_alone_ratio": jacobian_ratio,
            "exact_status": int(exact_result.status),
            "finite_status": int(finite_result.status),
            "exact_nodes": len(exact_result.x),
            "finite_nodes": len(finite_result.x),
            "exact_rounds": int(exact_result.niter),
            "finite_rounds": int(finite_result.niter),
            "cost_difference": float(abs(exact_result.y[-1, -1] - finite_result.y[-1, -1])),
            "jacobians_alone_cost_difference": float(abs(exact_result.y[-1, -1] - same_mesh_result.y[-1, -1])),
        }
        print(
            f"BVP stage ({label}, n = {exact_result.y.shape[0]}): lieswarm {statistics.median(exact):.3f} s "
            f"({len(exact_result.x)} nodes, {exact_result.niter} rounds), plain solve_bvp with finite differences "
            f"{statistics.median(finite):.3f} s ({len(finite_result.x)} nodes, {finite_result.niter} rounds): "
            f"ratio {ratio:.1f}x; Jacobians alone (lieswarm's stage with finite differences "
            f"{statistics.median(same_mesh):.3f} s): {jacobian_ratio:.1f}x "
            f"(status {exact_result.status}/{finite_result.status}/{same_mesh_result.status})",
            flush=True,
        )
    record["circle_swap_10"] = {
        "certified": swap_solution.certified,
        "status": swap_solution.status.value,
        "cost": swap_solution.cost,
        "time_s": elapsed,
        "certificate": swap_solution.certificate.to_dict() if swap_solution.certificate else None,
    }
    print(
        f"circle swap N=10, indirect: certified={swap_solution.certified}, J={swap_solution.cost:.10g}, {elapsed:.2f} s",
        flush=True,
    )

    out = Path(__file__).resolve().parent / "_out"
    out.mkdir(exist_ok=True)
    (out / "indirect.json").write_text(json.dumps(record, indent=2, default=float))


if __name__ == "__main__":
    main()
