"""A guess, and what the problem says of it: positions, barrier margins, controls and energies.

Every guess module builds :class:`Guess` objects, configurations ``(M, n, n)`` per agent at the
knots, and measures them with the functions here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lieswarm.groups.batched import batch
from lieswarm.model.potentials import is_obstacle_barrier
from lieswarm.model.problem import FormationProblem, ObstacleTerm
from lieswarm.numerics.forces import evaluator_of

__all__ = [
    "CLEARANCE",
    "OBSTACLE_CLEARANCE",
    "Guess",
    "agent_energies",
    "ball_terms",
    "controls_from_configurations",
    "guess_margins",
    "inside_domain",
    "pair_safety_distances",
    "positions_of",
]


# A pair is "clear" in the guess when its distance is at least this multiple of its
# safety distance. 1.5 leaves the barrier value moderate (φ = 1.25 d²) at closest approach.
CLEARANCE = 1.5
#: An agent is "clear" of an obstacle in the guess when its distance from the centre is at least
#: this multiple of the keep-out radius: ψ = 0.44 r² at closest approach. Less than the pairs'
#: CLEARANCE, so that a gap between two obstacles a little wider than their radii stays open
#: to the detours (two balls of radius 1 whose surfaces are 1 apart).
OBSTACLE_CLEARANCE = 1.2


@dataclass
class Guess:
    """Configurations per agent at the knots, ``(M, N, N)`` each, and how they were made."""

    configurations: list[np.ndarray]
    description: str

    def margins(self, problem: FormationProblem) -> np.ndarray:
        return guess_margins(problem, self.configurations)


def positions_of(problem: FormationProblem, configurations: Sequence[np.ndarray]) -> list[np.ndarray | None]:
    """Positions ``(M, d)`` per agent (None for groups without a position map)."""
    return [
        agent.group.positions(path) if agent.group.position_dimension else None
        for agent, path in zip(problem.agents, configurations, strict=True)
    ]


def guess_margins(problem: FormationProblem, configurations: Sequence[np.ndarray]) -> np.ndarray:
    """Barrier margins along a guess ``(n_barrier, M)``: the pairs' ``φ``, then the obstacles' ``ψ``
    (the rows of :func:`~lieswarm.numerics.forces.evaluator_of`'s margins)."""
    return evaluator_of(problem).margins(configurations)


def ball_terms(problem: FormationProblem) -> list[ObstacleTerm]:
    """The obstacle terms whose potential is lieswarm's own
    :class:`~lieswarm.model.potentials.ObstacleBarrier` on an agent with positions: the
    obstacles with a centre and a radius, which the detours go round and the windings see."""
    return [
        term
        for term in problem.obstacle_terms
        if is_obstacle_barrier(term.potential) and problem.agents[term.agent].group.position_dimension
    ]


def inside_domain(problem: FormationProblem, configurations: Sequence[np.ndarray]) -> bool:
    """Whether every pair and every agent-obstacle term stays inside its barrier's domain
    between start and goal (the inner knots of ``(M, n, n)`` configurations per agent)."""
    margins = guess_margins(problem, configurations)[:, 1:-1]
    return not margins.size or float(margins.min()) > 0


def pair_safety_distances(problem: FormationProblem) -> dict[tuple[int, int], float]:
    """The largest safety distance of each pair ``(i, j)`` with a barrier (0 for a barrier
    without one)."""
    distances: dict[tuple[int, int], float] = {}
    for item in problem.barrier_interactions:
        distance = float(getattr(item.potential, "safety_distance", 0.0))
        key = (item.first, item.second)
        distances[key] = max(distances.get(key, 0.0), distance)
    return distances


def controls_from_configurations(agents, configurations: Sequence[np.ndarray], h: float) -> list[np.ndarray]:
    """Per agent, the actuated part of ``log(g_k^{-1} g_{k+1}) / h`` on each interval."""
    controls = []
    for agent, path in zip(agents, configurations, strict=True):
        twists = batch(agent.group).between_log(path[:-1], path[1:])
        controls.append(twists[:, list(agent.actuated)] / h)
    return controls


def agent_energies(problem: FormationProblem, configurations: Sequence[np.ndarray], h: float) -> np.ndarray:
    """``(N,)``: each agent's ``sum h C(u_k)`` with the actuated part of ``log(g_k^{-1} g_{k+1}) / h``."""
    controls = controls_from_configurations(problem.agents, configurations, h)
    return np.array(
        [h * agent.energies(control).sum() for agent, control in zip(problem.agents, controls, strict=True)]
    )
