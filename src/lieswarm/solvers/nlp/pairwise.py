"""The direct transcription with pair terms mapped over (pair, knot) entries.

Same discrete problem as :class:`~lieswarm.solvers.nlp.transcription.DirectTranscription`; what changes is
how the pair potentials enter the NLP. Instead of one stage function holding every pair, a
small function of the two agents' coordinates is mapped over all ``(pair, knot)`` entries:

* the cost and its gradient include **every** entry (exact);
* the Lagrangian Hessian includes the entries of ``selection`` (default: all, exact);
* the inequalities ``φ ≥ ε`` are rows for the entries of ``row_selection`` (default: all).

With every entry selected this is the same NLP as the stage-structured transcription. For
teams of more than 12 agents the solve puts the inequality rows only on the
pair-knots where two agents come within a few safety distances: the barrier itself (+∞
outside φ > 0) already keeps every iterate in the domain, the inequality is a safeguard where
it can bind, and with a complete formation graph the N(N−1)/2 rows per knot would otherwise
dominate the KKT system. :func:`lieswarm.solvers.direct.solve_subset` checks after
convergence that no unconstrained pair came close, and re-solves with its rows if one did.

Teams of more than :data:`~lieswarm.solvers.policies.EXACT_HESSIAN_AGENTS` agents also select the
Hessian's entries: the collision barriers' pair-knots within a few safety distances in the
starting trajectory or on the geodesics, and every knot of other pair potentials
(:func:`lieswarm.solvers.policies.hessian_entries`). Cost and gradient keep every
entry, so a converged point is a KKT point of the full NLP; only the Newton steps on the way
leave out far pairs' curvature, which is of order σ/r⁴ (the far pair blocks would otherwise
couple every agent with every other at every knot in the KKT system that MUMPS factorises).
The geodesics count besides the starting trajectory because a guess can keep agents on a ring
where the optimum crowds them at the centre.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import casadi
import numpy as np
import scipy.sparse

from lieswarm.model.problem import FormationProblem
from lieswarm.solvers.nlp.settings import IPOPT, NlpSettings, build_nlp
from lieswarm.solvers.nlp.transcription import (
    Transcription,
    Triplets,
    dynamics,
    goal_residual,
    knot_force_function,
    shared_stages,
    triplets,
)

__all__ = ["PairwiseTranscription"]


class PairwiseTranscription(Transcription):
    """The direct NLP with mapped pair terms (module docstring), for IPOPT.

    Parameters
    ----------
    problem, intervals, free
        As for :class:`~lieswarm.solvers.nlp.transcription.Transcription`.
    settings
        IPOPT's settings (:class:`~lieswarm.solvers.nlp.settings.NlpSettings`).
    selection
        The ``(interaction, knot)`` entries in the Lagrangian Hessian (default: all).
    row_selection
        The entries that get a row ``φ ≥ ε`` (default: all barrier entries at knots 1..K).
    """

    def __init__(
        self,
        problem: FormationProblem,
        intervals: int,
        *,
        settings: NlpSettings,
        free: Sequence[int] | None = None,
        selection: Iterable[tuple[int, int]] | None = None,
        row_selection: Iterable[tuple[int, int]] | None = None,
    ):
        started = time.perf_counter()
        super().__init__(problem, intervals, tolerance=settings.tolerance, free=free)
        K, nx = intervals, self.nx
        self.solver_name = IPOPT
        self.selection = None if selection is None else frozenset(selection)
        self.row_selection = None if row_selection is None else frozenset(row_selection)

        # K-independent (h is a parameter): shared by the transcriptions of every grid.
        stage_key = ("pairwise", problem.structure_key(), self.free, self.global_parameter_count)
        stage, terminal, self.force_function = shared_stages(stage_key, lambda: self._stage_functions(problem))[
            "functions"
        ]
        self.residual_size = int(terminal.size1_out(1))
        self._entries = self._pair_entries(problem)
        self.margin_row_count = int(sum(kind["rows"].size for kind in self._entries))
        self.constraint_count = K * nx + self.residual_size + self.margin_row_count

        w = casadi.MX.sym("w", self.variable_count)
        p = casadi.MX.sym("p", self.parameter_count)
        lam_f = casadi.MX.sym("lam_f")
        lam_g = casadi.MX.sym("lam_g", self.constraint_count)
        f, g, grad_f, jac_g, hess_lag = self._assemble(stage, terminal, w, p, lam_f, lam_g)
        options = self.nlp_options()
        options["grad_f"] = casadi.Function(
            "grad_f", [w, p], [casadi.densify(f), casadi.densify(grad_f)], ["x", "p"], ["f", "grad_f"]
        )
        options["jac_g"] = casadi.Function("jac_g", [w, p], [casadi.densify(g), jac_g], ["x", "p"], ["g", "jac_g"])
        options["hess_lag"] = casadi.Function(
            "hess_lag", [w, p, lam_f, lam_g], [hess_lag], ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"]
        )
        options[IPOPT] = settings.options_for(IPOPT)
        self.nlp = build_nlp(
            "lieswarm_direct_pairwise", IPOPT, {"x": w, "p": p, "f": f, "g": g}, options, settings.solver_options
        )
        self.build_time = time.perf_counter() - started

    # --- pieces ------------------------------------------------------------------------------
    def _stage_functions(self, problem):
        """The stage function ``(z, p, fixed) -> (x_next, kinetic cost)``, the terminal one
        ``(x_K, p, fixed) -> (0, residual)`` and the knot forces (the full potential, all pairs)."""
        layout = self.layout
        z, x, u, p, fixed_state = self.symbols()
        h = p[0]
        free_configurations = layout.matrices(x)
        x_next, kinetic = dynamics(layout, free_configurations, u, h)
        stage = casadi.Function("stage", [z, p, fixed_state], [x_next, h * kinetic])
        residual = goal_residual(layout, free_configurations, p[1 : 1 + self.nx])
        terminal = casadi.Function("terminal", [x, p, fixed_state], [casadi.SX(0), residual])
        configurations = self.configurations_of(problem, free_configurations, fixed_state)
        total = 0
        for item, potential in zip(self.terms, self.substituted_potentials(p), strict=True):
            matrices = [configurations[index] for index in item.members]
            total = total + item.value(matrices, [problem.agents[index].group for index in item.members], potential)
        force_function = knot_force_function(layout, x, p, fixed_state, free_configurations, total)
        return stage, terminal, force_function

    def _variable_indices(self, agent_index: int) -> np.ndarray:
        """Indices in ``w`` of an agent's coordinates at every knot, ``(K+1, size)``."""
        part = self.layout.state_slices[self.free.index(agent_index)]
        knots = np.arange(self.intervals + 1)
        return knots[:, None] * self.nz + np.arange(part.start, part.stop)[None, :]

    def _fixed_indices(self, agent_index: int) -> np.ndarray:
        """Indices in ``p`` of a fixed agent's coordinates at every knot, ``(K+1, size)``."""
        part = self.fixed_layout.state_slices[self.fixed.index(agent_index)]
        knots = np.arange(self.intervals + 1)
        return self.global_parameter_count + knots[:, None] * self.n_fixed + np.arange(part.start, part.stop)[None, :]

    def _pair_entries(self, problem):
        """Group the (term, knot) entries by kind (same formula and free pattern).

        The terms are the pairs, then the obstacle terms (one agent each), numbered in that order;
        the selections name pair entries only: every obstacle entry is in the Hessian and gets
        its row (one agent's term, so few and cheap).

        Each kind holds its entries as arrays, interaction after interaction and knot after
        knot: ``variables`` ``(count, width)`` (indices in ``w``), ``others`` (indices in ``p``
        of fixed agents' coordinates), ``parameters``, ``weight``, ``hessian`` (whether the
        entry's block is in the Hessian), ``knot``, ``barrier`` and ``floor`` (-1 without a
        barrier), and ``rows``: the positions of the entries that get a φ row.
        """
        K = self.intervals
        knots = np.arange(K + 1)
        weights = np.where((knots == 0) | (knots == K), 0.5, 1.0)
        kinds: dict[tuple, dict] = {}
        parameter_offset = 1 + self.nx
        floor_offset = 1 + self.nx + self.n_potential_parameters
        barrier_number = {id(item): number for number, item in enumerate(self.all_barriers)}

        def knots_in(selection, number):
            if selection is None:
                return np.ones(K + 1, dtype=bool)
            chosen = np.zeros(K + 1, dtype=bool)
            chosen[[k for k in range(K + 1) if (number, k) in selection]] = True
            return chosen

        for number, item in enumerate(self.terms):
            count = len(item.potential.parameter_fields)
            parameters = np.arange(parameter_offset, parameter_offset + count)
            parameter_offset += count
            free = tuple(index in self.free for index in item.members)
            groups = tuple(problem.agents[index].group for index in item.members)
            key = (item.potential.structure_key(), free, groups)
            if key not in kinds:
                kinds[key] = {"item": item, "groups": groups, "free": free, "parts": []}
            variables, others = [], []
            for agent_index, is_free in zip(item.members, free, strict=True):
                if is_free:
                    variables.append(self._variable_indices(agent_index))
                else:
                    others.append(self._fixed_indices(agent_index))
            barrier = barrier_number.get(id(item))
            is_pair = len(item.members) == 2
            rows = (
                knots_in(self.row_selection if is_pair else None, number) & (knots >= 1)
                if barrier is not None
                else np.zeros(K + 1, dtype=bool)
            )
            kinds[key]["parts"].append(
                {
                    "variables": np.concatenate(variables, axis=1),
                    "others": np.concatenate(others, axis=1) if others else np.zeros((K + 1, 0), dtype=int),
                    "parameters": np.tile(parameters, (K + 1, 1)),
                    "weight": weights,
                    "hessian": knots_in(self.selection if is_pair else None, number),
                    "knot": knots,
                    "barrier": np.full(K + 1, -1 if barrier is None else barrier),
                    "floor": np.full(K + 1, -1 if barrier is None else floor_offset + barrier),
                    # φ ≥ ε rows at the free knots 1..K, for the selected entries.
                    "row": rows,
                }
            )
        result = []
        for kind in kinds.values():
            parts = kind.pop("parts")
            for name in parts[0]:
                kind[name] = np.concatenate([part[name] for part in parts], axis=0)
            kind["rows"] = np.flatnonzero(kind.pop("row"))
            result.append(kind)
        return result

    def _pair_functions(self, kind):
        item, groups, free = kind["item"], kind["groups"], kind["free"]
        all_sizes = [group.coordinate_basis.shape[0] for group in groups]
        sizes = [size for size, is_free in zip(all_sizes, free, strict=True) if is_free]
        other_sizes = [size for size, is_free in zip(all_sizes, free, strict=True) if not is_free]
        variables = casadi.SX.sym("v", sum(sizes))
        others = casadi.SX.sym("o", sum(other_sizes))
        parameters = casadi.SX.sym("k", len(item.potential.parameter_fields))
        weight = casadi.SX.sym("w")
        h = casadi.SX.sym("h")
        lam_f = casadi.SX.sym("lam_f")
        nu = casadi.SX.sym("nu")
        floor = casadi.SX.sym("floor")
        pieces, cursor, other_cursor = [], 0, 0
        for group, size, is_free in zip(groups, all_sizes, free, strict=True):
            if is_free:
                coordinates = variables[cursor : cursor + size]
                cursor += size
            else:
                coordinates = others[other_cursor : other_cursor + size]
                other_cursor += size
            basis = group.coordinate_basis
            matrix = casadi.DM.eye(group.matrix_size) + sum(
                (coordinates[p] * casadi.DM(basis[p]) for p in range(size)),
                casadi.SX.zeros(group.matrix_size, group.matrix_size),
            )
            pieces.append(matrix)
        potential = item.potential.substitute([parameters[k] for k in range(parameters.numel())])
        value = item.value(pieces, groups, potential)
        margin = item.margin(pieces, groups, potential) if item.potential.is_barrier else None
        if margin is not None:
            value = casadi.if_else(margin > 0, value, np.inf)
        cost = weight * h * value
        inputs = [variables, others, parameters, weight, h]
        functions = {
            "cost": casadi.Function("pair_cost", inputs, [cost, casadi.gradient(cost, variables)]),
        }
        lagrangian = lam_f * cost
        if margin is not None:
            functions["margin"] = casadi.Function(
                "pair_margin", [*inputs, floor], [margin - floor, casadi.gradient(margin, variables).T]
            )
            lagrangian = lagrangian + nu * margin
        hessian = casadi.hessian(lagrangian, variables)[0]
        # Keep the structural sparsity: pairs couple only through the position coordinates.
        functions["hessian"] = casadi.Function("pair_hessian", [*inputs, lam_f, nu], [hessian])
        return functions, sum(sizes)

    def _assemble(self, stage, terminal, w, p, lam_f, lam_g):
        """``f``, ``g`` and IPOPT's ``grad_f``, ``jac_g`` and ``hess_lag`` as MX of ``w``, ``p``,
        ``lam_f`` and ``lam_g``: the mapped stages (dynamics, kinetic energy, goal residual)
        plus the pair entries, kind by kind."""
        K, nx, nr = self.intervals, self.nx, self.residual_size
        Z, state_last = self.split(w)
        pg, fixed_head, fixed_last = self.split_parameters(p)
        knots = (Z, state_last, pg, fixed_head, fixed_last)
        derivatives = self._stage_derivatives(stage, terminal)
        predicted, kinetic_costs = stage.map(K, "serial")(Z, pg, fixed_head)
        _, residual = terminal(state_last, pg, fixed_last)
        gaps = casadi.horzcat(Z[:nx, 1:], state_last) - predicted

        terms = _PairTerms(costs=[casadi.sum2(kinetic_costs)])
        source = casadi.vertcat(w, p)
        h = p[0]
        row = K * nx + nr
        for kind in self._entries:
            row = self._add_kind(kind, source, h, lam_f, lam_g, row, terms)
        f = sum(terms.costs[1:], terms.costs[0])
        g = casadi.vertcat(casadi.vec(gaps), residual, *terms.margins)
        gradient = self._gradient(derivatives["stage_grad"], knots, terms)
        jacobian = self._jacobian(derivatives["stage_jac"], derivatives["terminal_jac"], knots, terms)
        hessian = self._hessian(derivatives["stage_hess"], derivatives["terminal_hess"], knots, lam_f, lam_g, terms)
        return f, g, gradient, jacobian, hessian

    def _stage_derivatives(self, stage, terminal) -> dict:
        """The stage part's SX derivatives (dynamics and kinetic energy, goal residual)."""
        nx, nz, nr = self.nx, self.nz, self.residual_size
        z = casadi.SX.sym("z", nz)
        xK = casadi.SX.sym("x", nx)
        ps = casadi.SX.sym("p", self.global_parameter_count)
        fx = casadi.SX.sym("fixed", self.n_fixed)
        sf = casadi.SX.sym("lam_f")
        sl = casadi.SX.sym("lam_gap", nx)
        sr = casadi.SX.sym("lam_residual", nr)
        x_next, kinetic = stage(z, ps, fx)
        _, residual_expression = terminal(xK, ps, fx)
        return {
            "stage_grad": casadi.Function("stage_grad", [z, ps, fx], [kinetic, casadi.gradient(kinetic, z)]),
            "stage_jac": casadi.Function("stage_jac", [z, ps, fx], [casadi.jacobian(x_next, z)]),
            "stage_hess": casadi.Function(
                "stage_hess",
                [z, ps, fx, sf, sl],
                [casadi.triu(casadi.hessian(sf * kinetic - casadi.dot(sl, x_next), z)[0])],
            ),
            "terminal_jac": casadi.Function("terminal_jac", [xK, ps, fx], [casadi.jacobian(residual_expression, xK)]),
            "terminal_hess": casadi.Function(
                "terminal_hess",
                [xK, ps, fx, sr],
                [casadi.triu(casadi.hessian(casadi.dot(sr, residual_expression), xK)[0])],
            ),
        }

    def _add_kind(self, kind: dict, source, h, lam_f, lam_g, row: int, terms: _PairTerms) -> int:
        """Add one kind of pair entries (one mapped function) to ``terms``; ``row`` is its first
        φ row, and the row after its last is returned."""
        variable_count = self.variable_count
        functions, width = self._pair_functions(kind)
        count = kind["weight"].size
        V = kind["variables"].T  # (width, count)
        other_index = kind["others"].T if kind["others"].shape[1] else None
        parameter_index = kind["parameters"].T if kind["parameters"].shape[1] else None
        variables = _gather(source, V, width, count)
        others = (
            _gather(source, other_index + variable_count, other_index.shape[0], count)
            if other_index is not None
            else casadi.MX(0, count)
        )
        parameters = (
            _gather(source, parameter_index + variable_count, parameter_index.shape[0], count)
            if parameter_index is not None
            else casadi.MX(0, count)
        )
        weights = casadi.DM(kind["weight"][None, :])
        value, gradient = functions["cost"].map(count, "serial")(variables, others, parameters, weights, h)
        terms.costs.append(casadi.sum2(value))
        terms.gradient_pieces.append(casadi.vec(gradient))
        terms.gradient_rows.append(V.ravel(order="F"))
        rows_entries = kind["rows"]
        # Entries without a φ row read the zero appended after lam_g.
        row_number = np.full(count, self.constraint_count)
        row_number[rows_entries] = row + np.arange(rows_entries.size)
        inputs = (
            variables,
            others if other_index is not None else None,
            parameters if parameter_index is not None else None,
        )
        chosen = np.flatnonzero(kind["hessian"])
        if chosen.size:
            if rows_entries.size:
                padded = casadi.vertcat(lam_g, casadi.MX.zeros(1))
                nus = padded[row_number[chosen].tolist()]
            else:
                nus = casadi.MX.zeros(chosen.size)
            self._add_hessian_blocks(functions["hessian"], kind, V, inputs, chosen, (h, lam_f, nus), terms)
        if rows_entries.size:
            index = rows_entries.tolist()
            floors = source[(variable_count + kind["floor"][rows_entries]).tolist()]
            margin, margin_gradient = functions["margin"].map(len(index), "serial")(
                *_columns(inputs, index), casadi.DM(kind["weight"][rows_entries][None, :]), h, floors.T
            )
            terms.margins.append(casadi.vec(margin))
            terms.jac_rows.append(np.repeat(row_number[rows_entries], width))
            terms.jac_columns.append(V[:, rows_entries].T.ravel())
            terms.jac_pieces.append(casadi.vec(margin_gradient.T))
        return row + rows_entries.size

    @staticmethod
    def _add_hessian_blocks(function, kind, V, inputs, chosen, multipliers, terms: _PairTerms) -> None:
        """Hessian blocks of the ``chosen`` entries (multiplier ν of their φ row, 0 if none),
        with their upper-triangle global indices."""
        h, lam_f, nus = multipliers
        picked = chosen.tolist()
        block = function.map(chosen.size, "serial")(
            *_columns(inputs, picked), casadi.DM(kind["weight"][chosen][None, :]), h, lam_f, nus.T
        )
        local_rows, local_columns = triplets(function.sparsity_out(0))
        block = block.nz[:]  # the mapped blocks' nonzeros, block after block
        # Global indices of every block's entries, (blocks, per_block); keep the upper
        # triangle. Row-major flattening keeps block after block, as in ``block``.
        chosen_variables = V[:, chosen]
        global_rows, global_columns = chosen_variables[local_rows, :].T, chosen_variables[local_columns, :].T
        keep = global_rows <= global_columns
        terms.hessian_rows.append(global_rows[keep])
        terms.hessian_columns.append(global_columns[keep])
        terms.hessian_pieces.append((block, np.flatnonzero(keep.ravel())))

    def _gradient(self, stage_grad, knots: tuple, terms: _PairTerms):
        """The stage part in order, plus every pair contribution scattered (summed)."""
        Z, _, pg, fixed_head, _ = knots
        _, stage_gradients = stage_grad.map(self.intervals, "serial")(Z, pg, fixed_head)
        stage_gradient = casadi.vertcat(casadi.vec(stage_gradients), casadi.MX.zeros(self.nx))
        if not terms.gradient_pieces:
            return stage_gradient
        contributions = casadi.vertcat(*terms.gradient_pieces)
        targets = np.concatenate(terms.gradient_rows)
        scatter = scipy.sparse.csc_matrix(
            (np.ones(targets.size), (targets, np.arange(targets.size))), shape=(self.variable_count, targets.size)
        )
        return stage_gradient + casadi.mtimes(_dm(scatter), contributions)

    def _jacobian(self, stage_jac, terminal_jac, knots: tuple, terms: _PairTerms):
        """Gaps (−∂F/∂z on z_k, I on x_{k+1}), terminal residual, φ rows."""
        K, nx, nz = self.intervals, self.nx, self.nz
        Z, state_last, pg, fixed_head, fixed_last = knots
        blocks = Triplets()
        jac_F = stage_jac.map(K, "serial")(Z, pg, fixed_head)
        blocks.add(jac_F.nz[:], stage_jac.sparsity_out(0), [k * nx for k in range(K)], [k * nz for k in range(K)], -1.0)
        identity = casadi.Sparsity.diag(nx)
        blocks.add(casadi.DM.ones(nx * K), identity, [k * nx for k in range(K)], [(k + 1) * nz for k in range(K)])
        jac_residual = terminal_jac(state_last, pg, fixed_last)
        blocks.add(jac_residual.nz[:], terminal_jac.sparsity_out(0), [K * nx], [K * nz])
        for rows, columns, values in zip(terms.jac_rows, terms.jac_columns, terms.jac_pieces, strict=True):
            blocks.add_entries(rows, columns, values)
        return blocks.matrix(self.constraint_count, self.variable_count)

    def _hessian(self, stage_hess, terminal_hess, knots: tuple, lam_f, lam_g, terms: _PairTerms):
        """Stage blocks, terminal block, selected pair blocks; duplicates summed."""
        K, nx, nz, nr = self.intervals, self.nx, self.nz, self.residual_size
        variable_count = self.variable_count
        Z, state_last, pg, fixed_head, fixed_last = knots
        lam_gap = casadi.reshape(lam_g[: K * nx], nx, K)
        lam_residual = lam_g[K * nx : K * nx + nr]
        stage_blocks = stage_hess.map(K, "serial")(Z, pg, fixed_head, lam_f, lam_gap)
        terminal_block = terminal_hess(state_last, pg, fixed_last, lam_residual)
        h_rows, h_columns, h_pieces = [], [], []
        sr_, sc_ = triplets(stage_hess.sparsity_out(0))
        for k in range(K):
            h_rows.append(sr_ + k * nz)
            h_columns.append(sc_ + k * nz)
        h_pieces.append(casadi.vec(stage_blocks.nz[:]))
        tr_, tc_ = triplets(terminal_hess.sparsity_out(0))
        h_rows.append(tr_ + K * nz)
        h_columns.append(tc_ + K * nz)
        h_pieces.append(casadi.vec(terminal_block.nz[:]))
        # Pair blocks: the dense local Hessians, of which the upper-triangle entries were kept.
        blocks_by_call = {}
        for block, keep in terms.hessian_pieces:
            blocks_by_call.setdefault(id(block), (block, []))[1].append(keep)
        for (block, keeps), rows_part, columns_part in zip(
            blocks_by_call.values(),
            _group(terms.hessian_rows, terms.hessian_pieces),
            _group(terms.hessian_columns, terms.hessian_pieces),
            strict=True,
        ):
            flat = casadi.vec(block)
            h_pieces.append(flat[np.concatenate(keeps).tolist()])
            h_rows.append(np.concatenate(rows_part))
            h_columns.append(np.concatenate(columns_part))
        all_rows, all_columns = np.concatenate(h_rows), np.concatenate(h_columns)
        unique, inverse = np.unique(all_columns.astype(np.int64) * variable_count + all_rows, return_inverse=True)
        unique_rows, unique_columns = unique % variable_count, unique // variable_count
        column_pointers = np.searchsorted(unique_columns, np.arange(variable_count + 1)).tolist()
        hess_sparsity = casadi.Sparsity(variable_count, variable_count, column_pointers, unique_rows.tolist())
        scatter = scipy.sparse.csc_matrix(
            (np.ones(inverse.size), (inverse, np.arange(inverse.size))), shape=(unique.size, inverse.size)
        )
        return casadi.MX(hess_sparsity, casadi.mtimes(_dm(scatter), casadi.vertcat(*h_pieces)))

    # --- numbers in and out (the rest is the base class's) ----------------------------------------
    def bounds(self, problem: FormationProblem):
        """Bounds ``(lbx, ubx, lbg, ubg)`` of the variables and constraint rows."""
        nx, K = self.nx, self.intervals
        lbx, ubx = self.variable_bounds(problem)
        lbg = np.zeros(self.constraint_count)
        ubg = np.zeros(self.constraint_count)
        ubg[K * nx + self.residual_size :] = np.inf
        return lbx, ubx, lbg, ubg

    def _margin_rows(self):
        """(row, barrier number, knot) of every φ row, in row order."""
        row = self.intervals * self.nx + self.residual_size
        result = []
        for kind in self._entries:
            for position in kind["rows"]:
                result.append((row, int(kind["barrier"][position]), int(kind["knot"][position])))
                row += 1
        return result

    def split_multipliers(self, lam_g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gap multipliers ``(K, nx)`` and barrier multipliers at knots 1..K ``(K, n_barrier)``."""
        K, nx = self.intervals, self.nx
        gaps = lam_g[: K * nx].reshape(K, nx)
        barriers = np.zeros((K, self.nb))
        for row, barrier, knot in self._margin_rows():
            barriers[knot - 1, barrier] = lam_g[row]
        return gaps, barriers

    def join_multipliers(self, gaps: np.ndarray, barriers: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`split_multipliers`."""
        K, nx = self.intervals, self.nx
        lam_g = np.zeros(self.constraint_count)
        lam_g[: K * nx] = gaps.ravel()
        for row, barrier, knot in self._margin_rows():
            lam_g[row] = barriers[knot - 1, barrier]
        return lam_g


@dataclass
class _PairTerms:
    """The pair entries' pieces of the cost, gradient, Hessian and φ rows, collected kind by kind."""

    costs: list
    gradient_pieces: list = field(default_factory=list)
    gradient_rows: list = field(default_factory=list)
    hessian_pieces: list = field(default_factory=list)
    hessian_rows: list = field(default_factory=list)
    hessian_columns: list = field(default_factory=list)
    jac_pieces: list = field(default_factory=list)
    jac_rows: list = field(default_factory=list)
    jac_columns: list = field(default_factory=list)
    margins: list = field(default_factory=list)


def _columns(inputs: tuple, index: list) -> list:
    """The columns ``index`` of the mapped inputs (variables, others, parameters); an absent
    input (None) is an empty ``(0, len(index))`` matrix."""
    return [casadi.MX(0, len(index)) if matrix is None else matrix[:, index] for matrix in inputs]


def _gather(source, indices: np.ndarray, rows: int, count: int):
    """The entries of ``source`` at ``indices`` ``(rows, count)``, as an MX ``(rows, count)``."""
    return casadi.reshape(source[indices.ravel(order="F").tolist()], rows, count)


def _dm(matrix: scipy.sparse.csc_matrix) -> casadi.DM:
    matrix = matrix.tocsc()
    matrix.sum_duplicates()
    matrix.sort_indices()
    sparsity = casadi.Sparsity(matrix.shape[0], matrix.shape[1], matrix.indptr.tolist(), matrix.indices.tolist())
    return casadi.DM(sparsity, matrix.data.tolist())


def _group(values, pieces):
    """Group per-entry index arrays by the mapped call they belong to (same order as pieces)."""
    groups: dict[int, list] = {}
    for value, (block, _) in zip(values, pieces, strict=True):
        groups.setdefault(id(block), []).append(value)
    return list(groups.values())
