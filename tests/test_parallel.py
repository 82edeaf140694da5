"""Many solves at once on Dask (a local cluster of worker processes)."""

from __future__ import annotations

import os

import pytest

from lieswarm import parallel
from lieswarm.parallel import local_client, solve_many
from lieswarm.solvers import direct
from lieswarm.testing import free_unicycle, three_unicycles


@pytest.mark.slow
def test_solve_many_matches_solving_one_at_a_time():
    problems = [three_unicycles(), free_unicycle([2.0, 1.0, 0.0], 2.0), three_unicycles().with_horizon(12.0)]
    seen = []
    results = solve_many(
        problems,
        workers=2,
        method="direct",
        intervals=30,
        explore=0,
        progress=lambda done, total: seen.append((done, total)),
    )
    assert [result.agent_names for result in results] == [problem.names for problem in problems]
    for problem, result in zip(problems, results, strict=True):
        assert result.converged
        alone = direct.solve(problem, intervals=30)
        assert result.cost == pytest.approx(alone.cost, rel=1e-9)
    assert seen[-1] == (3, 3)


def test_solve_many_rejects_invalid_input_before_any_worker_starts():
    from lieswarm import Agent, FormationProblem
    from lieswarm.groups import SE2

    too_close = FormationProblem(
        [Agent("a", SE2(), [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]), Agent("b", SE2(), [0.5, 0.0, 0.0], [3.0, 0.0, 0.0])], 2.0
    )
    with pytest.raises(ValueError, match=r"problems\[1\]: agent\[1\]\.start: 'a' and 'b' are 0\.5 apart"):
        solve_many([three_unicycles(), too_close], workers=1, method="direct", intervals=20)
    with pytest.raises(ValueError, match=r"problems\[0\]: method: expected one of"):
        solve_many([three_unicycles()], workers=1, method="bogus")
    with pytest.raises(ValueError, match=r"problems\[0\]: intervals: expected an integer from 2"):
        solve_many([three_unicycles()], workers=1, method="direct", intervals=1)
    with pytest.raises(ValueError, match=r"problems\[1\]: expected a FormationProblem, got str"):
        solve_many([three_unicycles(), "not a problem"], workers=1)


@pytest.mark.slow
def test_solve_many_keeps_the_status_of_a_solve_that_raised_with_throw():
    # throw=True makes the worker raise SolveError: the result is that solution, with its own
    # status (the unreachable sideways goal of a forward-only agent), not a generic error.
    from lieswarm.solution import Status

    stuck = free_unicycle([0.0, 1.0, 0.0], 1.0)
    stuck = type(stuck)(
        [
            type(stuck.agents[0])(
                "solo", stuck.agents[0].group, stuck.agents[0].start, stuck.agents[0].goal, actuated=(1,)
            )
        ],
        1.0,
    )
    [result] = solve_many([stuck], workers=1, method="direct", intervals=20, explore=0, throw=True)
    assert not result.converged and result.status not in (Status.WORKER_ERROR, Status.NUMERICAL_ERROR)


def test_solve_many_shows_a_progress_bar_when_asked(capsys):
    from dask.distributed import Client

    # A threaded in-process cluster is enough here: the bar is drawn by the caller's process.
    with Client(processes=False, n_workers=1, threads_per_worker=1, dashboard_address=None) as client:
        results = solve_many(
            [free_unicycle([2.0, 1.0, 0.0], 2.0)],
            client=client,
            method="direct",
            intervals=20,
            explore=0,
            progress=True,
        )
    assert results[0].converged
    # Not a terminal: rich prints the bar's final state once, when it stops.
    assert "1/1" in capsys.readouterr().err
    with pytest.raises(ValueError, match=r"progress: expected True, False, None or a callable"):
        solve_many([free_unicycle([2.0, 1.0, 0.0], 2.0)], client=client, progress="yes")


def test_an_interrupted_client_call_logs_no_traceback_of_distributeds_own(capsys):
    # distributed's sync() cancel callback can raise a NameError when SIGINT ends a blocking
    # call; tornado logs it with its traceback. Only that record is dropped.
    import logging

    from lieswarm.parallel import interrupt_quiet_client

    logger = logging.getLogger("tornado.application")
    handler = logging.StreamHandler()
    logger.addHandler(handler)
    try:
        message = "Exception in callback functools.partial(<function sync.<locals>.cancel at 0x7f12>)"
        try:
            raise NameError("cannot access free variable 'future'")
        except NameError:
            with interrupt_quiet_client():
                logger.error(message, exc_info=True)
                logger.error("another callback failed", exc_info=True)
            logger.error(message, exc_info=True)
    finally:
        logger.removeHandler(handler)
    err = capsys.readouterr().err
    assert err.count("sync.<locals>.cancel") == 1  # the one logged after the block
    assert "another callback failed" in err


@pytest.mark.slow
def test_the_local_cluster_turns_off_dasks_costly_worker_defaults_and_a_cluster_with_them_is_named(monkeypatch):
    from dask.distributed import Client, LocalCluster

    # Dask's nanny sets its variables in this process's environment too: undone after the test.
    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)

    with local_client(1) as client:
        assert parallel.slow_worker_settings(client) is None
        # The settings reach the worker processes, not only this one's configuration.
        workers = client.scheduler_info()["workers"]
        assert client.run(os.environ.get, "MALLOC_TRIM_THRESHOLD_") == dict.fromkeys(workers)
    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None) as cluster, Client(cluster) as plain:
        advice = parallel.slow_worker_settings(plain)
    assert advice is not None and "MALLOC_TRIM_THRESHOLD_=65536 and the profiler" in advice, advice
