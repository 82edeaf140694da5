"""Base paths on the group, and the lift of moved positions back onto it.

The base guess is each agent's geodesic ``g(t) = g_0 exp((t/T) log(g_0^{-1} g_T))``, or, for an
agent that drives along one body axis and would otherwise step sideways, a turn-drive-turn path
(:func:`drive_path`). The other guesses move positions and lift them back onto the group
(:func:`lift_positions`): translations move, and headings turn with the path's tangent so that a
unicycle guess stays close to rolling without slipping.
"""

from __future__ import annotations

import numpy as np

from lieswarm.groups import SE2, SE3, SO3, MatrixLieGroup
from lieswarm.groups.batched import batch
from lieswarm.guesses.guess import CLEARANCE, OBSTACLE_CLEARANCE, Guess, ball_terms, positions_of
from lieswarm.model.problem import FormationProblem

__all__ = [
    "closest_distance",
    "conflicting_obstacles",
    "conflicting_pairs",
    "drive_path",
    "geodesic_guess",
    "geodesic_path",
    "lift_positions",
    "perpendicular",
    "straight_path",
    "unit",
    "units",
    "velocities",
]


def geodesic_path(group: MatrixLieGroup, start: np.ndarray, goal: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """``start · exp(s log(start^{-1} goal))`` for each ``s`` in ``fractions`` -> ``(M, N, N)``."""
    twist = np.asarray(group.log(group.between(start, goal)), dtype=float)
    path = np.einsum("ij,kjl->kil", start, batch(group).exp(np.outer(fractions, twist)))
    path[-1] = goal
    return path


def _forward_axis(agent) -> np.ndarray | None:
    """The body axis of an SE(2)/SE(3) agent that drives along one actuated translation and
    turns with every rotation actuated; None for any other agent."""
    group = agent.group
    if not isinstance(group, (SE2, SE3)):
        return None
    size = group.matrix_size
    rotations = [a for a in range(group.dimension) if np.any(group.basis[a][: size - 1, : size - 1])]
    translations = [a for a in agent.actuated if a not in rotations]
    if len(translations) != 1 or not set(rotations) <= set(agent.actuated):
        return None
    return np.asarray(group.basis[translations[0]][: size - 1, size - 1], dtype=float)


def _plane_rotation(angle: float) -> np.ndarray:
    return np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])


def _rotation_angle(rotation: np.ndarray) -> float:
    if rotation.shape == (2, 2):
        return abs(float(np.arctan2(rotation[1, 0], rotation[0, 0])))
    return float(np.arccos(np.clip((np.trace(rotation) - 1.0) / 2.0, -1.0, 1.0)))


def drive_path(agent, fractions: np.ndarray) -> np.ndarray | None:
    """Turn towards the goal, drive straight, turn to the goal's attitude ``(M, N, N)``; or None.

    The base path of an agent that drives along one body axis (a unicycle; an SE(3) body with
    thrust along x) when its geodesic moves mostly along directions it cannot actuate: for a
    sideways step the geodesic is a pure lateral translation, whose controls projected on the
    actuated directions are zero, a symmetric point of the transcription (turn left or right?)
    where the solver stalls as locally infeasible. Each leg of this path is actuated: a rotation
    in place, a translation along the driving axis (forwards or backwards, whichever turns
    less), a rotation in place; a quarter, a half and a quarter of the horizon.
    """
    axis = _forward_axis(agent)
    group = agent.group
    if axis is None:
        return None
    twist = np.asarray(group.log(group.between(agent.start, agent.goal)), dtype=float)
    actuated = list(agent.actuated)
    unactuated = [a for a in range(group.dimension) if a not in actuated]
    size = group.matrix_size
    travel = agent.goal[: size - 1, size - 1] - agent.start[: size - 1, size - 1]
    if np.linalg.norm(travel) < 1e-9 or np.linalg.norm(twist[unactuated]) <= np.linalg.norm(twist[actuated]):
        return None
    start_rotation, goal_rotation = agent.start[: size - 1, : size - 1], agent.goal[: size - 1, : size - 1]
    best, best_turn = None, np.inf
    for direction in (travel, -travel):
        heading = start_rotation @ axis
        if size == 3:
            turn = np.arctan2(direction[1], direction[0]) - np.arctan2(heading[1], heading[0])
            rotation = _plane_rotation(float(turn)) @ start_rotation
        else:
            rotation = _rotation_between(heading, direction) @ start_rotation
        total = _rotation_angle(start_rotation.T @ rotation) + _rotation_angle(rotation.T @ goal_rotation)
        if total < best_turn - 1e-12:
            best, best_turn = rotation, total
    waypoints = [agent.start, agent.start.copy(), agent.goal.copy(), agent.goal]
    waypoints[1][: size - 1, : size - 1] = best
    waypoints[2][: size - 1, : size - 1] = best
    breaks = np.array([0.0, 0.25, 0.75, 1.0])
    leg = np.clip(np.searchsorted(breaks, fractions, side="right") - 1, 0, 2)
    path = np.empty((len(fractions), size, size))
    for index in range(3):
        chosen = leg == index
        local = (fractions[chosen] - breaks[index]) / (breaks[index + 1] - breaks[index])
        path[chosen] = geodesic_path(group, waypoints[index], waypoints[index + 1], np.clip(local, 0.0, 1.0))
    path[0], path[-1] = agent.start, agent.goal
    return path


def geodesic_guess(problem: FormationProblem, times: np.ndarray) -> Guess:
    """Each agent's geodesic; for an agent that drives along one axis and whose geodesic is
    mostly a motion it cannot actuate (a sideways step), :func:`drive_path` instead."""
    return Guess([straight_path(agent, times) for agent in problem.agents], "geodesic")


def straight_path(agent, times: np.ndarray) -> np.ndarray:
    """One agent's path in :func:`geodesic_guess`, ``(M, n, n)``."""
    fractions = (times - times[0]) / (times[-1] - times[0])
    path = drive_path(agent, fractions)
    return path if path is not None else geodesic_path(agent.group, agent.start, agent.goal, fractions)


def conflicting_pairs(problem: FormationProblem, times: np.ndarray) -> list[tuple[int, int]]:
    """Pairs whose geodesics come within a few safety distances of each other at the same time:
    the pairs whose pass-left/pass-right choice matters."""
    positions = positions_of(problem, geodesic_guess(problem, times).configurations)
    pairs = []
    for item in problem.barrier_interactions:
        first, second = item.first, item.second
        if positions[first] is None or positions[second] is None or (first, second) in pairs:
            continue
        distance = float(getattr(item.potential, "safety_distance", 1.0))
        if np.min(np.linalg.norm(positions[first] - positions[second], axis=1)) < 2.0 * CLEARANCE * distance:
            pairs.append((first, second))
    return pairs


def conflicting_obstacles(problem: FormationProblem, times: np.ndarray) -> list[tuple[int, int]]:
    """``(i, N + o)`` for each agent ``i`` whose straight path (:func:`geodesic_guess`) comes
    within twice :data:`~lieswarm.guesses.OBSTACLE_CLEARANCE` radii of the centre of obstacle
    ``o`` (``N`` agents; :func:`~lieswarm.guesses.ball_terms`): the agent-obstacle terms whose
    pass-left/pass-right choice matters, in the order of the problem's obstacle terms. Other
    obstacles are far from the agent's way and each has one class that the guesses reach."""
    positions = positions_of(problem, geodesic_guess(problem, times).configurations)
    items = []
    for term in ball_terms(problem):
        center = np.asarray(term.potential.center, dtype=float)
        distance = closest_distance(positions[term.agent] - center[None, :])
        if distance < 2.0 * OBSTACLE_CLEARANCE * float(term.potential.radius):
            items.append((term.agent, problem.size + term.obstacle))
    return items


def closest_distance(path: np.ndarray) -> float:
    """The smallest distance from the origin to the polyline ``path`` ``(M, d)`` (between its
    points too: a fast path may step over the point nearest to the origin)."""
    start, step = path[:-1], np.diff(path, axis=0)
    lengths = np.einsum("kd,kd->k", step, step)
    fraction = np.clip(-np.einsum("kd,kd->k", start, step) / np.where(lengths > 0, lengths, 1.0), 0.0, 1.0)
    return float(np.min(np.linalg.norm(start + fraction[:, None] * step, axis=1)))


def unit(vector: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(vector)
    return vector / norm if norm > 1e-12 else np.zeros_like(vector)


def units(vectors: np.ndarray) -> np.ndarray:
    """:func:`unit` of each row of ``vectors`` ``(M, d)``."""
    norms = np.linalg.norm(vectors, axis=1)
    long = norms > 1e-12
    return np.where(long[:, None], vectors / np.where(long, norms, 1.0)[:, None], 0.0)


def perpendicular(direction: np.ndarray, side: int) -> np.ndarray:
    """A unit vector perpendicular to ``direction``: its left normal in 2-D, a fixed choice in 3-D."""
    direction = unit(direction)
    if direction.size == 2:
        return side * np.array([-direction[1], direction[0]])
    reference = np.array([0.0, 0.0, 1.0]) if abs(direction[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    return side * unit(np.cross(reference, direction))


def velocities(positions: np.ndarray, times: np.ndarray) -> np.ndarray:
    return np.gradient(positions, times, axis=0)


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector ``a`` to unit vector ``b`` (3-D)."""
    a, b = unit(a), unit(b)
    axis = np.cross(a, b)
    sine, cosine = np.linalg.norm(axis), float(np.dot(a, b))
    if sine < 1e-12:
        if cosine > 0:
            return np.eye(3)
        normal = perpendicular(a, 1)
        return 2.0 * np.outer(normal, normal) - np.eye(3)
    return np.asarray(SO3().exp(axis / sine * np.arctan2(sine, cosine)))


def lift_positions(group: MatrixLieGroup, path: np.ndarray, new_positions: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Configurations near ``path`` whose positions are ``new_positions``.

    SE(2)/SE(3): translations move and the attitude turns with the path tangent. SO(3): the
    minimal rotation carries each pointing direction to its new place. Affine custom groups
    without a position map of their own: translations move. Other groups keep ``path``.
    """
    old_positions = group.positions(path)
    lifted = path.copy()
    if isinstance(group, SO3):
        for k in range(len(path)):
            lifted[k] = _rotation_between(old_positions[k], new_positions[k]) @ path[k]
        return lifted
    if not group.positions_are_translations:
        return lifted
    old_velocity = velocities(old_positions, times)
    new_velocity = velocities(new_positions, times)
    size = group.matrix_size
    lifted[:, : size - 1, size - 1] = new_positions
    # Where either path stands still the attitude is kept.
    moving = (np.linalg.norm(old_velocity, axis=1) >= 1e-9) & (np.linalg.norm(new_velocity, axis=1) >= 1e-9)
    if isinstance(group, SE2):
        turn = (
            np.arctan2(new_velocity[:, 1], new_velocity[:, 0]) - np.arctan2(old_velocity[:, 1], old_velocity[:, 0])
        )[moving]
        cosine, sine = np.cos(turn), np.sin(turn)
        rotation = np.stack([np.stack([cosine, -sine], axis=-1), np.stack([sine, cosine], axis=-1)], axis=-2)
        lifted[moving, :2, :2] = rotation @ path[moving, :2, :2]
    elif isinstance(group, SE3):
        for k in np.flatnonzero(moving):
            lifted[k][:3, :3] = _rotation_between(old_velocity[k], new_velocity[k]) @ path[k][:3, :3]
    lifted[0], lifted[-1] = path[0], path[-1]
    return lifted
