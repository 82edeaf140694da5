"""Agents, potentials, formations and the problem description."""

from __future__ import annotations

import casadi
import networkx as nx
import numpy as np
import pytest
import sympy

from helpers import spring_class
from lieswarm import Agent, CollisionBarrier, Formation, FormationProblem, ProblemError
from lieswarm.groups import SE2, SE3, SO3


def unicycle(name, start, goal, sigma=1.0, metric="trace"):
    return Agent(name, SE2(), np.array(start, float), np.array(goal, float), metric=metric, sigma=sigma)


def test_agent_defaults_and_metrics():
    agent = unicycle("a", [0, 0, 0], [1, 0, 0])
    assert agent.actuated == (0, 1)
    np.testing.assert_allclose(agent.metric_matrix, np.diag([2.0, 1.0]))
    assert agent.energy(np.array([1.0, 2.0])) == pytest.approx(1.0 + 2.0)  # (u1)² + ½ (u2)²
    assert unicycle("b", [0, 0, 0], [1, 0, 0], metric="identity").energy(np.array([1.0, 2.0])) == pytest.approx(2.5)
    weighted = unicycle("c", [0, 0, 0], [1, 0, 0], metric=[3.0, 5.0])
    np.testing.assert_allclose(weighted.metric_matrix, np.diag([3.0, 5.0]))
    rigid = Agent("r", SE3(), np.eye(4), np.eye(4))
    np.testing.assert_allclose(rigid.metric_matrix, np.diag([2.0, 2.0, 2.0, 1.0]))
    assert rigid.bracket_generating and agent.bracket_generating
    assert not Agent("s", SE2(), np.eye(3), np.eye(3), actuated=[1, 2]).bracket_generating


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"actuated": [0, 5]}, "actuated: expected indices in 0..2"),
        ({"actuated": [0, 0]}, "actuated: expected distinct"),
        ({"metric": [1.0]}, "metric: expected 2 weights"),
        ({"metric": [1.0, -1.0]}, "metric: expected positive"),
        ({"metric": "frobenius"}, "metric: expected 'trace'"),
        ({"sigma": 0.0}, "sigma: expected a positive"),
        ({"actuated": [0, 1.7]}, "actuated: expected integer basis indices"),
    ],
)
def test_agent_rejects_bad_fields(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        Agent("a", SE2(), np.zeros(3), np.ones(3), **kwargs)


def test_agent_rejects_wrong_pose_shape():
    with pytest.raises(ValueError, match=r"start: expected a SE2 pose of 3 numbers"):
        Agent("a", SE2(), np.zeros(4), np.zeros(3))


def test_sigma_follows_the_later_agent_unless_the_edge_overrides():
    agents = [unicycle(f"a{k}", [3 * k, 0, 0], [3 * k, 5, 0], sigma=float(k + 1)) for k in range(3)]
    problem = FormationProblem(agents, 10.0)
    sigmas = {(item.first, item.second): item.potential.sigma for item in problem.interactions}
    assert sigmas == {(0, 1): 2.0, (0, 2): 3.0, (1, 2): 3.0}
    formation = Formation.from_edges([a.name for a in agents], [("a2", "a0", CollisionBarrier(1.0, 7.0)), ("a0", "a1")])
    problem = FormationProblem(agents, 10.0, formation)
    sigmas = {(item.first, item.second): item.potential.sigma for item in problem.interactions}
    assert sigmas == {(0, 1): 2.0, (0, 2): 7.0}


def test_cost_functional_pieces():
    a = unicycle("a", [0, 0, 0], [1, 0, 0])
    b = unicycle("b", [0, 3, 0], [1, 3, 0])
    problem = FormationProblem([a, b], 2.0, Formation.complete(["a", "b"], safety_distance=1.0, sigma=4.0))
    configurations = [a.start, b.start]
    phi = 9.0 - 1.0
    assert problem.potential_energy(configurations) == pytest.approx(4.0 / (2 * phi))
    controls = [np.array([0.0, 1.0]), np.array([1.0, 0.0])]
    assert problem.running_cost(configurations, controls) == pytest.approx(0.5 + 1.0 + 4.0 / (2 * phi))
    assert problem.hamiltonian(configurations, controls) == pytest.approx(0.5 + 1.0 - 4.0 / (2 * phi))


def test_validate_reports_every_issue():
    agents = [
        unicycle("a", [0, 0, 0], [5, 0, 0]),
        unicycle("a", [0.5, 0, 0], [9, 9, 0]),
        unicycle("c", [9, 0, 0], [5, 0.2, 0]),
    ]
    graph = nx.Graph()
    graph.add_edge("a", "zed")
    problem = FormationProblem(agents, -1.0, Formation(graph, default=(CollisionBarrier(1.0, 1.0),)))
    fields = [issue.field for issue in problem.validate()]
    assert "horizon" in fields
    assert "agent[1].name" in fields
    assert any("formation.edge" in item for item in fields)
    with pytest.raises(ProblemError):
        problem.check()


def test_validate_reports_infeasible_boundaries():
    agents = [unicycle("a", [0, 0, 0], [5, 0, 0]), unicycle("b", [0.5, 0, 0], [5, 3, 0])]
    issues = FormationProblem(agents, 1.0).validate()
    assert [issue.field for issue in issues] == ["agent[1].start"]
    assert "closer than the safety distance 1" in issues[0].message


def test_a_safety_distance_whose_square_overflows_is_an_issue_not_an_overflow():
    agents = [unicycle("a", [0, 0, 0], [4, 0, 0]), unicycle("b", [0, 1e201, 0], [4, 1e201, 0])]
    problem = FormationProblem(agents, 5.0, Formation.complete(["a", "b"], safety_distance=1e200))
    issues = problem.validate()
    assert len(issues) == 1 and "safety_distance: expected a number below 1e+150" in issues[0].message


Spring = spring_class()


@pytest.mark.parametrize("potential", [CollisionBarrier(1.0, 2.0), Spring(1.5, 3.0)])
def test_a_potential_is_written_once_for_numpy_casadi_and_sympy(potential):
    group = SE2()
    pose_i, pose_j = np.array([0.3, -1.0, 0.4]), np.array([2.0, 1.5, -2.0])
    numeric = potential.value(group.from_pose(pose_i), group.from_pose(pose_j), group, group)
    x = casadi.SX.sym("x", 3)
    y = casadi.SX.sym("y", 3)
    symbolic = casadi.Function("v", [x, y], [potential.value(group.from_pose(x), group.from_pose(y), group, group)])
    assert float(symbolic(pose_i, pose_j)) == pytest.approx(float(numeric), rel=1e-13)
    s_i, s_j = sympy.Matrix(sympy.symbols("x_i y_i theta_i")), sympy.Matrix(sympy.symbols("x_j y_j theta_j"))
    expression = potential.value(group.from_pose(s_i), group.from_pose(s_j), group, group)
    substituted = expression.subs(dict(zip(list(s_i) + list(s_j), list(pose_i) + list(pose_j), strict=True)))
    assert float(substituted) == pytest.approx(float(numeric), rel=1e-13)
    # Parameters can be symbols, so a built solver is reused when they change.
    parameters = casadi.SX.sym("p", len(potential.parameter_fields))
    substituted_potential = potential.substitute([parameters[k] for k in range(parameters.numel())])
    function = casadi.Function(
        "v", [x, y, parameters], [substituted_potential.value(group.from_pose(x), group.from_pose(y), group, group)]
    )
    assert float(function(pose_i, pose_j, potential.parameters())) == pytest.approx(float(numeric), rel=1e-13)


def test_barrier_on_so3_uses_pointing_directions():
    group = SO3()
    a = Agent("a", group, np.array([1.0, 0, 0, 0]), np.array([1.0, 0, 0, 0]))
    half = np.pi / 4
    b = Agent("b", group, np.array([np.cos(half), 0, 0, np.sin(half)]), np.array([np.cos(half), 0, 0, np.sin(half)]))
    barrier = CollisionBarrier(1.0, 1.0)
    # x-axis and y-axis pointing directions: chord √2.
    assert float(barrier.margin(a.start, b.start, group, group)) == pytest.approx(2.0 - 1.0)


def test_transformed_problem_moves_every_boundary():
    agents = [unicycle("a", [0, 0, 0], [5, 0, 0]), unicycle("b", [0, 3, 0], [5, 3, 0])]
    problem = FormationProblem(agents, 1.0)
    element = SE2().from_pose(np.array([1.0, -2.0, 0.7]))
    moved = problem.transformed(element)
    np.testing.assert_allclose(moved.agents[1].goal, element @ agents[1].goal)
    assert moved.structure_key() == problem.structure_key()


@pytest.mark.parametrize("pose", [[0.0, 0.0, 0.0, 0.0], [5.0, 0.0, 0.0, 0.0]], ids=["zero", "norm-5"])
def test_agent_rejects_a_quaternion_that_is_not_a_unit(pose):
    # Not silently normalised into the identity: the scenario files reject it too.
    with pytest.raises(ValueError, match="start: expected a unit quaternion"):
        Agent("r", SO3(), np.array(pose), np.array([1.0, 0.0, 0.0, 0.0]))


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (
            lambda a: FormationProblem([a, a], 1.0),
            r"agents\[1\]\.name: expected a unique name, 'a' is also agents\[0\]",
        ),
        (lambda a: FormationProblem([a], "abc"), "horizon: expected a positive number"),
        (lambda a: FormationProblem([1, 2], 1.0), r"agents\[0\]: expected an Agent"),
        (lambda a: FormationProblem([a], 1.0, formation="complete"), "formation: expected a Formation"),
    ],
    ids=["duplicate-names", "horizon-text", "not-agents", "formation-text"],
)
def test_problem_construction_names_the_offending_argument(build, message):
    agent = Agent("a", SE2(), np.zeros(3), np.array([1.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match=message):
        build(agent)


def test_a_barrier_between_a_pointing_agent_and_a_body_is_rejected():
    # SO(3)'s position is a unit pointing vector, SE(3)'s a point in space: both are 3-vectors,
    # but a distance between them means nothing.
    from lieswarm.groups import SE3, SO3

    pointing = Agent(
        "att", SO3(), np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.7071067811865476, 0.0, 0.0, 0.7071067811865476])
    )
    body = Agent(
        "body", SE3(), np.array([3.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]), np.array([-3.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    )
    problem = FormationProblem([pointing, body], 5.0, Formation.complete(["att", "body"], safety_distance=0.5))
    issues = problem.validate()
    assert (
        len(issues) == 1
        and issues[0].field == "formation.edge(att, body)"
        and "positions of one kind" in issues[0].message
    )
