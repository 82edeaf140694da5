"""Time limits on a whole run: ``solve(time_limit=)``, ``[solver] time_limit``, ``--time-limit``.

A run that reaches its limit returns the best result found so far with status ``time_limit``
and a message that says what was cut short; an interrupt is never a status.
"""

from __future__ import annotations

import json
import os
import signal
import threading

import pytest

from helpers import EXAMPLE, StepClock
from lieswarm import Status, load_scenario, runtime, solve
from lieswarm.cli import main
from lieswarm.explore import ExploreOptions, Search
from lieswarm.solution import SolveError
from lieswarm.solvers import indirect
from lieswarm.testing import circle_swap, three_unicycles


def test_a_tiny_limit_returns_a_time_limit_status_that_says_what_was_cut():
    solution = solve(three_unicycles(), time_limit=1e-3, intervals=40)
    assert solution.status is Status.TIME_LIMIT and not solution.converged
    assert solution.message.startswith("the time limit of 0.001 s was reached: it cut short ")
    assert "--time-limit" in solution.message
    assert solution.stats["time_limit"]["cut_short"]
    with pytest.raises(SolveError):
        solve(three_unicycles(), time_limit=1e-3, intervals=40, throw=True)


@pytest.mark.parametrize("value", [0, -1.0, float("nan"), float("inf"), "10", True])
def test_an_invalid_limit_is_refused_naming_the_field(value):
    with pytest.raises(ValueError, match=r"^time_limit: expected a finite number of seconds > 0"):
        solve(three_unicycles(), time_limit=value)


def test_the_search_stops_at_its_share_and_the_classes_found_are_still_refined():
    # One second per reading of the clock: the search may take 6 of them, and then stops, but
    # what it found is refined on K (the refinement is not the search's to cut).
    problem = three_unicycles()
    options = ExploreOptions(count=8, intervals=40, local_search=False, search_time_limit=6.0)
    found = Search(problem, options, clock=StepClock()).run()
    assert found.cut_short
    assert 1 <= found.tried < 8
    assert found.best is not None and found.best.solution.intervals == 40
    unlimited = Search(problem, ExploreOptions(count=8, intervals=40, local_search=False)).run()
    assert not unlimited.cut_short and unlimited.tried == 8


def test_a_boundary_value_solve_cut_short_returns_the_converged_direct_solution(monkeypatch):
    original = indirect.refine

    def out_of_time(*arguments, **keywords):
        with runtime.limit(0.0):
            return original(*arguments, **keywords)

    monkeypatch.setattr(indirect, "refine", out_of_time)
    solution = indirect.solve(three_unicycles(), intervals=40)
    assert solution.status is Status.TIME_LIMIT
    assert solution.method == "direct" and solution.intervals == 80
    assert solution.message.startswith("the boundary-value solve was cut short")
    assert solution.certificate is None


def test_an_interrupt_propagates_out_of_solve_and_the_handler_is_put_back():
    # A real SIGINT, sent while the solve runs (a 6-agent swap takes seconds): KeyboardInterrupt
    # comes out of solve, as Ctrl-C does in a Python session, never a status.
    timer = threading.Timer(1.0, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            solve(circle_swap(6), explore=8)
    finally:
        timer.cancel()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert not runtime.interrupt_requested()


def test_the_command_line_writes_the_best_result_so_far_and_exits_1(tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["solve", str(EXAMPLE), "--quiet", "--intervals", "40", "--time-limit", "0.001", "--out", str(out)])
    assert code == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "time_limit"
    assert "the time limit of 0.001 s was reached" in capsys.readouterr().out


def test_the_limit_can_come_from_the_scenario_file_and_is_checked_there(tmp_path, capsys):
    text = EXAMPLE.read_text()
    good = tmp_path / "limited.toml"
    good.write_text(text.replace("[solver]", "[solver]\ntime_limit = 0.001"))
    assert load_scenario(good).solver.time_limit == 0.001
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("[solver]", "[solver]\ntime_limit = -1"))
    assert main(["solve", str(bad), "--quiet", "--out", str(tmp_path / "never")]) == 2
    error = capsys.readouterr().err
    assert "solver.time_limit" in error and "Traceback" not in error
    assert not (tmp_path / "never").exists()
    with pytest.raises(SystemExit) as exit_:
        main(["solve", str(good), "--quiet", "--time-limit", "0", "--out", str(tmp_path / "never")])
    assert exit_.value.code == 2
    assert "argument --time-limit: expected a number of seconds > 0, got '0'" in capsys.readouterr().err
