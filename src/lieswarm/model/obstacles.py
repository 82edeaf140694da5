"""Static obstacles: single-agent potentials with a name and the agents they act on (theory §9)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lieswarm.model.potentials import AgentPotential, ObstacleBarrier, is_obstacle_barrier

__all__ = ["Obstacle"]


@dataclass(frozen=True)
class Obstacle:
    """A single-agent potential acting on every agent, or on the agents named in ``agents``.

    Parameters
    ----------
    name
        Its label in the outputs (``summary.json``, tables, figures).
    potential
        The :class:`~lieswarm.model.potentials.AgentPotential`; lieswarm's own keep-out region is
        :class:`~lieswarm.model.potentials.ObstacleBarrier` (:meth:`ball`).
    agents
        The names of the agents it acts on; ``None`` for every agent.
    """

    name: str
    potential: AgentPotential
    agents: tuple[str, ...] | None = None

    def __post_init__(self):
        if self.agents is not None:
            object.__setattr__(self, "agents", tuple(self.agents))

    @classmethod
    def ball(
        cls, name: str, center: Sequence[float], radius: float, sigma: float = 1.0, agents: Sequence[str] | None = None
    ) -> Obstacle:
        """An :class:`~lieswarm.model.potentials.ObstacleBarrier` around ``center`` (a disc on SE(2),
        a ball on SE(3), a cone around a unit direction on SO(3))."""
        return cls(name, ObstacleBarrier(tuple(center), radius, sigma), None if agents is None else tuple(agents))

    def acts_on(self, agent_name: str) -> bool:
        return self.agents is None or agent_name in self.agents

    @property
    def center(self) -> np.ndarray | None:
        """The centre ``c`` of an :class:`~lieswarm.model.potentials.ObstacleBarrier`; ``None`` otherwise."""
        return np.asarray(self.potential.center) if is_obstacle_barrier(self.potential) else None

    def transformed(self, group, element: np.ndarray) -> Obstacle:
        """The obstacle moved with the left action ``g ↦ element · g`` of ``group`` on its agents.

        Only an :class:`~lieswarm.model.potentials.ObstacleBarrier` knows how its centre moves;
        another potential is returned as it is.
        """
        if not is_obstacle_barrier(self.potential):
            return self
        center = np.asarray(self.potential.center)
        element = np.asarray(element, dtype=float)
        if group.position_kind == "direction":
            moved = element[:3, :3] @ center
        else:
            size = len(center)
            moved = element[:size, :size] @ center + element[:size, -1]
        return dataclasses.replace(self, potential=dataclasses.replace(self.potential, center=tuple(moved)))
