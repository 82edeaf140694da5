"""Ctrl-C (SIGINT) and SIGTERM stop ``lieswarm solve`` at any moment: a real process, a real signal.

Each run sends the signal to itself at a chosen moment (tests/signal_harness.py wraps the
function of that moment) or, while Python still loads, from this test. Each must print
``lieswarm: interrupted``, exit 130 within 2 s of the signal (the issue's bound: IPOPT stops at
its next iteration, and an iteration of this example takes milliseconds), write no traceback,
and leave the output folder as it was: the previous complete result, byte for byte.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "three_unicycles.toml"
HARNESS = Path(__file__).resolve().parent / "signal_harness.py"
STOP_WITHIN_S = 2.0

pytestmark = pytest.mark.slow


def environment() -> dict:
    return dict(os.environ, PYTHONPATH=str(ROOT / "src"))


def snapshot(folder: Path) -> dict:
    return {path.name: path.read_bytes() for path in sorted(folder.iterdir())} if folder.exists() else {}


@pytest.fixture(scope="module")
def previous(tmp_path_factory):
    """A complete earlier result in the folder every interrupted run writes to."""
    out = tmp_path_factory.mktemp("signals") / "result"
    command = [sys.executable, "-m", "lieswarm", "solve", str(EXAMPLE), "--quiet", "--out", str(out)]
    subprocess.run(command, env=environment(), check=True, capture_output=True, timeout=600)
    return out, snapshot(out)


def check_interrupted(completed: subprocess.CompletedProcess, ended: float, sent: float, previous) -> None:
    out, before = previous
    assert completed.returncode == 130, completed.stderr
    assert "lieswarm: interrupted" in completed.stderr
    assert "Traceback" not in completed.stderr
    assert ended - sent < STOP_WITHIN_S
    assert snapshot(out) == before
    # No temporary sibling is left behind either.
    assert sorted(path.name for path in out.parent.iterdir()) == [out.name]


@pytest.mark.parametrize(
    ("moment", "name"),
    [
        ("building", "SIGINT"),
        ("solving", "SIGINT"),
        ("solving", "SIGTERM"),
        ("exploring", "SIGINT"),
        ("exploring", "SIGTERM"),
        ("bvp", "SIGINT"),
        ("writing", "SIGINT"),
    ],
)
def test_a_signal_stops_the_run_at_once_and_leaves_the_previous_result(previous, moment, name):
    out, _ = previous
    command = [sys.executable, str(HARNESS), moment, name, "--", "solve", str(EXAMPLE), "--quiet", "--out", str(out)]
    completed = subprocess.run(command, env=environment(), capture_output=True, text=True, timeout=600)
    ended = time.time()
    sent = [line for line in completed.stderr.splitlines() if line.startswith("signal sent ")]
    assert sent, completed.stderr
    check_interrupted(completed, ended, float(sent[0].split()[-1]), previous)


@pytest.mark.parametrize("name", ["SIGINT", "SIGTERM"])
def test_a_signal_while_python_loads_stops_the_run(previous, name):
    out, _ = previous
    command = [sys.executable, "-m", "lieswarm", "solve", str(EXAMPLE), "--quiet", "--out", str(out)]
    process = subprocess.Popen(command, env=environment(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # Loading CasADi, SciPy and SymPy takes a second or more: 0.5 s is inside it, and past the
    # interpreter's own start (about 30 ms), before which Python's default handlers hold.
    time.sleep(0.5)
    sent = time.time()
    process.send_signal(getattr(signal, name))
    stdout, stderr = process.communicate(timeout=600)
    check_interrupted(
        subprocess.CompletedProcess(command, process.returncode, stdout, stderr), time.time(), sent, previous
    )
