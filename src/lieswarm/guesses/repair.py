"""Repair of paths that pass closer than their safety distances between the knots of a coarse grid."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lieswarm.groups import SO3
from lieswarm.guesses.guess import ball_terms, positions_of
from lieswarm.guesses.paths import lift_positions
from lieswarm.model.problem import FormationProblem

__all__ = ["separate_paths"]


def separate_paths(
    problem: FormationProblem,
    configurations: Sequence[np.ndarray],
    times: np.ndarray,
    movable: Sequence[int] | None = None,
    slack: float = 0.05,
    width: int = 3,
    sweeps: int = 40,
) -> list[np.ndarray] | None:
    """Push apart the pairs closer than their safety distance at inner knots, and out of the
    obstacles (:func:`~lieswarm.guesses.ball_terms`) the agents inside one.

    For a warm start resampled onto a finer grid: between the knots of a coarse solution a pair
    may pass closer than ``d`` (the barrier acts at the knots only). Each such pair-knot is
    pushed apart along the pair's relative position, to ``(1 + slack) d``, with a smooth
    window of ``width`` knots either side, which keeps the side the pair passes on; the
    movable agents of a pair share the push. An agent inside an obstacle at an inner knot is
    pushed radially out, to ``(1 + slack) r``, with the same window. Sweeps repeat while pushes
    create new contacts.

    Parameters
    ----------
    configurations
        Every agent's path ``(M, n, n)``, in problem order.
    movable
        Indices of the agents that may move (default: all); start and goal never move.

    Returns
    -------
    list of ndarray or None
        The repaired paths (attitudes turned with the new tangents), or None when some pair
        with a safety distance is still too close (or some agent inside an obstacle) after
        ``sweeps`` sweeps.
    """
    movable = set(range(problem.size) if movable is None else movable)
    positions = [None if path is None else path.copy() for path in positions_of(problem, configurations)]
    count = len(times)
    window = np.cos(np.linspace(-0.5 * np.pi, 0.5 * np.pi, 2 * width + 3))[1:-1] ** 2
    offsets = np.arange(-width, width + 1)
    pairs = []
    for item in problem.barrier_interactions:
        distance = getattr(item.potential, "safety_distance", None)
        first, second = item.first, item.second
        if distance is None or positions[first] is None or positions[second] is None:
            continue
        shares = [float(first in movable), float(second in movable)]
        if sum(shares) > 0:
            pairs.append((first, second, float(distance), [share / sum(shares) for share in shares]))
    balls = [
        (term.agent, np.asarray(term.potential.center, dtype=float), float(term.potential.radius))
        for term in ball_terms(problem)
        if term.agent in movable and positions[term.agent] is not None
    ]
    on_sphere = [isinstance(agent.group, SO3) for agent in problem.agents]
    for _ in range(sweeps):
        moved = False
        for index, center, radius in balls:
            outward = positions[index] - center[None, :]
            gaps = np.linalg.norm(outward, axis=1)
            for k in np.flatnonzero(gaps[1:-1] < radius) + 1:
                # Radially out of the obstacle, to (1 + slack) r: the side it passes on is kept.
                direction = outward[k] / max(gaps[k], 1e-12)
                knots = k + offsets
                inside = (knots > 0) & (knots < count - 1)
                positions[index][knots[inside]] += (
                    ((1.0 + slack) * radius - gaps[k]) * window[inside, None] * direction[None, :]
                )
                moved = True
            if on_sphere[index]:
                positions[index] /= np.linalg.norm(positions[index], axis=1, keepdims=True)
        for first, second, distance, (share_first, share_second) in pairs:
            relative = positions[second] - positions[first]
            gaps = np.linalg.norm(relative, axis=1)
            for k in np.flatnonzero(gaps[1:-1] < distance) + 1:
                direction = relative[k] / max(gaps[k], 1e-12)
                push = (1.0 + slack) * distance - gaps[k]
                knots = k + offsets
                inside = (knots > 0) & (knots < count - 1)
                step = push * window[inside, None] * direction[None, :]
                positions[first][knots[inside]] -= share_first * step
                positions[second][knots[inside]] += share_second * step
                moved = True
            for index in (first, second):
                if on_sphere[index]:
                    # Pointing directions stay unit vectors: measure the next gaps on the sphere.
                    positions[index] /= np.linalg.norm(positions[index], axis=1, keepdims=True)
        if not moved:
            break
    else:
        return None
    result = []
    for agent, path, position in zip(problem.agents, configurations, positions, strict=True):
        if position is None:
            result.append(path)
            continue
        if isinstance(agent.group, SO3):
            position = position / np.linalg.norm(position, axis=1, keepdims=True)
        result.append(lift_positions(agent.group, path, position, times))
    return result
