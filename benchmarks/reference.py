"""An independent multi-start reference for benchmarks/optima.py (issue 21).

It shares no code with ``lieswarm.explore`` or ``lieswarm.guesses``: it uses only the model, the
groups' exp/log, :func:`lieswarm.solvers.direct.solve` and the ``Guess`` type that solve takes.

Each start perturbs every agent's straight path at random, smoothly:

- a speed profile (:func:`progress`): random harmonics, and sometimes a late departure or an
  early arrival, so that agents wait or hurry somewhere along the way;
- zero to two lateral bumps of random sign, size (a fraction to a few safety distances) and timing,
  normal to the path (SE(2): the normal of the segment; SE(3): a random direction normal to it;
  SO(3): the pointing direction pushed sideways of its great-circle motion);
- the rotation interpolated in the algebra, the short way or the long way round (``θ - 2π sign θ``
  about the same axis); SE(2) headings may also follow the path's tangent in the middle.

The agents are drawn one at a time in a random order; an agent whose path leaves a barrier's
domain against one already drawn (``|p_i - p_j| < CLEAR_FACTOR d`` at a knot) is redrawn, at most
``AGENT_TRIES`` times, after which the whole start is redrawn, at most ``START_TRIES`` times;
then it is skipped and counted. Start ``k`` of case ``name`` and seed ``s`` is drawn from
``numpy.random.default_rng([s, crc32(name), k])`` alone.
"""

from __future__ import annotations

import time
import zlib
from dataclasses import dataclass, field

import numpy as np

from lieswarm.groups import SO3
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.windings import winding_classes
from lieswarm.solvers.direct import Guess, solve

__all__ = [
    "AGENT_TRIES",
    "CLEAR_FACTOR",
    "GENERATOR",
    "STARTS",
    "START_TRIES",
    "AgentDraw",
    "Search",
    "Start",
    "agent_path",
    "describe_start",
    "draw_agent",
    "draw_start",
    "independent_search",
    "pair_margins",
]

STARTS = 64
AGENT_TRIES = 40
START_TRIES = 30
# A start keeps every pair at least this many safety distances apart at the knots: its barrier
# then starts at V ≤ σ / (2 · 0.1 d²), finite and moderate, inside the domain φ > 0.
CLEAR_FACTOR = 1.05
# Bump sizes, in safety distances of the agent (SO(3): radians per unit chord), log-uniform.
BUMP_RANGE = (0.25, 3.0)
# Speed-profile harmonics and the bound on Σ|a_k| that keeps s(τ) strictly increasing.
HARMONICS = 3
SPEED_SPREAD = 0.85
# Probability of each number of bumps (0, 1, 2).
BUMP_COUNTS = (0.2, 0.55, 0.25)
LONG_WAY_PROBABILITY = 0.3
TANGENT_PROBABILITY = 0.5
# Probability that an agent leaves late or arrives early (moves in a sub-window of [0, T]).
WINDOW_PROBABILITY = 0.4
# SO(3)'s exp/log serve the rotation blocks of SE(3) and SO(3) agents alike.
ROTATIONS = SO3()
# The step in progress of the central differences that give path tangents.
STEP = 1e-4
# Bumped when the draws change: part of the stored references' fingerprint.
GENERATOR = 1


@dataclass(frozen=True)
class AgentDraw:
    """One agent's perturbation: speed harmonics and the time window ``(τ₀, τ₁)`` it moves in, bumps ``(amplitude, centre, width)`` with
    their unit directions ``(dim,)`` (SO(3): unused), the long way round, tangent headings."""

    speed: tuple[float, ...]
    window: tuple[float, float]
    bumps: tuple[tuple[float, float, float], ...]
    directions: tuple[np.ndarray, ...]
    long_way: bool
    tangent: bool


@dataclass
class Start:
    """A start: its configurations ``(K+1, n, n)`` per agent (empty when skipped), the draws
    that made them (in agent order) and how many redraws it took."""

    configurations: list[np.ndarray]
    draws: list[AgentDraw]
    redraws: int

    @property
    def skipped(self) -> bool:
        return not self.configurations


@dataclass
class Search:
    """What the independent search found on one case."""

    best_cost: float
    best_classes: dict[str, int]
    best_start: int
    converged: int
    skipped: int
    redraws: int
    distinct: int
    time_s: float
    costs: list[float] = field(default_factory=list)


# ---------------------------------------------------------------- the draws


def progress(speed: tuple[float, ...], window: tuple[float, float], tau: np.ndarray) -> np.ndarray:
    """``s(τ) = u + Σ_k a_k sin(kπu) / (kπ)`` of ``u``, the smoothstep of ``τ`` across ``window``
    (at rest before and after it): ``s(0) = 0``, ``s(1) = 1``, nondecreasing. ``(M,)``."""
    lower, upper = window
    u = np.clip((tau - lower) / (upper - lower), 0.0, 1.0)
    u = u * u * (3.0 - 2.0 * u)
    s = u.copy()
    for k, a in enumerate(speed, start=1):
        s += a * np.sin(k * np.pi * u) / (k * np.pi)
    return s


def bump_shape(centre: float, width: float, tau: np.ndarray) -> np.ndarray:
    """A bump ``(M,)`` of peak 1 near ``centre``, zero at ``τ = 0`` and ``τ = 1``."""
    shape = np.exp(-0.5 * ((tau - centre) / width) ** 2) * np.sin(np.pi * tau)
    return shape / shape.max()


def unit_normal(rng: np.random.Generator, direction: np.ndarray) -> np.ndarray:
    """A random unit vector normal to ``direction`` ``(dim,)`` (any unit vector when it vanishes)."""
    dim = direction.size
    length = np.linalg.norm(direction)
    if dim == 2 and length > 1e-9:
        return np.array([-direction[1], direction[0]]) / length
    vector = rng.normal(size=dim)
    if length > 1e-9:
        axis = direction / length
        vector -= (vector @ axis) * axis
    return vector / np.linalg.norm(vector)


def agent_scale(problem: FormationProblem, index: int) -> float:
    """The largest safety distance of the agent's barriers (1 when it has none)."""
    distances = [
        float(getattr(item.potential, "safety_distance", 0.0))
        for item in problem.barrier_interactions
        if index in (item.first, item.second)
    ]
    return max(distances, default=0.0) or 1.0


def draw_agent(rng: np.random.Generator, problem: FormationProblem, index: int) -> AgentDraw:
    """One random perturbation of agent ``index``'s straight path."""
    agent = problem.agents[index]
    raw = rng.uniform(-1.0, 1.0, size=HARMONICS)
    speed = tuple(raw * rng.uniform(0.0, SPEED_SPREAD) / np.abs(raw).sum())
    window = (0.0, 1.0)
    if rng.uniform() < WINDOW_PROBABILITY:
        window = (float(rng.uniform(0.0, 0.4)), float(rng.uniform(0.6, 1.0)))
    scale = agent_scale(problem, index)
    count = int(rng.choice(len(BUMP_COUNTS), p=BUMP_COUNTS))
    bumps, directions = [], []
    for _ in range(count):
        size = scale * float(np.exp(rng.uniform(*np.log(BUMP_RANGE))))
        sign = 1.0 if rng.uniform() < 0.5 else -1.0
        bumps.append((sign * size, float(rng.uniform(0.2, 0.8)), float(rng.uniform(0.12, 0.4))))
        if agent.group.name in ("SE2", "SE3"):
            start, goal = agent.group.position(agent.start), agent.group.position(agent.goal)
            directions.append(unit_normal(rng, np.asarray(goal - start, dtype=float)))
        else:
            directions.append(np.zeros(3))
    return AgentDraw(
        speed,
        window,
        tuple(bumps),
        tuple(directions),
        bool(rng.uniform() < LONG_WAY_PROBABILITY),
        bool(agent.group.name == "SE2" and rng.uniform() < TANGENT_PROBABILITY),
    )


# ---------------------------------------------------------------- the paths


def rotation_increment(group, start: np.ndarray, goal: np.ndarray, long_way: bool) -> np.ndarray:
    """The rotation from ``start`` to ``goal`` in the body frame: an angle ``(1,)`` (SE(2)) or a
    rotation vector ``(3,)``, the short way or the long way round (same axis, ``θ - 2π sign θ``)."""
    if group.name == "SE2":
        relative = start[:2, :2].T @ goal[:2, :2]
        angle = float(np.arctan2(relative[1, 0], relative[0, 0]))
        if long_way:
            angle -= 2 * np.pi * (1.0 if angle >= 0 else -1.0)
        return np.array([angle])
    vector = np.asarray(ROTATIONS.log(start[:3, :3].T @ goal[:3, :3]), dtype=float).reshape(3)
    if not long_way:
        return vector
    angle = np.linalg.norm(vector)
    axis = vector / angle if angle > 1e-9 else np.array([0.0, 0.0, 1.0])
    return axis * (angle - 2 * np.pi)


def rotations(group, start: np.ndarray, increment: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``R(s) = R₀ exp(s ω)`` ``(M, r, r)`` for the increment of :func:`rotation_increment`."""
    if group.name == "SE2":
        angles = s * increment[0]
        steps = np.stack([[np.cos(angles), -np.sin(angles)], [np.sin(angles), np.cos(angles)]]).transpose(2, 0, 1)
        return start[:2, :2] @ steps
    return np.array([start[:3, :3] @ np.asarray(ROTATIONS.exp(value * increment), dtype=float) for value in s])


def tangent_headings(angles: np.ndarray, tangents: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Headings ``(M,)`` blended from ``angles`` at the ends to the direction of ``tangents``
    ``(M, 2)`` in the middle of the path (weights in the path's progress ``s``)."""
    moving = np.linalg.norm(tangents, axis=1) > 1e-9
    offset = np.unwrap(np.where(moving, np.arctan2(tangents[:, 1], tangents[:, 0]) - angles, 0.0))
    middle = int(np.argmin(np.abs(s - 0.5)))
    offset -= 2 * np.pi * np.round(offset[middle] / (2 * np.pi))
    weight = np.where(moving, 1.0 - (1.0 - np.sin(np.pi * s)) ** 4, 0.0)
    return angles + weight * offset


def translations(draw: AgentDraw, p0: np.ndarray, p1: np.ndarray, s: np.ndarray) -> np.ndarray:
    """The straight path ``p0 → p1`` bent by the bumps, at progress ``s``: ``(M, dim)``."""
    positions = p0 + s[:, None] * (p1 - p0)
    for (amplitude, centre, width), direction in zip(draw.bumps, draw.directions, strict=True):
        positions += amplitude * bump_shape(centre, width, s)[:, None] * direction
    return positions


def agent_path(problem: FormationProblem, index: int, draw: AgentDraw, knots: int) -> np.ndarray:
    """Agent ``index``'s configurations ``(knots, n, n)`` for ``draw``: the bumps and headings are
    functions of the progress ``s`` along the path, the speed profile maps time to ``s``."""
    agent = problem.agents[index]
    group = agent.group
    start, goal = np.asarray(agent.start, dtype=float), np.asarray(agent.goal, dtype=float)
    s = progress(draw.speed, draw.window, np.linspace(0.0, 1.0, knots))
    increment = rotation_increment(group, start, goal, draw.long_way)
    if group.name == "SO3":
        return pushed_sideways(start, increment, draw, s)
    turns = rotations(group, start, increment, s)
    dim = 2 if group.name == "SE2" else 3
    p0, p1 = start[:dim, dim], goal[:dim, dim]
    positions = translations(draw, p0, p1, s)
    if draw.tangent:
        tangents = translations(draw, p0, p1, s + STEP) - translations(draw, p0, p1, s - STEP)
        angles = start_angle(start) + s * increment[0]
        turns = rotations(group, np.eye(3), np.array([1.0]), tangent_headings(angles, tangents, s))
    path = np.tile(np.eye(dim + 1), (knots, 1, 1))
    path[:, :dim, :dim] = turns
    path[:, :dim, dim] = positions
    path[0], path[-1] = start, goal
    return path


def start_angle(g: np.ndarray) -> float:
    """The heading of an SE(2) configuration."""
    return float(np.arctan2(g[1, 0], g[0, 0]))


def pushed_sideways(start: np.ndarray, increment: np.ndarray, draw: AgentDraw, s: np.ndarray) -> np.ndarray:
    """SO(3): ``exp(β(s) â(s)) R(s)`` with ``R(s) = R₀ exp(s ω)``, ``â`` the unit direction in which
    the pointing direction ``R e₁`` moves (so the bumps ``β`` push it normal to its path on the
    sphere; a fixed axis normal to it where it does not move)."""
    turns = rotations(ROTATIONS, start, increment, s)
    pointing = turns[:, :, 0]
    ahead, behind = (rotations(ROTATIONS, start, increment, s + step)[:, :, 0] for step in (STEP, -STEP))
    motion = ahead - behind
    fallback = np.cross(pointing, np.array([0.3, -0.5, 0.8]))
    still = np.linalg.norm(motion, axis=1) < 1e-9
    motion[still] = fallback[still]
    axes = motion / np.linalg.norm(motion, axis=1, keepdims=True)
    beta = np.zeros_like(s)
    for amplitude, centre, width in draw.bumps:
        beta += amplitude * bump_shape(centre, width, s)
    path = np.array(
        [np.asarray(ROTATIONS.exp(b * a), dtype=float) @ r for b, a, r in zip(beta, axes, turns, strict=True)]
    )
    path[0], path[-1] = turns[0], turns[-1]
    return path


# ---------------------------------------------------------------- the domain


def pair_margins(problem: FormationProblem, paths: dict[int, np.ndarray], first: int, second: int) -> np.ndarray:
    """``|p_i - p_j|² - (CLEAR_FACTOR d)²`` ``(M,)`` at every knot, the smallest over the pair's
    barriers (a barrier without a safety distance: its own margin φ)."""
    groups = problem.agents[first].group, problem.agents[second].group
    p_i = groups[0].positions(paths[first])
    p_j = groups[1].positions(paths[second])
    squares = np.sum((p_i - p_j) ** 2, axis=1)
    margins = np.full(squares.shape, np.inf)
    for item in problem.barrier_interactions:
        if (item.first, item.second) != (first, second):
            continue
        distance = getattr(item.potential, "safety_distance", None)
        if distance is not None:
            margins = np.minimum(margins, squares - (CLEAR_FACTOR * distance) ** 2)
        else:
            phi = [item.potential.margin(a, b, *groups) for a, b in zip(paths[first], paths[second], strict=True)]
            margins = np.minimum(margins, np.asarray(phi, dtype=float))
    return margins


def barrier_pairs(problem: FormationProblem) -> set[tuple[int, int]]:
    return {(item.first, item.second) for item in problem.barrier_interactions}


def clear_of(problem: FormationProblem, paths: dict[int, np.ndarray], index: int, pairs: set) -> bool:
    """Whether agent ``index`` keeps clear of every agent already in ``paths`` at the inner knots."""
    for other in paths:
        if other == index:
            continue
        pair = (min(index, other), max(index, other))
        if pair in pairs and pair_margins(problem, paths, *pair)[1:-1].min() <= 0:
            return False
    return True


def draw_start(problem: FormationProblem, rng: np.random.Generator, knots: int) -> Start:
    """One start (see the module's docstring): agents drawn in a random order, each redrawn until
    it keeps clear of those before it."""
    pairs = barrier_pairs(problem)
    redraws = 0
    for _ in range(START_TRIES):
        paths: dict[int, np.ndarray] = {}
        draws: dict[int, AgentDraw] = {}
        for index in rng.permutation(problem.size):
            for _ in range(AGENT_TRIES):
                draw = draw_agent(rng, problem, int(index))
                paths[int(index)] = agent_path(problem, int(index), draw, knots)
                if clear_of(problem, paths, int(index), pairs):
                    draws[int(index)] = draw
                    break
                redraws += 1
            else:
                break
        if len(draws) == problem.size:
            order = range(problem.size)
            return Start([paths[i] for i in order], [draws[i] for i in order], redraws)
    return Start([], [], redraws)


def start_rng(seed: int, name: str, start: int) -> np.random.Generator:
    """The generator of start ``start`` of case ``name``: ``default_rng([seed, crc32(name), start])``."""
    return np.random.default_rng([seed, zlib.crc32(name.encode()), start])


def describe_draw(draw: AgentDraw, scale: float) -> str:
    """``draw`` in words, e.g. ``"long way, tangent headings, moves in 0.12-0.85, bumps +1.3d@0.40"``."""
    parts = ["long way" if draw.long_way else "short way"]
    if draw.tangent:
        parts.append("tangent headings")
    if draw.window != (0.0, 1.0):
        parts.append(f"moves in {draw.window[0]:.2f}-{draw.window[1]:.2f}")
    if draw.bumps:
        parts.append("bumps " + " ".join(f"{a / scale:+.2f}d@{c:.2f}" for a, c, _ in draw.bumps))
    return ", ".join(parts)


def describe_start(problem: FormationProblem, seed: int, name: str, start: int, knots: int) -> dict[str, str]:
    """What start ``start`` of case ``name`` drew, per agent name (redrawn from its seed)."""
    drawn = draw_start(problem, start_rng(seed, name, start), knots)
    return {
        agent.name: describe_draw(draw, agent_scale(problem, index))
        for index, (agent, draw) in enumerate(zip(problem.agents, drawn.draws, strict=True))
    }


# ---------------------------------------------------------------- the search


def independent_search(
    problem: FormationProblem, name: str, *, seed: int, starts: int = STARTS, intervals: int = 60
) -> tuple[Search, object]:
    """Solve ``problem`` from ``starts`` independent starts by the direct method on ``intervals``.

    Returns
    -------
    (Search, Solution or None)
        The summary and the cheapest converged solution.
    """
    started = time.perf_counter()
    best, best_start, costs, signatures = None, -1, [], set()
    skipped = redraws = converged = 0
    for k in range(starts):
        start = draw_start(problem, start_rng(seed, name, k), intervals + 1)
        redraws += start.redraws
        if start.skipped:
            skipped += 1
            continue
        solution = solve(problem, guess=Guess(start.configurations, f"independent start {k}"), intervals=intervals)
        if not solution.converged:
            continue
        converged += 1
        costs.append(float(solution.cost))
        signatures.add(tuple(winding_classes(problem, solution).items()))
        if best is None or solution.cost < best.cost:
            best, best_start = solution, k
    search = Search(
        best_cost=float(best.cost) if best is not None else float("nan"),
        best_classes=winding_classes(problem, best) if best is not None else {},
        best_start=best_start,
        converged=converged,
        skipped=skipped,
        redraws=redraws,
        distinct=len(signatures),
        time_s=time.perf_counter() - started,
        costs=costs,
    )
    return search, best
