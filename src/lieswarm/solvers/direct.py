"""The direct method: an exact Lie-group transcription solved as a sparse NLP (theory §8).

This module runs the solve: mesh sequencing (:func:`solve`), idle agents and given motions
(:func:`solve_subset`), the rounds that give close pairs their rows, and one NLP call from a
guess or a warm start. The transcription and its NLP are in :mod:`lieswarm.solvers.nlp`, the
choices the solve makes in :mod:`lieswarm.solvers.policies`, the solution's assembly and
checks in :mod:`lieswarm.solvers.assembly`, the default guess in :mod:`lieswarm.guesses.default`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from lieswarm import runtime
from lieswarm.guesses import Guess, controls_from_configurations, nudged_out_of_plane, separate_paths
from lieswarm.guesses.default import RELAXED_AGENTS as RELAXED_AGENTS
from lieswarm.guesses.default import default_guess as default_guess
from lieswarm.guesses.default import guess_cost as guess_cost
from lieswarm.guesses.default import resample_guess as resample_guess
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.forces import evaluator_of
from lieswarm.numerics.layout import StateLayout
from lieswarm.numerics.resampling import interpolate_configurations, interpolate_rows
from lieswarm.numerics.resampling import resample_configurations as resample_configurations
from lieswarm.solution import Solution, Status
from lieswarm.solvers.assembly import Motion, assemble, check_between_knots, with_idle
from lieswarm.solvers.common import check_grid_and_solver, finish, knot_times
from lieswarm.solvers.nlp.cache import clear_cache as clear_cache
from lieswarm.solvers.nlp.cache import transcription_for
from lieswarm.solvers.nlp.multipliers import costate_to_multipliers, multipliers_to_costate
from lieswarm.solvers.nlp.progress import SolveTimeout as SolveTimeout
from lieswarm.solvers.nlp.progress import time_limit as time_limit
from lieswarm.solvers.nlp.settings import DEFAULT_TOLERANCE as DEFAULT_TOLERANCE
from lieswarm.solvers.nlp.settings import FATROP_STALLED, IPOPT, status_of
from lieswarm.solvers.nlp.transcription import DirectTranscription as DirectTranscription
from lieswarm.solvers.nlp.transcription import Transcription
from lieswarm.solvers.options import SOLVE_SETTINGS, SUBSET_SETTINGS, DirectOptions, options_from
from lieswarm.solvers.policies import DISTANT_FACTOR as DISTANT_FACTOR
from lieswarm.solvers.policies import IDLE_GAIN as IDLE_GAIN
from lieswarm.solvers.policies import (
    boundary_grading,
    coarse_grid,
    collides,
    entry_count,
    has_distant_pair,
    merge_paths,
    pair_selections,
    resolved_rows,
    sequenced,
    widened_selections,
)
from lieswarm.solvers.policies import idle_agents as idle_agents
from lieswarm.solvers.policies import local_frame as local_frame
from lieswarm.solvers.policies import starting_grid as starting_grid
from lieswarm.solvers.policies import tunnelling_grid as tunnelling_grid

__all__ = ["SOLVE_WORK_PER_CALL", "SOLVE_WORK_PER_ITERATION", "DirectTranscription", "solve", "solve_subset"]


#: The work an NLP solve charges to :func:`lieswarm.runtime.work` (modelled seconds): per call,
#: and per iteration per grid interval per agent and barrier pair. Fitted on 528 direct solves of
#: 2 to 6 unicycles at K = 12 to 200 (the optima benchmark's crossings and circle swaps, 2 cores,
#: 2026-12-20): the model is within 30 % of the measured time on half of them.
SOLVE_WORK_PER_CALL = 0.05
SOLVE_WORK_PER_ITERATION = 5.4e-5


def solve(
    problem: FormationProblem,
    *,
    guess: Guess | None = None,
    warm_start: Solution | None = None,
    coarse_intervals: int | None = None,
    **settings,
) -> Solution:
    """Solve ``problem`` by the direct method.

    The settings (``intervals`` to ``solver_options`` below) are keywords that make a
    :class:`~lieswarm.solvers.options.DirectOptions`; their defaults are its fields'.

    Parameters
    ----------
    problem
        The problem; :meth:`~lieswarm.model.problem.FormationProblem.check` is called first.
    intervals
        ``K >= 2`` (default 200).
    guess
        Initial configurations (default: :func:`~lieswarm.guesses.default.default_guess`, the
        cheapest of a few guesses in the barriers' domain). Ignored when ``warm_start`` is given.
        A team of SE(3) bodies whose boundary poses lie in one plane has its guess nudged off
        that plane (:func:`lieswarm.guesses.nudged_out_of_plane`: a planar guess never leaves it).
    warm_start
        A previous :class:`Solution` (any grid): its configurations, controls, costates and
        barrier multipliers start the solve. Pairs that it lets pass closer than their safety
        distance between its knots are pushed apart on this grid first
        (:func:`lieswarm.guesses.separate_paths`).
    solver
        ``"ipopt"`` (default) or ``"fatrop"``.
    tolerance, max_iterations
        Passed to the NLP solver (default ``1e-10`` and 1000).
    callback
        Called with an :class:`IterationInfo` at every iteration.
    throw
        Raise :class:`~lieswarm.solution.SolveError` instead of returning a failed solution.
    derivatives
        ``"structured"`` (per-stage derivatives assembled by the stage structure),
        ``"pairwise"`` (pair terms mapped over (pair, knot) entries) or ``"automatic"``
        (CasADi differentiates the whole expanded NLP); ``"auto"`` picks by ``pair_rows``.
    pair_rows
        Which pair-knots get the inequality ``φ ≥ ε``: ``"all"``, ``"near"`` (those that come
        within a few safety distances) or ``"auto"`` (all up to 12 agents); see
        :func:`solve_subset`.
    solver_options
        Extra options for IPOPT or FATROP, e.g. ``{"print_level": 5}``.
    coarse_intervals
        Solve first on this coarser grid and warm-start the requested one from it (mesh
        sequencing). Default: ``K // 4``, or finer when a pair would move more than
        :data:`~lieswarm.solvers.policies.COARSE_RELATIVE_MOTION` safety distances relative to
        each other per interval (the barrier acts at the knots only: a coarser grid could let
        pairs pass through each other between knots, see
        :func:`~lieswarm.solvers.policies.tunnelling_grid`), and none when that is not coarser
        than about ``2K/3``; ``0`` turns it off. Pairs that the coarse solution lets pass
        closer than ``d`` between its knots are pushed apart on ``K`` before the fine solve
        starts. A failed coarse solve falls back to solving on ``K`` directly.

    The knots are equally spaced, unless a pair starts or ends within a few % of its safety
    distance (:func:`~lieswarm.solvers.policies.boundary_grading`): the grid is then graded
    towards both ends (:func:`~lieswarm.solvers.common.knot_fractions`), where the barrier's
    layer is, on every grid of the solve (coarse, ``K``, and the indirect method's ``2K``).
    Guesses are still given on equal intervals; they are taken onto the graded knots.

    Returns
    -------
    Solution
        ``status`` and ``message`` say how it ended; a failure never has ``converged=True``.
    """
    options = options_from(settings, SOLVE_SETTINGS, "solve")
    problem.check()
    intervals = options.intervals
    if coarse_intervals is None:
        coarse_intervals = coarse_grid(problem, intervals) if intervals >= 40 and warm_start is None else 0
    if sequenced(coarse_intervals, intervals, options.solver, warm_start):
        fine = _mesh_sequenced(problem, guess, options, coarse_intervals)
        if fine is not None and (fine.converged or fine.status is Status.TIME_LIMIT):
            return fine
    return _solve_free(problem, tuple(range(problem.size)), (), guess, warm_start, options)


def _mesh_sequenced(
    problem: FormationProblem, guess: Guess | None, options: DirectOptions, coarse_intervals: int
) -> Solution | None:
    """The solve on ``coarse_intervals`` and, when it converged, the one on ``options.intervals``
    warm-started from it (that one is returned, or None; or the coarse one, cut short by the
    run's time limit)."""
    started = time.perf_counter()
    coarse_options = replace(
        options, intervals=coarse_intervals, throw=False, stage=f"direct K={coarse_intervals}", between_knots=False
    )
    coarse_guess = None if guess is None else resample_guess(problem, guess, coarse_intervals)
    coarse = _solve_free(problem, tuple(range(problem.size)), (), coarse_guess, None, coarse_options)
    if coarse.status is Status.TIME_LIMIT:
        return coarse
    if not coarse.converged:
        return None
    fine = _solve_free(problem, tuple(range(problem.size)), (), None, coarse, options)
    fine.stats["coarse"] = {
        "intervals": coarse_intervals,
        "iterations": coarse.iterations,
        "guess": coarse.stats.get("guess"),
        "warm_start": fine.stats.get("guess"),
    }
    fine.stats["guess"] = coarse.stats.get("guess")
    fine.iterations += coarse.iterations
    fine.timings["build_s"] = fine.timings.get("build_s", 0.0) + coarse.timings.get("build_s", 0.0)
    fine.timings["total_s"] = time.perf_counter() - started
    return fine


def solve_subset(
    problem: FormationProblem,
    *,
    free: Sequence[int] | None = None,
    fixed_configurations: Sequence[np.ndarray] = (),
    guess: Guess | None = None,
    warm_start: Solution | None = None,
    **settings,
) -> Solution:
    """The direct solve of the agents ``free``, the others following ``fixed_configurations``.

    ``guess``, ``warm_start`` and the settings are :func:`solve`'s, and ``stage`` (the
    solution's ``method``, default ``"direct"``) and ``between_knots`` (default True): every
    field of :class:`~lieswarm.solvers.options.DirectOptions`.

    ``fixed_configurations`` holds ``(K+1, N, N)`` per agent not in ``free`` (in agent order),
    sampled at the knots. Only interactions involving a free agent enter the NLP; the
    solution lists the free agents, and its ``potential`` is the trapezoid of those
    interactions. :func:`solve` is the case ``free = all``. The grid is graded as in
    :func:`solve` for a whole team, and uniform with given motions.

    ``pair_rows``: ``"all"`` gives every pair-knot its inequality row φ ≥ ε; ``"near"`` only the
    pair-knots within :data:`~lieswarm.solvers.policies.NEAR_FACTOR` safety distances in the
    starting trajectory (an unconstrained pair found closer than
    :data:`~lieswarm.solvers.policies.NEAR_CHECK_FACTOR` d at the solution triggers a re-solve
    with its rows); ``"auto"`` is ``"all"`` up to :data:`~lieswarm.solvers.policies.ALL_ROWS_AGENTS`
    free agents (and ``"near"`` when a pair stays far apart,
    :data:`~lieswarm.solvers.policies.DISTANT_FACTOR`).
    Cost, gradient and Hessian are exact either way. ``derivatives="auto"`` takes the
    stage-structured derivatives with all rows and the mapped-pair ones with ``"near"``.

    ``between_knots``: a converged solution whose motion brings a pair inside its safety
    distance, or an agent inside an obstacle, between two knots ends as ``collides_between_knots`` (off for intermediate
    coarse solves, whose warm starts are repaired instead).

    Idle agents (start = goal, and every force on them along the starting trajectory so weak
    that following it would gain less than :data:`~lieswarm.solvers.policies.IDLE_GAIN`, see
    :func:`~lieswarm.solvers.policies.idle_agents`) are held at rest: an underactuated agent
    at rest is a degenerate point of the NLP (a unicycle has no first-order motion sideways, so
    a sideways force leaves its multipliers free), and IPOPT could drift there for hundreds of
    iterations into another optimum. They enter the solve as given motions and are put back
    with zero controls (``stats["idle_agents"]``); the forces are checked again along the
    solution, and the agents are solved with the others when they have grown.
    """
    options = options_from(settings, SUBSET_SETTINGS, "solve_subset")
    free = tuple(range(problem.size)) if free is None else tuple(free)
    return _solve_free(problem, free, fixed_configurations, guess, warm_start, options)


def _solve_free(
    problem: FormationProblem,
    free: tuple[int, ...],
    fixed_configurations: Sequence[np.ndarray],
    guess: Guess | None,
    warm_start: Solution | None,
    options: DirectOptions,
) -> Solution:
    """:func:`solve_subset` with its settings in ``options``."""
    intervals, solver = options.intervals, options.solver
    check_grid_and_solver(intervals, solver, options.tolerance)
    if guess is not None and not isinstance(guess, Guess):
        raise ValueError(
            f"guess: expected a lieswarm.guesses.Guess (e.g. detour_guess(problem, times)), got {type(guess).__name__}"
        )
    if warm_start is not None and not isinstance(warm_start, Solution):
        raise ValueError(
            f"warm_start: expected a lieswarm.Solution (e.g. an earlier solve's result or Solution.load(path)), "
            f"got {type(warm_start).__name__}"
        )
    fixed = problem.others(free)
    if len(fixed_configurations) != len(fixed):
        raise ValueError(
            f"fixed_configurations: expected {len(fixed)} paths (the agents not in free), "
            f"got {len(fixed_configurations)}"
        )
    # A whole team's grid is graded where a pair starts or ends just outside its safety
    # distance; with given motions (at equal intervals) it stays uniform.
    options = replace(options, grading=0.0 if fixed_configurations else boundary_grading(problem))
    times = np.linspace(0.0, problem.horizon, int(intervals) + 1)
    if warm_start is not None:
        if warm_start.agent_names != [problem.agents[index].name for index in free]:
            reference = None  # _solve_moving names the mismatch
        else:
            reference = resample_configurations([problem.agents[index] for index in free], warm_start, times)
    elif guess is not None:
        reference = list(guess.configurations)
    else:
        full = default_guess(problem, times, list(free), fixed_configurations)
        guess = Guess([full.configurations[index] for index in free], full.description)
        reference = list(guess.configurations)
    unreachable = [problem.agents[index] for index in free if not problem.agents[index].goal_reachable()]
    if unreachable:
        # No motion of these agents can meet their goals (their controls generate a subgroup
        # that does not contain g_start⁻¹ g_goal): say so at once instead of letting IPOPT
        # search for minutes. The guess is returned, evaluated, as the failed solution.
        solution = _solve_moving(
            problem, free, fixed_configurations, guess, warm_start, replace(options, max_iterations=0, throw=False)
        )
        solution.status = Status.INFEASIBLE
        solution.message = "; ".join(map(_unreachable_message, unreachable)) + (
            "; change the goal or the actuated directions"
        )
        return finish(solution, options.throw)
    if reference is not None and any(np.shape(path)[0] != len(times) for path in [*reference, *fixed_configurations]):
        reference = None  # _solve_moving names the mismatch
    if warm_start is None and reference is not None:
        # A planar team of SE(3) bodies: a guess in the plane would never leave it (its best
        # motion there is a saddle; see lieswarm.guesses.planar).
        nudged = nudged_out_of_plane(problem, free, reference, times, fixed_configurations)
        if nudged is not None:
            guess, reference = Guess(nudged, guess.description), nudged
    idle = idle_agents(problem, free, reference, fixed_configurations, times) if reference is not None else []
    if (
        options.pair_rows == "auto"
        and solver == IPOPT
        and reference is not None
        and has_distant_pair(problem, free, reference, fixed_configurations)
    ):
        # Rows φ ≥ ε of a pair that stays far apart carry slacks of order its distance² (4e6
        # at 2000 d): IPOPT's steps and barrier updates then turn erratic. Rows only where
        # pairs come near (re-solved should one come closer without a row), as for big teams.
        options = replace(options, pair_rows="near")
    if not idle:
        return _solve_moving(problem, free, fixed_configurations, guess, warm_start, options)
    return _solve_with_idle(problem, free, fixed_configurations, idle, guess, warm_start, options)


def _unreachable_message(agent) -> str:
    return (
        f"{agent.name}'s goal is not reachable: its actuated directions generate "
        f"{agent.reachable_directions.shape[0]} of {agent.group.dimension} directions, and log(g_start⁻¹ g_goal) "
        "leaves them (e.g. a body that cannot turn asked to turn)"
    )


def _solve_with_idle(
    problem: FormationProblem,
    free: tuple[int, ...],
    fixed_configurations: Sequence[np.ndarray],
    idle: list[int],
    guess: Guess | None,
    warm_start: Solution | None,
    options: DirectOptions,
) -> Solution:
    """The solve of ``free`` with its ``idle`` agents held at rest (see :func:`solve_subset`)."""
    times = np.linspace(0.0, problem.horizon, int(options.intervals) + 1)
    fixed = problem.others(free)
    moving = tuple(index for index in free if index not in idle)
    rest = {index: np.repeat(problem.agents[index].start[None], len(times), axis=0) for index in idle}
    held = sorted([*fixed, *idle])
    given = dict(zip(fixed, fixed_configurations, strict=True)) | rest
    started = time.perf_counter()
    if moving:
        positions = [free.index(index) for index in moving]
        sub_guess = (
            None
            if guess is None
            else Guess([guess.configurations[position] for position in positions], guess.description)
        )
        sub_warm = None if warm_start is None else _restricted(warm_start, positions)
        part = _solve_moving(problem, moving, [given[index] for index in held], sub_guess, sub_warm, options)
        # The held paths rest, so they are the same on the part's (possibly graded) knots.
        times = part.times
    else:
        part = None
    solution = with_idle(problem, part, free, idle, given, times, options.stage, started)
    if solution.converged and moving:
        everyone = [given.get(index) for index in range(problem.size)]
        for index, path in zip(free, solution.configurations, strict=True):
            everyone[index] = path
        if idle_agents(problem, free, [everyone[index] for index in free], fixed_configurations, times) != idle:
            # The others' motion brought stronger forces: solve every agent, from this answer.
            again = _solve_moving(problem, free, fixed_configurations, None, solution, options)
            again.iterations += solution.iterations
            return again
    return finish(solution, options.throw)


def _restricted(solution: Solution, positions: Sequence[int]) -> Solution:
    """``solution`` for the agents at ``positions`` only (a warm start for fewer agents)."""

    def pick(items):
        return [items[position] for position in positions]

    names = pick(solution.agent_names)
    return replace(
        solution,
        agent_names=names,
        group_names=pick(solution.group_names),
        configurations=pick(solution.configurations),
        poses=pick(solution.poses),
        controls=pick(solution.controls),
        costates=pick(solution.costates),
        energies={name: solution.energies[name] for name in names},
        barrier_multipliers=None,
        stages={},
    )


def _solve_moving(
    problem: FormationProblem,
    free: Sequence[int],
    fixed_configurations: Sequence[np.ndarray],
    guess: Guess | None,
    warm_start: Solution | None,
    options: DirectOptions,
) -> Solution:
    """:func:`solve_subset` with every agent of ``free`` in the NLP (its arguments checked there)."""
    max_iterations = options.max_iterations
    if options.pair_rows not in ("auto", "all", "near"):
        raise ValueError(f"pair_rows: expected 'auto', 'all' or 'near', got {options.pair_rows!r}")
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, (int, np.integer)) or max_iterations < 0:
        raise ValueError(f"max_iterations: expected an integer >= 0, got {max_iterations!r}")
    free = tuple(free)
    if warm_start is not None:
        _check_warm_start(problem, free, warm_start)
    pair_rows, derivatives = resolved_rows(options.pair_rows, options.derivatives, len(free), options.solver)
    grading = 0.0 if derivatives == "pairwise" else options.grading  # pairwise grids are uniform
    options = replace(
        options, pair_rows=pair_rows, derivatives=derivatives, intervals=int(options.intervals), grading=grading
    )
    started = time.perf_counter()
    intervals = options.intervals
    times = np.linspace(0.0, problem.horizon, intervals + 1)
    fixed_configurations = [np.asarray(path, dtype=float) for path in fixed_configurations]
    for path in fixed_configurations:
        if path.shape[0] != intervals + 1:
            raise ValueError(f"fixed_configurations: expected {intervals + 1} knots, got {path.shape[0]}")
    layout = StateLayout(problem, free)
    if warm_start is None and guess is None:
        full = default_guess(problem, times, free, fixed_configurations)
        guess = Guess([full.configurations[index] for index in free], full.description)
    if warm_start is None and guess.configurations[0].shape[0] != intervals + 1:
        raise ValueError(
            f"guess: expected configurations at {intervals + 1} knots, got {guess.configurations[0].shape[0]}"
        )
    fixed = problem.others(free)
    reference = (
        resample_configurations(layout.agents, warm_start, times)
        if warm_start is not None
        else list(guess.configurations)
    )
    selection = hessian = None
    if pair_rows == "near":
        starting = merge_paths(problem, free, reference, fixed, fixed_configurations)
        selection, hessian = pair_selections(problem, free, times, starting, fixed, fixed_configurations)
    rounds = 0
    total_built = 0.0
    iterations = 0
    while True:
        solution, built_time = _solve_once(
            problem, free, fixed_configurations, guess, warm_start, options, selection, hessian
        )
        total_built += built_time
        iterations += solution.iterations
        if selection is None or not solution.converged or rounds >= 2:
            break
        everyone = merge_paths(problem, free, solution.configurations, fixed, fixed_configurations)
        widened = widened_selections(problem, free, everyone, selection, hessian)
        if widened is None:
            break
        # An unconstrained pair came close: give it (and its neighbours in time) rows and
        # re-solve from this solution.
        selection, hessian = widened
        warm_start, guess = solution, None
        rounds += 1
    solution.iterations = iterations
    solution.timings["build_s"] = total_built
    solution.timings["total_s"] = time.perf_counter() - started
    solution.stats["pair_rows"] = (
        "all" if selection is None else f"near: {len(selection)} of {entry_count(problem, free, intervals)} pair-knots"
    )
    solution.stats["pair_row_rounds"] = rounds + 1
    solution.stats["pair_hessian"] = (
        "all" if hessian is None else f"near: {len(hessian)} of {entry_count(problem, free, intervals)} pair-knots"
    )
    if options.between_knots and solution.converged:
        check_between_knots(problem, solution, free, fixed, fixed_configurations)
    return finish(solution, options.throw)


def _check_warm_start(problem: FormationProblem, free: tuple[int, ...], warm_start: Solution) -> None:
    """``ValueError`` unless ``warm_start`` is a solution for the agents ``free``, on their groups."""
    free_names = [problem.agents[index].name for index in free]
    if warm_start.agent_names != free_names:
        raise ValueError(
            f"warm_start: expected a solution for agents {free_names}, got one for {warm_start.agent_names}"
        )
    free_groups = [problem.agents[index].group.name for index in free]
    if list(warm_start.group_names) != free_groups:
        raise ValueError(
            f"warm_start: expected a solution on groups {free_groups}, got one on {list(warm_start.group_names)}"
        )


def _solve_once(
    problem: FormationProblem,
    free: tuple[int, ...],
    fixed_configurations: list[np.ndarray],
    guess: Guess | None,
    warm_start: Solution | None,
    options: DirectOptions,
    selection: frozenset | None,
    hessian: frozenset | None,
) -> tuple[Solution, float]:
    """One NLP solve from ``guess`` or ``warm_start`` (``options`` resolved by :func:`_solve_moving`),
    with rows ``φ ≥ ε`` for the pair-knots of ``selection`` and Hessian terms for those of
    ``hessian`` (None: all); the solution and the time spent building the NLP."""
    started = time.perf_counter()
    intervals, solver = options.intervals, options.solver
    times = knot_times(problem.horizon, intervals, options.grading)
    warm = warm_start is not None and solver == IPOPT
    transcription, built = transcription_for(
        problem, options, warm=warm, free=free, selection=hessian, row_selection=selection
    )
    bound = transcription.bind(problem)
    layout = bound.layout
    agents = layout.agents
    steps = np.diff(times)
    configurations, controls, description, meets = _starting_motion(
        problem, bound, times, guess, warm_start, fixed_configurations
    )
    if meets:
        motion = Motion(
            configurations,
            controls,
            [np.zeros((intervals, agent.group.dimension)) for agent in agents],
            None,
            float("nan"),
            Status.GUESS_COLLIDES,
            0,
            {"build_s": 0.0, "solve_s": 0.0, "total_s": 0.0},
            {"guess": description},
        )
        return assemble(problem, bound, times, fixed_configurations, options.stage, motion), 0.0

    frame, local_problem, local_fixed, local_paths = _in_local_frame(problem, fixed_configurations, configurations)
    states = layout.stack_paths(local_paths)
    w0 = transcription.pack(states, np.concatenate(controls, axis=1))
    lam_g0 = np.zeros(transcription.constraint_count)
    if warm_start is not None:
        lam_g0 = _warm_multipliers(transcription, layout, local_problem, states, local_fixed, warm_start, times)
    solve_started = time.perf_counter()
    size = intervals * (len(agents) + len(bound.all_barriers))
    result = _call_nlp(transcription, local_problem, local_fixed, w0, lam_g0, options, size)
    solve_time = time.perf_counter() - solve_started
    stats = transcription.nlp.stats()
    return_status = stats.get("return_status", "unknown")
    status, fatrop_stalled = status_of(stats, solver, options.max_iterations, options.solver_options)
    if transcription.progress.limit_reached:
        status = Status.TIME_LIMIT
        runtime.record_cut(f"the direct solve on K={intervals} ({options.stage})")

    states, stacked_controls = transcription.unpack(np.asarray(result["x"]).ravel())
    gap_multipliers, barrier_multipliers = transcription.split_multipliers(np.asarray(result["lam_g"]).ravel())
    configurations = layout.unstack_paths(states)
    if frame is not None:
        configurations = [frame @ path for path in configurations]
    forces = transcription.knot_forces(local_problem, states, local_fixed)
    build_time = transcription.build_time if built else 0.0
    motion = Motion(
        configurations,
        [stacked_controls[:, layout.control_slices[i]] for i in range(len(agents))],
        multipliers_to_costate(layout, states, gap_multipliers, forces, steps),
        barrier_multipliers,
        float(result["f"]),
        status,
        int(stats.get("iter_count", 0)),
        {"build_s": build_time, "solve_s": solve_time, "total_s": time.perf_counter() - started},
        {
            "nlp_solver": solver,
            "return_status": str(return_status),
            "guess": description,
            "built": built,
            "variables": transcription.variable_count,
            "constraints": transcription.constraint_count,
        },
    )
    solution = assemble(problem, bound, times, fixed_configurations, options.stage, motion)
    if status is Status.TIME_LIMIT:
        solution.message = (
            f"the direct solve on K={intervals} was cut short: its last iterate is returned, not converged"
        )
    if fatrop_stalled:
        solution.message = FATROP_STALLED.format(iterations=solution.iterations)
    return solution, build_time


def _in_local_frame(
    problem: FormationProblem, fixed_configurations: Sequence[np.ndarray], configurations: Sequence[np.ndarray]
) -> tuple:
    """The frame (:func:`~lieswarm.solvers.policies.local_frame`, or None) and the problem, the
    fixed agents' paths and the free agents' paths expressed in it.

    The NLP is solved in a frame centred on the team when the team sits far from the origin
    (left translations leave costs, controls, costates and multipliers unchanged).
    """
    frame = local_frame(problem)
    if frame is None:
        return None, problem, list(fixed_configurations), configurations
    inverse = np.linalg.inv(frame)
    local_fixed = [inverse @ np.asarray(path) for path in fixed_configurations]
    return frame, problem.transformed(inverse), local_fixed, [inverse @ np.asarray(path) for path in configurations]


def _call_nlp(
    transcription: Transcription,
    problem: FormationProblem,
    fixed_configurations: Sequence[np.ndarray],
    w0: np.ndarray,
    lam_g0: np.ndarray,
    options: DirectOptions,
    size: int,
) -> dict:
    """The NLP solver's result from ``w0`` and ``lam_g0``, its iterations reported to ``options.callback``
    and charged to the work clock (``size``: grid intervals times agents and barrier pairs)."""
    lbx, ubx, lbg, ubg = transcription.bounds(problem)
    progress = transcription.progress
    try:
        with progress.watching(options.callback, (lbg, ubg), options.stage):
            result = transcription.nlp(
                x0=w0,
                p=transcription.parameters(problem, fixed_configurations),
                lbx=lbx,
                ubx=ubx,
                lbg=lbg,
                ubg=ubg,
                lam_g0=lam_g0,
            )
    finally:
        runtime.charge(SOLVE_WORK_PER_CALL + SOLVE_WORK_PER_ITERATION * size * progress.iteration)
    if transcription.nlp.stats().get("return_status") == "User_Requested_Stop" and not progress.limit_reached:
        # Python's own SIGINT handler raised inside IPOPT, which CasADi reports as a status.
        raise KeyboardInterrupt("interrupted")
    return result


def _starting_motion(problem, bound, times, guess, warm_start, fixed_configurations) -> tuple:
    """The free agents' configurations and controls to start from (the warm start resampled,
    or the guess, given on equal intervals, taken onto the knots ``times``), its description,
    and whether a pair still meets at an inner knot."""
    agents = bound.layout.agents
    steps = np.diff(times)
    if warm_start is not None:
        configurations = resample_configurations(agents, warm_start, times)
        midpoints = times[:-1] + 0.5 * steps
        controls = [interpolate_rows(warm_start.control_times, u, midpoints) for u in warm_start.controls]
        description = f"warm start ({warm_start.method}, K={warm_start.intervals})"
    else:
        configurations = list(guess.configurations)
        uniform = np.linspace(0.0, problem.horizon, len(times))
        if not np.array_equal(uniform, times):
            configurations = [
                interpolate_configurations(agent.group, uniform, path, times)
                for agent, path in zip(agents, configurations, strict=True)
            ]
        controls = controls_from_configurations(agents, configurations, steps[:, None])
        description = guess.description
    everyone = merge_paths(problem, bound.free, configurations, bound.fixed, fixed_configurations)
    margins = evaluator_of(problem).margins(everyone, bound.all_barriers)
    if collides(margins):
        # A coarser solution can pass closer than d between its knots, where its barrier is
        # not evaluated, and a guess on a fine grid can meet where its planner's clearance
        # did not look: push those pairs apart on this grid, keeping their sides.
        repaired = separate_paths(problem, everyone, times, movable=bound.free)
        if repaired is not None:
            configurations = [repaired[index] for index in bound.free]
            everyone = merge_paths(problem, bound.free, configurations, bound.fixed, fixed_configurations)
            margins = evaluator_of(problem).margins(everyone, bound.all_barriers)
            description += ", pairs pushed apart between its knots"
    return configurations, controls, description, collides(margins)


def _warm_multipliers(
    transcription: Transcription,
    layout: StateLayout,
    problem: FormationProblem,
    states: np.ndarray,
    fixed_configurations: Sequence[np.ndarray],
    warm_start: Solution,
    times: np.ndarray,
) -> np.ndarray:
    """The constraint multipliers ``lam_g0`` from the warm start's costates and barrier
    multipliers, taken onto this grid (``states`` ``(K+1, nx)``: the starting point in ``layout``)."""
    agents = layout.agents
    intervals = len(times) - 1
    steps = np.diff(times)[:, None]  # the interval ending at each knot 1..K
    costates = [interpolate_rows(warm_start.costate_times, mu, times[1:]) for mu in warm_start.costates]
    forces = transcription.knot_forces(problem, states, fixed_configurations)
    offsets = np.cumsum([0] + [agent.group.dimension for agent in agents])
    costates = [mu - 0.5 * steps * forces[1:, offsets[i] : offsets[i + 1]] for i, mu in enumerate(costates)]
    gap_multipliers = costate_to_multipliers(layout, states[1:], costates)
    barrier_multipliers = np.zeros((intervals, transcription.nb))
    if warm_start.barrier_multipliers is not None and transcription.nb == warm_start.barrier_multipliers.shape[0]:
        # The multipliers of φ ≥ ε scale with the step ending at their knot.
        old_steps = np.diff(warm_start.times)
        old = warm_start.barrier_multipliers.T  # (M_old, n_barrier) at knots
        densities = old / np.concatenate([old_steps[:1], old_steps])[:, None]
        barrier_multipliers = interpolate_rows(warm_start.times, densities, times[1:]) * steps
    return transcription.join_multipliers(gap_multipliers, barrier_multipliers)
