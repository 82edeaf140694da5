"""Small problems for the tests of the pictures (figures and animation), and the CLI run in-process."""

from __future__ import annotations

import numpy as np

from lieswarm import Agent, Formation, FormationProblem, cli
from lieswarm.model.obstacles import Obstacle


def crossing(group, horizon: float = 4.0) -> FormationProblem:
    """Two agents swapping places, close enough that the barrier bends their paths."""
    if group.name == "SE2":
        starts = [np.array([-2.0, 0.2, 0.0]), np.array([2.0, -0.2, np.pi])]
        goals = [np.array([2.0, 0.2, 0.0]), np.array([-2.0, -0.2, np.pi])]
        distance = 1.0
    elif group.name == "SO3":
        starts = [group.exp(np.array([0.0, 0.0, 0.0])), group.exp(np.array([0.0, 0.0, 1.2]))]
        goals = [starts[1], starts[0]]
        distance = 0.4
    else:
        starts = [
            group.exp(np.array([0.0, 0.0, 0.0, -2.0, 0.2, 0.0])),
            group.exp(np.array([0.0, 0.0, np.pi, 2.0, 0.2, 0.0])),
        ]
        goals = [
            group.exp(np.array([0.0, 0.0, 0.0, 2.0, 0.2, 0.0])),
            group.exp(np.array([0.0, 0.0, np.pi, -2.0, 0.2, 0.0])),
        ]
        distance = 1.0
    agents = [Agent(f"a{k}", group, starts[k], goals[k]) for k in range(2)]
    return FormationProblem(agents, horizon, Formation.complete(["a0", "a1"], safety_distance=distance))


def with_obstacle(problem: FormationProblem) -> FormationProblem:
    """The problem with one obstacle off the agents' way, for the pictures (solved without it)."""
    group = problem.agents[0].group
    if group.name == "SO3":
        return problem.with_obstacles([Obstacle.ball("sun", [0.0, 0.0, 1.0], 0.3)])
    centre = [0.0, 2.0] if group.name == "SE2" else [0.0, 2.0, 0.0]
    return problem.with_obstacles([Obstacle.ball("rock", centre, 0.5)])


def run(arguments) -> int:
    """``lieswarm ARGUMENTS`` in this process: its exit code (argparse's errors exit)."""
    try:
        return cli.main(arguments)
    except SystemExit as error:
        return error.code
