"""The point-mass relaxation: a guess's positions moved to a minimum of a kinematics-free surrogate."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.optimize
import scipy.sparse

from lieswarm import runtime
from lieswarm.groups import SE2, SE3
from lieswarm.guesses.guess import Guess, agent_energies, guess_margins, positions_of
from lieswarm.guesses.paths import lift_positions
from lieswarm.model.potentials import CollisionBarrier, barrier_slopes, is_collision_barrier, is_obstacle_barrier
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.blas import one_blas_thread

__all__ = [
    "EVALUATION_WORK",
    "RELAXATION_FLOOR",
    "RELAXATION_ITERATIONS",
    "RELAXATION_MEMORY",
    "RELAXATION_STILL",
    "RELAXATION_TOLERANCE",
    "PointMassRelaxation",
    "relaxed_guess",
]


#: The relaxation stops when L-BFGS's relative decrease of the surrogate falls below this
#: (scipy's default). The looser the guess, the more IPOPT iterations: from the 50-agent circle
#: swap's guess at this tolerance IPOPT takes 9 iterations, 18 at 1e-7, 29 at 1e-6.
RELAXATION_TOLERANCE = 2.2e-9
#: Below this fraction of d² the barrier is continued by its second-order Taylor polynomial in φ:
#: finite everywhere, so that L-BFGS's line search may try any step. The relaxed circle swaps of
#: 10-50 agents keep φ >= 0.36 d²; with weak barriers (σ/d² small against the kinetic scale, e.g.
#: σ = 1e-2) the minimum can lie in the continued region or outside the domain, and then the
#: domain check and the cost check of :func:`~lieswarm.solvers.direct.default_guess` decide.
RELAXATION_FLOOR = 0.05
#: The work one evaluation of the surrogate charges to :func:`lieswarm.runtime.work` (modelled
#: seconds): the median of 100674 evaluations in the optima benchmark's crossings and circle
#: swaps (2 cores, 2026-12-20), whose time hardly depends on their size.
EVALUATION_WORK = 4e-4
#: Agents whose path in the base guess is shorter than this fraction of the smallest safety
#: distance stay where they are.
RELAXATION_STILL = 0.1
#: L-BFGS's iteration cap and memory (pairs of correction vectors). The 50-agent swap stops by
#: the tolerance after 500-800 evaluations; memories of 10, 20 and 40 reach minima within
#: 0.01 % of each other in comparable evaluations, with no consistent winner.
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

    Applies when every agent is on SE(2), or every agent on SE(3), every interaction is
    lieswarm's collision barrier and every obstacle lieswarm's obstacle barrier (then the
    relaxation's barriers are the problem's own: the obstacles' ``σ/(2ψ)`` of the moving agents
    join the trapezoid rule). Agents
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
    #: The obstacle terms of moving agents: each one's row among the moving agents ``(T,)``, the
    #: centres ``(T, dim)``, radii ``(T,)`` and σ ``(T,)``.
    balls: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] = (
        np.zeros(0, dtype=int),
        np.zeros((0, 0)),
        np.zeros(0),
        np.zeros(0),
    )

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
        if not all(is_obstacle_barrier(obstacle.potential) for obstacle in problem.obstacles):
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
        rows = np.cumsum(moving) - 1
        terms = [term for term in problem.obstacle_terms if moving[term.agent]]
        balls = (
            np.array([rows[term.agent] for term in terms], dtype=int),
            np.array([term.potential.center for term in terms], dtype=float).reshape(len(terms), positions.shape[2]),
            np.array([float(term.potential.radius) for term in terms]),
            np.array([float(term.potential.sigma) for term in terms]),
        )
        return cls(np.ascontiguousarray(np.moveaxis(positions, 2, 0)), moving, masses, h, incidence, barrier, balls)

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
        runtime.charge(EVALUATION_WORK)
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
        rows, centers, radii, sigmas = self.balls
        if rows.size:
            # The obstacles' barriers σ/(2ψ), ψ = |p − c|² − r², continued below the floor alike.
            offset = current[:, self.moving][:, rows] - centers.T[:, :, None]  # (dim, T, M)
            margin = np.einsum("dtk,dtk->tk", offset, offset) - (radii**2)[:, None]
            clipped = np.maximum(margin, RELAXATION_FLOOR * (radii**2)[:, None])
            below = margin - clipped
            values, slopes, curvatures = barrier_slopes(sigmas[:, None], clipped)
            total += float((weights * (values + below * (slopes + 0.5 * curvatures * below))).sum())
            coefficient = 2 * weights * (slopes + curvatures * below)  # (T, M)
            np.add.at(gradient, (slice(None), rows), coefficient[None] * offset)
        return total, gradient[:, :, 1:-1].ravel()
