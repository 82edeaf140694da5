"""Fuzzing the scenario loader (issue 20): random documents, valid and broken, through the file
loader (as TOML text), the dict entry point and ``lieswarm check``.

The property (docs/scenario-format.md, "Errors"): the loader returns a scenario whose problem
passes ``problem.check()``, or raises :class:`ScenarioError` whose every line is one line that
starts with the field it is about; never another exception.
"""

from __future__ import annotations

import ast
import datetime
import math
import re
import subprocess
import sys
import tomllib
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, find, given, settings
from hypothesis import strategies as st

from lieswarm import cli
from lieswarm.io.scenario import ScenarioError, dump_scenario, load_scenario, parse_scenario
from lieswarm.io.schema import ScenarioFile

# A fixed profile for CI: the same examples on every run (derandomize), no wall-clock deadline
# on a shared machine; 200 documents keep the loader's test within a few seconds.
FUZZ = settings(
    max_examples=200,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.function_scoped_fixture],
)
# The in-process CLI prints a summary of each valid file: fewer documents.
FUZZ_CLI = settings(
    FUZZ, max_examples=40, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture]
)

POSE_SIZES = {"SE2": 3, "SO3": 4, "SE3": 7}
BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
# The characters str.splitlines() breaks a line at: none may appear inside an error line.
LINE_BREAKS = re.compile("[\n\r\x0b\x0c\x1c\x1d\x1e\x85\u2028\u2029]")


# --- writing a document as TOML --------------------------------------------------------------
def toml_key(key: str) -> str:
    if BARE_KEY.fullmatch(key):
        return key
    return toml_string(key)


def toml_string(text: str) -> str:
    escaped = text.replace("\\", "\\\\").replace('"', '\\"')
    return '"' + "".join(f"\\u{ord(c):04X}" if ord(c) < 0x20 or ord(c) == 0x7F else c for c in escaped) + '"'


def toml_value(value) -> str:
    """An inline TOML value (tables as inline tables); a chain of one-entry arrays and tables is
    unwound in a loop, since it may be nested thousands deep."""
    opening, closing = "", ""
    while isinstance(value, (list, dict)) and len(value) == 1:
        key, inner = next(iter(value.items())) if isinstance(value, dict) else (None, value[0])
        if not isinstance(inner, (list, dict)):
            break
        opening += "[" if key is None else f"{{{toml_key(key)} = "
        closing = ("]" if key is None else "}") + closing
        value = inner
    return opening + toml_scalar_or_container(value) + closing


def toml_scalar_or_container(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        # Python writes no decimal integer of over 4300 digits; TOML's hexadecimal has no limit.
        return hex(value) if value > 0 and value.bit_length() > 10_000 else str(value)
    if isinstance(value, float):
        return repr(value)  # nan, inf, -inf, 1e+300, 5e-324: all TOML floats
    if isinstance(value, str):
        return toml_string(value)
    if isinstance(value, (datetime.datetime, datetime.date, datetime.time)):
        return value.isoformat()
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(item) for item in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{toml_key(k)} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"no TOML for {value!r}")


def to_toml(document: dict, headers: bool) -> str:
    """TOML text that ``tomllib`` reads back into ``document``; with ``headers``, top-level
    tables as ``[table]`` and lists of tables as ``[[table]]`` sections, as users write them."""
    if not headers:
        return "".join(f"{toml_key(k)} = {toml_value(v)}\n" for k, v in document.items())
    tables = {k: v for k, v in document.items() if isinstance(v, dict)}
    arrays = {k: v for k, v in document.items() if isinstance(v, list) and v and all(isinstance(i, dict) for i in v)}
    lines = [f"{toml_key(k)} = {toml_value(v)}" for k, v in document.items() if k not in tables and k not in arrays]
    for key, table in tables.items():
        lines += [f"[{toml_key(key)}]"] + [f"{toml_key(k)} = {toml_value(v)}" for k, v in table.items()]
    for key, items in arrays.items():
        for item in items:
            lines += [f"[[{toml_key(key)}]]"] + [f"{toml_key(k)} = {toml_value(v)}" for k, v in item.items()]
    return "\n".join(lines) + "\n"


# --- documents -------------------------------------------------------------------------------
NAMES = st.text(st.characters(exclude_categories=("Cs",)), min_size=1, max_size=8)
SPECIAL_FLOATS = st.sampled_from(
    [math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -0.0, 1e-300, 1e50, 1.01e50, 1e150, 1.01e150]
)
HUGE_INTS = st.sampled_from([0, -1, 2**31, 2**63, 10**400, 10**5000])


def deep(depth: int, as_list: bool):
    value = []
    for _ in range(depth):
        value = [value] if as_list else {"a": value}
    return value


SCALARS = st.one_of(
    st.floats(),
    SPECIAL_FLOATS,
    st.integers(-(10**6), 10**6),
    HUGE_INTS,
    st.booleans(),
    NAMES,
    st.sampled_from(["10", "1e5", "nan", "inf", "true", "", "SE2", "trace", "direct", "complete"]),
    st.datetimes(),
    st.dates(),
    st.times(),
)
WEIRD = st.one_of(
    SCALARS,
    st.lists(SCALARS, max_size=8),
    st.dictionaries(NAMES, SCALARS, max_size=3),
    st.builds(deep, st.sampled_from([1, 3, 50, 400, 3000]), st.booleans()),
)


@st.composite
def pose(draw, group: str) -> list[float]:
    """A valid pose (unit quaternion for SO3 and SE3), usually; sometimes a rough one."""
    size = POSE_SIZES[group]
    coordinates = draw(st.lists(st.floats(-20, 20), min_size=size, max_size=size))
    if group != "SE2":
        quaternion = coordinates[-4:]
        norm = math.sqrt(sum(q * q for q in quaternion))
        if norm > 1e-3 and draw(st.booleans()):
            coordinates[-4:] = [q / norm for q in quaternion]
    return coordinates


@st.composite
def valid_document(draw) -> dict:
    """A document of the documented shape with plausible values (some infeasible)."""
    group = draw(st.sampled_from(sorted(POSE_SIZES)))
    count = draw(st.integers(1, 4))
    names = draw(st.lists(NAMES, min_size=count, max_size=count, unique=True))
    document: dict = {"group": group, "horizon": draw(st.floats(0.5, 30))}
    if draw(st.booleans()):
        document["name"] = draw(NAMES)
    if draw(st.booleans()):
        document["metric"] = draw(st.sampled_from(["trace", "identity", [1.0, 2.0], [1.0, 1.0, 1.0, 0.5]]))
    if draw(st.booleans()):
        document["actuated"] = draw(st.sampled_from([[0, 1], [0, 1, 2], [0, 1, 2, 3]]))
    if draw(st.booleans()):
        document["formation"] = {
            "graph": draw(st.sampled_from(["complete", "edges"])),
            "safety_distance": draw(st.floats(0.05, 1.9)),
            "sigma": draw(st.floats(0.1, 5)),
        }
    document["agent"] = [
        {"name": name, "start": draw(pose(group)), "goal": draw(pose(group))}
        | ({"sigma": draw(st.floats(0.1, 5))} if draw(st.booleans()) else {})
        for name in names
    ]
    if count > 1 and draw(st.booleans()):
        document["edge"] = [{"agents": names[:2]} | ({"sigma": 2.0} if draw(st.booleans()) else {})]
    if draw(st.booleans()):
        document["solver"] = draw(
            st.fixed_dictionaries(
                {},
                optional={
                    "method": st.sampled_from(["direct", "indirect", "prioritized"]),
                    "intervals": st.integers(2, 400),
                    "solver": st.sampled_from(["ipopt", "fatrop"]),
                    "priority": st.just(list(reversed(names))),
                    "explore": st.integers(0, 8),
                    "tolerance": st.floats(1e-12, 0.5),
                    "max_iterations": st.integers(1, 5000),
                },
            )
        )
    return document


def paths(value, prefix=()):
    """Every (path, value) inside a document: dict keys and list indices."""
    found = []
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for key, item in items:
        found.append(((*prefix, key), item))
        if len(prefix) < 4:
            found += paths(item, (*prefix, key))
    return found


def container(document, path):
    for key in path[:-1]:
        document = document[key]
    return document


@st.composite
def mutated_document(draw) -> dict:
    """A document after 0 to 4 random edits: values replaced by odd ones, keys removed or added,
    tables emptied, lists lengthened or shortened, names repeated, numbers written as strings."""
    document = draw(valid_document())
    for _ in range(draw(st.integers(0, 4))):
        where = draw(st.sampled_from([()] + [path for path, item in paths(document) if isinstance(item, (dict, list))]))
        target = container(document, (*where, None))
        kind = draw(st.sampled_from(["replace", "delete", "add", "empty", "grow", "shrink", "duplicate", "stringify"]))
        keys = list(target) if isinstance(target, dict) else list(range(len(target)))
        if kind == "add":
            if isinstance(target, dict):
                target[draw(st.one_of(NAMES, st.sampled_from(["horizn", "speed", "agent", "solver"])))] = draw(WEIRD)
            else:
                target.append(draw(WEIRD))
        elif not keys:
            continue
        elif kind == "replace":
            target[draw(st.sampled_from(keys))] = draw(WEIRD)
        elif kind == "delete":
            del target[draw(st.sampled_from(keys))]
        elif kind == "empty":
            target[draw(st.sampled_from(keys))] = draw(st.sampled_from([{}, []]))
        elif kind in ("grow", "shrink", "duplicate", "stringify"):
            key = draw(st.sampled_from(keys))
            item = target[key]
            if kind == "grow" and isinstance(item, list):
                item.extend(item[:1] or [0.0])
            elif kind == "shrink" and isinstance(item, list) and item:
                item.pop()
            elif kind == "duplicate" and isinstance(target, list) and len(target) > 1:
                target[key] = target[0]  # the same table twice: its name repeated
            elif kind == "stringify" and isinstance(item, (int, float)):
                target[key] = draw(st.sampled_from([str(item), bool(item)]))
    return document


# --- the property ----------------------------------------------------------------------------
SEGMENT = r"(?:[A-Za-z0-9_-]+|'(?:[^'\\]|\\.)*'|\"(?:[^\"\\]|\\.)*\")"
FIELD = re.compile(rf"(invalid TOML|{SEGMENT}(?:\.{SEGMENT}|\[\d+\])*): \S")


def field_of(line: str) -> str:
    """The key path an error line starts with (``agent[2].start[0]``, ``'ho rizon'``)."""
    match = FIELD.match(line)
    assert match, f"no 'field: message' in {line!r}"
    return match.group(1)


def names_a_field(field: str, document: dict) -> bool:
    """Whether ``field`` starts with a key of the schema or of the document."""
    if field == "invalid TOML":
        return True
    first = re.match(SEGMENT, field).group(0)
    key = ast.literal_eval(first) if first[0] in "'\"" else first
    return key in ScenarioFile.model_fields or key in document


def assert_documented_outcome(load, document: dict) -> None:
    """``load()`` gives a checked scenario or a ScenarioError of one-line, field-naming lines."""
    try:
        scenario = load()
    except ScenarioError as error:
        assert error.errors, "a ScenarioError without a line"
        for line in error.errors:
            assert isinstance(line, str) and not LINE_BREAKS.search(line), f"a line break inside {line!r}"
            assert names_a_field(field_of(line), document), f"no field named in {line!r}"
        return
    scenario.problem.check()
    # What the loader accepted, dump_scenario writes and the loader reads back.
    again = parse_scenario(tomllib.loads(dump_scenario(scenario)))
    assert again.problem.size == scenario.problem.size


@FUZZ
@given(document=mutated_document(), headers=st.booleans(), normalize=st.booleans())
def test_the_file_loader_returns_a_scenario_or_a_scenario_error(tmp_path_factory, document, headers, normalize):
    path = tmp_path_factory.mktemp("fuzz") / "scenario.toml"
    path.write_text(to_toml(document, headers), encoding="utf-8")
    assert_documented_outcome(lambda: load_scenario(path, normalize_quaternions=normalize), document)


@FUZZ
@given(document=mutated_document(), normalize=st.booleans())
def test_the_dict_loader_returns_a_scenario_or_a_scenario_error(document, normalize):
    assert_documented_outcome(lambda: parse_scenario(document, normalize_quaternions=normalize), document)


@FUZZ_CLI
@given(document=mutated_document())
def test_check_exits_0_or_2_with_one_line_per_error(tmp_path_factory, capsys, document):
    path = tmp_path_factory.mktemp("fuzz") / "scenario.toml"
    path.write_text(to_toml(document, headers=True), encoding="utf-8")
    capsys.readouterr()
    code = cli.main(["check", str(path)])
    out, err = capsys.readouterr()
    assert code in (0, 2)
    if code == 2:
        assert out == ""
        for line in err.splitlines():
            assert line.startswith(f"{path}: ")
            assert names_a_field(field_of(line.removeprefix(f"{path}: ")), document), line
    else:
        assert out.startswith("scenario ")


def loads(document: dict) -> bool:
    try:
        parse_scenario(document)
    except ScenarioError:
        return False
    return True


def test_the_generator_reaches_valid_and_invalid_documents():
    """Both outcomes of the property are exercised: the mutations leave some documents valid."""
    first = settings(FUZZ, phases=[Phase.generate])  # the first one found, not shrunk
    assert loads(find(mutated_document(), loads, settings=first))
    assert not loads(find(mutated_document(), lambda document: not loads(document), settings=first))


def test_the_generator_writes_toml_that_reads_back():
    """The TOML writer of these tests is exact, so the file and dict loaders see one document."""
    document = {
        "group": "SE2",
        "horizon": 5,
        "weird\nkey": [math.inf, -0.0, 5e-324, 10**30, True, "é\u2028"],
        "formation": {"sigma": 1.5},
        "agent": [{"name": "a", "start": [0.0, 0.0, 0.0], "goal": [1.0, 0.0, 0.0]}],
        "when": datetime.datetime(1979, 5, 27, 7, 32, 0, 999),
    }
    for headers in (False, True):
        assert tomllib.loads(to_toml(document, headers)) == document


# --- documents the fuzzing found, kept as regression cases -------------------------------------
BASE = """\
group = "SE2"
@TOP@
[[agent]]
name = "a"
start = [0.0, 0.0, 0.0]
goal = [4.0, 0.0, 0.0]

[[agent]]
name = "b"
start = [0.0, 3.0, 0.0]
goal = [4.0, 3.0, 0.0]
"""


def document_text(top: str) -> str:
    """BASE with ``top`` among its top-level keys (and a horizon of 5 unless ``top`` gives one)."""
    return BASE.replace("@TOP@", top if "horizon" in top else "horizon = 5.0\n" + top)


FOUND = {
    "integer of 5000 digits": ("horizon = " + "9" * 5000, "invalid TOML"),
    "arrays nested 2000 deep": ("metric = " + "[" * 2000 + "]" * 2000, "invalid TOML"),
    "tables nested 2000 deep": ("metric = " + "{a = " * 2000 + "1" + "}" * 2000, "invalid TOML"),
    "weight of 400 digits": ("metric = [1" + "0" * 400 + ", 1]", "metric"),
    "unknown key with a line break": ('"weird\\nkey" = 1', "'weird\\nkey'"),
    # IPOPT rejects it inside the solve (RuntimeError from CasADi) rather than the loader here.
    "iteration limit beyond a C int": ("[solver]\nmax_iterations = 2147483648", "solver.max_iterations"),
}


@pytest.mark.parametrize("top, field", FOUND.values(), ids=FOUND.keys())
def test_found_documents_give_one_line_errors(tmp_path, top, field):
    path = tmp_path / "scenario.toml"
    path.write_text(document_text(top), encoding="utf-8")
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    assert [field_of(line) for line in caught.value.errors] == [field]
    assert not any(LINE_BREAKS.search(line) for line in caught.value.errors)


FOUND_DICTS = {
    "integer of 5000 digits": ({"horizon": 10**5000}, "horizon"),
    "weight of 400 digits": ({"metric": [10**400, 1]}, "metric"),
    "arrays nested 3000 deep": ({"metric": deep(3000, as_list=True)}, "metric"),
    "tables nested 3000 deep": ({"formation": deep(3000, as_list=False)}, "formation.a"),
    "agent name with a line break in a clash of pair labels": (
        {
            "agent": [
                {"name": "a-b", "start": [0.0, 0.0, 0.0], "goal": [4.0, 0.0, 0.0]},
                {"name": "c\nd", "start": [0.0, 3.0, 0.0], "goal": [4.0, 3.0, 0.0]},
                {"name": "a", "start": [0.0, 6.0, 0.0], "goal": [4.0, 6.0, 0.0]},
                {"name": "b-c\nd", "start": [0.0, 9.0, 0.0], "goal": [4.0, 9.0, 0.0]},
            ]
        },
        "agent[3].name",
    ),
}


@pytest.mark.parametrize("changes, field", FOUND_DICTS.values(), ids=FOUND_DICTS.keys())
def test_found_dicts_give_one_line_errors(changes, field):
    document = tomllib.loads(document_text("")) | changes
    with pytest.raises(ScenarioError) as caught:
        parse_scenario(document)
    assert field in [field_of(line) for line in caught.value.errors]
    assert not any(LINE_BREAKS.search(line) for line in caught.value.errors)


# --- the command line, as a user runs it -------------------------------------------------------
@pytest.mark.slow
def test_check_in_a_subprocess_exits_2_without_a_traceback(tmp_path):
    """A few broken documents (one per kind of failure found) through ``python -m lieswarm check``."""
    cases = [top for top, _ in FOUND.values()] + ["horizon = nan\nactuated = [true]\n[solver]\nintervals = '10'"]
    runs = []
    for index, top in enumerate(cases):
        path = tmp_path / f"case{index}.toml"
        path.write_text(document_text(top), encoding="utf-8")
        runs.append(
            (
                path,
                subprocess.Popen(
                    [sys.executable, "-m", "lieswarm", "check", str(path)],
                    stdout=subprocess.PIPE,
                    stderr=subprocess.PIPE,
                    text=True,
                ),
            )
        )
    for path, run in runs:
        out, err = run.communicate(timeout=120)
        assert run.returncode == 2, (path.read_text()[:200], err[-2000:])
        assert out == "" and "Traceback" not in err
        assert err and all(line.startswith(f"{path}: ") for line in err.splitlines())


@pytest.mark.parametrize("quaternion", [[1e308, 1e308, 0.0, 0.0], [1e-200, 0.0, 0.0, 1e-200], [5e-324, 0.0, 0.0, 0.0]])
def test_normalizing_rescales_quaternions_whose_norm_overflows_or_underflows(quaternion):
    """Found by the fuzzing: the norm of [1e308, 1e308, 0, 0] overflowed (a unit quaternion of
    zeros and a warning) and that of [1e-200, 0, 0, 1e-200] underflowed ("expected a nonzero
    quaternion"); both are nonzero quaternions that normalise."""
    document = {"group": "SO3", "horizon": 5.0, "agent": [{"name": "a", "start": quaternion, "goal": [1.0, 0, 0, 0]}]}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        start = parse_scenario(document, normalize_quaternions=True).agent_poses[0][0]
    direction = np.sign(quaternion)
    # A division and a square root: a few units of roundoff.
    np.testing.assert_allclose(start, direction / np.linalg.norm(direction), rtol=0, atol=1e-15)
