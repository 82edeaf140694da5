"""Runs ``lieswarm`` with a real signal sent to itself at a chosen moment (tests/test_signals.py).

Usage: ``python tests/signal_harness.py MOMENT SIGNAL -- lieswarm arguments...``. The moment's
function is wrapped so that its first call (or its n-th) sends SIGNAL to this very process
with ``os.kill``, then goes on; the command line then runs as ``lieswarm`` would. The harness
writes ``signal sent <time.time()>`` on stderr when it sends the signal, and exits 99 when the
moment never came (a test must not pass for a signal that was never sent).
"""

from __future__ import annotations

import os
import signal
import sys
import time

import lieswarm.__main__ as entry
from lieswarm.explore import search
from lieswarm.io import outputs
from lieswarm.solvers import direct, euler_poincare
from lieswarm.solvers.nlp import progress

#: moment -> (owner, attribute, the call that sends the signal)
MOMENTS = {
    "building": (direct, "transcription_for", 1),
    "solving": (progress.Progress, "eval", 4),
    "exploring": (search.Search, "attempt", 2),
    "bvp": (euler_poincare.EulerPoincare, "evaluate", 1),
    "writing": (outputs, "write_trajectory_csv", 1),
}


def main() -> int:
    moment, name = sys.argv[1], sys.argv[2]
    arguments = sys.argv[sys.argv.index("--") + 1 :]
    owner, attribute, when = MOMENTS[moment]
    original = getattr(owner, attribute)
    calls = []

    def wrapped(*args, **kwargs):
        calls.append(1)
        if len(calls) == when:
            sys.stderr.write(f"signal sent {time.time()!r}\n")
            sys.stderr.flush()
            os.kill(os.getpid(), getattr(signal, name))
        return original(*args, **kwargs)

    setattr(owner, attribute, wrapped)
    sys.argv = ["lieswarm", *arguments]
    code = entry.run()
    if len(calls) < when:
        sys.stderr.write(f"moment {moment} never came\n")
        return 99
    return code


if __name__ == "__main__":
    sys.exit(main())
