"""The Solution's certificate and its JSON form."""

from __future__ import annotations

import json
from pathlib import Path

from lieswarm.solution import Certificate


def test_a_certificate_without_barriers_writes_null_separations_and_reads_them_back():
    # No interacting pair: the separations are +inf, written as null (like summary.json's
    # top-level min_separation) rather than the string "inf".
    certificate = Certificate(
        bvp_residual=1e-8,
        boundary_residual=1e-12,
        hamiltonian_drift=1e-10,
        direct_cost=2.0,
        direct_cost_extrapolated=2.0,
        indirect_cost=2.0,
        direct_indirect_gap=0.0,
        min_separation=float("inf"),
        min_margin=float("inf"),
        tolerances={"bvp_residual": 1e-6},
    )
    data = json.loads(json.dumps(certificate.to_dict()))
    assert data["min_separation"] is None and data["min_margin"] is None
    assert Certificate.from_dict(data) == certificate


def test_certified_and_certificate_never_raise_when_the_direct_stage_fails():
    # One NLP iteration cannot converge: the indirect method has no direct solution to refine,
    # hence no certificate (None), and the solution is not certified.
    import lieswarm

    scenario = lieswarm.load_scenario(Path(__file__).resolve().parents[1] / "examples" / "three_unicycles.toml")
    solution = lieswarm.solve(scenario, method="indirect", intervals=20, explore=0, max_iterations=1)
    assert not solution.converged and solution.status.value == "iteration_limit"
    assert solution.certificate is None and solution.certified is False
