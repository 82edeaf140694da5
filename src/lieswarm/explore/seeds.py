"""The guesses an exploration starts from (:func:`exploration_guesses`), in order:

1. one detour guess per pass-left/pass-right assignment of the *conflicting* pairs (those whose
   geodesics meet) and of the agents near an obstacle's way (the side items of
   :mod:`lieswarm.explore.patterns`: :func:`~lieswarm.guesses.conflicting_obstacles`): every
   assignment when there are few; else the pairs' natural sides (those their geodesics pass on)
   and the assignments that flip the cheapest sets of pairs from them
   (:func:`~lieswarm.explore.natural_sides`) in order of price for half of the budget (counted
   in guesses, so an assignment that repeats a covered class gives its place to the next one),
   then all-left, all-right and seeded random ones. A guess must pass the pairs that make its
   assignment (the flipped ones; all of them when all pass on one side) on their requested
   sides: other planning orders are tried when it does not, and the roundabout for one-sided
   assignments (:func:`sided_guess`). The built-in exploration gives up each of the two lists
   after :data:`FRUITLESS_PATTERNS` assignments in a row gave no new guess;
2. the plain solve's own guess (the cheapest of the detours and roundabouts) when it starts in
   a class not covered yet, then the roundabout: the whole team turning around its centre,
   both ways;
3. the plain solve's guess with one agent turned the other way
   (:func:`~lieswarm.guesses.turned_guess`), the :data:`TURNED_SEEDS` whose agents then turn
   least (not in the built-in exploration);
4. prioritized plans (theory §7) in two orders, when at least 8 guesses are asked for;
5. seeded random perturbations: random planning orders and sides, and random lateral bumps of
   the base paths before they are cleared.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Sequence

import numpy as np

from lieswarm.explore.patterns import (
    filler_patterns,
    natural_sides,
    planning_orders,
    ranked_patterns,
    required_pairs,
    side_patterns,
    solution_sides,
)
from lieswarm.guesses import (
    Guess,
    conflicting_obstacles,
    conflicting_pairs,
    detour_guess,
    geodesic_guess,
    inside_domain,
    lift_positions,
    positions_of,
    roundabout_guess,
    turned_guess,
)
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.windings import rotation_angles, signature_of
from lieswarm.solvers import direct, prioritized
from lieswarm.solvers.common import DEFAULT_SOLVER

__all__ = [
    "FRUITLESS_PATTERNS",
    "PATTERN_ORDERS",
    "RANDOM_TRIES",
    "SEED",
    "TURNED_SEEDS",
    "default_exploration",
    "exploration_guesses",
    "iter_exploration_guesses",
    "plain_guess",
    "sided_guess",
    "single_solve_guess",
]


#: Seed of the random guesses (the table is the same on every run).
SEED = 20261214
#: Random guesses drawn per place left in the budget before giving up (some meet an agent).
RANDOM_TRIES = 4
#: Planning orders tried per side assignment (:func:`sided_guess`): the last agent first, the
#: first agent first and two rotations: on some 4-agent crossings the cheapest class's
#: assignment is reachable only in the first rotation.
PATTERN_ORDERS = 4
#: Seeds of the plain guess with one agent turned the other way, those turning least then: an
#: agent's rotation class is a class of its own that no side assignment changes (on the
#: campaign's four-unicycle swap 019 of seed 7 the cheapest optimum known has two agents
#: turned). Two, so that the side assignments and roundabouts keep their places in small budgets.
TURNED_SEEDS = 2
#: The built-in exploration stops planning side assignments (of the price order, then of the
#: filler) after this many in a row gave no new guess: the detour planner cannot realise them
#: there (their guesses land in covered classes), and each costs up to :data:`PATTERN_ORDERS`
#: plans. On the campaign's four-unicycle swap 011 of seed 8, 15 of 16 assignments gave none,
#: 3.8 of the 4 single solves the search may spend, and the search solved 2 guesses.
FRUITLESS_PATTERNS = 3


def default_exploration(problem: FormationProblem) -> int:
    """How many guesses plain ``solve`` explores, while that is cheap.

    Every side assignment of up to three conflicts, conflicting pairs and agents near an
    obstacle's way (8 guesses at most, the two roundabouts added when there are fewer than two
    conflicts) for teams of up to 12; none beyond (one solve, from the cheapest of the detour
    and roundabout guesses: at 25 agents two more guesses cost five times the solve, 94 s
    against 17 s, for the same answer). The built-in exploration also solves from the plain
    solve's own guess when no guess did. One agent away from every obstacle, or no
    interaction and no obstacle near, has a single class.
    """
    times = np.linspace(0.0, problem.horizon, 31)
    near = conflicting_obstacles(problem, times) if problem.obstacles and problem.size <= 12 else []
    if not near and (problem.size <= 1 or not problem.barrier_interactions):
        return 0
    if problem.size <= 12:
        conflicts = len(conflicting_pairs(problem, times)) + len(near)
        # All side assignments of up to three conflicting pairs (the all-same-side ones are the
        # roundabouts); with fewer conflicts, the two roundabouts as well.
        return 2 ** min(conflicts, 3) + (2 if conflicts < 2 else 0)
    return 0


def plain_guess(problem: FormationProblem, times: np.ndarray) -> Guess:
    """The guess a single solve would start from on ``times``
    (:func:`lieswarm.solvers.direct.default_guess`)."""
    guess = direct.default_guess(problem, times)
    guess.description = f"default: {guess.description}"
    return guess


def single_solve_guess(
    problem: FormationProblem,
    intervals: int,
    times: np.ndarray,
    solver: str = DEFAULT_SOLVER,
    built: Guess | None = None,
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
    # Its own name: the same candidate built on another grid is another guess, possibly in
    # another class, and the exploration tells attempted guesses apart by their names.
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
    """``count`` deterministic initial guesses, in the order of the module docstring.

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
    return list(iter_exploration_guesses(problem, times, count, seed, builtin, plain, memo, solved))


def iter_exploration_guesses(
    problem: FormationProblem,
    times: np.ndarray,
    count: int,
    seed: int = SEED,
    builtin: bool = False,
    plain: Guess | None = None,
    memo: dict | None = None,
    solved: int | None = None,
) -> Iterator[Guess]:
    """The guesses of :func:`exploration_guesses` (same arguments), each built when it is asked
    for: a search that stops early (its price spent) does not plan the guesses it never solves."""
    rng = np.random.default_rng(seed)
    seeds = _SeedList(problem, times, memo, patience=FRUITLESS_PATTERNS if builtin else None)
    pairs = seeds.pairs
    budget = count if len(pairs) >= 2 and 2 ** len(pairs) >= count else (max(count - 2, 1) if count >= 4 else count)
    natural = natural_sides(problem, pairs) if pairs and 2 ** len(pairs) > budget else None
    yield from seeds.add_side_assignments(budget, budget if solved is None else min(budget, solved), natural, rng)
    yield from seeds.add_plain_and_roundabouts(count, plain)
    if builtin:
        return
    yield from seeds.add_turned(count, plain)
    if count >= 8:
        yield from seeds.add_prioritized(count)
    yield from seeds.add_random(count, rng)


class _SeedList:
    """The list :func:`iter_exploration_guesses` grows: its guesses and the classes they cover.

    Only guesses inside the barriers' domain are listed: one that meets another agent (e.g. a
    detour that found no way around agents crossing one point together) cannot start a solve,
    and the next guess takes its place. Each ``add_`` method yields the guesses it appends.
    """

    def __init__(self, problem: FormationProblem, times: np.ndarray, memo: dict | None, patience: int | None = None):
        self.problem, self.times, self.memo = problem, times, memo
        #: Side assignments in a row without a new guess after which :meth:`take` stops (None: never).
        self.patience = patience
        #: The side items: the conflicting pairs, then the agents near an obstacle's way.
        self.pairs = conflicting_pairs(problem, times) + conflicting_obstacles(problem, times)
        self.guesses: list[Guess] = []
        #: The classes covered so far (:func:`~lieswarm.numerics.windings.signature_of`).
        self.seen: set[tuple[int, ...]] = set()
        #: The side assignments taken so far, as tuples of ±1 in the order of ``pairs``.
        self.consumed: set[tuple[int, ...]] = set()

    def inside(self, guess: Guess) -> bool:
        return inside_domain(self.problem, guess.configurations)

    def append(self, guess: Guess) -> Guess:
        self.guesses.append(guess)
        return guess

    def add_side_assignments(self, budget: int, limit: int, natural: tuple[dict, dict] | None, rng) -> Iterator[Guess]:
        """Detour guesses of the side assignments, up to ``limit`` guesses of ``budget`` assignments."""
        if natural is None:
            patterns = (list(pattern.values()) for pattern in side_patterns(self.pairs, budget, rng))
            yield from self.take(patterns, limit, natural)
            return
        # Half of the budget from the price order (ranked_patterns), counted in guesses: an
        # assignment whose guess reproduces a covered class gives its place to the next one in
        # price order, not to all-left or all-right (a 4-agent crossing's cheapest class is the
        # fifth assignment in price order, and the second only repeated the first's class).
        ranked = ranked_patterns(self.pairs, budget, rng, natural)
        yield from self.take(ranked, min(limit, -(-budget // 2)), natural)
        filler = filler_patterns(len(self.pairs), set(self.consumed), rng)
        yield from self.take(itertools.islice(filler, budget), limit, natural)

    def take(self, patterns, until: int, natural: tuple[dict, dict] | None) -> Iterator[Guess]:
        """The guesses of ``patterns`` (lists of ±1) that land in new classes, until ``until`` are listed."""
        problem = self.problem
        fruitless = 0
        for values in patterns:
            if len(self.guesses) >= until or (self.patience is not None and fruitless >= self.patience):
                return
            self.consumed.add(tuple(values))
            pattern = dict(zip(self.pairs, values, strict=True))
            label = "".join("L" if side > 0 else "R" for side in values)
            required = required_pairs(pattern, natural)
            guess = sided_guess(problem, self.times, pattern, self.pairs, self.seen, required=required, memo=self.memo)
            if guess is not None:
                if not guess.description.startswith("roundabout"):
                    guess.description = f"detour sides {label}"
                self.seen.add(signature_of(problem, guess.configurations))
                fruitless = 0
                yield self.append(guess)
            else:
                fruitless += 1

    def add_plain_and_roundabouts(self, count: int, plain: Guess | None) -> Iterator[Guess]:
        """The plain solve's own guess, where its class is not covered yet (a side assignment can
        be unreachable by the detours, and then only this guess starts in the class), then the two
        roundabouts."""
        problem = self.problem
        if len(self.guesses) < count:
            plain = plain if plain is not None else plain_guess(problem, self.times)
            key = signature_of(problem, plain.configurations)
            if key not in self.seen and self.inside(plain):
                self.seen.add(key)
                yield self.append(plain)
        for direction in (+1, -1):
            if len(self.guesses) < count:
                guess = _roundabout(problem, self.times, direction, self.memo)
                key = signature_of(problem, guess.configurations)
                if (key not in self.seen or len(self.pairs) < 2) and self.inside(guess):
                    self.seen.add(key)
                    yield self.append(guess)

    def add_turned(self, count: int, plain: Guess | None) -> Iterator[Guess]:
        """The plain solve's guess with one agent turned the other way, in classes not covered
        yet: the :data:`TURNED_SEEDS` whose agents then turn least
        (:func:`~lieswarm.numerics.windings.rotation_angles`: those whose short way is the
        longest, as in the polish)."""
        problem = self.problem
        plain = plain if plain is not None else plain_guess(problem, self.times)
        ranked = []
        for agent in range(problem.size):
            guess = turned_guess(problem, self.times, plain, agent)
            if guess is not None and self.inside(guess):
                name = problem.agents[agent].name
                # Not "default: ...": only the plain solve's own guess gets the full solve budget.
                guess.description = f"plain guess, {name} turned the other way"
                ranked.append((rotation_angles(problem, guess.configurations)[name], agent, guess))
        taken = 0
        for _, _, guess in sorted(ranked, key=lambda item: item[:2]):
            if len(self.guesses) >= count or taken >= TURNED_SEEDS:
                break
            key = signature_of(problem, guess.configurations)
            if key not in self.seen:
                self.seen.add(key)
                taken += 1
                yield self.append(guess)

    def add_prioritized(self, count: int) -> Iterator[Guess]:
        """Prioritized plans (theory §7), the last agent first and the first agent first."""
        problem = self.problem
        everyone = list(range(problem.size))
        for order in (everyone[::-1], everyone):
            if len(self.guesses) >= count:
                break
            plans, used = prioritized.plan(problem, order=order, intervals=len(self.times) - 1)
            if len(plans) == problem.size and all(plan.converged for plan in plans):
                combined = prioritized.combine(problem, plans, used)
                names = ",".join(problem.agents[index].name for index in used)
                yield self.append(Guess(combined.configurations, f"prioritized(order={names})"))

    def add_random(self, count: int, rng: np.random.Generator) -> Iterator[Guess]:
        """Random guesses up to ``count``; a few tries per place, since some may meet another agent."""
        number = 1
        while len(self.guesses) < count and number <= RANDOM_TRIES * count:
            guess = _random_guess(self.problem, self.times, rng, number)
            if self.inside(guess):
                yield self.append(guess)
            number += 1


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
        guess = _roundabout(problem, times, direction, memo)
        if (
            inside_domain(problem, guess.configurations)
            and signature_of(problem, guess.configurations) not in covered
            and solution_sides(problem, guess.configurations, pairs) == pattern
        ):
            return guess
    return fallback


def _roundabout(problem: FormationProblem, times: np.ndarray, direction: int, memo: dict | None) -> Guess:
    """The seeds' roundabout of ``direction`` on ``times`` (:func:`~lieswarm.guesses.roundabout_guess`
    at 0.7 of the radius), kept in ``memo`` when given: the one-sided assignments of
    :func:`sided_guess` ask for it again and again."""
    key = ("roundabout", direction, len(times), float(times[0]), float(times[-1]))
    kept = memo.get(key) if memo is not None else None
    if kept is None:
        kept = roundabout_guess(problem, times, direction, 0.7)
        if memo is not None:
            memo[key] = kept
    # A copy: the caller names it and may change its paths, and the memo must not see it.
    return Guess([np.array(path) for path in kept.configurations], f"roundabout {'+' if direction > 0 else '-'}")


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
