"""The direct solve's settings, passed as one frozen value through its stages."""

from __future__ import annotations

from dataclasses import dataclass

from lieswarm.solvers.common import DEFAULT_SOLVER, ProgressCallback
from lieswarm.solvers.nlp.settings import DEFAULT_TOLERANCE

__all__ = ["DirectOptions"]


@dataclass(frozen=True)
class DirectOptions:
    """Settings of one direct solve (see :func:`lieswarm.solvers.direct.solve_subset`).

    Attributes
    ----------
    intervals
        ``K``.
    solver
        ``"ipopt"`` or ``"fatrop"``.
    tolerance, max_iterations, solver_options
        Passed to the NLP solver.
    callback
        Called with an :class:`~lieswarm.solvers.common.IterationInfo` at every iteration.
    throw
        Raise :class:`~lieswarm.solution.SolveError` instead of returning a failed solution.
    derivatives, pair_rows
        How the NLP's derivatives are built and which pair-knots get rows ``φ ≥ ε``.
    stage
        The solution's ``method`` label (and the callback's stage).
    between_knots
        Check the motion between the knots for collisions after convergence.
    """

    intervals: int = 200
    solver: str = DEFAULT_SOLVER
    tolerance: float = DEFAULT_TOLERANCE
    max_iterations: int = 1000
    callback: ProgressCallback | None = None
    throw: bool = False
    derivatives: str = "auto"
    pair_rows: str = "auto"
    solver_options: dict | None = None
    stage: str = "direct"
    between_knots: bool = True
