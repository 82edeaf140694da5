"""Between the NLP's gap multipliers and the body-frame costate (theory §8)."""

from __future__ import annotations

import numpy as np

from lieswarm.numerics.forces import batched_tangent_rows
from lieswarm.numerics.layout import StateLayout

__all__ = ["costate_to_multipliers", "multipliers_to_costate"]


def costate_to_multipliers(layout: StateLayout, states_next: np.ndarray, costates) -> np.ndarray:
    """Minimum-norm gap multipliers λ_k ``(M, nx)`` with ``<λ_k, q(g_{k+1} E_a)> = μ_a`` (theory §8),
    from the states ``(M, nx)`` at knots ``k+1`` and ``(M, n_i)`` costates per agent."""
    multipliers = np.zeros((states_next.shape[0], layout.state_size))
    for index, agent in enumerate(layout.agents):
        rows = batched_tangent_rows(agent.group, states_next[:, layout.state_slices[index]])  # (M, n, P)
        gram = np.einsum("map,mbp->mab", rows, rows)
        coefficients = np.linalg.solve(gram, np.asarray(costates[index])[..., None])[..., 0]
        multipliers[:, layout.state_slices[index]] = np.einsum("map,ma->mp", rows, coefficients)
    return multipliers


def multipliers_to_costate(
    layout: StateLayout, states: np.ndarray, gap_multipliers: np.ndarray, forces: np.ndarray, h
) -> list[np.ndarray]:
    """The body-frame costate ``(K, n_i)`` per agent at knots 1..K from the gap multipliers (theory §8).

    ``states`` ``(K+1, nx)``, ``gap_multipliers`` ``(K, nx)``, ``forces`` ``(K+1, sum n_i)``;
    ``h`` the step, or the steps ``h_k`` ``(K,)`` of a graded grid (the one ending at each knot).
    ``μ̃_{k+1,a} = <λ_k, q(g_{k+1} E_a)>``: stationarity in ``u_k`` gives
    ``M u_k = dexp_{-h u_k}^T μ̃_{k+1}``; IPOPT's convention ``L = f + λᵀ g`` with
    ``g = q_{k+1} - q(g_k exp(h u_k))`` makes the sign positive. The trapezoid rule applies the
    potential as an impulse ``h F`` at each knot, and ``μ̃_{k+1}`` is the costate just before
    it: adding half the impulse, ``μ(t_{k+1}) ≈ μ̃_{k+1} + (h/2) F(g_{k+1})``, makes the estimate
    second order (the tests check ``μ|r`` against ``M u`` at O(h²)).
    """
    steps = np.reshape(np.asarray(h, dtype=float), (-1, 1))
    costates = []
    offset = 0
    for index, agent in enumerate(layout.agents):
        rows = batched_tangent_rows(agent.group, states[1:, layout.state_slices[index]])
        raw = np.einsum("map,mp->ma", rows, gap_multipliers[:, layout.state_slices[index]])
        dimension = agent.group.dimension
        costates.append(raw + 0.5 * steps * forces[1:, offset : offset + dimension])
        offset += dimension
    return costates
