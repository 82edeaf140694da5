"""SO(3): attitudes of a rigid body, posed as unit quaternions."""

from __future__ import annotations

import numpy as np

from lieswarm.backend import NUMPY, namespace_of
from lieswarm.groups._base import MatrixLieGroup
from lieswarm.groups._coefficients import (
    angle_minus_sin_over_angle_cubed,
    angle_over_sin,
    one_minus_cos_over_angle_squared,
    sin_over_angle,
)

__all__ = ["SO3"]

# Quaternions in scenario files must have unit norm to this tolerance (issue contract).
QUATERNION_NORM_TOLERANCE = 1e-6


def skew(xp, w):
    """``hat(w)`` with ``hat(w) v = w × v``; ``w`` is a 3-vector of any kind."""
    return xp.matrix([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def rotation_coefficients(xp, angle_squared):
    """``(A, B, C) = (sin θ/θ, (1-cos θ)/θ², (θ - sin θ)/θ³)`` as functions of θ²."""
    return (
        sin_over_angle(xp, angle_squared),
        one_minus_cos_over_angle_squared(xp, angle_squared),
        angle_minus_sin_over_angle_cubed(xp, angle_squared),
    )


def rotation_exp(xp, omega):
    """Rodrigues' formula ``I + A W + B W²`` for a rotation vector ``omega`` (3,)."""
    w = skew(xp, omega)
    a, b, _ = rotation_coefficients(xp, xp.sum_squares(omega))
    w2 = xp.matmul(w, w)
    return xp.eye(3) + a * w + b * w2


def rotation_log(xp, r):
    """Rotation vector (3,) of a rotation matrix ``r`` (3, 3), robust up to θ = π.

    Two branches: for cos θ ≥ 0 the axis comes from the skew part ``w = sin θ n``; for
    cos θ < 0 (where ``w`` vanishes as θ → π) it comes from the symmetric part
    ``(R + Rᵀ)/2 = cos θ I + (1 - cos θ) n nᵀ``, with the sign taken from ``w``.
    """
    w = xp.vector([(r[2, 1] - r[1, 2]) / 2.0, (r[0, 2] - r[2, 0]) / 2.0, (r[1, 0] - r[0, 1]) / 2.0])
    cos = (r[0, 0] + r[1, 1] + r[2, 2] - 1.0) / 2.0
    sin_squared = xp.sum_squares(w)
    obtuse = cos < 0.0

    acute_result = angle_over_sin(xp, xp.where(obtuse, 1.0, sin_squared), cos) * w

    # Branch near π: axis from the column of (S - cos I) with the largest diagonal.
    d0 = r[0, 0] - cos
    d1 = r[1, 1] - cos
    d2 = r[2, 2] - cos
    column0 = xp.vector([d0, (r[0, 1] + r[1, 0]) / 2.0, (r[0, 2] + r[2, 0]) / 2.0])
    column1 = xp.vector([(r[0, 1] + r[1, 0]) / 2.0, d1, (r[1, 2] + r[2, 1]) / 2.0])
    column2 = xp.vector([(r[0, 2] + r[2, 0]) / 2.0, (r[1, 2] + r[2, 1]) / 2.0, d2])
    pick0 = xp.logical_and(d0 >= d1, d0 >= d2)
    pick1 = d1 >= d2
    column = xp.where(pick0, column0, xp.where(pick1, column1, column2))
    column_norm_squared = xp.where(obtuse, xp.sum_squares(column), 1.0)
    axis = column / xp.sqrt(column_norm_squared)
    axis = xp.where(xp.dot(axis, w) < 0.0, -axis, axis)
    angle = xp.atan2(xp.sqrt(xp.where(obtuse, sin_squared, 1.0)), cos)
    obtuse_result = angle * axis

    return xp.where(obtuse, obtuse_result, acute_result)


def quaternion_to_rotation(xp, q):
    """Rotation matrix of a unit quaternion ``[w, x, y, z]``."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return xp.matrix(
        [
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
            [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
            [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
        ]
    )


def rotation_to_quaternion(xp, r):
    """Unit quaternion ``[w, x, y, z]`` with ``w ≥ 0`` of a rotation matrix (Shepperd's method)."""
    trace = r[0, 0] + r[1, 1] + r[2, 2]
    c_w = 1.0 + trace
    c_x = 1.0 + r[0, 0] - r[1, 1] - r[2, 2]
    c_y = 1.0 - r[0, 0] + r[1, 1] - r[2, 2]
    c_z = 1.0 - r[0, 0] - r[1, 1] + r[2, 2]

    # The four candidates sum to 4, so the largest is >= 1: its branch is well conditioned.
    # Branches not chosen may have small or negative candidates; feed those a safe 1.
    def half_root(candidate):
        return xp.sqrt(xp.where(candidate > 0.25, candidate, 1.0)) / 2.0

    s_w, s_x, s_y, s_z = half_root(c_w), half_root(c_x), half_root(c_y), half_root(c_z)
    skew_x, skew_y, skew_z = r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]
    sym_xy, sym_xz, sym_yz = r[0, 1] + r[1, 0], r[0, 2] + r[2, 0], r[1, 2] + r[2, 1]
    q_w = xp.vector([s_w, skew_x / (4 * s_w), skew_y / (4 * s_w), skew_z / (4 * s_w)])
    q_x = xp.vector([skew_x / (4 * s_x), s_x, sym_xy / (4 * s_x), sym_xz / (4 * s_x)])
    q_y = xp.vector([skew_y / (4 * s_y), sym_xy / (4 * s_y), s_y, sym_yz / (4 * s_y)])
    q_z = xp.vector([skew_z / (4 * s_z), sym_xz / (4 * s_z), sym_yz / (4 * s_z), s_z])
    pick_w = xp.logical_and(xp.logical_and(c_w >= c_x, c_w >= c_y), c_w >= c_z)
    pick_x = xp.logical_and(c_x >= c_y, c_x >= c_z)
    pick_y = c_y >= c_z
    q = xp.where(pick_w, q_w, xp.where(pick_x, q_x, xp.where(pick_y, q_y, q_z)))
    return xp.where(q[0] < 0.0, -q, q)


def validate_quaternion(quaternion: np.ndarray) -> str | None:
    if not np.all(np.isfinite(quaternion)):
        return "expected finite numbers"
    norm = float(np.linalg.norm(quaternion))
    if norm == 0.0:
        return "expected a unit quaternion [qw, qx, qy, qz], got zeros (no rotation is [1, 0, 0, 0])"
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        return (
            f"expected a unit quaternion [qw, qx, qy, qz] (norm within {QUATERNION_NORM_TOLERANCE:g} of 1), "
            f"got norm {norm:.9g}; pass normalize_quaternions=True (CLI: --normalize-quaternions) to normalise"
        )
    return None


class SO3(MatrixLieGroup):
    """SO(3) as 3×3 rotation matrices.

    Basis ``E_a = hat(e_a)`` (body angular velocity about x, y, z). Pose: a unit quaternion
    ``[qw, qx, qy, qz]``. The collision barrier acts on the pointing direction
    ``R e₁`` (the body x-axis), so safety distances are chords on the unit sphere.
    """

    name = "SO3"
    pose_size = 4
    pose_labels = ("qw", "qx", "qy", "qz")
    default_actuated = (0, 1, 2)
    position_dimension = 3
    position_kind = "direction"

    _BASIS = np.array([skew(NUMPY, axis) for axis in np.eye(3)])

    @property
    def basis(self) -> np.ndarray:
        return self._BASIS

    def exp(self, xi):
        xp = namespace_of(xi)
        return rotation_exp(xp, xi)

    def log(self, g):
        xp = namespace_of(g)
        return rotation_log(xp, g)

    def inverse(self, g):
        xp = namespace_of(g)
        return xp.transpose(g)

    def from_pose(self, pose):
        xp = namespace_of(pose)
        return quaternion_to_rotation(xp, pose)

    def to_pose(self, g):
        xp = namespace_of(g)
        return rotation_to_quaternion(xp, g)

    def position(self, g):
        xp = namespace_of(g)
        return xp.vector([g[0, 0], g[1, 0], g[2, 0]])

    def positions(self, configurations):
        return np.asarray(configurations, dtype=float)[:, :, 0].copy()

    def translation(self, g):
        raise TypeError("SO3 has no translation part; position() gives the pointing direction R e1")

    def validate_pose(self, pose):
        return validate_quaternion(np.asarray(pose, dtype=float))

    def normalize_pose(self, pose):
        pose = np.asarray(pose, dtype=float)
        return pose / np.linalg.norm(pose)
