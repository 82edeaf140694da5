"""Agents: a left-invariant control system with a quadratic energy (theory §2)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from lieswarm.backend import namespace_of
from lieswarm.groups import MatrixLieGroup, SplittingReport

__all__ = ["Agent", "Metric"]

Metric = str | Sequence[float]


def _as_configuration(group: MatrixLieGroup, value, field_name: str) -> np.ndarray:
    """A matrix (N, N) from a pose vector or a matrix."""
    array = np.asarray(value, dtype=float)
    size = group.matrix_size
    if array.shape == (size, size):
        return array.copy()
    if array.shape == (group.pose_size,):
        reason = group.validate_pose(array)
        if reason:
            raise ValueError(f"{field_name}: {reason}")
        return np.asarray(group.from_pose(array), dtype=float)
    raise ValueError(
        f"{field_name}: expected a {group.name} pose of {group.pose_size} numbers "
        f"[{', '.join(group.pose_labels)}] or a {size}x{size} matrix, got shape {array.shape}"
    )


@dataclass(frozen=True, eq=False)
class Agent:
    """One agent ``ġ = g u`` with ``u = sum_{w in r} u^w E_w`` and energy ``½ uᵀ M u``.

    Parameters
    ----------
    name
        Unique name within a problem.
    group
        The agent's configuration group.
    start, goal
        Configurations at ``t = 0`` and ``t = T``: a pose (e.g. ``[x, y, θ]`` for SE(2)) or a
        matrix. Stored as matrices.
    actuated
        Basis indices spanning the actuated subspace 𝔯 (default: the group's, e.g.
        ``(0, 1)`` = rotation and forward for SE(2)).
    metric
        ``"trace"`` (``M_ab = tr(E_aᵀ E_b)``), ``"identity"`` or one positive weight per
        actuated direction (``M = diag(w)``).
    sigma
        The paper's ``σ_j``: the weight of barriers to earlier agents (theory §3).
    """

    name: str
    group: MatrixLieGroup
    start: np.ndarray
    goal: np.ndarray
    actuated: tuple[int, ...] | None = None
    metric: Metric = "trace"
    sigma: float = 1.0
    _metric_matrix: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError("name: expected a non-empty string")
        if not isinstance(self.group, MatrixLieGroup):
            raise ValueError(f"group: expected a MatrixLieGroup, got {type(self.group).__name__}")
        object.__setattr__(self, "start", _as_configuration(self.group, self.start, "start"))
        object.__setattr__(self, "goal", _as_configuration(self.group, self.goal, "goal"))
        actuated = self.group.default_actuated if self.actuated is None else self.actuated
        if any(isinstance(index, bool) or not float(index).is_integer() for index in actuated):
            raise ValueError(f"actuated: expected integer basis indices, got {list(actuated)}")
        actuated = tuple(int(index) for index in actuated)
        dimension = self.group.dimension
        if not actuated:
            raise ValueError("actuated: expected at least one basis index")
        if len(set(actuated)) != len(actuated):
            raise ValueError(f"actuated: expected distinct indices, got {list(actuated)}")
        if any(index < 0 or index >= dimension for index in actuated):
            raise ValueError(
                f"actuated: expected indices in 0..{dimension - 1} for {self.group.name}, got {list(actuated)}"
            )
        object.__setattr__(self, "actuated", actuated)
        object.__setattr__(self, "_metric_matrix", self._build_metric())
        sigma = float(self.sigma)
        if not np.isfinite(sigma) or sigma <= 0:
            raise ValueError(f"sigma: expected a positive number, got {self.sigma!r}")
        object.__setattr__(self, "sigma", sigma)

    def _build_metric(self) -> np.ndarray:
        indices = list(self.actuated)
        metric = self.metric
        if isinstance(metric, str):
            if metric == "trace":
                matrix = self.group.algebra.trace_metric[np.ix_(indices, indices)]
            elif metric == "identity":
                matrix = np.eye(len(indices))
            else:
                raise ValueError(f"metric: expected 'trace', 'identity' or a list of weights, got {metric!r}")
        else:
            weights = np.asarray(metric, dtype=float).reshape(-1)
            if weights.shape != (len(indices),):
                raise ValueError(
                    f"metric: expected {len(indices)} weights (one per actuated direction), got {weights.size}"
                )
            if not np.all(np.isfinite(weights)) or np.any(weights <= 0):
                raise ValueError("metric: expected positive finite weights")
            matrix = np.diag(weights)
        if np.linalg.eigvalsh(matrix).min() <= 0:
            raise ValueError("metric: the metric is not positive definite on the actuated subspace")
        return matrix

    # --- derived quantities ------------------------------------------------------------
    @property
    def metric_matrix(self) -> np.ndarray:
        """``M`` (m, m) on the actuated subspace, in the order of :attr:`actuated`."""
        return self._metric_matrix

    @property
    def control_dimension(self) -> int:
        return len(self.actuated)

    @cached_property
    def actuation_matrix(self) -> np.ndarray:
        """``B`` (n, m) with ``xi = B u``: the embedding of controls into the algebra."""
        matrix = np.zeros((self.group.dimension, self.control_dimension))
        for column, index in enumerate(self.actuated):
            matrix[index, column] = 1.0
        return matrix

    @cached_property
    def splitting(self) -> SplittingReport:
        """The Proposition's splitting check for this agent's actuated subspace."""
        return self.group.algebra.check_splitting(self.actuated)

    @cached_property
    def reachable_directions(self) -> np.ndarray:
        """An orthonormal basis ``(r, n)`` (rows, in algebra coordinates) of the Lie algebra
        generated by the actuated directions: the motion stays in ``g(0) exp`` of its span."""
        algebra = self.group.algebra
        basis = np.linalg.svd(self.actuation_matrix.T)[2][: self.control_dimension]
        for _ in range(algebra.dimension):
            products = [algebra.bracket(a, b) for a in basis for b in basis]
            candidate = np.vstack([basis, *products])
            rank = np.linalg.matrix_rank(candidate, tol=1e-9)
            new_basis = np.linalg.svd(candidate)[2][:rank]
            if rank == basis.shape[0]:
                break
            basis = new_basis
        return basis

    @property
    def bracket_generating(self) -> bool:
        """Whether the actuated directions and their brackets span the whole algebra."""
        return self.reachable_directions.shape[0] == self.group.algebra.dimension

    def goal_reachable(self, tolerance: float = 1e-9) -> bool:
        """Whether ``log(g_start⁻¹ g_goal)`` lies in the generated algebra (always, when it is
        the whole algebra)."""
        if self.bracket_generating:
            return True
        step = np.asarray(self.group.log(self.group.between(self.start, self.goal)), dtype=float).ravel()
        outside = step - self.reachable_directions.T @ (self.reachable_directions @ step)
        return float(np.linalg.norm(outside)) <= tolerance * max(1.0, float(np.linalg.norm(step)))

    def algebra_element(self, u):
        """Coefficients (n,) of ``u`` (m,) in the full algebra."""
        xp = namespace_of(u)
        return xp.matmul(xp.constant(self.actuation_matrix), u)

    def energy(self, u):
        """``C(u) = ½ uᵀ M u`` for controls ``u`` (m,)."""
        xp = namespace_of(u)
        return 0.5 * xp.dot(u, xp.matmul(xp.constant(self._metric_matrix), u))

    def energies(self, controls: np.ndarray) -> np.ndarray:
        """``C(u_k)`` for a stack of NumPy controls ``(M, m)`` -> ``(M,)``."""
        controls = np.asarray(controls, dtype=float)
        return 0.5 * np.einsum("ki,ij,kj->k", controls, self._metric_matrix, controls)

    @property
    def start_pose(self) -> np.ndarray:
        return np.asarray(self.group.to_pose(self.start), dtype=float)

    @property
    def goal_pose(self) -> np.ndarray:
        return np.asarray(self.group.to_pose(self.goal), dtype=float)

    def position(self, g):
        return self.group.position(g)

    def with_boundary(self, start=None, goal=None) -> Agent:
        """A copy with new start and/or goal configurations."""
        return Agent(
            name=self.name,
            group=self.group,
            start=self.start if start is None else start,
            goal=self.goal if goal is None else goal,
            actuated=self.actuated,
            metric=self.metric,
            sigma=self.sigma,
        )

    def structure_key(self) -> tuple:
        """What a built solver depends on, apart from boundary values and weights."""
        # The group object (compared with ==), not its hash: custom groups that differ in their
        # position map hash alike.
        return (self.group, self.actuated, self._metric_matrix.tobytes())
