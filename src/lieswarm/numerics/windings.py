"""Windings: which way each pair of agents goes around each other (the homotopy class).

For a pair ``(i, j)`` the winding is the net turn of ``p_j − p_i`` over ``[0, T]``, in turns.
Start and goal fix it up to an integer: ``w = w₀ + n`` with ``w₀ ∈ (−½, ½]`` the turn between
the boundary relative vectors. The integer ``n`` (the winding *class*) is what separates local
optima that pass left from those that pass right, or that loop around once more.

Positions are planar for SE(2); SE(3) uses the projection on the x-y plane; SO(3) pointing
agents use their pointing directions projected on the plane normal to the pair's mean pointing
direction over the motion (``docs/theory.md``).

An agent and an obstacle with a centre (:class:`~lieswarm.model.potentials.ObstacleBarrier`)
wind like a pair whose second agent stands at the centre: the winding of ``c − p_i`` in the same
plane (:func:`obstacle_windings`), labelled ``"agent@obstacle"``; which side of the obstacle the
agent passes is its class.

The pair windings do not see an agent that turns the other way: each agent also has a rotation
class (:func:`rotation_classes`), and the class key (:func:`signature`) holds the pairs', the
obstacles' and the rotations'.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from lieswarm.groups import SO3
from lieswarm.model.potentials import is_obstacle_barrier
from lieswarm.model.problem import FormationProblem
from lieswarm.solution import Solution

__all__ = [
    "class_difference",
    "obstacle_classes",
    "obstacle_plane",
    "obstacle_side",
    "obstacle_windings",
    "pair_windings",
    "quaternion_lift",
    "rotation_angles",
    "rotation_classes",
    "signature",
    "signature_of",
    "winding_classes",
    "winding_plane",
]

# Boundary relative vectors at (numerically) opposite directions: w₀ is then taken as +½, so
# that "pass left" (w = +½) and "pass right" (w = −½) land in classes 0 and −1.
_HALF_TURN_TOLERANCE = 1e-9


def winding_plane(group_i, group_j, p_i: np.ndarray, p_j: np.ndarray) -> np.ndarray:
    """The ``(2, dim)`` projection onto the plane in which the pair's winding is measured.

    The identity for planar positions; for two SO(3) pointing agents an orthonormal frame of
    the plane normal to their mean pointing direction over ``p_i``, ``p_j`` ``(M, 3)``; the
    x-y plane otherwise (SE(3)).
    """
    dimension = p_i.shape[1]
    if dimension == 2:
        return np.eye(2)
    if group_i.name == "SO3" and group_j.name == "SO3":
        axis = np.mean(p_i + p_j, axis=0)
        if np.linalg.norm(axis) < 1e-9:
            axis = np.array([0.0, 0.0, 1.0])
        axis = axis / np.linalg.norm(axis)
        # An orthonormal frame (e1, e2) of the plane normal to the axis.
        helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = np.cross(axis, helper)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(axis, e1)
        return np.stack([e1, e2])
    return np.eye(dimension)[:2]


def obstacle_plane(group, center: np.ndarray) -> np.ndarray:
    """The ``(2, dim)`` projection onto the plane in which an agent's winding about an obstacle
    centred at ``center`` ``(dim,)`` is measured: :func:`winding_plane` of a pair whose two
    members stand at the centre. The plane itself for SE(2), x-y for SE(3); for SO(3) the plane
    normal to the centre's direction, on which ``c − p`` turns as ``p`` goes round ``c`` on the
    sphere (the same plane for every motion, so that start and goal fix the winding up to an
    integer)."""
    points = np.asarray(center, dtype=float)[None, :]
    return winding_plane(group, group, points, points)


def _planar(problem: FormationProblem, first: int, second: int, configurations: Sequence[np.ndarray]) -> np.ndarray:
    """The relative vector ``p_j − p_i`` in the plane used for the winding, ``(M, 2)``."""
    group_i = problem.agents[first].group
    group_j = problem.agents[second].group
    p_i = group_i.positions(configurations[first])
    p_j = group_j.positions(configurations[second])
    return (p_j - p_i) @ winding_plane(group_i, group_j, p_i, p_j).T


def _turns(relative: np.ndarray) -> float:
    angles = np.unwrap(np.arctan2(relative[:, 1], relative[:, 0]))
    return float((angles[-1] - angles[0]) / (2 * np.pi))


def _boundary_turn(relative: np.ndarray) -> float:
    start, end = relative[0], relative[-1]
    angle = np.arctan2(start[0] * end[1] - start[1] * end[0], start @ end) / (2 * np.pi)
    if abs(abs(angle) - 0.5) < _HALF_TURN_TOLERANCE:
        angle = 0.5
    return float(angle)


#: A projected relative vector shorter than this fraction of the pair's distance has no
#: direction to speak of (SE(3) bodies stacked above each other, or one passing right over the
#: other): the winding is undefined. Samples only see the projection at their own times: a pass
#: whose x-y offset crosses zero between two of them shows as a small offset (0.005 against a
#: 0.5 distance in a head-on overpass), so the bar is 5 %, not rounding.
_DEGENERATE_PROJECTION = 0.05


def _relatives(problem: FormationProblem, configurations: Sequence[np.ndarray]):
    """``("a-b", relative vector (M, 2) or None)`` for every interacting pair with positions;
    None where the projection on the winding plane degenerates somewhere."""
    for first, second in problem.distance_pairs:
        label = problem.pair_label(first, second)
        relative = _planar(problem, first, second, configurations)
        group_i, group_j = problem.agents[first].group, problem.agents[second].group
        distance = np.linalg.norm(
            group_j.positions(configurations[second]) - group_i.positions(configurations[first]), axis=1
        )
        if np.any(np.linalg.norm(relative, axis=1) <= _DEGENERATE_PROJECTION * distance):
            relative = None
        yield label, relative


def _classes(problem: FormationProblem, configurations: Sequence[np.ndarray]) -> dict[str, int]:
    return _classes_of(_relatives(problem, configurations))


def _classes_of(relatives) -> dict[str, int]:
    # An undefined winding has a single class, 0.
    return {
        label: 0 if relative is None else int(round(_turns(relative) - _boundary_turn(relative)))  # noqa: RUF046 (NumPy scalar)
        for label, relative in relatives
    }


def _obstacle_relatives(problem: FormationProblem, configurations: Sequence[np.ndarray]):
    """``("agent@obstacle", c − p_i (M, 2) or None)`` for every term of an obstacle with a centre
    (an :class:`~lieswarm.model.potentials.ObstacleBarrier`) on an agent with positions: the
    pair's relative vector with a partner standing at the centre, on the pair's winding plane
    (:func:`obstacle_plane`: x-y for SE(3), normal to ``c`` for SO(3)); None where the projection
    degenerates, as for the pairs."""
    for term in problem.obstacle_terms:
        group = problem.agents[term.agent].group
        if not is_obstacle_barrier(term.potential) or not group.position_dimension:
            continue
        positions = group.positions(np.asarray(configurations[term.agent], dtype=float))
        center = np.repeat(np.asarray(term.potential.center, dtype=float)[None, :], len(positions), axis=0)
        offset = center - positions
        relative = offset @ obstacle_plane(group, center[0]).T
        if np.any(np.linalg.norm(relative, axis=1) <= _DEGENERATE_PROJECTION * np.linalg.norm(offset, axis=1)):
            relative = None
        yield problem.obstacle_label(term), relative


def obstacle_windings(problem: FormationProblem, configurations: Sequence[np.ndarray]) -> dict[str, float]:
    """The winding (turns) of every agent about every obstacle with a centre that acts on it,
    keyed ``"agent@obstacle"``: the net turn of ``c − p_i`` on the obstacle's winding plane
    (:func:`obstacle_plane`), as for a pair whose partner stands at the centre; NaN where it is
    undefined. An agent passing an obstacle without looping has ``|w| < 1``: ``w < 0`` (clockwise)
    when it goes round the obstacle's left, as seen along its way (:func:`obstacle_side`).

    Parameters
    ----------
    configurations
        One ``(M, n, n)`` array per agent, in the problem's agent order.
    """
    return {
        label: float("nan") if relative is None else _turns(relative)
        for label, relative in _obstacle_relatives(problem, configurations)
    }


def obstacle_classes(problem: FormationProblem, configurations: Sequence[np.ndarray]) -> dict[str, int]:
    """The integer class ``n = round(w − w₀)`` of every agent-obstacle winding
    (:func:`obstacle_windings`), keyed ``"agent@obstacle"``: passing on the left and on the right
    are two classes."""
    return _classes_of(_obstacle_relatives(problem, configurations))


def obstacle_side(winding: float) -> str:
    """``"left"`` or ``"right"``: the side of the obstacle an agent with this winding
    (:func:`obstacle_windings`) goes round, as seen along its way (clockwise is the left);
    ``"undefined"`` for NaN."""
    if np.isnan(winding):
        return "undefined"
    return "left" if winding < 0 else "right"


def pair_windings(problem: FormationProblem, solution: Solution) -> dict[str, float]:
    """The winding (turns) of every interacting pair, keyed ``"a-b"``; NaN where it is undefined
    (the pair's relative vector vanishes on its winding plane somewhere)."""
    return {
        label: float("nan") if relative is None else _turns(relative)
        for label, relative in _relatives(problem, _full_configurations(problem, solution))
    }


def winding_classes(problem: FormationProblem, solution: Solution) -> dict[str, int]:
    """The integer class ``n = round(w − w₀)`` of every interacting pair."""
    return _classes(problem, _full_configurations(problem, solution))


def rotation_classes(problem: FormationProblem, configurations: Sequence[np.ndarray]) -> dict[str, int]:
    """Each agent's rotation class, keyed by name: which way its rotation reaches the goal.

    Start and goal fix an agent's rotation up to its class, which the pair windings do not see
    (an agent turning the other way passes every other agent on the same sides):

    - SE(2): the integer ``round((Δθ_path − Δθ_boundary) / 2π)``, with ``Δθ_path`` the unwrapped
      heading change along the motion and ``Δθ_boundary ∈ (−π, π]`` the turn between start and
      goal headings: 0 the short way, −1 or +1 once round the other way or once more round.
    - SO(3) and SE(3) (the rotation block): 0 when the continuous quaternion lift ``q(t)`` of the
      motion ends on the side of the short way's end, ``q(T) · q_goal ≥ 0`` with ``q_goal`` the
      goal's quaternion signed so that ``q(0) · q_goal ≥ 0``; 1 when it ends at ``−q_goal`` (the
      long way round: π₁(SO(3)) = ℤ₂).
    - Custom groups: 0 (no rotation class).

    Parameters
    ----------
    configurations
        One ``(M, n, n)`` array per agent, in the problem's agent order.
    """
    classes = {}
    for agent, path in zip(problem.agents, configurations, strict=True):
        path = np.asarray(path, dtype=float)
        name = agent.group.name
        if name == "SE2":
            turn = _heading_turn(path)
            classes[agent.name] = int(np.rint((turn - _wrapped(turn)) / (2 * np.pi)))
        elif name in ("SO3", "SE3"):
            lift = quaternion_lift(path[:, :3, :3])
            classes[agent.name] = 0 if lift[-1] @ _short_end(lift[0], path[-1, :3, :3]) >= 0 else 1
        else:
            classes[agent.name] = 0
    return classes


def rotation_angles(problem: FormationProblem, configurations: Sequence[np.ndarray]) -> dict[str, float]:
    """How far each agent turns along its motion, in radians, keyed by name: SE(2) the unwrapped
    heading change ``|Δθ_path|``; SO(3) and SE(3) the angle ``φ ∈ [0, 2π]`` of
    ``q(0)⁻¹ q(T) = (cos φ/2, sin φ/2 a)``, ``q`` the continuous quaternion lift (a rotation
    the long way round turns ``2π − θ`` where the short way turns ``θ``); custom groups 0.

    Parameters
    ----------
    configurations
        One ``(M, n, n)`` array per agent, in the problem's agent order.
    """
    angles = {}
    for agent, path in zip(problem.agents, configurations, strict=True):
        path = np.asarray(path, dtype=float)
        name = agent.group.name
        if name == "SE2":
            angles[agent.name] = abs(_heading_turn(path))
        elif name in ("SO3", "SE3"):
            lift = quaternion_lift(path[:, :3, :3])
            # The scalar and vector parts of q(0)⁻¹ q(T).
            scalar = float(lift[0] @ lift[-1])
            vector = lift[0][0] * lift[-1][1:] - lift[-1][0] * lift[0][1:] - np.cross(lift[0][1:], lift[-1][1:])
            angles[agent.name] = 2.0 * float(np.arctan2(np.linalg.norm(vector), scalar))
        else:
            angles[agent.name] = 0.0
    return angles


def _heading_turn(path: np.ndarray) -> float:
    """The unwrapped heading change ``Δθ_path`` of an SE(2) motion ``(M, 3, 3)``."""
    headings = np.unwrap(np.arctan2(path[:, 1, 0], path[:, 0, 0]))
    return float(headings[-1] - headings[0])


def signature(problem: FormationProblem, solution: Solution) -> tuple[int, ...]:
    """The class key: the classes of all pairs in pair order, then the agent-obstacle classes
    (:func:`obstacle_classes`) in the order of the problem's obstacle terms, then every agent's
    rotation class (:func:`rotation_classes`) in agent order. Equal signatures, same homotopy
    class."""
    return signature_of(problem, _full_configurations(problem, solution))


def signature_of(problem: FormationProblem, configurations: Sequence[np.ndarray]) -> tuple[int, ...]:
    """:func:`signature` of trajectories given as one ``(M, N, N)`` array per agent."""
    pairs = tuple(_classes(problem, configurations).values())
    obstacles = tuple(obstacle_classes(problem, configurations).values())
    return pairs + obstacles + tuple(rotation_classes(problem, configurations).values())


_QUATERNIONS = SO3()


def quaternion_lift(rotations: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(M, 4)`` ``[w, x, y, z]`` of rotations ``(M, 3, 3)``, each sign chosen
    to continue the previous one (the first with ``w ≥ 0``): the motion's continuous lift."""
    lift = np.array([np.asarray(_QUATERNIONS.to_pose(rotation), dtype=float) for rotation in rotations])
    for k in range(1, len(lift)):
        if lift[k] @ lift[k - 1] < 0:
            lift[k] = -lift[k]
    return lift


def _short_end(start: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """The goal rotation's quaternion on the side of ``start`` (the short way's end)."""
    end = np.asarray(_QUATERNIONS.to_pose(goal), dtype=float)
    return end if end @ start >= 0 else -end


def _wrapped(angle: float) -> float:
    """``angle`` taken into ``(−π, π]``."""
    return float(np.pi - (np.pi - angle) % (2 * np.pi))


def _full_configurations(problem: FormationProblem, solution: Solution) -> list[np.ndarray]:
    if solution.agent_names != problem.names:
        raise ValueError(f"solution: expected agents {problem.names}, got {solution.agent_names}")
    return solution.configurations


#: A winding this close to a whole turn counts as one. Start and goal fix each pair's winding up
#: to an integer, so two solutions' windings differ by a whole number of turns to the accuracy of
#: their boundary poses (the NLP tolerance, 1e-8, or better): 1e-6 turns sits well above that and
#: far below any winding a motion has. A pair whose boundary relative vectors point the same way
#: (w₀ = 0) thus has one class that passes, w = 0, and loops in the others, w = ±1.
_WHOLE_TURN_TOLERANCE = 1e-6


def _passes(winding: float) -> bool:
    """Whether a pair with this winding passes without looping: under a whole turn either way."""
    return abs(winding) < 1.0 - _WHOLE_TURN_TOLERANCE


def _listed(items: list[str], limit: int) -> str:
    if len(items) <= limit:
        return ", ".join(items)
    return ", ".join(items[:limit]) + f" and {len(items) - limit} more"


def class_difference(
    windings: Mapping[str, float],
    reference: Mapping[str, float],
    *,
    limit: int = 6,
    rotations: Mapping[str, int] | None = None,
    reference_rotations: Mapping[str, int] | None = None,
    obstacles: Mapping[str, float] | None = None,
    reference_obstacles: Mapping[str, float] | None = None,
) -> str:
    """How the homotopy class of ``windings`` differs from that of ``reference``, in words.

    A pair whose windings differ by one turn and that passes without looping in both (``|w| < 1``:
    they go round each other on opposite sides) is *flipped*; any other change of class is told
    in whole turns of its relative vector, counterclockwise positive. For example
    ``"3 pairs flipped: a1-a4, a2-a4, a4-a7; a1-a2 +1 turn"``, or ``"same class"``. An agent
    whose rotation class (:func:`rotation_classes`) differs by one *turns the other way*
    (``"a2 turns the other way"``); by more, its whole turns are counted (``"a2 +2 turns round"``).
    An agent whose winding about an obstacle (:func:`obstacle_windings`) changed by one turn, passing
    without looping in both, goes round the obstacle's other side, told as the side it takes
    (``"a2 passes pillar-1 on the left"``, :func:`obstacle_side`); other changes in whole turns
    (``"a2 round pillar-1 +1 turn"``).

    Parameters
    ----------
    windings, reference : Mapping[str, float]
        The winding (turns) of every pair, keyed ``"a-b"`` as :func:`pair_windings` gives them
        (NaN where undefined), for the same pairs. The text lists pairs in ``reference``'s order.
    limit : int
        Names at most this many pairs (or agents) in each part of the text; the rest are
        counted (``"... and 4 more"``).
    rotations, reference_rotations : Mapping[str, int], optional
        Every agent's rotation class, keyed by name, for both (agents missing from either are
        not compared); without them the text tells the pairs only.
    obstacles, reference_obstacles : Mapping[str, float], optional
        The agent-obstacle windings (turns), keyed ``"agent@obstacle"`` as
        :func:`obstacle_windings` gives them, for both (labels missing from either are not
        compared).

    Returns
    -------
    str
        One line: the flipped pairs, then the pairs whose winding changed by whole turns, then
        the pairs whose winding is undefined in one of the two, then the obstacles passed on
        the other side or wound round, then the agents that turn the other way or round more;
        ``"same class"`` when none.

    Raises
    ------
    ValueError
        When the two hold different pairs, or ``limit`` is below 1.
    """
    if limit < 1:
        raise ValueError(f"limit: expected at least 1, got {limit}")
    if set(windings) != set(reference):
        raise ValueError(f"windings: expected the pairs {list(reference)}, got {list(windings)}")
    flipped, turned, undefined = [], [], []
    for label, before in reference.items():
        after = windings[label]
        if np.isnan(before) or np.isnan(after):
            if not (np.isnan(before) and np.isnan(after)):
                undefined.append(label)
            continue
        turns = int(np.rint(after - before))
        if turns == 0:
            continue
        if abs(turns) == 1 and _passes(after) and _passes(before):
            flipped.append(label)
        else:
            turned.append(f"{label} {turns:+d} turn{'' if abs(turns) == 1 else 's'}")
    parts = []
    if flipped:
        parts.append(f"{len(flipped)} pair{'' if len(flipped) == 1 else 's'} flipped: {_listed(flipped, limit)}")
    if turned:
        parts.append(_listed(turned, limit))
    if undefined:
        parts.append(f"winding undefined in one: {_listed(undefined, limit)}")
    parts += _obstacle_parts(obstacles or {}, reference_obstacles or {}, limit)
    parts += _rotation_parts(rotations or {}, reference_rotations or {}, limit)
    return "; ".join(parts) or "same class"


def _obstacle_parts(windings: Mapping[str, float], reference: Mapping[str, float], limit: int) -> list[str]:
    """The agents passing an obstacle on its other side, then those winding round it, in words."""
    sides, turned, undefined = [], [], []
    for label, before in reference.items():
        if label not in windings:
            continue
        after = windings[label]
        agent, _, obstacle = label.partition("@")
        if np.isnan(before) or np.isnan(after):
            if not (np.isnan(before) and np.isnan(after)):
                undefined.append(label)
            continue
        turns = int(np.rint(after - before))
        if turns == 0:
            continue
        if abs(turns) == 1 and _passes(after) and _passes(before):
            sides.append(f"{agent} passes {obstacle} on the {obstacle_side(after)}")
        else:
            turned.append(f"{agent} round {obstacle} {turns:+d} turn{'' if abs(turns) == 1 else 's'}")
    parts = [_listed(items, limit) for items in (sides, turned) if items]
    if undefined:
        parts.append(f"obstacle winding undefined in one: {_listed(undefined, limit)}")
    return parts


def _rotation_parts(rotations: Mapping[str, int], reference: Mapping[str, int], limit: int) -> list[str]:
    """The agents that turn the other way, then those turning whole turns more, in words."""
    other_way, rounds = [], []
    for name, before in reference.items():
        if name not in rotations or rotations[name] == before:
            continue
        turns = rotations[name] - before
        if abs(turns) == 1:
            other_way.append(name)
        else:
            rounds.append(f"{name} {turns:+d} turns round")
    parts = []
    if other_way:
        parts.append(f"{_listed(other_way, limit)} turn{'s' if len(other_way) == 1 else ''} the other way")
    if rounds:
        parts.append(_listed(rounds, limit))
    return parts
