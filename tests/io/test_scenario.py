"""Scenario files: loading every field, writing them back, and the one-line errors (docs/scenario-format.md)."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from helpers import EXAMPLES
from lieswarm import cli
from lieswarm.groups import group_by_name
from lieswarm.io.scenario import Scenario, ScenarioError, SolverSettings, dump_scenario, load_scenario

S = math.sqrt(0.5)  # cos 45° = sin 45°: quaternions of quarter turns


def write(directory: Path, text: str, name: str = "scenario.toml") -> Path:
    path = directory / name
    path.write_text(text, encoding="utf-8")
    return path


def load_errors(path: Path, **options) -> list[str]:
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path, **options)
    assert caught.value.source == str(path)
    return caught.value.errors


def run_check(capsys, *arguments: str) -> tuple[int, str, list[str]]:
    capsys.readouterr()  # discard anything printed before
    code = cli.main(["check", *arguments])
    captured = capsys.readouterr()
    return code, captured.out, captured.err.splitlines()


def interactions_by_names(scenario: Scenario) -> dict[tuple[str, str], tuple[float, float]]:
    problem = scenario.problem
    result = {}
    for item in problem.interactions:
        pair = (problem.agents[item.first].name, problem.agents[item.second].name)
        assert pair not in result, f"pair {pair} interacts twice"
        result[pair] = (item.potential.safety_distance, item.potential.sigma)
    return result


def assert_same_scenario(first: Scenario, second: Scenario) -> None:
    """Everything a loaded scenario carries, compared exactly (dump writes floats with repr)."""
    assert second.name == first.name
    assert second.group == first.group
    assert second.problem.horizon == first.problem.horizon
    assert second.metric == first.metric
    assert second.actuated == first.actuated
    assert second.graph == first.graph
    assert second.safety_distance == first.safety_distance
    assert second.sigma == first.sigma
    assert second.agent_sigmas == first.agent_sigmas
    assert second.edges == first.edges
    assert second.solver == first.solver
    assert len(second.agent_poses) == len(first.agent_poses)
    for (start_a, goal_a), (start_b, goal_b) in zip(first.agent_poses, second.agent_poses, strict=True):
        np.testing.assert_array_equal(start_b, start_a)
        np.testing.assert_array_equal(goal_b, goal_a)
    assert len(second.problem.agents) == len(first.problem.agents)
    for a, b in zip(first.problem.agents, second.problem.agents, strict=True):
        assert (b.name, b.group, b.actuated, b.sigma) == (a.name, a.group, a.actuated, a.sigma)
        np.testing.assert_array_equal(b.start, a.start)
        np.testing.assert_array_equal(b.goal, a.goal)
        np.testing.assert_array_equal(b.metric_matrix, a.metric_matrix)
    assert [(i.first, i.second, i.potential) for i in second.problem.interactions] == [
        (i.first, i.second, i.potential) for i in first.problem.interactions
    ]
    np.testing.assert_array_equal(second.problem.parameter_vector(), first.problem.parameter_vector())
    assert second.problem.structure_key() == first.problem.structure_key()


def assert_round_trip(scenario: Scenario, directory: Path) -> Scenario:
    text = dump_scenario(scenario)
    again = load_scenario(write(directory, text, "dumped.toml"))
    assert_same_scenario(scenario, again)
    assert dump_scenario(again) == text
    return again


# --- every field, SE2 ---------------------------------------------------------------------------
SE2_FULL = """\
name = "full-se2"
group = "SE2"
horizon = 7.5
metric = [3.0, 0.5, 2.0]
actuated = [0, 1, 2]

[formation]
graph = "@GRAPH@"
safety_distance = 0.8
sigma = 1.5

[[agent]]
name = "a1"
start = [0.0, 0.0, 0.0]
goal = [6.0, 0.0, 0.5]

[[agent]]
name = "a2"
start = [0.0, 3.0, 1.0]
goal = [6.0, 3.0, -1.0]
sigma = 2.5

[[agent]]
name = "a3"
start = [0.0, -3.0, 3.141592653589793]
goal = [6.0, -3.0, 0.0]
sigma = 4.0

[[agent]]
name = "a4"
start = [3.0, 6.0, -1.5707963267948966]
goal = [3.0, -6.0, -1.5707963267948966]

[[edge]]
agents = ["a3", "a1"]
safety_distance = 1.2
sigma = 7.0

[[edge]]
agents = ["a2", "a4"]
sigma = 0.25

[[edge]]
agents = ["a1", "a4"]
safety_distance = 0.9

[solver]
method = "prioritized"
intervals = 64
solver = "fatrop"
priority = ["a3", "a1", "a4", "a2"]
explore = 0
tolerance = 1e-8
max_iterations = 300
"""

SE2_POSES = {
    "a1": ([0.0, 0.0, 0.0], [6.0, 0.0, 0.5]),
    "a2": ([0.0, 3.0, 1.0], [6.0, 3.0, -1.0]),
    "a3": ([0.0, -3.0, math.pi], [6.0, -3.0, 0.0]),
    "a4": ([3.0, 6.0, -math.pi / 2], [3.0, -6.0, -math.pi / 2]),
}


def test_se2_every_field_lands_where_it_should(tmp_path):
    scenario = load_scenario(write(tmp_path, SE2_FULL.replace("@GRAPH@", "complete")))
    problem = scenario.problem
    se2 = group_by_name("SE2")

    assert scenario.name == "full-se2"
    assert scenario.group == "SE2"
    assert problem.horizon == 7.5
    assert scenario.metric == [3.0, 0.5, 2.0]
    assert scenario.actuated == (0, 1, 2)
    assert (scenario.graph, scenario.safety_distance, scenario.sigma) == ("complete", 0.8, 1.5)

    assert [agent.name for agent in problem.agents] == ["a1", "a2", "a3", "a4"]
    for agent, (name, (start, goal)) in zip(problem.agents, SE2_POSES.items(), strict=True):
        assert agent.name == name and agent.group.name == "SE2"
        assert agent.actuated == (0, 1, 2)
        np.testing.assert_allclose(agent.start, se2.from_pose(np.array(start)), atol=1e-12)
        np.testing.assert_allclose(agent.goal, se2.from_pose(np.array(goal)), atol=1e-12)
        np.testing.assert_allclose(agent.metric_matrix, np.diag([3.0, 0.5, 2.0]))
    for (start, goal), (expected_start, expected_goal) in zip(scenario.agent_poses, SE2_POSES.values(), strict=True):
        np.testing.assert_allclose(start, expected_start)
        np.testing.assert_allclose(goal, expected_goal)

    # Agent σ: its own, else [formation].sigma; the file's own values are kept apart.
    assert [agent.sigma for agent in problem.agents] == [1.5, 2.5, 4.0, 1.5]
    assert scenario.agent_sigmas == (None, 2.5, 4.0, None)

    # Complete graph: all 6 pairs. σ_ij is the later agent's unless an edge overrides it;
    # d is [formation].safety_distance unless an edge overrides it.
    assert interactions_by_names(scenario) == {
        ("a1", "a2"): (0.8, 2.5),  # later agent a2
        ("a1", "a3"): (1.2, 7.0),  # edge ["a3", "a1"] overrides both (names in either order)
        ("a1", "a4"): (0.9, 1.5),  # edge overrides d only; σ of a4 = [formation].sigma
        ("a2", "a3"): (0.8, 4.0),  # later agent a3
        ("a2", "a4"): (0.8, 0.25),  # edge overrides σ only
        ("a3", "a4"): (0.8, 1.5),  # later agent a4 has no sigma of its own
    }
    assert scenario.edges == (
        {"agents": ("a3", "a1"), "safety_distance": 1.2, "sigma": 7.0},
        {"agents": ("a2", "a4"), "safety_distance": None, "sigma": 0.25},
        {"agents": ("a1", "a4"), "safety_distance": 0.9, "sigma": None},
    )
    assert scenario.solver == SolverSettings(
        method="prioritized",
        intervals=64,
        solver="fatrop",
        priority=("a3", "a1", "a4", "a2"),
        explore=0,
        tolerance=1e-8,
        max_iterations=300,
    )
    assert_round_trip(scenario, tmp_path)


def test_se2_graph_edges_keeps_only_the_listed_pairs(tmp_path):
    scenario = load_scenario(write(tmp_path, SE2_FULL.replace("@GRAPH@", "edges")))
    assert scenario.graph == "edges"
    assert scenario.problem.pairs == [(0, 2), (0, 3), (1, 3)]
    assert interactions_by_names(scenario) == {
        ("a1", "a3"): (1.2, 7.0),
        ("a1", "a4"): (0.9, 1.5),
        ("a2", "a4"): (0.8, 0.25),
    }
    again = assert_round_trip(scenario, tmp_path)
    assert again.problem.pairs == [(0, 2), (0, 3), (1, 3)]


def test_edges_graph_without_edges_has_no_interactions(tmp_path):
    text = SE2_FULL.replace("@GRAPH@", "edges").split("[[edge]]")[0]
    scenario = load_scenario(write(tmp_path, text))
    assert scenario.problem.interactions == ()
    assert_round_trip(scenario, tmp_path)


def test_defaults_of_a_minimal_file(tmp_path):
    text = """\
group = "SE2"
horizon = 3
[[agent]]
name = "solo"
start = [0, 0, 0]
goal = [1, 2, 3]
"""
    scenario = load_scenario(write(tmp_path, text, "minimal-case.toml"))
    assert scenario.name == "minimal-case"  # the file's stem
    assert scenario.problem.horizon == 3.0
    assert scenario.metric == "trace"
    assert scenario.actuated == (0, 1)
    np.testing.assert_allclose(scenario.problem.agents[0].metric_matrix, np.diag([2.0, 1.0]))
    assert (scenario.graph, scenario.safety_distance, scenario.sigma) == ("complete", 1.0, 1.0)
    assert scenario.problem.agents[0].sigma == 1.0
    assert scenario.edges == ()
    assert scenario.solver == SolverSettings("indirect", 200, "ipopt", None, None, None)
    np.testing.assert_array_equal(scenario.agent_poses[0][1], [1.0, 2.0, 3.0])
    assert_round_trip(scenario, tmp_path)


# --- every field, SO3 and SE3 ---------------------------------------------------------------------
SO3_FULL = f"""\
name = "two-instruments"
group = "SO3"
horizon = 4.0
metric = "identity"
actuated = [0, 1]

[formation]
safety_distance = 0.5
sigma = 0.75

[[agent]]
name = "cam"
start = [1.0, 0.0, 0.0, 0.0]
goal = [{S!r}, 0.0, 0.0, {S!r}]

[[agent]]
name = "dish"
start = [{S!r}, 0.0, {S!r}, 0.0]
goal = [1.0, 0.0, 0.0, 0.0]
sigma = 2.0

[[agent]]
name = "star"
start = [{S!r}, 0.0, 0.0, {-S!r}]
goal = [{S!r}, 0.0, {-S!r}, 0.0]

[[edge]]
agents = ["cam", "star"]
safety_distance = 1.0

[solver]
method = "direct"
intervals = 50
solver = "ipopt"
"""


def test_so3_fields_and_pointing_barrier(tmp_path):
    scenario = load_scenario(write(tmp_path, SO3_FULL))
    problem = scenario.problem
    so3 = group_by_name("SO3")
    assert (scenario.name, scenario.group, problem.horizon) == ("two-instruments", "SO3", 4.0)
    assert scenario.metric == "identity" and scenario.actuated == (0, 1)
    poses = {
        "cam": ([1, 0, 0, 0], [S, 0, 0, S]),
        "dish": ([S, 0, S, 0], [1, 0, 0, 0]),
        "star": ([S, 0, 0, -S], [S, 0, -S, 0]),
    }
    for agent, (name, (start, goal)) in zip(problem.agents, poses.items(), strict=True):
        assert agent.name == name
        np.testing.assert_allclose(agent.start, so3.from_pose(np.array(start, dtype=float)), atol=1e-12)
        np.testing.assert_allclose(agent.goal, so3.from_pose(np.array(goal, dtype=float)), atol=1e-12)
        np.testing.assert_allclose(agent.metric_matrix, np.eye(2))
    # The barrier acts on the pointing direction R e1 (theory §3): the body x-axis.
    cam, dish, star = problem.agents
    np.testing.assert_allclose(cam.position(cam.goal), [0.0, 1.0, 0.0], atol=1e-12)  # quarter turn about z
    np.testing.assert_allclose(dish.position(dish.start), [0.0, 0.0, -1.0], atol=1e-12)  # quarter turn about y
    np.testing.assert_allclose(star.position(star.start), [0.0, -1.0, 0.0], atol=1e-12)  # -90° about z
    np.testing.assert_allclose(star.position(star.goal), [0.0, 0.0, 1.0], atol=1e-12)  # -90° about y
    assert problem.separation([a.start for a in problem.agents], 0, 1) == pytest.approx(math.sqrt(2))
    assert [agent.sigma for agent in problem.agents] == [0.75, 2.0, 0.75]
    assert interactions_by_names(scenario) == {
        ("cam", "dish"): (0.5, 2.0),
        ("cam", "star"): (1.0, 0.75),
        ("dish", "star"): (0.5, 0.75),
    }
    assert scenario.solver == SolverSettings(method="direct", intervals=50, solver="ipopt")
    assert_round_trip(scenario, tmp_path)


SE3_FULL = f"""\
name = "drones"
group = "SE3"
horizon = 12.0
metric = "trace"
actuated = [0, 1, 2, 3]

[formation]
graph = "edges"
safety_distance = 2.0
sigma = 3.0

[[agent]]
name = "d1"
start = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
goal = [10.0, 0.0, 1.0, {S!r}, 0.0, 0.0, {S!r}]
sigma = 0.5

[[agent]]
name = "d2"
start = [0.0, 5.0, 0.0, 0.5, 0.5, 0.5, 0.5]
goal = [10.0, 5.0, -1.0, 1.0, 0.0, 0.0, 0.0]

[[agent]]
name = "d3"
start = [0.0, -5.0, 2.0, 1.0, 0.0, 0.0, 0.0]
goal = [10.0, -5.0, 2.0, 1.0, 0.0, 0.0, 0.0]
sigma = 6.0

[[edge]]
agents = ["d2", "d3"]
sigma = 9.0

[[edge]]
agents = ["d1", "d2"]

[solver]
method = "indirect"
intervals = 100
explore = 0
tolerance = 0.5
"""


def test_se3_fields(tmp_path):
    scenario = load_scenario(write(tmp_path, SE3_FULL))
    problem = scenario.problem
    se3 = group_by_name("SE3")
    assert (scenario.name, scenario.group, problem.horizon, scenario.metric) == ("drones", "SE3", 12.0, "trace")
    assert scenario.actuated == (0, 1, 2, 3)
    d1, d2, d3 = problem.agents
    np.testing.assert_allclose(d1.goal, se3.from_pose(np.array([10, 0, 1, S, 0, 0, S])), atol=1e-12)
    np.testing.assert_allclose(d2.start, se3.from_pose(np.array([0, 5, 0, 0.5, 0.5, 0.5, 0.5])), atol=1e-12)
    np.testing.assert_allclose(d2.start[:3, 3], [0.0, 5.0, 0.0])
    np.testing.assert_allclose(d3.goal[:3, 3], [10.0, -5.0, 2.0])
    np.testing.assert_allclose(d1.goal[:3, :3] @ [1, 0, 0], [0.0, 1.0, 0.0], atol=1e-12)
    for agent in problem.agents:
        # Trace metric in 4x4 matrices: 2 per rotation, 1 per translation (theory §2).
        np.testing.assert_allclose(agent.metric_matrix, np.diag([2.0, 2.0, 2.0, 1.0]))
    assert [agent.sigma for agent in problem.agents] == [0.5, 3.0, 6.0]
    assert scenario.agent_sigmas == (0.5, None, 6.0)
    # graph = "edges": d1-d3 does not interact; d1-d2 takes the later agent's σ (d2: the default 3).
    assert interactions_by_names(scenario) == {("d1", "d2"): (2.0, 3.0), ("d2", "d3"): (2.0, 9.0)}
    assert scenario.solver == SolverSettings("indirect", 100, "ipopt", None, 0, 0.5)
    assert_round_trip(scenario, tmp_path)


@pytest.mark.parametrize(
    ("group", "actuated", "diagonal"),
    [
        ("SO3", (0, 1, 2), [2.0, 2.0, 2.0]),
        ("SE3", (0, 1, 2, 3), [2.0, 2.0, 2.0, 1.0]),
    ],
)
def test_default_actuated_and_trace_metric(tmp_path, group, actuated, diagonal):
    pose = "[1.0, 0.0, 0.0, 0.0]" if group == "SO3" else "[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]"
    text = f'group = "{group}"\nhorizon = 1.0\n[[agent]]\nname = "x"\nstart = {pose}\ngoal = {pose}\n'
    scenario = load_scenario(write(tmp_path, text))
    assert scenario.actuated == actuated
    np.testing.assert_allclose(scenario.problem.agents[0].metric_matrix, np.diag(diagonal))


def test_example_file_loads():
    scenario = load_scenario(EXAMPLES / "three_unicycles.toml")
    assert scenario.name == "three-unicycles"
    assert scenario.problem.size == 3 and len(scenario.problem.interactions) == 3


def test_dump_escapes_strings(tmp_path):
    # A name with a quote, a backslash, a newline and a control character must survive the trip.
    text = 'name = "say \\"hi\\" \\\\ then\\nnext\\u0007"\n' + SE2_FULL.replace("@GRAPH@", "complete").split("\n", 1)[1]
    scenario = load_scenario(write(tmp_path, text))
    assert scenario.name == 'say "hi" \\ then\nnext\x07'
    assert assert_round_trip(scenario, tmp_path).name == scenario.name


# --- quaternions ------------------------------------------------------------------------------------
SO3_BASE = f"""\
group = "SO3"
horizon = 5.0

[formation]
safety_distance = 0.5

[[agent]]
name = "cam"
start = [1.0, 0.0, 0.0, 0.0]
goal = [{S!r}, 0.0, 0.0, {S!r}]

[[agent]]
name = "dish"
start = [{S!r}, 0.0, {S!r}, 0.0]
goal = [1.0, 0.0, 0.0, 0.0]
"""


def test_non_unit_quaternion_rejected_then_accepted_when_normalizing(tmp_path, capsys):
    path = write(tmp_path, SO3_BASE.replace("start = [1.0, 0.0, 0.0, 0.0]", "start = [0.0, 0.0, 0.0, 1.1]"))
    errors = load_errors(path)
    assert len(errors) == 1
    assert errors[0].startswith("agent[0].start: expected a unit quaternion")
    assert "norm 1.1" in errors[0] and "--normalize-quaternions" in errors[0]

    scenario = load_scenario(path, normalize_quaternions=True)
    np.testing.assert_allclose(scenario.agent_poses[0][0], [0.0, 0.0, 0.0, 1.0])
    rotation = scenario.problem.agents[0].start
    np.testing.assert_allclose(rotation, np.diag([-1.0, -1.0, 1.0]), atol=1e-12)  # half turn about z

    code, out, err = run_check(capsys, str(path), "--normalize-quaternions")
    assert (code, err) == (0, [])
    assert "valid" in out.splitlines()[0]
    code, out, err = run_check(capsys, str(path))
    assert (code, out, err) == (2, "", [f"{path}: {errors[0]}"])


def test_quaternion_tolerance_is_1e_6(tmp_path):
    within = 1.0 + 5e-7
    path = write(tmp_path, SO3_BASE.replace("start = [1.0, 0.0, 0.0, 0.0]", f"start = [{within!r}, 0.0, 0.0, 0.0]"))
    load_scenario(path)
    outside = 1.0 + 2e-6
    path = write(tmp_path, SO3_BASE.replace("start = [1.0, 0.0, 0.0, 0.0]", f"start = [{outside!r}, 0.0, 0.0, 0.0]"))
    assert [line.split(":")[0] for line in load_errors(path)] == ["agent[0].start"]


def test_normalizing_rejects_a_zero_quaternion(tmp_path):
    path = write(
        tmp_path,
        SE3_FULL.replace(
            "goal = [10.0, -5.0, 2.0, 1.0, 0.0, 0.0, 0.0]", "goal = [10.0, -5.0, 2.0, 0.0, 0.0, 0.0, 0.0]"
        ),
    )
    assert load_errors(path, normalize_quaternions=True) == ["agent[2].goal: expected a nonzero quaternion"]
    # Without normalising, the message must not suggest it (a zero quaternion has no direction).
    [message] = load_errors(path)
    assert message.startswith("agent[2].goal: expected a unit quaternion") and "got zeros" in message
    assert "normalize" not in message


def test_normalizing_leaves_se2_poses_alone(tmp_path):
    # An SE2 pose has no quaternion: [0, 0, 0] is the origin, not a zero quaternion.
    text = 'group = "SE2"\nhorizon = 1.0\n[[agent]]\nname = "a"\nstart = [0.0, 0.0, 0.0]\ngoal = [2.0, 0.0, 0.0]\n'
    scenario = load_scenario(write(tmp_path, text), normalize_quaternions=True)
    np.testing.assert_array_equal(scenario.agent_poses[0][0], [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(scenario.agent_poses[0][1], [2.0, 0.0, 0.0])


# --- malformed files -----------------------------------------------------------------------------------
BASE = """\
name = "base"
group = "SE2"
horizon = 10.0
metric = "trace"
actuated = [0, 1]

[formation]
graph = "complete"
safety_distance = 1.0
sigma = 1.0

[[agent]]
name = "a1"
start = [0.0, 0.0, 0.0]
goal = [8.0, 0.0, 0.0]

[[agent]]
name = "a2"
start = [0.0, 3.0, 0.0]
goal = [8.0, 3.0, 0.0]

[[agent]]
name = "a3"
start = [0.0, 6.0, 0.0]
goal = [8.0, 6.0, 0.0]

[solver]
method = "indirect"
intervals = 200
"""


def edit(text: str, *replacements: tuple[str, str]) -> str:
    for old, new in replacements:
        assert text.count(old) == 1, f"{old!r} is not in the base file exactly once"
        text = text.replace(old, new)
    return text


def se2(*replacements):
    return edit(BASE, *replacements)


def with_edges(*edges: str) -> str:
    """BASE with [[edge]] tables inserted before [solver]."""
    return se2(("[solver]", "".join(f"[[edge]]\n{edge}\n\n" for edge in edges) + "[solver]"))


def so3(*replacements):
    return edit(SO3_BASE, *replacements)


SE3_BASE = 'group = "SE3"\nhorizon = 1.0\n[[agent]]\nname = "d"\nstart = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]\ngoal = [1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]\n'

# (id, file text, expected field, key words of its message, number of errors in the file)
MALFORMED = [
    ("missing-group", se2(('group = "SE2"\n', "")), "group", ["required", "missing"], 1),
    ("unknown-group", se2(('group = "SE2"', 'group = "SE4"')), "group", ["expected 'SE2', 'SO3' or 'SE3'", "'SE4'"], 1),
    ("horizon-zero", se2(("horizon = 10.0", "horizon = 0")), "horizon", ["expected a number > 0", "got 0"], 1),
    ("horizon-negative", se2(("horizon = 10.0", "horizon = -2.5")), "horizon", ["> 0", "-2.5"], 1),
    ("horizon-inf", se2(("horizon = 10.0", "horizon = inf")), "horizon", ["expected a finite number", "inf"], 1),
    ("horizon-string", se2(("horizon = 10.0", 'horizon = "10"')), "horizon", ["expected a number", "'10'"], 1),
    ("horizon-boolean", se2(("horizon = 10.0", "horizon = true")), "horizon", ["expected a number", "True"], 1),
    # Numbers the solvers' arithmetic cannot carry are errors, not tracebacks from the guesses.
    ("horizon-tiny", se2(("horizon = 10.0", "horizon = 1e-300")), "horizon", ["horizon long enough", "T = 1e-300"], 1),
    (
        "start-huge",
        se2(("start = [0.0, 3.0, 0.0]", "start = [-1e300, 3.0, 0.0]")),
        "agent[1].start",
        ["coordinates of at most 1e+50", "1e+300", "rescale"],
        1,
    ),
    (
        "start-nan",
        se2(("start = [0.0, 3.0, 0.0]", "start = [0.0, 3.0, nan]")),
        "agent[1].start[2]",
        ["finite", "nan"],
        1,
    ),
    (
        "start-string",
        se2(("start = [0.0, 3.0, 0.0]", 'start = [0.0, "3", 0.0]')),
        "agent[1].start[1]",
        ["expected a number", "'3'"],
        1,
    ),
    (
        "start-not-a-list",
        se2(("start = [0.0, 3.0, 0.0]", 'start = "origin"')),
        "agent[1].start",
        ["expected a list", "'origin'"],
        1,
    ),
    (
        "start-length",
        se2(("start = [0.0, 3.0, 0.0]", "start = [0.0, 3.0]")),
        "agent[1].start",
        ["expected 3 numbers", "[x, y, theta]", "got 2"],
        1,
    ),
    (
        "se3-goal-length",
        edit(SE3_BASE, ("goal = [1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]", "goal = [1.0, 0.0, 0.0, 1.0, 0.0, 0.0]")),
        "agent[0].goal",
        ["expected 7 numbers", "[x, y, z, qw, qx, qy, qz]", "got 6"],
        1,
    ),
    (
        "so3-non-unit-quaternion",
        so3(("goal = [1.0, 0.0, 0.0, 0.0]", "goal = [0.5, 0.5, 0.5, 0.6]")),
        "agent[1].goal",
        ["unit quaternion", "1e-06", "norm 1.0535", "--normalize-quaternions"],
        1,
    ),
    ("duplicate-name", se2(('name = "a3"', 'name = "a1"')), "agent[2].name", ["unique name", "'a1'", "agent[0]"], 1),
    ("empty-name", se2(('name = "a2"', 'name = ""')), "agent[1].name", ["non-empty string"], 1),
    (
        "agent-unknown-key",
        se2(('name = "a2"', 'name = "a2"\ncolour = "red"')),
        "agent[1].colour",
        ["unknown field", "name, start, goal, sigma"],
        1,
    ),
    (
        "agent-sigma-boolean",
        se2(('name = "a2"', 'name = "a2"\nsigma = false')),
        "agent[1].sigma",
        ["expected a number", "False"],
        1,
    ),
    ("agent-sigma-zero", se2(('name = "a2"', 'name = "a2"\nsigma = 0.0')), "agent[1].sigma", ["> 0"], 1),
    (
        "edge-unknown-agent",
        with_edges('agents = ["a1", "a9"]'),
        "edge[0].agents",
        ["unknown agent 'a9'", "'a1', 'a2', 'a3'"],
        1,
    ),
    (
        "edge-same-agent-twice",
        with_edges('agents = ["a2", "a2"]'),
        "edge[0].agents",
        ["two different agents", "'a2' twice"],
        1,
    ),
    ("edge-three-agents", with_edges('agents = ["a1", "a2", "a3"]'), "edge[0].agents", ["two agent names", "got 3"], 1),
    (
        "edge-listed-twice",
        with_edges('agents = ["a1", "a2"]', 'agents = ["a2", "a1"]'),
        "edge[1].agents",
        ["listed twice"],
        1,
    ),
    ("edge-missing-agents", with_edges("sigma = 2.0"), "edge[0].agents", ["required"], 1),
    ("edge-negative-sigma", with_edges('agents = ["a1", "a2"]\nsigma = -1.0'), "edge[0].sigma", ["> 0", "-1.0"], 1),
    (
        "start-closer-than-safety-distance",
        se2(("start = [0.0, 3.0, 0.0]", "start = [0.0, 0.5, 0.0]")),
        "agent[1].start",
        ["'a1' and 'a2'", "0.5 apart at the start", "safety distance 1", "phi = -0.75 <= 0"],
        1,
    ),
    (
        "goal-closer-than-edge-safety-distance",
        edit(
            with_edges('agents = ["a1", "a3"]\nsafety_distance = 5.0'),
            ("goal = [8.0, 6.0, 0.0]", "goal = [8.0, 4.5, 0.0]"),
        ),
        "agent[2].goal",
        ["'a1' and 'a3'", "4.5 apart at the goal", "safety distance 5", "phi = -4.75"],
        1,
    ),
    (
        "formation-distance-boolean",
        se2(("safety_distance = 1.0", "safety_distance = true")),
        "formation.safety_distance",
        ["expected a number", "True"],
        1,
    ),
    (
        "formation-unknown-graph",
        se2(('graph = "complete"', 'graph = "ring"')),
        "formation.graph",
        ["'complete' or 'edges'", "'ring'"],
        1,
    ),
    (
        "formation-unknown-key",
        se2(("sigma = 1.0", "sigma = 1.0\nradius = 2.0")),
        "formation.radius",
        ["unknown field", "graph, safety_distance, sigma"],
        1,
    ),
    (
        "metric-weight-count",
        se2(('metric = "trace"', "metric = [1.0, 2.0, 3.0]")),
        "metric",
        ["expected 2 weights", "[0, 1]", "got 3"],
        1,
    ),
    (
        "metric-negative-weight",
        se2(('metric = "trace"', "metric = [1.0, -2.0]")),
        "metric",
        ["list of positive weights", "-2.0"],
        1,
    ),
    (
        "metric-unknown-name",
        se2(('metric = "trace"', 'metric = "frobenius"')),
        "metric",
        ['"trace", "identity"', "'frobenius'"],
        1,
    ),
    (
        "actuated-out-of-range",
        se2(("actuated = [0, 1]", "actuated = [0, 3]")),
        "actuated",
        ["indices in 0..2", "SE2", "got [0, 3]"],
        1,
    ),
    ("actuated-negative", se2(("actuated = [0, 1]", "actuated = [-1, 1]")), "actuated[0]", [">= 0", "-1"], 1),
    (
        "actuated-repeated",
        se2(("actuated = [0, 1]", "actuated = [1, 1]"), ('metric = "trace"', 'metric = "identity"')),
        "actuated",
        ["distinct", "[1, 1]"],
        1,
    ),
    (
        "actuated-float",
        se2(("actuated = [0, 1]", "actuated = [0, 1.0]")),
        "actuated[1]",
        ["expected an integer", "1.0"],
        1,
    ),
    ("top-level-typo", se2(("horizon = 10.0", "horizn = 10.0")), "horizn", ["unknown field", "horizon"], 2),
    ("top-level-key-named-int", se2(('name = "base"', 'name = "base"\nint = 3')), "int", ["unknown field"], 1),
    ("invalid-toml", se2(("horizon = 10.0", "horizon = 10.0.0")), "invalid TOML", ["line 3"], 1),
    (
        "duplicate-toml-key",
        se2(('name = "a2"', 'name = "a2"\nname = "b2"')),
        "invalid TOML",
        ["line 19", "overwrite"],
        1,
    ),
    ("zero-agents", "agent = []\n" + BASE.split("[[agent]]")[0], "agent", ["at least 1 entry", "got 0"], 1),
    ("no-agents", BASE.split("[[agent]]")[0], "agent", ["required", "missing"], 1),
    (
        "agent-as-single-table",
        BASE.split("[[agent]]")[0] + '[agent]\nname = "a1"\nstart = [0.0, 0.0, 0.0]\ngoal = [1.0, 0.0, 0.0]\n',
        "agent",
        ["expected a list"],
        1,
    ),
    (
        "solver-method",
        se2(('method = "indirect"', 'method = "shooting"')),
        "solver.method",
        ["'direct', 'indirect' or 'prioritized'", "'shooting'"],
        1,
    ),
    (
        "solver-nlp-solver",
        se2(("intervals = 200", 'intervals = 200\nsolver = "snopt"')),
        "solver.solver",
        ["'ipopt' or 'fatrop'"],
        1,
    ),
    ("solver-intervals-too-few", se2(("intervals = 200", "intervals = 1")), "solver.intervals", [">= 2", "got 1"], 1),
    (
        "solver-intervals-float",
        se2(("intervals = 200", "intervals = 20.5")),
        "solver.intervals",
        ["expected an integer", "20.5"],
        1,
    ),
    (
        "solver-intervals-too-many",
        se2(("intervals = 200", "intervals = 1000000000")),
        "solver.intervals",
        ["<= 100000", "1000000000"],
        1,
    ),
    (
        "solver-explore-negative",
        se2(("intervals = 200", "intervals = 200\nexplore = -1")),
        "solver.explore",
        [">= 0"],
        1,
    ),
    (
        "solver-tolerance-one",
        se2(("intervals = 200", "intervals = 200\ntolerance = 1.0")),
        "solver.tolerance",
        ["< 1"],
        1,
    ),
    (
        "solver-max-iterations-zero",
        se2(("intervals = 200", "intervals = 200\nmax_iterations = 0")),
        "solver.max_iterations",
        [">= 1", "got 0"],
        1,
    ),
    (
        "solver-priority-not-permutation",
        se2(("intervals = 200", 'intervals = 200\npriority = ["a3", "a2", "a2"]')),
        "solver.priority",
        ["every agent exactly once", "['a3', 'a2', 'a2']"],
        1,
    ),
    (
        "solver-priority-unknown-agent",
        se2(("intervals = 200", 'intervals = 200\npriority = ["a3", "a2", "a4"]')),
        "solver.priority",
        ["unknown agent 'a4'"],
        1,
    ),
    (
        "solver-unknown-key",
        se2(('method = "indirect"', 'methd = "indirect"')),
        "solver.methd",
        ["unknown field", "method, intervals"],
        1,
    ),
    (
        "so3-safety-distance-2",
        so3(("safety_distance = 0.5", "safety_distance = 2.0")),
        "formation.safety_distance",
        ["chord length < 2", "SO3", "got 2"],
        1,
    ),
    (
        "so3-edge-safety-distance",
        SO3_BASE + '\n[[edge]]\nagents = ["cam", "dish"]\nsafety_distance = 2.5\n',
        "edge[0].safety_distance",
        ["chord length < 2", "got 2.5"],
        1,
    ),
    (
        "so3-same-pointing-at-start",
        so3((f"start = [{S!r}, 0.0, {S!r}, 0.0]", "start = [0.0, 1.0, 0.0, 0.0]")),
        "agent[1].start",
        ["'cam' and 'dish'", "0 apart at the start", "safety distance 0.5"],
        1,
    ),
]


PILLAR = 'name = "pillar-1"\ncenter = [4.0, 1.5]\nradius = 0.5'


def with_obstacles(*tables: str, base: str = BASE) -> str:
    """``base`` with [[obstacle]] tables appended (BASE's agents pass (4, 1.5) 1.5 away)."""
    return base + "".join(f"\n[[obstacle]]\n{table}\n" for table in tables)


def pillar(*replacements) -> str:
    return with_obstacles(edit(PILLAR, *replacements))


SO3_SUN = 'name = "sun"\ncenter = [0.0, 0.0, 1.0]\nradius = 0.5'

# Every bad [[obstacle]] of issue 22, each named by the obstacle (its name, or "obstacle-<n>").
MALFORMED += [
    (
        "obstacle-start-inside",
        pillar(("center = [4.0, 1.5]", "center = [0.2, 0.1]")),
        "agent[0].start",
        ["'a1'", "inside", 'obstacle "pillar-1"', "radius 0.5"],
        1,
    ),
    (
        "obstacle-goal-inside",
        pillar(("center = [4.0, 1.5]", "center = [8.0, 3.2]")),
        "agent[1].goal",
        ["'a2'", "inside", 'obstacle "pillar-1"'],
        1,
    ),
    (
        "obstacle-center-length",
        pillar(("center = [4.0, 1.5]", "center = [4.0, 1.5, 0.0]")),
        'obstacle "pillar-1".center',
        ["expected 2 numbers [x, y] for SE2", "got 3"],
        1,
    ),
    (
        "obstacle-radius-zero",
        pillar(("radius = 0.5", "radius = 0.0")),
        'obstacle "pillar-1".radius',
        ["expected a number > 0", "got 0.0"],
        1,
    ),
    (
        "obstacle-radius-negative",
        pillar(("radius = 0.5", "radius = -1.0")),
        'obstacle "pillar-1".radius',
        ["> 0", "-1.0"],
        1,
    ),
    (
        "obstacle-radius-missing",
        pillar(("\nradius = 0.5", "")),
        'obstacle "pillar-1".radius',
        ["required", "missing"],
        1,
    ),
    (
        "obstacle-sigma-zero",
        pillar(("radius = 0.5", "radius = 0.5\nsigma = 0.0")),
        'obstacle "pillar-1".sigma',
        ["expected a number > 0"],
        1,
    ),
    (
        "obstacle-unknown-agent",
        pillar(("radius = 0.5", 'radius = 0.5\nagents = ["a1", "a9"]')),
        'obstacle "pillar-1".agents',
        ["unknown agent 'a9'", "'a1', 'a2', 'a3'"],
        1,
    ),
    (
        "obstacle-unknown-key",
        pillar(("radius = 0.5", 'radius = 0.5\ncolour = "red"')),
        'obstacle "pillar-1".colour',
        ["unknown field", "center, radius, sigma, agents"],
        1,
    ),
    (
        "obstacle-duplicate-name",
        with_obstacles(PILLAR, edit(PILLAR, ("center = [4.0, 1.5]", "center = [2.0, 1.5]"))),
        'obstacle "pillar-1".name',
        ["expected a unique name", "obstacles 1 and 2"],
        1,
    ),
    (
        "obstacle-default-name",
        with_obstacles(PILLAR, "center = [2.0, 1.5, 9.0]\nradius = 0.5"),
        'obstacle "obstacle-2".center',
        ["expected 2 numbers"],
        1,
    ),
    (
        "obstacle-so3-not-unit",
        with_obstacles(edit(SO3_SUN, ("[0.0, 0.0, 1.0]", "[0.0, 0.0, 1.1]")), base=SO3_BASE),
        'obstacle "sun".center',
        ["expected a unit direction for SO3", "1e-06", "1.1"],
        1,
    ),
    (
        "obstacle-so3-chord",
        with_obstacles(edit(SO3_SUN, ("radius = 0.5", "radius = 2.0")), base=SO3_BASE),
        'obstacle "sun".radius',
        ["chord length < 2", "got 2"],
        1,
    ),
]


def test_obstacle_cases_are_valid_without_the_defect(tmp_path):
    for name, text in (("se2", pillar()), ("so3", with_obstacles(SO3_SUN, base=SO3_BASE))):
        assert len(load_scenario(write(tmp_path, text, f"{name}.toml")).problem.obstacles) == 1


def test_obstacles_land_where_they_should_and_round_trip(tmp_path):
    text = with_obstacles(PILLAR, 'center = [6.0, 4.5]\nradius = 0.25\nsigma = 2.5\nagents = ["a3", "a2"]')
    scenario = load_scenario(write(tmp_path, text))
    first, second = scenario.problem.obstacles
    assert (first.name, first.potential.center, first.potential.radius, first.potential.sigma, first.agents) == (
        "pillar-1",
        (4.0, 1.5),
        0.5,
        1.0,
        None,
    )
    assert (second.name, second.potential.center, second.potential.radius, second.potential.sigma) == (
        "obstacle-2",
        (6.0, 4.5),
        0.25,
        2.5,
    )
    assert second.agents == ("a3", "a2")
    assert [(term.agent, term.obstacle) for term in scenario.problem.obstacle_terms] == [
        (0, 0),
        (1, 0),
        (1, 1),
        (2, 0),
        (2, 1),
    ]
    again = assert_round_trip(scenario, tmp_path)
    assert again.problem.obstacles == scenario.problem.obstacles


def test_check_lists_the_obstacles_and_each_agents_clearance_at_start_and_goal(tmp_path, capsys):
    path = write(tmp_path, pillar(("radius = 0.5", 'radius = 0.5\nagents = ["a1"]')))
    code, out, err = run_check(capsys, str(path))
    assert code == 0 and err == []
    assert "  obstacles (1):" in out
    assert "    pillar-1: ObstacleBarrier(center=[4, 1.5], r=0.5, sigma=1), acting on a1" in out
    # |(0, 0) - (4, 1.5)| - 0.5 = 3.772, and the same from (8, 0).
    assert "      a1: clearance 3.772 at start, 3.772 at goal" in out
    assert "a2: clearance" not in out


def find_line(errors: list[str], field: str, words: list[str]) -> str:
    matches = [line for line in errors if line.startswith(f"{field}: ") and all(word in line for word in words)]
    assert matches, f"no error line for {field!r} with {words}; got {errors}"
    return matches[0]


@pytest.mark.parametrize(
    ("text", "field", "words", "count"), [case[1:] for case in MALFORMED], ids=[case[0] for case in MALFORMED]
)
def test_malformed_file_in_process(tmp_path, text, field, words, count):
    errors = load_errors(write(tmp_path, text))
    find_line(errors, field, words)
    assert len(errors) == count, errors
    assert all("\n" not in line for line in errors)


@pytest.mark.parametrize(
    ("text", "field", "words", "count"), [case[1:] for case in MALFORMED], ids=[case[0] for case in MALFORMED]
)
def test_malformed_file_through_the_cli(tmp_path, capsys, text, field, words, count):
    path = write(tmp_path, text)
    code, out, err = run_check(capsys, str(path))
    assert code == 2
    assert out == ""
    assert len(err) == count, err
    assert all(line.startswith(f"{path}: ") for line in err)
    find_line([line.removeprefix(f"{path}: ") for line in err], field, words)
    assert not any("Traceback" in line for line in err)


def test_malformed_cases_are_valid_without_the_defect(tmp_path):
    # The bases themselves load, so each case above fails for its own edit only.
    for name, text in (
        ("se2", BASE),
        ("so3", SO3_BASE),
        ("se3", SE3_BASE),
        ("edges", with_edges('agents = ["a1", "a3"]')),
    ):
        load_scenario(write(tmp_path, text, f"{name}.toml"))


def test_several_structural_errors_reported_together(tmp_path, capsys):
    text = se2(
        ("horizon = 10.0", "horizon = -1.0"),
        ("start = [0.0, 3.0, 0.0]", "start = [0.0, 3.0, nan]"),
        ('name = "a3"', 'name = "a3"\ncolour = "red"'),
        ("safety_distance = 1.0", 'safety_distance = "far"'),
        ('method = "indirect"', 'method = "newton"'),
    )
    expected = [
        "horizon: expected a number > 0",
        "agent[1].start[2]: expected a finite number",
        "agent[2].colour: unknown field",
        "formation.safety_distance: expected a number, got 'far'",
        "solver.method: expected 'direct', 'indirect' or 'prioritized', got 'newton'",
    ]
    path = write(tmp_path, text)
    errors = load_errors(path)
    assert len(errors) == len(expected), errors
    for start in expected:
        assert any(line.startswith(start) for line in errors), (start, errors)
    code, out, err = run_check(capsys, str(path))
    assert (code, out, err) == (2, "", [f"{path}: {line}" for line in errors])


def test_several_semantic_errors_reported_together(tmp_path, capsys):
    text = edit(
        with_edges('agents = ["a1", "zz"]', 'agents = ["a3", "a3"]'),
        ('name = "a2"', 'name = "a1"'),
        ("goal = [8.0, 6.0, 0.0]", "goal = [8.0, 6.0, 0.0, 1.0]"),
        ('metric = "trace"', "metric = [1.0, 2.0, 3.0]"),
        ("intervals = 200", 'intervals = 200\npriority = ["a3", "a3"]'),
    )
    expected = [
        "metric: expected 2 weights",
        "agent[2].goal: expected 3 numbers",
        "agent[1].name: expected a unique name, 'a1' is also agent[0]",
        "edge[0].agents: names unknown agent 'zz'",
        "edge[1].agents: expected two different agents, got 'a3' twice",
        "solver.priority: expected every agent exactly once",
    ]
    path = write(tmp_path, text)
    errors = load_errors(path)
    assert len(errors) == len(expected), errors
    for start in expected:
        assert any(line.startswith(start) for line in errors), (start, errors)
    code, out, err = run_check(capsys, str(path))
    assert (code, out, err) == (2, "", [f"{path}: {line}" for line in errors])


def test_unreadable_and_non_utf8_files(tmp_path, capsys):
    missing = tmp_path / "missing.toml"
    assert load_errors(missing) == ["cannot read the file: No such file or directory"]
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b'name = "\xff"\n')
    assert load_errors(binary) == ["expected a UTF-8 text file"]
    code, out, err = run_check(capsys, str(missing))
    assert (code, out, err) == (2, "", [f"{missing}: cannot read the file: No such file or directory"])


def test_valid_file_through_the_cli(tmp_path, capsys):
    path = write(tmp_path, SE2_FULL.replace("@GRAPH@", "edges"))
    code, out, err = run_check(capsys, str(path))
    assert (code, err) == (0, [])
    lines = out.splitlines()
    assert lines[0] == "scenario 'full-se2': valid"
    assert "  interacting pairs (3, graph edges):" in lines
    assert any(line.startswith("    a1-a3: CollisionBarrier(d=1.2, sigma=7)") for line in lines)


@pytest.mark.slow
def test_subprocess_check_reports_one_line_per_error(tmp_path):
    text = se2(
        ("horizon = 10.0", "horizon = inf"),
        ('name = "a3"', 'name = "a3"\nspeed = 2'),
        ("intervals = 200", "intervals = 0"),
    )
    path = write(tmp_path, text)
    result = subprocess.run(
        [sys.executable, "-m", "lieswarm", "check", str(path)], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 2
    assert result.stdout == ""
    assert "Traceback" not in result.stderr
    lines = result.stderr.splitlines()
    assert result.stderr.endswith("\n") and len(lines) == 3, result.stderr
    assert [line.removeprefix(f"{path}: ").split(":")[0] for line in lines] == [
        "horizon",
        "agent[2].speed",
        "solver.intervals",
    ]


def test_the_prioritized_method_may_explore_priority_orders(tmp_path):
    # explore = N asks the prioritized method for N planning orders.
    text = SE2_FULL.replace("@GRAPH@", "complete").replace("explore = 0", "explore = 3")
    scenario = load_scenario(write(tmp_path, text))
    assert scenario.solver.method == "prioritized" and scenario.solver.explore == 3
