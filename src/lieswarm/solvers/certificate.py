"""The certificate of theory §6: the evidence that an indirect solution is an extremal, and its tolerances.

:func:`certify` checks one boundary-value solution against its direct Richardson pair;
:func:`combined_certificate` joins the certificates of independent parts (agents planned one
at a time, or groups that do not interact).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from lieswarm.guesses import controls_from_configurations
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.quadrature import cumulative_simpson, trapezoid_increments
from lieswarm.solution import Certificate, Solution
from lieswarm.solvers.euler_poincare import EulerPoincare

__all__ = [
    "CERTIFICATE_TOLERANCES",
    "LOWER_BOUNDS",
    "certify",
    "collocation_residuals",
    "combined_certificate",
    "refined_mesh",
    "sampled_direct_cost",
]

#: What ``certified`` requires. ``bvp_residual``: solve_bvp is run at indirect.BVP_TOLERANCE (4e-7), so its
#: largest relative residual is below 4e-7; 1e-6 leaves 2.5x room (a warm start or a custom
#: tolerance may end nearer it).
#: ``boundary_residual``: the collocation system satisfies the conditions to ~1e-12; 1e-8 is well
#: above roundoff. ``hamiltonian_drift``: H was seen constant to 4e-11 (theory §6); a drift above
#: 1e-6 means the trajectory is not an extremal to solver accuracy. ``direct_indirect_gap``:
#: Richardson extrapolation of K and 2K agreed to 1e-7 (theory §6); 1e-5 allows coarser grids. The
#: same tolerance holds for the sampled form of the gap (:func:`sampled_direct_cost`, in :func:`certify`).
#: ``min_margin``: every pair must stay outside its safety distance (φ > 0) along the continuous
#: solution; ``min_obstacle_margin``: every agent outside every obstacle (ψ > 0, theory §9).
CERTIFICATE_TOLERANCES = {
    "bvp_residual": 1e-6,
    "boundary_residual": 1e-8,
    "hamiltonian_drift": 1e-6,
    "direct_indirect_gap": 1e-5,
    "min_margin": 0.0,
    "min_obstacle_margin": 0.0,
}
#: The figures of :data:`CERTIFICATE_TOLERANCES` that must stay above their tolerance (> 0); every
#: other figure must not exceed its tolerance (≤).
LOWER_BOUNDS = ("min_margin", "min_obstacle_margin")


#: Where in each mesh interval [x, x + h] the residual is measured, as fractions of h: the
#: midpoint and the two interior Lobatto points 1/2 ± √(3/7)/2, with the weights of the
#: Lobatto rule that averages its square over the interval (the endpoints, where a collocation
#: solution meets the equations exactly, carry the rest of the rule: 1/20 each).
RESIDUAL_POINTS = (0.5, 0.5 - 0.5 * (3.0 / 7.0) ** 0.5, 0.5 + 0.5 * (3.0 / 7.0) ** 0.5)
RESIDUAL_WEIGHTS = (16.0 / 45.0, 49.0 / 180.0, 49.0 / 180.0)
#: The central difference that gives y' of a checked solution without ``derivative()``, as a
#: fraction of each interval: truncation ~(1e-4 h)² |y‴| and rounding ~1e-16 |y| / (1e-4 h), far
#: below 1e-6 unless the interval is tiny (solve_bvp's intervals in the barrier's layer of pointers
#: starting 1.02 d apart are 6.7e-7 long: rounding there reached 2.5e-6, the exact derivative's
#: residual on the same intervals is below 4e-7). Interpolants with ``derivative()`` (solve_bvp's
#: piecewise cubic) give y' exactly.
DIFFERENCE_STEP = 1e-4


def collocation_residuals(conditions: EulerPoincare, result, fixed_at: Callable) -> np.ndarray:
    """The RMS relative residual ``|y' − f(y)| / (1 + |f(y)|)`` of the solution ``result.sol`` on
    each interval of its mesh ``result.x`` ``(M,)``: ``(M − 1,)``.

    The equations are evaluated here on the very solution that is certified, with ``y'`` the
    derivative of that solution (by central differences when it has no ``derivative()``), so
    the check does not rest on the collocation solver's own report.
    """
    mesh = np.asarray(result.x, dtype=float)
    h = np.diff(mesh)
    squares = np.zeros(len(h))
    rate_of = result.sol.derivative() if hasattr(result.sol, "derivative") else None
    for fraction, weight in zip(RESIDUAL_POINTS, RESIDUAL_WEIGHTS, strict=True):
        times = mesh[:-1] + fraction * h
        if rate_of is not None:
            slope = np.asarray(rate_of(times))
        else:
            step = DIFFERENCE_STEP * h
            slope = (np.asarray(result.sol(times + step)) - np.asarray(result.sol(times - step))) / (2.0 * step)
        rates, _ = conditions.evaluate(np.asarray(result.sol(times)), fixed_at(times))
        relative = (slope - rates) / (1.0 + np.abs(rates))
        squares += weight * np.sum(relative**2, axis=0)
    return np.sqrt(squares)


def refined_mesh(mesh: np.ndarray, factor: int = 4) -> np.ndarray:
    """``mesh`` with ``factor - 1`` evenly spaced extra points in every interval."""
    mesh = np.asarray(mesh, dtype=float)
    fractions = np.linspace(0.0, 1.0, factor, endpoint=False)
    inner = (mesh[:-1, None] + np.diff(mesh)[:, None] * fractions[None, :]).ravel()
    return np.concatenate([inner, mesh[-1:]])


def sampled_direct_cost(
    conditions: EulerPoincare, result, fixed_at: Callable, intervals: int, times: np.ndarray | None = None
) -> float:
    """The direct transcription's cost (theory §8) of the continuous solution ``result.sol``
    sampled at the knots ``times`` ``(K+1,)`` of a direct stage (default: ``intervals`` uniform
    intervals).

    ``Σ_k h_k C(u_k)`` with ``u_k`` the actuated part of ``log(g_k⁻¹ g_{k+1}) / h_k`` of each free
    agent, plus the trapezoid rule on the potential at the knots: what the direct method's cost
    would be for these knots. Its difference from the continuous cost is the discretisation
    error of the direct method on this grid, measured on the solution itself.
    """
    if times is None:
        times = np.linspace(float(result.x[0]), float(result.x[-1]), int(intervals) + 1)
    steps = np.diff(times)
    y = np.asarray(result.sol(times))
    fixed = fixed_at(times)
    agents = conditions.layout.agents
    controls = controls_from_configurations(agents, conditions.configurations(y), steps[:, None])
    kinetic = sum(float((steps * agent.energies(u)).sum()) for agent, u in zip(agents, controls, strict=True))
    _, _, potential = conditions.hamiltonian(y, fixed)
    return kinetic + float(trapezoid_increments(potential, steps).sum())


def certify(
    problem: FormationProblem,
    conditions: EulerPoincare,
    result,
    indirect_solution: Solution,
    coarse: Solution,
    fine: Solution,
    fixed_at: Callable | None = None,
    fixed_rate_at: Callable | None = None,
) -> Certificate:
    """The evidence of theory §6 for an indirect solution, against :data:`CERTIFICATE_TOLERANCES`.

    With agents that follow given motions (the prioritized mode), ``H = sum C - V`` is not
    constant: ``dH/dt = -∂V/∂t``. The drift is then that of ``H(t) + ∫₀ᵗ ∂V/∂τ dτ``, the
    integral by cumulative Simpson's rule on the dense sample.

    The direct/indirect gap compares the Richardson extrapolation ``(4 J(2K) - J(K)) / 3`` of
    the direct costs with the indirect cost. Where a pair starts or ends within a few % of its
    safety distance, the barrier's steep layer at that end keeps K and 2K out of the regime
    where ``J(K) - J ≈ c h²`` (the error falls 2.5-3.5 times per doubling, not 4): the gap is
    then also taken against the same extrapolation of the continuous solution's own direct cost
    on the same grids (:func:`sampled_direct_cost`), in which that layer's discretisation error
    cancels, and the check passes when either gap is within the tolerance.
    """
    if conditions.problem is not problem:
        raise ValueError("conditions: expected the EulerPoincare conditions of this problem, got another problem's")
    fixed_at = fixed_at or (lambda t: None)
    dense = refined_mesh(result.x, 4)
    y_dense = result.sol(dense)
    fixed_dense = fixed_at(dense)
    hamiltonian, _, _ = conditions.hamiltonian(y_dense, fixed_dense)
    if conditions.n_fixed and fixed_rate_at is not None:
        rate = conditions.potential_rate(y_dense, fixed_dense, fixed_rate_at(dense))
        hamiltonian = hamiltonian + cumulative_simpson(rate, dense)
    measured = collocation_residuals(conditions, result, fixed_at)
    drift = float(np.max(np.abs(hamiltonian - hamiltonian[0])) / max(1.0, abs(hamiltonian[0])))
    _, margins = conditions.evaluate(y_dense, fixed_dense)
    min_margin, min_obstacle_margin = _smallest_margins(margins, conditions.obstacle_rows)
    separation = min((entry["distance"] for entry in indirect_solution.min_separation.values()), default=float("inf"))
    residual = conditions.boundary(result.y[:, 0], result.y[:, -1], problem)[0]
    extrapolated = (4.0 * fine.cost - coarse.cost) / 3.0
    scale = max(abs(indirect_solution.cost), 1e-300)
    gap = abs(extrapolated - indirect_solution.cost) / scale
    sampled_gap = None
    if not gap <= CERTIFICATE_TOLERANCES["direct_indirect_gap"] and coarse.converged and fine.converged:
        sampled = [
            sampled_direct_cost(conditions, result, fixed_at, stage.intervals, stage.times) for stage in (coarse, fine)
        ]
        sampled_gap = float(abs(extrapolated - (4.0 * sampled[1] - sampled[0]) / 3.0) / scale)
    figures = {
        # The larger of the solver's own figure and the residual measured here on its solution.
        "bvp_residual": float(max(np.max(result.rms_residuals, initial=0.0), np.max(measured, initial=0.0))),
        # The boundary rows (for agents that cannot reach every direction, only the reachable
        # ones: theory.md) and the whole log(g_goal⁻¹ g(T)), log(g_start⁻¹ g(0)) on the group.
        "boundary_residual": float(max(np.max(np.abs(residual)), indirect_solution.boundary_residual)),
        "hamiltonian_drift": drift,
        "direct_indirect_gap": float(gap),
    }
    failures = []
    for name, value in figures.items():
        limit = CERTIFICATE_TOLERANCES[name]
        if name == "direct_indirect_gap" and sampled_gap is not None:
            if not (sampled_gap <= limit):
                failures.append(f"{name} {value:.2e} > {limit:.0e} (against the sampled solution: {sampled_gap:.2e})")
        elif not (value <= limit):
            failures.append(f"{name} {value:.2e} > {limit:.0e}")
    margins = {"min_margin": min_margin, "min_obstacle_margin": min_obstacle_margin}
    meanings = {
        "min_margin": "a pair comes closer than its safety distance",
        "min_obstacle_margin": "an agent enters an obstacle",
    }
    for name in LOWER_BOUNDS:
        limit = CERTIFICATE_TOLERANCES[name]
        if not (margins[name] > limit):
            failures.append(f"{name} {margins[name]:.3e} <= {limit:g}: {meanings[name]}")
    # The evidence is only as good as its inputs: the Richardson stages must be converged direct
    # solves, on K and 2K, and the collocation must have met its tolerance.
    for label, stage, count in (
        ("direct stage at K", coarse, coarse.intervals),
        ("direct stage at 2K", fine, 2 * coarse.intervals),
    ):
        if not stage.converged:
            failures.append(f"{label} did not converge ({stage.status.value})")
        elif stage.intervals != count:
            failures.append(f"{label} is on {stage.intervals} intervals, not {count}")
    if int(getattr(result, "status", 0)) != 0:
        failures.append(f"the boundary-value solver did not converge (status {int(result.status)})")
    return Certificate(
        bvp_residual=figures["bvp_residual"],
        boundary_residual=figures["boundary_residual"],
        hamiltonian_drift=drift,
        direct_cost=float(coarse.cost),
        direct_cost_extrapolated=float(extrapolated),
        indirect_cost=float(indirect_solution.cost),
        direct_indirect_gap=float(gap),
        sampled_gap=sampled_gap,
        min_separation=float(separation),
        min_margin=min_margin,
        min_obstacle_margin=min_obstacle_margin,
        tolerances=dict(CERTIFICATE_TOLERANCES),
        failures=failures,
        direct_intervals=[int(coarse.intervals), int(fine.intervals)],
    )


def _smallest_margins(margins: np.ndarray, obstacle_rows) -> tuple[float, float]:
    """The smallest pair margin φ and the smallest obstacle margin ψ of ``margins`` ``(n_barrier, M)``
    (the obstacles' at ``obstacle_rows``), +inf where there is none."""
    obstacle = np.zeros(len(margins), dtype=bool)
    obstacle[list(obstacle_rows)] = True
    pairs, obstacles = margins[~obstacle], margins[obstacle]
    return (
        float(pairs.min()) if pairs.size else float("inf"),
        float(obstacles.min()) if obstacles.size else float("inf"),
    )


def combined_certificate(parts: dict[str, Solution]) -> Certificate | None:
    """One certificate for solutions of independent parts (agents planned one at a time, or
    groups that do not interact): the worst figure of each kind, the costs summed, every part's
    failures named by its key (a part without a certificate fails it). None without any."""
    certificates = [part.certificate for part in parts.values() if part.certificate is not None]
    if not certificates:
        return None
    return Certificate(
        bvp_residual=max(c.bvp_residual for c in certificates),
        boundary_residual=max(c.boundary_residual for c in certificates),
        hamiltonian_drift=max(c.hamiltonian_drift for c in certificates),
        direct_cost=float(sum(c.direct_cost for c in certificates)),
        direct_cost_extrapolated=float(sum(c.direct_cost_extrapolated for c in certificates)),
        indirect_cost=float(sum(c.indirect_cost for c in certificates)),
        direct_indirect_gap=max(c.direct_indirect_gap for c in certificates),
        sampled_gap=max((c.sampled_gap for c in certificates if c.sampled_gap is not None), default=None),
        min_separation=min(c.min_separation for c in certificates),
        min_margin=min(c.min_margin for c in certificates),
        min_obstacle_margin=min(c.min_obstacle_margin for c in certificates),
        tolerances=dict(certificates[0].tolerances),
        failures=[
            f"{name}: {failure}"
            for name, part in parts.items()
            for failure in (part.certificate.failures if part.certificate else ["no certificate"])
        ],
    )
