"""How often the default and ``--explore 16`` reach the cheapest optimum (issues 5 and 21).

The cases of a seed (at least 60): 30 random crossings of 2 to 5 SE(2) agents and the circle swaps
with N = 6 and 10 (the benchmark of issue 5), and 28 teams of the campaign's generator
(``benchmarks/campaign.py``, ``default_rng([seed, index])``): 20 SE(2) crossings and swaps of 3 to
6 agents, 4 SE(3) and 4 SO(3) teams of 2 to 4, with random headings, trace or identity metrics, σ
from 0.2 to 5, random T and a quarter on a random graph.

The reference of each case is the best of two searches:

- **independent** (``benchmarks/reference.py``): 64 starts from random smooth perturbations of the
  agents' straight paths, each solved by ``lieswarm.solvers.direct.solve``; it shares no code with
  the exploration or the guess builders;
- **broad**: ``explore(count=64)`` with its local search (``broad``), without it (``diverse``) and on
  a 30-interval exploration grid (``fine``); ``--searches`` picks which (default ``broad`` alone,
  the one the stored references used: a reference is reused only under the settings it was made with).

"found by" says which of the two reached the reference (within 1e-6 relative): ``independent``,
``broad`` or ``both``. References are stored per seed in
``benchmarks/_out/optima-reference-seed{S}.json`` with a fingerprint of each problem (and of the
reference settings), written after every case; ``--reuse-reference`` takes the stored ones whose
fingerprint matches and computes only the others (so an interrupted run resumes).

Then, on the current code, K = 60, method "direct": the default ``solve`` (its built-in
exploration), ``explore=16`` and a single solve (``explore=0``), with their times (the default's
price is the ratio of the shorter of two runs each of the default and the single solve, and
also its ratio on the work clock ``lieswarm.runtime.work``, which is the same on every run); a method
"reaches" the reference when it converged within 1e-6 (relative) of it. Each miss gets its gap
and the pairs whose winding class differs from the reference's, and the agents whose rotation
class (:func:`rotation_classes`: turning the other way round) differs. Results per seed go to
``benchmarks/_out/optima-seed{S}.json``; ``--markdown`` prints the tables of the seeds given
from those files (nothing is solved).

Usage::

    python benchmarks/optima.py --seeds 7 8 9 --references-only        # the references (hours)
    python benchmarks/optima.py --seeds 7 8 9 --reuse-reference         # measure on stored references
    python benchmarks/optima.py --seeds 7 8 9 --markdown                # the report for RESULTS.md
    python benchmarks/optima.py --blind-spots          # where the independent search beat the broad one
    python benchmarks/optima.py --seeds 7 --reuse-reference --only "random 3" "circle swap N=6"
    python benchmarks/optima.py --seeds 8 9 --reuse-reference --stored-only   # cases with a reference only

Targets: the default reaches the reference on at least 95 % of the cases and is never more than
2 % above it; ``--explore 16`` on at least 98 %; the default at most 8× a single solve on every
case, 4× at the median.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import statistics
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import campaign
import reference
from lieswarm import Agent, Formation, FormationProblem, pipeline, runtime
from lieswarm.explore import explore
from lieswarm.groups import SE2
from lieswarm.io.scenario import parse_scenario
from lieswarm.numerics.windings import winding_classes
from lieswarm.testing import circle_swap

SEED = 7
TOLERANCE = 1e-6
OUT = Path(__file__).resolve().parent / "_out"
# The wider benchmark's campaign teams per seed: SE(2) crossings and swaps of 3 to 6, SE(3), SO(3).
WIDE = {"SE2": 20, "SE3": 4, "SO3": 4}
WIDE_SE2_SIZES = range(3, 7)
SEARCHES = ("broad", "diverse", "fine")
# The stored references use the first alone: on seed 7 it took 27 s a case on average and the 64
# independent starts 31 s (the shared 2-core machine), about 50 min a seed for both.
DEFAULT_SEARCHES = ("broad",)
# Runs of the default and of the single solve per case: their price is the ratio of the shortest.
PRICE_REPEATS = 2
TARGETS = {"default_reach": 0.95, "default_gap": 0.02, "explore16_reach": 0.98, "ratio_max": 8.0, "ratio_median": 4.0}


# ---------------------------------------------------------------- the cases


def random_scenario(rng: np.random.Generator, number: int) -> FormationProblem:
    """Agents that cross: starts on a circle, goals near the antipodes, uneven σ and horizon."""
    while True:
        count = int(rng.integers(2, 6))
        radius = rng.uniform(2.5, 5.0)
        angles = np.sort(rng.uniform(0, 2 * np.pi, size=count))
        agents = []
        for index, angle in enumerate(angles):
            start = radius * np.array([np.cos(angle), np.sin(angle)]) + rng.normal(scale=0.3, size=2)
            goal = -radius * np.array([np.cos(angle), np.sin(angle)]) + rng.normal(scale=0.6, size=2)
            heading = np.arctan2(*(goal - start)[::-1]) + rng.normal(scale=0.3)
            agents.append(
                Agent(
                    f"r{number}_{index}",
                    SE2(),
                    np.array([*start, heading]),
                    np.array([*goal, heading + rng.normal(scale=0.3)]),
                    sigma=float(rng.uniform(0.5, 3.0)),
                )
            )
        problem = FormationProblem(
            agents, float(rng.uniform(6.0, 12.0)), Formation.complete([a.name for a in agents], safety_distance=1.0)
        )
        if not problem.validate():
            starts = np.array([a.start_pose[:2] for a in agents])
            goals = np.array([a.goal_pose[:2] for a in agents])
            gaps = [
                np.linalg.norm(p[i] - p[j]) for p in (starts, goals) for i in range(count) for j in range(i + 1, count)
            ]
            if min(gaps) > 1.5:
                return problem


def wide_cases(seed: int) -> list[tuple[str, FormationProblem]]:
    """The campaign's teams of ``seed`` that the wider benchmark takes (:data:`WIDE`), in index order."""
    wanted = dict(WIDE)
    chosen = []
    index = 0
    while any(wanted.values()):
        case = campaign.generate_case(seed, index)
        index += 1
        if not wanted[case.group] or (case.group == "SE2" and (case.kind == "box" or case.size not in WIDE_SE2_SIZES)):
            continue
        wanted[case.group] -= 1
        problem = parse_scenario(tomllib.loads(case.text), source=f"campaign {case.name}").problem
        chosen.append((f"campaign {case.name} {case.group} {case.kind}", problem))
    return chosen


def benchmark_cases(seed: int, scenarios: int = 30) -> list[tuple[str, FormationProblem]]:
    """Every case of ``seed``: the random crossings, the circle swaps, the campaign's teams."""
    rng = np.random.default_rng(seed)
    cases = [(f"random {k + 1}", random_scenario(rng, k + 1)) for k in range(scenarios)]
    cases += [("circle swap N=6", circle_swap(6)), ("circle swap N=10", circle_swap(10))]
    return cases + wide_cases(seed)


def fingerprint(problem: FormationProblem, settings: dict) -> str:
    """A hash of everything the reference depends on: the problem's numbers and the reference settings."""
    description = {
        "settings": settings,
        "horizon": problem.horizon,
        "agents": [
            {
                "name": agent.name,
                "group": agent.group.name,
                "actuated": list(agent.actuated),
                "metric": np.round(agent.metric_matrix, 12).tolist(),
                "sigma": agent.sigma,
                "start": np.round(np.asarray(agent.start, dtype=float), 12).tolist(),
                "goal": np.round(np.asarray(agent.goal, dtype=float), 12).tolist(),
            }
            for agent in problem.agents
        ],
        "interactions": [
            [item.first, item.second, type(item.potential).__name__, item.potential.parameters().tolist()]
            for item in problem.interactions
        ],
    }
    return hashlib.sha256(json.dumps(description, sort_keys=True).encode()).hexdigest()[:16]


def group_label(problem: FormationProblem) -> str:
    return "/".join(sorted({agent.group.name for agent in problem.agents}))


# ---------------------------------------------------------------- the references


def timed(function, *arguments, **keywords):
    started = time.perf_counter()
    value = function(*arguments, **keywords)
    return value, time.perf_counter() - started


def broad_searches(problem: FormationProblem, arguments) -> dict:
    """The exploration's broad searches chosen by ``--searches``: their best costs, classes and times."""
    K = arguments.intervals
    variants = {
        "broad": {},
        "diverse": {"local_search": False},
        "fine": {"coarse_intervals": min(K, arguments.fine_grid)},
    }
    results, optima, best = {}, set(), None
    for name in arguments.searches:
        search, seconds = timed(explore, problem, count=arguments.broad, intervals=K, **variants[name])
        optima |= {optimum.classes for optimum in search.optima}
        found = search.best
        results[name] = {"best": found.cost if found else None, "time_s": seconds, "distinct": len(search.optima)}
        if found is not None and (best is None or found.cost < best.cost):
            best = found
    return {
        "best": best.cost if best else None,
        "classes": winding_classes(problem, best.solution) if best else {},
        "rotations": rotation_classes(problem, best.solution) if best else {},
        "distinct": len(optima),
        "searches": results,
        "time_s": sum(item["time_s"] for item in results.values()),
    }


def found_by(independent: float | None, broad: float | None) -> tuple[float, str]:
    """The reference cost and which search reached it (within :data:`TOLERANCE`)."""
    costs = {"independent": independent, "broad": broad}
    present = {name: cost for name, cost in costs.items() if cost is not None and np.isfinite(cost)}
    if not present:
        return float("nan"), "none"
    best = min(present.values())
    reached = [name for name, cost in present.items() if cost <= best * (1 + TOLERANCE)]
    return best, "both" if len(reached) == 2 else reached[0]


def reference_record(name: str, problem: FormationProblem, arguments, settings: dict) -> dict:
    """The reference of one case (see the module's docstring), as stored in the cache."""
    search, solution = reference.independent_search(
        problem, name, seed=arguments.seed, starts=arguments.starts, intervals=arguments.intervals
    )
    broad = broad_searches(problem, arguments)
    independent_best = search.best_cost if np.isfinite(search.best_cost) else None
    best, finder = found_by(independent_best, broad["best"])
    search_rotations = rotation_classes(problem, solution) if solution is not None else {}
    return {
        "case": name,
        "fingerprint": fingerprint(problem, settings),
        "group": group_label(problem),
        "agents": problem.size,
        "best": best,
        "found_by": finder,
        "independent": {
            "best": independent_best,
            "classes": search.best_classes,
            "rotations": search_rotations,
            "best_start": search.best_start,
            "converged": search.converged,
            "skipped": search.skipped,
            "redraws": search.redraws,
            "distinct": search.distinct,
            "time_s": search.time_s,
        },
        "broad": broad,
        "classes": search.best_classes if finder == "independent" else broad["classes"],
        "rotations": search_rotations if finder == "independent" else broad["rotations"],
    }


def backfill_rotations(name: str, problem: FormationProblem, record: dict, arguments) -> bool:
    """Add the rotation classes to a reference stored without them, when the independent search
    reached it: its best start is solved again (one solve) and taken only if it lands on the
    stored cost (within :data:`TOLERANCE`). Returns whether ``record`` changed."""
    independent = record["independent"]
    if record["found_by"] not in ("independent", "both") or independent["best_start"] < 0:
        return False
    start = reference.draw_start(
        problem, reference.start_rng(arguments.seed, name, independent["best_start"]), arguments.intervals + 1
    )
    guess = reference.Guess(start.configurations, f"independent start {independent['best_start']}")
    solution = reference.solve(problem, guess=guess, intervals=arguments.intervals)
    if not solution.converged or abs(solution.cost - independent["best"]) > TOLERANCE * abs(independent["best"]):
        return False
    independent["rotations"] = record["rotations"] = rotation_classes(problem, solution)
    return True


def reference_settings(arguments) -> dict:
    return {
        "intervals": arguments.intervals,
        "starts": arguments.starts,
        "broad": arguments.broad,
        "searches": list(arguments.searches),
        "fine_grid": arguments.fine_grid,
        "generator": reference.GENERATOR,
    }


def reference_path(out: Path, seed: int) -> Path:
    return out / f"optima-reference-seed{seed}.json"


def load_references(out: Path, seed: int) -> dict:
    path = reference_path(out, seed)
    return json.loads(path.read_text())["cases"] if path.exists() else {}


def save_references(out: Path, seed: int, records: dict) -> None:
    out.mkdir(parents=True, exist_ok=True)
    document = {"seed": seed, "cases": records}
    temporary = reference_path(out, seed).with_suffix(".tmp")
    temporary.write_text(json.dumps(document, indent=2, default=float))
    temporary.replace(reference_path(out, seed))


def references(cases, arguments) -> dict:
    """The reference of every case: the stored one when ``--reuse-reference`` and its fingerprint
    matches, else computed (and stored at once)."""
    settings = reference_settings(arguments)
    stored = load_references(arguments.out, arguments.seed)
    records = dict(stored)
    for name, problem in cases:
        cached = stored.get(name)
        if arguments.reuse_reference and cached and cached["fingerprint"] == fingerprint(problem, settings):
            if "rotations" not in cached and backfill_rotations(name, problem, cached, arguments):
                save_references(arguments.out, arguments.seed, records)
            continue
        if arguments.stored_only:
            records.pop(name, None)
            print(f"{name}: no matching stored reference, skipped (--stored-only)", flush=True)
            continue
        if arguments.reuse_reference and cached:
            print(f"{name}: stored reference is stale (fingerprint), recomputing", flush=True)
        record = reference_record(name, problem, arguments, settings)
        records[name] = record
        save_references(arguments.out, arguments.seed, records)
        write_blind_spots(arguments.out, arguments.intervals)
        print(
            f"reference {name:>34} N={problem.size} best={record['best']:.8g} by {record['found_by']:<11} "
            f"independent {record['independent']['best']} broad {record['broad']['best']} "
            f"({record['independent']['time_s']:.0f} s + {record['broad']['time_s']:.0f} s)",
            flush=True,
        )
    return records


# ---------------------------------------------------------------- the measurement


def rotation_classes(problem: FormationProblem, solution) -> dict[str, int]:
    """Each agent's rotation class, which the pair windings do not see: SE(2), the integer
    ``n`` of the heading's net turn ``Δθ + 2π n`` (``Δθ ∈ (-π, π]`` the boundary turn: 0 the short
    way, ±1 once more round); SO(3) and SE(3), 0 when the continuous quaternion lift of the
    rotation ends where the short way's does, 1 when it ends at the other sign (π₁(SO(3)) = ℤ₂)."""
    classes = {}
    for agent, path in zip(problem.agents, solution.configurations, strict=True):
        if agent.group.name == "SE2":
            headings = np.unwrap(np.arctan2(path[:, 1, 0], path[:, 0, 0]))
            wrapped = reference.rotation_increment(agent.group, path[0], path[-1], long_way=False)[0]
            classes[agent.name] = round((headings[-1] - headings[0] - wrapped) / (2 * np.pi))
        elif agent.group.name in ("SO3", "SE3"):
            increment = reference.rotation_increment(agent.group, path[0], path[-1], long_way=False)
            short = reference.rotations(reference.ROTATIONS, path[0], increment, np.linspace(0.0, 1.0, 33))
            ends = [lifted(rotations)[-1] for rotations in (path[:, :3, :3], short)]
            classes[agent.name] = 0 if ends[0] @ ends[1] > 0 else 1
    return classes


def lifted(rotations: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(M, 4)`` of rotations ``(M, 3, 3)``, signs chosen to vary continuously."""
    quaternions = np.array([np.asarray(reference.ROTATIONS.to_pose(r), dtype=float) for r in rotations])
    for k in range(1, len(quaternions)):
        if quaternions[k] @ quaternions[k - 1] < 0:
            quaternions[k] = -quaternions[k]
    return quaternions


def class_difference(
    reference_classes: dict, classes: dict, reference_rotations: dict | None = None, rotations: dict | None = None
) -> str:
    """The pairs whose winding class differs, e.g. ``"2 pairs differ: a1-a2 0→-1, a2-a3 -1→0"``,
    and the agents whose rotation class (:func:`rotation_classes`) differs, when both are given."""
    text = pair_difference(reference_classes, classes)
    if reference_rotations and rotations:
        turned = [
            f"{name} {value}→{rotations.get(name)}"
            for name, value in reference_rotations.items()
            if rotations.get(name) != value
        ]
        if turned:
            verb = "agents turn" if len(turned) > 1 else "agent turns"
            text = text.replace(" (another optimum of the class)", "")
            text += f"; {len(turned)} {verb} another way (rotation class, reference→found): " + ", ".join(turned)
    return text


def pair_difference(reference_classes: dict, classes: dict) -> str:
    """The pairs whose winding class differs."""
    changed = [
        f"{label} {reference_classes[label]}→{classes.get(label)}"
        for label in reference_classes
        if classes.get(label) != reference_classes[label]
    ]
    if not changed:
        return "same winding classes (another optimum of the class)"
    verb = "pairs differ" if len(changed) > 1 else "pair differs"
    return f"{len(changed)} {verb} (reference→found): " + ", ".join(changed)


def measured(problem: FormationProblem, solution, seconds: float, record: dict) -> dict:
    best = record["best"]
    reaches = bool(solution.converged and solution.cost <= best * (1 + TOLERANCE))
    entry = {"cost": float(solution.cost), "converged": bool(solution.converged), "reaches": reaches, "time_s": seconds}
    if solution.converged and solution.cost < best * (1 - TOLERANCE):
        entry["below_reference"] = float(1.0 - solution.cost / best)
    if solution.converged and not reaches:
        entry["gap"] = float(solution.cost / best - 1.0)
        entry["reason"] = class_difference(
            record["classes"],
            winding_classes(problem, solution),
            record.get("rotations"),
            rotation_classes(problem, solution),
        )
    elif not solution.converged:
        entry["reason"] = f"not converged: {solution.status.value}"
    return entry


def metered(function, *arguments, **keywords):
    """``function``'s value, its wall time and its work (:func:`lieswarm.runtime.work`, the
    deterministic clock the default's price is measured on)."""
    before = runtime.work()
    value, seconds = timed(function, *arguments, **keywords)
    return value, seconds, runtime.work() - before


def measure(name: str, problem: FormationProblem, record: dict, intervals: int) -> dict:
    """The default, ``explore=16`` and the single solve on one case, against its reference.

    The default and the single solve run twice each, interleaved, and their price is the ratio
    of the shorter wall times (:data:`PRICE_REPEATS`): on a shared machine one run of a 0.05 s
    solve can take three times another. The work-clock ratio is the same on every run."""
    walls: dict[str, list[float]] = {"default": [], "single": []}
    for _ in range(PRICE_REPEATS):
        single, single_s, single_work = metered(
            pipeline.solve, problem, method="direct", intervals=intervals, explore=0
        )
        default, default_s, default_work = metered(pipeline.solve, problem, method="direct", intervals=intervals)
        walls["single"].append(single_s)
        walls["default"].append(default_s)
    default_s, single_s = min(walls["default"]), min(walls["single"])
    sixteen, sixteen_s = timed(pipeline.solve, problem, method="direct", intervals=intervals, explore=16)
    return {
        "case": name,
        "group": record["group"],
        "agents": problem.size,
        "best": record["best"],
        "found_by": record["found_by"],
        "independent_best": record["independent"]["best"],
        "broad_best": record["broad"]["best"],
        "distinct_optima": {"independent": record["independent"]["distinct"], "broad": record["broad"]["distinct"]},
        "default": measured(problem, default, default_s, record),
        "explore16": measured(problem, sixteen, sixteen_s, record),
        "single": measured(problem, single, single_s, record),
        "default_ratio": default_s / single_s,
        "default_work_ratio": default_work / single_work,
        "explore16_ratio": sixteen_s / single_s,
        "default_tried": default.exploration.tried if default.exploration is not None else 0,
    }


def summary_of(rows: list[dict]) -> dict:
    count = len(rows)
    gaps = [row["default"].get("gap", 0.0) for row in rows]
    ratios = [row["default_ratio"] for row in rows]
    works = [row.get("default_work_ratio", float("nan")) for row in rows]
    return {
        "cases": count,
        "default_reach": sum(row["default"]["reaches"] for row in rows) / count,
        "default_max_gap": max(gaps),
        "explore16_reach": sum(row["explore16"]["reaches"] for row in rows) / count,
        "single_reach": sum(row["single"]["reaches"] for row in rows) / count,
        "default_ratio_median": statistics.median(ratios),
        "default_ratio_max": max(ratios),
        "default_work_ratio_median": statistics.median(works),
        "default_work_ratio_max": max(works),
        "found_by": {key: sum(row["found_by"] == key for row in rows) for key in ("independent", "broad", "both")},
    }


def results_path(out: Path, seed: int) -> Path:
    return out / f"optima-seed{seed}.json"


def run_seed(arguments) -> None:
    cases = benchmark_cases(arguments.seed, arguments.scenarios)
    if arguments.only:
        unknown = sorted(set(arguments.only) - {name for name, _ in cases})
        if unknown:
            sys.exit(f"--only: no case named {unknown[0]!r}")
        cases = [(name, problem) for name, problem in cases if name in arguments.only]
    records = references(cases, arguments)
    if arguments.references_only:
        return
    cases = [(name, problem) for name, problem in cases if name in records]
    rows = []
    for name, problem in cases:
        row = measure(name, problem, records[name], arguments.intervals)
        rows.append(row)
        print(
            f"{name:>34} N={problem.size} best={row['best']:.8g} ({row['found_by']})  "
            f"default {'ok ' if row['default']['reaches'] else 'MISS'} ({row['default']['time_s']:.2f} s, "
            f"{row['default_ratio']:.1f}x, work {row['default_work_ratio']:.1f}x)  explore16 {'ok ' if row['explore16']['reaches'] else 'MISS'} "
            f"({row['explore16']['time_s']:.2f} s)  single {'ok ' if row['single']['reaches'] else 'miss'} "
            f"({row['single']['time_s']:.2f} s)",
            flush=True,
        )
    summary = {"seed": arguments.seed, "intervals": arguments.intervals, **summary_of(rows)}
    print(json.dumps(summary, indent=2))
    arguments.out.mkdir(parents=True, exist_ok=True)
    path = (
        results_path(arguments.out, arguments.seed)
        if not arguments.only
        else arguments.out / f"optima-seed{arguments.seed}-only.json"
    )
    path.write_text(json.dumps({"summary": summary, "rows": rows}, indent=2, default=float))


# ---------------------------------------------------------------- the reports


def _gap(entry: dict) -> str:
    return f"+{percent(entry['gap'])}" if "gap" in entry else "(no gap)"


def short_reason(reason: str) -> str:
    """:func:`class_difference`'s text without the pairs' and agents' names: ``"2 pairs, 1 turn"``."""
    if reason.startswith("not converged"):
        return reason
    parts = []
    if not reason.startswith("same winding classes"):
        count = int(reason.split()[0])
        parts.append(f"{count} pair{'s' if count > 1 else ''} flipped")
    if "turn" in reason:
        count = int(reason.split("; ")[-1].split()[0])
        parts.append(f"{count} agent{'s' if count > 1 else ''} turned")
    return ", ".join(parts) or "another optimum of the same class"


def percent(value: float) -> str:
    return f"{100 * value:.1f} %"


def markdown(out: Path, seeds: list[int]) -> str:
    """The tables for RESULTS.md from ``optima-seed{S}.json`` of each seed."""
    lines = [
        "| seed | cases | default reaches | max gap | `--explore 16` reaches | price median | price max | "
        "work-clock price median | max | reference found by (independent / broad / both) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    misses, expensive = [], []
    for seed in seeds:
        path = results_path(out, seed)
        if not path.exists():
            lines.append(f"| {seed} | not measured | | | | | | | | |")
            continue
        document = json.loads(path.read_text())
        summary, rows = document["summary"], document["rows"]
        by = summary["found_by"]
        lines.append(
            f"| {seed} | {summary['cases']} | {percent(summary['default_reach'])} | "
            f"{percent(summary['default_max_gap'])} | {percent(summary['explore16_reach'])} | "
            f"{summary['default_ratio_median']:.1f}× | {summary['default_ratio_max']:.1f}× | "
            f"{summary.get('default_work_ratio_median', float('nan')):.1f}× | "
            f"{summary.get('default_work_ratio_max', float('nan')):.1f}× | "
            f"{by['independent']} / {by['broad']} / {by['both']} |"
        )
        for row in rows:
            if row["default_ratio"] > TARGETS["ratio_max"]:
                expensive.append(
                    f"- seed {seed}, {row['case']} ({row['agents']} agents): {row['default']['time_s']:.2f} s against "
                    f"{row['single']['time_s']:.2f} s ({row['default_ratio']:.1f}×; work clock "
                    f"{row.get('default_work_ratio', float('nan')):.1f}×)"
                )
        for method, label in (("default", "default"), ("explore16", "`--explore 16`")):
            missed = [
                f"{row['case']} {_gap(row[method])} ({short_reason(row[method].get('reason', ''))}; "
                f"{row['agents']} agents, reference by {row['found_by']})"
                for row in rows
                if not row[method]["reaches"]
            ]
            if missed:
                misses.append(f"- **seed {seed}, {label}** ({len(missed)}): " + "; ".join(missed))
    targets = (
        f"Targets: default reaches ≥ {percent(TARGETS['default_reach'])} and never > "
        f"{percent(TARGETS['default_gap'])} above; `--explore 16` ≥ {percent(TARGETS['explore16_reach'])}; "
        f"default ≤ {TARGETS['ratio_max']:g}× a single solve on every case, median ≤ {TARGETS['ratio_median']:g}×."
    )
    lines += [
        "",
        targets,
        "",
        "Misses: the gap above the reference, how the class differs from it." if misses else "No misses.",
        "",
        *misses,
    ]
    bound = f"{TARGETS['ratio_max']:g}× a single solve"
    lines += ["", f"Over {bound} ({len(expensive)}):" if expensive else f"None over {bound}.", "", *expensive]
    return "\n".join(lines) + "\n"


def winning_draws(seed: int, record: dict, intervals: int) -> str:
    """What the independent start that found the case's best drew, agent by agent."""
    problems = dict(benchmark_cases(seed))
    problem = problems.get(record["case"])
    if problem is None or record["independent"]["best_start"] < 0:
        return ""
    drawn = reference.describe_start(problem, seed, record["case"], record["independent"]["best_start"], intervals + 1)
    return "; ".join(f"{name}: {text}" for name, text in drawn.items())


def blind_spots(out: Path, intervals: int = 60) -> str:
    """The cases where the independent search beat the broad exploration, from every stored reference
    (then ``blind-spots-notes.md`` of ``out``, the diagnosis written by hand, when it exists)."""
    lines = [
        "# Blind spots of the exploration",
        "",
        "Cases where the independent multi-start search (benchmarks/reference.py) found a cheaper optimum",
        "than the broad searches (explore(count=64) variants), from benchmarks/_out/optima-reference-seed*.json.",
        "",
    ]
    found = 0
    for path in sorted(out.glob("optima-reference-seed*.json")):
        document = json.loads(path.read_text())
        for record in document["cases"].values():
            independent, broad = record["independent"]["best"], record["broad"]["best"]
            if independent is None or (broad is not None and independent >= broad * (1 - TOLERANCE)):
                continue
            found += 1
            gap = f"broad {percent(broad / independent - 1)} above" if broad else "broad found nothing"
            difference = class_difference(
                record["independent"]["classes"],
                record["broad"]["classes"],
                record["independent"].get("rotations"),
                record["broad"].get("rotations"),
            )
            lines.append(
                f"- seed {document['seed']}, {record['case']} ({record['group']}, {record['agents']} agents): "
                f"independent {independent:.8g} (start {record['independent']['best_start']}), "
                f"broad {broad if broad is None else f'{broad:.8g}'} ({gap}); {difference}"
            )
            lines.append(f"  - the winning start drew: {winning_draws(document['seed'], record, intervals)}")
    total = sum(len(json.loads(p.read_text())["cases"]) for p in out.glob("optima-reference-seed*.json"))
    lines.insert(5, f"{found} of {total} cases so far.\n")
    notes = out / "blind-spots-notes.md"
    if notes.exists():
        lines += ["", notes.read_text().rstrip()]
    return "\n".join(lines) + "\n"


def write_blind_spots(out: Path, intervals: int = 60) -> None:
    (out / "blind-spots.md").write_text(blind_spots(out, intervals))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[SEED])
    parser.add_argument("--intervals", type=int, default=60)
    parser.add_argument("--starts", type=int, default=reference.STARTS, help="independent starts per case")
    parser.add_argument("--broad", type=int, default=64, help="guesses of each broad search")
    parser.add_argument(
        "--searches",
        nargs="+",
        choices=SEARCHES,
        default=list(DEFAULT_SEARCHES),
        help="broad searches (default: broad)",
    )
    parser.add_argument("--fine-grid", type=int, default=30)
    parser.add_argument("--scenarios", type=int, default=30)
    parser.add_argument("--reuse-reference", action="store_true", help="take stored references that still match")
    parser.add_argument("--references-only", action="store_true", help="compute and store the references only")
    parser.add_argument(
        "--stored-only", action="store_true", help="with --reuse-reference: skip cases without a matching reference"
    )
    parser.add_argument("--only", nargs="+", metavar="CASE", help="these cases only (results to *-only.json)")
    parser.add_argument("--out", type=Path, default=OUT, help="folder of the caches and results")
    parser.add_argument("--blind-spots", action="store_true", help="rewrite _out/blind-spots.md from the references")
    parser.add_argument("--markdown", action="store_true", help="print the report from the stored results")
    arguments = parser.parse_args()
    if arguments.blind_spots:
        write_blind_spots(arguments.out, arguments.intervals)
        print((arguments.out / "blind-spots.md").read_text(), end="")
        return
    if arguments.markdown:
        print(markdown(arguments.out, arguments.seeds), end="")
        return
    for seed in arguments.seeds:
        arguments.seed = seed
        run_seed(arguments)


if __name__ == "__main__":
    main()
