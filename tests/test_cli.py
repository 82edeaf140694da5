"""The command line: outputs, exit codes, and nothing written for bad input."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lieswarm import cli
from lieswarm.cli import main
from lieswarm.io import outputs
from lieswarm.io.outputs import OUTPUT_FILES
from lieswarm.solution import Solution

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "three_unicycles.toml"
SUMMARY_KEYS = {
    "scenario",
    "method",
    "intervals",
    "status",
    "converged",
    "cost",
    "energy",
    "potential",
    "min_separation",
    "boundary_residual",
    "iterations",
    "solve_time_s",
}


def test_solve_direct_writes_the_three_outputs(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["solve", str(EXAMPLE), "--method", "direct", "--intervals", "60", "--out", str(out), "--quiet"])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) >= SUMMARY_KEYS
    assert summary["method"] == "direct" and summary["intervals"] == 60 and summary["converged"] is True
    assert set(summary["energy"]) == {"a1", "a2", "a3"}
    assert summary["min_separation"] > 1.0
    rows = (out / "trajectory.csv").read_text().splitlines()
    assert rows[0] == "t,agent,x,y,theta,u1,u2"
    assert len(rows) == 1 + 3 * 61
    assert (out / "solution.npz").exists()


def test_solve_indirect_prints_the_certificate_verdict(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["solve", str(EXAMPLE), "--method", "indirect", "--intervals", "100", "--out", str(out), "--quiet"])
    printed = capsys.readouterr().out
    assert code == 0
    assert "certified" in printed and "not certified" not in printed
    certificate = json.loads((out / "summary.json").read_text())["certificate"]
    for key in (
        "bvp_residual",
        "boundary_residual",
        "hamiltonian_drift",
        "direct_cost",
        "direct_cost_extrapolated",
        "direct_indirect_gap",
        "min_separation",
        "certified",
    ):
        assert key in certificate
    assert certificate["certified"] is True


def test_the_exploration_table_has_one_line_per_optimum_naming_the_pairs_it_flips(tmp_path, capsys):
    out = tmp_path / "run"
    crossing = EXAMPLE.parent / "three_agent_crossing.toml"
    assert main(["solve", str(crossing), "--method", "direct", "--intervals", "30", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out.splitlines()
    summary = json.loads((out / "summary.json").read_text())
    alternatives = json.loads((out / "alternatives.json").read_text())
    header = next(index for index, line in enumerate(printed) if line.split()[:2] == ["rank", "cost"])
    table = printed[header : next(index for index, line in enumerate(printed) if "wrote" in line)]
    assert all(len(line) <= 100 for line in table)
    rows = [line for line in table[1:] if line.split()[0].isdigit()]
    assert len(rows) == 1 + len(alternatives) == summary["exploration"]["distinct_optima"] >= 3
    assert rows[0].split()[:5] == ["1", f"{summary['cost']:.10g}", "30", "converged", "reference"]
    chosen = summary["windings"]
    for row, alternative in zip(rows[1:], alternatives, strict=True):
        assert row.split()[1] == f"{alternative['cost']:.10g}"
        # No pair goes round another here: a class that differs passes on the other side.
        windings = alternative["windings"]
        assert all(abs(value) < 1 for value in [*windings.values(), *chosen.values()])
        flipped = [label for label in chosen if (windings[label] > 0) != (chosen[label] > 0)]
        assert flipped, "distinct optima differ in some pair"
        noun = "pair" if len(flipped) == 1 else "pairs"
        assert f"{len(flipped)} {noun} flipped: {', '.join(flipped)}" in row


def test_the_exploration_table_shows_the_cheapest_optima_and_counts_the_rest(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(cli, "TABLE_ROWS", 2)
    out = tmp_path / "run"
    crossing = EXAMPLE.parent / "three_agent_crossing.toml"
    assert main(["solve", str(crossing), "--method", "direct", "--intervals", "30", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out.splitlines()
    alternatives = json.loads((out / "alternatives.json").read_text())
    header = next(index for index, line in enumerate(printed) if line.split()[:2] == ["rank", "cost"])
    assert [line.split()[0] for line in printed[header + 1 : header + 3]] == ["1", "2"]
    assert printed[header + 3] == f"  ... {len(alternatives) - 1} more in alternatives.json"


@pytest.mark.slow
@pytest.mark.parametrize("name", ["three_pointers_so3", "four_drones_se3"])
def test_so3_and_se3_examples_solve_certified_from_the_command_line(tmp_path, capsys, name):
    # The examples a new user of 3-D groups starts from: the file's own solver settings.
    out = tmp_path / name
    code = main(["solve", str(EXAMPLE.parent / f"{name}.toml"), "--out", str(out), "--quiet"])
    printed = capsys.readouterr().out
    assert code == 0 and "certified" in printed and "not certified" not in printed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["certificate"]["certified"] is True and summary["converged"] is True


def test_command_line_options_override_the_file(tmp_path):
    out = tmp_path / "run"
    assert main(["solve", str(EXAMPLE), "--method", "direct", "--intervals", "30", "--out", str(out), "--quiet"]) == 0
    assert json.loads((out / "summary.json").read_text())["intervals"] == 30


@pytest.mark.slow
def test_a_second_run_replaces_the_first_whole_and_a_users_own_files_are_refused(tmp_path, capsys):
    # The first run's plots and alternatives would otherwise sit beside the second run's
    # summary as if they described it: the folder is replaced whole.
    out = tmp_path / "run"
    arguments = ["solve", str(EXAMPLE), "--method", "direct", "--intervals", "20", "--quiet"]
    assert main([*arguments, "--out", str(out), "--plot"]) == 0
    assert (out / "alternatives.json").exists() and (out / "trajectories.png").exists()
    assert main([*arguments, "--out", str(out), "--explore", "0"]) == 0
    assert sorted(path.name for path in out.iterdir()) == [
        "scenario.toml",
        "solution.npz",
        "summary.json",
        "trajectory.csv",
    ]
    capsys.readouterr()
    # Replacing the folder whole would delete a file lieswarm did not write, in a result folder
    # or in a folder of the user's own: the run is refused before solving, naming the file, and
    # writes nothing, --force or not.
    (out / "notes.txt").write_text("the user's own file")
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "controls.png").write_bytes(b"a user's own figure")
    for folder, name in ((out, "notes.txt"), (mine, "controls.png")):
        before = {path.name: path.read_bytes() for path in folder.iterdir()}
        assert main([*arguments, "--out", str(folder), "--explore", "0", "--force"]) == 2
        error = capsys.readouterr().err.strip().splitlines()
        assert len(error) == 1 and error[0].startswith("--out: ") and f"holds {name!r}" in error[0]
        assert {path.name: path.read_bytes() for path in folder.iterdir()} == before
    assert sorted(path.name for path in tmp_path.iterdir()) == ["mine", "run"]


@pytest.mark.slow
def test_default_output_directory_is_results_scenario_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["solve", str(EXAMPLE), "--method", "direct", "--intervals", "20", "--quiet"]) == 0
    assert (tmp_path / "results" / "three-unicycles" / "summary.json").exists()


@pytest.mark.parametrize(
    "arguments, fragment",
    [
        (["--intervals", "1"], "--intervals: expected an integer >= 2"),
        (["--intervals", "ten"], "--intervals: expected an integer >= 2"),
        (["--method", "shooting"], "--method: invalid choice"),
        (["--solver", "snopt"], "--solver: invalid choice"),
        (["--tolerance", "2"], "--tolerance: expected a number in (0, 1)"),
        (["--max-iterations", "0"], "--max-iterations: expected an integer >= 1"),
    ],
)
def test_bad_options_exit_2_with_one_line_and_write_nothing(tmp_path, capsys, arguments, fragment):
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as exit_info:
        main(["solve", str(EXAMPLE), "--out", str(out), *arguments])
    assert exit_info.value.code == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and fragment in error[0]
    assert not out.exists()


def test_max_iterations_reaches_the_solver_and_its_failure_says_how_to_raise_it(tmp_path, capsys):
    # The example takes tens of IPOPT iterations on 20 intervals: two are not enough.
    out = tmp_path / "run"
    arguments = [
        "solve",
        str(EXAMPLE),
        "--method",
        "direct",
        "--intervals",
        "20",
        "--explore",
        "0",
        "--out",
        str(out),
        "--quiet",
    ]
    assert main([*arguments, "--max-iterations", "2"]) == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "iteration_limit" and "--max-iterations" in summary["message"]
    assert main([*arguments, "--max-iterations", "500"]) == 0


def test_invalid_scenario_exits_2_and_writes_nothing(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(EXAMPLE.read_text().replace("horizon = 10.0", "horizon = -1.0"))
    out = tmp_path / "run"
    assert main(["solve", str(bad), "--out", str(out)]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert error == [f"{bad}: horizon: expected a number > 0.0, got -1.0"]
    assert not out.exists()


def test_a_failed_solve_exits_1_and_still_writes_its_outputs(tmp_path, capsys):
    # Only the forward direction is actuated: the sideways goal is unreachable.
    scenario = tmp_path / "stuck.toml"
    scenario.write_text(
        'group = "SE2"\nhorizon = 1.0\nactuated = [1]\n'
        '[[agent]]\nname = "a"\nstart = [0.0, 0.0, 0.0]\ngoal = [0.0, 1.0, 0.0]\n'
    )
    out = tmp_path / "run"
    assert main(["solve", str(scenario), "--method", "direct", "--intervals", "20", "--out", str(out), "--quiet"]) == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["converged"] is False and summary["status"] == "infeasible"
    assert "K=20: infeasible" in (printed := capsys.readouterr().out) and "a's goal is not reachable" in printed


def test_equations_command_prints_the_free_unicycle_exactly(tmp_path, capsys):
    scenario = tmp_path / "solo.toml"
    scenario.write_text(
        'group = "SE2"\nhorizon = 1.0\n[[agent]]\nname = "a"\nstart = [0.0, 0.0, 0.0]\ngoal = [1.0, 0.0, 0.0]\n'
    )
    assert main(["equations", str(scenario)]) == 0
    lines = [line.strip() for line in capsys.readouterr().out.splitlines()]
    assert lines[2:5] == ["2u̇¹ = −u²λ", "u̇² = u¹λ", "λ̇ = −u¹u²"]
    assert main(["equations", str(scenario), "--latex"]) == 0
    assert "\\dot{u}^{1}" in capsys.readouterr().out


@pytest.mark.slow
def test_module_entry_point_runs_check():
    result = subprocess.run(
        [sys.executable, "-m", "lieswarm", "check", str(EXAMPLE)], capture_output=True, text=True, check=False
    )
    assert result.returncode == 0
    assert "valid" in result.stdout and "splitting" in result.stdout


@pytest.mark.parametrize("target", ["file", "under_file"])
def test_an_output_directory_that_cannot_be_made_exits_2_before_solving(tmp_path, capsys, target):
    blocker = tmp_path / "taken"
    blocker.write_text("not a directory")
    out = blocker if target == "file" else blocker / "run"
    assert main(["solve", str(EXAMPLE), "--method", "direct", "--intervals", "20", "--out", str(out), "--quiet"]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and error[0].startswith("--out: ") and "is a file" in error[0]
    assert blocker.read_text() == "not a directory" and list(tmp_path.iterdir()) == [blocker]


def test_a_scenario_name_cannot_leave_the_results_directory(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    scenario = tmp_path / "escape.toml"
    text = EXAMPLE.read_text()
    assert 'name = "three-unicycles"' in text
    scenario.write_text(text.replace('name = "three-unicycles"', 'name = "../../escaped"', 1))
    assert main(["solve", str(scenario), "--method", "direct", "--quiet"]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "name: expected a name without '/'" in error[0]
    assert list(tmp_path.iterdir()) == [scenario]


def test_agent_names_whose_pair_labels_collide_are_rejected(tmp_path, capsys):
    # Pairs (x-y, z) and (x, y-z) would both be written "x-y-z" in summary.json.
    scenario = tmp_path / "dashes.toml"
    agents = "".join(
        f'[[agent]]\nname = "{name}"\nstart = [{x}, 0.0, 0.0]\ngoal = [{x}, 3.0, 0.0]\n'
        for name, x in (("x-y", 0.0), ("z", 2.0), ("x", 4.0), ("y-z", 6.0))
    )
    edges = '[[edge]]\nagents = ["x-y", "z"]\n[[edge]]\nagents = ["x", "y-z"]\n'
    scenario.write_text('group = "SE2"\nhorizon = 4.0\n[formation]\ngraph = "edges"\n' + agents + edges)
    assert main(["check", str(scenario)]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "'x-y-z'" in error[0] and "rename an agent" in error[0]


@pytest.mark.slow
def test_indirect_summary_reports_the_requested_grid_and_a_null_certificate_on_failure(tmp_path, capsys):
    # Two knot intervals are too coarse for this crossing: the agents pass through each other
    # between the knots. The direct stage says so, nothing is certified, and the summary says so.
    scenario = tmp_path / "crossing.toml"
    scenario.write_text(
        'group = "SE2"\nhorizon = 2.0\n'
        '[[agent]]\nname = "a"\nstart = [-2.0, 0.1, 0.0]\ngoal = [2.0, 0.1, 0.0]\n'
        '[[agent]]\nname = "b"\nstart = [2.0, -0.1, 3.141592653589793]\ngoal = [-2.0, -0.1, 3.141592653589793]\n'
    )
    out = tmp_path / "run"
    code = main(
        [
            "solve",
            str(scenario),
            "--method",
            "indirect",
            "--intervals",
            "2",
            "--explore",
            "0",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    summary = json.loads((out / "summary.json").read_text())
    assert code == 1 and summary["status"] == "collides_between_knots" and summary["certificate"] is None
    assert summary["intervals"] == 2 and summary["requested_method"] == "indirect" and summary["method"] == "direct"
    assert "not certified: collides_between_knots" in capsys.readouterr().out
    # On a grid that suffices, the continuous solution's own mesh is reported beside K.
    assert (
        main(
            [
                "solve",
                str(scenario),
                "--method",
                "indirect",
                "--intervals",
                "40",
                "--explore",
                "0",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["intervals"] == 40 and summary["solution_intervals"] > 40 and summary["certificate"]["certified"]


def test_outputs_of_a_failed_prioritized_plan_hold_the_agents_it_planned(tmp_path):
    # A prioritized plan that fails at an agent returns that agent's last iterate only: the
    # outputs must still be written (exit 1), for the agents the result holds.
    from lieswarm import load_scenario
    from lieswarm.io.outputs import write_outputs
    from lieswarm.solvers import direct
    from lieswarm.solvers.prioritized import restricted_problem

    problem = load_scenario(EXAMPLE).problem
    partial = direct.solve(restricted_problem(problem, [2]), intervals=20)
    summary = write_outputs(partial, tmp_path / "run", "partial", problem=problem)
    assert summary["agents_in_solution"] == ["a3"] and summary["windings"] == {}
    rows = (tmp_path / "run" / "trajectory.csv").read_text().splitlines()
    assert len(rows) == 1 + 21 and all(",a3," in row for row in rows[1:])


def test_a_prioritized_solve_with_explore_2_reports_two_priority_orders(tmp_path, capsys):
    out = tmp_path / "run"
    arguments = ["solve", str(EXAMPLE), "--method", "prioritized", "--explore", "2", "--intervals", "40"]
    assert main([*arguments, "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    orders = summary["orders"]
    # The default order (the last agent first), then the first agent first (explore.planning_orders).
    assert [entry["order"] for entry in orders] == [["a3", "a2", "a1"], ["a1", "a2", "a3"]]
    assert all(entry["certified"] for entry in orders) and summary["certificate"]["certified"]
    assert summary["cost"] == min(entry["cost"] for entry in orders)
    assert "tried 2 priority orders:" in printed and printed.count("<- returned") == 1
    assert set(summary["sides"]) == {"a1", "a2", "a3"} and set(summary["side_search"]) == {"a1", "a2", "a3"}


@pytest.mark.parametrize(
    ("option", "expected"),
    [
        (["--explore", "-1"], "lieswarm solve: error: argument --explore: expected an integer >= 0, got -1"),
        (["--explore", "two"], "lieswarm solve: error: argument --explore: expected an integer >= 0, got 'two'"),
    ],
)
def test_a_prioritized_solve_with_a_bad_explore_gets_one_line(tmp_path, capsys, option, expected):
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as caught:
        main(["solve", str(EXAMPLE), "--method", "prioritized", *option, "--out", str(out)])
    error = capsys.readouterr().err.strip().splitlines()
    assert caught.value.code == 2 and len(error) == 1 and error[0].startswith(expected) and not out.exists()


def test_an_explore_from_the_file_with_a_prioritized_method_is_a_number_of_orders(tmp_path, capsys):
    scenario = tmp_path / "explores.toml"
    scenario.write_text(EXAMPLE.read_text().replace('method = "indirect"', 'method = "indirect"\nexplore = 2'))
    out = tmp_path / "run"
    assert main(["solve", str(scenario), "--method", "prioritized", "--intervals", "40", "--out", str(out)]) == 0
    assert len(json.loads((out / "summary.json").read_text())["orders"]) == 2


def test_headings_that_look_like_degrees_are_warned_about(tmp_path, capsys):
    scenario = tmp_path / "degrees.toml"
    scenario.write_text(
        'group = "SE2"\nhorizon = 5.0\n[[agent]]\nname = "a"\nstart = [0.0, 0.0, 90.0]\ngoal = [3.0, 0.0, 90.0]\n'
    )
    assert main(["check", str(scenario)]) == 0
    out = capsys.readouterr().out
    assert "warning: agent[0].start: heading 90 rad is more than a full turn" in out and "1.5708 rad" in out
    assert main(["check", str(EXAMPLE)]) == 0
    assert "warning" not in capsys.readouterr().out


def test_progress_display_forced_where_stderr_is_not_a_terminal(tmp_path, capsys, monkeypatch):
    # Under pytest stderr is not a terminal: without LIESWARM_PROGRESS nothing is drawn, with
    # it the live table (stage, iteration, objective, infeasibility) is.
    monkeypatch.delenv("LIESWARM_PROGRESS", raising=False)
    out = tmp_path / "plain"
    assert (
        main(["solve", str(EXAMPLE), "--method", "direct", "--intervals", "20", "--explore", "0", "--out", str(out)])
        == 0
    )
    assert "infeasibility" not in capsys.readouterr().err
    monkeypatch.setenv("LIESWARM_PROGRESS", "1")
    out = tmp_path / "forced"
    assert (
        main(["solve", str(EXAMPLE), "--method", "direct", "--intervals", "20", "--explore", "0", "--out", str(out)])
        == 0
    )
    assert "infeasibility" in capsys.readouterr().err


# --- the output folder: atomic, locked, refused when it holds what a run must not delete -------

SOURCE = Path(__file__).resolve().parent.parent / "src"
#: A direct solve of the example on a coarse grid: about a second once imported.
QUICK = ["--method", "direct", "--intervals", "20", "--explore", "0", "--quiet"]


def lieswarm_process(*arguments: str) -> subprocess.Popen:
    """``python -m lieswarm ARGUMENTS`` as a user runs it, from this tree's sources."""
    path = os.pathsep.join(filter(None, [str(SOURCE), os.environ.get("PYTHONPATH")]))
    return subprocess.Popen(
        [sys.executable, "-m", "lieswarm", *arguments],
        env={**os.environ, "PYTHONPATH": path},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def folder_bytes(path: Path) -> dict[str, bytes]:
    return {item.name: item.read_bytes() for item in sorted(path.iterdir())}


def siblings(parent: Path) -> list[str]:
    return sorted(item.name for item in parent.iterdir() if item.name.startswith("."))


def test_the_outputs_include_the_exact_scenario_file(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["solve", str(EXAMPLE), *QUICK, "--out", str(out)]) == 0
    assert (out / "scenario.toml").read_bytes() == EXAMPLE.read_bytes()
    assert f"wrote {out}/summary.json, trajectory.csv, solution.npz, scenario.toml\n" in capsys.readouterr().out
    assert siblings(tmp_path) == []


def test_another_scenarios_result_is_refused_and_replaced_whole_with_force(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.json").write_text('{"scenario": "crossing"}')
    (out / "controls.png").write_bytes(b"the crossing's controls")
    before = folder_bytes(out)
    assert main(["solve", str(EXAMPLE), *QUICK, "--out", str(out)]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert error == [
        f"--out: {str(out)!r} holds the result of scenario 'crossing', not 'three-unicycles': "
        "pass --force to replace it, or give another folder"
    ]
    assert folder_bytes(out) == before and siblings(tmp_path) == []
    assert main(["solve", str(EXAMPLE), *QUICK, "--out", str(out), "--force"]) == 0
    assert sorted(folder_bytes(out)) == ["scenario.toml", "solution.npz", "summary.json", "trajectory.csv"]
    assert json.loads((out / "summary.json").read_text())["scenario"] == "three-unicycles"


def test_the_current_directory_is_refused_as_an_output_folder(tmp_path, capsys, monkeypatch):
    # The folder is replaced whole: the shell would be left standing in a deleted directory,
    # and every other file in it deleted.
    monkeypatch.chdir(tmp_path)
    assert main(["solve", str(EXAMPLE), *QUICK, "--out", "."]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and error[0].startswith("--out: '.' is the current directory or holds it")
    assert list(tmp_path.iterdir()) == []


def test_a_run_into_a_folder_another_run_holds_is_refused_before_solving(tmp_path, capsys):
    # Another run's lock (taken here by the same call a run makes): refused at once, exit 2.
    out = tmp_path / "run"
    with outputs.OutputFolder.claim(out, "three-unicycles"):
        assert main(["solve", str(EXAMPLE), *QUICK, "--out", str(out)]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert error == [
        f"--out: another lieswarm run (pid {os.getpid()}) is writing into {str(out)!r}: "
        "wait for it to end, or give another folder"
    ]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_two_runs_of_one_scenario_give_the_same_bytes_with_the_exploration_on(tmp_path):
    # The default exploration (priced on the work clock, so it stops at the same guess on both
    # runs) and the indirect method with its certificate; only summary.json's clock readings
    # (outputs.TIMING_KEYS) may differ.
    folders = [tmp_path / "first", tmp_path / "second"]
    for folder in folders:
        process = lieswarm_process("solve", str(EXAMPLE), "--intervals", "40", "--quiet", "--out", str(folder))
        assert process.wait(timeout=300) == 0, process.stderr.read()
    first, second = (folder_bytes(folder) for folder in folders)
    assert sorted(first) == sorted(OUTPUT_FILES[:6])
    for name in ("trajectory.csv", "solution.npz", "alternatives.json", "alternatives.npz", "scenario.toml"):
        assert first[name] == second[name], name
    summaries = [json.loads(files["summary.json"]) for files in (first, second)]
    assert summaries[0]["certificate"]["certified"] and summaries[0]["exploration"]["guesses"] >= 2
    assert outputs.without_timings(summaries[0]) == outputs.without_timings(summaries[1])


def kill_when(process: subprocess.Popen, moment: float | str, out: Path, number: int) -> bool:
    """Send signal ``number`` to ``process``: ``moment`` seconds after its start; once it holds
    the lock on ``out`` (``"solving"``, 0.2 s later); or as soon as its staging folder appears
    (``"writing"``). True when it was sent before the process ended."""
    started = time.monotonic()
    marks = {"solving": f".{out.name}.lock", "writing": f".{out.name}.tmp-{process.pid}-"}
    while process.poll() is None:
        if isinstance(moment, str):
            ready = any(name.startswith(marks[moment]) for name in siblings(out.parent))
        else:
            ready = time.monotonic() - started >= moment
        if ready:
            if moment == "solving":
                time.sleep(0.2)
            process.send_signal(number)
            return True
        time.sleep(0.002)
    return False


@pytest.mark.slow
def test_a_run_killed_at_any_moment_leaves_the_previous_result_whole(tmp_path):
    out = tmp_path / "run"
    # Killed while writing its first result: nothing at --out, not a part of it.
    process = lieswarm_process("solve", str(EXAMPLE), *QUICK, "--plot", "--out", str(out))
    assert kill_when(process, "writing", out, signal.SIGKILL), "the run ended before it wrote"
    assert process.wait(timeout=60) == -signal.SIGKILL and not out.exists()
    first = lieswarm_process("solve", str(EXAMPLE), *QUICK, "--out", str(out))
    assert first.wait(timeout=300) == 0, first.stderr.read()
    before = folder_bytes(out)
    # A different grid, the plots and the animation: a result unlike the first, and a write that
    # lasts (about 4 s), so that the kills at 0.5 s and 1.5 s land before the folder's swap (with
    # the plots alone the whole run took 1.7 s on a quiet machine, and a kill at 1.5 s could land
    # after it: the folder then rightly held the new result whole).
    second = ["solve", str(EXAMPLE), "--method", "direct", "--intervals", "30", "--explore", "0", "--quiet"]
    second += ["--plot", "--animate", "--out", str(out)]
    for moment in (0.5, 1.5, "solving", "writing"):
        process = lieswarm_process(*second)
        assert kill_when(process, moment, out, signal.SIGKILL), f"the run ended before {moment}"
        assert process.wait(timeout=60) == -signal.SIGKILL
        assert folder_bytes(out) == before, moment
        if moment == "writing":
            # Killed while writing: its staging folder is left, beside the untouched result.
            assert [name for name in siblings(tmp_path) if ".tmp-" in name]
    # The next run removes what the killed ones left, and replaces the result whole.
    process = lieswarm_process(*second)
    assert process.wait(timeout=300) == 0, process.stderr.read()
    assert siblings(tmp_path) == []
    written = ["summary.json", "trajectory.csv", "solution.npz", "scenario.toml", "animation.gif"]
    written += ["trajectories.png", "controls.png", "separations.png"]  # a direct result: no certificate
    assert sorted(folder_bytes(out)) == sorted(written) and set(written) <= set(OUTPUT_FILES)
    assert json.loads((out / "summary.json").read_text())["intervals"] == 30


@pytest.mark.slow
def test_an_interrupt_while_writing_leaves_the_previous_result_and_nothing_beside_it(tmp_path):
    out = tmp_path / "run"
    first = lieswarm_process("solve", str(EXAMPLE), *QUICK, "--out", str(out))
    assert first.wait(timeout=300) == 0, first.stderr.read()
    before = folder_bytes(out)
    process = lieswarm_process("solve", str(EXAMPLE), *QUICK, "--plot", "--out", str(out))
    assert kill_when(process, "writing", out, signal.SIGINT), "the run ended before it wrote"
    assert process.wait(timeout=60) == 130
    assert process.stderr.read().strip().splitlines()[-1] == "lieswarm: interrupted"
    assert folder_bytes(out) == before and siblings(tmp_path) == []


@pytest.mark.slow
def test_two_runs_into_one_folder_at_once_never_mix(tmp_path):
    # Started together on two grids: one holds the folder, the other is refused at its start
    # (or, had the first ended by then, replaces it whole). The result is one run's, whole.
    out = tmp_path / "run"
    grids = ("20", "30")
    processes = [
        lieswarm_process("solve", str(EXAMPLE), *QUICK, "--intervals", grid, "--plot", "--out", str(out))
        for grid in grids
    ]
    codes = [process.wait(timeout=300) for process in processes]
    errors = [process.stderr.read() for process in processes]
    assert sorted(codes) in ([0, 2], [0, 0]), errors
    for code, error in zip(codes, errors, strict=True):
        if code == 2:
            assert error.startswith("--out: another lieswarm run") and error.count("\n") == 1
    summary = json.loads((out / "summary.json").read_text())
    winner = grids.index(str(summary["intervals"]))
    assert codes[winner] == 0
    rows = (out / "trajectory.csv").read_text().splitlines()
    assert len(rows) == 1 + 3 * (int(grids[winner]) + 1)
    assert Solution.load(out / "solution.npz").intervals == int(grids[winner])
    assert siblings(tmp_path) == []


OBSTACLE_SCENARIO = """\
group = "SE2"
horizon = 4.0

[[agent]]
name = "a"
start = [-2.0, 0.0, 0.0]
goal = [2.0, 1.0, 0.0]

[[agent]]
name = "b"
start = [2.0, 0.0, 3.141592653589793]
goal = [-2.0, -1.0, 3.141592653589793]

[[obstacle]]
name = "pillar-1"
center = [0.0, 2.0]
radius = 0.5

[[obstacle]]
center = [0.0, -2.2]
radius = 0.4
agents = ["b"]
"""


@pytest.mark.parametrize(
    ("old", "new", "line"),
    [
        (
            "center = [0.0, 2.0]",
            "center = [-2.0, 0.3]",
            "agent[0].start: 'a' is inside obstacle \"pillar-1\" (0.3 from its centre, radius 0.5): "
            "expected a start farther than the radius from the centre",
        ),
        (
            "center = [0.0, 2.0]",
            "center = [0.0]",
            'obstacle "pillar-1".center: expected 2 numbers [x, y] for SE2, got 1',
        ),
        ("radius = 0.4", "radius = -0.4", 'obstacle "obstacle-2".radius: expected a number > 0.0, got -0.4'),
        (
            'agents = ["b"]',
            'agents = ["c"]',
            "obstacle \"obstacle-2\".agents: names unknown agent 'c'; agents are ['a', 'b']",
        ),
    ],
    ids=["start-inside", "center-length", "radius", "unknown-agent"],
)
def test_a_bad_obstacle_exits_2_with_one_line_through_check_and_solve(tmp_path, capsys, old, new, line):
    bad = tmp_path / "bad.toml"
    bad.write_text(OBSTACLE_SCENARIO.replace(old, new))
    out = tmp_path / "run"
    for command in (["check", str(bad)], ["solve", str(bad), "--out", str(out)]):
        capsys.readouterr()
        assert main(command) == 2
        captured = capsys.readouterr()
        assert captured.err.strip().splitlines() == [f"{bad}: {line}"]
        assert "Traceback" not in captured.err
    assert not out.exists()


def test_a_solve_with_obstacles_reports_their_clearances_and_verifies(tmp_path, capsys):
    path = tmp_path / "pillars.toml"
    path.write_text(OBSTACLE_SCENARIO)
    out = tmp_path / "run"
    assert main(["solve", str(path), "--out", str(out), "--intervals", "60", "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["certificate"]["certified"]
    assert summary["certificate"]["min_obstacle_margin"] > 0
    keys = list(summary)
    assert keys.index("obstacle_min_clearance") == keys.index("pair_min_separation") + 1
    clearances = summary["obstacle_min_clearance"]
    assert set(clearances) == {"pillar-1", "obstacle-2"}
    assert clearances["obstacle-2"]["agent"] == "b"
    assert all(0 < entry["clearance"] < 3 and 0 <= entry["time"] <= 4 for entry in clearances.values())
    capsys.readouterr()
    assert main(["verify", str(out)]) == 0
    table = capsys.readouterr().out
    row = next(line for line in table.splitlines() if line.startswith("obstacle clearance"))
    assert "pass" in row and "@" in row
    # `lieswarm equations` writes each obstacle's force with its margin ψ.
    assert main(["equations", str(path)]) == 0
    printed = capsys.readouterr().out
    assert "ψ_a,pillar-1 = " in printed and "ψ_b,obstacle-2 = " in printed and "ψ_a,obstacle-2" not in printed
