"""Numbers for configurations: linear coordinates of each agent, and batched potentials."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lieswarm.backend import namespace_of

__all__ = ["PotentialEvaluator", "StateLayout"]


class StateLayout:
    """Stacked vectors: each agent's configuration coordinates, then each agent's controls.

    A configuration ``g`` is stored by its coordinates ``q_p = <A_p, g - I>_F`` in the
    group's :attr:`~lieswarm.groups.MatrixLieGroup.coordinate_basis` (4 numbers for SE(2),
    9 for SO(3), 12 for SE(3)); ``g = I + sum_p q_p A_p`` is exact on the group.
    """

    def __init__(self, problem, indices: Sequence[int] | None = None):
        self.problem = problem
        #: Agent index of each layout position.
        self.indices = tuple(range(problem.size)) if indices is None else tuple(indices)
        self.agents = [problem.agents[index] for index in self.indices]
        self.state_slices: list[slice] = []
        self.control_slices: list[slice] = []
        self._coordinates: list[np.ndarray] = []
        state_offset = control_offset = 0
        for agent in self.agents:
            basis = agent.group.coordinate_basis
            self._coordinates.append(basis.reshape(basis.shape[0], -1))
            self.state_slices.append(slice(state_offset, state_offset + basis.shape[0]))
            state_offset += basis.shape[0]
            self.control_slices.append(slice(control_offset, control_offset + agent.control_dimension))
            control_offset += agent.control_dimension
        self.state_size = state_offset
        self.control_size = control_offset

    def matrix(self, index: int, state):
        """The configuration at layout position ``index`` from the stacked state (any backend)."""
        group = self.agents[index].group
        coordinates = state[self.state_slices[index]]
        xp = namespace_of(coordinates)
        return xp.eye(group.matrix_size) + xp.linear_combination(coordinates, group.coordinate_basis)

    def matrices(self, state) -> list:
        return [self.matrix(index, state) for index in range(len(self.agents))]

    def coordinates(self, index: int, matrix):
        """Coordinates ``(P,)`` of a configuration matrix (any backend)."""
        xp = namespace_of(matrix)
        size = self.agents[index].group.matrix_size
        deviation = matrix - xp.eye(size)
        return xp.matmul(xp.constant(self._coordinates[index]), xp.flatten(deviation))

    def tangent_rows(self, index: int, matrix: np.ndarray) -> np.ndarray:
        """``R[a, p] = <A_p, g E_a>_F`` (n, P): coordinates of the tangent vectors ``g E_a``."""
        group = self.agents[index].group
        return np.array([self._coordinates[index] @ (matrix @ basis).reshape(-1) for basis in group.basis])

    def batched_tangent_rows(self, index: int, coordinates: np.ndarray) -> np.ndarray:
        """:meth:`tangent_rows` for many configurations given by coordinates ``(M, P)`` -> ``(M, n, P)``."""
        group = self.agents[index].group
        basis = group.coordinate_basis
        matrices = np.eye(group.matrix_size)[None] + np.einsum("mp,pij->mij", coordinates, basis)
        return np.einsum("pij,mik,akj->map", basis, matrices, group.basis)

    def stack_states(self, matrices: Sequence[np.ndarray]) -> np.ndarray:
        """NumPy stacked state from one matrix per layout position."""
        return np.concatenate(
            [
                np.asarray(self.coordinates(index, np.asarray(m, dtype=float)), dtype=float).ravel()
                for index, m in enumerate(matrices)
            ]
        )

    def stack_paths(self, paths: Sequence[np.ndarray]) -> np.ndarray:
        """Stacked states ``(M, n_state)`` of one path ``(M, N, N)`` per layout position."""
        blocks = []
        for index, path in enumerate(paths):
            size = self.agents[index].group.matrix_size
            deviation = np.asarray(path, dtype=float) - np.eye(size)[None]
            blocks.append(deviation.reshape(deviation.shape[0], -1) @ self._coordinates[index].T)
        return np.hstack(blocks) if blocks else np.zeros((0, 0))

    def unstack_paths(self, states: np.ndarray) -> list[np.ndarray]:
        """Inverse of :meth:`stack_paths`: one path ``(M, N, N)`` per layout position."""
        paths = []
        for index, agent in enumerate(self.agents):
            basis = agent.group.coordinate_basis
            coordinates = states[:, self.state_slices[index]]
            paths.append(np.eye(agent.group.matrix_size)[None] + np.einsum("mp,pij->mij", coordinates, basis))
        return paths

    def controls(self, index: int, stacked):
        return stacked[self.control_slices[index]]


class PotentialEvaluator:
    """Potential values and barrier margins of some interactions, evaluated on many knots.

    One CasADi function of the stacked coordinates of every agent, mapped over the knots: the
    potential code is the same the solvers differentiate, and NumPy loops over knots are avoided.
    """

    def __init__(self, problem, interactions=None):
        import casadi

        self.problem = problem
        self.layout = StateLayout(problem)
        self.interactions = tuple(problem.interactions if interactions is None else interactions)
        self.barriers = tuple(item for item in self.interactions if item.potential.is_barrier)
        state = casadi.SX.sym("q", self.layout.state_size)
        configurations = self.layout.matrices(state)
        values, margins = [], []
        for item in self.interactions:
            arguments = (
                configurations[item.first],
                configurations[item.second],
                problem.agents[item.first].group,
                problem.agents[item.second].group,
            )
            values.append(item.potential.value(*arguments))
            if item.potential.is_barrier:
                margins.append(item.potential.margin(*arguments))
        self._function = casadi.Function(
            "potentials",
            [state],
            [
                casadi.vertcat(*values) if values else casadi.SX(0, 1),
                casadi.vertcat(*margins) if margins else casadi.SX(0, 1),
            ],
        )
        self._maps: dict[int, object] = {}

    def stack(self, configurations: Sequence[np.ndarray]) -> np.ndarray:
        """Coordinates ``(n_state, M)`` of every agent's matrices ``(M, N, N)``."""
        blocks = []
        for index, path in enumerate(configurations):
            basis = self.layout._coordinates[index]
            size = self.problem.agents[index].group.matrix_size
            deviation = np.asarray(path, dtype=float) - np.eye(size)[None]
            blocks.append(basis @ deviation.reshape(deviation.shape[0], -1).T)
        return np.vstack(blocks)

    def __call__(self, configurations: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Per-interaction values ``(n_interactions, M)`` and barrier margins ``(n_barrier, M)``."""
        stacked = self.stack(configurations)
        count = stacked.shape[1]
        if count not in self._maps:
            self._maps[count] = self._function.map(count, "serial")
        values, margins = self._maps[count](stacked)
        return (
            np.asarray(values).reshape(len(self.interactions), count),
            np.asarray(margins).reshape(len(self.barriers), count),
        )
