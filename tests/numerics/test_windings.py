"""How one homotopy class differs from another, in words (issue 21, readable tables)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from lieswarm import Agent, Formation, FormationProblem
from lieswarm.groups import SE2, SO3
from lieswarm.numerics.windings import (
    class_difference,
    pair_windings,
    rotation_angles,
    rotation_classes,
    winding_classes,
)

# Windings of trajectories whose angles are known in closed form, measured by unwrapping
# atan2 on a fine sample: agreement to rounding.
EXACT = 1e-12

SAMPLES = 201
# c sits 10 above the origin; b moves on the circle of radius 3 about the origin, from (3, 0)
# to (-3, 0). From b's start to its goal the direction of c - b turns from atan2(10, -3) to
# atan2(10, 3), clockwise, on every path of b that stays in the disc (c is outside it).
B_TO_C = (np.arctan2(10.0, 3.0) - np.arctan2(10.0, -3.0)) / (2 * np.pi)


def team(b_angles: np.ndarray):
    """Three unicycles: a at rest at the origin, c at rest at (0, 10), b at angle ``b_angles``
    (M,) on the circle of radius 3; the problem and a solution-like record of the motion."""
    group = SE2()
    rest_a = np.array([0.0, 0.0, 0.0])
    rest_c = np.array([0.0, 10.0, 0.0])
    b_poses = np.stack([3 * np.cos(b_angles), 3 * np.sin(b_angles), b_angles + np.pi / 2], axis=1)
    agents = [
        Agent("a", group, rest_a, rest_a),
        Agent("b", group, b_poses[0], b_poses[-1]),
        Agent("c", group, rest_c, rest_c),
    ]
    problem = FormationProblem(agents, 10.0, Formation.complete(["a", "b", "c"], safety_distance=1.0))
    configurations = [
        np.stack([group.from_pose(rest_a)] * len(b_angles)),
        np.stack([group.from_pose(pose) for pose in b_poses]),
        np.stack([group.from_pose(rest_c)] * len(b_angles)),
    ]
    return problem, SimpleNamespace(agent_names=problem.names, configurations=configurations)


# b passes a on its left (through (0, 3)), on its right (through (0, -3)), or goes round a once
# more before ending on the left: b - a turns +1/2, -1/2 and +3/2 turns. a and c never move: 0.
LEFT = np.linspace(0.0, np.pi, SAMPLES)
RIGHT = np.linspace(0.0, -np.pi, SAMPLES)
LOOP = np.linspace(0.0, 3 * np.pi, SAMPLES)
BY_HAND = {
    "left": ({"a-b": 0.5, "a-c": 0.0, "b-c": B_TO_C}, {"a-b": 0, "a-c": 0, "b-c": 0}),
    # The boundary vectors of a-b are opposite: w0 = +1/2, and -1/2 is the class below it.
    "right": ({"a-b": -0.5, "a-c": 0.0, "b-c": B_TO_C}, {"a-b": -1, "a-c": 0, "b-c": 0}),
    "loop": ({"a-b": 1.5, "a-c": 0.0, "b-c": B_TO_C}, {"a-b": 1, "a-c": 0, "b-c": 0}),
}


@pytest.mark.parametrize("name, angles", [("left", LEFT), ("right", RIGHT), ("loop", LOOP)])
def test_the_windings_of_the_constructed_team_are_the_ones_computed_by_hand(name, angles):
    problem, motion = team(angles)
    windings, classes = BY_HAND[name]
    measured = pair_windings(problem, motion)
    assert measured.keys() == windings.keys()
    assert all(abs(measured[label] - windings[label]) < EXACT for label in windings)
    assert winding_classes(problem, motion) == classes


def test_passing_on_the_other_side_is_a_flip_and_going_round_once_more_a_turn():
    problem, left = team(LEFT)
    _, right = team(RIGHT)
    _, loop = team(LOOP)
    reference = pair_windings(problem, left)
    assert class_difference(pair_windings(problem, right), reference) == "1 pair flipped: a-b"
    assert class_difference(reference, pair_windings(problem, right)) == "1 pair flipped: a-b"
    assert class_difference(pair_windings(problem, loop), reference) == "a-b +1 turn"
    # From the right side to one more loop on the left: two turns of b - a, not a flip.
    assert class_difference(pair_windings(problem, loop), pair_windings(problem, right)) == "a-b +2 turns"
    assert class_difference(pair_windings(problem, right), pair_windings(problem, loop)) == "a-b -2 turns"
    assert class_difference(pair_windings(problem, left), reference) == "same class"


def swap(flipped: set[str], count: int = 10) -> dict[str, float]:
    """Windings of a circle swap of ``count`` agents: every pair passes left (+1/2) but those
    in ``flipped`` (-1/2)."""
    labels = [f"a{i}-a{j}" for i in range(1, count + 1) for j in range(i + 1, count + 1)]
    return {label: -0.5 if label in flipped else 0.5 for label in labels}


def test_flipped_pairs_are_counted_and_named_in_the_references_pair_order():
    reference = swap(set())
    changed = swap({"a4-a7", "a1-a4", "a2-a4"})
    assert class_difference(changed, reference) == "3 pairs flipped: a1-a4, a2-a4, a4-a7"


def test_a_long_list_names_the_first_pairs_and_counts_the_rest():
    reference = swap(set())
    changed = swap({f"a1-a{j}" for j in range(2, 11)} | {"a2-a3"})
    assert class_difference(changed, reference) == (
        "10 pairs flipped: a1-a2, a1-a3, a1-a4, a1-a5, a1-a6, a1-a7 and 4 more"
    )
    assert class_difference(changed, reference, limit=2) == "10 pairs flipped: a1-a2, a1-a3 and 8 more"
    # Exactly the limit: nothing is left to count.
    assert class_difference(swap({"a1-a2", "a1-a3"}), reference, limit=2) == "2 pairs flipped: a1-a2, a1-a3"


def test_flips_turns_and_undefined_windings_are_told_apart():
    reference = {"a-b": 0.5, "a-c": -0.25, "b-c": 0.1, "b-d": float("nan"), "c-d": 0.3}
    changed = {"a-b": -0.5, "a-c": 1.75, "b-c": -2.9, "b-d": 0.2, "c-d": 0.3}
    assert class_difference(changed, reference) == (
        "1 pair flipped: a-b; a-c +2 turns, b-c -3 turns; winding undefined in one: b-d"
    )
    assert class_difference({**reference, "b-d": float("nan")}, reference) == "same class"


def test_a_pair_whose_boundary_vectors_agree_loops_in_its_other_classes():
    # w0 = 0: the pass is w = 0 and w = -1 is a whole loop round the other agent, not a flip,
    # even when rounding puts the loop just inside one turn.
    assert class_difference({"a-b": -1.0 + 1e-12}, {"a-b": 1e-12}) == "a-b -1 turn"
    assert class_difference({"a-b": 1.0 - 1e-12}, {"a-b": -1e-12}) == "a-b +1 turn"
    # Not quite opposite boundary vectors: the two sides of the pass, a flip.
    assert class_difference({"a-b": -0.6}, {"a-b": 0.4}) == "1 pair flipped: a-b"


def test_windings_of_other_pairs_or_a_limit_below_one_are_refused():
    with pytest.raises(ValueError, match="windings: expected the pairs"):
        class_difference({"a-b": 0.5}, {"a-c": 0.5})
    with pytest.raises(ValueError, match="limit: expected at least 1"):
        class_difference({"a-b": 0.5}, {"a-b": 0.5}, limit=0)


# Rotation classes (issue 21): which way each agent's rotation reaches its goal.


def test_the_rotation_classes_of_the_constructed_team_are_the_ones_computed_by_hand():
    # b's heading is its angle on the circle + pi/2: from pi/2 it turns +pi (left), -pi (right)
    # or +3pi (loop). The boundary turn is pi (a half turn counts as +pi, as for the windings),
    # so the classes are 0, round(-2pi / 2pi) = -1 and round(2pi / 2pi) = +1; a and c never turn.
    for angles, turned in ((LEFT, 0), (RIGHT, -1), (LOOP, 1)):
        problem, motion = team(angles)
        assert rotation_classes(problem, motion.configurations) == {"a": 0, "b": turned, "c": 0}


def test_an_se2_agent_turning_once_more_round_is_in_the_next_rotation_class():
    problem, motion = team(LEFT)
    group = SE2()
    # a stays at the origin and turns its heading from 0 to 0.5 rad: directly (class 0), the
    # other way round (0.5 - 2pi: class -1), or once more round (0.5 + 2pi: class +1).
    for total, expected in ((0.5, 0), (0.5 - 2 * np.pi, -1), (0.5 + 2 * np.pi, 1), (0.5 - 4 * np.pi, -2)):
        headings = np.linspace(0.0, total, SAMPLES)
        motion.configurations[0] = np.stack([group.from_pose([0.0, 0.0, heading]) for heading in headings])
        assert rotation_classes(problem, motion.configurations)["a"] == expected


def test_an_so3_agent_the_long_way_round_has_the_other_rotation_class():
    group = SO3()
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    agents = [Agent(name, group, [1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]) for name in ("p", "q")]
    problem = FormationProblem(agents, 1.0, Formation.empty(["p", "q"]))
    # p turns 1 rad about the axis: the short way (lift ends at +q_goal), the long way (1 - 2pi:
    # the lift ends at -q_goal), or twice the long way (1 - 4pi: back at +q_goal). q stays put.
    for total, expected in ((1.0, 0), (1.0 - 2 * np.pi, 1), (1.0 + 2 * np.pi, 1), (1.0 - 4 * np.pi, 0)):
        rotations = np.stack([group.exp(axis * angle) for angle in np.linspace(0.0, total, SAMPLES)])
        still = np.stack([np.eye(3)] * SAMPLES)
        assert rotation_classes(problem, [rotations, still]) == {"p": expected, "q": 0}


def test_an_agent_turning_the_other_way_is_told_after_the_pairs():
    windings = {"a-b": 0.5, "a-c": 0.1}
    assert class_difference(windings, windings, rotations={"a": -1, "b": 0}, reference_rotations={"a": 0, "b": 0}) == (
        "a turns the other way"
    )
    both = class_difference(
        {"a-b": -0.5, "a-c": 0.1}, windings, rotations={"a": 1, "b": 2}, reference_rotations={"a": 0, "b": 0}
    )
    assert both == "1 pair flipped: a-b; a turns the other way; b +2 turns round"
    several = class_difference(windings, windings, rotations={"a": 1, "b": 1}, reference_rotations={"a": 0, "b": 0})
    assert several == "a, b turn the other way"
    # Without rotation classes, or with the same ones, only the pairs are told.
    assert class_difference(windings, windings, rotations={"a": 1}) == "same class"


def test_the_rotation_angle_is_the_turn_along_the_motion_the_long_way_included():
    group = SO3()
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    agents = [Agent("p", group, [1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0])]
    problem = FormationProblem(agents, 1.0, Formation.empty(["p"]))
    # 1 rad the short way, 2pi - 1 the long way (about the opposite axis): the angle of
    # q(0)^-1 q(T) in [0, 2pi], to the rounding of the quaternions (1e-12).
    for total in (1.0, 1.0 - 2 * np.pi):
        rotations = np.stack([group.exp(axis * angle) for angle in np.linspace(0.0, total, SAMPLES)])
        assert rotation_angles(problem, [rotations])["p"] == pytest.approx(abs(total), abs=1e-12)
    # SE(2): the unwrapped heading change of b (left: pi, loop: 3pi), and 0 for a, which never turns.
    for angles, turn in ((LEFT, np.pi), (LOOP, 3 * np.pi)):
        problem, motion = team(angles)
        assert rotation_angles(problem, motion.configurations) == pytest.approx({"a": 0.0, "b": turn, "c": 0.0})
