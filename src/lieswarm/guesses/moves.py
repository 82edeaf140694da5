"""Moves of a motion into a neighbouring class: one pair flipped, one agent rerouted, or one
agent turned the other way.

The exploration's polish makes these moves on the optima themselves
(:mod:`lieswarm.explore.search`); neither keeps the guess inside the barriers' domain.
"""

from __future__ import annotations

import numpy as np

from lieswarm.guesses.guess import CLEARANCE, OBSTACLE_CLEARANCE, Guess, positions_of
from lieswarm.guesses.paths import lift_positions, perpendicular, straight_path, velocities
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.windings import obstacle_plane, quaternion_lift, winding_plane

__all__ = ["flipped_guess", "rerouted_guess", "turned_guess"]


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
        ``(i, j)``, agent indices; or ``(i, N + o)``, agent ``i`` and obstacle ``o`` of a
        problem of ``N`` agents (a side item of :mod:`lieswarm.explore.patterns`): the agent
        alone makes the whole move around the centre, to
        :data:`~lieswarm.guesses.OBSTACLE_CLEARANCE` radii.
    distance
        The pair's safety distance (not used for an obstacle).

    Returns
    -------
    Guess or None
        None when either agent's positions are not translations a guess can move (SO(3)
        pointing agents, custom groups with a position map of their own), the grid has fewer
        than three knots, or the pair does not move relative to each other at its closest
        approach (there is no side to pass on).
    """
    first, second = pair
    positions = positions_of(problem, base.configurations)
    obstacle = second >= problem.size
    if obstacle:
        # An agent and an obstacle: the partner stands at the centre, and the agent makes the
        # whole move around it.
        potential = problem.obstacles[second - problem.size].potential
        groups = [problem.agents[first].group] * 2
        positions = [*positions[: problem.size], np.repeat(np.asarray(potential.center)[None, :], len(times), axis=0)]
        second, distance = problem.size, OBSTACLE_CLEARANCE / CLEARANCE * float(potential.radius)
    else:
        groups = [problem.agents[first].group, problem.agents[second].group]
    if len(times) < 3 or not all(group.positions_are_translations for group in groups):
        return None
    plane = (
        obstacle_plane(groups[0], positions[second][0])
        if obstacle
        else winding_plane(groups[0], groups[1], positions[first], positions[second])
    )  # (2, dim)
    relative = (positions[second] - positions[first]) @ plane.T
    knot = 1 + int(np.argmin(np.linalg.norm(relative[1:-1], axis=1)))
    velocity = velocities(relative, times)[knot]
    speed = float(np.linalg.norm(velocity))
    if speed <= 1e-9 * max(distance, 1.0) / (times[-1] - times[0]):
        return None
    along = velocity / speed
    lateral = relative[knot] - (relative[knot] @ along) * along
    offset = float(np.linalg.norm(lateral))
    normal = lateral / offset if offset > 1e-9 * max(distance, 1.0) else perpendicular(along, 1)
    shift = -(offset + max(offset, CLEARANCE * distance)) * normal @ plane  # (dim,)
    # A Gaussian is at half its height sqrt(ln 2) widths from its peak.
    width = max(CLEARANCE * distance / speed / np.sqrt(np.log(2.0)), 2.0 * (times[1] - times[0]))
    profile = _bump(times, times[knot], width)
    bump = (profile / max(1.0, float(profile.max())))[:, None] * shift[None, :]
    configurations = list(base.configurations)
    for index, sign in ((first, -1.0),) if obstacle else ((first, -0.5), (second, 0.5)):
        configurations[index] = lift_positions(
            problem.agents[index].group, base.configurations[index], positions[index] + sign * bump, times
        )
    label = f"{problem.agents[first].name}@{problem.obstacles[pair[1] - problem.size].name}" if obstacle else None
    return Guess(configurations, f"{base.description}, {label or problem.pair_label(first, second)} flipped")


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
    times, base
        As for :func:`flipped_guess`.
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
        reverse), or when
        its path in ``base`` is already its straight one (to 1e-9 of the path's extent).
    """
    member = problem.agents[agent]
    if not member.group.positions_are_translations:
        return None
    positions = positions_of(problem, base.configurations)[agent]
    straight = member.group.positions(straight_path(member, times))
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


def turned_guess(
    problem: FormationProblem, times: np.ndarray, base: Guess, agent: int, direction: int | None = None
) -> Guess | None:
    """``base`` with one agent's rotation turned once more round: its rotation class
    (:func:`~lieswarm.numerics.windings.rotation_classes`) changes by one.

    The agent's configurations ``g(t)`` become ``g(t) exp(2π d s(t) â)``, a rotation in its body
    frame by ``2π d s(t)`` about the axis ``a`` of its motion's own net turn, with the ramp
    ``s(τ) = τ − sin(2πτ) / 2π`` (``τ = t / T``: 0 to 1, level at both ends) and ``d = ±1``.
    Positions do not change (the guess stays inside the barriers' domain where ``base`` is),
    nor do start and goal, since a whole turn ends where it starts. On SE(2) ``a`` is the plane's
    normal: the heading becomes ``θ(t) + 2π d s(t)`` and the class moves by ``d``. On SO(3) and
    SE(3) (rotation block) ``a`` is the axis of ``q(0)⁻¹ q(T) = (cos φ/2, sin φ/2 a)``,
    ``φ ∈ [0, 2π]``, with ``q`` the motion's quaternion lift: a whole turn negates the lift's end
    (``exp`` of a 2π rotation is the quaternion −1), and the motion's net turn ``φ`` becomes
    ``φ + 2π d`` about ``a`` (from the short way ``θ`` to the long way ``θ − 2π`` for ``d = −1``).

    Parameters
    ----------
    times, base
        As for :func:`flipped_guess`.
    agent
        The agent's index.
    direction
        ``d``: +1 counterclockwise about ``a``, −1 clockwise; None (default) turns the agent the
        other way, against its motion's net turn (SE(2): ``d = −sign(Δθ_path)``, +1 when the
        heading ends where it started; SO(3), SE(3): ``d = −1``).

    Returns
    -------
    Guess or None
        None for other groups than SE(2), SO(3) and SE(3), grids of fewer than three knots, and
        rotations whose net turn has no axis (``|sin φ/2| < 1e-6``: the agent ends at its start
        rotation, and its long way is a whole turn about any axis).
    """
    member = problem.agents[agent]
    name = member.group.name
    if len(times) < 3 or name not in ("SE2", "SO3", "SE3"):
        return None
    path = np.asarray(base.configurations[agent], dtype=float)
    if name == "SE2":
        net = float(np.sum(np.diff(np.unwrap(np.arctan2(path[:, 1, 0], path[:, 0, 0])))))
        axis = np.array([0.0, 0.0, 1.0])
        sense = direction if direction is not None else (-1 if net > 0 else 1)
    else:
        lift = quaternion_lift(path[:, :3, :3])
        relative = _quaternion_product(lift[0] * np.array([1.0, -1.0, -1.0, -1.0]), lift[-1])
        size = float(np.linalg.norm(relative[1:]))
        if size < 1e-6:
            return None
        axis = relative[1:] / size
        sense = direction if direction is not None else -1
    if sense not in (-1, 1):
        raise ValueError(f"direction: expected +1 or -1, got {direction!r}")
    fraction = (times - times[0]) / (times[-1] - times[0])
    angles = 2 * np.pi * sense * (fraction - np.sin(2 * np.pi * fraction) / (2 * np.pi))
    turns = np.array([_rotation(axis * angle) for angle in angles])  # (M, 3, 3)
    size = path.shape[1]
    extra = np.tile(np.eye(size), (len(times), 1, 1))
    if name == "SE2":
        extra[:, :2, :2] = turns[:, :2, :2]
    else:
        extra[:, :3, :3] = turns
    configurations = list(base.configurations)
    configurations[agent] = path @ extra
    way = "the other way" if direction is None else f"once round {'+' if sense > 0 else '-'}"
    return Guess(configurations, f"{base.description}, {member.name} turned {way}")


def _rotation(vector: np.ndarray) -> np.ndarray:
    """Rodrigues' formula: the rotation ``(3, 3)`` by ``|vector|`` about ``vector``."""
    angle = float(np.linalg.norm(vector))
    if angle == 0.0:
        return np.eye(3)
    x, y, z = vector / angle
    hat = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + np.sin(angle) * hat + (1.0 - np.cos(angle)) * hat @ hat


def _quaternion_product(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """The Hamilton product of quaternions ``[w, x, y, z]``."""
    w1, v1 = first[0], first[1:]
    w2, v2 = second[0], second[1:]
    return np.concatenate([[w1 * w2 - v1 @ v2], w1 * v2 + w2 * v1 + np.cross(v1, v2)])


def _bump(times: np.ndarray, center: float, width: float) -> np.ndarray:
    """A smooth bump equal to 1 at ``center``, 0 with zero slope at both ends."""
    start, end = times[0], times[-1]
    envelope = ((times - start) * (end - times)) ** 2
    peak = ((center - start) * (end - center)) ** 2
    if peak <= 0:
        return np.zeros_like(times)
    gaussian = np.exp(-(((times - center) / width) ** 2))
    return gaussian * envelope / peak
