"""The NLP solvers' options and how their return codes map onto :class:`~lieswarm.solution.Status`."""

from __future__ import annotations

from dataclasses import dataclass

import casadi

from lieswarm.solution import Status
from lieswarm.solvers.common import NLP_SOLVERS

__all__ = [
    "DEFAULT_TOLERANCE",
    "FATROP",
    "FATROP_STALLED",
    "IPOPT",
    "IPOPT_STATUS",
    "NlpSettings",
    "build_nlp",
    "fatrop_options",
    "ipopt_options",
    "status_of",
]

#: The two NLP solvers (:data:`lieswarm.solvers.common.NLP_SOLVERS`, CasADi plugin names) by name.
IPOPT, FATROP = NLP_SOLVERS

# IPOPT's KKT tolerance. The cost is then accurate to well below 1e-10 relative, which the
# Richardson extrapolation of two grids (theory §6) needs to reach 1e-6 agreement.
DEFAULT_TOLERANCE = 1e-10

IPOPT_STATUS = {
    "Solve_Succeeded": Status.CONVERGED,
    "Solved_To_Acceptable_Level": Status.ACCEPTABLE,
    "Maximum_Iterations_Exceeded": Status.ITERATION_LIMIT,
    "Maximum_CpuTime_Exceeded": Status.ITERATION_LIMIT,
    "Maximum_WallTime_Exceeded": Status.ITERATION_LIMIT,
    "Infeasible_Problem_Detected": Status.INFEASIBLE,
    "Restoration_Failed": Status.RESTORATION_FAILED,
    "User_Requested_Stop": Status.INTERRUPTED,
}


def ipopt_options(tolerance: float, max_iterations: int, warm: bool, extra: dict | None) -> dict:
    """IPOPT's options: cold or warm start, and the caller's overrides."""
    options = {
        "print_level": 0,
        "sb": "yes",
        "tol": tolerance,
        "acceptable_tol": max(1e3 * tolerance, 1e-7),
        "acceptable_iter": 15,
        "max_iter": max_iterations,
        "mu_strategy": "adaptive",
        "linear_solver": "mumps",
    }
    if warm:
        # Start from the given primal-dual point: tiny pushes off the bounds, small barrier.
        options.update(
            {
                "warm_start_init_point": "yes",
                "warm_start_bound_push": 1e-9,
                "warm_start_bound_frac": 1e-9,
                "warm_start_slack_bound_push": 1e-9,
                "warm_start_slack_bound_frac": 1e-9,
                "warm_start_mult_bound_push": 1e-9,
                "mu_init": 1e-9,
                "mu_strategy": "monotone",
            }
        )
    options.update(extra or {})
    return options


def fatrop_options(tolerance: float, max_iterations: int, extra: dict | None) -> dict:
    """FATROP's options, and the caller's overrides."""
    options = {"print_level": 0, "tol": tolerance, "max_iter": max_iterations}
    options.update(extra or {})
    return options


@dataclass(frozen=True)
class NlpSettings:
    """The NLP solver's settings that a built transcription holds.

    Attributes
    ----------
    tolerance, max_iterations
        The stopping tolerance and iteration limit.
    warm
        Start IPOPT from the given primal-dual point (:func:`ipopt_options`).
    solver_options
        The caller's extra options for IPOPT or FATROP (they win).
    """

    tolerance: float = DEFAULT_TOLERANCE
    max_iterations: int = 1000
    warm: bool = False
    solver_options: dict | None = None

    def options_for(self, solver: str) -> dict:
        """The options of ``solver`` (:func:`ipopt_options` or :func:`fatrop_options`)."""
        if solver == IPOPT:
            return ipopt_options(self.tolerance, self.max_iterations, self.warm, self.solver_options)
        return fatrop_options(self.tolerance, self.max_iterations, self.solver_options)

    def key(self) -> tuple:
        """The settings as a hashable tuple (a cache key)."""
        return (self.tolerance, self.max_iterations, self.warm, tuple(sorted((self.solver_options or {}).items())))


def build_nlp(name: str, solver: str, nlp: dict, options: dict, solver_options: dict | None) -> casadi.Function:
    """``casadi.nlpsol(name, solver, nlp, options)``; a rejected ``solver_options`` raises ``ValueError``.

    IPOPT and FATROP check their options when the solver is created: the error names the argument.
    """
    try:
        return casadi.nlpsol(name, solver, nlp, options)
    except RuntimeError as error:
        if not solver_options:
            raise
        reason = next(
            (line.strip() for line in str(error).splitlines() if "option" in line.lower()),
            str(error).splitlines()[0],
        )
        raise ValueError(f"solver_options: {solver} rejected {solver_options!r}: {reason}") from None


def status_of(stats: dict, solver: str, max_iterations: int, solver_options: dict | None) -> tuple[Status, bool]:
    """The :class:`Status` of a finished NLP solve from ``nlp.stats()``, and whether FATROP stalled.

    FATROP reports 0 (converged) or 1 for both its iteration limit and a line search that
    found no acceptable step (it has no restoration phase): the iteration count tells them apart.
    """
    status = IPOPT_STATUS.get(stats.get("return_status", "unknown"), Status.NUMERICAL_ERROR)
    if solver != FATROP:
        return status, False
    limit = int((solver_options or {}).get("max_iter", max_iterations))
    if stats.get("success", False):
        return Status.CONVERGED, False
    if int(stats.get("iter_count", 0)) >= limit:
        return Status.ITERATION_LIMIT, False
    return Status.NUMERICAL_ERROR, True


#: The message of a FATROP solve whose line search stalled (:func:`status_of`).
FATROP_STALLED = (
    "FATROP's line search found no acceptable step after {iterations} iterations, and FATROP "
    "has no restoration phase; near an optimum this is usually its stopping tolerance: try "
    "tolerance=1e-8 (--tolerance 1e-8), or solver='ipopt'"
)
