"""Trajectories taken onto other time grids: configurations along group geodesics, values linearly."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lieswarm.groups.batched import batch
from lieswarm.solution import Solution

__all__ = ["interpolate_configurations", "interpolate_rows", "resample_configurations"]


def interpolate_configurations(group, times_old: np.ndarray, path_old: np.ndarray, times_new) -> np.ndarray:
    """Geodesic interpolation on the group between the knots that bracket each new time.

    Parameters
    ----------
    group
        The configurations' group.
    times_old
        Increasing times ``(M,)``, ``M >= 2``.
    path_old
        Configurations ``(M, N, N)`` at ``times_old``.
    times_new
        Times ``(P,)``; those outside ``times_old`` take the nearest end.

    Returns
    -------
    numpy.ndarray
        Configurations ``(P, N, N)``.
    """
    times_new = np.asarray(times_new, dtype=float)
    k = np.clip(np.searchsorted(times_old, times_new, side="right") - 1, 0, len(times_old) - 2)
    fraction = np.clip((times_new - times_old[k]) / (times_old[k + 1] - times_old[k]), 0.0, 1.0)
    return batch(group).interpolate(path_old[k], path_old[k + 1], fraction)


def interpolate_rows(times_old: np.ndarray, values_old, times_new: np.ndarray) -> np.ndarray:
    """Linear interpolation of each column of ``values_old`` ``(M, n)`` onto ``times_new`` ``(P,)``,
    ``(P, n)``; a single row ``(1, n)`` is repeated."""
    values_old = np.asarray(values_old)
    if values_old.shape[0] == 1:
        return np.repeat(values_old, len(times_new), axis=0)
    return np.stack(
        [np.interp(times_new, times_old, values_old[:, column]) for column in range(values_old.shape[1])], axis=1
    )


def resample_configurations(agents: Sequence, solution: Solution, times: np.ndarray) -> list[np.ndarray]:
    """A solution's configurations at new times ``(P,)``, ``(P, N, N)`` per agent, interpolated
    along group geodesics."""
    return [
        interpolate_configurations(agent.group, solution.times, path, times)
        for agent, path in zip(agents, solution.configurations, strict=True)
    ]
