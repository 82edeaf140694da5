"""lieswarm.runtime: deferred interrupts, signal handlers that are put back, nested time limits."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from lieswarm import runtime


def test_a_signal_inside_a_deferred_block_is_raised_when_the_block_ends():
    reached = []
    with runtime.handling_signals(signal.SIGINT), pytest.raises(KeyboardInterrupt), runtime.deferred_interrupts():
        os.kill(os.getpid(), signal.SIGINT)
        # The handler ran (Python runs it at once for a signal to itself) but did not raise.
        reached.append(runtime.interrupt_requested())
    assert reached == [True]
    # The handlers are put back and the request forgotten: the next run starts clean.
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert not runtime.interrupt_requested()


def test_sigterm_becomes_an_interrupt_only_inside_the_block():
    before = signal.getsignal(signal.SIGTERM)
    with runtime.handling_signals(signal.SIGTERM), pytest.raises(KeyboardInterrupt):
        os.kill(os.getpid(), signal.SIGTERM)
    assert signal.getsignal(signal.SIGTERM) == before


def test_a_host_s_own_sigint_handler_is_kept():
    def own(number, frame):
        raise RuntimeError("the host's handler")

    previous = signal.signal(signal.SIGINT, own)
    try:
        with runtime.handling_signals(signal.SIGINT) as handled:
            assert not handled
            assert signal.getsignal(signal.SIGINT) is own
    finally:
        signal.signal(signal.SIGINT, previous)


def test_off_the_main_thread_nothing_is_installed():
    seen = []

    def work():
        with runtime.handling_signals() as handled:
            seen.append(handled)

    thread = threading.Thread(target=work)
    thread.start()
    thread.join()
    assert seen == [False]


def test_nested_limits_keep_the_tighter_deadline_and_share_what_they_cut():
    assert runtime.deadline() is None and runtime.remaining() is None and not runtime.expired()
    with runtime.limit(100.0) as outer:
        with runtime.limit(0.0):
            assert runtime.expired()
            runtime.record_cut("the inner stage")
            runtime.record_cut("the inner stage")
        with runtime.limit(1000.0):
            assert runtime.deadline() == outer.deadline
        with runtime.limit(0.0, shared=False):
            runtime.record_cut("a stage that reports itself")
        assert 99.0 < runtime.remaining() <= 100.0
    assert outer.cut == ["the inner stage"]
    # Outside any limit nothing is recorded.
    runtime.record_cut("nothing")
    assert runtime.cuts() == []


def test_a_limit_expires_on_time():
    with runtime.limit(0.05):
        assert not runtime.expired()
        time.sleep(0.06)
        assert runtime.expired() and runtime.remaining() == 0.0


def test_a_host_that_survives_a_deferred_signal_finds_no_stale_request():
    # A notebook's SIGINT handler raises KeyboardInterrupt and the kernel goes on: the next solve
    # must not find the interrupt flag that stopped the last one still set.
    def host(number, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, host)
    try:
        with pytest.raises(KeyboardInterrupt), runtime.deferred_interrupts():
            os.kill(os.getpid(), signal.SIGINT)
            assert runtime.interrupt_requested()
        assert not runtime.interrupt_requested()
    finally:
        signal.signal(signal.SIGINT, previous)


def test_an_ignored_signal_stays_ignored_inside_a_deferred_block():
    previous = signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        with runtime.deferred_interrupts():
            os.kill(os.getpid(), signal.SIGTERM)
        assert not runtime.interrupt_requested()
    finally:
        signal.signal(signal.SIGTERM, previous)
