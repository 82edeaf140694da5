"""The sweep file (``docs/sweeps.md``) and the points it stands for.

A sweep names a scenario file and either a ``[grid]`` (the product of lists of values, each
given by its dotted path into the scenario: ``horizon``, ``formation.sigma``, ``agent.a1.sigma``)
or a ``[random]`` table (teams drawn by :mod:`lieswarm.sweeps.teams`); its ``[solver]`` table
overrides the scenario's. :func:`load_sweep` checks the whole file and every point's scenario
and raises one :class:`~lieswarm.io.schema.ScenarioError` listing each problem, naming its key.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lieswarm.io.scenario import Scenario, ScenarioError, dump_scenario, load_scenario, parse_scenario
from lieswarm.io.schema import AgentTable, EdgeTable, FormationTable, ScenarioFile, SolverTable
from lieswarm.sweeps import teams

__all__ = ["KEYS", "RANDOM_KEYS", "Point", "Sweep", "load_sweep", "parse_sweep", "point_key"]

#: The keys of a sweep file.
KEYS = ("scenario", "grid", "random", "solver", "continuation")
#: The keys of its ``[random]`` table.
RANDOM_KEYS = ("count", "seed", "max_agents")
#: The scenario's top-level keys that hold one value (the others are tables or lists).
SCALAR_KEYS = tuple(
    name for name in ScenarioFile.model_fields if name not in ("actuated", "formation", "agent", "edge", "solver")
)
#: The keys of the scenario's tables that a dotted path may name.
TABLE_KEYS = {
    "formation": tuple(FormationTable.model_fields),
    "solver": tuple(SolverTable.model_fields),
    "agent": tuple(name for name in AgentTable.model_fields if name != "name"),
    "edge": tuple(name for name in EdgeTable.model_fields if name != "agents"),
}
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


@dataclass(frozen=True)
class Point:
    """One point of a sweep: its place in the sweep, the values that make it, its scenario
    (TOML text and loaded) and its key (:func:`point_key`)."""

    index: int
    parameters: dict[str, Any]
    scenario: Scenario
    text: str
    key: str


@dataclass(frozen=True)
class Sweep:
    """A checked sweep file: its points in order, the swept names and whether neighbouring
    grid points warm-start from each other (``continuation``)."""

    source: str
    points: tuple[Point, ...]
    parameters: tuple[str, ...]
    continuation: bool
    #: The ``[grid]`` key along which neighbours continue: the last with several values (None: none).
    axis: str | None = None

    def chains(self) -> list[list[int]]:
        """Indices of points that continue from each other, in order: the runs along
        :attr:`axis` (the other values fixed), or one point each without continuation."""
        if not self.continuation or self.axis is None:
            return [[point.index] for point in self.points]
        runs: dict[str, list[int]] = {}
        for point in self.points:
            others = {name: value for name, value in point.parameters.items() if name != self.axis}
            runs.setdefault(json.dumps(others, sort_keys=True), []).append(point.index)
        return list(runs.values())


def point_key(text: str) -> str:
    """The key of a point: the first 16 hex digits of the SHA-256 of its scenario's TOML text
    (:func:`~lieswarm.io.scenario.dump_scenario`, which holds the ``[solver]`` options)."""
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _quoted(key: str) -> str:
    """A key as TOML writes it: bare, or quoted when it holds a dot or another character."""
    return key if _BARE_KEY.fullmatch(key) else json.dumps(key)


def load_sweep(path: str | Path) -> Sweep:
    """Read and check a sweep file and the scenario it names (relative to the sweep file).

    Raises
    ------
    ScenarioError
        One line per problem, each naming its key (``grid."formation.sigma"[1]``).
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_bytes().decode("utf-8"))
    except OSError as error:
        raise ScenarioError([f"cannot read the file: {error.strerror or error}"], str(path)) from None
    except UnicodeDecodeError:
        raise ScenarioError(["expected a UTF-8 text file"], str(path)) from None
    except (tomllib.TOMLDecodeError, ValueError, RecursionError) as error:
        raise ScenarioError([f"invalid TOML: {str(error).split(';')[0]}"], str(path)) from None
    return parse_sweep(data, source=str(path), base=path.parent)


def parse_sweep(data: dict, *, source: str, base: Path) -> Sweep:
    """Check a sweep given as a dict (as ``tomllib`` reads it); ``base`` is the folder that
    ``scenario`` is relative to."""
    errors = [f"{_quoted(key)}: unknown key; expected one of {', '.join(KEYS)}" for key in data if key not in KEYS]
    continuation = data.get("continuation", True)
    if not isinstance(continuation, bool):
        errors.append(f"continuation: expected true or false, got {continuation!r}")
    solver = data.get("solver", {})
    if not isinstance(solver, dict):
        errors.append("solver: expected a table")
    has_grid, has_random = "grid" in data, "random" in data
    if has_grid == has_random:
        errors.append("grid: expected either a [grid] or a [random] table" + (", not both" if has_grid else ""))
    elif has_grid and "scenario" not in data:
        errors.append("scenario: required with [grid] (the scenario file whose values are swept)")
    elif has_random and "scenario" in data:
        errors.append("scenario: not used with [random] (each random team is a whole scenario)")
    if errors:
        raise ScenarioError(errors, source)
    if has_grid:
        return _grid_sweep(data, source, base, continuation)
    return _random_sweep(data["random"], solver, source)


def _scenario_document(data: dict, source: str, base: Path) -> tuple[dict, str]:
    """The scenario's TOML document (checked first by :func:`load_scenario`) and its path."""
    name = data["scenario"]
    if not isinstance(name, str) or not name:
        raise ScenarioError([f"scenario: expected the path of a scenario file, got {name!r}"], source)
    path = base / name
    if not path.is_file():
        raise ScenarioError([f"scenario: cannot read {name!r} (no such file next to the sweep file)"], source)
    load_scenario(path)  # its own errors name the scenario file
    return tomllib.loads(path.read_text(encoding="utf-8")), str(path)


def _grid_sweep(data: dict, source: str, base: Path, continuation: bool) -> Sweep:
    document, scenario_path = _scenario_document(data, source, base)
    grid = data["grid"]
    if not isinstance(grid, dict) or not grid:
        raise ScenarioError(["grid: expected a table of lists, one per swept value"], source)
    document = _with_solver(document, data.get("solver", {}), source)
    errors = []
    for path, values in grid.items():
        where = f"grid.{_quoted(path)}"
        if not isinstance(values, list) or not values:
            errors.append(f"{where}: expected a non-empty list of values, got {values!r}")
            continue
        problem = _resolve(document, path)
        if problem:
            errors.append(f"{where}: {problem}")
            continue
        for position, value in enumerate(values):
            if isinstance(value, (dict, list)):
                errors.append(f"{where}[{position}]: expected a number, string or boolean, got {value!r}")
                continue
            alone = _parsed(_assigned(document, {path: value}), scenario_path)
            if isinstance(alone, ScenarioError):
                errors += [f"{where}[{position}] = {value!r}: {line}" for line in alone.errors]
    if errors:
        raise ScenarioError(errors, source)
    names = tuple(grid)
    points = []
    for index, values in enumerate(itertools.product(*grid.values())):
        parameters = dict(zip(names, values, strict=True))
        scenario = _parsed(_assigned(document, parameters), scenario_path)
        if isinstance(scenario, ScenarioError):
            errors += [f"grid point {json.dumps(parameters)}: {line}" for line in scenario.errors]
            continue
        points.append(_point(index, parameters, scenario))
    if errors:
        raise ScenarioError(errors, source)
    axis = next((name for name in reversed(names) if len(grid[name]) > 1), None)
    return Sweep(source, tuple(points), names, continuation, axis)


def _random_sweep(table: Any, solver: dict, source: str) -> Sweep:
    errors = []
    if not isinstance(table, dict):
        raise ScenarioError(["random: expected a table with count and seed"], source)
    errors += [
        f"random.{_quoted(key)}: unknown key; expected one of {', '.join(RANDOM_KEYS)}"
        for key in table
        if key not in RANDOM_KEYS
    ]
    bounds = {"count": 1, "seed": 0, "max_agents": 2}
    for key, low in bounds.items():
        value = table.get(key)
        if value is None and key != "max_agents":
            errors.append(f"random.{key}: required field is missing")
        elif value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < low):
            errors.append(f"random.{key}: expected an integer >= {low}, got {value!r}")
    if errors:
        raise ScenarioError(errors, source)
    points = []
    for index, case in enumerate(teams.first_cases(table["seed"], table["count"], table.get("max_agents"))):
        where = f"random team {case.index}"
        document = _with_solver(tomllib.loads(case.text), solver, source)
        scenario = _parsed(document, where)
        if isinstance(scenario, ScenarioError):
            raise ScenarioError([f"{where}: {line}" for line in scenario.errors], source)
        parameters = {"seed": table["seed"], "index": case.index, "group": case.group, "agents": case.size}
        points.append(_point(index, parameters, scenario))
    return Sweep(source, tuple(points), ("group", "agents"), continuation=False)


def _with_solver(document: dict, solver: dict, source: str) -> dict:
    """``document`` with the sweep's ``[solver]`` keys over its own, checked as a scenario's."""
    merged = copy.deepcopy(document)
    merged.setdefault("solver", {}).update(solver)
    result = _parsed(merged, source)
    if isinstance(result, ScenarioError):
        raise ScenarioError([line for line in result.errors if line.startswith("solver")] or result.errors, source)
    return merged


def _point(index: int, parameters: dict, scenario: Scenario) -> Point:
    text = dump_scenario(scenario)
    return Point(index, parameters, scenario, text, point_key(text))


def _parsed(document: dict, source: str) -> Scenario | ScenarioError:
    try:
        return parse_scenario(document, source=source)
    except ScenarioError as error:
        return error


def _resolve(document: dict, path: str) -> str | None:
    """Why the dotted ``path`` names no scalar of the scenario ``document`` (None: it does)."""
    parts = path.split(".")
    head = parts[0]
    if head in SCALAR_KEYS and len(parts) == 1:
        return None
    if head in ("formation", "solver"):
        if len(parts) == 2 and parts[1] in TABLE_KEYS[head]:
            return None
        return f"unknown path; expected {head}.KEY with KEY one of {', '.join(TABLE_KEYS[head])}"
    if head in ("agent", "edge"):
        return _resolve_entry(document, parts)
    tables = ", ".join(f"{name}.KEY" for name in TABLE_KEYS)
    return (
        f"unknown path; expected one of {', '.join(SCALAR_KEYS)}, {tables} "
        "(agent.NAME.KEY for one agent, edge.INDEX.KEY)"
    )


def _resolve_entry(document: dict, parts: list[str]) -> str | None:
    """:func:`_resolve` of ``agent.NAME.KEY`` (or ``agent.NAME.start.INDEX``) and ``edge.INDEX.KEY``."""
    head = parts[0]
    entries = document.get(head, [])
    if len(parts) not in (3, 4):
        return f"unknown path; expected {head}.{'NAME' if head == 'agent' else 'INDEX'}.KEY"
    if _entry(entries, parts[1], head) is None:
        names = ", ".join(str(entry.get("name")) for entry in entries) if head == "agent" else f"0..{len(entries) - 1}"
        return f"unknown path: no {head} {parts[1]!r} in the scenario (there are {names or 'none'})"
    keys = TABLE_KEYS[head] if len(parts) == 3 else ("start", "goal")
    if parts[2] not in keys:
        return f"unknown path: {head} key {parts[2]!r}; expected one of {', '.join(keys)}"
    if len(parts) == 4:
        size = len(_entry(entries, parts[1], head)[parts[2]])
        if not parts[3].isdigit() or int(parts[3]) >= size:
            return f"unknown path: {parts[2]} has {size} entries, indexed 0..{size - 1}"
    return None


def _entry(entries: list, label: str, head: str) -> dict | None:
    """The ``[[agent]]`` named ``label`` (or at index ``label``), or the ``[[edge]]`` at index ``label``."""
    if head == "agent":
        for entry in entries:
            if entry.get("name") == label:
                return entry
    if label.isdigit() and int(label) < len(entries):
        return entries[int(label)]
    return None


def _assigned(document: dict, values: dict[str, Any]) -> dict:
    """A copy of ``document`` with each dotted path of ``values`` (checked by :func:`_resolve`) set."""
    result = copy.deepcopy(document)
    for path, value in values.items():
        parts = path.split(".")
        if len(parts) == 1:
            result[parts[0]] = value
        elif parts[0] in ("formation", "solver"):
            result.setdefault(parts[0], {})[parts[1]] = value
        else:
            entry = _entry(result[parts[0]], parts[1], parts[0])
            if len(parts) == 3:
                entry[parts[2]] = value
            else:
                entry[parts[2]][int(parts[3])] = value
    return result
