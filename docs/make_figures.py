"""Regenerate the figures of docs/theory.md: ``python docs/make_figures.py``."""

from __future__ import annotations

from pathlib import Path

from lieswarm import FormationProblem, load_scenario, plotting
from lieswarm.explore import explore


def crossing() -> FormationProblem:
    return load_scenario(Path(__file__).resolve().parent.parent / "examples" / "three_agent_crossing.toml").problem


def main() -> None:
    problem = crossing()
    exploration = explore(problem, count=16, intervals=100)
    cheapest = exploration.optima[0]
    roundabout = next(o for o in exploration.optima if len({round(w, 1) for w in o.windings.values()}) == 1)
    titles = []
    for optimum, label in ((cheapest, "cheapest"), (roundabout, "roundabout class")):
        windings = ", ".join(f"{pair} {value:+.2f}" for pair, value in optimum.windings.items())
        titles.append(f"{label}: J = {optimum.cost:.5f}\n{windings}")
    path = Path(__file__).resolve().parent / "figures" / "two_optima.png"
    plotting.plot_side_by_side([cheapest.solution, roundabout.solution], titles, path)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
