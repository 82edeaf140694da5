"""The direct solve's numbers made into a :class:`~lieswarm.solution.Solution`, and its checks:
the constraint residual at the knots and the separation between them."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from lieswarm.groups.batched import batch
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.forces import evaluator_of
from lieswarm.numerics.quadrature import trapezoid_increments
from lieswarm.solution import Solution, Status
from lieswarm.solvers.common import (
    boundary_residual_of,
    merged_clearances,
    obstacle_clearance_report,
    poses_of,
    safety_stats,
    separation_report,
)
from lieswarm.solvers.nlp.transcription import Bound
from lieswarm.solvers.policies import merge_paths

__all__ = [
    "BETWEEN_KNOTS_SAMPLES",
    "Motion",
    "assemble",
    "check_between_knots",
    "dynamics_gap",
    "knot_solution",
    "trapezoid_potential",
    "with_idle",
]


@dataclass(frozen=True)
class Motion:
    """What one NLP solve (or its guess) gives for the free agents, ``K`` intervals.

    Attributes
    ----------
    configurations
        ``(K+1, N, N)`` per agent.
    controls, costates
        ``(K, m_i)`` and ``(K, n_i)`` per agent (costates at knots 1..K).
    barrier_multipliers
        ``(K, n_barrier)`` at knots 1..K, or None.
    cost
        The NLP's objective.
    status, iterations, timings, stats
        As in :class:`~lieswarm.solution.Solution`.
    """

    configurations: list
    controls: list
    costates: list
    barrier_multipliers: np.ndarray | None
    cost: float
    status: Status
    iterations: int
    timings: dict
    stats: dict


def knot_solution(stage: str, agents: Sequence, times: np.ndarray, motion: Motion, **fields) -> Solution:
    """A :class:`Solution` of ``motion`` on the knots ``times`` ``(K+1,)``: controls at the
    midpoints, costates and barrier multipliers at knots 1..K (the latter stored ``(n_barrier,
    K+1)`` with a zero column at knot 0); ``fields`` holds the others (energies, potential, ...)."""
    steps = np.diff(times)
    knots_multipliers = None
    barrier_multipliers = motion.barrier_multipliers
    if barrier_multipliers is not None and barrier_multipliers.size:
        knots_multipliers = np.vstack([np.zeros((1, barrier_multipliers.shape[1])), barrier_multipliers]).T
    return Solution(
        method=stage,
        agent_names=[agent.name for agent in agents],
        group_names=[agent.group.name for agent in agents],
        times=times,
        configurations=motion.configurations,
        poses=poses_of(agents, motion.configurations),
        control_times=times[:-1] + 0.5 * steps,
        controls=motion.controls,
        costate_times=times[1:],
        costates=motion.costates,
        cost=motion.cost,
        status=motion.status,
        iterations=motion.iterations,
        timings=motion.timings,
        intervals=len(times) - 1,
        barrier_multipliers=knots_multipliers,
        stats=motion.stats,
        **fields,
    )


def assemble(
    problem: FormationProblem,
    bound: Bound,
    times: np.ndarray,
    fixed_configurations: Sequence[np.ndarray],
    stage: str,
    motion: Motion,
) -> Solution:
    """The solution of the free agents ``bound.free`` on the knots ``times`` ``(K+1,)`` from
    ``motion``, the others following ``fixed_configurations``. A converged status becomes a
    numerical error when the cost is not finite, a pair is inside its safety distance or an agent
    inside an obstacle at a knot, or the constraint residual is too large."""
    configurations, controls, cost, status = motion.configurations, motion.controls, motion.cost, motion.status
    steps = np.diff(times)
    agents = bound.layout.agents
    everyone = merge_paths(problem, bound.free, configurations, bound.fixed, fixed_configurations)
    energies = {
        agent.name: float((steps * agent.energies(control)).sum())
        for agent, control in zip(agents, controls, strict=True)
    }
    potential = trapezoid_potential(problem, bound.terms, everyone, times)
    residual = max(boundary_residual_of(agents, configurations), dynamics_gap(agents, configurations, controls, steps))
    message = status.message
    if status is Status.CONVERGED:
        margins = evaluator_of(problem).margins(everyone, bound.all_barriers)
        problems = []
        if not np.isfinite(cost):
            problems.append("the cost is not finite")
        if margins.size and float(margins.min()) <= 0:
            problems.append("a pair is closer than its safety distance, or an agent inside an obstacle, at a knot")
        # IPOPT's tol bounds the scaled constraint violation; 1e3 of slack covers the scaling.
        if residual > 1e3 * max(bound.tolerance, 1e-9):
            problems.append(f"constraint residual {residual:.1e} is too large")
        if problems:
            status = Status.NUMERICAL_ERROR
            message = status.message + " (" + "; ".join(problems) + ")"
    pairs = sorted({(item.first, item.second) for item in bound.interactions})
    stats = dict(motion.stats)
    stats.update(safety_stats(problem, bound.all_barriers))
    return knot_solution(
        stage,
        agents,
        times,
        replace(motion, status=status, stats=stats),
        energies=energies,
        potential=potential,
        min_separation=separation_report(problem, times, everyone, pairs),
        message=message,
        boundary_residual=residual,
    )


def trapezoid_potential(problem: FormationProblem, terms, everyone: Sequence[np.ndarray], times: np.ndarray) -> float:
    """The trapezoid rule on the knots ``times`` ``(K+1,)`` (any spacing) of the potential of
    ``terms`` (the NLP's own pairs and obstacle terms), ``everyone`` holding every agent's ``(K+1, N, N)``."""
    values = evaluator_of(problem).potential(everyone, terms)
    return float(trapezoid_increments(values, np.diff(times)).sum())


def dynamics_gap(agents, configurations, controls, h) -> float:
    """Largest entry of ``g_k exp(h_k u_k) - g_{k+1}`` over the knots (``h``: one step, or ``(K,)``)."""
    worst = 0.0
    h = np.reshape(np.asarray(h, dtype=float), (-1, 1))
    for agent, path, control in zip(agents, configurations, controls, strict=True):
        steps = batch(agent.group).exp(h * control @ agent.actuation_matrix.T)
        predicted = np.einsum("kij,kjl->kil", path[:-1], steps)
        worst = max(worst, float(np.abs(predicted - path[1:]).max()))
    return worst


#: Samples per interval, besides the knots, for the check between knots.
BETWEEN_KNOTS_SAMPLES = 8


def check_between_knots(
    problem: FormationProblem,
    solution: Solution,
    free: Sequence[int],
    fixed: Sequence[int],
    fixed_configurations: Sequence[np.ndarray],
) -> None:
    """Fail ``solution`` (in place) if a pair comes inside its safety distance, or an agent inside
    an obstacle, between two knots; record the obstacles' clearances along the motion
    (``stats["obstacle_min_clearance"]``).

    The barrier and φ ≥ ε hold at the knots only. Along the motion itself, g_k exp(s h u_k) for
    0 < s < 1 (the given agents: geodesics between their knots), a pair can still pass through
    itself within one interval when a control is cheap enough for an agent to jump past another
    in one step. That is a collision of the motion, however good the knots look.
    """
    terms, barriers = problem.potential_terms_with(free)
    if not barriers:
        return
    times = solution.times
    h = np.diff(times)[:, None]
    fractions = np.arange(1, BETWEEN_KNOTS_SAMPLES) / BETWEEN_KNOTS_SAMPLES
    count = len(times) - 1
    sampled: list = [None] * problem.size
    for position, index in enumerate(free):
        agent = problem.agents[index]
        twists = h * solution.controls[position] @ agent.actuation_matrix.T  # (K, n)
        steps = batch(agent.group).exp(np.repeat(twists, len(fractions), axis=0) * np.tile(fractions, count)[:, None])
        sampled[index] = np.einsum(
            "kij,kjl->kil", np.repeat(solution.configurations[position][:-1], len(fractions), axis=0), steps
        )
    for index, path in zip(fixed, fixed_configurations, strict=True):
        sampled[index] = batch(problem.agents[index].group).interpolate(
            np.repeat(path[:-1], len(fractions), axis=0),
            np.repeat(path[1:], len(fractions), axis=0),
            np.tile(fractions, count),
        )
    moments = np.repeat(times[:-1], len(fractions)) + np.tile(fractions, count) * np.repeat(h[:, 0], len(fractions))
    # The knots' report (summary.json's min_separation, as issue 3 defines it) and the motion's
    # own minimum over knots and these samples, which can be smaller.
    along = dict(solution.min_separation)
    for label, entry in separation_report(
        problem, moments, sampled, sorted({(item.first, item.second) for item in barriers if len(item.members) == 2})
    ).items():
        if label not in along or entry["distance"] < along[label]["distance"]:
            along[label] = entry
    solution.stats["min_separation_along_motion"] = along
    obstacle_terms = [item for item in terms if len(item.members) == 1]
    if obstacle_terms:
        everyone = merge_paths(problem, free, solution.configurations, fixed, fixed_configurations)
        solution.stats["obstacle_min_clearance"] = merged_clearances(
            obstacle_clearance_report(problem, times, everyone, obstacle_terms),
            obstacle_clearance_report(problem, moments, sampled, obstacle_terms),
        )
    margins = evaluator_of(problem).margins(sampled, barriers)
    if not margins.size or float(margins.min()) > 0:
        return
    row, column = np.unravel_index(int(np.argmin(margins)), margins.shape)
    item = barriers[row]
    moment = float(moments[column])
    solution.status = Status.COLLIDES_BETWEEN_KNOTS
    if len(item.members) == 1:
        name = problem.obstacles[item.obstacle].name
        agent = problem.agents[item.agent]
        solution.message = (
            f"{Status.COLLIDES_BETWEEN_KNOTS.message} ({agent.name} enters obstacle {name!r} at t = {moment:.4g}: "
            f"psi = {float(margins[row, column]):.3g})"
        )
        return
    distance = problem.separation([path[column] for path in sampled], item.first, item.second)
    safety = float(getattr(item.potential, "safety_distance", 0.0))
    solution.message = (
        f"{Status.COLLIDES_BETWEEN_KNOTS.message} (pair {problem.pair_label(item.first, item.second)} comes "
        f"{distance:.6g} apart at t = {moment:.4g}, inside its safety distance {safety:g})"
    )


def with_idle(
    problem: FormationProblem,
    part: Solution | None,
    free: Sequence[int],
    idle: Sequence[int],
    given: dict,
    times: np.ndarray,
    stage: str,
    started: float,
) -> Solution:
    """The solution of ``free`` from the solve of its moving agents ``part`` (or none) and the
    idle agents held at rest (``given`` holds their paths and the other fixed agents')."""
    K = len(times) - 1
    by_index = (
        {}
        if part is None
        else dict(zip([index for index in free if index not in idle], range(len(free)), strict=False))
    )
    configurations, controls, costates, energies = [], [], [], {}
    for index in free:
        agent = problem.agents[index]
        if index in idle:
            configurations.append(given[index])
            controls.append(np.zeros((K, agent.control_dimension)))
            costates.append(np.zeros((K, agent.group.dimension)))
            energies[agent.name] = 0.0
        else:
            position = by_index[index]
            configurations.append(part.configurations[position])
            controls.append(part.controls[position])
            costates.append(part.costates[position])
            energies[agent.name] = part.energies[agent.name]
    everyone = [given.get(index) for index in range(problem.size)]
    for index, path in zip(free, configurations, strict=True):
        everyone[index] = path
    interactions, _ = problem.interactions_with(free)
    potential = trapezoid_potential(problem, problem.potential_terms_with(free)[0], everyone, times)
    status = Status.CONVERGED if part is None else part.status
    agents = [problem.agents[index] for index in free]
    pairs = sorted({(item.first, item.second) for item in interactions})
    stats = {} if part is None else dict(part.stats)
    stats["idle_agents"] = [problem.agents[index].name for index in idle]
    report = separation_report(problem, times, everyone, pairs)
    if part is None or "min_separation_along_motion" in stats:
        # Pairs without a moving agent rest between knots too: their knot figures are the motion's.
        along = dict(stats.get("min_separation_along_motion", {}))
        for label, entry in report.items():
            along.setdefault(label, entry)
        stats["min_separation_along_motion"] = along
    timings = {"build_s": 0.0, "solve_s": 0.0} if part is None else dict(part.timings)
    timings["total_s"] = time.perf_counter() - started
    motion = Motion(
        configurations,
        controls,
        costates,
        None,
        float(sum(energies.values()) + potential),
        status,
        0 if part is None else part.iterations,
        timings,
        stats,
    )
    return knot_solution(
        stage,
        agents,
        times,
        motion,
        message=status.message if part is None else part.message,
        energies=energies,
        potential=potential,
        min_separation=report,
        boundary_residual=0.0 if part is None else part.boundary_residual,
    )
