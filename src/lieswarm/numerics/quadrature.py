"""Integrals of sampled functions of time: the trapezoid rule on a uniform grid, and Simpson's rule.

The trapezoid rule is the direct transcription's own quadrature of the potential (theory §8),
so a cost recomputed with it matches the NLP's objective; Simpson's rule integrates dense samples
of an interpolant (error O(h⁴)).
"""

from __future__ import annotations

import numpy as np
import scipy.integrate

__all__ = ["cumulative_simpson", "energies_by_simpson", "simpson", "trapezoid", "trapezoid_increments"]


def trapezoid(values: np.ndarray, step: float) -> float:
    """``h (v_0/2 + v_1 + ... + v_{K-1} + v_K/2)`` of samples ``values`` ``(K+1,)`` a step ``h`` apart."""
    return float(step * (values.sum() - 0.5 * values[0] - 0.5 * values[-1]))


def trapezoid_increments(values: np.ndarray, step) -> np.ndarray:
    """The trapezoid rule over each interval, ``(h_k/2)(v_k + v_{k+1})`` ``(K,)``, of ``values`` ``(K+1,)``.

    ``step`` is one step ``h`` or the steps ``h_k`` ``(K,)`` of a non-uniform grid.
    """
    return 0.5 * step * (values[:-1] + values[1:])


def simpson(values: np.ndarray, times: np.ndarray) -> float:
    """Simpson's rule of samples ``values`` ``(M,)`` at ``times`` ``(M,)`` (any spacing)."""
    return float(scipy.integrate.simpson(values, x=times))


def cumulative_simpson(values: np.ndarray, times: np.ndarray) -> np.ndarray:
    """``∫_{t_0}^{t_k}`` by Simpson's rule, ``(M,)`` and 0 at ``t_0``, of ``values`` ``(M,)`` at ``times`` ``(M,)``."""
    return scipy.integrate.cumulative_simpson(values, x=times, initial=0.0)


def energies_by_simpson(agents, controls, times: np.ndarray) -> dict[str, float]:
    """``∫ C_i(u_i) dt`` of each agent by :func:`simpson`, keyed by name.

    Parameters
    ----------
    agents
        The agents ``(N,)``.
    controls
        One control sample ``(M, m_i)`` per agent, at ``times`` ``(M,)``.
    """
    return {
        agent.name: simpson(agent.energies(control), times) for agent, control in zip(agents, controls, strict=True)
    }
