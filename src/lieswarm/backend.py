"""One formula, three kinds of number.

Every Lie-group and potential formula in lieswarm is written once against the small
namespace returned by :func:`namespace_of`. The same code then evaluates

* with NumPy arrays (vectors are 1-D arrays of shape ``(n,)``, matrices ``(r, c)``),
* with CasADi symbols or numbers (``SX``, ``MX``, ``DM``; vectors are columns ``(n, 1)``),
* with SymPy expressions (vectors are ``Matrix`` columns ``(n, 1)``), for printing equations.

Formulas never branch in Python on the *value* of an argument. A branch that exists for
numerical safety (a Taylor series near zero) goes through :meth:`Namespace.series_branch`,
which evaluates both sides on safe arguments for NumPy and CasADi (so that no NaN reaches a
derivative) and keeps only the exact side for SymPy, which needs no guard.

Custom pair potentials may use this module too: ``xp = namespace_of(p_i, p_j)``, then
``xp.sqrt``, ``xp.sum_squares`` and friends.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from typing import Any

import casadi
import numpy as np
import scipy.linalg

__all__ = [
    "CasadiNamespace",
    "Namespace",
    "NumpyNamespace",
    "SympyNamespace",
    "is_casadi",
    "is_sympy",
    "namespace_of",
]

_CASADI_TYPES = (casadi.SX, casadi.MX, casadi.DM)


def is_casadi(value: Any) -> bool:
    """True when ``value`` is a CasADi matrix (symbolic or numeric)."""
    return isinstance(value, _CASADI_TYPES)


def _sympy():
    """SymPy, imported on first use (it takes a third of a second; numeric work never needs it)."""
    import sympy

    return sympy


def is_sympy(value: Any) -> bool:
    """True when ``value`` is a SymPy expression or matrix."""
    # Nothing can be a SymPy object before SymPy is imported.
    sympy = sys.modules.get("sympy")
    return sympy is not None and isinstance(value, (sympy.Basic, sympy.MatrixBase))


class Namespace:
    """Operations that group and potential formulas may use.

    Subclasses implement them for one kind of number. Python arithmetic (``+``, ``*``,
    ``/``, ``**``) and indexing ``x[i]``, ``A[i, j]`` work on every kind directly.
    """

    name = "abstract"

    # --- scalar functions --------------------------------------------------------------
    def sin(self, x):
        raise NotImplementedError

    def cos(self, x):
        raise NotImplementedError

    def sqrt(self, x):
        raise NotImplementedError

    def atan2(self, y, x):
        raise NotImplementedError

    def where(self, condition, if_true, if_false):
        """Elementwise choice. Both sides are evaluated: give the unused side safe input."""
        raise NotImplementedError

    def logical_and(self, a, b):
        raise NotImplementedError

    def series_branch(
        self,
        square: Any,
        exact: Callable[[Any], Any],
        series: Callable[[Any], Any],
        threshold: float,
    ):
        """Evaluate ``exact(square)`` or, for ``square < threshold``, ``series(square)``.

        ``exact`` is called on a safe argument (1.0) inside the series region, so its
        value and its derivatives stay finite there.
        """
        small = square < threshold
        safe_square = self.where(small, 1.0, square)
        return self.where(small, series(square), exact(safe_square))

    # --- construction ----------------------------------------------------------------
    def vector(self, entries: Sequence[Any]):
        raise NotImplementedError

    def matrix(self, rows: Sequence[Sequence[Any]]):
        raise NotImplementedError

    def constant(self, array: np.ndarray):
        """A NumPy constant in this namespace's kind (vector or matrix)."""
        raise NotImplementedError

    def eye(self, size: int):
        return self.constant(np.eye(size))

    # --- linear algebra ----------------------------------------------------------------
    def matmul(self, a, b):
        raise NotImplementedError

    def transpose(self, a):
        raise NotImplementedError

    def solve(self, a, b):
        raise NotImplementedError

    def expm(self, a):
        raise NotImplementedError

    def logm(self, a):
        """Principal matrix logarithm (CasADi: a series valid near the identity)."""
        raise NotImplementedError

    def linear_combination(self, coefficients, matrices: np.ndarray):
        """``sum_a coefficients[a] * matrices[a]`` for a constant stack ``(n, r, c)``."""
        total = 0
        for index in range(matrices.shape[0]):
            if not np.any(matrices[index]):
                continue
            total = total + coefficients[index] * self.constant(matrices[index])
        if isinstance(total, int):
            return self.constant(np.zeros(matrices.shape[1:]))
        return total

    def flatten(self, a):
        """Entries of a matrix in row-major order, as a vector."""
        rows, columns = self.shape(a)
        return self.vector([a[i, j] for i in range(rows) for j in range(columns)])

    def shape(self, a) -> tuple[int, int]:
        shape = tuple(a.shape)
        if len(shape) == 1:
            return (shape[0], 1)
        return (int(shape[0]), int(shape[1]))

    def length(self, vector) -> int:
        return self.shape(vector)[0] * self.shape(vector)[1]

    def entries(self, vector) -> list[Any]:
        return [vector[index] for index in range(self.length(vector))]

    def block(self, matrix, rows: slice, columns: slice):
        return matrix[rows, columns]

    def dot(self, a, b):
        return sum(a[index] * b[index] for index in range(self.length(a)))

    def sum_squares(self, a):
        return self.dot(a, a)

    def trace(self, a):
        size = self.shape(a)[0]
        return sum(a[index, index] for index in range(size))


class NumpyNamespace(Namespace):
    name = "numpy"

    def sin(self, x):
        return np.sin(x)

    def cos(self, x):
        return np.cos(x)

    def sqrt(self, x):
        return np.sqrt(x)

    def atan2(self, y, x):
        return np.arctan2(y, x)

    def where(self, condition, if_true, if_false):
        return np.where(condition, if_true, if_false)

    def logical_and(self, a, b):
        return np.logical_and(a, b)

    def vector(self, entries):
        return np.array([np.asarray(entry, dtype=float).reshape(()) for entry in entries])

    def matrix(self, rows):
        return np.array([[np.asarray(entry, dtype=float).reshape(()) for entry in row] for row in rows])

    def constant(self, array):
        return np.array(array, dtype=float)

    def matmul(self, a, b):
        return np.asarray(a) @ np.asarray(b)

    def transpose(self, a):
        return np.asarray(a).T

    def solve(self, a, b):
        return np.linalg.solve(a, b)

    def expm(self, a):
        return scipy.linalg.expm(a)

    def logm(self, a):
        return np.real(scipy.linalg.logm(a))

    def linear_combination(self, coefficients, matrices):
        return np.tensordot(np.asarray(coefficients, dtype=float), matrices, axes=1)

    def flatten(self, a):
        return np.asarray(a).reshape(-1)

    def dot(self, a, b):
        return np.dot(np.asarray(a).reshape(-1), np.asarray(b).reshape(-1))

    def entries(self, vector):
        return list(np.asarray(vector).reshape(-1))

    def trace(self, a):
        return np.trace(a)


class CasadiNamespace(Namespace):
    name = "casadi"

    def sin(self, x):
        return casadi.sin(x)

    def cos(self, x):
        return casadi.cos(x)

    def sqrt(self, x):
        return casadi.sqrt(x)

    def atan2(self, y, x):
        return casadi.atan2(y, x)

    def where(self, condition, if_true, if_false):
        return casadi.if_else(condition, if_true, if_false)

    def logical_and(self, a, b):
        return casadi.logic_and(a, b)

    def vector(self, entries):
        return casadi.vertcat(*entries)

    def matrix(self, rows):
        return casadi.vertcat(*[casadi.horzcat(*row) for row in rows])

    def constant(self, array):
        array = np.asarray(array, dtype=float)
        if array.ndim == 1:
            array = array.reshape(-1, 1)
        return casadi.DM(array)

    def matmul(self, a, b):
        return casadi.mtimes(a, b)

    def transpose(self, a):
        return casadi.transpose(a)

    def solve(self, a, b):
        return casadi.solve(a, b)

    def expm(self, a):
        return _casadi_expm(a)

    def logm(self, a):
        return _casadi_logm(a)

    def dot(self, a, b):
        return casadi.dot(a, b)

    def sum_squares(self, a):
        return casadi.sumsqr(a)

    def trace(self, a):
        return casadi.trace(a)


class SympyNamespace(Namespace):
    name = "sympy"

    def sin(self, x):
        return _sympy().sin(x)

    def cos(self, x):
        return _sympy().cos(x)

    def sqrt(self, x):
        return _sympy().sqrt(x)

    def atan2(self, y, x):
        return _sympy().atan2(y, x)

    def where(self, condition, if_true, if_false):
        return _sympy().Piecewise((if_true, condition), (if_false, True))

    def logical_and(self, a, b):
        return _sympy().And(a, b)

    def series_branch(self, square, exact, series, threshold):
        # Symbolic expressions have no cancellation error: keep the exact formula.
        return exact(square)

    def vector(self, entries):
        return _sympy().Matrix([_exact(entry) for entry in entries])

    def matrix(self, rows):
        return _sympy().Matrix([[_exact(entry) for entry in row] for row in rows])

    def constant(self, array):
        array = np.asarray(array, dtype=float)
        if array.ndim == 1:
            array = array.reshape(-1, 1)
        return _sympy().Matrix(array.tolist()).applyfunc(_sympy().nsimplify)

    def matmul(self, a, b):
        return a * b

    def transpose(self, a):
        return a.T

    def solve(self, a, b):
        return a.LUsolve(b)

    def expm(self, a):
        return a.exp()

    def logm(self, a):
        return a.log()


def _exact(value):
    """Plain floats in symbolic matrices become exact rationals (0.5 -> 1/2)."""
    if isinstance(value, (float, np.floating)):
        return _sympy().nsimplify(float(value), rational=True)
    return value


NUMPY = NumpyNamespace()
CASADI = CasadiNamespace()
SYMPY = SympyNamespace()


def namespace_of(*values: Any) -> Namespace:
    """The namespace for a mix of arguments: SymPy beats CasADi beats NumPy."""
    if any(is_sympy(value) for value in values):
        return SYMPY
    if any(is_casadi(value) for value in values):
        return CASADI
    return NUMPY


def _casadi_expm(a):
    """Matrix exponential for CasADi values by scaling and squaring a [6/6] Padé form.

    The scaling 2**-8 is fixed because a symbolic graph cannot choose it from the value.
    For ||a|| <= 64 the scaled argument has norm <= 1/4; the [6/6] Padé remainder there is
    about (6!)^2 / (12! 13!) * (1/4)^13 ~ 3e-21, far below roundoff, and the eight
    squarings amplify the relative error by at most 2^8. The tests compare it with
    ``scipy.linalg.expm``.
    """
    squarings = 8
    size = a.shape[0]
    scaled = a / (2.0**squarings)
    # [6/6] Padé coefficients c_k = (12-k)! 6! / (12! k! (6-k)!).
    coefficients = [1.0, 1 / 2, 5 / 44, 1 / 66, 1 / 792, 1 / 15840, 1 / 665280]
    identity = casadi.DM.eye(size)
    power = identity
    numerator = coefficients[0] * identity
    denominator = coefficients[0] * identity
    for order in range(1, 7):
        power = casadi.mtimes(power, scaled)
        numerator = numerator + coefficients[order] * power
        denominator = denominator + ((-1) ** order) * coefficients[order] * power
    result = casadi.solve(denominator, numerator)
    for _ in range(squarings):
        result = casadi.mtimes(result, result)
    return result


def _casadi_logm(a):
    """Matrix logarithm for CasADi values: ``log(I + X) = X - X²/2 + X³/3 - ...``.

    A symbolic graph cannot take square roots of a matrix to scale the argument, so this
    is a truncated series, accurate where it is used: at configurations near the identity
    (terminal residuals ``g_goal^{-1} g(T)`` close to convergence). Sixteen terms leave a
    remainder below ||X||^17/17, i.e. 1e-18 at ||X|| = 0.1.
    """
    size = a.shape[0]
    deviation = a - casadi.DM.eye(size)
    power = deviation
    result = deviation
    for order in range(2, 17):
        power = casadi.mtimes(power, deviation)
        result = result + ((-1) ** (order + 1) / order) * power
    return result
