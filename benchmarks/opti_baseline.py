"""Peer baseline for lieswarm's direct solver: the same discrete problem, written by hand in ``casadi.Opti``.

What it is
----------
:func:`solve_opti` transcribes the discrete optimal control problem that
:mod:`lieswarm.solvers.direct` solves (theory §2-§4 and §8) for SE(2) unicycles:

* knots ``k = 0..K`` with ``h = T/K``; per agent the pose ``(x, y, θ)`` at every knot and the
  controls ``u1`` (turn rate) and ``u2`` (forward speed) on every interval;
* the exact group update ``g_{k+1} = g_k exp(h u_k)``, ``u_k = (u1, u2, 0)`` in the basis
  (rotation, forward, lateral), which in coordinates with ``w = h u1`` reads::

      θ[k+1]      = θ[k] + w
      (x, y)[k+1] = (x, y)[k] + h u2 R(θ[k]) (a, b),   a = sin(w)/w,  b = (1 - cos w)/w

  with a Taylor branch for ``|w| < 1e-3`` (the unused branch gets a safe argument, so neither the
  value nor its derivatives ever divide by zero);
* cost ``Σ_i Σ_k h ½ u_kᵀ M_i u_k`` plus the trapezoid rule of the pair barriers
  ``σ_ij / (2 φ_ij)``, ``φ_ij = |p_i - p_j|² - d_ij²``, and of the static obstacles' barriers
  ``σ_o / (2 ψ_io)``, ``ψ_io = |p_i - c_o|² - r_o²`` (theory §9), over the knots;
* start poses fixed, goal poses imposed at ``k = K`` (the goal heading on the caller's branch),
  and ``φ_ij ≥ 1e-6 d_ij²``, ``ψ_io ≥ 1e-6 r_o²`` at every knot ``k = 1..K``;
* IPOPT, ``tol = 1e-10``, adaptive barrier strategy.

Started from the same guess, it reaches the same cost as ``direct.solve`` to about 1e-8 relative
or better (``python benchmarks/opti_baseline.py`` checks it on the three-unicycle example).

Why scalar by scalar
--------------------
This is the *peer baseline*: the problem as a competent CasADi user would write it by hand,
without knowing lieswarm's stage structure. Every dynamics equation, boundary condition and
margin inequality is its own ``opti.subject_to`` on a scalar expression, built in Python loops
over agents and knots, and Opti's default MX graph is left to CasADi to differentiate. That is
the honest point of comparison for lieswarm's direct method, which builds one SX stage function,
maps it over the knots and assembles the derivatives from the stage structure; the difference
in build and solve time is what that machinery buys.

Timings: ``build_s`` is everything before ``opti.solve`` (variables, constraints, cost,
``opti.solver``); ``solve_s`` is the call to ``opti.solve``, which in Opti also instantiates the
``nlpsol`` (and its derivative functions) before IPOPT iterates.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import casadi
import numpy as np

from lieswarm.model.potentials import CollisionBarrier, is_obstacle_barrier

__all__ = ["DEFAULT_IPOPT_OPTIONS", "solve_opti"]

# φ_ij ≥ MARGIN_FLOOR · d_ij² at every knot k = 1..K (the same floor as lieswarm's direct method).
MARGIN_FLOOR = 1e-6

# Below this |w| = |h u1| the step uses the Taylor series of a = sin(w)/w and b = (1 - cos w)/w.
SMALL_TURN = 1e-3

# IPOPT options (merged with the caller's ``ipopt_options``, which win).
DEFAULT_IPOPT_OPTIONS = {
    "tol": 1e-10,
    "max_iter": 3000,
    "print_level": 0,
    "sb": "yes",
    "mu_strategy": "adaptive",
}


def _step_coefficients(w):
    """``a = sin(w)/w`` and ``b = (1 - cos w)/w``, with a safe Taylor branch near ``w = 0``."""
    small = casadi.fabs(w) < SMALL_TURN
    safe = casadi.if_else(small, 1.0, w)  # never 0 in the closed-form branch
    w2 = w * w
    a = casadi.if_else(small, 1 - w2 / 6 + w2 * w2 / 120, casadi.sin(safe) / safe)
    b = casadi.if_else(small, w / 2 - w * w2 / 24 + w * w2 * w2 / 720, (1 - casadi.cos(safe)) / safe)
    return a, b


def _check_problem(problem) -> None:
    for agent in problem.agents:
        if agent.group.name != "SE2" or tuple(agent.actuated) != (0, 1):
            raise ValueError(
                f"agent {agent.name!r}: the Opti baseline handles SE2 unicycles with actuated (0, 1), "
                f"got {agent.group.name} with actuated {list(agent.actuated)}"
            )
    for item in problem.interactions:
        if not isinstance(item.potential, CollisionBarrier):
            raise ValueError(
                f"interaction {item.first}-{item.second}: the Opti baseline handles CollisionBarrier "
                f"potentials only, got {type(item.potential).__name__}"
            )
    for obstacle in problem.obstacles:
        if not is_obstacle_barrier(obstacle.potential):
            raise ValueError(
                f"obstacle {obstacle.name!r}: the Opti baseline handles ObstacleBarrier balls only, "
                f"got {type(obstacle.potential).__name__}"
            )


def solve_opti(
    problem,
    intervals: int,
    initial_poses,
    initial_controls,
    *,
    tolerance: float = 1e-10,
    max_iterations: int = 3000,
    goal_headings: Sequence[float] | None = None,
    ipopt_options: dict | None = None,
) -> dict:
    """Solve ``problem``'s discrete OCP (lieswarm's direct transcription) with a hand-written Opti model.

    Parameters
    ----------
    problem
        A :class:`lieswarm.FormationProblem` of SE(2) unicycles (actuated ``(0, 1)``) with
        collision-barrier interactions and obstacle balls (``ObstacleBarrier``).
    intervals
        ``K``; ``h = T/K``.
    initial_poses
        ``(N, K+1, 3)``: ``x, y, θ`` per agent and knot (θ unwrapped).
    initial_controls
        ``(N, K, 2)``: ``u1, u2`` per agent and interval.
    tolerance, max_iterations
        IPOPT's ``tol`` and ``max_iter``.
    goal_headings
        ``(N,)`` unwrapped goal headings to impose at ``k = K`` instead of ``goal_pose[2]``
        (so that the branch matches the caller's solution).
    ipopt_options
        Extra IPOPT options; they override :data:`DEFAULT_IPOPT_OPTIONS`.

    Returns
    -------
    dict
        ``cost``, ``status`` (IPOPT's return status), ``success``, ``iterations``, ``build_s``,
        ``solve_s``, ``total_s``, ``poses`` ``(N, K+1, 3)``, ``controls`` ``(N, K, 2)``, and the
        NLP size as ``variables`` and ``constraints``. A failed solve reports IPOPT's status
        with ``success=False`` and the last iterate (``opti.debug``).
    """
    _check_problem(problem)
    K = int(intervals)
    if K < 1:
        raise ValueError(f"intervals: expected a positive integer, got {intervals!r}")
    agents = problem.agents
    N = len(agents)
    initial_poses = np.asarray(initial_poses, dtype=float)
    initial_controls = np.asarray(initial_controls, dtype=float)
    if initial_poses.shape != (N, K + 1, 3):
        raise ValueError(f"initial_poses: expected shape {(N, K + 1, 3)}, got {initial_poses.shape}")
    if initial_controls.shape != (N, K, 2):
        raise ValueError(f"initial_controls: expected shape {(N, K, 2)}, got {initial_controls.shape}")
    if goal_headings is None:
        goal_headings = [float(agent.goal_pose[2]) for agent in agents]
    goal_headings = [float(value) for value in goal_headings]
    if len(goal_headings) != N:
        raise ValueError(f"goal_headings: expected {N} values, got {len(goal_headings)}")

    started = time.perf_counter()
    h = problem.horizon / K
    opti = casadi.Opti()

    # --- variables, one scalar per coordinate, knot and agent ------------------------------------
    x = [[opti.variable() for _ in range(K + 1)] for _ in range(N)]
    y = [[opti.variable() for _ in range(K + 1)] for _ in range(N)]
    th = [[opti.variable() for _ in range(K + 1)] for _ in range(N)]
    u1 = [[opti.variable() for _ in range(K)] for _ in range(N)]
    u2 = [[opti.variable() for _ in range(K)] for _ in range(N)]

    # --- dynamics: g_{k+1} = g_k exp(h u_k), in coordinates --------------------------------------
    for i in range(N):
        for k in range(K):
            w = h * u1[i][k]
            a, b = _step_coefficients(w)
            c, s = casadi.cos(th[i][k]), casadi.sin(th[i][k])
            opti.subject_to(x[i][k + 1] == x[i][k] + h * u2[i][k] * (c * a - s * b))
            opti.subject_to(y[i][k + 1] == y[i][k] + h * u2[i][k] * (s * a + c * b))
            opti.subject_to(th[i][k + 1] == th[i][k] + w)

    # --- boundary conditions ------------------------------------------------------------------
    for i, agent in enumerate(agents):
        start, goal = agent.start_pose, agent.goal_pose
        opti.subject_to(x[i][0] == float(start[0]))
        opti.subject_to(y[i][0] == float(start[1]))
        opti.subject_to(th[i][0] == float(start[2]))
        opti.subject_to(x[i][K] == float(goal[0]))
        opti.subject_to(y[i][K] == float(goal[1]))
        opti.subject_to(th[i][K] == goal_headings[i])

    # --- cost: control energy ------------------------------------------------------------------
    cost = 0
    for i, agent in enumerate(agents):
        M = np.asarray(agent.metric_matrix, dtype=float)
        for k in range(K):
            energy = 0.5 * (M[0, 0] * u1[i][k] ** 2 + 2 * M[0, 1] * u1[i][k] * u2[i][k] + M[1, 1] * u2[i][k] ** 2)
            cost = cost + h * energy

    # --- cost: trapezoid rule of the barriers; margin inequalities ---------------------------------
    pairs = [
        (item.first, item.second, float(item.potential.safety_distance), float(item.potential.sigma))
        for item in problem.barrier_interactions
    ]
    obstacles = [
        (term.agent, *term.potential.center, float(term.potential.radius), float(term.potential.sigma))
        for term in problem.obstacle_barriers
    ]
    for k in range(K + 1):
        weight = h / 2 if k in (0, K) else h
        for i, j, d, sigma in pairs:
            phi = (x[i][k] - x[j][k]) ** 2 + (y[i][k] - y[j][k]) ** 2 - d**2
            cost = cost + weight * sigma / (2 * phi)
            if k >= 1:
                opti.subject_to(phi >= MARGIN_FLOOR * d**2)
        for i, cx, cy, r, sigma in obstacles:
            psi = (x[i][k] - cx) ** 2 + (y[i][k] - cy) ** 2 - r**2
            cost = cost + weight * sigma / (2 * psi)
            if k >= 1:
                opti.subject_to(psi >= MARGIN_FLOOR * r**2)
    opti.minimize(cost)

    # --- initial guess, every scalar ------------------------------------------------------------
    for i in range(N):
        for k in range(K + 1):
            opti.set_initial(x[i][k], initial_poses[i, k, 0])
            opti.set_initial(y[i][k], initial_poses[i, k, 1])
            opti.set_initial(th[i][k], initial_poses[i, k, 2])
        for k in range(K):
            opti.set_initial(u1[i][k], initial_controls[i, k, 0])
            opti.set_initial(u2[i][k], initial_controls[i, k, 1])

    options = dict(DEFAULT_IPOPT_OPTIONS)
    options.update({"tol": tolerance, "max_iter": max_iterations})
    options.update(ipopt_options or {})
    opti.solver("ipopt", {"print_time": False}, options)
    build_s = time.perf_counter() - started

    # --- solve --------------------------------------------------------------------------------
    solve_started = time.perf_counter()
    try:
        solution = opti.solve()
        values = solution.value
        stats = solution.stats()
    except RuntimeError:
        values = opti.debug.value
        stats = opti.stats()
    solve_s = time.perf_counter() - solve_started
    status = str(stats.get("return_status", "unknown"))

    def table(rows):
        return np.array([[float(values(item)) for item in row] for row in rows])

    poses = np.stack([table(x), table(y), table(th)], axis=-1)
    controls = np.stack([table(u1), table(u2)], axis=-1)
    return {
        "cost": float(values(cost)),
        "status": status,
        "success": bool(stats.get("success", False)),
        "iterations": int(stats.get("iter_count", 0)),
        "build_s": build_s,
        "solve_s": solve_s,
        "total_s": time.perf_counter() - started,
        "poses": poses,
        "controls": controls,
        "variables": int(opti.nx),
        "constraints": int(opti.ng),
    }


def _agreement_check(intervals: int = 40) -> None:
    """Solve the three-unicycle example with lieswarm's direct method, then with the baseline from
    lieswarm's solution (and from lieswarm's default guess), and compare the costs."""
    from pathlib import Path

    from lieswarm import load_scenario
    from lieswarm.solvers import direct
    from lieswarm.solvers.common import poses_of

    path = Path(__file__).resolve().parent.parent / "examples" / "three_unicycles.toml"
    problem = load_scenario(path).problem
    K = intervals
    h = problem.horizon / K

    def compare(label, reference, initial_poses, initial_controls):
        headings = [p[-1, 2] for p in reference.poses]
        result = solve_opti(problem, K, initial_poses, initial_controls, goal_headings=headings)
        gap = abs(result["cost"] - reference.cost) / abs(reference.cost)
        pose_gap = float(np.abs(result["poses"] - np.stack(reference.poses)).max())
        print(f"[{label}] K={K}")
        print(
            f"  lieswarm direct: cost {reference.cost:.12f}  status {reference.status.name}  "
            f"iterations {reference.iterations}  build {reference.timings['build_s']:.3f} s  "
            f"solve {reference.timings['solve_s']:.3f} s"
        )
        print(
            f"  Opti baseline:   cost {result['cost']:.12f}  status {result['status']}  "
            f"iterations {result['iterations']}  build {result['build_s']:.3f} s  solve {result['solve_s']:.3f} s"
        )
        print(f"  relative cost difference {gap:.2e}, largest pose difference {pose_gap:.2e}")
        return gap

    # 1. From lieswarm's converged solution.
    reference = direct.solve(problem, intervals=K)
    gap_solution = compare(
        "from lieswarm's solution", reference, np.stack(reference.poses), np.stack(reference.controls)
    )

    # 2. Both from lieswarm's default guess (no mesh sequencing on lieswarm's side).
    times = np.linspace(0.0, problem.horizon, K + 1)
    guess = direct.default_guess(problem, times)
    guess_poses = np.stack(poses_of(problem.agents, guess.configurations))
    guess_controls = np.stack(direct.controls_from_configurations(problem.agents, guess.configurations, h))
    reference = direct.solve(problem, intervals=K, guess=guess, coarse_intervals=0)
    gap_guess = compare(f"from the default guess ({guess.description})", reference, guess_poses, guess_controls)

    ok = gap_solution < 1e-8 and gap_guess < 1e-8
    print("agreement to 1e-8 relative:", "yes" if ok else "NO")


if __name__ == "__main__":
    _agreement_check()
