import os
import sys

from hypothesis import settings

sys.path.insert(0, os.path.dirname(__file__))

# No per-example deadline: speed is measured in benchmarks/, never in tests, and on a shared
# 2-core machine the first call of a CasADi-backed example can take 10x longer than the rest,
# which hypothesis would report as a flaky failure of a correct test.
settings.register_profile("lieswarm", deadline=None)
settings.load_profile("lieswarm")
