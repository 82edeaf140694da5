"""Potentials on many knots, and the left-trivialised force ``F_i`` of theory §5, written once.

:func:`left_trivialised_force` is backend-neutral (NumPy, CasADi, SymPy through
:func:`~lieswarm.backend.namespace_of`): the NLP's costate estimate, the Euler–Poincaré
conditions and the printed equations all call it. :func:`evaluator_of` gives the batched NumPy
:class:`PotentialEvaluator` of a problem, cached away from the problem (which stays a plain
description).
"""

from __future__ import annotations

import itertools
import weakref
from collections.abc import Sequence

import casadi
import numpy as np

from lieswarm.backend import namespace_of
from lieswarm.numerics.layout import StateLayout, matrices_of

__all__ = [
    "PotentialEvaluator",
    "batched_tangent_rows",
    "coordinate_matrix",
    "entry_matrix",
    "evaluator_of",
    "left_trivialised_force",
    "tangent_rows",
]


def coordinate_matrix(group) -> np.ndarray:
    """The linear coordinates ``q_p = <A_p, g - I>_F`` as a matrix ``(P, N*N)`` on row-major entries of ``g``."""
    basis = group.coordinate_basis
    return basis.reshape(basis.shape[0], -1)


def entry_matrix(group) -> np.ndarray:
    """The identity ``(N*N, N*N)``: the matrix entries of ``g`` themselves as coordinates (for SymPy)."""
    return np.eye(group.matrix_size**2)


def tangent_rows(matrix, group, coordinates: np.ndarray | None = None):
    """``R[a, p] = <A_p, g E_a>_F``: the coordinates of the tangent vectors ``g E_a`` (any backend).

    Parameters
    ----------
    matrix
        The configuration ``g`` ``(N, N)`` (NumPy array, CasADi or SymPy matrix).
    group
        Its :class:`~lieswarm.groups.MatrixLieGroup`, whose basis gives ``E_a`` (``n`` of them).
    coordinates
        Rows ``(P, N*N)`` of linear functionals of the row-major entries of ``g``; default
        :func:`coordinate_matrix` (``P`` coordinates ``q_p``), :func:`entry_matrix` for the entries.

    Returns
    -------
    ``(n, P)`` in ``matrix``'s backend.
    """
    xp = namespace_of(matrix)
    functionals = xp.constant(coordinate_matrix(group) if coordinates is None else coordinates)
    return xp.matrix(
        [xp.entries(xp.matmul(functionals, xp.flatten(xp.matmul(matrix, xp.constant(basis))))) for basis in group.basis]
    )


def batched_tangent_rows(group, coordinates: np.ndarray) -> np.ndarray:
    """:func:`tangent_rows` of many configurations given by their coordinates ``(M, P)`` -> ``(M, n, P)`` (NumPy)."""
    return np.einsum("pij,mik,akj->map", group.coordinate_basis, matrices_of(group, coordinates), group.basis)


def left_trivialised_force(gradient, matrix, group, coordinates: np.ndarray | None = None):
    """``F_a = d/dε|₀ V(g exp(ε E_a)) = sum_p R[a, p] ∂V/∂q_p`` (theory §5), any backend.

    ``g ↦ g exp(ε E_a)`` moves linear coordinates ``q`` of ``g`` by ``ε q(g E_a)`` to first
    order, so the force is the coordinate gradient seen through :func:`tangent_rows`.

    Parameters
    ----------
    gradient
        ``∇_q V`` ``(P,)`` (NumPy) or ``(P, 1)`` (CasADi, SymPy) in the coordinates ``coordinates``.
    matrix
        The configuration ``g`` ``(N, N)``.
    group
        Its group (``n`` basis directions).
    coordinates
        As in :func:`tangent_rows` (default: the group's linear coordinates).

    Returns
    -------
    ``F`` ``(n,)`` (NumPy) or ``(n, 1)`` (CasADi, SymPy).
    """
    xp = namespace_of(matrix, gradient)
    return xp.matmul(tangent_rows(matrix, group, coordinates), gradient)


class PotentialEvaluator:
    """Potential values and barrier margins of some potential terms, evaluated on many knots.

    The terms are pair interactions (:class:`~lieswarm.model.problem.Interaction`) and obstacle
    terms (:class:`~lieswarm.model.problem.ObstacleTerm`) alike. One CasADi function of the
    stacked coordinates of every agent, mapped over the knots: the potential code is the same the
    solvers differentiate, and NumPy loops over knots are avoided.

    Parameters
    ----------
    problem
        The :class:`~lieswarm.model.problem.FormationProblem`.
    terms
        The terms to evaluate (default: all of the problem's, :attr:`~lieswarm.model.problem.FormationProblem.potential_terms`).

    Attributes
    ----------
    terms
        The rows of the values (first output of a call): the pairs, then the obstacle terms.
    barriers
        The rows of the margins (second output): the barrier terms among them, in their order.
    interactions
        The pair interactions among :attr:`terms` (the first rows).
    """

    def __init__(self, problem, terms=None):
        # No reference to the problem is kept: evaluator_of's cache holds the problem weakly.
        self.groups = tuple(agent.group for agent in problem.agents)
        self.terms = tuple(problem.potential_terms if terms is None else terms)
        self.interactions = tuple(item for item in self.terms if len(item.members) == 2)
        self.barriers = tuple(item for item in self.terms if item.potential.is_barrier)
        layout = StateLayout(problem, None)
        state = casadi.SX.sym("q", layout.state_size)
        configurations = layout.matrices(state)
        values, margins = [], []
        for item in self.terms:
            matrices = [configurations[index] for index in item.members]
            groups = [self.groups[index] for index in item.members]
            values.append(item.value(matrices, groups))
            if item.potential.is_barrier:
                margins.append(item.margin(matrices, groups))
        self._function = casadi.Function(
            "potentials",
            [state],
            [
                casadi.vertcat(*values) if values else casadi.SX(0, 1),
                casadi.vertcat(*margins) if margins else casadi.SX(0, 1),
            ],
        )
        # The forces' function is built on first use (few callers need it).
        self._force_inputs = (state, configurations, casadi.sum1(casadi.vertcat(*values)) if values else casadi.SX(0))
        self._force_function: casadi.Function | None = None
        self._spans = tuple(layout.state_slices)
        self._maps: dict[tuple[str, int], object] = {}

    def stack(self, configurations: Sequence[np.ndarray]) -> np.ndarray:
        """Coordinates ``(n_state, M)`` of every agent's matrices ``(M, N, N)``."""
        blocks = []
        for group, path in zip(self.groups, configurations, strict=True):
            deviation = np.asarray(path, dtype=float) - np.eye(group.matrix_size)[None]
            blocks.append(coordinate_matrix(group) @ deviation.reshape(deviation.shape[0], -1).T)
        return np.vstack(blocks)

    def rows_with(self, index: int) -> list[int]:
        """Rows of :attr:`terms` (the first output of a call) that involve agent ``index``."""
        return [row for row, item in enumerate(self.terms) if index in item.members]

    def barrier_rows_with(self, index: int) -> list[int]:
        """Rows of :attr:`barriers` (the second output of a call) that involve agent ``index``."""
        return [row for row, item in enumerate(self.barriers) if index in item.members]

    def rows_of(self, terms) -> list[int]:
        """Rows of :attr:`terms` holding the given terms (the same objects)."""
        wanted = {id(item) for item in terms}
        return [row for row, item in enumerate(self.terms) if id(item) in wanted]

    def potential(self, configurations: Sequence[np.ndarray], terms=None) -> np.ndarray:
        """``V`` ``(M,)`` summed over ``terms`` (default: all of :attr:`terms`)."""
        values, _ = self(configurations)
        rows = list(range(len(self.terms))) if terms is None else self.rows_of(terms)
        count = len(configurations[0]) if len(configurations) else 0
        return values[rows].sum(axis=0) if rows else np.zeros(count)

    def margins(self, configurations: Sequence[np.ndarray], barriers=None) -> np.ndarray:
        """``φ`` or ``ψ`` ``(n, M)`` of ``barriers`` (default: all of :attr:`barriers`, pairs and
        obstacles), in their order here."""
        _, margins = self(configurations)
        if barriers is None:
            return margins
        wanted = {id(item) for item in barriers}
        return margins[[row for row, item in enumerate(self.barriers) if id(item) in wanted]]

    def forces(self, configurations: Sequence[np.ndarray]) -> list[np.ndarray]:
        """Each agent's left-trivialised force ``F_i`` of the summed potential (theory §5, pairs
        and obstacles alike) at every knot: per agent ``(M, n_i)``."""
        if self._force_function is None:
            state, matrices, total = self._force_inputs
            rows = [
                left_trivialised_force(casadi.gradient(total, state[span]), matrix, group)
                for span, matrix, group in zip(self._spans, matrices, self.groups, strict=True)
            ]
            self._force_function = casadi.Function("forces", [state], [casadi.vertcat(*rows)])
        stacked = self.stack(configurations)
        count = stacked.shape[1]
        forces = np.asarray(self._mapped(self._force_function, count)(stacked)).reshape(-1, count)
        sizes = np.cumsum([0] + [group.dimension for group in self.groups])
        return [forces[start:stop].T for start, stop in itertools.pairwise(sizes)]

    def _mapped(self, function: casadi.Function, count: int) -> casadi.Function:
        key = (function.name(), count)
        if key not in self._maps:
            self._maps[key] = function.map(count, "serial")
        return self._maps[key]

    def __call__(self, configurations: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Per-term values ``(n_terms, M)`` and barrier margins ``(n_barrier, M)``."""
        stacked = self.stack(configurations)
        count = stacked.shape[1]
        values, margins = self._mapped(self._function, count)(stacked)
        return (
            np.asarray(values).reshape(len(self.terms), count),
            np.asarray(margins).reshape(len(self.barriers), count),
        )


_EVALUATORS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def evaluator_of(problem) -> PotentialEvaluator:
    """The :class:`PotentialEvaluator` of every potential term of ``problem`` (pairs and obstacles),
    built once per problem.

    The cache holds the problem weakly: it lives as long as the problem does, and the problem
    carries no solver state.
    """
    evaluator = _EVALUATORS.get(problem)
    if evaluator is None:
        evaluator = _EVALUATORS[problem] = PotentialEvaluator(problem)
    return evaluator
