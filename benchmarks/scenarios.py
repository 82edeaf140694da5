"""Benchmark scenarios, built in code so that every benchmark uses the same definitions."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from lieswarm import Agent, Formation, FormationProblem
from lieswarm.groups import SE2
from lieswarm.io.scenario import load_scenario


def circle_swap(
    count: int, horizon: float = 10.0, safety_distance: float = 1.0, sigma: float = 1.0
) -> FormationProblem:
    """``count`` unicycles equally spaced on a circle of radius max(3, 0.6 count), facing the
    centre, each going to the antipodal point with the same heading (issue 3's benchmark)."""
    radius = max(3.0, 0.6 * count)
    group = SE2()
    agents = []
    for index in range(count):
        angle = 2 * np.pi * index / count
        heading = angle + np.pi
        start = np.array([radius * np.cos(angle), radius * np.sin(angle), heading])
        goal = np.array([-radius * np.cos(angle), -radius * np.sin(angle), heading])
        agents.append(Agent(f"a{index + 1}", group, start, goal, metric="trace", sigma=sigma))
    formation = Formation.complete([agent.name for agent in agents], safety_distance=safety_distance)
    return FormationProblem(agents, horizon, formation)


def three_unicycles() -> FormationProblem:
    from pathlib import Path

    return load_scenario(Path(__file__).resolve().parent.parent / "examples" / "three_unicycles.toml").problem


def repeat_timed(solve: Callable[[], object], repeats: int, cold: bool = True) -> tuple[object, list[float]]:
    """The last result of ``solve()`` and its wall times over ``repeats`` calls; ``cold`` clears
    lieswarm's solver cache before each call, so that building is timed too."""
    from lieswarm.solvers import direct

    times, result = [], None
    for _ in range(repeats):
        if cold:
            direct.clear_cache()
        started = time.perf_counter()
        result = solve()
        times.append(time.perf_counter() - started)
    return result, times
