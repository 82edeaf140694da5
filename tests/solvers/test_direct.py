"""The direct method: theory §6's identities, convergence order, invariances, warm starts."""

from __future__ import annotations

import dataclasses
import re

import casadi
import numpy as np
import pytest

import lieswarm
from helpers import spring_class
from lieswarm import Agent, Formation, FormationProblem
from lieswarm.groups import SE2, SE3, SO3
from lieswarm.guesses import default, guess_margins
from lieswarm.io.outputs import write_outputs
from lieswarm.solution import Solution, SolveError, Status
from lieswarm.solvers import direct, policies
from lieswarm.solvers.common import knot_fractions
from lieswarm.testing import circle_swap, free_unicycle, near_miss, se3_circle_swap, three_unicycles
from lieswarm.verify import verify_result

# The NLP is solved to IPOPT tol 1e-10 on the KKT conditions; the optimal cost is then exact to
# ~1e-10 relative, so invariances of the discrete problem should hold to 1e-8 with margin.
COST_TOLERANCE = 1e-8


@pytest.fixture(scope="module")
def example_chain():
    """The example at K = 50, 100, 200, 400, each warm-started from the previous grid."""
    problem = three_unicycles()
    solutions = [direct.solve(problem, intervals=50)]
    for intervals in (100, 200, 400):
        solutions.append(direct.solve(problem, intervals=intervals, warm_start=solutions[-1]))
    return problem, solutions


def test_convergence_order_is_two(example_chain):
    _, solutions = example_chain
    assert all(solution.converged for solution in solutions)
    costs = np.array([solution.cost for solution in solutions])
    steps = np.array([10.0 / solution.intervals for solution in solutions])
    differences = np.abs(np.diff(costs))
    # |J(h) - J(h/2)| ~ C h^p: the slope of log|ΔJ| against log h is the order p.
    slope = np.polyfit(np.log(steps[:-1]), np.log(differences), 1)[0]
    assert 1.7 <= slope <= 2.3, f"order {slope:.3f}"


def test_every_solution_keeps_the_safety_distance(example_chain):
    _, solutions = example_chain
    for solution in solutions:
        assert solution.smallest_separation > 1.0
        assert solution.boundary_residual < 1e-8


def test_straight_line_is_driven_at_constant_speed():
    length, horizon = 3.0, 2.0
    solution = direct.solve(free_unicycle([length, 0.0, 0.0], horizon), intervals=40)
    assert solution.converged
    controls = solution.controls[0]
    np.testing.assert_allclose(controls[:, 0], 0.0, atol=1e-8)
    np.testing.assert_allclose(controls[:, 1], length / horizon, atol=1e-8)
    # Energy ½ M₂₂ L²/T with M₂₂ = 1 (trace metric, forward generator).
    assert solution.energies["solo"] == pytest.approx(0.5 * length**2 / horizon, rel=COST_TOLERANCE)


def test_cost_times_horizon_is_constant_for_a_free_agent():
    # A sideways goal needs turning: a genuinely nonlinear free-agent problem.
    values = []
    for horizon in (1.0, 2.0, 4.0):
        solution = direct.solve(free_unicycle([1.0, 1.0, 0.0], horizon), intervals=40)
        assert solution.converged
        values.append(solution.cost * horizon)
    np.testing.assert_allclose(values, values[0], rtol=COST_TOLERANCE)


def test_left_invariance_of_a_free_agent():
    group = SE2()
    g0 = group.from_pose(np.array([2.0, -1.0, 0.7]))
    g1 = group.from_pose(np.array([0.5, 2.0, -1.2]))
    moved = direct.solve(free_unicycle(group.to_pose(g1), 3.0, start=group.to_pose(g0)), intervals=40)
    at_identity = direct.solve(free_unicycle(group.to_pose(group.between(g0, g1)), 3.0), intervals=40)
    assert moved.cost == pytest.approx(at_identity.cost, rel=COST_TOLERANCE)


def test_rotating_and_translating_the_scenario_leaves_the_cost(example_chain):
    problem, solutions = example_chain
    reference = next(solution for solution in solutions if solution.intervals == 100)
    element = SE2().from_pose(np.array([4.0, -2.5, 1.1]))
    moved = direct.solve(problem.transformed(element), intervals=100)
    assert moved.converged
    assert moved.cost == pytest.approx(reference.cost, rel=COST_TOLERANCE)


def test_warm_start_from_a_converged_solution_takes_at_most_three_iterations(example_chain):
    problem, solutions = example_chain
    start = next(solution for solution in solutions if solution.intervals == 100)
    again = direct.solve(problem, intervals=100, warm_start=start)
    assert again.converged
    assert again.iterations <= 3
    assert again.cost == pytest.approx(start.cost, rel=COST_TOLERANCE)


def test_warm_start_on_a_different_grid(example_chain):
    problem, solutions = example_chain
    coarse = solutions[0]
    fine = direct.solve(problem, intervals=150, warm_start=coarse)
    assert fine.converged and fine.iterations <= 10


def test_mesh_sequencing_repairs_passes_closer_than_d_between_coarse_knots():
    # On 7 intervals the head-on pair moves 1.7 d relative to each other per interval: its coarse
    # optimum keeps d at the knots but not between them, so the warm start on K = 40 collides
    # until the pair is pushed apart; the fine solve then reaches the optimum of a solve
    # without mesh sequencing.
    problem = near_miss()
    coarse = direct.solve(problem, intervals=7, coarse_intervals=0)
    times = np.linspace(0.0, problem.horizon, 41)
    resampled = direct.resample_configurations(problem.agents, coarse, times)
    assert guess_margins(problem, resampled)[:, 1:-1].min() < 0
    fine = direct.solve(problem, intervals=40, coarse_intervals=7)
    assert fine.converged and fine.stats["coarse"]["intervals"] == 7
    assert "pushed apart" in fine.stats["coarse"]["warm_start"]
    plain = direct.solve(problem, intervals=40, coarse_intervals=0)
    assert fine.cost == pytest.approx(plain.cost, rel=COST_TOLERANCE)
    assert min(entry["distance"] for entry in fine.min_separation.values()) > 1.0


def test_costate_from_multipliers_matches_the_momentum(example_chain):
    # μ|r ≈ M u (theory §8): the multiplier estimate sits at knot k+1, the control on (k, k+1);
    # compared with the average of the two neighbouring controls the mismatch is O(h²).
    problem, solutions = example_chain
    errors = []
    for solution in solutions[1:]:
        agent = problem.agents[0]
        momentum = solution.costates[0][:-1, list(agent.actuated)]
        averaged = 0.5 * (solution.controls[0][:-1] + solution.controls[0][1:]) @ agent.metric_matrix
        errors.append(np.abs(momentum - averaged).max())
    assert errors[-1] < 1e-3
    assert errors[0] / errors[-1] > 10  # four times finer: at least second order


def test_iteration_limit_is_reported_not_raised():
    solution = direct.solve(circle_swap(4), intervals=30, max_iterations=2, coarse_intervals=0)
    assert not solution.converged
    assert solution.status is Status.ITERATION_LIMIT
    assert "max_iterations" in solution.message
    with pytest.raises(SolveError, match="iteration_limit"):
        direct.solve(circle_swap(4), intervals=30, max_iterations=2, coarse_intervals=0, throw=True)


def test_an_unreachable_goal_never_looks_converged():
    # Only the forward direction is actuated: a sideways goal cannot be reached.
    from lieswarm import Agent, Formation, FormationProblem

    agent = Agent("a", SE2(), np.zeros(3), np.array([0.0, 1.0, 0.0]), actuated=[1])
    problem = FormationProblem([agent], 1.0, Formation.empty(["a"]))
    solution = direct.solve(problem, intervals=20, max_iterations=200)
    assert not solution.converged
    assert solution.message and solution.message != "converged"


def test_invalid_arguments_raise_naming_the_argument():
    problem = three_unicycles()
    with pytest.raises(ValueError, match="intervals"):
        direct.solve(problem, intervals=1)
    with pytest.raises(ValueError, match="solver"):
        direct.solve(problem, intervals=10, solver="snopt")


def test_structured_derivatives_equal_casadi_automatic_ones():
    problem = circle_swap(3)
    structured = direct.DirectTranscription(problem, 12, derivatives="structured")
    automatic = direct.DirectTranscription(problem, 12, derivatives="automatic")
    rng = np.random.default_rng(3)
    times = np.linspace(0, problem.horizon, 13)
    guess = direct.default_guess(problem, times)
    states = np.array([structured.layout.stack_states([path[k] for path in guess.configurations]) for k in range(13)])
    controls = np.concatenate(
        direct.controls_from_configurations(problem.agents, guess.configurations, 10 / 12), axis=1
    )
    w = structured.pack(states, controls) + rng.normal(scale=1e-2, size=structured.variable_count)
    p = structured.parameters(problem)
    lam = rng.normal(size=structured.constraint_count)
    for name in ("nlp_grad_f", "nlp_jac_g", "nlp_hess_l"):
        arguments = [w, p] if name != "nlp_hess_l" else [w, p, 0.7, lam]
        ours = structured.nlp.get_function(name)(*arguments)
        theirs = automatic.nlp.get_function(name)(*arguments)
        ours = ours if isinstance(ours, (list, tuple)) else [ours]
        theirs = theirs if isinstance(theirs, (list, tuple)) else [theirs]
        for a, b in zip(ours, theirs, strict=True):
            np.testing.assert_allclose(np.array(casadi.densify(a)), np.array(casadi.densify(b)), atol=1e-12, rtol=1e-12)


def test_solver_is_cached_per_structure():
    problem = three_unicycles()
    direct.solve(problem, intervals=30, coarse_intervals=0)
    moved = problem.transformed(SE2().from_pose(np.array([1.0, 2.0, 0.3])))
    again = direct.solve(moved, intervals=30, coarse_intervals=0)
    assert again.stats["built"] is False


def test_fatrop_reaches_the_same_cost():
    problem = circle_swap(3)
    with_ipopt = direct.solve(problem, intervals=30, coarse_intervals=0)
    with_fatrop = direct.solve(problem, intervals=30, solver="fatrop", coarse_intervals=0)
    assert with_fatrop.converged
    assert with_fatrop.cost == pytest.approx(with_ipopt.cost, rel=1e-7)


def test_fatrop_works_with_pairs_far_apart():
    # Pairs more than DISTANT_FACTOR d apart switch IPOPT solves to rows only near; that switch
    # must leave FATROP solves alone (it raised "derivatives: 'pairwise' works with the ipopt
    # solver only", an option the user never set).
    far = 2 * direct.DISTANT_FACTOR
    agents = [
        Agent("a", SE2(), np.array([0.0, 0.0, 0.0]), np.array([2.0, 0.0, 0.0])),
        Agent("b", SE2(), np.array([far, 0.0, 0.0]), np.array([far + 2.0, 0.0, 0.0])),
    ]
    problem = FormationProblem(agents, 4.0, Formation.complete(["a", "b"], safety_distance=1.0))
    with_ipopt = direct.solve(problem, intervals=20, coarse_intervals=0)
    with_fatrop = direct.solve(problem, intervals=20, solver="fatrop", coarse_intervals=0)
    assert with_fatrop.converged and with_ipopt.converged
    assert with_fatrop.cost == pytest.approx(with_ipopt.cost, rel=1e-7)


def test_fatrop_at_its_iteration_limit_says_so():
    # FATROP returns the same code for its iteration limit and a failed line search; the
    # status must be the limit's (its advice: more iterations), not a numerical error.
    solution = direct.solve(three_unicycles(), intervals=30, solver="fatrop", coarse_intervals=0, max_iterations=3)
    assert solution.status is Status.ITERATION_LIMIT and not solution.converged


def test_solution_round_trips_through_npz(tmp_path, example_chain):
    _, solutions = example_chain
    solution = solutions[1]
    path = tmp_path / "solution.npz"
    solution.save(path)
    loaded = Solution.load(path)
    assert loaded.status is solution.status and loaded.cost == solution.cost
    assert loaded.energies == solution.energies and loaded.min_separation == solution.min_separation
    for name in ("configurations", "poses", "controls", "costates"):
        for a, b in zip(getattr(loaded, name), getattr(solution, name), strict=True):
            np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(loaded.times, solution.times)
    np.testing.assert_array_equal(loaded.barrier_multipliers, solution.barrier_multipliers)
    assert loaded.stats == solution.stats
    # As a whole, by value (it raised numpy's ambiguous-truth error), and a changed field shows.
    assert loaded == solution and Solution.load(path) == loaded
    from dataclasses import replace

    moved = [path.copy() for path in solution.configurations]
    moved[0][3, 0, 2] += 1e-12
    assert replace(solution, configurations=moved) != solution


def test_progress_callback_sees_every_iteration():
    seen = []
    solution = direct.solve(three_unicycles(), intervals=30, coarse_intervals=0, callback=seen.append)
    assert len(seen) == solution.iterations + 1
    assert seen[-1].infeasibility < 1e-8


@pytest.mark.parametrize("problem_factory", [lambda: free_unicycle([1.0, 1.0, 0.0], 2.0), lambda: circle_swap(3)])
def test_repeated_solves_are_bit_identical(problem_factory):
    # Regression: a sparse gradient output once let IPOPT read uninitialised memory, so the
    # same solve gave different iterates (and sometimes 0 iterations with J = 0).
    problem = problem_factory()
    runs = [direct.solve(problem, intervals=40) for _ in range(4)]
    assert all(run.converged for run in runs)
    assert len({(run.iterations, run.cost) for run in runs}) == 1
    assert runs[0].cost > 0


def test_pairwise_transcription_is_the_same_nlp():
    # Pair terms mapped over (pair, knot) entries: same cost, gradient, Jacobian (through Jᵀλ
    # with corresponding multipliers) and Hessian as CasADi's automatic derivatives.
    from lieswarm.solvers.nlp.pairwise import PairwiseTranscription
    from lieswarm.solvers.nlp.settings import NlpSettings

    problem = circle_swap(3)
    intervals = 12
    automatic = direct.DirectTranscription(problem, intervals, derivatives="automatic")
    pairwise = PairwiseTranscription(problem, intervals, settings=NlpSettings(tolerance=1e-10, max_iterations=50))
    rng = np.random.default_rng(2)
    times = np.linspace(0, problem.horizon, intervals + 1)
    guess = direct.default_guess(problem, times)
    states = automatic.layout.stack_paths(guess.configurations)
    controls = np.concatenate(
        direct.controls_from_configurations(problem.agents, guess.configurations, 10 / 12), axis=1
    )
    w = automatic.pack(states, controls) + rng.normal(scale=1e-3, size=automatic.variable_count)
    p = automatic.parameters(problem)
    f_a, g_a = automatic.nlp.get_function("nlp_grad_f")(w, p)
    f_b, g_b = pairwise.nlp.get_function("nlp_grad_f")(w, p)
    assert float(f_a) == pytest.approx(float(f_b), rel=1e-14)
    np.testing.assert_allclose(np.array(g_a), np.array(g_b), atol=1e-12)
    gaps, barriers = automatic.split_multipliers(rng.normal(size=automatic.constraint_count))
    lam_a, lam_b = automatic.join_multipliers(gaps, barriers), pairwise.join_multipliers(gaps, barriers)
    residual = rng.normal(size=automatic.residual_size)
    lam_a[-automatic.residual_size :] = residual
    lam_b[intervals * pairwise.nx : intervals * pairwise.nx + pairwise.residual_size] = residual
    _, jac_a = automatic.nlp.get_function("nlp_jac_g")(w, p)
    _, jac_b = pairwise.nlp.get_function("nlp_jac_g")(w, p)
    np.testing.assert_allclose(
        np.array(casadi.densify(jac_a)).T @ lam_a, np.array(casadi.densify(jac_b)).T @ lam_b, atol=1e-11
    )
    hess_a = np.array(casadi.densify(automatic.nlp.get_function("nlp_hess_l")(w, p, 1.3, lam_a)))
    hess_b = np.array(casadi.densify(pairwise.nlp.get_function("nlp_hess_l")(w, p, 1.3, lam_b)))
    np.testing.assert_allclose(hess_a, hess_b, atol=1e-12)


def test_inequality_rows_only_near_give_the_same_optimum():
    problem = circle_swap(5)
    everywhere = direct.solve(problem, intervals=40, pair_rows="all")
    near = direct.solve(problem, intervals=40, pair_rows="near")
    assert near.converged and near.stats["pair_rows"].startswith("near")
    assert near.cost == pytest.approx(everywhere.cost, rel=COST_TOLERANCE)
    assert near.smallest_separation > 1.0


def test_a_hessian_of_near_pairs_only_ends_at_a_kkt_point_of_the_full_problem(monkeypatch):
    # Beyond EXACT_HESSIAN_AGENTS (here lowered to 4) far pair-knots are left out of the
    # Hessian, not out of the cost or gradient: the converged point must then be a solution of
    # the full NLP, so the exact-Hessian solve started from it has nothing left to do.
    monkeypatch.setattr(policies, "EXACT_HESSIAN_AGENTS", 4)
    problem = circle_swap(6)
    selected = direct.solve(problem, intervals=40, pair_rows="near", coarse_intervals=0)
    assert selected.converged and selected.stats["pair_hessian"].startswith("near")
    kept, total = map(int, re.findall(r"\d+", selected.stats["pair_hessian"])[:2])
    assert kept < total
    monkeypatch.setattr(policies, "EXACT_HESSIAN_AGENTS", 1000)
    exact = direct.solve(problem, intervals=40, pair_rows="near", warm_start=selected)
    assert exact.converged and exact.stats["pair_hessian"] == "all"
    # Warm starts of a converged point take at most 3 iterations (issue 3's warm-start test).
    assert exact.iterations <= 3
    assert exact.cost == pytest.approx(selected.cost, rel=COST_TOLERANCE)


def test_the_near_pair_hessian_keeps_every_knot_of_a_smooth_pair_potential(monkeypatch):
    # Only a collision barrier's curvature fades with distance; a spring's does not. Left out
    # of the Hessian where the agents are far apart (a code review's case: six agents held in
    # a ring by springs of rest length 10-20), the solve hit 1000 iterations at J = 788.2.
    from lieswarm.model.potentials import CollisionBarrier

    spring = spring_class()
    count = 6
    agents = []
    for index in range(count):
        angle = 2 * np.pi * index / count
        start = np.array([10 * np.cos(angle), 10 * np.sin(angle), angle + np.pi / 2])
        turned = angle + np.pi / 2
        goal = np.array([30 + 10 * np.cos(turned), 10 * np.sin(turned), turned + np.pi / 2])
        agents.append(Agent(f"a{index}", SE2(), start, goal))
    names = [agent.name for agent in agents]
    rest = {1: 10.0, 2: 10.0 * np.sqrt(3.0), 3: 20.0}
    edges = [
        (names[i], names[j], [CollisionBarrier(1.0), spring(rest[min(j - i, count - j + i)], 0.01)])
        for i in range(count)
        for j in range(i + 1, count)
    ]
    problem = FormationProblem(agents, 10.0, Formation.from_edges(names, edges))
    exact = direct.solve(problem, intervals=30, pair_rows="near", coarse_intervals=0)
    monkeypatch.setattr(policies, "EXACT_HESSIAN_AGENTS", 4)
    selected = direct.solve(problem, intervals=30, pair_rows="near", coarse_intervals=0)
    assert selected.stats["pair_hessian"].startswith("near")
    assert selected.converged and selected.iterations == exact.iterations
    assert selected.cost == pytest.approx(exact.cost, rel=COST_TOLERANCE)


def test_a_team_far_from_the_origin_is_solved_as_near_it():
    # Translation invariance in UTM-like coordinates (a helper's sweep: moved by (1e6, 1e6) a
    # certified crossing stopped at IPOPT's acceptable level in another class). The solve runs
    # in a frame centred on the team; the answer comes back in the world frame.
    from helpers import EXAMPLE
    from lieswarm import load_scenario

    problem = load_scenario(EXAMPLE.parent / "three_agent_crossing.toml").problem
    assert direct.local_frame(problem) is None
    shift = np.eye(3)
    shift[:2, 2] = [1e6, 1e6]
    moved = problem.transformed(shift)
    assert direct.local_frame(moved) is not None
    here = direct.solve(problem, intervals=40)
    there = direct.solve(moved, intervals=40)
    assert here.converged and there.converged
    # Coordinates near 1e6 carry about 1e-10 of absolute rounding, so costs agree to 1e-8.
    assert there.cost == pytest.approx(here.cost, rel=1e-8)
    for near, far in zip(here.configurations, there.configurations, strict=True):
        np.testing.assert_allclose(far[:, :2, 2] - 1e6, near[:, :2, 2], atol=1e-6)
        np.testing.assert_allclose(far[:, :2, :2], near[:, :2, :2], atol=1e-6)
    assert there.boundary_residual < 1e-8
    # A user's potential may depend on where the team is (a code review's "beacon" pulling a
    # pair towards a fixed world point came back 10 away, converged): no local frame then.
    spring = spring_class()
    names = [agent.name for agent in moved.agents]
    edges = [(names[0], names[1], [spring(2.0, 0.1)])]
    with_spring = FormationProblem(moved.agents, moved.horizon, Formation.from_edges(names, edges))
    assert direct.local_frame(with_spring) is None


def test_a_pair_that_jumps_through_itself_between_knots_is_not_converged():
    # Turning costs 1e3 and driving 1e-3: the NLP's optimum sends the two head-on agents past
    # each other within one interval (their knots stay 1.3-2 apart, their motion passes 0.3
    # apart). The knots-only barrier cannot see it; the check along g_k exp(s h u_k) must.
    weights = (1e3, 1e-3)
    agents = [
        Agent("a", SE2(), np.array([0.0, 0.0, 0.0]), np.array([4.0, 0.0, 0.0]), metric=weights),
        Agent("b", SE2(), np.array([4.0, 0.3, np.pi]), np.array([0.0, 0.3, np.pi]), metric=weights),
    ]
    problem = FormationProblem(agents, 5.0, Formation.complete(["a", "b"], safety_distance=1.0))
    solution = direct.solve(problem, intervals=60)
    assert solution.status is Status.COLLIDES_BETWEEN_KNOTS and not solution.converged
    assert solution.smallest_separation > 1.0  # what the knots alone show
    assert re.search(r"pair a-b comes 0\.3\d* apart", solution.message) and "more intervals" in solution.message


def test_the_motion_between_knots_reports_its_own_minimum_separation():
    # Two head-on unicycles 0.3 apart laterally with a weak barrier, on a coarse grid: the
    # closest approach falls between two knots. The figure along g_k exp(s h u_k) must be
    # below the knots' one and match a dense evaluation of the same arcs (8 samples per
    # interval resolve the minimum of a smooth distance to O((h/8)²) of the pass's curvature).
    agents = [
        Agent("a", SE2(), np.array([-3.0, 0.0, 0.0]), np.array([3.0, 0.0, 0.0])),
        Agent("b", SE2(), np.array([3.0, 0.3, np.pi]), np.array([-3.0, 0.3, np.pi])),
    ]
    problem = FormationProblem(agents, 10.0, Formation.complete(["a", "b"], safety_distance=1.0, sigma=1e-2))
    solution = direct.solve(problem, intervals=20)
    assert solution.converged
    summary = solution.summary()
    along = summary["min_separation_along_motion"]
    h = solution.times[1] - solution.times[0]
    fractions = np.linspace(0.0, 1.0, 201)
    paths = []
    for position, agent in enumerate(problem.agents):
        twists = h * solution.controls[position] @ agent.actuation_matrix.T
        paths.append(
            np.array(
                [
                    (solution.configurations[position][k] @ np.asarray(agent.group.exp(s * twists[k]), dtype=float))[
                        :2, 2
                    ]
                    for k in range(solution.intervals)
                    for s in fractions
                ]
            )
        )
    dense = float(np.min(np.linalg.norm(paths[0] - paths[1], axis=1)))
    assert along < summary["min_separation"] - 1e-3
    assert dense - 1e-12 <= along <= dense + 2e-3
    assert summary["pair_min_separation_along_motion"]["a-b"]["distance"] == along


@pytest.mark.parametrize("kind", [TypeError, KeyboardInterrupt])
def test_an_error_in_the_progress_callback_reaches_the_caller(capfd, kind):
    # A bug in user code must not become "interrupted by the user", nor be printed by CasADi;
    # nor must a KeyboardInterrupt raised there (a user stopping a long loop of solves).
    def callback(info):
        if info.iteration == 2:
            raise kind("bug in the callback")

    with pytest.raises(kind, match="bug in the callback"):
        direct.solve(three_unicycles(), intervals=20, callback=callback)
    captured = capfd.readouterr()
    assert captured.out == "" and captured.err == ""
    # The cached solver is left usable: the next solve runs normally.
    assert direct.solve(three_unicycles(), intervals=20).converged


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"max_iterations": -1}, "max_iterations: expected an integer >= 0"),
        ({"guess": "prioritized"}, "guess: expected a lieswarm.guesses.Guess"),
        ({"solver_options": {"bogus_option": 1}}, "solver_options: ipopt rejected"),
    ],
    ids=["max-iterations", "guess-text", "solver-option"],
)
def test_bad_solver_arguments_name_themselves(options, message):
    with pytest.raises(ValueError, match=message):
        direct.solve(free_unicycle([2.0, 0.0, 0.0]), intervals=10, **options)


def test_a_warm_start_from_another_group_is_rejected():
    from lieswarm.groups import SO3

    planar = direct.solve(free_unicycle([2.0, 0.0, 0.0]), intervals=10)
    turning = FormationProblem(
        [Agent("solo", SO3(), np.eye(3), SO3().exp(np.array([0.0, 0.0, 1.0])))], 2.0, Formation.empty(["solo"])
    )
    with pytest.raises(ValueError, match=r"warm_start: expected a solution on groups \['SO3'\]"):
        direct.solve(turning, intervals=10, warm_start=planar)


def test_potentials_named_alike_do_not_share_a_built_solver():
    # A potential class redefined (a notebook cell run again with another formula) has the same
    # name and fields: the cached solver of the first must not serve the second.
    from lieswarm import CollisionBarrier

    def problem(spring):
        agents = [
            Agent("a", SE2(), np.array([0.0, 0.0, 0.0]), np.array([5.0, 0.0, 0.0])),
            Agent("b", SE2(), np.array([0.0, 2.0, 0.0]), np.array([5.0, 3.0, 0.0])),
        ]
        edges = [("a", "b", (CollisionBarrier(1.0), spring(1.5, 0.5)))]
        return FormationProblem(agents, 5.0, Formation.from_edges(["a", "b"], edges))

    quadratic, quartic = problem(spring_class(2)), problem(spring_class(4))
    first = direct.solve(quadratic, intervals=40)
    second = direct.solve(quartic, intervals=40)
    direct.clear_cache()
    alone = direct.solve(quartic, intervals=40)
    assert first.converged and second.converged
    assert second.cost == pytest.approx(alone.cost, rel=1e-12) and abs(second.cost - first.cost) > 1.0


def test_custom_groups_that_differ_in_their_position_map_are_different():
    from lieswarm import CustomGroup

    basis = SE2().basis
    by_translation = CustomGroup(basis, name="planar", position=lambda g: g[:2, 2], position_dimension=2)
    by_heading_point = CustomGroup(
        basis, name="planar", position=lambda g: g[:2, 2] + 0.5 * g[:2, 0], position_dimension=2
    )
    assert by_translation != by_heading_point
    assert by_translation == CustomGroup(basis, name="planar", position=by_translation._position, position_dimension=2)


def test_a_colliding_guess_is_pushed_apart_before_the_solve():
    # The two straight lines of the near miss pass closer than d: given as the guess, the pair
    # is pushed apart on its own side first (it used to end as guess_collides).
    from lieswarm.guesses import geodesic_guess

    problem = near_miss()
    times = np.linspace(0.0, problem.horizon, 41)
    guess = geodesic_guess(problem, times)
    assert guess_margins(problem, guess.configurations)[:, 1:-1].min() < 0
    solution = direct.solve(problem, intervals=40, guess=guess, coarse_intervals=0)
    assert solution.converged, solution.message
    assert "pairs pushed apart" in solution.stats["guess"]
    assert solution.smallest_separation > 1.0


def test_a_motion_through_a_parked_agent_does_not_hold_it_at_rest():
    # Where the motion meets the parked agent its barrier is outside its domain (or at +inf,
    # where the finite differences of the forces were NaN and max() silently dropped them, with
    # a RuntimeWarning): the forces have no bound, and the agent must not be held.
    import warnings

    from lieswarm.guesses import geodesic_guess

    agents = [
        Agent("mover", SE2(), np.array([-3.0, 0.0, 0.0]), np.array([3.0, 0.0, 0.0])),
        Agent("parked", SE2(), np.array([0.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.0])),
    ]
    problem = FormationProblem(agents, 4.0, Formation.complete(["mover", "parked"], safety_distance=1.0))
    times = np.linspace(0.0, 4.0, 21)
    paths = geodesic_guess(problem, times).configurations
    margins = guess_margins(problem, paths)
    assert margins.min() < 0  # the geodesic runs through the parked agent
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert direct.idle_agents(problem, [0, 1], paths, [], times) == []


def _with_parked(problem, where):
    agents = [*problem.agents, Agent("parked", SE2(), np.array(where), np.array(where))]
    return FormationProblem(
        agents, problem.horizon, Formation.complete([agent.name for agent in agents], safety_distance=1.0)
    )


@pytest.mark.parametrize("heading", [0.0, 0.3, 2.356])
def test_a_parked_agent_far_away_is_held_at_rest_and_changes_nothing(heading):
    # A unicycle at rest 1400 d away: its barrier adds under 1e-5 to J, but a sideways force
    # on an agent at rest leaves its multipliers free, and IPOPT used to drift for 150-650
    # iterations into another optimum (J = 27.4 or 56 instead of 10.46), depending only on its
    # heading. It is held at rest (its forces could gain < IDLE_GAIN) and changes nothing.
    base = three_unicycles()
    problem = _with_parked(base, [1000.0, 1000.0, heading])
    alone = direct.solve(base, intervals=60)
    solution = direct.solve(problem, intervals=60)
    assert solution.converged and solution.stats["idle_agents"] == ["parked"]
    assert solution.energies["parked"] == 0.0
    assert abs(solution.cost - alone.cost) < 1e-5 * alone.cost
    assert solution.iterations <= 3 * alone.iterations


def test_idle_agents_are_those_at_rest_with_weak_forces():
    base = three_unicycles()
    problem = _with_parked(base, [1000.0, 1000.0, 0.3])
    times = np.linspace(0.0, problem.horizon, 31)
    guess = direct.default_guess(problem, times)
    assert direct.idle_agents(problem, range(problem.size), guess.configurations, [], times) == [3]
    near = _with_parked(base, [0.0, 2.0, 0.3])  # parked by the team's path: strong forces
    guess = direct.default_guess(near, times)
    assert direct.idle_agents(near, range(near.size), guess.configurations, [], times) == []


def test_a_goal_outside_the_reachable_subgroup_fails_at_once_naming_the_agent():
    # A point-mass body (translations only) asked to turn: IPOPT used to search 95-150 s and end
    # with advice about iterations or guesses. The reachable subgroup says it at once.
    from lieswarm.groups import SE3

    agents = [
        Agent("mover", SE3(), np.array([0, 0, 0, 1, 0, 0, 0.0]), np.array([3, 0, 0, 0, 0, 0, 1.0]), actuated=[3, 4, 5]),
        Agent("other", SE3(), np.array([0, 3, 0, 1, 0, 0, 0.0]), np.array([3, 3, 0, 1, 0, 0, 0.0]), actuated=[3, 4, 5]),
    ]
    problem = FormationProblem(agents, 4.0, Formation.complete(["mover", "other"], safety_distance=1.0))
    solution = direct.solve(problem, intervals=30)
    assert solution.status is Status.INFEASIBLE and not solution.converged
    assert solution.message.startswith("mover's goal is not reachable") and "other" not in solution.message
    assert solution.iterations == 0


def test_time_limits_nest_to_the_tighter_one_and_end_with_their_block():
    from lieswarm.solvers.nlp.progress import TIME_LIMIT, time_limit

    assert TIME_LIMIT.get() is None
    with time_limit(5.0):
        with time_limit(None):
            assert TIME_LIMIT.get() == 5.0
        with time_limit(9.0):
            assert TIME_LIMIT.get() == 5.0
        with time_limit(2.0):
            assert TIME_LIMIT.get() == 2.0
        assert TIME_LIMIT.get() == 5.0
    assert TIME_LIMIT.get() is None


def test_teams_beyond_the_relaxation_threshold_start_from_the_relaxed_guess(monkeypatch):
    problem = circle_swap(direct.RELAXED_AGENTS + 2)
    times = np.linspace(0.0, problem.horizon, 41)
    guess = direct.default_guess(problem, times)
    assert guess.description.startswith("relaxed ")
    monkeypatch.setattr(default, "RELAXED_AGENTS", problem.size)
    plain = direct.default_guess(problem, times)
    assert not plain.description.startswith("relaxed ")
    # The relaxation starts from the cheapest plain candidate and is kept only when cheaper.
    assert guess.description == f"relaxed {plain.description}"
    assert direct.guess_cost(problem, guess.configurations) < direct.guess_cost(problem, plain.configurations)
    monkeypatch.undo()
    solution = direct.solve(problem, intervals=40, coarse_intervals=0)
    assert solution.converged and solution.stats["guess"] == guess.description
    assert solution.smallest_separation > 1.0


def test_fatrop_status_tells_its_iteration_limit_from_a_stalled_line_search():
    from lieswarm.solvers.nlp.settings import status_of

    assert status_of({"success": True, "iter_count": 7}, "fatrop", 100, None) == (Status.CONVERGED, False)
    assert status_of({"success": False, "iter_count": 100}, "fatrop", 100, None) == (Status.ITERATION_LIMIT, False)
    assert status_of({"success": False, "iter_count": 5}, "fatrop", 100, {"max_iter": 5}) == (
        Status.ITERATION_LIMIT,
        False,
    )
    assert status_of({"success": False, "iter_count": 12}, "fatrop", 100, None) == (Status.NUMERICAL_ERROR, True)
    assert status_of({"return_status": "Solve_Succeeded"}, "ipopt", 100, None) == (Status.CONVERGED, False)
    assert status_of({"return_status": "something new"}, "ipopt", 100, None) == (Status.NUMERICAL_ERROR, False)


def test_the_transcription_cache_keeps_the_most_recently_used():
    from collections import OrderedDict

    from lieswarm.solvers.nlp.transcription import CACHE_SIZE, remember

    cache: OrderedDict = OrderedDict()
    for key in range(CACHE_SIZE + 2):
        value, built = remember(cache, key, lambda key=key: key * 10)
        assert built and value == key * 10
    assert list(cache) == list(range(2, CACHE_SIZE + 2))
    assert remember(cache, 2, lambda: pytest.fail("rebuilt a cached entry")) == (20, False)
    remember(cache, "new", lambda: 0)
    assert 3 not in cache and 2 in cache


def test_assembled_sparse_blocks_reject_a_repeated_entry():
    from lieswarm.solvers.nlp.transcription import Triplets

    blocks = Triplets()
    # Two copies of a 2 x 2 diagonal pattern, their nonzeros copy after copy.
    blocks.add(casadi.DM([1.0, 2.0, 3.0, 4.0]), casadi.Sparsity.diag(2), [0, 2], [0, 2])
    blocks.add_entries(np.array([3]), np.array([0]), casadi.DM([5.0]))
    matrix = np.array(casadi.evalf(casadi.densify(blocks.matrix(4, 4))))
    expected = np.diag([1.0, 2.0, 3.0, 4.0])
    expected[3, 0] = 5.0
    assert np.array_equal(matrix, expected)
    blocks.add_entries(np.array([0]), np.array([0]), casadi.DM([5.0]))
    with pytest.raises(RuntimeError, match="duplicate"):
        blocks.matrix(4, 4)


@pytest.mark.slow
def test_six_bodies_swapping_in_one_plane_leave_it_and_converge():
    # Six SE(3) bodies swapping across a circle in z = 0. Planar motions are invariant (the team
    # is symmetric under the reflection through the plane), and the best planar one is a saddle:
    # from the planar default guess IPOPT crawled in the plane to the iteration limit (1000
    # iterations, J = 37.28 and still falling; the exploration's best planar extremal certified
    # at J = 36.94). The guess nudged off the plane converges in 30 iterations (measured) to a
    # 3-D motion more than 10 % cheaper.
    problem = se3_circle_swap(6)
    solution = direct.solve(problem, intervals=100)
    assert solution.converged, solution.message
    assert solution.iterations <= 100
    assert solution.cost < 0.9 * 36.94
    assert max(float(np.max(np.abs(path[:, 2, 3]))) for path in solution.configurations) > 0.5


@pytest.mark.slow
def test_a_planar_team_turned_out_of_the_horizontal_converges_to_the_same_cost():
    # Four bodies in z = 0, and the same team carried by one rigid motion into a tilted plane:
    # left invariance gives one optimum; the nudge follows the plane's normal. Before it, the
    # flat team hit a 300-iteration limit at J = 17.14 (planar); now J = 15.80 in 37 (measured).
    flat = se3_circle_swap(4)
    turn = np.eye(4)
    turn[:3, :3] = SE3().exp(np.array([0.7, 0.3, 0.0, 0.0, 0.0, 0.0]))[:3, :3]
    turn[:3, 3] = [1.0, -2.0, 5.0]
    agents = [dataclasses.replace(a, start=turn @ a.start, goal=turn @ a.goal) for a in flat.agents]
    tilted = FormationProblem(agents, flat.horizon, flat.formation)
    solutions = [direct.solve(problem, intervals=100) for problem in (flat, tilted)]
    assert all(solution.converged for solution in solutions)
    # IPOPT's tolerance 1e-10 on a cost of order 10, with room for a different path of iterates.
    assert solutions[1].cost == pytest.approx(solutions[0].cost, rel=1e-8)
    assert solutions[0].cost < 16.0


def test_knot_fractions_are_uniform_or_graded_towards_both_ends_and_nest_on_doubling():
    assert np.array_equal(knot_fractions(8), np.linspace(0.0, 1.0, 9))
    graded = knot_fractions(200, 0.99)
    steps = np.diff(graded)
    assert graded[0] == 0.0 and graded[-1] == 1.0 and np.all(steps > 0)
    # End steps (1 - c) / K plus the sine's cubic term c (2π)² / (6 K³); the next term is
    # c (2π)⁴ / (120 K⁵), 1e-5 of the step here.
    end = 0.01 / 200 + 0.99 * (2 * np.pi) ** 2 / (6 * 200**3)
    assert steps[0] == pytest.approx(end, rel=1e-4) and steps[-1] == pytest.approx(steps[0], rel=1e-9)
    assert steps.max() == pytest.approx(1.99 / 200, rel=1e-3)
    # One map of s = k/K on every grid: the 2K grid holds every knot of the K grid (Richardson).
    assert np.allclose(knot_fractions(400, 0.99)[::2], graded, rtol=0.0, atol=1e-15)


def pointers(separation: float, goals=(1.2, -0.9)) -> FormationProblem:
    """Two SO(3) pointers whose pointing directions start a chord of ``separation`` d apart (d = 0.3)."""

    def turn(angle):
        return np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])

    start = 2 * np.arcsin(0.3 * separation / 2)
    agents = [Agent("b0", SO3(), turn(0.0), turn(goals[0])), Agent("b1", SO3(), turn(start), turn(goals[1]))]
    return FormationProblem(agents, 4.0, Formation.complete(["b0", "b1"], safety_distance=0.3))


def test_the_grid_is_graded_only_for_a_pair_that_starts_or_ends_just_outside_its_safety_distance():
    assert policies.boundary_grading(pointers(1.02)) == policies.GRADING
    assert policies.boundary_grading(pointers(1.05)) == 0.0
    # Close at the goals instead of the starts (the pointers end a chord of 1.02 d apart).
    end = 2 * np.arcsin(0.3 * 1.02 / 2)
    assert policies.boundary_grading(pointers(1.5, goals=(0.5, 0.5 + end))) == policies.GRADING
    assert policies.boundary_grading(three_unicycles()) == 0.0
    solution = direct.solve(pointers(1.02), intervals=40)
    assert solution.converged
    assert np.allclose(solution.times, 4.0 * knot_fractions(40, policies.GRADING), rtol=0.0, atol=1e-12)


def test_the_graded_grid_converges_at_order_two_through_the_barrier_layer():
    # Pointers starting 1.02 d apart: on uniform grids J(K) - J fell about 2.2 times per
    # doubling (K = 200 .. 1600, measured); on the graded grid the differences fall 3.99 times
    # from (50, 100) to (100, 200) and 3.92 times on to (200, 400) (measured).
    problem = pointers(1.02)
    solutions = [direct.solve(problem, intervals=50)]
    for intervals in (100, 200):
        solutions.append(direct.solve(problem, intervals=intervals, warm_start=solutions[-1]))
    assert all(solution.converged for solution in solutions)
    differences = np.abs(np.diff([solution.cost for solution in solutions]))
    # h²: a ratio of 4; above 3.5 leaves room for the next order at K = 50 .. 200.
    assert differences[0] / differences[1] > 3.5


def test_a_graded_direct_result_is_accepted_by_verify(tmp_path):
    # verify shares no code with the solvers: it re-checks g_{k+1} = g_k exp(h_k u_k) and
    # J = Σ h_k C(u_k) + trapezoid of V on the saved knots, whatever their spacing.
    source = tmp_path / "pointers.toml"

    def turn(angle):
        return [float(np.cos(angle / 2)), 0.0, 0.0, float(np.sin(angle / 2))]

    start = 2 * np.arcsin(0.3 * 1.02 / 2)
    source.write_text(
        'name = "pointers"\ngroup = "SO3"\nhorizon = 4.0\n[formation]\nsafety_distance = 0.3\n'
        f'[[agent]]\nname = "b0"\nstart = {turn(0.0)}\ngoal = {turn(1.2)}\n'
        f'[[agent]]\nname = "b1"\nstart = {turn(start)}\ngoal = {turn(-0.9)}\n'
    )
    scenario = lieswarm.load_scenario(source)
    assert policies.boundary_grading(scenario.problem) == policies.GRADING  # starts a chord of 1.02 d apart
    solution = lieswarm.solve(scenario, method="direct", intervals=40, explore=0)
    assert solution.converged and np.ptp(np.diff(solution.times)) > 0.5 * solution.times[-1] / 40
    folder = tmp_path / "result"
    write_outputs(solution, folder, scenario.name, problem=scenario.problem)
    verification = verify_result(folder, scenario=source)
    assert verification.passed, verification.failures
