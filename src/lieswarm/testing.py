"""Named problems shared by the tests and the benchmarks, built in code.

Every builder returns a fresh :class:`~lieswarm.FormationProblem`. Layer: model (this module
imports only ``groups/`` and ``model/``), so the solvers' tests can use it without reading files.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lieswarm.groups import SE2, SE3, SO3
from lieswarm.model.agents import Agent
from lieswarm.model.formation import Formation
from lieswarm.model.potentials import CollisionBarrier
from lieswarm.model.problem import FormationProblem

__all__ = [
    "circle_swap",
    "free_unicycle",
    "near_miss",
    "se3_body_pair",
    "se3_circle_swap",
    "side_stepping_unicycles",
    "so3_pointer_pair",
    "three_unicycles",
]


def circle_swap(
    count: int, horizon: float = 10.0, safety_distance: float = 1.0, sigma: float = 1.0
) -> FormationProblem:
    """``count`` unicycles equally spaced on a circle of radius max(3, 0.6 count), facing the
    centre, each going to the antipodal point with the same heading; every pair interacts."""
    radius = max(3.0, 0.6 * count)
    group = SE2()
    agents = []
    for index in range(count):
        angle = 2 * np.pi * index / count
        heading = angle + np.pi
        start = np.array([radius * np.cos(angle), radius * np.sin(angle), heading])
        goal = np.array([-radius * np.cos(angle), -radius * np.sin(angle), heading])
        agents.append(Agent(f"a{index + 1}", group, start, goal, metric="trace", sigma=sigma))
    formation = Formation.complete([agent.name for agent in agents], safety_distance=safety_distance)
    return FormationProblem(agents, horizon, formation)


def se3_circle_swap(count: int, horizon: float = 10.0, safety_distance: float = 1.0) -> FormationProblem:
    """:func:`circle_swap` with SE(3) bodies (three rates and a forward speed actuated, trace
    metric) in the plane z = 0, each yawed to face the centre: a team whose boundary poses all
    lie in one plane. Poses are ``[x, y, z, qw, qx, qy, qz]``."""
    radius = max(3.0, 0.6 * count)
    group = SE3()
    agents = []
    for index in range(count):
        angle = 2 * np.pi * index / count
        turn = [np.cos((angle + np.pi) / 2), 0.0, 0.0, np.sin((angle + np.pi) / 2)]
        start = np.array([radius * np.cos(angle), radius * np.sin(angle), 0.0, *turn])
        goal = np.array([-radius * np.cos(angle), -radius * np.sin(angle), 0.0, *turn])
        agents.append(Agent(f"b{index + 1}", group, start, goal, metric="trace"))
    formation = Formation.complete([agent.name for agent in agents], safety_distance=safety_distance)
    return FormationProblem(agents, horizon, formation)


def three_unicycles() -> FormationProblem:
    """The paper's application, exactly as ``examples/three_unicycles.toml`` loads it: three
    unicycles on a circle of radius 3 at 0°, 120° and 240°, facing the centre, swap to the
    antipodes in T = 10 (d = 1, σ = 1, trace metric, actuated (ω, v))."""
    side = 2.598076211353316  # 3 sin(60°), as the example file writes it
    poses = {
        "a1": ([3.0, 0.0, np.pi], [-3.0, 0.0, np.pi]),
        "a2": ([-1.5, side, -np.pi / 3], [1.5, -side, -np.pi / 3]),
        "a3": ([-1.5, -side, np.pi / 3], [1.5, side, np.pi / 3]),
    }
    group = SE2()
    agents = [
        Agent(name, group, np.array(start), np.array(goal), actuated=(0, 1), metric="trace", sigma=1.0)
        for name, (start, goal) in poses.items()
    ]
    return FormationProblem(agents, 10.0, _barriers_on_every_pair(agents, safety_distance=1.0))


def _barriers_on_every_pair(agents: Sequence[Agent], safety_distance: float) -> Formation:
    """Every pair with its own ``CollisionBarrier(d, σ of the later agent)``, listed in the
    agents' order: the formation a scenario file with ``graph = "complete"`` builds."""
    names = [agent.name for agent in agents]
    edges = [
        (names[i], names[j], (CollisionBarrier(safety_distance, agents[j].sigma),))
        for i in range(len(names))
        for j in range(i + 1, len(names))
    ]
    return Formation.from_edges(names, edges)


def free_unicycle(goal, horizon: float = 2.0, start=(0.0, 0.0, 0.0), metric="trace") -> FormationProblem:
    """One unicycle alone, from pose ``start`` ``(3,)`` to ``goal`` ``(3,)`` (x, y, θ)."""
    agent = Agent("solo", SE2(), np.array(start, float), np.array(goal, float), metric=metric)
    return FormationProblem([agent], horizon, Formation.empty(["solo"]))


def near_miss(offset: float = 0.2) -> FormationProblem:
    """Two unicycles driving head-on along parallel lines 2·offset apart (d = 1): their straight
    lines collide, and on a coarse grid they can pass closer than d between knots."""
    agents = [
        Agent("a", SE2(), np.array([-3.0, offset, 0.0]), np.array([3.0, offset, 0.0])),
        Agent("b", SE2(), np.array([3.0, -offset, np.pi]), np.array([-3.0, -offset, np.pi])),
    ]
    return FormationProblem(agents, 6.0, Formation.complete(["a", "b"], safety_distance=1.0))


def side_stepping_unicycles(safety_distance: float | None = None, sigma: float | None = None) -> FormationProblem:
    """Two unicycles side-stepping past each other (T = 4): a from (-2, 0) to (2, 1) heading
    east, b from (2, 0) to (-2, -1) heading west. Each must turn, so H, the costates and the
    controls all vary; without interactions (``safety_distance=None``) they pass 1.0 apart."""
    agents = [
        Agent("a", SE2(), np.array([-2.0, 0.0, 0.0]), np.array([2.0, 1.0, 0.0])),
        Agent("b", SE2(), np.array([2.0, 0.0, np.pi]), np.array([-2.0, -1.0, np.pi])),
    ]
    if safety_distance is None:
        formation = Formation.empty(["a", "b"])
    else:
        formation = Formation.complete(["a", "b"], safety_distance=safety_distance, sigma=sigma)
    return FormationProblem(agents, 4.0, formation)


def so3_pointer_pair() -> FormationProblem:
    """Two SO(3) pointers swapping attitudes, the identity (pointing along x) and a 1.2 rad turn
    about z, their pointing directions kept a chord of 0.3 apart (T = 4). Poses are unit
    quaternions ``[qw, qx, qy, qz]``."""
    turned = [np.cos(0.6), 0.0, 0.0, np.sin(0.6)]
    return _pair(SO3(), [[1.0, 0.0, 0.0, 0.0], turned], [turned, [1.0, 0.0, 0.0, 0.0]], 0.3)


def se3_body_pair() -> FormationProblem:
    """Two SE(3) bodies facing each other swap ends of a 4 m segment along x, 0.3 m apart in y
    (d = 1, T = 4). Poses are ``[x, y, z, qw, qx, qy, qz]``."""
    starts = [[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], [4.0, 0.3, 0.0, 0.0, 0.0, 0.0, 1.0]]
    goals = [[4.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], [0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 1.0]]
    return _pair(SE3(), starts, goals, 1.0)


def _pair(group, starts, goals, distance: float) -> FormationProblem:
    agents = [
        Agent(f"b{k}", group, np.array(start), np.array(goal))
        for k, (start, goal) in enumerate(zip(starts, goals, strict=True))
    ]
    return FormationProblem(agents, 4.0, Formation.complete(["b0", "b1"], safety_distance=distance))
