"""The direct solve's settings, passed as one frozen value through its stages."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from lieswarm.solvers.common import DEFAULT_SOLVER, ProgressCallback
from lieswarm.solvers.nlp.settings import DEFAULT_TOLERANCE

__all__ = ["SOLVE_SETTINGS", "SUBSET_SETTINGS", "DirectOptions", "options_from"]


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
    grading
        The grid's grading (:func:`~lieswarm.solvers.common.knot_fractions`; 0: uniform), set by
        :func:`lieswarm.solvers.direct.solve` from the problem
        (:func:`~lieswarm.solvers.policies.boundary_grading`).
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
    grading: float = 0.0


#: The settings :func:`lieswarm.solvers.direct.solve` takes as keywords.
SOLVE_SETTINGS = (
    "intervals",
    "solver",
    "tolerance",
    "max_iterations",
    "callback",
    "throw",
    "derivatives",
    "pair_rows",
    "solver_options",
)
#: Those :func:`lieswarm.solvers.direct.solve_subset` takes: every field.
SUBSET_SETTINGS = (*SOLVE_SETTINGS, "stage", "between_knots")


def options_from(settings: dict, names: Sequence[str], caller: str) -> DirectOptions:
    """:class:`DirectOptions` from keyword ``settings``, which may name only ``names``; another
    name raises ``TypeError`` as a function called with it would (``caller`` names the function)."""
    for name in settings:
        if name not in names:
            raise TypeError(f"{caller}() got an unexpected keyword argument {name!r}")
    return DirectOptions(**settings)
