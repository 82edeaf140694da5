"""Small problems shared by the solver tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lieswarm import Agent, Formation, FormationProblem, load_scenario
from lieswarm.groups import SE2

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "three_unicycles.toml"


def three_unicycles() -> FormationProblem:
    return load_scenario(EXAMPLE).problem


def free_unicycle(goal, horizon: float = 2.0, start=(0.0, 0.0, 0.0), metric="trace") -> FormationProblem:
    agent = Agent("solo", SE2(), np.array(start, float), np.array(goal, float), metric=metric)
    return FormationProblem([agent], horizon, Formation.empty(["solo"]))


def circle_swap(count: int, horizon: float = 10.0) -> FormationProblem:
    radius = max(3.0, 0.6 * count)
    agents = []
    for index in range(count):
        angle = 2 * np.pi * index / count
        start = np.array([radius * np.cos(angle), radius * np.sin(angle), angle + np.pi])
        goal = np.array([-radius * np.cos(angle), -radius * np.sin(angle), angle + np.pi])
        agents.append(Agent(f"a{index + 1}", SE2(), start, goal))
    return FormationProblem(agents, horizon, Formation.complete([agent.name for agent in agents]))
