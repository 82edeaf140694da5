"""The ``lieswarm`` command (``python -m lieswarm`` and the installed script).

Ctrl-C and SIGTERM are taken over before the command line's modules (CasADi, SciPy) load: an
interrupt while they load prints ``lieswarm: interrupted`` and exits 130, as it does later.
"""

from __future__ import annotations

import importlib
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
            return 130
        return cli.main()


if __name__ == "__main__":
    sys.exit(run())
