"""Fuzzing the solvers (issue 20): random valid teams of 2 to 4 agents on SE(2), SO(3) and SE(3),
written as scenario documents and loaded as a user's file is, solved at a small K.

The property: ``lieswarm.solve`` returns a :class:`Solution` whose status is a :class:`Status`
(converged or a clean failure), never raises, and no output holds a NaN: the cost, energies,
potential, separations, configurations, controls, costates, the certificate's figures,
``summary()`` and the saved ``.npz`` read back.

The scenario format names only SE2, SO3 and SE3 (docs/scenario-format.md), so custom groups,
which exist only in Python, are not fuzzed here.
"""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

import lieswarm
from lieswarm.groups import group_by_name
from lieswarm.io.outputs import write_outputs
from lieswarm.io.scenario import dump_scenario, load_scenario, parse_scenario
from lieswarm.solution import Solution, Status
from lieswarm.verify import verify_result

POSE_SIZES = {"SE2": 3, "SO3": 4, "SE3": 7}
#: Boundary poses of every pair at least this many safety distances apart (issue 20).
SPACING = 1.5


def unit_quaternion(rng: np.random.Generator) -> list[float]:
    quaternion = rng.normal(size=4)
    quaternion /= np.linalg.norm(quaternion)
    return list(quaternion * np.sign(quaternion[0]))


def random_pose(rng: np.random.Generator, group: str, extent: float) -> list[float]:
    if group == "SE2":
        return [*rng.uniform(-extent, extent, size=2), rng.uniform(-math.pi, math.pi)]
    if group == "SO3":
        return unit_quaternion(rng)
    return [*rng.uniform(-extent, extent, size=3), *unit_quaternion(rng)]


def spread(poses: list[list[float]], group: str, distance: float) -> bool:
    """Whether every pair of poses is at least SPACING safety distances apart (SO3: the chord
    between the pointing directions R e1, theory §3)."""
    group_object = group_by_name(group)
    points = [group_object.position(group_object.from_pose(np.array(pose))) for pose in poses]
    return all(
        np.linalg.norm(points[i] - points[j]) >= SPACING * distance
        for i in range(len(points))
        for j in range(i + 1, len(points))
    )


#: Per group: the default actuated directions, then the alternatives the generator also draws.
ACTUATIONS = {
    "SE2": ([0, 1], [0, 1, 2]),
    "SO3": ([0, 1, 2], [0, 1]),
    "SE3": ([0, 1, 2, 3], [0, 1, 2, 3, 4, 5]),
}


def spread_poses(rng: np.random.Generator, group: str, count: int, distance: float, resting: int | None) -> dict:
    """Starts and goals, each set SPACING d apart; agent ``resting`` (if any) has its goal at its start."""
    extent = distance * (1.5 + count)
    while True:
        starts = [random_pose(rng, group, extent) for _ in range(count)]
        if spread(starts, group, distance):
            break
    while True:
        goals = [random_pose(rng, group, extent) for _ in range(count)]
        if resting is not None:
            goals[resting] = list(starts[resting])
        if spread(goals, group, distance):
            return {"start": starts, "goal": goals}


def random_scenario(seed: int, group: str, method: str, explore: int | None) -> dict:
    """A random valid scenario document: 2 to 4 agents, starts and goals SPACING d apart, a
    random sigma per agent, a random metric, a random horizon, K from 12 to 20; sometimes other
    actuated directions, an agent at rest, or an ``"edges"`` graph of some of the pairs."""
    rng = np.random.default_rng(seed)
    count = int(rng.integers(2, 5))
    # SO3: chords on the unit sphere; four directions 1.5 d apart leave room for d up to 0.7.
    distance = float(rng.uniform(0.2, 0.7)) if group == "SO3" else float(rng.uniform(0.4, 1.2))
    resting = int(rng.integers(count)) if rng.random() < 0.2 else None
    poses = spread_poses(rng, group, count, distance, resting)
    default, other = ACTUATIONS[group]
    actuated = other if rng.random() < 0.25 else default
    metric = ["trace", "identity", [float(w) for w in rng.uniform(0.3, 3.0, size=len(actuated))]][rng.integers(3)]
    names = [f"a{index}" for index in range(count)]
    document = {
        "name": f"fuzz-{group}-{seed}",
        "group": group,
        "horizon": float(rng.uniform(5.0, 15.0)),
        "metric": metric,
        "actuated": actuated,
        "formation": {"safety_distance": distance, "sigma": float(rng.uniform(0.2, 5.0))},
        "agent": [
            {"name": name, "start": poses["start"][i], "goal": poses["goal"][i], "sigma": float(rng.uniform(0.2, 5.0))}
            for i, name in enumerate(names)
        ],
        "solver": {"method": method, "intervals": int(rng.integers(12, 21))},
    }
    if rng.random() < 0.2:
        pairs = [[names[i], names[j]] for i in range(count) for j in range(i + 1, count)]
        document["formation"]["graph"] = "edges"
        document["edge"] = [{"agents": pair} for pair in pairs if rng.random() < 0.6]
    if explore is not None:
        document["solver"]["explore"] = explore
    return document


def load_through_a_file(document: dict, directory: Path):
    """The document as a user's TOML file, loaded by ``load_scenario`` (through dump_scenario's
    writer, which the loader's tests check round-trips exactly)."""
    path = directory / "scenario.toml"
    path.write_text(dump_scenario(parse_scenario(document)), encoding="utf-8")
    scenario = load_scenario(path)
    assert tomllib.loads(path.read_text(encoding="utf-8"))["agent"] == document["agent"]
    return scenario


# --- what every result must satisfy ------------------------------------------------------------
def nan_fields(solution: Solution, label: str = "solution") -> list[str]:
    """The output fields of ``solution`` (and its stages) that hold a NaN."""
    found = []
    arrays = {
        "times": solution.times,
        "control_times": solution.control_times,
        "costate_times": solution.costate_times,
        "configurations": solution.configurations,
        "poses": solution.poses,
        "controls": solution.controls,
        "costates": solution.costates,
    }
    for name, value in arrays.items():
        if any(
            np.isnan(np.asarray(item, dtype=float)).any() for item in (value if isinstance(value, list) else [value])
        ):
            found.append(f"{label}.{name}")
    scalars = {
        "cost": solution.cost,
        "potential": solution.potential,
        **{f"energies[{k}]": v for k, v in solution.energies.items()},
    }
    for pair, entry in solution.min_separation.items():
        scalars |= {f"min_separation[{pair}].{key}": value for key, value in entry.items()}
    if solution.certificate is not None:
        certificate = solution.certificate
        scalars |= {
            f"certificate.{name}": getattr(certificate, name)
            for name in (
                "bvp_residual",
                "boundary_residual",
                "hamiltonian_drift",
                "direct_cost",
                "direct_cost_extrapolated",
                "indirect_cost",
                "direct_indirect_gap",
                "min_separation",
                "min_margin",
            )
        }
    found += [f"{label}.{name}" for name, value in scalars.items() if isinstance(value, float) and math.isnan(value)]
    found += [f"{label}.summary().{path}" for path in nan_strings(solution.summary())]
    for name, stage in solution.stages.items():
        found += nan_fields(stage, f"{label}.stages[{name}]")
    return found


def nan_strings(value, path: str = "") -> list[str]:
    """Where ``summary()`` (JSON-ready: NaN written as the string "nan") holds a NaN."""
    if isinstance(value, dict):
        return [found for key, item in value.items() for found in nan_strings(item, f"{path}.{key}" if path else key)]
    if isinstance(value, list):
        return [found for index, item in enumerate(value) for found in nan_strings(item, f"{path}[{index}]")]
    return [path] if value == "nan" or (isinstance(value, float) and math.isnan(value)) else []


def check_against_verify(solution: Solution, scenario, scenario_path: Path, directory: Path) -> None:
    """A certified result is converged and ``lieswarm verify`` accepts it (issue 20: never a
    certified result that verify rejects)."""
    if not solution.certified:
        return
    assert solution.converged, f"certified but {solution.status}"
    write_outputs(solution, directory, scenario.name, problem=scenario.problem)
    verification = verify_result(directory, scenario=scenario_path)
    assert verification.passed, verification.verdict() + "\n" + verification.table()


def assert_clean_result(solution, scenario, tmp_path: Path) -> None:
    assert isinstance(solution, Solution)
    assert isinstance(solution.status, Status)
    assert isinstance(solution.message, str) and solution.message
    assert not nan_fields(solution), f"NaN in {nan_fields(solution)}: {solution.status} {solution.message}"
    saved = tmp_path / "solution.npz"
    solution.save(saved)
    assert not nan_fields(Solution.load(saved), "loaded")
    check_against_verify(solution, scenario, tmp_path / "scenario.toml", tmp_path / "result")


def solve_case(seed: int, group: str, method: str, explore: int | None, tmp_path: Path):
    document = random_scenario(seed, group, method, explore)
    scenario = load_through_a_file(document, tmp_path)
    scenario.problem.check()
    solution = lieswarm.solve(scenario)
    assert_clean_result(solution, scenario, tmp_path)
    return solution


# --- the quick sample (every group, both methods, a few with the default exploration) ----------
QUICK = [
    (1, "SE2", "direct", 0),
    (2, "SE2", "indirect", 0),
    (3, "SO3", "direct", 0),
    (4, "SO3", "indirect", 0),
    (5, "SE3", "direct", 0),
    (6, "SE3", "indirect", 0),
    (7, "SE2", "indirect", None),
    (8, "SE3", "indirect", None),
]


@pytest.mark.parametrize("seed, group, method, explore", QUICK, ids=[f"{g}-{m}-{e}-{s}" for s, g, m, e in QUICK])
def test_random_problems_give_a_solution_or_a_clean_failure(tmp_path, seed, group, method, explore):
    solve_case(seed, group, method, explore, tmp_path)


def test_the_random_problems_are_valid_and_spread():
    """The generator keeps its promise: every boundary pair at least SPACING d apart."""
    for seed in range(20):
        for group in POSE_SIZES:
            document = random_scenario(seed, group, "direct", 0)
            scenario = parse_scenario(document)
            scenario.problem.check()
            distance = document["formation"]["safety_distance"]
            for key in ("start", "goal"):
                assert spread([agent[key] for agent in document["agent"]], group, distance)
            assert 2 <= scenario.problem.size <= 4


# --- the larger sample ------------------------------------------------------------------------
SLOW = [
    (seed, group, method, explore)
    for seed in range(100, 104)
    for group in POSE_SIZES
    for method, explore in (("direct", 0), ("indirect", 0), ("indirect", None))
]


@pytest.mark.slow
@pytest.mark.parametrize("seed, group, method, explore", SLOW, ids=[f"{g}-{m}-{e}-{s}" for s, g, m, e in SLOW])
def test_more_random_problems_give_a_solution_or_a_clean_failure(tmp_path, seed, group, method, explore):
    solve_case(seed, group, method, explore, tmp_path)


# --- failures the fuzzing found in the solvers, kept until they are fixed -----------------------
def two_crossing_unicycles(**changes) -> dict:
    document = {
        "name": "crossing",
        "group": "SE2",
        "horizon": 5.0,
        "agent": [
            {"name": "a", "start": [0.0, 0.0, 0.0], "goal": [4.0, 0.0, 0.0]},
            {"name": "b", "start": [4.0, 0.3, 3.14159], "goal": [0.0, 0.3, 3.14159]},
        ],
        "solver": {"method": "direct", "intervals": 12, "explore": 0},
    }
    return document | changes


def with_huge_sigmas(document: dict) -> dict:
    document["formation"]["sigma"] = 1e308
    for agent in document["agent"]:
        agent["sigma"] = 1e308
    return document


INFINITE_GUESS_COSTS = {
    "metric 1e308, direct": two_crossing_unicycles(metric=[1e308, 1e308]),
    "metric 1e308, indirect": two_crossing_unicycles(
        metric=[1e308, 1e308], solver={"method": "indirect", "intervals": 12, "explore": 0}
    ),
    # Four SO3 pointers (seed 4 of the quick sample), the default exploration.
    "sigma 1e308, SO3, exploration": with_huge_sigmas(random_scenario(4, "SO3", "indirect", None)),
}


@pytest.mark.parametrize("document", INFINITE_GUESS_COSTS.values(), ids=INFINITE_GUESS_COSTS.keys())
def test_weights_that_overflow_every_cost_are_refused_naming_the_field(tmp_path, document):
    # With weights or sigmas near 1e308 every motion's cost is inf: the loader refuses them
    # (model.problem.LARGEST_SCALE) instead of the solvers failing on an inf guess.
    with pytest.raises(lieswarm.ScenarioError) as refused:
        load_through_a_file(document, tmp_path)
    assert all(
        re.search(r"^(agent\[\d+\]\.metric|formation\.edge\(.*\)): expected (weights|sigma) of at most 1e\+50", line)
        for line in refused.value.errors
    )


def test_a_subnormal_safety_distance_gives_a_clean_failure(tmp_path):
    document = two_crossing_unicycles(formation={"safety_distance": 5e-324})
    del document["solver"]["explore"]  # the default exploration
    scenario = load_through_a_file(document, tmp_path)
    assert_clean_result(lieswarm.solve(scenario), scenario, tmp_path)


def test_an_iteration_limit_beyond_a_c_int_is_an_invalid_value(tmp_path):
    scenario = load_through_a_file(two_crossing_unicycles(), tmp_path)
    with pytest.raises(ValueError, match="max_iterations"):
        lieswarm.solve(scenario, max_iterations=2**31)
