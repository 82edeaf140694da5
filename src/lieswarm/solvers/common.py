"""What every solver shares: the stacked layout of configurations and controls, and reports."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from lieswarm.groups.batched import batch
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.layout import StateLayout as StateLayout
from lieswarm.solution import Certificate, Solution, SolveError, Status

__all__ = ["IterationInfo", "combined_certificate", "finish", "merged_times", "safety_stats", "separation_report"]


@dataclass(frozen=True)
class IterationInfo:
    """What an iteration callback receives."""

    stage: str
    iteration: int
    objective: float
    infeasibility: float


ProgressCallback = Callable[[IterationInfo], None]

#: The finest grid accepted. The direct cost converges at O(h²) (theory §6): K = 1e5 is already
#: about 1e-8 of the example's K = 200 error; finer grids only exhaust memory.
MAX_INTERVALS = 100_000


def check_grid_and_solver(intervals, solver: str, tolerance) -> None:
    """Raise ``ValueError`` naming ``intervals``, ``solver`` or ``tolerance`` when invalid
    (``tolerance=None``: the solver's default)."""
    if (
        isinstance(intervals, bool)
        or not isinstance(intervals, (int, np.integer))
        or not 2 <= intervals <= MAX_INTERVALS
    ):
        raise ValueError(f"intervals: expected an integer from 2 to {MAX_INTERVALS}, got {intervals!r}")
    if solver not in ("ipopt", "fatrop"):
        raise ValueError(f"solver: expected 'ipopt' or 'fatrop', got {solver!r}")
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


def safety_stats(problem: FormationProblem, barriers) -> dict:
    """``safety_distance`` (the largest d of ``barriers``) and ``pair_safety_distances``
    (``{pair label: d}``, the largest of each pair's barriers) for a solution's stats."""
    pairs: dict[str, float] = {}
    for item in barriers:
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


def combined_certificate(parts: dict[str, Solution]) -> Certificate | None:
    """One certificate for solutions of independent parts (agents planned one at a time, or
    groups that do not interact): the worst figure of each kind, the costs summed, every part's
    failures named by its key (a part without a certificate fails it). None without any."""
    certificates = [part.certificate for part in parts.values() if part.certificate is not None]
    if not certificates:
        return None
    return Certificate(
        bvp_residual=max(c.bvp_residual for c in certificates),
        boundary_residual=max(c.boundary_residual for c in certificates),
        hamiltonian_drift=max(c.hamiltonian_drift for c in certificates),
        direct_cost=float(sum(c.direct_cost for c in certificates)),
        direct_cost_extrapolated=float(sum(c.direct_cost_extrapolated for c in certificates)),
        indirect_cost=float(sum(c.indirect_cost for c in certificates)),
        direct_indirect_gap=max(c.direct_indirect_gap for c in certificates),
        min_separation=min(c.min_separation for c in certificates),
        min_margin=min(c.min_margin for c in certificates),
        tolerances=dict(certificates[0].tolerances),
        failures=[
            f"{name}: {failure}"
            for name, part in parts.items()
            for failure in (part.certificate.failures if part.certificate else ["no certificate"])
        ],
    )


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


def finish(solution: Solution, throw: bool) -> Solution:
    """Raise :class:`SolveError` for a failed solve when ``throw`` is set."""
    if throw and solution.status is not Status.CONVERGED:
        raise SolveError(solution)
    return solution
