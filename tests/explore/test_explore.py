"""Exploration of local optima and windings (issue 5)."""

from __future__ import annotations

import itertools
import json
import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from helpers import EXAMPLES
from lieswarm import Agent, Formation, FormationProblem, load_scenario, pipeline
from lieswarm.cli import main
from lieswarm.explore import explore, search, seeds
from lieswarm.groups import SE2, SO3
from lieswarm.io.scenario import parse_scenario
from lieswarm.numerics.windings import pair_windings, winding_classes
from lieswarm.solvers import direct
from lieswarm.solvers.nlp import progress
from lieswarm.testing import circle_swap

# The same optimum reached twice agrees to the NLP tolerance (1e-10 on the KKT conditions).
SAME_COST = 1e-8


CROSSING = EXAMPLES / "three_agent_crossing.toml"


def crossing() -> FormationProblem:
    """Three unicycles crossing near the centre from uneven angles, with unequal σ."""
    return load_scenario(CROSSING).problem


@pytest.fixture(scope="module")
def explored():
    problem = crossing()
    return problem, explore(problem, count=8, intervals=60), explore(problem, count=8, intervals=60)


@pytest.mark.slow
def test_explore_8_finds_three_distinct_windings_sorted_by_cost(explored):
    _, first, _ = explored
    assert len(first.optima) >= 3
    costs = [optimum.cost for optimum in first.optima]
    # Sorted by cost; mirror images tie to rounding and keep their guesses' order.
    assert all(later >= earlier * (1 - SAME_COST) for earlier, later in itertools.pairwise(costs))
    assert costs[-1] > costs[0] * (1 + 100 * SAME_COST)
    assert len({optimum.classes for optimum in first.optima}) == len(first.optima)


@pytest.mark.slow
def test_exploration_is_deterministic(explored):
    _, first, second = explored
    assert first.table() == second.table()


@pytest.mark.slow
def test_default_reaches_the_cheapest_optimum_of_a_broad_search():
    problem = crossing()
    broad = explore(problem, count=16, intervals=60)
    default = pipeline.solve(problem, method="direct", intervals=60)
    assert default.converged
    assert default.cost == pytest.approx(broad.best.cost, rel=SAME_COST)


def test_one_agent_has_no_pair_class_only_its_turn_and_exploring_does_not_change_the_answer():
    agent = Agent("solo", SE2(), np.zeros(3), np.array([2.0, 1.0, 0.3]))
    problem = FormationProblem([agent], 2.0, Formation.empty(["solo"]))
    exploration = explore(problem, count=6, intervals=40)
    # No pairs: the optima differ only in the agent's rotation class (the short way, 0, and the
    # agent turned the other way, -1: its heading's boundary turn is +0.3).
    assert [optimum.rotations["solo"] for optimum in exploration.optima] == [0, -1]
    plain = direct.solve(problem, intervals=40)
    assert exploration.best.cost == pytest.approx(plain.cost, rel=SAME_COST)


@pytest.mark.slow
def test_windings_of_a_swap_are_half_turns_of_opposite_sign_for_the_two_classes():
    problem = crossing()
    exploration = explore(problem, count=8, intervals=40)
    for optimum in exploration.optima:
        for value in optimum.windings.values():
            assert abs(abs(value) - 0.5) < 1e-10  # goals = -starts: one side swap is w = ±1/2 (1e-15 seen)
    # One optimum per class: pair classes and rotation classes (an agent turned the other way is
    # another optimum of the same pair classes).
    classes = {
        (tuple(winding_classes(problem, optimum.solution).values()), tuple(optimum.rotations.values()))
        for optimum in exploration.optima
    }
    assert len(classes) == len(exploration.optima)


def test_pointing_agents_have_windings_about_their_mean_direction():
    quarter = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])  # 90° about z
    a = Agent("a", SO3(), np.array([1.0, 0.0, 0.0, 0.0]), quarter)
    b = Agent("b", SO3(), quarter, np.array([1.0, 0.0, 0.0, 0.0]))
    problem = FormationProblem([a, b], 3.0, Formation.complete(["a", "b"], safety_distance=0.3))
    solution = direct.solve(problem, intervals=30)
    assert solution.converged
    (winding,) = pair_windings(problem, solution).values()
    # The pointing directions swap along the equator: the relative vector turns half a turn.
    assert abs(abs(winding) - 0.5) < 1e-10  # the directions end swapped exactly: ±1/2 (4e-14 seen)


@pytest.mark.slow
def test_cli_explore_writes_alternatives_and_prints_a_table(tmp_path, capsys):
    scenario = CROSSING
    out = tmp_path / "run"
    code = main(
        [
            "solve",
            str(scenario),
            "--method",
            "direct",
            "--intervals",
            "40",
            "--explore",
            "8",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "distinct optima" in printed and "rank" in printed
    summary = json.loads((out / "summary.json").read_text())
    alternatives = json.loads((out / "alternatives.json").read_text())
    assert summary["exploration"]["guesses"] == 8 and summary["exploration"]["timed_out"] == 0
    assert len(alternatives) == summary["exploration"]["distinct_optima"] - 1
    assert all(item["cost"] >= summary["cost"] for item in alternatives)
    assert set(summary["windings"]) == {"a-b", "a-c", "b-c"}
    assert (
        main(
            [
                "solve",
                str(scenario),
                "--method",
                "direct",
                "--intervals",
                "40",
                "--explore",
                "0",
                "--out",
                str(tmp_path / "plain"),
                "--quiet",
            ]
        )
        == 0
    )
    assert not (tmp_path / "plain" / "alternatives.json").exists()


@pytest.mark.slow
def test_the_default_lists_unrefined_optima_apart_and_says_why():
    # The example is mirror-symmetric: mirror images tie on the coarse grid and are not refined.
    problem = load_scenario(EXAMPLES / "three_unicycles.toml").problem
    solution = pipeline.solve(problem, method="direct", intervals=60)
    optima = solution.exploration.optima
    unrefined = [optimum for optimum in optima if optimum.solution.intervals != 60]
    assert unrefined, "expected mirror images left on the coarse grid"
    assert all(optimum.note for optimum in unrefined)
    assert not any(optimum.note for optimum in optima if optimum.solution.intervals == 60)
    # Refined ones first, then the coarse ones under their own heading.
    first_unrefined = optima.index(unrefined[0])
    assert all(optimum.solution.intervals != 60 for optimum in optima[first_unrefined:])
    assert "not refined" in solution.exploration.table()
    assert solution.cost == min(optimum.cost for optimum in optima[:first_unrefined])


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["three_unicycles.toml", "three_agent_crossing.toml"])
def test_the_default_is_never_worse_than_a_single_solve(scenario):
    # The built-in exploration starts from the plain solve's own guess (explore.py).
    problem = load_scenario(EXAMPLES / scenario).problem
    default = pipeline.solve(problem, method="direct", intervals=60)
    single = pipeline.solve(problem, method="direct", intervals=60, explore=0)
    assert default.converged and single.converged
    assert default.cost <= single.cost * (1 + SAME_COST)
    assert default.exploration.tried <= 10  # 8 side assignments, the plain guess and the single solve's start


@pytest.mark.slow
def test_a_class_whose_refinement_fails_gives_way_to_the_next(monkeypatch):
    # The cheapest coarse class cannot be refined on K (here: made to fail): the answer must be
    # the next class, refined, and the failed one listed with the reason, not the failure.
    from lieswarm.explore import search as exploring
    from lieswarm.solution import Status

    problem = load_scenario(CROSSING).problem
    honest = explore(problem, count=6, intervals=40)
    cheapest = honest.best.classes
    original = exploring.direct.solve_subset

    def failing_first_class(problem_, **options):
        solution = original(problem_, **options)
        if options.get("intervals") == 40 and options.get("warm_start") is not None:
            from lieswarm.numerics.windings import signature

            if signature(problem_, solution) == cheapest:
                solution.status = Status.COLLIDES_BETWEEN_KNOTS
        return solution

    monkeypatch.setattr(exploring.direct, "solve_subset", failing_first_class)
    result = explore(problem, count=6, intervals=40)
    assert result.best is not None and result.best.solution.converged and result.best.classes != cheapest
    assert result.best.solution.intervals == 40
    failed = [item for item in result.optima if item.classes == cheapest]
    assert failed and "refinement on K=40 failed (collides_between_knots)" in failed[0].note


@pytest.mark.slow
def test_when_no_class_can_be_refined_the_answer_is_not_a_coarse_optimum():
    # A metric that makes driving nearly free lets head-on agents jump past each other within
    # one interval: on K = 20 every class's refinement collides between knots (a helper's sweep
    # found the default returning the coarse K = 16 optimum as converged, its motion passing
    # 0.30 apart with d = 1). The answer must be the single solve's honest failure instead.
    from lieswarm.solution import Status

    agents = [
        Agent("a1", SE2(), np.array([-4.0, 0.0, 0.0]), np.array([4.0, 0.0, 0.0]), metric=[1000.0, 0.001]),
        Agent("a2", SE2(), np.array([4.0, 0.3, np.pi]), np.array([-4.0, 0.3, np.pi]), metric=[1000.0, 0.001]),
        Agent("a3", SE2(), np.array([0.2, -4.0, np.pi / 2]), np.array([0.2, 4.0, np.pi / 2]), metric=[1000.0, 0.001]),
        Agent(
            "a4", SE2(), np.array([-0.2, 4.0, -np.pi / 2]), np.array([-0.2, -4.0, -np.pi / 2]), metric=[1000.0, 0.001]
        ),
    ]
    problem = FormationProblem(agents, 8.0, Formation.complete([a.name for a in agents], safety_distance=1.0))
    solution = pipeline.solve(problem, method="direct", intervals=20)
    assert solution.exploration is not None and solution.exploration.optima
    assert all(optimum.note for optimum in solution.exploration.optima)
    assert solution.exploration.best is None
    assert not solution.converged and solution.status is Status.COLLIDES_BETWEEN_KNOTS
    assert solution.intervals == 20


def test_an_interrupted_solve_stops_the_exploration(monkeypatch):
    # A direct solve raises KeyboardInterrupt at an interrupt (tests/solvers/test_interrupts.py):
    # the exploration must let it through, not take it for a failed guess and go on.
    from lieswarm.explore import search as exploring

    original = exploring.direct.solve_subset
    calls = []

    def interrupted(problem_, **options):
        original(problem_, **options)
        calls.append(1)
        raise KeyboardInterrupt

    monkeypatch.setattr(exploring.direct, "solve_subset", interrupted)
    with pytest.raises(KeyboardInterrupt):
        explore(load_scenario(CROSSING).problem, count=6, intervals=40)
    assert len(calls) == 1


@pytest.mark.slow
def test_the_default_answer_of_pointing_agents_is_mirror_symmetric():
    # The SO(3) example and its mirror image (y -> -y: quaternions (w, x, y, z) -> (w, -x, y, -z))
    # have the same optima. The default exploration must reach the same cost on both: it did
    # not while pass-left/pass-right detours were planar only (every 3-D side assignment gave
    # the same guess, and the mirror landed 1.4 % higher).
    original = load_scenario(EXAMPLES / "three_pointers_so3.toml").problem
    flip = np.array([1.0, -1.0, 1.0, -1.0])
    mirrored = original.with_agents(
        [
            Agent(agent.name, SO3(), flip * agent.start_pose, flip * agent.goal_pose, sigma=agent.sigma)
            for agent in original.agents
        ]
    )
    costs = [pipeline.solve(problem, method="direct", intervals=60).cost for problem in (original, mirrored)]
    assert abs(costs[0] - costs[1]) <= SAME_COST * costs[0]


@pytest.mark.slow
def test_guesses_that_meet_another_agent_are_replaced_not_counted():
    # A symmetric five-agent swap (all geodesics meet at the centre): --explore 12 used to seed
    # with side assignments whose detours met another agent, skip them all, and report
    # "6 guesses, 0 converged". Every counted guess is now a solve.
    agents = []
    for index in range(5):
        angle = 2 * np.pi * index / 5
        start, goal = 3.0 * np.array([np.cos(angle), np.sin(angle)]), -3.0 * np.array([np.cos(angle), np.sin(angle)])
        agents.append(Agent(f"r{index}", SE2(), np.array([*start, angle + np.pi]), np.array([*goal, angle + np.pi])))
    problem = FormationProblem(agents, 10.0, Formation.complete([agent.name for agent in agents], safety_distance=1.0))
    exploration = explore(problem, count=12, intervals=40)
    assert exploration.tried >= 6 and exploration.converged == exploration.tried
    assert len(exploration.optima) >= 3


def test_the_winding_of_bodies_stacked_above_each_other_is_undefined():
    # Same x and y at start and goal: the x-y projection of their relative vector vanishes,
    # so it has no direction to turn (it used to come out as +0.25 in one place and 0 in another).
    from lieswarm.groups import SE3

    lo = Agent(
        "lo", SE3(), np.array([0, 0, 0, 1, 0, 0, 0.0]), np.array([0, 0, 3, 1, 0, 0, 0.0]), actuated=[0, 1, 2, 3, 4, 5]
    )
    hi = Agent(
        "hi", SE3(), np.array([0, 0, 3, 1, 0, 0, 0.0]), np.array([0, 0, 0, 1, 0, 0, 0.0]), actuated=[0, 1, 2, 3, 4, 5]
    )
    problem = FormationProblem([lo, hi], 6.0, Formation.complete(["lo", "hi"], safety_distance=1.0))
    solution = direct.solve(problem, intervals=30)
    assert solution.converged
    assert np.isnan(pair_windings(problem, solution)["lo-hi"])
    assert winding_classes(problem, solution) == {"lo-hi": 0}


def test_the_winding_of_a_pass_right_overhead_is_undefined():
    # Head-on along x, 0.5 apart in z: one body flies over the other with y = 0 throughout, so
    # the x-y offset crosses zero (between samples, where the samples see 0.005 against a 0.5
    # distance). Rounding decided its sign and the class before; now it is undefined everywhere.
    from lieswarm.groups import SE3

    a = Agent("a", SE3(), np.array([-4, 0, 0, 1, 0, 0, 0.0]), np.array([4, 0, 0, 1, 0, 0, 0.0]))
    b = Agent("b", SE3(), np.array([4, 0, 0.5, 0, 0, 0, 1.0]), np.array([-4, 0, 0.5, 0, 0, 0, 1.0]))
    problem = FormationProblem([a, b], 6.0, Formation.complete(["a", "b"], safety_distance=1.0))
    solution = direct.solve(problem, intervals=40)
    assert solution.converged
    assert np.isnan(pair_windings(problem, solution)["a-b"])


@pytest.mark.slow
def test_exploration_solves_are_capped_but_the_plain_guess_keeps_the_full_budget(monkeypatch):
    # A guess that needs hundreds of iterations is given up (EXPLORE_MAX_ITERATIONS); made
    # tiny here, every side-assignment solve fails, and the built-in exploration still returns
    # the single solve's answer from the plain guess, which is not capped.
    from lieswarm.explore import search as exploring

    problem = crossing()
    single = pipeline.solve(problem, method="direct", intervals=40, explore=0)
    monkeypatch.setattr(exploring, "EXPLORE_MAX_ITERATIONS", 1)
    # A price that does not bind, so that the search reaches the plain guess after the failures.
    monkeypatch.setattr(exploring, "DEFAULT_PRICE", 1000.0)
    default = pipeline.solve(problem, method="direct", intervals=40)
    # The single solve comes first, uncapped, and is one of the optima; of the coarse solves
    # the plain guess's keeps the full budget, and nothing else converges.
    assert default.exploration.tried >= 3 and default.exploration.converged == 1
    assert default.converged and default.cost == pytest.approx(single.cost, rel=SAME_COST)
    explicit = explore(problem, count=4, intervals=40)
    assert explicit.converged <= 1  # only a plain-guess solve, if it is among the four


@pytest.mark.slow
def test_a_grid_under_12_intervals_is_explored_on_12():
    # On 10 intervals the detours could not hold their sides (the side assignments collapsed
    # into two classes and the default missed the cheaper one): the exploration runs on 12.
    problem = load_scenario(EXAMPLES / "three_unicycles.toml").problem
    default = pipeline.solve(problem, method="direct", intervals=10)
    broad = explore(problem, count=16, intervals=10)
    assert default.exploration.coarse_intervals == 12 and default.intervals == 10 and default.converged
    assert default.cost <= broad.best.cost * (1 + SAME_COST)
    # The side assignments hold on 12: eight guesses (unpriced) reach at least four classes.
    eight = explore(problem, count=8, intervals=10)
    assert eight.coarse_intervals == 12
    assert len({optimum.classes for optimum in eight.optima}) >= 4


@pytest.mark.slow
def test_asking_for_more_guesses_never_ends_above_the_default():
    # An explicit count above the built-in exploration's replays it first: six unicycles
    # swapping across a circle of radius 4 ended 2.3 % above the default with 12 and 16 guesses
    # (on the 25-interval grid that exploring K = 200 uses).
    from lieswarm.explore import default_exploration

    agents = []
    for index in range(6):
        angle = 2 * np.pi * index / 6 + 0.1
        start = np.array([4 * np.cos(angle), 4 * np.sin(angle), angle + np.pi])
        goal = np.array([-4 * np.cos(angle), -4 * np.sin(angle), angle + np.pi])
        agents.append(Agent(f"a{index}", SE2(), start, goal))
    problem = FormationProblem(agents, 10.0, Formation.complete([agent.name for agent in agents], safety_distance=1.0))
    budget = default_exploration(problem)
    default = explore(problem, count=budget, intervals=25, builtin=True)
    assert default.polished
    for count in (budget + 4, 2 * budget):
        more = explore(problem, count=count, intervals=25)
        assert more.best.cost <= default.best.cost * (1 + SAME_COST)
        assert more.tried >= default.tried
        # The replay includes the default's polish, from the same optima in the same order (when
        # it polished only after the rest of the budget, a 10-agent circle swap's 64-guess
        # search ended 0.8 % above the default).
        assert more.polished[: len(default.polished)] == default.polished


def _crossing(rows, horizon: float) -> FormationProblem:
    """Unicycles from ``(start, goal, sigma)`` rows, every pair with d = 1."""
    agents = [Agent(f"r{index}", SE2(), start, goal, sigma=sigma) for index, (start, goal, sigma) in enumerate(rows)]
    return FormationProblem(agents, horizon, Formation.complete([agent.name for agent in agents], safety_distance=1.0))


def five_agent_crossing() -> FormationProblem:
    """Five unicycles crossing a disc of radius 5 from uneven angles, with unequal σ (the optima
    benchmark's first random scenario, rounded): ten conflicting pairs, 1024 side assignments."""
    return _crossing(
        [
            ([5.143, 0.009, -3.047], [-5.113, 0.137, -3.015], 1.613),
            ([0.727, 4.894, -2.368], [-1.542, -4.96, -2.754], 1.038),
            ([-1.541, 4.129, -1.271], [1.633, -4.415, -2.026], 2.793),
            ([0.748, -4.647, 1.54], [-1.68, 4.395, 1.297], 1.002),
            ([3.081, -3.394, 2.278], [-2.793, 3.034, 2.311], 1.774),
        ],
        11.083,
    )


def four_agent_crossing() -> FormationProblem:
    """The optima benchmark's random 24, rounded: three of its pairs nearly head-on."""
    return _crossing(
        [
            ([3.579, 1.266, -2.964], [-2.719, -2.63, -2.565], 1.272),
            ([-0.378, 3.17, -1.681], [-0.089, -3.397, -1.827], 2.508),
            ([-2.652, 1.359, -0.532], [2.303, -1.363, -0.224], 1.352),
            ([0.682, -3.215, 1.502], [-0.532, 2.691, 1.201], 2.489),
        ],
        9.967,
    )


@pytest.mark.slow
@pytest.mark.parametrize("crossing", [five_agent_crossing, four_agent_crossing])
def test_the_default_finds_the_cheapest_class_of_a_crossing(crossing):
    # Too many side assignments to enumerate: the default seeds from the pairs' natural sides
    # and the cheapest flips from them.
    # Five agents: with all-left, all-right and random assignments as seeds it ended 4.5 %
    # above what 32 guesses find (38.515 against 36.839; 16 guesses did not find it either).
    # Four agents: the cheapest class is the fifth side assignment in price order. The price
    # order used to stop at half the budget (one of its four assignments reproduced a covered
    # class, and all-right took its place), and the detours planned in the two usual orders
    # dropped one of its sides: the default ended 0.27 % above what 32 guesses find (21.2762
    # against 21.2193).
    problem = crossing()
    default = pipeline.solve(problem, method="direct", intervals=30)
    broad = explore(problem, count=32, intervals=30)
    assert default.converged
    assert default.cost == pytest.approx(broad.best.cost, rel=SAME_COST)


def test_a_seed_passes_its_flipped_pairs_on_their_requested_sides():
    # The cheapest class of the four-agent crossing flips pairs 1-2 and 2-3 from their natural
    # sides. Planned last agent first or first agent first, the detours drop the 1-2 side (the
    # agent planned before already blocks it) and land in another class; a rotation of the
    # order holds it.
    from lieswarm.explore import natural_sides, planning_orders, sided_guess, solution_sides
    from lieswarm.guesses import conflicting_pairs, detour_guess

    problem = four_agent_crossing()
    times = np.linspace(0.0, problem.horizon, 14)
    pairs = conflicting_pairs(problem, times)
    sides, _ = natural_sides(problem, pairs)
    flipped = [(1, 2), (2, 3)]
    pattern = {pair: -side if pair in flipped else side for pair, side in sides.items()}
    for order in planning_orders(problem.size)[:2]:
        plain = detour_guess(problem, times, order=order, pair_sides=pattern)
        assert solution_sides(problem, plain.configurations, flipped) != {pair: pattern[pair] for pair in flipped}
    guess = sided_guess(problem, times, pattern, pairs, set(), required=flipped)
    assert solution_sides(problem, guess.configurations, flipped) == {pair: pattern[pair] for pair in flipped}
    # Without required pairs the first guess in a new class serves (the old behaviour).
    first = sided_guess(problem, times, pattern, pairs, set())
    np.testing.assert_array_equal(
        first.configurations[0], detour_guess(problem, times, order=[3, 2, 1, 0], pair_sides=pattern).configurations[0]
    )


@pytest.mark.slow
def test_the_local_search_does_not_expand_the_images_of_an_expanded_optimum():
    # Four unicycles swapping across a circle: each optimum comes with its rotations and
    # mirror images (exact cost ties). Expanding an image only gives the images of flips
    # already solved; without the rule the search expanded three images of the cheapest
    # class in 16 guesses, with it three distinct optima.
    agents = []
    for index in range(4):
        angle = np.pi * index / 2
        start = 3.0 * np.array([np.cos(angle), np.sin(angle)])
        agents.append(Agent(f"s{index}", SE2(), [*start, angle + np.pi], [*-start, angle + np.pi]))
    problem = FormationProblem(agents, 10.0, Formation.complete([agent.name for agent in agents], safety_distance=1.0))
    found = explore(problem, count=16, intervals=15, coarse_intervals=15, builtin=True)
    cost = {optimum.classes: optimum.cost for optimum in found.optima}
    expanded = [cost[classes] for classes in found.expanded]
    assert len(expanded) >= 2
    # 1e-9: the tie rule's own threshold (images agree to the NLP's tolerance, ~1e-12 here).
    assert all(abs(a - b) > 1e-9 * a for index, a in enumerate(expanded) for b in expanded[:index])
    images = [value for value in cost.values() if abs(value - expanded[0]) <= 1e-9 * value]
    assert len(images) >= 2


class FakeClock:
    """A clock (seconds) that moves by ``tick`` at every reading and when told to."""

    def __init__(self, tick: float = 0.0):
        self.now, self.tick = 0.0, tick

    def __call__(self) -> float:
        self.now += self.tick
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += seconds


def test_an_exploration_solve_that_crawls_is_given_up_at_its_time_limit(monkeypatch):
    # A callback makes the third coarse solve's iterations take 1 s each (a crawling solve: on a
    # 12-agent crossing one takes 1.6 s per iteration against 0.05 s for the others) on a fake
    # clock that the NLP's time limits (solvers.nlp.progress) read too. The other solves take no time on it,
    # so the limit is EXPLORE_TIME_FLOOR = 1 s: the slowed solve stops at its first iteration
    # past it, not after its 15-25 iterations, and the exploration goes on.
    from types import SimpleNamespace

    from lieswarm.explore import EXPLORE_TIME_FLOOR, ExploreOptions, Search
    from lieswarm.explore import search as search_module

    problem = load_scenario(EXAMPLES / "three_unicycles.toml").problem
    clock = FakeClock()
    monkeypatch.setattr(progress, "time", SimpleNamespace(perf_counter=clock))
    # The limit is the larger of the floor and a pace the solves measure on the real clock: on
    # a loaded machine that pace can exceed the floor. A pace of 0 leaves the floor alone.
    monkeypatch.setattr(search_module, "EXPLORE_TIME_PACE", 0.0)
    starts = []

    def slow_third(info):
        if info.stage.startswith("explore") and info.iteration == 0:
            starts.append(clock())
        if len(starts) == 3:
            clock.advance(1.0)

    options = ExploreOptions(count=8, intervals=25, callback=slow_third, local_search=False)
    found = Search(problem, options, clock=clock).run()
    assert found.timed_out == 1
    assert found.converged == found.tried - 1
    assert len(found.optima) >= 3
    assert EXPLORE_TIME_FLOOR < starts[3] - starts[2] <= EXPLORE_TIME_FLOOR + 1.0
    # The exploration's timings are read on its clock: the slowed solve is all the time spent.
    assert found.timings["total_s"] == pytest.approx(starts[3] - starts[2])


def test_natural_sides_from_the_geometry_of_the_pass():
    from lieswarm.explore import natural_sides
    from lieswarm.guesses import CLEARANCE

    def pair(offset, shift=0.0, angle=0.0):
        # a drives along a line through the origin, b the other way on a parallel line
        # `offset` to a's left, both at constant speed; rotated by `angle`.
        rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        a0, a1 = rotation @ [-3.0, 0.0], rotation @ [3.0, 0.0]
        b0, b1 = rotation @ [3.0 + shift, offset], rotation @ [-3.0 + shift, offset]
        agents = [
            Agent("a", SE2(), [*a0, angle], [*a1, angle]),
            Agent("b", SE2(), [*b0, angle + np.pi], [*b1, angle + np.pi]),
        ]
        return FormationProblem(agents, 6.0, Formation.complete(["a", "b"], safety_distance=1.0))

    clearance = CLEARANCE * 1.0
    # b passes on a's left: Δ = p_b - p_a points left while Δv points back, Δv × Δ < 0.
    left = natural_sides(pair(0.4), [(0, 1)])
    right = natural_sides(pair(-0.4), [(0, 1)])
    assert left[0][(0, 1)] == -right[0][(0, 1)]
    # Flipping costs (D + m)² - (D - m)² = 4 D m while the lines pass within D = 1.5 d.
    assert left[1][(0, 1)] == pytest.approx(4 * clearance * 0.4, rel=1e-5)
    assert right[1][(0, 1)] == pytest.approx(4 * clearance * 0.4, rel=1e-5)
    # Head-on (no side is natural: side +1, price 0, and side_patterns draws its sides), also
    # when the two meet between the 201 samples the sides are read on, at any angle.
    for shift, angle in ((0.0, 0.0), (0.0137, 0.0), (0.05, 0.7), (0.011, 2.3)):
        assert natural_sides(pair(0.0, shift, angle), [(0, 1)]) == ({(0, 1): 1}, {(0, 1): 0.0})


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.0, 10.0, allow_nan=False), min_size=1, max_size=7), st.integers(1, 140))
def test_cheapest_flips_are_the_cheapest_sets_in_order(values, count):
    from itertools import combinations

    from lieswarm.explore import cheapest_flips

    penalties = {(index, index + 1): value for index, value in enumerate(values)}
    flips = cheapest_flips(penalties, count)
    totals = [sum(penalties[pair] for pair in chosen) for chosen in flips]
    every = sorted(sum(chosen) for size in range(len(values) + 1) for chosen in combinations(values, size))
    assert len(flips) == min(count, 2 ** len(values))
    assert len(set(map(frozenset, flips))) == len(flips)
    assert flips[0] == ()
    # The enumeration is exact: the k-th set found has the k-th smallest total of all 2^n sets.
    assert totals == pytest.approx(every[: len(flips)], abs=1e-9)


def test_ranked_patterns_flip_priced_pairs_and_draw_head_on_sides():
    from lieswarm.explore import side_patterns

    pairs = [(0, 1), (0, 2), (1, 2), (1, 3), (2, 3)]
    sides = {(0, 1): 1, (0, 2): -1, (1, 2): 1, (1, 3): 1, (2, 3): -1}
    penalties = {(0, 1): 0.5, (0, 2): 2.0, (1, 2): 0.0, (1, 3): 0.0, (2, 3): 0.0}
    patterns = side_patterns(pairs, 8, np.random.default_rng(3), natural=(sides, penalties))
    assert patterns == side_patterns(pairs, 8, np.random.default_rng(3), natural=(sides, penalties))
    assert len(patterns) == 8 and len({tuple(p.values()) for p in patterns}) == 8
    ranked = patterns[:4]
    # Priced pairs: the natural sides, then the cheapest flips (0-1 alone, then 0-2 alone, ...).
    assert [(p[(0, 1)], p[(0, 2)]) for p in ranked[:3]] == [(1, -1), (-1, -1), (1, 1)]
    # Head-on pairs: seeded draws, not one fixed side.
    assert len({(p[(1, 2)], p[(1, 3)], p[(2, 3)]) for p in ranked}) > 1
    # Then all-left and all-right (unless drawn already), then random ones.
    assert [1] * 5 in [list(p.values()) for p in patterns[:6]] and [-1] * 5 in [list(p.values()) for p in patterns[:6]]


@pytest.mark.slow
def test_the_default_tries_the_single_solves_own_start():
    # Five unicycles swapping across a circle of radius 3.5: the single solve builds its guess
    # on its mesh-sequencing grid (15 intervals for K = 60), where the cheapest candidate is
    # another than on the exploration grid (14); the class it reaches was never tried, and the
    # default ended 2.7 % above it (25.919 against 25.248). The default now starts from that
    # very guess, taken onto the exploration grid.
    from lieswarm.explore import single_solve_guess

    agents = []
    for index in range(5):
        angle = 2 * np.pi * index / 5
        start = 3.5 * np.array([np.cos(angle), np.sin(angle)])
        agents.append(Agent(f"s{index}", SE2(), [*start, angle + np.pi], [*-start, angle + np.pi]))
    problem = FormationProblem(agents, 10.0, Formation.complete([agent.name for agent in agents], safety_distance=1.0))
    start = direct.starting_grid(problem, 60)
    guess = single_solve_guess(problem, 60, np.linspace(0.0, 10.0, 15))
    built = direct.default_guess(problem, np.linspace(0.0, 10.0, start + 1)).description
    assert guess.description == f"default: {built} (built on K={start})"
    default = pipeline.solve(problem, method="direct", intervals=60)
    single = pipeline.solve(problem, method="direct", intervals=60, explore=0)
    assert default.converged and single.converged
    assert default.cost <= single.cost * (1 + SAME_COST)


def five_agent_crossing_18() -> FormationProblem:
    """The optima benchmark's random 18, rounded: five unicycles, ten conflicting pairs."""
    return _crossing(
        [
            ([3.202, 0.946, -2.878], [-2.92, -1.471, -3.12], 1.14),
            ([0.846, 3.014, -2.258], [-1.974, -3.127, -2.422], 2.793),
            ([-1.152, 3.122, -0.833], [1.047, -2.299, -0.492], 2.319),
            ([-3.005, -1.138, 0.277], [3.457, 0.266, 0.118], 1.21),
            ([2.307, -1.662, 2.83], [-2.841, 1.928, 2.805], 2.725),
        ],
        9.589,
    )


@pytest.mark.slow
def test_the_polish_finds_a_cheaper_class_than_the_planned_local_search(monkeypatch):
    # Random 18 of the optima benchmark: the planned flips stall in a class 2.4 % above the
    # cheapest (32.73 against 31.95 at K = 30); flipping pairs of the optima themselves reaches
    # it. Without the polish (patience 0) the same exploration ends in the dearer class.
    from lieswarm.explore import default_exploration
    from lieswarm.explore import search as exploration

    problem = five_agent_crossing_18()
    budget = default_exploration(problem)
    # The built-in turns (a class move of their own, tested in test_builtin.py) off in both runs,
    # so that the planned search's solves are its seeds and flips alone.
    monkeypatch.setattr(exploration, "BUILTIN_TURNS", 0)
    polished = explore(problem, count=budget, intervals=30, builtin=True, refine_within=0.02)
    patience = exploration.POLISH_PATIENCE
    monkeypatch.setattr(exploration, "POLISH_PATIENCE", 0)
    planned = explore(problem, count=budget, intervals=30, builtin=True, refine_within=0.02)
    assert planned.polished == [] and planned.tried <= budget + 2  # + the plain and single-solve starts
    # 1 %: the two optima are 2.4 % apart; either end is a converged optimum to 1e-10.
    assert polished.best.cost < planned.best.cost * (1 - 0.01)
    assert polished.best.guess.startswith("polish: ")
    assert polished.best.classes not in {optimum.classes for optimum in planned.optima}
    # The polish stops after POLISH_PATIENCE flips and reroutes without a cheaper optimum (the
    # turns, at most TURNS_PER_BASE per base polished, do not count): the cheapest coarse optimum
    # was found at most that many solves before the end (its refined cost may rank another class
    # first only by the refinement's own change, well under 1 %).
    coarse_best = min(optimum.found for optimum in polished.optima if optimum.guess == polished.best.guess)
    assert polished.tried - coarse_best <= patience + exploration.TURNS_PER_BASE * len(polished.polished)
    assert len(polished.polished) == len(set(polished.polished)) >= 2
    # Its agent moves take part: one of the classes found comes from a mirrored or straightened
    # agent (here r3 mirrored).
    assert any(" mirrored" in optimum.guess or " straightened" in optimum.guess for optimum in polished.optima)


def test_the_polish_runs_only_where_the_assignments_are_not_enumerated():
    # Three agents, at most three conflicting pairs: every side assignment is tried, and the
    # default's price on the examples stays as it was.
    problem = crossing()
    found = explore(problem, count=8, intervals=25, builtin=True)
    assert found.polished == [] and not any(optimum.guess.startswith("polish") for optimum in found.optima)


def test_the_single_solves_start_built_on_another_grid_has_its_own_name():
    # Built on the single solve's starting grid, the plain guess is another guess (on the
    # 6-agent circle swap another class): when it shared the plain guess's name the exploration
    # skipped it as already tried, and a 12-agent swap's default ended above a single solve
    # (180.26 against 176.95).
    from lieswarm.explore import plain_guess, single_solve_guess
    from lieswarm.numerics.windings import signature_of

    problem = circle_swap(6)
    times = np.linspace(0.0, problem.horizon, 16)
    plain = plain_guess(problem, times)
    # K = 30: the exploration explores on 15 intervals, a single solve starts on 30.
    single = single_solve_guess(problem, 30, times, built=plain)
    assert direct.starting_grid(problem, 30, "ipopt") == 30
    assert signature_of(problem, single.configurations) != signature_of(problem, plain.configurations)
    assert single.description != plain.description and single.description.startswith("default: ")


def test_solves_given_up_at_their_time_limit_are_counted_and_reported(tmp_path, capsys, monkeypatch):
    # A limit far below one IPOPT iteration, on a fake clock that moves 1 ms at every reading:
    # every coarse solve after the first converged one (which sets the pace) is given up, except
    # the plain solve's own guess (no limit).
    from types import SimpleNamespace

    from lieswarm.explore import search as explore_module

    monkeypatch.setattr(progress, "time", SimpleNamespace(perf_counter=FakeClock(tick=1e-3)))
    monkeypatch.setattr(explore_module, "EXPLORE_TIME_PACE", 1e-12)
    monkeypatch.setattr(explore_module, "EXPLORE_TIME_FLOOR", 1e-12)
    out = tmp_path / "run"
    assert (
        main(
            [
                "solve",
                str(CROSSING),
                "--method",
                "direct",
                "--intervals",
                "40",
                "--explore",
                "8",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    given_up = summary["exploration"]["timed_out"]
    assert given_up >= 1 and summary["exploration"]["converged"] + given_up <= summary["exploration"]["guesses"]
    assert f", {given_up} given up at their time limit" in capsys.readouterr().out


# The campaign's four-unicycle swap 019 of seed 7 (benchmarks/campaign.py, generate_case(7, 19)),
# whose cheapest optimum known (the independent multi-start reference of issue 21, 8.4294541 at
# K = 60) has a0 and a1 turned the other way, in the pair class of the plain solve's optimum.
CAMPAIGN_019 = """
# Campaign scenario 19 of seed 7: SE2, 4 agents, swap, graph edges.
name = "campaign-019"
group = "SE2"
horizon = 14.775911131279342
metric = "identity"

[formation]
graph = "edges"
safety_distance = 0.6856376909795163

[[agent]]
name = "a0"
start = [0.458111834958854, 0.35572359302968004, 0.21317398386362507]
goal = [-0.20821849781739532, -1.6962480580489812, 2.0467576980263242]
sigma = 0.6912602480386518

[[agent]]
name = "a1"
start = [-0.9074930599264885, 1.6749518189927317, -1.990724371326222]
goal = [0.458111834958854, 0.35572359302968004, 1.0968912551243601]
sigma = 1.3886832077474576

[[agent]]
name = "a2"
start = [-1.36269729683345, -0.29642097791983346, 0.005674820596215824]
goal = [-0.9074930599264885, 1.6749518189927317, -0.6265461833440944]
sigma = 1.3877790913656234

[[agent]]
name = "a3"
start = [-0.20821849781739532, -1.6962480580489812, 0.20397918538555704]
goal = [-1.36269729683345, -0.29642097791983346, -1.531021568486311]
sigma = 0.6455455037496598

[[edge]]
agents = ["a0", "a1"]
safety_distance = 0.5087421739604806

[[edge]]
agents = ["a0", "a2"]

[[edge]]
agents = ["a0", "a3"]

[[edge]]
agents = ["a1", "a2"]

[[edge]]
agents = ["a1", "a3"]
"""
#: The independent reference's optimum of CAMPAIGN_019 at K = 60, to the 8 digits it was recorded
#: with (benchmarks/_out/optima-reference-seed7.json).
CAMPAIGN_019_REFERENCE = 8.4294541


@pytest.mark.slow
def test_turning_agents_the_other_way_reaches_the_swap_class_the_other_families_could_not(monkeypatch):
    problem = parse_scenario(tomllib.loads(CAMPAIGN_019), source="campaign 019").problem
    result = explore(problem, count=16, intervals=60)
    best = result.best
    assert best.cost == pytest.approx(CAMPAIGN_019_REFERENCE, rel=1e-7)
    assert best.rotations == {"a0": -1, "a1": -1, "a2": 0, "a3": 0}
    # Every optimum with every agent the short way is dearer by more than 6 %.
    short_way = [item.cost for item in result.optima if not any(item.rotations.values())]
    assert min(short_way) > 1.06 * best.cost
    # Without the turned moves (seeds and polish) the same search ends 6.5 % above, at 8.9798
    # (every agent the short way), where it ended before the rotation classes: no flip or reroute
    # turns an agent the other way.
    monkeypatch.setattr(search, "turned_guess", lambda *arguments, **keywords: None)
    monkeypatch.setattr(seeds, "turned_guess", lambda *arguments, **keywords: None)
    without = explore(problem, count=16, intervals=60)
    assert without.best.cost > 1.06 * best.cost
