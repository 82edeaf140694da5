"""lieswarm: optimal, collision-free motions for teams of agents on matrix Lie groups.

The names below load on first use (PEP 562), so that ``import lieswarm`` is quick and the
command line can take over Ctrl-C and SIGTERM (:mod:`lieswarm.runtime`) before CasADi,
SciPy and SymPy load.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: Each public name and the module it comes from.
_SOURCES = {
    "SE2": "lieswarm.groups",
    "SE3": "lieswarm.groups",
    "SO3": "lieswarm.groups",
    "CustomGroup": "lieswarm.groups",
    "MatrixLieAlgebra": "lieswarm.groups",
    "MatrixLieGroup": "lieswarm.groups",
    "Scenario": "lieswarm.io.scenario",
    "ScenarioError": "lieswarm.io.scenario",
    "SolverSettings": "lieswarm.io.scenario",
    "load_scenario": "lieswarm.io.scenario",
    "Agent": "lieswarm.model.agents",
    "Formation": "lieswarm.model.formation",
    "CollisionBarrier": "lieswarm.model.potentials",
    "PairPotential": "lieswarm.model.potentials",
    "AgentPotential": "lieswarm.model.potentials",
    "ObstacleBarrier": "lieswarm.model.potentials",
    "Obstacle": "lieswarm.model.obstacles",
    "FormationProblem": "lieswarm.model.problem",
    "ProblemError": "lieswarm.model.problem",
    "solve": "lieswarm.pipeline",
    "Certificate": "lieswarm.solution",
    "Solution": "lieswarm.solution",
    "SolveError": "lieswarm.solution",
    "Status": "lieswarm.solution",
    "Verification": "lieswarm.verify",
    "VerifyError": "lieswarm.verify",
    "verify_result": "lieswarm.verify",
}

__all__ = sorted(_SOURCES)


def __getattr__(name: str) -> Any:
    source = _SOURCES.get(name)
    if source is None:
        raise AttributeError(f"module 'lieswarm' has no attribute {name!r}")
    value = getattr(importlib.import_module(source), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_SOURCES})


if TYPE_CHECKING:
    from lieswarm.groups import SE2 as SE2
    from lieswarm.groups import SE3 as SE3
    from lieswarm.groups import SO3 as SO3
    from lieswarm.groups import CustomGroup as CustomGroup
    from lieswarm.groups import MatrixLieAlgebra as MatrixLieAlgebra
    from lieswarm.groups import MatrixLieGroup as MatrixLieGroup
    from lieswarm.io.scenario import Scenario as Scenario
    from lieswarm.io.scenario import ScenarioError as ScenarioError
    from lieswarm.io.scenario import SolverSettings as SolverSettings
    from lieswarm.io.scenario import load_scenario as load_scenario
    from lieswarm.model.agents import Agent as Agent
    from lieswarm.model.formation import Formation as Formation
    from lieswarm.model.obstacles import Obstacle as Obstacle
    from lieswarm.model.potentials import AgentPotential as AgentPotential
    from lieswarm.model.potentials import CollisionBarrier as CollisionBarrier
    from lieswarm.model.potentials import ObstacleBarrier as ObstacleBarrier
    from lieswarm.model.potentials import PairPotential as PairPotential
    from lieswarm.model.problem import FormationProblem as FormationProblem
    from lieswarm.model.problem import ProblemError as ProblemError
    from lieswarm.pipeline import solve as solve
    from lieswarm.solution import Certificate as Certificate
    from lieswarm.solution import Solution as Solution
    from lieswarm.solution import SolveError as SolveError
    from lieswarm.solution import Status as Status
    from lieswarm.verify import Verification as Verification
    from lieswarm.verify import VerifyError as VerifyError
    from lieswarm.verify import verify_result as verify_result
