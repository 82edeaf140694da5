"""Scenario files (TOML): the product's contract with users.

The format is documented in ``docs/scenario-format.md``. :func:`load_scenario` validates the
whole file and raises one :class:`ScenarioError` that lists every problem, each naming its
field (``agent[2].start``; array indices count from 0) and what was expected: first the schema
(:mod:`lieswarm.io.schema`), then the meaning of the values (:mod:`lieswarm.io.checks`), then
the problem's feasibility (:meth:`~lieswarm.model.problem.FormationProblem.validate`).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lieswarm.groups import group_by_name
from lieswarm.io import checks
from lieswarm.io.schema import ScenarioError, ScenarioFile, read_tables
from lieswarm.model.agents import Agent
from lieswarm.model.formation import Formation
from lieswarm.model.potentials import CollisionBarrier, is_obstacle_barrier
from lieswarm.model.problem import FormationProblem
from lieswarm.solvers.common import DEFAULT_SOLVER, METHODS, NLP_SOLVERS

__all__ = [
    "METHODS",
    "NLP_SOLVERS",
    "Scenario",
    "ScenarioError",
    "SolverSettings",
    "describe_obstacles",
    "dump_scenario",
    "load_scenario",
    "parse_scenario",
]


# --- what loading gives ----------------------------------------------------------------------
@dataclass(frozen=True)
class SolverSettings:
    """The ``[solver]`` table: the options of :func:`lieswarm.solve`, which its keywords and the
    command line's options override. None: the solver's own default (see ``docs/scenario-format.md``)."""

    method: str = "indirect"
    intervals: int = 200
    solver: str = DEFAULT_SOLVER
    priority: tuple[str, ...] | None = None
    explore: int | None = None
    tolerance: float | None = None
    max_iterations: int | None = None
    time_limit: float | None = None


@dataclass(frozen=True)
class Scenario:
    """A loaded scenario: the problem and the solver settings, plus what the file said."""

    name: str
    problem: FormationProblem
    solver: SolverSettings
    group: str
    metric: Any
    actuated: tuple[int, ...]
    graph: str
    safety_distance: float
    sigma: float
    agent_sigmas: tuple[float | None, ...]
    agent_poses: tuple[tuple[np.ndarray, np.ndarray], ...]
    edges: tuple[dict, ...] = field(default_factory=tuple)
    source: str | None = None


def parse_scenario(data: dict, *, source: str | None = None, normalize_quaternions: bool = False) -> Scenario:
    """Validate a scenario given as a dict (as ``tomllib`` reads it).

    Parameters
    ----------
    data
        The parsed TOML document.
    source
        File name used in error messages.
    normalize_quaternions
        Rescale start/goal quaternions to unit norm instead of rejecting those whose norm
        differs from 1 by more than 1e-6.

    Raises
    ------
    ScenarioError
        Listing every problem found.
    """
    table = read_tables(data, source)
    group = group_by_name(table.group)
    actuated, errors = checks.check_actuated(table, group)
    errors += checks.check_metric(table, actuated)
    poses, pose_errors = checks.check_poses(table, group, normalize_quaternions)
    errors += pose_errors + checks.check_name(table)
    names, name_errors = checks.check_agent_names(table)
    edge_overrides, edge_errors = checks.check_edges(table, names)
    priority, solver_errors = checks.check_solver(table, names)
    obstacles, obstacle_errors = checks.check_obstacles(table, group, names, poses)
    errors += name_errors + edge_errors + checks.check_chords(table) + solver_errors + obstacle_errors
    if errors:
        raise ScenarioError(errors, source)

    default_sigma = table.formation.sigma
    agents = [
        Agent(
            name=agent.name,
            group=group,
            start=poses[index]["start"],
            goal=poses[index]["goal"],
            actuated=actuated,
            metric=table.metric,
            sigma=agent.sigma if agent.sigma is not None else default_sigma,
        )
        for index, agent in enumerate(table.agent)
    ]
    formation = _build_formation(table, agents, edge_overrides)
    problem = FormationProblem(agents, table.horizon, formation, obstacles)
    issues = problem.validate()
    if issues:
        raise ScenarioError([str(issue) for issue in issues], source)

    settings = SolverSettings(
        method=table.solver.method,
        intervals=table.solver.intervals,
        solver=table.solver.solver,
        priority=priority,
        explore=table.solver.explore,
        tolerance=table.solver.tolerance,
        max_iterations=table.solver.max_iterations,
        time_limit=table.solver.time_limit,
    )
    return Scenario(
        name=table.name or (Path(source).stem if source else "scenario"),
        problem=problem,
        solver=settings,
        group=table.group,
        metric=table.metric,
        actuated=actuated,
        graph=table.formation.graph,
        safety_distance=table.formation.safety_distance,
        sigma=table.formation.sigma,
        agent_sigmas=tuple(agent.sigma for agent in table.agent),
        agent_poses=tuple((entry["start"], entry["goal"]) for entry in poses),
        edges=tuple(edge_overrides.values()),
        source=source,
    )


def _build_formation(table: ScenarioFile, agents: list[Agent], overrides: dict) -> Formation:
    order = {agent.name: index for index, agent in enumerate(agents)}
    default_distance = table.formation.safety_distance

    def barrier(pair: tuple[str, str]) -> CollisionBarrier:
        override = overrides.get(frozenset(pair), {})
        distance = override.get("safety_distance") or default_distance
        # σ_ij: the edge's own, else the later agent's (which itself defaults to [formation].sigma).
        later = max(pair, key=order.__getitem__)
        sigma = override.get("sigma") or agents[order[later]].sigma
        return CollisionBarrier(distance, sigma)

    names = [agent.name for agent in agents]
    if table.formation.graph == "complete":
        pairs = [(names[i], names[j]) for i in range(len(names)) for j in range(i + 1, len(names))]
    else:
        pairs = [override["agents"] for override in overrides.values()]
    return Formation.from_edges(names, [(a, b, (barrier((a, b)),)) for a, b in pairs])


def load_scenario(path: str | Path, *, normalize_quaternions: bool = False) -> Scenario:
    """Read and validate a scenario file.

    Raises
    ------
    ScenarioError
        For an unreadable file, invalid TOML, or any invalid field (all of them listed).
    """
    path = Path(path)
    try:
        text = path.read_bytes()
    except OSError as error:
        raise ScenarioError([f"cannot read the file: {error.strerror or error}"], str(path)) from None
    try:
        data = tomllib.loads(text.decode("utf-8"))
    except UnicodeDecodeError:
        raise ScenarioError(["expected a UTF-8 text file"], str(path)) from None
    except tomllib.TOMLDecodeError as error:
        raise ScenarioError([f"invalid TOML: {error}"], str(path)) from None
    except ValueError as error:  # an integer beyond Python's 4300 digits, which tomllib lets through
        raise ScenarioError([f"invalid TOML: {str(error).split(';')[0]}"], str(path)) from None
    except RecursionError:
        raise ScenarioError(["invalid TOML: arrays or tables nested too deeply to read"], str(path)) from None
    return parse_scenario(data, source=str(path), normalize_quaternions=normalize_quaternions)


def describe_obstacles(problem: FormationProblem) -> list[str]:
    """``lieswarm check``'s lines on the obstacles: each one's potential and agents, and the
    clearance of each agent it acts on at its start and goal (none without obstacles)."""
    if not problem.obstacles:
        return []
    lines = [f"  obstacles ({len(problem.obstacles)}):"]
    for index, obstacle in enumerate(problem.obstacles):
        acted = "every agent" if obstacle.agents is None else ", ".join(obstacle.agents)
        lines.append(f"    {obstacle.name}: {obstacle.potential.describe()}, acting on {acted}")
        for term in problem.obstacle_terms:
            if term.obstacle != index:
                continue
            agent = problem.agents[term.agent]
            start, goal = (term.potential.clearance(agent.position(g)) for g in (agent.start, agent.goal))
            if start is not None:
                lines.append(f"      {agent.name}: clearance {start:.4g} at start, {goal:.4g} at goal")
    return lines


# --- writing ------------------------------------------------------------------------------------
def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        escaped = value.replace("\\", "\\\\").replace('"', '\\"')
        # TOML basic strings may not hold control characters (other than tab) unescaped.
        escaped = "".join(
            f"\\u{ord(char):04X}" if (ord(char) < 0x20 and char != "\t") or ord(char) == 0x7F else char
            for char in escaped
        )
        return f'"{escaped}"'
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    if isinstance(value, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_value(item) for item in value) + "]"
    raise TypeError(f"cannot write {value!r} to TOML")


def dump_scenario(scenario: Scenario) -> str:
    """TOML text that :func:`load_scenario` reads back into an equal scenario."""
    lines = [
        f"name = {_toml_value(scenario.name)}",
        f"group = {_toml_value(scenario.group)}",
        f"horizon = {_toml_value(scenario.problem.horizon)}",
        f"metric = {_toml_value(scenario.metric)}",
        f"actuated = {_toml_value(list(scenario.actuated))}",
        "",
        "[formation]",
        f"graph = {_toml_value(scenario.graph)}",
        f"safety_distance = {_toml_value(scenario.safety_distance)}",
        f"sigma = {_toml_value(scenario.sigma)}",
    ]
    for agent, sigma, (start, goal) in zip(
        scenario.problem.agents, scenario.agent_sigmas, scenario.agent_poses, strict=True
    ):
        lines += ["", "[[agent]]", f"name = {_toml_value(agent.name)}"]
        lines.append(f"start = {_toml_value(start)}")
        lines.append(f"goal = {_toml_value(goal)}")
        if sigma is not None:
            lines.append(f"sigma = {_toml_value(sigma)}")
    for edge in scenario.edges:
        lines += ["", "[[edge]]", f"agents = {_toml_value(list(edge['agents']))}"]
        for key in ("safety_distance", "sigma"):
            if edge.get(key) is not None:
                lines.append(f"{key} = {_toml_value(edge[key])}")
    for obstacle in scenario.problem.obstacles:
        if not is_obstacle_barrier(obstacle.potential):
            raise ValueError(
                f"obstacle {obstacle.name!r}: a scenario file holds ObstacleBarrier balls only, "
                f"not {type(obstacle.potential).__name__}"
            )
        barrier = obstacle.potential
        lines += ["", "[[obstacle]]", f"name = {_toml_value(obstacle.name)}"]
        lines.append(f"center = {_toml_value(list(barrier.center))}")
        lines.append(f"radius = {_toml_value(barrier.radius)}")
        lines.append(f"sigma = {_toml_value(barrier.sigma)}")
        if obstacle.agents is not None:
            lines.append(f"agents = {_toml_value(list(obstacle.agents))}")
    settings = scenario.solver
    lines += [
        "",
        "[solver]",
        f"method = {_toml_value(settings.method)}",
        f"intervals = {_toml_value(settings.intervals)}",
        f"solver = {_toml_value(settings.solver)}",
    ]
    if settings.priority is not None:
        lines.append(f"priority = {_toml_value(list(settings.priority))}")
    if settings.explore is not None:
        lines.append(f"explore = {_toml_value(settings.explore)}")
    if settings.tolerance is not None:
        lines.append(f"tolerance = {_toml_value(settings.tolerance)}")
    if settings.max_iterations is not None:
        lines.append(f"max_iterations = {_toml_value(settings.max_iterations)}")
    if settings.time_limit is not None:
        lines.append(f"time_limit = {_toml_value(settings.time_limit)}")
    return "\n".join(lines) + "\n"
