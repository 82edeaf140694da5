"""The optima benchmark's independent reference (benchmarks/reference.py) and its bookkeeping
(benchmarks/optima.py): no solve, only the starts and the records."""

from __future__ import annotations

import ast
import importlib.util
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from lieswarm import Agent, Formation, FormationProblem
from lieswarm.groups import SE2, SO3
from lieswarm.testing import circle_swap, se3_circle_swap

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"


def load(name: str):
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, BENCHMARKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses resolve their module through sys.modules
    spec.loader.exec_module(module)
    return module


reference = load("reference")
KNOTS = 41


def pointing_team() -> FormationProblem:
    """Three SO(3) pointing agents whose pointing directions swap round (chords ≥ 1.5 d apart)."""
    quarter = np.sqrt(0.5)
    poses = [
        ([1.0, 0.0, 0.0, 0.0], [quarter, 0.0, 0.0, quarter]),
        ([quarter, 0.0, 0.0, quarter], [0.0, 0.0, 0.0, 1.0]),
        ([quarter, 0.0, -quarter, 0.0], [quarter, 0.0, quarter, 0.0]),
    ]
    agents = [Agent(f"s{i}", SO3(), np.array(a), np.array(b)) for i, (a, b) in enumerate(poses)]
    return FormationProblem(agents, 8.0, Formation.complete([a.name for a in agents], safety_distance=0.5))


TEAMS = {"SE2": circle_swap(4), "SE3": se3_circle_swap(3), "SO3": pointing_team()}


def starts(problem: FormationProblem, name: str, count: int, seed: int = 7) -> list:
    return [reference.draw_start(problem, reference.start_rng(seed, name, k), KNOTS) for k in range(count)]


@pytest.mark.parametrize("group", sorted(TEAMS))
def test_starts_stay_in_the_barriers_domain_and_join_start_to_goal(group):
    problem = TEAMS[group]
    drawn = [start for start in starts(problem, group, 6) if not start.skipped]
    assert drawn, "every start was skipped"
    for start in drawn:
        for agent, path in zip(problem.agents, start.configurations, strict=True):
            assert path.shape == (KNOTS, *agent.start.shape)
            np.testing.assert_allclose(path[0], agent.start, atol=1e-12)
            np.testing.assert_allclose(path[-1], agent.goal, atol=1e-12)
            # Every knot a group element: a rotation block with RᵀR = 1 (to rounding).
            rotation = path[:, :3, :3] if group != "SE2" else path[:, :2, :2]
            gram = np.einsum("kji,kjl->kil", rotation, rotation)
            np.testing.assert_allclose(gram, np.broadcast_to(np.eye(rotation.shape[1]), gram.shape), atol=1e-9)
        # The model's own margins φ, knot by knot: not the start's own check.
        margins = np.array([problem.margins([path[k] for path in start.configurations]) for k in range(KNOTS)])
        assert margins.min() > 0


def test_starts_are_deterministic_per_seed_and_case():
    problem = TEAMS["SE2"]
    first = starts(problem, "a", 3)
    again = starts(problem, "a", 3)
    for one, two in zip(first, again, strict=True):
        for p, q in zip(one.configurations, two.configurations, strict=True):
            np.testing.assert_array_equal(p, q)
    other_seed = starts(problem, "a", 3, seed=8)
    other_case = starts(problem, "b", 3)
    for other in (other_seed, other_case):
        assert not np.allclose(first[0].configurations[0], other[0].configurations[0])


def test_the_reference_imports_nothing_from_the_exploration_or_the_guess_builders():
    tree = ast.parse((BENCHMARKS / "reference.py").read_text())
    imported = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            imported.setdefault(node.module, set()).update(alias.name for alias in node.names)
        elif isinstance(node, ast.Import):
            imported.update({alias.name: set() for alias in node.names})
    lieswarm_modules = {name for name in imported if name.startswith("lieswarm")}
    assert not any(name.startswith(("lieswarm.explore", "lieswarm.guesses")) for name in lieswarm_modules)
    assert lieswarm_modules <= {
        "lieswarm.groups",
        "lieswarm.model.problem",
        "lieswarm.numerics.windings",
        "lieswarm.solvers.direct",
    }
    # From the solver, only the solve and the guess type it takes.
    assert imported["lieswarm.solvers.direct"] == {"Guess", "solve"}


def test_draws_take_both_signs_both_ways_round_and_varied_speeds():
    problem = TEAMS["SE2"]
    rng = np.random.default_rng(0)
    draws = [reference.draw_agent(rng, problem, 0) for _ in range(200)]
    signs = {np.sign(bump[0]) for draw in draws for bump in draw.bumps}
    assert signs == {-1.0, 1.0}
    assert {draw.long_way for draw in draws} == {False, True}
    assert {draw.tangent for draw in draws} == {False, True}
    assert len({draw.window for draw in draws}) > 10
    tau = np.linspace(0.0, 1.0, 201)
    for draw in draws[:20]:
        s = reference.progress(draw.speed, draw.window, tau)
        assert s[0] == 0.0 and abs(s[-1] - 1.0) < 1e-12
        assert np.all(np.diff(s) >= 0)


def test_the_long_way_round_turns_a_unicycle_by_the_complement():
    # Heading 0.5 rad to 1.5 rad: the short way turns +1, the long way 1 - 2π.
    agent = Agent("u", SE2(), np.array([0.0, 0.0, 0.5]), np.array([4.0, 0.0, 1.5]))
    problem = FormationProblem([agent], 5.0)
    for long_way, expected in ((False, 1.0), (True, 1.0 - 2 * np.pi)):
        draw = reference.AgentDraw((0.0, 0.0, 0.0), (0.0, 1.0), (), (), long_way, False)
        path = reference.agent_path(problem, 0, draw, KNOTS)
        headings = np.unwrap(np.arctan2(path[:, 1, 0], path[:, 0, 0]))
        assert headings[-1] - headings[0] == pytest.approx(expected, abs=1e-12)


def test_the_long_way_round_of_a_rotation_keeps_its_axis_and_its_end():
    start, goal = TEAMS["SO3"].agents[0].start, TEAMS["SO3"].agents[0].goal
    short = reference.rotation_increment(SO3(), start, goal, long_way=False)
    long = reference.rotation_increment(SO3(), start, goal, long_way=True)
    assert np.linalg.norm(short) == pytest.approx(np.pi / 2, abs=1e-12)  # a quarter turn about z
    assert np.linalg.norm(long) == pytest.approx(2 * np.pi - np.pi / 2, abs=1e-12)
    assert np.cross(short, long) == pytest.approx(np.zeros(3), abs=1e-12)
    np.testing.assert_allclose(start @ SO3().exp(long), goal, atol=1e-12)


def test_bumps_go_sideways():
    # SE(3): every bump direction is normal to the segment from start to goal.
    problem = TEAMS["SE3"]
    rng = np.random.default_rng(1)
    agent = problem.agents[0]
    segment = agent.group.position(agent.goal) - agent.group.position(agent.start)
    directions = [d for _ in range(50) for d in reference.draw_agent(rng, problem, 0).directions]
    assert directions
    assert max(abs(d @ segment) for d in directions) < 1e-9 * np.linalg.norm(segment)
    # SO(3): a bump moves the pointing direction off its unbumped path, and back at the ends.
    problem = TEAMS["SO3"]
    plain = reference.AgentDraw((0.0, 0.0, 0.0), (0.0, 1.0), (), (), False, False)
    bumped = reference.AgentDraw((0.0, 0.0, 0.0), (0.0, 1.0), ((0.4, 0.5, 0.2),), (np.zeros(3),), False, False)
    base, moved = (reference.agent_path(problem, 0, draw, KNOTS)[:, :, 0] for draw in (plain, bumped))
    offsets = np.linalg.norm(moved - base, axis=1)
    assert offsets[KNOTS // 2] == pytest.approx(2 * np.sin(0.4 / 2), rel=1e-9)  # a 0.4 rad push, as a chord
    assert offsets[0] == offsets[-1] == 0.0


def test_bookkeeping_of_the_benchmark():
    optima = load("optima")
    assert optima.found_by(10.0, 10.0 * (1 + 1e-8)) == (10.0, "both")
    assert optima.found_by(9.0, 10.0) == (9.0, "independent")
    assert optima.found_by(None, 10.0) == (10.0, "broad")
    text = optima.class_difference({"a-b": 0, "a-c": -1, "b-c": 0}, {"a-b": -1, "a-c": -1, "b-c": 1})
    assert text == "2 pairs differ (reference→found): a-b 0→-1, b-c 0→1"
    assert optima.short_reason(text) == "2 pairs flipped"
    turned = optima.class_difference({"a-b": 0}, {"a-b": 1}, {"a": 0, "b": 1}, {"a": 1, "b": 0})
    assert optima.short_reason(turned) == "1 pair flipped, 2 agents turned"
    assert optima.short_reason(optima.class_difference({"a-b": 0}, {"a-b": 0})) == "another optimum of the same class"
    problem = TEAMS["SE2"]
    settings = {"starts": 64}
    assert optima.fingerprint(problem, settings) == optima.fingerprint(circle_swap(4), settings)
    assert optima.fingerprint(problem, settings) != optima.fingerprint(circle_swap(4, horizon=11.0), settings)
    assert optima.fingerprint(problem, settings) != optima.fingerprint(problem, {"starts": 32})


def test_blind_spots_name_the_case_the_gap_and_the_pairs(tmp_path):
    optima = load("optima")
    record = {
        "case": "random 1",
        "group": "SE2",
        "agents": 5,
        "independent": {"best": 23.5, "best_start": 3, "classes": {"a-b": -1, "a-c": 0}},
        "broad": {"best": 26.45, "classes": {"a-b": 0, "a-c": 0}},
    }
    (tmp_path / "optima-reference-seed7.json").write_text(optima.json.dumps({"seed": 7, "cases": {"random 1": record}}))
    text = optima.blind_spots(tmp_path)
    assert "1 of 1 cases so far." in text
    assert "seed 7, random 1 (SE2, 5 agents): independent 23.5 (start 3), broad 26.45 (broad 12.6 % above)" in text
    assert "1 pair differs (reference→found): a-b -1→0" in text
    # The winning start redrawn from its seed: one description per agent of the case.
    assert text.count("short way") + text.count("long way") == 5
    draw = reference.AgentDraw((0.1, 0.0, 0.0), (0.2, 0.9), ((-1.5, 0.4, 0.2),), (np.zeros(2),), True, True)
    assert reference.describe_draw(draw, 0.5) == "long way, tangent headings, moves in 0.20-0.90, bumps -3.00d@0.40"


@pytest.mark.parametrize(("group", "long_class"), [("SE2", -1), ("SE3", 1), ("SO3", 1)])
def test_rotation_classes_tell_the_long_way_round_from_the_short(group, long_class):
    optima = load("optima")
    problem = TEAMS[group]
    for long_way, expected in ((False, 0), (True, long_class)):
        draw = reference.AgentDraw((0.0, 0.0, 0.0), (0.0, 1.0), (), (), long_way, False)
        paths = [reference.agent_path(problem, index, draw, KNOTS) for index in range(problem.size)]
        classes = optima.rotation_classes(problem, SimpleNamespace(configurations=paths))
        # SE(2): the circle swap keeps its heading, so the long way is one full turn (class -1).
        assert classes == dict.fromkeys(problem.names, expected)
    text = optima.class_difference({"a-b": 0}, {"a-b": 0}, {"a": 0, "b": 1}, {"a": 0, "b": 0})
    assert text == "same winding classes; 1 agent turns another way (rotation class, reference→found): b 1→0"


def test_a_stored_reference_gets_its_rotation_classes_back_from_its_best_start():
    optima = load("optima")
    problem = circle_swap(2)
    arguments = SimpleNamespace(seed=7, intervals=12)
    start = reference.draw_start(problem, reference.start_rng(7, "pair", 0), 13)
    solution = reference.solve(problem, guess=reference.Guess(start.configurations, "start 0"), intervals=12)
    assert solution.converged
    record = {"found_by": "both", "independent": {"best": solution.cost, "best_start": 0}}
    assert optima.backfill_rotations("pair", problem, record, arguments)
    assert record["rotations"] == record["independent"]["rotations"] == optima.rotation_classes(problem, solution)
    # A stored cost the start does not land on (another code, another start) is left alone.
    stale = {"found_by": "both", "independent": {"best": solution.cost * 1.01, "best_start": 0}}
    assert not optima.backfill_rotations("pair", problem, stale, arguments)
    assert "rotations" not in stale
