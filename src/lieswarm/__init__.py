"""lieswarm: optimal, collision-free motions for teams of agents on matrix Lie groups."""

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
from lieswarm.model.potentials import CollisionBarrier as CollisionBarrier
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

__version__ = "0.1.0"
