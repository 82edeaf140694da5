"""A sweep's points solved on a Dask cluster, each finished run stored as it arrives.

The points not stored yet (and, with ``retry_failed``, those whose run failed) are submitted to
the cluster: a new ``LocalCluster`` of single-threaded worker processes, an existing scheduler
(``scheduler="tcp://host:8786"``) or a given client. Each worker process keeps the CasADi solvers
it built (:mod:`lieswarm.solvers.nlp.cache`: one per problem structure, reused for every start,
horizon, d and σ), so a sweep builds each structure once per worker.

**Continuation.** Along :meth:`Sweep.chains <lieswarm.sweeps.spec.Sweep.chains>` each point is a
Dask task that depends on its predecessor and starts from its solution
(:func:`lieswarm.pipeline.solve`'s ``warm_start``) when that converged with the same agents;
chains are cut into at least as many pieces as there are workers, each piece starting cold (or
from its stored predecessor), so that every worker has work.

**Failures.** A solve that raises gives a row with status ``worker_error``; a worker that dies
has its task rescheduled by Dask; a client that stops loses only the runs in flight: the rows
already committed stay, and the same call again solves the rest.
"""

from __future__ import annotations

import contextlib
import json
import math
import socket
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from lieswarm import parallel, runtime
from lieswarm.io import outputs
from lieswarm.solution import Solution
from lieswarm.sweeps.spec import Point, Sweep
from lieswarm.sweeps.store import Run, Store

__all__ = [
    "PointResult",
    "SweepError",
    "SweepProgress",
    "SweepResult",
    "built_solvers",
    "pieces",
    "run_sweep",
    "solve_point",
]

#: How often (seconds) the client looks at the cluster between finished runs, for the progress.
POLL_S = 0.5
#: How long (seconds) to try reaching a scheduler given by its address.
CONNECT_TIMEOUT_S = 10


class SweepError(ValueError):
    """A sweep that cannot start (one line naming the option: an unreachable scheduler)."""


@dataclass(frozen=True)
class PointResult:
    """What a worker sends back: the solution, the worker's address, and whether the solve
    started from a neighbour's solution (:func:`lieswarm.pipeline.solve`'s ``stats["warm_started"]``)."""

    solution: Solution
    worker: str | None
    warm: bool
    #: How many NLP solvers the task built (0 when its worker had them all for this structure).
    built: int = 0
    #: The CPU time (seconds) of the task's thread: unlike the wall time, it does not grow with
    #: the load other processes put on the machine.
    cpu_s: float = float("nan")
    #: The run's folder as ``lieswarm solve`` writes it, by file name, rendered on the worker so
    #: that the client only writes bytes (:func:`render_outputs`).
    files: dict[str, bytes] = field(default_factory=dict)


@dataclass(frozen=True)
class SweepProgress:
    """The state of a sweep, given to the progress callback: runs finished in this call
    (``done``, of which ``failed``), running now, and to do in this call (``total``);
    ``skipped``: points already stored."""

    total: int
    done: int = 0
    failed: int = 0
    running: int = 0
    skipped: int = 0


@dataclass(frozen=True)
class SweepResult:
    """What a call of :func:`run_sweep` did: the sweep's points, those already stored and
    skipped, those solved now, and of these, the failed and the warm-started."""

    points: int
    skipped: int
    solved: int
    failed: int
    warm_started: int


def solve_point(point: Point, previous: PointResult | Solution | None = None) -> PointResult:
    """Solve one point on a worker (a Dask task): :func:`lieswarm.pipeline.solve` of its
    scenario, warm-started from ``previous`` (a neighbour's result or stored solution) when that
    converged with the same agents, and its folder rendered. Never raises: an exception becomes
    a failed solution."""
    scenario = point.scenario
    warm = previous.solution if isinstance(previous, PointResult) else previous
    usable = (
        warm is not None
        and warm.converged
        and list(warm.agent_names) == list(scenario.problem.names)
        and list(warm.group_names) == [agent.group.name for agent in scenario.problem.agents]
    )
    options = {"warm_start": warm} if usable else {}
    started = time.thread_time()
    try:
        solution = parallel.solve_one(scenario, options)
    except Exception as error:  # one point's crash is its row, not the sweep's end
        solution = parallel.failed_solution(scenario.problem, error)
    cpu = time.thread_time() - started
    warm_started = bool(solution.stats.get("warm_started"))  # pipeline.solve may not use it (prioritized)
    result = PointResult(solution, _worker_address(), warm_started, built_solvers(solution), cpu)
    try:
        files = render_outputs(point, result)
    except Exception as error:  # a result the writers cannot take is a failed row too
        result = replace(result, solution=parallel.failed_solution(scenario.problem, error))
        files = render_outputs(point, result)
    return replace(result, files=files)


def render_outputs(point: Point, result: PointResult) -> dict[str, bytes]:
    """The files of the run's folder (:func:`lieswarm.io.outputs.write_outputs`, its summary
    with a ``sweep`` entry), by name."""
    solution, scenario = result.solution, point.scenario
    extra = outputs.request_fields(solution, scenario.solver)
    extra["sweep"] = {
        "parameters": point.parameters,
        "warm_start": result.warm,
        "worker": result.worker,
        "built_solvers": result.built,
        "cpu_s": _finite(result.cpu_s),
    }
    moved = solution.times.size > 0  # a solve that raised has no motion, hence no windings
    with tempfile.TemporaryDirectory(prefix="lieswarm-run-") as folder:
        outputs.write_outputs(
            solution,
            folder,
            scenario.name,
            extra=extra,
            problem=scenario.problem if moved else None,
            scenario_source=point.text.encode(),
        )
        return {path.name: path.read_bytes() for path in sorted(Path(folder).iterdir())}


def built_solvers(solution: Solution) -> int:
    """The NLP solvers built for ``solution`` and its stages (their ``stats["built"]``)."""
    return int(bool(solution.stats.get("built"))) + sum(built_solvers(stage) for stage in solution.stages.values())


def _worker_address() -> str:
    """The address of the Dask worker running the task (the host name outside one)."""
    try:
        from distributed import get_worker  # imported on use, as the rest of Dask

        return get_worker().address
    except ValueError:
        return socket.gethostname()


def pieces(runs: list[tuple[int | None, list[int]]], count: int) -> list[tuple[int | None, list[int]]]:
    """``runs`` (each a stored point to continue from, or None, and the points that follow it)
    cut in halves, longest first, until there are at least ``count`` (or each holds one point);
    a second half starts cold."""
    result = [(before, list(run)) for before, run in runs if run]
    while len(result) < count and any(len(run) > 1 for _, run in result):
        longest = max(range(len(result)), key=lambda index: len(result[index][1]))
        before, run = result.pop(longest)
        middle = (len(run) + 1) // 2
        result[longest:longest] = [(before, run[:middle]), (None, run[middle:])]
    return result


def run_sweep(
    sweep: Sweep,
    database: str | Path,
    *,
    client=None,
    workers: int | None = None,
    scheduler: str | None = None,
    retry_failed: bool = False,
    progress: Callable[[SweepProgress], None] | None = None,
) -> SweepResult:
    """Solve the points of ``sweep`` not stored in ``database`` yet and store each run.

    Parameters
    ----------
    sweep
        From :func:`lieswarm.sweeps.spec.load_sweep`.
    database
        The SQLite file (created when missing); the runs' folders go beside it
        (:class:`~lieswarm.sweeps.store.Store`).
    client, workers, scheduler
        The cluster: a given ``dask.distributed.Client``; else the scheduler at ``scheduler``;
        else a new local cluster of ``workers`` single-threaded processes (default: one per core).
    retry_failed
        Solve again the points whose stored run failed (otherwise they are skipped).
    progress
        Called with a :class:`SweepProgress` as runs finish and about every :data:`POLL_S` s.

    Raises
    ------
    SweepError
        When the scheduler cannot be reached.
    lieswarm.sweeps.store.StoreError
        When ``database`` is not a sweep's database.
    """
    stored = Store.stored(database)
    todo = {
        point.index for point in sweep.points if point.key not in stored or (retry_failed and not stored[point.key])
    }
    state = SweepProgress(total=len(todo), skipped=len(sweep.points) - len(todo))
    if not todo:
        return SweepResult(len(sweep.points), state.skipped, 0, 0, 0)
    # The cluster first: a scheduler that cannot be reached leaves no database behind.
    with parallel.interrupt_quiet_client(), _cluster(client, workers, scheduler) as active, Store(database) as store:
        if progress is not None:
            progress(state)
        count = len(active.scheduler_info().get("workers", {})) or 1
        return _solve(sweep, store, active, _todo_chains(sweep, todo, count), (state, progress))


@contextlib.contextmanager
def _cluster(client, workers: int | None, scheduler: str | None) -> Iterator[Any]:
    """The client to use: the one given, one connected to ``scheduler``, or a new local cluster."""
    if client is not None:
        yield client
        return
    if scheduler is None:
        with parallel.local_client(workers) as local:
            yield local
        return
    from dask.distributed import Client  # imported on use: about a second

    try:
        remote = Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S}s")
    except (OSError, TimeoutError, ValueError) as error:
        raise SweepError(f"--scheduler: cannot connect to {scheduler!r}: {error}") from None
    try:
        advice = parallel.slow_worker_settings(remote)
        if advice is not None:
            warnings.warn(advice, parallel.SlowWorkersWarning, stacklevel=4)
        yield remote
    finally:
        remote.close()


def _todo_chains(sweep: Sweep, todo: set[int], workers: int) -> list[tuple[int | None, list[int]]]:
    """The runs of points to solve along the sweep's chains, each with the stored point it
    continues from (or None), in at least ``workers`` :func:`pieces`."""
    runs = []
    for chain in sweep.chains():
        before, run = None, []
        for index in chain:
            if index in todo:
                run.append(index)
                continue
            runs.append((before, run))
            before, run = index, []
        runs.append((before, run))
    return pieces(runs, workers)


def _solve(sweep: Sweep, store: Store, client, chains, reporting) -> SweepResult:
    """Submit every piece of ``chains`` (each task depending on its predecessor) and store the
    runs as they finish."""
    from dask.distributed import wait  # imported on use: about a second

    state, progress = reporting
    points = {point.index: point for point in sweep.points}
    waiting: dict[str, Point] = {}
    futures = []
    for before, piece in chains:
        previous = _stored_solution(store, points[before]) if before is not None else None
        for index in piece:
            future = client.submit(solve_point, points[index], previous, pure=False)
            waiting[future.key] = points[index]
            futures.append(future)
            previous = future
    del previous
    warm = 0
    pending = set(futures)
    del futures
    while pending:
        try:
            finished, pending = wait(pending, timeout=POLL_S, return_when="FIRST_COMPLETED")
        except TimeoutError:  # none finished: the display's running count is refreshed
            finished = set()
        for future in finished:
            point = waiting.pop(future.key)
            try:
                result = future.result()
            except Exception as error:  # a task Dask gave up on (its workers kept dying)
                result = PointResult(parallel.failed_solution(point.scenario.problem, error), None, False)
                result = replace(result, files=render_outputs(point, result))
            with runtime.deferred_interrupts():
                _store(store, point, result)
            warm += result.warm
            state = replace(state, done=state.done + 1, failed=state.failed + (not result.solution.converged))
        if progress is not None:
            progress(replace(state, running=_running(client, waiting)))
    return SweepResult(len(sweep.points), state.skipped, state.done, state.failed, warm)


def _running(client, waiting: dict[str, Point]) -> int:
    """How many of the sweep's tasks the workers are running now (the scheduler also counts
    those queued on a worker: at most one per worker thread runs)."""
    try:
        processing = client.processing()
        threads = sum(worker.get("nthreads", 1) for worker in client.scheduler_info()["workers"].values())
    except Exception:  # the count is for the display only
        return 0
    return min(threads, sum(key in waiting for keys in processing.values() for key in keys))


def _stored_solution(store: Store, point: Point) -> Solution | None:
    """The stored solution of ``point`` when its run converged (a chain's warm start)."""
    path = store.run_folder(point.key) / "solution.npz"
    if not store.statuses().get(point.key) or not path.exists():
        return None
    try:
        return Solution.load(path)
    except (OSError, ValueError, KeyError):
        return None


def _store(store: Store, point: Point, result: PointResult) -> None:
    """Write the run's folder (rendered by its worker), then its row."""
    solution = result.solution
    staging = store.staging(point.key)
    for name, content in result.files.items():
        (staging / name).write_bytes(content)
    summary_text = result.files["summary.json"].decode()
    summary = json.loads(summary_text)
    certificate_due = point.scenario.solver.method != "direct"
    store.record(
        Run(
            key=point.key,
            position=point.index,
            parameters=point.parameters,
            status=solution.status.value,
            converged=solution.converged,
            certified=solution.certified if certificate_due else None,
            cost=_finite(solution.cost),
            min_separation=summary.get("min_separation"),
            solve_time_s=_finite(summary.get("solve_time_s")),
            worker=result.worker,
            finished_at=datetime.now(UTC).isoformat(timespec="seconds"),
            summary=summary_text,
        ),
        staging,
    )


def _finite(value: Any) -> float | None:
    return float(value) if value is not None and math.isfinite(float(value)) else None
