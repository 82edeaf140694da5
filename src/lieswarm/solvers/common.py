"""What every solver shares: method and NLP solver names, option checks, and the parts of reports."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from lieswarm.groups.batched import batch
from lieswarm.model.problem import FormationProblem
from lieswarm.solution import Solution, SolveError, Status

__all__ = [
    "DEFAULT_SOLVER",
    "MAX_INTERVALS",
    "MAX_ITERATIONS",
    "METHODS",
    "NLP_SOLVERS",
    "IterationInfo",
    "finish",
    "knot_fractions",
    "knot_times",
    "merged_clearances",
    "merged_times",
    "obstacle_clearance_report",
    "safety_stats",
    "separation_report",
]


@dataclass(frozen=True)
class IterationInfo:
    """What an iteration callback receives."""

    stage: str
    iteration: int
    objective: float
    infeasibility: float


ProgressCallback = Callable[[IterationInfo], None]

#: The solution methods, by the name ``solve(method=...)``, scenario files and the CLI give them.
METHODS = ("direct", "indirect", "prioritized")

#: The NLP solvers of the direct method, and the default.
NLP_SOLVERS = ("ipopt", "fatrop")
DEFAULT_SOLVER = "ipopt"

#: The finest grid accepted. The direct cost converges at O(h²) (theory §6): K = 1e5 is already
#: about 1e-8 of the example's K = 200 error; finer grids only exhaust memory.
MAX_INTERVALS = 100_000

#: The largest NLP iteration limit: IPOPT's and FATROP's are C ints.
MAX_ITERATIONS = 2**31 - 1


def knot_fractions(intervals: int, grading: float = 0.0) -> np.ndarray:
    """The direct method's knots ``t_k / T`` ``(K+1,)``: ``s - grading sin(2πs) / (2π)`` at
    ``s = k / K``.

    ``grading = 0`` is the uniform grid. With ``0 < grading < 1`` the steps shrink towards both
    ends to ``(1 - grading) T / K`` (and grow to ``(1 + grading) T / K`` at mid-horizon): the
    barrier's layer at an end where a pair starts or stops just outside its safety distance
    is then resolved by a fixed number of intervals, whatever ``K``. The map does not depend on
    ``K``, so the grids on ``K`` and ``2K`` intervals are one smooth map of uniform ones and the
    cost still converges at ``O(1/K²)`` (the Richardson extrapolation of theory §6 holds).
    """
    s = np.linspace(0.0, 1.0, int(intervals) + 1)
    if not grading:
        return s
    fractions = s - grading * np.sin(2.0 * np.pi * s) / (2.0 * np.pi)
    fractions[0], fractions[-1] = 0.0, 1.0
    return fractions


def knot_times(horizon: float, intervals: int, grading: float = 0.0) -> np.ndarray:
    """The knots ``(K+1,)`` on ``[0, horizon]`` of :func:`knot_fractions` (the uniform grid exactly
    as ``np.linspace(0, horizon, K + 1)``)."""
    if not grading:
        return np.linspace(0.0, horizon, int(intervals) + 1)
    return horizon * knot_fractions(intervals, grading)


def check_grid_and_solver(intervals, solver: str, tolerance) -> None:
    """Raise ``ValueError`` naming ``intervals``, ``solver`` or ``tolerance`` when invalid
    (``tolerance=None``: the solver's default)."""
    if (
        isinstance(intervals, bool)
        or not isinstance(intervals, (int, np.integer))
        or not 2 <= intervals <= MAX_INTERVALS
    ):
        raise ValueError(f"intervals: expected an integer from 2 to {MAX_INTERVALS}, got {intervals!r}")
    if solver not in NLP_SOLVERS:
        raise ValueError(f"solver: expected {' or '.join(repr(name) for name in NLP_SOLVERS)}, got {solver!r}")
    if tolerance is not None and not (isinstance(tolerance, (int, float, np.floating)) and tolerance > 0):
        raise ValueError(f"tolerance: expected a positive number, got {tolerance!r}")


def separation_report(
    problem: FormationProblem,
    times: np.ndarray,
    configurations: Sequence[np.ndarray | None],
    pairs: Sequence[tuple[int, int]] | None = None,
) -> dict[str, dict[str, float]]:
    """Smallest distance and its time for every interacting pair with a distance
    (:meth:`~lieswarm.model.problem.FormationProblem.has_distance`), over the given samples."""
    report = {}
    positions = [
        agent.group.positions(path) if agent.group.position_dimension and path is not None else None
        for agent, path in zip(problem.agents, configurations, strict=True)
    ]
    for first, second in problem.pairs if pairs is None else pairs:
        if positions[first] is None or positions[second] is None or not problem.has_distance(first, second):
            continue
        distance = np.linalg.norm(positions[first] - positions[second], axis=1)
        k = int(np.argmin(distance))
        label = problem.pair_label(first, second)
        report[label] = {"distance": float(distance[k]), "time": float(times[k])}
    return report


def obstacle_clearance_report(
    problem: FormationProblem,
    times: np.ndarray,
    configurations: Sequence[np.ndarray | None],
    terms: Sequence | None = None,
) -> dict[str, dict[str, float | str]]:
    """Smallest clearance of every obstacle over the samples ``times`` ``(M,)``: ``{obstacle name:
    {"clearance", "agent", "time"}}`` with the clearance the potential's
    :meth:`~lieswarm.model.potentials.AgentPotential.clearance` (``|p − c| − r`` for an
    :class:`~lieswarm.model.potentials.ObstacleBarrier`), over the agents it acts on.

    ``configurations`` holds ``(M, N, N)`` per agent of the problem (None: not sampled);
    ``terms``: the obstacle terms to report (default: all of the problem's). A potential without a
    clearance (a user's wall) is left out."""
    report: dict[str, dict[str, float | str]] = {}
    for term in problem.obstacle_terms if terms is None else terms:
        if len(term.members) != 1 or configurations[term.agent] is None:
            continue
        agent = problem.agents[term.agent]
        positions = agent.group.positions(np.asarray(configurations[term.agent]))
        clearances = [term.potential.clearance(position) for position in positions]
        if not clearances or clearances[0] is None:
            continue
        k = int(np.argmin(clearances))
        name = problem.obstacles[term.obstacle].name
        if name not in report or clearances[k] < report[name]["clearance"]:
            report[name] = {"clearance": float(clearances[k]), "agent": agent.name, "time": float(times[k])}
    return report


def merged_clearances(*reports: dict | None) -> dict[str, dict[str, float | str]]:
    """The smallest entry of each obstacle over several :func:`obstacle_clearance_report` results."""
    merged: dict[str, dict[str, float | str]] = {}
    for report in reports:
        for name, entry in (report or {}).items():
            if name not in merged or entry["clearance"] < merged[name]["clearance"]:
                merged[name] = dict(entry)
    return merged


def safety_stats(problem: FormationProblem, barriers) -> dict:
    """``safety_distance`` (the largest d of ``barriers``) and ``pair_safety_distances``
    (``{pair label: d}``, the largest of each pair's barriers) for a solution's stats; obstacle
    terms among ``barriers`` are left out (their radii are the scenario's)."""
    pairs: dict[str, float] = {}
    for item in barriers:
        if len(item.members) != 2:
            continue
        label = problem.pair_label(item.first, item.second)
        pairs[label] = max(pairs.get(label, 0.0), float(getattr(item.potential, "safety_distance", 0.0)))
    return {"safety_distance": max(pairs.values(), default=0.0), "pair_safety_distances": pairs}


def merged_times(grids: Sequence[np.ndarray], horizon: float) -> np.ndarray:
    """The union of time grids on ``[0, horizon]``, one node of each near-duplicate kept.

    Meshes share nodes up to rounding (1e-17 apart): such near-duplicates would make Simpson's
    rule on the merged grid err by up to 1e-6 (relative), so nodes closer than 1e-9 T merge.
    """
    merged = np.unique(np.concatenate(list(grids)))
    merged = merged[np.concatenate([[True], np.diff(merged) > 1e-9 * horizon])]
    merged[-1] = horizon
    return merged


def boundary_residual_of(agents, configurations: Sequence[np.ndarray]) -> float:
    """Largest ``|log(g_goal^{-1} g(T))|`` and ``|log(g_start^{-1} g(0))|`` over the agents."""
    worst = 0.0
    for agent, path in zip(agents, configurations, strict=True):
        residual = batch(agent.group).between_log(np.array([agent.start, agent.goal]), np.array([path[0], path[-1]]))
        worst = max(worst, float(np.abs(residual).max()))
    return worst


def poses_of(agents, configurations: Sequence[np.ndarray]) -> list[np.ndarray]:
    """Pose coordinates ``(M, pose_size)`` per agent; SE(2) headings are unwrapped in time."""
    result = []
    for agent, path in zip(agents, configurations, strict=True):
        poses = batch(agent.group).to_pose(path)
        if agent.group.name == "SE2":
            poses[:, 2] = np.unwrap(poses[:, 2])
        result.append(poses)
    return result


def motion_fields(
    problem: FormationProblem,
    times: np.ndarray,
    configurations: Sequence[np.ndarray],
    controls: tuple[np.ndarray, Sequence[np.ndarray]],
    costates: tuple[np.ndarray, Sequence[np.ndarray]],
) -> dict:
    """The :class:`Solution` fields that name the team and give its motion: agent and group
    names, knot ``times`` ``(M,)``, the ``configurations`` ``(M, N, N)`` per agent and their poses,
    and ``controls`` and ``costates`` as ``(their times, values per agent)``."""
    return {
        "agent_names": problem.names,
        "group_names": [agent.group.name for agent in problem.agents],
        "times": times,
        "configurations": configurations,
        "poses": poses_of(problem.agents, configurations),
        "control_times": controls[0],
        "controls": controls[1],
        "costate_times": costates[0],
        "costates": costates[1],
    }


def finish(solution: Solution, throw: bool) -> Solution:
    """Raise :class:`SolveError` for a failed solve when ``throw`` is set."""
    if throw and solution.status is not Status.CONVERGED:
        raise SolveError(solution)
    return solution
