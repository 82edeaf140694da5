"""Many solves at once on Dask (a local cluster of worker processes)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "solvers"))

from scenarios import free_unicycle, three_unicycles  # noqa: E402

from lieswarm.batch import solve_many  # noqa: E402
from lieswarm.solvers import direct  # noqa: E402


def test_solve_many_matches_solving_one_at_a_time():
    problems = [three_unicycles(), free_unicycle([2.0, 1.0, 0.0], 2.0), three_unicycles().with_horizon(12.0)]
    seen = []
    results = solve_many(problems, workers=2, method="direct", intervals=30, explore=0, progress=lambda done, total: seen.append((done, total)))
    assert [result.agent_names for result in results] == [problem.names for problem in problems]
    for problem, result in zip(problems, results, strict=True):
        assert result.converged
        alone = direct.solve(problem, intervals=30)
        assert result.cost == pytest.approx(alone.cost, rel=1e-9)
    assert seen[-1] == (3, 3)
