"""Regenerate the figures of docs/theory.md: ``python docs/make_figures.py``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lieswarm import Agent, Formation, FormationProblem, plotting
from lieswarm.explore import explore
from lieswarm.groups import SE2


def crossing() -> FormationProblem:
    agents = []
    for name, angle, sigma, radius in (("a", 0.0, 1.0, 4.0), ("b", 100.0, 2.5, 3.5), ("c", 230.0, 0.6, 4.5)):
        t = np.deg2rad(angle)
        start = np.array([radius * np.cos(t), radius * np.sin(t), t + np.pi])
        goal = np.array([-radius * np.cos(t), -radius * np.sin(t), t + np.pi])
        agents.append(Agent(name, SE2(), start, goal, sigma=sigma))
    return FormationProblem(agents, 8.0, Formation.complete(["a", "b", "c"], safety_distance=1.0))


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
