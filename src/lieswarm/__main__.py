"""The ``lieswarm`` command (``python -m lieswarm`` and the installed script).

Ctrl-C and SIGTERM are taken over before the command line's modules (CasADi, SciPy) load: an
interrupt while they load prints ``lieswarm: interrupted`` and exits 130, as it does later.
"""

from __future__ import annotations

import importlib
import os
import sys

from lieswarm import runtime


def run() -> int:
    """Run the command line with ``sys.argv``; returns its exit code."""
    with runtime.handling_signals():
        try:
            # Loaded here, under the handlers: loading takes a second or more.
            cli = importlib.import_module("lieswarm.cli")
        except KeyboardInterrupt:
            sys.stderr.write("lieswarm: interrupted\n")
            sys.stderr.flush()
            # Nothing is written yet. Under `python -m`, a plain exit here was seen to end as
            # killed by SIGINT (-2) when the signal came while the modules loaded: _exit keeps 130.
            os._exit(130)
        return cli.main()


if __name__ == "__main__":
    sys.exit(run())
