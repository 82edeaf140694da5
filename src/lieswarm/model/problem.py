"""The multi-agent optimal control problem of theory §4, as a plain description."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import networkx as nx
import numpy as np

from lieswarm.model.agents import Agent
from lieswarm.model.formation import Formation
from lieswarm.model.obstacles import Obstacle
from lieswarm.model.potentials import AgentPotential, CollisionBarrier, PairPotential

__all__ = ["FormationProblem", "Interaction", "ObstacleTerm", "ProblemError", "ValidationIssue", "hamiltonian"]


#: The largest position coordinate and control scale (displacement / horizon) accepted: the
#: barrier's derivatives hold fourth powers of distances, so 1e50 keeps every term below 1e200,
#: far from float overflow (1.8e308).
LARGEST_SCALE = 1e50


@dataclass(frozen=True)
class ValidationIssue:
    """One problem with a problem description: the offending field and what was expected."""

    field: str
    message: str

    def __str__(self) -> str:
        return f"{self.field}: {self.message}"


class ProblemError(ValueError):
    """A problem description that cannot be solved; lists every :class:`ValidationIssue`."""

    def __init__(self, issues: Sequence[ValidationIssue]):
        self.issues = tuple(issues)
        super().__init__("; ".join(str(issue) for issue in self.issues))


def hamiltonian(kinetic, potential):
    """``H = sum_i C_i - V`` (theory §5-6) from the kinetic and potential energies (any backend)."""
    return kinetic - potential


@dataclass(frozen=True)
class Interaction:
    """A potential between agents ``first < second`` (indices into the problem's agents)."""

    first: int
    second: int
    potential: PairPotential

    @property
    def members(self) -> tuple[int, int]:
        """The agents it acts on, ``(first, second)``."""
        return (self.first, self.second)

    @property
    def length_scale(self) -> float:
        """The length of its margin's units (``φ`` is of order its square): the safety distance, or 1."""
        return float(getattr(self.potential, "safety_distance", 1.0) or 1.0)

    def value(self, matrices: Sequence, groups: Sequence, potential: PairPotential | None = None):
        """``V`` of the members' configurations ``matrices`` on their ``groups`` (member order, any backend),
        with ``potential`` in place of its own (e.g. one with symbolic parameters)."""
        return (self.potential if potential is None else potential).value(*matrices, *groups)

    def margin(self, matrices: Sequence, groups: Sequence, potential: PairPotential | None = None):
        """``φ`` (None for a smooth potential), as :meth:`value`."""
        return (self.potential if potential is None else potential).margin(*matrices, *groups)


@dataclass(frozen=True)
class ObstacleTerm:
    """A single-agent potential on agent ``agent`` from obstacle ``obstacle`` (indices into the problem's lists)."""

    agent: int
    obstacle: int
    potential: AgentPotential

    @property
    def members(self) -> tuple[int]:
        """The agent it acts on, ``(agent,)``."""
        return (self.agent,)

    @property
    def length_scale(self) -> float:
        """The length of its margin's units (``ψ`` is of order its square): the keep-out radius, or 1."""
        return float(getattr(self.potential, "radius", 1.0) or 1.0)

    def value(self, matrices: Sequence, groups: Sequence, potential: AgentPotential | None = None):
        """``V`` of the agent's configuration ``matrices[0]`` on ``groups[0]`` (any backend), with
        ``potential`` in place of its own."""
        return (self.potential if potential is None else potential).value(matrices[0], groups[0])

    def margin(self, matrices: Sequence, groups: Sequence, potential: AgentPotential | None = None):
        """``ψ`` (None for a smooth potential), as :meth:`value`."""
        return (self.potential if potential is None else potential).margin(matrices[0], groups[0])


class FormationProblem:
    """Agents, the formation graph and the horizon ``T``: minimise theory §4's ``J``.

    ``J = sum_i ∫ C_i(u_i) dt + ∫ sum_{(i,j) ∈ E, i<j} V_ij(g_i, g_j) + sum_{i,o} V_io(g_i) dt`` subject to
    ``ġ_i = g_i u_i`` with fixed ``g_i(0)`` and ``g_i(T)``.

    Parameters
    ----------
    agents
        The agents, in order. The order fixes ``i < j`` in the σ convention and the
        default priority of the prioritized mode (last agent first).
    horizon
        Final time ``T > 0``.
    formation
        Which pairs interact. Default: the complete graph with
        ``CollisionBarrier(safety_distance=1.0)`` and the paper's σ convention.
    obstacles
        Static obstacles (:class:`~lieswarm.model.obstacles.Obstacle`): single-agent potentials
        added to the running cost, ``V_io(g_i)`` for each agent ``i`` an obstacle acts on (theory §9).

    Notes
    -----
    Construction does not raise for an infeasible description; :meth:`validate` lists
    every issue it finds and :meth:`check` raises :class:`ProblemError` with all of them.
    Solvers call :meth:`check` first.
    """

    def __init__(
        self,
        agents: Sequence[Agent],
        horizon: float,
        formation: Formation | None = None,
        obstacles: Sequence[Obstacle] = (),
    ):
        self.agents: tuple[Agent, ...] = tuple(agents)
        for index, agent in enumerate(self.agents):
            if not isinstance(agent, Agent):
                raise ValueError(f"agents[{index}]: expected an Agent, got {type(agent).__name__}")
        try:
            self.horizon = float(horizon)
        except (TypeError, ValueError):
            raise ValueError(f"horizon: expected a positive number T, got {horizon!r}") from None
        if formation is not None and not isinstance(formation, Formation):
            raise ValueError(f"formation: expected a Formation (e.g. Formation.complete(names)), got {formation!r}")
        names = [agent.name for agent in self.agents]
        duplicates = sorted({name for name in names if names.count(name) > 1})
        if duplicates and formation is None:
            # The default complete graph cannot even be built on repeated names.
            first = names.index(duplicates[0])
            again = names.index(duplicates[0], first + 1)
            raise ValueError(f"agents[{again}].name: expected a unique name, {duplicates[0]!r} is also agents[{first}]")
        self.formation = formation if formation is not None else Formation.complete(names)
        self.obstacles: tuple[Obstacle, ...] = tuple(obstacles)
        for index, obstacle in enumerate(self.obstacles):
            if not isinstance(obstacle, Obstacle) or not isinstance(obstacle.potential, AgentPotential):
                raise ValueError(f"obstacles[{index}]: expected an Obstacle with an AgentPotential, got {obstacle!r}")
        self._index = {agent.name: index for index, agent in enumerate(self.agents)}

    # --- structure -----------------------------------------------------------------------
    @property
    def names(self) -> list[str]:
        return [agent.name for agent in self.agents]

    @property
    def size(self) -> int:
        return len(self.agents)

    def index(self, name: str) -> int:
        try:
            return self._index[name]
        except KeyError:
            raise KeyError(f"no agent named {name!r}; agents are {self.names}") from None

    @cached_property
    def interactions(self) -> tuple[Interaction, ...]:
        """Every (pair, potential) with ``first < second`` and σ resolved (paper convention)."""
        interactions = []
        for left, right, potentials in self.formation.edges():
            if left not in self._index or right not in self._index:
                continue
            first, second = sorted((self._index[left], self._index[right]))
            for potential in potentials:
                if isinstance(potential, CollisionBarrier) and potential.sigma is None:
                    potential = dataclasses.replace(potential, sigma=self.agents[second].sigma)
                interactions.append(Interaction(first, second, potential))
        interactions.sort(key=lambda item: (item.first, item.second))
        return tuple(interactions)

    def interactions_with(self, free) -> tuple[tuple[Interaction, ...], tuple[Interaction, ...]]:
        """The interactions that involve an agent of ``free``, and the barriers among them.

        Interactions between two agents outside ``free`` are constant when those agents follow
        given motions (the prioritized mode): they are not part of a solve of ``free``.
        """
        interactions = tuple(item for item in self.interactions if item.first in free or item.second in free)
        return interactions, tuple(item for item in interactions if item.potential.is_barrier)

    @cached_property
    def obstacle_terms(self) -> tuple[ObstacleTerm, ...]:
        """Every (agent, obstacle) the obstacle acts on, agent by agent, obstacles in file order."""
        return tuple(
            ObstacleTerm(agent, index, obstacle.potential)
            for agent in range(self.size)
            for index, obstacle in enumerate(self.obstacles)
            if obstacle.acts_on(self.agents[agent].name)
        )

    def obstacle_terms_with(self, free) -> tuple[tuple[ObstacleTerm, ...], tuple[ObstacleTerm, ...]]:
        """The obstacle terms of the agents in ``free``, and the barriers among them."""
        terms = tuple(item for item in self.obstacle_terms if item.agent in free)
        return terms, tuple(item for item in terms if item.potential.is_barrier)

    @property
    def potential_terms(self) -> tuple:
        """Every potential term: the :attr:`interactions`, then the :attr:`obstacle_terms`. Both
        kinds have ``members``, ``potential``, ``value(matrices, groups)`` and ``margin(...)``."""
        return self.interactions + self.obstacle_terms

    def potential_terms_with(self, free) -> tuple[tuple, tuple]:
        """:meth:`interactions_with` and :meth:`obstacle_terms_with` together: the terms that involve
        an agent of ``free`` (pairs first), and the barriers among them (pairs first)."""
        interactions, pair_barriers = self.interactions_with(free)
        terms, obstacle_barriers = self.obstacle_terms_with(free)
        return interactions + terms, pair_barriers + obstacle_barriers

    @property
    def obstacle_barriers(self) -> tuple[ObstacleTerm, ...]:
        return tuple(item for item in self.obstacle_terms if item.potential.is_barrier)

    def obstacle_label(self, term: ObstacleTerm) -> str:
        """The label ``"agent@obstacle"`` of an obstacle term in the outputs."""
        return f"{self.agents[term.agent].name}@{self.obstacles[term.obstacle].name}"

    def others(self, free) -> tuple[int, ...]:
        """The agents not in ``free``, in problem order (those that follow given motions)."""
        return tuple(index for index in range(self.size) if index not in free)

    def pair_label(self, first: int, second: int) -> str:
        """The label ``"name_i-name_j"`` of a pair in the outputs (summary.json, tables)."""
        return f"{self.agents[first].name}-{self.agents[second].name}"

    @property
    def pairs(self) -> list[tuple[int, int]]:
        """Distinct interacting pairs ``(i, j)``, ``i < j``."""
        return sorted({(item.first, item.second) for item in self.interactions})

    def has_distance(self, first: int, second: int) -> bool:
        """Whether agents ``first`` and ``second`` both have positions of one kind and dimension,
        so that their distance (and winding) means something. A smooth potential of the user's
        may couple other pairs (an SE(2) agent with an SO(3) pointing one): they have none."""
        group_i, group_j = self.agents[first].group, self.agents[second].group
        return bool(
            group_i.position_dimension
            and group_i.position_dimension == group_j.position_dimension
            and group_i.position_kind == group_j.position_kind
        )

    @property
    def distance_pairs(self) -> list[tuple[int, int]]:
        """The :attr:`pairs` that :meth:`has_distance`."""
        return [pair for pair in self.pairs if self.has_distance(*pair)]

    def independent_groups(self) -> list[list[int]]:
        """Agent indices in groups that do not interact with each other, in problem order.

        Each connected group of the interaction graph with at least two agents is a group; the
        agents without any interaction form one more. Their costs add up and their optima are
        independent, so they can be solved apart.
        """
        graph = nx.Graph()
        graph.add_nodes_from(range(self.size))
        graph.add_edges_from((item.first, item.second) for item in self.interactions)
        connected = sorted(sorted(group) for group in nx.connected_components(graph))
        groups = [group for group in connected if len(group) > 1]
        alone = sorted(group[0] for group in connected if len(group) == 1)
        return groups + ([alone] if alone else [])

    @property
    def barrier_interactions(self) -> tuple[Interaction, ...]:
        return tuple(item for item in self.interactions if item.potential.is_barrier)

    # --- the cost functional ----------------------------------------------------------------
    def potential_energy(self, configurations: Sequence, free=None) -> object:
        """``V(g) = sum over interactions of V_ij(g_i, g_j) + sum of V_io(g_i)`` for one configuration per agent.

        With ``free``, only the interactions that involve an agent of ``free``
        (:meth:`interactions_with`) and the obstacle terms of ``free``.
        """
        interactions = self.interactions if free is None else self.interactions_with(free)[0]
        terms = self.obstacle_terms if free is None else self.obstacle_terms_with(free)[0]
        total = 0
        for item in interactions:
            total = total + item.potential.value(
                configurations[item.first],
                configurations[item.second],
                self.agents[item.first].group,
                self.agents[item.second].group,
            )
        for term in terms:
            total = total + term.potential.value(configurations[term.agent], self.agents[term.agent].group)
        return total

    def kinetic_energy(self, controls: Sequence, free=None) -> object:
        """``sum_i C_i(u_i)`` for one control vector per agent (per agent of ``free``, in its order, with ``free``)."""
        agents = self.agents if free is None else [self.agents[index] for index in free]
        total = 0
        for agent, u in zip(agents, controls, strict=True):
            total = total + agent.energy(u)
        return total

    def running_cost(self, configurations: Sequence, controls: Sequence) -> object:
        """The integrand of ``J``: ``sum_i C_i(u_i) + V(g)``."""
        return self.kinetic_energy(controls) + self.potential_energy(configurations)

    def hamiltonian(self, configurations: Sequence, controls: Sequence) -> object:
        """``H = sum_i C_i(u_i) - V(g)`` on an extremal (theory §6), constant in time."""
        return hamiltonian(self.kinetic_energy(controls), self.potential_energy(configurations))

    def margins(self, configurations: Sequence, free=None) -> list:
        """``φ`` of every barrier interaction, in the order of :attr:`barrier_interactions`.

        With ``free``, only the barriers that involve an agent of ``free`` (:meth:`interactions_with`).
        """
        barriers = self.barrier_interactions if free is None else self.interactions_with(free)[1]
        return [
            item.potential.margin(
                configurations[item.first],
                configurations[item.second],
                self.agents[item.first].group,
                self.agents[item.second].group,
            )
            for item in barriers
        ]

    def obstacle_margins(self, configurations: Sequence, free=None) -> list:
        """``ψ`` of every obstacle barrier, in the order of :attr:`obstacle_barriers` (of ``free``'s, with ``free``)."""
        barriers = self.obstacle_barriers if free is None else self.obstacle_terms_with(free)[1]
        return [term.potential.margin(configurations[term.agent], self.agents[term.agent].group) for term in barriers]

    def separation(self, configurations: Sequence, first: int, second: int) -> float:
        """Distance between the positions of two agents (NumPy)."""
        p = np.asarray(self.agents[first].position(configurations[first]), dtype=float)
        q = np.asarray(self.agents[second].position(configurations[second]), dtype=float)
        return float(np.linalg.norm(p - q))

    # --- validation -----------------------------------------------------------------------------
    def validate(self) -> list[ValidationIssue]:
        """Every problem found with this description (empty when it can be solved)."""
        issues: list[ValidationIssue] = []
        if not self.agents:
            issues.append(ValidationIssue("agent", "expected at least one agent"))
        if not np.isfinite(self.horizon) or self.horizon <= 0:
            issues.append(ValidationIssue("horizon", f"expected a positive number T, got {self.horizon!r}"))
        seen: dict[str, int] = {}
        for index, agent in enumerate(self.agents):
            if agent.name in seen:
                issues.append(
                    ValidationIssue(
                        f"agent[{index}].name",
                        f"expected a unique name, {agent.name!r} is also agent[{seen[agent.name]}]",
                    )
                )
            else:
                seen[agent.name] = index
            for label, configuration in (("start", agent.start), ("goal", agent.goal)):
                pose = np.asarray(agent.group.to_pose(configuration), dtype=float)
                reason = agent.group.validate_pose(pose)
                if reason is None and not np.allclose(agent.group.from_pose(pose), configuration, atol=1e-6):
                    reason = f"expected an element of {agent.group.name}"
                if reason:
                    issues.append(ValidationIssue(f"agent[{index}].{label}", reason))
        for left, right, _ in self.formation.edges():
            for name in (left, right):
                if name not in self._index:
                    issues.append(
                        ValidationIssue(
                            f"formation.edge({left}, {right})",
                            f"names unknown agent {name!r}; agents are {self.names}",
                        )
                    )
        labels: dict[str, tuple[int, int]] = {}
        for pair in self.pairs:
            label = self.pair_label(*pair)
            if label in labels:
                other = labels[label]
                issues.append(
                    ValidationIssue(
                        f"agent[{pair[1]}].name",
                        f"expected names whose pair labels differ: the pairs ({self.agents[other[0]].name}, "
                        f"{self.agents[other[1]].name}) and ({self.agents[pair[0]].name}, {self.agents[pair[1]].name}) "
                        f"are both written {label!r} in the outputs; rename an agent",
                    )
                )
            else:
                labels[label] = pair
        for item in self.interactions:
            label = f"formation.edge({self.agents[item.first].name}, {self.agents[item.second].name})"
            for problem in item.potential.check():
                issues.append(ValidationIssue(label, problem))
            group_i, group_j = self.agents[item.first].group, self.agents[item.second].group
            if item.potential.is_barrier and (
                group_i.position_dimension == 0 or group_i.position_dimension != group_j.position_dimension
            ):
                issues.append(
                    ValidationIssue(
                        label,
                        f"a barrier needs positions of one dimension; {group_i.name} gives "
                        f"{group_i.position_dimension}, {group_j.name} gives {group_j.position_dimension}",
                    )
                )
            elif item.potential.is_barrier and group_i.position_kind != group_j.position_kind:
                issues.append(
                    ValidationIssue(
                        label,
                        f"a barrier needs positions of one kind; {group_i.name} gives a {group_i.position_kind} "
                        f"(pointing agents compare unit vectors), {group_j.name} gives a {group_j.position_kind}: "
                        "leave this pair out of the formation graph",
                    )
                )
        issues.extend(self._obstacle_issues())
        if not issues:
            issues.extend(self._scales())
        if not issues:
            issues.extend(self._boundary_feasibility())
        return issues

    def _obstacle_issues(self) -> list[ValidationIssue]:
        issues = []
        names: dict[str, int] = {}
        for index, obstacle in enumerate(self.obstacles):
            label = f"obstacle[{index}]"
            if obstacle.name in names:
                issues.append(
                    ValidationIssue(
                        f"{label}.name",
                        f"expected a unique name, {obstacle.name!r} is also obstacle[{names[obstacle.name]}]",
                    )
                )
            names.setdefault(obstacle.name, index)
            for name in obstacle.agents or ():
                if name not in self._index:
                    issues.append(
                        ValidationIssue(f"{label}.agents", f"names unknown agent {name!r}; agents are {self.names}")
                    )
            acted = [agent for agent in self.agents if obstacle.acts_on(agent.name)]
            checker = getattr(obstacle.potential, "check_for", None)
            groups = {agent.group.name: agent.group for agent in acted}
            problems = (
                sorted({problem for group in groups.values() for problem in checker(group)})
                if checker is not None and groups
                else obstacle.potential.check()
            )
            issues.extend(ValidationIssue(label, problem) for problem in problems)
            if obstacle.potential.is_barrier and any(agent.group.position_dimension == 0 for agent in acted):
                issues.append(
                    ValidationIssue(label, "a barrier needs agents with positions; name the agents it acts on")
                )
        return issues

    def _scales(self) -> list[ValidationIssue]:
        """Issues for numbers the solvers' arithmetic cannot carry: the barrier's derivatives hold
        fourth powers of distances and the Hessian squares of the controls, so positions and
        control scales (displacement / T) beyond :data:`LARGEST_SCALE` overflow to inf."""
        issues = []
        fastest = None
        for index, agent in enumerate(self.agents):
            for label, configuration in (("start", agent.start), ("goal", agent.goal)):
                extent = float(np.max(np.abs(configuration)))
                if not extent <= LARGEST_SCALE:
                    issues.append(
                        ValidationIssue(
                            f"agent[{index}].{label}",
                            f"expected coordinates of at most {LARGEST_SCALE:g} in size, got {extent:.3g}: rescale the units",
                        )
                    )
            if issues:
                continue
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                displacement = float(np.linalg.norm(agent.group.log(np.linalg.inv(agent.start) @ agent.goal)))
                speed = displacement / self.horizon
            if not speed <= LARGEST_SCALE and (fastest is None or not speed <= fastest[0]):
                fastest = (speed, agent.name, displacement)
        issues.extend(self._weights())
        if fastest is not None and not issues:
            speed, name, displacement = fastest
            issues.append(
                ValidationIssue(
                    "horizon",
                    f"expected a horizon long enough for {name!r} to move {displacement:.3g} with controls of "
                    f"at most {LARGEST_SCALE:g}, got T = {self.horizon:.3g} (controls of order {speed:.3g})",
                )
            )
        return issues

    def _weights(self) -> list[ValidationIssue]:
        """Issues for metric weights and barrier strengths beyond :data:`LARGEST_SCALE`: the cost
        multiplies them by squared controls (or divides by margins), which then overflow to inf,
        and every guess, every iterate and the answer with them."""
        issues = []
        for index, agent in enumerate(self.agents):
            weight = float(np.max(np.abs(agent.metric_matrix)))
            if not weight <= LARGEST_SCALE:
                issues.append(
                    ValidationIssue(
                        f"agent[{index}].metric",
                        f"expected weights of at most {LARGEST_SCALE:g}, got {weight:.3g}: rescale the units",
                    )
                )
        for item in self.interactions:
            sigma = getattr(item.potential, "sigma", None)
            if sigma is not None and not float(sigma) <= LARGEST_SCALE:
                label = f"formation.edge({self.agents[item.first].name}, {self.agents[item.second].name})"
                issues.append(
                    ValidationIssue(label, f"expected sigma of at most {LARGEST_SCALE:g}, got {float(sigma):.3g}")
                )
        for index, obstacle in enumerate(self.obstacles):
            sigma = getattr(obstacle.potential, "sigma", None)
            if sigma is not None and not float(sigma) <= LARGEST_SCALE:
                issues.append(
                    ValidationIssue(
                        f"obstacle[{index}].sigma",
                        f"expected sigma of at most {LARGEST_SCALE:g}, got {float(sigma):.3g}",
                    )
                )
        return issues

    def _boundary_feasibility(self) -> list[ValidationIssue]:
        issues = []
        for label, attribute in (("start", "start"), ("goal", "goal")):
            configurations = [getattr(agent, attribute) for agent in self.agents]
            for item, margin in zip(self.barrier_interactions, self.margins(configurations), strict=True):
                margin = float(margin)
                if not margin > 0:
                    first, second = self.agents[item.first], self.agents[item.second]
                    distance = self.separation(configurations, item.first, item.second)
                    safety = getattr(item.potential, "safety_distance", None)
                    detail = f", closer than the safety distance {safety:g}" if safety is not None else ""
                    issues.append(
                        ValidationIssue(
                            f"agent[{item.second}].{label}",
                            f"{first.name!r} and {second.name!r} are {distance:.6g} apart at the {label}"
                            f"{detail} (phi = {margin:.6g} <= 0): expected phi > 0",
                        )
                    )
            for term, margin in zip(self.obstacle_barriers, self.obstacle_margins(configurations), strict=True):
                margin = float(margin)
                if not margin > 0:
                    agent, obstacle = self.agents[term.agent], self.obstacles[term.obstacle]
                    clearance = term.potential.clearance(agent.position(configurations[term.agent]))
                    detail = f" (clearance {clearance:.6g})" if clearance is not None else ""
                    issues.append(
                        ValidationIssue(
                            f"agent[{term.agent}].{label}",
                            f"{agent.name!r} is inside obstacle {obstacle.name!r} at the {label}{detail}, "
                            f"psi = {margin:.6g} <= 0: expected psi > 0",
                        )
                    )
        return issues

    def check(self) -> None:
        """Raise :class:`ProblemError` listing every issue, if any."""
        issues = self.validate()
        if issues:
            raise ProblemError(issues)

    # --- derived problems ----------------------------------------------------------------------
    def with_agents(self, agents: Sequence[Agent]) -> FormationProblem:
        return FormationProblem(agents, self.horizon, self.formation, self.obstacles)

    def with_horizon(self, horizon: float) -> FormationProblem:
        return FormationProblem(self.agents, horizon, self.formation, self.obstacles)

    def with_obstacles(self, obstacles: Sequence[Obstacle]) -> FormationProblem:
        return FormationProblem(self.agents, self.horizon, self.formation, obstacles)

    def transformed(self, element: np.ndarray) -> FormationProblem:
        """Every start and goal, and every obstacle's centre, moved by the left action ``g ↦ element · g``."""
        agents = [agent.with_boundary(start=element @ agent.start, goal=element @ agent.goal) for agent in self.agents]
        group = self.agents[0].group if self.agents else None
        obstacles = [obstacle.transformed(group, element) for obstacle in self.obstacles] if group else []
        return FormationProblem(agents, self.horizon, self.formation, obstacles)

    def structure_key(self) -> tuple:
        """What a built solver depends on, apart from boundary values, T and parameters."""
        return (
            tuple(agent.structure_key() for agent in self.agents),
            tuple((item.first, item.second, item.potential.structure_key()) for item in self.interactions),
            tuple((term.agent, term.obstacle, term.potential.structure_key()) for term in self.obstacle_terms),
        )

    def parameter_vector(self) -> np.ndarray:
        """All potential parameters, in interaction order, then the obstacle terms'."""
        values = [item.potential.parameters() for item in self.interactions]
        values += [term.potential.parameters() for term in self.obstacle_terms]
        return np.concatenate(values) if values else np.zeros(0)

    def __repr__(self) -> str:
        obstacles = f", {len(self.obstacles)} obstacles" if self.obstacles else ""
        return (
            f"FormationProblem({self.size} agents, {len(self.pairs)} interacting pairs{obstacles}, T={self.horizon:g})"
        )
