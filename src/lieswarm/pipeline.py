"""One entry point for every method: :func:`solve`, what the command line and the Python API call.

``solve`` takes a :class:`~lieswarm.io.scenario.Scenario` (its ``[solver]`` table gives the
options) or a bare :class:`~lieswarm.model.problem.FormationProblem` (the defaults), and keyword
overrides of either; :func:`solve_options` is the one place where the two are merged and checked.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import signal
import time
from typing import Any

import numpy as np

from lieswarm import explore as exploration_module
from lieswarm import runtime
from lieswarm.io.scenario import Scenario, SolverSettings
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.blas import pinned_blas_threads
from lieswarm.numerics.resampling import interpolate_configurations, interpolate_rows
from lieswarm.solution import Solution, Status
from lieswarm.solvers import direct, indirect, prioritized
from lieswarm.solvers.certificate import combined_certificate
from lieswarm.solvers.common import (
    MAX_ITERATIONS,
    METHODS,
    ProgressCallback,
    check_grid_and_solver,
    finish,
    merged_times,
    motion_fields,
    safety_stats,
)
from lieswarm.solvers.prioritized import planning_order, restricted_problem

__all__ = ["METHODS", "OPTIONS", "check_options", "merge_independent", "solve", "solve_options"]

#: The options :func:`solve` takes as keywords besides ``callback`` and ``throw``: the fields of
#: a scenario's ``[solver]`` table.
OPTIONS = tuple(item.name for item in dataclasses.fields(SolverSettings))

#: The share of a run's time limit the exploration's coarse search may take. The rest refines
#: the chosen class on K and runs the indirect stage (2K, the BVP), which together take about as
#: long as the search on the examples.
EXPLORE_SHARE = 0.5


def solve_options(
    scenario_or_problem: Scenario | FormationProblem, **overrides: Any
) -> tuple[FormationProblem, SolverSettings]:
    """The problem and the checked options :func:`solve` uses.

    Parameters
    ----------
    scenario_or_problem
        A loaded scenario, whose ``[solver]`` table gives the options, or a problem (the
        defaults of :class:`~lieswarm.io.scenario.SolverSettings`).
    **overrides
        Any of :data:`OPTIONS`; a value of None leaves the scenario's (or the default) in place.

    Raises
    ------
    ValueError
        One line naming the field, for an unknown option or an invalid value.
    """
    if isinstance(scenario_or_problem, Scenario):
        problem, settings = scenario_or_problem.problem, scenario_or_problem.solver
    elif isinstance(scenario_or_problem, FormationProblem):
        problem, settings = scenario_or_problem, SolverSettings()
    else:
        raise ValueError(
            "problem: expected a FormationProblem or a Scenario (from a scenario file: lieswarm.load_scenario(path)), "
            f"got {type(scenario_or_problem).__name__}"
        )
    unknown = [name for name in overrides if name not in OPTIONS]
    if unknown:
        raise ValueError(f"{unknown[0]}: unknown option; expected one of {', '.join(OPTIONS)}, callback, throw")
    given = {name: value for name, value in overrides.items() if value is not None}
    if isinstance(given.get("priority"), list):
        given["priority"] = tuple(given["priority"])
    settings = dataclasses.replace(settings, **given)
    check_options(problem, settings)
    return problem, settings


def solve(
    scenario_or_problem: Scenario | FormationProblem,
    *,
    callback: ProgressCallback | None = None,
    throw: bool = False,
    warm_start: Solution | None = None,
    **overrides: Any,
) -> Solution:
    """Solve a scenario or a problem with ``method`` (``"direct"``, ``"indirect"`` or ``"prioritized"``).

    ``indirect`` runs the direct method, refines it with the boundary-value solver and
    certifies the result; ``prioritized`` plans agents one at a time (theory §7), each
    refined and certified.

    Parameters
    ----------
    scenario_or_problem
        A :class:`~lieswarm.io.scenario.Scenario`, whose ``[solver]`` table gives the options,
        or a :class:`~lieswarm.model.problem.FormationProblem` (default options).
    callback
        Called with an ``IterationInfo`` at every solver iteration.
    throw
        Raise :class:`~lieswarm.solution.SolveError` when the solve does not succeed.
    warm_start
        A solution of a problem with the same agents (a neighbouring point of a sweep): the
        direct solve on K starts from it and no exploration runs, so that the result follows
        its class (continuation); ``stats["warm_started"]`` says so. Ignored by
        ``prioritized`` and by teams solved as independent groups.
    **overrides
        ``method`` (default ``"indirect"``), ``intervals`` (200), ``solver`` (``"ipopt"``),
        ``tolerance`` (1e-10), ``priority`` (agent names in planning order; default: the last
        agent first), ``explore`` (the number of initial guesses; default: the small built-in
        exploration; for ``prioritized``, the number of planning orders tried, each with the
        side search, and 0 for one detour guess per agent), ``max_iterations`` (the NLP iterations of each direct solve, default
        1000; an exploration's coarse solves keep their own smaller cap, see
        :func:`lieswarm.explore.explore`) and ``time_limit`` (seconds for the whole solve;
        default none). They override the scenario's values.

    Returns
    -------
    Solution
        ``timings["wall_s"]`` covers building and solving. Every OpenBLAS (numpy's, scipy's,
        CasADi's) runs on one thread during the solve, so that the answer does not depend on
        the machine's core count (:func:`lieswarm.numerics.blas.pinned_blas_threads`). A run that reached its time limit
        returns the best result found so far with status ``time_limit``; its message says what
        the limit cut short (``stats["time_limit"]`` too) and what the result is.

    Raises
    ------
    ValueError
        One line naming the field, for an unknown option or an invalid value.
    KeyboardInterrupt
        On Ctrl-C (SIGINT), at the solver's next iteration: an interrupt never ends as a status.
    """
    problem, settings = solve_options(scenario_or_problem, **overrides)
    with runtime.handling_signals(signal.SIGINT), runtime.limit(settings.time_limit) as budget, pinned_blas_threads():
        solution = _solve_problem(problem, settings, callback, warm_start)
    if budget.cut:
        mark_time_limit(solution, settings.time_limit, budget.cut)
    return finish(solution, throw)


def mark_time_limit(solution: Solution, seconds: float, cut: list[str]) -> None:
    """Give ``solution`` the status ``time_limit`` and a message that says what the limit of
    ``seconds`` cut short (``cut``) and what the result is."""
    if solution.status is Status.TIME_LIMIT:
        what = solution.message
    elif solution.certified:
        what = "the result is certified as a local optimum, but cheaper classes may have been missed"
    elif solution.converged and solution.method == "direct":
        what = "the result is a converged direct solution"
    elif solution.converged or solution.status is Status.NOT_CERTIFIED:
        what = "the result is converged but not certified"
    else:
        what = f"the result did not converge ({solution.status.value}: {solution.message})"
    solution.stats["time_limit"] = {"seconds": seconds, "cut_short": list(cut), "status": solution.status.value}
    solution.status = Status.TIME_LIMIT
    solution.message = (
        f"the time limit of {seconds:g} s was reached: it cut short {'; '.join(cut)}; {what}. "
        "Raise the limit (--time-limit), or ask for less work (fewer --intervals, a smaller --explore)"
    )


def _solve_problem(
    problem: FormationProblem,
    settings: SolverSettings,
    callback: ProgressCallback | None,
    warm_start: Solution | None = None,
) -> Solution:
    """:func:`solve` of a problem with checked ``settings`` (a failed solve is returned, not raised)."""
    problem.check()
    method, intervals, explore = settings.method, settings.intervals, settings.explore
    groups = problem.independent_groups()
    if method != "prioritized" and sum(len(group) > 1 for group in groups) > 1:
        # Groups that do not interact are independent problems: J is the sum of theirs, and
        # each explores its own classes (a joint NLP only couples their conditioning).
        return _solve_apart(problem, groups, settings, callback)
    started = time.perf_counter()
    options: dict[str, Any] = {"intervals": intervals, "solver": settings.solver, "callback": callback, "throw": False}
    if settings.tolerance is not None:
        options["tolerance"] = settings.tolerance
    if settings.max_iterations is not None:
        options["max_iterations"] = int(settings.max_iterations)
    if warm_start is not None and method != "prioritized":
        solution = (direct if method == "direct" else indirect).solve(problem, warm_start=warm_start, **options)
        solution.timings["wall_s"] = time.perf_counter() - started
        solution.stats["warm_started"] = True
        return solution
    exploration = None
    count = explore
    refine_within = None
    if count is None:
        count = exploration_module.default_exploration(problem) if method != "prioritized" else 0
        refine_within = exploration_module.DEFAULT_REFINE_WITHIN
    warm = single = None
    if count and count > 1 and method != "prioritized":
        priced: dict[str, Any] = {}
        if settings.explore is None:
            # The built-in exploration is priced in single solves: the single solve comes first,
            # its work measured (runtime.work: counted, the same on every run), and it is one of
            # the exploration's optima.
            before = runtime.work()
            single = direct.solve(problem, **options)
            unit = runtime.work() - before
            priced = {"known": single, "budget": (exploration_module.search.DEFAULT_PRICE - 1) * unit, "reserve": unit}
        exploration = _explore(problem, settings, callback, count, refine_within, priced)
        if exploration.best is not None:
            warm = exploration.best.solution
        elif exploration.optima and runtime.expired():
            # Out of time before a class was refined on K: the cheapest coarse optimum is the best found.
            warm = exploration.optima[0].solution
    if warm is not None and runtime.expired():
        solution = dataclasses.replace(
            warm,
            stages={},
            status=Status.TIME_LIMIT,
            message=f"no stage after the exploration ran: its best optimum (K = {warm.intervals}) is returned, "
            "converged on its grid, not certified",
        )
    elif method == "direct":
        solution = warm if warm is not None else single if single is not None else direct.solve(problem, **options)
    elif method == "indirect":
        if warm is not None and warm.method == "direct" and warm.converged and warm.intervals == intervals:
            # The exploration's best is the direct solve of this problem on this grid: reuse it.
            solution = indirect.solve(problem, direct_stage=warm, **options)
        else:
            solution = indirect.solve(problem, warm_start=warm, **options)
    else:
        solution = _solve_prioritized(problem, settings, options)
    solution.timings["wall_s"] = time.perf_counter() - started
    solution.exploration = exploration
    return solution


def _solve_prioritized(problem: FormationProblem, settings: SolverSettings, options: dict) -> Solution:
    """The prioritized method: ``explore`` 0 plans each agent from its default detour guess;
    unset or 1 adds the side search (:func:`lieswarm.solvers.prioritized.search_sides`), in the
    ``priority`` order; N ≥ 2 runs it in up to N orders (:func:`prioritized_orders`) and keeps
    the cheapest certified result (:func:`lieswarm.solvers.prioritized.solve_orders`)."""
    order = planning_order(problem, settings.priority, field="priority")
    if settings.explore is not None and settings.explore >= 2:
        return prioritized.solve_orders(problem, prioritized_orders(order, settings.explore), **options)
    return prioritized.solve(problem, order=order, sides=settings.explore != 0, **options)


def prioritized_orders(first: list[int], count: int) -> list[list[int]]:
    """Up to ``count`` distinct planning orders of ``len(first)`` agents: ``first``, then the
    orders the exploration's detour guesses plan in (:func:`lieswarm.explore.planning_orders`:
    the last agent first, the first agent first, the latter's rotations), then the other
    permutations in lexicographic order."""
    orders: list[list[int]] = []
    candidates = itertools.chain(
        [first],
        exploration_module.planning_orders(len(first)),
        map(list, itertools.permutations(range(len(first)))),
    )
    for order in candidates:
        if len(orders) >= count:
            break
        if order not in orders:
            orders.append(order)
    return orders


def _explore(problem: FormationProblem, settings: SolverSettings, callback, count: int, refine_within, priced: dict):
    """The exploration of :func:`solve`, its coarse search given :data:`EXPLORE_SHARE` of the time left.

    The built-in exploration (``settings.explore`` None) starts from the plain solve's guess and
    stops at the distinct side assignments and roundabouts, within its price (``priced``: the
    single solve, the budget and the reserve of :func:`lieswarm.explore.explore`); an explicit
    count is filled up with further guesses.
    """
    left = runtime.remaining()
    return exploration_module.explore(
        problem,
        count=count,
        intervals=settings.intervals,
        solver=settings.solver,
        callback=callback,
        refine_within=refine_within,
        builtin=settings.explore is None,
        max_iterations=None if settings.max_iterations is None else int(settings.max_iterations),
        search_time_limit=None if left is None else EXPLORE_SHARE * left,
        **priced,
        **({"tolerance": settings.tolerance} if settings.tolerance is not None else {}),
    )


def _solve_apart(
    problem: FormationProblem,
    groups,
    settings: SolverSettings,
    callback: ProgressCallback | None,
) -> Solution:
    """:func:`solve` of each independent group (``problem.independent_groups()``), merged."""
    started = time.perf_counter()
    parts = [_solve_problem(restricted_problem(problem, group), settings, callback) for group in groups]
    solution = merge_independent(problem, groups, parts, requested_method=settings.method)
    solution.timings["wall_s"] = time.perf_counter() - started
    return solution


def merge_independent(problem: FormationProblem, groups, parts, requested_method: str) -> Solution:
    """One solution of ``problem`` from the solutions ``parts`` of its independent ``groups``.

    Costs, energies and potentials add up; each pair's minimum separation is its group's. The
    motion is given on the union of the parts' time grids (the same grid when the parts share
    one), the other parts' configurations interpolated along group geodesics and their controls
    and costates linearly. The status is the first failing part's (its message names the
    group); the certificate holds the worst figure of each kind (``certified`` needs every
    part's). ``stats["groups"]`` summarises the parts, ``stages`` holds them.
    """

    shared = all(np.array_equal(part.times, parts[0].times) for part in parts)
    if shared:
        times, control_times, costate_times = parts[0].times, parts[0].control_times, parts[0].costate_times
    else:
        times = merged_times([part.times for part in parts], problem.horizon)
        control_times = costate_times = times
    configurations: list = [None] * problem.size
    controls: list = [None] * problem.size
    costates: list = [None] * problem.size
    for group, part in zip(groups, parts, strict=True):
        for position, index in enumerate(group):
            group_of = problem.agents[index].group
            if shared:
                configurations[index] = part.configurations[position]
                controls[index] = part.controls[position]
                costates[index] = part.costates[position]
            else:
                configurations[index] = interpolate_configurations(
                    group_of, part.times, part.configurations[position], times
                )
                controls[index] = interpolate_rows(part.control_times, part.controls[position], times)
                costates[index] = interpolate_rows(part.costate_times, part.costates[position], times)
    labels = ["+".join(problem.agents[i].name for i in group) for group in groups]
    labelled = dict(zip(labels, parts, strict=True))
    failing = next(((label, part) for label, part in labelled.items() if not part.converged), None)
    status = failing[1].status if failing else parts[0].status
    message = f"group {failing[0]}: {failing[1].message}" if failing else parts[0].message
    methods = {part.method for part in parts}
    certificate = combined_certificate(labelled) if requested_method != "direct" else None
    if certificate is not None and any(part.certificate is None for part in parts):
        certificate.failures.append("a group has no certificate (its indirect stage failed)")
    stats = _merged_stats(problem, groups, parts)
    return Solution(
        method=methods.pop() if len(methods) == 1 else "direct",
        **motion_fields(problem, times, configurations, (control_times, controls), (costate_times, costates)),
        cost=float(sum(part.cost for part in parts)),
        energies={name: value for part in parts for name, value in part.energies.items()},
        potential=float(sum(part.potential for part in parts)),
        min_separation={label: entry for part in parts for label, entry in part.min_separation.items()},
        status=status,
        message=message,
        iterations=int(sum(part.iterations for part in parts)),
        timings={"total_s": float(sum(part.timings.get("total_s", 0.0) for part in parts))},
        intervals=len(times) - 1,
        boundary_residual=float(max(part.boundary_residual for part in parts)),
        certificate=certificate,
        stats=stats,
        stages={f"group:{label}": part for label, part in labelled.items()},
    )


def _merged_stats(problem: FormationProblem, groups, parts) -> dict[str, Any]:
    """``stats`` of :func:`merge_independent`: each group's summary, the safety figures of the
    whole team and, when every part has it, the separation along the motion."""
    stats: dict[str, Any] = {
        "groups": [
            {
                "agents": [problem.agents[i].name for i in group],
                "cost": part.cost,
                "status": part.status.value,
                "method": part.method,
            }
            for group, part in zip(groups, parts, strict=True)
        ],
        "nlp_solver": parts[0].stats.get("nlp_solver"),
        **safety_stats(problem, problem.barrier_interactions),
    }
    along = [part.stats.get("min_separation_along_motion") for part in parts]
    if all(entry is not None for entry in along):
        stats["min_separation_along_motion"] = {label: entry for part in along for label, entry in part.items()}
    return stats


def check_options(problem: FormationProblem, settings: SolverSettings) -> None:
    """Raise ``ValueError`` naming the option when one of :func:`solve`'s options (``settings``) is invalid."""
    method, explore, priority = settings.method, settings.explore, settings.priority
    max_iterations, time_limit = settings.max_iterations, settings.time_limit
    if not isinstance(problem, FormationProblem):
        raise ValueError(
            "problem: expected a FormationProblem (from a scenario file: lieswarm.load_scenario(path).problem), "
            f"got {type(problem).__name__}"
        )
    if method not in METHODS:
        raise ValueError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    check_grid_and_solver(settings.intervals, settings.solver, settings.tolerance)
    if max_iterations is not None and (
        isinstance(max_iterations, bool)
        or not isinstance(max_iterations, (int, np.integer))
        or not 1 <= max_iterations <= MAX_ITERATIONS
    ):
        raise ValueError(f"max_iterations: expected an integer from 1 to {MAX_ITERATIONS}, got {max_iterations!r}")
    if time_limit is not None and (
        isinstance(time_limit, bool)
        or not isinstance(time_limit, (int, float, np.integer, np.floating))
        or not math.isfinite(time_limit)
        or time_limit <= 0
    ):
        raise ValueError(f"time_limit: expected a finite number of seconds > 0, got {time_limit!r}")
    if explore is not None and (isinstance(explore, bool) or not isinstance(explore, (int, np.integer)) or explore < 0):
        raise ValueError(f"explore: expected an integer >= 0 (0: no exploration), got {explore!r}")
    if priority is not None:
        planning_order(problem, priority, field="priority")
