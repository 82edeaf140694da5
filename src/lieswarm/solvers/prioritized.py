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

from lieswarm.model.formation import Formation
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.forces import evaluator_of
from lieswarm.numerics.layout import matrices_of
from lieswarm.numerics.quadrature import energies_by_simpson, simpson, trapezoid
from lieswarm.solution import Solution, Status
from lieswarm.solvers import direct
from lieswarm.solvers.certificate import combined_certificate, refined_mesh
from lieswarm.solvers.common import (
    DEFAULT_SOLVER,
    ProgressCallback,
    finish,
    merged_times,
    motion_fields,
    safety_stats,
    separation_report,
)
from lieswarm.solvers.indirect import GivenMotions, refine_and_certify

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


def planning_order(problem: FormationProblem, order, field: str = "order") -> list[int]:
    """The planning order as agent indices, from indices or names (default: the last agent
    first); ``ValueError`` naming ``field`` when it is not a permutation of the agents."""
    if order is None:
        return default_order(problem)
    indices = []
    for entry in order:
        if isinstance(entry, str):
            if entry not in problem.names:
                raise ValueError(f"{field}: names unknown agent {entry!r}; agents are {problem.names}")
            indices.append(problem.index(entry))
        elif isinstance(entry, (int, np.integer)) and not isinstance(entry, bool):
            indices.append(int(entry))
        else:
            raise ValueError(f"{field}: expected agent indices or names, got {list(order)}")
    if sorted(indices) != list(range(problem.size)):
        raise ValueError(
            f"{field}: expected every agent exactly once (indices 0..{problem.size - 1} or names), got {list(order)}"
        )
    return indices


def agent_solve(sub: FormationProblem, position: int, fixed: list, name: str, **settings) -> Solution:
    """Agent ``position`` of ``sub`` solved directly against the ``fixed`` configurations
    ``(M, N, N)`` of the others (each in ``sub``'s order); ``settings`` as for
    :func:`lieswarm.solvers.direct.solve_subset`."""
    return direct.solve_subset(
        sub, free=[position], fixed_configurations=fixed, stage=f"prioritized:{name}", **settings
    )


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
    order = planning_order(problem, order)
    planned: list[int] = []
    plans: list[Solution] = []
    for index in order:
        members = sorted([*planned, index])
        sub = restricted_problem(problem, members)
        position = members.index(index)
        fixed = [plans[planned.index(member)].configurations[0] for member in members if member != index]
        solution = agent_solve(
            sub,
            position,
            fixed,
            problem.agents[index].name,
            intervals=intervals,
            tolerance=tolerance,
            max_iterations=max_iterations,
            callback=callback,
        )
        plans.append(solution)
        planned.append(index)
        if not solution.converged:
            break
    return plans, order


def combine(
    problem: FormationProblem, plans: Sequence[Solution], order: Sequence[int], method: str = "prioritized"
) -> Solution:
    """The combined motion of per-agent plans, with the full cost ``J`` of theory §4."""
    by_agent = {index: plan for index, plan in zip(order, plans, strict=False)}
    first = plans[0]
    times = first.times
    h = times[1] - times[0]
    configurations = [by_agent[index].configurations[0] for index in range(problem.size)]
    controls = [by_agent[index].controls[0] for index in range(problem.size)]
    costates = [by_agent[index].costates[0] for index in range(problem.size)]
    energies = {
        problem.agents[index].name: by_agent[index].energies[problem.agents[index].name]
        for index in range(problem.size)
    }
    potentials = np.array(
        [float(problem.potential_energy([path[k] for path in configurations])) for k in range(len(times))]
    )
    potential = trapezoid(potentials, h)
    statuses = [plan.status for plan in plans]
    status = (
        Status.CONVERGED
        if all(item is Status.CONVERGED for item in statuses)
        else next(item for item in statuses if item is not Status.CONVERGED)
    )
    return Solution(
        method=method,
        **motion_fields(
            problem, times, configurations, (first.control_times, controls), (first.costate_times, costates)
        ),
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
            **safety_stats(problem, problem.barrier_interactions),
        },
    )


def _coordinates_at(problem: FormationProblem, index: int, solution: Solution, times: np.ndarray) -> np.ndarray:
    """Linear coordinates ``(P, m)`` of a planned agent at ``times``, from its continuous solution."""
    size = problem.agents[index].group.coordinate_basis.shape[0]
    return np.asarray(solution.interpolant(np.asarray(times, dtype=float)))[:size]


def _matrices(problem: FormationProblem, index: int, coordinates: np.ndarray) -> np.ndarray:
    return matrices_of(problem.agents[index].group, coordinates.T)


def _planned_motions(problem: FormationProblem, refined: dict[int, Solution], others: Sequence[int], position: int):
    """The continuous motions of the agents ``others`` planned already, for the agent at
    ``position`` of their restricted problem: ``knots(count)`` samples them on a grid of
    ``count`` intervals (for its direct solves), and the :class:`GivenMotions` at any time (for
    its boundary-value problem)."""

    def knots(count):
        times = np.linspace(0.0, problem.horizon, count + 1)
        return [
            _matrices(problem, member, _coordinates_at(problem, member, refined[member], times)) for member in others
        ]

    def at(times):
        return np.vstack([_coordinates_at(problem, member, refined[member], times) for member in others])

    def rate(times):
        rates = []
        for member in others:
            size = problem.agents[member].group.coordinate_basis.shape[0]
            rates.append(np.asarray(refined[member].interpolant.derivative()(np.asarray(times, dtype=float)))[:size])
        return np.vstack(rates)

    given = GivenMotions([position], at if others else None, rate if others else None)
    return knots, given


def solve(
    problem: FormationProblem,
    *,
    order: Sequence[int] | None = None,
    intervals: int = 200,
    solver: str = DEFAULT_SOLVER,
    tolerance: float = direct.DEFAULT_TOLERANCE,
    callback: ProgressCallback | None = None,
    throw: bool = False,
    max_iterations: int = 1000,
) -> Solution:
    """The prioritized mode (theory §7), each agent solved directly, refined indirectly, certified.

    Agent ``i`` is planned against the continuous (indirect) motions of the agents planned
    before it: its direct solves at ``K`` and ``2K`` see them sampled at their knots, and its
    boundary-value problem sees them at any time. The result is the combined motion with the
    full cost ``J`` of theory §4 (by Simpson's rule on a dense sample of the continuous
    solutions), one certificate per agent in ``stages``, and a combined certificate holding
    the worst figure of each kind; ``certified`` needs every agent's. ``max_iterations`` bounds
    each direct solve's NLP iterations.
    """
    problem.check()
    started = time.perf_counter()
    order = planning_order(problem, order)
    planned: list[int] = []
    refined: dict[int, Solution] = {}
    stages: dict[str, Solution] = {}
    settings = {"solver": solver, "tolerance": tolerance, "callback": callback, "max_iterations": max_iterations}
    for index in order:
        members = sorted([*planned, index])
        sub = restricted_problem(problem, members)
        position = members.index(index)
        others = [member for member in members if member != index]
        knots, given = _planned_motions(problem, refined, others, position)
        name = problem.agents[index].name

        def on_grid(count, warm=None, sub=sub, position=position, knots=knots, name=name):
            # The planned agents sampled at the grid's knots.
            return agent_solve(sub, position, knots(count), name, intervals=count, warm_start=warm, **settings)

        def finer(previous, on_grid=on_grid):
            # The Richardson pair on twice the grid.
            return on_grid(2 * previous.intervals, previous)

        coarse = on_grid(intervals)
        if coarse.converged:
            fine = finer(coarse)
        if not coarse.converged or not fine.converged:
            failed = coarse if not coarse.converged else fine
            failed.message = (
                f"planning agent {name!r} failed: {failed.message} (the result holds this agent's last iterate only)"
            )
            return finish(failed, throw)
        agent_solution = refine_and_certify(sub, coarse, fine, started, given=given, finer=finer)
        stages[f"agent:{name}"] = agent_solution
        if agent_solution.interpolant is None:
            agent_solution.message = (
                f"agent {name!r}: {agent_solution.message} (the result holds this agent's plan only)"
            )
            return finish(agent_solution, throw)
        refined[index] = agent_solution
        planned.append(index)
    solution = _combine_continuous(problem, refined, order, intervals, stages)
    solution.timings = {"total_s": time.perf_counter() - started}
    return finish(solution, throw)


def _combine_continuous(problem, refined, order, intervals, stages) -> Solution:
    times = np.linspace(0.0, problem.horizon, 2 * intervals + 1)
    # Every agent's collocation mesh refined as its certificate samples it, so that the
    # combined minimum separation is never above the certificates' (and a uniform grid).
    dense = merged_times(
        [np.linspace(0.0, problem.horizon, 16 * intervals + 1)]
        + [refined_mesh(stage.times, 4) for stage in stages.values()],
        problem.horizon,
    )
    configurations, controls, costates = [], [], []
    dense_configurations, dense_controls = [], []
    for index, agent in enumerate(problem.agents):
        solution = refined[index]
        y = np.asarray(solution.interpolant(times))
        size = agent.group.coordinate_basis.shape[0]
        configurations.append(_matrices(problem, index, y[:size]))
        mu = y[size : size + agent.group.dimension].T
        costates.append(mu)
        controls.append(np.linalg.solve(agent.metric_matrix, mu[:, list(agent.actuated)].T).T)
        y_dense = np.asarray(solution.interpolant(dense))
        dense_configurations.append(_matrices(problem, index, y_dense[:size]))
        dense_controls.append(
            np.linalg.solve(agent.metric_matrix, y_dense[size : size + agent.group.dimension][list(agent.actuated)]).T
        )
    energies = energies_by_simpson(problem.agents, dense_controls, dense)
    potential = simpson(evaluator_of(problem).potential(dense_configurations), dense)
    worst = combined_certificate(stages)
    status = Status.CONVERGED if worst.certified else Status.NOT_CERTIFIED
    return Solution(
        method="prioritized",
        **motion_fields(problem, times, configurations, (times, controls), (times, costates)),
        cost=float(sum(energies.values()) + potential),
        energies=energies,
        potential=potential,
        min_separation=separation_report(problem, dense, dense_configurations),
        status=status,
        message=status.message if status is not Status.CONVERGED else "converged",
        iterations=int(sum(stage.iterations for stage in stages.values())),
        timings={},
        intervals=2 * intervals,
        boundary_residual=float(max(stage.boundary_residual for stage in stages.values())),
        certificate=worst,
        stats={
            "order": [problem.agents[index].name for index in order],
            "nlp_solver": next(iter(stages.values())).stats.get("nlp_solver") if stages else None,
            "agent_costs": {name: stage.cost for name, stage in stages.items()},
            **safety_stats(problem, problem.barrier_interactions),
        },
        stages=stages,
    )


def solve_direct(
    problem: FormationProblem,
    *,
    order: Sequence[int] | None = None,
    intervals: int = 200,
    tolerance: float = direct.DEFAULT_TOLERANCE,
    callback: ProgressCallback | None = None,
    throw: bool = False,
    max_iterations: int = 1000,
) -> Solution:
    """The prioritized plan by the direct method alone (no indirect refinement)."""
    problem.check()
    started = time.perf_counter()
    plans, order = plan(
        problem, order=order, intervals=intervals, tolerance=tolerance, callback=callback, max_iterations=max_iterations
    )
    if len(plans) < problem.size:
        failed = plans[-1]
        return finish(failed, throw)
    solution = combine(problem, plans, order)
    solution.timings["total_s"] = time.perf_counter() - started
    return finish(solution, throw)
