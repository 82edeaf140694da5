"""Group formulas evaluated on many elements at once (NumPy in, NumPy out).

The formulas are the groups' own, written once in :mod:`lieswarm.backend`: here they are traced
into CasADi functions and mapped over the batch, instead of looping in Python.
"""

from __future__ import annotations

from functools import lru_cache

import casadi
import numpy as np

__all__ = ["batch"]


class _Batched:
    def __init__(self, group):
        self.group = group
        n, size, pose = group.dimension, group.matrix_size, group.pose_size
        xi = casadi.SX.sym("xi", n)
        g = casadi.SX.sym("g", size, size)
        h = casadi.SX.sym("h", size, size)
        q = casadi.SX.sym("q", pose)
        fraction = casadi.SX.sym("s")
        between = group.compose(group.inverse(g), h)
        self._functions = {
            "exp": casadi.Function("exp", [xi], [casadi.vec(group.exp(xi).T)]),
            "log": casadi.Function("log", [g], [group.log(g)]),
            "to_pose": casadi.Function("to_pose", [g], [group.to_pose(g)]),
            "from_pose": casadi.Function("from_pose", [q], [casadi.vec(group.from_pose(q).T)]),
            "between_log": casadi.Function("between_log", [g, h], [group.log(between)]),
            "interpolate": casadi.Function(
                "interpolate",
                [g, h, fraction],
                [casadi.vec(group.compose(g, group.exp(fraction * group.log(between))).T)],
            ),
        }
        self._maps: dict[tuple[str, int], casadi.Function] = {}

    def _map(self, name: str, count: int) -> casadi.Function:
        key = (name, count)
        if key not in self._maps:
            if len(self._maps) > 64:
                self._maps.clear()
            self._maps[key] = self._functions[name].map(count, "serial")
        return self._maps[key]

    def _matrices_in(self, matrices: np.ndarray) -> np.ndarray:
        # CasADi reads each (N, N) argument column-major: horizontally stack the transposes' .T
        matrices = np.asarray(matrices, dtype=float)
        return np.hstack(list(matrices)) if len(matrices) else np.zeros((self.group.matrix_size, 0))

    def _matrices_out(self, flat) -> np.ndarray:
        size = self.group.matrix_size
        return np.asarray(flat).T.reshape(-1, size, size)

    def exp(self, xis: np.ndarray) -> np.ndarray:
        """``(M, n) -> (M, N, N)``."""
        xis = np.atleast_2d(np.asarray(xis, dtype=float))
        return self._matrices_out(self._map("exp", len(xis))(xis.T))

    def log(self, matrices: np.ndarray) -> np.ndarray:
        """``(M, N, N) -> (M, n)``."""
        return np.asarray(self._map("log", len(matrices))(self._matrices_in(matrices))).T

    def between_log(self, first: np.ndarray, second: np.ndarray) -> np.ndarray:
        """``log(g_k^{-1} h_k)`` ``(M, n)``."""
        return np.asarray(self._map("between_log", len(first))(self._matrices_in(first), self._matrices_in(second))).T

    def to_pose(self, matrices: np.ndarray) -> np.ndarray:
        """``(M, N, N) -> (M, pose_size)``."""
        return np.asarray(self._map("to_pose", len(matrices))(self._matrices_in(matrices))).T

    def from_pose(self, poses: np.ndarray) -> np.ndarray:
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        return self._matrices_out(self._map("from_pose", len(poses))(poses.T))

    def interpolate(self, first: np.ndarray, second: np.ndarray, fractions: np.ndarray) -> np.ndarray:
        """``g_k exp(s_k log(g_k^{-1} h_k))`` ``(M, N, N)``."""
        fractions = np.asarray(fractions, dtype=float).reshape(1, -1)
        flat = self._map("interpolate", len(first))(self._matrices_in(first), self._matrices_in(second), fractions)
        return self._matrices_out(flat)


@lru_cache(maxsize=64)
def _batched(group) -> _Batched:
    return _Batched(group)


def batch(group) -> _Batched:
    """Batched NumPy versions of ``exp``, ``log``, ``to_pose``, ``from_pose`` and friends."""
    return _batched(group)
