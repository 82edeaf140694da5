"""Static obstacles in both methods (theory §9): the cost they add, the optima they split, the
agreement of the direct and indirect methods around them, idle agents, the prioritized mode and
a user's own single-agent potential."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest
import scipy.integrate

import lieswarm
from lieswarm import Agent, CollisionBarrier, Formation, FormationProblem
from lieswarm.groups import SE2
from lieswarm.guesses import Guess
from lieswarm.model.obstacles import Obstacle
from lieswarm.model.potentials import AgentPotential, barrier_of_margin
from lieswarm.solution import Status
from lieswarm.solvers import direct, indirect, policies, prioritized
from lieswarm.solvers.prioritized import restricted_problem
from lieswarm.testing import free_unicycle, se3_body_pair, side_stepping_unicycles, so3_pointer_pair

#: A unicycle driving 3 along x in T = 2 (trace metric, M = diag(2, 1)): the straight line at
#: v = 1.5 costs ½ · 1 · 1.5² · 2.
STRAIGHT_COST = 2.25
#: An obstacle 100 to the side of that line: its force on the agent is of order σ · 100 / ψ² ≈ 1e-6,
#: so bending away gains at most F² T³ / (24 M) ≈ 3e-13 (policies.IDLE_GAIN's bound): the optimum is
#: the straight line and its cost the line's plus the barrier's integral along it, to far below 1e-9.
FAR_CENTER = (1.5, 100.0)


def far_obstacle_problem() -> FormationProblem:
    return free_unicycle((3.0, 0.0, 0.0)).with_obstacles([Obstacle.ball("far", FAR_CENTER, 1.0)])


def barrier_along_the_line() -> float:
    """∫₀ᵀ σ / (2ψ) along x(t) = 1.5 t, y = 0, by scipy's adaptive quadrature (its own formula)."""

    def integrand(t):
        return 1.0 / (2.0 * ((1.5 * t - FAR_CENTER[0]) ** 2 + FAR_CENTER[1] ** 2 - 1.0))

    value, error = scipy.integrate.quad(integrand, 0.0, 2.0, epsabs=1e-15, epsrel=1e-13)
    assert error < 1e-13
    return value


def test_a_far_obstacle_adds_its_integral_along_the_free_geodesic_in_both_methods():
    problem = far_obstacle_problem()
    expected = STRAIGHT_COST + barrier_along_the_line()
    solution = direct.solve(problem, intervals=100)
    assert solution.converged
    # The trapezoid rule on V errs by T h² max|V''| / 12 ≈ 2 · 1e-4 · 1e-8 / 12: nothing at 1e-9.
    assert solution.cost == pytest.approx(expected, abs=1e-9)
    assert solution.potential == pytest.approx(barrier_along_the_line(), abs=1e-9)
    continuous = indirect.solve(problem, intervals=100)
    assert continuous.certified, continuous.certificate.failures
    assert continuous.cost == pytest.approx(expected, abs=1e-9)
    entry = continuous.stats["obstacle_min_clearance"]["far"]
    assert entry["agent"] == "solo"
    assert entry["clearance"] == pytest.approx(99.0, abs=1e-6)
    assert entry["time"] == pytest.approx(1.0, abs=1e-2)


def head_on_pass() -> FormationProblem:
    """Two unicycles swapping ends of the x-axis head-on, a pillar at the origin between them:
    the scene is symmetric under the mirror y ↦ -y."""
    agents = [
        Agent("a", SE2(), np.array([-3.0, 0.0, 0.0]), np.array([3.0, 0.0, 0.0])),
        Agent("b", SE2(), np.array([3.0, 0.0, np.pi]), np.array([-3.0, 0.0, np.pi])),
    ]
    formation = Formation.complete(["a", "b"], safety_distance=1.0)
    return FormationProblem(agents, 6.0, formation, [Obstacle.ball("pillar", (0.0, 0.0), 0.5)])


def bent_guess(problem: FormationProblem, intervals: int, side: float) -> Guess:
    """a bulging to ``side`` · 1.2 in y, b to the other side: inside every barrier's domain."""
    s = np.linspace(0.0, 1.0, intervals + 1)
    paths = []
    for agent, sign in zip(problem.agents, (side, -side), strict=True):
        start, goal = agent.start_pose, agent.goal_pose
        x = start[0] + (goal[0] - start[0]) * s
        y = sign * 1.2 * np.sin(np.pi * s)
        heading = np.arctan2(np.gradient(y), np.gradient(x))
        paths.append(np.stack([agent.group.from_pose(pose) for pose in np.column_stack([x, y, heading])]))
    return Guess(paths, f"bent to {side:+g}")


def test_an_obstacle_on_the_axis_of_a_head_on_pass_gives_two_mirror_optima_of_equal_cost():
    problem = head_on_pass()
    intervals = 60
    solutions = [
        direct.solve(problem, intervals=intervals, guess=bent_guess(problem, intervals, side)) for side in (1.0, -1.0)
    ]
    assert all(solution.converged for solution in solutions)
    up, down = solutions
    # Mirror images: the same cost (to the NLP's tolerance, 1e-10 relative, with room), a's path
    # in one the mirror of a's in the other.
    assert up.cost == pytest.approx(down.cost, rel=1e-8)
    np.testing.assert_allclose(up.poses[0][:, 1], -down.poses[0][:, 1], atol=1e-6)
    assert up.poses[0][intervals // 2, 1] > 0.5 and down.poses[0][intervals // 2, 1] < -0.5
    # Not the obstacle-free optimum: the pillar costs something in both.
    assert (
        up.potential
        > direct.solve(
            problem.with_obstacles([]), intervals=intervals, guess=bent_guess(problem, intervals, 1.0)
        ).potential
    )


def pillar_beside_the_side_step() -> FormationProblem:
    """The side-stepping unicycles with a pillar just above a's way and one below b's (acting on b only)."""
    return side_stepping_unicycles(1.0).with_obstacles(
        [Obstacle.ball("pillar", (0.0, 2.0), 0.5), Obstacle.ball("low", (0.0, -2.2), 0.4, agents=["b"])]
    )


def test_direct_and_indirect_agree_and_the_hamiltonian_is_conserved_with_obstacles():
    problem = pillar_beside_the_side_step()
    solution = indirect.solve(problem, intervals=100)
    certificate = solution.certificate
    assert solution.certified, certificate.failures
    # The certificate's own bounds (solvers/certificate.py): Richardson gap 1e-5, H drift 1e-6.
    assert certificate.direct_indirect_gap <= 1e-5
    assert certificate.hamiltonian_drift <= 1e-6
    assert 0 < certificate.min_obstacle_margin < np.inf
    # The obstacles matter: without them the same team is cheaper.
    free = indirect.solve(problem.with_obstacles([]), intervals=100)
    assert free.cost < solution.cost - 1e-3
    assert set(solution.stats["obstacle_min_clearance"]) == {"pillar", "low"}
    assert solution.stats["obstacle_min_clearance"]["low"]["agent"] == "b"


def test_a_parked_agent_near_an_obstacle_feels_its_force():
    """An agent at rest is held idle only while its forces are weak: an obstacle beside it is not."""
    intervals = 20
    times = np.linspace(0.0, 2.0, intervals + 1)
    for center, idle in (((0.0, 0.8), False), ((0.0, 500.0), True)):
        problem = free_unicycle((0.0, 0.0, 0.0)).with_obstacles([Obstacle.ball("post", center, 0.5)])
        resting = [np.repeat(problem.agents[0].start[None], intervals + 1, axis=0)]
        assert (policies.idle_agents(problem, [0], resting, [], times) == [0]) is idle
    problem = free_unicycle((0.0, 0.0, 0.0), start=(0.0, 0.0, np.pi / 2)).with_obstacles(
        [Obstacle.ball("post", (0.0, 0.8), 0.5)]
    )
    pushed = indirect.solve(problem, intervals=40)
    assert pushed.certified, pushed.certificate.failures
    # Pushed away from the post along its heading (-y) and back: it moves.
    assert pushed.poses[0][:, 1].min() < -1e-3


def test_each_planned_agent_feels_the_obstacles_in_the_prioritized_mode():
    problem = pillar_beside_the_side_step()
    solution = prioritized.solve(problem, intervals=100)
    assert solution.certified, solution.certificate.failures
    assert solution.certificate.min_obstacle_margin > 0
    cooperative = indirect.solve(problem, intervals=100)
    # The prioritized plan is feasible for the same cost functional: never below the cooperative optimum.
    assert solution.cost >= cooperative.cost - 1e-6


def two_far_pairs() -> FormationProblem:
    """Two side-stepping pairs 10 apart in y, each pair's agents interacting only with each other,
    a pillar acting on a and c only: two independent groups, the pillar in both."""
    first = side_stepping_unicycles(1.0)
    second = [
        Agent(name, SE2(), TRANSLATE @ agent.start, TRANSLATE @ agent.goal)
        for agent, name in zip(first.agents, ("c", "d"), strict=True)
    ]
    formation = Formation.from_edges(
        ["a", "b", "c", "d"],
        [("a", "b", (CollisionBarrier(1.0, 1.0),)), ("c", "d", (CollisionBarrier(1.0, 1.0),))],
    )
    pillar = Obstacle.ball("pillar", (0.0, 5.5), 0.5, agents=["a", "c"])
    return FormationProblem([*first.agents, *second], 4.0, formation, [pillar])


#: The left translation by 10 in y.
TRANSLATE = SE2().from_pose(np.array([0.0, 10.0, 0.0]))


def test_an_obstacle_couples_nobody():
    problem = two_far_pairs()
    assert problem.validate() == []
    assert problem.independent_groups() == [[0, 1], [2, 3]]
    for members, agent in (([0, 1], "a"), ([2, 3], "c")):
        part = restricted_problem(problem, members)
        assert [part.obstacle_label(term) for term in part.obstacle_terms] == [f"{agent}@pillar"]
    solution = lieswarm.solve(problem, method="indirect", intervals=40, explore=0)
    assert solution.certified, solution.certificate.failures
    assert len(solution.stats["groups"]) == 2
    # Each group's cost holds its own agent's share of the pillar: apart, they sum to the whole.
    parts = [indirect.solve(restricted_problem(problem, members), intervals=40) for members in ([0, 1], [2, 3])]
    assert solution.cost == pytest.approx(sum(part.cost for part in parts), rel=1e-9)


@dataclass(frozen=True)
class Wall(AgentPotential):
    """A user's single-agent barrier: the wall y = -0.3, kept by σ / (2 (y + 0.3))."""

    sigma: float = 0.1
    parameter_fields: ClassVar[tuple[str, ...]] = ("sigma",)

    def margin(self, g, group):
        return group.position(g)[1] + 0.3

    def value(self, g, group):
        return barrier_of_margin(self.sigma, self.margin(g, group))


def test_a_user_written_wall_is_taken_by_both_methods():
    problem = free_unicycle((3.0, 0.0, 0.0)).with_obstacles([Obstacle("wall", Wall())])
    assert problem.validate() == []
    coarse = direct.solve(problem, intervals=60)
    assert coarse.converged
    # The wall pushes the agent up (+y), away from it.
    assert coarse.poses[0][:, 1].max() > 1e-3 and coarse.poses[0][:, 1].min() > -0.3
    assert coarse.cost > STRAIGHT_COST
    solution = indirect.solve(problem, intervals=60)
    assert solution.certified, solution.certificate.failures
    assert solution.certificate.min_obstacle_margin > 0
    # The wall has no clearance (only ObstacleBarrier balls report one).
    assert solution.stats["obstacle_min_clearance"] == {}


@pytest.mark.parametrize(
    "settings",
    [
        {"pair_rows": "all", "derivatives": "pairwise"},
        {"pair_rows": "near", "derivatives": "pairwise"},
        {"derivatives": "automatic"},
        {"solver": "fatrop"},
    ],
    ids=["pairwise-all", "pairwise-near", "automatic", "fatrop"],
)
def test_every_transcription_takes_the_obstacles_like_the_stage_one(settings):
    """Big teams' mapped-pair transcription (solvers/nlp/pairwise.py), CasADi's own derivatives and
    FATROP's structure take the obstacle terms like the stage-structured NLP: the same discrete
    optimum, to IPOPT's tolerance (1e-10, with room)."""
    problem = pillar_beside_the_side_step()
    structured = direct.solve(problem, intervals=60, pair_rows="all", derivatives="structured")
    other = direct.solve(problem, intervals=60, **settings)
    assert structured.converged and other.converged
    assert other.cost == pytest.approx(structured.cost, rel=1e-8)
    # The obstacles are in that optimum: it is not the obstacle-free one.
    free = direct.solve(problem.with_obstacles([]), intervals=60, pair_rows="all", derivatives="structured")
    assert other.cost > free.cost + 1e-3


def sun_cone() -> Obstacle:
    """A keep-out cone (chord 0.3) around a direction above the SO(3) pointers' sweep in the xy-plane."""
    direction = np.array([np.cos(0.6), np.sin(0.6), 0.5])
    return Obstacle.ball("sun", direction / np.linalg.norm(direction), 0.3)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("problem", "obstacle"),
    [(so3_pointer_pair(), sun_cone()), (se3_body_pair(), Obstacle.ball("ball", (2.0, -0.9, 0.3), 0.5))],
    ids=["SO3-cone", "SE3-ball"],
)
def test_pointers_and_bodies_are_certified_outside_their_obstacles(problem, obstacle):
    guarded = problem.with_obstacles([obstacle])
    solution = indirect.solve(guarded, intervals=60)
    assert solution.certified, solution.certificate.failures
    assert solution.certificate.min_obstacle_margin > 0
    assert solution.stats["obstacle_min_clearance"][obstacle.name]["clearance"] > 0
    # The obstacle is felt: the same pair without it is cheaper.
    assert indirect.solve(problem, intervals=60).cost < solution.cost


def test_a_direct_motion_through_an_obstacle_between_its_knots_is_refused():
    """On K = 2 the knots (x = 0, 1.5, 3) clear a peg at x = 0.75 on the way; the motion itself,
    g_k exp(s h u_k), drives through it: never `converged`."""
    problem = free_unicycle((3.0, 0.0, 0.0)).with_obstacles([Obstacle.ball("peg", (0.75, 0.0), 0.1, sigma=1e-3)])
    solution = direct.solve(problem, intervals=2)
    assert solution.status is Status.COLLIDES_BETWEEN_KNOTS
    assert "solo enters obstacle 'peg'" in solution.message
    assert solution.stats["obstacle_min_clearance"]["peg"]["clearance"] < 0
    # A pillar three times its size, on 40 intervals, from a path bent around it: jumping it in
    # one interval (0.6 at 12 m/s) would cost more than going round, and the motion stays outside.
    problem = problem.with_obstacles([Obstacle.ball("pillar", (0.75, 0.0), 0.3, sigma=1e-3)])
    s = np.linspace(0.0, 1.0, 41)
    x, y = 3.0 * s, 0.8 * np.sin(np.pi * s)
    heading = np.arctan2(np.gradient(y), np.gradient(x))
    bent = Guess([np.stack([SE2().from_pose(pose) for pose in np.column_stack([x, y, heading])])], "bent")
    around = direct.solve(problem, intervals=40, guess=bent)
    assert around.converged and around.stats["obstacle_min_clearance"]["pillar"]["clearance"] > 0
