"""The indirect method: the Euler–Poincaré boundary-value problem, solved with ``solve_bvp``.

The default pipeline for ``method = "indirect"`` is:

1. the direct method at ``K`` intervals, then at ``2K`` warm-started from it (the pair gives
   the Richardson extrapolation ``(4 J(2K) - J(K)) / 3`` of the cost, theory §6);
2. ``scipy.integrate.solve_bvp`` on the conditions of :mod:`lieswarm.solvers.euler_poincare`, with the exact
   Jacobians of the right-hand side and of the boundary conditions, warm-started from the
   ``2K`` solution: configurations from its knots, costates from its NLP multipliers (theory §8);
3. the certificate: collocation residual, boundary residual on the group, Hamiltonian drift,
   direct/indirect agreement and the continuous minimum separation, each against the
   tolerance in :data:`~lieswarm.solvers.certificate.CERTIFICATE_TOLERANCES`.

A failure of step 2 or 3 keeps the direct solution, says what failed and never reports the
direct answer as certified.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np
import scipy.integrate

# solve_bvp imports scipy.interpolate on its first call (about 0.07 s): import it with this
# module, before any solve's timer starts (solve_time_s excludes imports).
import scipy.interpolate

from lieswarm import runtime
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.forces import evaluator_of
from lieswarm.numerics.quadrature import energies_by_simpson, trapezoid_increments
from lieswarm.solution import Solution, Status
from lieswarm.solvers import direct
from lieswarm.solvers.certificate import certify, refined_mesh
from lieswarm.solvers.common import (
    boundary_residual_of,
    finish,
    obstacle_clearance_report,
    poses_of,
    safety_stats,
    separation_report,
)
from lieswarm.solvers.euler_poincare import EulerPoincare
from lieswarm.solvers.options import options_from

__all__ = [
    "RICHARDSON_ESCALATIONS",
    "SETTINGS",
    "CollocationOptions",
    "GivenMotions",
    "refine",
    "refine_and_certify",
    "solve",
]

# solve_bvp's relative residual tolerance and the boundary-condition tolerance. At 4e-7 the cost
# is within 1.1e-10 (relative) of a solve at 1e-8 and H drifts by less than 5e-9 (three-unicycle
# example, prioritized mode, N = 10 circle swap), on about 35 % fewer nodes than at 1e-7.
BVP_TOLERANCE = 4e-7
BC_TOLERANCE = 1e-11


# Mesh prediction. The first collocation round runs on about FIRST_ROUND_NODES of the direct
# grid's knots; its residuals then give the mesh for the tolerance. solve_bvp's residual is the
# defect of a C¹ cubic, O(h³) in the interval length h, so an interval with relative residual r
# wants (r / (MESH_SAFETY tol))^(1/3) intervals in its place (fewer than one where r is far
# below the tolerance: the mesh is coarsened there). The nodes equidistribute that density. The
# safety factor 0.2 keeps the cost within 1e-10 (relative) of a 1e-9 solve and the Hamiltonian
# drift below 1e-9 (the example, N = 10). First rounds on 50 knots converge and predict the same
# meshes (within 2 %) as rounds on 100 on every example and 32 crossings and swaps.
FIRST_ROUND_NODES = 50
MESH_ORDER = 3
MESH_SAFETY = 0.2


@dataclass(frozen=True)
class CollocationOptions:
    """How solve_bvp runs: its relative residual tolerance, its node limit, and whether it gets
    the exact CasADi Jacobians (False leaves it its own finite differences)."""

    tolerance: float = BVP_TOLERANCE
    max_nodes: int = 200000
    exact_jacobians: bool = True


@dataclass(frozen=True)
class GivenMotions:
    """The agents ``free`` solved while the others follow given motions (the prioritized mode).

    ``at(t)`` maps times ``(m,)`` to the others' coordinates ``(n_fixed, m)`` and ``rate(t)`` to
    their time derivatives; both are None when ``free`` holds every agent of the problem.
    """

    free: Sequence[int]
    at: Callable[[np.ndarray], np.ndarray] | None = None
    rate: Callable[[np.ndarray], np.ndarray] | None = None


def _sampler(motion, count: int):
    """``t -> (count, m)`` from a given motion ``t (m,) -> (count, m)``, None without one."""

    def sample(t):
        if motion is None:
            return None
        return np.asarray(motion(np.atleast_1d(t)), dtype=float).reshape(count, -1)

    return sample


def predicted_mesh(mesh: np.ndarray, residuals: np.ndarray, tolerance: float) -> np.ndarray:
    """Nodes ``(m',)`` that should bring every interval under ``tolerance``, equidistributed.

    ``mesh`` ``(m,)`` and ``residuals`` ``(m - 1,)``, solve_bvp's relative rms residual per
    interval. Interval ``i`` gets the density ``(r_i / (MESH_SAFETY tolerance))^(1/3)`` (new
    intervals per old one); the new nodes sit at equal steps of its integral, so that each new
    interval is predicted at ``MESH_SAFETY tolerance``. Never fewer than 10 intervals.
    """
    residuals = np.asarray(residuals, dtype=float)
    density = (np.maximum(residuals, 0.0) / (MESH_SAFETY * tolerance)) ** (1.0 / MESH_ORDER)
    cumulative = np.concatenate([[0.0], np.cumsum(density)])
    count = max(int(np.ceil(cumulative[-1])), 10)
    nodes = np.interp(np.linspace(0.0, cumulative[-1], count + 1), cumulative, mesh)
    nodes[0], nodes[-1] = mesh[0], mesh[-1]
    return nodes


class _LeftDomain(RuntimeError):
    """An iterate of the collocation left the barriers' domain (φ ≤ 0 somewhere)."""


class _TimeUp(RuntimeError):
    """The run's deadline (:func:`lieswarm.runtime.limit`) passed during the collocation."""


def initial_costates(solution: Solution) -> list[np.ndarray]:
    """Costates at every knot: the direct costate sits at knots 1..K (theory §8); knot 0 is
    extrapolated linearly."""
    result = []
    for mu in solution.costates:
        first = 2 * mu[0] - mu[1] if mu.shape[0] >= 2 else mu[0]
        result.append(np.vstack([first, mu]))
    return result


def running_cost(
    problem: FormationProblem, conditions: EulerPoincare, solution: Solution, fixed: np.ndarray | None
) -> np.ndarray:
    """``c(t_k)`` along a direct solution: cumulative energy plus trapezoid potential."""
    times = solution.times
    h = np.diff(times)
    agents = conditions.layout.agents
    kinetic = sum(agent.energies(control) for agent, control in zip(agents, solution.controls, strict=True))
    y_probe = conditions.stack(solution.configurations, initial_costates(solution), np.zeros(len(times)))
    _, _, potential = conditions.hamiltonian(y_probe, fixed)
    increments = h * kinetic + trapezoid_increments(potential, h)
    return np.concatenate([[0.0], np.cumsum(increments)])


def refine(
    problem: FormationProblem,
    warm: Solution,
    *,
    free: Sequence[int] | None = None,
    fixed: Callable[[np.ndarray], np.ndarray] | None = None,
    tolerance: float = BVP_TOLERANCE,
    max_nodes: int = 200000,
    conditions: EulerPoincare | None = None,
    exact_jacobians: bool = True,
) -> tuple[Solution, object]:
    """Solve the boundary-value problem from the direct solution ``warm``.

    Parameters
    ----------
    free
        Agents solved (default: all); with ``fixed``, a function ``t (m,) -> (n_fixed, m)``
        giving the other agents' coordinates, for the prioritized mode.
    conditions
        The :class:`EulerPoincare` conditions of ``problem`` and ``free``, when the caller has
        built them already (they are built otherwise).
    exact_jacobians
        Give solve_bvp the exact CasADi Jacobians (default); False leaves it its own finite
        differences, for comparison.

    Returns
    -------
    (Solution, scipy result)
        The solution on the BVP's final mesh; its status says whether the BVP converged.
    """
    started = time.perf_counter()
    conditions = conditions or EulerPoincare(problem, free)
    if conditions.n_fixed and fixed is None:
        raise ValueError("fixed: expected the trajectories of the agents that are not free")

    fixed_at = _sampler(fixed, conditions.n_fixed)
    options = CollocationOptions(tolerance, max_nodes, exact_jacobians)
    fixed_warm = fixed_at(warm.times)
    y0 = conditions.stack(
        warm.configurations, initial_costates(warm), running_cost(problem, conditions, warm, fixed_warm)
    )

    fixed_matrices = conditions.fixed_layout_matrices(fixed_warm) if conditions.fixed else []
    resting = _resting_positions(problem, conditions, warm, fixed_matrices)
    if resting:
        result, status, predicted_nodes = _collocate_around_resting(
            problem, conditions, resting, y0, warm.times, fixed_at, options
        )
    else:
        result, status, predicted_nodes = _collocate(problem, conditions, y0, warm.times, fixed_at, options)
    elapsed = time.perf_counter() - started
    if result is None or status in (Status.LEFT_BARRIER_DOMAIN, Status.BVP_OUT_OF_MEMORY):
        failed = _copy_with_status(warm, status)
        failed.timings = dict(warm.timings, bvp_s=elapsed)
        return failed, result
    solution = _solution_from_bvp(problem, conditions, result, fixed_at, status, elapsed)
    solution.stats["predicted_mesh_nodes"] = predicted_nodes
    solution.stats["resting_agents"] = [problem.agents[conditions.free[position]].name for position in resting]
    solution.interpolant = result.sol
    return solution, result


def _collocate(problem, conditions, y0, mesh, fixed_at, options: CollocationOptions):
    """solve_bvp on ``conditions`` from ``y0`` on ``mesh``: ``(result or None, status, predicted nodes)``."""

    def fun(t, y):
        if runtime.expired():
            raise _TimeUp
        derivative, margins = conditions.evaluate(y, fixed_at(t))
        if margins.size and (not np.all(np.isfinite(margins)) or margins.min() <= 0):
            raise _LeftDomain
        return derivative

    def fun_jac(t, y):
        return conditions.jacobian(y, fixed_at(t))

    def bc(ya, yb):
        return conditions.boundary(ya, yb, problem)[0]

    def bc_jac(ya, yb):
        _, d_ya, d_yb = conditions.boundary(ya, yb, problem)
        return d_ya, d_yb

    tolerance, max_nodes = options.tolerance, options.max_nodes
    jacobians = {"fun_jac": fun_jac, "bc_jac": bc_jac} if options.exact_jacobians else {}

    def collocate(nodes, guess, node_limit):
        return scipy.integrate.solve_bvp(
            fun, bc, nodes, guess, tol=tolerance, max_nodes=node_limit, bc_tol=BC_TOLERANCE, **jacobians
        )

    status = Status.CONVERGED
    result = None
    predicted_nodes = 0
    try:
        # One collocation round on a subset of the direct grid; then, rather than letting
        # solve_bvp add at most two nodes per interval and round (and never remove one), a mesh
        # predicted from its residuals. Should the subset be too coarse for the collocation to
        # converge (or an iterate leaves the barriers' domain there), the round is run again on
        # the whole direct grid.
        stride = max(1, (len(mesh) - 1) // FIRST_ROUND_NODES)
        if stride > 1:
            subset = np.unique(np.concatenate([np.arange(0, len(mesh), stride), [len(mesh) - 1]]))
            try:
                result = collocate(mesh[subset], y0[:, subset], min(len(subset), max_nodes))
            except _LeftDomain:
                result = None
            if result is not None and result.status not in (0, 1):
                result = None
        if result is None:
            result = collocate(mesh, y0, min(len(mesh), max_nodes))
        first_rounds = int(result.niter)
        if result.status == 1:
            predicted = predicted_mesh(result.x, result.rms_residuals, tolerance)
            if len(predicted) <= max_nodes:
                predicted_nodes = len(predicted)
                try:
                    result = collocate(predicted, result.sol(predicted), max_nodes)
                except _LeftDomain:
                    if stride == 1:
                        raise
                    # A subset's solution can misplace a barrier layer thinner than its
                    # intervals (SO(3) pointers 1.02 d apart on a uniform grid): the mesh it
                    # predicts then starts outside the domain. The whole direct grid, with
                    # solve_bvp's own refinement, starts again.
                    predicted_nodes = 0
                    result = collocate(mesh, y0, max_nodes)
            else:
                result = collocate(result.x, result.y, max_nodes)
            result.niter = int(result.niter) + first_rounds
        if result.status == 1:
            status = Status.BVP_MESH_LIMIT
        elif result.status == 2:
            status = Status.BVP_SINGULAR
        elif result.status != 0:
            status = Status.NUMERICAL_ERROR
    except _LeftDomain:
        status = Status.LEFT_BARRIER_DOMAIN
    except _TimeUp:
        result, status = None, Status.TIME_LIMIT
        runtime.record_cut("the boundary-value solve (the indirect stage)")
    except MemoryError:
        # scipy's sparse LU of the global collocation Jacobian grows with nodes x states².
        status = Status.BVP_OUT_OF_MEMORY
    return result, status, predicted_nodes


def _resting_positions(
    problem: FormationProblem, conditions: EulerPoincare, warm: Solution, fixed_matrices
) -> list[int]:
    """Positions (in ``conditions.free``) of the idle agents along ``warm``: at rest (start =
    goal), with forces too weak to follow (:func:`lieswarm.solvers.direct.idle_agents`; no
    interaction at all is the exact case).

    Their extremal is g ≡ g(0), μ ≡ 0 with zero energy (exactly without forces; within
    ``IDLE_GAIN`` of the cost otherwise). The collocation Jacobian is singular there for an
    underactuated agent (the linearisation of a unicycle at rest is not controllable: no
    first-order motion reaches a sideways offset), so they are kept out of the boundary-value
    problem, held at rest as given motions of the others, and put back.
    """
    free = list(conditions.free)
    if len(warm.configurations) != len(free):
        return []
    idle = direct.idle_agents(problem, free, warm.configurations, fixed_matrices, warm.times)
    return [free.index(index) for index in idle]


class _Embedded:
    """A continuous solution of the moving agents with the resting agents' constant rows put back
    (callable like solve_bvp's ``sol``, with its ``derivative()``)."""

    def __init__(self, inner, rows: np.ndarray, constant: np.ndarray, extra_cost=None, cost_index: int = -1):
        self.inner, self.rows, self.constant = inner, rows, constant
        # The cost of the interactions that no moving agent takes part in (``t -> ∫₀ᵗ V``,
        # or its rate for the derivative), added to the cost row.
        self.extra_cost, self.cost_index = extra_cost, cost_index

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        times = np.atleast_1d(t)
        y = np.repeat(self.constant[:, None], times.size, axis=1)
        if self.inner is not None:
            y[self.rows] = np.asarray(self.inner(times)).reshape(len(self.rows), times.size)
        if self.extra_cost is not None:
            y[self.cost_index] += self.extra_cost(times)
        return y if t.ndim else y[:, 0]

    def derivative(self):
        inner = self.inner.derivative() if self.inner is not None else None
        rate = None if self.extra_cost is None else self.extra_cost.derivative()
        return _Embedded(inner, self.rows, np.zeros_like(self.constant), rate, self.cost_index)


class _WithResting:
    """A solve_bvp result of the moving agents (or none), with the resting agents put back."""

    def __init__(
        self, inner, rows: np.ndarray, constant: np.ndarray, mesh: np.ndarray, extra_cost=None, cost_index: int = -1
    ):
        self.x = np.asarray(mesh, dtype=float)
        self.sol = _Embedded(inner.sol if inner is not None else None, rows, constant, extra_cost, cost_index)
        self.y = self.sol(self.x)
        if inner is not None:
            self.y[rows] = inner.y
            if extra_cost is not None:
                self.y[cost_index] += extra_cost(self.x)
        self.status = inner.status if inner is not None else 0
        self.message = inner.message if inner is not None else "every agent rests: the exact extremal"
        self.niter = int(inner.niter) if inner is not None else 0
        self.rms_residuals = inner.rms_residuals if inner is not None else np.zeros(len(self.x) - 1)


def _collocate_around_resting(problem, conditions, resting, y0, mesh, fixed_at, options: CollocationOptions):
    """:func:`_collocate` on the agents that move, the resting ones held at their exact solution."""
    starts = conditions.layout.stack_states([problem.agents[index].start for index in conditions.free])
    constant = np.zeros(conditions.size)
    coordinates = {}
    for position in resting:
        coordinates[conditions.free[position]] = starts[conditions.layout.state_slices[position]]
        constant[conditions.state_slices[position]] = coordinates[conditions.free[position]]
    moving = [position for position in range(len(conditions.free)) if position not in resting]
    extra_cost = _uncovered_cost(problem, conditions, moving, mesh, fixed_at)
    if not moving:
        return (
            _WithResting(
                None, np.zeros(0, dtype=int), constant, np.asarray(mesh, dtype=float), extra_cost, conditions.cost_index
            ),
            Status.CONVERGED,
            0,
        )
    inner = EulerPoincare(problem, [conditions.free[position] for position in moving])
    rows = np.zeros(inner.size, dtype=int)
    for inner_position, position in enumerate(moving):
        rows[inner.state_slices[inner_position]] = np.arange(conditions.size)[conditions.state_slices[position]]
        rows[inner.costate_slices[inner_position]] = np.arange(conditions.size)[conditions.costate_slices[position]]
    rows[inner.cost_index] = conditions.cost_index

    def inner_fixed_at(t):
        count = np.atleast_1d(t).size
        outer = fixed_at(t)
        pieces = []
        for index in inner.fixed:
            if index in coordinates:
                pieces.append(np.repeat(coordinates[index][:, None], count, axis=1))
            else:
                position = conditions.fixed.index(index)
                pieces.append(outer[conditions.fixed_layout.state_slices[position]])
        return np.vstack(pieces)

    result, status, predicted_nodes = _collocate(problem, inner, y0[rows], mesh, inner_fixed_at, options)
    if result is None:
        return None, status, predicted_nodes
    return _WithResting(result, rows, constant, result.x, extra_cost, conditions.cost_index), status, predicted_nodes


#: Samples of the potential of interactions among held agents for its running integral.
UNCOVERED_SAMPLES = 2001


def _uncovered_cost(problem, conditions, moving, mesh, fixed_at):
    """``t -> ∫₀ᵗ V`` of the potential terms of ``conditions`` that no moving agent takes part in
    (between held idle agents, or with the given agents, and the obstacles on held idle agents), as
    a piecewise-cubic integral of a dense sample; None when there are none. Such terms are weak
    by construction (or constant: a resting agent's obstacle potential)."""
    moving_indices = {conditions.free[position] for position in moving}
    own = {id(item) for item in conditions.terms}
    rows = [
        row
        for row, item in enumerate(evaluator_of(problem).terms)
        if id(item) in own and not (set(item.members) & moving_indices)
    ]
    if not rows:
        return None
    times = np.linspace(float(mesh[0]), float(mesh[-1]), UNCOVERED_SAMPLES)
    everyone: list = [None] * problem.size
    if conditions.fixed:
        for position, matrices in enumerate(conditions.fixed_layout_matrices(fixed_at(times))):
            everyone[conditions.fixed[position]] = matrices
    for index in range(problem.size):
        if everyone[index] is None:
            # Held idle agents rest at their start (the moving ones take no part in these rows).
            everyone[index] = np.repeat(problem.agents[index].start[None], len(times), axis=0)
    values = evaluator_of(problem)(everyone)[0][rows].sum(axis=0)
    return scipy.interpolate.CubicSpline(times, values).antiderivative()


def _copy_with_status(solution: Solution, status: Status) -> Solution:
    return replace(solution, status=status, message=status.message, certificate=None)


def _solution_from_bvp(problem, conditions, result, fixed_at, status, elapsed) -> Solution:
    mesh = result.x
    y = result.y
    agents = conditions.layout.agents
    configurations = conditions.configurations(y)
    controls = conditions.controls(y)
    # Energies by Simpson's rule on a dense sample of the interpolant (error O(h⁴) ≪ 1e-10).
    dense = refined_mesh(result.x)
    y_dense = result.sol(dense)
    dense_controls = conditions.controls(y_dense)
    energies = energies_by_simpson(agents, dense_controls, dense)
    cost = float(y[conditions.cost_index, -1])
    potential = cost - float(sum(energies.values()))
    dense_configurations = conditions.configurations(y_dense)
    everyone: list = [None] * problem.size
    for position, index in enumerate(conditions.free):
        everyone[index] = dense_configurations[position]
    fixed_dense = fixed_at(dense)
    if conditions.fixed:
        for position, matrices in enumerate(conditions.fixed_layout_matrices(fixed_dense)):
            everyone[conditions.fixed[position]] = matrices
    pairs = sorted({(item.first, item.second) for item in conditions.interactions})
    # About 400 samples of H for the diagnostics, the last instant included (the certificate
    # evaluates its drift on the whole dense sample itself).
    samples = np.unique(np.concatenate([np.arange(0, len(dense), max(len(dense) // 400, 1)), [len(dense) - 1]]))
    hamiltonian, _, _ = conditions.hamiltonian(
        y_dense[:, samples], None if fixed_dense is None else fixed_dense[:, samples]
    )
    return Solution(
        method="indirect",
        agent_names=[agent.name for agent in agents],
        group_names=[agent.group.name for agent in agents],
        times=mesh,
        configurations=configurations,
        poses=poses_of(agents, configurations),
        control_times=mesh,
        controls=controls,
        costate_times=mesh,
        costates=conditions.costates(y),
        cost=cost,
        energies=energies,
        potential=potential,
        min_separation=separation_report(problem, dense, everyone, pairs),
        status=status,
        message=status.message,
        iterations=int(getattr(result, "niter", 0)),
        timings={"bvp_s": elapsed},
        intervals=len(mesh) - 1,
        boundary_residual=boundary_residual_of(agents, configurations),
        stats={
            "bvp_status": int(result.status),
            "bvp_message": str(result.message),
            "mesh_nodes": len(mesh),
            "bvp_max_rms_residual": float(np.max(result.rms_residuals)) if len(result.rms_residuals) else 0.0,
            # solve_bvp's RMS residual on each interval of the mesh (the certificate figure draws it).
            "bvp_rms_residuals": np.asarray(result.rms_residuals, dtype=float).tolist(),
            "hamiltonian": hamiltonian.tolist(),
            "hamiltonian_times": dense[samples].tolist(),
            **safety_stats(problem, conditions.barriers),
            "obstacle_min_clearance": obstacle_clearance_report(
                problem, dense, everyone, [item for item in conditions.terms if len(item.members) == 1]
            ),
        },
    )


#: The settings :func:`solve` takes as keywords: the fields of
#: :class:`~lieswarm.solvers.options.DirectOptions` its direct solves use.
SETTINGS = ("intervals", "solver", "tolerance", "callback", "throw", "max_iterations")


def solve(
    problem: FormationProblem,
    *,
    warm_start: Solution | None = None,
    guess=None,
    max_nodes: int = 200000,
    direct_stage: Solution | None = None,
    **settings,
) -> Solution:
    """Direct solve, indirect refinement and certificate (the module docstring's pipeline).

    The settings are the keywords of :data:`SETTINGS`, with the defaults of
    :class:`~lieswarm.solvers.options.DirectOptions`: ``intervals`` ``K`` (200), ``solver``
    (``"ipopt"``), ``tolerance`` and ``max_iterations`` of each direct solve's NLP (at ``K``,
    ``2K`` and finer), ``callback`` and ``throw``. ``warm_start`` (any solution, any grid)
    starts the direct solve at ``K``. ``direct_stage`` *is* that solve: a converged direct
    solution of this very problem on ``K`` intervals (as an exploration returns), used as it
    is. ``max_nodes`` bounds the collocation mesh.

    Returns the certified indirect solution (``method="indirect"``), or, when the indirect
    stage fails, the direct solution at ``2K`` with ``certificate=None`` (or a failing one), a
    status that says what failed and a message that suggests a fix. ``solution.stages`` holds
    the ``direct`` solutions at ``K`` and ``2K``.
    """
    options = options_from(settings, SETTINGS, "solve")
    intervals, solver, tolerance = options.intervals, options.solver, options.tolerance
    callback, throw, max_iterations = options.callback, options.throw, options.max_iterations
    problem.check()
    started = time.perf_counter()
    if direct_stage is not None:
        if not (
            direct_stage.method == "direct"
            and direct_stage.intervals == intervals
            and direct_stage.converged
            and direct_stage.agent_names == problem.names
        ):
            raise ValueError(
                f"direct_stage: expected a converged direct solution for agents {problem.names} on "
                f"{intervals} intervals, got {direct_stage.method} ({direct_stage.status.value}) on "
                f"{direct_stage.intervals} for {direct_stage.agent_names}; pass it as warm_start instead"
            )
        coarse = direct_stage
    else:
        coarse = direct.solve(
            problem,
            intervals=intervals,
            solver=solver,
            tolerance=tolerance,
            callback=callback,
            warm_start=warm_start,
            guess=guess,
            max_iterations=max_iterations,
        )
    if not coarse.converged:
        coarse.message = f"the direct stage failed, so the indirect stage was not attempted: {coarse.message}"
        return finish(coarse, throw)

    def finer(previous):
        return direct.solve(
            problem,
            intervals=2 * previous.intervals,
            solver=solver,
            tolerance=tolerance,
            warm_start=previous,
            callback=callback,
            max_iterations=max_iterations,
        )

    fine = finer(coarse)
    if fine.status is Status.TIME_LIMIT:
        # The best found so far is the converged solution at K.
        message = (
            f"the direct solve at 2K = {2 * intervals} was cut short: the converged direct solution at "
            f"K = {intervals} is returned, not certified"
        )
        return finish(replace(coarse, status=Status.TIME_LIMIT, message=message), throw)
    if not fine.converged:
        fine.message = f"the direct solve at 2K = {2 * intervals} failed: {fine.message}"
        fine.stages = {"direct": coarse}
        return finish(fine, throw)
    return finish(refine_and_certify(problem, coarse, fine, started, max_nodes=max_nodes, finer=finer), throw)


#: When the only failing check is the Richardson gap, the direct pair (K, 2K) is replaced by
#: (2K, 4K), then (4K, 8K), warm-started: stiff barriers (agents that start or pass just outside
#: their safety distance) keep K = 200 and 400 out of the asymptotic regime while the continuous
#: solution is already right (a crossing through parked agents fails the gap at K = 200 and
#: certifies at K = 800 with the same J).
RICHARDSON_ESCALATIONS = 2


def refine_and_certify(
    problem: FormationProblem,
    coarse: Solution,
    fine: Solution,
    started: float,
    given: GivenMotions | None = None,
    max_nodes: int = 200000,
    finer: Callable[[Solution], Solution] | None = None,
) -> Solution:
    """The BVP from ``fine`` and its certificate against the direct pair ``(coarse, fine)``.

    ``given``: the agents solved and the others' motions (default: every agent solved).
    ``started``: the ``time.perf_counter()`` of the whole solve, for ``timings["total_s"]``.
    ``finer(solution) -> Solution`` solves the direct problem on twice the solution's grid, for
    :data:`RICHARDSON_ESCALATIONS`.
    """
    free = None if given is None else given.free
    fixed = None if given is None else given.at
    fixed_rate = None if given is None else given.rate
    conditions = EulerPoincare(problem, free)
    solution, result = refine(problem, fine, free=free, fixed=fixed, max_nodes=max_nodes, conditions=conditions)
    stages = {"direct": coarse, "direct_2K": fine}
    if not solution.converged or result is None:
        fallback = replace(
            fine,
            status=solution.status,
            message=(
                f"the boundary-value solve was cut short: the converged direct solution at 2K = {fine.intervals} "
                "is returned, not certified"
                if solution.status is Status.TIME_LIMIT
                else f"indirect stage failed ({solution.status.value}): {solution.status.message}. "
                "The direct solution at 2K is returned, not certified."
            ),
            certificate=None,
            stages=stages,
        )
        fallback.timings = dict(
            fine.timings,
            direct_s=coarse.timings.get("total_s", 0.0),
            direct_2K_s=fine.timings.get("total_s", 0.0),
            bvp_s=solution.timings.get("bvp_s", 0.0),
            total_s=time.perf_counter() - started,
        )
        return fallback

    fixed_at = _sampler(fixed, conditions.n_fixed)
    fixed_rate_at = _sampler(fixed_rate, conditions.n_fixed) if fixed_rate else None
    certificate = certify(problem, conditions, result, solution, coarse, fine, fixed_at, fixed_rate_at)
    escalations = 0
    refined_s = 0.0
    while (
        finer is not None
        and not certificate.certified
        and escalations < RICHARDSON_ESCALATIONS
        and all(failure.startswith("direct_indirect_gap") for failure in certificate.failures)
    ):
        escalated = time.perf_counter()
        finest = finer(fine)
        refined_s += time.perf_counter() - escalated
        if not finest.converged:
            break
        coarse, fine = fine, finest
        certificate = certify(problem, conditions, result, solution, coarse, fine, fixed_at, fixed_rate_at)
        escalations += 1
    stages = {"direct": coarse, "direct_2K": fine}
    solution.stats["richardson_intervals"] = [coarse.intervals, fine.intervals]
    solution.certificate = certificate
    solution.stages = stages
    if not certificate.certified:
        solution.status = Status.NOT_CERTIFIED
        solution.message = Status.NOT_CERTIFIED.message + ": " + "; ".join(certificate.failures)
    solution.iterations = coarse.iterations + fine.iterations + solution.iterations
    solution.timings = {
        "direct_s": coarse.timings.get("total_s", 0.0),
        "direct_2K_s": fine.timings.get("total_s", 0.0),
        "bvp_s": solution.timings.get("bvp_s", 0.0),
        **({"richardson_escalation_s": refined_s} if escalations else {}),
        "total_s": time.perf_counter() - started,
    }
    solution.stats["nlp_solver"] = coarse.stats.get("nlp_solver")
    return solution
