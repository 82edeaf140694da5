"""Numbers for configurations: the linear coordinates of each agent, stacked."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lieswarm.backend import namespace_of

__all__ = ["StateLayout", "matrices_of"]


def matrices_of(group, coordinates: np.ndarray) -> np.ndarray:
    """Configurations ``(M, N, N)`` from their coordinates ``(M, P)``: ``g = I + sum_p q_p A_p`` (NumPy)."""
    return np.eye(group.matrix_size)[None] + np.einsum("mp,pij->mij", coordinates, group.coordinate_basis)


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
            paths.append(matrices_of(agent.group, states[:, self.state_slices[index]]))
        return paths

    def controls(self, index: int, stacked):
        return stacked[self.control_slices[index]]
