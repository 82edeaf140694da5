"""The force formula of theory §5 on every backend (pair and obstacle potentials, §9), the batched
evaluator's cache, and the quadrature rules."""

from __future__ import annotations

import gc
import weakref

import casadi
import numpy as np
import pytest
import scipy.linalg
import sympy

from lieswarm import Agent, CollisionBarrier, Formation, FormationProblem
from lieswarm.groups import SE2, SE3, SO3
from lieswarm.model.obstacles import Obstacle
from lieswarm.numerics.forces import (
    batched_tangent_rows,
    coordinate_matrix,
    entry_matrix,
    evaluator_of,
    left_trivialised_force,
    tangent_rows,
)
from lieswarm.numerics.quadrature import cumulative_simpson, simpson, trapezoid, trapezoid_increments


def pair(group, seed: int = 0, obstacle: bool = False) -> FormationProblem:
    """Two agents at random configurations with a barrier between them; with ``obstacle``, also an
    obstacle 0.5 from agent a's start (on SO(3), a direction that close to its pointing direction),
    of radius 0.2, acting on a only, and one acting on both far from them (σ = 3)."""
    rng = np.random.default_rng(seed)
    agents = [
        Agent(name, group, group.exp(rng.normal(size=group.dimension)), group.exp(rng.normal(size=group.dimension)))
        for name in ("a", "b")
    ]
    barrier = CollisionBarrier(safety_distance=0.1)
    obstacles = []
    if obstacle:
        position = agents[0].position(agents[0].start)
        offset = rng.normal(size=position.size)
        center = position + 0.5 * offset / np.linalg.norm(offset)
        if group.position_kind == "direction":
            center = center / np.linalg.norm(center)
        far = -position if group.position_kind == "direction" else position + 10.0
        obstacles = [Obstacle.ball("near", center, 0.2, agents=["a"]), Obstacle.ball("far", far, 0.3, sigma=3.0)]
    problem = FormationProblem(agents, 1.0, Formation.from_edges(["a", "b"], [("a", "b", (barrier,))]), obstacles)
    assert not [issue for issue in problem.validate() if issue.field.startswith("obstacle")]
    return problem


@pytest.mark.parametrize("obstacle", [False, True], ids=["pairs", "obstacles"])
@pytest.mark.parametrize("group", [SE2(), SO3(), SE3()], ids=lambda group: group.name)
def test_the_force_is_the_derivative_along_right_translations(group, obstacle):
    """``F_a = d/dε V(g exp(ε E_a))`` (central differences), from the CasADi coordinate gradient:
    the pair's barrier, and with ``obstacle`` the obstacles' too (one force formula, theory §9)."""
    problem = pair(group, obstacle=obstacle)
    agents = problem.agents
    coordinates = casadi.SX.sym("q", coordinate_matrix(group).shape[0])
    moving = casadi.DM.eye(group.matrix_size)
    for p, basis in enumerate(group.coordinate_basis):
        moving = moving + coordinates[p] * casadi.DM(basis)
    value = problem.potential_energy([moving, agents[1].start])
    force = casadi.Function(
        "F", [coordinates], [left_trivialised_force(casadi.gradient(value, coordinates), moving, group)]
    )
    g = agents[0].start
    q = coordinate_matrix(group) @ (g - np.eye(group.matrix_size)).reshape(-1)
    step = 1e-6
    expected = [
        (
            problem.potential_energy([g @ scipy.linalg.expm(step * basis), agents[1].start])
            - problem.potential_energy([g @ scipy.linalg.expm(-step * basis), agents[1].start])
        )
        / (2 * step)
        for basis in group.basis
    ]
    np.testing.assert_allclose(np.asarray(force(q)).ravel(), expected, rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("group", [SE2(), SO3(), SE3()], ids=lambda group: group.name)
def test_tangent_rows_agree_on_every_backend(group):
    g = group.exp(np.random.default_rng(1).normal(size=group.dimension))
    rows = tangent_rows(g, group)
    assert rows.shape == (group.dimension, coordinate_matrix(group).shape[0])
    np.testing.assert_allclose(np.asarray(tangent_rows(casadi.DM(g), group)), rows, atol=1e-14)
    np.testing.assert_allclose(
        batched_tangent_rows(group, (coordinate_matrix(group) @ (g - np.eye(len(g))).ravel())[None])[0],
        rows,
        atol=1e-14,
    )
    # In the matrix entries as coordinates the rows are g E_a itself.
    entries = tangent_rows(g, group, entry_matrix(group))
    np.testing.assert_allclose(entries, [(g @ basis).ravel() for basis in group.basis], atol=1e-14)


def test_the_sympy_force_is_the_same_formula():
    group = SE2()
    theta, x, y = sympy.symbols("theta x y", real=True)
    g = sympy.Matrix(group.from_pose(sympy.Matrix([x, y, theta])))
    entries = sympy.Matrix(3, 3, lambda i, j: sympy.Dummy(f"g{i}{j}"))
    value = entries[0, 2] ** 2 + 3 * entries[1, 2]  # V = x² + 3y in the world frame
    gradient = sympy.Matrix([sympy.diff(value, entry) for entry in entries]).xreplace(
        dict(zip(entries, g, strict=True))
    )
    force = sympy.simplify(left_trivialised_force(gradient, g, group, entry_matrix(group)))
    # Body-frame gradient R^T ∇p V in the translational directions, none in the rotation.
    expected = sympy.Matrix(
        [0, 2 * x * sympy.cos(theta) + 3 * sympy.sin(theta), -2 * x * sympy.sin(theta) + 3 * sympy.cos(theta)]
    )
    assert sympy.simplify(force - expected) == sympy.zeros(3, 1)


def test_the_evaluator_is_cached_away_from_the_problem():
    problem = pair(SE2())
    evaluator = evaluator_of(problem)
    assert evaluator_of(problem) is evaluator
    assert not hasattr(problem, "__dict__") or "evaluator" not in vars(problem)
    path = [np.repeat(agent.start[None], 5, axis=0) for agent in problem.agents]
    values, margins = evaluator(path)
    assert values.shape == (1, 5) and margins.shape == (1, 5)
    np.testing.assert_allclose(evaluator.potential(path), values[0])
    np.testing.assert_allclose(evaluator.margins(path, problem.barrier_interactions), margins)
    assert evaluator.potential(path, []).tolist() == [0.0] * 5
    alive = weakref.ref(problem)
    del problem
    gc.collect()
    assert alive() is None


def test_quadrature_rules():
    times = np.linspace(0.0, 2.0, 9)
    step = times[1] - times[0]
    linear = 3.0 * times + 1.0
    assert trapezoid(linear, step) == pytest.approx(8.0, rel=1e-14)
    assert trapezoid_increments(linear, step).sum() == pytest.approx(trapezoid(linear, step), rel=1e-14)
    np.testing.assert_allclose(trapezoid_increments(linear, np.diff(times)), trapezoid_increments(linear, step))
    cubic = times**3
    assert simpson(cubic, times) == pytest.approx(4.0, rel=1e-14)
    running = cumulative_simpson(cubic, times)
    assert running[0] == 0.0 and running[-1] == pytest.approx(4.0, rel=1e-12)


@pytest.mark.parametrize("obstacle", [False, True], ids=["pairs", "obstacles"])
@pytest.mark.parametrize("group", [SE2(), SO3(), SE3()], ids=lambda group: group.name)
def test_the_evaluators_forces_are_the_derivatives_along_right_translations(group, obstacle):
    """``PotentialEvaluator.forces`` at several knots against central differences of ``V`` on the
    group, for both agents (the same tolerances as the single-configuration test above), with
    and without obstacles."""
    problem = pair(group, seed=1, obstacle=obstacle)
    rng = np.random.default_rng(2)
    paths = [
        np.stack([agent.start @ group.exp(0.1 * rng.normal(size=group.dimension)) for _ in range(5)])
        for agent in problem.agents
    ]
    evaluator = evaluator_of(problem)
    forces = evaluator.forces(paths)
    step = 1e-6
    for index in range(problem.size):
        assert forces[index].shape == (5, group.dimension)
        for a, basis in enumerate(group.basis):
            values = []
            for sign in (1.0, -1.0):
                moved = list(paths)
                moved[index] = paths[index] @ scipy.linalg.expm(sign * step * basis)
                values.append(evaluator.potential(moved))
            np.testing.assert_allclose(forces[index][:, a], (values[0] - values[1]) / (2 * step), rtol=1e-6, atol=1e-8)
