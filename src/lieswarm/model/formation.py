"""The formation graph: which pairs of agents interact, and through which potentials."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import networkx as nx

from lieswarm.model.potentials import CollisionBarrier, PairPotential

__all__ = ["Formation"]

POTENTIALS = "potentials"


class Formation:
    """A :class:`networkx.Graph` over agent names whose edges carry pair potentials.

    Each edge has the attribute ``"potentials"``: a tuple of :class:`PairPotential`. Build
    one with :meth:`complete` (the default of a problem), :meth:`from_edges`, or from any
    graph whose edges carry that attribute.

    Parameters
    ----------
    graph
        Nodes are agent names. Edges without ``"potentials"`` get ``default``.
    default
        Potentials for edges that do not name their own.
    """

    def __init__(self, graph: nx.Graph, default: Sequence[PairPotential] = ()):
        if not isinstance(graph, nx.Graph) or graph.is_directed() or graph.is_multigraph():
            raise ValueError("graph: expected an undirected networkx.Graph")
        graph = graph.copy()
        for left, right, data in graph.edges(data=True):
            if left == right:
                raise ValueError(f"graph: self-loop on {left!r}; an edge joins two different agents")
            potentials = data.get(POTENTIALS, tuple(default))
            if isinstance(potentials, PairPotential):
                potentials = (potentials,)
            potentials = tuple(potentials)
            for potential in potentials:
                if not isinstance(potential, PairPotential):
                    raise ValueError(
                        f"graph: edge ({left!r}, {right!r}) carries {potential!r}, expected PairPotential objects"
                    )
            data[POTENTIALS] = potentials
        self.graph = graph

    @classmethod
    def complete(cls, names: Iterable[str], safety_distance: float = 1.0, sigma: float | None = None) -> Formation:
        """Every pair interacts through ``CollisionBarrier(safety_distance, sigma)``.

        ``sigma=None`` follows the paper: each pair takes the σ of its later agent.
        """
        graph = nx.complete_graph(list(names))
        return cls(graph, default=(CollisionBarrier(safety_distance, sigma),))

    @classmethod
    def from_edges(
        cls,
        names: Iterable[str],
        edges: Iterable[tuple[str, str] | tuple[str, str, Sequence[PairPotential] | PairPotential]],
        safety_distance: float = 1.0,
        sigma: float | None = None,
    ) -> Formation:
        """Only the listed pairs interact; an edge may carry its own potentials."""
        graph = nx.Graph()
        graph.add_nodes_from(names)
        for edge in edges:
            if len(edge) == 2:
                graph.add_edge(edge[0], edge[1])
            else:
                graph.add_edge(edge[0], edge[1], **{POTENTIALS: edge[2]})
        return cls(graph, default=(CollisionBarrier(safety_distance, sigma),))

    @classmethod
    def empty(cls, names: Iterable[str]) -> Formation:
        """No interactions: every agent is free."""
        graph = nx.Graph()
        graph.add_nodes_from(names)
        return cls(graph)

    @property
    def names(self) -> list[str]:
        return list(self.graph.nodes)

    def edges(self) -> list[tuple[str, str, tuple[PairPotential, ...]]]:
        return [(left, right, data[POTENTIALS]) for left, right, data in self.graph.edges(data=True)]

    def neighbours(self, name: str) -> list[str]:
        return list(self.graph.neighbors(name))

    def __repr__(self) -> str:
        return f"Formation({self.graph.number_of_nodes()} agents, {self.graph.number_of_edges()} edges)"
