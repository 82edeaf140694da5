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

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.optimize
import scipy.sparse

from lieswarm.groups import SE2, SE3, SO3, MatrixLieGroup
from lieswarm.groups.batched import batch
from lieswarm.model.potentials import CollisionBarrier, is_collision_barrier
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.blas import one_blas_thread
from lieswarm.numerics.windings import winding_plane

__all__ = [
    "Guess",
    "PointMassRelaxation",
    "agent_energies",
    "conflicting_pairs",
    "controls_from_configurations",
    "detour_guess",
    "flipped_guess",
    "geodesic_guess",
    "guess_margins",
    "inside_domain",
    "relaxed_guess",
    "rerouted_guess",
    "roundabout_guess",
    "separate_paths",
]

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
    return Guess([_straight_path(agent, times) for agent in problem.agents], "geodesic")


def _straight_path(agent, times: np.ndarray) -> np.ndarray:
    """One agent's path in :func:`geodesic_guess`, ``(M, n, n)``."""
    fractions = (times - times[0]) / (times[-1] - times[0])
    path = drive_path(agent, fractions)
    return path if path is not None else geodesic_path(agent.group, agent.start, agent.goal, fractions)


def positions_of(problem: FormationProblem, configurations: Sequence[np.ndarray]) -> list[np.ndarray | None]:
    """Positions ``(M, d)`` per agent (None for groups without a position map)."""
    return [
        agent.group.positions(path) if agent.group.position_dimension else None
        for agent, path in zip(problem.agents, configurations, strict=True)
    ]


def guess_margins(problem: FormationProblem, configurations: Sequence[np.ndarray]) -> np.ndarray:
    """Barrier margins ``φ`` ``(n_barrier, M)`` along a guess."""
    return problem.evaluator(configurations)[1]


def separate_paths(
    problem: FormationProblem,
    configurations: Sequence[np.ndarray],
    times: np.ndarray,
    movable: Sequence[int] | None = None,
    slack: float = 0.05,
    width: int = 3,
    sweeps: int = 40,
) -> list[np.ndarray] | None:
    """Push apart the pairs closer than their safety distance at inner knots.

    For a warm start resampled onto a finer grid: between the knots of a coarse solution a pair
    may pass closer than ``d`` (the barrier acts at the knots only). Each such pair-knot is
    pushed apart along the pair's relative position, to ``(1 + slack) d``, with a smooth
    window of ``width`` knots either side, which keeps the side the pair passes on; the
    movable agents of a pair share the push. Sweeps repeat while pushes create new contacts.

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
        with a safety distance is still too close after ``sweeps`` sweeps.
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
    on_sphere = [isinstance(agent.group, SO3) for agent in problem.agents]
    for _ in range(sweeps):
        moved = False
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


def controls_from_configurations(agents, configurations: Sequence[np.ndarray], h: float) -> list[np.ndarray]:
    """Per agent, the actuated part of ``log(g_k^{-1} g_{k+1}) / h`` on each interval."""
    controls = []
    for agent, path in zip(agents, configurations, strict=True):
        twists = batch(agent.group).between_log(path[:-1], path[1:])
        controls.append(twists[:, list(agent.actuated)] / h)
    return controls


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


def _required_clearance(times: np.ndarray, distance: float) -> np.ndarray:
    """Clearance demanded at each knot: CLEARANCE·d inside, relaxed towards d at both ends
    (where start and goal, valid but possibly close, fix the positions)."""
    fraction = (times - times[0]) / (times[-1] - times[0])
    ramp = np.minimum(1.0, 4.0 * np.minimum(fraction, 1.0 - fraction))
    return distance * (1.02 + (CLEARANCE - 1.02) * ramp)


def _frames(positions: np.ndarray, times: np.ndarray, on_sphere: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Unit tangent and normal of the path at every knot (the normal is the left one in 2-D).

    On the unit sphere (SO(3) pointing directions) the normal is tangent to the sphere,
    ``p × t``: a detour along it changes the pointing direction, where a radial one would not.
    """
    velocity = _velocities(positions, times)
    chord = positions[-1] - positions[0]
    fallback = chord if np.linalg.norm(chord) > 1e-9 else np.eye(positions.shape[1])[0]
    tangents, normals = [], []
    for point, vector in zip(positions, velocity, strict=True):
        direction = vector if np.linalg.norm(vector) > 1e-9 * max(1.0, np.linalg.norm(fallback)) else fallback
        tangents.append(_unit(direction))
        if on_sphere:
            normal = _unit(np.cross(point, direction))
            normals.append(normal if np.linalg.norm(normal) > 0 else _perpendicular(direction, 1))
        else:
            normals.append(_perpendicular(direction, 1))
    return np.array(tangents), np.array(normals)


def _clear_agent(
    positions: np.ndarray,
    others: list[tuple],
    times: np.ndarray,
    default_side: int,
    cross_offsets: int = 41,
    along_offsets: int = 21,
    on_sphere: bool = False,
) -> np.ndarray:
    """Offsets along and across the path that clear every other path.

    A dynamic program over a grid of local offsets ``(r_k, s_k)`` (along the tangent and the
    normal) picks the sequence that starts and ends at zero and minimises
    ``sum |Δ(r, s)|² + λ sum (r² + s²)``, subject to the clearance of
    :func:`_required_clearance` from every other path at every knot. Moves between knots
    are limited to half a safety distance, so the path cannot jump across another agent.
    Along-track offsets let the agent wait or hurry, which lateral detours alone cannot
    replace when two agents with nearly parallel paths swap sides. Ties go to
    ``default_side``. Returns the new positions, or the old ones when nothing is feasible.

    An entry of ``others`` may carry a third element, a side ``±1``, and a fourth, the pair's
    winding plane ``(2, dim)`` (:func:`lieswarm.numerics.windings.winding_plane`; default the plane of
    planar paths): while the other path is near, the relative path ``Δ = p_other − p``
    projected on that plane must pass the origin on that side (the sign of ``Δv × Δ``, with
    ``Δv`` the relative velocity of the base paths at their closest approach). The two signs
    are the pair's two winding classes: this is how guesses of every pass-left/pass-right
    combination are made, in 3-D as in 2-D. Sides that cannot all be met are dropped.
    """
    if not others:
        return positions
    sided = [index for index, entry in enumerate(others) if len(entry) > 2 and entry[2]]
    # Keep as many of the requested sides as can be met: all of them, then every subset with
    # one fewer, and so on (few sided entries in practice: the conflicting pairs of one agent).
    for size in range(len(sided), -1, -1):
        for kept in itertools.combinations(sided, size):
            trial = [entry if index in kept else entry[:2] for index, entry in enumerate(others)]
            result = _clear_agent_once(positions, trial, times, default_side, cross_offsets, along_offsets, on_sphere)
            if result is not positions:
                return result
        if len(sided) > 4:
            break  # too many combinations: fall back to no sides at once
    return _clear_agent_once(
        positions, [entry[:2] for entry in others], times, default_side, cross_offsets, along_offsets, on_sphere
    )


def _clear_agent_once(positions, others, times, default_side, cross_offsets, along_offsets, on_sphere):
    """One dynamic-programming pass of :func:`_clear_agent`."""
    count = len(times)
    length = float(np.sum(np.linalg.norm(np.diff(positions, axis=0), axis=1)))
    largest = max(entry[1] for entry in others)
    tangents, normals = _frames(positions, times, on_sphere)
    # Lateral detours first (they keep the timing); along-track offsets only when needed.
    attempts = [(1.0, 1), (1.0, along_offsets), (2.0, along_offsets)]
    for scale, along_count in attempts:
        along_offsets = along_count
        cross_reach = scale * max(3.0 * largest, 0.5 * length)
        along_reach = scale * max(2.0 * largest, 0.2 * length) if along_count > 1 else 0.0
        cross = np.linspace(-cross_reach, cross_reach, cross_offsets)
        along = np.linspace(-along_reach, along_reach, along_offsets) if along_count > 1 else np.zeros(1)
        cross_step = cross[1] - cross[0]
        along_step = along[1] - along[0] if along_count > 1 else 1.0
        feasible = np.ones((count, along_offsets, cross_offsets), dtype=bool)
        for entry in others:
            other, distance = entry[0], entry[1]
            side = entry[2] if len(entry) > 2 else 0
            relative = other - positions
            if np.min(np.linalg.norm(relative, axis=1)) > cross_reach + along_reach + CLEARANCE * distance:
                continue
            a = np.einsum("kd,kd->k", relative, tangents)
            b = np.einsum("kd,kd->k", relative, normals)
            rest = np.maximum(np.einsum("kd,kd->k", relative, relative) - a**2 - b**2, 0.0)
            gaps = (
                (along[None, :, None] - a[:, None, None]) ** 2
                + (cross[None, None, :] - b[:, None, None]) ** 2
                + rest[:, None, None]
            )
            feasible &= gaps >= (_required_clearance(times, distance) ** 2)[:, None, None]
            if side:
                # The class of the pair is the side of the origin that the relative path
                # Δ(t) = p_other - p passes in the pair's winding plane (lieswarm.numerics.windings:
                # the plane itself in 2-D, x-y for SE(3), normal to the mean pointing for
                # SO(3)): the sign of Δv × Δ there, near the closest approach.
                plane = entry[3] if len(entry) > 3 else np.eye(positions.shape[1])[:2]
                distance_k = np.linalg.norm(relative, axis=1)
                closest = int(np.clip(np.argmin(distance_k), 1, count - 2))
                drift = (
                    plane @ (relative[closest + 1] - relative[closest - 1]) / (times[closest + 1] - times[closest - 1])
                )
                if np.linalg.norm(drift) > 1e-6:
                    near = distance_k < 2.0 * CLEARANCE * distance
                    near[0] = near[-1] = False

                    def cross2(u, v):
                        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

                    value = (
                        cross2(drift, relative @ plane.T)[:, None, None]
                        - along[None, :, None] * cross2(drift, tangents @ plane.T)[:, None, None]
                        - cross[None, None, :] * cross2(drift, normals @ plane.T)[:, None, None]
                    )
                    feasible &= ~(near[:, None, None] & (side * value < 0))
        centre = (along_offsets // 2, cross_offsets // 2)
        feasible[0] = False
        feasible[0][centre] = True
        feasible[-1] = False
        feasible[-1][centre] = True
        reach_along = max(1, int(np.floor(0.5 * largest / along_step))) if along_count > 1 else 0
        reach_cross = max(1, int(np.floor(0.5 * largest / cross_step)))
        size = 1e-3 * ((along[:, None] / along_step) ** 2 + (cross[None, :] / cross_step) ** 2)
        size = size - 1e-6 * default_side * cross[None, :] / cross_step
        cost = np.where(feasible[0], 0.0, np.inf)
        # The move cost (i Δr)² + (j Δs)² is separable: minimise over the cross shift j, then
        # over the along shift i (two 1-D min-plus passes instead of one over all (i, j)).
        scale = max(along_step, cross_step) ** 2
        cross_shifts = range(-reach_cross, reach_cross + 1)
        along_shifts = range(-reach_along, reach_along + 1)
        back_cross = np.zeros((count, along_offsets, cross_offsets), dtype=np.int16)
        back_along = np.zeros((count, cross_offsets, along_offsets), dtype=np.int16)
        cross_pass = _MinPlus(cross_offsets, cross_shifts, cross_step, scale)
        along_pass = _MinPlus(along_offsets, along_shifts, along_step, scale)
        for k in range(1, count):
            partial, back_cross[k] = cross_pass(cost)
            best, back_along[k] = along_pass(partial.T)
            cost = np.where(feasible[k], best.T + size, np.inf)
        if np.isfinite(cost[centre]):
            chosen_r, chosen_s = np.zeros(count, dtype=int), np.zeros(count, dtype=int)
            chosen_r[-1], chosen_s[-1] = centre
            for k in range(count - 1, 0, -1):
                i = int(back_along[k, chosen_s[k], chosen_r[k]])
                j = int(back_cross[k, chosen_r[k] - i, chosen_s[k]])
                chosen_r[k - 1], chosen_s[k - 1] = chosen_r[k] - i, chosen_s[k] - j
            return positions + along[chosen_r][:, None] * tangents + cross[chosen_s][:, None] * normals
    return positions


class _MinPlus:
    """One min-plus pass of the detour dynamic program along the last axis.

    ``best[..., s] = min_j cost[..., s - j] + (j step)² / scale`` over the allowed shifts
    ``j`` (the increasing ``shifts``), with the minimising ``j`` (the smallest among ties).
    The gather indices are built once per grid, so a pass is one fancy index and a
    reduction instead of a Python loop over the shifts.
    """

    def __init__(self, size: int, shifts: range, step: float, scale: float):
        shifts = np.asarray(list(shifts))
        sources = np.arange(size)[:, None] - shifts[None, :]
        valid = (sources >= 0) & (sources < size)
        self.sources = np.clip(sources, 0, size - 1)
        self.weights = np.where(valid, (shifts[None, :] * step) ** 2 / scale, np.inf)
        self.shifts = shifts.astype(np.int16)

    def __call__(self, cost: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        candidates = cost[..., self.sources] + self.weights
        return candidates.min(axis=-1), self.shifts[candidates.argmin(axis=-1)]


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
    old_velocity = _velocities(old_positions, times)
    new_velocity = _velocities(new_positions, times)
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


def detour_guess(
    problem: FormationProblem,
    times: np.ndarray,
    order: Sequence[int] | None = None,
    sides: Sequence[int] | None = None,
    base: Guess | None = None,
    fixed: dict[int, np.ndarray] | None = None,
    pair_sides: dict[tuple[int, int], int] | None = None,
    memo: dict | None = None,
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
    fixed
        Agents whose configurations ``(M, N, N)`` are given and must not move: they count as
        already placed, and the guess keeps them.
    pair_sides
        ``{(i, j): ±1}`` for pairs ``i < j``: when the later-planned agent of the pair is
        planned, it must pass the other on that side (see :func:`_clear_agent`).
    memo
        A dict kept by the caller across calls for one problem (and ``base`` and ``fixed``
        left at their defaults): an agent's detour depends only on the agents planned before
        it, their sides and the pair sides among them, so a call that shares that prefix
        with an earlier one reuses its plans. The guesses are the same as without it.

    On grids coarser than :data:`PLANNING_INTERVALS`, where a detour that meets another
    agent may only lack knots (moves between knots are limited to half a safety distance),
    the detours are planned again on a grid refined to at least that many intervals and
    taken at the given knots.
    """
    memo = memo if base is None and not fixed else None
    guess = _planned_detours(problem, times, order, sides, base, fixed, pair_sides, memo)
    intervals = len(times) - 1
    if 0 < intervals < PLANNING_INTERVALS and not inside_domain(problem, guess.configurations):
        factor = -(-PLANNING_INTERVALS // intervals)
        fine_times = _refined_times(times, factor)
        fine = _planned_detours(
            problem,
            fine_times,
            order,
            sides,
            None if base is None else Guess(_refined_paths(problem, base.configurations, factor), base.description),
            None
            if not fixed
            else dict(zip(fixed, _refined_paths(problem, [fixed[i] for i in fixed], factor, list(fixed)), strict=True)),
            pair_sides,
            memo,
        )
        taken = [path[::factor] for path in fine.configurations]
        if inside_domain(problem, taken):
            return Guess(taken, guess.description)
    return guess


#: Detours that meet another agent on a coarser grid are planned again on one this fine.
PLANNING_INTERVALS = 40


def inside_domain(problem: FormationProblem, configurations: Sequence[np.ndarray]) -> bool:
    """Whether every pair stays inside its barrier's domain between start and goal (the inner
    knots of ``(M, n, n)`` configurations per agent)."""
    margins = guess_margins(problem, configurations)[:, 1:-1]
    return not margins.size or float(margins.min()) > 0


def _refined_times(times: np.ndarray, factor: int) -> np.ndarray:
    fractions = np.arange(factor) / factor
    inner = (times[:-1, None] + np.diff(times)[:, None] * fractions[None, :]).ravel()
    return np.concatenate([inner, times[-1:]])


def _refined_paths(
    problem: FormationProblem, paths, factor: int, indices: Sequence[int] | None = None
) -> list[np.ndarray]:
    """Paths ``(M, N, N)`` with ``factor - 1`` group-geodesic points inserted in every interval."""
    indices = range(len(paths)) if indices is None else indices
    result = []
    fractions = np.arange(factor) / factor
    for index, path in zip(indices, paths, strict=True):
        path = np.asarray(path)
        count = len(path) - 1
        inner = batch(problem.agents[index].group).interpolate(
            np.repeat(path[:-1], factor, axis=0), np.repeat(path[1:], factor, axis=0), np.tile(fractions, count)
        )
        result.append(np.concatenate([inner, path[-1:]]))
    return result


def pair_safety_distances(problem: FormationProblem) -> dict[tuple[int, int], float]:
    """The largest safety distance of each pair ``(i, j)`` with a barrier (0 for a barrier
    without one)."""
    distances: dict[tuple[int, int], float] = {}
    for item in problem.barrier_interactions:
        distance = float(getattr(item.potential, "safety_distance", 0.0))
        key = (item.first, item.second)
        distances[key] = max(distances.get(key, 0.0), distance)
    return distances


def _planned_detours(problem, times, order, sides, base, fixed, pair_sides, memo=None) -> Guess:
    """:func:`detour_guess` on the grid ``times`` as given (``memo``: see there)."""
    pair_sides = dict(pair_sides or {})
    base = base or geodesic_guess(problem, times)
    fixed = dict(fixed or {})
    base = Guess([fixed.get(index, path) for index, path in enumerate(base.configurations)], base.description)
    count = problem.size
    order = list(order) if order is not None else list(range(count - 1, -1, -1))
    order = [index for index in order if index not in fixed]
    sides = list(sides) if sides is not None else [1] * count
    positions = positions_of(problem, base.configurations)
    distances = pair_safety_distances(problem)
    placed: list[int] = list(fixed)
    planned = list(positions)
    for position, index in enumerate(order):
        if positions[index] is None:
            placed.append(index)
            continue
        key = None
        if memo is not None:
            prefix = tuple(order[: position + 1])
            members = set(prefix)
            key = (
                len(times),
                float(times[-1]),
                prefix,
                tuple(sides[member] for member in prefix),
                tuple(
                    sorted(
                        (pair, side) for pair, side in pair_sides.items() if pair[0] in members and pair[1] in members
                    )
                ),
            )
            if key in memo:
                # None: the agent kept its base path (identity marks it below).
                planned[index] = positions[index] if memo[key] is None else memo[key]
                placed.append(index)
                continue
        group = problem.agents[index].group
        others = [
            (
                planned[other],
                distances[tuple(sorted((index, other)))],
                pair_sides.get(tuple(sorted((index, other))), 0),
                winding_plane(group, problem.agents[other].group, positions[index], planned[other]),
            )
            for other in placed
            if tuple(sorted((index, other))) in distances and planned[other] is not None
        ]
        if others:
            on_sphere = isinstance(problem.agents[index].group, SO3)
            planned[index] = _clear_agent(positions[index], others, times, sides[index], on_sphere=on_sphere)
        if key is not None:
            memo[key] = None if planned[index] is positions[index] else planned[index]
        placed.append(index)
    configurations = [
        path
        if planned[index] is None or planned[index] is positions[index]
        else lift_positions(problem.agents[index].group, path, planned[index], times)
        for index, path in enumerate(base.configurations)
    ]
    label = "detour(order=" + ",".join(problem.agents[i].name for i in order) + ")"
    return Guess(configurations, label)


def roundabout_guess(
    problem: FormationProblem, times: np.ndarray, direction: int = 1, radius_fraction: float = 1.0
) -> Guess:
    """Every planar agent turns the same way around the team's centre (``direction`` ±1).

    Positions are interpolated in polar coordinates about the centroid of the starts and goals,
    with the angle unwrapped to go ``direction``-wise; a robust guess for swaps through a centre.
    """
    base = geodesic_guess(problem, times)
    positions = positions_of(problem, base.configurations)
    # Planar agents only: pointing directions or 3-D positions of other agents stay on their
    # geodesics (a team of SE(2) and SO(3) agents without barriers between the kinds).
    points = [p for p in positions if p is not None and p.shape[1] == 2]
    if not points:
        return Guess(base.configurations, "geodesic")
    centre = np.mean([np.vstack([p[0], p[-1]]) for p in points], axis=(0, 1))
    fractions = (times - times[0]) / (times[-1] - times[0])
    configurations = []
    for agent, path, position in zip(problem.agents, base.configurations, positions, strict=True):
        if position is None or position.shape[1] != 2:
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


def flipped_guess(
    problem: FormationProblem, times: np.ndarray, base: Guess, pair: tuple[int, int], distance: float
) -> Guess | None:
    """``base`` with the agents of ``pair`` moved to pass each other on the other side.

    In the plane the pair's winding is measured in (:func:`~lieswarm.numerics.windings.winding_plane`),
    at the inner knot where the pair comes closest, its relative position ``r = p_j − p_i`` has a
    lateral offset ``b n`` across the relative velocity ``v`` (``b >= 0``; for a head-on pass,
    ``b = 0``, ``n`` is the left normal of ``v``). The two agents move by opposite halves of a
    smooth bump (:func:`_bump`, a Gaussian under an envelope that holds start and goal; scaled
    down where the envelope would lift it above 1 away from the knot) that carries the offset to
    ``−max(b, CLEARANCE·distance) n``: the pair now passes on the other side. The Gaussian is at
    half its height ``CLEARANCE·distance / |v|`` from the peak (at least two intervals), so that
    the pair's relative motion along ``v`` clears ``distance`` while the bump rises and falls.
    Other agents do not move, and nothing guarantees that the guess stays inside the barriers'
    domain (the caller checks).

    Parameters
    ----------
    times
        ``(M,)`` knots of ``base``.
    base
        Configurations ``(M, n, n)`` per agent.
    pair
        ``(i, j)``, agent indices.
    distance
        The pair's safety distance.

    Returns
    -------
    Guess or None
        None when either agent's positions are not translations a guess can move (SO(3)
        pointing agents, custom groups with a position map of their own), the grid has fewer
        than three knots, or the pair does not move relative to each other at its closest
        approach (there is no side to pass on).
    """
    first, second = pair
    groups = [problem.agents[first].group, problem.agents[second].group]
    if len(times) < 3 or not all(group.positions_are_translations for group in groups):
        return None
    positions = positions_of(problem, base.configurations)
    plane = winding_plane(groups[0], groups[1], positions[first], positions[second])  # (2, dim)
    relative = (positions[second] - positions[first]) @ plane.T
    knot = 1 + int(np.argmin(np.linalg.norm(relative[1:-1], axis=1)))
    velocity = _velocities(relative, times)[knot]
    speed = float(np.linalg.norm(velocity))
    if speed <= 1e-9 * max(distance, 1.0) / (times[-1] - times[0]):
        return None
    along = velocity / speed
    lateral = relative[knot] - (relative[knot] @ along) * along
    offset = float(np.linalg.norm(lateral))
    normal = lateral / offset if offset > 1e-9 * max(distance, 1.0) else _perpendicular(along, 1)
    shift = -(offset + max(offset, CLEARANCE * distance)) * normal @ plane  # (dim,)
    # A Gaussian is at half its height sqrt(ln 2) widths from its peak.
    width = max(CLEARANCE * distance / speed / np.sqrt(np.log(2.0)), 2.0 * (times[1] - times[0]))
    profile = _bump(times, times[knot], width)
    bump = (profile / max(1.0, float(profile.max())))[:, None] * shift[None, :]
    configurations = list(base.configurations)
    for index, sign in ((first, -0.5), (second, 0.5)):
        configurations[index] = lift_positions(
            problem.agents[index].group, base.configurations[index], positions[index] + sign * bump, times
        )
    return Guess(configurations, f"{base.description}, {problem.pair_label(first, second)} flipped")


def rerouted_guess(
    problem: FormationProblem, times: np.ndarray, base: Guess, agent: int, mirror: bool = False
) -> Guess | None:
    """``base`` with one agent's path straightened, or its detour reflected to the other side.

    With ``q(t)`` the agent's position on its own path in :func:`geodesic_guess` and ``p(t)``
    its position in ``base``, the new positions are ``q`` (straightened: the agent goes through
    the others instead of around them) or ``2q − p`` (mirrored: its deviation from ``q``,
    lateral and in timing, reversed). Either changes the agent's side with every agent its
    detour passes at once, where a flip of one pair (:func:`flipped_guess`) may have to pass
    through dearer classes: on the 10-agent circle swap the cheapest class known is three pair
    flips of one agent from an optimum whose every single flip returns to it, and the
    relaxation (:func:`relaxed_guess`) of that agent straightened lands in it. Other agents do
    not move, and the guess is usually outside the barriers' domain (the caller relaxes it).

    Parameters
    ----------
    times
        ``(M,)`` knots of ``base``.
    base
        Configurations ``(M, n, n)`` per agent.
    agent
        The agent's index.
    mirror
        Reflect the deviation instead of removing it.

    Returns
    -------
    Guess or None
        None when the agent's positions are not translations that a guess can move (SO(3)
        pointing agents, custom groups with their own position map), when it starts and ends
        at one place (its straight path stands still: the mirror would send it out and back in
        reverse, and a sweep saw the straightened one only take a better flip's place), or when
        its path in ``base`` is already its straight one (to 1e-9 of the path's extent).
    """
    member = problem.agents[agent]
    if not member.group.positions_are_translations:
        return None
    positions = positions_of(problem, base.configurations)[agent]
    straight = member.group.positions(_straight_path(member, times))
    deviation = positions - straight
    extent = max(float(np.ptp(positions, axis=0).max()), float(np.ptp(straight, axis=0).max()), 1.0)
    if (
        float(np.linalg.norm(straight[-1] - straight[0])) <= 1e-9 * extent
        or float(np.abs(deviation).max()) <= 1e-9 * extent
    ):
        return None
    new_positions = straight - deviation if mirror else straight
    configurations = list(base.configurations)
    configurations[agent] = lift_positions(member.group, base.configurations[agent], new_positions, times)
    return Guess(configurations, f"{base.description}, {member.name} {'mirrored' if mirror else 'straightened'}")


#: The relaxation stops when L-BFGS's relative decrease of the surrogate falls below this
#: (scipy's default). The looser the guess, the more IPOPT iterations: the 50-agent circle swap
#: took 9 iterations from the guess at this tolerance (about 800 surrogate evaluations, 7 s),
#: 18 and a second round of pair rows at 1e-7, 29 at 1e-6 (330 evaluations).
RELAXATION_TOLERANCE = 2.2e-9
#: Below this fraction of d² the barrier is continued by its second-order Taylor polynomial in φ:
#: finite everywhere, so that L-BFGS's line search may try any step. The relaxed circle swaps of
#: 10-50 agents keep φ >= 0.36 d²; with weak barriers (σ/d² small against the kinetic scale, e.g.
#: σ = 1e-2) the minimum can lie in the continued region or outside the domain, and then the
#: domain check and the cost check of :func:`~lieswarm.solvers.direct.default_guess` decide.
RELAXATION_FLOOR = 0.05
#: Agents whose path in the base guess is shorter than this fraction of the smallest safety
#: distance stay where they are.
RELAXATION_STILL = 0.1
#: L-BFGS's iteration cap and memory (pairs of correction vectors). The 50-agent swap stops by
#: the tolerance after 500-800 evaluations. Memory 20 against scipy's 10: 493 against 627
#: evaluations on the 25-agent swap, 812 against 530 on the 50-agent one, minima 0.01 % apart
#: (no consistent winner; 40 stopped early on the 25-agent swap, 6 % higher).
RELAXATION_ITERATIONS = 2000
RELAXATION_MEMORY = 20


def relaxed_guess(
    problem: FormationProblem, times: np.ndarray, base: Guess, max_iterations: int = RELAXATION_ITERATIONS
) -> Guess | None:
    """``base`` with its positions moved to a minimum of the point-mass relaxation of the problem.

    The relaxation drops the kinematics: each agent's inner-knot positions ``p_k`` minimise

    .. math::  \\sum_i m_i \\sum_k \\frac{|p_{i,k+1} - p_{i,k}|^2}{2h} + \\text{the trapezoid rule of the barriers,}

    with ``m_i`` fitted so that the first term equals agent ``i``'s discrete energy along
    ``base`` (which its turning adds to), by L-BFGS from ``base``'s positions. The new positions
    are lifted back onto the group (:func:`lift_positions`: attitudes turn with the tangent,
    keeping their offset from it in ``base``, and start and goal stay). A crowded swap's
    roundabout shrinks into the tight vortex of its optimum: the 50-agent circle swap's guess
    costs about 9430 (the optimum 9418.9) against 19073 for the roundabout, and the solve takes
    9 IPOPT iterations instead of 96.

    Applies when every agent is on SE(2), or every agent on SE(3), and every interaction is
    lieswarm's collision barrier (then the relaxation's barrier is the problem's own). Agents
    whose path in ``base`` is shorter than :data:`RELAXATION_STILL` of the smallest safety
    distance stay where they are.

    Parameters
    ----------
    times
        ``(M,)``, a uniform grid over ``[0, T]``: the knots of ``base``.
    base
        Configurations ``(M, n, n)`` per agent.
    max_iterations
        L-BFGS iterations at most.

    Returns
    -------
    Guess or None
        None when the relaxation does not apply, or when the relaxed positions leave the
        barriers' domain at a knot (the caller keeps ``base``).
    """
    relaxation = PointMassRelaxation.of(problem, times, base)
    if relaxation is None:
        return None
    with one_blas_thread():
        result = scipy.optimize.minimize(
            relaxation.value_and_gradient,
            relaxation.initial,
            jac=True,
            method="L-BFGS-B",
            options={"maxiter": max_iterations, "maxcor": RELAXATION_MEMORY, "ftol": RELAXATION_TOLERANCE},
        )
    relaxed = relaxation.positions(result.x)
    configurations = [
        lift_positions(agent.group, path, relaxed[index], times) if relaxation.moving[index] else path
        for index, (agent, path) in enumerate(zip(problem.agents, base.configurations, strict=True))
    ]
    margins = guess_margins(problem, configurations)
    if not np.all(np.isfinite(margins)) or float(margins[:, 1:-1].min(initial=np.inf)) <= 0:
        return None
    return Guess(configurations, f"relaxed {base.description}")


def agent_energies(problem: FormationProblem, configurations: Sequence[np.ndarray], h: float) -> np.ndarray:
    """``(N,)``: each agent's ``sum h C(u_k)`` with the actuated part of ``log(g_k^{-1} g_{k+1}) / h``."""
    controls = controls_from_configurations(problem.agents, configurations, h)
    return np.array(
        [h * agent.energies(control).sum() for agent, control in zip(problem.agents, controls, strict=True)]
    )


@dataclass
class PointMassRelaxation:
    """The surrogate of :func:`relaxed_guess`, over the moving agents' inner-knot positions.

    Variables ``x``: coordinates first, ``(dim, moving agents, M - 2)`` raveled (so that each
    coordinate's arrays stay contiguous). :meth:`positions` gives every agent's ``(M, dim)``.
    """

    start: np.ndarray  # (dim, N, M): base positions
    moving: np.ndarray  # (N,) bool
    masses: np.ndarray  # (N,)
    h: float
    incidence: scipy.sparse.csr_matrix  # (pairs, N): +1 for the first agent, -1 for the second
    barrier: CollisionBarrier  # one barrier whose parameters are columns (pairs, 1)

    def __post_init__(self):
        # (moving agents, pairs): carries the pair forces onto the variables.
        self._gather = self.incidence[:, np.flatnonzero(self.moving)].T.tocsr()

    @classmethod
    def of(cls, problem: FormationProblem, times: np.ndarray, base: Guess) -> PointMassRelaxation | None:
        """The relaxation of ``base`` on ``times`` ``(M,)``, or None where it does not apply
        (see :func:`relaxed_guess`)."""
        times = np.asarray(times, dtype=float)
        if times.ndim != 1 or len(times) < 3:
            return None
        h = float(times[1] - times[0])
        if not np.allclose(np.diff(times), h, rtol=1e-9, atol=0.0):
            raise ValueError("times: expected a uniform grid (the knots of a transcription)")
        items = problem.interactions
        kinds = {type(agent.group) for agent in problem.agents}
        if not items or len(kinds) != 1 or kinds.pop() not in (SE2, SE3):
            return None
        if not all(is_collision_barrier(item.potential) for item in items):
            return None
        positions = np.stack(positions_of(problem, base.configurations))  # (N, M, dim)
        steps = np.diff(positions, axis=1)
        squares = np.square(steps).sum(axis=(1, 2)) / (2 * h)
        energies = agent_energies(problem, base.configurations, h)
        # An agent that hardly moves (it may turn on the spot) stays where it is: its fitted
        # mass would be its turning energy over a tiny |Δp|² (4e8 for a 90° turn while creeping
        # 1e-4 forward), which stalls L-BFGS for the whole team.
        shortest = min(float(item.potential.safety_distance) for item in items)
        moving = np.linalg.norm(steps, axis=2).sum(axis=1) > RELAXATION_STILL * shortest
        if not moving.any():
            return None
        masses = np.where(moving, energies / np.where(moving, squares, 1.0), 0.0)
        rows = np.arange(len(items))
        incidence = scipy.sparse.csr_matrix(
            (
                np.r_[np.ones(len(items)), -np.ones(len(items))],
                (np.r_[rows, rows], [item.first for item in items] + [item.second for item in items]),
            ),
            shape=(len(items), problem.size),
        )
        fields = items[0].potential.parameter_fields
        barrier = items[0].potential.substitute(
            [np.array([[float(getattr(item.potential, name))] for item in items]) for name in fields]
        )
        return cls(np.ascontiguousarray(np.moveaxis(positions, 2, 0)), moving, masses, h, incidence, barrier)

    @property
    def initial(self) -> np.ndarray:
        """``x`` of the base guess's positions."""
        return self.start[:, self.moving, 1:-1].ravel()

    def _place(self, x: np.ndarray) -> np.ndarray:
        current = self.start.copy()
        dimension, _, count = current.shape
        current[:, self.moving, 1:-1] = x.reshape(dimension, int(self.moving.sum()), count - 2)
        return current

    def positions(self, x: np.ndarray) -> np.ndarray:
        """Every agent's positions ``(N, M, dim)`` at ``x``."""
        return np.moveaxis(self._place(x), 0, 2)

    def value_and_gradient(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """The surrogate's value and its gradient (shaped like ``x``) at ``x``."""
        current = self._place(x)
        dimension, _, count = current.shape
        h = self.h
        steps = np.diff(current[:, self.moving], axis=2)
        momentum = self.masses[None, self.moving, None] / h * steps
        total = 0.5 * float((momentum * steps).sum())
        gradient = np.zeros((dimension, int(self.moving.sum()), count))
        gradient[:, :, 1:] += momentum
        gradient[:, :, :-1] -= momentum
        weights = np.full(count, h)
        weights[[0, -1]] = 0.5 * h
        relative = [self.incidence @ current[axis] for axis in range(dimension)]
        margin = self.barrier.margin_of_squares(sum(part * part for part in relative))
        clipped = np.maximum(margin, RELAXATION_FLOOR * self.barrier.safety_distance**2)
        below = margin - clipped
        # Below the floor, the second-order Taylor polynomial of V in φ about the floor.
        values, slopes, curvatures = self.barrier.slopes_of_margin(clipped)
        total += float((weights * (values + below * (slopes + 0.5 * curvatures * below))).sum())
        coefficient = 2 * weights * (slopes + curvatures * below)
        for axis in range(dimension):
            gradient[axis] += self._gather @ (coefficient * relative[axis])
        return total, gradient[:, :, 1:-1].ravel()
