"""The scenario file's schema: its tables, their keys and types (pydantic), and the messages
for what the schema rejects. What the values mean is checked afterwards (:mod:`lieswarm.io.checks`).
"""

from __future__ import annotations

import math
import re
import reprlib
from collections.abc import Sequence
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, FiniteFloat, ValidationError, field_validator

from lieswarm.groups import GROUPS
from lieswarm.model.potentials import MAX_SAFETY_DISTANCE
from lieswarm.solvers.common import DEFAULT_SOLVER, MAX_INTERVALS, MAX_ITERATIONS, METHODS, NLP_SOLVERS

__all__ = [
    "GROUP_NAMES",
    "AgentTable",
    "EdgeTable",
    "FormationTable",
    "ObstacleTable",
    "ScenarioError",
    "ScenarioFile",
    "SolverTable",
    "obstacle_label",
    "obstacle_names",
    "read_tables",
]

Positive = Annotated[FiniteFloat, Field(gt=0)]
#: Safety distances: positive, and small enough that d² is a finite double.
Distance = Annotated[FiniteFloat, Field(gt=0, le=MAX_SAFETY_DISTANCE)]
GROUP_NAMES = tuple(GROUPS)


class ScenarioError(ValueError):
    """An invalid scenario. ``errors`` holds one ``"field: expected ..."`` line per problem."""

    def __init__(self, errors: Sequence[str], source: str | None = None):
        self.errors = [_one_line(line) for line in errors]
        self.source = source
        prefix = f"{source}: " if source else ""
        super().__init__("\n".join(prefix + line for line in self.errors))


#: Where ``str.splitlines`` breaks a line: none may appear inside one error line.
_LINE_BREAKS = re.compile("[\n\r\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029]")


def _one_line(text: str) -> str:
    """``text`` with its line breaks escaped (as ``repr`` writes them): a name or key a user
    wrote with a newline in it stays inside its error line."""
    return _LINE_BREAKS.sub(lambda match: repr(match.group(0))[1:-1], text)


class Table(BaseModel):
    """A TOML table: unknown keys are errors, and values are not coerced (``"10"`` is not 10)."""

    model_config = ConfigDict(extra="forbid", strict=True)


class FormationTable(Table):
    """``[formation]``."""

    graph: Literal["complete", "edges"] = "complete"
    safety_distance: Distance = 1.0
    sigma: Positive = 1.0


class AgentTable(Table):
    """One ``[[agent]]``."""

    name: Annotated[str, Field(min_length=1)]
    start: list[FiniteFloat]
    goal: list[FiniteFloat]
    sigma: Positive | None = None


class EdgeTable(Table):
    """One ``[[edge]]``."""

    agents: list[str]
    safety_distance: Distance | None = None
    sigma: Positive | None = None


class ObstacleTable(Table):
    """One ``[[obstacle]]`` (theory §9)."""

    name: Annotated[str, Field(min_length=1)] | None = None
    center: list[FiniteFloat]
    radius: Positive
    sigma: Positive = 1.0
    agents: list[str] | None = None


def obstacle_label(name: str) -> str:
    """How error lines name an obstacle: ``obstacle "pillar-1"``."""
    escaped = name.replace("\\", "\\\\").replace('"', '\\"')
    return f'obstacle "{escaped}"'


def obstacle_names(data: dict) -> list[str]:
    """The name of each ``[[obstacle]]`` of the raw document: its own, else ``"obstacle-<n>"``
    (counted from 1 in file order)."""
    tables = data.get("obstacle") if isinstance(data, dict) else None
    if not isinstance(tables, list):
        return []
    names = []
    for index, table in enumerate(tables):
        name = table.get("name") if isinstance(table, dict) else None
        names.append(name if isinstance(name, str) and name else f"obstacle-{index + 1}")
    return names


class SolverTable(Table):
    """``[solver]``."""

    method: Literal[METHODS] = "indirect"
    intervals: Annotated[int, Field(ge=2, le=MAX_INTERVALS)] = 200
    solver: Literal[NLP_SOLVERS] = DEFAULT_SOLVER
    priority: list[str] | None = None
    explore: Annotated[int, Field(ge=0)] | None = None
    tolerance: Annotated[FiniteFloat, Field(gt=0, lt=1)] | None = None
    #: IPOPT's and FATROP's iteration limits are C ints: a larger one is rejected inside the solve.
    max_iterations: Annotated[int, Field(ge=1, le=MAX_ITERATIONS)] | None = None
    time_limit: Annotated[FiniteFloat, Field(gt=0)] | None = None


class ScenarioFile(Table):
    """The whole file: its top-level keys and tables."""

    name: Annotated[str, Field(min_length=1)] | None = None
    group: Literal[GROUP_NAMES]
    horizon: Positive
    metric: Any = "trace"
    actuated: list[Annotated[int, Field(ge=0)]] | None = None
    formation: FormationTable = Field(default_factory=FormationTable)
    agent: Annotated[list[AgentTable], Field(min_length=1)]
    edge: list[EdgeTable] = Field(default_factory=list)
    obstacle: list[ObstacleTable] = Field(default_factory=list)
    solver: SolverTable = Field(default_factory=SolverTable)

    @field_validator("metric")
    @classmethod
    def _metric(cls, value):
        if value in ("trace", "identity"):
            return value
        if isinstance(value, list) and value and all(_is_weight(w) for w in value):
            return [float(w) for w in value]
        raise ValueError(
            f'expected "trace", "identity" or a list of positive weights [w1, ..., wm], got {_describe(value)}'
        )


def _is_weight(value: Any) -> bool:
    """A finite positive number (an integer too large for a float is not one)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(float(value)) and value > 0
    except OverflowError:
        return False


def read_tables(data: dict, source: str | None = None) -> ScenarioFile:
    """The file's tables, checked against the schema.

    Raises
    ------
    ScenarioError
        One line per problem, each naming its key path (``agent[1].sigma``).
    """
    try:
        return ScenarioFile.model_validate(data)
    except ValidationError as error:
        lines = []
        names = obstacle_names(data)
        for item in error.errors():
            location = item["loc"]
            where = _format_location(location, last_is_key=item["type"] == "extra_forbidden")
            if len(location) >= 2 and location[0] == "obstacle" and isinstance(location[1], int) and names:
                # An obstacle is named by its name (or default name), as everywhere else.
                rest = _format_location(location[2:], last_is_key=item["type"] == "extra_forbidden")
                where = obstacle_label(names[location[1]]) + ("" if rest == "(file)" else "." + rest)
            line = f"{where}: {_pydantic_message(item)}"
            if line not in lines:
                lines.append(line)
        raise ScenarioError(lines, source) from None


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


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
            # A key TOML writes bare is shown bare; others quoted (a user's `"a: b" = 1`).
            key = str(part) if _BARE_KEY.fullmatch(str(part)) else repr(part)
            text += ("." if text else "") + key
    return text or "(file)"


class _ShortRepr(reprlib.Repr):
    """``repr`` cut short: a few levels of nesting and entries, and no integer of thousands of
    digits written out (``repr`` itself refuses those beyond 4300 digits)."""

    def __init__(self):
        super().__init__()
        self.maxlevel, self.maxstring, self.maxother = 4, 40, 40

    def repr_int(self, value: int, level: int) -> str:
        if value.bit_length() <= 128:
            return repr(value)
        return f"an integer of {int(value.bit_length() * math.log10(2)) + 1} digits"


_SHORT_REPR = _ShortRepr()


def _describe(value: Any) -> str:
    text = _SHORT_REPR.repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


_ALLOWED_KEYS = {
    "": list(ScenarioFile.model_fields),
    "formation": list(FormationTable.model_fields),
    "agent": list(AgentTable.model_fields),
    "edge": list(EdgeTable.model_fields),
    "obstacle": list(ObstacleTable.model_fields),
    "solver": list(SolverTable.model_fields),
}


#: What a pydantic error type expected, for the message "expected ..., got <value>".
_EXPECTED = {
    "float_type": "a number",
    "float_parsing": "a number",
    "finite_number": "a finite number",
    "int_type": "an integer",
    "int_parsing": "an integer",
    "int_from_float": "an integer",
    "string_type": "a string",
    "list_type": "a list",
    "string_too_short": "a non-empty string",
    "model_type": "a table",
    "dict_type": "a table",
}
#: Bounds: the pydantic error type's comparison and the key of its bound in the error's context.
_BOUNDS = {
    "greater_than": (">", "gt"),
    "greater_than_equal": (">=", "ge"),
    "less_than": ("<", "lt"),
    "less_than_equal": ("<=", "le"),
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
    if kind in _EXPECTED:
        return f"expected {_EXPECTED[kind]}, got {_describe(given)}"
    if kind in _BOUNDS:
        sign, bound = _BOUNDS[kind]
        return f"expected a number {sign} {context.get(bound)}, got {_describe(given)}"
    if kind == "literal_error":
        return f"expected {context.get('expected')}, got {_describe(given)}"
    if kind == "too_short":
        count = context.get("min_length")
        found = len(given) if isinstance(given, (list, tuple, str)) else 0
        return f"expected at least {count} {'entry' if count == 1 else 'entries'}, got {found}"
    if kind == "value_error":
        return str(error["msg"]).removeprefix("Value error, ")
    return f"{error['msg']}, got {_describe(given)}"
