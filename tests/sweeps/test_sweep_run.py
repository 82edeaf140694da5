"""Sweeps on Dask (issue 24): a grid on two local workers against the same points solved one by one,
a worker killed mid-sweep, a client interrupted and run again, a failing point, and an external
scheduler with two workers started as their own processes."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from helpers import EXAMPLE
from lieswarm import pipeline
from lieswarm.parallel import local_client
from lieswarm.sweeps.run import pieces, run_sweep
from lieswarm.sweeps.spec import load_sweep
from lieswarm.sweeps.store import Store

SRC = Path(__file__).resolve().parents[2] / "src"
#: Its YAML block is the workers' settings a user gives a cluster of their own.
SWEEPS_DOC = SRC.parent / "docs" / "sweeps.md"
ENVIRONMENT = {**os.environ, "PYTHONPATH": str(SRC)}
#: A 12-point grid of the three-unicycle example on a coarse grid without exploration: each
#: solve (direct on K = 20, the BVP and its certificate) takes a fraction of a second.
GRID = """scenario = "three_unicycles.toml"
[grid]
horizon = [8.0, 10.0, 12.0]
"formation.sigma" = [0.5, 1.0, 2.0, 4.0]
[solver]
method = "indirect"
intervals = 20
explore = 0
"""
#: The costs of one point solved warm (from its neighbour) and cold agree to the BVP's
#: tolerance (1e-6 relative, scipy's solve_bvp default that the indirect stage keeps), not bitwise.
CONTINUATION_RTOL = 1e-6


def sweep_file(folder: Path, text: str = GRID) -> Path:
    shutil.copy(EXAMPLE, folder / "three_unicycles.toml")
    path = folder / "sweep.toml"
    path.write_text(text)
    return path


def rows(database: Path) -> list[dict]:
    with Store(database) as store:
        return [run.__dict__ for run in store.runs()]


def lieswarm(*arguments: str, **options) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "lieswarm", *arguments],
        capture_output=True,
        text=True,
        env=ENVIRONMENT,
        timeout=300,
        **options,
    )


@pytest.fixture(scope="module")
def client():
    """A local cluster of two single-threaded worker processes, shared by the tests of this module."""
    with local_client(2) as connected:
        yield connected


@pytest.fixture(scope="module")
def one_by_one(tmp_path_factory):
    """Each point of :data:`GRID` solved alone, cold, in this process: its key and result."""
    sweep = load_sweep(sweep_file(tmp_path_factory.mktemp("alone")))
    return {point.key: pipeline.solve(point.scenario) for point in sweep.points}


def test_pieces_give_every_worker_a_run_of_neighbours():
    assert pieces([(None, [0, 1, 2, 3, 4, 5])], 2) == [(None, [0, 1, 2]), (None, [3, 4, 5])]
    assert pieces([(7, [0, 1]), (None, [2, 3, 4])], 3) == [(7, [0, 1]), (None, [2, 3]), (None, [4])]
    assert pieces([(None, [0]), (None, [])], 4) == [(None, [0])]


@pytest.fixture(scope="module")
def local_run(tmp_path_factory, client):
    """:data:`GRID` swept on the local cluster of two workers: the folder, the sweep, its result
    and the progress reports."""
    folder = tmp_path_factory.mktemp("local")
    sweep = load_sweep(sweep_file(folder))
    seen = []
    result = run_sweep(sweep, folder / "runs.sqlite", client=client, progress=seen.append)
    return folder, sweep, result, seen


@pytest.mark.slow
def test_a_grid_on_two_workers_gives_the_rows_of_the_points_solved_one_by_one(local_run, client, one_by_one):
    tmp_path, sweep, result, seen = local_run
    assert (result.points, result.skipped, result.solved, result.failed) == (12, 0, 12, 0)
    # Three chains of four along σ, cut into pieces for two workers: the later points warm-start.
    assert result.warm_started == 9
    stored = rows(tmp_path / "runs.sqlite")
    assert [row["key"] for row in stored] == [point.key for point in sweep.points]
    assert {row["worker"] for row in stored} == set(client.scheduler_info()["workers"])
    for row, point in zip(stored, sweep.points, strict=True):
        alone = one_by_one[point.key]
        assert row["parameters"] == point.parameters
        assert (row["status"], row["converged"], row["certified"]) == (alone.status.value, True, alone.certified)
        assert row["cost"] == pytest.approx(alone.cost, rel=CONTINUATION_RTOL)
        assert row["min_separation"] == pytest.approx(alone.smallest_separation, rel=CONTINUATION_RTOL)
        assert json.loads(row["summary"])["sweep"]["parameters"] == point.parameters
        folder = tmp_path / "runs.runs" / row["key"]
        assert sorted(path.name for path in folder.iterdir()) == [
            "scenario.toml",
            "solution.npz",
            "summary.json",
            "trajectory.csv",
        ]
    assert seen[-1].done == 12 and seen[-1].running == 0
    # Each worker builds each NLP solver of the one structure once: K and 2K cold, K with
    # IPOPT's warm-start options; every later point reuses them.
    built: dict[str, int] = {}
    for row in stored:
        built[row["worker"]] = built.get(row["worker"], 0) + json.loads(row["summary"])["sweep"]["built_solvers"]
    assert all(0 < count <= 3 for count in built.values()), built
    # The same call again: every point is stored, none is solved.
    again = run_sweep(sweep, tmp_path / "runs.sqlite", client=client)
    assert (again.skipped, again.solved) == (12, 0)
    assert rows(tmp_path / "runs.sqlite") == stored


@pytest.mark.slow
def test_a_worker_killed_mid_sweep_loses_only_its_run(tmp_path, client):
    sweep = load_sweep(sweep_file(tmp_path))
    pids = client.run(os.getpid)
    killed = []

    def kill_a_busy_worker(state):
        if killed or state.done < 2:
            return
        busy = [address for address, keys in client.processing().items() if keys]
        if busy:
            os.kill(pids[busy[0]], signal.SIGKILL)
            killed.append(busy[0])

    result = run_sweep(sweep, tmp_path / "runs.sqlite", client=client, progress=kill_a_busy_worker)
    assert killed, "no worker was busy after two runs: the sweep ended first"
    assert (result.solved, result.failed) == (12, 0)
    stored = rows(tmp_path / "runs.sqlite")
    assert sorted(row["key"] for row in stored) == sorted(point.key for point in sweep.points)
    assert all(row["converged"] for row in stored)
    client.wait_for_workers(2, timeout=60)  # the nanny restarts it: the next tests have two again


@pytest.mark.slow
def test_a_failing_point_gives_its_row_and_the_others_go_on(tmp_path, client):
    sweep = load_sweep(
        sweep_file(
            tmp_path,
            GRID.replace('"formation.sigma" = [0.5, 1.0, 2.0, 4.0]', '"solver.max_iterations" = [1, 1000]').replace(
                "horizon = [8.0, 10.0, 12.0]", "horizon = [8.0, 10.0]"
            ),
        )
    )
    result = run_sweep(sweep, tmp_path / "runs.sqlite", client=client)
    assert (result.solved, result.failed) == (4, 2)
    stored = {json.dumps(row["parameters"]): row for row in rows(tmp_path / "runs.sqlite")}
    for horizon in (8.0, 10.0):
        capped = stored[json.dumps({"horizon": horizon, "solver.max_iterations": 1})]
        assert capped["status"] == "iteration_limit" and not capped["converged"] and capped["certified"] is False
        assert stored[json.dumps({"horizon": horizon, "solver.max_iterations": 1000})]["converged"]
    # A failed point is skipped on the next call, and solved again with retry_failed.
    assert run_sweep(sweep, tmp_path / "runs.sqlite", client=client).solved == 0
    retried = run_sweep(sweep, tmp_path / "runs.sqlite", client=client, retry_failed=True)
    assert (retried.skipped, retried.solved, retried.failed) == (2, 2, 2)
    assert len(rows(tmp_path / "runs.sqlite")) == 4


@pytest.mark.slow
def test_the_client_interrupted_then_run_again_completes_the_sweep_without_solving_a_point_twice(tmp_path):
    path = sweep_file(tmp_path)
    database = tmp_path / "runs.sqlite"
    child = subprocess.Popen(
        [sys.executable, "-m", "lieswarm", "sweep", str(path), "--db", str(database), "--workers", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=ENVIRONMENT,
    )
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and child.poll() is None:
        if database.exists() and _count(database) >= 3:
            break
        time.sleep(0.05)
    child.send_signal(signal.SIGINT)
    _, stderr = child.communicate(timeout=120)
    assert child.returncode == 130 and "lieswarm: interrupted" in stderr and "Traceback" not in stderr, stderr
    first = rows(database)
    assert 3 <= len(first) < 12, f"{len(first)} rows: the sweep ended before the interrupt, nothing was tested"
    again = lieswarm("sweep", str(path), "--db", str(database), "--workers", "2", "--quiet")
    assert again.returncode == 0, again.stderr
    assert f"12 points: {len(first)} already stored, {12 - len(first)} solved now" in again.stdout
    union = rows(database)
    assert sorted(row["key"] for row in union) == sorted(point.key for point in load_sweep(path).points)
    # The rows of the first call are untouched (their time of finishing too): none was solved twice.
    kept = {row["key"]: row for row in union}
    assert all(kept[row["key"]] == row for row in first)


def _count(database: Path) -> int:
    try:
        with sqlite3.connect(database, timeout=1) as connection:
            return connection.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
    except sqlite3.Error:  # the table is not there yet
        return 0


@pytest.mark.slow
def test_a_scheduler_and_two_workers_started_apart_give_the_rows_of_the_local_cluster(tmp_path, local_run, one_by_one):
    path = sweep_file(tmp_path)
    address_file = tmp_path / "scheduler.json"
    started = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "distributed.cli.dask_scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--scheduler-file",
                str(address_file),
            ],
            env=ENVIRONMENT,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        deadline = time.monotonic() + 60
        while not address_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(address_file.read_text())["address"]
        settings = tmp_path / "lieswarm-workers.yaml"
        settings.write_text(re.search(r"```yaml\n(.*?)```", SWEEPS_DOC.read_text(), re.S).group(1))
        for _ in range(2):
            started.append(
                subprocess.Popen(
                    [
                        sys.executable,
                        "-m",
                        "distributed.cli.dask_worker",
                        address,
                        "--nthreads",
                        "1",
                        "--nworkers",
                        "1",
                        "--no-dashboard",
                    ],
                    env={**ENVIRONMENT, "DASK_CONFIG": str(settings)},
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
            )
        from dask.distributed import Client

        with Client(address, timeout="30s") as waiting:
            waiting.wait_for_workers(2, timeout=60)
        result = lieswarm("sweep", str(path), "--db", str(tmp_path / "remote.sqlite"), "--scheduler", address)
        assert result.returncode == 0, result.stderr
        assert "warning" not in result.stderr, result.stderr  # the workers run with docs/sweeps.md's settings
    finally:
        for process in reversed(started):
            process.terminate()
        for process in started:
            process.wait(timeout=60)
    remote, here = rows(tmp_path / "remote.sqlite"), rows(local_run[0] / "runs.sqlite")
    assert len(remote) == 12
    assert {row["worker"] for row in remote}.isdisjoint(row["worker"] for row in here)
    for first, second in zip(remote, here, strict=True):
        assert (first["key"], first["parameters"], first["status"], first["certified"]) == (
            second["key"],
            second["parameters"],
            second["status"],
            second["certified"],
        )
        # Same pieces on two workers, so the same warm starts: equal to the solver's tolerance.
        assert first["cost"] == pytest.approx(second["cost"], rel=CONTINUATION_RTOL)
        assert first["cost"] == pytest.approx(one_by_one[first["key"]].cost, rel=CONTINUATION_RTOL)


@pytest.mark.slow
def test_an_unreachable_scheduler_is_one_line_and_exit_code_2(tmp_path):
    path = sweep_file(tmp_path)
    result = lieswarm("sweep", str(path), "--db", str(tmp_path / "runs.sqlite"), "--scheduler", "tcp://127.0.0.1:9")
    assert result.returncode == 2 and result.stderr.startswith("--scheduler: cannot connect to 'tcp://127.0.0.1:9'")
    assert result.stderr.count("\n") == 1, result.stderr
    both = lieswarm("sweep", str(path), "--db", str(tmp_path / "runs.sqlite"), "--scheduler", "x", "--workers", "2")
    assert (
        both.returncode == 2
        and both.stderr == "--workers: not used with --scheduler (the cluster has its own workers)\n"
    )
    assert not (tmp_path / "runs.sqlite").exists()


@pytest.mark.slow
def test_a_solve_that_raises_gives_a_worker_error_row(tmp_path, monkeypatch):
    from dask.distributed import Client

    from lieswarm import parallel

    solve_one = parallel.solve_one

    def raising_at_t10(scenario, options):
        if scenario.problem.horizon == 10.0:
            raise MemoryError("no room for the BVP")
        return solve_one(scenario, options)

    monkeypatch.setattr(parallel, "solve_one", raising_at_t10)
    sweep = load_sweep(sweep_file(tmp_path, GRID.replace('"formation.sigma" = [0.5, 1.0, 2.0, 4.0]', "")))
    # Threads in this process: the replaced solve_one is the one they call.
    with Client(processes=False, n_workers=1, threads_per_worker=1, dashboard_address=None) as client:
        result = run_sweep(sweep, tmp_path / "runs.sqlite", client=client)
    assert (result.solved, result.failed) == (3, 1)
    stored = {row["parameters"]["horizon"]: row for row in rows(tmp_path / "runs.sqlite")}
    assert stored[10.0]["status"] == "worker_error" and stored[10.0]["cost"] is None
    assert "MemoryError: no room for the BVP" in json.loads(stored[10.0]["summary"])["message"]
    assert stored[8.0]["converged"] and stored[12.0]["converged"]
