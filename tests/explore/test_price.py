"""The built-in exploration's price (issue 21): a budget in single solves, on a work clock.

The tests run the search on a fake work clock (one unit per reading), so that "more work than
budget" is a property of the test, not of the machine's speed or of the work model's weights.
"""

from __future__ import annotations

import pytest

from helpers import StepClock
from lieswarm import explore as exploration_module
from lieswarm import pipeline
from lieswarm.explore import ExploreOptions, Search
from lieswarm.solvers import direct
from lieswarm.testing import circle_swap, three_unicycles

K = 30


@pytest.fixture(scope="module")
def swap():
    """Four unicycles swapping across a circle: 6 conflicting pairs, a local search and a polish, more classes than any budget."""
    problem = circle_swap(4)
    single = direct.solve(problem, intervals=K)
    assert single.converged
    return problem, single


def builtin_options(problem, single, **budget) -> ExploreOptions:
    count = exploration_module.default_exploration(problem)
    return ExploreOptions(count, intervals=K, builtin=True, refine_within=0.02, known=single, **budget)


def test_a_spent_budget_stops_the_search_and_refines_the_best_class_so_far(swap):
    problem, single = swap
    # 12 readings of the clock: the search's share (12 - 3) ends after a few guesses.
    priced = Search(problem, builtin_options(problem, single, budget=12.0, reserve=3.0), meter=StepClock()).run()
    assert priced.budget_spent and not priced.cut_short
    # Unpriced, the built-in search solves its 4 seeds, a local search over 6 pairs and a polish
    # (15 solves with this code): the budget stops it well before.
    assert 1 <= priced.tried <= 5
    best = priced.best
    assert best is not None and best.solution.intervals == K and best.solution.converged
    # The single solve is one of the optima: the default never ends above it.
    assert best.cost <= single.cost * (1 + 1e-12)
    assert any(optimum.solution is single for optimum in priced.optima)


def test_past_the_budget_only_the_cheapest_class_is_refined(swap):
    problem, single = swap
    # The search's share is spent at once, and the whole budget at the first refinement.
    priced = Search(problem, builtin_options(problem, single, budget=3.0, reserve=1.0), meter=StepClock()).run()
    assert priced.budget_spent
    refined = [optimum for optimum in priced.optima if not optimum.note]
    assert len(refined) <= 2  # the cheapest coarse class's refinement, and the single solve
    notes = {optimum.note for optimum in priced.optima if optimum.note}
    assert notes <= {"not refined: the exploration's budget was spent", "coarse cost more than 2.0% above the cheapest"}


def test_a_zero_budget_returns_the_single_solve(monkeypatch):
    # DEFAULT_PRICE = 1 leaves nothing beyond the single solve, whatever the machine's speed.
    problem = three_unicycles()
    monkeypatch.setattr(exploration_module.search, "DEFAULT_PRICE", 1.0)
    priced = pipeline.solve(problem, method="direct", intervals=K)
    single = pipeline.solve(problem, method="direct", intervals=K, explore=0)
    assert priced.exploration.budget_spent and priced.exploration.tried == 0
    assert priced.cost == pytest.approx(single.cost, rel=1e-12)


def test_an_explicit_count_is_not_priced():
    problem = three_unicycles()
    found = pipeline.solve(problem, method="direct", intervals=K, explore=3)
    assert not found.exploration.budget_spent and found.exploration.tried == 3


@pytest.mark.parametrize("name, value", [("budget", -1.0), ("reserve", float("nan"))])
def test_an_invalid_budget_is_refused_naming_the_field(name, value):
    with pytest.raises(ValueError, match=rf"^{name}: expected seconds >= 0"):
        ExploreOptions(8, **{name: value})


def test_the_work_clock_counts_the_same_work_on_two_runs():
    # Counted, not timed: the single solve's work is the same number twice, so the budget it
    # sets, and the guess the priced search stops at, are the same on every run.
    from lieswarm import runtime

    problem = three_unicycles()
    readings = []
    for _ in range(2):
        before = runtime.work()
        direct.solve(problem, intervals=K)
        readings.append(runtime.work() - before)
    assert readings[0] > 0 and readings[0] == readings[1]
