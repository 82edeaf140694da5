"""One entry point for every method: what the command line and the Python API both call."""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from lieswarm.model.problem import FormationProblem
from lieswarm.solution import Solution
from lieswarm.solvers.common import METHODS, ProgressCallback, check_grid_and_solver

__all__ = ["METHODS", "check_options", "explorations_of", "merge_independent", "solve", "write_outputs"]


def solve(
    problem: FormationProblem,
    *,
    method: str = "indirect",
    intervals: int = 200,
    solver: str = "ipopt",
    tolerance: float | None = None,
    priority: list[str] | None = None,
    explore: int | None = None,
    callback: ProgressCallback | None = None,
    throw: bool = False,
    max_iterations: int | None = None,
) -> Solution:
    """Solve ``problem`` with ``method`` (``"direct"``, ``"indirect"`` or ``"prioritized"``).

    ``indirect`` runs the direct method, refines it with the boundary-value solver and
    certifies the result; ``prioritized`` plans agents one at a time (theory §7), each
    refined and certified. ``priority`` lists agent names in planning order (default: the
    last agent first). ``max_iterations`` bounds the NLP iterations of each direct solve (default
    1000; an exploration's coarse solves keep their own smaller cap, see
    :func:`lieswarm.explore.explore`). The solution's ``timings["total_s"]`` covers building and
    solving.
    """
    check_options(
        problem,
        method=method,
        explore=explore,
        priority=priority,
        intervals=intervals,
        solver=solver,
        tolerance=tolerance,
        max_iterations=max_iterations,
    )
    problem.check()
    groups = problem.independent_groups()
    if method != "prioritized" and sum(len(group) > 1 for group in groups) > 1:
        # Groups that do not interact are independent problems: J is the sum of theirs, and
        # each explores its own classes (a joint NLP only couples their conditioning).
        return _solve_apart(
            problem,
            groups,
            method=method,
            intervals=intervals,
            solver=solver,
            tolerance=tolerance,
            explore=explore,
            callback=callback,
            throw=throw,
            max_iterations=max_iterations,
        )
    # Import the solver modules before the clock starts: the timings cover building and solving.
    from lieswarm.explore import core as _explore  # noqa: F401
    from lieswarm.solvers import direct as _direct  # noqa: F401

    started = time.perf_counter()
    options: dict[str, Any] = {"intervals": intervals, "solver": solver, "callback": callback, "throw": throw}
    if tolerance is not None:
        options["tolerance"] = tolerance
    if max_iterations is not None:
        options["max_iterations"] = int(max_iterations)
    exploration = None
    count = explore
    refine_within = None
    if count is None:
        from lieswarm.explore import DEFAULT_REFINE_WITHIN, default_exploration

        count = default_exploration(problem) if method != "prioritized" else 0
        refine_within = DEFAULT_REFINE_WITHIN
    warm = None
    if count and count > 1 and method != "prioritized":
        from lieswarm.explore import explore as run_exploration

        # The built-in exploration starts from the plain solve's guess and stops at the distinct
        # side assignments and roundabouts; an explicit count is filled up with further guesses.
        exploration = run_exploration(
            problem,
            count=count,
            intervals=intervals,
            solver=solver,
            callback=callback,
            refine_within=refine_within,
            builtin=explore is None,
            max_iterations=options.get("max_iterations"),
            **({"tolerance": tolerance} if tolerance is not None else {}),
        )
        if exploration.best is not None:
            warm = exploration.best.solution
    if method == "direct":
        from lieswarm.solvers import direct

        if warm is not None:
            solution = warm
            if throw and not solution.converged:
                from lieswarm.solution import SolveError

                raise SolveError(solution)
        else:
            solution = direct.solve(problem, **options)
    elif method == "indirect":
        from lieswarm.solvers import indirect

        if warm is not None and warm.method == "direct" and warm.converged and warm.intervals == intervals:
            # The exploration's best is the direct solve of this problem on this grid: reuse it.
            solution = indirect.solve(problem, direct_stage=warm, **options)
        else:
            solution = indirect.solve(problem, warm_start=warm, **options)
    else:
        from lieswarm.solvers import prioritized

        order = None
        if priority is not None:
            order = list(priority)
        solution = prioritized.solve(problem, order=order, **options)
    solution.timings["wall_s"] = time.perf_counter() - started
    solution.exploration = exploration
    return solution


def _solve_apart(problem: FormationProblem, groups, *, throw: bool, **options) -> Solution:
    """:func:`solve` of each independent group (``problem.independent_groups()``), merged."""
    from lieswarm.solvers.common import finish
    from lieswarm.solvers.prioritized import restricted_problem

    started = time.perf_counter()
    parts = [solve(restricted_problem(problem, group), throw=False, **options) for group in groups]
    solution = merge_independent(problem, groups, parts, requested_method=options["method"])
    solution.timings["wall_s"] = time.perf_counter() - started
    return finish(solution, throw)


def merge_independent(problem: FormationProblem, groups, parts, requested_method: str) -> Solution:
    """One solution of ``problem`` from the solutions ``parts`` of its independent ``groups``.

    Costs, energies and potentials add up; each pair's minimum separation is its group's. The
    motion is given on the union of the parts' time grids (the same grid when the parts share
    one), the other parts' configurations interpolated along group geodesics and their controls
    and costates linearly. The status is the first failing part's (its message names the
    group); the certificate holds the worst figure of each kind (``certified`` needs every
    part's). ``stats["groups"]`` summarises the parts, ``stages`` holds them.
    """
    from lieswarm.numerics.resampling import interpolate_configurations as _interpolate_configurations
    from lieswarm.numerics.resampling import interpolate_rows as _interpolate_rows
    from lieswarm.solvers.certificate import combined_certificate
    from lieswarm.solvers.common import merged_times, poses_of, safety_stats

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
                configurations[index] = _interpolate_configurations(
                    group_of, part.times, part.configurations[position], times
                )
                controls[index] = _interpolate_rows(part.control_times, part.controls[position], times)
                costates[index] = _interpolate_rows(part.costate_times, part.costates[position], times)
    labels = ["+".join(problem.agents[i].name for i in group) for group in groups]
    labelled = dict(zip(labels, parts, strict=True))
    failing = next(((label, part) for label, part in labelled.items() if not part.converged), None)
    status = failing[1].status if failing else parts[0].status
    message = f"group {failing[0]}: {failing[1].message}" if failing else parts[0].message
    methods = {part.method for part in parts}
    certificate = combined_certificate(labelled) if requested_method != "direct" else None
    if certificate is not None and any(part.certificate is None for part in parts):
        certificate.failures.append("a group has no certificate (its indirect stage failed)")
    stats = {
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
    return Solution(
        method=methods.pop() if len(methods) == 1 else "direct",
        agent_names=problem.names,
        group_names=[agent.group.name for agent in problem.agents],
        times=times,
        configurations=configurations,
        poses=poses_of(problem.agents, configurations),
        control_times=control_times,
        controls=controls,
        costate_times=costate_times,
        costates=costates,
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


def check_options(
    problem: FormationProblem,
    *,
    method: str = "indirect",
    explore=None,
    priority=None,
    intervals=200,
    solver="ipopt",
    tolerance=None,
    max_iterations=None,
    **_,
) -> None:
    """Raise ``ValueError`` naming the option when one of :func:`solve`'s options is invalid."""
    if not isinstance(problem, FormationProblem):
        raise ValueError(
            "problem: expected a FormationProblem (from a scenario file: lieswarm.load_scenario(path).problem), "
            f"got {type(problem).__name__}"
        )
    if method not in METHODS:
        raise ValueError(f"method: expected one of {', '.join(METHODS)}, got {method!r}")
    check_grid_and_solver(intervals, solver, tolerance)
    if max_iterations is not None and (
        isinstance(max_iterations, bool) or not isinstance(max_iterations, (int, np.integer)) or max_iterations < 1
    ):
        raise ValueError(f"max_iterations: expected an integer >= 1, got {max_iterations!r}")
    if explore is not None:
        if isinstance(explore, bool) or not isinstance(explore, (int, np.integer)) or explore < 0:
            raise ValueError(f"explore: expected an integer >= 0 (0: no exploration), got {explore!r}")
        if method == "prioritized" and explore > 0:
            raise ValueError(
                "explore: the prioritized method plans the agents one at a time and does not explore; "
                "explore with the direct or indirect method, or set explore to 0"
            )
    if priority is not None:
        from lieswarm.solvers.prioritized import planning_order

        planning_order(problem, priority, field="priority")


def _strict(value):
    from lieswarm.solution import _jsonable

    return _jsonable(value)


def write_outputs(
    solution: Solution,
    directory: str | Path,
    scenario_name: str,
    extra: dict | None = None,
    problem: FormationProblem | None = None,
) -> dict:
    """Write ``summary.json``, ``trajectory.csv`` and ``solution.npz`` into ``directory``; with an
    exploration, also ``alternatives.json`` (the other optima found, by cost).

    Returns the summary written.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    summary = {"scenario": scenario_name}
    summary.update(solution.summary())
    summary["solve_time_s"] = float(solution.timings.get("wall_s", solution.timings.get("total_s", float("nan"))))
    summary["nlp_solver"] = solution.stats.get("nlp_solver")
    if problem is not None and list(solution.agent_names) != list(problem.names):
        # A failed prioritized plan holds the agents planned up to the failure only.
        from lieswarm.solvers.prioritized import restricted_problem

        summary["agents_in_solution"] = list(solution.agent_names)
        problem = restricted_problem(problem, [problem.names.index(name) for name in solution.agent_names])
    if problem is not None:
        from lieswarm.numerics.windings import pair_windings, winding_classes

        # Undefined windings (NaN) are null.
        summary["windings"] = {
            label: None if np.isnan(value) else value for label, value in pair_windings(problem, solution).items()
        }
        summary["winding_classes"] = winding_classes(problem, solution)
    explorations = explorations_of(solution)
    if "groups" in solution.stats:
        summary["groups"] = [dict(entry) for entry in solution.stats["groups"]]
    alternatives = []
    for label, exploration in explorations:
        report = {
            "guesses": exploration.tried,
            "converged": exploration.converged,
            "timed_out": exploration.timed_out,
            "distinct_optima": len(exploration.optima),
            "coarse_intervals": exploration.coarse_intervals,
            "time_s": exploration.timings.get("total_s"),
        }
        if label is None:
            summary["exploration"] = report
        else:
            next(entry for entry in summary["groups"] if "+".join(entry["agents"]) == label)["exploration"] = report
        chosen = exploration.best
        alternatives += [
            {**({"group": label} if label is not None else {}), **optimum.to_dict()}
            for optimum in exploration.optima
            if optimum is not chosen
        ]
    if explorations:
        (directory / "alternatives.json").write_text(
            json.dumps(_strict(alternatives), indent=2, allow_nan=False) + "\n"
        )
    summary.update(extra or {})
    (directory / "summary.json").write_text(json.dumps(_strict(summary), indent=2, allow_nan=False) + "\n")
    write_trajectory_csv(solution, directory / "trajectory.csv")
    solution.save(directory / "solution.npz")
    return summary


def explorations_of(solution: Solution) -> list[tuple[str | None, Any]]:
    """The explorations behind a solution: ``[(None, exploration)]``, or for a team solved as
    independent groups one ``(group label, exploration)`` per group that explored."""
    if getattr(solution, "exploration", None) is not None:
        return [(None, solution.exploration)]
    return [
        (name.removeprefix("group:"), stage.exploration)
        for name, stage in solution.stages.items()
        if name.startswith("group:") and getattr(stage, "exploration", None) is not None
    ]


def write_trajectory_csv(solution: Solution, path: Path) -> None:
    """One row per (t, agent): pose coordinates and controls.

    Direct solutions hold constant controls on each interval; the row at a knot carries the
    control of the interval that starts there (the last knot repeats the last interval's).
    """
    from lieswarm.groups import GROUPS

    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        labels = []
        for name in dict.fromkeys(solution.group_names):
            group_type = GROUPS.get(name)
            labels.append(group_type.pose_labels if group_type else None)
        width = max(control.shape[1] for control in solution.controls)
        pose_width = max(poses.shape[1] for poses in solution.poses)
        pose_header = list(labels[0]) if len(labels) == 1 and labels[0] else [f"q{i}" for i in range(pose_width)]
        writer.writerow(["t", "agent", *pose_header, *[f"u{i + 1}" for i in range(width)]])
        for index, name in enumerate(solution.agent_names):
            poses = solution.poses[index]
            controls = solution.controls[index]
            for k, t in enumerate(solution.times):
                if solution.control_times.shape[0] == solution.times.shape[0]:
                    control = controls[k]
                else:
                    control = controls[min(k, controls.shape[0] - 1)]
                writer.writerow(
                    [
                        f"{t:.12g}",
                        name,
                        *[f"{value:.12g}" for value in poses[k]],
                        *[
                            f"{value:.12g}"
                            for value in np.pad(control, (0, width - control.size), constant_values=np.nan)
                        ],
                    ]
                )
