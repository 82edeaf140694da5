"""SE(2) given only by its basis matrices (a :class:`CustomGroup`: expm, logm, generic structure
constants) solves to the built-in SE2's optimum, by both methods."""

from __future__ import annotations

import numpy as np
import pytest

from lieswarm import Agent, FormationProblem
from lieswarm.groups import SE2, CustomGroup
from lieswarm.solvers import direct, indirect
from lieswarm.testing import side_stepping_unicycles

# Both groups give the same NLP and the same BVP up to roundoff in exp/log (closed forms
# against scipy's expm/logm and a Padé form, ~1e-14); the solvers converge to the same point
# to their tolerances (IPOPT's 1e-10 on the KKT conditions, the BVP's 4e-7 on a shared mesh
# that is predicted alike), far below the 1e-9 the issue asks for.
SAME = 1e-9

CUSTOM_SE2 = CustomGroup(SE2().basis, name="custom-se2", default_actuated=SE2().default_actuated)


def on_custom_se2(problem: FormationProblem) -> FormationProblem:
    """``problem`` with every SE2 agent moved to :data:`CUSTOM_SE2` (poses are then matrices, flattened)."""
    se2 = SE2()
    agents = [
        Agent(
            agent.name,
            CUSTOM_SE2,
            se2.from_pose(agent.start_pose).ravel(),
            se2.from_pose(agent.goal_pose).ravel(),
            actuated=agent.actuated,
            metric=agent.metric,
            sigma=agent.sigma,
        )
        for agent in problem.agents
    ]
    return FormationProblem(agents, problem.horizon, problem.formation)


@pytest.fixture(scope="module")
def problems():
    builtin = side_stepping_unicycles(safety_distance=1.2)
    return builtin, on_custom_se2(builtin)


def assert_same_optimum(mine, theirs):
    assert mine.converged and theirs.converged, (mine.message, theirs.message)
    assert mine.cost == pytest.approx(theirs.cost, rel=SAME)
    # The BVP mesh is placed from residuals that agree to roundoff: its nodes move by ~1e-11.
    np.testing.assert_allclose(mine.times, theirs.times, rtol=0, atol=SAME)
    for custom, builtin in zip(mine.configurations, theirs.configurations, strict=True):
        np.testing.assert_allclose(custom, builtin, rtol=0, atol=SAME * max(1.0, np.abs(builtin).max()))


def test_a_direct_solve_on_custom_se2_reproduces_se2(problems):
    builtin, custom = problems
    assert_same_optimum(direct.solve(custom, intervals=40), direct.solve(builtin, intervals=40))


def test_an_indirect_solve_on_custom_se2_reproduces_se2(problems):
    builtin, custom = problems
    mine, theirs = indirect.solve(custom, intervals=40), indirect.solve(builtin, intervals=40)
    assert mine.certified and theirs.certified, (mine.message, theirs.message)
    assert_same_optimum(mine, theirs)
