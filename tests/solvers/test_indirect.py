"""The indirect method and its certificate (issue 4): theory §5–§6 as tests."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.integrate
import sympy

from lieswarm import Agent, Formation, FormationProblem, Obstacle
from lieswarm.groups import SE2, SE3, SO3
from lieswarm.numerics import equations
from lieswarm.solution import Status
from lieswarm.solvers import direct, indirect, policies, prioritized
from lieswarm.solvers.certificate import CERTIFICATE_TOLERANCES, certify
from lieswarm.solvers.euler_poincare import EulerPoincare
from lieswarm.testing import free_unicycle, three_unicycles

# theory §6: H was seen constant to 4e-11 and the issue asks for 1e-8.
HAMILTONIAN_TOLERANCE = 1e-8


@pytest.fixture(scope="module")
def example():
    problem = three_unicycles()
    return problem, indirect.solve(problem, intervals=200)


@pytest.fixture(scope="module")
def example_prioritized():
    problem = three_unicycles()
    return problem, prioritized.solve(problem, intervals=100)


def test_example_is_certified(example):
    _, solution = example
    assert solution.converged and solution.certified, solution.message
    certificate = solution.certificate
    assert certificate.direct_intervals == [200, 400]
    assert certificate.hamiltonian_drift <= HAMILTONIAN_TOLERANCE
    assert certificate.boundary_residual <= 1e-8
    assert certificate.min_separation > 1.0


def test_richardson_extrapolation_meets_the_indirect_cost(example):
    # K = 200 and 400: (4 J(2K) - J(K)) / 3 agrees with the indirect J to 1e-6 (theory §6).
    _, solution = example
    assert solution.stages["direct"].intervals == 200 and solution.stages["direct_2K"].intervals == 400
    assert solution.certificate.direct_indirect_gap <= 1e-6


def test_indirect_cost_is_the_quadrature_of_the_running_cost(example):
    problem, solution = example
    # Independent check: Simpson on a fine sample of the continuous solution.
    times = np.linspace(0, problem.horizon, 40001)
    conditions = EulerPoincare(problem)
    y = solution.interpolant(times)
    _, kinetic, potential = conditions.hamiltonian(y)
    quadrature = scipy.integrate.simpson(kinetic + potential, x=times)
    assert quadrature == pytest.approx(solution.cost, rel=1e-9)


@pytest.mark.slow
def test_prioritized_mode_is_certified_and_never_beats_the_cooperative_optimum(example, example_prioritized):
    _, cooperative = example
    _, solution = example_prioritized
    assert solution.certified, solution.certificate.failures
    for stage in solution.stages.values():
        assert stage.certified
        assert stage.certificate.hamiltonian_drift <= HAMILTONIAN_TOLERANCE
    assert solution.cost >= cooperative.cost
    # The combined motion's reported separation is sampled at least as finely as the agents'
    # certificates sample theirs: it may not claim more room than they found.
    assert solution.smallest_separation <= solution.certificate.min_separation
    # The first agent planned (the last in the file) is free: it drives its straight line.
    first = solution.stages["agent:a3"]
    assert first.cost == pytest.approx(0.5 * 6.0**2 / 10.0, rel=1e-9)


def test_casimir_of_a_free_se2_agent_is_conserved():
    problem = free_unicycle([1.0, 1.0, 0.5], 2.0)
    solution = indirect.solve(problem, intervals=60)
    assert solution.certified, solution.message
    times = np.linspace(0, problem.horizon, 4001)
    mu = solution.interpolant(times)[4:7]  # y = [q (4), μ (3), c]
    casimir = mu[1] ** 2 + mu[2] ** 2
    assert np.max(np.abs(casimir - casimir[0])) / max(1.0, abs(casimir[0])) <= 1e-8


def test_free_unicycle_equations_are_the_papers_symbolically():
    derived = equations.derive(free_unicycle([1.0, 0.0, 0.0]), 0)
    u1, u2, lam = sympy.symbols("u¹ u² λ")
    u1dot, u2dot, lamdot = sympy.symbols("u̇¹ u̇² λ̇")
    expected = {u1dot: -u2 * lam / 2, u2dot: u1 * lam, lamdot: -u1 * u2}
    solved = sympy.solve(derived.equations(), [u1dot, u2dot, lamdot], dict=True)[0]
    for symbol, value in expected.items():
        assert sympy.simplify(solved[symbol] - value) == 0


def test_free_unicycle_equations_print_exactly_as_in_theory():
    text = equations.render_text(free_unicycle([1.0, 0.0, 0.0]))
    lines = [line.strip() for line in text.splitlines()]
    assert lines[2:5] == ["2u̇¹ = −u²λ", "u̇² = u¹λ", "λ̇ = −u¹u²"]


def test_identity_metric_drops_the_factor_two():
    text = equations.render_text(free_unicycle([1.0, 0.0, 0.0], metric="identity"))
    assert "u̇¹ = −u²λ" in text and "2u̇¹" not in text


def test_free_unicycle_general_rhs_equals_the_papers_numerically():
    problem = free_unicycle([1.0, 0.0, 0.0])
    conditions = EulerPoincare(problem)
    rng = np.random.default_rng(5)
    for _ in range(5):
        g = SE2().exp(rng.normal(size=3))
        mu = rng.normal(size=3)
        y = conditions.stack([g[None]], [mu[None]], np.zeros(1))
        derivative, _ = conditions.evaluate(y)
        u1, u2, lam = mu[0] / 2.0, mu[1], mu[2]  # u = M⁻¹ μ|r with M = diag(2, 1)
        mu_dot = derivative[4:7, 0]
        np.testing.assert_allclose(mu_dot[0] / 2.0, -u2 * lam / 2.0, atol=1e-12)  # 2u̇¹ = -u²λ
        np.testing.assert_allclose(mu_dot[1], u1 * lam, atol=1e-12)
        np.testing.assert_allclose(mu_dot[2], -u1 * u2, atol=1e-12)


def test_splitting_form_gives_the_same_trajectories(example):
    problem, solution = example
    conditions = EulerPoincare(problem)
    general = conditions.rhs_function
    splitting = conditions.splitting_rhs()
    y0 = solution.interpolant(0.0).reshape(-1)

    def general_rhs(t, y):
        return np.asarray(general(y, np.zeros(0))[0]).ravel()

    def splitting_rhs(t, z):
        return np.asarray(splitting(z, np.zeros(0))).ravel()

    options = {"rtol": 1e-11, "atol": 1e-12, "method": "DOP853", "t_eval": np.linspace(0, 3.0, 31)}
    a = scipy.integrate.solve_ivp(general_rhs, (0, 3.0), y0, **options)
    b = scipy.integrate.solve_ivp(
        splitting_rhs, (0, 3.0), conditions.to_splitting_state(y0[:, None]).ravel(), **options
    )
    np.testing.assert_allclose(conditions.to_splitting_state(a.y), b.y, atol=1e-8)


def test_potential_force_matches_central_differences_on_the_group():
    problem = three_unicycles()
    conditions = EulerPoincare(problem)
    group = SE2()
    rng = np.random.default_rng(9)
    poses = [np.array([3.0, 0.2, 2.9]), np.array([-1.2, 2.1, -0.8]), np.array([-1.0, -2.4, 1.3])]
    matrices = [group.from_pose(pose) for pose in poses]
    y = conditions.stack([m[None] for m in matrices], [rng.normal(size=(1, 3)) for _ in matrices], np.zeros(1))
    forces = np.asarray(conditions.forces_function(y, np.zeros(0))).ravel()
    epsilon = 1e-6
    for index in range(3):
        for a in range(3):
            step = np.zeros(3)
            step[a] = epsilon
            plus, minus = list(matrices), list(matrices)
            plus[index] = matrices[index] @ group.exp(step)
            minus[index] = matrices[index] @ group.exp(-step)
            central = (problem.potential_energy(plus) - problem.potential_energy(minus)) / (2 * epsilon)
            # Central differences are exact to O(ε²) ~ 1e-12 plus roundoff 1e-16/ε ~ 1e-10.
            assert forces[3 * index + a] == pytest.approx(central, abs=1e-8)


@pytest.mark.parametrize(
    "group, starts, goals, distance",
    [
        (
            SO3(),
            [[1.0, 0.0, 0.0, 0.0], [np.cos(0.6), 0.0, 0.0, np.sin(0.6)]],
            [[np.cos(0.6), 0.0, 0.0, np.sin(0.6)], [1.0, 0.0, 0.0, 0.0]],
            0.3,
        ),
        (
            SE3(),
            [[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], [4.0, 0.3, 0.0, 0.0, 0.0, 0.0, 1.0]],
            [[4.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], [0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 1.0]],
            1.0,
        ),
    ],
    ids=["SO3", "SE3"],
)
@pytest.mark.slow
def test_two_agent_so3_and_se3_problems_are_certified(group, starts, goals, distance):
    agents = [
        Agent(f"b{k}", group, np.array(start), np.array(goal))
        for k, (start, goal) in enumerate(zip(starts, goals, strict=True))
    ]
    problem = FormationProblem(agents, 4.0, Formation.complete(["b0", "b1"], safety_distance=distance))
    solution = indirect.solve(problem, intervals=40)
    assert solution.certified, solution.message
    assert solution.certificate.hamiltonian_drift <= HAMILTONIAN_TOLERANCE
    assert solution.certificate.min_separation > distance


def test_indirect_failure_keeps_the_direct_solution_uncertified():
    solution = indirect.solve(three_unicycles(), intervals=40, max_nodes=60)
    assert not solution.certified and not solution.converged
    assert solution.status is Status.BVP_MESH_LIMIT
    assert "not certified" in solution.message and "max_nodes" in solution.message
    assert solution.method == "direct"


def test_an_iterate_leaving_the_barrier_domain_is_reported():
    problem = three_unicycles()
    warm = direct.solve(problem, intervals=40)
    crashed = [path.copy() for path in warm.configurations]
    crashed[1][15:25] = crashed[0][15:25]  # two agents on top of each other: φ < 0
    broken = dataclasses.replace(warm, configurations=crashed)
    solution, _ = indirect.refine(problem, broken)
    assert solution.status is Status.LEFT_BARRIER_DOMAIN
    assert "barrier" in solution.message


def test_running_out_of_memory_in_the_bvp_is_reported(monkeypatch):
    # A large team at a tight tolerance can exhaust memory in scipy's sparse LU of the global
    # collocation Jacobian: that must end as a status with a fix, not as a traceback.
    problem = three_unicycles()
    warm = direct.solve(problem, intervals=40)

    def exhausted(*arguments, **options):
        raise MemoryError

    monkeypatch.setattr(indirect.scipy.integrate, "solve_bvp", exhausted)
    solution, _ = indirect.refine(problem, warm)
    assert solution.status is Status.BVP_OUT_OF_MEMORY and not solution.converged
    assert "--method direct" in solution.message
    # Through the whole pipeline: the direct solution is kept, and the time the failed stage
    # took is accounted for.
    kept = indirect.solve(problem, intervals=40)
    assert kept.status is Status.BVP_OUT_OF_MEMORY and kept.certificate is None and kept.method == "direct"
    assert {"direct_s", "direct_2K_s", "bvp_s", "total_s"} <= set(kept.timings)


@pytest.mark.slow
def test_latex_equations_render_with_mathtext():
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.mathtext import MathTextParser

    parser = MathTextParser("path")
    pointing = [Agent(f"p{k}", SO3(), SO3().exp(np.array([0.0, 0.0, 0.6 * k])), np.eye(3)) for k in range(2)]
    bodies = [
        Agent(f"s{k}", SE3(), SE3().exp(np.array([0.0, 0.0, 0.6 * k, 2.0 * k, 0.0, 0.0])), np.eye(4)) for k in range(2)
    ]
    three_dimensional = [
        FormationProblem(agents, 1.0, Formation.complete([a.name for a in agents], safety_distance=0.5))
        for agents in (pointing, bodies)
    ]
    for problem in (three_unicycles(), free_unicycle([1.0, 0.0, 0.0]), *three_dimensional):
        for equation in equations.latex_equations(problem):
            parser.parse(f"${equation}$")


def test_general_form_is_printed_where_the_splitting_fails():
    agent = Agent("body", SE3(), np.eye(4), SE3().exp(np.array([0.1, 0.2, 0.3, 1.0, 0.0, 0.0])))
    problem = FormationProblem([agent], 1.0, Formation.empty(["body"]))
    text = equations.render_text(problem)
    assert "splitting does not hold" in text and "μ̇" in text


@pytest.mark.slow
def test_so3_pointing_forces_are_written_with_their_barrier_in_rationals():
    # SO(3)'s pose map carries float constants; the printed forces must still reduce to powers
    # of φ (the pointing barrier), with no float artefacts such as "8.0".
    starts = [[1.0, 0.0, 0.0, 0.0], [np.cos(0.6), 0.0, 0.0, np.sin(0.6)]]
    agents = [Agent(f"p{k}", SO3(), np.array(start), np.array(start)) for k, start in enumerate(starts)]
    problem = FormationProblem(agents, 1.0, Formation.complete(["p0", "p1"], safety_distance=0.5))
    text = equations.render_text(problem)
    force_lines = [line for line in text.splitlines() if line.strip().startswith("where F")]
    assert force_lines and all("/φ_p0,p1²" in line for line in force_lines)
    assert "." not in text.replace("...", "")
    # Written with the rotation matrices' entries, not quaternion components.
    assert "r11_p0" in text and "qw_" not in text and "with rij_p0 = (R_p0)_ij" in text
    # Products of configuration symbols are written r11_p0·r13_p0, never run together.
    import re

    assert "·r" in text and not re.search(r"_p[01]r", text)
    assert "u¹ = 1/2·μ₁" in text  # a fraction times a symbol, unambiguous


@pytest.mark.slow
@pytest.mark.parametrize("obstacle", [False, True], ids=["pairs", "obstacle"])
@pytest.mark.parametrize("group", [SO3(), SE3()], ids=["SO3", "SE3"])
def test_printed_forces_of_3d_agents_match_central_differences_on_the_group(group, obstacle):
    # The symbolic F (in rotation-matrix entries and positions) evaluated at random
    # configurations equals the left-trivialised derivative of the potential, with an obstacle
    # (a cone on SO(3), a ball on SE(3)) 0.4 from b0 among its terms (theory §9).
    rng = np.random.default_rng(4)
    tangent = [rng.normal(scale=0.8, size=group.dimension) for _ in range(3)]
    matrices = [group.exp(vector) for vector in tangent]
    agents = [Agent(f"b{k}", group, matrices[k], matrices[k]) for k in range(3)]
    distance = 0.3 if group.name == "SO3" else 0.2
    obstacles = []
    if obstacle:
        center = group.position(matrices[0]) + np.array([0.0, 0.4, 0.0])
        if group.name == "SO3":
            center = center / np.linalg.norm(center)
        obstacles = [Obstacle.ball("o", center, 0.2, sigma=2.0)]
    problem = FormationProblem(
        agents, 1.0, Formation.complete([a.name for a in agents], safety_distance=distance), obstacles
    )
    if obstacle:
        assert "ψ_b0,o" in {str(symbol) for symbol in equations.derive(problem, 0).margin_definitions}
    values = {}
    for agent, matrix in zip(agents, matrices, strict=True):
        for row in range(3):
            for column in range(3):
                values[sympy.Symbol(f"r{row + 1}{column + 1}_{agent.name}", real=True)] = matrix[row, column]
        if group.name == "SE3":
            for row, label in enumerate("xyz"):
                values[sympy.Symbol(f"{label}_{agent.name}", real=True)] = matrix[row, 3]
    derived = equations.derive(problem, 0)
    margins = {symbol: expression.subs(values) for symbol, expression in derived.margin_definitions.items()}
    epsilon = 1e-6
    for a in range(group.dimension):
        symbol = sympy.Symbol(f"F{str(a + 1).translate(equations._SUBSCRIPTS)}")
        printed = (
            float(derived.force_definitions[symbol].subs(margins).subs(values))
            if symbol in derived.force_definitions
            else 0.0
        )
        step = np.zeros(group.dimension)
        step[a] = epsilon
        plus, minus = list(matrices), list(matrices)
        plus[0] = matrices[0] @ group.exp(step)
        minus[0] = matrices[0] @ group.exp(-step)
        central = (problem.potential_energy(plus) - problem.potential_energy(minus)) / (2 * epsilon)
        # Central differences: O(ε²) ~ 1e-12 plus roundoff 1e-16/ε ~ 1e-10 (values of order 1-10).
        assert printed == pytest.approx(central, abs=1e-7)


def test_predicted_mesh_equidistributes_the_predicted_residual():
    # Residuals of order h³: a new interval of length h' inside an old one of length h and
    # residual r is predicted at r (h'/h)³. The nodes must put every new interval at the same
    # predicted residual, MESH_SAFETY · tol, refining where r is above it and coarsening where
    # it is far below (here the first 20 intervals merge).
    mesh = np.linspace(0.0, 3.0, 31)
    tolerance = 1e-6
    residuals = np.concatenate([np.full(20, 1e-10), np.full(10, 2e-4)])
    predicted = indirect.predicted_mesh(mesh, residuals, tolerance)
    assert predicted[0] == 0.0 and predicted[-1] == 3.0 and np.all(np.diff(predicted) > 0)
    target = indirect.MESH_SAFETY * tolerance
    inside = predicted[(predicted > 2.0) & (predicted < 3.0)]
    steps = np.diff(inside)
    predicted_residual = 2e-4 * (steps / 0.1) ** 3
    # Equal steps of the density's integral, rounded up to a whole number of intervals (103):
    # at most the target, and within that rounding (3 %) of it.
    assert np.all(predicted_residual <= target * (1 + 1e-9)) and np.all(predicted_residual >= 0.97 * target)
    # The quiet part: density (1e-10 / 2e-7)^(1/3) = 0.079 per old interval, 1.6 in all.
    assert np.count_nonzero(predicted < 2.0) <= 3


def test_mesh_prediction_reaches_the_tolerance_in_one_more_round_with_the_same_solution():
    # From a coarse direct solution (K = 40) the first collocation round is far from the
    # tolerance (about 1e-4): the predicted mesh must finish in one more round (two in all)
    # where solve_bvp's own refinement takes more, and land on the same extremal: the cost
    # agrees to 1e-9 relative (both are solved to the BVP tolerance 4e-7).
    problem = three_unicycles()
    warm = direct.solve(problem, intervals=40)
    solution, result = indirect.refine(problem, warm)
    assert solution.converged and result.niter <= 2  # the first round and one on the predicted mesh, never more
    assert solution.stats["predicted_mesh_nodes"] > len(warm.times)
    conditions = EulerPoincare(problem)
    y0 = conditions.stack(
        warm.configurations, indirect.initial_costates(warm), indirect.running_cost(problem, conditions, warm, None)
    )
    plain = scipy.integrate.solve_bvp(
        lambda t, y: conditions.evaluate(y)[0],
        lambda ya, yb: conditions.boundary(ya, yb, problem)[0],
        warm.times,
        y0,
        fun_jac=lambda t, y: conditions.jacobian(y),
        bc_jac=lambda ya, yb: conditions.boundary(ya, yb, problem)[1:],
        tol=indirect.BVP_TOLERANCE,
        bc_tol=indirect.BC_TOLERANCE,
    )
    assert plain.status == 0 and plain.niter > 2
    assert solution.cost == pytest.approx(plain.y[-1, -1], rel=1e-9)


def test_a_sideways_step_of_a_driving_agent_converges_and_is_certified():
    # Guessed by the geodesic (a pure lateral translation) the NLP stalled as "locally
    # infeasible". The SE(3) body driving along x must reach the unicycle's planar optimum
    # (the trace metric weighs the turn rate about z by 2 and the forward speed by 1 in both).
    planar = FormationProblem(
        [Agent("side", SE2(), np.array([0.0, 0.0, 0.0]), np.array([0.0, 2.0, 0.0]))], 5.0, Formation.empty(["side"])
    )
    goal = np.eye(4)
    goal[:3, 3] = [0.0, 2.0, 0.0]
    spatial = FormationProblem([Agent("side", SE3(), np.eye(4), goal)], 5.0, Formation.empty(["side"]))
    unicycle, body = indirect.solve(planar, intervals=100), indirect.solve(spatial, intervals=100)
    assert unicycle.certified and body.certified, (unicycle.message, body.message)
    assert unicycle.cost > 0.0
    # Both certified to the BVP tolerance: the costs agree far below it (1e-8 relative).
    assert body.cost == pytest.approx(unicycle.cost, rel=1e-8)


@pytest.mark.slow
def test_agents_at_rest_with_no_neighbours_get_the_exact_extremal():
    # A unicycle whose start is its goal and that interacts with no one rests: g ≡ g(0), μ ≡ 0,
    # J = 0. The collocation Jacobian is singular there (status bvp_singular before); the
    # agent is now kept out of the boundary-value problem and put back exactly, alone, in a
    # team whose other agents do interact, and as the first agent of a prioritized plan.
    still = Agent("still", SE2(), np.array([0.0, 5.0, 1.0]), np.array([0.0, 5.0, 1.0]))
    alone = FormationProblem([still], 4.0, Formation.empty(["still"]))
    solution = indirect.solve(alone, intervals=50)
    assert solution.certified and solution.cost == 0.0
    assert solution.stats["resting_agents"] == ["still"]
    movers = [
        Agent("a", SE2(), np.array([-3.0, 0.2, 0.0]), np.array([3.0, 0.2, 0.0])),
        Agent("b", SE2(), np.array([3.0, -0.2, np.pi]), np.array([-3.0, -0.2, np.pi])),
    ]
    team = FormationProblem([*movers, still], 6.0, Formation.from_edges(["a", "b", "still"], [("a", "b")]))
    together = indirect.solve(team, intervals=60)
    pair_only = indirect.solve(FormationProblem(movers, 6.0, Formation.complete(["a", "b"])), intervals=60)
    assert together.certified, together.message
    assert together.cost == pytest.approx(pair_only.cost, rel=1e-9)
    assert together.energies["still"] == 0.0 and together.stats["resting_agents"] == ["still"]
    # Rebuilt from its coordinates (g = I + Σ q_p A_p): exact up to one rounding.
    np.testing.assert_allclose(
        together.configurations[2], np.broadcast_to(still.start, together.configurations[2].shape), atol=1e-15
    )
    times = np.linspace(0.0, 6.0, 7)
    np.testing.assert_allclose(together.interpolant(times)[:, 3], together.interpolant(3.0))  # callable like sol
    planned = prioritized.solve(
        FormationProblem([*movers, still], 6.0, Formation.complete(["a", "b", "still"])), intervals=60
    )
    assert planned.certified, planned.message


def test_a_planning_order_can_be_given_by_names():
    problem = three_unicycles()
    by_index = prioritized.solve_direct(problem, order=[0, 2, 1], intervals=30)
    by_name = prioritized.solve_direct(problem, order=["a1", "a3", "a2"], intervals=30)
    assert by_name.stats["order"] == by_index.stats["order"] == ["a1", "a3", "a2"]
    assert by_name.cost == by_index.cost
    with pytest.raises(ValueError, match="order: names unknown agent 'zz'"):
        prioritized.solve_direct(problem, order=["a1", "zz", "a2"], intervals=30)


def test_a_certified_solution_round_trips_with_its_stages_and_certificate(tmp_path, example):
    # The CLI's default output: an indirect solution with its direct stages inside.
    import lieswarm

    _, solution = example
    solution.save(tmp_path / "certified")  # numpy adds .npz; load finds it under the same name
    loaded = lieswarm.Solution.load(tmp_path / "certified")
    assert loaded.certified and loaded.cost == solution.cost
    assert loaded.certificate.to_dict() == solution.certificate.to_dict()
    assert set(loaded.stages) == set(solution.stages) == {"direct", "direct_2K"}
    assert loaded == solution  # every saved field, stages included, by value
    for name, stage in solution.stages.items():
        assert loaded.stages[name].cost == stage.cost
        np.testing.assert_array_equal(loaded.stages[name].configurations[0], stage.configurations[0])


def test_a_warm_start_from_another_problem_on_the_same_grid_is_solved_again():
    # Continuation (here in T): one problem's solution starts another's solve on the same K.
    # It must not be taken as the new problem's own direct stage (the Richardson gap would mix
    # the two problems).
    base = three_unicycles()
    heavier = base.with_horizon(base.horizon * 1.05)
    warm = direct.solve(base, intervals=40)
    continued = indirect.solve(heavier, intervals=40, warm_start=warm)
    assert continued.certified, continued.certificate.failures
    assert continued.stages["direct"].cost != warm.cost
    with pytest.raises(ValueError, match="direct_stage: expected a converged direct solution"):
        indirect.solve(heavier, intervals=80, direct_stage=warm)


def test_the_certificate_refuses_direct_stages_that_did_not_converge():
    problem = three_unicycles()
    coarse = direct.solve(problem, intervals=40, max_iterations=3, coarse_intervals=0)
    assert coarse.status is Status.ITERATION_LIMIT
    fine = direct.solve(problem, intervals=80)
    conditions = EulerPoincare(problem)
    solution, result = indirect.refine(problem, fine, conditions=conditions)
    certificate = certify(problem, conditions, result, solution, coarse, fine)
    assert not certificate.certified
    assert any("direct stage at K did not converge" in failure for failure in certificate.failures)


def test_a_richardson_gap_out_of_the_asymptotic_regime_moves_to_finer_grids():
    # At K = 10 the direct costs of K and 2K are not yet asymptotic (gap 1.8e-4 against 1e-5)
    # while the continuous solution is right: the pair (K, 2K) moves to (2K, 4K) and certifies.
    solution = indirect.solve(three_unicycles(), intervals=10)
    assert solution.certified, solution.certificate.failures
    assert solution.stats["richardson_intervals"] == [20, 40]
    assert solution.stages["direct"].intervals == 20 and solution.stages["direct_2K"].intervals == 40
    assert solution.certificate.direct_indirect_gap <= CERTIFICATE_TOLERANCES["direct_indirect_gap"]


@pytest.mark.slow
def test_latex_escapes_agent_names():
    # Names are free text: LaTeX's special characters must not leak into the formulas.
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.mathtext import MathTextParser

    names = ["car_1", "b&c", "x^2 #1", "50%{ok}"]
    agents = [
        Agent(name, SE2(), np.array([3.0 * k, 0.0, 0.0]), np.array([3.0 * k, 2.0, 0.0])) for k, name in enumerate(names)
    ]
    problem = FormationProblem(agents, 2.0, Formation.complete(names))
    parser = MathTextParser("path")
    rendered = equations.latex_equations(problem)
    assert any(r"\mathrm{car\_1}" in line for line in rendered)
    for line in rendered:
        assert "#" not in line.replace(r"\#", "") and "%" not in line.replace(r"\%", "")
        parser.parse(f"${line}$")


def test_prioritized_agents_move_their_richardson_pair_to_finer_grids_too():
    # At K = 10 the later agents' direct costs, which see the planned agents at their knots,
    # are pre-asymptotic: each agent's pair moves to finer grids as needed, and all certify.
    solution = prioritized.solve(three_unicycles(), intervals=10)
    assert solution.certified, solution.certificate.failures
    grids = [stage.stats["richardson_intervals"] for stage in solution.stages.values()]
    assert [10, 20] in grids and any(pair[0] > 10 for pair in grids)
    assert solution.stats["nlp_solver"] == "ipopt"


@pytest.mark.slow
@pytest.mark.parametrize(
    ("group", "actuated", "start_a", "goal_a", "start_b", "goal_b"),
    [
        (
            SE3(),
            [3, 4, 5],
            [-3.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            [3.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            [3.0, 0.3, 0.2, 1.0, 0.0, 0.0, 0.0],
            [-3.0, 0.3, 0.2, 1.0, 0.0, 0.0, 0.0],
        ),
        (SE2(), [1, 2], [-3.0, 0.0, 0.4], [3.0, 0.0, 0.4], [3.0, 0.3, -1.0], [-3.0, 0.3, -1.0]),
    ],
    ids=["se3-point-masses", "se2-holonomic"],
)
def test_agents_whose_controls_cannot_turn_them_are_certified(group, actuated, start_a, goal_a, start_b, goal_b):
    # Translation-only actuation: the attitude never changes, so three (one) of the goal rows
    # are met by every motion and the costate's rotation part drives nothing. The BVP keeps the
    # goal rows in the generated algebra and fixes that gauge (C μ(0) = 0); it used to be
    # singular on every such problem.
    agents = [
        Agent("a", group, np.array(start_a), np.array(goal_a), actuated=actuated),
        Agent("b", group, np.array(start_b), np.array(goal_b), actuated=actuated),
    ]
    assert not agents[0].bracket_generating and all(agent.goal_reachable() for agent in agents)
    problem = FormationProblem(agents, 5.0, Formation.complete(["a", "b"], safety_distance=1.0))
    solution = indirect.solve(problem, intervals=60)
    assert solution.certified, solution.certificate.failures if solution.certificate else solution.message
    # Point masses: the free straight-line energy ½ L²/T per agent is a lower bound.
    assert solution.cost > 2 * 0.5 * 6.0**2 / 5.0


def test_a_goal_off_the_generated_subgroup_is_unreachable():
    agent = Agent("t", SE3(), np.array([0, 0, 0, 1, 0, 0, 0.0]), np.array([1, 2, 3, 0, 1, 0, 0.0]), actuated=[3, 4, 5])
    assert agent.reachable_directions.shape == (3, 6) and not agent.goal_reachable()


@pytest.mark.slow
def test_a_parked_agent_far_away_is_held_at_rest_in_the_certificate_too():
    # The collocation of a unicycle at rest under a sideways force is nearly singular (its
    # mesh grew until scipy's LU ran out of memory): the idle agent is held at rest as a given
    # motion of the others, and the weak interactions among held agents are integrated into J.
    base = three_unicycles()
    agents = [
        *list(base.agents),
        Agent("parked", SE2(), np.array([1000.0, 1000.0, 0.3]), np.array([1000.0, 1000.0, 0.3])),
    ]
    problem = FormationProblem(
        agents, base.horizon, Formation.complete([agent.name for agent in agents], safety_distance=1.0)
    )
    solution = indirect.solve(problem, intervals=60)
    alone = indirect.solve(base, intervals=60)
    assert solution.certified, solution.certificate.failures
    assert solution.stats["resting_agents"] == ["parked"]
    assert abs(solution.cost - alone.cost) < 1e-5 * alone.cost


def test_the_cost_of_interactions_among_held_agents_is_in_j():
    # Two agents parked far from a moving one and 250 d from each other: both idle, and their
    # pair's potential, constant in time, is part of J (T·V = 3.2e-5 here, 2.8e-5 of J: a J
    # without it would fail the certificate's direct/indirect gap of 1e-5), though neither takes
    # part in the boundary-value problem.
    mover = Agent("m", SE2(), np.array([0.0, 0.0, 0.0]), np.array([3.0, 0.0, 0.0]))
    first = Agent("p", SE2(), np.array([500.0, 0.0, 0.0]), np.array([500.0, 0.0, 0.0]))
    second = Agent("q", SE2(), np.array([500.0, 250.0, 1.0]), np.array([500.0, 250.0, 1.0]))
    problem = FormationProblem([mover, first, second], 4.0, Formation.complete(["m", "p", "q"], safety_distance=1.0))
    solution = indirect.solve(problem, intervals=40)
    assert sorted(solution.stats["resting_agents"]) == ["p", "q"]
    assert solution.certified, solution.certificate.failures
    held = 4.0 * 1.0 / (2 * (250.0**2 - 1.0))
    assert held < solution.potential < 2 * held
    assert abs(solution.energies["m"] - 0.5 * 9.0 / 4.0) < 1e-6


def test_the_prioritized_cost_is_the_sum_of_the_certified_plans(example_prioritized):
    # Each pair's potential is in exactly one plan (the later agent's), so J is the sum of the
    # plans' certified costs. The combined quadrature used to carry near-duplicate nodes of the
    # merged meshes (1e-17 apart) and missed that sum by 5e-8 to 4e-7 (relative).
    _, solution = example_prioritized
    assert abs(solution.cost - solution.certificate.indirect_cost) <= 1e-9 * solution.cost


@pytest.mark.parametrize("separation", [1.02, 1.005])
def test_a_pair_starting_just_outside_its_safety_distance_is_certified_at_k_100(separation):
    # Two unicycles 1.02 d and 1.005 d apart head-on (K = 100), on the graded grid: the plain
    # Richardson gap of the first pair (100, 200) is 8.5e-7 and 6.0e-6 (measured). On uniform
    # grids 1.02 d needed the escalation to (400, 800) and the sampled gap (the plain one was
    # 2.9e-4 there), and 1.005 d was not certified (sampled gap 2.4e-5 at 800, 1600).
    agents = [
        Agent("a", SE2(), np.array([0.0, 0.0, 0.0]), np.array([4.0, 0.0, 0.0])),
        Agent("b", SE2(), np.array([separation, 0.0, np.pi]), np.array([-4.0, 0.0, np.pi])),
    ]
    problem = FormationProblem(agents, 5.0, Formation.complete(["a", "b"], safety_distance=1.0))
    solution = indirect.solve(problem, intervals=100)
    assert solution.certified, solution.certificate.failures
    assert solution.stats["richardson_intervals"] == [100, 200]
    assert solution.certificate.direct_indirect_gap <= CERTIFICATE_TOLERANCES["direct_indirect_gap"]


def pointers_just_outside_their_safety_chord() -> FormationProblem:
    """SO(3) pointers whose pointing directions start a chord of 1.02 d apart (d = 0.3): V(0) = 137,
    a barrier layer about 1e-4 T thin."""
    half = np.arcsin(0.306 / 2)

    def turn(angle):
        return np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])

    agents = [Agent("b0", SO3(), turn(0.0), turn(1.2)), Agent("b1", SO3(), turn(2 * half), turn(-0.9))]
    return FormationProblem(agents, 4.0, Formation.complete(["b0", "b1"], safety_distance=0.3))


#: Their J, from solve_bvp on the whole uniform K = 400 direct grid (whose cost, 5.09, is far from
#: it; measured). The graded pipeline's extremal meets it to 2e-12, so 1e-9 (relative) is the
#: collocation's own accuracy (BVP_TOLERANCE 4e-7 keeps J within ~1e-10).
POINTERS_COST = 4.620890515970


def test_pointers_starting_just_outside_their_safety_chord_are_certified():
    # On uniform grids the direct costs were 5.68, 5.09, 4.82, 4.70 at K = 200 .. 1600 and every
    # boundary-value solve left the barrier's domain; on the graded grid they are 4.62350 and
    # 4.62155 at K = 200, 400 (plain Richardson gap 1.6e-6, measured).
    solution = indirect.solve(pointers_just_outside_their_safety_chord(), intervals=200)
    assert solution.certified, solution.message
    assert solution.stats["richardson_intervals"] == [200, 400]
    assert solution.cost == pytest.approx(POINTERS_COST, rel=1e-9)


@pytest.mark.slow
def test_a_first_round_that_misplaces_a_thin_barrier_layer_starts_again_from_the_whole_grid(monkeypatch):
    # On uniform grids (the graded grid turned off) the first collocation round on 50 of the 400
    # knots misplaces the pointers' layer, and the mesh it predicts starts outside the barrier's
    # domain (the solve ended left_barrier_domain). From the whole direct grid solve_bvp converges
    # to J; the uniform direct stages cannot certify it (plain gap 7.9e-3 at 800, 1600).
    monkeypatch.setattr(policies, "GRADED_MARGIN", 0.0)
    solution = indirect.solve(pointers_just_outside_their_safety_chord(), intervals=200)
    assert solution.method == "indirect" and solution.status is Status.NOT_CERTIFIED
    assert solution.stats["predicted_mesh_nodes"] == 0
    assert solution.cost == pytest.approx(POINTERS_COST, rel=1e-9)
