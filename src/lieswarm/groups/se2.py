"""SE(2): planar rigid motions, the unicycle's configuration space."""

from __future__ import annotations

import numpy as np

from lieswarm.backend import namespace_of
from lieswarm.groups._base import HomogeneousGroup
from lieswarm.groups._coefficients import (
    half_angle_cot,
    one_minus_cos_over_angle_squared,
    sin_over_angle,
)

__all__ = ["SE2"]


class SE2(HomogeneousGroup):
    """SE(2) as 3×3 homogeneous matrices ``[[R(θ), p], [0, 1]]``.

    Basis (the paper's, theory §1): ``E1`` rotation, ``E2`` forward (body x), ``E3``
    lateral (body y), with ``[E1, E2] = E3``, ``[E3, E1] = E2``, ``[E2, E3] = 0``. A tangent
    vector is ``(ω, v_forward, v_lateral)`` in the body frame. Pose: ``[x, y, θ]``.
    """

    name = "SE2"
    pose_size = 3
    pose_labels = ("x", "y", "theta")
    default_actuated = (0, 1)
    position_dimension = 2

    _BASIS = np.array(
        [
            [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]],
            [[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]],
            [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]],
        ]
    )

    @property
    def basis(self) -> np.ndarray:
        return self._BASIS

    @property
    def basis_names(self) -> tuple[str, ...]:
        return ("E1", "E2", "E3")

    def exp(self, xi):
        xp = namespace_of(xi)
        angle, forward, lateral = xi[0], xi[1], xi[2]
        angle_squared = angle * angle
        a = sin_over_angle(xp, angle_squared)
        b = angle * one_minus_cos_over_angle_squared(xp, angle_squared)
        cos, sin = xp.cos(angle), xp.sin(angle)
        return xp.matrix(
            [
                [cos, -sin, a * forward - b * lateral],
                [sin, cos, b * forward + a * lateral],
                [0.0, 0.0, 1.0],
            ]
        )

    def log(self, g):
        xp = namespace_of(g)
        angle = xp.atan2(g[1, 0], g[0, 0])
        # V^{-1} = [[α, β], [-β, α]] with α = (θ/2) cot(θ/2), β = θ/2.
        alpha = half_angle_cot(xp, angle * angle)
        beta = angle / 2.0
        x, y = g[0, 2], g[1, 2]
        return xp.vector([angle, alpha * x + beta * y, -beta * x + alpha * y])

    def from_pose(self, pose):
        xp = namespace_of(pose)
        x, y, angle = pose[0], pose[1], pose[2]
        cos, sin = xp.cos(angle), xp.sin(angle)
        return xp.matrix([[cos, -sin, x], [sin, cos, y], [0.0, 0.0, 1.0]])

    def to_pose(self, g):
        xp = namespace_of(g)
        return xp.vector([g[0, 2], g[1, 2], xp.atan2(g[1, 0], g[0, 0])])

    def rotation_angle(self, g):
        xp = namespace_of(g)
        return xp.atan2(g[1, 0], g[0, 0])
