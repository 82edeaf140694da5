"""Many independent solves at once, on Dask.

Each solve runs in its own worker process (CasADi and IPOPT hold the GIL), so a sweep over
scenarios, horizons or safety distances uses every core. Results come back in input order;
a solve that fails returns its failed :class:`~lieswarm.solution.Solution` (``converged`` is
false), and one that raises comes back as a failed solution whose message quotes the error.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from lieswarm import pipeline
from lieswarm.io.scenario import Scenario
from lieswarm.model.problem import FormationProblem
from lieswarm.solution import Solution, SolveError, Status

__all__ = [
    "RUNTIME",
    "WORKER_CONFIG",
    "SlowWorkersWarning",
    "failed_solution",
    "interrupt_quiet_client",
    "local_client",
    "slow_worker_settings",
    "solve_many",
    "solve_one",
]

#: The options of :func:`lieswarm.pipeline.solve` that are not settings of the solve itself.
RUNTIME = ("callback", "throw", "warm_start")


#: The Dask settings of a local cluster's workers, each measured by ``benchmarks/sweep.py`` on a
#: 24-point sweep (the workers' CPU time against the tasks' own):
#:
#: - Dask's nanny starts each worker process with ``MALLOC_TRIM_THRESHOLD_=65536``, which makes
#:   glibc return freed memory at once and turns off its adaptive mmap threshold: IPOPT and CasADi
#:   then fault pages back in on every iteration, and a solve takes about 30 % more CPU. Unset,
#:   glibc's defaults apply, as in a serial ``lieswarm solve``.
#: - The statistical profiler (for the dashboard, which a sweep does not start) samples the task's
#:   thread every 10 ms: about 20 % more CPU per task, half of it in the task's own thread.
#: - The event-loop watchdog (``tick``, every 20 ms), the system monitor (every 0.5 s) and the
#:   memory monitor (every 0.1 s) wake the worker's other thread to compete for the GIL: a few %.
WORKER_CONFIG = {
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}


def solve_one(problem: FormationProblem | Scenario, options: dict[str, Any]) -> Solution:
    """:func:`lieswarm.pipeline.solve` on a worker, its result made light to send back: no
    interpolant of the BVP state and no exploration (their summaries stay in ``stats``)."""
    solution = pipeline.solve(problem, **options)
    solution.interpolant = None  # a spline of the BVP state: large, and not needed remotely
    solution.exploration = None
    return solution


class _CancelledSyncFilter(logging.Filter):
    """Drops the error distributed logs when an interrupt ends a blocking client call: its
    ``sync`` helper's ``cancel`` callback reads a variable not set yet (a NameError) and tornado
    logs that traceback, though nothing failed but the interrupt the command reports itself."""

    def filter(self, record: logging.LogRecord) -> bool:
        error = record.exc_info[1] if record.exc_info else None
        return not (isinstance(error, NameError) and "sync.<locals>.cancel" in record.getMessage())


@contextlib.contextmanager
def interrupt_quiet_client() -> Iterator[None]:
    """Within the block, an interrupted client call prints no traceback of distributed's own
    (:class:`_CancelledSyncFilter` on tornado's application logger)."""
    logger = logging.getLogger("tornado.application")
    quiet = _CancelledSyncFilter()
    logger.addFilter(quiet)
    try:
        yield
    finally:
        logger.removeFilter(quiet)


@contextlib.contextmanager
def local_client(workers: int | None = None) -> Iterator[Any]:
    """A ``dask.distributed.Client`` on a new local cluster of ``workers`` single-threaded
    processes (default: one per core), closed when the block ends."""
    import dask
    from dask.distributed import Client, LocalCluster  # Dask is imported on use: about a second

    count = workers or os.cpu_count() or 1
    # Errors only from Dask's loggers: a run stopped by the user cancels its tasks, each of which
    # would log a warning otherwise; what a solve does is in its result.
    with dask.config.set(WORKER_CONFIG):
        cluster = LocalCluster(
            n_workers=count,
            threads_per_worker=1,
            processes=True,
            silence_logs=logging.ERROR,
            # No dashboard; the scheduler's HTTP server (health, metrics) on a free port, not on
            # 8787, where a second cluster would warn that the port is taken.
            scheduler_kwargs={"dashboard": False, "dashboard_address": ":0"},
        )
    try:
        client = Client(cluster)
        try:
            yield client
        finally:
            # A failure to close (a timeout while workers stop) must not hide how the block ended.
            with contextlib.suppress(Exception):
                client.close()
    finally:
        with contextlib.suppress(Exception):
            cluster.close()


class SlowWorkersWarning(UserWarning):
    """The workers of a given cluster run with settings that slow every solve (:data:`WORKER_CONFIG`)."""


def _settings_of_this_worker() -> list[str]:
    """Which of :data:`WORKER_CONFIG`'s costly defaults the calling worker process runs with."""
    import dask

    costly = []
    if "MALLOC_TRIM_THRESHOLD_" in os.environ:
        costly.append(f"MALLOC_TRIM_THRESHOLD_={os.environ['MALLOC_TRIM_THRESHOLD_']}")
    if dask.config.get("distributed.worker.profile.enabled", default=False):
        costly.append("the profiler")
    return costly


def slow_worker_settings(client) -> str | None:
    """A one-line advice when the workers of ``client``'s cluster run with Dask's defaults that
    :data:`WORKER_CONFIG` turns off (a cluster started with ``dask worker``), else None."""
    costly = sorted({setting for settings in client.run(_settings_of_this_worker).values() for setting in settings})
    if not costly:
        return None
    return (
        f"the cluster's workers run with {' and '.join(costly)}, which cost about 20-50 % of each solve's time; "
        "start them with the settings of docs/sweeps.md, 'Worker settings'"
    )


def solve_many(
    problems: Sequence[FormationProblem],
    *,
    client=None,
    workers: int | None = None,
    progress: bool | Callable[[int, int], None] | None = None,
    **options,
) -> list[Solution]:
    """Solve every problem with :func:`lieswarm.pipeline.solve` on a Dask cluster.

    Parameters
    ----------
    problems
        The problems, solved independently.
    client
        A ``dask.distributed.Client``; default: a local cluster of ``workers`` processes with one
        thread each (default: the number of cores), closed afterwards.
    progress
        ``True`` shows a progress bar (rich, on stderr) as results arrive; a callable is called
        with ``(done, total)`` instead. Default: quiet.
    **options
        Passed to :func:`lieswarm.pipeline.solve` (``method``, ``intervals``, ``explore`` ...).

    Returns
    -------
    list[Solution]
        In the order of ``problems``.
    """
    from dask.distributed import as_completed  # Dask is imported on use: about a second

    # Invalid input is an error here, before any worker starts, not a failed result later.
    for position, problem in enumerate(problems):
        if not isinstance(problem, FormationProblem):
            raise ValueError(f"problems[{position}]: expected a FormationProblem, got {type(problem).__name__}")
        try:
            problem.check()
            pipeline.solve_options(problem, **{key: value for key, value in options.items() if key not in RUNTIME})
        except ValueError as error:
            raise ValueError(f"problems[{position}]: {error}") from error
    if progress is not None and progress is not False and progress is not True and not callable(progress):
        raise ValueError(f"progress: expected True, False, None or a callable (done, total), got {progress!r}")
    bar = None
    if progress is True:
        bar = Progress(
            TextColumn("solving"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), console=Console(stderr=True)
        )
        task = bar.add_task("solves", total=len(problems))
        progress = lambda done, total: bar.update(task, completed=done)  # noqa: E731
    with contextlib.ExitStack() as stack:
        if client is None:
            client = stack.enter_context(local_client(workers))
        if bar is not None:
            stack.enter_context(bar)  # stopped however the solves end
        futures = [client.submit(solve_one, problem, options, pure=False) for problem in problems]
        index = {future.key: position for position, future in enumerate(futures)}
        results: list[Solution | None] = [None] * len(futures)
        for done, future in enumerate(as_completed(futures), start=1):
            position = index[future.key]
            try:
                results[position] = future.result()
            except Exception as error:  # a crash in one solve must not lose the others
                results[position] = failed_solution(problems[position], error)
            if callable(progress):
                progress(done, len(futures))
        return results


def failed_solution(problem: FormationProblem, error: Exception) -> Solution:
    """The solution a solve that raised ``error`` stands for: its own, for a
    :class:`~lieswarm.solution.SolveError` (``throw=True``), else an empty one with status
    ``worker_error`` whose message quotes the error."""
    if isinstance(error, SolveError):  # throw=True: the solution with its own status
        return error.solution
    status = Status.WORKER_ERROR
    return Solution(
        method="batch",
        agent_names=problem.names,
        group_names=[agent.group.name for agent in problem.agents],
        times=np.zeros(0),
        configurations=[np.zeros((0, a.group.matrix_size, a.group.matrix_size)) for a in problem.agents],
        poses=[np.zeros((0, a.group.pose_size)) for a in problem.agents],
        control_times=np.zeros(0),
        controls=[np.zeros((0, a.control_dimension)) for a in problem.agents],
        costate_times=np.zeros(0),
        costates=[np.zeros((0, a.group.dimension)) for a in problem.agents],
        cost=float("nan"),
        energies={},
        potential=float("nan"),
        min_separation={},
        status=status,
        message=f"the worker raised {type(error).__name__}: {error} ({status.message})",
        iterations=0,
        timings={},
        intervals=0,
    )
