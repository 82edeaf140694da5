"""How often the built-in exploration reaches the best class among obstacles (issue 22).

The cases of a seed: random teams crossing fields of 1 to 4 static obstacles (:func:`cases`),
``SE2_CASES`` SE(2) teams of 2 to 4 unicycles crossing a disc field, ``SE3_CASES`` SE(3) teams of
2 or 3 bodies crossing a field of balls and ``SO3_CASES`` SO(3) teams of 2 or 3 pointers turning
past one or two keep-out cones; no start or goal is within 1.3 radii of a centre, and the
obstacles keep apart (gaps of a safety distance and more between their surfaces).

The reference of each case is an independent multi-start (:func:`independent_search`):
``STARTS`` random smooth perturbations of the straight paths, drawn by ``benchmarks/reference.py``
(which imports nothing from ``lieswarm.explore`` or ``lieswarm.guesses``), each bent out of the
obstacles by this module's own code (:func:`bent_out`: every knot within ``BEND_FACTOR`` radii of
a centre pushed radially out to that distance, so that the side a random path is on is the side it
takes), and solved by ``lieswarm.solvers.direct.solve``. Then the default ``solve`` (its built-in
exploration, method "direct") on the same grid; it "reaches" the reference when its cost is within
``TOLERANCE`` (relative) of the reference's best, or below it. Each miss gets its gap and the class
differences (pairs and agent-obstacle windings, :func:`lieswarm.numerics.windings.class_difference`).

Usage::

    python benchmarks/obstacle_fields.py [--seed 7] [--starts 24] [--only "SE2 3"]

Results go to ``benchmarks/_out/obstacle-fields-seed{S}.json``. Target: the default reaches the
reference on at least 95 % of the cases.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import reference
from lieswarm import pipeline
from lieswarm.groups import SE2, SE3, SO3
from lieswarm.model.agents import Agent
from lieswarm.model.formation import Formation
from lieswarm.model.obstacles import Obstacle
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.windings import class_difference, obstacle_windings, pair_windings, signature_of
from lieswarm.solvers.direct import Guess, solve

SEED = 7
TOLERANCE = 1e-6
INTERVALS = 40
STARTS = 24
SE2_CASES, SE3_CASES, SO3_CASES = 16, 4, 4
#: A start keeps every agent at least this many radii from every centre at the inner knots.
BEND_FACTOR = 1.1
#: Redraws of a start whose bent paths meet another agent, before it is skipped.
START_TRIES = 20
TARGET = 0.95
OUT = Path(__file__).resolve().parent / "_out"


# ---------------------------------------------------------------- the cases


def cases(seed: int) -> dict[str, FormationProblem]:
    """The seed's cases by name (``"SE2 3"``, ...), each drawn from ``default_rng([seed, k])``
    (again from the same generator while the problem is not valid)."""
    result = {}
    for k in range(SE2_CASES + SE3_CASES + SO3_CASES):
        rng = np.random.default_rng([seed, k])
        kind = "SE2" if k < SE2_CASES else "SE3" if k < SE2_CASES + SE3_CASES else "SO3"
        while True:
            problem = sphere_field(rng) if kind == "SO3" else planar_field(rng, 2 if kind == "SE2" else 3)
            # Redrawn until valid: no two ends within a safety distance, an obstacle on every case.
            if problem.obstacles and not problem.validate():
                break
        result[f"{kind} {k}"] = problem
    return result


def planar_field(rng: np.random.Generator, dimension: int) -> FormationProblem:
    """2 to 4 unicycles (SE(2)) or 2 to 3 bodies (SE(3)) crossing a disc (ball) field."""
    count = int(rng.integers(2, 5 if dimension == 2 else 4))
    agents = []
    for index in range(count):
        angle = rng.uniform(0.0, 2.0 * np.pi)
        start = np.zeros(dimension)
        start[:2] = 5.0 * np.array([np.cos(angle), np.sin(angle)])
        goal = -start.copy()
        goal[:2] += rng.normal(scale=0.7, size=2)
        heading = float(np.arctan2(goal[1] - start[1], goal[0] - start[0]))
        if dimension == 2:
            poses = np.r_[start, heading], np.r_[goal, heading]
            agents.append(Agent(f"a{index + 1}", SE2(), *poses, actuated=(0, 1), metric="trace"))
        else:
            start[2], goal[2] = rng.uniform(-0.5, 0.5, size=2)
            turn = [np.cos(heading / 2), 0.0, 0.0, np.sin(heading / 2)]
            agents.append(Agent(f"b{index + 1}", SE3(), np.r_[start, turn], np.r_[goal, turn], metric="trace"))
    ends = [np.asarray(agent.group.position(g)) for agent in agents for g in (agent.start, agent.goal)]

    def centre():
        point = rng.uniform(-2.5, 2.5, size=dimension)
        if dimension == 3:
            point[2] = rng.uniform(-0.4, 0.4)
        return point

    obstacles = field(rng, ends, int(rng.integers(1, 5)), centre, (0.4, 1.0), gap=1.0)
    names = [agent.name for agent in agents]
    return FormationProblem(agents, 10.0, Formation.complete(names, safety_distance=0.8), obstacles)


def sphere_field(rng: np.random.Generator) -> FormationProblem:
    """2 or 3 pointers, each turning 1 to 1.7 rad about a random axis, past 1 or 2 keep-out cones
    placed near their ways (on a pointer's mid-way direction, moved a little)."""
    group = SO3()
    agents, ends, middles = [], [], []
    for index in range(int(rng.integers(2, 4))):
        start = rng.normal(size=4)
        start /= np.linalg.norm(start)
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(1.0, 1.7)
        goal = quaternion_product(start, np.r_[np.cos(angle / 2), np.sin(angle / 2) * axis])
        agent = Agent(f"t{index + 1}", group, start, goal, metric="trace")
        agents.append(agent)
        ends += [np.asarray(group.position(agent.start)), np.asarray(group.position(agent.goal))]
        middles.append(unit(ends[-1] + ends[-2]))

    def centre():
        return unit(middles[int(rng.integers(len(middles)))] + rng.normal(scale=0.15, size=3))

    obstacles = field(rng, ends, int(rng.integers(1, 3)), centre, (0.2, 0.35), gap=0.3)
    names = [agent.name for agent in agents]
    return FormationProblem(agents, 6.0, Formation.complete(names, safety_distance=0.25), obstacles)


def field(rng, ends, count: int, centre, radii: tuple[float, float], gap: float) -> list[Obstacle]:
    """``count`` obstacles (fewer when 500 draws do not place them), none within 1.3 radii of an
    end and the surfaces at least ``gap`` apart."""
    obstacles: list[Obstacle] = []
    for _ in range(500):
        if len(obstacles) == count:
            break
        point, radius = centre(), float(rng.uniform(*radii))
        if all(np.linalg.norm(point - end) > 1.3 * radius for end in ends) and all(
            np.linalg.norm(point - other.center) > radius + other.potential.radius + gap for other in obstacles
        ):
            obstacles.append(Obstacle.ball(f"o{len(obstacles) + 1}", point, radius))
    return obstacles


def unit(vector: np.ndarray) -> np.ndarray:
    return vector / np.linalg.norm(vector)


def quaternion_product(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    w1, v1, w2, v2 = first[0], first[1:], second[0], second[1:]
    return np.r_[w1 * w2 - v1 @ v2, w1 * v2 + w2 * v1 + np.cross(v1, v2)]


# ---------------------------------------------------------------- the independent reference


def positions(group, path: np.ndarray) -> np.ndarray:
    """Translations (SE(2), SE(3)) or pointing directions ``R e₁`` (SO(3)) ``(M, d)``."""
    if group.name == "SO3":
        return path[:, :3, 0].copy()
    size = path.shape[1] - 1
    return path[:, :size, size].copy()


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rodrigues' formula for the smallest rotation taking unit ``a`` to unit ``b``."""
    axis = np.cross(a, b)
    sine, cosine = float(np.linalg.norm(axis)), float(a @ b)
    if sine < 1e-12:
        return np.eye(3)
    k = axis / sine
    hat = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + sine * hat + (1.0 - cosine) * hat @ hat


def bent_out(problem: FormationProblem, index: int, path: np.ndarray) -> np.ndarray:
    """Agent ``index``'s path with every inner knot within ``BEND_FACTOR`` radii of an obstacle's
    centre pushed radially out to that distance (on the sphere: along the great circle from the
    centre); attitudes kept (SE(2), SE(3)) or turned by the smallest rotation (SO(3))."""
    agent = problem.agents[index]
    group = agent.group
    points = positions(group, path)
    for obstacle in problem.obstacles:
        if not obstacle.acts_on(agent.name):
            continue
        centre, radius = obstacle.center, float(obstacle.potential.radius)
        for _ in range(3):  # a push out of one obstacle cannot enter another (gaps ≥ 0.3 d); repeat for the sphere
            offset = points - centre[None, :]
            gaps = np.linalg.norm(offset, axis=1)
            inside = np.flatnonzero(gaps[1:-1] < BEND_FACTOR * radius) + 1
            if not inside.size:
                break
            for k in inside:
                direction = offset[k] / gaps[k] if gaps[k] > 1e-9 else np.eye(points.shape[1])[1]
                points[k] = centre + BEND_FACTOR * radius * 1.001 * direction
                if group.name == "SO3":
                    points[k] = unit(points[k])
    bent = path.copy()
    if group.name == "SO3":
        for k in range(1, len(path) - 1):
            bent[k] = rotation_between(path[k][:, 0], points[k]) @ path[k]
    else:
        size = path.shape[1] - 1
        bent[1:-1, :size, size] = points[1:-1]
    return bent


def draw_bent_start(problem: FormationProblem, rng: np.random.Generator, knots: int) -> list[np.ndarray] | None:
    """A start of ``benchmarks/reference.py`` with every path bent out of the obstacles, redrawn
    while a bent path meets another agent (``START_TRIES`` times at most; None then)."""
    pairs = reference.barrier_pairs(problem)
    for _ in range(START_TRIES):
        start = reference.draw_start(problem, rng, knots)
        if start.skipped:
            continue
        paths = {index: bent_out(problem, index, path) for index, path in enumerate(start.configurations)}
        if all(reference.clear_of(problem, paths, index, pairs) for index in paths):
            return [paths[index] for index in range(problem.size)]
    return None


def independent_search(problem: FormationProblem, name: str, seed: int, starts: int) -> dict:
    """The cheapest converged solve from ``starts`` bent starts, and its windings."""
    started = time.perf_counter()
    best, converged, skipped, classes = None, 0, 0, set()
    for k in range(starts):
        configurations = draw_bent_start(problem, reference.start_rng(seed, name, k), INTERVALS + 1)
        if configurations is None:
            skipped += 1
            continue
        solution = solve(problem, guess=Guess(configurations, f"bent start {k}"), intervals=INTERVALS)
        if not solution.converged:
            continue
        converged += 1
        classes.add(signature_of(problem, solution.configurations))
        if best is None or solution.cost < best.cost:
            best = solution
    return {
        "solution": best,
        "cost": float(best.cost) if best is not None else float("nan"),
        "converged": converged,
        "skipped": skipped,
        "distinct": len(classes),
        "time_s": time.perf_counter() - started,
    }


# ---------------------------------------------------------------- the benchmark


def difference(problem: FormationProblem, solution, reference_solution) -> str:
    """How ``solution``'s class differs from the reference's, in words."""
    return class_difference(
        pair_windings(problem, solution),
        pair_windings(problem, reference_solution),
        obstacles=obstacle_windings(problem, solution.configurations),
        reference_obstacles=obstacle_windings(problem, reference_solution.configurations),
    )


def run_case(problem: FormationProblem, name: str, seed: int, starts: int) -> dict:
    search = independent_search(problem, name, seed, starts)
    started = time.perf_counter()
    default = pipeline.solve(problem, method="direct", intervals=INTERVALS)
    default_s = time.perf_counter() - started
    started = time.perf_counter()
    single = pipeline.solve(problem, method="direct", intervals=INTERVALS, explore=0)
    single_s = time.perf_counter() - started
    best = min(search["cost"], default.cost if default.converged else np.inf)
    reached = default.converged and default.cost <= best * (1 + TOLERANCE)
    record = {
        "name": name,
        "agents": problem.size,
        "obstacles": len(problem.obstacles),
        "reference_cost": search["cost"],
        "reference_converged": search["converged"],
        "reference_skipped": search["skipped"],
        "reference_classes": search["distinct"],
        "reference_s": search["time_s"],
        "default_cost": float(default.cost),
        "default_converged": bool(default.converged),
        "default_s": default_s,
        "single_cost": float(single.cost),
        "single_s": single_s,
        "ratio": default_s / max(single_s, 1e-9),
        "reached": bool(reached),
        "default_below_reference": bool(default.converged and default.cost < search["cost"] * (1 - TOLERANCE)),
    }
    if not reached and search["solution"] is not None:
        record["gap"] = (default.cost - search["cost"]) / abs(search["cost"])
        record["difference"] = difference(problem, default, search["solution"]) if default.converged else ""
    return record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=SEED)
    parser.add_argument("--starts", type=int, default=STARTS)
    parser.add_argument("--only", nargs="*", default=None, help="case names to run")
    arguments = parser.parse_args()
    records = []
    for name, problem in cases(arguments.seed).items():
        if arguments.only and name not in arguments.only:
            continue
        record = run_case(problem, name, arguments.seed, arguments.starts)
        records.append(record)
        mark = "reached" if record["reached"] else f"MISSED by {record.get('gap', float('nan')):.2%}"
        print(
            f"{name:>7}: {problem.size} agents, {len(problem.obstacles)} obstacles; reference "
            f"{record['reference_cost']:.10g} ({record['reference_converged']}/{arguments.starts} converged, "
            f"{record['reference_classes']} classes), default {record['default_cost']:.10g} {mark}; "
            f"price {record['ratio']:.1f}x" + (f"; {record['difference']}" if record.get("difference") else ""),
            flush=True,
        )
    reached = sum(record["reached"] for record in records)
    ratios = [record["ratio"] for record in records]
    summary = {
        "seed": arguments.seed,
        "starts": arguments.starts,
        "intervals": INTERVALS,
        "cases": len(records),
        "reached": reached,
        "reach": reached / max(len(records), 1),
        "target": TARGET,
        "default_below_reference": sum(record["default_below_reference"] for record in records),
        "ratio_median": statistics.median(ratios) if ratios else None,
        "ratio_max": max(ratios) if ratios else None,
    }
    print(
        f"the default reached the reference on {reached} of {len(records)} cases ({summary['reach']:.1%}; "
        f"target {TARGET:.0%}), below it on {summary['default_below_reference']}; price median "
        f"{summary['ratio_median']:.1f}x, max {summary['ratio_max']:.1f}x"
    )
    OUT.mkdir(exist_ok=True)
    path = OUT / f"obstacle-fields-seed{arguments.seed}.json"
    path.write_text(json.dumps({"summary": summary, "cases": records}, indent=2, default=float) + "\n")


if __name__ == "__main__":
    main()
