"""The exact Lie-group transcription of the direct method (theory §8), as a sparse NLP.

With ``K`` intervals of steps ``h_k`` (``h = T/K``, or the graded grid of
:func:`~lieswarm.solvers.common.knot_fractions`):

* configurations ``g_k`` at the knots and constant controls ``u_k`` on the intervals;
* the exact update ``g_{k+1} = g_k exp(h_k u_k)`` (closed-form exp), as equality constraints;
* cost ``sum_k h_k C(u_k)`` plus the trapezoid rule on the pair potentials and the obstacle
  potentials (theory §9) at the knots;
* ``g_0`` fixed, ``log(g_goal^{-1} g_K) = 0`` (one equation per degree of freedom);
* ``φ_ij ≥ ε`` and ``ψ_io ≥ ε`` at every free knot, alongside the barrier, whose value is +inf
  outside ``φ > 0`` so that IPOPT's line search never accepts a point outside the domain.

:class:`Transcription` holds what every transcription shares (decision vector, parameter
vector, the numbers in and out); :class:`DirectTranscription` builds the NLP from one SX stage
function, mapped over the knots, and assembled in MX with variables and constraints in stage
order ``[x_0, u_0, x_1, u_1, ..., x_K]`` (what FATROP's structure detection needs). The mapped
pair transcription is :class:`lieswarm.solvers.nlp.pairwise.PairwiseTranscription`.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Callable, Hashable, Sequence

import casadi
import numpy as np

from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.forces import left_trivialised_force
from lieswarm.numerics.layout import StateLayout
from lieswarm.solvers.common import DEFAULT_SOLVER, check_grid_and_solver, knot_fractions
from lieswarm.solvers.nlp.progress import Progress
from lieswarm.solvers.nlp.settings import FATROP, IPOPT, NlpSettings, build_nlp

__all__ = [
    "CACHE_SIZE",
    "MARGIN_FLOOR",
    "Bound",
    "DirectTranscription",
    "Transcription",
    "Triplets",
    "ccs",
    "clear_stages",
    "remember",
    "shared_stages",
]

# φ ≥ MARGIN_FLOOR · d² (ψ ≥ MARGIN_FLOOR · r² for an obstacle) at every free knot. The barrier
# σ/(2φ) keeps optimal solutions far from this floor; it only guards iterates. 1e-6 d² is a
# separation of d(1 + 5e-7).
MARGIN_FLOOR = 1e-6

#: Built transcriptions, and stage functions, kept per cache (least recently used dropped).
CACHE_SIZE = 8

#: Stage functions and their derivatives per structure, shared by the transcriptions of all grids.
_STAGES: OrderedDict[Hashable, dict] = OrderedDict()


def remember(cache: OrderedDict, key: Hashable, build: Callable[[], object]) -> tuple[object, bool]:
    """``cache[key]``, made by ``build()`` on first use, and whether it was; the cache keeps the
    :data:`CACHE_SIZE` most recently used entries."""
    built = key not in cache
    if built:
        cache[key] = build()
        while len(cache) > CACHE_SIZE:
            cache.popitem(last=False)
    cache.move_to_end(key)
    return cache[key], built


def shared_stages(key: Hashable, build: Callable[[], tuple]) -> dict:
    """The cached entry of one structure's stage functions (``build()`` on first use); the
    entry is a dict, so that derived pieces (stage derivatives) can be cached in it too."""
    return remember(_STAGES, key, lambda: {"functions": build()})[0]


def clear_stages() -> None:
    """Forget every cached stage function."""
    _STAGES.clear()


def ccs(rows: np.ndarray, columns: np.ndarray, row_count: int, column_count: int):
    """CasADi sparsity of the triplets, and the order that sorts them into CCS (column-major)."""
    order = np.lexsort((rows, columns))
    sorted_rows, sorted_columns = rows[order], columns[order]
    if np.any((np.diff(sorted_columns) == 0) & (np.diff(sorted_rows) == 0)):
        raise RuntimeError("internal error: duplicate entries in an assembled derivative")
    column_pointers = np.searchsorted(sorted_columns, np.arange(column_count + 1)).tolist()
    sparsity = casadi.Sparsity(row_count, column_count, column_pointers, sorted_rows.tolist())
    return sparsity, order


def triplets(sparsity: casadi.Sparsity) -> tuple[np.ndarray, np.ndarray]:
    """Row and column indices ``(nnz,)`` of a sparsity's nonzeros, in CasADi's order."""
    rows, columns = sparsity.get_triplet()
    return np.array(rows, dtype=int), np.array(columns, dtype=int)


class Triplets:
    """A sparse MX matrix gathered block by block: each block's nonzeros and their indices."""

    def __init__(self):
        self.rows: list[np.ndarray] = []
        self.columns: list[np.ndarray] = []
        self.pieces: list = []

    def add(self, values_nz, sparsity: casadi.Sparsity, row_offsets, column_offsets, sign: float = 1.0) -> None:
        """Copies of one block pattern at ``(row_offsets[i], column_offsets[i])``, their nonzeros
        ``values_nz`` (copy after copy) times ``sign``."""
        block_rows, block_columns = triplets(sparsity)
        for row_offset, column_offset in zip(row_offsets, column_offsets, strict=True):
            self.rows.append(block_rows + row_offset)
            self.columns.append(block_columns + column_offset)
        self.pieces.append(sign * casadi.vec(values_nz))

    def add_entries(self, rows: np.ndarray, columns: np.ndarray, values) -> None:
        """Nonzeros ``values`` at the given global ``rows`` and ``columns``."""
        self.rows.append(rows)
        self.columns.append(columns)
        self.pieces.append(values)

    def matrix(self, row_count: int, column_count: int):
        """The ``(row_count, column_count)`` MX matrix (no entry may repeat)."""
        sparsity, order = ccs(np.concatenate(self.rows), np.concatenate(self.columns), row_count, column_count)
        return casadi.MX(sparsity, casadi.vertcat(*self.pieces)[order.tolist()])


# --- symbolic pieces shared by the transcriptions ------------------------------------------------
def dynamics(layout: StateLayout, free_configurations: Sequence, u, h):
    """The exact update ``q(g_k exp(h u_k))`` of the free agents ``(nx,)`` and ``C(u_k)``, from
    ``free_configurations = layout.matrices(x_k)``."""
    next_coordinates = []
    kinetic = 0
    for index, agent in enumerate(layout.agents):
        controls = layout.controls(index, u)
        step = agent.group.exp(h * agent.algebra_element(controls))
        next_coordinates.append(layout.coordinates(index, casadi.mtimes(free_configurations[index], step)))
        kinetic = kinetic + agent.energy(controls)
    return casadi.vertcat(*next_coordinates), kinetic


def goal_residual(layout: StateLayout, free_configurations: Sequence, goal_state):
    """``log(g_goal^{-1} g_K)`` of every free agent, stacked."""
    goal_configurations = layout.matrices(goal_state)
    residuals = [
        agent.group.log(agent.group.between(goal_configurations[index], free_configurations[index]))
        for index, agent in enumerate(layout.agents)
    ]
    return casadi.vertcat(*residuals)


def knot_force_function(layout: StateLayout, x, p, fixed_state, free_configurations: Sequence, total):
    """``F_i`` (:func:`~lieswarm.numerics.forces.left_trivialised_force`) of every free agent at a
    knot, as a function of ``(x, p, fixed)``: for the costate estimate of theory §8."""
    forces = [
        left_trivialised_force(
            casadi.gradient(total, x[layout.state_slices[index]]), free_configurations[index], agent.group
        )
        for index, agent in enumerate(layout.agents)
    ]
    return casadi.Function("knot_forces", [x, p, fixed_state], [casadi.vertcat(*forces)])


class Transcription:
    """What every transcription of one problem structure and grid shares.

    Parameters
    ----------
    problem
        Any problem with this structure; boundary values, ``T`` and potential parameters are
        NLP parameters, set per solve.
    intervals
        ``K``.
    tolerance
        The NLP solver's tolerance (kept to judge the constraint residual).
    free
        The agents in the NLP (default: all); the others are given motions, NLP parameters.
    constrained
        Positions, among the free agents' barrier terms (pairs, then obstacle terms), of those
        that also get the inequality ``φ ≥ ε`` (default: all).
    grading
        The grid (:func:`~lieswarm.solvers.common.knot_fractions`; 0: uniform). Its steps are
        ``h_k = h s_k`` with ``h = T/K`` the parameter and the scales ``s_k`` ``(K,)`` fixed here.

    Notes
    -----
    Decision vector ``w = [z_0, ..., z_{K-1}, x_K]`` with ``z_k = (x_k, u_k)``. Parameters
    ``p = [h, goal coordinates, potential parameters, margin floors, start coordinates,
    fixed agents' coordinates at the knots (column-major, n_fixed × (K+1))]``.
    """

    #: Whether ``x_0 = start`` is a constraint row (FATROP) rather than a bound.
    start_as_constraint = False

    def __init__(
        self,
        problem: FormationProblem,
        intervals: int,
        *,
        tolerance: float,
        free: Sequence[int] | None = None,
        constrained: Sequence[int] | None = None,
        grading: float = 0.0,
    ):
        self.intervals = K = intervals
        self.tolerance = tolerance
        self.grading = float(grading)
        # Exact ones on the uniform grid (not the rounded steps of a linspace).
        self.scales = np.diff(knot_fractions(K, grading)) * K if grading else np.ones(K)
        self.free = tuple(range(problem.size)) if free is None else tuple(free)
        self.fixed = problem.others(self.free)
        self.layout = layout = StateLayout(problem, self.free)
        self.fixed_layout = StateLayout(problem, self.fixed)
        self.interactions = problem.interactions_with(self.free)[0]
        self.terms, all_barriers = problem.potential_terms_with(self.free)
        self.constrained = tuple(range(len(all_barriers))) if constrained is None else tuple(constrained)
        self.barriers = tuple(all_barriers[index] for index in self.constrained)
        self.all_barriers = all_barriers
        self.n_fixed = self.fixed_layout.state_size
        self.nx = nx = layout.state_size
        self.nu = nu = layout.control_size
        self.nz = nz = nx + nu
        self.nb = nb = len(self.barriers)
        self.n_potential_parameters = int(sum(len(item.potential.parameter_fields) for item in self.terms))
        self.global_parameter_count = 1 + nx + self.n_potential_parameters + nb + nx
        self.parameter_count = self.global_parameter_count + self.n_fixed * (K + 1)
        self.variable_count = K * nz + nx

    def symbols(self):
        """SX symbols of one knot: ``z = (x, u)``, its parts, the global parameters ``p``
        (with ``h`` and the goal coordinates), and the fixed agents' coordinates."""
        nx = self.nx
        z = casadi.SX.sym("z", nx + self.nu)
        p = casadi.SX.sym("p", self.global_parameter_count)
        fixed_state = casadi.SX.sym("fixed", self.n_fixed)
        return z, z[:nx], z[nx:], p, fixed_state

    def configurations_of(self, problem: FormationProblem, free_configurations: Sequence, fixed_state) -> list:
        """Every agent's configuration (problem order) from the free ones and ``fixed_state``."""
        configurations: list = [None] * problem.size
        for position, index in enumerate(self.free):
            configurations[index] = free_configurations[position]
        for position, matrix in enumerate(self.fixed_layout.matrices(fixed_state)):
            configurations[self.fixed[position]] = matrix
        return configurations

    def substituted_potentials(self, p) -> list:
        """The potentials of :attr:`terms` with their parameters read from the global parameters ``p``."""
        offset = 1 + self.nx
        potential_parameters = p[offset : offset + self.n_potential_parameters]
        potentials = []
        cursor = 0
        for item in self.terms:
            count = len(item.potential.parameter_fields)
            potentials.append(item.potential.substitute([potential_parameters[cursor + k] for k in range(count)]))
            cursor += count
        return potentials

    def nlp_options(self) -> dict:
        """CasADi ``nlpsol`` options every transcription sets (and its :class:`Progress`)."""
        self.progress = Progress(self.variable_count, self.constraint_count, self.parameter_count)
        return {"print_time": False, "show_eval_warnings": False, "iteration_callback": self.progress}

    # --- layout helpers -------------------------------------------------------------------------
    def split(self, w):
        """The stage columns ``(nz, K)`` and ``x_K`` of a decision vector."""
        K, nz = self.intervals, self.nz
        return casadi.reshape(w[: K * nz], nz, K), w[K * nz :]

    def split_parameters(self, p):
        """Global parameters, fixed coordinates at knots 0..K-1 (n_fixed × K) and at K."""
        K, count = self.intervals, self.global_parameter_count
        fixed = casadi.reshape(p[count:], self.n_fixed, K + 1)
        return p[:count], fixed[:, :K], fixed[:, K]

    # --- numbers in and out -------------------------------------------------------------------------
    def bind(self, problem: FormationProblem) -> Bound:
        """The problem-specific view (agents, interactions) of a transcription built for its structure."""
        return Bound(self, problem)

    def parameters(self, problem: FormationProblem, fixed_configurations: Sequence[np.ndarray] = ()) -> np.ndarray:
        """The NLP parameters; ``fixed_configurations`` holds ``(K+1, N, N)`` per fixed agent.

        Everything comes from ``problem``: a cached transcription serves every problem with
        the same structure, whatever its boundary values, horizon and potential parameters.
        """
        bound = self.bind(problem)
        layout = bound.layout
        h = problem.horizon / self.intervals
        goal = layout.stack_states([agent.goal for agent in layout.agents])
        floors = [MARGIN_FLOOR * item.length_scale**2 for item in bound.barriers]
        start = layout.stack_states([agent.start for agent in layout.agents])
        potential_parameters = [item.potential.parameters() for item in bound.terms]
        pieces = [[h], goal, *potential_parameters, floors, start]
        if self.fixed:
            if len(fixed_configurations) != len(self.fixed):
                raise ValueError(f"fixed_configurations: expected {len(self.fixed)} trajectories")
            fixed = bound.fixed_layout.stack_paths(fixed_configurations)
            pieces.append(fixed.ravel())  # row k holds knot k: column-major (n_fixed × (K+1))
        return np.concatenate([np.asarray(piece, dtype=float).ravel() for piece in pieces])

    def variable_bounds(self, problem: FormationProblem) -> tuple[np.ndarray, np.ndarray]:
        """Free decision variables, except the first knot's states fixed to the starts (unless
        the start is a constraint row)."""
        lbx = np.full(self.variable_count, -np.inf)
        ubx = np.full(self.variable_count, np.inf)
        if not self.start_as_constraint:
            layout = self.bind(problem).layout
            start = layout.stack_states([agent.start for agent in layout.agents])
            lbx[: self.nx] = start
            ubx[: self.nx] = start
        return lbx, ubx

    def pack(self, states: np.ndarray, controls: np.ndarray) -> np.ndarray:
        """Decision vector from states ``(K+1, nx)`` and controls ``(K, nu)``."""
        K = self.intervals
        head = np.concatenate([states[:K], controls], axis=1).ravel()
        return np.concatenate([head, states[K]])

    def unpack(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States ``(K+1, nx)`` and controls ``(K, nu)`` of a decision vector."""
        K, nx, nz = self.intervals, self.nx, self.nz
        head = w[: K * nz].reshape(K, nz)
        states = np.vstack([head[:, :nx], w[K * nz :][None, :]])
        return states, head[:, nx:]

    def knot_forces(
        self, problem: FormationProblem, states: np.ndarray, fixed_configurations: Sequence[np.ndarray]
    ) -> np.ndarray:
        """``F`` of every free agent at every knot, ``(K+1, sum n_i)``, from states ``(K+1, nx)``."""
        parameters = self.parameters(problem, fixed_configurations)
        global_parameters = parameters[: self.global_parameter_count]
        count = states.shape[0]
        fixed = parameters[self.global_parameter_count :].reshape(count, self.n_fixed).T
        mapped = self.force_function.map(count, "serial")
        return np.asarray(mapped(states.T, global_parameters, fixed)).T


class Bound:
    """A transcription's structure with one problem's agents and potential terms."""

    def __init__(self, transcription: Transcription, problem: FormationProblem):
        self.problem = problem
        self.free = transcription.free
        self.fixed = transcription.fixed
        self.layout = StateLayout(problem, transcription.free)
        self.fixed_layout = StateLayout(problem, transcription.fixed)
        self.interactions = problem.interactions_with(self.free)[0]
        self.terms, all_barriers = problem.potential_terms_with(self.free)
        self.barriers = tuple(all_barriers[index] for index in transcription.constrained)
        self.all_barriers = all_barriers
        self.nb = transcription.nb
        self.tolerance = transcription.tolerance


class DirectTranscription(Transcription):
    """The built NLP for one problem structure and grid, from one stage function (the solver's workspace).

    Parameters
    ----------
    problem, intervals, free, constrained
        As for :class:`Transcription`.
    solver
        ``"ipopt"`` or ``"fatrop"``.
    derivatives
        ``"structured"`` (default): the gradient, constraint Jacobian and Lagrangian Hessian
        are assembled from per-stage SX derivatives mapped over the knots (exact, and cheap
        to build because the stage structure is known: the Hessian is block diagonal in
        ``(x_k, u_k)``). ``"automatic"``: CasADi derives them from the whole expanded NLP.
    settings
        The NLP solver's settings (default: :class:`~lieswarm.solvers.nlp.settings.NlpSettings()`).

    Notes
    -----
    Constraint rows: ``[gap_0; start]`` (start rows only for FATROP), then ``[gap_k; φ(x_k) - ε]``
    (``φ`` stacks the pairs' margins, then the obstacles' ``ψ``)
    for ``k = 1..K-1``, then ``[φ(x_K) - ε; log(g_goal^{-1} g_K)]``, where
    ``gap_k = x_{k+1} - F(x_k, u_k)``.
    """

    def __init__(
        self,
        problem: FormationProblem,
        intervals: int,
        solver: str = DEFAULT_SOLVER,
        *,
        derivatives: str = "structured",
        settings: NlpSettings | None = None,
        free: Sequence[int] | None = None,
        constrained: Sequence[int] | None = None,
        grading: float = 0.0,
    ):
        settings = NlpSettings() if settings is None else settings
        check_grid_and_solver(intervals, solver, settings.tolerance)
        if derivatives not in ("structured", "automatic"):
            raise ValueError(f"derivatives: expected 'structured' or 'automatic', got {derivatives!r}")
        started = time.perf_counter()
        super().__init__(
            problem, intervals, tolerance=settings.tolerance, free=free, constrained=constrained, grading=grading
        )
        K, nx, nb = intervals, self.nx, self.nb
        self.solver_name = solver
        self.start_as_constraint = solver == FATROP
        self._first_rows = nx * (2 if self.start_as_constraint else 1)
        self._row_block = nx + nb

        # The stage functions and their derivatives do not depend on K (h is a parameter):
        # the transcriptions of one structure on several grids (mesh sequencing, 2K) share them.
        self._stage_key = (problem.structure_key(), self.free, self.constrained, self.global_parameter_count)
        self._stages = shared_stages(self._stage_key, lambda: self._stage_functions(problem))
        stage, terminal, self.force_function = self._stages["functions"]
        self.stage_function = stage
        self.residual_size = int(terminal.size1_out(2))
        self.constraint_count = self._first_rows + (K - 1) * self._row_block + nb + self.residual_size

        w = casadi.MX.sym("w", self.variable_count)
        p = casadi.MX.sym("p", self.parameter_count)
        Z, state_last = self.split(w)
        pg, fixed_head, fixed_last = self.split_parameters(p)
        predicted, costs, margins = stage.map(K, "serial")(Z, self._weights(), self._scales(), pg, fixed_head)
        terminal_cost, terminal_margin, residual = terminal(state_last, self._terminal_weight(), pg, fixed_last)
        g = self._stacked_constraints(Z, state_last, p, predicted, margins, terminal_margin, residual)
        f = casadi.sum2(costs) + terminal_cost

        options = self.nlp_options()
        if derivatives == "automatic":
            options["expand"] = True
        elif solver == IPOPT:
            options.update(self._structured_derivatives(stage, terminal))
        # Otherwise FATROP's plugin derives its own functions from the MX graph of mapped stages.
        if solver == IPOPT:
            options[IPOPT] = settings.options_for(IPOPT)
        else:
            equality = [True] * self._first_rows + ([True] * nx + [False] * nb) * (K - 1)
            options["structure_detection"] = "auto"
            options["equality"] = equality + [False] * nb + [True] * self.residual_size
            options[FATROP] = settings.options_for(FATROP)
        nlp = {"x": w, "p": p, "f": f, "g": g}
        self.nlp = build_nlp("lieswarm_direct", solver, nlp, options, settings.solver_options)
        self.build_time = time.perf_counter() - started

    def _weights(self) -> casadi.DM:
        # Trapezoid weights of V at knots 0..K-1, in units of h (knot K is in the terminal function).
        scales = self.scales
        return casadi.DM(0.5 * (np.concatenate([[0.0], scales[:-1]]) + scales)[None, :])

    def _scales(self) -> casadi.DM:
        # The steps h_k / h of the intervals 0..K-1.
        return casadi.DM(self.scales[None, :])

    def _terminal_weight(self) -> float:
        return 0.5 * float(self.scales[-1])

    def _start_parameter(self, p):
        return p[self.global_parameter_count - self.nx : self.global_parameter_count]

    def _stage_functions(self, problem: FormationProblem):
        """The stage function ``(z, weight, scale, p, fixed) -> (x_next, cost, margin)``, the
        terminal one ``(x_K, weight, p, fixed) -> (cost, margin, residual)`` and the knot forces
        (``weight``: the knot's trapezoid weight and ``scale``: the interval's step, in units of h)."""
        layout = self.layout
        nx, nb = self.nx, self.nb
        z, x, u, p, fixed_state = self.symbols()
        weight = casadi.SX.sym("weight")
        scale = casadi.SX.sym("scale")
        h = p[0]
        offset = 1 + nx + self.n_potential_parameters
        floors = p[offset : offset + nb]

        free_configurations = layout.matrices(x)
        x_next, kinetic = dynamics(layout, free_configurations, u, h * scale)
        configurations = self.configurations_of(problem, free_configurations, fixed_state)
        total = 0
        margins = []
        for item, potential in zip(self.terms, self.substituted_potentials(p), strict=True):
            matrices = [configurations[index] for index in item.members]
            groups = [problem.agents[index].group for index in item.members]
            value = item.value(matrices, groups, potential)
            if item.potential.is_barrier:
                margin = item.margin(matrices, groups, potential)
                # +inf outside the domain: IPOPT's line search then rejects the trial point.
                value = casadi.if_else(margin > 0, value, np.inf)
                if any(item is self.barriers[k] for k in range(len(self.barriers))):
                    margins.append(margin)
            total = total + value
        margin_vector = casadi.vertcat(*margins) - floors if margins else casadi.SX(0, 1)
        force_function = knot_force_function(layout, x, p, fixed_state, free_configurations, total)
        stage = casadi.Function(
            "stage",
            [z, weight, scale, p, fixed_state],
            [x_next, scale * h * kinetic + weight * h * total, margin_vector],
            ["z", "weight", "scale", "p", "fixed"],
            ["x_next", "cost", "margin"],
        )
        terminal = casadi.Function(
            "terminal",
            [x, weight, p, fixed_state],
            [weight * h * total, margin_vector, goal_residual(layout, free_configurations, p[1 : 1 + nx])],
            ["x", "weight", "p", "fixed"],
            ["cost", "margin", "residual"],
        )
        return stage, terminal, force_function

    def _structured_derivatives(self, stage: casadi.Function, terminal: casadi.Function) -> dict:
        """``grad_f``, ``jac_g`` and ``hess_lag`` for IPOPT, assembled from per-stage pieces."""
        if "derivatives" not in self._stages:
            self._stages["derivatives"] = self._stage_derivatives(stage, terminal)
        return self._assembled_derivatives(stage, terminal, *self._stages["derivatives"])

    def _stage_derivatives(self, stage: casadi.Function, terminal: casadi.Function) -> tuple:
        """Per-stage gradient, Jacobian and Lagrangian-Hessian functions (independent of K)."""
        nx, nz, nb, nr = self.nx, self.nz, self.nb, self.residual_size
        z = casadi.SX.sym("z", nz)
        xK = casadi.SX.sym("x", nx)
        weight = casadi.SX.sym("weight")
        scale = casadi.SX.sym("scale")
        p = casadi.SX.sym("p", self.global_parameter_count)
        fixed = casadi.SX.sym("fixed", self.n_fixed)
        lam_f = casadi.SX.sym("lam_f")
        lam_gap = casadi.SX.sym("lam_gap", nx)
        lam_margin = casadi.SX.sym("lam_margin", nb)
        lam_residual = casadi.SX.sym("lam_residual", nr)

        x_next, cost, margin = stage(z, weight, scale, p, fixed)
        term_cost, term_margin, term_residual = terminal(xK, weight, p, fixed)
        stage_grad = casadi.Function("stage_grad", [z, weight, scale, p, fixed], [cost, casadi.gradient(cost, z)])
        jac_F = casadi.jacobian(x_next, z)
        jac_margin = casadi.jacobian(margin, z[:nx])
        stage_jac = casadi.Function("stage_jac", [z, scale, p, fixed], [jac_F, jac_margin])
        stage_lagrangian = lam_f * cost - casadi.dot(lam_gap, x_next) + casadi.dot(lam_margin, margin)
        stage_hess = casadi.Function(
            "stage_hess",
            [z, weight, scale, p, fixed, lam_f, lam_gap, lam_margin],
            [casadi.triu(casadi.hessian(stage_lagrangian, z)[0])],
        )
        terminal_grad = casadi.Function(
            "terminal_grad", [xK, weight, p, fixed], [term_cost, casadi.gradient(term_cost, xK)]
        )
        terminal_jac = casadi.Function(
            "terminal_jac", [xK, p, fixed], [casadi.jacobian(term_margin, xK), casadi.jacobian(term_residual, xK)]
        )
        terminal_lagrangian = (
            lam_f * term_cost + casadi.dot(lam_margin, term_margin) + casadi.dot(lam_residual, term_residual)
        )
        terminal_hess = casadi.Function(
            "terminal_hess",
            [xK, weight, p, fixed, lam_f, lam_margin, lam_residual],
            [casadi.triu(casadi.hessian(terminal_lagrangian, xK)[0])],
        )
        return stage_grad, stage_jac, stage_hess, terminal_grad, terminal_jac, terminal_hess

    def _assembled_derivatives(
        self, stage, terminal, stage_grad, stage_jac, stage_hess, terminal_grad, terminal_jac, terminal_hess
    ) -> dict:
        """The stage pieces mapped over the K knots and assembled into IPOPT's sparse derivatives."""
        w = casadi.MX.sym("w", self.variable_count)
        pm = casadi.MX.sym("p", self.parameter_count)
        lam_f_mx = casadi.MX.sym("lam_f")
        lam_g = casadi.MX.sym("lam_g", self.constraint_count)
        Z, state_last = self.split(w)
        knots = (Z, state_last, *self.split_parameters(pm))
        # Dense outputs: IPOPT reads the gradient as a dense vector, and a structural zero
        # (a variable the cost does not depend on) would otherwise be left unwritten.
        grad_f = casadi.Function(
            "grad_f",
            [w, pm],
            [casadi.densify(part) for part in self._gradient(stage_grad, terminal_grad, knots)],
            ["x", "p"],
            ["f", "grad_f"],
        )
        jac_g = casadi.Function(
            "jac_g",
            [w, pm],
            [
                casadi.densify(self._constraints_of(w, pm, stage, terminal)),
                self._jacobian(stage_jac, terminal_jac, knots),
            ],
            ["x", "p"],
            ["g", "jac_g"],
        )
        hessian = self._hessian(stage_hess, terminal_hess, knots, lam_f_mx, lam_g)
        hess_lag = casadi.Function(
            "hess_lag", [w, pm, lam_f_mx, lam_g], [hessian], ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"]
        )
        return {"grad_f": grad_f, "jac_g": jac_g, "hess_lag": hess_lag}

    def _gradient(self, stage_grad, terminal_grad, knots: tuple) -> tuple:
        """The cost and its gradient."""
        Z, state_last, pg, fixed_head, fixed_last = knots
        costs, gradients = stage_grad.map(self.intervals, "serial")(Z, self._weights(), self._scales(), pg, fixed_head)
        t_cost, t_gradient = terminal_grad(state_last, self._terminal_weight(), pg, fixed_last)
        return casadi.sum2(costs) + t_cost, casadi.vertcat(casadi.vec(gradients), t_gradient)

    def _jacobian(self, stage_jac, terminal_jac, knots: tuple):
        """The constraint Jacobian: every block's nonzeros stacked, then permuted into CCS order."""
        K, nx, nz, nb = self.intervals, self.nx, self.nz, self.nb
        Z, state_last, pg, fixed_head, fixed_last = knots
        jac_Fs, jac_margins = stage_jac.map(K, "serial")(Z, self._scales(), pg, fixed_head)
        t_jac_margin, t_jac_residual = terminal_jac(state_last, pg, fixed_last)
        gap_rows = [0] + [self._first_rows + (k - 1) * self._row_block for k in range(1, K)]
        blocks = Triplets()
        blocks.add(jac_Fs.nz[:], stage_jac.sparsity_out(0), gap_rows, [k * nz for k in range(K)], -1.0)
        identity = casadi.Sparsity.diag(nx)
        blocks.add(casadi.DM.ones(nx * K), identity, gap_rows, [(k + 1) * nz for k in range(K)])
        if self.start_as_constraint:
            blocks.add(casadi.DM.ones(nx), identity, [nx], [0])
        if nb:
            sparsity_margin = stage_jac.sparsity_out(1)
            count = sparsity_margin.nnz()
            margin_rows = [row + nx for row in gap_rows[1:]]
            blocks.add(jac_margins.nz[count:], sparsity_margin, margin_rows, [k * nz for k in range(1, K)])
        terminal_row = self._first_rows + (K - 1) * self._row_block
        if nb:
            blocks.add(t_jac_margin.nz[:], terminal_jac.sparsity_out(0), [terminal_row], [K * nz])
        blocks.add(t_jac_residual.nz[:], terminal_jac.sparsity_out(1), [terminal_row + nb], [K * nz])
        return blocks.matrix(self.constraint_count, self.variable_count)

    def _hessian(self, stage_hess, terminal_hess, knots: tuple, lam_f, lam_g):
        """The Lagrangian Hessian (upper triangle): block diagonal in (x_k, u_k), then x_K."""
        K, nz = self.intervals, self.nz
        Z, state_last, pg, fixed_head, fixed_last = knots
        lam_gap_stage, lam_margin_stage, lam_margin_terminal, lam_residual_terminal = self._multiplier_blocks(lam_g)
        hessians = stage_hess.map(K, "serial")(
            Z, self._weights(), self._scales(), pg, fixed_head, lam_f, lam_gap_stage, lam_margin_stage
        )
        t_hessian = terminal_hess(
            state_last, self._terminal_weight(), pg, fixed_last, lam_f, lam_margin_terminal, lam_residual_terminal
        )
        blocks = Triplets()
        blocks.add(hessians.nz[:], stage_hess.sparsity_out(0), [k * nz for k in range(K)], [k * nz for k in range(K)])
        blocks.add(t_hessian.nz[:], terminal_hess.sparsity_out(0), [K * nz], [K * nz])
        return blocks.matrix(self.variable_count, self.variable_count)

    def _constraints_of(self, w, p, stage, terminal):
        Z, state_last = self.split(w)
        pg, fixed_head, fixed_last = self.split_parameters(p)
        predicted, _, margins = stage.map(self.intervals, "serial")(Z, self._weights(), self._scales(), pg, fixed_head)
        _, terminal_margin, residual = terminal(state_last, self._terminal_weight(), pg, fixed_last)
        return self._stacked_constraints(Z, state_last, p, predicted, margins, terminal_margin, residual)

    def _stacked_constraints(self, Z, state_last, p, predicted, margins, terminal_margin, residual):
        """The constraint rows (class notes) from the mapped stages' and the terminal outputs."""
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

    def bounds(self, problem: FormationProblem):
        """Bounds ``(lbx, ubx, lbg, ubg)`` of the variables and constraint rows."""
        nx, nb, K = self.nx, self.nb, self.intervals
        lbx, ubx = self.variable_bounds(problem)
        lbg = np.zeros(self.constraint_count)
        ubg = np.zeros(self.constraint_count)
        if nb:
            for k in range(1, K):
                offset = self._first_rows + (k - 1) * self._row_block + nx
                ubg[offset : offset + nb] = np.inf
            offset = self._first_rows + (K - 1) * self._row_block
            ubg[offset : offset + nb] = np.inf
        return lbx, ubx, lbg, ubg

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
