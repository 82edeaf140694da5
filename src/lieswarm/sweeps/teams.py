"""Random teams: the reliability campaign's generator of scenario documents.

Scenario ``i`` of seed ``s`` is drawn from ``numpy.random.default_rng([s, i])`` alone, so the first
20 scenarios of 200 are the 20 of a shorter run, and one index is redrawn exactly. Of every 20
consecutive indices, 14 are SE(2) teams of 2 to 8 unicycles (random boxes, crossings through the
centre and swaps of places; random headings; trace or identity metric), 3 SE(3) teams of 2 to 4
(three body rates and a forward speed) and 3 SO(3) teams of 2 to 4 pointing agents. Every scenario
asks for K = 200 intervals (its ``[solver]`` table says so), and has a σ per agent from 0.2 to 5
(log-uniform), T from 5 to 20, and starts and goals at least 1.5 d apart pairwise (d the safety
distance; for SO(3) the chord between pointing directions). A quarter of the teams interact only
along a random set of edges (some overriding d, never above the team's, or σ); the others along the
complete graph.

Used by ``benchmarks/campaign.py`` and by the ``[random]`` table of a sweep file
(:mod:`lieswarm.sweeps.spec`). Layer: io (numpy only).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["GROUP_SLOTS", "INTERVALS", "SEPARATION_FACTOR", "Case", "first_cases", "generate", "generate_case"]


# Boundary poses at least this many safety distances apart, pairwise (the 1.5 d).
SEPARATION_FACTOR = 1.5
# K of every scenario: the command line's default, as a user leaves it.
INTERVALS = 200
# Of every 20 consecutive indices, these are SE(3) and SO(3) (15 % each), the other 14 SE(2).
GROUP_SLOTS = {2: "SE3", 9: "SE3", 15: "SE3", 5: "SO3", 12: "SO3", 18: "SO3"}


@dataclass(frozen=True)
class Case:
    """One generated scenario: its index, group, team size, how it was drawn and its TOML text."""

    index: int
    group: str
    size: int
    kind: str
    text: str

    @property
    def name(self) -> str:
        return f"{self.index:03d}"


# ---------------------------------------------------------------- generator


def spread_points(rng: np.random.Generator, count: int, minimum: float, draw, tries: int = 2000) -> np.ndarray:
    """``count`` points from ``draw()`` (one point per call), each at least ``minimum`` from the others.

    Returns
    -------
    (count, dim) array, or an empty array when ``tries`` draws did not place them all.
    """
    points: list[np.ndarray] = []
    for _ in range(tries):
        candidate = draw()
        if all(np.linalg.norm(candidate - point) >= minimum for point in points):
            points.append(candidate)
            if len(points) == count:
                return np.array(points)
    return np.empty((0,))


def pairwise_apart(points: np.ndarray, minimum: float) -> bool:
    """Whether the rows of ``points`` ``(n, dim)`` are pairwise at least ``minimum`` apart."""
    return all(
        np.linalg.norm(points[i] - points[j]) >= minimum for i in range(len(points)) for j in range(i + 1, len(points))
    )


def in_box(rng: np.random.Generator, side: float) -> np.ndarray:
    """A point ``(2,)`` uniform in the square of side ``side`` centred on the origin."""
    return rng.uniform(-side / 2, side / 2, size=2)


def on_circle(rng: np.random.Generator, radius: float) -> np.ndarray:
    """A point ``(2,)`` uniform on the circle of radius ``radius`` about the origin."""
    angle = rng.uniform(0.0, 2 * np.pi)
    return radius * np.array([np.cos(angle), np.sin(angle)])


def planar_positions(rng: np.random.Generator, size: int, distance: float) -> tuple[str, np.ndarray, np.ndarray]:
    """Starts and goals ``(size, 2)`` of a box, a crossing or a swap, pairwise at least 1.5 d apart."""
    minimum = SEPARATION_FACTOR * distance
    while True:
        kind = str(rng.choice(["box", "crossing", "swap"]))
        side = distance * max(4.0, 2.2 * math.sqrt(size)) * rng.uniform(1.0, 1.6)
        if kind == "crossing":
            radius = max(side / 2, minimum * size / math.pi)
            starts = spread_points(rng, size, minimum, functools.partial(on_circle, rng, radius))
            if not starts.size:
                continue
            goals = -starts + rng.normal(scale=0.15 * radius, size=starts.shape)
        else:
            starts = spread_points(rng, size, minimum, functools.partial(in_box, rng, side))
            if not starts.size:
                continue
            if kind == "swap":
                goals = starts[rng.permutation(size) if size > 2 else [1, 0]]
                if np.any(np.all(goals == starts, axis=1)):
                    goals = np.roll(starts, 1, axis=0)
            else:
                goals = spread_points(rng, size, minimum, functools.partial(in_box, rng, side))
                if not goals.size:
                    continue
        if pairwise_apart(goals, minimum):
            return kind, starts, goals


def yaw_quaternion(rng: np.random.Generator, yaw: float) -> np.ndarray:
    """A unit quaternion ``(4,)``: the yaw about z, then a small random pitch and roll."""
    pitch, roll = rng.normal(scale=0.2, size=2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    return np.array(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


def pointing(quaternion: np.ndarray) -> np.ndarray:
    """The body x-axis ``R e₁`` ``(3,)`` of a unit quaternion ``[qw, qx, qy, qz]``."""
    w, x, y, z = quaternion
    return np.array([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)])


def unit_quaternion(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random unit quaternion ``(4,)`` with ``qw ≥ 0``."""
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def se2_poses(rng: np.random.Generator, size: int, distance: float) -> tuple[str, list, list]:
    kind, starts, goals = planar_positions(rng, size, distance)
    facing = kind == "crossing" and rng.uniform() < 0.5
    start_poses, goal_poses = [], []
    for start, goal in zip(starts, goals, strict=True):
        heading = np.arctan2(*(goal - start)[::-1]) if facing else rng.uniform(-np.pi, np.pi)
        final = heading + rng.normal(scale=0.3) if facing else rng.uniform(-np.pi, np.pi)
        start_poses.append([*start, heading])
        goal_poses.append([*goal, final])
    return kind, start_poses, goal_poses


def se3_poses(rng: np.random.Generator, size: int, distance: float) -> tuple[str, list, list]:
    kind, starts, goals = planar_positions(rng, size, distance)
    height = distance * rng.uniform(0.5, 2.0)
    start_poses, goal_poses = [], []
    for start, goal in zip(starts, goals, strict=True):
        lift = rng.uniform(-height / 2, height / 2, size=2)
        start_poses.append([*start, lift[0], *yaw_quaternion(rng, rng.uniform(-np.pi, np.pi))])
        goal_poses.append([*goal, lift[1], *yaw_quaternion(rng, rng.uniform(-np.pi, np.pi))])
    return kind, start_poses, goal_poses


def so3_poses(rng: np.random.Generator, size: int, distance: float) -> tuple[str, list, list]:
    minimum = SEPARATION_FACTOR * distance
    while True:
        starts = [unit_quaternion(rng) for _ in range(size)]
        goals = [unit_quaternion(rng) for _ in range(size)]
        if all(pairwise_apart(np.array([pointing(q) for q in qs]), minimum) for qs in (starts, goals)):
            return "attitudes", [list(q) for q in starts], [list(q) for q in goals]


def toml_list(values) -> str:
    return "[" + ", ".join(repr(float(value)) for value in values) + "]"


def edge_lines(rng: np.random.Generator, names: list[str], distance: float) -> tuple[str, list[str]]:
    """The graph (``"complete"`` or ``"edges"``) and its ``[[edge]]`` tables, some with overrides."""
    lines: list[str] = []
    pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1 :]]
    if rng.uniform() < 0.75:
        return "complete", lines
    chosen = [pair for pair in pairs if rng.uniform() < 0.6] or [pairs[int(rng.integers(len(pairs)))]]
    for a, b in chosen:
        lines += ["", "[[edge]]", f'agents = ["{a}", "{b}"]']
        draw = rng.uniform()
        if draw < 0.25:
            lines.append(f"safety_distance = {float(distance * rng.uniform(0.7, 1.0))!r}")
        elif draw < 0.5:
            lines.append(f"sigma = {float(np.exp(rng.uniform(np.log(0.2), np.log(5.0))))!r}")
    return "edges", lines


def generate_case(seed: int, index: int) -> Case:
    """Scenario ``index`` of ``seed``: drawn from ``default_rng([seed, index])`` alone."""
    rng = np.random.default_rng([seed, index])
    group = GROUP_SLOTS.get(index % 20, "SE2")
    size = int(rng.integers(2, 9)) if group == "SE2" else int(rng.integers(2, 5))
    if group == "SO3":
        distance = float(rng.uniform(0.3, 0.7))
        kind, starts, goals = so3_poses(rng, size, distance)
    else:
        distance = float(rng.uniform(0.5, 1.5))
        kind, starts, goals = (se2_poses if group == "SE2" else se3_poses)(rng, size, distance)
    names = [f"a{i}" for i in range(size)]
    graph, edges = edge_lines(rng, names, distance)
    lines = [
        f"# Campaign scenario {index} of seed {seed}: {group}, {size} agents, {kind}, graph {graph}.",
        f'name = "campaign-{index:03d}"',
        f'group = "{group}"',
        f"horizon = {float(rng.uniform(5.0, 20.0))!r}",
        f'metric = "{rng.choice(["trace", "identity"])}"',
        "",
        "[formation]",
        f'graph = "{graph}"',
        f"safety_distance = {distance!r}",
    ]
    for name, start, goal in zip(names, starts, goals, strict=True):
        sigma = float(np.exp(rng.uniform(np.log(0.2), np.log(5.0))))
        lines += ["", "[[agent]]", f'name = "{name}"', f"start = {toml_list(start)}"]
        lines += [f"goal = {toml_list(goal)}", f"sigma = {sigma!r}"]
    lines += edges
    lines += ["", "[solver]", 'method = "indirect"', f"intervals = {INTERVALS}", ""]
    return Case(index, group, size, kind, "\n".join(lines))


def generate(count: int, seed: int) -> list[Case]:
    """Scenarios ``0 .. count-1`` of ``seed``."""
    return [generate_case(seed, index) for index in range(count)]


def first_cases(seed: int, count: int, max_size: int | None = None) -> list[Case]:
    """The first ``count`` scenarios of ``seed`` whose team has at most ``max_size`` agents
    (None: any size), in index order."""
    cases, index = [], 0
    while len(cases) < count:
        case = generate_case(seed, index)
        if max_size is None or case.size <= max_size:
            cases.append(case)
        index += 1
    return cases
