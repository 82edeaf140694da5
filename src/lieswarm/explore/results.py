"""What an exploration returns: its distinct optima, sorted by cost, and its counters."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lieswarm.numerics.windings import class_difference, obstacle_side
from lieswarm.solution import Solution

__all__ = ["SINGLE_SOLVE", "TABLE_PAIRS", "TABLE_WIDTH", "Exploration", "Optimum"]

#: The exploration table's width in columns: one optimum per line in a 100-column terminal.
TABLE_WIDTH = 100
#: The guess of an optimum that only the single solve found (:func:`~lieswarm.explore.search.explore`'s
#: ``known``), in no guess's class.
SINGLE_SOLVE = "the single solve"
#: The most pairs the table names in each part of a class difference ("... and 4 more").
TABLE_PAIRS = 6
_DIFFERENCE_HEADER = "class against rank 1"
#: A guess column narrower than this would show too little of the guess to tell guesses apart:
#: it is left out.
_GUESS_ROOM = 12


@dataclass
class Optimum:
    """One distinct local optimum."""

    solution: Solution
    windings: dict[str, float]
    #: The class key (:func:`~lieswarm.numerics.windings.signature`): the pairs' winding
    #: classes in pair order, the agent-obstacle classes, then the agents' rotation classes in
    #: agent order.
    classes: tuple[int, ...]
    guess: str
    #: Position of the guess that found it: it breaks exact cost ties (mirror images).
    found: int = 0
    #: Why it was not refined, when it was not.
    note: str = ""
    #: Each agent's rotation class (:func:`~lieswarm.numerics.windings.rotation_classes`), by name.
    rotations: dict[str, int] = field(default_factory=dict)
    #: Each agent's winding about each obstacle with a centre
    #: (:func:`~lieswarm.numerics.windings.obstacle_windings`), keyed ``"agent@obstacle"``.
    obstacle_windings: dict[str, float] = field(default_factory=dict)

    @property
    def cost(self) -> float:
        return self.solution.cost

    def to_dict(self) -> dict:
        return {
            "cost": self.solution.cost,
            "windings": {label: None if np.isnan(value) else value for label, value in self.windings.items()},
            "classes": list(self.classes[: len(self.windings)]),
            "rotations": dict(self.rotations),
            **(
                {
                    "obstacle_windings": {
                        label: None if np.isnan(value) else value for label, value in self.obstacle_windings.items()
                    },
                    "obstacle_classes": list(
                        self.classes[len(self.windings) : len(self.windings) + len(self.obstacle_windings)]
                    ),
                    "obstacle_sides": {label: obstacle_side(value) for label, value in self.obstacle_windings.items()},
                }
                if self.obstacle_windings
                else {}
            ),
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

    def optima_count(self) -> str:
        """``"N distinct optima"``, saying how many came from the single solve (which is not one of
        the ``tried`` guesses) when it added its own class."""
        text = f"{len(self.optima)} distinct optima"
        single = sum(optimum.guess == SINGLE_SOLVE for optimum in self.optima)
        return text + (f" ({single} from the single solve, not a guess)" if single else "")

    def table(self, *, rows: int | None = None, width: int = TABLE_WIDTH) -> str:
        """The optima, one line each: rank, cost, grid K, status, how the class differs from rank
        1's (:func:`~lieswarm.numerics.windings.class_difference`), then the guess that found it
        and the note, cut to fit ``width`` columns. ``rows`` shows the first ``rows`` optima only
        (all by default). The windings themselves are each optimum's ``windings``
        (``alternatives.json``)."""
        shown = self.optima if rows is None else self.optima[:rows]
        header = ("rank", "cost", "K", "status")
        cells = [
            (str(rank), f"{optimum.cost:.10g}", str(optimum.solution.intervals), optimum.solution.status.value)
            for rank, optimum in enumerate(shown, 1)
        ]
        widths = [max(len(row[column]) for row in [header, *cells]) for column in range(len(header))]

        def prefix(row: tuple[str, ...]) -> str:
            rank, cost, intervals, status = row
            return f"{rank:>{widths[0]}}  {cost:>{widths[1]}}  {intervals:>{widths[2]}}  {status:<{widths[3]}}  "

        room = width - len(prefix(header))
        differences = [
            "reference" if rank == 1 else _fitted_difference(optimum, shown[0], room)
            for rank, optimum in enumerate(shown, 1)
        ]
        difference_width = max(len(text) for text in [_DIFFERENCE_HEADER, *differences])
        # The guess and note are provenance (alternatives.json has them whole): they get the room left.
        guess_room = room - difference_width - 2
        lines = [_row(prefix(header), _DIFFERENCE_HEADER, difference_width, "guess [note]", guess_room)]
        # K tells refined optima from those left on the coarse grid (their costs carry the
        # coarse grid's discretisation error, so they only rank among themselves).
        refined_intervals = shown[0].solution.intervals if shown else None
        for rank, (optimum, row, difference) in enumerate(zip(shown, cells, differences, strict=True), 1):
            if optimum.solution.intervals != refined_intervals and rank > 1:
                if refined_intervals is not None:
                    lines.append(
                        f"  not refined: costs on the coarse grid (K={optimum.solution.intervals}), "
                        "comparable only among themselves"
                    )
                refined_intervals = None
            provenance = optimum.guess + (f" [{optimum.note}]" if optimum.note else "")
            lines.append(_row(prefix(row), difference, difference_width, provenance, guess_room))
        return "\n".join(lines)


def _fitted_difference(optimum: Optimum, reference: Optimum, room: int) -> str:
    """:func:`class_difference` of the two optima (windings and rotation classes) naming at most
    :data:`TABLE_PAIRS` pairs per part, fewer when the text would not fit ``room`` columns (at
    least one)."""

    def text(limit: int) -> str:
        return class_difference(
            optimum.windings,
            reference.windings,
            limit=limit,
            rotations=optimum.rotations,
            reference_rotations=reference.rotations,
            obstacles=optimum.obstacle_windings,
            reference_obstacles=reference.obstacle_windings,
        )

    for limit in range(TABLE_PAIRS, 1, -1):
        fitted = text(limit)
        if len(fitted) <= room:
            return fitted
    return text(1)
    return text


def _row(prefix: str, difference: str, difference_width: int, provenance: str, room: int) -> str:
    """One line of the table; ``provenance`` cut to ``room`` columns, left out below :data:`_GUESS_ROOM`."""
    if room < _GUESS_ROOM:
        return (prefix + difference).rstrip()
    if len(provenance) > room:
        provenance = provenance[: room - 1] + "…"
    return (prefix + f"{difference:<{difference_width}}  " + provenance).rstrip()
