"""The meaning of a scenario's values, one checker per section.

Each checker takes the tables :func:`lieswarm.io.schema.read_tables` returned and gives what it
derives (where there is something) and its error lines, ``"field: expected ..."``, so that
:func:`lieswarm.io.scenario.parse_scenario` can report every problem of the file at once.
"""

from __future__ import annotations

import os

import numpy as np

from lieswarm.groups import MatrixLieGroup
from lieswarm.io.schema import ScenarioFile, obstacle_label
from lieswarm.model.obstacles import Obstacle
from lieswarm.model.potentials import UNIT_TOLERANCE

__all__ = [
    "check_actuated",
    "check_agent_names",
    "check_chords",
    "check_edges",
    "check_metric",
    "check_name",
    "check_obstacles",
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


def check_obstacles(
    table: ScenarioFile, group: MatrixLieGroup, names: dict[str, int], poses: list[dict[str, np.ndarray]]
) -> tuple[list[Obstacle], list[str]]:
    """The ``[[obstacle]]`` tables as :class:`~lieswarm.model.obstacles.Obstacle` balls (theory §9),
    and their errors, each naming the obstacle (``obstacle "pillar-1".radius: ...``).

    A centre holds the group's position (SE2: ``[x, y]``; SE3: ``[x, y, z]``; SO3: a unit
    direction, to :data:`~lieswarm.model.potentials.UNIT_TOLERANCE`); an SO3 radius is a chord
    below 2; ``agents`` names known agents; no agent (of those it acts on) starts or ends inside
    (``poses``: each agent's valid ``start`` and ``goal``, from :func:`check_poses`).
    """
    obstacles: list[Obstacle] = []
    errors: list[str] = []
    seen: dict[str, int] = {}
    dimension, kind = group.position_dimension, group.position_kind
    axes = ["x", "y", "z"][:dimension]
    for index, entry in enumerate(table.obstacle):
        name = entry.name or f"obstacle-{index + 1}"
        label = obstacle_label(name)
        found = len(errors)
        if name in seen:
            errors.append(
                f"{label}.name: expected a unique name, obstacles {seen[name] + 1} and {index + 1} are both {name!r}"
            )
        seen.setdefault(name, index)
        center = np.asarray(entry.center, dtype=float)
        if center.shape != (dimension,):
            errors.append(
                f"{label}.center: expected {dimension} numbers [{', '.join(axes)}] for {group.name}, got {center.size}"
            )
        elif kind == "direction":
            length = float(np.linalg.norm(center))
            if abs(length - 1.0) > UNIT_TOLERANCE:
                errors.append(
                    f"{label}.center: expected a unit direction for {group.name} (length within {UNIT_TOLERANCE:g} "
                    f"of 1), got length {length:.9g}"
                )
        if kind == "direction" and entry.radius >= 2:
            errors.append(
                f"{label}.radius: expected a chord length < 2 on the unit sphere for {group.name}, got {entry.radius:g}"
            )
        if entry.agents is not None:
            unknown = [agent for agent in entry.agents if agent not in names]
            if unknown:
                errors.append(f"{label}.agents: names unknown agent {unknown[0]!r}; agents are {list(names)}")
            elif not entry.agents:
                errors.append(f"{label}.agents: expected at least one agent name (leave it out for every agent)")
        if len(errors) > found:
            continue
        obstacle = Obstacle.ball(name, center, entry.radius, entry.sigma, entry.agents)
        errors += _inside(obstacle, label, table, group, poses)
        obstacles.append(obstacle)
    return obstacles, errors


def _inside(obstacle: Obstacle, label: str, table: ScenarioFile, group, poses) -> list[str]:
    """Errors for the starts and goals inside ``obstacle`` (of the agents it acts on)."""
    errors = []
    radius = obstacle.potential.radius
    for index, agent in enumerate(table.agent):
        if not obstacle.acts_on(agent.name) or index >= len(poses):
            continue
        for key, pose in poses[index].items():
            clearance = obstacle.potential.clearance(group.position(group.from_pose(pose)))
            if not clearance > 0:
                errors.append(
                    f"agent[{index}].{key}: {agent.name!r} is inside {label} ({clearance + radius:.6g} from its "
                    f"centre, radius {radius:g}): expected a {key} farther than the radius from the centre"
                )
    return errors
