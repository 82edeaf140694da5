"""Multi-start exploration of the local optima, and the cheapest motion among them.

A certificate proves that an answer is an extremal, not that it is the best: teams of agents
have many local optima (each pair passes left or right, the team turns one way or the other).
:func:`explore` solves the direct problem from a deterministic list of initial guesses that
cover those classes (:mod:`lieswarm.explore.seeds`), on a coarse grid; keeps one optimum per
class, the pairs' windings, the agents' windings about the obstacles and the agents' rotations
(:mod:`lieswarm.numerics.windings`); refines the distinct ones at the requested
grid; and returns them sorted by cost. The cheapest is then the answer (certified by the
indirect method when asked).

The side items are the conflicting pairs and the agents near an obstacle's way
(:mod:`lieswarm.explore.patterns`): "pairs" below means both. With more than three conflicting
pairs and a budget of six or more, half of the budget seeds
from that list and the rest is a best-first local search over classes: from the cheapest optimum
not expanded yet, one conflicting pair's side is flipped at a time (closest pairs first); a
cheaper optimum restarts the search from it, a pass that finds none moves on to the next.
Optima that tie an expanded one's cost to 1e-9 are taken for its images under a symmetry of
the team and are not expanded. A polish follows (same conditions): from the cheapest optimum
not polished yet, every conflicting pair is flipped on the optimum's own motion
(:func:`~lieswarm.guesses.flipped_guess`) and every agent of those pairs straightened and mirrored
(:func:`~lieswarm.guesses.rerouted_guess`), each move also relaxed (point masses), and the
cheapest new classes by guess cost are solved, then the cheapest of those agents turned the
other way (:func:`~lieswarm.guesses.turned_guess`, a class of its own:
:func:`~lieswarm.numerics.windings.rotation_classes`), until :data:`POLISH_PATIENCE` solves in a row bring no
cheaper optimum (at most :data:`POLISH_LIMIT` solves). Its solves come on top of ``count``.

The built-in exploration of :func:`lieswarm.solve` has a price (:data:`DEFAULT_PRICE`, in
single solves): its ``budget`` is measured on the work clock :func:`lieswarm.runtime.work`, which
counts the solves' iterations and the guesses' planning, not seconds, so that a priced search
stops at the same guess on every run and machine (``Exploration.budget_spent``). Since its
polish rarely runs within that price, it turns agents itself (:data:`BUILTIN_TURNS`): the
cheapest optimum's after the seeds and the local search, while the price lasts; and its seeds and flips give up side assignments the detour planner cannot realise
(:data:`~lieswarm.explore.seeds.FRUITLESS_PATTERNS` in a row without a new guess), so that the
price goes to solves.

Everything is seeded, so a run gives the same table every time, with one exception: a coarse
solve given up at its time limit (:data:`EXPLORE_TIME_PACE`; ``Exploration.timed_out`` counts
them, and the command line says so) is a failed guess on a loaded machine that a faster one
might have finished.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from lieswarm import runtime
from lieswarm.explore.patterns import item_label, pairs_by_closeness, solution_sides
from lieswarm.explore.results import SINGLE_SOLVE, Exploration, Optimum
from lieswarm.explore.seeds import (
    FRUITLESS_PATTERNS,
    default_exploration,
    exploration_guesses,
    iter_exploration_guesses,
    plain_guess,
    sided_guess,
    single_solve_guess,
)
from lieswarm.guesses import (
    Guess,
    conflicting_obstacles,
    conflicting_pairs,
    flipped_guess,
    inside_domain,
    pair_safety_distances,
    relaxed_guess,
    rerouted_guess,
    turned_guess,
)
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.windings import (
    obstacle_windings,
    pair_windings,
    rotation_angles,
    rotation_classes,
    signature,
    signature_of,
)
from lieswarm.solution import Solution, Status
from lieswarm.solvers import direct
from lieswarm.solvers.common import DEFAULT_SOLVER, ProgressCallback

__all__ = [
    "BUILTIN_TURNS",
    "DEFAULT_PRICE",
    "DEFAULT_REFINE_WITHIN",
    "EXPLORE_MAX_ITERATIONS",
    "EXPLORE_TIME_FLOOR",
    "EXPLORE_TIME_PACE",
    "MOVE_WORK",
    "POLISH_LIMIT",
    "POLISH_PATIENCE",
    "POLISH_PER_BASE",
    "POLISH_RELAXATION_ITERATIONS",
    "REFINED_PAST_BUDGET",
    "REFINE_FLOOR",
    "REFINE_SAFETY",
    "SMALL_TEAM_TURNS",
    "TURNS_PER_BASE",
    "ExploreOptions",
    "Search",
    "coarse_grid",
    "explore",
]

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
#: IPOPT iterations allowed to one coarse exploration solve. In broad searches (32 scenarios x
#: 64 guesses) every converged coarse solve but one takes at most 150 iterations, and every best
#: class is found by a solve of at most 38. A solve that needs hundreds crawls along a weakly
#: held class (barrier parameter at its floor, line-search cuts to 1/2^12 of huge steps) and is
#: given up as a failed guess.
EXPLORE_MAX_ITERATIONS = 200
#: An exploration solve is given up when an NLP solver call of it has run longer than 200
#: iterations (:data:`EXPLORE_MAX_ITERATIONS`) would take at this many times the slowest pace
#: (seconds per iteration, building excluded) of the converged coarse solves before it, and at
#: least :data:`EXPLORE_TIME_FLOOR` seconds. The iteration cap alone does not bound the time: on
#: a 12-agent crossing one guess can take 1.6 s per iteration where the others take 0.05 s.
EXPLORE_TIME_PACE = 2.0
EXPLORE_TIME_FLOOR = 1.0
#: The polish (after the local search): from the cheapest optimum not polished yet, every
#: conflicting pair is flipped on the optimum itself (:func:`~lieswarm.guesses.flipped_guess`),
#: every agent of those pairs straightened and mirrored (:func:`~lieswarm.guesses.rerouted_guess`),
#: and each move's guess is also relaxed (:func:`~lieswarm.guesses.relaxed_guess`); the
#: POLISH_PER_BASE cheapest new classes by guess cost are solved, then the next optimum. It stops
#: after POLISH_PATIENCE solves in a row without a cheaper optimum, or POLISH_LIMIT in all. On
#: 32 benchmark scenarios two classes per optimum and a patience of 8 reach every best class
#: known; one or three classes per optimum miss some.
POLISH_PER_BASE = 2
#: After those, the polish solves the cheapest (by guess cost) of the base's conflicting agents
#: turned the other way (:func:`~lieswarm.guesses.turned_guess`): the rotation classes the
#: flips and reroutes never change. On the campaign's four-unicycle swap (019 of seed 7) the
#: cheapest optimum known has two agents turned the other way, one turn from each of two bases.
TURNS_PER_BASE = 1
POLISH_PATIENCE = 8
POLISH_LIMIT = 32
#: The built-in exploration's turns: after its first seeds it solves the cheapest optimum so far
#: (the single solve's, or a coarse one) with BUILTIN_TURNS of its agents turned the other way
#: (:func:`~lieswarm.guesses.turned_guess`), those that then turn least first, as the polish
#: ranks them. No side assignment changes an agent's rotation class, and the polish, which
#: turns agents, rarely runs within the default's price: before, 11 of the 33 misses of the
#: default on the optima benchmark (seeds 7 and 8) had an agent turning the other way.
BUILTIN_TURNS = 1
#: The turns per optimum where no local search follows the seeds (up to three conflicting
#: pairs): those teams solve all their seeds well within the price. Two: on the campaign's three
#: SO(3) attitudes 025 of seed 8 the cheaper class turns the second agent of the ranking.
SMALL_TEAM_TURNS = 2
#: The built-in exploration's price, in single solves: :func:`lieswarm.solve` measures its single
#: solve's work first (:func:`lieswarm.runtime.work`), and its exploration then gets
#: ``DEFAULT_PRICE - 1`` of them (``budget``), one of which is kept for refining the cheapest
#: class (``reserve``). At 4 and 5 the default missed the cheapest class of a five-agent crossing
#: (5.8 % above it, three guesses solved); at 6 it solves five and finds it.
DEFAULT_PRICE = 6.0
#: The work (modelled seconds, :func:`lieswarm.runtime.work`) of building and classifying one
#: polish move, per agent: what the solves, the detour planning and the relaxations do not charge
#: of the polish's time (0.1 s per solve on the 5- and 6-agent cases of the optima benchmark).
MOVE_WORK = 0.01
#: Classes refined even past the budget: the cheapest two on the coarse grid (mirror images
#: aside). The coarse grid's ranking of classes within a few per cent is not reliable: on a
#: four-agent crossing the cheapest coarse class refines 0.27 % above the second.
REFINED_PAST_BUDGET = 2
#: L-BFGS iterations for a polishing candidate's relaxation: on the 10-agent circle swap's 45
#: flips the candidates' ranking by guess cost after 60 iterations has a Spearman correlation
#: of 0.999 with the ranking after a full relaxation (0.90 after 30), at 60 % of its time.
POLISH_RELAXATION_ITERATIONS = 60


@dataclass(frozen=True)
class ExploreOptions:
    """How an exploration explores; the fields are the keywords of :func:`explore` (see there)."""

    count: int
    intervals: int = 200
    coarse_intervals: int | None = None
    solver: str = DEFAULT_SOLVER
    tolerance: float = direct.DEFAULT_TOLERANCE
    callback: ProgressCallback | None = None
    refine_within: float | None = None
    local_search: bool = True
    builtin: bool = False
    max_iterations: int | None = None
    search_time_limit: float | None = None
    known: Solution | None = None
    budget: float | None = None
    reserve: float = 0.0

    def __post_init__(self):
        if self.count < 1:
            raise ValueError(f"count: expected at least 1 guess, got {self.count}")
        for name in ("search_time_limit", "budget"):
            value = getattr(self, name)
            if value is not None and not value >= 0:
                raise ValueError(f"{name}: expected seconds >= 0, got {value!r}")
        if not self.reserve >= 0:
            raise ValueError(f"reserve: expected seconds >= 0, got {self.reserve!r}")


def explore(
    problem: FormationProblem,
    *,
    count: int,
    **settings: Any,
) -> Exploration:
    """Solve from ``count`` guesses on a coarse grid, keep one optimum per winding class, refine.

    The public entry point: its keywords are the fields of :class:`ExploreOptions` (an unknown
    one raises ``TypeError``), and it runs one :class:`Search`.

    Parameters
    ----------
    count
        Number of initial guesses (``>= 1``).
    intervals
        The grid the distinct optima are refined on (warm-started from the coarse solves).
    coarse_intervals
        The exploration grid (default :func:`coarse_grid`): it only has to tell the classes
        apart, since every distinct optimum is then solved on ``intervals``.
    solver, tolerance, callback
        As for :func:`lieswarm.solvers.direct.solve`.
    refine_within
        Refine only the classes whose coarse cost is within this fraction of the cheapest
        (the built-in default exploration uses 0.02), or within :data:`REFINE_SAFETY` times the
        cheapest class's coarse-to-fine cost shift when that is smaller (but at least
        :data:`REFINE_FLOOR`); ``None`` refines every distinct optimum.
    local_search
        With more than three conflicting pairs and ``count >= 6``, half of ``count`` seeds and
        the rest is the local search over classes, then the polish runs (beyond ``count``);
        False solves the first ``count`` guesses of the list and nothing else.
    builtin
        The built-in default exploration of a plain solve: only the side assignments, the
        plain solve's guess and the roundabouts seed (:func:`~lieswarm.explore.exploration_guesses`).
    max_iterations
        NLP iterations allowed to the plain solve's own guess and to each refinement (default:
        the direct solver's); the other coarse solves get at most
        :data:`EXPLORE_MAX_ITERATIONS`, or ``max_iterations`` when that is smaller.
    search_time_limit
        Seconds the coarse search may take (default: no limit): past them no further guess is
        solved and the optima found so far are refined (``Exploration.cut_short``). The
        refinement itself runs under the caller's :func:`lieswarm.runtime.limit`, if any.
    known
        A solution of ``problem`` on ``intervals`` found before (the single solve of
        :func:`lieswarm.solve`): it is one of the optima, its class is not refined again, and
        the plain solve's own guess is not solved on the coarse grid (``known`` stands for it).
    budget, reserve
        The exploration's price, in modelled seconds of the work clock
        :func:`lieswarm.runtime.work` (default: none): the search starts no guess past
        ``budget - reserve`` (``Exploration.budget_spent``), and past ``budget`` no class but
        the cheapest is refined. :func:`lieswarm.solve`'s built-in exploration gets
        :data:`DEFAULT_PRICE` single solves. Unlike ``search_time_limit``, a spent budget is
        not a cut: the search's best so far is the answer of a complete run.

    Returns
    -------
    Exploration
        Distinct optima sorted by cost at ``intervals``; failed solves are not listed.
    """
    options = ExploreOptions(count, **settings)
    return Search(problem, options).run()


def coarse_grid(problem: FormationProblem, intervals: int, coarse_intervals: int | None = None) -> int:
    """The exploration's grid: ``coarse_intervals`` when given, else ``max(12, min(K // 8, 30))``,
    or finer where pairs would otherwise move more than one safety distance relative to each
    other per interval (:func:`~lieswarm.solvers.direct.tunnelling_grid`), but not finer than
    ``intervals``; 12 when ``intervals`` is below 12.

    The coarse grid only has to tell the classes apart, but no finer than needed to keep pairs
    from passing through each other between knots. Grids under 12 intervals are too coarse for
    the detours to hold their sides (moves between knots are limited to half a safety distance:
    at K = 10 the three-unicycle example's side assignments collapse into 2 classes, against 6
    at 12): explore on 12, then solve on K.
    """
    if coarse_intervals:
        return coarse_intervals
    if intervals < 12:
        return 12
    return min(intervals, max(12, min(intervals // 8, 30), direct.tunnelling_grid(problem)))


class Search:
    """One exploration: its coarse grid and seeds, the optima found per class, and its counters.

    Constructing it prepares the grid and the seeds (and starts its clock); :meth:`run` solves
    and refines. ``clock`` gives the seconds the exploration's timings and its
    ``search_time_limit`` are measured in; the NLP solver calls' own time limits
    (:data:`EXPLORE_TIME_PACE`) run on the direct solver's. ``meter`` is the work clock its
    ``budget`` is measured on (:func:`lieswarm.runtime.work`: counted work, so that a priced
    search stops at the same guess on every run).
    """

    def __init__(
        self,
        problem: FormationProblem,
        options: ExploreOptions,
        clock: Callable[[], float] = time.perf_counter,
        meter: Callable[[], float] = runtime.work,
    ):
        problem.check()
        self.problem, self.options, self.clock, self.meter = problem, options, clock, meter
        self.started = clock()
        #: The work clock's reading at the start: ``budget`` is measured on ``meter``.
        self.metered = meter()
        self.coarse = coarse_grid(problem, options.intervals, options.coarse_intervals)
        self.times = np.linspace(0.0, problem.horizon, self.coarse + 1)
        #: The built-in exploration's budget, which an explicit count above it replays first.
        self.prefix = 0 if options.builtin else default_exploration(problem)
        self.plain = plain_guess(problem, self.times)
        # The single solve's own start, when it is another guess than the plain one on this grid.
        self.single_start = (
            None
            if options.known is not None
            else single_solve_guess(problem, options.intervals, self.times, options.solver, built=self.plain)
        )
        self.known_class = None if options.known is None else signature(problem, options.known)
        self.memo: dict = {}
        #: The side items the local search and the polish flip: the conflicting pairs, then the
        #: agents near an obstacle's way (:mod:`lieswarm.explore.patterns`).
        self.pairs = conflicting_pairs(problem, self.times) + conflicting_obstacles(problem, self.times)
        self.full_budget = {} if options.max_iterations is None else {"max_iterations": options.max_iterations}
        self.coarse_cap = min(EXPLORE_MAX_ITERATIONS, options.max_iterations or EXPLORE_MAX_ITERATIONS)
        solved = self.seeded(options.count) if options.builtin else None
        # The built-in exploration plans each guess when it comes to solve it (its price may be
        # spent before the last); an explicit count lists them all first.
        build = iter_exploration_guesses if options.builtin else exploration_guesses
        self.guesses = build(
            problem, self.times, options.count, builtin=options.builtin, plain=self.plain, memo=self.memo, solved=solved
        )
        self.by_class: dict[tuple[int, ...], Optimum] = {}
        self.tried = self.converged = self.timed_out = 0
        limit = options.search_time_limit
        #: The clock's time past which the search solves no further guess, or None.
        self.search_ends = None if limit is None else self.started + limit
        self.cut_short = False
        budget = options.budget
        #: The work clock's readings past which no guess starts, and no class but the cheapest is refined.
        self.budget_ends = None if budget is None else self.metered + max(budget - options.reserve, 0.0)
        self.refine_ends = None if budget is None else self.metered + budget
        self.budget_spent = False
        self.attempted: list[str] = []
        #: Seconds per iteration of the converged coarse solves (they set the time limits).
        self.paces: list[float] = []
        self.visited: set[tuple[int, ...]] = set()
        # Detour guesses are deterministic in (order, sides): a pattern met again from another
        # base gives the same guess, already visited, so it is not planned again (the planning
        # costs about as much as a coarse solve).
        self.planned: set[tuple] = set()
        self.expanded: list[tuple[int, ...]] = []
        self.expanded_costs: list[float] = []
        self.polished: list[tuple[int, ...]] = []
        self.polished_costs: list[float] = []
        self.polish_solves = 0
        #: Flips in a row of the local search that gave no new guess.
        self.fruitless = 0
        #: The classes whose optima the built-in exploration's turns (:meth:`turn_cheapest`) started from.
        self.turned: set[tuple[int, ...]] = set()
        # A barrier without a safety distance is flipped at the scale conflicting_pairs assumes for it.
        self.distances = {pair: distance or 1.0 for pair, distance in pair_safety_distances(problem).items()}
        self.conflicting_agents = sorted({index for pair in self.pairs for index in pair if index < problem.size})

    def seeded(self, limit: int) -> int | None:
        """How many of ``limit`` solves start from the seeds, or None for all of them: with many
        conflicting pairs the side assignments are too many to enumerate, and half of the budget
        seeds, the rest is a local search over classes (see :meth:`phase`)."""
        if self.options.local_search and len(self.pairs) > 3 and limit >= 6:
            return max(3, limit // 2)
        return None

    def run(self) -> Exploration:
        """Solve the seeds (and the local search and polish), then refine the distinct optima."""
        count = self.options.count
        try:
            if self.options.builtin or 2 <= self.prefix < count:
                self.replay_default()
            else:
                self.phase(self.guesses, count)
                self.polish_after(count)
        except _SearchSpent:
            self.cut_short = True
            runtime.record_cut(f"the exploration's search, after {self.tried} guesses")
        except _BudgetSpent:
            self.budget_spent = True
        explored = self.clock() - self.started
        optima = self.refine()
        finished = self.clock()
        return Exploration(
            optima=optima,
            tried=self.tried,
            converged=self.converged,
            coarse_intervals=self.coarse,
            expanded=self.expanded,
            polished=self.polished,
            timed_out=self.timed_out,
            cut_short=self.cut_short,
            budget_spent=self.budget_spent,
            timings={
                "explore_s": explored,
                "refine_s": finished - self.started - explored,
                "total_s": finished - self.started,
            },
        )

    def replay_default(self) -> None:
        """The built-in exploration first (its guesses, its local search, the plain solve's guess,
        its polish), so that asking for more guesses never ends above the default; the rest of an
        explicit budget then goes on as usual, and the polish again from the optima not polished yet."""
        count, builtin = self.options.count, self.options.builtin
        first = (
            self.guesses
            if builtin
            else exploration_guesses(
                self.problem,
                self.times,
                self.prefix,
                builtin=True,
                plain=self.plain,
                memo=self.memo,
                solved=self.seeded(self.prefix),
            )
        )
        self.phase(first, count if builtin else self.prefix)
        # The built-in default never ends above a single solve: it also starts where one does
        # (and from the plain guess on this grid, another candidate of the same list).
        for guess in (self.plain, self.single_start):
            if guess is not None and guess.description not in self.attempted:
                self.attempt(guess)
        self.turn_cheapest()
        extra = self.polish_after(count if builtin else self.prefix)
        if not builtin:
            self.phase([guess for guess in self.guesses if guess.description not in self.attempted], count, extra)
            self.polish_after(count)

    def phase(self, listed: Iterable[Guess], limit: int, extra: int = 0) -> None:
        """The seeds, then (with many conflicting pairs) a local search over classes that flips one
        pair's side at a time; ``extra`` solves already made by a polish do not count. The
        built-in exploration's turns (:meth:`turn_cheapest`) come after it, while its price lasts:
        where a local search runs, its flips come first."""
        solved = self.seeded(limit)
        pending = iter(listed) if solved is None else itertools.islice(listed, solved)
        while self.tried < limit + extra:
            self.check_budget()
            guess = next(pending, None)
            if guess is None:
                break
            self.attempt(guess)
        if solved is not None:
            self.flip_search(limit + extra)

    def turn_cheapest(self) -> None:
        """The cheapest optimum so far (the ``known`` single solve's or a coarse one), unless its
        class was turned before, solved with its :data:`BUILTIN_TURNS` (:data:`SMALL_TEAM_TURNS`
        without a local search) first agents turned the other way, ranked as the polish ranks
        turns (:meth:`polish_candidates`), in classes not met yet."""
        base, key = self.cheapest_motion()
        if base is None or key in self.turned:
            return
        self.turned.add(key)
        problem = self.problem
        # An agent turned the other way turns 2π minus its angle (SE(2): |Δθ|; SO(3), SE(3): φ):
        # the largest angle first is the least turn first, and only the guesses solved are built.
        angles = rotation_angles(problem, base.configurations)
        ranked = sorted(range(problem.size), key=lambda agent: (-angles[problem.agents[agent].name], agent))
        # Without a local search (few conflicting pairs) the seeds are few and the price is
        # rarely spent: every agent may turn.
        allowed = BUILTIN_TURNS if self.seeded(self.options.count) is not None else SMALL_TEAM_TURNS
        solved = 0
        for agent in ranked:
            if solved >= allowed:
                break
            runtime.charge(MOVE_WORK * problem.size)
            move = turned_guess(problem, self.times, base, agent)
            if move is None or not inside_domain(problem, move.configurations):
                continue
            key = signature_of(problem, move.configurations)
            if key in self.by_class or key in self.visited:
                continue
            self.visited.add(key)
            solved += 1
            move.description = f"{base.description}, {problem.agents[agent].name} turned the other way"
            self.attempt(move)

    def cheapest_motion(self) -> tuple[Guess | None, tuple[int, ...] | None]:
        """The motion of the cheapest optimum so far on the coarse grid and its class: the
        ``known`` solution's (resampled) when it is at most the cheapest coarse optimum's cost,
        else that optimum's; ``(None, None)`` before any."""
        known = self.options.known
        coarse = min(self.by_class.values(), key=lambda item: item.cost, default=None)
        if known is not None and known.converged and (coarse is None or known.cost <= coarse.cost):
            motion = Guess(known.configurations, SINGLE_SOLVE)
            return direct.resample_guess(self.problem, motion, self.coarse), self.known_class
        if coarse is None:
            return None, None
        return Guess(coarse.solution.configurations, f"#{coarse.found}"), coarse.classes

    def polish_after(self, limit: int) -> int:
        """The polish, where a local search ran; returns its solves, which come on top of the budget."""
        if self.seeded(limit) is None:
            return 0
        before = self.tried
        self.visited.update(self.by_class)
        self.polish()
        return self.tried - before

    def time_limit(self) -> float | None:
        """The time limit of a capped coarse solve (:data:`EXPLORE_TIME_PACE`), None before any converged."""
        if not self.paces:
            return None
        return max(EXPLORE_TIME_FLOOR, EXPLORE_TIME_PACE * max(self.paces) * EXPLORE_MAX_ITERATIONS)

    def attempt(self, guess: Guess) -> Solution | None:
        """Solve from ``guess`` on the coarse grid and keep the optimum of its class; None when
        it failed (or was given up, or the guess meets another agent and is skipped, uncounted)."""
        problem, options = self.problem, self.options
        if not inside_domain(problem, guess.configurations):
            return None
        self.check_budget()
        left = None if self.search_ends is None else self.search_ends - self.clock()
        if left is not None and left <= 0:
            raise _SearchSpent
        self.tried += 1
        self.attempted.append(guess.description)
        # The plain solve's own guess keeps the solver's full budget, in iterations and time:
        # exploring never ends above a single solve.
        full = guess.description.startswith("default: ")
        try:
            # This search reports its own cut (run), not each coarse solve it stops.
            with runtime.limit(left, shared=False), direct.time_limit(None if full else self.time_limit()):
                solution = direct.solve_subset(
                    problem,
                    intervals=self.coarse,
                    guess=guess,
                    solver=options.solver,
                    tolerance=options.tolerance,
                    callback=options.callback,
                    stage=f"explore K={self.coarse}",
                    between_knots=options.intervals == self.coarse,
                    **(self.full_budget if full else {"max_iterations": self.coarse_cap}),
                )
        except direct.SolveTimeout:
            self.timed_out += 1
            return None
        if solution.status is Status.TIME_LIMIT:
            raise _SearchSpent
        if not solution.converged:
            return None
        self.record(guess, solution)
        return solution

    def check_budget(self) -> None:
        """Raise :class:`_BudgetSpent` when the search's share of ``budget`` is spent (checked
        before each guess is solved, and before the guesses of a local-search or polish step
        are planned, which can cost as much as the solves)."""
        if self.budget_ends is not None and self.meter() >= self.budget_ends:
            raise _BudgetSpent

    def record(self, guess: Guess, solution: Solution) -> None:
        """Count a converged coarse solve, its pace, and its optimum when its class is new or cheaper."""
        self.converged += 1
        # Per iteration, with the work between rounds (near rows, idle agents) but not the
        # building of the NLP, which the limit does not count either.
        spent = solution.timings.get("total_s", 0.0) - solution.timings.get("build_s", 0.0)
        self.paces.append(max(spent, 0.0) / max(solution.iterations, 1))
        key = signature(self.problem, solution)
        if key not in self.by_class or solution.cost < self.by_class[key].solution.cost:
            self.by_class[key] = _optimum(self.problem, solution, key, guess.description, self.tried)

    def flip_search(self, limit: int) -> None:
        """Best first: flip the pairs of the cheapest optimum not expanded yet, closest pairs
        first; an improvement restarts from the new cheapest, a stall moves on to the next."""
        self.visited.update(self.by_class)
        self.fruitless = 0
        while self.tried < limit:
            base = _next_base(self.by_class.values(), self.expanded, self.expanded_costs)
            if base is None:
                break
            try:
                self.flip_pairs_of(base, limit)
            except _FlipsFruitless:
                break

    def flip_pairs_of(self, base: Optimum, limit: int) -> None:
        """Solve ``base`` with one pair's side flipped at a time, until one is cheaper or ``limit`` solves."""
        problem, pairs = self.problem, self.pairs
        sides = solution_sides(problem, base.solution.configurations, pairs)
        for pair in pairs_by_closeness(problem, base.solution.configurations, pairs):
            if self.tried >= limit:
                break
            if self.options.builtin and self.fruitless >= FRUITLESS_PATTERNS:
                # The planner cannot realise these flips here (seeds.FRUITLESS_PATTERNS): the
                # rest of the price goes to the polish, which moves the optima themselves.
                raise _FlipsFruitless
            self.check_budget()
            pattern = dict(sides)
            pattern[pair] = -pattern[pair]
            candidate = sided_guess(
                problem, self.times, pattern, pairs, self.visited, required=[pair], memo=self.memo, planned=self.planned
            )
            if candidate is None:
                self.fruitless += 1
                continue
            self.fruitless = 0
            self.visited.add(signature_of(problem, candidate.configurations))
            candidate.description = f"flip {item_label(problem, pair)}"
            solution = self.attempt(candidate)
            if solution is not None and solution.cost < base.cost * (1 - 1e-9):
                break

    def polish(self) -> None:
        """Flips of the optima themselves, ranked by the cost of the flipped (or relaxed) guess:
        a move the planned flips of the local search cannot make, since those re-plan every agent
        from the geodesics."""
        best = min((item.cost for item in self.by_class.values()), default=np.inf)
        last_gain = self.tried
        for _ in range(POLISH_LIMIT):
            # Bases whose flips are all visited solve nothing: at most POLISH_LIMIT bases a call.
            if self.tried - last_gain >= POLISH_PATIENCE or self.polish_solves >= POLISH_LIMIT:
                break
            self.visited.update(self.by_class)
            self.check_budget()
            base = _next_base(self.by_class.values(), self.polished, self.polished_costs)
            if base is None:
                break
            best, last_gain = self.polish_base(base, best, last_gain)

    def polish_base(self, base: Optimum, best: float, last_gain: int) -> tuple[float, int]:
        """Solve the :data:`POLISH_PER_BASE` cheapest new classes of ``base``'s flips and reroutes,
        then the :data:`TURNS_PER_BASE` first of its agents turned the other way; returns the
        best cost so far and the solve count at the last gain (moved on by the turns that gained
        nothing: they do not count against :data:`POLISH_PATIENCE`)."""
        taken: set[tuple[int, ...]] = set()
        moves, turns = self.polish_candidates(base)
        for candidates, allowed in ((moves, POLISH_PER_BASE), (turns, TURNS_PER_BASE)):
            solved = 0
            for _, _, key, option in candidates:
                if solved >= allowed or self.tried - last_gain >= POLISH_PATIENCE or self.polish_solves >= POLISH_LIMIT:
                    break
                if key in taken or key in self.visited:
                    continue
                taken.add(key)
                self.visited.add(key)
                solved += 1
                option.description = f"polish: {option.description}"
                before = self.tried
                solution = self.attempt(option)
                self.polish_solves += self.tried - before
                if solution is not None and solution.cost < best * (1 - 1e-9):
                    best, last_gain = solution.cost, self.tried
                elif candidates is turns:
                    # A turn that gains nothing does not spend the flips' patience (POLISH_LIMIT
                    # still counts it): on a five-agent crossing two such turns ended the polish
                    # before the flip that reaches the cheapest class (2.4 % lower).
                    last_gain += self.tried - before
        return best, last_gain

    def polish_candidates(self, base: Optimum) -> tuple[list, list]:
        """Candidates ``(guess cost, order, class, guess)`` of new classes, cheapest first: those
        of the flips and reroutes, and those of the agents turned the other way.

        Each conflicting pair flipped on the base optimum, each agent of those pairs straightened
        and mirrored, and each of those moves relaxed, unless the move is inside the domain in a
        class already visited (its relaxation almost always stays there, in 1-6 % of such flips
        it leaves: not worth the relaxations of the others). Apart, each agent of those pairs
        turned the other way (:func:`~lieswarm.guesses.turned_guess`; the positions do not move,
        so it is not relaxed), ranked by how far the agent then turns
        (:func:`~lieswarm.numerics.windings.rotation_angles`, the least first: an agent whose
        short way is nearly a half turn loses least by going the other way). A turned guess
        spins its agent on its path: its guess cost would not rank among the flips', and among
        turned guesses it ranks them worse than the angle (on the campaign's six-unicycle swap,
        067 of seed 7, the one turn that lowers the cheapest optimum, a5 at 3.12 rad, is fourth
        by guess cost and first by angle).
        """
        problem, times = self.problem, self.times
        start = Guess(base.solution.configurations, f"#{base.found}")
        moves = [flipped_guess(problem, times, start, pair, self.distances.get(pair, 1.0)) for pair in self.pairs]
        moves += [
            rerouted_guess(problem, times, start, agent, mirror)
            for agent in self.conflicting_agents
            for mirror in (False, True)
        ]
        turns = [turned_guess(problem, times, start, agent) for agent in self.conflicting_agents]
        # The moves' building and classification, which no solver or planner charges.
        runtime.charge(MOVE_WORK * problem.size * (len(moves) + len(turns)))
        # A flip or reroute changes pair classes; the headings it re-lifts from the moved paths
        # can turn an agent on paper (a bent path's tangent) where its solve returns to the
        # base's rotation: its class is the moved pairs' with the base's rotations, so that such
        # moves do not pass for new classes and crowd out the others.
        pairs = len(base.windings) + len(base.obstacle_windings)

        def moved_class(configurations) -> tuple[int, ...]:
            return signature_of(problem, configurations)[:pairs] + base.classes[pairs:]

        candidates = []
        for move in moves:
            if move is None:
                continue
            options = []
            if inside_domain(problem, move.configurations):
                key = moved_class(move.configurations)
                if key in self.visited:
                    continue
                options.append((key, move))
            relaxed = relaxed_guess(problem, times, move, max_iterations=POLISH_RELAXATION_ITERATIONS)
            if relaxed is not None:
                options.append((moved_class(relaxed.configurations), relaxed))
            for key, option in options:
                if key not in self.visited:
                    candidates.append((direct.guess_cost(problem, option.configurations), len(candidates), key, option))
        turned = []
        for agent, move in zip(self.conflicting_agents, turns, strict=True):
            if move is not None and inside_domain(problem, move.configurations):
                key = signature_of(problem, move.configurations)
                if key not in self.visited:
                    angle = rotation_angles(problem, move.configurations)[problem.agents[agent].name]
                    turned.append((angle, len(turned), key, move))
        return sorted(candidates, key=lambda item: item[:2]), sorted(turned, key=lambda item: item[:2])

    def refine(self) -> list[Optimum]:
        """The distinct optima solved on the requested grid, sorted by cost, then those left on
        the coarse grid (their ``note`` says why)."""
        options = self.options
        refined: dict[tuple[int, ...], Optimum] = {}
        unrefined: list[Optimum] = []
        kept: list[Optimum] = []
        margin = options.refine_within
        for optimum in _ranked(self.by_class.values()):
            note = _coarse_note(optimum, kept, margin) if options.refine_within is not None else ""
            if not note and runtime.expired():
                note = "not refined: the time limit was reached"
                runtime.record_cut("the refinement of the exploration's other classes")
            if (
                not note
                and len(kept) >= REFINED_PAST_BUDGET
                and self.refine_ends is not None
                and self.meter() >= self.refine_ends
            ):
                note = "not refined: the exploration's budget was spent"
            if note:
                optimum.note = note
                unrefined.append(optimum)
                continue
            kept.append(optimum)
            solution = self.refined_solution(optimum)
            if not solution.converged:
                # A class that cannot be refined is not the cheapest answer: the next class
                # takes its place (and is compared with the margin and mirror images instead).
                kept.pop()
                optimum.note = f"its refinement on K={options.intervals} failed ({solution.status.value})"
                unrefined.append(optimum)
                continue
            if options.refine_within is not None and len(kept) == 1 and options.intervals != self.coarse:
                shift = abs(solution.cost - optimum.cost) / max(abs(solution.cost), 1e-300)
                margin = min(options.refine_within, max(REFINE_FLOOR, REFINE_SAFETY * shift))
            guess = optimum.guess
            if solution is options.known:
                guess = f"{SINGLE_SOLVE} (and {guess})"
            else:
                solution.stats["guess"] = guess
            key = signature(self.problem, solution)
            if key not in refined or solution.cost < refined[key].solution.cost:
                refined[key] = _optimum(self.problem, solution, key, guess, optimum.found)
        known = options.known
        if known is not None and known.converged and self.known_class not in refined:
            refined[self.known_class] = _optimum(self.problem, known, self.known_class, SINGLE_SOLVE, 0)
        optima = _ranked(refined.values())
        return optima + [item for item in unrefined if item.classes not in refined]

    def refined_solution(self, optimum: Optimum) -> Solution:
        """``optimum`` solved on the requested grid, warm-started from its coarse solution; the
        ``known`` solution instead when it is of the same class and not clearly dearer."""
        options, known = self.options, self.options.known
        # A class can hold more than one extremal (two parked agents: staying put, J = 4, or
        # stepping aside, J = 2.27): the known one stands for the class only within the coarse
        # grid's error of this optimum's cost.
        if (
            known is not None
            and known.converged
            and optimum.classes == self.known_class
            and known.cost <= optimum.cost * (1 + REFINE_FLOOR)
        ):
            return known
        if options.intervals == self.coarse:
            return optimum.solution
        return direct.solve_subset(
            self.problem,
            intervals=options.intervals,
            warm_start=optimum.solution,
            solver=options.solver,
            tolerance=options.tolerance,
            callback=options.callback,
            **self.full_budget,
        )


class _SearchSpent(Exception):
    """The search's time (``search_time_limit``) is spent: no further guess is solved."""


class _FlipsFruitless(Exception):
    """The built-in local search's flips gave no new guess :data:`~lieswarm.explore.seeds.FRUITLESS_PATTERNS` times in a row."""


class _BudgetSpent(Exception):
    """The search's share of its ``budget`` is spent: no further guess is solved."""


def _optimum(problem: FormationProblem, solution: Solution, key: tuple[int, ...], guess: str, found: int) -> Optimum:
    """The optimum of ``solution``, its class ``key``, windings (pairs' and obstacles') and rotation classes."""
    rotations = rotation_classes(problem, solution.configurations)
    obstacles = obstacle_windings(problem, solution.configurations)
    return Optimum(
        solution, pair_windings(problem, solution), key, guess, found, rotations=rotations, obstacle_windings=obstacles
    )


def _coarse_note(optimum: Optimum, kept: list[Optimum], margin: float) -> str:
    """Why ``optimum`` stays on the coarse grid given the optima ``kept`` for refinement (the
    cheapest first), or "" when it is refined."""
    if not kept:
        return ""
    # Exact ties are mirror images of a symmetric scenario: one refinement serves.
    if any(abs(optimum.cost - other.cost) <= 1e-9 * abs(other.cost) for other in kept):
        return "same coarse cost as a refined optimum (a mirror image)"
    if optimum.cost > kept[0].cost * (1.0 + margin):
        return f"coarse cost more than {margin:.1%} above the cheapest"
    return ""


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
