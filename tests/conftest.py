import os
import sys

from hypothesis import settings

sys.path.insert(0, os.path.dirname(__file__))

# No per-example deadline: speed is measured in benchmarks/, never in tests, and a shared
# 2-core machine can take 10x longer on the first call of a CasADi-backed example (a
# deadline failed there as "flaky" on an otherwise correct test).
settings.register_profile("lieswarm", deadline=None)
settings.load_profile("lieswarm")
