"""The direct method: an exact Lie-group transcription solved as a sparse NLP (theory §8).

With ``K`` intervals and ``h = T/K``:

* configurations ``g_k`` at the knots and constant controls ``u_k`` on the intervals;
* the exact update ``g_{k+1} = g_k exp(h u_k)`` (closed-form exp), as equality constraints;
* cost ``sum_k h C(u_k)`` plus the trapezoid rule on the pair potentials at the knots;
* ``g_0`` fixed, ``log(g_goal^{-1} g_K) = 0`` (one equation per degree of freedom);
* ``φ_ij ≥ ε`` at every free knot, alongside the barrier, whose value is +inf outside
  ``φ > 0`` so that IPOPT's line search never accepts a point outside the domain.

The NLP is built from one SX stage function, mapped over the knots, and assembled in MX with
variables and constraints in stage order ``[x_0, u_0, x_1, u_1, ..., x_K]`` (what FATROP's
structure detection needs). Built solvers are cached per problem structure, so a new start,
goal, horizon, safety distance or σ reuses them.
"""

from __future__ import annotations

import contextlib
import contextvars
import time
from collections import OrderedDict
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import casadi
import numpy as np

from lieswarm.groups.batched import batch
from lieswarm.guesses import (
    Guess,
    agent_energies,
    controls_from_configurations,
    detour_guess,
    guess_margins,
    relaxed_guess,
    roundabout_guess,
    separate_paths,
)
from lieswarm.model.potentials import is_collision_barrier
from lieswarm.model.problem import FormationProblem
from lieswarm.solution import Solution, Status
from lieswarm.solvers.common import (
    IterationInfo,
    ProgressCallback,
    StateLayout,
    boundary_residual_of,
    check_grid_and_solver,
    finish,
    poses_of,
    safety_stats,
    separation_report,
)

__all__ = ["DirectTranscription", "solve"]

# φ ≥ MARGIN_FLOOR · d² at every free knot. The barrier σ/(2φ) keeps optimal solutions far
# from this floor; it only guards iterates. 1e-6 d² is a separation of d(1 + 5e-7).
MARGIN_FLOOR = 1e-6

# IPOPT's KKT tolerance. The cost is then accurate to well below 1e-10 relative, which the
# Richardson extrapolation of two grids (theory §6) needs to reach 1e-6 agreement.
DEFAULT_TOLERANCE = 1e-10

_IPOPT_STATUS = {
    "Solve_Succeeded": Status.CONVERGED,
    "Solved_To_Acceptable_Level": Status.ACCEPTABLE,
    "Maximum_Iterations_Exceeded": Status.ITERATION_LIMIT,
    "Maximum_CpuTime_Exceeded": Status.ITERATION_LIMIT,
    "Maximum_WallTime_Exceeded": Status.ITERATION_LIMIT,
    "Infeasible_Problem_Detected": Status.INFEASIBLE,
    "Restoration_Failed": Status.RESTORATION_FAILED,
    "User_Requested_Stop": Status.INTERRUPTED,
}


@dataclass(frozen=True)
class _Key:
    structure: tuple
    intervals: int
    solver: str
    derivatives: str
    tolerance: float
    max_iterations: int
    warm: bool
    solver_options: tuple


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


class SolveTimeout(RuntimeError):
    """Raised out of a solve that ran past the limit of :func:`time_limit`."""


#: The wall time each NLP solver call may take (seconds), or None (:func:`time_limit`).
_TIME_LIMIT: contextvars.ContextVar[float | None] = contextvars.ContextVar("lieswarm_time_limit", default=None)


@contextlib.contextmanager
def time_limit(seconds: float | None) -> Iterator[None]:
    """Each NLP solver call inside the block stops and raises :class:`SolveTimeout` once it
    has run ``seconds`` of wall time (checked at every IPOPT iteration; building the NLP and
    the work between rounds do not count). ``None`` adds no limit; nested limits keep the
    tighter one. The exploration gives up crawling coarse solves this way."""
    outer = _TIME_LIMIT.get()
    tighter = outer if seconds is None else seconds if outer is None else min(outer, seconds)
    token = _TIME_LIMIT.set(tighter)
    try:
        yield
    finally:
        _TIME_LIMIT.reset(token)


class _Progress(casadi.Callback):
    """Forwards IPOPT iterations to whatever callback the current solve set."""

    def __init__(self, transcription: DirectTranscription):
        casadi.Callback.__init__(self)
        self._transcription = transcription
        self.target: ProgressCallback | None = None
        self.stage = "direct"
        self.bounds: tuple[np.ndarray, np.ndarray] | None = None
        self.iteration = 0
        self.error: BaseException | None = None
        #: time.perf_counter() past which the current solver call stops (time_limit), or None.
        self.deadline: float | None = None
        self.construct("lieswarm_progress", {})

    def get_n_in(self):
        return casadi.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, index):
        return casadi.nlpsol_out(index)

    def get_name_out(self, index):
        return "ret"

    def get_sparsity_in(self, index):
        name = casadi.nlpsol_out(index)
        transcription = self._transcription
        sizes = {
            "x": transcription.variable_count,
            "lam_x": transcription.variable_count,
            "g": transcription.constraint_count,
            "lam_g": transcription.constraint_count,
            "f": 1,
            "lam_p": transcription.parameter_count,
        }
        return casadi.Sparsity.dense(sizes[name], 1)

    def eval(self, arguments):
        if self.deadline is not None and time.perf_counter() > self.deadline:
            self.error = SolveTimeout("the solve ran past its time limit")
            self.iteration += 1
            return [1]
        if self.target is not None:
            values = dict(zip(casadi.nlpsol_out(), arguments, strict=False))
            g = np.asarray(values["g"]).ravel()
            lower, upper = self.bounds
            violation = np.maximum(np.maximum(lower - g, g - upper), 0.0)
            info = IterationInfo(
                self.stage, self.iteration, float(values["f"]), float(violation.max()) if violation.size else 0.0
            )
            try:
                self.target(info)
            except BaseException as error:
                # An error in the user's callback: stop IPOPT (a nonzero return) and re-raise
                # it from the solve, instead of letting CasADi print and swallow it. A
                # KeyboardInterrupt too: CasADi would report it as the solver's own interruption.
                self.error = error
                self.iteration += 1
                return [1]
        self.iteration += 1
        return [0]


class DirectTranscription:
    """The built NLP for one problem structure and grid (the solver's workspace).

    Parameters
    ----------
    problem
        Any problem with this structure; boundary values, ``T`` and potential parameters are
        NLP parameters, set per solve.
    intervals
        ``K``.
    solver
        ``"ipopt"`` or ``"fatrop"``.
    derivatives
        ``"structured"`` (default): the gradient, constraint Jacobian and Lagrangian Hessian
        are assembled from per-stage SX derivatives mapped over the knots (exact, and cheap
        to build because the stage structure is known: the Hessian is block diagonal in
        ``(x_k, u_k)``). ``"automatic"``: CasADi derives them from the whole expanded NLP.

    Notes
    -----
    Decision vector ``w = [z_0, ..., z_{K-1}, x_K]`` with ``z_k = (x_k, u_k)``. Constraint rows:
    ``[gap_0; start]`` (start rows only for FATROP), then ``[gap_k; φ(x_k) - ε]`` for
    ``k = 1..K-1``, then ``[φ(x_K) - ε; log(g_goal^{-1} g_K)]``, where
    ``gap_k = x_{k+1} - F(x_k, u_k)``.
    """

    def __init__(
        self,
        problem: FormationProblem,
        intervals: int,
        solver: str = "ipopt",
        *,
        derivatives: str = "structured",
        tolerance: float = DEFAULT_TOLERANCE,
        max_iterations: int = 1000,
        warm: bool = False,
        solver_options: dict | None = None,
        free: Sequence[int] | None = None,
        constrained: Sequence[int] | None = None,
    ):
        if solver not in ("ipopt", "fatrop"):
            raise ValueError(f"solver: expected 'ipopt' or 'fatrop', got {solver!r}")
        if derivatives not in ("structured", "automatic"):
            raise ValueError(f"derivatives: expected 'structured' or 'automatic', got {derivatives!r}")
        started = time.perf_counter()
        self.intervals = K = intervals
        self.solver_name = solver
        self.tolerance = tolerance
        self.free = tuple(range(problem.size)) if free is None else tuple(free)
        self.fixed = tuple(index for index in range(problem.size) if index not in self.free)
        self.layout = layout = StateLayout(problem, self.free)
        self.fixed_layout = StateLayout(problem, self.fixed)
        self.interactions, all_barriers = problem.interactions_with(self.free)
        # Barrier interactions that also get the inequality φ ≥ ε (default: all of them).
        self.constrained = tuple(range(len(all_barriers))) if constrained is None else tuple(constrained)
        self.barriers = tuple(all_barriers[index] for index in self.constrained)
        self.all_barriers = all_barriers
        self.n_fixed = self.fixed_layout.state_size
        self.nx = nx = layout.state_size
        self.nu = nu = layout.control_size
        self.nz = nz = nx + nu
        self.nb = nb = len(self.barriers)
        self.n_potential_parameters = int(sum(len(item.potential.parameter_fields) for item in self.interactions))
        # p = [h, goal coordinates, potential parameters, margin floors, start coordinates,
        #      fixed agents' coordinates at the knots (column-major, n_fixed × (K+1))].
        self.global_parameter_count = 1 + nx + self.n_potential_parameters + nb + nx
        self.parameter_count = self.global_parameter_count + self.n_fixed * (K + 1)
        self.start_as_constraint = solver == "fatrop"
        self._first_rows = nx * (2 if self.start_as_constraint else 1)
        self._row_block = nx + nb

        # The stage functions and their derivatives do not depend on K (h is a parameter):
        # the transcriptions of one structure on several grids (mesh sequencing, 2K) share them.
        self._stage_key = (problem.structure_key(), self.free, self.constrained, self.global_parameter_count)
        stage, terminal, self.force_function = shared_stages(self._stage_key, lambda: self._stage_functions(problem))[
            "functions"
        ]
        self.stage_function = stage
        self.residual_size = int(terminal.size1_out(2))
        self.variable_count = K * nz + nx
        self.constraint_count = self._first_rows + (K - 1) * self._row_block + nb + self.residual_size

        w = casadi.MX.sym("w", self.variable_count)
        p = casadi.MX.sym("p", self.parameter_count)
        Z, state_last = self._split(w)
        weights = self._weights()
        pg, fixed_head, fixed_last = self._split_parameters(p)
        predicted, costs, margins = stage.map(K, "serial")(Z, weights, pg, fixed_head)
        terminal_cost, terminal_margin, residual = terminal(state_last, pg, fixed_last)
        states_tail = casadi.horzcat(Z[:nx, 1:], state_last)
        gaps = states_tail - predicted
        first = [gaps[:, 0]]
        if self.start_as_constraint:
            first.append(Z[:nx, 0] - self._start_parameter(p))
        middle = casadi.vertcat(gaps[:, 1:], margins[:, 1:]) if nb else gaps[:, 1:]
        g = casadi.vertcat(*first, casadi.vec(middle), terminal_margin, residual)
        f = casadi.sum2(costs) + terminal_cost

        options: dict = {"print_time": False, "show_eval_warnings": False}
        self._progress = _Progress(self)
        options["iteration_callback"] = self._progress
        if derivatives == "automatic":
            options["expand"] = True
        elif solver == "ipopt":
            options.update(self._structured_derivatives(stage, terminal))
        else:
            # FATROP's plugin derives its own functions from the MX graph of mapped stages.
            pass
        if solver == "ipopt":
            options["ipopt"] = ipopt_options(tolerance, max_iterations, warm, solver_options)
        else:
            equality = [True] * self._first_rows + ([True] * nx + [False] * nb) * (K - 1)
            options["structure_detection"] = "auto"
            options["equality"] = equality + [False] * nb + [True] * self.residual_size
            options["fatrop"] = {"print_level": 0, "tol": tolerance, "max_iter": max_iterations}
            options["fatrop"].update(solver_options or {})
        try:
            self.nlp = casadi.nlpsol("lieswarm_direct", solver, {"x": w, "p": p, "f": f, "g": g}, options)
        except RuntimeError as error:
            if not solver_options:
                raise
            # IPOPT/FATROP check their options when the solver is created: name the argument.
            reason = next(
                (line.strip() for line in str(error).splitlines() if "option" in line.lower()),
                str(error).splitlines()[0],
            )
            raise ValueError(f"solver_options: {solver} rejected {solver_options!r}: {reason}") from None
        self.build_time = time.perf_counter() - started

    # --- layout helpers -------------------------------------------------------------------------
    def _split(self, w):
        K, nz = self.intervals, self.nz
        return casadi.reshape(w[: K * nz], nz, K), w[K * nz :]

    def _weights(self) -> casadi.DM:
        # Trapezoid weights of V at knots 0..K-1 (knot K is in the terminal function).
        weights = casadi.DM.ones(1, self.intervals)
        weights[0] = 0.5
        return weights

    def _start_parameter(self, p):
        return p[self.global_parameter_count - self.nx : self.global_parameter_count]

    def _split_parameters(self, p):
        """Global parameters, fixed coordinates at knots 0..K-1 (n_fixed × K) and at K."""
        K, count = self.intervals, self.global_parameter_count
        fixed = casadi.reshape(p[count:], self.n_fixed, K + 1)
        return p[:count], fixed[:, :K], fixed[:, K]

    # --- symbolic pieces ---------------------------------------------------------------------
    def _stage_functions(self, problem: FormationProblem):
        layout = self.layout
        nx, nu, nb = self.nx, self.nu, self.nb
        z = casadi.SX.sym("z", nx + nu)
        x, u = z[:nx], z[nx:]
        weight = casadi.SX.sym("weight")
        p = casadi.SX.sym("p", self.global_parameter_count)
        fixed_state = casadi.SX.sym("fixed", self.n_fixed)
        h = p[0]
        goal_state = p[1 : 1 + nx]
        offset = 1 + nx
        potential_parameters = p[offset : offset + self.n_potential_parameters]
        offset += self.n_potential_parameters
        floors = p[offset : offset + nb]

        free_configurations = layout.matrices(x)
        next_coordinates = []
        kinetic = 0
        for index, agent in enumerate(layout.agents):
            controls = layout.controls(index, u)
            step = agent.group.exp(h * agent.algebra_element(controls))
            next_coordinates.append(layout.coordinates(index, casadi.mtimes(free_configurations[index], step)))
            kinetic = kinetic + agent.energy(controls)
        configurations: list = [None] * problem.size
        for position, index in enumerate(self.free):
            configurations[index] = free_configurations[position]
        for position, matrix in enumerate(self.fixed_layout.matrices(fixed_state)):
            configurations[self.fixed[position]] = matrix

        potentials = []
        cursor = 0
        for item in self.interactions:
            count = len(item.potential.parameter_fields)
            potentials.append(item.potential.substitute([potential_parameters[cursor + k] for k in range(count)]))
            cursor += count

        total = 0
        margins = []
        for item, potential in zip(self.interactions, potentials, strict=True):
            g_i, g_j = configurations[item.first], configurations[item.second]
            group_i, group_j = problem.agents[item.first].group, problem.agents[item.second].group
            value = potential.value(g_i, g_j, group_i, group_j)
            if item.potential.is_barrier:
                margin = potential.margin(g_i, g_j, group_i, group_j)
                # +inf outside the domain: IPOPT's line search then rejects the trial point.
                value = casadi.if_else(margin > 0, value, np.inf)
                if any(item is self.barriers[k] for k in range(len(self.barriers))):
                    margins.append(margin)
            total = total + value
        margin_vector = casadi.vertcat(*margins) - floors if margins else casadi.SX(0, 1)
        # F_i = R(g_i) ∇_{q_i} V at a knot (theory §5): for the costate estimate of theory §8.
        forces = []
        for index, agent in enumerate(layout.agents):
            coordinates = x[layout.state_slices[index]]
            rows = casadi.vertcat(
                *[
                    casadi.mtimes(
                        casadi.DM(layout._coordinates[index]),
                        casadi.vec(casadi.mtimes(free_configurations[index], casadi.DM(basis)).T),
                    ).T
                    for basis in agent.group.basis
                ]
            )
            forces.append(casadi.mtimes(rows, casadi.gradient(total, coordinates)))
        force_function = casadi.Function("knot_forces", [x, p, fixed_state], [casadi.vertcat(*forces)])
        stage = casadi.Function(
            "stage",
            [z, weight, p, fixed_state],
            [casadi.vertcat(*next_coordinates), h * kinetic + weight * h * total, margin_vector],
            ["z", "weight", "p", "fixed"],
            ["x_next", "cost", "margin"],
        )
        goal_configurations = layout.matrices(goal_state)
        residuals = [
            agent.group.log(agent.group.between(goal_configurations[index], free_configurations[index]))
            for index, agent in enumerate(layout.agents)
        ]
        terminal = casadi.Function(
            "terminal",
            [x, p, fixed_state],
            [0.5 * h * total, margin_vector, casadi.vertcat(*residuals)],
            ["x", "p", "fixed"],
            ["cost", "margin", "residual"],
        )
        return stage, terminal, force_function

    def _structured_derivatives(self, stage: casadi.Function, terminal: casadi.Function) -> dict:
        """``grad_f``, ``jac_g`` and ``hess_lag`` for IPOPT, assembled from per-stage pieces."""
        cached = _STAGES[self._stage_key]
        if "derivatives" not in cached:
            cached["derivatives"] = self._stage_derivatives(stage, terminal)
        return self._assembled_derivatives(stage, terminal, *cached["derivatives"])

    def _stage_derivatives(self, stage: casadi.Function, terminal: casadi.Function) -> tuple:
        """Per-stage gradient, Jacobian and Lagrangian-Hessian functions (independent of K)."""
        nx, nz, nb, nr = self.nx, self.nz, self.nb, self.residual_size
        z = casadi.SX.sym("z", nz)
        xK = casadi.SX.sym("x", nx)
        weight = casadi.SX.sym("weight")
        p = casadi.SX.sym("p", self.global_parameter_count)
        fixed = casadi.SX.sym("fixed", self.n_fixed)
        lam_f = casadi.SX.sym("lam_f")
        lam_gap = casadi.SX.sym("lam_gap", nx)
        lam_margin = casadi.SX.sym("lam_margin", nb)
        lam_residual = casadi.SX.sym("lam_residual", nr)

        x_next, cost, margin = stage(z, weight, p, fixed)
        term_cost, term_margin, term_residual = terminal(xK, p, fixed)
        stage_grad = casadi.Function("stage_grad", [z, weight, p, fixed], [cost, casadi.gradient(cost, z)])
        jac_F = casadi.jacobian(x_next, z)
        jac_margin = casadi.jacobian(margin, z[:nx])
        stage_jac = casadi.Function("stage_jac", [z, p, fixed], [jac_F, jac_margin])
        stage_lagrangian = lam_f * cost - casadi.dot(lam_gap, x_next) + casadi.dot(lam_margin, margin)
        stage_hess = casadi.Function(
            "stage_hess",
            [z, weight, p, fixed, lam_f, lam_gap, lam_margin],
            [casadi.triu(casadi.hessian(stage_lagrangian, z)[0])],
        )
        terminal_grad = casadi.Function("terminal_grad", [xK, p, fixed], [term_cost, casadi.gradient(term_cost, xK)])
        terminal_jac = casadi.Function(
            "terminal_jac", [xK, p, fixed], [casadi.jacobian(term_margin, xK), casadi.jacobian(term_residual, xK)]
        )
        terminal_lagrangian = (
            lam_f * term_cost + casadi.dot(lam_margin, term_margin) + casadi.dot(lam_residual, term_residual)
        )
        terminal_hess = casadi.Function(
            "terminal_hess",
            [xK, p, fixed, lam_f, lam_margin, lam_residual],
            [casadi.triu(casadi.hessian(terminal_lagrangian, xK)[0])],
        )
        return stage_grad, stage_jac, stage_hess, terminal_grad, terminal_jac, terminal_hess

    def _assembled_derivatives(
        self, stage, terminal, stage_grad, stage_jac, stage_hess, terminal_grad, terminal_jac, terminal_hess
    ) -> dict:
        """The stage pieces mapped over the K knots and assembled into IPOPT's sparse derivatives."""
        K, nx, nz, nb = self.intervals, self.nx, self.nz, self.nb
        w = casadi.MX.sym("w", self.variable_count)
        pm = casadi.MX.sym("p", self.parameter_count)
        lam_f_mx = casadi.MX.sym("lam_f")
        lam_g = casadi.MX.sym("lam_g", self.constraint_count)
        Z, state_last = self._split(w)
        weights = self._weights()
        pg, fixed_head, fixed_last = self._split_parameters(pm)

        costs, gradients = stage_grad.map(K, "serial")(Z, weights, pg, fixed_head)
        t_cost, t_gradient = terminal_grad(state_last, pg, fixed_last)
        # Dense outputs: IPOPT reads the gradient as a dense vector, and a structural zero
        # (a variable the cost does not depend on) would otherwise be left unwritten.
        grad_f = casadi.Function(
            "grad_f",
            [w, pm],
            [
                casadi.densify(casadi.sum2(costs) + t_cost),
                casadi.densify(casadi.vertcat(casadi.vec(gradients), t_gradient)),
            ],
            ["x", "p"],
            ["f", "grad_f"],
        )

        # Constraint Jacobian: every block's nonzeros stacked, then permuted into CCS order.
        jac_Fs, jac_margins = stage_jac.map(K, "serial")(Z, pg, fixed_head)
        t_jac_margin, t_jac_residual = terminal_jac(state_last, pg, fixed_last)
        pieces, rows, columns = [], [], []

        def add(values_nz, sparsity, row_offsets, column_offsets, sign=1.0):
            block_rows, block_columns = sparsity.get_triplet()
            block_rows, block_columns = np.array(block_rows, int), np.array(block_columns, int)
            for row_offset, column_offset in zip(row_offsets, column_offsets, strict=True):
                rows.append(block_rows + row_offset)
                columns.append(block_columns + column_offset)
            pieces.append(sign * casadi.vec(values_nz))

        def gap_row(k):
            return 0 if k == 0 else self._first_rows + (k - 1) * self._row_block

        sparsity_F = stage_jac.sparsity_out(0)
        add(jac_Fs.nz[:], sparsity_F, [gap_row(k) for k in range(K)], [k * nz for k in range(K)], -1.0)
        identity = casadi.Sparsity.diag(nx)
        add(casadi.DM.ones(nx * K), identity, [gap_row(k) for k in range(K)], [(k + 1) * nz for k in range(K)])
        if self.start_as_constraint:
            add(casadi.DM.ones(nx), identity, [nx], [0])
        if nb:
            sparsity_margin = stage_jac.sparsity_out(1)
            count = sparsity_margin.nnz()
            add(
                jac_margins.nz[count:],
                sparsity_margin,
                [gap_row(k) + nx for k in range(1, K)],
                [k * nz for k in range(1, K)],
            )
        terminal_row = self._first_rows + (K - 1) * self._row_block
        if nb:
            add(t_jac_margin.nz[:], terminal_jac.sparsity_out(0), [terminal_row], [K * nz])
        add(t_jac_residual.nz[:], terminal_jac.sparsity_out(1), [terminal_row + nb], [K * nz])
        jac_sparsity, order = _ccs(
            np.concatenate(rows), np.concatenate(columns), self.constraint_count, self.variable_count
        )
        stacked = casadi.vertcat(*pieces)
        jacobian = casadi.MX(jac_sparsity, stacked[order.tolist()])
        jac_g = casadi.Function(
            "jac_g",
            [w, pm],
            [casadi.densify(self._constraints_of(w, pm, stage, terminal)), jacobian],
            ["x", "p"],
            ["g", "jac_g"],
        )

        # Lagrangian Hessian: block diagonal in (x_k, u_k), then x_K.
        lam_gap_stage, lam_margin_stage, lam_margin_terminal, lam_residual_terminal = self._multiplier_blocks(lam_g)
        hessians = stage_hess.map(K, "serial")(Z, weights, pg, fixed_head, lam_f_mx, lam_gap_stage, lam_margin_stage)
        t_hessian = terminal_hess(state_last, pg, fixed_last, lam_f_mx, lam_margin_terminal, lam_residual_terminal)
        rows, columns, pieces = [], [], []
        add(hessians.nz[:], stage_hess.sparsity_out(0), [k * nz for k in range(K)], [k * nz for k in range(K)])
        add(t_hessian.nz[:], terminal_hess.sparsity_out(0), [K * nz], [K * nz])
        hess_sparsity, order = _ccs(
            np.concatenate(rows), np.concatenate(columns), self.variable_count, self.variable_count
        )
        hessian = casadi.MX(hess_sparsity, casadi.vertcat(*pieces)[order.tolist()])
        hess_lag = casadi.Function(
            "hess_lag", [w, pm, lam_f_mx, lam_g], [hessian], ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"]
        )
        return {"grad_f": grad_f, "jac_g": jac_g, "hess_lag": hess_lag}

    def _constraints_of(self, w, p, stage, terminal):
        Z, state_last = self._split(w)
        pg, fixed_head, fixed_last = self._split_parameters(p)
        predicted, _, margins = stage.map(self.intervals, "serial")(Z, self._weights(), pg, fixed_head)
        _, terminal_margin, residual = terminal(state_last, pg, fixed_last)
        gaps = casadi.horzcat(Z[: self.nx, 1:], state_last) - predicted
        first = [gaps[:, 0]]
        if self.start_as_constraint:
            first.append(Z[: self.nx, 0] - self._start_parameter(p))
        middle = casadi.vertcat(gaps[:, 1:], margins[:, 1:]) if self.nb else gaps[:, 1:]
        return casadi.vertcat(*first, casadi.vec(middle), terminal_margin, residual)

    def _multiplier_blocks(self, lam_g):
        """Per-stage multipliers (gap ``nx × K``, margin ``nb × K``) and the terminal ones."""
        K, nx, nb = self.intervals, self.nx, self.nb
        middle = casadi.reshape(
            lam_g[self._first_rows : self._first_rows + (K - 1) * self._row_block], self._row_block, K - 1
        )
        lam_gap = casadi.horzcat(lam_g[:nx], middle[:nx, :])
        lam_margin = casadi.horzcat(casadi.MX.zeros(nb, 1), middle[nx:, :])
        terminal_row = self._first_rows + (K - 1) * self._row_block
        return lam_gap, lam_margin, lam_g[terminal_row : terminal_row + nb], lam_g[terminal_row + nb :]

    # --- numbers in and out -------------------------------------------------------------------------
    def bind(self, problem: FormationProblem) -> _Bound:
        """The problem-specific view (agents, interactions) of a transcription built for its structure."""
        return _Bound(self, problem)

    def parameters(self, problem: FormationProblem, fixed_configurations: Sequence[np.ndarray] = ()) -> np.ndarray:
        """The NLP parameters; ``fixed_configurations`` holds ``(K+1, N, N)`` per fixed agent.

        Everything comes from ``problem``: a cached transcription serves every problem with
        the same structure, whatever its boundary values, horizon and potential parameters.
        """
        bound = self.bind(problem)
        layout = bound.layout
        h = problem.horizon / self.intervals
        goal = layout.stack_states([agent.goal for agent in layout.agents])
        floors = [MARGIN_FLOOR * float(getattr(item.potential, "safety_distance", 1.0)) ** 2 for item in bound.barriers]
        start = layout.stack_states([agent.start for agent in layout.agents])
        potential_parameters = [item.potential.parameters() for item in bound.interactions]
        pieces = [[h], goal, *potential_parameters, floors, start]
        if self.fixed:
            if len(fixed_configurations) != len(self.fixed):
                raise ValueError(f"fixed_configurations: expected {len(self.fixed)} trajectories")
            fixed = bound.fixed_layout.stack_paths(fixed_configurations)
            pieces.append(fixed.ravel())  # row k holds knot k: column-major (n_fixed × (K+1))
        return np.concatenate([np.asarray(piece, dtype=float).ravel() for piece in pieces])

    def bounds(self, problem: FormationProblem):
        nx, nb, K = self.nx, self.nb, self.intervals
        lbx, ubx = variable_bounds(self, problem, fix_start=not self.start_as_constraint)
        lbg = np.zeros(self.constraint_count)
        ubg = np.zeros(self.constraint_count)
        if nb:
            for k in range(1, K):
                offset = self._first_rows + (k - 1) * self._row_block + nx
                ubg[offset : offset + nb] = np.inf
            offset = self._first_rows + (K - 1) * self._row_block
            ubg[offset : offset + nb] = np.inf
        return lbx, ubx, lbg, ubg

    def pack(self, states: np.ndarray, controls: np.ndarray) -> np.ndarray:
        """Decision vector from states ``(K+1, nx)`` and controls ``(K, nu)``."""
        K = self.intervals
        head = np.concatenate([states[:K], controls], axis=1).ravel()
        return np.concatenate([head, states[K]])

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        K, nx, nz = self.intervals, self.nx, self.nz
        head = w[: K * nz].reshape(K, nz)
        states = np.vstack([head[:, :nx], w[K * nz :][None, :]])
        return states, head[:, nx:]

    def split_multipliers(self, lam_g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gap multipliers ``(K, nx)`` and barrier multipliers at knots 1..K ``(K, n_barrier)``."""
        K, nx, nb, block = self.intervals, self.nx, self.nb, self._row_block
        middle = lam_g[self._first_rows : self._first_rows + (K - 1) * block].reshape(K - 1, block)
        gaps = np.vstack([lam_g[None, :nx], middle[:, :nx]])
        last = lam_g[self._first_rows + (K - 1) * block : self._first_rows + (K - 1) * block + nb]
        barriers = np.vstack([middle[:, nx:], last[None, :]])
        return gaps, barriers

    def join_multipliers(self, gaps: np.ndarray, barriers: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`split_multipliers` (start-constraint multipliers are zero)."""
        K, nx, nb = self.intervals, self.nx, self.nb
        lam_g = np.zeros(self.constraint_count)
        lam_g[:nx] = gaps[0]
        middle = np.concatenate([gaps[1:], barriers[: K - 1]], axis=1).ravel()
        lam_g[self._first_rows : self._first_rows + middle.size] = middle
        offset = self._first_rows + middle.size
        lam_g[offset : offset + nb] = barriers[K - 1]
        return lam_g


class _Bound:
    """A transcription's structure with one problem's agents and interactions."""

    def __init__(self, transcription: DirectTranscription, problem: FormationProblem):
        self.problem = problem
        self.free = transcription.free
        self.fixed = transcription.fixed
        self.layout = StateLayout(problem, transcription.free)
        self.fixed_layout = StateLayout(problem, transcription.fixed)
        self.interactions, all_barriers = problem.interactions_with(self.free)
        self.barriers = tuple(all_barriers[index] for index in transcription.constrained)
        self.all_barriers = all_barriers
        self.nb = transcription.nb
        self.tolerance = transcription.tolerance


def variable_bounds(transcription, problem: FormationProblem, fix_start: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Free decision variables, except the first knot's states fixed to the starts."""
    lbx = np.full(transcription.variable_count, -np.inf)
    ubx = np.full(transcription.variable_count, np.inf)
    if fix_start:
        layout = transcription.bind(problem).layout
        start = layout.stack_states([agent.start for agent in layout.agents])
        lbx[: transcription.nx] = start
        ubx[: transcription.nx] = start
    return lbx, ubx


def _ccs(rows: np.ndarray, columns: np.ndarray, row_count: int, column_count: int):
    """CasADi sparsity of the triplets, and the order that sorts them into CCS (column-major)."""
    order = np.lexsort((rows, columns))
    sorted_rows, sorted_columns = rows[order], columns[order]
    if np.any((np.diff(sorted_columns) == 0) & (np.diff(sorted_rows) == 0)):
        raise RuntimeError("internal error: duplicate entries in an assembled derivative")
    column_pointers = np.searchsorted(sorted_columns, np.arange(column_count + 1)).tolist()
    sparsity = casadi.Sparsity(row_count, column_count, column_pointers, sorted_rows.tolist())
    return sparsity, order


_CACHE: OrderedDict[_Key, DirectTranscription] = OrderedDict()
_CACHE_SIZE = 8
#: Stage functions and their derivatives per structure, shared by the transcriptions of all grids.
_STAGES: OrderedDict[tuple, dict] = OrderedDict()


def shared_stages(key: tuple, build: Callable[[], tuple]) -> dict:
    """The cached entry of one structure's stage functions (``build()`` on first use); the
    entry is a dict, so that derived pieces (stage derivatives) can be cached in it too."""
    if key not in _STAGES:
        _STAGES[key] = {"functions": build()}
        while len(_STAGES) > _CACHE_SIZE:
            _STAGES.popitem(last=False)
    _STAGES.move_to_end(key)
    return _STAGES[key]


def transcription_for(
    problem: FormationProblem,
    intervals: int,
    solver: str = "ipopt",
    *,
    derivatives: str = "structured",
    tolerance: float = DEFAULT_TOLERANCE,
    max_iterations: int = 1000,
    warm: bool = False,
    solver_options: dict | None = None,
    free: Sequence[int] | None = None,
    selection: frozenset | None = None,
    row_selection: frozenset | None = None,
) -> tuple[DirectTranscription, bool]:
    """The cached transcription for this structure, building it if needed; and whether it was.

    ``derivatives="pairwise"`` builds the mapped-pair transcription of
    :mod:`lieswarm.solvers.pairwise`, whose Hessian holds the ``selection`` of (pair, knot)
    entries (``None``: all, exact).
    """
    free = tuple(range(problem.size)) if free is None else tuple(free)
    options_key = tuple(sorted((solver_options or {}).items()))
    key = _Key(
        (problem.structure_key(), free, selection, row_selection),
        intervals,
        solver,
        derivatives,
        tolerance,
        max_iterations,
        warm,
        options_key,
    )
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key], False
    if derivatives == "pairwise":
        from lieswarm.solvers.pairwise import PairwiseTranscription

        if solver != "ipopt":
            raise ValueError("derivatives: 'pairwise' works with the ipopt solver only")
        transcription = PairwiseTranscription(
            problem,
            intervals,
            tolerance=tolerance,
            max_iterations=max_iterations,
            warm=warm,
            solver_options=solver_options,
            free=free,
            selection=selection,
            row_selection=row_selection,
        )
    else:
        transcription = DirectTranscription(
            problem,
            intervals,
            solver,
            derivatives=derivatives,
            tolerance=tolerance,
            max_iterations=max_iterations,
            warm=warm,
            solver_options=solver_options,
            free=free,
        )
    _CACHE[key] = transcription
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return transcription, True


def clear_cache() -> None:
    """Forget every built solver and stage function (for benchmarks that time cold builds)."""
    _CACHE.clear()
    _STAGES.clear()


# --- initial guesses and warm starts -----------------------------------------------------------------
def guess_cost(problem: FormationProblem, configurations: Sequence[np.ndarray]) -> float:
    """The discrete objective of a guess: ``sum h C(u_k)`` with the actuated part of
    ``log(g_k^{-1} g_{k+1}) / h``, plus the trapezoid rule of the potentials."""
    count = configurations[0].shape[0]
    h = problem.horizon / (count - 1)
    kinetic = float(agent_energies(problem, configurations, h).sum())
    values, _ = problem.evaluator(configurations)
    potentials = values.sum(axis=0) if values.size else np.zeros(count)
    return float(kinetic + h * (potentials.sum() - 0.5 * potentials[0] - 0.5 * potentials[-1]))


#: Whole teams of more than this many agents also try the point-mass relaxation of the cheapest
#: candidate (:func:`lieswarm.guesses.relaxed_guess`), kept when cheaper. Circle swaps, K = 100:
#: N = 50 9 iterations and J = 9418.948 against 96 and 9418.654 from the roundabout; N = 25 14
#: iterations against 45 (1274.603 against 1274.264); but a dearer optimum at N = 10 (114.94
#: against 112.42), where the built-in exploration chooses the class instead.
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
    those agents are planned; the others follow ``fixed_configurations``. When no candidate is
    inside the domain, the one that comes nearest is returned (and the solve reports the
    collision).
    """
    free = list(range(problem.size)) if free is None else list(free)
    fixed = [index for index in range(problem.size) if index not in free]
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


def _interpolate_configurations(group, times_old, path_old, times_new) -> np.ndarray:
    """Geodesic interpolation on the group between the knots that bracket each new time."""
    times_new = np.asarray(times_new, dtype=float)
    k = np.clip(np.searchsorted(times_old, times_new, side="right") - 1, 0, len(times_old) - 2)
    fraction = np.clip((times_new - times_old[k]) / (times_old[k + 1] - times_old[k]), 0.0, 1.0)
    return batch(group).interpolate(path_old[k], path_old[k + 1], fraction)


def resample_configurations(agents, solution: Solution, times: np.ndarray) -> list[np.ndarray]:
    """A solution's configurations at new times, interpolated along group geodesics."""
    return [
        _interpolate_configurations(agent.group, solution.times, path, times)
        for agent, path in zip(agents, solution.configurations, strict=True)
    ]


def _interpolate_rows(times_old, values_old, times_new) -> np.ndarray:
    values_old = np.asarray(values_old)
    if values_old.shape[0] == 1:
        return np.repeat(values_old, len(times_new), axis=0)
    return np.stack(
        [np.interp(times_new, times_old, values_old[:, column]) for column in range(values_old.shape[1])], axis=1
    )


def _costate_to_multipliers(layout: StateLayout, states_next: np.ndarray, costates) -> np.ndarray:
    """Minimum-norm gap multipliers λ_k with ``<λ_k, q(g_{k+1} E_a)> = μ_a`` (theory §8)."""
    multipliers = np.zeros((states_next.shape[0], layout.state_size))
    for index in range(len(layout.agents)):
        rows = layout.batched_tangent_rows(index, states_next[:, layout.state_slices[index]])  # (M, n, P)
        gram = np.einsum("map,mbp->mab", rows, rows)
        coefficients = np.linalg.solve(gram, np.asarray(costates[index])[..., None])[..., 0]
        multipliers[:, layout.state_slices[index]] = np.einsum("map,ma->mp", rows, coefficients)
    return multipliers


def _multipliers_to_costate(
    layout: StateLayout, states: np.ndarray, gap_multipliers: np.ndarray, forces: np.ndarray, h: float
) -> list[np.ndarray]:
    """The body-frame costate at knots 1..K from the gap multipliers (theory §8).

    ``μ̃_{k+1,a} = <λ_k, q(g_{k+1} E_a)>``: stationarity in ``u_k`` gives
    ``M u_k = dexp_{-h u_k}^T μ̃_{k+1}``; IPOPT's convention ``L = f + λᵀ g`` with
    ``g = q_{k+1} - q(g_k exp(h u_k))`` makes the sign positive. The trapezoid rule applies the
    potential as an impulse ``h F`` at each knot, and ``μ̃_{k+1}`` is the costate just before
    it: adding half the impulse, ``μ(t_{k+1}) ≈ μ̃_{k+1} + (h/2) F(g_{k+1})``, makes the estimate
    second order (the tests check ``μ|r`` against ``M u`` at O(h²)).
    """
    costates = []
    offset = 0
    for index, agent in enumerate(layout.agents):
        rows = layout.batched_tangent_rows(index, states[1:, layout.state_slices[index]])
        raw = np.einsum("map,mp->ma", rows, gap_multipliers[:, layout.state_slices[index]])
        dimension = agent.group.dimension
        costates.append(raw + 0.5 * h * forces[1:, offset : offset + dimension])
        offset += dimension
    return costates


# --- the solve -------------------------------------------------------------------------------------------
def solve(
    problem: FormationProblem,
    *,
    intervals: int = 200,
    guess: Guess | None = None,
    warm_start: Solution | None = None,
    solver: str = "ipopt",
    tolerance: float = DEFAULT_TOLERANCE,
    max_iterations: int = 1000,
    callback: ProgressCallback | None = None,
    throw: bool = False,
    derivatives: str = "auto",
    pair_rows: str = "auto",
    solver_options: dict | None = None,
    coarse_intervals: int | None = None,
) -> Solution:
    """Solve ``problem`` by the direct method.

    Parameters
    ----------
    problem
        The problem; :meth:`~lieswarm.model.problem.FormationProblem.check` is called first.
    intervals
        ``K >= 2``.
    guess
        Initial configurations (default: :func:`default_guess`, a detour guess in the barriers'
        domain). Ignored when ``warm_start`` is given.
    warm_start
        A previous :class:`Solution` (any grid): its configurations, controls, costates and
        barrier multipliers start the solve. Pairs that it lets pass closer than their safety
        distance between its knots are pushed apart on this grid first
        (:func:`lieswarm.guesses.separate_paths`).
    solver
        ``"ipopt"`` (default) or ``"fatrop"``.
    tolerance, max_iterations
        Passed to the NLP solver.
    callback
        Called with an :class:`IterationInfo` at every iteration.
    throw
        Raise :class:`~lieswarm.solution.SolveError` instead of returning a failed solution.
    derivatives
        ``"structured"`` (per-stage derivatives assembled by the stage structure),
        ``"pairwise"`` (pair terms mapped over (pair, knot) entries) or ``"automatic"``
        (CasADi differentiates the whole expanded NLP); ``"auto"`` picks by ``hessian_pairs``.
    pair_rows
        Which pair-knots get the inequality ``φ ≥ ε``: ``"all"``, ``"near"`` (those that come
        within a few safety distances) or ``"auto"`` (all up to 12 agents); see
        :func:`solve_subset`.
    solver_options
        Extra options for IPOPT or FATROP, e.g. ``{"print_level": 5}``.
    coarse_intervals
        Solve first on this coarser grid and warm-start the requested one from it (mesh
        sequencing). Default: ``K // 4``, or finer when a pair would move more than
        :data:`COARSE_RELATIVE_MOTION` safety distances relative to each other per interval
        (the barrier acts at the knots only: a coarser grid could let pairs pass through each
        other between knots, see :func:`tunnelling_grid`), and none when that is not coarser
        than about ``2K/3``; ``0`` turns it off. Pairs that the coarse solution lets pass
        closer than ``d`` between its knots are pushed apart on ``K`` before the fine solve
        starts. A failed coarse solve falls back to solving on ``K`` directly.

    Returns
    -------
    Solution
        ``status`` and ``message`` say how it ended; a failure never has ``converged=True``.
    """
    problem.check()
    if coarse_intervals is None:
        coarse_intervals = _coarse_grid(problem, intervals) if intervals >= 40 and warm_start is None else 0
    if _sequenced(coarse_intervals, intervals, solver, warm_start):
        started = time.perf_counter()
        coarse = solve_subset(
            problem,
            intervals=coarse_intervals,
            guess=None if guess is None else resample_guess(problem, guess, coarse_intervals),
            solver=solver,
            tolerance=tolerance,
            max_iterations=max_iterations,
            callback=callback,
            derivatives=derivatives,
            pair_rows=pair_rows,
            solver_options=solver_options,
            stage=f"direct K={coarse_intervals}",
            between_knots=False,
        )
        if coarse.converged:
            fine = solve_subset(
                problem,
                intervals=intervals,
                warm_start=coarse,
                solver=solver,
                tolerance=tolerance,
                max_iterations=max_iterations,
                callback=callback,
                throw=throw,
                derivatives=derivatives,
                pair_rows=pair_rows,
                solver_options=solver_options,
            )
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
            if fine.converged:
                return fine
    return solve_subset(
        problem,
        intervals=intervals,
        guess=guess,
        warm_start=warm_start,
        solver=solver,
        tolerance=tolerance,
        max_iterations=max_iterations,
        callback=callback,
        throw=throw,
        derivatives=derivatives,
        pair_rows=pair_rows,
        solver_options=solver_options,
    )


#: Up to this many free agents every pair-knot gets its inequality row φ ≥ ε. Beyond, only the
#: pair-knots within NEAR_FACTOR·d of each other in the starting trajectory do (the barrier keeps
#: the others in the domain; see :mod:`lieswarm.solvers.pairwise`).
ALL_ROWS_AGENTS = 12
#: Pair-knots within this many safety distances (in the starting trajectory) get rows.
NEAR_FACTOR = 4.0
#: After convergence, an unconstrained pair-knot closer than this many d triggers a re-solve.
NEAR_CHECK_FACTOR = 3.0
#: Beyond this many free agents the Lagrangian Hessian holds only the pair-knots within
#: HESSIAN_FACTOR·d of each other in the starting trajectory or on the geodesics
#: (:func:`_hessian_entries`); cost and gradient stay exact, so a converged solution is a KKT
#: point of the full NLP, only the Newton steps on the way leave far pairs' terms out. Measured
#: on the circle swaps (K = 100): N = 50 77 s against 220-309 s, N = 40 51 s against 77 s,
#: N = 30 the same 48 iterations (15.0 s against 14.2 s), N = 25 50 iterations against 45.
EXACT_HESSIAN_AGENTS = 30
#: With 4 and 5 d the 50-agent swap took 150 and 133 iterations, with 8 d 141, with 6 d 96.
HESSIAN_FACTOR = 6.0


def solve_subset(
    problem: FormationProblem,
    *,
    free: Sequence[int] | None = None,
    fixed_configurations: Sequence[np.ndarray] = (),
    intervals: int = 200,
    guess: Guess | None = None,
    warm_start: Solution | None = None,
    solver: str = "ipopt",
    tolerance: float = DEFAULT_TOLERANCE,
    max_iterations: int = 1000,
    callback: ProgressCallback | None = None,
    throw: bool = False,
    derivatives: str = "auto",
    pair_rows: str = "auto",
    solver_options: dict | None = None,
    stage: str = "direct",
    between_knots: bool = True,
) -> Solution:
    """The direct solve of the agents ``free``, the others following ``fixed_configurations``.

    ``fixed_configurations`` holds ``(K+1, N, N)`` per agent not in ``free`` (in agent order),
    sampled at the knots. Only interactions involving a free agent enter the NLP; the
    solution lists the free agents, and its ``potential`` is the trapezoid of those
    interactions. :func:`solve` is the case ``free = all``.

    ``pair_rows``: ``"all"`` gives every pair-knot its inequality row φ ≥ ε; ``"near"`` only the
    pair-knots within ``NEAR_FACTOR`` safety distances in the starting trajectory (an
    unconstrained pair found closer than ``NEAR_CHECK_FACTOR`` d at the solution triggers a
    re-solve with its rows); ``"auto"`` is ``"all"`` up to ``ALL_ROWS_AGENTS`` free agents.
    Cost, gradient and Hessian are exact either way. ``derivatives="auto"`` takes the
    stage-structured derivatives with all rows and the mapped-pair ones with ``"near"``.

    ``between_knots``: a converged solution whose motion brings a pair inside its safety
    distance between two knots ends as ``collides_between_knots`` (off for intermediate
    coarse solves, whose warm starts are repaired instead).

    Idle agents (start = goal, and every force on them along the starting trajectory so weak
    that following it would gain less than :data:`IDLE_GAIN`, see :func:`idle_agents`) are
    held at rest: an underactuated agent at rest is a degenerate point of the NLP (a unicycle
    has no first-order motion sideways, so a sideways force leaves its multipliers free), and
    IPOPT could drift there for hundreds of iterations into another optimum. They enter the
    solve as given motions and are put back with zero controls (``stats["idle_agents"]``); the
    forces are checked again along the solution, and the agents are solved with the others
    when they have grown.
    """
    check_grid_and_solver(intervals, solver, tolerance)
    if guess is not None and not isinstance(guess, Guess):
        raise ValueError(
            f"guess: expected a lieswarm.guesses.Guess (e.g. detour_guess(problem, times)), got {type(guess).__name__}"
        )
    if warm_start is not None and not isinstance(warm_start, Solution):
        raise ValueError(
            f"warm_start: expected a lieswarm.Solution (e.g. an earlier solve's result or Solution.load(path)), "
            f"got {type(warm_start).__name__}"
        )
    free = tuple(range(problem.size)) if free is None else tuple(free)
    options = dict(
        intervals=intervals,
        solver=solver,
        tolerance=tolerance,
        max_iterations=max_iterations,
        callback=callback,
        throw=throw,
        derivatives=derivatives,
        pair_rows=pair_rows,
        solver_options=solver_options,
        stage=stage,
        between_knots=between_knots,
    )
    fixed = [index for index in range(problem.size) if index not in free]
    if len(fixed_configurations) != len(fixed):
        raise ValueError(
            f"fixed_configurations: expected {len(fixed)} paths (the agents not in free), got {len(fixed_configurations)}"
        )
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
            problem,
            free=free,
            fixed_configurations=fixed_configurations,
            guess=guess,
            warm_start=warm_start,
            **dict(options, max_iterations=0, throw=False),
        )
        solution.status = Status.INFEASIBLE
        solution.message = (
            "; ".join(
                f"{agent.name}'s goal is not reachable: its actuated directions generate "
                f"{agent.reachable_directions.shape[0]} of {agent.group.dimension} directions, and log(g_start⁻¹ g_goal) "
                "leaves them (e.g. a body that cannot turn asked to turn)"
                for agent in unreachable
            )
            + "; change the goal or the actuated directions"
        )
        return finish(solution, throw)
    if reference is not None and any(np.shape(path)[0] != len(times) for path in [*reference, *fixed_configurations]):
        reference = None  # _solve_moving names the mismatch
    idle = idle_agents(problem, free, reference, fixed_configurations, times) if reference is not None else []
    if (
        pair_rows == "auto"
        and solver == "ipopt"
        and reference is not None
        and _has_distant_pair(problem, free, reference, fixed_configurations)
    ):
        # Rows φ ≥ ε of a pair that stays far apart carry slacks of order its distance² (4e6
        # at 2000 d): IPOPT's steps and barrier updates then turn erratic. Rows only where
        # pairs come near (re-solved should one come closer without a row), as for big teams.
        options["pair_rows"] = "near"
    if not idle:
        return _solve_moving(
            problem, free=free, fixed_configurations=fixed_configurations, guess=guess, warm_start=warm_start, **options
        )
    moving = tuple(index for index in free if index not in idle)
    rest = {index: np.repeat(problem.agents[index].start[None], len(times), axis=0) for index in idle}
    held = sorted(fixed + idle)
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
        part = _solve_moving(
            problem,
            free=moving,
            fixed_configurations=[given[index] for index in held],
            guess=sub_guess,
            warm_start=sub_warm,
            **options,
        )
    else:
        part = None
    solution = _with_idle(problem, part, free, idle, given, times, stage, started)
    if solution.converged and moving:
        everyone = [given.get(index) for index in range(problem.size)]
        for index, path in zip(free, solution.configurations, strict=True):
            everyone[index] = path
        if idle_agents(problem, free, [everyone[index] for index in free], fixed_configurations, times) != idle:
            # The others' motion brought stronger forces: solve every agent, from this answer.
            again = _solve_moving(
                problem, free=free, fixed_configurations=fixed_configurations, warm_start=solution, **options
            )
            again.iterations += solution.iterations
            return again
    return finish(solution, throw)


#: A pair whose distance stays above this many safety distances in the starting trajectory
#: makes :func:`solve_subset` give inequality rows only to the pair-knots that come near.
DISTANT_FACTOR = 20.0


def _has_distant_pair(problem, free, free_configurations, fixed_configurations) -> bool:
    fixed = [index for index in range(problem.size) if index not in free]
    everyone = _merge(problem, tuple(free), list(free_configurations), tuple(fixed), list(fixed_configurations))
    barriers = problem.interactions_with(free)[1]
    if not barriers:
        return False
    margins = _margins(problem, barriers, everyone)
    distances = np.array([float(getattr(item.potential, "safety_distance", 0.0)) for item in barriers])
    # φ = |Δp|² - d² > (DISTANT_FACTOR² - 1) d² at every knot.
    return bool(np.any(margins.min(axis=1) > (DISTANT_FACTOR**2 - 1) * distances**2))


#: An agent at rest is held there when following the forces on it could gain at most this
#: much cost: |F|² T³ / λ_min(M), in the cost's units. The best response to a steady force F
#: along a direction the agent can drive, x(t) = F t (T - t) / 2M, gains F² T³ / 24M (sideways
#: a unicycle has no first-order response at all), so the bound is 24 times safe: 1e-9 keeps the
#: cost within 4e-11 of the optimum, inside the 1e-9 (relative) asked of the indirect cost for
#: any J above 0.04. Smaller bounds left a band of weak forces (a unicycle parked 200-320 d from
#: three others, 1e-11 to 1e-10 of gain) where the agent, not held, made IPOPT end as
#: acceptable or failed depending only on its heading; from about 150 d down the forces are
#: strong enough for a well-posed solve.
IDLE_GAIN = 1e-9


def idle_agents(
    problem: FormationProblem,
    free: Sequence[int],
    free_configurations: Sequence[np.ndarray],
    fixed_configurations: Sequence[np.ndarray],
    times: np.ndarray,
) -> list[int]:
    """The agents of ``free`` at rest (start = goal) whose forces along these motions are weak
    enough to hold them there (:data:`IDLE_GAIN`), in agent order.

    Forces are the left-trivialised differentials of the potential, by central differences
    along every basis direction of the agent's algebra at every knot.
    """
    fixed = [index for index in range(problem.size) if index not in free]
    everyone = _merge(problem, tuple(free), list(free_configurations), tuple(fixed), list(fixed_configurations))
    horizon = float(times[-1] - times[0])
    result = []
    for index in free:
        agent = problem.agents[index]
        if not np.allclose(agent.start, agent.goal, rtol=0.0, atol=1e-12):
            continue
        involved = [
            row for row, item in enumerate(problem.evaluator.interactions) if index in (item.first, item.second)
        ]
        if not involved:
            result.append(index)
            continue
        path = np.repeat(agent.start[None], len(times), axis=0)
        at_rest = list(everyone)
        at_rest[index] = path
        evaluator = problem.evaluator
        margins = evaluator(at_rest)[1]
        met = [row for row, item in enumerate(evaluator.barriers) if index in (item.first, item.second)]
        if met and not float(margins[met].min()) > 0:
            continue  # the motion meets the parked agent: no bound on its forces, not idle
        step = 1e-6 * max(1.0, float(np.abs(path[0]).max()))
        largest = 0.0
        for direction in np.eye(agent.group.dimension):
            values = []
            for sign in (1.0, -1.0):
                moved = list(everyone)
                moved[index] = np.einsum(
                    "kij,jl->kil", path, np.asarray(batch(agent.group).exp((sign * step * direction)[None])[0])
                )
                values.append(problem.evaluator(moved)[0][involved].sum(axis=0))
            if not (np.all(np.isfinite(values[0])) and np.all(np.isfinite(values[1]))):
                largest = np.inf  # a barrier at its edge (φ → 0): no bound on the forces
                break
            largest = max(largest, float(np.max(np.abs(values[0] - values[1]))) / (2 * step))
        weakest = float(np.min(np.linalg.eigvalsh(agent.metric_matrix)))
        if largest**2 * horizon**3 / weakest <= IDLE_GAIN:
            result.append(index)
    return result


def _restricted(solution: Solution, positions: Sequence[int]) -> Solution:
    """``solution`` for the agents at ``positions`` only (a warm start for fewer agents)."""
    from dataclasses import replace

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


def _with_idle(problem, part, free, idle, given, times, stage, started) -> Solution:
    """The solution of ``free`` from the solve of its moving agents ``part`` (or none) and the
    idle agents held at rest (``given`` holds their paths and the other fixed agents')."""
    K = len(times) - 1
    h = times[1] - times[0]
    by_index = (
        {}
        if part is None
        else dict(zip([index for index in free if index not in idle], range(len(free)), strict=False))
    )
    configurations, controls, costates, energies = [], [], [], {}
    for index in free:
        agent = problem.agents[index]
        if index in idle:
            configurations.append(given[index])
            controls.append(np.zeros((K, agent.control_dimension)))
            costates.append(np.zeros((K, agent.group.dimension)))
            energies[agent.name] = 0.0
        else:
            position = by_index[index]
            configurations.append(part.configurations[position])
            controls.append(part.controls[position])
            costates.append(part.costates[position])
            energies[agent.name] = part.energies[agent.name]
    everyone = [given.get(index) for index in range(problem.size)]
    for index, path in zip(free, configurations, strict=True):
        everyone[index] = path
    interactions, _ = problem.interactions_with(free)
    potential = _trapezoid_potential(problem, interactions, everyone, times)
    status = Status.CONVERGED if part is None else part.status
    agents = [problem.agents[index] for index in free]
    pairs = sorted({(item.first, item.second) for item in interactions})
    stats = {} if part is None else dict(part.stats)
    stats["idle_agents"] = [problem.agents[index].name for index in idle]
    report = separation_report(problem, times, everyone, pairs)
    if part is None or "min_separation_along_motion" in stats:
        # Pairs without a moving agent rest between knots too: their knot figures are the motion's.
        along = dict(stats.get("min_separation_along_motion", {}))
        for label, entry in report.items():
            along.setdefault(label, entry)
        stats["min_separation_along_motion"] = along
    timings = {"build_s": 0.0, "solve_s": 0.0} if part is None else dict(part.timings)
    timings["total_s"] = time.perf_counter() - started
    return Solution(
        method=stage,
        agent_names=[agent.name for agent in agents],
        group_names=[agent.group.name for agent in agents],
        times=times,
        configurations=configurations,
        poses=poses_of(agents, configurations),
        control_times=times[:-1] + 0.5 * h,
        controls=controls,
        costate_times=times[1:],
        costates=costates,
        cost=float(sum(energies.values()) + potential),
        energies=energies,
        potential=potential,
        min_separation=report,
        status=status,
        message=status.message if part is None else part.message,
        iterations=0 if part is None else part.iterations,
        timings=timings,
        intervals=K,
        boundary_residual=0.0 if part is None else part.boundary_residual,
        barrier_multipliers=None,
        stats=stats,
    )


def _solve_moving(
    problem: FormationProblem,
    *,
    free: Sequence[int] | None = None,
    fixed_configurations: Sequence[np.ndarray] = (),
    intervals: int = 200,
    guess: Guess | None = None,
    warm_start: Solution | None = None,
    solver: str = "ipopt",
    tolerance: float = DEFAULT_TOLERANCE,
    max_iterations: int = 1000,
    callback: ProgressCallback | None = None,
    throw: bool = False,
    derivatives: str = "auto",
    pair_rows: str = "auto",
    solver_options: dict | None = None,
    stage: str = "direct",
    between_knots: bool = True,
) -> Solution:
    """:func:`solve_subset` with every agent of ``free`` in the NLP (its arguments checked there)."""
    if pair_rows not in ("auto", "all", "near"):
        raise ValueError(f"pair_rows: expected 'auto', 'all' or 'near', got {pair_rows!r}")
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, (int, np.integer)) or max_iterations < 0:
        raise ValueError(f"max_iterations: expected an integer >= 0, got {max_iterations!r}")
    free = tuple(range(problem.size)) if free is None else tuple(free)
    free_names = [problem.agents[index].name for index in free]
    if warm_start is not None and warm_start.agent_names != free_names:
        raise ValueError(
            f"warm_start: expected a solution for agents {free_names}, got one for {warm_start.agent_names}"
        )
    free_groups = [problem.agents[index].group.name for index in free]
    if warm_start is not None and list(warm_start.group_names) != free_groups:
        raise ValueError(
            f"warm_start: expected a solution on groups {free_groups}, got one on {list(warm_start.group_names)}"
        )
    if pair_rows == "auto":
        pair_rows = "all" if len(free) <= ALL_ROWS_AGENTS or solver != "ipopt" else "near"
    if derivatives == "auto":
        derivatives = "pairwise" if pair_rows == "near" else "structured"
    if pair_rows == "near" and derivatives != "pairwise":
        raise ValueError("pair_rows: 'near' needs derivatives='pairwise' (or 'auto')")
    started = time.perf_counter()
    intervals = int(intervals)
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
    fixed = tuple(index for index in range(problem.size) if index not in free)
    reference = (
        resample_configurations(layout.agents, warm_start, times)
        if warm_start is not None
        else list(guess.configurations)
    )
    selection = hessian = None
    if pair_rows == "near":
        from lieswarm.solvers.pairwise import near_entries

        starting = _merge(problem, free, reference, fixed, fixed_configurations)
        selection = near_entries(problem, free, starting, NEAR_FACTOR)
        if len(free) > EXACT_HESSIAN_AGENTS:
            hessian = _hessian_entries(problem, free, times, starting, fixed, fixed_configurations)
    rounds = 0
    total_built = 0.0
    iterations = 0
    while True:
        solution, built_time = _solve_once(
            problem,
            free,
            fixed_configurations,
            intervals,
            times,
            guess,
            warm_start,
            solver,
            tolerance,
            max_iterations,
            callback,
            derivatives,
            solver_options,
            stage,
            selection,
            hessian,
        )
        total_built += built_time
        iterations += solution.iterations
        if selection is None or not solution.converged or rounds >= 2:
            break
        from lieswarm.solvers.pairwise import near_entries

        everyone = _merge(problem, free, solution.configurations, fixed, fixed_configurations)
        close = near_entries(problem, free, everyone, NEAR_CHECK_FACTOR)
        if close <= selection:
            break
        # An unconstrained pair came close: give it (and its neighbours in time) rows and
        # re-solve from this solution.
        selection = selection | near_entries(problem, free, everyone, NEAR_FACTOR)
        if hessian is not None:
            hessian = hessian | near_entries(problem, free, everyone, HESSIAN_FACTOR)
        warm_start, guess = solution, None
        rounds += 1
    solution.iterations = iterations
    solution.timings["build_s"] = total_built
    solution.timings["total_s"] = time.perf_counter() - started
    solution.stats["pair_rows"] = (
        "all" if selection is None else f"near: {len(selection)} of {_entry_count(problem, free, intervals)} pair-knots"
    )
    solution.stats["pair_row_rounds"] = rounds + 1
    solution.stats["pair_hessian"] = (
        "all" if hessian is None else f"near: {len(hessian)} of {_entry_count(problem, free, intervals)} pair-knots"
    )
    if between_knots and solution.converged:
        _check_between_knots(problem, solution, free, fixed, fixed_configurations)
    return finish(solution, throw)


#: Samples per interval, besides the knots, for the check between knots.
BETWEEN_KNOTS_SAMPLES = 8


def _check_between_knots(problem, solution, free, fixed, fixed_configurations) -> None:
    """Fail ``solution`` (in place) if a pair comes inside its safety distance between two knots.

    The barrier and φ ≥ ε hold at the knots only. Along the motion itself, g_k exp(s h u_k) for
    0 < s < 1 (the given agents: geodesics between their knots), a pair can still pass through
    itself within one interval when a control is cheap enough for an agent to jump past another
    in one step. That is a collision of the motion, however good the knots look.
    """
    barriers = problem.interactions_with(free)[1]
    if not barriers:
        return
    times = solution.times
    h = times[1] - times[0]
    fractions = np.arange(1, BETWEEN_KNOTS_SAMPLES) / BETWEEN_KNOTS_SAMPLES
    count = len(times) - 1
    sampled: list = [None] * problem.size
    for position, index in enumerate(free):
        agent = problem.agents[index]
        twists = h * solution.controls[position] @ agent.actuation_matrix.T  # (K, n)
        steps = batch(agent.group).exp(np.repeat(twists, len(fractions), axis=0) * np.tile(fractions, count)[:, None])
        sampled[index] = np.einsum(
            "kij,kjl->kil", np.repeat(solution.configurations[position][:-1], len(fractions), axis=0), steps
        )
    for index, path in zip(fixed, fixed_configurations, strict=True):
        sampled[index] = batch(problem.agents[index].group).interpolate(
            np.repeat(path[:-1], len(fractions), axis=0),
            np.repeat(path[1:], len(fractions), axis=0),
            np.tile(fractions, count),
        )
    moments = np.repeat(times[:-1], len(fractions)) + np.tile(fractions, count) * h
    # The knots' report (summary.json's min_separation, as issue 3 defines it) and the motion's
    # own minimum over knots and these samples, which can be smaller.
    along = dict(solution.min_separation)
    for label, entry in separation_report(
        problem, moments, sampled, sorted({(item.first, item.second) for item in barriers})
    ).items():
        if label not in along or entry["distance"] < along[label]["distance"]:
            along[label] = entry
    solution.stats["min_separation_along_motion"] = along
    margins = _margins(problem, barriers, sampled)
    if not margins.size or float(margins.min()) > 0:
        return
    row, column = np.unravel_index(int(np.argmin(margins)), margins.shape)
    item = barriers[row]
    moment = float(moments[column])
    distance = problem.separation([path[column] for path in sampled], item.first, item.second)
    safety = float(getattr(item.potential, "safety_distance", 0.0))
    solution.status = Status.COLLIDES_BETWEEN_KNOTS
    solution.message = (
        f"{Status.COLLIDES_BETWEEN_KNOTS.message} (pair {problem.pair_label(item.first, item.second)} comes "
        f"{distance:.6g} apart at t = {moment:.4g}, inside its safety distance {safety:g})"
    )


def _entry_count(problem, free, intervals) -> int:
    return sum(1 for item in problem.interactions if item.first in free or item.second in free) * (intervals + 1)


def _hessian_entries(problem, free, times, starting, fixed, fixed_configurations) -> frozenset:
    """The pair-knots whose terms enter the Lagrangian Hessian of a large team: those of a
    collision barrier within :data:`HESSIAN_FACTOR` safety distances of each other in the starting
    trajectory or on the agents' geodesics (where the optimum's crowd forms when the start keeps
    agents apart), and every knot of any other interaction: only the barrier's curvature is
    known to fade with distance (as σ/r⁴); a spring's does not."""
    from lieswarm.guesses import geodesic_guess
    from lieswarm.solvers.pairwise import near_entries

    geodesics = geodesic_guess(problem, times).configurations
    straight = _merge(problem, free, [geodesics[index] for index in free], fixed, fixed_configurations)
    interactions, _ = problem.interactions_with(free)
    everywhere = {
        (number, knot)
        for number, item in enumerate(interactions)
        if not is_collision_barrier(item.potential)
        or not (
            problem.agents[item.first].group.position_dimension and problem.agents[item.second].group.position_dimension
        )
        for knot in range(len(times))
    }
    return (
        near_entries(problem, free, starting, HESSIAN_FACTOR)
        | near_entries(problem, free, straight, HESSIAN_FACTOR)
        | frozenset(everywhere)
    )


#: A team is solved in a frame centred on it when its centroid lies farther from the origin than
#: this many times its own extent: an IPOPT tolerance of 1e-10 is then below the rounding of
#: coordinates (a certified 4-unicycle crossing moved by (1e6, 1e6) stopped at the acceptable
#: level in another class).
LOCAL_FRAME_RATIO = 10.0


def local_frame(problem: FormationProblem) -> np.ndarray | None:
    """The translation ``(N, N)`` to the team's centroid (of starts and goals), when every agent
    is on the same affine group (SE(2) or SE(3)), every interaction is a collision barrier (a
    function of relative positions only; a user's potential may depend on where the team is),
    and the centroid lies more than :data:`LOCAL_FRAME_RATIO` times the team's extent (at least
    1) from the origin; else None."""
    from lieswarm.groups import SE2, SE3

    kinds = {type(agent.group) for agent in problem.agents}
    if len(kinds) != 1 or kinds.pop() not in (SE2, SE3):
        return None
    if not all(is_collision_barrier(item.potential) for item in problem.interactions):
        return None
    points = np.array([agent.position(g) for agent in problem.agents for g in (agent.start, agent.goal)])
    centroid = points.mean(axis=0)
    extent = max(float(np.max(np.linalg.norm(points - centroid, axis=1))), 1.0)
    if not np.linalg.norm(centroid) > LOCAL_FRAME_RATIO * extent:
        return None
    frame = np.eye(problem.agents[0].group.matrix_size)
    frame[:-1, -1] = centroid
    return frame


def _solve_once(
    problem,
    free,
    fixed_configurations,
    intervals,
    times,
    guess,
    warm_start,
    solver,
    tolerance,
    max_iterations,
    callback,
    derivatives,
    solver_options,
    stage,
    selection,
    hessian=None,
) -> tuple[Solution, float]:
    started = time.perf_counter()
    warm = warm_start is not None and solver == "ipopt"
    transcription, built = transcription_for(
        problem,
        intervals,
        solver,
        derivatives=derivatives,
        tolerance=tolerance,
        max_iterations=max_iterations,
        warm=warm,
        solver_options=solver_options,
        free=free,
        row_selection=selection,
        selection=hessian,
    )
    bound = transcription.bind(problem)
    layout = bound.layout
    agents = layout.agents
    h = problem.horizon / intervals
    midpoints = times[:-1] + 0.5 * h

    lam_g0 = np.zeros(transcription.constraint_count)
    if warm_start is not None:
        configurations = resample_configurations(agents, warm_start, times)
        controls = [_interpolate_rows(warm_start.control_times, u, midpoints) for u in warm_start.controls]
        description = f"warm start ({warm_start.method}, K={warm_start.intervals})"
    else:
        configurations = list(guess.configurations)
        controls = controls_from_configurations(agents, configurations, h)
        description = guess.description

    everyone = _merge(problem, free, configurations, transcription.fixed, fixed_configurations)
    margins = _margins(problem, bound.all_barriers, everyone)
    if _collides(margins):
        # A coarser solution can pass closer than d between its knots, where its barrier is
        # not evaluated, and a guess on a fine grid can meet where its planner's clearance
        # did not look: push those pairs apart on this grid, keeping their sides.
        repaired = separate_paths(problem, everyone, times, movable=free)
        if repaired is not None:
            configurations = [repaired[index] for index in free]
            everyone = _merge(problem, free, configurations, transcription.fixed, fixed_configurations)
            margins = _margins(problem, bound.all_barriers, everyone)
            description += ", pairs pushed apart between its knots"
    if _collides(margins):
        solution = _assemble(
            problem,
            bound,
            times,
            configurations,
            controls,
            [np.zeros((intervals, agent.group.dimension)) for agent in agents],
            None,
            float("nan"),
            Status.GUESS_COLLIDES,
            0,
            {"build_s": 0.0, "solve_s": 0.0, "total_s": 0.0},
            {"guess": description},
            fixed_configurations,
            stage,
        )
        return solution, 0.0

    # The NLP is solved in a frame centred on the team when the team sits far from the origin
    # (left translations leave costs, controls, costates and multipliers unchanged).
    frame = local_frame(problem)
    local_problem, local_fixed, local_paths = problem, list(fixed_configurations), configurations
    if frame is not None:
        inverse = np.linalg.inv(frame)
        local_problem = problem.transformed(inverse)
        local_fixed = [inverse @ np.asarray(path) for path in fixed_configurations]
        local_paths = [inverse @ np.asarray(path) for path in configurations]
    states = layout.stack_paths(local_paths)
    w0 = transcription.pack(states, np.concatenate(controls, axis=1))
    if warm_start is not None:
        costates = [_interpolate_rows(warm_start.costate_times, mu, times[1:]) for mu in warm_start.costates]
        forces = _knot_forces(transcription, local_problem, states, local_fixed)
        offsets = np.cumsum([0] + [agent.group.dimension for agent in agents])
        costates = [mu - 0.5 * h * forces[1:, offsets[i] : offsets[i + 1]] for i, mu in enumerate(costates)]
        gap_multipliers = _costate_to_multipliers(layout, states[1:], costates)
        barrier_multipliers = np.zeros((intervals, transcription.nb))
        if warm_start.barrier_multipliers is not None and transcription.nb == warm_start.barrier_multipliers.shape[0]:
            scale = h / (warm_start.times[1] - warm_start.times[0])
            old = warm_start.barrier_multipliers.T  # (M_old, n_barrier) at knots
            barrier_multipliers = _interpolate_rows(warm_start.times, old, times[1:]) * scale
        lam_g0 = transcription.join_multipliers(gap_multipliers, barrier_multipliers)

    lbx, ubx, lbg, ubg = transcription.bounds(local_problem)
    progress = transcription._progress
    progress.target, progress.bounds, progress.iteration, progress.stage = callback, (lbg, ubg), 0, stage
    solve_started = time.perf_counter()
    limit = _TIME_LIMIT.get()
    progress.deadline = None if limit is None else solve_started + limit
    try:
        result = transcription.nlp(
            x0=w0,
            p=transcription.parameters(local_problem, local_fixed),
            lbx=lbx,
            ubx=ubx,
            lbg=lbg,
            ubg=ubg,
            lam_g0=lam_g0,
        )
    finally:
        progress.target, progress.deadline = None, None
        # Taken in any case: an error left set would be raised by the next solve.
        error, progress.error = progress.error, None
    if error is not None:
        raise error
    solve_time = time.perf_counter() - solve_started
    stats = transcription.nlp.stats()
    return_status = stats.get("return_status", "unknown")
    status = _IPOPT_STATUS.get(return_status, Status.NUMERICAL_ERROR)
    fatrop_stalled = False
    if solver == "fatrop":
        # FATROP reports 0 (converged) or 1 for both its iteration limit and a line search that
        # found no acceptable step (it has no restoration phase): the count tells them apart.
        limit = int((solver_options or {}).get("max_iter", max_iterations))
        if stats.get("success", False):
            status = Status.CONVERGED
        elif int(stats.get("iter_count", 0)) >= limit:
            status = Status.ITERATION_LIMIT
        else:
            status, fatrop_stalled = Status.NUMERICAL_ERROR, True

    states, stacked_controls = transcription.unpack(np.asarray(result["x"]).ravel())
    gap_multipliers, barrier_multipliers = transcription.split_multipliers(np.asarray(result["lam_g"]).ravel())
    configurations = layout.unstack_paths(states)
    if frame is not None:
        configurations = [frame @ path for path in configurations]
    controls = [stacked_controls[:, layout.control_slices[i]] for i in range(len(agents))]
    solution = _assemble(
        problem,
        bound,
        times,
        configurations,
        controls,
        _multipliers_to_costate(
            layout, states, gap_multipliers, _knot_forces(transcription, local_problem, states, local_fixed), h
        ),
        barrier_multipliers,
        float(result["f"]),
        status,
        int(stats.get("iter_count", 0)),
        {
            "build_s": transcription.build_time if built else 0.0,
            "solve_s": solve_time,
            "total_s": time.perf_counter() - started,
        },
        {
            "nlp_solver": solver,
            "return_status": str(return_status),
            "guess": description,
            "built": built,
            "variables": transcription.variable_count,
            "constraints": transcription.constraint_count,
        },
        fixed_configurations,
        stage,
    )
    if fatrop_stalled:
        solution.message = (
            f"FATROP's line search found no acceptable step after {solution.iterations} iterations, and FATROP "
            "has no restoration phase; near an optimum this is usually its stopping tolerance: try "
            "tolerance=1e-8 (--tolerance 1e-8), or solver='ipopt'"
        )
    return solution, (transcription.build_time if built else 0.0)


def tunnelling_grid(problem: FormationProblem, per_interval: float = 1.0) -> int:
    """The fewest intervals for which no pair moves more than ``per_interval`` safety distances
    relative to each other per interval along the geodesics.

    The barrier acts at the knots only; to swap sides between two knots a pair would have to
    move at least 2d relative to each other in one interval, so a grid this fine (``per_interval
    < 2``, with room for motion faster than the geodesics') cannot let agents pass through each
    other.
    """
    times = np.linspace(0.0, problem.horizon, 65)
    positions = positions_of_geodesics(problem, times)
    needed = 0
    for item in problem.barrier_interactions:
        first, second = positions[item.first], positions[item.second]
        if first is None or second is None:
            continue
        relative = np.linalg.norm(np.diff(second - first, axis=0), axis=1).sum()
        distance = float(getattr(item.potential, "safety_distance", 1.0))
        needed = max(needed, int(np.ceil(relative / (per_interval * distance))))
    return needed


#: Mesh sequencing's coarse grid lets a pair move up to this many safety distances relative to
#: each other per interval (along the geodesics): below the 2 d that passing through each other
#: between two knots takes, with a third to spare for faster motion. Between its knots a pair may
#: still pass closer than d; the warm start on the fine grid pushes such pairs apart
#: (:func:`lieswarm.guesses.separate_paths`). At 1 d (the previous choice) the 25-agent circle
#: swap took 74 coarse iterations on 60 intervals against 35 on 40, and the 30-agent one had no
#: coarse grid at all (benchmarks/RESULTS.md).
COARSE_RELATIVE_MOTION = 1.5


def _coarse_grid(problem: FormationProblem, intervals: int) -> int:
    """The coarse grid of mesh sequencing (see :func:`solve`), 0 for none."""
    coarse = max(intervals // 4, tunnelling_grid(problem, COARSE_RELATIVE_MOTION), 10)
    return coarse if coarse <= (2 * intervals) // 3 else 0


def _sequenced(coarse_intervals: int, intervals: int, solver: str, warm_start) -> bool:
    return bool(coarse_intervals) and warm_start is None and solver == "ipopt" and 2 <= coarse_intervals < intervals


def starting_grid(problem: FormationProblem, intervals: int, solver: str = "ipopt") -> int:
    """The grid a cold :func:`solve` on ``intervals`` starts on: its mesh sequencing's coarse
    grid, or ``intervals`` itself. Its default guess is built on that grid."""
    coarse = _coarse_grid(problem, intervals) if intervals >= 40 else 0
    return coarse if _sequenced(coarse, intervals, solver, None) else intervals


def positions_of_geodesics(problem: FormationProblem, times: np.ndarray):
    from lieswarm.guesses import geodesic_guess, positions_of

    return positions_of(problem, geodesic_guess(problem, times).configurations)


def _knot_forces(transcription, problem, states: np.ndarray, fixed_configurations) -> np.ndarray:
    """``F`` of every free agent at every knot, ``(K+1, sum n_i)``."""
    parameters = transcription.parameters(problem, fixed_configurations)
    global_parameters = parameters[: transcription.global_parameter_count]
    count = states.shape[0]
    fixed = parameters[transcription.global_parameter_count :].reshape(count, transcription.n_fixed).T
    mapped = transcription.force_function.map(count, "serial")
    return np.asarray(mapped(states.T, global_parameters, fixed)).T


def resample_guess(problem: FormationProblem, guess: Guess, intervals: int) -> Guess:
    """``guess`` taken onto ``intervals`` equal intervals (interpolated on each group)."""
    times_old = np.linspace(0.0, problem.horizon, guess.configurations[0].shape[0])
    times_new = np.linspace(0.0, problem.horizon, intervals + 1)
    configurations = [
        _interpolate_configurations(agent.group, times_old, path, times_new)
        for agent, path in zip(problem.agents, guess.configurations, strict=True)
    ]
    return Guess(configurations, guess.description)


def _merge(problem, free, free_configurations, fixed, fixed_configurations) -> list[np.ndarray]:
    """Configurations of every agent (in problem order) from the free and fixed parts."""
    merged: list = [None] * problem.size
    for index, path in zip(free, free_configurations, strict=True):
        merged[index] = path
    for index, path in zip(fixed, fixed_configurations, strict=True):
        merged[index] = path
    return merged


def _collides(margins: np.ndarray) -> bool:
    """Whether some pair is inside its safety distance (φ <= 0) at an inner knot."""
    inner = margins[:, 1:-1]
    return bool(inner.size) and float(inner.min()) <= 0


def _margins(problem, barriers, configurations) -> np.ndarray:
    """``φ`` ``(n_barrier, M)`` of the given barrier interactions along trajectories."""
    wanted = {id(item) for item in barriers}
    margins = problem.evaluator(configurations)[1]
    rows = [row for row, item in enumerate(problem.evaluator.barriers) if id(item) in wanted]
    return margins[rows]


def _assemble(
    problem,
    bound,
    times,
    configurations,
    controls,
    costates,
    barrier_multipliers,
    cost,
    status,
    iterations,
    timings,
    stats,
    fixed_configurations,
    stage,
) -> Solution:
    h = times[1] - times[0]
    agents = bound.layout.agents
    everyone = _merge(problem, bound.free, configurations, bound.fixed, fixed_configurations)
    energies = {
        agent.name: float(h * agent.energies(control).sum()) for agent, control in zip(agents, controls, strict=True)
    }
    potential = _trapezoid_potential(problem, bound.interactions, everyone, times)
    residual = max(boundary_residual_of(agents, configurations), _dynamics_gap(agents, configurations, controls, h))
    message = status.message
    if status is Status.CONVERGED:
        margins = _margins(problem, bound.all_barriers, everyone)
        problems = []
        if not np.isfinite(cost):
            problems.append("the cost is not finite")
        if margins.size and float(margins.min()) <= 0:
            problems.append("a pair is closer than its safety distance at a knot")
        # IPOPT's tol bounds the scaled constraint violation; 1e3 of slack covers the scaling.
        if residual > 1e3 * max(bound.tolerance, 1e-9):
            problems.append(f"constraint residual {residual:.1e} is too large")
        if problems:
            status = Status.NUMERICAL_ERROR
            message = status.message + " (" + "; ".join(problems) + ")"
    knots_multipliers = None
    if barrier_multipliers is not None and barrier_multipliers.size:
        knots_multipliers = np.vstack([np.zeros((1, barrier_multipliers.shape[1])), barrier_multipliers]).T
    pairs = sorted({(item.first, item.second) for item in bound.interactions})
    stats = dict(stats)
    stats.update(safety_stats(problem, bound.all_barriers))
    return Solution(
        method=stage,
        agent_names=[agent.name for agent in agents],
        group_names=[agent.group.name for agent in agents],
        times=times,
        configurations=configurations,
        poses=poses_of(agents, configurations),
        control_times=times[:-1] + 0.5 * h,
        controls=controls,
        costate_times=times[1:],
        costates=costates,
        cost=cost,
        energies=energies,
        potential=potential,
        min_separation=separation_report(problem, times, everyone, pairs),
        status=status,
        message=message,
        iterations=iterations,
        timings=timings,
        intervals=len(times) - 1,
        boundary_residual=residual,
        barrier_multipliers=knots_multipliers,
        stats=stats,
    )


def _trapezoid_potential(problem, interactions, everyone, times) -> float:
    """The trapezoid rule on the knots of the potential of ``interactions`` (the NLP's own)."""
    values, _ = problem.evaluator(everyone)
    wanted = {id(item) for item in interactions}
    rows = [row for row, item in enumerate(problem.evaluator.interactions) if id(item) in wanted]
    potentials = values[rows].sum(axis=0) if rows else np.zeros(len(times))
    h = times[1] - times[0]
    return float(h * (potentials.sum() - 0.5 * potentials[0] - 0.5 * potentials[-1]))


def _dynamics_gap(agents, configurations, controls, h) -> float:
    """Largest entry of ``g_k exp(h u_k) - g_{k+1}`` over the knots."""
    worst = 0.0
    for agent, path, control in zip(agents, configurations, controls, strict=True):
        steps = batch(agent.group).exp(h * control @ agent.actuation_matrix.T)
        predicted = np.einsum("kij,kjl->kil", path[:-1], steps)
        worst = max(worst, float(np.abs(predicted - path[1:]).max()))
    return worst
