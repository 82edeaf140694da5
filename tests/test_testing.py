"""The shared scenarios of :mod:`lieswarm.testing`: valid problems, and the example files' twins."""

from __future__ import annotations

import numpy as np
import pytest

from helpers import EXAMPLE
from lieswarm import load_scenario, testing
from lieswarm.solvers import direct

BUILDERS = {
    "circle_swap": lambda: testing.circle_swap(5),
    "three_unicycles": testing.three_unicycles,
    "free_unicycle": lambda: testing.free_unicycle([1.0, 0.5, 0.3]),
    "near_miss": testing.near_miss,
    "side_stepping_unicycles": lambda: testing.side_stepping_unicycles(safety_distance=0.5),
    "so3_pointer_pair": testing.so3_pointer_pair,
    "se3_body_pair": testing.se3_body_pair,
    "se3_circle_swap": lambda: testing.se3_circle_swap(4),
}


def test_every_public_builder_is_listed_here():
    assert set(BUILDERS) == set(testing.__all__)


@pytest.mark.parametrize("name", BUILDERS)
def test_every_builder_gives_a_valid_problem(name):
    problem = BUILDERS[name]()
    assert problem.validate() == []


def test_three_unicycles_is_the_example_file_exactly():
    built, loaded = testing.three_unicycles(), load_scenario(EXAMPLE).problem
    assert built.horizon == loaded.horizon
    for mine, theirs in zip(built.agents, loaded.agents, strict=True):
        assert (mine.name, mine.group, mine.actuated, mine.metric, mine.sigma) == (
            theirs.name,
            theirs.group,
            theirs.actuated,
            theirs.metric,
            theirs.sigma,
        )
        np.testing.assert_array_equal(mine.start, theirs.start)
        np.testing.assert_array_equal(mine.goal, theirs.goal)
    edges = [(a, b, data["potentials"]) for a, b, data in built.formation.graph.edges(data=True)]
    assert edges == [(a, b, data["potentials"]) for a, b, data in loaded.formation.graph.edges(data=True)]
    # The same problem to the last bit: the same NLP, the same iterations and cost.
    mine, theirs = direct.solve(built, intervals=20), direct.solve(loaded, intervals=20)
    assert (mine.iterations, mine.cost) == (theirs.iterations, theirs.cost)
