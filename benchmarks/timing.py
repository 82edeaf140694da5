"""Wall-clock timing shared by the benchmarks."""

from __future__ import annotations

import time
from collections.abc import Callable

from lieswarm.solvers import direct


def repeat_timed(solve: Callable[[], object], repeats: int, cold: bool = True) -> tuple[object, list[float]]:
    """The last result of ``solve()`` and its wall times over ``repeats`` calls; ``cold`` clears
    lieswarm's solver cache before each call, so that building is timed too."""
    times, result = [], None
    for _ in range(repeats):
        if cold:
            direct.clear_cache()
        started = time.perf_counter()
        result = solve()
        times.append(time.perf_counter() - started)
    return result, times
