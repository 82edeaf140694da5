"""Teams of SE(3) bodies whose boundary poses lie in one plane: their guesses nudged out of it.

When one plane holds every start and goal position and each body's rotations turn one of its
body axes onto the plane's normal, reflecting the positions through the plane (and each body's
frame through the plane normal to that axis) maps the problem onto itself: the trace, identity
and diagonal metrics, the actuated basis directions (each goes to ± itself) and the barriers
are all unchanged by it. Motions in the
plane are then an invariant set of the necessary conditions and of the direct NLP, whose
gradient out of the plane vanishes there; a planar guess never leaves the plane. But the barrier
falls off the plane (V is concave in the pair's out-of-plane offset: ∂²V/∂z² = -σ/φ² at z = 0),
so the best planar motion of a crowded team is a saddle of the full problem, not a minimum:
IPOPT, its Hessian regularised against that negative curvature at every iterate, crawls in the
plane (six bodies swapping on a circle: 1000 iterations, J falling by 3e-4 per iteration), and
a planar extremal that does converge passes every first-order check of the certificate.
:func:`nudged_out_of_plane` gives such a guess a small push off the plane so that the solver can
follow the negative curvature to a minimum (or come back, where the plane holds one).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lieswarm.groups import SE3
from lieswarm.model.problem import FormationProblem

__all__ = ["OUT_OF_PLANE_NUDGE", "PLANE_TOLERANCE", "in_plane", "nudged_out_of_plane", "symmetry_plane"]

#: How far a planar guess is pushed off its plane at mid-horizon, in safety distances: far above
#: the solver's tolerances, so that the negative curvature out of the plane shows in its first
#: steps, and small beside the motion (a push of 0.02 d at the boundary already lets six bodies
#: converge in 32 iterations, measured).
OUT_OF_PLANE_NUDGE = 0.1
#: Positions off the plane by less than this (relative to the team's extent, at least 1) count as on it.
PLANE_TOLERANCE = 1e-9


def symmetry_plane(problem: FormationProblem) -> tuple[np.ndarray, float, list[int]] | None:
    """``(n, c, axes)``: the unit normal ``(3,)`` and offset of the plane ``n·p = c`` that holds
    every agent's start and goal position, and for each agent the body axis (0, 1 or 2) that
    its start and goal rotations turn onto ``±n``.

    The reflection through the plane, composed with each body's own reflection through the plane
    normal to its axis, then maps the problem onto itself. None unless every agent is an SE(3)
    body, some pair interacts, the boundary positions fix one plane (positions on one line
    leave a continuum of them, and no single reflection) and every obstacle is a ball centred
    on that plane.
    """
    if not problem.interactions or not all(isinstance(agent.group, SE3) for agent in problem.agents):
        return None
    points = np.array([g[:3, 3] for agent in problem.agents for g in (agent.start, agent.goal)])
    centroid = points.mean(axis=0)
    extent = max(float(np.max(np.linalg.norm(points - centroid, axis=1))), 1.0)
    _, singular, directions = np.linalg.svd(points - centroid)
    if singular[1] <= PLANE_TOLERANCE * extent:
        return None
    normal = directions[2] / np.linalg.norm(directions[2])
    offset = float(normal @ centroid)
    if np.max(np.abs(points @ normal - offset)) > PLANE_TOLERANCE * extent:
        return None
    for obstacle in problem.obstacles:
        # An obstacle off the plane (or one without a centre) breaks the reflection symmetry;
        # one centred on it keeps it, and a push off the plane then moves away from its centre.
        if obstacle.center is None or abs(float(normal @ obstacle.center) - offset) > PLANE_TOLERANCE * extent:
            return None
    axes = []
    for agent in problem.agents:
        axis = _body_axis(np.array([agent.start, agent.goal]), normal)
        if axis is None:
            return None
        axes.append(axis)
    return normal, offset, axes


def _body_axis(path: np.ndarray, normal: np.ndarray, axis: int | None = None) -> int | None:
    """The body axis that every rotation of ``path`` ``(M, 4, 4)`` turns onto ``±normal`` (``axis``
    when given), or None."""
    body = np.einsum("kji,j->ki", path[:, :3, :3], normal)  # Rᵀ n, the normal in body axes
    candidates = [axis] if axis is not None else range(3)
    for candidate in candidates:
        if np.max(np.abs(np.abs(body[:, candidate]) - 1.0)) <= PLANE_TOLERANCE:
            return candidate
    return None


def in_plane(paths: Sequence[np.ndarray], plane: tuple[np.ndarray, float, list[int]], agents: Sequence[int]) -> bool:
    """Whether the paths ``(M, 4, 4)`` of the agents ``agents`` (problem indices) keep their
    positions on ``plane`` and their plane-normal body axes on its normal."""
    normal, offset, axes = plane
    extent = max([1.0, *(float(np.max(np.abs(path[:, :3, 3]))) for path in paths)])
    for index, path in zip(agents, paths, strict=True):
        if np.max(np.abs(path[:, :3, 3] @ normal - offset)) > PLANE_TOLERANCE * extent:
            return False
        if _body_axis(path, normal, axes[index]) is None:
            return False
    return True


def nudged_out_of_plane(
    problem: FormationProblem,
    free: Sequence[int],
    paths: Sequence[np.ndarray],
    times: np.ndarray,
    fixed_paths: Sequence[np.ndarray] = (),
) -> list[np.ndarray] | None:
    """The paths ``(M, 4, 4)`` of the agents ``free`` at ``times`` ``(M,)`` moved along the normal
    of the problem's :func:`symmetry_plane` by ``±OUT_OF_PLANE_NUDGE d sin(π t / T)`` (d the
    smallest safety distance; signs alternating along ``free``; start and goal stay), or None
    when the problem has no such plane or the motion already leaves it (``fixed_paths``: the
    other agents, in problem order, which must be planar too).

    The push is along the normal only, so no pair's distance falls, nor any agent's distance from
    an obstacle's centre (on the plane): a guess in the barriers' domain stays in it.
    """
    plane = symmetry_plane(problem)
    if plane is None or not in_plane([*paths, *fixed_paths], plane, [*free, *problem.others(free)]):
        return None
    normal = plane[0]
    distances = [float(getattr(item.potential, "safety_distance", 1.0)) for item in problem.barrier_interactions]
    size = OUT_OF_PLANE_NUDGE * (min(distances) if distances else 1.0)
    times = np.asarray(times, dtype=float)
    bump = np.sin(np.pi * (times - times[0]) / (times[-1] - times[0]))
    bump[[0, -1]] = 0.0  # sin(π) is 1.2e-16, not 0: the goal stays exactly
    nudged = []
    for position, path in enumerate(paths):
        moved = np.array(path, dtype=float, copy=True)
        sign = 1.0 if position % 2 == 0 else -1.0
        moved[:, :3, 3] += sign * size * bump[:, None] * normal[None, :]
        nudged.append(moved)
    return nudged
