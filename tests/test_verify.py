"""lieswarm.verify: good results of every group and method are accepted, tampered ones rejected
with the failing check named, and a missing folder or file exits 2."""

from __future__ import annotations

import ast
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import lieswarm
from lieswarm import cli
from lieswarm.groups import group_by_name
from lieswarm.io.outputs import write_outputs
from lieswarm.verify import VerifyError, verify_result

SOURCE = Path(__file__).resolve().parent.parent / "src"

#: Small two-agent problems, one per group (those of lieswarm.testing, as scenario files).
SCENARIOS = {
    "SE2": """name = "side-step"
group = "SE2"
horizon = 4.0
[formation]
safety_distance = 0.5
[[agent]]
name = "a"
start = [-2.0, 0.0, 0.0]
goal = [2.0, 1.0, 0.0]
[[agent]]
name = "b"
start = [2.0, 0.0, 3.141592653589793]
goal = [-2.0, -1.0, 3.141592653589793]
""",
    "SO3": """name = "pointers"
group = "SO3"
horizon = 4.0
[formation]
safety_distance = 0.3
[[agent]]
name = "b0"
start = [1.0, 0.0, 0.0, 0.0]
goal = [0.8253356149096783, 0.0, 0.0, 0.5646424733950354]
[[agent]]
name = "b1"
start = [0.8253356149096783, 0.0, 0.0, 0.5646424733950354]
goal = [1.0, 0.0, 0.0, 0.0]
""",
    "SE3": """name = "bodies"
group = "SE3"
horizon = 4.0
[formation]
safety_distance = 1.0
[[agent]]
name = "b0"
start = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
goal = [4.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
[[agent]]
name = "b1"
start = [4.0, 0.3, 0.0, 0.0, 0.0, 0.0, 1.0]
goal = [0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 1.0]
""",
}
#: Two pairs that do not interact: solved apart, on two collocation meshes, and merged.
TWO_GROUPS = """name = "two-groups"
group = "SE2"
horizon = 5.0
[formation]
graph = "edges"
safety_distance = 0.5
[[agent]]
name = "a"
start = [-2.0, 0.0, 0.0]
goal = [2.0, 1.0, 0.0]
[[agent]]
name = "b"
start = [2.0, 0.0, 3.141592653589793]
goal = [-2.0, -1.0, 3.141592653589793]
[[agent]]
name = "c"
start = [-2.0, 10.0, 0.0]
goal = [2.0, 10.0, 0.0]
[[agent]]
name = "d"
start = [2.0, 10.5, 3.141592653589793]
goal = [-2.0, 10.2, 3.141592653589793]
[[edge]]
agents = ["a", "b"]
[[edge]]
agents = ["c", "d"]
"""
CASES = [(group, method) for group in SCENARIOS for method in ("direct", "indirect")]
#: Results checked through the stages they carry: independent groups, agents planned one by one.
STAGED = [("two-groups", "indirect"), ("SE2", "prioritized")]
#: A small grid keeps each solve under two seconds; the indirect solution has its own mesh.
INTERVALS = 16


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> dict[tuple[str, str], Path]:
    """Result folders as ``lieswarm solve`` writes them, with the scenario copied beside them."""
    root = tmp_path_factory.mktemp("results")
    folders = {}
    for group, method in CASES + STAGED:
        source = root / f"{group}.toml"
        source.write_text(TWO_GROUPS if group == "two-groups" else SCENARIOS[group])
        scenario = lieswarm.load_scenario(source)
        solution = lieswarm.solve(scenario, method=method, intervals=INTERVALS, explore=0)
        assert solution.converged, (group, method, solution.message)
        folder = root / f"{group}-{method}"
        write_outputs(solution, folder, scenario.name, problem=scenario.problem)
        shutil.copy(source, folder / "scenario.toml")
        folders[group, method] = folder
    return folders


def copy_of(results, case, tmp_path: Path) -> Path:
    folder = tmp_path / "result"
    shutil.copytree(results[case], folder)
    return folder


def rewrite_npz(folder: Path, change) -> None:
    """Apply ``change(arrays, metadata)`` to ``solution.npz``'s arrays and metadata in place."""
    path = folder / "solution.npz"
    with np.load(path, allow_pickle=False) as data:
        arrays = {key: np.array(data[key]) for key in data.files}
    metadata = json.loads(str(arrays["metadata"]))
    change(arrays, metadata)
    arrays["metadata"] = np.array(json.dumps(metadata))
    np.savez_compressed(path, **arrays)


def middle(arrays) -> int:
    return arrays["times"].shape[0] // 2


@pytest.mark.parametrize("case", CASES, ids=[f"{g}-{m}" for g, m in CASES])
def test_accepts_a_good_result(results, case):
    verification = verify_result(results[case])
    assert verification.passed, verification.table()
    assert verification.verdict() == "verified: every check holds"
    names = [check.name for check in verification.checks]
    expected = ["on the group", "dynamics", "boundary", "cost", "separation"]
    assert names == expected + (["hamiltonian"] if case[1] == "indirect" else [])
    table = verification.table()
    for name in names:
        assert name in table
    assert "FAIL" not in table


@pytest.mark.parametrize("case", CASES, ids=[f"{g}-{m}" for g, m in CASES])
def test_rejects_a_moved_knot(results, case, tmp_path):
    folder = copy_of(results, case, tmp_path)
    group = group_by_name(case[0])
    # A turn of 1e-3 rad: far above both dynamics tolerances (1e-8 direct, ~1e-6 h continuous).
    turn = np.zeros(group.dimension)
    turn[0] = 1e-3

    def move(arrays, _):
        arrays["configurations_0"][middle(arrays)] = arrays["configurations_0"][middle(arrays)] @ group.exp(turn)

    rewrite_npz(folder, move)
    verification = verify_result(folder)
    assert "dynamics" in verification.failures
    assert "dynamics" in verification.verdict() and verification.verdict().startswith("NOT verified")


@pytest.mark.parametrize("case", CASES, ids=[f"{g}-{m}" for g, m in CASES])
def test_rejects_a_scaled_control(results, case, tmp_path):
    folder = copy_of(results, case, tmp_path)

    def scale(arrays, _):
        arrays["controls_1"] = 1.01 * arrays["controls_1"]

    rewrite_npz(folder, scale)
    verification = verify_result(folder)
    assert "dynamics" in verification.failures
    assert "dynamics" in verification.verdict()


@pytest.mark.parametrize("where", ["summary.json", "solution.npz"])
@pytest.mark.parametrize("case", CASES, ids=[f"{g}-{m}" for g, m in CASES])
def test_rejects_a_changed_cost(results, case, where, tmp_path):
    folder = copy_of(results, case, tmp_path)
    # 1e-4 relative: above the cost tolerances (1e-9 direct, 1e-6 (1 + T/J) continuous).
    if where == "summary.json":
        summary = json.loads((folder / "summary.json").read_text())
        summary["cost"] *= 1 + 1e-4
        (folder / "summary.json").write_text(json.dumps(summary))
    else:

        def change(_, metadata):
            metadata["cost"] *= 1 + 1e-4

        rewrite_npz(folder, change)
    verification = verify_result(folder)
    assert verification.failures == ["cost"]
    assert verification.verdict() == "NOT verified: cost"


@pytest.mark.parametrize("case", CASES, ids=[f"{g}-{m}" for g, m in CASES])
def test_rejects_agents_pushed_inside_their_safety_distance(results, case, tmp_path):
    folder = copy_of(results, case, tmp_path)
    scenario = lieswarm.load_scenario(folder / "scenario.toml")
    group, distance = group_by_name(case[0]), scenario.safety_distance
    offset = np.zeros(group.dimension)
    if case[0] == "SO3":
        offset[2] = 2 * np.arcsin(0.25 * distance)  # pointing directions a chord of d/2 apart
    else:
        offset[1 if case[0] == "SE2" else 3] = 0.5 * distance  # half the safety distance ahead

    def push(arrays, _):
        k = middle(arrays)
        arrays["configurations_1"][k] = arrays["configurations_0"][k] @ group.exp(offset)

    rewrite_npz(folder, push)
    verification = verify_result(folder)
    assert "separation" in verification.failures
    separation = next(check for check in verification.checks if check.name == "separation")
    # The pushed knot is among the samples (the motion after it may pass closer still).
    assert separation.value <= 0.5 * distance * (1 + 1e-9)
    assert "separation" in verification.verdict()


@pytest.mark.parametrize("case", STAGED, ids=[f"{g}-{m}" for g, m in STAGED])
def test_accepts_results_checked_through_their_stages(results, case):
    verification = verify_result(results[case])
    assert verification.passed, verification.table()
    # The team's arrays are tied to the stages' (interpolated from them) by their own row.
    assert [check.name for check in verification.checks][-1] == "merged"


@pytest.mark.parametrize("case", STAGED, ids=[f"{g}-{m}" for g, m in STAGED])
def test_rejects_a_moved_knot_of_a_staged_result(results, case, tmp_path):
    folder = copy_of(results, case, tmp_path)
    turn = group_by_name("SE2").exp(np.array([1e-3, 0.0, 0.0]))
    # A knot of agent b's own stage (a merged team's other knots interpolate between them).
    stage = lieswarm.Solution.load(folder / "solution.npz").stages.get("group:a+b")

    def move(arrays, _):
        times = arrays["times"]
        k = middle(arrays) if stage is None else int(np.argmin(np.abs(times - stage.times[len(stage.times) // 2])))
        arrays["configurations_1"][k] = arrays["configurations_1"][k] @ turn

    rewrite_npz(folder, move)
    assert verify_result(folder).failures == ["merged"]


@pytest.mark.parametrize("case", STAGED, ids=[f"{g}-{m}" for g, m in STAGED])
def test_rejects_a_changed_cost_of_a_staged_result(results, case, tmp_path):
    folder = copy_of(results, case, tmp_path)
    summary = json.loads((folder / "summary.json").read_text())
    summary["cost"] *= 1 + 1e-4
    (folder / "summary.json").write_text(json.dumps(summary))
    assert verify_result(folder).failures == ["cost"]


@pytest.mark.parametrize("case", [("SE2", "direct"), ("SE3", "indirect")], ids=["SE2-direct", "SE3-indirect"])
def test_a_nan_in_the_arrays_fails_the_checks_it_reaches(results, case, tmp_path):
    folder = copy_of(results, case, tmp_path)

    def spoil(arrays, _):
        arrays["controls_0"][1, 0] = np.nan

    rewrite_npz(folder, spoil)
    verification = verify_result(folder)
    assert "dynamics" in verification.failures and "cost" in verification.failures


def test_the_tolerances_leave_the_good_results_far_inside(results):
    """The good results sit orders of magnitude inside each tolerance (not at its edge), so the
    tolerances are not tuned to these cases."""
    for case in CASES + STAGED:
        for check in verify_result(results[case]).checks:
            if check.relation == "<=":
                assert check.value <= 1e-2 * check.tolerance, (case, check)


def test_a_scenario_object_or_file_may_be_given(results, tmp_path):
    folder = copy_of(results, ("SE2", "indirect"), tmp_path)
    source = tmp_path / "elsewhere.toml"
    shutil.move(folder / "scenario.toml", source)
    with pytest.raises(VerifyError, match=r"scenario\.toml: missing"):
        verify_result(folder)
    assert verify_result(folder, scenario=source).passed
    assert verify_result(folder, scenario=lieswarm.load_scenario(source)).passed


def test_a_scenario_of_other_agents_is_refused(results, tmp_path):
    folder = copy_of(results, ("SE2", "direct"), tmp_path)
    (folder / "scenario.toml").write_text(SCENARIOS["SE2"].replace('"b"', '"c"'))
    with pytest.raises(VerifyError, match="agents"):
        verify_result(folder)


def run_cli(capsys, *arguments: str) -> tuple[int, str, str]:
    """``lieswarm verify ARGUMENTS`` in this process: exit code, stdout, stderr."""
    code = cli.main(["verify", *arguments])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_cli_exit_codes(results, tmp_path, capsys):
    code, out, _ = run_cli(capsys, str(results["SE3", "indirect"]))
    assert code == 0
    lines = out.splitlines()
    assert lines[0] == "verified: every check holds"
    assert lines[1].split()[:2] == ["check", "value"]

    folder = copy_of(results, ("SE3", "indirect"), tmp_path)
    summary = json.loads((folder / "summary.json").read_text())
    summary["cost"] += 1.0
    (folder / "summary.json").write_text(json.dumps(summary))
    code, out, _ = run_cli(capsys, str(folder))
    assert code == 1
    assert out.splitlines()[0] == "NOT verified: cost"
    assert "FAIL" in out


def test_a_missing_folder_exits_2_in_a_subprocess(tmp_path):
    """As a user runs it: one line naming the folder, exit code 2, no traceback."""
    environment = dict(os.environ, PYTHONPATH=str(SOURCE))
    completed = subprocess.run(
        [sys.executable, "-m", "lieswarm", "verify", str(tmp_path / "nowhere")],
        capture_output=True,
        text=True,
        env=environment,
        timeout=120,
    )
    assert completed.returncode == 2
    assert completed.stdout == ""
    assert completed.stderr.splitlines() == [f"RESULT_DIR: no such directory: {str(tmp_path / 'nowhere')!r}"]


@pytest.mark.parametrize("missing", ["solution.npz", "summary.json", "scenario.toml"])
def test_a_missing_file_exits_2(results, tmp_path, capsys, missing):
    folder = copy_of(results, ("SE2", "direct"), tmp_path)
    (folder / missing).unlink()
    code, out, err = run_cli(capsys, str(folder))
    assert code == 2
    assert out == ""
    assert len(err.splitlines()) == 1 and missing in err


def test_an_unreadable_npz_exits_2(results, tmp_path, capsys):
    folder = copy_of(results, ("SE2", "direct"), tmp_path)
    (folder / "solution.npz").write_bytes(b"not a zip file")
    code, _, err = run_cli(capsys, str(folder))
    assert code == 2
    assert len(err.splitlines()) == 1 and "solution.npz" in err


def test_an_invalid_scenario_exits_2(results, tmp_path, capsys):
    folder = copy_of(results, ("SE2", "direct"), tmp_path)
    (folder / "scenario.toml").write_text(SCENARIOS["SE2"].replace("horizon = 4.0", "horizon = -4.0"))
    code, out, err = run_cli(capsys, str(folder))
    assert code == 2
    assert out == "" and "horizon" in err


def test_verify_shares_no_code_with_the_solvers():
    """verify.py imports only the group formulas, the scenario reader and the barrier's type."""
    tree = ast.parse((SOURCE / "lieswarm" / "verify.py").read_text())
    imported = {
        node.module
        for node in ast.walk(tree)
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("lieswarm")
    }
    imported |= {
        alias.name
        for node in ast.walk(tree)
        if isinstance(node, ast.Import)
        for alias in node.names
        if alias.name.startswith("lieswarm")
    }
    assert imported <= {
        "lieswarm.groups",
        "lieswarm.groups.batched",
        "lieswarm.io.scenario",
        "lieswarm.model.potentials",
    }


#: The SE(2) side step with a pillar above a's way and one below b's (acting on b only).
OBSTACLES = (
    SCENARIOS["SE2"]
    + """[[obstacle]]
name = "pillar"
center = [0.0, 2.0]
radius = 0.5
[[obstacle]]
name = "low"
center = [0.0, -2.2]
radius = 0.4
agents = ["b"]
"""
)


@pytest.fixture(scope="module")
def obstacle_results(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("obstacles")
    source = root / "pillars.toml"
    source.write_text(OBSTACLES)
    scenario = lieswarm.load_scenario(source)
    folders = {}
    for method in ("direct", "indirect", "prioritized"):
        solution = lieswarm.solve(scenario, method=method, intervals=INTERVALS, explore=0)
        assert solution.converged, (method, solution.message)
        folders[method] = root / method
        write_outputs(solution, folders[method], scenario.name, problem=scenario.problem)
        shutil.copy(source, folders[method] / "scenario.toml")
    return folders


@pytest.mark.parametrize("method", ["direct", "indirect", "prioritized"])
def test_obstacle_clearances_are_checked_and_their_potentials_costed(obstacle_results, method, tmp_path):
    verification = verify_result(obstacle_results[method])
    assert verification.passed, verification.table()
    clearance = next(check for check in verification.checks if check.name == "obstacle clearance")
    assert clearance.relation == ">=" and clearance.value > clearance.tolerance
    # The same motion against a scenario whose pillar sits on a's way (its start and goal still
    # outside): the clearance fails, and so does the cost (V = +inf inside).
    moved = tmp_path / "moved.toml"
    moved.write_text(OBSTACLES.replace("center = [0.0, 2.0]", "center = [0.0, 0.5]"))
    verification = verify_result(obstacle_results[method], moved)
    assert "obstacle clearance" in verification.failures
    assert "cost" in verification.failures
