"""What every solver shares: the stacked layout of configurations and controls, and reports."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from lieswarm.backend import namespace_of
from lieswarm.problem import FormationProblem
from lieswarm.solution import Solution, SolveError, Status

__all__ = ["IterationInfo", "StateLayout", "finish", "separation_report"]


@dataclass(frozen=True)
class IterationInfo:
    """What an iteration callback receives."""

    stage: str
    iteration: int
    objective: float
    infeasibility: float


ProgressCallback = Callable[[IterationInfo], None]


class StateLayout:
    """Stacked vectors: each agent's configuration coordinates, then each agent's controls.

    A configuration ``g`` is stored by its coordinates ``q_p = <A_p, g - I>_F`` in the
    group's :attr:`~lieswarm.groups.MatrixLieGroup.coordinate_basis` (4 numbers for SE(2),
    9 for SO(3), 12 for SE(3)); ``g = I + sum_p q_p A_p`` is exact on the group.
    """

    def __init__(self, problem: FormationProblem):
        self.problem = problem
        self.state_slices: list[slice] = []
        self.control_slices: list[slice] = []
        self._coordinates: list[np.ndarray] = []
        state_offset = control_offset = 0
        for agent in problem.agents:
            basis = agent.group.coordinate_basis
            self._coordinates.append(basis.reshape(basis.shape[0], -1))
            self.state_slices.append(slice(state_offset, state_offset + basis.shape[0]))
            state_offset += basis.shape[0]
            self.control_slices.append(slice(control_offset, control_offset + agent.control_dimension))
            control_offset += agent.control_dimension
        self.state_size = state_offset
        self.control_size = control_offset

    def matrix(self, index: int, state):
        """Agent ``index``'s configuration matrix from the stacked state (any backend)."""
        group = self.problem.agents[index].group
        coordinates = state[self.state_slices[index]]
        xp = namespace_of(coordinates)
        return xp.eye(group.matrix_size) + xp.linear_combination(coordinates, group.coordinate_basis)

    def matrices(self, state) -> list:
        return [self.matrix(index, state) for index in range(self.problem.size)]

    def coordinates(self, index: int, matrix):
        """Coordinates ``(P,)`` of a configuration matrix (any backend)."""
        xp = namespace_of(matrix)
        size = self.problem.agents[index].group.matrix_size
        deviation = matrix - xp.eye(size)
        return xp.matmul(xp.constant(self._coordinates[index]), xp.flatten(deviation))

    def tangent_rows(self, index: int, matrix: np.ndarray) -> np.ndarray:
        """``R[a, p] = <A_p, g E_a>_F`` (n, P): coordinates of the tangent vectors ``g E_a``."""
        group = self.problem.agents[index].group
        return np.array([self._coordinates[index] @ (matrix @ basis).reshape(-1) for basis in group.basis])

    def stack_states(self, matrices: Sequence[np.ndarray]) -> np.ndarray:
        """NumPy stacked state from one matrix per agent."""
        return np.concatenate(
            [np.asarray(self.coordinates(index, np.asarray(m, dtype=float)), dtype=float).ravel() for index, m in enumerate(matrices)]
        )

    def controls(self, index: int, stacked):
        return stacked[self.control_slices[index]]


def separation_report(
    problem: FormationProblem, times: np.ndarray, configurations: Sequence[np.ndarray]
) -> dict[str, dict[str, float]]:
    """Smallest distance and its time for every interacting pair, over the given samples."""
    report = {}
    positions = [
        np.array([np.asarray(agent.group.position(g), dtype=float) for g in path])
        if agent.group.position_dimension
        else None
        for agent, path in zip(problem.agents, configurations, strict=True)
    ]
    for first, second in problem.pairs:
        if positions[first] is None or positions[second] is None:
            continue
        distance = np.linalg.norm(positions[first] - positions[second], axis=1)
        k = int(np.argmin(distance))
        label = f"{problem.agents[first].name}-{problem.agents[second].name}"
        report[label] = {"distance": float(distance[k]), "time": float(times[k])}
    return report


def boundary_residual(problem: FormationProblem, configurations: Sequence[np.ndarray]) -> float:
    """Largest ``|log(g_goal^{-1} g(T))|`` and ``|log(g_start^{-1} g(0))|`` over the agents."""
    worst = 0.0
    for agent, path in zip(problem.agents, configurations, strict=True):
        group = agent.group
        for target, actual in ((agent.start, path[0]), (agent.goal, path[-1])):
            residual = np.asarray(group.log(group.between(target, actual)), dtype=float)
            worst = max(worst, float(np.abs(residual).max()))
    return worst


def poses_of(problem: FormationProblem, configurations: Sequence[np.ndarray]) -> list[np.ndarray]:
    """Pose coordinates ``(M, pose_size)`` per agent; SE(2) headings are unwrapped in time."""
    result = []
    for agent, path in zip(problem.agents, configurations, strict=True):
        poses = np.array([np.asarray(agent.group.to_pose(g), dtype=float) for g in path])
        if agent.group.name == "SE2":
            poses[:, 2] = np.unwrap(poses[:, 2])
        result.append(poses)
    return result


def finish(solution: Solution, throw: bool) -> Solution:
    """Raise :class:`SolveError` for a failed solve when ``throw`` is set."""
    if throw and solution.status is not Status.CONVERGED:
        raise SolveError(solution)
    return solution
