"""Prioritized planning (theory §7): agents one at a time, the last agent first.

Agent ``i`` minimises ``∫ C_i + sum_{j planned} V_ij`` with the already planned motions
``g_j(t)`` held fixed, so its necessary conditions are ``μ̇_i = ad*_{u_i} μ_i + sum_j F_ij``. The
first agent planned is free and satisfies the paper's free-agent equations exactly.

The combined motion solves a restricted problem: its full cost ``J`` (theory §4) is never
below the cooperative optimum of the same homotopy class, and it is a robust initial guess for
the cooperative solve, because every later agent is planned around motions that already exist.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from lieswarm.formation import Formation
from lieswarm.problem import FormationProblem
from lieswarm.solution import Solution, Status
from lieswarm.solvers import direct
from lieswarm.solvers._common import ProgressCallback, finish, poses_of, separation_report

__all__ = ["plan", "restricted_problem", "solve"]


def restricted_problem(problem: FormationProblem, indices: Sequence[int]) -> FormationProblem:
    """The agents ``indices`` (kept in problem order) with the interactions among them.

    Potentials keep the σ resolved in the full problem, so the paper's convention refers to the
    original order.
    """
    indices = sorted(indices)
    names = [problem.agents[index].name for index in indices]
    grouped: dict[tuple[str, str], list] = {}
    for item in problem.interactions:
        if item.first in indices and item.second in indices:
            key = (problem.agents[item.first].name, problem.agents[item.second].name)
            grouped.setdefault(key, []).append(item.potential)
    formation = Formation.from_edges(names, [(a, b, tuple(p)) for (a, b), p in grouped.items()])
    return FormationProblem([problem.agents[index] for index in indices], problem.horizon, formation)


def default_order(problem: FormationProblem) -> list[int]:
    """The last agent first (theory §7)."""
    return list(range(problem.size - 1, -1, -1))


def plan(
    problem: FormationProblem,
    *,
    order: Sequence[int] | None = None,
    intervals: int = 200,
    tolerance: float = direct.DEFAULT_TOLERANCE,
    max_iterations: int = 1000,
    callback: ProgressCallback | None = None,
) -> tuple[list[Solution], list[int]]:
    """Plan each agent directly, in ``order``; returns the per-agent solutions and the order.

    Each solution covers one agent, with the agents planned before it as fixed obstacles. The
    list is in planning order. Planning stops at the first agent whose solve fails (its
    failed solution is the last entry).
    """
    order = default_order(problem) if order is None else [int(index) for index in order]
    if sorted(order) != list(range(problem.size)):
        raise ValueError(f"order: expected a permutation of 0..{problem.size - 1}, got {order}")
    planned: list[int] = []
    plans: list[Solution] = []
    for index in order:
        members = sorted(planned + [index])
        sub = restricted_problem(problem, members)
        position = members.index(index)
        fixed = [
            plans[planned.index(member)].configurations[0]
            for member in members
            if member != index
        ]
        solution = direct.solve_subset(
            sub,
            free=[position],
            fixed_configurations=fixed,
            intervals=intervals,
            tolerance=tolerance,
            max_iterations=max_iterations,
            callback=callback,
            stage=f"prioritized:{problem.agents[index].name}",
        )
        plans.append(solution)
        planned.append(index)
        if not solution.converged:
            break
    return plans, order


def combine(problem: FormationProblem, plans: Sequence[Solution], order: Sequence[int], method: str = "prioritized") -> Solution:
    """The combined motion of per-agent plans, with the full cost ``J`` of theory §4."""
    by_agent = {index: plan for index, plan in zip(order, plans, strict=False)}
    first = plans[0]
    times = first.times
    h = times[1] - times[0]
    configurations = [by_agent[index].configurations[0] for index in range(problem.size)]
    controls = [by_agent[index].controls[0] for index in range(problem.size)]
    costates = [by_agent[index].costates[0] for index in range(problem.size)]
    energies = {problem.agents[index].name: by_agent[index].energies[problem.agents[index].name] for index in range(problem.size)}
    potentials = np.array([float(problem.potential_energy([path[k] for path in configurations])) for k in range(len(times))])
    potential = float(h * (potentials.sum() - 0.5 * potentials[0] - 0.5 * potentials[-1]))
    statuses = [plan.status for plan in plans]
    status = Status.CONVERGED if all(item is Status.CONVERGED for item in statuses) else next(
        item for item in statuses if item is not Status.CONVERGED
    )
    return Solution(
        method=method,
        agent_names=problem.names,
        group_names=[agent.group.name for agent in problem.agents],
        times=times,
        configurations=configurations,
        poses=poses_of(problem.agents, configurations),
        control_times=first.control_times,
        controls=controls,
        costate_times=first.costate_times,
        costates=costates,
        cost=float(sum(energies.values()) + potential),
        energies=energies,
        potential=potential,
        min_separation=separation_report(problem, times, configurations),
        status=status,
        message=status.message,
        iterations=int(sum(plan.iterations for plan in plans)),
        timings={
            "build_s": float(sum(plan.timings.get("build_s", 0.0) for plan in plans)),
            "solve_s": float(sum(plan.timings.get("solve_s", 0.0) for plan in plans)),
            "total_s": float(sum(plan.timings.get("total_s", 0.0) for plan in plans)),
        },
        intervals=first.intervals,
        boundary_residual=float(max(plan.boundary_residual for plan in plans)),
        stats={
            "order": [problem.agents[index].name for index in order],
            "safety_distance": first.stats.get("safety_distance", 0.0),
        },
    )


def solve_direct(
    problem: FormationProblem,
    *,
    order: Sequence[int] | None = None,
    intervals: int = 200,
    tolerance: float = direct.DEFAULT_TOLERANCE,
    callback: ProgressCallback | None = None,
    throw: bool = False,
) -> Solution:
    """The prioritized plan by the direct method alone (no indirect refinement)."""
    problem.check()
    started = time.perf_counter()
    plans, order = plan(problem, order=order, intervals=intervals, tolerance=tolerance, callback=callback)
    if len(plans) < problem.size:
        failed = plans[-1]
        return finish(failed, throw)
    solution = combine(problem, plans, order)
    solution.timings["total_s"] = time.perf_counter() - started
    return finish(solution, throw)


solve = solve_direct
