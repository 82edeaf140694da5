"""The direct solve's choices: mesh sequencing and the tunnelling grid, which pair-knots get
rows and Hessian terms, which agents are held idle, and when to solve in a local frame."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from lieswarm.groups import SE2, SE3
from lieswarm.guesses import geodesic_guess, positions_of
from lieswarm.model.potentials import is_collision_barrier, is_obstacle_barrier
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.forces import evaluator_of
from lieswarm.solvers.common import DEFAULT_SOLVER, MAX_INTERVALS
from lieswarm.solvers.nlp.settings import IPOPT

__all__ = [
    "ALL_ROWS_AGENTS",
    "COARSE_RELATIVE_MOTION",
    "DISTANT_FACTOR",
    "EXACT_HESSIAN_AGENTS",
    "GRADED_MARGIN",
    "GRADING",
    "HESSIAN_FACTOR",
    "IDLE_GAIN",
    "LOCAL_FRAME_RATIO",
    "NEAR_CHECK_FACTOR",
    "NEAR_FACTOR",
    "boundary_grading",
    "coarse_grid",
    "collides",
    "entry_count",
    "has_distant_pair",
    "hessian_entries",
    "idle_agents",
    "local_frame",
    "merge_paths",
    "near_entries",
    "pair_selections",
    "positions_of_geodesics",
    "resolved_rows",
    "sequenced",
    "starting_grid",
    "tunnelling_grid",
    "widened_selections",
]


# --- paths of the whole team ---------------------------------------------------------------------
def merge_paths(
    problem: FormationProblem,
    free: Sequence[int],
    free_configurations: Sequence[np.ndarray],
    fixed: Sequence[int],
    fixed_configurations: Sequence[np.ndarray],
) -> list[np.ndarray]:
    """Configurations of every agent (in problem order) from the free and fixed parts."""
    merged: list = [None] * problem.size
    for index, path in zip(free, free_configurations, strict=True):
        merged[index] = path
    for index, path in zip(fixed, fixed_configurations, strict=True):
        merged[index] = path
    return merged


def collides(margins: np.ndarray) -> bool:
    """Whether some pair is inside its safety distance (φ <= 0) at an inner knot."""
    inner = margins[:, 1:-1]
    return bool(inner.size) and float(inner.min()) <= 0


# --- which pair-knots get rows φ ≥ ε and Hessian terms -----------------------------------------------
#: Up to this many free agents every pair-knot gets its inequality row φ ≥ ε. Beyond, only the
#: pair-knots within NEAR_FACTOR·d of each other in the starting trajectory do (the barrier keeps
#: the others in the domain; see :mod:`lieswarm.solvers.nlp.pairwise`).
ALL_ROWS_AGENTS = 12
#: Pair-knots within this many safety distances (in the starting trajectory) get rows.
NEAR_FACTOR = 4.0
#: After convergence, an unconstrained pair-knot closer than this many d triggers a re-solve.
NEAR_CHECK_FACTOR = 3.0
#: Beyond this many free agents the Lagrangian Hessian holds only the pair-knots within
#: HESSIAN_FACTOR·d of each other in the starting trajectory or on the geodesics
#: (:func:`hessian_entries`); cost and gradient stay exact, so a converged solution is a KKT
#: point of the full NLP, only the Newton steps on the way leave far pairs' terms out. On the
#: circle swaps (K = 100) this is 3-4 times faster at N = 50 and no slower at N = 30, where the
#: iterations stay the same.
EXACT_HESSIAN_AGENTS = 30
#: The fewest iterations on the 50-agent circle swap among 4, 5, 6 and 8 d.
HESSIAN_FACTOR = 6.0


def near_entries(
    problem: FormationProblem, free: Sequence[int], configurations: Sequence[np.ndarray], factor: float
) -> frozenset:
    """``(interaction, knot)`` entries whose agents are within ``factor × d`` at that knot.

    ``configurations`` holds ``(K+1, N, N)`` per agent (all agents, problem order); interaction
    indices count the interactions that involve a free agent, in problem order.
    """
    interactions, _ = problem.interactions_with(free)
    positions = [
        agent.group.positions(path) if agent.group.position_dimension else None
        for agent, path in zip(problem.agents, configurations, strict=True)
    ]
    selected = set()
    for number, item in enumerate(interactions):
        if positions[item.first] is None or positions[item.second] is None:
            continue
        distance = float(getattr(item.potential, "safety_distance", 1.0))
        gaps = np.linalg.norm(positions[item.first] - positions[item.second], axis=1)
        for k in np.nonzero(gaps < factor * distance)[0]:
            selected.add((number, int(k)))
    return frozenset(selected)


def resolved_rows(pair_rows: str, derivatives: str, free_count: int, solver: str) -> tuple[str, str]:
    """``pair_rows`` (``"auto"``, ``"all"`` or ``"near"``) and ``derivatives`` with ``"auto"`` resolved
    (see :func:`lieswarm.solvers.direct.solve_subset`); ``ValueError`` for a combination that does not work."""
    if pair_rows == "auto":
        pair_rows = "all" if free_count <= ALL_ROWS_AGENTS or solver != IPOPT else "near"
    if derivatives == "auto":
        derivatives = "pairwise" if pair_rows == "near" else "structured"
    if pair_rows == "near" and derivatives != "pairwise":
        raise ValueError("pair_rows: 'near' needs derivatives='pairwise' (or 'auto')")
    return pair_rows, derivatives


def pair_selections(
    problem: FormationProblem,
    free: Sequence[int],
    times: np.ndarray,
    starting: Sequence[np.ndarray],
    fixed: Sequence[int],
    fixed_configurations: Sequence[np.ndarray],
) -> tuple[frozenset, frozenset | None]:
    """The pair-knots that get rows (within :data:`NEAR_FACTOR` d in ``starting``, every agent's
    ``(K+1, N, N)`` in problem order) and, beyond :data:`EXACT_HESSIAN_AGENTS` free agents, those
    whose terms enter the Hessian (:func:`hessian_entries`; None: all)."""
    selection = near_entries(problem, free, starting, NEAR_FACTOR)
    hessian = None
    if len(free) > EXACT_HESSIAN_AGENTS:
        hessian = hessian_entries(problem, free, times, starting, fixed, fixed_configurations)
    return selection, hessian


def widened_selections(
    problem: FormationProblem,
    free: Sequence[int],
    everyone: Sequence[np.ndarray],
    selection: frozenset,
    hessian: frozenset | None,
) -> tuple[frozenset, frozenset | None] | None:
    """After a converged solve (``everyone``: its paths, problem order): None when no pair-knot
    without a row came within :data:`NEAR_CHECK_FACTOR` d, else the selections widened around
    the solution (the close pair and its neighbours in time get rows)."""
    close = near_entries(problem, free, everyone, NEAR_CHECK_FACTOR)
    if close <= selection:
        return None
    selection = selection | near_entries(problem, free, everyone, NEAR_FACTOR)
    if hessian is not None:
        hessian = hessian | near_entries(problem, free, everyone, HESSIAN_FACTOR)
    return selection, hessian


def entry_count(problem: FormationProblem, free: Sequence[int], intervals: int) -> int:
    """The pair-knots of the interactions that involve a free agent."""
    return sum(1 for item in problem.interactions if item.first in free or item.second in free) * (intervals + 1)


def hessian_entries(problem, free, times, starting, fixed, fixed_configurations) -> frozenset:
    """The pair-knots whose terms enter the Lagrangian Hessian of a large team: those of a
    collision barrier within :data:`HESSIAN_FACTOR` safety distances of each other in the starting
    trajectory or on the agents' geodesics (where the optimum's crowd forms when the start keeps
    agents apart), and every knot of any other interaction: only the barrier's curvature is
    known to fade with distance (as σ/r⁴); a spring's does not."""
    geodesics = geodesic_guess(problem, times).configurations
    straight = merge_paths(problem, free, [geodesics[index] for index in free], fixed, fixed_configurations)
    interactions, _ = problem.interactions_with(free)
    everywhere = {
        (number, knot)
        for number, item in enumerate(interactions)
        if not is_collision_barrier(item.potential)
        or not (
            problem.agents[item.first].group.position_dimension and problem.agents[item.second].group.position_dimension
        )
        for knot in range(len(times))
    }
    return (
        near_entries(problem, free, starting, HESSIAN_FACTOR)
        | near_entries(problem, free, straight, HESSIAN_FACTOR)
        | frozenset(everywhere)
    )


#: A pair whose distance stays above this many safety distances in the starting trajectory makes
#: :func:`lieswarm.solvers.direct.solve_subset` give inequality rows only to the pair-knots that
#: come near.
DISTANT_FACTOR = 20.0


def has_distant_pair(problem: FormationProblem, free, free_configurations, fixed_configurations) -> bool:
    """Whether some barrier pair stays more than :data:`DISTANT_FACTOR` safety distances apart."""
    everyone = merge_paths(problem, free, free_configurations, problem.others(free), fixed_configurations)
    barriers = problem.interactions_with(free)[1]
    if not barriers:
        return False
    margins = evaluator_of(problem).margins(everyone, barriers)
    distances = np.array([float(getattr(item.potential, "safety_distance", 0.0)) for item in barriers])
    # φ = |Δp|² - d² > (DISTANT_FACTOR² - 1) d² at every knot.
    return bool(np.any(margins.min(axis=1) > (DISTANT_FACTOR**2 - 1) * distances**2))


# --- idle agents ------------------------------------------------------------------------------------
#: An agent at rest is held there when following the forces on it could gain at most this
#: much cost: |F|² T³ / λ_min(M), in the cost's units. The best response to a steady force F
#: along a direction the agent can drive, x(t) = F t (T - t) / 2M, gains F² T³ / 24M (sideways
#: a unicycle has no first-order response at all), so the bound is 24 times safe: 1e-9 keeps the
#: cost within 4e-11 of the optimum, inside the 1e-9 (relative) asked of the indirect cost for
#: any J above 0.04. Smaller bounds leave a band of weak forces (a unicycle parked 200-320 d from
#: three others, 1e-11 to 1e-10 of gain) where the agent, not held, makes IPOPT end as
#: acceptable or failed depending only on its heading; from about 150 d down the forces are
#: strong enough for a well-posed solve.
IDLE_GAIN = 1e-9


def idle_agents(
    problem: FormationProblem,
    free: Sequence[int],
    free_configurations: Sequence[np.ndarray],
    fixed_configurations: Sequence[np.ndarray],
    times: np.ndarray,
) -> list[int]:
    """The agents of ``free`` at rest (start = goal) whose forces along these motions are weak
    enough to hold them there (:data:`IDLE_GAIN`), in agent order.

    Forces are the left-trivialised differentials of the potential (theory §5) at every knot.
    """
    everyone = merge_paths(problem, free, free_configurations, problem.others(free), fixed_configurations)
    evaluator = evaluator_of(problem)
    horizon = float(times[-1] - times[0])
    result = []
    for index in free:
        agent = problem.agents[index]
        if not np.allclose(agent.start, agent.goal, rtol=0.0, atol=1e-12):
            continue
        involved = evaluator.rows_with(index)
        if not involved:
            result.append(index)
            continue
        path = np.repeat(agent.start[None], len(times), axis=0)
        at_rest = list(everyone)
        at_rest[index] = path
        margins = evaluator(at_rest)[1]
        met = evaluator.barrier_rows_with(index)
        if met and not float(margins[met].min()) > 0:
            continue  # the motion meets the parked agent: no bound on its forces, not idle
        forces = evaluator.forces(at_rest)[index]
        # A barrier at its edge (φ → 0) gives no bound on the forces.
        largest = float(np.max(np.abs(forces))) if np.all(np.isfinite(forces)) else np.inf
        weakest = float(np.min(np.linalg.eigvalsh(agent.metric_matrix)))
        if largest**2 * horizon**3 / weakest <= IDLE_GAIN:
            result.append(index)
    return result


# --- grids and frames ---------------------------------------------------------------------------------
#: A team is solved in a frame centred on it when its centroid lies farther from the origin than
#: this many times its own extent: an IPOPT tolerance of 1e-10 is then below the rounding of
#: coordinates (a certified 4-unicycle crossing moved by (1e6, 1e6) stops at the acceptable
#: level in another class without it).
LOCAL_FRAME_RATIO = 10.0


def local_frame(problem: FormationProblem) -> np.ndarray | None:
    """The translation ``(N, N)`` to the team's centroid (of starts and goals, and obstacles'
    centres), when every agent is on the same affine group (SE(2) or SE(3)), every interaction is
    a collision barrier (a function of relative positions only; a user's potential may depend on
    where the team is), every obstacle an :class:`~lieswarm.model.potentials.ObstacleBarrier` (whose
    centre moves with the frame), and the centroid lies more than :data:`LOCAL_FRAME_RATIO` times
    the team's extent (at least 1) from the origin; else None."""
    kinds = {type(agent.group) for agent in problem.agents}
    if len(kinds) != 1 or kinds.pop() not in (SE2, SE3):
        return None
    if not all(is_collision_barrier(item.potential) for item in problem.interactions):
        return None
    if not all(is_obstacle_barrier(obstacle.potential) for obstacle in problem.obstacles):
        return None
    points = np.array(
        [agent.position(g) for agent in problem.agents for g in (agent.start, agent.goal)]
        + [obstacle.center for obstacle in problem.obstacles]
    )
    centroid = points.mean(axis=0)
    extent = max(float(np.max(np.linalg.norm(points - centroid, axis=1))), 1.0)
    if not np.linalg.norm(centroid) > LOCAL_FRAME_RATIO * extent:
        return None
    frame = np.eye(problem.agents[0].group.matrix_size)
    frame[:-1, -1] = centroid
    return frame


def tunnelling_grid(problem: FormationProblem, per_interval: float = 1.0) -> int:
    """The fewest intervals for which no pair moves more than ``per_interval`` safety distances
    relative to each other per interval along the geodesics.

    The barrier acts at the knots only; to swap sides between two knots a pair would have to
    move at least 2d relative to each other in one interval, so a grid this fine (``per_interval
    < 2``, with room for motion faster than the geodesics') cannot let agents pass through each
    other. An agent and an obstacle of radius r count alike, with the agent's own motion and 2r.
    """
    times = np.linspace(0.0, problem.horizon, 65)
    positions = positions_of_geodesics(problem, times)
    needed = 0
    for item in problem.barrier_interactions:
        first, second = positions[item.first], positions[item.second]
        if first is None or second is None:
            continue
        relative = np.linalg.norm(np.diff(second - first, axis=0), axis=1).sum()
        distance = float(getattr(item.potential, "safety_distance", 1.0))
        with np.errstate(over="ignore", divide="ignore"):
            ratio = relative / (per_interval * distance)
        # A subnormal d overflows the ratio: no grid is fine enough, which the cap says.
        needed = max(needed, int(np.ceil(min(ratio, MAX_INTERVALS))))
    for term in problem.obstacle_barriers:
        path = positions[term.agent]
        if path is None or not is_obstacle_barrier(term.potential):
            continue
        with np.errstate(over="ignore", divide="ignore"):
            ratio = np.linalg.norm(np.diff(path, axis=0), axis=1).sum() / (per_interval * term.length_scale)
        needed = max(needed, int(np.ceil(min(ratio, MAX_INTERVALS))))
    return needed


#: A pair whose margin φ/d² at its start or its goal is below this (closer than about 1.049 d)
#: gets the graded grid (:func:`boundary_grading`). Its barrier σ/(2φ) then has a layer at that
#: end far thinner than T/K: SO(3) pointers a chord of 1.02 d apart (d = 0.3, margin 0.0404) cost
#: 5.68, 5.09, 4.82, 4.70 at K = 200 .. 1600 on uniform grids against J = 4.6209, the error
#: falling about 2.2 times per doubling instead of 4; at 1.05 d (margin 0.1025) the uniform grid
#: certifies.
GRADED_MARGIN = 0.1
#: The grading of :func:`lieswarm.solvers.common.knot_fractions` then used: end steps a hundredth
#: of T/K. On those pointers the sampled direct cost of the continuous solution errs by 1.0e-2,
#: 2.6e-3, 6.6e-4, 1.6e-4 at K = 100 .. 800 (ratios 3.94, 3.97, 3.99: the h² regime from K = 100),
#: against 1.06 at K = 200 uniform; at 0.9 the ratios are still 2.7 to 3.3 (measured).
GRADING = 0.99


def boundary_grading(problem: FormationProblem) -> float:
    """The grading of the direct method's grid for ``problem``: :data:`GRADING` when a barrier
    pair starts or ends with a margin ``φ/d²`` below :data:`GRADED_MARGIN`, or an agent next to an
    obstacle with ``ψ/r²`` below it, else 0 (uniform)."""
    evaluator = evaluator_of(problem)
    if not evaluator.barriers:
        return 0.0
    margins = evaluator.margins([np.stack([agent.start, agent.goal]) for agent in problem.agents])  # (n, 2)
    squares = np.array([item.length_scale for item in evaluator.barriers]) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        # A zero (or underflowing) d has no layer: its margin counts as infinite.
        relative = np.where(squares[:, None] > 0, margins / squares[:, None], np.inf)
    return GRADING if float(relative.min()) < GRADED_MARGIN else 0.0


#: Mesh sequencing's coarse grid lets a pair move up to this many safety distances relative to
#: each other per interval (along the geodesics): below the 2 d that passing through each other
#: between two knots takes, with a third to spare for faster motion. Between its knots a pair may
#: still pass closer than d; the warm start on the fine grid pushes such pairs apart
#: (:func:`lieswarm.guesses.separate_paths`). At 1 d the 25-agent circle swap takes twice the
#: coarse iterations (on a finer coarse grid), and the 30-agent one gets no coarse grid at all.
COARSE_RELATIVE_MOTION = 1.5


def coarse_grid(problem: FormationProblem, intervals: int) -> int:
    """The coarse grid of mesh sequencing (see :func:`lieswarm.solvers.direct.solve`), 0 for none.

    A graded grid's longest steps are ``1 + grading`` times T/K (at mid-horizon): its coarse
    grid has that many times the intervals the motion per interval asks for."""
    motion = COARSE_RELATIVE_MOTION / (1.0 + boundary_grading(problem))
    coarse = max(intervals // 4, tunnelling_grid(problem, motion), 10)
    return coarse if coarse <= (2 * intervals) // 3 else 0


def sequenced(coarse_intervals: int, intervals: int, solver: str, warm_start) -> bool:
    """Whether a solve on ``intervals`` runs on ``coarse_intervals`` first (IPOPT, a cold start,
    and a coarse grid of at least 2 intervals that is coarser)."""
    return bool(coarse_intervals) and warm_start is None and solver == IPOPT and 2 <= coarse_intervals < intervals


def starting_grid(problem: FormationProblem, intervals: int, solver: str = DEFAULT_SOLVER) -> int:
    """The grid a cold :func:`lieswarm.solvers.direct.solve` on ``intervals`` starts on: its mesh sequencing's coarse
    grid, or ``intervals`` itself. Its default guess is built on that grid."""
    coarse = coarse_grid(problem, intervals) if intervals >= 40 else 0
    return coarse if sequenced(coarse, intervals, solver, None) else intervals


def positions_of_geodesics(problem: FormationProblem, times: np.ndarray) -> list:
    """Every agent's positions ``(M, d)`` along its geodesic at ``times`` ``(M,)`` (None without a position)."""
    return positions_of(problem, geodesic_guess(problem, times).configurations)
