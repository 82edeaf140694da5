"""The reliability campaign (issue 20): random scenarios solved as a user would, one subprocess each.

Generator: scenario ``i`` of seed ``s`` is drawn from ``numpy.random.default_rng([s, i])`` alone, so
``--count 20`` gives the first 20 scenarios of the 200 and ``--only 17`` redraws exactly scenario 17.
Of every 20 consecutive indices, 14 are SE(2) teams of 2 to 8 unicycles (random boxes, crossings
through the centre and swaps of places; random headings; trace or identity metric), 3 SE(3) teams
of 2 to 4 (three body rates and a forward speed) and 3 SO(3) teams of 2 to 4 pointing agents. Every
scenario asks for K = 200 intervals, the default (its ``[solver]`` table says so), and has a σ
per agent from 0.2 to 5 (log-uniform), T from 5 to 20, and starts and goals at least 1.5 d apart
pairwise (d the safety distance; for SO(3) the chord between pointing directions). A quarter of the
teams interact only along a random set of edges (some overriding d, never above the team's, or σ);
the others along the complete graph.

Runner: each scenario is written as a TOML file and solved with
``python -m lieswarm solve FILE --method indirect --quiet --out DIR`` in a subprocess. Recorded:
the exit code, the status, message, certificate and cost from ``summary.json``, the wall time, the
child's peak resident memory (``ru_maxrss`` of the child's own rusage, from ``os.wait4``: the
solver runs in that one process), whether stderr holds a "Traceback", and whether ``summary.json``
or ``trajectory.csv`` holds a NaN. A solve over ``--timeout`` seconds is killed and counts as a
failure "timed out". When ``python -m lieswarm verify --help`` exits 0, ``lieswarm verify DIR``
re-checks every certified result (given ``--scenario FILE`` when the result folder holds no
``scenario.toml``) and its verdict is recorded; otherwise "verify: not available".

Outputs in ``--out``: ``scenarios/NNN.toml``, ``runs/NNN/`` (the solver's folders, stdout and
stderr), ``results.jsonl`` (one record per scenario) and ``summary.md`` (the report).

Targets (``--check`` exits 1 unless they hold): at least 98 % certified, every certified result
accepted by ``verify`` when it exists, no crash (an exit code other than 0, 1 or 2, or a signal),
no traceback, no NaN.

Usage::

    python benchmarks/campaign.py [--count 200] [--seed 20] [--workers 1] [--out DIR] [--check]
    python benchmarks/campaign.py --ci --check              # the 20-scenario version .ci/run runs
    python benchmarks/campaign.py --out DIR --only 17 42    # rerun two cases, merged into DIR

``--ci`` runs 20 scenarios of the same generator and seed: the first 20 indices whose team has at
most 4 agents (about 3 minutes on the 2-core machine, against a CI budget of 6).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import csv
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from lieswarm.sweeps.teams import (  # noqa: F401 (the generator, which tests and sweeps take from here too)
    GROUP_SLOTS,
    INTERVALS,
    SEPARATION_FACTOR,
    Case,
    first_cases,
    generate_case,
)
from lieswarm.sweeps.teams import generate as generate_teams

SEED = 20
COUNT = 200
TIMEOUT_S = 600.0
CI_COUNT = 20
CI_MAX_TEAM = 4
CERTIFIED_TARGET = 0.98
POLL_S = 0.05


def generate(count: int = COUNT, seed: int = SEED) -> list[Case]:
    """Scenarios ``0 .. count-1`` of ``seed`` (:func:`lieswarm.sweeps.teams.generate`)."""
    return generate_teams(count, seed)


def ci_cases(seed: int = SEED, count: int = CI_COUNT) -> list[Case]:
    """The CI preset: the first ``count`` scenarios of ``seed`` whose team has at most 4 agents."""
    return first_cases(seed, count, CI_MAX_TEAM)


# ---------------------------------------------------------------- runner


def holds_nan(value) -> bool:
    """Whether a parsed JSON value holds a NaN anywhere."""
    if isinstance(value, float):
        return math.isnan(value)
    if isinstance(value, dict):
        return any(holds_nan(item) for item in value.values())
    if isinstance(value, list):
        return any(holds_nan(item) for item in value)
    return False


def csv_has_nan(path: Path) -> bool:
    """Whether any field of a CSV file reads as NaN."""
    with path.open(newline="") as handle:
        for row in csv.reader(handle):
            for field in row:
                try:
                    if math.isnan(float(field)):
                        return True
                except ValueError:
                    continue
    return False


def run_child(command: list[str], stdout: Path, stderr: Path, timeout: float) -> tuple[int | None, float, float]:
    """Run ``command``; returns its exit code (None when killed at ``timeout``), wall seconds and peak
    resident memory in MiB (``ru_maxrss`` of the child's rusage, from ``os.wait4``; KiB on Linux)."""
    started = time.perf_counter()
    with stdout.open("wb") as out, stderr.open("wb") as err:
        child = subprocess.Popen(command, stdout=out, stderr=err, stdin=subprocess.DEVNULL)
        timed_out = False
        while True:
            pid, status, usage = os.wait4(child.pid, os.WNOHANG)
            if pid:
                break
            if time.perf_counter() - started > timeout:
                child.kill()
                _, status, usage = os.wait4(child.pid, 0)
                timed_out = True
                break
            time.sleep(POLL_S)
    child.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - started
    return (None if timed_out else child.returncode), wall, usage.ru_maxrss / 1024.0


def lieswarm_command(*arguments: str) -> list[str]:
    return [sys.executable, "-m", "lieswarm", *arguments]


def verify_available() -> bool:
    """Whether ``lieswarm verify`` exists (its ``--help`` exits 0)."""
    done = subprocess.run(lieswarm_command("verify", "--help"), capture_output=True, check=False)
    return done.returncode == 0


def verify_command(result: Path, scenario: Path) -> list[str]:
    """``lieswarm verify RESULT``, given the scenario file when ``RESULT`` holds no copy of its own."""
    command = lieswarm_command("verify", str(result))
    return command if (result / "scenario.toml").exists() else [*command, "--scenario", str(scenario)]


def read_outputs(run_dir: Path) -> dict:
    """What a finished solve left in ``run_dir``: status, certificate, cost, NaN and traceback flags."""
    record: dict = {"status": None, "message": None, "certified": False, "cost": None, "failures": []}
    stderr = run_dir / "stderr.txt"
    record["traceback"] = stderr.exists() and "Traceback" in stderr.read_text(errors="replace")
    summary_path = run_dir / "out" / "summary.json"
    trajectory = run_dir / "out" / "trajectory.csv"
    record["nan"] = trajectory.exists() and csv_has_nan(trajectory)
    if summary_path.exists():
        summary = json.loads(summary_path.read_text())
        record["nan"] = record["nan"] or holds_nan(summary)
        certificate = summary.get("certificate") or {}
        record.update(
            status=summary.get("status"),
            message=summary.get("message"),
            cost=summary.get("cost"),
            method=summary.get("method"),
            certified=bool(certificate.get("certified", False)),
            failures=list(certificate.get("failures", [])),
        )
    return record


def reason(record: dict) -> str | None:
    """Why a record is a failure (None when certified and clean)."""
    if record["exit_code"] is None:
        return f"timed out after {record['wall_s']:.0f} s"
    if record["traceback"]:
        return f"traceback (exit {record['exit_code']})"
    if record["nan"]:
        return f"NaN in the outputs (status {record['status']})"
    if record["exit_code"] not in (0, 1, 2):
        return f"crash (exit {record['exit_code']})"
    if not record["certified"]:
        failures = "; ".join(str(item) for item in record["failures"])
        detail = f" [not certified: {failures}]" if failures else ""
        return f"{record['status']}: {record['message']}{detail}"
    if record["verify"] not in ("not available", "accepted"):
        return f"verify: {record['verify']}"
    return None


def run_case(case: Case, out: Path, timeout: float, verify: bool) -> dict:
    """Solve one case in its own subprocess and return its record."""
    scenario = out / "scenarios" / f"{case.name}.toml"
    scenario.parent.mkdir(parents=True, exist_ok=True)
    scenario.write_text(case.text)
    run_dir = out / "runs" / case.name
    # A rerun starts from nothing, so that no earlier summary.json is read as this run's.
    shutil.rmtree(run_dir, ignore_errors=True)
    run_dir.mkdir(parents=True)
    command = lieswarm_command("solve", str(scenario), "--method", "indirect", "--quiet", "--out", str(run_dir / "out"))
    exit_code, wall, memory = run_child(command, run_dir / "stdout.txt", run_dir / "stderr.txt", timeout)
    record = {"index": case.index, "group": case.group, "size": case.size, "kind": case.kind}
    record.update(exit_code=exit_code, wall_s=wall, peak_memory_mib=memory, **read_outputs(run_dir))
    record["verify"] = "not available"
    if verify and record["certified"]:
        command = verify_command(run_dir / "out", scenario)
        try:
            done = subprocess.run(command, capture_output=True, text=True, check=False, timeout=timeout)
        except subprocess.TimeoutExpired:
            record["verify"] = f"timed out after {timeout:.0f} s"
        else:
            verdict = (done.stdout.strip().splitlines() or [""])[0]
            record["verify"] = "accepted" if done.returncode == 0 else f"rejected (exit {done.returncode}): {verdict}"
            record["verify_verdict"] = verdict
    record["reason"] = reason(record)
    return record


def run_cases(cases: list[Case], out: Path, workers: int, timeout: float) -> list[dict]:
    """Every case's record, solved ``workers`` at a time, in index order; progress on stderr.

    The children share the terminal's process group, so Ctrl-C stops the running solves too; the
    cases not yet started are then cancelled and the interrupt propagates."""
    verify = verify_available()
    records = []
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=workers)
    try:
        futures = [pool.submit(run_case, case, out, timeout, verify) for case in cases]
        for done, future in enumerate(concurrent.futures.as_completed(futures), start=1):
            record = future.result()
            records.append(record)
            state = "certified" if record["reason"] is None else record["reason"]
            print(
                f"[{done}/{len(cases)}] {record['index']:03d} {record['group']} n={record['size']}: "
                f"{state} ({record['wall_s']:.1f} s)",
                file=sys.stderr,
                flush=True,
            )
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    return sorted(records, key=lambda record: record["index"])


# ---------------------------------------------------------------- report


def percentile(values: list[float], fraction: float) -> float:
    return float(np.percentile(values, 100 * fraction)) if values else math.nan


def distribution_row(label: str, records: list[dict]) -> str:
    times = [record["wall_s"] for record in records]
    memory = [record["peak_memory_mib"] for record in records]
    certified = sum(record["reason"] is None for record in records)
    return (
        f"| {label} | {len(records)} | {certified} | {statistics.median(times):.1f} | {percentile(times, 0.9):.1f} | "
        f"{max(times):.1f} | {statistics.median(memory):.0f} | {max(memory):.0f} |"
    )


def targets(records: list[dict]) -> dict[str, bool]:
    """Each target of the campaign and whether it holds."""
    certified = [record for record in records if record["certified"]]
    return {
        f"at least {CERTIFIED_TARGET:.0%} certified": len(certified) >= CERTIFIED_TARGET * len(records),
        "every certified result accepted by verify (when it exists)": all(
            record["verify"] in ("accepted", "not available") for record in certified
        ),
        "no crash, traceback or NaN": not any(
            record["traceback"] or record["nan"] or record["exit_code"] not in (0, 1, 2, None) for record in records
        ),
    }


def summary_markdown(records: list[dict]) -> str:
    """The report: the certified fraction, the targets, times and memory by group and size, every failure."""
    certified = sum(record["reason"] is None for record in records)
    verify = {record["verify"] for record in records if record["certified"]}
    lines = [
        f"{certified} / {len(records)} certified and clean ({certified / len(records):.1%}); "
        f"verify: {', '.join(sorted(verify)) or 'no certified result'}.",
        "",
        "| target | met |",
        "|---|---|",
        *(f"| {name} | {'yes' if held else 'no'} |" for name, held in targets(records).items()),
        "",
        "| group | n | cases | certified | time median (s) | p90 | max | peak memory median (MiB) | max |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    lines.append(distribution_row("all | –", records))
    for group in ("SE2", "SE3", "SO3"):
        for size in sorted({record["size"] for record in records if record["group"] == group}):
            chosen = [record for record in records if record["group"] == group and record["size"] == size]
            lines.append(distribution_row(f"{group} | {size}", chosen))
    failures = [record for record in records if record["reason"] is not None]
    lines += ["", f"Failures ({len(failures)}):" if failures else "No failures.", ""]
    for record in failures:
        lines.append(
            f"- {record['index']:03d} ({record['group']}, {record['size']} agents, {record['kind']}): {record['reason']}"
        )
    return "\n".join(lines) + "\n"


def load_records(path: Path) -> dict[int, dict]:
    if not path.exists():
        return {}
    return {record["index"]: record for record in map(json.loads, path.read_text().splitlines()) if record}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=COUNT, help="scenarios 0 .. count-1 (default 200)")
    parser.add_argument("--seed", type=int, default=SEED)
    parser.add_argument("--workers", type=int, default=1, help="subprocesses at once (default 1)")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/_out/campaign"))
    parser.add_argument("--timeout", type=float, default=TIMEOUT_S, help="seconds per solve (default 600)")
    parser.add_argument("--check", action="store_true", help="exit 1 unless the targets hold")
    parser.add_argument("--ci", action="store_true", help="the 20-scenario CI preset (teams of up to 4)")
    parser.add_argument("--only", type=int, nargs="+", metavar="INDEX", help="rerun these indices, merged into --out")
    arguments = parser.parse_args()
    if arguments.count < 1 or arguments.workers < 1 or arguments.timeout <= 0:
        parser.error("--count and --workers must be >= 1 and --timeout > 0")
    if arguments.only is not None and min(arguments.only) < 0:
        parser.error("--only: expected indices >= 0")
    if arguments.ci:
        cases = ci_cases(arguments.seed)
    elif arguments.only is not None:
        cases = [generate_case(arguments.seed, index) for index in sorted(set(arguments.only))]
    else:
        cases = generate(arguments.count, arguments.seed)
    arguments.out.mkdir(parents=True, exist_ok=True)
    results = arguments.out / "results.jsonl"
    merged = load_records(results) if arguments.only is not None else {}
    try:
        finished = run_cases(cases, arguments.out, arguments.workers, arguments.timeout)
    except KeyboardInterrupt:
        print("campaign: interrupted (nothing written to results.jsonl)", file=sys.stderr)
        return 130
    for record in finished:
        merged[record["index"]] = record
    records = [merged[index] for index in sorted(merged)]
    results.write_text("".join(json.dumps(record) + "\n" for record in records))
    report = summary_markdown(records)
    (arguments.out / "summary.md").write_text(report)
    print(report)
    return 1 if arguments.check and not all(targets(records).values()) else 0


if __name__ == "__main__":
    sys.exit(main())
