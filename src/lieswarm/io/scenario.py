"""Scenario files (TOML): the product's contract with users.

The format is documented in ``docs/scenario-format.md``. :func:`load_scenario` validates the
whole file and raises one :class:`ScenarioError` that lists every problem, each naming its
field (``agent[2].start``; array indices count from 0) and what was expected.
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, FiniteFloat, ValidationError, field_validator

from lieswarm.groups import group_by_name
from lieswarm.model.agents import Agent
from lieswarm.model.formation import Formation
from lieswarm.model.potentials import MAX_SAFETY_DISTANCE, CollisionBarrier
from lieswarm.model.problem import FormationProblem
from lieswarm.solvers.common import MAX_INTERVALS

__all__ = [
    "Scenario",
    "ScenarioError",
    "SolverSettings",
    "dump_scenario",
    "load_scenario",
    "parse_scenario",
]

Positive = Annotated[FiniteFloat, Field(gt=0)]
#: Safety distances: positive, and small enough that d² is a finite double.
Distance = Annotated[FiniteFloat, Field(gt=0, le=MAX_SAFETY_DISTANCE)]


class ScenarioError(ValueError):
    """An invalid scenario. ``errors`` holds one ``"field: expected ..."`` line per problem."""

    def __init__(self, errors: Sequence[str], source: str | None = None):
        self.errors = list(errors)
        self.source = source
        prefix = f"{source}: " if source else ""
        super().__init__("\n".join(prefix + line for line in self.errors))


# --- the file's schema (structure and types; meaning is checked afterwards) ----------------
class _Table(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)


class _FormationTable(_Table):
    graph: Literal["complete", "edges"] = "complete"
    safety_distance: Distance = 1.0
    sigma: Positive = 1.0


class _AgentTable(_Table):
    name: Annotated[str, Field(min_length=1)]
    start: list[FiniteFloat]
    goal: list[FiniteFloat]
    sigma: Positive | None = None


class _EdgeTable(_Table):
    agents: list[str]
    safety_distance: Distance | None = None
    sigma: Positive | None = None


class _SolverTable(_Table):
    method: Literal["direct", "indirect", "prioritized"] = "indirect"
    intervals: Annotated[int, Field(ge=2, le=MAX_INTERVALS)] = 200
    solver: Literal["ipopt", "fatrop"] = "ipopt"
    priority: list[str] | None = None
    explore: Annotated[int, Field(ge=0)] | None = None
    tolerance: Annotated[FiniteFloat, Field(gt=0, lt=1)] | None = None
    max_iterations: Annotated[int, Field(ge=1)] | None = None


class _ScenarioFile(_Table):
    name: Annotated[str, Field(min_length=1)] | None = None
    group: Literal["SE2", "SO3", "SE3"]
    horizon: Positive
    metric: Any = "trace"
    actuated: list[Annotated[int, Field(ge=0)]] | None = None
    formation: _FormationTable = Field(default_factory=_FormationTable)
    agent: Annotated[list[_AgentTable], Field(min_length=1)]
    edge: list[_EdgeTable] = Field(default_factory=list)
    solver: _SolverTable = Field(default_factory=_SolverTable)

    @field_validator("metric")
    @classmethod
    def _metric(cls, value):
        if value in ("trace", "identity"):
            return value
        if (
            isinstance(value, list)
            and value
            and all(
                isinstance(w, (int, float)) and not isinstance(w, bool) and math.isfinite(w) and w > 0 for w in value
            )
        ):
            return [float(w) for w in value]
        raise ValueError(f'expected "trace", "identity" or a list of positive weights [w1, ..., wm], got {value!r}')


# --- what loading gives ----------------------------------------------------------------------
@dataclass(frozen=True)
class SolverSettings:
    """The ``[solver]`` table: defaults that command-line options override."""

    method: str = "indirect"
    intervals: int = 200
    solver: str = "ipopt"
    priority: tuple[str, ...] | None = None
    explore: int | None = None
    tolerance: float | None = None
    max_iterations: int | None = None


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


def _format_location(location: Sequence[Any], *, last_is_key: bool = False) -> str:
    text = ""
    for position, part in enumerate(location):
        if isinstance(part, int):
            text += f"[{part}]"
        elif (
            isinstance(part, str)
            and not (last_is_key and position == len(location) - 1)  # a user's key, e.g. `int = 3`
            and (part.startswith(("literal[", "list[", "constrained")) or part in ("float", "int", "str"))
        ):
            continue  # union branch tags added by pydantic
        else:
            text += ("." if text else "") + str(part)
    return text or "(file)"


def _describe(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


_ALLOWED_KEYS = {
    "": ["name", "group", "horizon", "metric", "actuated", "formation", "agent", "edge", "solver"],
    "formation": list(_FormationTable.model_fields),
    "agent": list(_AgentTable.model_fields),
    "edge": list(_EdgeTable.model_fields),
    "solver": list(_SolverTable.model_fields),
}


def _pydantic_message(error: dict) -> str:
    kind = error["type"]
    context = error.get("ctx") or {}
    given = error.get("input")
    if kind == "missing":
        return "required field is missing"
    if kind == "extra_forbidden":
        table = next((str(p) for p in reversed(error["loc"][:-1]) if isinstance(p, str)), "")
        allowed = _ALLOWED_KEYS.get(table, _ALLOWED_KEYS[""])
        return f"unknown field; expected one of {', '.join(allowed)}"
    if kind in ("float_type", "float_parsing"):
        return f"expected a number, got {_describe(given)}"
    if kind == "finite_number":
        return f"expected a finite number, got {_describe(given)}"
    if kind in ("int_type", "int_parsing", "int_from_float"):
        return f"expected an integer, got {_describe(given)}"
    if kind == "string_type":
        return f"expected a string, got {_describe(given)}"
    if kind == "list_type":
        return f"expected a list, got {_describe(given)}"
    if kind == "literal_error":
        return f"expected {context.get('expected')}, got {_describe(given)}"
    if kind == "greater_than":
        return f"expected a number > {context.get('gt')}, got {_describe(given)}"
    if kind == "greater_than_equal":
        return f"expected a number >= {context.get('ge')}, got {_describe(given)}"
    if kind == "less_than":
        return f"expected a number < {context.get('lt')}, got {_describe(given)}"
    if kind == "less_than_equal":
        return f"expected a number <= {context.get('le')}, got {_describe(given)}"
    if kind == "too_short":
        count = context.get("min_length")
        found = len(given) if isinstance(given, (list, tuple, str)) else 0
        return f"expected at least {count} {'entry' if count == 1 else 'entries'}, got {found}"
    if kind == "string_too_short":
        return f"expected a non-empty string, got {_describe(given)}"
    if kind in ("model_type", "dict_type"):
        return f"expected a table, got {_describe(given)}"
    if kind == "value_error":
        return str(error["msg"]).removeprefix("Value error, ")
    return f"{error['msg']}, got {_describe(given)}"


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
    try:
        table = _ScenarioFile.model_validate(data)
    except ValidationError as error:
        lines = []
        for item in error.errors():
            where = _format_location(item["loc"], last_is_key=item["type"] == "extra_forbidden")
            line = f"{where}: {_pydantic_message(item)}"
            if line not in lines:
                lines.append(line)
        raise ScenarioError(lines, source) from None

    errors: list[str] = []
    group = group_by_name(table.group)
    dimension = group.dimension
    actuated = tuple(table.actuated) if table.actuated is not None else group.default_actuated
    if table.actuated is not None:
        if not actuated:
            errors.append("actuated: expected at least one basis index")
        elif any(index >= dimension for index in actuated):
            errors.append(
                f"actuated: expected indices in 0..{dimension - 1} for {group.name} "
                f"({', '.join(group.basis_names)}), got {list(actuated)}"
            )
        elif len(set(actuated)) != len(actuated):
            errors.append(f"actuated: expected distinct indices, got {list(actuated)}")
    if isinstance(table.metric, list) and len(table.metric) != len(actuated):
        errors.append(
            f"metric: expected {len(actuated)} weights (one per actuated direction {list(actuated)}), "
            f"got {len(table.metric)}"
        )

    labels = ", ".join(group.pose_labels)
    poses: list[dict[str, np.ndarray]] = []
    for index, agent in enumerate(table.agent):
        entry = {}
        for key in ("start", "goal"):
            values = np.asarray(getattr(agent, key), dtype=float)
            where = f"agent[{index}].{key}"
            if values.shape != (group.pose_size,):
                errors.append(
                    f"{where}: expected {group.pose_size} numbers [{labels}] for {group.name}, got {values.size}"
                )
                continue
            if normalize_quaternions and group.name in ("SO3", "SE3"):  # SE2 poses have no quaternion
                if np.linalg.norm(values[-4:]) == 0:
                    errors.append(f"{where}: expected a nonzero quaternion")
                    continue
                values = group.normalize_pose(values)
            reason = group.validate_pose(values)
            if reason:
                errors.append(f"{where}: {reason}")
                continue
            entry[key] = values
        poses.append(entry)

    separators = sorted({"/", os.sep, os.altsep} - {None})
    if table.name is not None and (
        any(separator in table.name for separator in separators) or table.name in (".", "..")
    ):
        # The name is the default output directory, results/<name>/: it must stay inside it.
        shown = " or ".join(repr(separator) for separator in separators)
        errors.append(f"name: expected a name without {shown} that is not '.' or '..', got {table.name!r}")

    names: dict[str, int] = {}
    for index, agent in enumerate(table.agent):
        if agent.name in names:
            errors.append(
                f"agent[{index}].name: expected a unique name, {agent.name!r} is also agent[{names[agent.name]}]"
            )
        else:
            names[agent.name] = index

    edge_overrides: dict[frozenset, dict] = {}
    for index, edge in enumerate(table.edge):
        where = f"edge[{index}].agents"
        if len(edge.agents) != 2:
            errors.append(f"{where}: expected two agent names, got {len(edge.agents)}")
            continue
        unknown = [name for name in edge.agents if name not in names]
        if unknown:
            errors.append(f"{where}: names unknown agent {unknown[0]!r}; agents are {list(names)}")
            continue
        if edge.agents[0] == edge.agents[1]:
            errors.append(f"{where}: expected two different agents, got {edge.agents[0]!r} twice")
            continue
        key = frozenset(edge.agents)
        if key in edge_overrides:
            errors.append(f"{where}: the pair {edge.agents[0]!r}-{edge.agents[1]!r} is listed twice")
            continue
        edge_overrides[key] = {
            "agents": tuple(edge.agents),
            "safety_distance": edge.safety_distance,
            "sigma": edge.sigma,
        }

    if table.group == "SO3":
        # Pointing directions are unit vectors: chords are at most 2 (theory §3).
        distances = [("formation.safety_distance", table.formation.safety_distance)] + [
            (f"edge[{index}].safety_distance", edge.safety_distance)
            for index, edge in enumerate(table.edge)
            if edge.safety_distance is not None
        ]
        for where, distance in distances:
            if distance >= 2:
                errors.append(
                    f"{where}: expected a chord length < 2 on the unit sphere for SO3 pointing agents, got {distance:g}"
                )

    priority = None
    if table.solver.priority is not None:
        priority = tuple(table.solver.priority)
        unknown = [name for name in priority if name not in names]
        if unknown:
            errors.append(f"solver.priority: names unknown agent {unknown[0]!r}; agents are {list(names)}")
        elif sorted(priority) != sorted(names):
            errors.append(f"solver.priority: expected every agent exactly once, got {list(priority)}")
    if table.solver.method == "prioritized" and table.solver.explore:
        errors.append(
            f'solver.explore: expected 0 or no value with method = "prioritized" (it plans the agents one at a '
            f"time and does not explore), got {table.solver.explore}"
        )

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
    problem = FormationProblem(agents, table.horizon, formation)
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


def _build_formation(table: _ScenarioFile, agents: list[Agent], overrides: dict) -> Formation:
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
    return parse_scenario(data, source=str(path), normalize_quaternions=normalize_quaternions)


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
    return "\n".join(lines) + "\n"
