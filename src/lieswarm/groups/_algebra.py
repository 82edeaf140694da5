"""A matrix Lie algebra in coordinates, built from its basis matrices (theory §1)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from lieswarm.backend import namespace_of

__all__ = ["MatrixLieAlgebra", "SplittingReport"]

# Basis matrices are exact small integers or simple floats; residuals above this are a
# basis that is not closed under the bracket, not roundoff.
_CLOSURE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class SplittingReport:
    """Which of the Proposition's inclusions hold for an actuated subset.

    Attributes
    ----------
    actuated, unactuated
        Basis indices spanning 𝔯 and 𝔰.
    failures
        One human-readable line per failing inclusion, naming a bracket that leaves the
        subspace, e.g. ``"[r, r] ⊆ s fails: [E1, E2] has a component along E1"``.
    """

    actuated: tuple[int, ...]
    unactuated: tuple[int, ...]
    failures: tuple[str, ...] = field(default_factory=tuple)

    @property
    def holds(self) -> bool:
        return not self.failures

    @property
    def failed_inclusions(self) -> tuple[str, ...]:
        """The failing inclusions, as ``"[s,s]⊆s"``, ``"[s,r]⊆r"`` or ``"[r,r]⊆s"``."""
        return tuple(line.split(" fails")[0].replace(" ", "") for line in self.failures)


class MatrixLieAlgebra:
    """A Lie algebra spanned by matrices ``E_1 ... E_n``, used through coefficient vectors.

    Parameters
    ----------
    basis
        Array ``(n, N, N)`` of basis matrices. They must be linearly independent and
        closed under the commutator.
    names
        Optional display names of the basis elements (default ``E1 ... En``).

    Notes
    -----
    Conventions (theory §1): ``[E_a, E_b] = sum_k c^k_ab E_k`` with ``c[k, a, b]``;
    ``(ad_xi eta)^k = sum_ab xi^a eta^b c^k_ab``; ``(ad*_xi mu)_b = sum_ak xi^a c^k_ab mu_k``.
    Covectors are coefficient vectors in the dual basis.
    """

    def __init__(self, basis: np.ndarray, names: Sequence[str] | None = None):
        basis = np.asarray(basis, dtype=float)
        if basis.ndim != 3 or basis.shape[1] != basis.shape[2]:
            raise ValueError(f"basis: expected an array (n, N, N) of square matrices, got shape {basis.shape}")
        if not np.all(np.isfinite(basis)):
            raise ValueError("basis: expected finite entries")
        dimension, size, _ = basis.shape
        flat = basis.reshape(dimension, size * size).T  # column a is vec(E_a), row-major
        if np.linalg.matrix_rank(flat) < dimension:
            raise ValueError("basis: expected linearly independent matrices")
        self.basis = basis
        self.dimension = dimension
        self.matrix_size = size
        self.names = tuple(names) if names is not None else tuple(f"E{a + 1}" for a in range(dimension))
        if len(self.names) != dimension:
            raise ValueError(f"names: expected {dimension} names, got {len(self.names)}")
        # vee as a constant linear map on the row-major entries: exact on the algebra.
        self._vee_matrix = np.linalg.pinv(flat)
        self.structure_constants = self._compute_structure_constants(flat)
        # ad_matrices[a] is the matrix of ad_{E_a}: (ad_{E_a})[k, b] = c^k_ab.
        self.ad_matrices = np.transpose(self.structure_constants, (1, 0, 2)).copy()

    def _compute_structure_constants(self, flat: np.ndarray) -> np.ndarray:
        n = self.dimension
        constants = np.zeros((n, n, n))
        for a in range(n):
            for b in range(n):
                commutator = self.basis[a] @ self.basis[b] - self.basis[b] @ self.basis[a]
                coefficients = self._vee_matrix @ commutator.reshape(-1)
                residual = flat @ coefficients - commutator.reshape(-1)
                scale = 1.0 + np.abs(commutator).max()
                if np.abs(residual).max() > _CLOSURE_TOLERANCE * scale:
                    raise ValueError(
                        f"basis: not closed under the bracket: [{self.names[a]}, {self.names[b]}] "
                        "is not a combination of the basis matrices"
                    )
                constants[:, a, b] = coefficients
        constants[np.abs(constants) < 1e-14] = 0.0
        return constants

    # --- coefficient maps -------------------------------------------------------------
    def hat(self, xi):
        """Matrix ``sum_a xi^a E_a`` of a coefficient vector ``xi`` (n,)."""
        xp = namespace_of(xi)
        return xp.linear_combination(xi, self.basis)

    def vee(self, matrix):
        """Coefficient vector (n,) of an algebra matrix (N, N); inverse of :meth:`hat`."""
        xp = namespace_of(matrix)
        return xp.matmul(xp.constant(self._vee_matrix), xp.flatten(matrix))

    def ad(self, xi):
        """Matrix (n, n) of ``ad_xi`` acting on coefficient vectors."""
        xp = namespace_of(xi)
        return xp.linear_combination(xi, self.ad_matrices)

    def bracket(self, xi, eta):
        """Coefficients of ``[xi, eta]``, computed from the structure constants."""
        xp = namespace_of(xi, eta)
        return xp.matmul(self.ad(xi), eta)

    def ad_star(self, xi, mu):
        """Coefficients of ``ad*_xi mu``: ``(ad_xi)^T mu``, so ``<ad*_xi mu, eta> = <mu, [xi, eta]>``."""
        xp = namespace_of(xi, mu)
        return xp.matmul(xp.transpose(self.ad(xi)), mu)

    @property
    def trace_metric(self) -> np.ndarray:
        """Gram matrix ``M_ab = tr(E_a^T E_b)`` (n, n)."""
        return np.einsum("aij,bij->ab", self.basis, self.basis)

    # --- the Proposition's splitting -------------------------------------------------
    def check_splitting(self, actuated: Sequence[int]) -> SplittingReport:
        """Check ``[s,s] ⊆ s``, ``[s,r] ⊆ r`` and ``[r,r] ⊆ s`` for 𝔯 = span(actuated).

        Never raises for a failing inclusion: the report lists each one.
        """
        actuated = tuple(int(index) for index in actuated)
        unactuated = tuple(index for index in range(self.dimension) if index not in actuated)
        checks = (
            ("[s, s] ⊆ s", unactuated, unactuated, unactuated),
            ("[s, r] ⊆ r", unactuated, actuated, actuated),
            ("[r, r] ⊆ s", actuated, actuated, unactuated),
        )
        failures = []
        for label, left, right, target in checks:
            outside = [k for k in range(self.dimension) if k not in target]
            witness = None
            for a in left:
                for b in right:
                    leaking = [k for k in outside if abs(self.structure_constants[k, a, b]) > 1e-12]
                    if leaking:
                        witness = (a, b, leaking[0])
                        break
                if witness:
                    break
            if witness:
                a, b, k = witness
                failures.append(
                    f"{label} fails: [{self.names[a]}, {self.names[b]}] has a component along {self.names[k]}"
                )
        return SplittingReport(actuated, unactuated, tuple(failures))
