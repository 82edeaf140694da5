"""The meaning of a scenario's values, one checker per section.

Each checker takes the tables :func:`lieswarm.io.schema.read_tables` returned and gives what it
derives (where there is something) and its error lines, ``"field: expected ..."``, so that
:func:`lieswarm.io.scenario.parse_scenario` can report every problem of the file at once.
"""

from __future__ import annotations

import os

import numpy as np

from lieswarm.groups import MatrixLieGroup
from lieswarm.io.schema import ScenarioFile

__all__ = [
    "check_actuated",
    "check_agent_names",
    "check_chords",
    "check_edges",
    "check_metric",
    "check_name",
    "check_poses",
    "check_solver",
]


def check_actuated(table: ScenarioFile, group: MatrixLieGroup) -> tuple[tuple[int, ...], list[str]]:
    """The actuated basis indices (the group's default when the file gives none) and their errors."""
    if table.actuated is None:
        return group.default_actuated, []
    actuated = tuple(table.actuated)
    if not actuated:
        return actuated, ["actuated: expected at least one basis index"]
    dimension = group.dimension
    if any(index >= dimension for index in actuated):
        return actuated, [
            f"actuated: expected indices in 0..{dimension - 1} for {group.name} "
            f"({', '.join(group.basis_names)}), got {list(actuated)}"
        ]
    if len(set(actuated)) != len(actuated):
        return actuated, [f"actuated: expected distinct indices, got {list(actuated)}"]
    return actuated, []


def check_metric(table: ScenarioFile, actuated: tuple[int, ...]) -> list[str]:
    """A list of weights holds one per actuated direction."""
    if isinstance(table.metric, list) and len(table.metric) != len(actuated):
        return [
            f"metric: expected {len(actuated)} weights (one per actuated direction {list(actuated)}), "
            f"got {len(table.metric)}"
        ]
    return []


def check_poses(
    table: ScenarioFile, group: MatrixLieGroup, normalize_quaternions: bool
) -> tuple[list[dict[str, np.ndarray]], list[str]]:
    """Each agent's ``start`` and ``goal`` as pose arrays ``(pose_size,)``, where valid, and the errors.

    With ``normalize_quaternions``, SO3 and SE3 quaternions are rescaled to unit norm.
    """
    labels = ", ".join(group.pose_labels)
    poses: list[dict[str, np.ndarray]] = []
    errors: list[str] = []
    for index, agent in enumerate(table.agent):
        entry = {}
        for key in ("start", "goal"):
            values = np.asarray(getattr(agent, key), dtype=float)
            where = f"agent[{index}].{key}"
            if values.shape != (group.pose_size,):
                errors.append(
                    f"{where}: expected {group.pose_size} numbers [{labels}] for {group.name}, got {values.size}"
                )
                continue
            if normalize_quaternions and group.name in ("SO3", "SE3"):  # SE2 poses have no quaternion
                largest = np.max(np.abs(values[-4:]))
                if largest == 0:
                    errors.append(f"{where}: expected a nonzero quaternion")
                    continue
                if np.isfinite(largest):
                    # Divided by its largest entry first, its norm neither overflows (1e300) nor underflows (1e-200).
                    values[-4:] /= largest
                values = group.normalize_pose(values)
            reason = group.validate_pose(values)
            if reason:
                errors.append(f"{where}: {reason}")
                continue
            entry[key] = values
        poses.append(entry)
    return poses, errors


def check_name(table: ScenarioFile) -> list[str]:
    """The name is the default output directory, ``results/<name>/``: it must stay inside it."""
    separators = sorted({"/", os.sep, os.altsep} - {None})
    if table.name is not None and (
        any(separator in table.name for separator in separators) or table.name in (".", "..")
    ):
        shown = " or ".join(repr(separator) for separator in separators)
        return [f"name: expected a name without {shown} that is not '.' or '..', got {table.name!r}"]
    return []


def check_agent_names(table: ScenarioFile) -> tuple[dict[str, int], list[str]]:
    """Each agent name's index (its first, for a repeated name) and the errors for repeated names."""
    names: dict[str, int] = {}
    errors = []
    for index, agent in enumerate(table.agent):
        if agent.name in names:
            errors.append(
                f"agent[{index}].name: expected a unique name, {agent.name!r} is also agent[{names[agent.name]}]"
            )
        else:
            names[agent.name] = index
    return names, errors


def check_edges(table: ScenarioFile, names: dict[str, int]) -> tuple[dict[frozenset, dict], list[str]]:
    """The valid ``[[edge]]`` tables by unordered pair (``agents``, ``safety_distance``, ``sigma``)
    and the errors of the others."""
    overrides: dict[frozenset, dict] = {}
    errors = []
    for index, edge in enumerate(table.edge):
        where = f"edge[{index}].agents"
        if len(edge.agents) != 2:
            errors.append(f"{where}: expected two agent names, got {len(edge.agents)}")
            continue
        unknown = [name for name in edge.agents if name not in names]
        if unknown:
            errors.append(f"{where}: names unknown agent {unknown[0]!r}; agents are {list(names)}")
            continue
        if edge.agents[0] == edge.agents[1]:
            errors.append(f"{where}: expected two different agents, got {edge.agents[0]!r} twice")
            continue
        key = frozenset(edge.agents)
        if key in overrides:
            errors.append(f"{where}: the pair {edge.agents[0]!r}-{edge.agents[1]!r} is listed twice")
            continue
        overrides[key] = {"agents": tuple(edge.agents), "safety_distance": edge.safety_distance, "sigma": edge.sigma}
    return overrides, errors


def check_chords(table: ScenarioFile) -> list[str]:
    """SO3 safety distances are chords between unit pointing directions: at most 2 (theory §3)."""
    if table.group != "SO3":
        return []
    distances = [("formation.safety_distance", table.formation.safety_distance)] + [
        (f"edge[{index}].safety_distance", edge.safety_distance)
        for index, edge in enumerate(table.edge)
        if edge.safety_distance is not None
    ]
    return [
        f"{where}: expected a chord length < 2 on the unit sphere for SO3 pointing agents, got {distance:g}"
        for where, distance in distances
        if distance >= 2
    ]


def check_solver(table: ScenarioFile, names: dict[str, int]) -> tuple[tuple[str, ...] | None, list[str]]:
    """The ``[solver]`` table's planning order (None when not given) and its errors."""
    errors = []
    priority = None
    if table.solver.priority is not None:
        priority = tuple(table.solver.priority)
        unknown = [name for name in priority if name not in names]
        if unknown:
            errors.append(f"solver.priority: names unknown agent {unknown[0]!r}; agents are {list(names)}")
        elif sorted(priority) != sorted(names):
            errors.append(f"solver.priority: expected every agent exactly once, got {list(priority)}")
    return priority, errors
