"""The interface every matrix Lie group implements."""

from __future__ import annotations

import abc
from functools import cached_property

import numpy as np

from lieswarm.backend import namespace_of
from lieswarm.groups._algebra import MatrixLieAlgebra

__all__ = ["MatrixLieGroup"]


class MatrixLieGroup(abc.ABC):
    """A matrix Lie group ``G ⊂ GL(N)`` with a fixed basis of its algebra.

    Groups are stateless descriptors; elements are plain ``(N, N)`` matrices of any kind
    that :mod:`lieswarm.backend` knows (NumPy, CasADi, SymPy). Algebra elements are
    coefficient vectors ``(n,)`` in the basis :attr:`basis`.

    Subclasses set the class attributes and implement :meth:`exp`, :meth:`log`,
    :meth:`from_pose` and :meth:`to_pose`. Everything else is derived here once.
    """

    #: Short name used in scenario files, e.g. ``"SE2"``.
    name: str = "abstract"
    #: Number of coordinates of a pose (e.g. 3 for ``[x, y, theta]``).
    pose_size: int = 0
    #: Names of the pose coordinates, for CSV headers and error messages.
    pose_labels: tuple[str, ...] = ()
    #: Basis indices actuated by default (theory §1).
    default_actuated: tuple[int, ...] = ()
    #: Dimension of :meth:`position`, the point the collision barrier acts on.
    position_dimension: int = 0

    # --- what each group supplies --------------------------------------------------------
    @property
    @abc.abstractmethod
    def basis(self) -> np.ndarray:
        """Basis matrices ``(n, N, N)`` in the order of theory §1."""

    @property
    def basis_names(self) -> tuple[str, ...]:
        return tuple(f"E{a + 1}" for a in range(self.basis.shape[0]))

    @abc.abstractmethod
    def exp(self, xi):
        """Group exponential of coefficients ``xi`` (n,) -> matrix (N, N)."""

    @abc.abstractmethod
    def log(self, g):
        """Coefficients (n,) of the principal logarithm of ``g`` (N, N)."""

    @abc.abstractmethod
    def from_pose(self, pose):
        """Matrix (N, N) of a pose vector (:attr:`pose_size`,)."""

    @abc.abstractmethod
    def to_pose(self, g):
        """Pose vector (:attr:`pose_size`,) of a matrix (N, N)."""

    def position(self, g):
        """The point (:attr:`position_dimension`,) that collision barriers keep apart.

        For SE(n) this is the translation; SO(3) uses the pointing direction (theory §3).
        """
        return self.translation(g)

    def translation(self, g):
        """Translation part (N-1,) of a homogeneous matrix (N, N)."""
        xp = namespace_of(g)
        size = self.matrix_size
        return xp.vector([g[row, size - 1] for row in range(size - 1)])

    def validate_pose(self, pose: np.ndarray) -> str | None:
        """Why a numeric pose is not acceptable, or None. Shape is checked by the caller."""
        if not np.all(np.isfinite(pose)):
            return "expected finite numbers"
        return None

    def normalize_pose(self, pose: np.ndarray) -> np.ndarray:
        """The nearest acceptable pose (e.g. a unit quaternion); identity by default."""
        return np.asarray(pose, dtype=float)

    def sample(self, rng: np.random.Generator, scale: float = 1.0) -> np.ndarray:
        """A random element ``exp(xi)`` with ``xi ~ N(0, scale^2)`` coefficients."""
        return self.exp(rng.normal(scale=scale, size=self.dimension))

    # --- derived once for every group -------------------------------------------------
    @cached_property
    def algebra(self) -> MatrixLieAlgebra:
        return MatrixLieAlgebra(self.basis, self.basis_names)

    @property
    def dimension(self) -> int:
        return self.basis.shape[0]

    @property
    def matrix_size(self) -> int:
        return self.basis.shape[1]

    def identity(self) -> np.ndarray:
        return np.eye(self.matrix_size)

    def hat(self, xi):
        return self.algebra.hat(xi)

    def vee(self, matrix):
        return self.algebra.vee(matrix)

    def compose(self, g, h):
        xp = namespace_of(g, h)
        return xp.matmul(g, h)

    def inverse(self, g):
        """Inverse of ``g``. Homogeneous groups override this with the closed form."""
        xp = namespace_of(g)
        return xp.solve(g, xp.eye(self.matrix_size))

    def between(self, g, h):
        """``g^{-1} h``, the relative configuration of ``h`` seen from ``g``."""
        return self.compose(self.inverse(g), h)

    def adjoint(self, g):
        """Matrix (n, n) of ``Ad_g``: column a is ``vee(g E_a g^{-1})``."""
        xp = namespace_of(g)
        g_inverse = self.inverse(g)
        columns = [
            self.vee(xp.matmul(xp.matmul(g, xp.constant(basis_matrix)), g_inverse))
            for basis_matrix in self.basis
        ]
        return xp.transpose(xp.matrix([xp.entries(column) for column in columns]))

    def interpolate(self, g, h, fraction):
        """The geodesic ``g exp(fraction * log(g^{-1} h))`` (fraction in [0, 1])."""
        return self.compose(g, self.exp(fraction * self.log(self.between(g, h))))

    def distance(self, g, h) -> float:
        """``|log(g^{-1} h)|``, a left-invariant distance in coefficients (NumPy only)."""
        return float(np.linalg.norm(self.log(self.between(np.asarray(g), np.asarray(h)))))

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"

    def __eq__(self, other) -> bool:
        return type(self) is type(other)

    def __hash__(self) -> int:
        return hash(type(self).__name__)


class HomogeneousGroup(MatrixLieGroup):
    """Groups of homogeneous matrices ``[[R, t], [0, 1]]`` (SE(2), SE(3))."""

    def inverse(self, g):
        xp = namespace_of(g)
        size = self.matrix_size
        rotation_t = xp.transpose(xp.block(g, slice(0, size - 1), slice(0, size - 1)))
        translation = xp.block(g, slice(0, size - 1), slice(size - 1, size))
        back = -xp.matmul(rotation_t, translation)
        rows = [
            [rotation_t[i, j] for j in range(size - 1)] + [back[i, 0]]
            for i in range(size - 1)
        ]
        rows.append([0.0] * (size - 1) + [1.0])
        return xp.matrix(rows)
