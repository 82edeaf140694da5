"""What ``lieswarm solve`` writes: ``summary.json``, ``trajectory.csv``, ``solution.npz`` and
``alternatives.json``, and the checks on the output directory made before solving."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from lieswarm.groups import GROUPS
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.windings import pair_windings, winding_classes
from lieswarm.solution import Solution, jsonable
from lieswarm.solvers.prioritized import restricted_problem

__all__ = [
    "OUTPUT_FILES",
    "clear_previous_outputs",
    "explorations_of",
    "request_fields",
    "unwritable_reason",
    "write_outputs",
    "write_trajectory_csv",
]

#: Every file ``lieswarm solve`` may write into its output directory.
OUTPUT_FILES = (
    "summary.json",
    "trajectory.csv",
    "solution.npz",
    "alternatives.json",
    "trajectories.png",
    "controls.png",
    "separations.png",
    "animation.gif",
)


def unwritable_reason(directory: Path) -> str | None:
    """Why the outputs could not be written into ``directory`` (checked before solving), or None."""
    if directory.exists():
        if not directory.is_dir():
            return f"expected a directory for the outputs, {str(directory)!r} is a file"
        return None if os.access(directory, os.W_OK) else f"cannot write into {str(directory)!r} (permission denied)"
    parent = directory.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        return f"cannot create {str(directory)!r}: {str(parent)!r} is a file"
    if not os.access(parent, os.W_OK | os.X_OK):
        return f"cannot create {str(directory)!r}: {str(parent)!r} is not writable"
    return None


def clear_previous_outputs(directory: Path) -> None:
    """Remove the :data:`OUTPUT_FILES` of an earlier run from ``directory``.

    Files an earlier run left would sit beside a new run's as if they described it. Only a
    directory that holds a ``summary.json`` is one a run wrote: elsewhere (``--out .``) a user's
    own ``controls.png`` is kept.
    """
    if (directory / "summary.json").is_file():
        for name in OUTPUT_FILES:
            (directory / name).unlink(missing_ok=True)


def request_fields(solution: Solution, method: str, intervals: int) -> dict[str, Any]:
    """The summary fields that record what was asked: the grid K and the method requested.

    A continuous (indirect) solution's own mesh is reported beside K as ``solution_intervals``;
    ``certificate`` is null when a certificate was due but the indirect stage failed.
    """
    extra: dict[str, Any] = {"intervals": intervals, "requested_method": method}
    if solution.method != "direct" or method != "direct":
        extra["solution_intervals"] = solution.intervals
    if method != "direct" and solution.certificate is None:
        extra["certificate"] = None
    return extra


def write_outputs(
    solution: Solution,
    directory: str | Path,
    scenario_name: str,
    extra: dict | None = None,
    problem: FormationProblem | None = None,
) -> dict:
    """Write ``summary.json``, ``trajectory.csv`` and ``solution.npz`` into ``directory``; with an
    exploration, also ``alternatives.json`` (the other optima found, by cost).

    Returns the summary written.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    summary = {"scenario": scenario_name}
    summary.update(solution.summary())
    summary["solve_time_s"] = float(solution.timings.get("wall_s", solution.timings.get("total_s", float("nan"))))
    summary["nlp_solver"] = solution.stats.get("nlp_solver")
    if problem is not None and list(solution.agent_names) != list(problem.names):
        # A failed prioritized plan holds the agents planned up to the failure only.
        summary["agents_in_solution"] = list(solution.agent_names)
        problem = restricted_problem(problem, [problem.names.index(name) for name in solution.agent_names])
    if problem is not None:
        # Undefined windings (NaN) are null.
        summary["windings"] = {
            label: None if np.isnan(value) else value for label, value in pair_windings(problem, solution).items()
        }
        summary["winding_classes"] = winding_classes(problem, solution)
    explorations = explorations_of(solution)
    if "groups" in solution.stats:
        summary["groups"] = [dict(entry) for entry in solution.stats["groups"]]
    alternatives = []
    for label, exploration in explorations:
        report = {
            "guesses": exploration.tried,
            "converged": exploration.converged,
            "timed_out": exploration.timed_out,
            "distinct_optima": len(exploration.optima),
            "coarse_intervals": exploration.coarse_intervals,
            "time_s": exploration.timings.get("total_s"),
        }
        if label is None:
            summary["exploration"] = report
        else:
            next(entry for entry in summary["groups"] if "+".join(entry["agents"]) == label)["exploration"] = report
        chosen = exploration.best
        alternatives += [
            {**({"group": label} if label is not None else {}), **optimum.to_dict()}
            for optimum in exploration.optima
            if optimum is not chosen
        ]
    if explorations:
        (directory / "alternatives.json").write_text(
            json.dumps(jsonable(alternatives), indent=2, allow_nan=False) + "\n"
        )
    summary.update(extra or {})
    (directory / "summary.json").write_text(json.dumps(jsonable(summary), indent=2, allow_nan=False) + "\n")
    write_trajectory_csv(solution, directory / "trajectory.csv")
    solution.save(directory / "solution.npz")
    return summary


def explorations_of(solution: Solution) -> list[tuple[str | None, Any]]:
    """The explorations behind a solution: ``[(None, exploration)]``, or for a team solved as
    independent groups one ``(group label, exploration)`` per group that explored."""
    if getattr(solution, "exploration", None) is not None:
        return [(None, solution.exploration)]
    return [
        (name.removeprefix("group:"), stage.exploration)
        for name, stage in solution.stages.items()
        if name.startswith("group:") and getattr(stage, "exploration", None) is not None
    ]


def write_trajectory_csv(solution: Solution, path: Path) -> None:
    """One row per (t, agent): pose coordinates and controls.

    Direct solutions hold constant controls on each interval; the row at a knot carries the
    control of the interval that starts there (the last knot repeats the last interval's).
    """
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        labels = []
        for name in dict.fromkeys(solution.group_names):
            group_type = GROUPS.get(name)
            labels.append(group_type.pose_labels if group_type else None)
        width = max(control.shape[1] for control in solution.controls)
        pose_width = max(poses.shape[1] for poses in solution.poses)
        pose_header = list(labels[0]) if len(labels) == 1 and labels[0] else [f"q{i}" for i in range(pose_width)]
        writer.writerow(["t", "agent", *pose_header, *[f"u{i + 1}" for i in range(width)]])
        for index, name in enumerate(solution.agent_names):
            poses = solution.poses[index]
            controls = solution.controls[index]
            for k, t in enumerate(solution.times):
                if solution.control_times.shape[0] == solution.times.shape[0]:
                    control = controls[k]
                else:
                    control = controls[min(k, controls.shape[0] - 1)]
                writer.writerow(
                    [
                        f"{t:.12g}",
                        name,
                        *[f"{value:.12g}" for value in poses[k]],
                        *[
                            f"{value:.12g}"
                            for value in np.pad(control, (0, width - control.size), constant_values=np.nan)
                        ],
                    ]
                )
