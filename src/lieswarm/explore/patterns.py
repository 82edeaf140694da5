"""Side patterns: which side each conflicting pair passes on, and the orders the detours are planned in.

A side assignment gives each conflicting pair (:func:`~lieswarm.guesses.conflicting_pairs`) a
side ±1, the sign of ``Δv × Δ`` at its closest approach in the pair's winding plane
(:func:`solution_sides`): the two signs are the pair's two winding classes. The functions here
choose the assignments an exploration seeds from, in order of price where they are too many to
enumerate (:func:`natural_sides`, :func:`ranked_patterns`).

An agent near an obstacle's way (:func:`~lieswarm.guesses.conflicting_obstacles`) is a side
item too, ``(i, N + o)`` for agent ``i`` and obstacle ``o`` of a problem of ``N`` agents: a
pair whose partner stands at the obstacle's centre (:func:`side_relative`), with the same two
sides; the functions here take both kinds alike.
"""

from __future__ import annotations

import heapq
import itertools

import numpy as np

from lieswarm.guesses import CLEARANCE, OBSTACLE_CLEARANCE, geodesic_guess, pair_safety_distances, positions_of
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.windings import obstacle_plane, winding_plane

__all__ = [
    "cheapest_flips",
    "filler_patterns",
    "item_label",
    "natural_sides",
    "pairs_by_closeness",
    "planning_orders",
    "ranked_patterns",
    "required_pairs",
    "side_patterns",
    "side_relative",
    "solution_sides",
]


def side_relative(problem: FormationProblem, positions, item: tuple[int, int]) -> np.ndarray:
    """``Δ`` ``(M, 2)`` of a side item on its winding plane: ``p_j − p_i`` for a pair ``(i, j)``
    (:func:`~lieswarm.numerics.windings.winding_plane`), ``c_o − p_i`` for an agent and an obstacle
    ``(i, N + o)`` (:func:`~lieswarm.numerics.windings.obstacle_plane`); ``positions`` ``(M, d)``
    per agent."""
    first, second = item
    group_i, p_i = problem.agents[first].group, positions[first]
    if second >= problem.size:
        center = np.asarray(problem.obstacles[second - problem.size].potential.center, dtype=float)
        return (center[None, :] - p_i) @ obstacle_plane(group_i, center).T
    group_j, p_j = problem.agents[second].group, positions[second]
    return (p_j - p_i) @ winding_plane(group_i, group_j, p_i, p_j).T


def item_label(problem: FormationProblem, item: tuple[int, int]) -> str:
    """``"a-b"`` for a pair, ``"agent@obstacle"`` for an agent and an obstacle."""
    first, second = item
    if second < problem.size:
        return problem.pair_label(first, second)
    return f"{problem.agents[first].name}@{problem.obstacles[second - problem.size].name}"


def _clearance(problem: FormationProblem, item: tuple[int, int], distances: dict) -> float:
    """The clearance the detours keep for a side item: CLEARANCE safety distances for a pair,
    OBSTACLE_CLEARANCE radii for an obstacle."""
    second = item[1]
    if second < problem.size:
        return CLEARANCE * (distances.get(item) or 1.0)
    return OBSTACLE_CLEARANCE * float(problem.obstacles[second - problem.size].potential.radius)


def natural_sides(problem: FormationProblem, pairs: list[tuple[int, int]]) -> tuple[dict, dict]:
    """The side each pair passes on along the geodesics, and what passing on the other costs.

    Returns ``(sides, penalties)``: ``sides[pair]`` is the side (±1, as in
    :func:`solution_sides`) on which the pair's unobstructed motions pass each other, and
    ``penalties[pair]`` the extra squared relative displacement that passing on the other
    side needs. With ``m`` the geodesics' closest distance and ``D`` the clearance the detours
    keep (:data:`lieswarm.guesses.CLEARANCE` safety distances), the natural side needs the
    relative path moved by ``max(0, D - m)`` and the other by ``D + m``; a detour's energy
    grows with the square of its displacement. A head-on pair (``m`` below 1e-6 D: no side
    is natural, e.g. a symmetric swap) is given side +1 and penalty 0; :func:`side_patterns`
    draws its side at random (seeded) instead.
    """
    times = np.linspace(0.0, problem.horizon, 201)
    configurations = geodesic_guess(problem, times).configurations
    sides = solution_sides(problem, configurations, pairs)
    positions = positions_of(problem, configurations)
    distances = pair_safety_distances(problem)
    penalties = {}
    for first, second in pairs:
        # The side lives in the pair's winding plane, so the miss is measured there too, and
        # between the samples (two agents on one line may meet between two of them).
        miss = _closest_to_origin(side_relative(problem, positions, (first, second)))
        clearance = _clearance(problem, (first, second), distances)
        # Rounded to 6 digits, as in pairs_by_closeness: mirror-image pairs must rank in pair order,
        # not by their last digits.
        penalties[(first, second)] = float(f"{(clearance + miss) ** 2 - max(0.0, clearance - miss) ** 2:.6g}")
        if miss < 1e-6 * clearance:
            sides[(first, second)], penalties[(first, second)] = 1, 0.0
    return sides, penalties


def _closest_to_origin(path: np.ndarray) -> float:
    """The smallest distance from the origin to the polyline ``path`` ``(M, 2)``."""
    start, step = path[:-1], np.diff(path, axis=0)
    lengths = np.einsum("kd,kd->k", step, step)
    fraction = np.clip(-np.einsum("kd,kd->k", start, step) / np.where(lengths > 0, lengths, 1.0), 0.0, 1.0)
    return float(np.min(np.linalg.norm(start + fraction[:, None] * step, axis=1)))


def cheapest_flips(penalties: dict, count: int) -> list[tuple]:
    """The ``count`` sets of pairs with the smallest total penalty, cheapest first (the empty
    set first; equal totals in the order of the sorted penalties): a best-first enumeration."""
    ordered = sorted(penalties, key=lambda pair: penalties[pair])
    values = [penalties[pair] for pair in ordered]
    # Each subset (indices into `ordered`, increasing) has two successors: its last index moved
    # one on, or the next index appended. Every subset is reached exactly once, by totals that
    # never decrease.
    heap = [(0.0, ())]
    result = []
    while heap and len(result) < count:
        total, chosen = heapq.heappop(heap)
        result.append(tuple(ordered[index] for index in chosen))
        last = chosen[-1] if chosen else -1
        if last + 1 < len(ordered):
            heapq.heappush(heap, (total + values[last + 1], (*chosen, last + 1)))
            if chosen:
                heapq.heappush(heap, (total - values[last] + values[last + 1], (*chosen[:-1], last + 1)))
    return result


def ranked_patterns(
    pairs: list[tuple[int, int]], count: int, rng: np.random.Generator, natural: tuple[dict, dict]
) -> list[list[int]]:
    """Up to ``count`` distinct side assignments (±1 per pair, in the order of ``pairs``) in
    order of price: the natural sides, then those that flip the cheapest sets of pairs from
    them (:func:`natural_sides`, :func:`cheapest_flips`). Head-on pairs, which have no natural
    side, take seeded random sides in each."""
    sides, penalties = natural
    head_on = [pair for pair in pairs if penalties[pair] <= 0.0]
    priced = {pair: penalties[pair] for pair in pairs if penalties[pair] > 0.0}
    flips = cheapest_flips(priced, count)
    flips += [()] * (count - len(flips) if head_on else 0)
    patterns: list[list[int]] = []
    for flipped in flips:
        coins = dict(zip(head_on, rng.choice([-1, 1], size=len(head_on)).tolist(), strict=True))
        pattern = [coins[pair] if pair in coins else -sides[pair] if pair in flipped else sides[pair] for pair in pairs]
        if pattern not in patterns:
            patterns.append(pattern)
    return patterns


def filler_patterns(size: int, seen: set, rng: np.random.Generator):
    """All-left, all-right, then seeded random side assignments over ``size`` pairs, skipping
    (and adding to) ``seen``; stops when all ``2 ** size`` are seen."""
    for pattern in ([1] * size, [-1] * size):
        if tuple(pattern) not in seen:
            seen.add(tuple(pattern))
            yield pattern
    while len(seen) < 2**size:
        pattern = rng.choice([-1, 1], size=size).tolist()
        if tuple(pattern) not in seen:
            seen.add(tuple(pattern))
            yield pattern


def side_patterns(
    pairs: list[tuple[int, int]], count: int, rng: np.random.Generator, natural: tuple[dict, dict] | None = None
) -> list[dict]:
    """Up to ``count`` pass-left/pass-right assignments over ``pairs``.

    All of them when there are few enough. Else, with ``natural`` (:func:`natural_sides`),
    first the natural sides and the assignments that flip the cheapest sets of pairs from them,
    for half of ``count`` (:func:`ranked_patterns`); then all-left, all-right and seeded random
    ones. Without ``natural``, all-left, all-right and random ones.
    """
    if not pairs:
        return []
    total = 2 ** len(pairs)
    if total <= count:
        patterns = [[1 if (number >> bit) & 1 == 0 else -1 for bit in range(len(pairs))] for number in range(total)]
    else:
        patterns = ranked_patterns(pairs, -(-count // 2), rng, natural) if natural is not None else []
        filler = filler_patterns(len(pairs), {tuple(pattern) for pattern in patterns}, rng)
        patterns += list(itertools.islice(filler, max(count - len(patterns), 0)))
    return [dict(zip(pairs, pattern, strict=True)) for pattern in patterns[:count]]


def solution_sides(problem: FormationProblem, configurations, pairs) -> dict:
    """The side (±1) each conflicting pair (or agent and obstacle) passes on in a solution: the
    sign of Δv × Δ at the pair's closest approach, in the pair's winding plane
    (:func:`side_relative`), the quantity the detour guesses are steered by."""
    sides = {}
    positions = positions_of(problem, configurations)
    for first, second in pairs:
        relative = side_relative(problem, positions, (first, second))
        k = int(np.clip(np.argmin(np.linalg.norm(relative, axis=1)), 1, len(relative) - 2))
        drift = relative[k + 1] - relative[k - 1]
        cross = drift[0] * relative[k][1] - drift[1] * relative[k][0]
        sides[(first, second)] = 1 if cross >= 0 else -1
    return sides


def pairs_by_closeness(problem: FormationProblem, configurations, pairs) -> list:
    """Conflicting pairs (and agents near obstacles), the closest (in a solution) first."""
    distances = []
    for first, second in pairs:
        p_i = problem.agents[first].group.positions(configurations[first])
        if second < problem.size:
            gap = np.min(np.linalg.norm(problem.agents[second].group.positions(configurations[second]) - p_i, axis=1))
        else:
            # An agent and an obstacle: the gap between the agent and the obstacle's surface.
            potential = problem.obstacles[second - problem.size].potential
            gap = np.min(np.linalg.norm(p_i - np.asarray(potential.center)[None, :], axis=1)) - potential.radius
        # To 6 digits, ties in pair order: the mirror images of a symmetric team have the same
        # distances up to the NLP tolerance, and the order must not depend on which solver
        # (or rounding) produced them.
        distances.append((float(f"{gap:.6g}"), (first, second)))
    return [pair for _, pair in sorted(distances)]


def required_pairs(pattern: dict, natural: tuple[dict, dict] | None) -> list[tuple[int, int]]:
    """The pairs a seed's guess must pass as ``pattern`` says (:func:`~lieswarm.explore.sided_guess`): every pair
    when all pass on one side (the team turning one way); else those it flips from their
    natural sides (head-on pairs have none). No pairs where every assignment is tried anyway
    (``natural`` is None): the first guess in a new class serves."""
    if natural is None:
        return []
    if len(set(pattern.values())) == 1:
        return list(pattern)
    sides, penalties = natural
    return [pair for pair, side in pattern.items() if penalties[pair] > 0.0 and side != sides[pair]]


def planning_orders(size: int) -> list[list[int]]:
    """The planning orders the detour guesses try, in turn: the last agent first, the first
    agent first, then the first order's rotations."""
    everyone = list(range(size))
    return [everyone[::-1], everyone] + [everyone[k:] + everyone[:k] for k in range(1, size)]
