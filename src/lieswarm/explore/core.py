"""Multi-start exploration of the local optima, and the cheapest motion among them.

A certificate proves that an answer is an extremal, not that it is the best: teams of agents
have many local optima (each pair passes left or right, the team turns one way or the other).
:func:`explore` solves the direct problem from a deterministic list of initial guesses that
cover those classes, on a coarse grid; keeps one optimum per winding class
(:mod:`lieswarm.numerics.windings`); refines the distinct ones at the requested grid; and returns them
sorted by cost. The cheapest is then the answer (certified by the indirect method when asked).

The guesses (:func:`exploration_guesses`), in order:

1. one detour guess per pass-left/pass-right assignment of the *conflicting* pairs (those whose
   geodesics meet): every assignment when there are few; else the pairs' natural sides (those
   their geodesics pass on) and the assignments that flip the cheapest sets of pairs from them
   (:func:`natural_sides`) in order of price for half of the budget (counted in guesses, so an
   assignment that repeats a covered class gives its place to the next one), then all-left,
   all-right and seeded random ones. A guess must pass the pairs that make its assignment (the
   flipped ones; all of them when all pass on one side) on their requested sides: other
   planning orders are tried when it does not, and the roundabout for one-sided assignments
   (:func:`sided_guess`);
2. the plain solve's own guess (the cheapest of the detours and roundabouts) when it starts in
   a class not covered yet, then the roundabout: the whole team turning around its centre,
   both ways;
3. prioritized plans (theory §7) in two orders, when at least 8 guesses are asked for;
4. seeded random perturbations: random planning orders and sides, and random lateral bumps of
   the base paths before they are cleared.

With more than three conflicting pairs and a budget of six or more, half of the budget seeds
from that list and the rest is a best-first local search over classes: from the cheapest optimum
not expanded yet, one conflicting pair's side is flipped at a time (closest pairs first); a
cheaper optimum restarts the search from it, a pass that finds none moves on to the next.
Optima that tie an expanded one's cost to 1e-9 are taken for its images under a symmetry of
the team and are not expanded. A polish follows (same conditions): from the cheapest optimum
not polished yet, every conflicting pair is flipped on the optimum's own motion
(:func:`~lieswarm.guesses.flipped_guess`) and every agent of those pairs straightened and mirrored
(:func:`~lieswarm.guesses.rerouted_guess`), each move also relaxed (point masses), and the
cheapest new classes by guess cost are solved, until :data:`POLISH_PATIENCE` solves in a row bring no
cheaper optimum (at most :data:`POLISH_LIMIT` solves). Its solves come on top of ``count``.

Everything is seeded, so a run gives the same table every time, with one exception: a coarse
solve given up at its time limit (:data:`EXPLORE_TIME_PACE`; ``Exploration.timed_out`` counts
them, and the command line says so) is a failed guess on a loaded machine that a faster one
might have finished.
"""

from __future__ import annotations

import heapq
import itertools
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from lieswarm.guesses import (
    CLEARANCE,
    Guess,
    conflicting_pairs,
    detour_guess,
    flipped_guess,
    geodesic_guess,
    inside_domain,
    lift_positions,
    pair_safety_distances,
    positions_of,
    relaxed_guess,
    rerouted_guess,
    roundabout_guess,
)
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.windings import pair_windings, signature, signature_of, winding_plane
from lieswarm.solution import Solution, Status
from lieswarm.solvers import direct
from lieswarm.solvers.common import ProgressCallback

__all__ = ["Exploration", "Optimum", "default_exploration", "exploration_guesses", "explore"]

#: Seed of the random guesses (the table is the same on every run).
SEED = 20261214
#: Random guesses drawn per place left in the budget before giving up (some meet an agent).
RANDOM_TRIES = 4

#: The built-in exploration refines only classes whose coarse cost is within 2% of the best:
#: the coarse grid's O(h²) cost error is alike across classes, and it is what keeps the
#: default cheap (the tests check that it reaches the optimum a broad search finds).
DEFAULT_REFINE_WITHIN = 0.02
#: With ``refine_within``, the margin also shrinks to REFINE_SAFETY times the cheapest class's
#: own coarse-to-fine cost shift (its measured discretisation error; classes may differ from it
#: by a few times), but never below REFINE_FLOOR. On the three-unicycle example the shift is
#: 2e-4, so a class 1.9 % above on the coarse grid is not refined: it could only overtake with a
#: shift 90 times larger.
REFINE_SAFETY = 10.0
REFINE_FLOOR = 0.005
#: IPOPT iterations allowed to one coarse exploration solve. In the optima benchmark's broad
#: searches (32 scenarios x 64 guesses) every converged coarse solve but one took at most 150
#: iterations, and every best class was found by a solve of at most 38. A solve that needs
#: hundreds crawls along a weakly held class (barrier parameter at its floor, line-search cuts
#: to 1/2^12 of huge steps: 564 and 1000+ iterations, 10 s and 26 s of one 3-agent
#: exploration in a large arena) and is given up as a failed guess.
EXPLORE_MAX_ITERATIONS = 200

#: An exploration solve is given up when an NLP solver call of it has run longer than 200
#: iterations (:data:`EXPLORE_MAX_ITERATIONS`) would take at this many times the slowest pace
#: (seconds per iteration, building excluded) of the converged coarse solves before it, and at
#: least :data:`EXPLORE_TIME_FLOOR` seconds. The iteration cap alone does not bound the time: on
#: a 12-agent crossing one guess ran 200 iterations of 1.6 s each (316 s, the other coarse
#: solves 0.05 s per iteration) before failing; the default took 335 s instead of about 40 s.
EXPLORE_TIME_PACE = 2.0
EXPLORE_TIME_FLOOR = 1.0


#: Planning orders tried per side assignment (:func:`sided_guess`): the last agent first, the
#: first agent first and two rotations. On a 4-agent crossing (the optima benchmark's random
#: 24) the cheapest class's assignment was reachable only in the first rotation.
PATTERN_ORDERS = 4

#: The polish (after the local search): from the cheapest optimum not polished yet, every
#: conflicting pair is flipped on the optimum itself (:func:`~lieswarm.guesses.flipped_guess`),
#: every agent of those pairs straightened and mirrored (:func:`~lieswarm.guesses.rerouted_guess`),
#: and each move's guess is also relaxed (:func:`~lieswarm.guesses.relaxed_guess`); the
#: POLISH_PER_BASE cheapest new classes by guess cost are solved, then the next optimum. It stops
#: after POLISH_PATIENCE solves in a row without a cheaper optimum, or POLISH_LIMIT in all. On
#: the optima benchmark (stop 16) one and two classes per optimum both reached 31 / 32 with a
#: patience of 8, three reached 30 (random 18's best was the first flip of the third optimum);
#: the 10-agent circle swap kept improving for 19 solves. With the agent moves (stop 17) two
#: classes and a patience of 8 reach 32 / 32; a patience of 16 moved a 12-agent swap's default
#: from 174.30 to 174.03 (the 32-solve limit bounds both).
POLISH_PER_BASE = 2
POLISH_PATIENCE = 8
POLISH_LIMIT = 32
#: L-BFGS iterations for a polishing candidate's relaxation: on the 10-agent circle swap's 45
#: flips the candidates' ranking by guess cost after 60 iterations has a Spearman correlation
#: of 0.999 with the ranking after a full relaxation (0.90 after 30), at 0.016 s a flip
#: against 0.026 s.
POLISH_RELAXATION_ITERATIONS = 60


@dataclass
class Optimum:
    """One distinct local optimum."""

    solution: Solution
    windings: dict[str, float]
    classes: tuple[int, ...]
    guess: str
    #: Position of the guess that found it: it breaks exact cost ties (mirror images).
    found: int = 0
    #: Why it was not refined, when it was not.
    note: str = ""

    @property
    def cost(self) -> float:
        return self.solution.cost

    def to_dict(self) -> dict:
        return {
            "cost": self.solution.cost,
            "windings": {label: None if np.isnan(value) else value for label, value in self.windings.items()},
            "classes": list(self.classes),
            "status": self.solution.status.value,
            "intervals": self.solution.intervals,
            # Not refined: its cost is on the coarse grid, comparable only with other coarse costs.
            "refined": not self.note,
            "guess": self.guess,
            **({"note": self.note} if self.note else {}),
        }


@dataclass
class Exploration:
    """What :func:`explore` found: distinct optima sorted by cost, the cheapest first."""

    optima: list[Optimum]
    tried: int
    converged: int
    coarse_intervals: int
    timings: dict[str, float] = field(default_factory=dict)
    #: The classes whose pairs the local search flipped, in the order it expanded them.
    expanded: list[tuple[int, ...]] = field(default_factory=list)
    #: The classes of the optima the polish flipped pairs of, in the order it polished them.
    polished: list[tuple[int, ...]] = field(default_factory=list)
    #: Coarse solves given up at their time limit (:data:`EXPLORE_TIME_PACE`), counted in ``tried``.
    timed_out: int = 0

    @property
    def best(self) -> Optimum | None:
        """The cheapest optimum solved on the requested grid, or None. Optima left on the coarse
        grid (``note`` says why: every refinement failed, a margin, a mirror image) are never the
        answer: their motion was not checked between the requested grid's knots."""
        return next((optimum for optimum in self.optima if not optimum.note), None)

    def table(self) -> str:
        # K tells refined optima from those left on the coarse grid (their costs carry the
        # coarse grid's discretisation error, so they only rank among themselves).
        lines = [f"{'rank':>4}  {'cost':>16}  {'K':>4}  {'status':<14} windings (turns per pair)   guess"]
        refined_intervals = self.optima[0].solution.intervals if self.optima else None
        for rank, optimum in enumerate(self.optima, 1):
            if optimum.solution.intervals != refined_intervals and rank > 1:
                if refined_intervals is not None:
                    lines.append(
                        f"  not refined: costs on the coarse grid (K={optimum.solution.intervals}), "
                        "comparable only among themselves"
                    )
                refined_intervals = None
            windings = " ".join("  n/a" if np.isnan(value) else f"{value:+.2f}" for value in optimum.windings.values())
            lines.append(
                f"{rank:>4}  {optimum.cost:16.10g}  {optimum.solution.intervals:>4}  "
                f"{optimum.solution.status.value:<14} {windings:<27} {optimum.guess}"
                + (f"  [{optimum.note}]" if optimum.note else "")
            )
        return "\n".join(lines)


def default_exploration(problem: FormationProblem) -> int:
    """How many guesses plain ``solve`` explores, while that is cheap.

    Every side assignment of up to three conflicting pairs (8 guesses at most, the two
    roundabouts added when there are fewer than two conflicts) for teams of up to 12; none
    beyond (one solve, from the cheapest of the detour and roundabout guesses: at 25 agents
    two more guesses cost five times the solve, 94 s against 17 s, for the same answer). The
    built-in exploration also solves from the plain solve's own guess when no guess did. One
    agent, or no interaction, has a single class.
    """
    if problem.size <= 1 or not problem.barrier_interactions:
        return 0
    if problem.size <= 12:
        times = np.linspace(0.0, problem.horizon, 31)
        conflicts = len(conflicting_pairs(problem, times))
        # All side assignments of up to three conflicting pairs (the all-same-side ones are the
        # roundabouts); with fewer conflicts, the two roundabouts as well.
        return 2 ** min(conflicts, 3) + (2 if conflicts < 2 else 0)
    return 0


def _random_guess(problem: FormationProblem, times: np.ndarray, rng: np.random.Generator, number: int) -> Guess:
    base = geodesic_guess(problem, times)
    positions = positions_of(problem, base.configurations)
    distances = [float(getattr(item.potential, "safety_distance", 1.0)) for item in problem.barrier_interactions]
    scale = max(distances) if distances else 1.0
    configurations = []
    fraction = (times - times[0]) / (times[-1] - times[0])
    for agent, path, points in zip(problem.agents, base.configurations, positions, strict=True):
        if points is None or points.shape[1] not in (2, 3):
            configurations.append(path)
            continue
        centre = rng.uniform(0.25, 0.75)
        width = rng.uniform(0.15, 0.35)
        bump = np.exp(-(((fraction - centre) / width) ** 2)) * np.sin(np.pi * fraction) ** 2
        direction = rng.normal(size=points.shape[1])
        direction /= np.linalg.norm(direction)
        moved = points + rng.uniform(0.5, 2.5) * scale * bump[:, None] * direction[None, :]
        configurations.append(lift_positions(agent.group, path, moved, times))
    shaken = Guess(configurations, "random")
    order = list(rng.permutation(problem.size))
    sides = list(rng.choice([-1, 1], size=problem.size))
    guess = detour_guess(problem, times, order=order, sides=sides, base=shaken)
    guess.description = f"random #{number}"
    return guess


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
        group_i, group_j = problem.agents[first].group, problem.agents[second].group
        plane = winding_plane(group_i, group_j, positions[first], positions[second])
        # The side lives in the pair's winding plane, so the miss is measured there too, and
        # between the samples (two agents on one line may meet between two of them).
        miss = _closest_to_origin((positions[second] - positions[first]) @ plane.T)
        clearance = CLEARANCE * (distances.get((first, second)) or 1.0)
        # Rounded to 6 digits, as in _closeness: mirror-image pairs must rank in pair order,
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


def _cheapest_flips(penalties: dict, count: int) -> list[tuple]:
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
            heapq.heappush(heap, (total + values[last + 1], chosen + (last + 1,)))
            if chosen:
                heapq.heappush(heap, (total - values[last] + values[last + 1], chosen[:-1] + (last + 1,)))
    return result


def ranked_patterns(
    pairs: list[tuple[int, int]], count: int, rng: np.random.Generator, natural: tuple[dict, dict]
) -> list[list[int]]:
    """Up to ``count`` distinct side assignments (±1 per pair, in the order of ``pairs``) in
    order of price: the natural sides, then those that flip the cheapest sets of pairs from
    them (:func:`natural_sides`, :func:`_cheapest_flips`). Head-on pairs, which have no natural
    side, take seeded random sides in each."""
    sides, penalties = natural
    head_on = [pair for pair in pairs if penalties[pair] <= 0.0]
    priced = {pair: penalties[pair] for pair in pairs if penalties[pair] > 0.0}
    flips = _cheapest_flips(priced, count)
    flips += [()] * (count - len(flips) if head_on else 0)
    patterns: list[list[int]] = []
    for flipped in flips:
        coins = dict(zip(head_on, rng.choice([-1, 1], size=len(head_on)).tolist(), strict=True))
        pattern = [coins[pair] if pair in coins else -sides[pair] if pair in flipped else sides[pair] for pair in pairs]
        if pattern not in patterns:
            patterns.append(pattern)
    return patterns


def _filler_patterns(size: int, seen: set, rng: np.random.Generator):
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
        filler = _filler_patterns(len(pairs), {tuple(pattern) for pattern in patterns}, rng)
        patterns += list(itertools.islice(filler, max(count - len(patterns), 0)))
    return [dict(zip(pairs, pattern, strict=True)) for pattern in patterns[:count]]


def solution_sides(problem: FormationProblem, configurations, pairs) -> dict:
    """The side (±1) each conflicting pair passes on in a solution: the sign of Δv × Δ at the
    pair's closest approach, in the pair's winding plane (:func:`lieswarm.numerics.windings.winding_plane`),
    the quantity the detour guesses are steered by."""
    sides = {}
    for first, second in pairs:
        group_i, group_j = problem.agents[first].group, problem.agents[second].group
        p_i = group_i.positions(configurations[first])
        p_j = group_j.positions(configurations[second])
        relative = (p_j - p_i) @ winding_plane(group_i, group_j, p_i, p_j).T
        k = int(np.clip(np.argmin(np.linalg.norm(relative, axis=1)), 1, len(relative) - 2))
        drift = relative[k + 1] - relative[k - 1]
        cross = drift[0] * relative[k][1] - drift[1] * relative[k][0]
        sides[(first, second)] = 1 if cross >= 0 else -1
    return sides


def _closeness(problem: FormationProblem, configurations, pairs) -> list:
    """Conflicting pairs, the closest (in a solution) first."""
    distances = []
    for first, second in pairs:
        p_i = problem.agents[first].group.positions(configurations[first])
        p_j = problem.agents[second].group.positions(configurations[second])
        # To 6 digits, ties in pair order: the mirror images of a symmetric team have the same
        # distances up to the NLP tolerance, and the order must not depend on which solver
        # (or rounding) produced them.
        distances.append((float(f"{np.min(np.linalg.norm(p_j - p_i, axis=1)):.6g}"), (first, second)))
    return [pair for _, pair in sorted(distances)]


def plain_guess(problem: FormationProblem, times: np.ndarray) -> Guess:
    """The guess a single solve would start from on ``times``
    (:func:`lieswarm.solvers.direct.default_guess`)."""
    guess = direct.default_guess(problem, times)
    guess.description = f"default: {guess.description}"
    return guess


def single_solve_guess(
    problem: FormationProblem, intervals: int, times: np.ndarray, solver: str = "ipopt", built: Guess | None = None
) -> Guess:
    """The very guess a single solve on ``intervals`` starts from, taken onto ``times``.

    A single solve builds its guess on the grid it starts on (its mesh sequencing's coarse
    grid, :func:`lieswarm.solvers.direct.starting_grid`); built on another grid, the cheapest
    candidate can be another one (a mirror image, the other planning order), and the class the
    single solve reaches was then never tried. ``built`` is :func:`plain_guess` on ``times``
    when the caller has it: it is returned when ``times`` is that grid, and when the resampled
    guess leaves the barriers' domain.
    """
    built = built if built is not None else plain_guess(problem, times)
    start = direct.starting_grid(problem, intervals, solver)
    if start == len(times) - 1:
        return built
    guess = plain_guess(problem, np.linspace(0.0, problem.horizon, start + 1))
    resampled = direct.resample_guess(problem, guess, len(times) - 1)
    if not inside_domain(problem, resampled.configurations):
        return built
    # Its own name: the same candidate built on another grid is another guess (on a 12-agent
    # circle swap the two shared a name, differed by up to 4.9 in position, lay in different
    # classes, and the exploration skipped the single solve's start as already tried).
    resampled.description = f"{guess.description} (built on K={start})"
    return resampled


def exploration_guesses(
    problem: FormationProblem,
    times: np.ndarray,
    count: int,
    seed: int = SEED,
    builtin: bool = False,
    plain: Guess | None = None,
    memo: dict | None = None,
    solved: int | None = None,
) -> list[Guess]:
    """``count`` deterministic initial guesses (module docstring).

    First one detour guess per pass-left/pass-right assignment of the conflicting pairs (all of
    them when there are few) that lands in a class not covered yet, then the plain solve's guess
    (:func:`lieswarm.solvers.direct.default_guess`) when its class is new, then the two
    roundabouts, then prioritized plans and seeded random perturbations up to ``count``. With
    ``builtin`` (the built-in default exploration) nothing fills the budget beyond the side
    assignments, the plain solve's guess and the roundabouts. Only guesses inside the barriers'
    domain are listed (one that meets another agent gives its place to the next).
    ``plain`` is the plain solve's guess on ``times`` when the caller has it already;
    ``memo`` is passed to :func:`~lieswarm.guesses.detour_guess` (reused plans, same guesses).
    ``solved``: only that many of the guesses will be solved (the rest of the budget goes to a
    local search), so no more side assignments are planned (each costs a dynamic program).
    """
    rng = np.random.default_rng(seed)
    everyone = list(range(problem.size))
    pairs = conflicting_pairs(problem, times)
    guesses: list[Guess] = []
    seen: set[tuple[int, ...]] = set()

    def inside(guess: Guess) -> bool:
        # A guess that meets another agent (e.g. a detour that found no way around agents
        # crossing one point together) cannot start a solve: the next guess takes its place.
        return inside_domain(problem, guess.configurations)

    budget = count if len(pairs) >= 2 and 2 ** len(pairs) >= count else (max(count - 2, 1) if count >= 4 else count)
    natural = natural_sides(problem, pairs) if pairs and 2 ** len(pairs) > budget else None
    limit = budget if solved is None else min(budget, solved)

    consumed: set[tuple[int, ...]] = set()

    def take(patterns, until):
        for values in patterns:
            if len(guesses) >= until:
                return
            consumed.add(tuple(values))
            pattern = dict(zip(pairs, values, strict=True))
            label = "".join("L" if side > 0 else "R" for side in values)
            guess = sided_guess(problem, times, pattern, pairs, seen, required=_required(pattern, natural), memo=memo)
            if guess is not None:
                if not guess.description.startswith("roundabout"):
                    guess.description = f"detour sides {label}"
                seen.add(signature_of(problem, guess.configurations))
                guesses.append(guess)

    if natural is None:
        take((list(pattern.values()) for pattern in side_patterns(pairs, budget, rng)), limit)
    else:
        # Half of the budget from the price order (ranked_patterns), counted in guesses: an
        # assignment whose guess reproduces a covered class gives its place to the next one in
        # price order, not to all-left or all-right (a 4-agent crossing's cheapest class is the
        # fifth assignment in price order, and the second only repeated the first's class).
        ranked = ranked_patterns(pairs, budget, rng, natural)
        take(ranked, min(limit, -(-budget // 2)))
        filler = _filler_patterns(len(pairs), set(consumed), rng)
        take(itertools.islice(filler, budget), limit)
    # The plain solve's own guess, where its class is not covered yet (a side assignment can
    # be unreachable by the detours, and then only this guess starts in the class).
    if len(guesses) < count:
        plain = plain if plain is not None else plain_guess(problem, times)
        key = signature_of(problem, plain.configurations)
        if key not in seen and inside(plain):
            seen.add(key)
            guesses.append(plain)
    for direction in (+1, -1):
        if len(guesses) < count:
            guess = roundabout_guess(problem, times, direction, 0.7)
            guess.description = f"roundabout {'+' if direction > 0 else '-'}"
            key = signature_of(problem, guess.configurations)
            if (key not in seen or len(pairs) < 2) and inside(guess):
                seen.add(key)
                guesses.append(guess)
    if builtin:
        return guesses[:count]
    if count >= 8:
        from lieswarm.solvers import prioritized

        for order in (everyone[::-1], everyone):
            if len(guesses) >= count:
                break
            plans, used = prioritized.plan(problem, order=order, intervals=len(times) - 1)
            if len(plans) == problem.size and all(plan.converged for plan in plans):
                combined = prioritized.combine(problem, plans, used)
                names = ",".join(problem.agents[index].name for index in used)
                guesses.append(Guess(combined.configurations, f"prioritized(order={names})"))
    number = 1
    # Random guesses fill the rest; a few tries per place, since some may meet another agent.
    while len(guesses) < count and number <= RANDOM_TRIES * count:
        guess = _random_guess(problem, times, rng, number)
        if inside(guess):
            guesses.append(guess)
        number += 1
    return guesses[:count]


def _required(pattern: dict, natural: tuple[dict, dict] | None) -> list[tuple[int, int]]:
    """The pairs a seed's guess must pass as ``pattern`` says (:func:`sided_guess`): every pair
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


def sided_guess(
    problem: FormationProblem,
    times: np.ndarray,
    pattern: dict,
    pairs: list[tuple[int, int]],
    covered: set,
    required: Sequence[tuple[int, int]] = (),
    memo: dict | None = None,
    planned: set | None = None,
) -> Guess | None:
    """A detour guess for the side assignment ``pattern`` in a class not in ``covered``.

    The planning orders of :func:`planning_orders` are tried in turn, up to
    :data:`PATTERN_ORDERS` of them: a side can be unreachable in one order (an agent planned
    earlier already blocks it, and the planner drops it). The first guess that passes the
    ``required`` pairs on their requested sides (:func:`solution_sides`; the pairs that make
    the assignment what it is, e.g. the flipped ones) is taken; when none does, the first one
    in a new class, which then starts another class than the assignment's (without ``required``
    pairs, the first one from the first two orders). Where every pair is
    required to pass on the same side, the whole team turning one way, the roundabout of that
    direction is tried as well (detours cannot hold it when agents cross one point together).
    ``None`` when every guess is outside the barriers' domain or in a covered class.
    ``planned``: (order, pattern) keys already planned by the caller, skipped (and added to).
    """
    fallback = None
    # Without required pairs (every assignment is tried anyway) the first two orders serve.
    for order in planning_orders(problem.size)[: PATTERN_ORDERS if required else 2]:
        if planned is not None:
            plan_key = (tuple(order), tuple(sorted(pattern.items())))
            if plan_key in planned:
                continue
            planned.add(plan_key)
        guess = detour_guess(problem, times, order=order, pair_sides=pattern, memo=memo)
        if not inside_domain(problem, guess.configurations) or signature_of(problem, guess.configurations) in covered:
            continue
        sides = solution_sides(problem, guess.configurations, required) if required else {}
        if all(sides[pair] == pattern[pair] for pair in required):
            return guess
        if fallback is None:
            fallback = guess
    uniform = {pattern[pair] for pair in required}
    if len(required) >= 2 and len(required) == len(pairs) and len(uniform) == 1:
        # Side +1 (left) for every pair is the team turning clockwise (negative windings).
        direction = -uniform.pop()
        guess = roundabout_guess(problem, times, direction, 0.7)
        guess.description = f"roundabout {'+' if direction > 0 else '-'}"
        if (
            inside_domain(problem, guess.configurations)
            and signature_of(problem, guess.configurations) not in covered
            and solution_sides(problem, guess.configurations, pairs) == pattern
        ):
            return guess
    return fallback


def _next_base(optima, done: list[tuple[int, ...]], done_costs: list[float]) -> Optimum | None:
    """The cheapest of ``optima`` not in ``done`` (classes) and not tying the cost of one in it
    to 1e-9, appended to ``done`` and ``done_costs``; None when there is none. An optimum that
    ties a done one is its image under a symmetry of the team (a rotation or mirror image of a
    symmetric swap): its flips would give the images of flips already solved."""
    for item in _ranked(optima):
        if item.classes in done or any(abs(item.cost - cost) <= 1e-9 * abs(cost) for cost in done_costs):
            continue
        done.append(item.classes)
        done_costs.append(item.cost)
        return item
    return None


def _ranked(optima) -> list[Optimum]:
    """Sorted by cost; costs within 1e-9 (relative) of the first of their run are ties, kept in
    the order their guesses came in (mirror images of a symmetric team: which one comes first
    must not depend on the last digits, e.g. on which NLP solver produced them)."""
    by_cost = sorted(optima, key=lambda optimum: optimum.cost)
    result, run = [], []
    for optimum in by_cost:
        if run and abs(optimum.cost - run[0].cost) > 1e-9 * max(abs(run[0].cost), 1e-300):
            result += sorted(run, key=lambda item: item.found)
            run = []
        run.append(optimum)
    return result + sorted(run, key=lambda item: item.found)


def explore(
    problem: FormationProblem,
    *,
    count: int,
    intervals: int = 200,
    coarse_intervals: int | None = None,
    solver: str = "ipopt",
    tolerance: float = direct.DEFAULT_TOLERANCE,
    callback: ProgressCallback | None = None,
    refine_within: float | None = None,
    local_search: bool = True,
    builtin: bool = False,
    max_iterations: int | None = None,
) -> Exploration:
    """Solve from ``count`` guesses on a coarse grid, keep one optimum per winding class, refine.

    Parameters
    ----------
    count
        Number of initial guesses (``>= 1``).
    intervals
        The grid the distinct optima are refined on (warm-started from the coarse solves).
    coarse_intervals
        The exploration grid (default ``max(12, min(K // 8, 30))``, or finer where pairs would
        otherwise move more than one safety distance relative to each other per interval,
        but not finer than ``intervals``; 12 when ``intervals`` is below 12): it only has to
        tell the classes apart, since every distinct optimum is then solved on ``intervals``.

    refine_within
        Refine only the classes whose coarse cost is within this fraction of the cheapest
        (the built-in default exploration uses 0.02), or within :data:`REFINE_SAFETY` times the
        cheapest class's coarse-to-fine cost shift when that is smaller (but at least
        :data:`REFINE_FLOOR`); ``None`` refines every distinct optimum.
    local_search
        With more than three conflicting pairs and ``count >= 6``, half of ``count`` seeds and
        the rest is the local search over classes, then the polish runs (beyond ``count``);
        False solves the first ``count`` guesses of the list and nothing else.
    max_iterations
        NLP iterations allowed to the plain solve's own guess and to each refinement (default:
        the direct solver's); the other coarse solves get at most
        :data:`EXPLORE_MAX_ITERATIONS`, or ``max_iterations`` when that is smaller.

    Returns
    -------
    Exploration
        Distinct optima sorted by cost at ``intervals``; failed solves are not listed.
    """
    if count < 1:
        raise ValueError(f"count: expected at least 1 guess, got {count}")
    problem.check()
    started = time.perf_counter()
    # The coarse grid only has to tell the classes apart, but no finer than needed to keep
    # pairs from passing through each other between knots.
    # Grids under 12 intervals are too coarse for the detours to hold their sides (moves between
    # knots are limited to half a safety distance: at K = 10 the three-unicycle example's side
    # assignments collapsed into 2 classes, against 6 at 12): explore on 12, then solve on K.
    coarse = coarse_intervals or (
        min(intervals, max(12, min(intervals // 8, 30), direct.tunnelling_grid(problem))) if intervals >= 12 else 12
    )
    times = np.linspace(0.0, problem.horizon, coarse + 1)
    prefix = 0 if builtin else default_exploration(problem)
    replay = builtin or 2 <= prefix < count
    plain = plain_guess(problem, times)
    # The single solve's own start, when it is another guess than the plain one on this grid.
    single_start = single_solve_guess(problem, intervals, times, solver, built=plain)
    memo: dict = {}
    pairs = conflicting_pairs(problem, times)
    full_budget = {} if max_iterations is None else {"max_iterations": max_iterations}
    coarse_cap = min(EXPLORE_MAX_ITERATIONS, max_iterations or EXPLORE_MAX_ITERATIONS)

    def seeds(limit):
        # With many conflicting pairs the side assignments are too many to enumerate: half of
        # the budget seeds, the rest is a local search over classes (see phase); None: all.
        return max(3, limit // 2) if local_search and len(pairs) > 3 and limit >= 6 else None

    guesses = exploration_guesses(
        problem, times, count, builtin=builtin, plain=plain, memo=memo, solved=seeds(count) if builtin else None
    )
    by_class: dict[tuple[int, ...], Optimum] = {}
    converged = 0
    tried = 0
    timed_out = 0
    attempted: list[str] = []

    paces: list[float] = []

    def attempt(guess):
        nonlocal converged, tried, timed_out
        if not inside_domain(problem, guess.configurations):
            # Not a solve: a guess that meets another agent is skipped, uncounted.
            return None
        tried += 1
        attempted.append(guess.description)
        # The plain solve's own guess keeps the solver's full budget, in iterations and time:
        # exploring never ends above a single solve.
        full = guess.description.startswith("default: ")
        limit = (
            None
            if full or not paces
            else max(EXPLORE_TIME_FLOOR, EXPLORE_TIME_PACE * max(paces) * EXPLORE_MAX_ITERATIONS)
        )
        try:
            with direct.time_limit(limit):
                solution = direct.solve_subset(
                    problem,
                    intervals=coarse,
                    guess=guess,
                    solver=solver,
                    tolerance=tolerance,
                    callback=callback,
                    stage=f"explore K={coarse}",
                    between_knots=intervals == coarse,
                    **(full_budget if full else {"max_iterations": coarse_cap}),
                )
        except direct.SolveTimeout:
            timed_out += 1
            return None
        if solution.status is Status.INTERRUPTED:
            # A user's interrupt that IPOPT reports as a status (User_Requested_Stop) instead of
            # raising stops this solve only: the exploration must not go on to the next guess.
            raise KeyboardInterrupt("exploration interrupted by the user")
        if not solution.converged:
            return None
        converged += 1
        # Per iteration, with the work between rounds (near rows, idle agents) but not the
        # building of the NLP, which the limit does not count either.
        spent = solution.timings.get("total_s", 0.0) - solution.timings.get("build_s", 0.0)
        paces.append(max(spent, 0.0) / max(solution.iterations, 1))
        key = signature(problem, solution)
        if key not in by_class or solution.cost < by_class[key].solution.cost:
            by_class[key] = Optimum(solution, pair_windings(problem, solution), key, guess.description, tried)
        return solution

    visited: set[tuple[int, ...]] = set()
    # Detour guesses are deterministic in (order, sides): a pattern met again from another
    # base gives the same guess, already visited, so it is not planned again (the planning
    # costs as much as a coarse solve: 60 solves of a 5-agent search planned 1905 guesses).
    planned: set[tuple] = set()
    expanded: list[tuple[int, ...]] = []
    expanded_costs: list[float] = []

    def search(limit):
        # Best first: flip the pairs of the cheapest optimum not expanded yet, closest pairs
        # first; an improvement restarts from the new cheapest, a stall moves on to the next.
        visited.update(by_class)
        while tried < limit:
            base = _next_base(by_class.values(), expanded, expanded_costs)
            if base is None:
                break
            sides = solution_sides(problem, base.solution.configurations, pairs)
            for pair in _closeness(problem, base.solution.configurations, pairs):
                if tried >= limit:
                    break
                pattern = dict(sides)
                pattern[pair] = -pattern[pair]
                candidate = sided_guess(
                    problem, times, pattern, pairs, visited, required=[pair], memo=memo, planned=planned
                )
                if candidate is None:
                    continue
                visited.add(signature_of(problem, candidate.configurations))
                candidate.description = f"flip {problem.pair_label(*pair)}"
                solution = attempt(candidate)
                if solution is not None and solution.cost < base.cost * (1 - 1e-9):
                    break

    polished: list[tuple[int, ...]] = []
    polished_costs: list[float] = []
    polish_solves = 0
    # A barrier without a safety distance is flipped at the scale conflicting_pairs assumes for it.
    distances = {pair: distance or 1.0 for pair, distance in pair_safety_distances(problem).items()}
    conflicting_agents = sorted({index for pair in pairs for index in pair})

    def flips(base):
        # Candidates (guess cost, order, class, guess) of new classes: each conflicting pair
        # flipped on the base optimum, each agent of those pairs straightened and mirrored,
        # and each of those moves relaxed, unless the move is inside the domain in a class
        # already visited (its relaxation almost always stays there: a sweep saw a flip's
        # relaxation leave it in 1-6 % of such flips, not worth the relaxations of the others).
        start = Guess(base.solution.configurations, f"#{base.found}")
        moves = [flipped_guess(problem, times, start, pair, distances.get(pair, 1.0)) for pair in pairs]
        moves += [
            rerouted_guess(problem, times, start, agent, mirror)
            for agent in conflicting_agents
            for mirror in (False, True)
        ]
        candidates = []
        for move in moves:
            if move is None:
                continue
            options = []
            if inside_domain(problem, move.configurations):
                key = signature_of(problem, move.configurations)
                if key in visited:
                    continue
                options.append((key, move))
            relaxed = relaxed_guess(problem, times, move, max_iterations=POLISH_RELAXATION_ITERATIONS)
            if relaxed is not None:
                options.append((signature_of(problem, relaxed.configurations), relaxed))
            for key, option in options:
                if key not in visited:
                    candidates.append((direct.guess_cost(problem, option.configurations), len(candidates), key, option))
        return sorted(candidates, key=lambda item: item[:2])

    def polish():
        # Flips of the optima themselves, ranked by the cost of the flipped (or relaxed) guess:
        # a move the planned flips of the local search cannot make, since those re-plan every
        # agent from the geodesics.
        nonlocal polish_solves
        best = min((item.cost for item in by_class.values()), default=np.inf)
        last_gain = tried
        for _ in range(POLISH_LIMIT):
            # Bases whose flips are all visited solve nothing: at most POLISH_LIMIT bases a call.
            if tried - last_gain >= POLISH_PATIENCE or polish_solves >= POLISH_LIMIT:
                break
            visited.update(by_class)
            base = _next_base(by_class.values(), polished, polished_costs)
            if base is None:
                break
            taken: set[tuple[int, ...]] = set()
            for _, _, key, option in flips(base):
                if (
                    len(taken) >= POLISH_PER_BASE
                    or tried - last_gain >= POLISH_PATIENCE
                    or polish_solves >= POLISH_LIMIT
                ):
                    break
                if key in taken:
                    continue
                taken.add(key)
                visited.add(key)
                option.description = f"polish: {option.description}"
                before = tried
                solution = attempt(option)
                polish_solves += tried - before
                if solution is not None and solution.cost < best * (1 - 1e-9):
                    best, last_gain = solution.cost, tried

    def phase(listed, limit, extra=0):
        # The seeds, then (with many conflicting pairs) a local search over classes that flips
        # one pair's side at a time; ``extra`` solves already made by a polish do not count.
        solved = seeds(limit)
        for guess in listed if solved is None else listed[:solved]:
            if tried >= limit + extra:
                break
            attempt(guess)
        if solved is not None:
            search(limit + extra)

    def polish_after(limit):
        # The polish follows a local search, where there is one; its solves, returned, come on
        # top of the budget.
        if seeds(limit) is None:
            return 0
        before = tried
        visited.update(by_class)
        polish()
        return tried - before

    if replay:
        # An explicit count above the built-in exploration's replays it first (its guesses, its
        # local search, the plain solve's guess, its polish), so that asking for more guesses
        # never ends above the default; the rest of the budget then goes on as usual, and the
        # polish again from the optima not polished yet.
        first = (
            guesses
            if builtin
            else exploration_guesses(problem, times, prefix, builtin=True, plain=plain, memo=memo, solved=seeds(prefix))
        )
        phase(first, count if builtin else prefix)
        # The built-in default never ends above a single solve: it also starts where one does
        # (and from the plain guess on this grid, another candidate of the same list).
        for guess in (plain, single_start):
            if guess.description not in attempted:
                attempt(guess)
        extra = polish_after(count if builtin else prefix)
        if not builtin:
            phase([guess for guess in guesses if guess.description not in attempted], count, extra)
            polish_after(count)
    else:
        phase(guesses, count)
        polish_after(count)
    explored = time.perf_counter() - started
    refined: dict[tuple[int, ...], Optimum] = {}
    unrefined: list[Optimum] = []
    kept: list[Optimum] = []
    margin = refine_within
    for optimum in _ranked(by_class.values()):
        if refine_within is not None and kept:
            # Exact ties are mirror images of a symmetric scenario: one refinement serves.
            if any(abs(optimum.cost - other.cost) <= 1e-9 * abs(other.cost) for other in kept):
                optimum.note = "same coarse cost as a refined optimum (a mirror image)"
                unrefined.append(optimum)
                continue
            if optimum.cost > kept[0].cost * (1.0 + margin):
                optimum.note = f"coarse cost more than {margin:.1%} above the cheapest"
                unrefined.append(optimum)
                continue
        kept.append(optimum)
        if intervals != coarse:
            solution = direct.solve_subset(
                problem,
                intervals=intervals,
                warm_start=optimum.solution,
                solver=solver,
                tolerance=tolerance,
                callback=callback,
                **full_budget,
            )
            if not solution.converged:
                # A class that cannot be refined is not the cheapest answer: the next class
                # takes its place (and is compared with the margin and mirror images instead).
                kept.pop()
                optimum.note = f"its refinement on K={intervals} failed ({solution.status.value})"
                unrefined.append(optimum)
                continue
            if refine_within is not None and len(kept) == 1:
                shift = abs(solution.cost - optimum.cost) / max(abs(solution.cost), 1e-300)
                margin = min(refine_within, max(REFINE_FLOOR, REFINE_SAFETY * shift))
        else:
            solution = optimum.solution
        solution.stats["guess"] = optimum.guess
        key = signature(problem, solution)
        if key not in refined or solution.cost < refined[key].solution.cost:
            refined[key] = Optimum(solution, pair_windings(problem, solution), key, optimum.guess, optimum.found)
    optima = _ranked(refined.values())
    optima += [item for item in unrefined if item.classes not in refined]
    return Exploration(
        optima=optima,
        tried=tried,
        converged=converged,
        coarse_intervals=coarse,
        expanded=expanded,
        polished=polished,
        timed_out=timed_out,
        timings={
            "explore_s": explored,
            "refine_s": time.perf_counter() - started - explored,
            "total_s": time.perf_counter() - started,
        },
    )
