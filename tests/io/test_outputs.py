"""The output folder: replaced whole and at once, locked for one run, refused when it holds
what a run must not delete; and outputs whose bytes depend on the solution alone."""

from __future__ import annotations

import json
import os
import signal
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from lieswarm import runtime
from lieswarm.explore.results import Exploration, Optimum
from lieswarm.io import outputs
from lieswarm.io.outputs import (
    OUTPUT_FILES,
    OutputFolder,
    OutputFolderError,
    ResultError,
    load_result,
    replacement_refusal,
    without_timings,
    write_outputs,
)
from lieswarm.solution import NPZ_DATE, Solution
from lieswarm.solvers import direct
from lieswarm.testing import free_unicycle, three_unicycles


def result_folder(path: Path, scenario: str, *names: str) -> Path:
    """A folder as a run of ``scenario`` leaves it: its summary and the files ``names``."""
    path.mkdir(parents=True)
    (path / "summary.json").write_text(json.dumps({"scenario": scenario}))
    for name in names:
        (path / name).write_text(f"{scenario}'s {name}")
    return path


def contents(path: Path) -> dict[str, bytes]:
    return {item.name: item.read_bytes() for item in sorted(path.iterdir())}


def hidden(parent: Path) -> list[str]:
    return sorted(item.name for item in parent.iterdir() if item.name.startswith("."))


def test_a_missing_an_empty_and_the_same_scenarios_folder_may_be_replaced(tmp_path):
    assert replacement_refusal(tmp_path / "missing", "swap") is None
    (tmp_path / "empty").mkdir()
    assert replacement_refusal(tmp_path / "empty", "swap") is None
    folder = result_folder(tmp_path / "run", "swap", *OUTPUT_FILES[1:])
    assert replacement_refusal(folder, "swap") is None


def test_another_scenarios_result_is_refused_unless_forced(tmp_path):
    folder = result_folder(tmp_path / "run", "crossing", "trajectory.csv")
    reason = replacement_refusal(folder, "swap")
    assert (
        reason
        == f"{str(folder)!r} holds the result of scenario 'crossing', not 'swap': pass --force to replace it, or give another folder"
    )
    assert replacement_refusal(folder, "swap", force=True) is None


@pytest.mark.parametrize(
    "layout, named",
    [
        # A result folder the user added a file to.
        ({"summary.json": '{"scenario": "swap"}', "notes.txt": "mine"}, "notes.txt"),
        # Files with an output's name in a folder no run wrote (no summary naming a scenario).
        ({"controls.png": "my figure"}, "controls.png"),
        ({"summary.json": "[1, 2]", "a.csv": ""}, "a.csv"),
        ({"summary.json": "not json"}, "summary.json"),
    ],
)
def test_a_folder_with_files_lieswarm_did_not_write_is_refused_even_when_forced(tmp_path, layout, named):
    folder = tmp_path / "run"
    folder.mkdir()
    for name, text in layout.items():
        (folder / name).write_text(text)
    for force in (False, True):
        reason = replacement_refusal(folder, "swap", force=force)
        assert reason is not None and f"holds {named!r}, which lieswarm did not write" in reason


def test_a_commit_replaces_the_folder_whole_and_leaves_no_sibling(tmp_path):
    old = result_folder(tmp_path / "run", "swap", "alternatives.json", "controls.png")
    with OutputFolder.claim(old, "swap") as folder:
        assert hidden(tmp_path) == [".run.lock"]
        staging = folder.staging()
        assert staging.parent == tmp_path and staging.name.startswith(".run.tmp-")
        (staging / "summary.json").write_text('{"scenario": "swap", "new": true}')
        # The folder is untouched until the commit.
        assert sorted(contents(old)) == ["alternatives.json", "controls.png", "summary.json"]
        folder.commit()
    assert contents(old) == {"summary.json": b'{"scenario": "swap", "new": true}'}
    assert hidden(tmp_path) == []


def test_without_an_exchange_the_old_folder_is_renamed_away_first(tmp_path, monkeypatch):
    # Where renameat2 is missing (not Linux, an old kernel, a file system without it).
    monkeypatch.setattr(outputs, "exchange_paths", lambda first, second: False)
    old = result_folder(tmp_path / "run", "swap", "controls.png")
    with OutputFolder.claim(old, "swap") as folder:
        (folder.staging() / "summary.json").write_text('{"scenario": "swap"}')
        folder.commit()
    assert contents(old) == {"summary.json": b'{"scenario": "swap"}'}
    assert hidden(tmp_path) == []


def test_leaving_without_a_commit_leaves_the_folder_as_it_was_and_nothing_beside_it(tmp_path):
    old = result_folder(tmp_path / "run", "swap", "trajectory.csv")
    before = contents(old)
    with pytest.raises(KeyboardInterrupt), OutputFolder.claim(old, "swap") as folder:
        (folder.staging() / "summary.json").write_text("half")
        raise KeyboardInterrupt
    assert contents(old) == before and hidden(tmp_path) == []
    # The parent folders a claim made are removed with it.
    with pytest.raises(RuntimeError), OutputFolder.claim(tmp_path / "a" / "b" / "run", "swap") as folder:
        folder.staging()
        raise RuntimeError("the solve failed")
    assert sorted(item.name for item in tmp_path.iterdir()) == ["run"]


def test_a_second_claim_of_a_held_folder_is_refused_and_names_the_holder(tmp_path):
    busy = rf"another lieswarm run \(pid {os.getpid()}\) is writing into"
    with OutputFolder.claim(tmp_path / "run", "swap"), pytest.raises(OutputFolderError, match=busy):
        OutputFolder.claim(tmp_path / "run", "swap")
    # Released: the next run may claim it.
    with OutputFolder.claim(tmp_path / "run", "swap") as folder:
        folder.staging()
        folder.commit()
    assert (tmp_path / "run").is_dir() and hidden(tmp_path) == []


def test_the_siblings_a_killed_run_left_are_removed_by_the_next_claim(tmp_path):
    result_folder(tmp_path / "run", "swap")
    for name in (".run.tmp-4242-0123abcd", ".run.old-17-deadbeef"):
        result_folder(tmp_path / name, "swap", "trajectory.csv")
    # Another folder's siblings, and names the pattern does not make, are not this folder's.
    for name in (".run2.tmp-1-0123abcd", ".run.tmp-notes", ".run.tmp-1-0123abcd.tmp-2-0123abcd"):
        (tmp_path / name).mkdir()
    with OutputFolder.claim(tmp_path / "run", "swap"):
        assert hidden(tmp_path) == [
            ".run.lock",
            ".run.tmp-1-0123abcd.tmp-2-0123abcd",
            ".run.tmp-notes",
            ".run2.tmp-1-0123abcd",
        ]


def test_the_current_directory_and_its_parents_are_refused(tmp_path, monkeypatch):
    # Replacing the folder the shell stands in would leave it in a deleted directory.
    monkeypatch.chdir(tmp_path)
    for directory in (".", tmp_path, tmp_path.parent):
        with pytest.raises(OutputFolderError, match="is the current directory or holds it"):
            OutputFolder.claim(directory, "swap")
    assert list(tmp_path.iterdir()) == []


def test_signals_wait_until_the_block_is_done_then_arrive():
    done = []
    with pytest.raises(KeyboardInterrupt), runtime.deferred_interrupts():
        signal.raise_signal(signal.SIGINT)
        done.append("after the signal")
    assert done == ["after the signal"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_an_interrupt_during_the_commit_arrives_after_it(tmp_path, monkeypatch):
    exchange = outputs.exchange_paths

    def interrupted(first, second):
        signal.raise_signal(signal.SIGINT)
        return exchange(first, second)

    monkeypatch.setattr(outputs, "exchange_paths", interrupted)
    old = result_folder(tmp_path / "run", "swap", "controls.png")
    with pytest.raises(KeyboardInterrupt), OutputFolder.claim(old, "swap") as folder:
        (folder.staging() / "summary.json").write_text('{"scenario": "swap"}')
        folder.commit()
    assert contents(old) == {"summary.json": b'{"scenario": "swap"}'} and hidden(tmp_path) == []


def test_without_timings_drops_the_clock_readings_at_any_depth():
    summary = {
        "cost": 1.0,
        "timings": {"total_s": 2.0},
        "solve_time_s": 3.0,
        "exploration": {"guesses": 4, "time_s": 5.0},
        "groups": [{"exploration": {"time_s": 6.0, "converged": 7}}],
    }
    assert without_timings(summary) == {
        "cost": 1.0,
        "exploration": {"guesses": 4},
        "groups": [{"exploration": {"converged": 7}}],
    }


def test_outputs_of_one_solution_have_the_same_bytes_at_any_time_and_hold_the_scenario(tmp_path, monkeypatch):
    solution = direct.solve(free_unicycle([1.0, 0.5, 0.3]), intervals=10)
    written = []
    for index, clock in enumerate((1.0e9, 1.5e9)):
        # Another time of day, and other timings: numpy.savez would stamp the first in the zip.
        monkeypatch.setattr(time, "time", lambda clock=clock: clock)
        solution.timings["wall_s"] = clock
        folder = tmp_path / f"run{index}"
        write_outputs(solution, folder, "solo", scenario_source=b"name = 'solo'\n")
        written.append(contents(folder))
    monkeypatch.undo()
    first, second = written
    assert sorted(first) == ["scenario.toml", "solution.npz", "summary.json", "trajectory.csv"]
    assert first["scenario.toml"] == b"name = 'solo'\n"
    for name in ("solution.npz", "trajectory.csv", "scenario.toml"):
        assert first[name] == second[name], name
    summaries = [json.loads(files["summary.json"]) for files in written]
    assert summaries[0] != summaries[1] and without_timings(summaries[0]) == without_timings(summaries[1])
    with zipfile.ZipFile(tmp_path / "run0" / "solution.npz") as archive:
        assert {info.date_time for info in archive.infolist()} == {NPZ_DATE}
    loaded = Solution.load(tmp_path / "run0" / "solution.npz")
    assert loaded.timings == {} and loaded.cost == solution.cost
    np.testing.assert_array_equal(loaded.controls[0], solution.controls[0])


def test_the_stages_of_a_saved_solution_hold_no_timings_either(tmp_path):
    # A certified solution keeps its direct stages; each had its own clock readings.
    problem = three_unicycles()
    fine = direct.solve(problem, intervals=12)
    merged = direct.solve(problem, intervals=6)
    merged.stages["direct"] = fine
    merged.save(tmp_path / "with", timings=True)
    merged.save(tmp_path / "without.npz", timings=False)
    assert Solution.load(tmp_path / "with.npz").stages["direct"].timings == fine.timings != {}
    assert Solution.load(tmp_path / "without.npz").stages["direct"].timings == {}


def test_a_result_is_read_back_with_the_motions_of_its_alternatives(tmp_path):
    # Two optima of one exploration: the chosen one is solution.npz, the other alternatives.json
    # and, with its motion, alternatives.npz (what the alternatives figure draws from a saved result).
    problem = free_unicycle([1.0, 0.5, 0.3])
    chosen, other = (direct.solve(problem, intervals=intervals) for intervals in (10, 6))
    chosen.exploration = Exploration(
        optima=[Optimum(chosen, {}, (), "first"), Optimum(other, {}, (), "second", note="left coarse")],
        tried=2,
        converged=2,
        coarse_intervals=6,
    )
    write_outputs(chosen, tmp_path / "run", "solo", scenario_source=SOLO_SCENARIO.encode())
    assert "alternatives.npz" in OUTPUT_FILES
    with zipfile.ZipFile(tmp_path / "run" / "alternatives.npz") as archive:
        assert {info.date_time for info in archive.infolist()} == {NPZ_DATE}
    result = load_result(tmp_path / "run")
    assert result.solution.cost == chosen.cost and result.summary["scenario"] == "solo"
    assert result.scenario.name == "solo"
    ((entry, motion),) = result.alternatives
    assert entry["guess"] == "second" and entry["cost"] == motion.cost == other.cost
    np.testing.assert_array_equal(motion.configurations[0], other.configurations[0])


SOLO_SCENARIO = (
    'name = "solo"\ngroup = "SE2"\nhorizon = 2.0\n[formation]\ngraph = "edges"\n'
    '[[agent]]\nname = "solo"\nstart = [0.0, 0.0, 0.0]\ngoal = [1.0, 0.5, 0.3]\n'
)


def test_a_folder_that_is_not_a_result_is_named_in_one_line(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "solution.npz").write_bytes(b"not a zip")
    write_outputs(direct.solve(free_unicycle([1.0, 0.5, 0.3]), intervals=6), tmp_path / "bare", "solo")
    cases = [
        ("missing", "RESULT_DIR: no such directory"),
        ("empty", "solution.npz: missing"),
        ("broken", "solution.npz: cannot read"),
        ("bare", "scenario.toml: missing"),
    ]
    for name, message in cases:
        with pytest.raises(ResultError, match=message) as raised:
            load_result(tmp_path / name)
        assert "\n" not in str(raised.value)
