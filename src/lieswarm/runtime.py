"""What every stage of a run shares: the user's interrupt and the run's time limit.

**Interrupts.** :func:`handling_signals` makes SIGINT (Ctrl-C) and SIGTERM set a flag and raise
``KeyboardInterrupt``. Native solvers (IPOPT, FATROP) and the swap of an output folder run
inside :func:`deferred_interrupts`: a signal there only sets the flag, which the solver's
iteration callback reads to stop at its next iteration, and is delivered when the block ends.
Without this, CasADi catches the exception inside IPOPT, reports ``User_Requested_Stop`` and the
run goes on.

**Time limit.** :func:`limit` opens a budget with an absolute deadline on ``time.perf_counter``;
nested limits keep the tighter deadline and share one record of what the limit cut short
(:func:`record_cut`, :func:`cuts`), from which the caller builds its status and message.

**Work.** :func:`work` is a clock that runs on counted work instead of time: the NLP solves, the
planning of detours and the relaxations :func:`charge` it with what their operations cost on
the reference machine (modelled seconds; each charge's model sits beside its operation). A
budget measured on it stops at the same step on every run and every machine, which a budget
on the wall clock cannot (the built-in exploration's price, :mod:`lieswarm.explore.search`).
"""

from __future__ import annotations

import contextlib
import contextvars
import signal
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field

__all__ = [
    "Budget",
    "charge",
    "clear_interrupt",
    "current_budget",
    "cuts",
    "deadline",
    "deferred_interrupts",
    "expired",
    "handling_signals",
    "interrupt_requested",
    "limit",
    "raise_if_interrupted",
    "record_cut",
    "remaining",
    "request_interrupt",
    "work",
]

_requested = threading.Event()


def request_interrupt() -> None:
    """Ask the run to stop (what the signal handlers do)."""
    _requested.set()


def interrupt_requested() -> bool:
    """Whether an interrupt was asked for and not cleared yet."""
    return _requested.is_set()


def clear_interrupt() -> None:
    """Forget an interrupt asked for earlier (a new run starts)."""
    _requested.clear()


def raise_if_interrupted() -> None:
    """Raise ``KeyboardInterrupt`` when an interrupt was asked for."""
    if _requested.is_set():
        raise KeyboardInterrupt("interrupted")


@contextlib.contextmanager
def deferred_interrupts(numbers: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)) -> Iterator[None]:
    """Hold back the signals ``numbers`` while the block runs, then deliver those that came.

    Inside, a signal only sets the interrupt flag (:func:`interrupt_requested`, which a native
    solver's iteration callback reads to stop) and is recorded; after the block the handlers in
    place before it are back and receive it (:func:`handling_signals`'s raises
    ``KeyboardInterrupt``, Python's default SIGTERM ends the process). A signal that was ignored
    stays ignored. Outside the main thread, where no handler runs, the block runs as it is.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []

    def record(number, frame) -> None:
        caught.append(number)
        _requested.set()

    previous = {}
    for number in numbers:
        handler = signal.getsignal(number)
        if handler is not None and handler is not signal.SIG_IGN:  # None: set outside Python
            previous[number] = handler
            signal.signal(number, record)
    try:
        yield
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
        if caught:
            # The flag has stopped the solver; the handler receiving the signal decides what
            # follows, and a host that survives it (a notebook) must not find the flag still set.
            _requested.clear()
        for number in dict.fromkeys(caught):
            signal.raise_signal(number)


def _on_signal(number, frame) -> None:
    _requested.set()
    raise KeyboardInterrupt(signal.Signals(number).name)


@contextlib.contextmanager
def handling_signals(*signals: signal.Signals) -> Iterator[bool]:
    """Handle ``signals`` (default SIGINT and SIGTERM) as interrupts inside the block, then put
    the previous handlers back. Yields whether SIGINT is handled so in the block: signal
    handlers can only be set from the main thread, elsewhere the block keeps the ones it had.

    SIGINT is only taken over from Python's default handler (a host that installed its own, or
    ignores it as a shell does for background jobs, keeps its choice). The interrupt flag is
    cleared on entry and on exit when a handler was installed.
    """
    signals = signals or (signal.SIGINT, signal.SIGTERM)
    if threading.current_thread() is not threading.main_thread():
        yield False
        return
    previous = {}
    for number in signals:
        current = signal.getsignal(number)
        if current is _on_signal or (number == signal.SIGINT and current is not signal.default_int_handler):
            continue
        previous[number] = current
        signal.signal(number, _on_signal)
    if previous:
        clear_interrupt()
    try:
        yield bool(previous) or signal.getsignal(signal.SIGINT) is _on_signal
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
        if previous:
            # A stale request would stop the next run at its first iteration.
            clear_interrupt()


@dataclass
class Budget:
    """A run's deadline (``time.perf_counter`` seconds, or None) and what it cut short."""

    deadline: float | None = None
    cut: list[str] = field(default_factory=list)


_UNLIMITED = Budget()
_BUDGET: contextvars.ContextVar[Budget] = contextvars.ContextVar("lieswarm_budget", default=_UNLIMITED)


def current_budget() -> Budget:
    """The budget of the innermost :func:`limit` (one without a deadline outside any)."""
    return _BUDGET.get()


@contextlib.contextmanager
def limit(seconds: float | None, *, shared: bool = True) -> Iterator[Budget]:
    """A time limit of ``seconds`` from now on the block (None: no new limit). The tighter of
    this and an enclosing limit holds; both record their cuts in the outermost limit's list,
    unless ``shared`` is False (the caller reports the cuts inside the block itself)."""
    outer = _BUDGET.get()
    ends = None if seconds is None else time.perf_counter() + seconds
    if outer.deadline is not None:
        ends = outer.deadline if ends is None else min(ends, outer.deadline)
    budget = Budget(ends, outer.cut if shared and outer is not _UNLIMITED else [])
    token = _BUDGET.set(budget)
    try:
        yield budget
    finally:
        _BUDGET.reset(token)


def deadline() -> float | None:
    """The current deadline (``time.perf_counter`` seconds), or None."""
    return _BUDGET.get().deadline


def remaining() -> float | None:
    """Seconds left before the deadline (0 once past it), or None without a limit."""
    ends = _BUDGET.get().deadline
    return None if ends is None else max(ends - time.perf_counter(), 0.0)


def expired() -> bool:
    """Whether the current deadline has passed."""
    ends = _BUDGET.get().deadline
    return ends is not None and time.perf_counter() >= ends


def record_cut(what: str) -> None:
    """Record that the limit cut ``what`` short (a phrase: "the direct solve on K=400")."""
    budget = _BUDGET.get()
    cut = budget.cut
    if budget is not _UNLIMITED and what not in cut:
        cut.append(what)


def cuts() -> list[str]:
    """What the current budget's limit cut short, in order."""
    return list(_BUDGET.get().cut)


class _WorkMeter:
    """The modelled seconds charged so far in this process (:func:`charge`, :func:`work`)."""

    def __init__(self):
        self.total = 0.0
        self.lock = threading.Lock()


_METER = _WorkMeter()


def charge(seconds: float) -> None:
    """Add ``seconds`` of modelled work (see the module docstring) to :func:`work`."""
    with _METER.lock:
        _METER.total += seconds


def work() -> float:
    """The modelled seconds of work charged so far in this process: a monotone clock that
    measures counted operations, the same on every run of the same computation."""
    return _METER.total
