"""The reduced necessary conditions (theory §5), for any group, actuation, metric and potential.

For every agent ``i``::

    ġ_i = g_i u_i,    μ̇_i = ad*_{u_i} μ_i + F_i,    u_i = M_i⁻¹ μ_i|𝔯,
    (F_i)_a = d/dε|₀ V(..., g_i exp(ε E_a), ...)

``F_i`` is :func:`~lieswarm.numerics.forces.left_trivialised_force` of the gradient that
algorithmic differentiation (CasADi) takes through the same potential code the direct solver
uses: ``F_i = R(g_i) ∇_{q_i} V`` with ``R[a, p] = <A_p, g_i E_a>``.

The boundary-value state is ``y = [q_1, μ_1, ..., q_N, μ_N, c]`` where ``q_i`` are the linear
coordinates of ``g_i`` (see :class:`~lieswarm.numerics.layout.StateLayout`) and ``c`` is the
running cost ``∫ (sum_i C_i + V)``, integrated alongside so that ``J = c(T)`` has the accuracy of
the collocation. The boundary conditions are ``q_i(0) = q(g_i,start)``,
``log(g_i,goal^{-1} g_i(T)) = 0`` (one equation per degree of freedom) and ``c(0) = 0``.

Where the Proposition's splitting holds, :meth:`EulerPoincare.splitting_rhs` gives the same
flow in the paper's ``(u, λ)`` variables (theory §5).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cached_property

import casadi
import numpy as np

from lieswarm.model.problem import FormationProblem, hamiltonian
from lieswarm.numerics.forces import coordinate_matrix, left_trivialised_force
from lieswarm.numerics.layout import StateLayout, matrices_of

__all__ = ["EulerPoincare"]


class EulerPoincare:
    """The Euler–Poincaré boundary-value problem of a (sub)problem, as CasADi functions.

    Parameters
    ----------
    problem
        The problem.
    free
        Agents whose conditions are solved (default: all). The others are given trajectories:
        their coordinates enter as a time-dependent parameter (the prioritized mode), and only
        interactions with a free agent count. The obstacles' potentials of the free agents enter
        ``V`` beside the pairs' (theory §9), and so their forces enter ``F_i`` through the same
        formula.
    """

    def __init__(self, problem: FormationProblem, free: Sequence[int] | None = None):
        self.problem = problem
        self.free = tuple(range(problem.size)) if free is None else tuple(free)
        self.fixed = problem.others(self.free)
        self.layout = StateLayout(problem, self.free)
        self.fixed_layout = StateLayout(problem, self.fixed)
        self.interactions = problem.interactions_with(self.free)[0]
        #: The potential terms with a free agent, and their barriers: the pairs', then the
        #: obstacles' (the rows of :meth:`evaluate`'s margins in this order).
        self.terms, self.barriers = problem.potential_terms_with(self.free)
        self.obstacle_rows = [row for row, item in enumerate(self.barriers) if len(item.members) == 1]
        self.state_slices: list[slice] = []
        self.costate_slices: list[slice] = []
        offset = 0
        for agent in self.layout.agents:
            size = agent.group.coordinate_basis.shape[0]
            self.state_slices.append(slice(offset, offset + size))
            offset += size
            self.costate_slices.append(slice(offset, offset + agent.group.dimension))
            offset += agent.group.dimension
        self.cost_index = offset
        self.size = offset + 1
        self.n_fixed = self.fixed_layout.state_size
        self._build()

    # --- symbolic construction -----------------------------------------------------------------
    def _as_layout_state(self, position: int, coordinates):
        # StateLayout.matrix reads its own slice of a stacked vector: build that vector.
        stacked = casadi.SX.zeros(self.layout.state_size)
        stacked[self.layout.state_slices[position]] = coordinates
        return stacked

    def potential(self, configurations):
        """``V`` of the interactions with a free agent and of its obstacles, for one configuration per
        agent of the problem."""
        return self.problem.potential_energy(configurations, self.free)

    def _build(self) -> None:
        """The flow's CasADi functions: right-hand side, its Jacobian, H, controls, forces, ∂V/∂t."""
        y = casadi.SX.sym("y", self.size)
        fixed = casadi.SX.sym("fixed", self.n_fixed)
        configurations: list = [None] * self.problem.size
        coordinate_symbols = []
        for position, index in enumerate(self.free):
            coordinates = y[self.state_slices[position]]
            coordinate_symbols.append(coordinates)
            configurations[index] = self.layout.matrix(position, self._as_layout_state(position, coordinates))
        for position, matrix in enumerate(self.fixed_layout.matrices(fixed)):
            configurations[self.fixed[position]] = matrix
        potential = self.potential(configurations)
        margins = self.problem.margins(configurations, self.free) + self.problem.obstacle_margins(
            configurations, self.free
        )
        derivative = []
        kinetic = 0
        controls = []
        forces = []
        for position, index in enumerate(self.free):
            agent = self.problem.agents[index]
            group = agent.group
            g = configurations[index]
            mu = y[self.costate_slices[position]]
            actuated = list(agent.actuated)
            u = casadi.solve(casadi.DM(agent.metric_matrix), casadi.vertcat(*[mu[a] for a in actuated]))
            xi = agent.algebra_element(u)
            controls.append(u)
            kinetic = kinetic + agent.energy(u)
            # ġ = g û  ⇒  q̇ = q(g û) - q(0): coordinates are linear in g - I.
            g_dot = casadi.mtimes(g, group.hat(xi))
            q_dot = casadi.mtimes(casadi.DM(coordinate_matrix(group)), casadi.vec(g_dot.T))
            force = left_trivialised_force(casadi.gradient(potential, coordinate_symbols[position]), g, group)
            forces.append(force)
            mu_dot = group.algebra.ad_star(xi, mu) + force
            derivative += [q_dot, mu_dot]
        running_cost = kinetic + potential
        derivative.append(running_cost)
        rhs = casadi.vertcat(*derivative)
        margin_vector = casadi.vertcat(*margins) if margins else casadi.SX(0, 1)
        self.rhs_function = casadi.Function(
            "ep_rhs", [y, fixed], [rhs, margin_vector], ["y", "fixed"], ["ydot", "margin"]
        )
        self.jacobian_function = casadi.Function(
            "ep_jac", [y, fixed], [casadi.jacobian(rhs, y)], ["y", "fixed"], ["jac"]
        )
        pattern = self.jacobian_function.sparsity_out(0)
        self._jacobian_pattern = tuple(np.array(part, dtype=int) for part in pattern.get_triplet())
        self.hamiltonian_function = casadi.Function(
            "ep_hamiltonian",
            [y, fixed],
            [hamiltonian(kinetic, potential), kinetic, potential],
            ["y", "fixed"],
            ["H", "kinetic", "V"],
        )
        self.controls_function = casadi.Function("ep_controls", [y], [casadi.vertcat(*controls)], ["y"], ["u"])
        # u = M⁻¹ μ|𝔯 is linear in y: its matrix, taken once from the same expression, turns
        # every later evaluation into one matrix product.
        controls_jacobian = casadi.jacobian(casadi.vertcat(*controls), y)
        self._controls_matrix = (
            None if casadi.depends_on(controls_jacobian, y) else np.array(casadi.DM(casadi.evalf(controls_jacobian)))
        )
        self.forces_function = casadi.Function(
            "ep_forces", [y, fixed], [casadi.vertcat(*forces)], ["y", "fixed"], ["F"]
        )
        # ∂V/∂t through the given agents' motion: H = sum C - V then obeys dH/dt = -∂V/∂t.
        fixed_rate = casadi.SX.sym("fixed_rate", self.n_fixed)
        explicit = casadi.dot(casadi.gradient(potential, fixed), fixed_rate) if self.n_fixed else casadi.SX(0)
        self.potential_rate_function = casadi.Function(
            "ep_potential_rate", [y, fixed, fixed_rate], [explicit], ["y", "fixed", "fixed_rate"], ["dVdt"]
        )
        self._build_boundary()
        self._maps: dict[tuple[str, int], casadi.Function] = {}

    def _build_boundary(self) -> None:
        """``bc_function``: the boundary residual ``(ya, yb, start, goal)`` and its Jacobians."""
        ya = casadi.SX.sym("ya", self.size)
        yb = casadi.SX.sym("yb", self.size)
        start = casadi.SX.sym("start", self.layout.state_size)
        goal = casadi.SX.sym("goal", self.layout.state_size)
        residual = []
        for position, index in enumerate(self.free):
            group = self.problem.agents[index].group
            residual.append(ya[self.state_slices[position]] - start[self.layout.state_slices[position]])
        for position, index in enumerate(self.free):
            agent = self.problem.agents[index]
            group = agent.group
            g_end = self.layout.matrix(position, self._as_layout_state(position, yb[self.state_slices[position]]))
            g_goal = self.layout.matrix(position, goal)
            error = group.log(group.between(g_goal, g_end))
            if agent.bracket_generating:
                residual.append(error)
            else:
                # The motion stays in g(0)·exp(𝔥), 𝔥 the algebra the actuated directions
                # generate: the goal error has r = dim 𝔥 independent rows, B log(...) = 0. The
                # costate's part off 𝔥, C μ, drives nothing (⟨μ, [u, η]⟩ for u, η ∈ 𝔥 only
                # involves μ on 𝔥), so its other n - r rows fix that gauge: C μ(0) = 0.
                inside = agent.reachable_directions
                outside = np.linalg.svd(inside, full_matrices=True)[2][inside.shape[0] :]
                residual.append(casadi.mtimes(casadi.DM(inside), error))
                residual.append(casadi.mtimes(casadi.DM(outside), ya[self.costate_slices[position]]))
        residual.append(ya[self.cost_index])
        residual = casadi.vertcat(*residual)
        self.bc_function = casadi.Function(
            "ep_bc",
            [ya, yb, start, goal],
            [residual, casadi.jacobian(residual, ya), casadi.jacobian(residual, yb)],
            ["ya", "yb", "start", "goal"],
            ["residual", "d_ya", "d_yb"],
        )

    # --- numeric evaluation on many points ---------------------------------------------------------
    def _mapped(self, name: str, function: casadi.Function, count: int) -> casadi.Function:
        key = (name, count)
        if key not in self._maps:
            if len(self._maps) > 64:
                self._maps.clear()
            self._maps[key] = function.map(count, "serial")
        return self._maps[key]

    def evaluate(self, y: np.ndarray, fixed: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``ẏ`` ``(n, m)`` and margins ``(n_barrier, m)`` (``φ`` of the pairs, then ``ψ`` of the
        obstacles: :attr:`barriers`) at ``m`` points ``y`` ``(n, m)``."""
        count = y.shape[1]
        fixed = np.zeros((self.n_fixed, count)) if fixed is None else fixed
        derivative, margins = self._mapped("rhs", self.rhs_function, count)(y, fixed)
        return np.asarray(derivative), np.asarray(margins).reshape(len(self.barriers), count)

    def jacobian(self, y: np.ndarray, fixed: np.ndarray | None = None) -> np.ndarray:
        """``∂ẏ/∂y`` as ``(n, n, m)``, the layout ``solve_bvp`` expects."""
        count = y.shape[1]
        fixed = np.zeros((self.n_fixed, count)) if fixed is None else fixed
        stacked = self._mapped("jac", self.jacobian_function, count)(y, fixed)
        # The mapped output repeats one sparsity pattern block after block: scatter its
        # nonzeros (much cheaper than densifying the whole stacked matrix).
        rows, columns = self._jacobian_pattern
        values = np.array(stacked.nonzeros()).reshape(count, rows.size)
        result = np.zeros((self.size, self.size, count))
        result[rows, columns, :] = values.T
        return result

    def hamiltonian(self, y: np.ndarray, fixed: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``H = sum C - V``, ``sum C`` and ``V`` at ``m`` points."""
        count = y.shape[1]
        fixed = np.zeros((self.n_fixed, count)) if fixed is None else fixed
        values = self._mapped("hamiltonian", self.hamiltonian_function, count)(y, fixed)
        return tuple(np.asarray(value).ravel() for value in values)

    def potential_rate(self, y: np.ndarray, fixed: np.ndarray, fixed_rate: np.ndarray) -> np.ndarray:
        """``∂V/∂t`` at ``m`` points: the change of V through the given agents' motion alone."""
        count = y.shape[1]
        return np.asarray(self._mapped("rate", self.potential_rate_function, count)(y, fixed, fixed_rate)).ravel()

    def controls(self, y: np.ndarray) -> list[np.ndarray]:
        """Per free agent, controls ``(m_points, m_i)``."""
        if self._controls_matrix is not None:
            stacked = self._controls_matrix @ y
        else:
            stacked = np.asarray(self._mapped("controls", self.controls_function, y.shape[1])(y))
        result, offset = [], 0
        for agent in self.layout.agents:
            result.append(stacked[offset : offset + agent.control_dimension].T)
            offset += agent.control_dimension
        return result

    def boundary(self, ya: np.ndarray, yb: np.ndarray, problem: FormationProblem | None = None):
        """Residual and its Jacobians with respect to ``y(0)`` and ``y(T)``."""
        problem = problem or self.problem
        start = self.layout.stack_states([problem.agents[index].start for index in self.free])
        goal = self.layout.stack_states([problem.agents[index].goal for index in self.free])
        residual, d_ya, d_yb = self.bc_function(ya, yb, start, goal)
        return np.asarray(residual).ravel(), np.asarray(d_ya), np.asarray(d_yb)

    # --- conversions -----------------------------------------------------------------------------------
    def stack(
        self, configurations: Sequence[np.ndarray], costates: Sequence[np.ndarray], cost: np.ndarray
    ) -> np.ndarray:
        """``y`` ``(n, m)`` from per-agent configurations ``(m, N, N)``, costates ``(m, n_i)`` and ``c``."""
        count = cost.shape[0]
        y = np.zeros((self.size, count))
        states = self.layout.stack_paths(configurations)
        for position in range(len(self.free)):
            y[self.state_slices[position]] = states[:, self.layout.state_slices[position]].T
            y[self.costate_slices[position]] = np.asarray(costates[position]).T
        y[self.cost_index] = cost
        return y

    def configurations(self, y: np.ndarray) -> list[np.ndarray]:
        """Per free agent, matrices ``(m, N, N)`` from ``y`` ``(n, m)``."""
        result = []
        for position, agent in enumerate(self.layout.agents):
            result.append(matrices_of(agent.group, y[self.state_slices[position]].T))
        return result

    def fixed_layout_matrices(self, fixed: np.ndarray) -> list[np.ndarray]:
        """Per fixed agent, matrices ``(m, N, N)`` from their coordinates ``(n_fixed, m)``."""
        result = []
        for position, agent in enumerate(self.fixed_layout.agents):
            result.append(matrices_of(agent.group, fixed[self.fixed_layout.state_slices[position]].T))
        return result

    def costates(self, y: np.ndarray) -> list[np.ndarray]:
        return [y[part].T for part in self.costate_slices]

    @cached_property
    def splitting_holds(self) -> bool:
        return all(agent.splitting.holds for agent in self.layout.agents)

    def splitting_rhs(self) -> casadi.Function:
        """The same flow in the paper's variables ``[q_i, u_i, λ_i]`` (theory §5, splitting form).

        ``M u̇ = (ad*_u λ)|𝔯 + F|𝔯``, ``λ̇ = (ad*_u M u)|𝔰 + F|𝔰``. Raises ``ValueError`` when the
        splitting does not hold for some agent.
        """
        if not self.splitting_holds:
            failing = [agent.name for agent in self.layout.agents if not agent.splitting.holds]
            raise ValueError(f"the Proposition's splitting does not hold for agents {failing}")
        z = casadi.SX.sym("z", self.size)
        fixed = casadi.SX.sym("fixed", self.n_fixed)
        # Map (q, u, λ) to (q, μ) and reuse the general right-hand side for F and ġ.
        mu_state = casadi.SX(z)
        pieces = []
        for position, index in enumerate(self.free):
            agent = self.problem.agents[index]
            actuated = list(agent.actuated)
            unactuated = [a for a in range(agent.group.dimension) if a not in actuated]
            block = z[self.costate_slices[position]]
            u = block[: len(actuated)]
            lam = block[len(actuated) :]
            mu = casadi.SX.zeros(agent.group.dimension)
            momentum = casadi.mtimes(casadi.DM(agent.metric_matrix), u)
            for k, a in enumerate(actuated):
                mu[a] = momentum[k]
            for k, a in enumerate(unactuated):
                mu[a] = lam[k]
            mu_state[self.costate_slices[position]] = mu
            pieces.append((agent, actuated, unactuated, u, lam, momentum))
        general, _ = self.rhs_function(mu_state, fixed)
        forces = self.forces_function(mu_state, fixed)
        derivative = casadi.SX(general)
        offset = 0
        for position, (agent, actuated, unactuated, u, lam, momentum) in enumerate(pieces):
            algebra = agent.group.algebra
            xi = agent.algebra_element(u)
            force = forces[offset : offset + agent.group.dimension]
            offset += agent.group.dimension
            lam_full = casadi.SX.zeros(agent.group.dimension)
            for k, a in enumerate(unactuated):
                lam_full[a] = lam[k]
            momentum_full = casadi.SX.zeros(agent.group.dimension)
            for k, a in enumerate(actuated):
                momentum_full[a] = momentum[k]
            ad_lam = algebra.ad_star(xi, lam_full)
            ad_momentum = algebra.ad_star(xi, momentum_full)
            u_dot = casadi.solve(
                casadi.DM(agent.metric_matrix), casadi.vertcat(*[ad_lam[a] + force[a] for a in actuated])
            )
            lam_dot = casadi.vertcat(*[ad_momentum[a] + force[a] for a in unactuated])
            derivative[self.costate_slices[position]] = casadi.vertcat(u_dot, lam_dot)
        return casadi.Function("ep_splitting_rhs", [z, fixed], [derivative], ["z", "fixed"], ["zdot"])

    def to_splitting_state(self, y: np.ndarray) -> np.ndarray:
        """``[q, μ] -> [q, u, λ]`` for every free agent (points as columns)."""
        z = np.array(y, dtype=float, copy=True)
        for position, agent in enumerate(self.layout.agents):
            actuated = list(agent.actuated)
            unactuated = [a for a in range(agent.group.dimension) if a not in actuated]
            mu = y[self.costate_slices[position]]
            u = np.linalg.solve(agent.metric_matrix, mu[actuated])
            z[self.costate_slices[position]] = np.vstack([u, mu[unactuated]])
        return z
