"""The prioritized mode's side search: each agent tries passing the planned agents it meets on either side."""

from __future__ import annotations

import itertools

import pytest

from helpers import EXAMPLES
from lieswarm import load_scenario
from lieswarm.solvers import prioritized
from lieswarm.testing import circle_swap, near_miss, three_unicycles

#: One optimum reached from two guesses has costs that agree to the NLP tolerance (3e-10
#: relative on the three-unicycle swap); distinct optima of one agent differ by percents.
SAME_COST = 1e-8

CASES = {
    "three_unicycles": three_unicycles,
    "three_agent_crossing": lambda: load_scenario(EXAMPLES / "three_agent_crossing.toml").problem,
}


def by_hand(problem, index, refined, sides, intervals):
    """Agent ``index`` planned from ``sides`` (None: the default guess) against ``refined``."""
    return prioritized.plan_agent(problem, index, refined, sides, intervals=intervals)


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_side_search_is_the_cheapest_plan_over_every_side_and_no_dearer_than_one_guess(case):
    problem, intervals = CASES[case](), 40
    single = prioritized.solve(problem, intervals=intervals, sides=False)
    searched = prioritized.solve(problem, intervals=intervals)
    assert single.certified and searched.certified
    assert searched.cost <= single.cost * (1 + SAME_COST)
    order = prioritized.planning_order(problem, None)
    refined = {}
    for position, index in enumerate(order):
        name = problem.agents[index].name
        chosen = searched.stages[f"agent:{name}"]
        # Every side against every agent planned before (not only those the search picks),
        # and the default guess: the cheapest certified plan is the one the search kept.
        assignments = [None] + [
            dict(zip(order[:position], signs, strict=True))
            for signs in itertools.product((1, -1), repeat=position)
            if position
        ]
        plans = [by_hand(problem, index, refined, sides, intervals) for sides in assignments]
        costs = [plan.cost for plan in plans if plan.certified]
        assert chosen.certified and chosen.cost == pytest.approx(min(costs), rel=SAME_COST)
        # The sides it reports as won give its plan again.
        won = {problem.index(other): side for other, side in searched.stats["sides"][name].items()}
        again = by_hand(problem, index, refined, won or None, intervals)
        assert again.cost == pytest.approx(chosen.cost, rel=SAME_COST)
        refined[index] = chosen
    assert searched.cost == pytest.approx(sum(stage.cost for stage in searched.stages.values()), rel=1e-6)


def test_the_side_search_finds_the_cheaper_plan_of_the_three_unicycle_swap():
    # One detour guess per agent certifies 12.2726 (K = 200, the figure); the side
    # search certifies 12.1816 (measured: a1 passes a3 and a2 on the sides -1, +1), 0.74 %
    # lower. Bound at 0.5 %: the detour guesses may change, the gain should not vanish.
    problem = three_unicycles()
    solution = prioritized.solve(problem, intervals=200)
    assert solution.certified and solution.cost < 12.2726 * (1 - 0.005)
    assert solution.stats["sides"]["a3"] == {} and solution.stats["sides"]["a1"] != {}
    reports = solution.stats["side_search"]["a1"]
    assert [report["sides"] for report in reports] == [
        {},
        {"a3": 1, "a2": 1},
        {"a3": 1, "a2": -1},
        {"a3": -1, "a2": 1},
        {"a3": -1, "a2": -1},
    ]
    assert sum(bool(report.get("chosen")) for report in reports) == 1
    # Every plan within 2 % of the cheapest on K is certified, and no dearer one (one is).
    cheapest_direct = min(report["direct_cost"] for report in reports if "direct_cost" in report)
    for report in reports:
        if "direct_cost" in report and report.get("skipped") != "optimum found already":
            within = report["direct_cost"] <= cheapest_direct * (1 + prioritized.CERTIFY_WITHIN)
            assert report.get("certified", False) == within
    assert any(report.get("skipped", "").startswith("direct cost more than 2%") for report in reports)


def test_the_side_assignments_cover_the_first_planned_agents_met_up_to_the_cap():
    # Five unicycles swapping across a circle all meet at the centre: the last agent planned
    # meets the four planned before it, and only the first SIDE_AGENTS of them get sides.
    problem = circle_swap(5)
    planned = [4, 3, 2, 1]
    assignments = prioritized.side_assignments(problem, 0, planned)
    assert len(assignments) == 2**prioritized.SIDE_AGENTS == 8
    assert all(list(sides) == planned[: prioritized.SIDE_AGENTS] for sides in assignments)
    assert len({tuple(sides.values()) for sides in assignments}) == 8
    assert prioritized.side_assignments(problem, 0, []) == []


def test_agents_whose_geodesics_never_meet_have_no_sides_to_try():
    # Two unicycles on parallel lines 10 apart (d = 1): far beyond the detours' clearance.
    assert prioritized.side_assignments(near_miss(5.0), 0, [1]) == []
    assert prioritized.side_assignments(near_miss(0.2), 0, [1]) == [{1: 1}, {1: -1}]


def test_orders_are_tried_in_turn_and_the_cheapest_certified_is_returned():
    problem = three_unicycles()
    solution = prioritized.solve_orders(problem, [[2, 1, 0], [0, 1, 2]], intervals=30, sides=False)
    orders = solution.stats["orders"]
    assert [entry["order"] for entry in orders] == [["a3", "a2", "a1"], ["a1", "a2", "a3"]]
    assert solution.cost == min(entry["cost"] for entry in orders if entry["certified"])
    assert solution.stats["order"] == next(entry["order"] for entry in orders if entry["cost"] == solution.cost)


def test_ties_go_to_the_first():
    costs = [2.0, 1.0 + 1e-13, 1.0, 3.0]
    assert prioritized.cheapest(costs, float) == 1.0 + 1e-13
    assert prioritized.cheapest([2.0, 1.0 + 1e-9, 1.0], float) == 1.0
