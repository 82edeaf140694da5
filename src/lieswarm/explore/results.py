"""What an exploration returns: its distinct optima, sorted by cost, and its counters."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lieswarm.solution import Solution

__all__ = ["Exploration", "Optimum"]


@dataclass
class Optimum:
    """One distinct local optimum."""

    solution: Solution
    windings: dict[str, float]
    classes: tuple[int, ...]
    guess: str
    #: Position of the guess that found it: it breaks exact cost ties (mirror images).
    found: int = 0
    #: Why it was not refined, when it was not.
    note: str = ""

    @property
    def cost(self) -> float:
        return self.solution.cost

    def to_dict(self) -> dict:
        return {
            "cost": self.solution.cost,
            "windings": {label: None if np.isnan(value) else value for label, value in self.windings.items()},
            "classes": list(self.classes),
            "status": self.solution.status.value,
            "intervals": self.solution.intervals,
            # Not refined: its cost is on the coarse grid, comparable only with other coarse costs.
            "refined": not self.note,
            "guess": self.guess,
            **({"note": self.note} if self.note else {}),
        }


@dataclass
class Exploration:
    """What :func:`explore` found: distinct optima sorted by cost, the cheapest first."""

    optima: list[Optimum]
    tried: int
    converged: int
    coarse_intervals: int
    timings: dict[str, float] = field(default_factory=dict)
    #: The classes whose pairs the local search flipped, in the order it expanded them.
    expanded: list[tuple[int, ...]] = field(default_factory=list)
    #: The classes of the optima the polish flipped pairs of, in the order it polished them.
    polished: list[tuple[int, ...]] = field(default_factory=list)
    #: Coarse solves given up at their time limit (:data:`EXPLORE_TIME_PACE`), counted in ``tried``.
    timed_out: int = 0
    #: Whether the search stopped at its time limit (``search_time_limit``) before its budget.
    cut_short: bool = False
    #: Whether the search stopped at its price (``budget``): a complete run, whose answer is the
    #: cheapest class found so far (ask for more with an explicit ``count``).
    budget_spent: bool = False

    @property
    def best(self) -> Optimum | None:
        """The cheapest optimum solved on the requested grid, or None. Optima left on the coarse
        grid (``note`` says why: every refinement failed, a margin, a mirror image) are never the
        answer: their motion was not checked between the requested grid's knots."""
        return next((optimum for optimum in self.optima if not optimum.note), None)

    def table(self) -> str:
        # K tells refined optima from those left on the coarse grid (their costs carry the
        # coarse grid's discretisation error, so they only rank among themselves).
        lines = [f"{'rank':>4}  {'cost':>16}  {'K':>4}  {'status':<14} windings (turns per pair)   guess"]
        refined_intervals = self.optima[0].solution.intervals if self.optima else None
        for rank, optimum in enumerate(self.optima, 1):
            if optimum.solution.intervals != refined_intervals and rank > 1:
                if refined_intervals is not None:
                    lines.append(
                        f"  not refined: costs on the coarse grid (K={optimum.solution.intervals}), "
                        "comparable only among themselves"
                    )
                refined_intervals = None
            windings = " ".join("  n/a" if np.isnan(value) else f"{value:+.2f}" for value in optimum.windings.values())
            lines.append(
                f"{rank:>4}  {optimum.cost:16.10g}  {optimum.solution.intervals:>4}  "
                f"{optimum.solution.status.value:<14} {windings:<27} {optimum.guess}"
                + (f"  [{optimum.note}]" if optimum.note else "")
            )
        return "\n".join(lines)
