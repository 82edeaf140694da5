"""Moves of a motion into a neighbouring class: one pair flipped, or one agent rerouted.

The exploration's polish makes these moves on the optima themselves
(:mod:`lieswarm.explore.search`); neither keeps the guess inside the barriers' domain.
"""

from __future__ import annotations

import numpy as np

from lieswarm.guesses.guess import CLEARANCE, Guess, positions_of
from lieswarm.guesses.paths import lift_positions, perpendicular, straight_path, velocities
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.windings import winding_plane

__all__ = ["flipped_guess", "rerouted_guess"]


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


def _bump(times: np.ndarray, center: float, width: float) -> np.ndarray:
    """A smooth bump equal to 1 at ``center``, 0 with zero slope at both ends."""
    start, end = times[0], times[-1]
    envelope = ((times - start) * (end - times)) ** 2
    peak = ((center - start) * (end - center)) ** 2
    if peak <= 0:
        return np.zeros_like(times)
    gaussian = np.exp(-(((times - center) / width) ** 2))
    return gaussian * envelope / peak
