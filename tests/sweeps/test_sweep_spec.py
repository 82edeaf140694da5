"""The sweep file: its points, their keys and chains, and the one-line errors naming each key."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import EXAMPLE
from lieswarm.io.scenario import ScenarioError, load_scenario
from lieswarm.sweeps.spec import load_sweep
from lieswarm.sweeps.teams import first_cases

SRC = Path(__file__).resolve().parents[2] / "src"


def write_sweep(folder: Path, text: str) -> Path:
    shutil.copy(EXAMPLE, folder / "three_unicycles.toml")
    path = folder / "sweep.toml"
    path.write_text('scenario = "three_unicycles.toml"\n' + text)
    return path


def errors_of(path: Path) -> list[str]:
    with pytest.raises(ScenarioError) as caught:
        load_sweep(path)
    return caught.value.errors


def test_a_grid_is_the_product_of_its_lists_applied_by_dotted_paths(tmp_path):
    path = write_sweep(
        tmp_path,
        '[grid]\nhorizon = [8.0, 12.0]\n"formation.sigma" = [0.5, 1.0, 2.0]\n"agent.a2.sigma" = [3.0]\n'
        '"agent.a1.start.2" = [3.0]\n[solver]\nmethod = "direct"\nintervals = 20\n',
    )
    sweep = load_sweep(path)
    assert len(sweep.points) == 6 and sweep.parameters == (
        "horizon",
        "formation.sigma",
        "agent.a2.sigma",
        "agent.a1.start.2",
    )
    last = sweep.points[-1]
    assert last.parameters == {"horizon": 12.0, "formation.sigma": 2.0, "agent.a2.sigma": 3.0, "agent.a1.start.2": 3.0}
    scenario = last.scenario
    assert scenario.problem.horizon == 12.0 and scenario.sigma == 2.0
    assert [agent.sigma for agent in scenario.problem.agents] == [2.0, 3.0, 2.0]
    assert scenario.problem.agents[0].start_pose[2] == pytest.approx(3.0)
    # The sweep's [solver] table overrides the scenario's.
    assert scenario.solver.method == "direct" and scenario.solver.intervals == 20
    # Keys: distinct per point, and the same on another load (a hash of the point's scenario).
    keys = [point.key for point in sweep.points]
    assert len(set(keys)) == 6 and keys == [point.key for point in load_sweep(path).points]
    # Continuation runs along the last key with several values, the others fixed.
    assert sweep.axis == "formation.sigma" and sweep.chains() == [[0, 1, 2], [3, 4, 5]]


def test_continuation_can_be_turned_off(tmp_path):
    sweep = load_sweep(write_sweep(tmp_path, 'continuation = false\n[grid]\n"formation.sigma" = [0.5, 1.0]\n'))
    assert sweep.chains() == [[0], [1]]


def test_a_random_sweep_draws_the_campaigns_teams(tmp_path):
    path = tmp_path / "random.toml"
    path.write_text('[random]\ncount = 3\nseed = 20\nmax_agents = 3\n[solver]\nmethod = "direct"\nintervals = 20\n')
    sweep = load_sweep(path)
    cases = first_cases(20, 3, 3)
    assert [point.parameters["index"] for point in sweep.points] == [case.index for case in cases]
    assert [len(point.scenario.problem.agents) for point in sweep.points] == [case.size for case in cases]
    assert all(point.scenario.solver.intervals == 20 for point in sweep.points)
    assert sweep.chains() == [[0], [1], [2]]


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ('[grid]\n"formation.sgima" = [1.0]\n', 'grid."formation.sgima": unknown path; expected formation.KEY'),
        (
            '[grid]\n"agent.a9.sigma" = [1.0]\n',
            "grid.\"agent.a9.sigma\": unknown path: no agent 'a9' in the scenario (there are a1, a2, a3)",
        ),
        ("[grid]\nhorizon = []\n", "grid.horizon: expected a non-empty list of values, got []"),
        ("[grid]\nhorizon = 8.0\n", "grid.horizon: expected a non-empty list of values, got 8.0"),
        ('[grid]\nhorizon = [8.0, "long"]\n', "grid.horizon[1] = 'long': horizon: expected a number, got 'long'"),
        (
            '[grid]\n"formation.sigma" = [1.0, -1.0]\n',
            'grid."formation.sigma"[1] = -1.0: formation.sigma: expected a number > 0',
        ),
        ("[grid]\nbogus = [1]\n", "grid.bogus: unknown path; expected one of name, group, horizon, metric"),
        (
            "colour = 1\n[grid]\nhorizon = [8.0]\n",
            "colour: unknown key; expected one of scenario, grid, random, solver, continuation",
        ),
        (
            "[grid]\nhorizon = [8.0]\n[random]\ncount = 2\nseed = 1\n",
            "grid: expected either a [grid] or a [random] table, not both",
        ),
        (
            '[solver]\nmethod = "fast"\n[grid]\nhorizon = [8.0]\n',
            "solver.method: expected 'direct', 'indirect' or 'prioritized'",
        ),
        ('continuation = "yes"\n[grid]\nhorizon = [8.0]\n', "continuation: expected true or false, got 'yes'"),
    ],
)
def test_a_bad_sweep_file_names_the_key(tmp_path, text, expected):
    [line] = errors_of(write_sweep(tmp_path, text))
    assert line.startswith(expected), line


def test_a_missing_scenario_and_bad_random_tables(tmp_path):
    path = tmp_path / "sweep.toml"
    path.write_text('scenario = "nowhere.toml"\n[grid]\nhorizon = [8.0]\n')
    assert errors_of(path) == ["scenario: cannot read 'nowhere.toml' (no such file next to the sweep file)"]
    path.write_text("[random]\ncount = 0\nsize = 2\n")
    assert errors_of(path) == [
        "random.size: unknown key; expected one of count, seed, max_agents",
        "random.count: expected an integer >= 1, got 0",
        "random.seed: required field is missing",
    ]


def test_a_grid_point_that_makes_the_problem_infeasible_is_reported(tmp_path):
    # The starts are 5.2 apart pairwise: a safety distance of 6 puts them inside it.
    lines = errors_of(write_sweep(tmp_path, '[grid]\n"formation.safety_distance" = [1.0, 6.0]\n'))
    assert lines and all(line.startswith('grid."formation.safety_distance"[1] = 6.0: agent[') for line in lines), lines


def test_the_command_line_reports_a_bad_sweep_file_in_one_line_and_exit_code_2(tmp_path):
    path = write_sweep(tmp_path, '[grid]\n"formation.sgima" = [1.0]\n')
    database = tmp_path / "runs.sqlite"
    result = subprocess.run(
        [sys.executable, "-m", "lieswarm", "sweep", str(path), "--db", str(database)],
        capture_output=True,
        text=True,
        env={"PYTHONPATH": str(SRC), "PATH": "/usr/bin:/bin"},
        timeout=120,
    )
    assert result.returncode == 2
    assert result.stderr.startswith(f'{path}: grid."formation.sgima": unknown path') and result.stderr.count("\n") == 1
    assert "Traceback" not in result.stderr and not database.exists()


def test_the_example_sweep_loads():
    sweep = load_sweep(EXAMPLE.parent / "sweep_sigma.toml")
    assert sweep.parameters == ("formation.sigma",) and len(sweep.points) >= 5
    assert sweep.points[0].scenario.problem.names == load_scenario(EXAMPLE).problem.names
