"""The pipeline: teams whose interaction graph falls apart are solved group by group."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lieswarm import Agent, Formation, FormationProblem, Solution, pipeline
from lieswarm.cli import main
from lieswarm.groups import SE2
from lieswarm.solvers.prioritized import restricted_problem
from lieswarm.testing import se3_circle_swap, three_unicycles

# Independent groups add up exactly: each group's J is computed by the same code as alone.
SAME = 1e-12


def _two_crossings_and_a_loner() -> FormationProblem:
    """Two head-on pairs far apart, each pair interacting only within itself, and a lone agent."""
    turn = np.pi
    agents = [
        Agent("a", SE2(), np.array([-3.0, 0.0, 0.0]), np.array([3.0, 0.0, 0.0])),
        Agent("b", SE2(), np.array([3.0, 0.2, turn]), np.array([-3.0, 0.2, turn])),
        Agent("c", SE2(), np.array([-3.0, 5.0, 0.0]), np.array([3.0, 5.0, 0.0])),
        Agent("d", SE2(), np.array([3.0, 5.3, turn]), np.array([-3.0, 5.3, turn])),
        Agent("e", SE2(), np.array([0.0, -4.0, 0.0]), np.array([2.0, -4.0, 0.0])),
    ]
    formation = Formation.from_edges(["a", "b", "c", "d", "e"], [("a", "b"), ("c", "d")], safety_distance=1.0)
    return FormationProblem(agents, 8.0, formation)


def test_independent_groups_are_the_connected_interaction_groups_and_the_loners():
    problem = _two_crossings_and_a_loner()
    assert problem.independent_groups() == [[0, 1], [2, 3], [4]]


@pytest.mark.slow
@pytest.mark.parametrize("method", ["direct", "indirect"])
def test_a_team_in_independent_groups_is_solved_group_by_group(method, tmp_path):
    problem = _two_crossings_and_a_loner()
    solution = pipeline.solve(problem, method=method, intervals=60)
    alone = [
        pipeline.solve(restricted_problem(problem, group), method=method, intervals=60)
        for group in problem.independent_groups()
    ]
    assert solution.converged and all(part.converged for part in alone)
    assert solution.cost == pytest.approx(sum(part.cost for part in alone), rel=SAME)
    assert [entry["agents"] for entry in solution.stats["groups"]] == [["a", "b"], ["c", "d"], ["e"]]
    assert set(solution.min_separation) == {"a-b", "c-d"} and solution.smallest_separation > 1.0
    assert solution.certified == (method == "indirect")
    # The merged motion is each group's own at its knots (to the 1e-9 T merging of near-equal nodes
    # and the re-solve's last digits).
    part = alone[1]
    on_part_knots = [np.argmin(np.abs(solution.times - t)) for t in part.times]
    np.testing.assert_allclose(solution.poses[2][on_part_knots, :2], part.poses[0][:, :2], atol=1e-9)
    solution.save(tmp_path / "merged.npz")
    back = Solution.load(tmp_path / "merged.npz")
    assert back.cost == solution.cost and list(back.stages) == ["group:a+b", "group:c+d", "group:e"]


@pytest.mark.slow
def test_a_parked_pair_apart_from_the_team_no_longer_stalls_the_team():
    # Two unicycles parked side by side, pushing each other sideways, in a group of their own:
    # solved with the team, the joint NLP ended at the iteration limit after 91 s.
    from lieswarm import load_scenario

    base = load_scenario(Path(__file__).resolve().parent.parent / "examples" / "three_unicycles.toml").problem
    agents = [
        *base.agents,
        Agent("p1", SE2(), np.array([20.0, 0.0, 0.0]), np.array([20.0, 0.0, 0.0])),
        Agent("p2", SE2(), np.array([20.0, 1.5, 0.0]), np.array([20.0, 1.5, 0.0])),
    ]
    edges = [("a1", "a2"), ("a1", "a3"), ("a2", "a3"), ("p1", "p2")]
    problem = FormationProblem(
        agents, base.horizon, Formation.from_edges([a.name for a in agents], edges, safety_distance=1.0)
    )
    solution = pipeline.solve(problem, method="indirect", intervals=60)
    assert solution.certified, solution.message
    assert solution.smallest_separation > 1.0


def test_the_command_line_lists_the_groups_and_their_alternatives(tmp_path, capsys):
    scenario = tmp_path / "groups.toml"
    scenario.write_text(
        'name = "groups"\ngroup = "SE2"\nhorizon = 8.0\n[formation]\ngraph = "edges"\nsafety_distance = 1.0\n'
        '[[agent]]\nname = "a"\nstart = [-3.0, 0.0, 0.0]\ngoal = [3.0, 0.0, 0.0]\n'
        '[[agent]]\nname = "b"\nstart = [3.0, 0.2, 3.141592653589793]\ngoal = [-3.0, 0.2, 3.141592653589793]\n'
        '[[agent]]\nname = "c"\nstart = [-3.0, 5.0, 0.0]\ngoal = [3.0, 5.0, 0.0]\n'
        '[[agent]]\nname = "d"\nstart = [3.0, 5.3, 3.141592653589793]\ngoal = [-3.0, 5.3, 3.141592653589793]\n'
        '[[edge]]\nagents = ["a", "b"]\n[[edge]]\nagents = ["c", "d"]\n[solver]\nintervals = 60\n'
    )
    out = tmp_path / "run"
    assert main(["solve", str(scenario), "--method", "direct", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "solved as 2 independent groups" in printed and "group a+b: explored" in printed
    summary = json.loads((out / "summary.json").read_text())
    assert [entry["agents"] for entry in summary["groups"]] == [["a", "b"], ["c", "d"]]
    assert all(entry["exploration"]["guesses"] >= 2 for entry in summary["groups"])
    alternatives = json.loads((out / "alternatives.json").read_text())
    assert alternatives and {entry["group"] for entry in alternatives} <= {"a+b", "c+d"}
    assert main(["check", str(scenario)]) == 0
    assert "independent groups (solved apart, then merged): a+b; c+d" in capsys.readouterr().out


def test_arguments_of_the_wrong_type_are_named():
    # Named, rather than an AttributeError from deep inside the solve.
    from lieswarm.solvers import direct

    with pytest.raises(ValueError, match="problem: expected a FormationProblem"):
        pipeline.solve("examples/three_unicycles.toml")
    with pytest.raises(ValueError, match=r"warm_start: expected a lieswarm\.Solution"):
        direct.solve(_two_crossings_and_a_loner(), intervals=20, warm_start="run/solution.npz")


@pytest.mark.parametrize("value", [0, -3, 2.5, True, "100", 2**31])
def test_max_iterations_must_be_a_positive_integer(value):
    # IPOPT's and FATROP's limits are C ints: 2**31 is refused here, not inside the solve.
    with pytest.raises(ValueError, match=r"max_iterations: expected an integer from 1 to 2147483647, got"):
        pipeline.solve(_two_crossings_and_a_loner(), method="direct", intervals=20, max_iterations=value)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["direct", "indirect", "prioritized"])
def test_max_iterations_bounds_every_method_and_its_groups(method):
    # Each head-on pair takes more than two IPOPT iterations on 20 intervals (the 2K stage and
    # the prioritized plans too): two must end every method at the iteration limit, in a
    # team solved group by group as well; without the bound the same solves converge.
    problem = _two_crossings_and_a_loner()
    capped = pipeline.solve(problem, method=method, intervals=20, explore=0, max_iterations=2)
    assert not capped.converged and "iteration limit" in capped.message
    assert pipeline.solve(problem, method=method, intervals=20, explore=0, max_iterations=1000).converged


def test_an_exploration_keeps_the_bound_on_every_coarse_solve():
    from lieswarm.explore import explore

    problem = _two_crossings_and_a_loner()
    pair = restricted_problem(problem, [0, 1])
    bounded = explore(pair, count=4, intervals=20, max_iterations=2)
    assert bounded.tried >= 2 and bounded.converged == 0 and bounded.best is None
    assert explore(pair, count=4, intervals=20).converged >= 2


@pytest.mark.slow
def test_a_smooth_potential_between_a_unicycle_and_a_pointing_agent_has_no_distance():
    # A user's potential may couple an SE(2) agent with an SO(3) one, whose positions (2 and 3
    # coordinates) cannot be subtracted: such a pair has no distance or winding in the
    # separation report; the others keep theirs.
    from dataclasses import dataclass

    from lieswarm import PairPotential
    from lieswarm.groups import SO3

    @dataclass(frozen=True)
    class Heading(PairPotential):
        weight: float = 1e-2
        parameter_fields = ("weight",)

        def value(self, g_i, g_j, group_i, group_j):
            return self.weight * (g_i[0, 0] - g_j[0, 0]) ** 2

    agents = [
        Agent("a", SE2(), np.array([-3.0, 0.0, 0.0]), np.array([3.0, 0.0, 0.0])),
        Agent("b", SE2(), np.array([3.0, 0.2, np.pi]), np.array([-3.0, 0.2, np.pi])),
        Agent("q", SO3(), np.eye(3), SO3().exp(np.array([0.0, 0.0, 1.0]))),
    ]
    formation = Formation.from_edges(["a", "b", "q"], [("a", "b"), ("a", "q", Heading())], safety_distance=1.0)
    problem = FormationProblem(agents, 6.0, formation)
    assert problem.pairs == [(0, 1), (0, 2)] and problem.distance_pairs == [(0, 1)]
    for method in ("direct", "indirect"):
        solution = pipeline.solve(problem, method=method, intervals=30)
        assert solution.converged, solution.message
        assert set(solution.min_separation) == {"a-b"} and solution.min_separation["a-b"]["distance"] >= 1.0
        assert set(solution.exploration.optima[0].windings) == {"a-b"}


EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "three_unicycles.toml"


def test_solve_takes_a_scenario_with_its_solver_table_and_keyword_overrides():
    import dataclasses

    import lieswarm

    scenario = lieswarm.load_scenario(EXAMPLE)
    scenario = dataclasses.replace(
        scenario, solver=dataclasses.replace(scenario.solver, method="direct", intervals=20, explore=0)
    )
    from_table = lieswarm.solve(scenario)
    assert from_table.method == "direct" and from_table.intervals == 20 and from_table.exploration is None
    overridden = lieswarm.solve(scenario, intervals=24)
    assert overridden.intervals == 24
    bare = pipeline.solve(scenario.problem, method="direct", intervals=20, explore=0)
    assert bare.cost == pytest.approx(from_table.cost, rel=1e-9) and bare.iterations == from_table.iterations


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"interval": 20}, r"^interval: unknown option; expected one of method, intervals, "),
        ({"method": "shooting"}, r"^method: expected one of direct, indirect, prioritized, got 'shooting'$"),
        ({"explore": -1}, r"^explore: expected an integer >= 0"),
        ({"explore": -1, "method": "prioritized"}, r"^explore: expected an integer >= 0"),
        ({"priority": ["a1", "zz", "a3"]}, r"^priority: names unknown agent 'zz'"),
    ],
)
def test_a_bad_override_is_one_line_naming_the_field(overrides, message):
    import lieswarm

    with pytest.raises(ValueError, match=message) as raised:
        lieswarm.solve(lieswarm.load_scenario(EXAMPLE), **overrides)
    assert "\n" not in str(raised.value)


def test_prioritized_orders_start_with_the_given_one_and_never_repeat():
    assert pipeline.prioritized_orders([2, 1, 0], 10) == [
        [2, 1, 0],
        [0, 1, 2],
        [1, 2, 0],
        [2, 0, 1],
        [0, 2, 1],
        [1, 0, 2],
    ]
    assert pipeline.prioritized_orders([0, 2, 1], 2) == [[0, 2, 1], [2, 1, 0]]
    assert pipeline.prioritized_orders([0], 3) == [[0]]


@pytest.mark.slow
def test_explore_tells_the_prioritized_method_how_much_to_search():
    # 0: one detour guess per agent (no side search); unset: the side search in one order;
    # N >= 2: N orders, each with the side search (the given one first, then explore.planning_orders).
    problem = three_unicycles()
    single = pipeline.solve(problem, method="prioritized", intervals=20, explore=0)
    searched = pipeline.solve(problem, method="prioritized", intervals=20)
    ordered = pipeline.solve(problem, method="prioritized", intervals=20, explore=2, priority=["a1", "a2", "a3"])
    assert "sides" not in single.stats and "orders" not in single.stats
    assert set(searched.stats["sides"]) == {"a1", "a2", "a3"} and "orders" not in searched.stats
    assert searched.cost <= single.cost * (1 + 1e-8) and searched.certified
    assert [entry["order"] for entry in ordered.stats["orders"]] == [["a1", "a2", "a3"], ["a3", "a2", "a1"]]
    assert ordered.cost == min(entry["cost"] for entry in ordered.stats["orders"]) and ordered.certified


@pytest.mark.slow
def test_six_bodies_swapping_in_one_plane_are_certified_off_it():
    # The default pipeline (exploration, K and 2K, BVP) on six SE(3) bodies in z = 0: it used to
    # certify a planar saddle at J = 36.94 (94 s); off the plane J = 33.08 (17 s, measured).
    solution = pipeline.solve(se3_circle_swap(6), intervals=100)
    assert solution.certified, solution.message
    assert solution.cost < 0.92 * 36.94


def test_a_warm_start_replaces_the_exploration_and_follows_its_class():
    # Continuation (a sweep's neighbouring point): σ from 1 to 1.5 started from the σ = 1 optimum.
    first = pipeline.solve(three_unicycles(), method="indirect", intervals=20)
    nearby = three_unicycles()
    nearby = FormationProblem(
        nearby.agents, nearby.horizon, Formation.complete(nearby.names, safety_distance=1.0, sigma=1.5)
    )
    warm = pipeline.solve(nearby, method="indirect", intervals=20, warm_start=first)
    cold = pipeline.solve(nearby, method="indirect", intervals=20)
    assert warm.stats["warm_started"] and warm.exploration is None and cold.exploration is not None
    assert "warm_started" not in cold.stats
    assert warm.certified and cold.certified
    # The same optimum: equal to the BVP's tolerance (scipy's solve_bvp default, 1e-6 relative).
    assert warm.cost == pytest.approx(cold.cost, rel=1e-6)
