"""Agent-obstacle windings: the side an agent passes an obstacle on is part of its class."""

import numpy as np
import pytest

from lieswarm.groups import SE2, SE3, SO3
from lieswarm.guesses import detour_guess
from lieswarm.model.agents import Agent
from lieswarm.model.formation import Formation
from lieswarm.model.obstacles import Obstacle
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.windings import (
    class_difference,
    obstacle_classes,
    obstacle_side,
    obstacle_windings,
    signature_of,
)


def _passing(group, start, goal, center, radius, horizon=6.0):
    agent = Agent("a2", group, np.asarray(start, float), np.asarray(goal, float))
    return FormationProblem([agent], horizon, Formation.empty(["a2"]), [Obstacle.ball("pillar-1", center, radius)])


def _both_sides(problem, knots=31):
    times = np.linspace(0.0, problem.horizon, knots)
    return {side: detour_guess(problem, times, pair_sides={(0, 1): side}).configurations for side in (+1, -1)}


def test_passing_left_and_right_of_a_disc_are_two_classes():
    problem = _passing(SE2(), [-6.0, 0.0, 0.0], [6.0, 0.0, 0.0], (0.0, 0.0), 1.0)
    paths = _both_sides(problem)
    left, right = (obstacle_windings(problem, paths[side])["a2@pillar-1"] for side in (+1, -1))
    # The straight path's winding is half a turn either way: clockwise round the left.
    assert left == pytest.approx(-0.5, abs=0.02) and right == pytest.approx(0.5, abs=0.02)
    assert obstacle_side(left) == "left" and obstacle_side(right) == "right"
    assert obstacle_classes(problem, paths[+1]) != obstacle_classes(problem, paths[-1])
    assert signature_of(problem, paths[+1]) != signature_of(problem, paths[-1])
    text = class_difference({}, {}, obstacles={"a2@pillar-1": left}, reference_obstacles={"a2@pillar-1": right})
    assert text == "a2 passes pillar-1 on the left"
    turned = class_difference({}, {}, obstacles={"a2@pillar-1": right + 1}, reference_obstacles={"a2@pillar-1": right})
    assert turned == "a2 round pillar-1 +1 turn"


@pytest.mark.parametrize("angle", [0.3, 2.0, -2.7])
def test_obstacle_windings_do_not_change_under_a_rigid_motion_of_the_scene(angle):
    problem = _passing(SE2(), [-6.0, 0.4, 0.0], [5.0, -1.0, 0.2], (0.5, 0.0), 1.0)
    element = np.asarray(SE2().exp(np.array([angle, 3.0, -2.0])), dtype=float)
    moved = problem.transformed(element)
    for paths in _both_sides(problem).values():
        carried = [element[None] @ path for path in paths]
        before, after = obstacle_windings(problem, paths), obstacle_windings(moved, carried)
        assert after["a2@pillar-1"] == pytest.approx(before["a2@pillar-1"], abs=1e-12)
        assert signature_of(moved, carried) == signature_of(problem, paths)


def test_se3_windings_are_measured_on_the_x_y_plane_and_invariant_under_a_yaw_and_a_shift():
    quaternion = [1.0, 0.0, 0.0, 0.0]
    problem = _passing(SE3(), [-5.0, 0.0, 0.2, *quaternion], [5.0, 0.0, -0.2, *quaternion], (0.0, 0.0, 0.0), 1.0)
    paths = _both_sides(problem)
    windings = {side: obstacle_windings(problem, paths[side])["a2@pillar-1"] for side in paths}
    assert windings[+1] == pytest.approx(-0.5, abs=0.05) and windings[-1] == pytest.approx(0.5, abs=0.05)
    element = np.asarray(SE3().exp(np.array([0.0, 0.0, 1.1, 2.0, -1.0, 0.5])), dtype=float)
    moved = problem.transformed(element)
    for side, path in paths.items():
        carried = [element[None] @ path[0]]
        assert obstacle_windings(moved, carried)["a2@pillar-1"] == pytest.approx(windings[side], abs=1e-9)


def test_so3_pointing_round_a_keep_out_cone_on_either_side():
    half = 0.7
    problem = _passing(
        SO3(), [1.0, 0.0, 0.0, 0.0], [np.cos(half), 0.0, 0.0, np.sin(half)], (np.cos(half), np.sin(half), 0.0), 0.4
    )
    paths = _both_sides(problem)
    windings = {side: obstacle_windings(problem, paths[side])["a2@pillar-1"] for side in paths}
    assert np.sign(windings[+1]) == -np.sign(windings[-1])
    assert signature_of(problem, paths[+1]) != signature_of(problem, paths[-1])
    # Any rotation of the whole scene (SO(3) acts on the pointing directions and the centre).
    element = np.asarray(SO3().exp(np.array([0.4, -1.2, 0.7])), dtype=float)
    moved = problem.transformed(element)
    for path in paths.values():
        assert signature_of(moved, [element[None] @ path[0]]) == signature_of(problem, path)
