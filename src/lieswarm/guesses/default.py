"""The direct solver's default guess: the cheapest of a fixed list of candidates, and the cost that ranks them."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lieswarm.guesses import (
    Guess,
    agent_energies,
    detour_guess,
    guess_margins,
    relaxed_guess,
    roundabout_guess,
)
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.forces import evaluator_of
from lieswarm.numerics.quadrature import trapezoid
from lieswarm.numerics.resampling import interpolate_configurations

__all__ = ["RELAXED_AGENTS", "default_guess", "guess_cost", "resample_guess"]


def guess_cost(problem: FormationProblem, configurations: Sequence[np.ndarray]) -> float:
    """The discrete objective of a guess: ``sum h C(u_k)`` with the actuated part of
    ``log(g_k^{-1} g_{k+1}) / h``, plus the trapezoid rule of the potentials (the pairs' and
    the obstacles').

    ``configurations`` holds ``(K+1, N, N)`` per agent, on ``K`` equal intervals of the horizon.
    """
    count = configurations[0].shape[0]
    h = problem.horizon / (count - 1)
    kinetic = float(agent_energies(problem, configurations, h).sum())
    return kinetic + trapezoid(evaluator_of(problem).potential(configurations), h)


#: Whole teams of more than this many agents also try the point-mass relaxation of the cheapest
#: candidate (:func:`lieswarm.guesses.relaxed_guess`), kept when cheaper. On the circle swaps
#: (K = 100) it takes a tenth of the iterations at N = 50 and a third at N = 25 to optima as
#: within 3e-4 (relative) of the roundabout's, but leads to a dearer one at N = 10, where the exploration
#: chooses the class instead.
RELAXED_AGENTS = 12


def default_guess(
    problem: FormationProblem,
    times: np.ndarray,
    free: Sequence[int] | None = None,
    fixed_configurations: Sequence[np.ndarray] = (),
) -> Guess:
    """The cheapest (by :func:`guess_cost`) of a fixed list of guesses inside the barriers' domain.

    Candidates: the detour guess planned last agent first; for a whole team also the
    roundabouts (both ways, two radii) and the detour planned first agent first. A lower start
    tends to mean fewer iterations and, for crowded swaps, a cheaper optimum (the 25-agent circle
    swap: 1277.6 from the roundabout against 1347.9 from the detour). A whole team of more than
    :data:`RELAXED_AGENTS` agents also tries the cheapest candidate's point-mass relaxation
    (:func:`lieswarm.guesses.relaxed_guess`), kept when it is cheaper still. With ``free``, only
    those agents are planned; the others follow ``fixed_configurations`` (``(M, N, N)`` each, at
    ``times`` ``(M,)``). When no candidate is inside the domain, the one that comes nearest is
    returned (and the solve reports the collision).
    """
    free = list(range(problem.size)) if free is None else list(free)
    fixed = problem.others(free)
    fixed_map = dict(zip(fixed, fixed_configurations, strict=True))
    candidates = [lambda: detour_guess(problem, times, order=free[::-1], fixed=fixed_map)]
    if not fixed and problem.barrier_interactions:
        candidates += [
            lambda: roundabout_guess(problem, times, +1, 0.7),
            lambda: roundabout_guess(problem, times, -1, 0.7),
            lambda: roundabout_guess(problem, times, +1, 0.9),
            lambda: roundabout_guess(problem, times, -1, 0.9),
            lambda: detour_guess(problem, times, order=free),
        ]
    best, best_cost = None, np.inf
    nearest, nearest_margin = None, -np.inf

    def consider(guess):
        nonlocal best, best_cost, nearest, nearest_margin
        margins = guess_margins(problem, guess.configurations)
        smallest = float(margins[:, 1:-1].min()) if margins.size and margins.shape[1] > 2 else np.inf
        if smallest > 0:
            cost = guess_cost(problem, guess.configurations)
            # Ties (mirror images) keep the earlier candidate.
            if cost < best_cost * (1 - 1e-9):
                best, best_cost = guess, cost
        elif smallest > nearest_margin:
            nearest, nearest_margin = guess, smallest

    for make in candidates:
        consider(make())
    if best is not None and not fixed and len(free) > RELAXED_AGENTS:
        relaxed = relaxed_guess(problem, times, best)
        if relaxed is not None:
            consider(relaxed)
    return best if best is not None else nearest


def resample_guess(problem: FormationProblem, guess: Guess, intervals: int) -> Guess:
    """``guess`` taken onto ``intervals`` equal intervals (interpolated on each group)."""
    times_old = np.linspace(0.0, problem.horizon, guess.configurations[0].shape[0])
    times_new = np.linspace(0.0, problem.horizon, intervals + 1)
    configurations = [
        interpolate_configurations(agent.group, times_old, path, times_new)
        for agent, path in zip(problem.agents, guess.configurations, strict=True)
    ]
    return Guess(configurations, guess.description)
