"""The built-in exploration's use of its price (issue 21): the turns it tries, the planning it gives up."""

from __future__ import annotations

import tomllib

import pytest

from lieswarm import pipeline
from lieswarm.explore import ExploreOptions, Search
from lieswarm.explore import search as search_module
from lieswarm.explore import seeds as seeds_module
from lieswarm.explore.seeds import FRUITLESS_PATTERNS, iter_exploration_guesses
from lieswarm.io.scenario import parse_scenario
from lieswarm.numerics.windings import rotation_classes
from lieswarm.testing import circle_swap

K = 30

# Two SO(3) attitudes with a pair barrier (the optima benchmark's campaign 005 of seed 8): the
# cheapest optimum known has a1 turning the long way round, a class no side assignment reaches.
ATTITUDES = """
horizon = 9.128620698178482
group = "SO3"
metric = "identity"

[formation]
graph = "edges"
safety_distance = 0.575776198294422

[[agent]]
name = "a0"
start = [0.6518501154792509, -0.7322227529228493, -0.1920163283023559, -0.045508204942109054]
goal = [0.055544846494177, 0.9646274029212644, -0.19863498238901403, -0.16417334537808237]
sigma = 0.3728369698264727

[[agent]]
name = "a1"
start = [0.419831864892605, 0.15985529092940814, -0.7843744179015012, -0.42771984256561324]
goal = [0.12371414671391488, 0.8828812473630622, -0.19906415461181598, 0.4069262529085267]
sigma = 2.539646284175364

[[edge]]
agents = ["a0", "a1"]
safety_distance = 0.5151475545719681
"""


def test_the_builtin_exploration_reaches_an_agent_turned_the_other_way(monkeypatch):
    problem = parse_scenario(tomllib.loads(ATTITUDES), source="attitudes").problem
    turned = pipeline.solve(problem, method="direct", intervals=K)
    monkeypatch.setattr(search_module, "BUILTIN_TURNS", 0)
    monkeypatch.setattr(search_module, "SMALL_TEAM_TURNS", 0)
    unturned = pipeline.solve(problem, method="direct", intervals=K)
    assert turned.converged and unturned.converged
    # Without the turn every optimum keeps the short ways round; with it a1 goes the long way,
    # 0.33 % cheaper on this grid: far above the solver's tolerance (1e-10), below the gap.
    assert rotation_classes(problem, unturned.configurations) == {"a0": 0, "a1": 0}
    assert rotation_classes(problem, turned.configurations) == {"a0": 0, "a1": 1}
    assert turned.cost < unturned.cost * (1 - 1e-3)
    assert turned.exploration.best.guess == "the single solve, a1 turned the other way"


def counting_nothing(calls: list):
    def sided_guess(*arguments, **keywords):
        calls.append(arguments[2])
        return None

    return sided_guess


def test_the_builtin_seeds_give_up_assignments_the_planner_cannot_realise(monkeypatch):
    problem = circle_swap(4)  # 6 conflicting pairs: the price order, then the filler
    times = search_module.Search(problem, ExploreOptions(8, intervals=K)).times
    calls: list = []
    monkeypatch.setattr(seeds_module, "sided_guess", counting_nothing(calls))
    builtin = list(iter_exploration_guesses(problem, times, 8, builtin=True))
    # Each of the two parts stops after FRUITLESS_PATTERNS assignments in a row gave nothing.
    assert len(calls) == 2 * FRUITLESS_PATTERNS
    assert all(guess.description.startswith(("default", "roundabout")) for guess in builtin)
    calls.clear()
    list(iter_exploration_guesses(problem, times, 8))
    assert len(calls) > 2 * FRUITLESS_PATTERNS  # an explicit count plans every assignment


@pytest.mark.parametrize("builtin", [True, False])
def test_the_builtin_local_search_gives_up_flips_the_planner_cannot_realise(monkeypatch, builtin):
    problem = circle_swap(4)
    search = Search(problem, ExploreOptions(8, intervals=K, builtin=builtin))
    assert search.attempt(search.plain) is not None  # one optimum to flip from
    calls: list = []
    monkeypatch.setattr(search_module, "sided_guess", counting_nothing(calls))
    search.flip_search(limit=100)
    # Unpriced, every pair of the one optimum is flipped (and nothing else is left to expand).
    assert len(calls) == (FRUITLESS_PATTERNS if builtin else len(search.pairs))
    assert len(search.pairs) > FRUITLESS_PATTERNS
