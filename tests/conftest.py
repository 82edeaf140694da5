import os
import signal
import sys

import pytest
from hypothesis import settings

sys.path.insert(0, os.path.dirname(__file__))

# No per-example deadline: speed is measured in benchmarks/, never in tests, and on a shared
# 2-core machine the first call of a CasADi-backed example can take 10x longer than the rest,
# which hypothesis would report as a flaky failure of a correct test.
settings.register_profile("lieswarm", deadline=None)
settings.load_profile("lieswarm")


@pytest.fixture(autouse=True)
def sigint_as_python_sets_it():
    """Every test runs with SIGINT raising KeyboardInterrupt, as in an interactive Python, and its
    children start with SIGINT's default action. A test run started in the background (``cmd &``
    in a script, as a CI job may be) inherits SIGINT ignored, and lieswarm rightly leaves an
    ignored SIGINT alone: the tests of interrupts would then test nothing."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)
