"""The certificate refuses (theory §6): every check, on its own, turns ``certified`` false and is named.

One honest, certified solve of two free unicycles (:func:`lieswarm.testing.side_stepping_unicycles`) is taken apart: each test spoils exactly one
piece of evidence (the collocation result, the direct stages, or the problem it is checked
against) and requires the certificate to fail on that check and on no other. Switching any one
refusal off in :func:`lieswarm.solvers.indirect.certify` makes its test fail.
"""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from lieswarm import Agent, Formation, FormationProblem
from lieswarm.groups import SE2
from lieswarm.model.obstacles import Obstacle
from lieswarm.solution import Status
from lieswarm.solvers import direct, indirect, policies, prioritized
from lieswarm.solvers.certificate import CERTIFICATE_TOLERANCES, sampled_direct_cost
from lieswarm.solvers.euler_poincare import EulerPoincare
from lieswarm.testing import free_unicycle, side_stepping_unicycles

# Names of the checks, as the failure lines begin.
FAILURE_PREFIXES = {
    "bvp_residual": "bvp_residual",
    "boundary_residual": "boundary_residual",
    "hamiltonian_drift": "hamiltonian_drift",
    "direct_indirect_gap": "direct_indirect_gap",
    "min_margin": "min_margin",
    "min_obstacle_margin": "min_obstacle_margin",
    "direct_K": "direct stage at K ",
    "direct_2K": "direct stage at 2K ",
    "bvp_status": "the boundary-value solver",
}
# SE(2)'s algebra basis is (ω, v_x, v_y) and a unicycle drives (ω, v_x): μ_y is unactuated.
UNACTUATED = 2
ACTUATED = 1


def failed_checks(certificate) -> set[str]:
    """The names of the checks that ``certificate`` lists as failed (an unknown line fails the test)."""
    names = set()
    for failure in certificate.failures:
        matches = [name for name, prefix in FAILURE_PREFIXES.items() if failure.startswith(prefix)]
        assert len(matches) == 1, f"unrecognised certificate failure: {failure!r}"
        names.add(matches[0])
    return names


@pytest.fixture(scope="module")
def evidence():
    """The inputs of :func:`indirect.certify` for a solve that certifies."""
    problem = side_stepping_unicycles()
    coarse = direct.solve(problem, intervals=20)
    fine = direct.solve(problem, intervals=40)
    conditions = EulerPoincare(problem)
    solution, result = indirect.refine(problem, fine, conditions=conditions)
    certificate = indirect.certify(problem, conditions, result, solution, coarse, fine)
    assert certificate.certified, certificate.failures
    return SimpleNamespace(
        problem=problem, coarse=coarse, fine=fine, conditions=conditions, solution=solution, result=result
    )


def certify(evidence, **changes):
    """:func:`indirect.certify` on ``evidence`` with some of its inputs replaced."""
    inputs = {name: getattr(evidence, name) for name in ("problem", "conditions", "result", "solution")}
    inputs |= {"coarse": evidence.coarse, "fine": evidence.fine} | changes
    return indirect.certify(
        inputs["problem"],
        inputs["conditions"],
        inputs["result"],
        inputs["solution"],
        inputs["coarse"],
        inputs["fine"],
    )


def spoiled(result, **changes) -> SimpleNamespace:
    """A stand-in for a collocation result: what :func:`indirect.certify` reads, some of it replaced."""
    fields = {name: getattr(result, name) for name in ("x", "y", "sol", "rms_residuals", "status")}
    return SimpleNamespace(**(fields | changes))


def with_costate_bump(evidence, component: int, size: float):
    """The collocation result with ``size sin²(π t / T)`` added to agent a's costate ``component``
    (zero at both ends, so the boundary rows are untouched); everything else as solved."""
    conditions, result = evidence.conditions, evidence.result
    row = conditions.costate_slices[0].start + component
    horizon = evidence.problem.horizon

    def bumped(t):
        y = np.array(result.sol(t), dtype=float)
        y[row] += size * np.sin(np.pi * np.asarray(t) / horizon) ** 2
        return y

    return spoiled(result, y=bumped(result.x), sol=bumped)


def test_the_untouched_evidence_certifies(evidence):
    assert failed_checks(certify(evidence)) == set()


def test_a_drifting_hamiltonian_is_refused_by_name(evidence):
    # A 1e-3 bump of an actuated costate changes the control, hence C(μ), by about 1e-3 in the
    # middle of the horizon: H drifts 1e-3, far above the 1e-6 tolerance. The bumped costate
    # also breaks μ̇ = ad*_u μ + F, which the residual check sees as well.
    certificate = certify(evidence, result=with_costate_bump(evidence, ACTUATED, 1e-3))
    assert not certificate.certified
    assert failed_checks(certificate) == {"hamiltonian_drift", "bvp_residual"}
    assert certificate.hamiltonian_drift > 1e-4


def test_a_perturbed_costate_is_refused_by_name(evidence):
    # μ_y of a unicycle enters only through μ̇ = ad*_u μ: a 1e-3 bump violates that equation by
    # ~1e-3 (relative to |μ| ~ 1) everywhere in the interior, 1000x the 1e-6 tolerance.
    certificate = certify(evidence, result=with_costate_bump(evidence, UNACTUATED, 1e-3))
    assert failed_checks(certificate) == {"bvp_residual"}
    assert certificate.bvp_residual > 1e-4


def test_a_large_collocation_residual_is_refused_by_name(evidence):
    residuals = np.full(len(evidence.result.x) - 1, 1e-3)
    certificate = certify(evidence, result=spoiled(evidence.result, rms_residuals=residuals))
    assert failed_checks(certificate) == {"bvp_residual"}


def test_a_missed_goal_is_refused_by_name(evidence):
    # The final state 1e-6 off the goal in x (a coordinate row of agent a), against 1e-8.
    y = np.array(evidence.result.y, dtype=float)
    y[evidence.conditions.state_slices[0].start + 1, -1] += 1e-6
    certificate = certify(evidence, result=spoiled(evidence.result, y=y))
    assert failed_checks(certificate) == {"boundary_residual"}


def test_a_pair_inside_its_safety_distance_is_refused_by_name(evidence):
    # The same motions checked against a formation that requires 1.5 between the agents, which
    # pass 1.0 apart: φ < 0 along the middle of the horizon. σ = 1e-14 keeps the barrier's share
    # of H at most σ / (2 |φ|) ≈ 1e-14 away from φ = 0, so that only the margin check fails.
    guarded = side_stepping_unicycles(safety_distance=1.5, sigma=1e-14)
    certificate = certify(evidence, problem=guarded, conditions=EulerPoincare(guarded))
    assert not certificate.certified
    assert failed_checks(certificate) == {"min_margin"}
    assert certificate.min_margin < 0


def test_disagreeing_direct_and_indirect_costs_are_refused_by_name(evidence):
    # Both direct costs 1e-3 higher (relative): the extrapolated direct cost is then 1e-3 above
    # the indirect one, against a 1e-5 tolerance.
    coarse = dataclasses.replace(evidence.coarse, cost=evidence.coarse.cost * (1 + 1e-3))
    fine = dataclasses.replace(evidence.fine, cost=evidence.fine.cost * (1 + 1e-3))
    certificate = certify(evidence, coarse=coarse, fine=fine)
    assert failed_checks(certificate) == {"direct_indirect_gap"}
    assert certificate.direct_indirect_gap == pytest.approx(1e-3, rel=1e-3)


@pytest.mark.parametrize("stage", ["coarse", "fine"])
def test_a_direct_stage_that_did_not_converge_is_refused_by_name(evidence, stage):
    spoiled = dataclasses.replace(getattr(evidence, stage), status=Status.ITERATION_LIMIT)
    certificate = certify(evidence, **{stage: spoiled})
    assert failed_checks(certificate) == {"direct_K" if stage == "coarse" else "direct_2K"}


def test_a_direct_stage_on_the_wrong_grid_is_refused_by_name(evidence):
    certificate = certify(evidence, fine=dataclasses.replace(evidence.fine, intervals=30))
    assert failed_checks(certificate) == {"direct_2K"}
    assert "is on 30 intervals, not 40" in certificate.failures[0]


def test_a_boundary_value_solve_that_did_not_converge_is_refused_by_name(evidence):
    certificate = certify(evidence, result=spoiled(evidence.result, status=1))
    assert failed_checks(certificate) == {"bvp_status"}


def test_the_sampled_direct_cost_of_a_straight_line_is_its_energy():
    # A free unicycle driving 2 straight ahead in T = 2: u = (0, 1) on every interval, so the
    # direct transcription's cost of its knots is exactly ½ M₂₂ L²/T = 1 (theory §6), on any grid.
    problem = free_unicycle([2.0, 0.0, 0.0])
    conditions = EulerPoincare(problem)
    _, result = indirect.refine(problem, direct.solve(problem, intervals=10), conditions=conditions)
    for intervals in (3, 10, 64):
        assert sampled_direct_cost(conditions, result, lambda t: None, intervals) == pytest.approx(1.0, abs=1e-9)


def head_on_at(separation: float) -> FormationProblem:
    """Two unicycles that start ``separation`` apart facing each other (d = 1) and swap sides."""
    agents = [
        Agent("a", SE2(), np.array([0.0, 0.0, 0.0]), np.array([4.0, 0.0, 0.0])),
        Agent("b", SE2(), np.array([separation, 0.0, np.pi]), np.array([-4.0, 0.0, np.pi])),
    ]
    return FormationProblem(agents, 5.0, Formation.complete(["a", "b"], safety_distance=1.0))


@pytest.mark.slow
def test_a_pair_that_starts_just_outside_its_safety_distance_is_certified_against_the_sampled_solution(monkeypatch):
    # Starts 1.02 d apart (φ(0) = 0.04), on uniform grids (the graded grid that the direct
    # method gives such a pair turned off): the barrier's steep layer at t = 0 keeps K = 400 and
    # 800 out of the h² regime (J(K) - J falls 2.7-3.0 times per doubling, measured), so the
    # plain Richardson gap is 2.9e-4. Extrapolated the same way, the continuous solution's own
    # direct cost on the same grids meets the direct one to 1.6e-6 (measured): certified.
    monkeypatch.setattr(policies, "GRADED_MARGIN", 0.0)
    problem = head_on_at(1.02)
    coarse = direct.solve(problem, intervals=400)
    fine = direct.solve(problem, intervals=800, warm_start=coarse)
    conditions = EulerPoincare(problem)
    solution, result = indirect.refine(problem, fine, conditions=conditions)
    certificate = indirect.certify(problem, conditions, result, solution, coarse, fine)
    tolerance = CERTIFICATE_TOLERANCES["direct_indirect_gap"]
    assert certificate.direct_indirect_gap > 10 * tolerance
    assert certificate.sampled_gap <= tolerance / 2
    assert certificate.certified, certificate.failures
    # The same solution against direct costs 1e-4 higher (relative) is still refused: the
    # sampled form cancels the discretisation error, not a disagreement.
    higher = [dataclasses.replace(stage, cost=stage.cost * (1 + 1e-4)) for stage in (coarse, fine)]
    refused = indirect.certify(problem, conditions, result, solution, *higher)
    assert failed_checks(refused) == {"direct_indirect_gap"}
    assert refused.sampled_gap == pytest.approx(1e-4, rel=0.05)


def test_the_graded_grid_brings_a_pair_starting_just_outside_its_safety_distance_into_the_h2_regime():
    # The same pair on the graded grid that the direct method now gives it: the plain
    # Richardson gap at K = 100, 200 is 8.5e-7 (measured; 2.9e-4 at 400, 800 on uniform grids),
    # so the sampled form is not needed. The sampled direct cost is taken on the stages' own
    # (graded) knots: against direct costs 1e-4 higher it still measures that 1e-4.
    problem = head_on_at(1.02)
    coarse = direct.solve(problem, intervals=100)
    fine = direct.solve(problem, intervals=200, warm_start=coarse)
    assert np.diff(coarse.times)[0] < 0.02 * problem.horizon / 100  # graded: end steps of 1 % of T/K
    conditions = EulerPoincare(problem)
    solution, result = indirect.refine(problem, fine, conditions=conditions)
    certificate = indirect.certify(problem, conditions, result, solution, coarse, fine)
    assert certificate.direct_indirect_gap <= CERTIFICATE_TOLERANCES["direct_indirect_gap"] / 5
    assert certificate.certified, certificate.failures
    higher = [dataclasses.replace(stage, cost=stage.cost * (1 + 1e-4)) for stage in (coarse, fine)]
    refused = indirect.certify(problem, conditions, result, solution, *higher)
    assert failed_checks(refused) == {"direct_indirect_gap"}
    assert refused.sampled_gap == pytest.approx(1e-4, rel=0.05)


@pytest.mark.slow
def test_a_prioritized_plan_starting_just_outside_its_safety_distance_is_certified():
    # The same pair planned one agent at a time: agent a, planned against b's continuous
    # motion, fails the plain gap at its escalated grids (1.6e-4, measured) and meets the
    # sampled one (2e-7): the given motion enters the sampled cost at the same knots as the
    # direct stages see it.
    solution = prioritized.solve(head_on_at(1.02), intervals=100)
    assert solution.certified, solution.certificate.failures
    certificate = solution.stages["agent:a"].certificate
    assert certificate.direct_indirect_gap > CERTIFICATE_TOLERANCES["direct_indirect_gap"]
    assert certificate.sampled_gap <= CERTIFICATE_TOLERANCES["direct_indirect_gap"] / 10


def test_an_agent_pushed_inside_an_obstacle_is_refused_by_name(evidence):
    # The same motions checked against a pillar centred where agent a is at mid-horizon (its
    # start and goal stay outside): ψ < 0 there. σ = 1e-14 keeps the obstacle's share of H
    # negligible, as for the pair above, so that only the obstacle's margin check fails.
    middle = evidence.solution.configurations[0][len(evidence.solution.times) // 2]
    center = evidence.problem.agents[0].position(middle)
    guarded = evidence.problem.with_obstacles([Obstacle.ball("pillar", center, 0.3, sigma=1e-14)])
    certificate = certify(evidence, problem=guarded, conditions=EulerPoincare(guarded))
    assert not certificate.certified
    assert failed_checks(certificate) == {"min_obstacle_margin"}
    assert certificate.min_obstacle_margin < 0
    assert certificate.min_margin == certify(evidence).min_margin
