"""Prioritized planning (theory §7): agents one at a time, the last agent first.

Agent ``i`` minimises ``∫ C_i + sum_{j planned} V_ij`` with the already planned motions
``g_j(t)`` held fixed, so its necessary conditions are ``μ̇_i = ad*_{u_i} μ_i + sum_j F_ij``. The
first agent planned is free and satisfies the paper's free-agent equations exactly.

Each agent keeps the cheapest of its certified plans from its default detour and from detours
that pass the planned agents it meets on either side (:func:`search_sides`); the whole plan can
be repeated in several priority orders (:func:`solve_orders`).

The combined motion solves a restricted problem: its full cost ``J`` (theory §4) is never
below the cooperative optimum of the same homotopy class, and it is a robust initial guess for
the cooperative solve, because every later agent is planned around motions that already exist.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from lieswarm import runtime
from lieswarm.guesses import Guess, conflicting_pairs, detour_guess, inside_domain
from lieswarm.model.formation import Formation
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.forces import evaluator_of
from lieswarm.numerics.layout import matrices_of
from lieswarm.numerics.quadrature import energies_by_simpson, simpson, trapezoid
from lieswarm.numerics.windings import signature_of
from lieswarm.solution import Solution, Status
from lieswarm.solvers import direct
from lieswarm.solvers.certificate import combined_certificate, refined_mesh
from lieswarm.solvers.common import (
    DEFAULT_SOLVER,
    ProgressCallback,
    finish,
    merged_times,
    motion_fields,
    obstacle_clearance_report,
    safety_stats,
    separation_report,
)
from lieswarm.solvers.indirect import GivenMotions, refine_and_certify

__all__ = [
    "CERTIFY_WITHIN",
    "COST_TIE",
    "SAME_OPTIMUM",
    "SIDE_AGENTS",
    "AgentPlanner",
    "cheapest",
    "direct_candidates",
    "plan",
    "plan_agent",
    "restricted_problem",
    "search_sides",
    "side_assignments",
    "solve",
    "solve_orders",
]


def restricted_problem(problem: FormationProblem, indices: Sequence[int]) -> FormationProblem:
    """The agents ``indices`` (kept in problem order) with the interactions among them and every
    obstacle, acting on those of its agents that are kept (theory §9: an obstacle couples nobody).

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
    obstacles = [
        replace(obstacle, agents=tuple(name for name in names if obstacle.acts_on(name)))
        if obstacle.agents is not None
        else obstacle
        for obstacle in problem.obstacles
    ]
    return FormationProblem([problem.agents[index] for index in indices], problem.horizon, formation, obstacles)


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


#: The side search gives a side to at most this many of the planned agents whose geodesics meet
#: the agent's (:func:`lieswarm.guesses.conflicting_pairs`), the first planned first, and tries
#: every combination: 2**3 = 8 sided guesses besides the unconstrained one. Each guess costs a
#: direct solve and each distinct optimum a certified refinement, so every side doubles the
#: price; on a circle swap, where every pair meets at the centre, the last of 10 agents would
#: have 2**9 = 512. The other conflicting agents are still cleared, on the side the detour
#: finds cheapest.
SIDE_AGENTS = 3

#: A direct optimum of an agent on K is certified only when its cost is within this (relative)
#: of the agent's cheapest direct optimum, or when no plan that is has been certified: a direct
#: cost on K differs from its certified cost by at most 0.08 % on the examples from K = 20 on
#: (measured), so a plan 2 % dearer on K is not the cheapest certified one, and certifying it
#: (the 2K solve and the boundary-value problem) is most of a plan's price.
CERTIFY_WITHIN = 0.02

#: Two direct optima of one agent whose costs agree to this (relative) are one optimum reached
#: from two guesses (on the three-unicycle swap such a pair agrees to 1e-14 on K; their
#: windings need not, when a pair starts and ends head-on), or mirror images, which leave
#: nothing to choose between them; distinct optima differ by percents.
SAME_OPTIMUM = 1e-7


def side_assignments(problem: FormationProblem, index: int, planned: Sequence[int]) -> list[dict[int, int]]:
    """The side assignments the side search tries for agent ``index``: ``{planned agent: ±1}``
    over the first :data:`SIDE_AGENTS` agents of ``planned`` (in planning order) whose geodesics
    meet ``index``'s, every combination, in binary order (+1 before -1, the first agent's side
    changing slowest). The side is that of :func:`lieswarm.guesses.detour_guess`'s
    ``pair_sides``: the sign of ``Δv × Δ`` at the pair's closest approach. Empty when no planned
    agent meets it."""
    times = np.linspace(0.0, problem.horizon, 201)
    pairs = set(conflicting_pairs(problem, times))
    meeting = [member for member in planned if tuple(sorted((index, member))) in pairs][:SIDE_AGENTS]
    if not meeting:
        return []
    return [dict(zip(meeting, signs, strict=True)) for signs in itertools.product((1, -1), repeat=len(meeting))]


class AgentPlanner:
    """Agent ``index`` planned against the ``refined`` plans (continuous solutions, by agent
    index) of the agents planned before it.

    Its direct solves at ``K`` and ``2K`` see the planned agents sampled at the grid's knots,
    and its boundary-value problem sees them at any time. ``settings``: ``solver``,
    ``tolerance``, ``callback`` and ``max_iterations`` of the direct solves; ``started``: the
    ``time.perf_counter()`` of the whole solve.
    """

    def __init__(self, problem: FormationProblem, index: int, refined: dict[int, Solution], settings: dict, started):
        members = sorted([*refined, index])
        self.problem, self.index, self.members = problem, index, members
        self.sub = restricted_problem(problem, members)
        self.position = members.index(index)
        self.others = [member for member in members if member != index]
        self.knots, self.given = _planned_motions(problem, refined, self.others, self.position)
        self.name = problem.agents[index].name
        self.settings, self.started = settings, started

    def on_grid(self, count: int, warm: Solution | None = None, guess: Guess | None = None) -> Solution:
        """The direct solve on ``count`` intervals, from ``warm`` or ``guess`` (the agent's path,
        or the restricted problem's paths of every agent; default: the direct solver's default
        guess, a detour around the planned agents)."""
        fixed = self.knots(count)
        if guess is not None and len(guess.configurations) > 1:
            guess = Guess([guess.configurations[self.position]], guess.description)
        return agent_solve(
            self.sub, self.position, fixed, self.name, intervals=count, warm_start=warm, guess=guess, **self.settings
        )

    def finer(self, previous: Solution) -> Solution:
        """The Richardson pair's solve on twice ``previous``'s grid, warm-started from it."""
        return self.on_grid(2 * previous.intervals, previous)

    def sided_guess(self, sides: dict[int, int], intervals: int) -> Guess:
        """The detour guess that passes each planned agent of ``sides`` (agent index: ±1, as in
        :func:`side_assignments`) on that side, the planned agents fixed, on ``intervals``."""
        times = np.linspace(0.0, self.problem.horizon, intervals + 1)
        positions = [position for position in range(len(self.members)) if position != self.position]
        fixed = dict(zip(positions, self.knots(intervals), strict=True))
        pair_sides = {tuple(sorted((self.position, self.members.index(other)))): side for other, side in sides.items()}
        return detour_guess(self.sub, times, order=[self.position], fixed=fixed, pair_sides=pair_sides)

    def certify(self, coarse: Solution) -> Solution:
        """The converged direct plan ``coarse``, solved again on 2K, refined indirectly and
        certified; a failed solve comes back with a message naming the agent."""
        fine = self.finer(coarse)
        if not fine.converged:
            return self.failed(fine)
        solution = refine_and_certify(self.sub, coarse, fine, self.started, given=self.given, finer=self.finer)
        if solution.interpolant is None:
            solution.message = f"agent {self.name!r}: {solution.message} (the result holds this agent's plan only)"
        return solution

    def failed(self, solution: Solution) -> Solution:
        solution.message = (
            f"planning agent {self.name!r} failed: {solution.message} (the result holds this agent's last iterate only)"
        )
        return solution


def plan_agent(
    problem: FormationProblem,
    index: int,
    refined: dict[int, Solution],
    sides: dict[int, int] | None = None,
    *,
    intervals: int = 200,
    **settings,
) -> Solution:
    """Agent ``index`` planned against the continuous plans ``refined`` (by agent index) of the
    agents planned before it, from the detour guess that passes each agent of ``sides`` (agent
    index: ±1, see :func:`side_assignments`) on that side, or from the default guess (``sides``
    None): the direct solves on ``intervals`` and twice as many, the indirect refinement and the
    certificate. ``settings``: ``solver``, ``tolerance``, ``callback``, ``max_iterations``.

    The solution covers ``index`` and the agents of ``refined``
    (:func:`restricted_problem`), its ``cost`` is the agent's own (the module's first
    paragraph), and it is certified when its certificate passes; a failed solve is returned
    with its status.
    """
    planner = AgentPlanner(problem, index, refined, settings, time.perf_counter())
    guess = None if sides is None else planner.sided_guess(sides, intervals)
    coarse = planner.on_grid(intervals, guess=guess)
    return planner.certify(coarse) if coarse.converged else planner.failed(coarse)


def direct_candidates(planner: AgentPlanner, assignments: list[dict[int, int]], intervals: int) -> list[tuple]:
    """The direct solves on ``intervals`` of ``planner``'s agent from the default guess and the
    sided guesses of ``assignments``: one ``(report, solution or None)`` each, ``report``
    holding its ``sides`` (planned agent's name: ±1; empty for the default guess) and, where the
    guess was not solved or its optimum is not new, ``skipped`` and why.

    A sided guess outside the barriers' domain, or in the class of a guess tried already, is
    skipped; so is a direct optimum at the cost (to :data:`SAME_OPTIMUM` relative) of one found
    already, and every sided guess once the run's time limit is spent
    (:func:`lieswarm.runtime.expired`).
    """
    sub, names = planner.sub, planner.problem.names
    tried_classes: set = set()
    optima: list[float] = []
    candidates = []
    if assignments:
        default = planner.sided_guess({}, intervals)
        if inside_domain(sub, default.configurations):
            tried_classes.add(signature_of(sub, default.configurations))
    for sides in [None, *assignments]:
        report: dict[str, Any] = {"sides": {names[other]: side for other, side in (sides or {}).items()}}
        candidates.append((report, None))
        guess = None
        if sides is not None and runtime.expired():
            report["skipped"] = "time limit"
            runtime.record_cut(f"the side search of agent {planner.name!r}")
            continue
        if sides is not None:
            guess = planner.sided_guess(sides, intervals)
            key = signature_of(sub, guess.configurations)
            if not inside_domain(sub, guess.configurations) or key in tried_classes:
                report["skipped"] = "outside the domain" if key not in tried_classes else "class tried already"
                continue
            tried_classes.add(key)
        coarse = planner.on_grid(intervals, guess=guess)
        report["direct_cost"] = coarse.cost
        if coarse.converged:
            if any(abs(coarse.cost - cost) <= SAME_OPTIMUM * abs(cost) for cost in optima):
                report["skipped"] = "optimum found already"
                continue
            optima.append(coarse.cost)
        candidates[-1] = (report, coarse)
    return candidates


def search_sides(planner: AgentPlanner, assignments: list[dict[int, int]], intervals: int) -> tuple[Solution, list]:
    """The cheapest certified plan of ``planner``'s agent from the default guess and the sided
    guesses of ``assignments`` (:func:`direct_candidates`), and the report of each: its
    ``sides``, ``direct_cost`` on ``intervals``, and its plan's ``cost``, ``status`` and
    ``certified``, or ``skipped`` and why; ``chosen`` on the one returned.

    The direct optima are certified cheapest first, those within :data:`CERTIFY_WITHIN` of the
    cheapest, then the others in turn until one is certified. With no certified plan, the first
    plan in the list with a continuous solution is returned, else the default guess's failure.
    """
    candidates = direct_candidates(planner, assignments, intervals)
    solved = [(report, coarse) for report, coarse in candidates if coarse is not None]
    converged = sorted(
        ((report, coarse) for report, coarse in solved if coarse.converged), key=lambda entry: entry[1].cost
    )
    plans = {}
    for report, coarse in converged:
        within = coarse.cost <= converged[0][1].cost * (1 + CERTIFY_WITHIN)
        if not within and any(plan.certified for plan in plans.values()):
            report["skipped"] = f"direct cost more than {CERTIFY_WITHIN:.0%} above the cheapest"
            continue
        plans[id(report)] = planner.certify(coarse)
    for report, coarse in solved:
        if not coarse.converged:
            plans[id(report)] = planner.failed(coarse)
    ranked = [(report, plans[id(report)]) for report, _ in solved if id(report) in plans]
    for report, plan in ranked:
        report.update(cost=plan.cost, status=plan.status.value, certified=plan.certified)
    certified = [(report, plan) for report, plan in ranked if plan.certified]
    if certified:
        report, plan = cheapest(certified, lambda entry: entry[1].cost)
    else:
        report, plan = next(((r, p) for r, p in ranked if p.interpolant is not None), ranked[0])
    report["chosen"] = True
    return plan, [report for report, _ in candidates]


def solve(
    problem: FormationProblem,
    *,
    order: Sequence[int] | None = None,
    sides: bool = True,
    intervals: int = 200,
    callback: ProgressCallback | None = None,
    throw: bool = False,
    **settings,
) -> Solution:
    """The prioritized mode (theory §7), each agent solved directly, refined indirectly, certified.

    Agent ``i`` is planned against the continuous (indirect) motions of the agents planned
    before it (:class:`AgentPlanner`). With ``sides``, its plan tries passing each planned agent
    whose geodesic meets its own on either side (:func:`side_assignments`, at most
    :data:`SIDE_AGENTS` of them) besides the default detour, and keeps the cheapest certified
    plan (:func:`search_sides`); ``stats["side_search"]`` says per agent what was tried and
    ``stats["sides"]`` which sides won (empty: the default guess). The result is the combined
    motion with the full cost ``J`` of theory §4 (by Simpson's rule on a dense sample of the
    continuous solutions), one certificate per agent in ``stages``, and a combined certificate
    holding the worst figure of each kind; ``certified`` needs every agent's. ``settings``:
    ``solver``, ``tolerance`` and ``max_iterations`` (each direct solve's NLP iterations).
    """
    problem.check()
    started = time.perf_counter()
    order = planning_order(problem, order)
    refined: dict[int, Solution] = {}
    stages: dict[str, Solution] = {}
    searches: dict[str, list] = {}
    settings = {"solver": DEFAULT_SOLVER, "tolerance": direct.DEFAULT_TOLERANCE, "max_iterations": 1000, **settings}
    settings["callback"] = callback
    for index in order:
        planner = AgentPlanner(problem, index, refined, settings, started)
        assignments = side_assignments(problem, index, list(refined)) if sides else []
        agent_solution, searches[planner.name] = search_sides(planner, assignments, intervals)
        if agent_solution.interpolant is None:
            return finish(agent_solution, throw)
        stages[f"agent:{planner.name}"] = agent_solution
        refined[index] = agent_solution
    solution = _combine_continuous(problem, refined, order, intervals, stages)
    if sides:
        solution.stats["side_search"] = searches
        solution.stats["sides"] = {
            name: next(report["sides"] for report in reports if report.get("chosen"))
            for name, reports in searches.items()
        }
    solution.timings = {"total_s": time.perf_counter() - started}
    return finish(solution, throw)


#: Costs this close (relative) are ties, won by the first: one motion's cost summed in another
#: order (a symmetric team planned in a rotated order) differs in its last digits only.
COST_TIE = 1e-12


def cheapest(items: Sequence, cost) -> Any:
    """The first of ``items`` whose ``cost(item)`` is the smallest, up to :data:`COST_TIE`."""
    lowest = min(cost(item) for item in items)
    return next(item for item in items if cost(item) <= lowest + COST_TIE * abs(lowest))


def solve_orders(
    problem: FormationProblem, orders: Sequence[Sequence[int]], *, throw: bool = False, **options
) -> Solution:
    """:func:`solve` in each of ``orders`` in turn (``options`` as there); the cheapest
    certified result is returned (the first of equal costs; with none certified, the
    cheapest converged one, else the first order's), with ``stats["orders"]``: per order tried,
    its agents' names, ``cost``, ``status`` and ``certified``. Orders after the first are not
    started once the run's time limit is spent (:func:`lieswarm.runtime.expired`)."""
    results = []
    for order in orders:
        if results and runtime.expired():
            runtime.record_cut(f"the priority orders after the first {len(results)}")
            break
        results.append(solve(problem, order=order, throw=False, **options))
    certified = [result for result in results if result.certified]
    converged = [result for result in results if result.converged]
    best = cheapest(certified or converged or results[:1], lambda result: result.cost)
    best.stats["orders"] = [
        {
            "order": [problem.agents[index].name for index in planning_order(problem, order)],
            "cost": result.cost,
            "status": result.status.value,
            "certified": result.certified,
        }
        for order, result in zip(orders, results, strict=False)
    ]
    return finish(best, throw)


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
            "obstacle_min_clearance": obstacle_clearance_report(problem, dense, dense_configurations),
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
