"""Initial guesses: the repair of warm starts that pass too close between coarse knots."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from lieswarm import Agent, Formation, FormationProblem
from lieswarm.groups import SE2, SE3, SO3
from lieswarm.guesses import (
    RELAXATION_FLOOR,
    Guess,
    PointMassRelaxation,
    agent_energies,
    detour_guess,
    flipped_guess,
    geodesic_guess,
    guess_margins,
    lift_positions,
    nudged_out_of_plane,
    positions_of,
    relaxed_guess,
    rerouted_guess,
    roundabout_guess,
    separate_paths,
    symmetry_plane,
    turned_guess,
)
from lieswarm.numerics.windings import rotation_classes
from lieswarm.testing import circle_swap, near_miss, se3_circle_swap, so3_pointer_pair


def test_pairs_closer_than_the_safety_distance_are_pushed_apart_on_their_own_side():
    problem = near_miss()
    times = np.linspace(0.0, problem.horizon, 41)
    paths = geodesic_guess(problem, times).configurations
    assert guess_margins(problem, paths)[:, 1:-1].min() < 0  # the straight lines collide
    repaired = separate_paths(problem, paths, times)
    assert repaired is not None
    before, after = positions_of(problem, paths), positions_of(problem, repaired)
    gaps = np.linalg.norm(after[1] - after[0], axis=1)
    assert gaps[1:-1].min() >= 1.0
    for old, new in zip(before, after, strict=True):
        np.testing.assert_array_equal(new[[0, -1]], old[[0, -1]])  # start and goal stay
    middle = len(times) // 2
    # a stays above b: the pair keeps the side it passed on.
    assert after[0][middle, 1] > after[1][middle, 1]
    # Configurations stay on the group: rotation blocks orthonormal.
    for path in repaired:
        rotations = path[:, :2, :2]
        np.testing.assert_allclose(
            rotations @ rotations.transpose(0, 2, 1), np.broadcast_to(np.eye(2), rotations.shape), atol=1e-12
        )


def test_only_movable_agents_move():
    problem = near_miss()
    times = np.linspace(0.0, problem.horizon, 41)
    paths = geodesic_guess(problem, times).configurations
    repaired = separate_paths(problem, paths, times, movable=[0])
    assert repaired is not None
    np.testing.assert_array_equal(repaired[1], paths[1])
    gaps = np.linalg.norm(np.diff(np.stack(positions_of(problem, repaired)), axis=0)[0], axis=1)
    assert gaps[1:-1].min() >= 1.0


def test_coincident_paths_cannot_be_separated():
    # No relative direction to push along: the repair says it failed instead of guessing.
    agents = [
        Agent("a", SE2(), np.array([-3.0, 0.0, 0.0]), np.array([3.0, 0.0, 0.0])),
        Agent("b", SE2(), np.array([-3.0, 0.0, 0.0]), np.array([3.0, 0.0, 0.0])),
    ]
    problem = FormationProblem(agents, 6.0, Formation.complete(["a", "b"], safety_distance=1.0))
    times = np.linspace(0.0, problem.horizon, 21)
    assert separate_paths(problem, geodesic_guess(problem, times).configurations, times) is None


def test_se3_pairs_are_pushed_apart_and_stay_rigid_motions():
    # Two rigid bodies flying head-on along parallel lines 0.4 apart: the same repair in 3-D.
    start_a, goal_a = np.eye(4), np.eye(4)
    start_a[:3, 3], goal_a[:3, 3] = [-3.0, 0.2, 0.0], [3.0, 0.2, 0.0]
    turn = np.diag([-1.0, -1.0, 1.0, 1.0])
    start_b, goal_b = turn.copy(), turn.copy()
    start_b[:3, 3], goal_b[:3, 3] = [3.0, -0.2, 0.0], [-3.0, -0.2, 0.0]
    agents = [Agent("a", SE3(), start_a, goal_a), Agent("b", SE3(), start_b, goal_b)]
    problem = FormationProblem(agents, 6.0, Formation.complete(["a", "b"], safety_distance=1.0))
    times = np.linspace(0.0, problem.horizon, 31)
    paths = geodesic_guess(problem, times).configurations
    repaired = separate_paths(problem, paths, times)
    assert repaired is not None
    after = positions_of(problem, repaired)
    assert np.linalg.norm(after[1] - after[0], axis=1)[1:-1].min() >= 1.0
    for path in repaired:
        rotations = path[:, :3, :3]
        np.testing.assert_allclose(
            rotations @ rotations.transpose(0, 2, 1), np.broadcast_to(np.eye(3), rotations.shape), atol=1e-12
        )
        np.testing.assert_allclose(np.linalg.det(rotations), 1.0, atol=1e-12)


def _sideways_agent(group):
    if group.name == "SE2":
        return Agent("side", group, np.array([0.0, 0.0, 0.0]), np.array([0.0, 2.0, 0.0]))
    start = np.eye(4)
    goal = np.eye(4)
    goal[:3, 3] = [0.0, 2.0, 0.0]
    return Agent("side", group, start, goal)


def test_a_sideways_step_gets_a_path_in_the_actuated_directions():
    # The geodesic of a sideways step is a pure lateral translation: its controls projected on
    # the unicycle's actuated directions vanish. The drive path turns, drives, turns back: every
    # step between knots lies in the actuated subspace (turn rate, forward speed).
    for group in (SE2(), SE3()):
        agent = _sideways_agent(group)
        problem = FormationProblem([agent], 5.0, Formation.empty(["side"]))
        times = np.linspace(0.0, 5.0, 41)
        path = geodesic_guess(problem, times).configurations[0]
        np.testing.assert_array_equal(path[[0, -1]], np.stack([agent.start, agent.goal]))
        unactuated = [a for a in range(group.dimension) if a not in agent.actuated]
        steps = np.array([group.log(group.between(path[k], path[k + 1])) for k in range(len(times) - 1)])
        assert np.abs(steps[:, unactuated]).max() < 1e-12
        assert np.abs(steps[:, list(agent.actuated)]).max() > 0.1


def test_geodesics_that_the_agent_can_drive_are_kept():
    agent = Agent("ahead", SE2(), np.array([0.0, 0.0, 0.0]), np.array([4.0, 0.5, 0.2]))
    problem = FormationProblem([agent], 5.0, Formation.empty(["ahead"]))
    times = np.linspace(0.0, 5.0, 11)
    twist = SE2().log(SE2().between(agent.start, agent.goal))
    path = geodesic_guess(problem, times).configurations[0]
    np.testing.assert_allclose(SE2().log(SE2().between(path[0], path[1])), twist / 10, atol=1e-12)


def test_pointing_directions_on_so3_are_pushed_apart_on_the_sphere():
    # Two instruments sweep their pointing directions past each other 0.1 rad apart: the
    # pushes must be measured on the unit sphere (a push along the chord then renormalised
    # would undo itself), and the result must stay on SO(3).
    from lieswarm.groups import SO3

    group = SO3()
    tilt = group.exp(np.array([0.0, 0.1, 0.0]))
    agents = [
        Agent("a", group, np.eye(3), group.exp(np.array([0.0, 0.0, 1.7]))),
        Agent("b", group, group.exp(np.array([0.0, 0.0, 1.7])) @ tilt, tilt),
    ]
    problem = FormationProblem(agents, 4.0, Formation.complete(["a", "b"], safety_distance=0.6))
    times = np.linspace(0.0, 4.0, 41)
    paths = geodesic_guess(problem, times).configurations
    assert guess_margins(problem, paths)[:, 1:-1].min() < 0
    repaired = separate_paths(problem, paths, times)
    assert repaired is not None and guess_margins(problem, repaired)[:, 1:-1].min() > 0
    for old, new in zip(paths, repaired, strict=True):
        np.testing.assert_array_equal(new[[0, -1]], old[[0, -1]])
        np.testing.assert_allclose(new @ new.transpose(0, 2, 1), np.broadcast_to(np.eye(3), new.shape), atol=1e-12)


def _swap_on_circle(group, count: int, radius: float):
    """``count`` agents equally spaced on a circle, each going to the antipode (all meet at the centre)."""
    from lieswarm.groups import SE3

    agents = []
    for index in range(count):
        angle = 2 * np.pi * index / count
        start, goal = (
            radius * np.array([np.cos(angle), np.sin(angle)]),
            -radius * np.array([np.cos(angle), np.sin(angle)]),
        )
        if group == "SE3":
            heading = np.array([np.cos((angle + np.pi) / 2), 0.0, 0.0, np.sin((angle + np.pi) / 2)])
            agents.append(
                Agent(
                    f"a{index}", SE3(), np.concatenate([start, [0.0], heading]), np.concatenate([goal, [0.0], heading])
                )
            )
        else:
            agents.append(
                Agent(f"a{index}", SE2(), np.array([*start, angle + np.pi]), np.array([*goal, angle + np.pi]))
            )
    return FormationProblem(agents, 10.0, Formation.complete([agent.name for agent in agents], safety_distance=1.0))


@pytest.mark.slow
def test_detours_that_lack_knots_on_a_coarse_grid_are_planned_on_a_finer_one():
    # Five agents crossing the centre together: on 12 intervals the last agent planned cannot
    # weave past the others with moves of half a safety distance per knot, and used to keep
    # its geodesic (coincident with the first agent at the centre). Planned on a finer grid
    # and taken at the 13 knots, every pass-left/pass-right pattern gives a guess inside the
    # barriers' domain.
    from lieswarm.explore import side_patterns
    from lieswarm.guesses import conflicting_pairs, detour_guess

    problem = _swap_on_circle("SE2", 5, 3.0)
    times = np.linspace(0.0, problem.horizon, 13)
    patterns = side_patterns(conflicting_pairs(problem, times), 8, np.random.default_rng(0))
    for pattern in patterns:
        guess = detour_guess(problem, times, pair_sides=pattern)
        assert guess_margins(problem, guess.configurations)[:, 1:-1].min() > 0
        assert len(guess.configurations[0]) == len(times)


def test_pass_left_and_pass_right_give_the_two_winding_classes_in_3d():
    # SE(3) bodies crossing in the x-y plane: the requested side of the pair (measured in its
    # winding plane, lieswarm.numerics.windings.winding_plane) decides the class, as in 2-D.
    from lieswarm.guesses import detour_guess
    from lieswarm.numerics.windings import signature_of

    problem = _swap_on_circle("SE3", 2, 3.0)
    times = np.linspace(0.0, problem.horizon, 31)
    classes = set()
    for side in (+1, -1):
        guess = detour_guess(problem, times, pair_sides={(0, 1): side})
        assert guess_margins(problem, guess.configurations)[:, 1:-1].min() > 0
        classes.add(signature_of(problem, guess.configurations))
    assert len(classes) == 2


@pytest.mark.parametrize("case", ["unicycles", "bodies"])
def test_a_flipped_pair_passes_on_the_other_side_and_back(case):
    # The polish's move (lieswarm.explore.search): one pair of a motion passes the other way, the rest
    # of the motion stays. Flipping twice comes back to the first class.
    from lieswarm.numerics.windings import signature_of

    problem = near_miss(0.2) if case == "unicycles" else _head_on_bodies(0.3)
    times = np.linspace(0.0, problem.horizon, 31)
    base = detour_guess(problem, times, pair_sides={(0, 1): 1})
    once = flipped_guess(problem, times, base, (0, 1), 1.0)
    twice = flipped_guess(problem, times, once, (0, 1), 1.0)
    # The pairs' part of the class key: the flip re-lifts the headings from the moved paths, and
    # the twice-bent path's tangent may turn the unicycle once round (its rotation class).
    pairs = len(problem.distance_pairs)
    classes = [signature_of(problem, guess.configurations)[:pairs] for guess in (base, once, twice)]
    assert classes[0] != classes[1] and classes[2] == classes[0]
    for guess in (once, twice):
        # A lone pair's flip keeps it apart: half the bump's height is reached where the pair's
        # motion along its relative velocity has covered 1.5 d.
        assert guess_margins(problem, guess.configurations)[:, 1:-1].min() > 0
        for old, new in zip(base.configurations, guess.configurations, strict=True):
            np.testing.assert_array_equal(new[[0, -1]], old[[0, -1]])
            if case == "bodies":
                np.testing.assert_allclose(
                    new[:, :3, :3].swapaxes(1, 2) @ new[:, :3, :3], np.broadcast_to(np.eye(3), (31, 3, 3)), atol=1e-12
                )


def test_a_flip_moves_only_its_pair_and_needs_positions():
    problem = _swap_on_circle("SE2", 3, 3.0)
    times = np.linspace(0.0, problem.horizon, 31)
    base = detour_guess(problem, times)
    flipped = flipped_guess(problem, times, base, (0, 1), 1.0)
    np.testing.assert_array_equal(flipped.configurations[2], base.configurations[2])
    assert not np.array_equal(flipped.configurations[0], base.configurations[0])
    assert flipped.description.endswith("a0-a1 flipped")
    from lieswarm.groups import SO3

    pointing = FormationProblem(
        [
            Agent(name, SO3(), np.eye(3), SO3().exp(np.array([0.0, 0.0, angle])))
            for name, angle in (("p", 1.0), ("q", -1.0))
        ],
        2.0,
        Formation.complete(["p", "q"], safety_distance=0.3),
    )
    pointing_times = np.linspace(0.0, 2.0, 11)
    assert flipped_guess(pointing, pointing_times, geodesic_guess(pointing, pointing_times), (0, 1), 0.3) is None


def _past_a_parked_pair() -> tuple[FormationProblem, np.ndarray, object]:
    """Agent a drives past b and c, parked 1.2 apart across its line, on a detour above both."""
    agents = [
        Agent("a", SE2(), np.array([-5.0, 0.6, 0.0]), np.array([5.0, 0.6, 0.0])),
        Agent("b", SE2(), np.zeros(3), np.zeros(3)),
        Agent("c", SE2(), np.array([0.0, 1.2, 0.0]), np.array([0.0, 1.2, 0.0])),
    ]
    problem = FormationProblem(agents, 4.0, Formation.complete(["a", "b", "c"], safety_distance=1.0))
    times = np.linspace(0.0, 4.0, 41)
    base = geodesic_guess(problem, times)
    path = base.configurations[0]
    lifted = path[:, :2, 2] + np.outer(np.sin(np.pi * times / 4.0) ** 2, [0.0, 2.5])
    base.configurations[0] = lift_positions(SE2(), path, lifted, times)
    return problem, times, base


def test_a_mirrored_agent_passes_a_whole_group_on_the_other_side():
    # The polish's agent move (lieswarm.explore.search): one agent's detour reflected through its
    # straight path changes its side with both parked agents at once, which one pair flip
    # cannot do; b and c keep theirs. Mirroring twice gives the base back.
    from lieswarm.numerics.windings import signature_of

    problem, times, base = _past_a_parked_pair()
    assert guess_margins(problem, base.configurations)[:, 1:-1].min() > 0
    mirrored = rerouted_guess(problem, times, base, 0, mirror=True)
    assert guess_margins(problem, mirrored.configurations)[:, 1:-1].min() > 0
    before, after = signature_of(problem, base.configurations), signature_of(problem, mirrored.configurations)
    # Pairs in formation order: a-b, a-c, b-c (classes count whole turns against the short way
    # from start to goal, so passing the other side changes a class by one).
    assert abs(after[0] - before[0]) == 1 and abs(after[1] - before[1]) == 1 and after[2] == before[2]
    assert mirrored.description.endswith("a mirrored")
    for old, new in zip(base.configurations[1:], mirrored.configurations[1:], strict=True):
        np.testing.assert_array_equal(new, old)
    np.testing.assert_array_equal(mirrored.configurations[0][[0, -1]], base.configurations[0][[0, -1]])
    back = rerouted_guess(problem, times, mirrored, 0, mirror=True)
    # Lifting keeps the attitude's offset from the tangent: positions come back exactly (up to
    # rounding), attitudes to rounding of the tangent's angle.
    np.testing.assert_allclose(back.configurations[0], base.configurations[0], atol=1e-12)


def _headings_follow_the_tangent(path: np.ndarray, times: np.ndarray) -> None:
    rotations = path[:, :2, :2]
    np.testing.assert_allclose(
        rotations @ rotations.transpose(0, 2, 1), np.broadcast_to(np.eye(2), rotations.shape), atol=1e-12
    )
    velocity = np.gradient(path[:, :2, 2], times, axis=0)[1:-1]
    heading = rotations[1:-1, :, 0]  # the body's forward axis
    # The base's headings are tangent to its path, and lifting keeps that offset (zero).
    np.testing.assert_allclose(heading, velocity / np.linalg.norm(velocity, axis=1, keepdims=True), atol=1e-9)


def test_a_straightened_agent_is_on_its_straight_path_and_parked_agents_are_not_moved():
    problem, times, base = _past_a_parked_pair()
    straightened = rerouted_guess(problem, times, base, 0)
    straight = geodesic_guess(problem, times).configurations[0]
    np.testing.assert_allclose(positions_of(problem, straightened.configurations)[0], straight[:, :2, 2], atol=1e-12)
    _headings_follow_the_tangent(straightened.configurations[0], times)
    _headings_follow_the_tangent(rerouted_guess(problem, times, base, 0, mirror=True).configurations[0], times)
    # It drives through b and c: outside the domain, for the caller to relax.
    assert guess_margins(problem, straightened.configurations)[:, 1:-1].min() < 0
    # b and c are parked (start = goal): neither move applies, even once c has moved aside.
    aside = Guess(list(base.configurations), "aside")
    shifted = aside.configurations[2][:, :2, 2] + np.outer(np.sin(np.pi * times / 4.0) ** 2, [1.0, 0.0])
    aside.configurations[2] = lift_positions(SE2(), aside.configurations[2], shifted, times)
    for guess, agent in ((base, 1), (aside, 2)):
        assert rerouted_guess(problem, times, guess, agent) is None
        assert rerouted_guess(problem, times, guess, agent, mirror=True) is None


def test_a_sideways_step_is_straightened_onto_its_turn_drive_turn_path():
    # A unicycle whose goal is beside it: its straight path is geodesic_guess's (turn, drive,
    # turn), not the group geodesic, which slides sideways.
    agents = [
        Agent("a", SE2(), np.array([0.0, 0.0, 0.0]), np.array([0.0, 3.0, 0.0])),
        Agent("b", SE2(), np.array([-2.0, 1.5, 0.0]), np.array([2.0, 1.5, 0.0])),
    ]
    problem = FormationProblem(agents, 4.0, Formation.complete(["a", "b"], safety_distance=0.5))
    times = np.linspace(0.0, 4.0, 41)
    straight = geodesic_guess(problem, times)
    detoured = Guess(list(straight.configurations), "detour")
    moved = straight.configurations[0][:, :2, 2] + np.outer(np.sin(np.pi * times / 4.0) ** 2, [1.5, 0.0])
    detoured.configurations[0] = lift_positions(SE2(), straight.configurations[0], moved, times)
    straightened = rerouted_guess(problem, times, detoured, 0)
    np.testing.assert_allclose(
        straightened.configurations[0][:, :2, 2], straight.configurations[0][:, :2, 2], atol=1e-12
    )
    mirrored = rerouted_guess(problem, times, detoured, 0, mirror=True)
    np.testing.assert_allclose(
        mirrored.configurations[0][:, :2, 2], 2 * straight.configurations[0][:, :2, 2] - moved, atol=1e-12
    )


def test_a_mirrored_body_stays_on_se3():
    problem = _head_on_bodies(0.3)
    times = np.linspace(0.0, problem.horizon, 31)
    base = detour_guess(problem, times, pair_sides={(0, 1): 1})
    straight = geodesic_guess(problem, times).configurations[0][:, :3, 3]
    mirrored = rerouted_guess(problem, times, base, 0, mirror=True)
    path = mirrored.configurations[0]
    np.testing.assert_allclose(path[:, :3, 3], 2 * straight - base.configurations[0][:, :3, 3], atol=1e-12)
    rotations = path[:, :3, :3]
    np.testing.assert_allclose(
        rotations.swapaxes(1, 2) @ rotations, np.broadcast_to(np.eye(3), rotations.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(rotations), 1.0, atol=1e-12)
    np.testing.assert_array_equal(path[[0, -1]], base.configurations[0][[0, -1]])
    np.testing.assert_array_equal(mirrored.configurations[1], base.configurations[1])
    from lieswarm.groups import SO3

    pointing = FormationProblem(
        [
            Agent(name, SO3(), np.eye(3), SO3().exp(np.array([0.0, 0.0, angle])))
            for name, angle in (("p", 1.0), ("q", -1.0))
        ],
        2.0,
        Formation.complete(["p", "q"], safety_distance=0.3),
    )
    pointing_times = np.linspace(0.0, 2.0, 11)
    assert rerouted_guess(pointing, pointing_times, geodesic_guess(pointing, pointing_times), 0) is None


# --- the point-mass relaxation ------------------------------------------------------------------
def _swap(count: int) -> FormationProblem:
    """``count`` agents on a circle of radius max(3, 0.6 count) going to the antipodes."""
    return circle_swap(count)


def _head_on_bodies(offset: float) -> FormationProblem:
    """Two SE(3) bodies driving head-on along parallel lines ``offset`` apart (d = 1)."""

    def body(name, start, goal):
        return Agent(name, SE3(), SE3().exp(np.r_[0.0, 0.0, 0.0, start]), SE3().exp(np.r_[0.0, 0.0, 0.0, goal]))

    return FormationProblem(
        [body("a", [-3.0, 0.0, 0.0], [3.0, 0.0, 0.0]), body("b", [3.0, 0.0, offset], [-3.0, 0.0, offset])],
        4.0,
        Formation.complete(["a", "b"], safety_distance=1.0),
    )


@pytest.mark.parametrize("case", ["swap", "near miss", "bodies"])
def test_the_relaxation_gradient_matches_central_differences(case):
    rng = np.random.default_rng(3)
    if case == "swap":
        problem = _swap(6)
        times = np.linspace(0.0, problem.horizon, 31)
        base = roundabout_guess(problem, times, 1, 0.9)
    else:
        # Straight lines 0.2 (0.1) apart: pair-knots far below the floor, where the Taylor
        # continuation acts.
        problem = near_miss(offset=0.1) if case == "near miss" else _head_on_bodies(0.1)
        times = np.linspace(0.0, problem.horizon, 21)
        base = geodesic_guess(problem, times)
        assert guess_margins(problem, base.configurations).min() < RELAXATION_FLOOR
    relaxation = PointMassRelaxation.of(problem, times, base)
    x = relaxation.initial + 0.05 * rng.standard_normal(relaxation.initial.size)
    _, gradient = relaxation.value_and_gradient(x)
    step = 1e-6
    for index in rng.choice(x.size, min(40, x.size), replace=False):
        shift = np.zeros_like(x)
        shift[index] = step
        difference = (relaxation.value_and_gradient(x + shift)[0] - relaxation.value_and_gradient(x - shift)[0]) / (
            2 * step
        )
        # Central differences: an O(step^2) truncation and rounding of about 1e-16 |value| / step,
        # both below 1e-7 here; 1e-6 leaves room.
        assert abs(difference - gradient[index]) <= 1e-6 * max(1.0, abs(gradient[index]))


def test_the_relaxation_below_the_floor_is_the_barriers_taylor_polynomial():
    problem = near_miss(offset=0.1)
    times = np.linspace(0.0, problem.horizon, 21)
    base = geodesic_guess(problem, times)
    relaxation = PointMassRelaxation.of(problem, times, base)
    value, gradient = relaxation.value_and_gradient(relaxation.initial)
    assert np.isfinite(value) and np.all(np.isfinite(gradient))
    # At the base positions the fitted kinetic term is the agents' own discrete energy; the
    # barrier is σ/(2φ) above the floor c = 0.05 d² and its second-order Taylor polynomial about
    # c below it (the straight lines pass 0.2 apart: φ = 0.04 - 1 at the middle knot).
    h = times[1] - times[0]
    sigma = problem.interactions[0].potential.sigma
    floor = RELAXATION_FLOOR * problem.interactions[0].potential.safety_distance ** 2
    phi = guess_margins(problem, base.configurations)[0]
    below = phi - floor
    taylor = sigma / (2 * floor) - sigma / (2 * floor**2) * below + 0.5 * (sigma / floor**3) * below**2
    barrier = np.where(phi >= floor, sigma / (2 * np.maximum(phi, floor)), taylor)
    weights = np.full(len(times), h)
    weights[[0, -1]] *= 0.5
    expected = agent_energies(problem, base.configurations, h).sum() + (weights * barrier).sum()
    assert phi.min() < floor
    assert value == pytest.approx(expected, rel=1e-12)


def test_a_crowded_swap_relaxes_into_a_cheaper_guess_inside_the_domain():
    from lieswarm.solvers.direct import guess_cost

    problem = _swap(16)
    times = np.linspace(0.0, problem.horizon, 41)
    base = roundabout_guess(problem, times, 1, 0.7)
    relaxed = relaxed_guess(problem, times, base)
    assert relaxed is not None and relaxed.description == "relaxed roundabout(+)"
    # The roundabout keeps everyone on a wide ring; the optimum is a tight vortex: the relaxed
    # guess must be far cheaper (measured: 412 against 795), not only a little.
    assert guess_cost(problem, relaxed.configurations) < 0.7 * guess_cost(problem, base.configurations)
    assert guess_margins(problem, relaxed.configurations)[:, 1:-1].min() > 0
    for old, new in zip(base.configurations, relaxed.configurations, strict=True):
        np.testing.assert_array_equal(new[[0, -1]], old[[0, -1]])
        rotations = new[:, :2, :2]
        np.testing.assert_allclose(
            rotations @ rotations.transpose(0, 2, 1), np.broadcast_to(np.eye(2), rotations.shape), atol=1e-12
        )
    # Attitudes turn with the new tangents, so the guess nearly rolls without slipping: the
    # sideways motion per agent is at most 1.1 % of its forward motion (the roundabout's own
    # 0.4 %), against 36 % if the attitudes kept the roundabout's headings; 5 % tells them apart.
    h = times[1] - times[0]
    for path in relaxed.configurations:
        twists = np.array([SE2().log(np.linalg.inv(a) @ b) for a, b in itertools.pairwise(path)]) / h
        assert np.abs(twists[:, 2]).sum() < 0.05 * np.abs(twists[:, 1]).sum()


def test_far_apart_agents_relax_onto_straight_lines():
    agents = [
        Agent("a", SE2(), np.array([0.0, 0.0, 0.0]), np.array([6.0, 0.0, 0.0])),
        Agent("b", SE2(), np.array([0.0, 30.0, 0.0]), np.array([6.0, 30.0, 0.0])),
    ]
    problem = FormationProblem(agents, 3.0, Formation.complete(["a", "b"], safety_distance=1.0))
    times = np.linspace(0.0, problem.horizon, 31)
    bent = roundabout_guess(problem, times, 1, 0.8)
    relaxed = relaxed_guess(problem, times, bent)
    straight = positions_of(problem, geodesic_guess(problem, times).configurations)
    # The barrier's pull at 30 d is σ/(2φ²)·2|Δp| ~ 1e-6: the minimum is the uniform straight
    # line, reached up to where L-BFGS stops (a relative decrease of 2.2e-9: 3e-4 measured).
    for position, line in zip(positions_of(problem, relaxed.configurations), straight, strict=True):
        np.testing.assert_allclose(position, line, atol=1e-3)


def test_the_relaxation_applies_only_to_collision_barriers_on_one_affine_group():
    from dataclasses import dataclass

    from helpers import spring_class
    from lieswarm.groups import SO3
    from lieswarm.model.potentials import CollisionBarrier

    @dataclass(frozen=True)
    class SofterBarrier(CollisionBarrier):
        """A subclass may change the formula the relaxation relies on."""

        def value(self, g_i, g_j, group_i, group_j):
            return 0.5 * super().value(g_i, g_j, group_i, group_j)

    times = np.linspace(0.0, 6.0, 21)
    plain = near_miss()
    assert PointMassRelaxation.of(plain, times, geodesic_guess(plain, times)) is not None

    def with_edge(potentials):
        return FormationProblem(plain.agents, plain.horizon, Formation.from_edges(["a", "b"], [("a", "b", potentials)]))

    mixed = FormationProblem(
        [plain.agents[0], Agent("c", SE3(), np.eye(4), SE3().exp(np.array([0, 0, 0, 1.0, 2.0, 0.0])))],
        6.0,
        Formation.complete(["a", "c"], safety_distance=1.0),
    )
    pointing = FormationProblem(
        [
            Agent("p", SO3(), np.eye(3), SO3().exp(np.array([0, 0, 1.0]))),
            Agent("q", SO3(), SO3().exp(np.array([0, 1.0, 0])), np.eye(3)),
        ],
        6.0,
        Formation.complete(["p", "q"], safety_distance=0.2),
    )
    alone = FormationProblem(plain.agents, plain.horizon, Formation.empty(["a", "b"]))
    for problem in (
        with_edge([CollisionBarrier(1.0), spring_class()(1.0)]),
        with_edge([SofterBarrier(1.0)]),
        mixed,
        pointing,
        alone,
    ):
        assert PointMassRelaxation.of(problem, times, geodesic_guess(problem, times)) is None
        assert relaxed_guess(problem, times, geodesic_guess(problem, times)) is None


def test_the_relaxation_needs_a_uniform_grid():
    problem = near_miss()
    times = np.linspace(0.0, 6.0, 21) ** 2 / 6.0
    with pytest.raises(ValueError, match="times: expected a uniform grid"):
        relaxed_guess(problem, times, geodesic_guess(problem, times))


def test_rigid_bodies_on_se3_relax_too():
    from lieswarm.solvers.direct import guess_cost

    problem = _head_on_bodies(0.1)
    times = np.linspace(0.0, problem.horizon, 41)
    base = detour_guess(problem, times)
    relaxed = relaxed_guess(problem, times, base)
    assert relaxed is not None
    assert guess_cost(problem, relaxed.configurations) < guess_cost(problem, base.configurations)
    for path in relaxed.configurations:
        rotations = path[:, :3, :3]
        np.testing.assert_allclose(
            rotations @ rotations.transpose(0, 2, 1), np.broadcast_to(np.eye(3), rotations.shape), atol=1e-10
        )


def test_an_agent_turning_on_the_spot_stays_put_and_does_not_stall_the_others():
    # A sweep's case: an agent far from everyone turns 90° while creeping 1e-3 forward. Its
    # fitted mass (turning energy over a tiny |Δp|²) was 4e6 and L-BFGS stalled for the team.
    def team(creep):
        swap = _swap(6)
        turner = Agent("t", SE2(), np.array([30.0, 30.0, 0.0]), np.array([30.0 + creep, 30.0, np.pi / 2]))
        agents = [*swap.agents, turner]
        return FormationProblem(
            agents, swap.horizon, Formation.complete([agent.name for agent in agents], safety_distance=1.0)
        )

    times = np.linspace(0.0, 10.0, 41)
    creeping, still = team(1e-3), team(0.0)
    base = detour_guess(creeping, times)
    relaxed = relaxed_guess(creeping, times, base)
    np.testing.assert_array_equal(relaxed.configurations[-1], base.configurations[-1])
    reference = relaxed_guess(still, times, detour_guess(still, times))
    # The others relax as if the turner stood still: the same positions up to where L-BFGS stops
    # (a relative decrease of 2.2e-9 leaves positions uncertain by about 1e-3 here; a stalled
    # relaxation left the team 10 % dearer).
    for mine, theirs in zip(
        positions_of(creeping, relaxed.configurations)[:-1],
        positions_of(still, reference.configurations)[:-1],
        strict=True,
    ):
        np.testing.assert_allclose(mine, theirs, atol=1e-2)


def test_the_relaxation_runs_on_one_blas_thread_and_restores_the_count():
    # OpenBLAS's threads wait for a core that another process keeps busy: L-BFGS-B on a few
    # hundred variables ran 30 times slower with two threads than with one on a loaded 2-core
    # machine (lieswarm.numerics.blas). The count is set for the calling thread and restored after.
    import scipy

    from lieswarm.numerics import blas as _blas

    setters = _blas._thread_setters()
    blas = scipy.show_config(mode="dicts")["Build Dependencies"]["blas"]
    version = tuple(int(part) for part in blas["version"].split(".")[:3])
    if blas["name"] == "scipy-openblas" and version >= (0, 3, 27):
        # scipy's wheels bundle such an OpenBLAS: it must be found.
        assert setters
    else:
        # Another BLAS, or an OpenBLAS without the thread-local setter: the block runs as is.
        with _blas.one_blas_thread() as count:
            assert count == len(setters)

    def current(setter):
        count = setter(1)
        setter(count)
        return count

    before = [current(setter) for setter in setters]
    with _blas.one_blas_thread() as count:
        assert count == len(setters)
        assert [current(setter) for setter in setters] == [1] * len(setters)
    assert [current(setter) for setter in setters] == before


def test_the_roundabout_of_a_team_with_pointing_agents_turns_only_the_planar_ones():
    # SE(2) unicycles and SO(3) pointing agents with no barrier between the kinds: the roundabout
    # used to average 2-D and 3-D positions together and crash (explore() on such a team).
    from lieswarm.groups import SO3

    unicycles = _swap_on_circle("SE2", 3, 3.0).agents
    pointers = [
        Agent(name, SO3(), np.eye(3), SO3().exp(np.array([0.0, 0.0, angle])))
        for name, angle in (("p", 1.0), ("q", -1.0))
    ]
    names = [agent.name for agent in unicycles]
    edges = [(names[i], names[j]) for i in range(3) for j in range(i + 1, 3)] + [("p", "q")]
    problem = FormationProblem(
        [*unicycles, *pointers], 10.0, Formation.from_edges([*names, "p", "q"], edges, safety_distance=0.5)
    )
    times = np.linspace(0.0, problem.horizon, 21)
    geodesics = geodesic_guess(problem, times).configurations
    turned = roundabout_guess(problem, times).configurations
    for index in (3, 4):
        np.testing.assert_array_equal(turned[index], geodesics[index])
    assert all(not np.allclose(turned[index], geodesics[index]) for index in range(3))


def test_a_team_in_one_plane_has_that_symmetry_plane_whichever_way_it_is_turned():
    flat = se3_circle_swap(4)
    normal, offset, axes = symmetry_plane(flat)
    assert abs(normal[2]) == pytest.approx(1.0) and offset == pytest.approx(0.0, abs=1e-12)
    assert axes == [2, 2, 2, 2]
    # The same team carried by one rigid motion (tilted 0.7 rad about x, lifted): the plane turns with it.
    turn = np.eye(4)
    turn[:3, :3] = SE3().exp(np.array([0.7, 0.0, 0.0, 0.0, 0.0, 0.0]))[:3, :3]
    turn[:3, 3] = [1.0, -2.0, 5.0]
    agents = [dataclasses.replace(a, start=turn @ a.start, goal=turn @ a.goal) for a in flat.agents]
    tilted = FormationProblem(agents, flat.horizon, flat.formation)
    normal, offset, _ = symmetry_plane(tilted)
    assert abs(normal @ turn[:3, 2]) == pytest.approx(1.0)
    assert offset == pytest.approx(normal @ turn[:3, 3])
    # A body pitched out of the plane, or a goal lifted off it, breaks the symmetry.
    pitched = flat.agents[0].start @ SE3().from_pose([0.0, 0.0, 0.0, np.cos(0.1), 0.0, np.sin(0.1), 0.0])
    lifted = flat.agents[0].goal.copy()
    lifted[2, 3] = 0.3
    for changed in ({"start": pitched}, {"goal": lifted}):
        agents = [dataclasses.replace(flat.agents[0], **changed), *flat.agents[1:]]
        assert symmetry_plane(FormationProblem(agents, flat.horizon, flat.formation)) is None


def test_a_planar_guess_is_nudged_off_its_plane_without_bringing_any_pair_closer():
    problem = se3_circle_swap(6)
    times = np.linspace(0.0, problem.horizon, 21)
    planar = geodesic_guess(problem, times).configurations
    nudged = nudged_out_of_plane(problem, range(6), planar, times)
    heights = np.array([path[:, 2, 3] for path in nudged])
    assert np.all(heights[:, [0, -1]] == 0.0)
    # 0.1 d at mid-horizon, alternating sides (OUT_OF_PLANE_NUDGE)
    assert heights[:, 10] == pytest.approx([0.1, -0.1, 0.1, -0.1, 0.1, -0.1])
    before, after = guess_margins(problem, planar), guess_margins(problem, nudged)
    assert np.all(after >= before - 1e-12)
    # Motions already off the plane, and teams that are not planar, are left alone.
    assert nudged_out_of_plane(problem, range(6), nudged, times) is None
    unicycles = circle_swap(3)
    assert nudged_out_of_plane(unicycles, range(3), geodesic_guess(unicycles, times).configurations, times) is None


def test_a_real_interrupt_during_the_relaxation_stops_it(monkeypatch):
    # SIGINT sent to this process at the third evaluation of the relaxation's objective (inside
    # scipy's L-BFGS-B): KeyboardInterrupt comes out of relaxed_guess, not a half-relaxed guess.
    import os
    import signal

    from lieswarm import runtime
    from lieswarm.guesses.relaxation import PointMassRelaxation

    original = PointMassRelaxation.value_and_gradient
    calls = []

    def interrupted(self, x):
        calls.append(1)
        if len(calls) == 3:
            os.kill(os.getpid(), signal.SIGINT)
        return original(self, x)

    monkeypatch.setattr(PointMassRelaxation, "value_and_gradient", interrupted)
    problem = _swap(16)
    times = np.linspace(0.0, problem.horizon, 41)
    base = roundabout_guess(problem, times, 1, 0.7)
    with runtime.handling_signals(signal.SIGINT), pytest.raises(KeyboardInterrupt):
        relaxed_guess(problem, times, base)
    assert len(calls) == 3


@pytest.mark.parametrize("case", ["unicycles", "bodies", "pointers"])
def test_an_agent_turned_the_other_way_is_in_the_next_rotation_class_with_the_same_ends(case):
    # The move "agent i turns the other way" (issue 21): a whole extra turn in its body frame.
    problem = {"unicycles": circle_swap(3), "bodies": se3_circle_swap(2), "pointers": so3_pointer_pair()}[case]
    times = np.linspace(0.0, problem.horizon, 31)
    base = geodesic_guess(problem, times)
    if case == "bodies":
        # The swap's bodies keep their attitude (no axis to turn about): body 1 yaws by 1 rad.
        yaw = [
            np.block([[SO3().exp(np.array([0.0, 0.0, angle])), np.zeros((3, 1))], [np.zeros((1, 3)), 1.0]])
            for angle in np.linspace(0.0, 1.0, len(times))
        ]
        base.configurations[1] = base.configurations[1] @ np.stack(yaw)
    before = rotation_classes(problem, base.configurations)
    agent = problem.agents[1].name
    turned = turned_guess(problem, times, base, 1)
    after = rotation_classes(problem, turned.configurations)
    # SE(2): the heading moves one class against its own turn (the circle swap's unicycles keep
    # their headings: counterclockwise, +1); SO(3) and SE(3): the lift's sign.
    expected = before[agent] + 1 if case == "unicycles" else 1 - before[agent]
    assert after == {**before, agent: expected}
    # Start and goal kept to rounding (a 2pi turn by Rodrigues' formula), the others untouched.
    for index, (old, new) in enumerate(zip(base.configurations, turned.configurations, strict=True)):
        assert np.allclose(new[[0, -1]], old[[0, -1]], atol=1e-12)
        if index != 1:
            assert new is old
    if case != "pointers":
        # Translations: the positions do not move (the pointers' pointing directions do).
        assert np.allclose(
            positions_of(problem, turned.configurations)[1], positions_of(problem, base.configurations)[1]
        )
    # The other direction on SE(2) is the class below; turning back returns to the base class.
    if case == "unicycles":
        clockwise = turned_guess(problem, times, base, 1, direction=-1)
        assert rotation_classes(problem, clockwise.configurations)[agent] == before[agent] - 1
    back = turned_guess(problem, times, turned, 1)
    assert rotation_classes(problem, back.configurations) == before


def test_an_agent_that_does_not_rotate_or_a_custom_group_is_not_turned():
    problem = near_miss(0.2)
    times = np.linspace(0.0, problem.horizon, 31)
    base = geodesic_guess(problem, times)
    pointers = so3_pointer_pair()
    still = Guess([np.stack([np.eye(3)] * 31)] * 2, "still")
    assert turned_guess(pointers, times, still, 0) is None
    assert turned_guess(problem, times[:2], Guess([c[:2] for c in base.configurations], "short"), 0) is None
    with pytest.raises(ValueError, match="direction"):
        turned_guess(problem, times, base, 0, direction=2)
