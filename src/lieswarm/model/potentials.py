"""Potentials, written once for every kind of number (theory §3 and §9).

A :class:`PairPotential` acts on an edge of the formation graph (two agents); an
:class:`AgentPotential` acts on one agent alone (a static obstacle, a wall, a no-fly band).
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

and a single-agent potential the same way, from :class:`AgentPotential` (``value(g, group)``),
for instance a wall ``y >= 0`` kept by a barrier::

    @dataclass(frozen=True)
    class Wall(AgentPotential):
        sigma: float = 1.0
        parameter_fields = ("sigma",)

        def margin(self, g, group):
            return group.position(g)[1]

        def value(self, g, group):
            return self.sigma / (2 * self.margin(g, group))
"""

from __future__ import annotations

import abc
import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from lieswarm.backend import namespace_of

__all__ = [
    "AgentPotential",
    "CollisionBarrier",
    "ObstacleBarrier",
    "PairPotential",
    "Potential",
    "barrier_of_margin",
    "barrier_slopes",
    "is_collision_barrier",
    "is_obstacle_barrier",
]


class Potential:
    """What pair and single-agent potentials share: parameters, structure and checks."""

    #: Numeric fields that may change without rebuilding a solver.
    parameter_fields: ClassVar[tuple[str, ...]] = ()

    def parameters(self) -> np.ndarray:
        return np.array([float(getattr(self, name)) for name in self.parameter_fields])

    def substitute(self, values) -> Potential:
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


class PairPotential(Potential):
    """A potential ``V(g_i, g_j)`` acting on one edge of the formation graph."""

    @abc.abstractmethod
    def value(self, g_i, g_j, group_i, group_j):
        """``V`` for configurations ``g_i``, ``g_j`` (matrices of any backend kind)."""

    def margin(self, g_i, g_j, group_i, group_j):
        """For a barrier, ``φ`` with domain ``φ > 0``; ``None`` for a smooth potential."""
        return None

    @property
    def is_barrier(self) -> bool:
        return type(self).margin is not PairPotential.margin


class AgentPotential(Potential):
    """A potential ``V(g)`` acting on one agent alone: a static obstacle, a wall (theory §9)."""

    @abc.abstractmethod
    def value(self, g, group):
        """``V`` for the configuration ``g`` (a matrix of any backend kind) of an agent of ``group``."""

    def margin(self, g, group):
        """For a barrier, ``ψ`` with domain ``ψ > 0``; ``None`` for a smooth potential."""
        return None

    @property
    def is_barrier(self) -> bool:
        return type(self).margin is not AgentPotential.margin

    def clearance(self, position: np.ndarray) -> float | None:
        """The distance from a position (NumPy, ``(d,)``) to the keep-out boundary, where it means one."""
        return None


def barrier_of_margin(sigma, margin):
    """``V = σ / (2 φ)``: the barrier of theory §3 and §9 as a function of its margin (any backend)."""
    return sigma / (2 * margin)


def barrier_slopes(sigma, margin: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``V``, ``dV/dφ`` and ``d²V/dφ²`` of :func:`barrier_of_margin` at NumPy margins."""
    value = barrier_of_margin(sigma, margin)
    return value, -value / margin, 2 * value / margin**2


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
        return barrier_of_margin(self.sigma, margin)

    def slopes_of_margin(self, margin: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``V``, ``dV/dφ`` and ``d²V/dφ²`` at NumPy margins (the derivatives of :meth:`of_margin`)."""
        return barrier_slopes(self.sigma, margin)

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


#: How far an SO(3) obstacle's centre may be from unit length.
UNIT_TOLERANCE = 1e-6


@dataclass(frozen=True)
class ObstacleBarrier(AgentPotential):
    """``V = σ / (2 ψ)`` with ``ψ = |p - c|² - r²``: a static obstacle (theory §9).

    ``p`` is the group's :meth:`~lieswarm.groups.MatrixLieGroup.position`, as for the pairs: the
    translation for SE(2)/SE(3) (a disc or a ball of radius ``r`` around ``c``), the pointing
    direction ``R e₁`` for SO(3) (``c`` a unit direction, ``r`` a chord below 2: a keep-out cone
    of half-angle ``2 asin(r/2)`` around ``c``).

    Parameters
    ----------
    center
        ``c`` ``(d,)``, as a tuple of floats.
    radius
        ``r > 0``.
    sigma
        ``σ > 0``.
    """

    center: tuple[float, ...]
    radius: float
    sigma: float = 1.0
    parameter_fields: ClassVar[tuple[str, ...]] = ("radius", "sigma")

    def __post_init__(self):
        object.__setattr__(self, "center", tuple(float(value) for value in np.ravel(self.center)))

    def margin(self, g, group):
        xp = namespace_of(g)
        delta = group.position(g) - xp.constant(np.asarray(self.center))
        return xp.sum_squares(delta) - self.radius**2

    def value(self, g, group):
        return barrier_of_margin(self.sigma, self.margin(g, group))

    def slopes_of_margin(self, margin: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``V``, ``dV/dψ`` and ``d²V/dψ²`` at NumPy margins."""
        return barrier_slopes(self.sigma, margin)

    def clearance(self, position: np.ndarray) -> float:
        """``|p - c| - r``: negative inside the keep-out region."""
        return float(np.linalg.norm(np.asarray(position, dtype=float) - np.asarray(self.center)) - self.radius)

    def check_for(self, group) -> list[str]:
        """:meth:`check`, and the centre's fit to ``group``'s positions."""
        problems = self.check()
        dimension = group.position_dimension
        if len(self.center) != dimension:
            problems.append(f"center: expected {dimension} numbers for {group.name}, got {len(self.center)}")
        elif group.position_kind == "direction":
            length = float(np.linalg.norm(self.center))
            if abs(length - 1.0) > UNIT_TOLERANCE:
                problems.append(f"center: expected a unit direction for {group.name}, got length {length:.9g}")
            elif _is_number(self.radius) and self.radius >= 2:
                problems.append(f"radius: expected a chord below 2 on {group.name}, got {self.radius!r}")
        return problems

    def check(self) -> list[str]:
        problems = []
        if not all(np.isfinite(self.center)):
            problems.append(f"center: expected finite numbers, got {list(self.center)}")
        for name in ("radius", "sigma"):
            value = getattr(self, name)
            if not _is_number(value) or not np.isfinite(value) or value <= 0:
                problems.append(f"{name}: expected a positive number, got {value!r}")
        return problems

    def describe(self) -> str:
        center = ", ".join(f"{value:g}" for value in self.center)
        return f"ObstacleBarrier(center=[{center}], r={float(self.radius):g}, sigma={float(self.sigma):g})"


def is_obstacle_barrier(potential: AgentPotential) -> bool:
    """Whether ``potential`` is lieswarm's own :class:`ObstacleBarrier` (a ball around a point,
    whose side the exploration's windings and the guesses' detours know)."""
    return type(potential) is ObstacleBarrier


def is_collision_barrier(potential: PairPotential) -> bool:
    """Whether ``potential`` is lieswarm's own :class:`CollisionBarrier`, whose properties the
    solvers and guesses rely on (a function of relative positions, ``σ/(2φ)``, curvature fading
    as σ/r⁴); a subclass may change any of them."""
    return type(potential) is CollisionBarrier
