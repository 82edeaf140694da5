"""Shared test fixtures: every group, a seeded sampler, named tolerances."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lieswarm.backend import NUMPY
from lieswarm.groups import SE2, SE3, SO3, CustomGroup
from lieswarm.groups.so3 import skew

# so(3) given only by its matrices, and the Heisenberg algebra (nilpotent: a different
# structure entirely), both through CustomGroup and scipy's expm.
CUSTOM_SO3 = CustomGroup(np.array([skew(NUMPY, axis) for axis in np.eye(3)]), name="custom-so3")
HEISENBERG = CustomGroup(
    np.array(
        [
            [[0, 1, 0], [0, 0, 0], [0, 0, 0]],
            [[0, 0, 0], [0, 0, 1], [0, 0, 0]],
            [[0, 0, 1], [0, 0, 0], [0, 0, 0]],
        ],
        dtype=float,
    ),
    name="heisenberg",
    default_actuated=(0, 1),
)

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
EXAMPLE = EXAMPLES / "three_unicycles.toml"

ALL_GROUPS = [SE2(), SO3(), SE3(), CUSTOM_SO3, HEISENBERG]
GROUP_IDS = [group.name for group in ALL_GROUPS]

# Roundoff on O(1) matrices is ~1e-16; compositions of a few closed forms stay well below
# this. Used for identities that hold exactly in exact arithmetic.
EXACT = 1e-10
# scipy's expm and logm are accurate to ~1e-13 on these sizes; leave a margin.
EXPM = 1e-9

# Scales of tangent samples: exactly zero, near identity (the Taylor branches), around the
# branch switches (θ² = 1e-6 and 0.05), generic, and close to the cut locus θ = π.
SCALES = [0.0, 1e-9, 1e-7, 1e-3, 0.2236, 0.5, 1.0, 2.0, 3.0]


def rotation_angle(group, xi) -> float:
    """The rotation angle of a tangent vector, for deciding the injectivity domain."""
    if group.name == "SE2":
        return abs(float(xi[0]))
    if group.name in ("SO3", "SE3", "custom-so3"):
        return float(np.linalg.norm(xi[:3]))
    return 0.0


def sample_tangent(group, seed: int, scale: float) -> np.ndarray:
    """A tangent vector whose rotation angle is ``scale`` (others are N(0, 1)·max(scale, ·))."""
    rng = np.random.default_rng(seed)
    xi = rng.normal(size=group.dimension)
    angle = rotation_angle(group, xi)
    return xi * (scale / angle) if angle > 0 else xi * scale


def sample_element(group, seed: int, scale: float = 1.0) -> np.ndarray:
    return group.exp(sample_tangent(group, seed, scale))


def spring_class(power: int = 2):
    """A fresh ``Spring`` potential class, ½ k (|p_i - p_j|² - L²)^power (the docs' example for
    power 2). Each call makes a new class of the same name, as a notebook cell run again would."""
    from dataclasses import dataclass

    from lieswarm import PairPotential
    from lieswarm.backend import namespace_of

    @dataclass(frozen=True)
    class Spring(PairPotential):
        rest_length: float
        stiffness: float = 1.0
        parameter_fields = ("rest_length", "stiffness")

        def value(self, g_i, g_j, group_i, group_j):
            xp = namespace_of(g_i, g_j)
            delta = group_i.position(g_i) - group_j.position(g_j)
            return 0.5 * self.stiffness * (xp.sum_squares(delta) - self.rest_length**2) ** power

    return Spring


class StepClock:
    """A clock that moves by one unit (a second, or a unit of work) at each reading: a test's
    "more work than budget" then does not depend on the machine's speed."""

    def __init__(self):
        self.now = 0.0

    def __call__(self) -> float:
        self.now += 1.0
        return self.now
