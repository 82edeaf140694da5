"""Progress of an NLP solve: the iteration callback that forwards IPOPT's iterations, stops the
solver at a user's interrupt and at the run's deadline (:mod:`lieswarm.runtime`), and per-call
time limits."""

from __future__ import annotations

import contextlib
import contextvars
import time
from collections.abc import Iterator

import casadi
import numpy as np

from lieswarm import runtime
from lieswarm.solvers.common import IterationInfo, ProgressCallback

__all__ = ["TIME_LIMIT", "Progress", "SolveTimeout", "time_limit"]


class SolveTimeout(RuntimeError):
    """Raised out of a solve that ran past the limit of :func:`time_limit`."""


#: The wall time each NLP solver call may take (seconds), or None (:func:`time_limit`).
TIME_LIMIT: contextvars.ContextVar[float | None] = contextvars.ContextVar("lieswarm_time_limit", default=None)


@contextlib.contextmanager
def time_limit(seconds: float | None) -> Iterator[None]:
    """Each NLP solver call inside the block stops and raises :class:`SolveTimeout` once it
    has run ``seconds`` of wall time (checked at every IPOPT iteration; building the NLP and
    the work between rounds do not count). ``None`` adds no limit; nested limits keep the
    tighter one. The exploration gives up crawling coarse solves this way."""
    outer = TIME_LIMIT.get()
    tighter = outer if seconds is None else seconds if outer is None else min(outer, seconds)
    token = TIME_LIMIT.set(tighter)
    try:
        yield
    finally:
        TIME_LIMIT.reset(token)


class Progress(casadi.Callback):
    """Forwards IPOPT iterations to whatever callback the current solve set.

    Parameters
    ----------
    variable_count, constraint_count, parameter_count
        The sizes of the NLP's ``x``, ``g`` and ``p``.
    """

    def __init__(self, variable_count: int, constraint_count: int, parameter_count: int):
        casadi.Callback.__init__(self)
        self._sizes = {
            "x": variable_count,
            "lam_x": variable_count,
            "g": constraint_count,
            "lam_g": constraint_count,
            "f": 1,
            "lam_p": parameter_count,
        }
        self.target: ProgressCallback | None = None
        self.stage = "direct"
        self.bounds: tuple[np.ndarray, np.ndarray] | None = None
        self.iteration = 0
        self.error: BaseException | None = None
        #: time.perf_counter() past which the current solver call stops (time_limit), or None.
        self.deadline: float | None = None
        #: The run's deadline (:func:`lieswarm.runtime.limit`) during the current call, or None.
        self.run_deadline: float | None = None
        #: Whether the current (or last) call stopped at the run's deadline.
        self.limit_reached = False
        self.construct("lieswarm_progress", {})

    def get_n_in(self):
        return casadi.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, index):
        return casadi.nlpsol_out(index)

    def get_name_out(self, index):
        return "ret"

    def get_sparsity_in(self, index):
        return casadi.Sparsity.dense(self._sizes[casadi.nlpsol_out(index)], 1)

    def eval(self, arguments):
        if runtime.interrupt_requested():
            self.error = KeyboardInterrupt("interrupted")
            self.iteration += 1
            return [1]
        if self.deadline is not None and time.perf_counter() > self.deadline:
            self.error = SolveTimeout("the solve ran past its time limit")
            self.iteration += 1
            return [1]
        if self.run_deadline is not None and time.perf_counter() > self.run_deadline:
            # Not an error: the iterate is what the caller reports, with its TIME_LIMIT status.
            self.limit_reached = True
            self.iteration += 1
            return [1]
        if self.target is not None:
            values = dict(zip(casadi.nlpsol_out(), arguments, strict=False))
            g = np.asarray(values["g"]).ravel()
            lower, upper = self.bounds
            violation = np.maximum(np.maximum(lower - g, g - upper), 0.0)
            info = IterationInfo(
                self.stage, self.iteration, float(values["f"]), float(violation.max()) if violation.size else 0.0
            )
            try:
                self.target(info)
            except BaseException as error:
                # An error in the user's callback: stop IPOPT (a nonzero return) and re-raise
                # it from the solve, instead of letting CasADi print and swallow it. A
                # KeyboardInterrupt too: CasADi would report it as the solver's own interruption.
                self.error = error
                self.iteration += 1
                return [1]
        self.iteration += 1
        return [0]

    @contextlib.contextmanager
    def watching(
        self, callback: ProgressCallback | None, bounds: tuple[np.ndarray, np.ndarray], stage: str
    ) -> Iterator[None]:
        """Forward the iterations of the solver call in the block to ``callback`` (labelled
        ``stage``, the violation measured against the constraint ``bounds``), under the current
        :func:`time_limit`; an error raised by the callback, or the timeout, is raised after it.

        The call runs with interrupts deferred (:func:`lieswarm.runtime.deferred_interrupts`):
        a signal stops the solver at its next iteration and ``KeyboardInterrupt`` is raised
        after it. At the run's deadline the solver stops too and :attr:`limit_reached` is set.
        """
        self.target, self.bounds, self.iteration, self.stage = callback, bounds, 0, stage
        limit = TIME_LIMIT.get()
        self.deadline = None if limit is None else time.perf_counter() + limit
        self.run_deadline, self.limit_reached = runtime.deadline(), False
        try:
            with runtime.deferred_interrupts():
                yield
        finally:
            self.target, self.deadline = None, None
            # Taken in any case: an error left set would be raised by the next solve.
            error, self.error = self.error, None
        if error is not None:
            raise error
