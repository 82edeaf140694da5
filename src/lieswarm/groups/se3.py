"""SE(3): rigid motions in space."""

from __future__ import annotations

import numpy as np

from lieswarm.backend import NUMPY, namespace_of
from lieswarm.groups._base import HomogeneousGroup
from lieswarm.groups._coefficients import se3_log_coefficient
from lieswarm.groups.so3 import (
    quaternion_to_rotation,
    rotation_coefficients,
    rotation_log,
    rotation_to_quaternion,
    skew,
    validate_quaternion,
)

__all__ = ["SE3"]


def _se3_basis() -> np.ndarray:
    basis = np.zeros((6, 4, 4))
    for axis in range(3):
        basis[axis, :3, :3] = skew(NUMPY, np.eye(3)[axis])
        basis[3 + axis, axis, 3] = 1.0
    return basis


class SE3(HomogeneousGroup):
    """SE(3) as 4×4 homogeneous matrices ``[[R, p], [0, 1]]``.

    Basis order (theory §1): three body rotations ``E1..E3`` (``hat(e_a)``), then three body
    translations ``E4..E6``. A tangent vector is ``(ω, v)`` in the body frame. Pose:
    ``[x, y, z, qw, qx, qy, qz]``.
    """

    name = "SE3"
    pose_size = 7
    pose_labels = ("x", "y", "z", "qw", "qx", "qy", "qz")
    default_actuated = (0, 1, 2, 3)
    position_dimension = 3

    _BASIS = _se3_basis()

    @property
    def basis(self) -> np.ndarray:
        return self._BASIS

    def exp(self, xi):
        xp = namespace_of(xi)
        omega = xp.vector([xi[0], xi[1], xi[2]])
        velocity = xp.vector([xi[3], xi[4], xi[5]])
        w = skew(xp, omega)
        w2 = xp.matmul(w, w)
        a, b, c = rotation_coefficients(xp, xp.sum_squares(omega))
        rotation = xp.eye(3) + a * w + b * w2
        v_matrix = xp.eye(3) + b * w + c * w2
        translation = xp.matmul(v_matrix, velocity)
        return _homogeneous(xp, rotation, translation)

    def log(self, g):
        xp = namespace_of(g)
        rotation = g[0:3, 0:3]
        omega = rotation_log(xp, rotation)
        w = skew(xp, omega)
        w2 = xp.matmul(w, w)
        # V^{-1} = I - W/2 + D W².
        d = se3_log_coefficient(xp, xp.sum_squares(omega))
        v_inverse = xp.eye(3) - 0.5 * w + d * w2
        velocity = xp.matmul(v_inverse, g[0:3, 3:4])
        return xp.vector([omega[0], omega[1], omega[2], velocity[0], velocity[1], velocity[2]])

    def from_pose(self, pose):
        xp = namespace_of(pose)
        rotation = quaternion_to_rotation(xp, [pose[3], pose[4], pose[5], pose[6]])
        return _homogeneous(xp, rotation, xp.vector([pose[0], pose[1], pose[2]]))

    def to_pose(self, g):
        xp = namespace_of(g)
        q = rotation_to_quaternion(xp, g[0:3, 0:3])
        return xp.vector([g[0, 3], g[1, 3], g[2, 3], q[0], q[1], q[2], q[3]])

    def validate_pose(self, pose):
        pose = np.asarray(pose, dtype=float)
        if not np.all(np.isfinite(pose)):
            return "expected finite numbers"
        return validate_quaternion(pose[3:])

    def normalize_pose(self, pose):
        pose = np.array(pose, dtype=float)
        pose[3:] = pose[3:] / np.linalg.norm(pose[3:])
        return pose


def _homogeneous(xp, rotation, translation):
    rows = [[rotation[i, j] for j in range(3)] + [translation[i]] for i in range(3)]
    rows.append([0.0, 0.0, 0.0, 1.0])
    return xp.matrix(rows)
