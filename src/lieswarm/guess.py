"""Initial guesses on the group that stay inside the barriers' domain.

The base guess is each agent's geodesic ``g(t) = g_0 exp((t/T) log(g_0^{-1} g_T))``. Geodesics of
a team often collide (a circle swap sends everyone through the centre), so
:func:`detour_guess` plans agents one at a time, in a priority order, and pushes each one
sideways around the agents already placed with smooth lateral bumps. The result is then lifted
back onto the group: translations move, and headings turn with the path's tangent so that a
unicycle guess stays close to rolling without slipping.

Everything here is deterministic: the order and the default side of each bump fix the result,
which is how symmetric scenarios (where every agent would meet at the centre) are broken.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lieswarm.groups import SE2, SE3, SO3, MatrixLieGroup
from lieswarm.problem import FormationProblem

__all__ = ["Guess", "detour_guess", "geodesic_guess", "guess_margins", "roundabout_guess"]

# A pair is "clear" in the guess when its distance is at least this multiple of its
# safety distance. 1.5 leaves the barrier value moderate (φ = 1.25 d²) at closest approach.
CLEARANCE = 1.5


@dataclass
class Guess:
    """Configurations per agent at the knots, ``(M, N, N)`` each, and how they were made."""

    configurations: list[np.ndarray]
    description: str

    def margins(self, problem: FormationProblem) -> np.ndarray:
        return guess_margins(problem, self.configurations)


def geodesic_path(group: MatrixLieGroup, start: np.ndarray, goal: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """``start · exp(s log(start^{-1} goal))`` for each ``s`` in ``fractions`` -> ``(M, N, N)``."""
    twist = np.asarray(group.log(group.between(start, goal)), dtype=float)
    path = np.array([start @ np.asarray(group.exp(s * twist), dtype=float) for s in fractions])
    path[-1] = goal
    return path


def geodesic_guess(problem: FormationProblem, times: np.ndarray) -> Guess:
    fractions = (times - times[0]) / (times[-1] - times[0])
    configurations = [geodesic_path(agent.group, agent.start, agent.goal, fractions) for agent in problem.agents]
    return Guess(configurations, "geodesic")


def positions_of(problem: FormationProblem, configurations: Sequence[np.ndarray]) -> list[np.ndarray | None]:
    """Positions ``(M, d)`` per agent (None for groups without a position map)."""
    result = []
    for agent, path in zip(problem.agents, configurations, strict=True):
        if agent.group.position_dimension == 0:
            result.append(None)
        else:
            result.append(np.array([np.asarray(agent.group.position(g), dtype=float) for g in path]))
    return result


def guess_margins(problem: FormationProblem, configurations: Sequence[np.ndarray]) -> np.ndarray:
    """Barrier margins ``φ`` ``(n_barrier, M)`` along a guess."""
    count = configurations[0].shape[0] if configurations else 0
    margins = np.zeros((len(problem.barrier_interactions), count))
    for k in range(count):
        margins[:, k] = [float(value) for value in problem.margins([path[k] for path in configurations])]
    return margins


def _bump(times: np.ndarray, center: float, width: float) -> np.ndarray:
    """A smooth bump equal to 1 at ``center``, 0 with zero slope at both ends."""
    start, end = times[0], times[-1]
    envelope = ((times - start) * (end - times)) ** 2
    peak = ((center - start) * (end - center)) ** 2
    if peak <= 0:
        return np.zeros_like(times)
    gaussian = np.exp(-(((times - center) / width) ** 2))
    return gaussian * envelope / peak


def _unit(vector: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(vector)
    return vector / norm if norm > 1e-12 else np.zeros_like(vector)


def _perpendicular(direction: np.ndarray, side: int) -> np.ndarray:
    """A unit vector perpendicular to ``direction``: its left normal in 2-D, a fixed choice in 3-D."""
    direction = _unit(direction)
    if direction.size == 2:
        return side * np.array([-direction[1], direction[0]])
    reference = np.array([0.0, 0.0, 1.0]) if abs(direction[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    return side * _unit(np.cross(reference, direction))


def _velocities(positions: np.ndarray, times: np.ndarray) -> np.ndarray:
    return np.gradient(positions, times, axis=0)


def _clear_agent(
    positions: np.ndarray,
    others: list[tuple[np.ndarray, float]],
    times: np.ndarray,
    default_side: int,
    attempts: int = 40,
) -> np.ndarray:
    """Add lateral bumps to ``positions`` until every other path is at least CLEARANCE·d away."""
    offset = np.zeros_like(positions)
    width = (times[-1] - times[0]) / 6.0
    interior = slice(1, len(times) - 1)
    for _ in range(attempts):
        current = positions + offset
        worst_ratio, worst = np.inf, None
        for other, distance in others:
            ratio = np.linalg.norm(current - other, axis=1)[interior] / distance
            k = int(np.argmin(ratio)) + 1
            if ratio[k - 1] < worst_ratio:
                worst_ratio, worst = ratio[k - 1], (k, other, distance)
        if worst is None or worst_ratio >= CLEARANCE:
            break
        k, other, distance = worst
        velocity = _velocities(current, times)[k]
        if np.linalg.norm(velocity) < 1e-9:
            velocity = current[-1] - current[0]
        if np.linalg.norm(velocity) < 1e-9:
            velocity = np.eye(positions.shape[1])[0]
        relative = current[k] - other[k]
        normal = _perpendicular(velocity, 1)
        if positions.shape[1] == 3 and np.linalg.norm(relative - np.dot(relative, _unit(velocity)) * _unit(velocity)) > 1e-6:
            normal = _unit(relative - np.dot(relative, _unit(velocity)) * _unit(velocity))
            side = 1
        else:
            lateral = float(np.dot(relative, normal))
            side = int(np.sign(lateral)) if abs(lateral) > 1e-6 * distance else default_side
        lateral = float(np.dot(relative, side * normal))
        along = relative - np.dot(relative, normal) * normal
        needed = np.sqrt(max((1.1 * CLEARANCE * distance) ** 2 - float(np.dot(along, along)), 0.0))
        amplitude = max(needed - lateral, 0.1 * distance)
        offset = offset + amplitude * side * _bump(times, times[k], width)[:, None] * normal[None, :]
    return positions + offset


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector ``a`` to unit vector ``b`` (3-D)."""
    a, b = _unit(a), _unit(b)
    axis = np.cross(a, b)
    sine, cosine = np.linalg.norm(axis), float(np.dot(a, b))
    if sine < 1e-12:
        if cosine > 0:
            return np.eye(3)
        perpendicular = _perpendicular(a, 1)
        return 2.0 * np.outer(perpendicular, perpendicular) - np.eye(3)
    return np.asarray(SO3().exp(axis / sine * np.arctan2(sine, cosine)))


def lift_positions(group: MatrixLieGroup, path: np.ndarray, new_positions: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Configurations near ``path`` whose positions are ``new_positions``.

    SE(2)/SE(3): translations move and the attitude turns with the path tangent. SO(3): the
    minimal rotation carries each pointing direction to its new place. Affine custom groups:
    translations move. Other groups keep ``path``.
    """
    old_positions = np.array([np.asarray(group.position(g), dtype=float) for g in path])
    lifted = path.copy()
    if isinstance(group, SO3):
        for k in range(len(path)):
            lifted[k] = _rotation_between(old_positions[k], new_positions[k]) @ path[k]
        return lifted
    if group.position_dimension == 0 or not np.allclose(group.basis[:, -1, :], 0.0):
        return lifted
    old_velocity = _velocities(old_positions, times)
    new_velocity = _velocities(new_positions, times)
    size = group.matrix_size
    for k in range(len(path)):
        lifted[k][: size - 1, size - 1] = new_positions[k]
        if np.linalg.norm(old_velocity[k]) < 1e-9 or np.linalg.norm(new_velocity[k]) < 1e-9:
            continue
        if isinstance(group, SE2):
            turn = np.arctan2(new_velocity[k][1], new_velocity[k][0]) - np.arctan2(old_velocity[k][1], old_velocity[k][0])
            rotation = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
            lifted[k][:2, :2] = rotation @ path[k][:2, :2]
        elif isinstance(group, SE3):
            lifted[k][:3, :3] = _rotation_between(old_velocity[k], new_velocity[k]) @ path[k][:3, :3]
    lifted[0], lifted[-1] = path[0], path[-1]
    return lifted


def detour_guess(
    problem: FormationProblem,
    times: np.ndarray,
    order: Sequence[int] | None = None,
    sides: Sequence[int] | None = None,
    base: Guess | None = None,
) -> Guess:
    """Geodesics with lateral detours, planned one agent at a time.

    Parameters
    ----------
    order
        Planning order (agent indices). Default: the last agent first (theory §7): it keeps its
        geodesic and earlier agents detour around it.
    sides
        Per agent, the side (+1 left, -1 right of its direction of travel) of a detour whose
        side is not decided by the geometry (a head-on meeting). Default: all +1.
    base
        Paths to start from (default: geodesics).
    """
    base = base or geodesic_guess(problem, times)
    count = problem.size
    order = list(order) if order is not None else list(range(count - 1, -1, -1))
    sides = list(sides) if sides is not None else [1] * count
    positions = positions_of(problem, base.configurations)
    distances: dict[tuple[int, int], float] = {}
    for item in problem.barrier_interactions:
        distance = float(getattr(item.potential, "safety_distance", 0.0))
        key = (item.first, item.second)
        distances[key] = max(distances.get(key, 0.0), distance)
    placed: list[int] = []
    planned = list(positions)
    for index in order:
        if positions[index] is None:
            placed.append(index)
            continue
        others = [
            (planned[other], distances[tuple(sorted((index, other)))])
            for other in placed
            if tuple(sorted((index, other))) in distances and planned[other] is not None
        ]
        if others:
            planned[index] = _clear_agent(positions[index], others, times, sides[index])
        placed.append(index)
    configurations = [
        path if planned[index] is None or planned[index] is positions[index]
        else lift_positions(problem.agents[index].group, path, planned[index], times)
        for index, path in enumerate(base.configurations)
    ]
    label = "detour(order=" + ",".join(problem.agents[i].name for i in order) + ")"
    return Guess(configurations, label)


def roundabout_guess(problem: FormationProblem, times: np.ndarray, direction: int = 1, radius_fraction: float = 1.0) -> Guess:
    """Every planar agent turns the same way around the team's centre (``direction`` ±1).

    Positions are interpolated in polar coordinates about the centroid of the starts and goals,
    with the angle unwrapped to go ``direction``-wise; a robust guess for swaps through a centre.
    """
    base = geodesic_guess(problem, times)
    positions = positions_of(problem, base.configurations)
    points = [p for p in positions if p is not None]
    if not points or points[0].shape[1] != 2:
        return Guess(base.configurations, "geodesic")
    centre = np.mean([np.vstack([p[0], p[-1]]) for p in points], axis=(0, 1))
    fractions = (times - times[0]) / (times[-1] - times[0])
    configurations = []
    for agent, path, position in zip(problem.agents, base.configurations, positions, strict=True):
        if position is None:
            configurations.append(path)
            continue
        start, goal = position[0] - centre, position[-1] - centre
        radius_start, radius_goal = np.linalg.norm(start), np.linalg.norm(goal)
        angle_start = np.arctan2(start[1], start[0])
        sweep = (np.arctan2(goal[1], goal[0]) - angle_start) % (2 * np.pi)
        if direction < 0:
            sweep = sweep - 2 * np.pi
        if abs(sweep) < 1e-9:
            configurations.append(path)
            continue
        radius = (radius_start + (radius_goal - radius_start) * fractions) * (
            1.0 - (1.0 - radius_fraction) * np.sin(np.pi * fractions) ** 2
        )
        # Smoothstep in the angle: the motion starts and ends radially, like the geodesic.
        angle = angle_start + sweep * (3 * fractions**2 - 2 * fractions**3)
        new = centre + radius[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
        configurations.append(lift_positions(agent.group, path, new, times))
    return Guess(configurations, f"roundabout({'+' if direction > 0 else '-'})")
