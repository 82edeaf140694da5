"""The campaign (benchmarks/campaign.py): its generator's properties and its runner's records."""

from __future__ import annotations

import importlib.util
import itertools
import json
import sys
from pathlib import Path

import numpy as np
import pytest

import lieswarm

SCRIPT = Path(__file__).resolve().parent.parent / "benchmarks" / "campaign.py"
_spec = importlib.util.spec_from_file_location("campaign", SCRIPT)
campaign = importlib.util.module_from_spec(_spec)
sys.modules["campaign"] = campaign  # dataclasses resolve their module through sys.modules
_spec.loader.exec_module(campaign)


@pytest.fixture(scope="module")
def loaded(tmp_path_factory):
    """The 200 scenarios of the default seed, each written and read back by lieswarm.load_scenario."""
    folder = tmp_path_factory.mktemp("campaign")
    cases = campaign.generate()
    scenarios = []
    for case in cases:
        path = folder / f"{case.name}.toml"
        path.write_text(case.text)
        scenarios.append(lieswarm.load_scenario(path))
    return cases, scenarios


def test_a_fixed_seed_gives_the_same_documents():
    first = [case.text for case in campaign.generate(30, seed=5)]
    assert first == [case.text for case in campaign.generate(30, seed=5)]
    assert first != [case.text for case in campaign.generate(30, seed=6)]
    # Scenario i depends on (seed, i) alone: a shorter run is the start of a longer one.
    assert [case.text for case in campaign.generate(10, seed=5)] == first[:10]


def test_the_mix_of_groups_sizes_and_kinds(loaded):
    cases, _ = loaded
    assert len(cases) == 200
    groups = [case.group for case in cases]
    assert (groups.count("SE2"), groups.count("SE3"), groups.count("SO3")) == (140, 30, 30)
    assert {case.size for case in cases if case.group == "SE2"} == set(range(2, 9))
    assert {case.size for case in cases if case.group != "SE2"} == {2, 3, 4}
    assert {case.kind for case in cases if case.group == "SE2"} == {"box", "crossing", "swap"}


def test_every_document_loads_within_the_stated_ranges(loaded):
    cases, scenarios = loaded
    for case, scenario in zip(cases, scenarios, strict=True):
        problem = scenario.problem
        assert scenario.group == case.group and len(problem.agents) == case.size
        assert scenario.solver.method == "indirect"
        assert 5.0 <= problem.horizon <= 20.0
        assert all(0.2 <= sigma <= 5.0 for sigma in scenario.agent_sigmas)
        assert scenario.metric in ("trace", "identity")
        assert all((edge.get("safety_distance") or 0.0) <= scenario.safety_distance for edge in scenario.edges)
    assert {scenario.metric for scenario in scenarios} == {"trace", "identity"}
    assert {scenario.graph for scenario in scenarios} == {"complete", "edges"}


def test_starts_and_goals_are_at_least_one_and_a_half_d_apart(loaded):
    _, scenarios = loaded
    for scenario in scenarios:
        agents = scenario.problem.agents
        # No edge overrides d upwards (checked above), so the team's d is every pair's largest.
        minimum = 1.5 * scenario.safety_distance
        for end in ("start", "goal"):
            positions = [np.asarray(agent.position(getattr(agent, end)), dtype=float) for agent in agents]
            for a, b in itertools.combinations(positions, 2):
                assert np.linalg.norm(a - b) >= minimum, (scenario.name, end)


def test_the_ci_preset_is_the_first_small_teams_of_the_same_generator():
    cases = campaign.ci_cases()
    assert len(cases) == 20 and all(case.size <= 4 for case in cases)
    assert all(case.text == campaign.generate_case(campaign.SEED, case.index).text for case in cases)
    skipped = set(range(cases[-1].index)) - {case.index for case in cases}
    assert all(campaign.generate_case(campaign.SEED, index).size > 4 for index in skipped)


def write_run(folder: Path, summary: dict | None, stderr: str = "", trajectory: str = "t,agent,x\n0.0,a0,1.0\n"):
    """A run folder as the runner leaves it: stderr.txt and the solver's outputs under out/."""
    (folder / "out").mkdir(parents=True)
    (folder / "stderr.txt").write_text(stderr)
    if summary is not None:
        (folder / "out" / "summary.json").write_text(json.dumps(summary))
        (folder / "out" / "trajectory.csv").write_text(trajectory)
    return folder


CERTIFIED = {"status": "converged", "message": "converged", "cost": 3.5, "method": "indirect"}
CERTIFIED["certificate"] = {"certified": True, "failures": []}


def finished(folder: Path, exit_code: int | None, wall: float = 1.0) -> dict:
    record = {"index": 0, "group": "SE2", "size": 2, "kind": "box", "exit_code": exit_code, "wall_s": wall}
    record.update(peak_memory_mib=100.0, verify="not available", **campaign.read_outputs(folder))
    record["reason"] = campaign.reason(record)
    return record


def test_the_records_of_runs_that_went_well_or_badly(tmp_path):
    good = finished(write_run(tmp_path / "good", CERTIFIED), 0)
    assert good["certified"] and good["cost"] == 3.5 and good["reason"] is None
    assert not good["traceback"] and not good["nan"]

    refused = dict(CERTIFIED, status="bvp_failed", message="the BVP did not converge: try more intervals")
    refused["certificate"] = {"certified": False, "failures": ["direct/indirect gap 2e-4 > 1e-5"]}
    failed = finished(write_run(tmp_path / "failed", refused), 1)
    assert not failed["certified"]
    assert failed["reason"].startswith("bvp_failed: the BVP did not converge") and "gap 2e-4" in failed["reason"]

    nan_summary = finished(write_run(tmp_path / "nan_summary", dict(CERTIFIED, cost=float("nan"))), 0)
    nan_csv = finished(write_run(tmp_path / "nan_csv", CERTIFIED, trajectory="t,agent,x\n0.0,a0,NaN\n"), 0)
    assert nan_summary["nan"] and nan_csv["nan"] and nan_csv["reason"].startswith("NaN")

    crashed = finished(write_run(tmp_path / "crash", None, stderr="Traceback (most recent call last):\n"), 1)
    assert crashed["traceback"] and crashed["status"] is None and crashed["reason"].startswith("traceback")
    killed = finished(write_run(tmp_path / "killed", None), -9)
    assert killed["reason"] == "crash (exit -9)"
    timed_out = finished(write_run(tmp_path / "late", None), None, wall=600.0)
    assert timed_out["reason"] == "timed out after 600 s"

    rejected = dict(good, verify="rejected (exit 1): cost differs")
    rejected["reason"] = campaign.reason(rejected)
    assert rejected["reason"] == "verify: rejected (exit 1): cost differs"
    records = [good, failed, nan_summary, crashed, killed, timed_out, rejected]
    assert not any(campaign.targets(records).values())
    assert all(campaign.targets([good] * 50 + [failed]).values())  # 50 / 51 = 98.0 % certified
    report = campaign.summary_markdown(records)
    assert "1 / 7 certified" in report and "Failures (6):" in report and "timed out after 600 s" in report


def test_verify_is_given_the_scenario_only_when_the_result_lacks_its_copy(tmp_path):
    scenario = tmp_path / "007.toml"
    expected = ["verify", str(tmp_path), "--scenario", str(scenario)]
    assert campaign.verify_command(tmp_path, scenario)[-4:] == expected
    (tmp_path / "scenario.toml").write_text("")
    assert campaign.verify_command(tmp_path, scenario)[-2:] == ["verify", str(tmp_path)]


def test_the_child_is_killed_at_its_timeout(tmp_path):
    command = [sys.executable, "-c", "import time; time.sleep(60)"]
    exit_code, wall, memory = campaign.run_child(command, tmp_path / "out.txt", tmp_path / "err.txt", timeout=0.5)
    assert exit_code is None and wall < 10.0 and memory > 0.0


@pytest.mark.slow
def test_a_tiny_case_solved_in_a_subprocess(tmp_path):
    pair = next(case for case in campaign.generate(60) if case.group == "SE2" and case.size == 2)
    text = pair.text.replace(f"intervals = {campaign.INTERVALS}", "intervals = 20")
    assert text != pair.text
    record = campaign.run_case(campaign.Case(pair.index, "SE2", 2, pair.kind, text), tmp_path, 300.0, verify=False)
    assert record["exit_code"] in (0, 1) and record["status"] is not None
    assert record["wall_s"] > 0.0 and record["peak_memory_mib"] > 10.0  # a Python with NumPy and CasADi loaded
    assert not record["traceback"] and not record["nan"]
    assert record["verify"] == "not available"
    assert (tmp_path / "scenarios" / f"{pair.name}.toml").read_text() == text
