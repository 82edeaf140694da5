"""Detour guesses: agents planned one at a time, each clearing the agents placed before it.

Geodesics of a team often collide (a circle swap sends everyone through the centre), so
:func:`detour_guess` plans agents one at a time, in a priority order, and moves each one along
and across its base path, by a dynamic program over local offsets, around the agents already
placed; the result is lifted back onto the group (:func:`~lieswarm.guesses.lift_positions`).

Everything here is deterministic: the order and the default side of each detour fix the result,
which is how symmetric scenarios (where every agent would meet at the centre) are broken.
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lieswarm import runtime
from lieswarm.groups import SO3
from lieswarm.groups.batched import batch
from lieswarm.guesses.guess import (
    CLEARANCE,
    OBSTACLE_CLEARANCE,
    Guess,
    ball_terms,
    inside_domain,
    pair_safety_distances,
    positions_of,
)
from lieswarm.guesses.paths import geodesic_guess, lift_positions, perpendicular, units, velocities
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.windings import obstacle_plane, winding_plane

__all__ = ["CLEARING_WORK_PER_CALL", "CLEARING_WORK_PER_STEP", "PLANNING_INTERVALS", "detour_guess"]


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
    """Geodesics with lateral detours, planned one agent at a time, around the agents placed
    before and around the obstacles (:func:`~lieswarm.guesses.ball_terms`).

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
        planned, it must pass the other on that side (see :func:`_clear_agent`). A key
        ``(i, N + o)`` (``N`` agents) asks agent ``i`` to pass obstacle ``o`` on that side, the
        sign of ``Δv × Δ`` with ``Δ = c_o − p_i`` as for a pair whose partner stands at the
        centre (+1: the agent goes round the obstacle's left, as seen along its way).
    memo
        A dict kept by the caller across calls for one problem (and ``base`` and ``fixed``
        left at their defaults): an agent's detour depends only on the agents planned before
        it, their sides and the pair sides among them, so a call that shares that prefix
        with an earlier one reuses its plans. The guesses are the same as without it.

    Every agent clears every obstacle with a centre that acts on it
    (:func:`~lieswarm.guesses.ball_terms`) by :data:`~lieswarm.guesses.OBSTACLE_CLEARANCE`
    radii inside the horizon (relaxed towards one radius at both ends, as for the pairs), on
    the side its path is nearer to unless ``pair_sides`` says.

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
#: The work one pass of clearing an agent charges to :func:`lieswarm.runtime.work` (modelled
#: seconds): per pass, and per grid interval per agent it clears. Fitted on 2051 passes of the
#: optima benchmark's crossings and circle swaps (2 cores, 2026-12-20) by a planner that took
#: 1.8-2x the time of today's, which gives the same passes: the charge is kept, so that the
#: priced search stops at the same guess whatever the planner's speed, and a pass now takes
#: about half the time it is charged.
CLEARING_WORK_PER_CALL = 6.4e-3
CLEARING_WORK_PER_STEP = 1.4e-4


def _planned_detours(problem, times, order, sides, base, fixed, pair_sides, memo=None) -> Guess:
    """:func:`detour_guess` on the grid ``times`` as given (``memo``: see there)."""
    pair_sides = dict(pair_sides or {})
    base = base or _geodesics(problem, times, memo)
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
    balls = _ball_entries(problem, positions, times, pair_sides)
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
                        (pair, side)
                        for pair, side in pair_sides.items()
                        if pair[0] in members and (pair[1] in members or pair[1] >= count)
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
        others += balls.get(index, [])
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


def _ball_entries(problem: FormationProblem, positions, times: np.ndarray, sides: dict) -> dict[int, list[tuple]]:
    """Per agent, the entries of :func:`_clear_agent` for the obstacles it must clear: the
    centre standing still ``(M, dim)``, the radius, the side asked for in ``sides`` (key
    ``(i, N + o)``, 0 when none), the winding plane and the clearance profile
    (:func:`_required_clearance` with :data:`~lieswarm.guesses.OBSTACLE_CLEARANCE`)."""
    entries: dict[int, list[tuple]] = {}
    for term in ball_terms(problem):
        index = term.agent
        if positions[index] is None:
            continue
        center = np.repeat(np.asarray(term.potential.center, dtype=float)[None, :], len(times), axis=0)
        radius = float(term.potential.radius)
        group = problem.agents[index].group
        plane = obstacle_plane(group, center[0])
        side = sides.get((index, problem.size + term.obstacle), 0)
        clearance = _required_clearance(times, radius, OBSTACLE_CLEARANCE)
        entries.setdefault(index, []).append((center, radius, side, plane, clearance))
    return entries


def _geodesics(problem: FormationProblem, times: np.ndarray, memo: dict | None) -> Guess:
    """:func:`~lieswarm.guesses.geodesic_guess` on ``times``, kept in ``memo`` (when given) for
    the next plan on the same grid: the exploration plans dozens of detours from the same
    geodesics, and building them (drive paths, group geodesics) cost 9 % of its time."""
    if memo is None:
        return geodesic_guess(problem, times)
    key = ("geodesics", len(times), float(times[0]), float(times[-1]))
    if key not in memo:
        memo[key] = geodesic_guess(problem, times)
    kept = memo[key]
    # Copies: a caller may change a guess's paths in place, and the memo must not see it.
    return Guess([np.array(path) for path in kept.configurations], kept.description)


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
    A fifth element, a clearance profile ``(M,)``, replaces :func:`_required_clearance`'s
    (an obstacle's: its centre is the "other path", standing still).
    """
    others = _within_reach(positions, others)
    if not others:
        return positions
    sided = [index for index, entry in enumerate(others) if len(entry) > 2 and entry[2]]
    # Keep as many of the requested sides as can be met: all of them, then every subset with
    # one fewer, and so on (few sided entries in practice: the conflicting pairs of one agent).
    for size in range(len(sided), -1, -1):
        for kept in itertools.combinations(sided, size):
            trial = [entry if index in kept else _unsided(entry) for index, entry in enumerate(others)]
            result = _clear_agent_once(positions, trial, times, default_side, cross_offsets, along_offsets, on_sphere)
            if result is not positions:
                return result
        if len(sided) > 4:
            break  # too many combinations: fall back to no sides at once
    return _clear_agent_once(
        positions, [_unsided(entry) for entry in others], times, default_side, cross_offsets, along_offsets, on_sphere
    )


def _within_reach(positions: np.ndarray, others: list[tuple]) -> list[tuple]:
    """``others`` without the obstacles (entries with a clearance profile) farther from the path
    than the widest offsets of :func:`_clear_agent_once` reach: they constrain nothing, and an
    agent whose obstacles are all far keeps its path without a dynamic program."""
    if not others:
        return others
    length = float(np.sum(np.linalg.norm(np.diff(positions, axis=0), axis=1)))
    largest = max(entry[1] for entry in others)
    reach = 2.0 * (max(3.0 * largest, 0.5 * length) + max(2.0 * largest, 0.2 * length))
    return [
        entry
        for entry in others
        if len(entry) < 5 or np.min(np.linalg.norm(entry[0] - positions, axis=1)) <= reach + float(entry[4].max())
    ]


def _unsided(entry: tuple) -> tuple:
    """An entry of :func:`_clear_agent` without its side (its plane and clearance profile kept)."""
    return (entry[0], entry[1], 0, *entry[3:]) if len(entry) > 2 else entry


def _clear_agent_once(positions, others, times, default_side, cross_offsets, along_offsets, on_sphere):
    """One dynamic-programming pass of :func:`_clear_agent`."""
    count = len(times)
    runtime.charge(CLEARING_WORK_PER_CALL + CLEARING_WORK_PER_STEP * (count - 1) * len(others))
    length = float(np.sum(np.linalg.norm(np.diff(positions, axis=0), axis=1)))
    largest = max(entry[1] for entry in others)
    # Moves between knots stay under half a safety distance of the other agents (so as not to
    # jump across one); an obstacle alone allows half its radius.
    pace = max((entry[1] for entry in others if len(entry) < 5), default=largest)
    tangents, normals = _frames(positions, times, on_sphere)
    constraints = [_constraint(entry, positions, times, tangents, normals) for entry in others]
    # Lateral detours first (they keep the timing); along-track offsets only when needed.
    attempts = [(1.0, 1), (1.0, along_offsets), (2.0, along_offsets)]
    for scale, along_count in attempts:
        along_offsets = along_count
        cross_reach = scale * max(3.0 * largest, 0.5 * length)
        along_reach = scale * max(2.0 * largest, 0.2 * length) if along_count > 1 else 0.0
        cross = np.linspace(-cross_reach, cross_reach, cross_offsets)
        along = np.linspace(-along_reach, along_reach, along_offsets) if along_count > 1 else np.zeros(1)
        feasible = np.ones((count, along_offsets, cross_offsets), dtype=bool)
        for constraint in constraints:
            if constraint.nearest > cross_reach + along_reach + constraint.widest:
                continue
            gaps = (
                (along[None, :, None] - constraint.a[:, None, None]) ** 2
                + (cross[None, None, :] - constraint.b[:, None, None]) ** 2
                + constraint.rest[:, None, None]
            )
            feasible &= gaps >= (constraint.required**2)[:, None, None]
            if constraint.side_terms is not None:
                near, offset, along_rate, cross_rate = constraint.side_terms
                value = (
                    offset[:, None, None]
                    - along[None, :, None] * along_rate[:, None, None]
                    - cross[None, None, :] * cross_rate[:, None, None]
                )
                feasible &= ~(near[:, None, None] & (constraint.side * value < 0))
        chosen = _cheapest_offsets(feasible, along, cross, pace, default_side)
        if chosen is not None:
            chosen_r, chosen_s = chosen
            return positions + along[chosen_r][:, None] * tangents + cross[chosen_s][:, None] * normals
    return positions


@dataclass(frozen=True)
class _Constraint:
    """One other path (or obstacle) of :func:`_clear_agent_once` in the agent's moving frame:
    the parts of its clearance test that do not depend on the grid of offsets."""

    a: np.ndarray  # (M,) the other's offset along the tangent
    b: np.ndarray  # (M,) and along the normal
    rest: np.ndarray  # (M,) the squared distance out of the tangent-normal plane
    required: np.ndarray  # (M,) the clearance at each knot
    nearest: float
    widest: float
    side: int
    #: With a side: the knots near the other path, and the side test's value and its rates of
    #: change with the along and cross offsets (``None`` without a side or without drift).
    side_terms: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None


def _constraint(entry: tuple, positions, times, tangents, normals) -> _Constraint:
    """The :class:`_Constraint` of one entry of :func:`_clear_agent`'s ``others``."""
    count = len(times)
    other, distance = entry[0], entry[1]
    side = entry[2] if len(entry) > 2 else 0
    required = entry[4] if len(entry) > 4 else _required_clearance(times, distance)
    relative = other - positions
    a = np.einsum("kd,kd->k", relative, tangents)
    b = np.einsum("kd,kd->k", relative, normals)
    rest = np.maximum(np.einsum("kd,kd->k", relative, relative) - a**2 - b**2, 0.0)
    distances = np.linalg.norm(relative, axis=1)
    terms = None
    if side:
        # The class of the pair is the side of the origin that the relative path
        # Δ(t) = p_other - p passes in the pair's winding plane (lieswarm.numerics.windings:
        # the plane itself in 2-D, x-y for SE(3), normal to the mean pointing for
        # SO(3)): the sign of Δv × Δ there, near the closest approach.
        plane = entry[3] if len(entry) > 3 else np.eye(positions.shape[1])[:2]
        closest = int(np.clip(np.argmin(distances), 1, count - 2))
        drift = plane @ (relative[closest + 1] - relative[closest - 1]) / (times[closest + 1] - times[closest - 1])
        if np.linalg.norm(drift) > 1e-6:
            near = distances < 2.0 * float(required.max())
            near[0] = near[-1] = False

            def cross2(u, v):
                return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

            terms = (
                near,
                cross2(drift, relative @ plane.T),
                cross2(drift, tangents @ plane.T),
                cross2(drift, normals @ plane.T),
            )
    return _Constraint(a, b, rest, required, float(distances.min()), float(required.max()), side, terms)


def _cheapest_offsets(
    feasible: np.ndarray, along: np.ndarray, cross: np.ndarray, largest: float, default_side: int
) -> tuple[np.ndarray, np.ndarray] | None:
    """The dynamic program of :func:`_clear_agent_once` over the feasible offsets.

    ``feasible`` ``(M, along, cross)`` marks the offsets ``(along[i], cross[j])`` that clear
    every other path at each knot (the first and last knots are reset to the centre, no
    offset). Returns the offset indices ``(M,)`` and ``(M,)`` of the cheapest sequence from the
    centre to the centre, moving at most half of ``largest`` per knot, or None when none is
    feasible.
    """
    count, along_offsets, cross_offsets = feasible.shape
    if not feasible[1:-1].any(axis=(1, 2)).all():  # a knot between the ends that nothing clears
        return None
    along_step = along[1] - along[0] if len(along) > 1 else 1.0
    cross_step = cross[1] - cross[0]
    centre = (along_offsets // 2, cross_offsets // 2)
    feasible[0] = False
    feasible[0][centre] = True
    feasible[-1] = False
    feasible[-1][centre] = True
    reach_along = max(1, int(np.floor(0.5 * largest / along_step))) if len(along) > 1 else 0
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
    cross_pass = _min_plus(cross_offsets, cross_shifts, cross_step, scale)
    along_pass = _min_plus(along_offsets, along_shifts, along_step, scale) if along_offsets > 1 else None
    for k in range(1, count):
        partial, back_cross[k] = cross_pass(cost)
        if along_pass is not None:  # lateral offsets only: no shift along, nothing to minimise
            partial, back_along[k] = along_pass(partial.T)
            partial = partial.T
        cost = np.where(feasible[k], partial + size, np.inf)
        if k < count - 1 and not np.isfinite(cost).any():  # no sequence reaches this knot
            return None
    if not np.isfinite(cost[centre]):
        return None
    chosen_r, chosen_s = np.zeros(count, dtype=int), np.zeros(count, dtype=int)
    chosen_r[-1], chosen_s[-1] = centre
    for k in range(count - 1, 0, -1):
        i = int(back_along[k, chosen_s[k], chosen_r[k]])
        j = int(back_cross[k, chosen_r[k] - i, chosen_s[k]])
        chosen_r[k - 1], chosen_s[k - 1] = chosen_r[k] - i, chosen_s[k] - j
    return chosen_r, chosen_s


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


@functools.lru_cache(maxsize=64)
def _min_plus(size: int, shifts: range, step: float, scale: float) -> _MinPlus:
    """A :class:`_MinPlus` pass, built once per grid and reach (the planner's grids repeat)."""
    return _MinPlus(size, shifts, step, scale)


def _required_clearance(times: np.ndarray, distance: float, clearance: float = CLEARANCE) -> np.ndarray:
    """Clearance demanded at each knot: ``clearance``·d inside, relaxed towards d at both ends
    (where start and goal, valid but possibly close, fix the positions)."""
    fraction = (times - times[0]) / (times[-1] - times[0])
    ramp = np.minimum(1.0, 4.0 * np.minimum(fraction, 1.0 - fraction))
    return distance * (1.02 + (clearance - 1.02) * ramp)


def _frames(positions: np.ndarray, times: np.ndarray, on_sphere: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Unit tangent and normal of the path at every knot (the normal is the left one in 2-D).

    On the unit sphere (SO(3) pointing directions) the normal is tangent to the sphere,
    ``p × t``: a detour along it changes the pointing direction, where a radial one would not.
    """
    velocity = velocities(positions, times)
    chord = positions[-1] - positions[0]
    fallback = chord if np.linalg.norm(chord) > 1e-9 else np.eye(positions.shape[1])[0]
    speeds = np.linalg.norm(velocity, axis=1)
    still = speeds <= 1e-9 * max(1.0, np.linalg.norm(fallback))
    directions = np.where(still[:, None], fallback, velocity)
    tangents = units(directions)
    if positions.shape[1] == 2:  # the left normal, as perpendicular(direction, 1)
        planar = np.stack([-tangents[:, 1], tangents[:, 0]], axis=1)
        return tangents, planar
    normals = np.array([perpendicular(direction, 1) for direction in directions])
    if on_sphere:
        radial = units(np.cross(positions, directions))
        normals = np.where(np.linalg.norm(radial, axis=1)[:, None] > 0, radial, normals)
    return tangents, normals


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
