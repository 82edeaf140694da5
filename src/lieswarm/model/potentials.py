"""Pair potentials between two agents, written once for every kind of number (theory §3).

A potential is a frozen dataclass. Its numeric fields listed in ``parameter_fields`` may
be replaced by CasADi symbols (:meth:`PairPotential.substitute`), so that a built solver is
reused when only those numbers change.

To add your own, subclass :class:`PairPotential` and write :meth:`~PairPotential.value`
with Python arithmetic and :mod:`lieswarm.backend` functions::

    @dataclass(frozen=True)
    class Spring(PairPotential):
        rest_length: float
        stiffness: float = 1.0
        parameter_fields = ("rest_length", "stiffness")

        def value(self, g_i, g_j, group_i, group_j):
            xp = namespace_of(g_i, g_j)
            delta = group_i.position(g_i) - group_j.position(g_j)
            return 0.5 * self.stiffness * (xp.sum_squares(delta) - self.rest_length**2) ** 2
"""

from __future__ import annotations

import abc
import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from lieswarm.backend import namespace_of

__all__ = ["CollisionBarrier", "PairPotential", "is_collision_barrier"]


class PairPotential(abc.ABC):
    """A potential ``V(g_i, g_j)`` acting on one edge of the formation graph."""

    #: Numeric fields that may change without rebuilding a solver.
    parameter_fields: ClassVar[tuple[str, ...]] = ()

    @abc.abstractmethod
    def value(self, g_i, g_j, group_i, group_j):
        """``V`` for configurations ``g_i``, ``g_j`` (matrices of any backend kind)."""

    def margin(self, g_i, g_j, group_i, group_j):
        """For a barrier, ``φ`` with domain ``φ > 0``; ``None`` for a smooth potential."""
        return None

    @property
    def is_barrier(self) -> bool:
        return type(self).margin is not PairPotential.margin

    def parameters(self) -> np.ndarray:
        return np.array([float(getattr(self, name)) for name in self.parameter_fields])

    def substitute(self, values) -> PairPotential:
        """A copy whose parameter fields take ``values`` (numbers or symbols)."""
        replacements = {name: values[index] for index, name in enumerate(self.parameter_fields)}
        return dataclasses.replace(self, **replacements)

    def structure_key(self) -> tuple:
        """Identity of the formula, without the parameter values."""
        fixed = {
            item.name: getattr(self, item.name)
            for item in dataclasses.fields(self)
            if item.name not in self.parameter_fields
        }
        # The class itself, not its name: two classes called alike (a potential redefined in a
        # notebook) are different formulas and must not share a built solver.
        return (type(self), tuple(sorted((k, repr(v)) for k, v in fixed.items())))

    def check(self) -> list[str]:
        """Problems with the parameter values, as ``"field: expected ..."`` lines."""
        return []

    def describe(self) -> str:
        return type(self).__name__


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float, np.floating, np.integer))


#: Largest safety distance accepted: φ = |Δp|² - d² is computed in double precision.
MAX_SAFETY_DISTANCE = 1e150


@dataclass(frozen=True)
class CollisionBarrier(PairPotential):
    """``V = σ / (2 φ)`` with ``φ = |p_i - p_j|² - d²`` (theory §3).

    ``p`` is the group's :meth:`~lieswarm.groups.MatrixLieGroup.position`: the translation
    for SE(2)/SE(3), the pointing direction ``R e₁`` for SO(3).

    Parameters
    ----------
    safety_distance
        ``d > 0``.
    sigma
        ``σ > 0``; ``None`` takes the paper's convention, the σ of the later agent of the
        pair, when the problem is assembled.
    """

    safety_distance: float
    sigma: float | None = None
    parameter_fields: ClassVar[tuple[str, ...]] = ("safety_distance", "sigma")

    def margin(self, g_i, g_j, group_i, group_j):
        xp = namespace_of(g_i, g_j)
        delta = group_i.position(g_i) - group_j.position(g_j)
        return self.margin_of_squares(xp.sum_squares(delta))

    def margin_of_squares(self, squared_distance):
        """``φ`` from ``|p_i - p_j|²`` (any backend)."""
        return squared_distance - self.safety_distance**2

    def value(self, g_i, g_j, group_i, group_j):
        return self.of_margin(self.margin(g_i, g_j, group_i, group_j))

    def of_margin(self, margin):
        """``V`` as a function of the margin ``φ`` (any backend)."""
        return self.sigma / (2 * margin)

    def slopes_of_margin(self, margin: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``V``, ``dV/dφ`` and ``d²V/dφ²`` at NumPy margins (the derivatives of :meth:`of_margin`)."""
        value = self.of_margin(margin)
        return value, -value / margin, 2 * value / margin**2

    def check(self) -> list[str]:
        problems = []
        d, sigma = self.safety_distance, self.sigma
        if not _is_number(d) or not np.isfinite(d) or d <= 0:
            problems.append(f"safety_distance: expected a positive number, got {d!r}")
        elif d > MAX_SAFETY_DISTANCE:
            # φ = |Δp|² - d² must stay finite in double precision.
            problems.append(
                f"safety_distance: expected a number below {MAX_SAFETY_DISTANCE:g} (d² must be finite), got {d!r}"
            )
        if sigma is None:
            problems.append("sigma: unresolved (None); assemble the problem to take the later agent's sigma")
        elif not _is_number(sigma) or not np.isfinite(sigma) or sigma <= 0:
            problems.append(f"sigma: expected a positive number, got {sigma!r}")
        return problems

    def describe(self) -> str:
        sigma = "later agent's" if self.sigma is None else f"{float(self.sigma):g}"
        return f"CollisionBarrier(d={float(self.safety_distance):g}, sigma={sigma})"


def is_collision_barrier(potential: PairPotential) -> bool:
    """Whether ``potential`` is lieswarm's own :class:`CollisionBarrier`, whose properties the
    solvers and guesses rely on (a function of relative positions, ``σ/(2φ)``, curvature fading
    as σ/r⁴); a subclass may change any of them."""
    return type(potential) is CollisionBarrier
