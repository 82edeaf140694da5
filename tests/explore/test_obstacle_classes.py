"""The exploration with obstacles: the side each agent passes an obstacle on is part of the class."""

from __future__ import annotations

import json

import numpy as np
import pytest

from helpers import EXAMPLES
from lieswarm import load_scenario, solve
from lieswarm.explore import default_exploration, explore, item_label
from lieswarm.explore.seeds import exploration_guesses
from lieswarm.groups import SE2
from lieswarm.guesses import conflicting_obstacles
from lieswarm.model.agents import Agent
from lieswarm.model.formation import Formation
from lieswarm.model.obstacles import Obstacle
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.windings import obstacle_windings

# Mirror images solve the same NLP reflected: their costs agree to the NLP tolerance (1e-10 on
# the KKT conditions), far inside this.
SAME_COST = 1e-8


def head_on(offset: float = 0.0) -> FormationProblem:
    """One unicycle driving 12 m east past a pillar of radius 1 on its axis (``offset`` 0) or off it."""
    agent = Agent("a1", SE2(), np.array([-6.0, 0.0, 0.0]), np.array([6.0, 0.0, 0.0]), actuated=(0, 1))
    pillar = Obstacle.ball("pillar-1", (0.0, offset), 1.0)
    return FormationProblem([agent], 6.0, Formation.empty(["a1"]), [pillar])


def test_an_obstacle_on_the_way_is_a_side_item_and_a_far_one_is_not():
    problem = head_on()
    times = np.linspace(0.0, problem.horizon, 31)
    assert conflicting_obstacles(problem, times) == [(0, 1)]
    assert item_label(problem, (0, 1)) == "a1@pillar-1"
    assert default_exploration(problem) >= 2
    far = head_on(offset=4.0)
    assert conflicting_obstacles(far, times) == []
    assert default_exploration(far) == 0


def test_the_seeds_cover_both_sides_of_the_obstacle():
    problem = head_on()
    times = np.linspace(0.0, problem.horizon, 13)
    sides = {
        np.sign(obstacle_windings(problem, guess.configurations)["a1@pillar-1"])
        for guess in exploration_guesses(problem, times, 4, builtin=True)
    }
    assert sides == {-1.0, 1.0}


def test_the_exploration_finds_both_mirror_optima_of_an_obstacle_on_the_axis():
    problem = head_on()
    exploration = explore(problem, count=4, intervals=40)
    optima = [optimum for optimum in exploration.optima if optimum.solution.intervals == 40]
    assert len(optima) == 2, exploration.table()
    first, second = optima
    assert second.cost == pytest.approx(first.cost, rel=SAME_COST)
    windings = [optimum.obstacle_windings["a1@pillar-1"] for optimum in optima]
    assert windings[0] == pytest.approx(-windings[1], abs=1e-6)
    assert abs(windings[0]) == pytest.approx(0.5, abs=1e-6)
    side = "left" if windings[1] < 0 else "right"
    assert f"a1 passes pillar-1 on the {side}" in exploration.table()
    record = second.to_dict()
    assert record["obstacle_sides"] == {"a1@pillar-1": side}
    assert record["obstacle_windings"]["a1@pillar-1"] == pytest.approx(windings[1])
    json.dumps(record)


def test_an_off_axis_obstacle_has_a_cheaper_side():
    problem = head_on(offset=0.3)
    exploration = explore(problem, count=4, intervals=40)
    best = exploration.best
    # The pillar's centre is north of the axis: going round its right (south) is shorter.
    assert best.obstacle_windings["a1@pillar-1"] > 0
    assert any(optimum.cost > best.cost * (1 + 1e-3) for optimum in exploration.optima)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["warehouse", "drones_window", "telescopes_sun"])
def test_the_obstacle_examples_solve_and_certify(name):
    solution = solve(load_scenario(EXAMPLES / f"{name}.toml"), method="indirect")
    assert solution.converged
    assert solution.certificate is not None and solution.certificate.certified, solution.certificate
