"""Guesses stay out of the obstacles: random obstacle fields on SE(2), SE(3) and SO(3)."""

import numpy as np
import pytest

from lieswarm.explore import exploration_guesses
from lieswarm.groups import SE2, SE3, SO3
from lieswarm.guesses import PointMassRelaxation, ball_terms, detour_guess, relaxed_guess, separate_paths
from lieswarm.guesses.default import default_guess
from lieswarm.model.agents import Agent
from lieswarm.model.formation import Formation
from lieswarm.model.obstacles import Obstacle
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.windings import obstacle_windings

#: Inner knots keep at least this clearance ratio |p − c| / r: the detours ask for 1.02 r at
#: both ends and OBSTACLE_CLEARANCE (1.2) inside; 1.005 leaves room for the pointing directions'
#: projection back onto the sphere.
CLEARANCE_FLOOR = 1.005


def _field(group_name: str, seed: int) -> FormationProblem:
    """Two or three agents crossing a field of 1-4 balls (cones on SO(3)) that hold no start or goal."""
    rng = np.random.default_rng(seed)
    count = int(rng.integers(2, 4))
    if group_name == "SO3":
        return _sphere_field(rng, count)
    dimension = 2 if group_name == "SE2" else 3
    agents = []
    for index in range(count):
        angle = rng.uniform(0, 2 * np.pi)
        start = np.zeros(dimension)
        start[:2] = 5.0 * np.array([np.cos(angle), np.sin(angle)])
        goal = -start + rng.normal(scale=0.5, size=dimension)
        if dimension == 3:
            start[2], goal[2] = rng.uniform(-0.5, 0.5, size=2)
            heading = np.arctan2(*(goal - start)[1::-1])
            turn = [np.cos(heading / 2), 0.0, 0.0, np.sin(heading / 2)]
            poses = (np.r_[start, turn], np.r_[goal, turn])
            agents.append(Agent(f"b{index}", SE3(), *poses, metric="trace"))
        else:
            heading = np.arctan2(*(goal - start)[::-1])
            agents.append(Agent(f"a{index}", SE2(), np.r_[start, heading], np.r_[goal, heading], actuated=(0, 1)))
    ends = [np.asarray(agent.group.position(g)) for agent in agents for g in (agent.start, agent.goal)]
    obstacles = []
    while len(obstacles) < int(rng.integers(1, 5)):
        center = rng.uniform(-2.5, 2.5, size=dimension)
        if dimension == 3:
            center[2] = rng.uniform(-0.5, 0.5)
        radius = rng.uniform(0.4, 1.0)
        if all(np.linalg.norm(center - end) > 1.3 * radius for end in ends) and all(
            np.linalg.norm(center - other.center) > radius + other.potential.radius + 1.0 for other in obstacles
        ):
            obstacles.append(Obstacle.ball(f"o{len(obstacles) + 1}", center, radius))
    names = [agent.name for agent in agents]
    return FormationProblem(agents, 10.0, Formation.complete(names, safety_distance=0.8), obstacles)


def _sphere_field(rng, count: int) -> FormationProblem:
    """Pointers turning up to 100° about random axes past 1-2 keep-out cones."""
    group = SO3()
    agents, ends = [], []
    for index in range(count):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(1.0, 1.7)
        start = np.array([1.0, 0.0, 0.0, 0.0]) if index == 0 else _random_quaternion(rng)
        turn = np.r_[np.cos(angle / 2), np.sin(angle / 2) * axis]
        goal = _product(start, turn)
        agents.append(Agent(f"t{index}", group, start, goal, metric="trace"))
        ends += [np.asarray(group.position(agents[-1].start)), np.asarray(group.position(agents[-1].goal))]
    obstacles = []
    while len(obstacles) < int(rng.integers(1, 3)):
        center = rng.normal(size=3)
        center /= np.linalg.norm(center)
        radius = rng.uniform(0.2, 0.4)
        if all(np.linalg.norm(center - end) > 1.3 * radius for end in ends) and all(
            np.linalg.norm(center - other.center) > radius + other.potential.radius + 0.3 for other in obstacles
        ):
            obstacles.append(Obstacle.ball(f"o{len(obstacles) + 1}", center, radius))
    names = [agent.name for agent in agents]
    return FormationProblem(agents, 6.0, Formation.complete(names, safety_distance=0.2), obstacles)


def _random_quaternion(rng) -> np.ndarray:
    quaternion = rng.normal(size=4)
    return quaternion / np.linalg.norm(quaternion)


def _product(first, second) -> np.ndarray:
    w1, v1, w2, v2 = first[0], first[1:], second[0], second[1:]
    return np.r_[w1 * w2 - v1 @ v2, w1 * v2 + w2 * v1 + np.cross(v1, v2)]


def _smallest_ratio(problem: FormationProblem, configurations) -> float:
    """The smallest |p − c| / r over the inner knots of every agent-obstacle term."""
    ratios = []
    for term in ball_terms(problem):
        positions = problem.agents[term.agent].group.positions(configurations[term.agent])[1:-1]
        gaps = np.linalg.norm(positions - np.asarray(term.potential.center)[None, :], axis=1)
        ratios.append(float(gaps.min()) / term.potential.radius)
    return min(ratios)


@pytest.mark.slow
@pytest.mark.parametrize("group_name", ["SE2", "SE3", "SO3"])
@pytest.mark.parametrize("seed", range(6))
def test_default_and_exploration_guesses_stay_out_of_every_obstacle(group_name, seed):
    problem = _field(group_name, seed)
    times = np.linspace(0.0, problem.horizon, 31)
    guesses = [default_guess(problem, times), *exploration_guesses(problem, times, 6, builtin=True)]
    for guess in guesses:
        assert _smallest_ratio(problem, guess.configurations) >= CLEARANCE_FLOOR, guess.description


def test_a_straight_path_through_a_disc_is_bent_round_it_on_the_side_asked():
    agent = Agent("solo", SE2(), np.array([-6.0, 0.0, 0.0]), np.array([6.0, 0.0, 0.0]))
    problem = FormationProblem([agent], 6.0, Formation.empty(["solo"]), [Obstacle.ball("pillar", (0.0, 0.0), 1.0)])
    times = np.linspace(0.0, 6.0, 31)
    sides = {}
    for side in (+1, -1):
        guess = detour_guess(problem, times, pair_sides={(0, 1): side})
        assert _smallest_ratio(problem, guess.configurations) >= CLEARANCE_FLOOR
        middle = agent.group.positions(guess.configurations[0])[15]
        # +1: round the obstacle's left as seen along the way (north of a pillar passed eastwards).
        assert np.sign(middle[1]) == side
        sides[side] = obstacle_windings(problem, guess.configurations)["solo@pillar"]
    assert sides[+1] == pytest.approx(-0.5, abs=0.05) and sides[-1] == pytest.approx(0.5, abs=0.05)


def test_separate_paths_pushes_a_path_out_of_an_obstacle():
    agent = Agent("solo", SE2(), np.array([-6.0, 0.1, 0.0]), np.array([6.0, 0.1, 0.0]))
    problem = FormationProblem([agent], 6.0, Formation.empty(["solo"]), [Obstacle.ball("pillar", (0.0, 0.0), 0.5)])
    times = np.linspace(0.0, 6.0, 61)
    straight = detour_guess(problem, times).configurations  # clear of the pillar
    through = [path.copy() for path in straight]
    through[0][:, 1, 2] = 0.1  # back onto the straight line through the pillar
    repaired = separate_paths(problem, through, times)
    assert repaired is not None
    assert _smallest_ratio(problem, repaired) >= 1.0
    # The side is kept: the line passed north of the centre (y = 0.1 > 0).
    assert agent.group.positions(repaired[0])[30][1] > 0


def test_the_point_mass_relaxation_holds_the_obstacles_barriers_and_their_gradient():
    problem = _field("SE2", 3)
    times = np.linspace(0.0, problem.horizon, 21)
    base = default_guess(problem, times)
    relaxation = PointMassRelaxation.of(problem, times, base)
    assert relaxation is not None and relaxation.balls[0].size == len(problem.obstacle_terms)
    x = relaxation.initial + np.random.default_rng(1).normal(scale=1e-3, size=relaxation.initial.shape)
    _, gradient = relaxation.value_and_gradient(x)
    direction = np.random.default_rng(2).normal(size=x.shape)
    step = 1e-6
    # Central differences: O(step²) truncation against rounding of O(1e-16 |value| / step).
    slope = (
        relaxation.value_and_gradient(x + step * direction)[0] - relaxation.value_and_gradient(x - step * direction)[0]
    ) / (2 * step)
    assert slope == pytest.approx(gradient @ direction, rel=1e-6)
    relaxed = relaxed_guess(problem, times, base)
    if relaxed is not None:
        assert _smallest_ratio(problem, relaxed.configurations) > 1.0
