"""``lieswarm verify RESULT_DIR``: a saved result re-checked without trusting the solver.

The check reads ``solution.npz`` with :func:`numpy.load` (the arrays :meth:`Solution.save
<lieswarm.solution.Solution.save>` writes, none of its derived figures), ``summary.json``'s
cost and the scenario's raw parameters, and recomputes everything from the group formulas
alone (:mod:`lieswarm.groups`: basis matrices and ``log``); the matrix exponential, the
interpolation of the controls, the quadrature, the potentials and the separations are its own.
It shares no code with the solvers, the guesses, the exploration or the pipeline.

Checks (theory §2-§4, §6, §8):

- ``on the group``: every saved configuration is an element of its group;
- ``dynamics``: ``g_{k+1} = g_k exp(h u_k)`` for a direct result (controls constant on each
  interval); for a continuous (indirect, prioritized) result, the saved knots against the
  motion ``ġ = g u`` integrated from each knot to the next with the saved controls;
- ``boundary``: the first and last configurations against the scenario's start and goal;
- ``cost``: ``J`` recomputed against the cost in ``solution.npz`` and ``summary.json``;
- ``separation``: every pair with a barrier stays at least its safety distance apart on
  :data:`SAMPLES_PER_INTERVAL` samples of every interval;
- ``obstacle clearance`` (scenarios with obstacles, theory §9): every agent stays at least the
  keep-out radius from the centre of every obstacle that acts on it, on the same samples (the
  cost re-check adds the obstacles' ``σ / (2ψ)``);
- ``hamiltonian`` (indirect results): ``H = sum C - V`` constant along the motion;
- ``merged`` (a team solved as independent groups on different meshes, a prioritized result):
  the rows above are checked on the groups' or agents' own solutions, which ``solution.npz``
  holds as stages, and this row ties the team's arrays, interpolated from them, to them.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.interpolate

from lieswarm.groups import MatrixLieGroup
from lieswarm.groups.batched import batch
from lieswarm.io.scenario import Scenario, load_scenario
from lieswarm.model.potentials import CollisionBarrier, ObstacleBarrier

__all__ = [
    "SAMPLES_PER_INTERVAL",
    "TOLERANCES",
    "Check",
    "Verification",
    "VerifyError",
    "verify_result",
]

#: Samples of the motion in every interval between two knots (the knot itself included), for
#: the separation and the cost of a continuous result. Even, for Simpson's rule.
SAMPLES_PER_INTERVAL = 16

#: The tolerances of the checks, and where each number comes from.
TOLERANCES = {
    # An element of SE(n)/SO(n) has RᵀR = I to rounding (1e-15). A direct result's knots are the
    # NLP's linear coordinates of the matrices, each tied to the exact update of the previous
    # one to the constraint tolerance below: their defect may grow by that much per interval,
    # so K times it (seen: 4e-13 at K = 30). A continuous result's are the BVP's: their defect
    # grows at most at the residual bound's rate, 1e-6 per unit time (seen: 1e-10 over T = 10),
    # so 1e-6 (1 + T).
    "continuous on the group": 1e-6,
    # Direct: the NLP meets g_{k+1} = g_k exp(h u_k) and the goal to IPOPT's tolerance (1e-10 by
    # default, on the scaled constraint violation): 100 x the solve tolerance, at least 1e-8.
    "direct constraints": 1e-8,
    # Continuous: solve_bvp's relative residual |y' - f| / (1 + |f|) is below 1e-6 (the
    # certificate's bound; it solves to 4e-7). Integrated over an interval of length h, that lets
    # the knot g_{k+1} sit up to h 1e-6 (1 + |u|) from the flow of ġ = g u; the factor 10 covers
    # the change from the solver's matrix coordinates to the group distance used here. The
    # verifier's own error is below it: its cubic spline of the controls errs by
    # (5/384) h⁴ |u⁗| on an interval, and the collocation mesh was refined until a cubic's defect
    # h³ |y⁗| met the tolerance, so that error is at most about h 1e-6 / 77, and the two-point
    # Magnus step adds O(h⁵).
    "continuous residual": 1e-5,
    # The BVP meets its boundary conditions to 1e-11; the certificate asks 1e-8.
    "continuous boundary": 1e-8,
    # Direct: J = sum_k h C(u_k) + the trapezoid rule on V at the knots (theory §8) is the NLP's
    # objective at the saved iterate: both sums agree to rounding (K eps relative).
    "direct cost": 1e-9,
    # Continuous: J is the BVP's cost row, integrated under the same relative residual bound
    # 1e-6, so |ΔJ| <= 1e-6 (T + J); Simpson's rule on the dense samples errs by O(h⁴) below it.
    "continuous cost": 1e-6,
    # H = sum C - V is constant on an extremal (theory §6): seen to 4e-11; the certificate's bound.
    "hamiltonian": 1e-6,
    # A team solved as independent groups on different grids holds each group's knots, except
    # where two grids' nodes closer than 1e-9 T were merged: the group's motion is then read
    # 1e-9 T away, |u| 1e-9 T off (u of order 1 to 100). A prioritized team's grid samples each
    # agent's collocation cubic, which the Magnus flow from the agent's knots meets to the
    # order of the dynamics residual (seen: 2e-9).
    "merged": 1e-6,
}

#: The degree of the Taylor polynomial of the matrix exponential, used on matrices scaled to a
#: 1-norm of at most 1/2: its remainder 0.5^13/13! < 2e-14.
TAYLOR_DEGREE = 12


class VerifyError(ValueError):
    """A result folder or scenario that cannot be checked: one line naming the file or field."""


@dataclass(frozen=True)
class Check:
    """One row of the verification table.

    ``passed`` is ``value <= tolerance`` (``relation "<="``) or ``value >= tolerance``
    (``">="``, the separation against the safety distance); a NaN value fails. ``where``
    names the agent, pair or interval of the worst value.
    """

    name: str
    value: float
    tolerance: float
    relation: str
    where: str = ""

    @property
    def passed(self) -> bool:
        if self.relation == ">=":
            return bool(self.value >= self.tolerance)
        return bool(self.value <= self.tolerance)


@dataclass(frozen=True)
class Verification:
    """What :func:`verify_result` found: one :class:`Check` per row."""

    directory: str
    method: str
    checks: tuple[Check, ...]

    @property
    def passed(self) -> bool:
        return all(check.passed for check in self.checks)

    @property
    def failures(self) -> list[str]:
        """The names of the checks that failed."""
        return [check.name for check in self.checks if not check.passed]

    def verdict(self) -> str:
        """One line: ``verified: every check holds`` or ``NOT verified: <failed checks>``."""
        if self.passed:
            return "verified: every check holds"
        return "NOT verified: " + ", ".join(self.failures)

    def table(self) -> str:
        """The checks as a text table: name, value, tolerance, pass/fail and where."""
        rows = [("check", "value", "tolerance", "result", "worst at")]
        for check in self.checks:
            rows.append(
                (
                    check.name,
                    f"{check.value:.3e}",
                    f"{check.relation} {check.tolerance:.3e}",
                    "pass" if check.passed else "FAIL",
                    check.where,
                )
            )
        widths = [max(len(row[column]) for row in rows) for column in range(len(rows[0]))]
        return "\n".join(
            "  ".join(cell.ljust(width) for cell, width in zip(row, widths, strict=True)).rstrip() for row in rows
        )


# --- what is read ----------------------------------------------------------------------------
@dataclass(frozen=True)
class _Agent:
    """An agent's raw parameters: its group (for the basis and ``log``), actuated basis indices,
    metric ``(m, m)``, start and goal ``(N, N)``."""

    name: str
    group: MatrixLieGroup
    actuated: tuple[int, ...]
    metric: np.ndarray
    start: np.ndarray
    goal: np.ndarray


@dataclass(frozen=True)
class _Barrier:
    """``V = σ / (2 (|p_i - p_j|² - d²))`` between agents ``first < second``."""

    first: int
    second: int
    distance: float
    sigma: float
    label: str


@dataclass(frozen=True)
class _Obstacle:
    """``V = σ / (2 (|p - c|² - r²))`` on agent ``agent`` (theory §9)."""

    agent: int
    center: np.ndarray
    radius: float
    sigma: float
    label: str


@dataclass(frozen=True)
class _Team:
    agents: tuple[_Agent, ...]
    barriers: tuple[_Barrier, ...]
    horizon: float
    nlp_tolerance: float
    obstacles: tuple[_Obstacle, ...] = ()


@dataclass(frozen=True)
class _Saved:
    """The arrays of ``solution.npz``: knots ``(M,)``, configurations ``(M, N, N)`` and controls
    ``(Mc, m)`` per agent (``Mc = M - 1`` for a direct result, ``M`` for a continuous one)."""

    method: str
    names: tuple[str, ...]
    groups: tuple[str, ...]
    times: np.ndarray
    configurations: tuple[np.ndarray, ...]
    controls: tuple[np.ndarray, ...]
    costs: dict[str, float]
    #: The independent groups a team was solved as (``stage.group:...`` in the file), each with
    #: its own arrays: they are what is checked when their time grids differ (the merged
    #: arrays then hold the other groups interpolated onto each group's knots).
    parts: tuple[_Saved, ...] = ()
    #: A prioritized result's per-agent plans (``stage.agent:...``): each agent's own
    #: continuous solution on its own mesh, which the team's arrays resample.
    plans: tuple[_Saved, ...] = ()

    @property
    def continuous(self) -> bool:
        return self.controls[0].shape[0] == self.times.shape[0]


def _read_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except OSError as error:
        raise VerifyError(f"{path}: cannot read: {error.strerror or error}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise VerifyError(f"{path}: invalid JSON: {error}") from None
    if not isinstance(data, dict):
        raise VerifyError(f"{path}: expected a JSON object")
    return data


def _number(value, where: str) -> float:
    if isinstance(value, str) and value in ("nan", "inf", "-inf"):
        return float(value)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise VerifyError(f"{where}: expected a number, got {value!r}")
    return float(value)


def _array(data, key: str, label: str, dimensions: int, kinds: str = "fi") -> np.ndarray:
    if key not in data.files:
        raise VerifyError(f"{label} missing array {key!r}")
    array = np.asarray(data[key])
    if array.ndim != dimensions or array.dtype.kind not in kinds:
        raise VerifyError(f"{label} {key}: expected a {dimensions}-d array of numbers, got shape {array.shape}")
    return array if kinds == "u" else array.astype(float)


def _read_saved(directory: Path) -> _Saved:
    path = directory / "solution.npz"
    if not path.is_file():
        raise VerifyError(f"{path}: missing")
    summary = directory / "summary.json"
    if not summary.is_file():
        raise VerifyError(f"{summary}: missing")
    summary_cost = _number(_read_json(summary).get("cost"), f"{summary}: cost")
    saved = _read_npz(path, path)
    return dataclasses.replace(saved, costs={**saved.costs, "summary.json": summary_cost})


def _read_npz(source, path: Path, stage: str = "") -> _Saved:
    """The arrays of a ``solution.npz`` (``source``: its path, or a stage's bytes inside it)."""
    label = f"{path}: {stage}" if stage else f"{path}:"
    try:
        data = np.load(source, allow_pickle=False)
    except (OSError, ValueError) as error:
        raise VerifyError(f"{label} cannot read: {error}") from None
    with data:
        if "metadata" not in data.files:
            raise VerifyError(f"{label} missing array 'metadata'")
        try:
            metadata = json.loads(str(data["metadata"]))
            names = tuple(str(name) for name in metadata["agent_names"])
            groups = tuple(str(name) for name in metadata["group_names"])
            method = str(metadata["method"])
            cost = _number(metadata["cost"], f"{label} metadata.cost")
            staged = [str(name) for name in metadata.get("stages", []) if str(name).startswith(("group:", "agent:"))]
        except (json.JSONDecodeError, KeyError, TypeError, AttributeError) as error:
            raise VerifyError(
                f"{label} metadata: expected agent_names, group_names, method and cost ({error})"
            ) from None
        times = _array(data, "times", label, 1)
        configurations = tuple(_array(data, f"configurations_{i}", label, 3) for i in range(len(names)))
        controls = tuple(_array(data, f"controls_{i}", label, 2) for i in range(len(names)))
        blobs = {name: _array(data, f"stage.{name}.blob", label, 1, "u").tobytes() for name in staged}
    stages = {name: _read_npz(io.BytesIO(blob), path, f"stage {name}:") for name, blob in blobs.items()}
    parts = tuple(stage for name, stage in stages.items() if name.startswith("group:"))
    plans = tuple(stage for name, stage in stages.items() if name.startswith("agent:") and stage.continuous)
    saved = _Saved(method, names, groups, times, configurations, controls, {"solution.npz": cost}, parts, plans)
    _check_shapes(saved, label)
    return saved


def _check_shapes(saved: _Saved, label: str) -> None:
    count = saved.times.shape[0]
    if count < 2 or not np.all(np.diff(saved.times) > 0):
        raise VerifyError(f"{label} times: expected at least two increasing knots")
    if not saved.names or len(saved.groups) != len(saved.names):
        raise VerifyError(f"{label} metadata: expected one group name per agent")
    for index, (matrices, controls) in enumerate(zip(saved.configurations, saved.controls, strict=True)):
        if matrices.shape[0] != count or matrices.shape[1] != matrices.shape[2]:
            raise VerifyError(f"{label} configurations_{index}: expected ({count}, N, N), got {matrices.shape}")
        if controls.shape[0] not in (count - 1, count) or controls.shape[0] != saved.controls[0].shape[0]:
            raise VerifyError(
                f"{label} controls_{index}: expected {count - 1} (direct) or {count} (continuous) rows, got {controls.shape[0]}"
            )


def _read_team(scenario: Scenario, source: str) -> _Team:
    """The scenario's agents, barriers and horizon as plain numbers."""
    problem = scenario.problem
    names = tuple(agent.name for agent in problem.agents)
    agents = tuple(
        _Agent(
            agent.name,
            agent.group,
            tuple(int(a) for a in agent.actuated),
            np.array(agent.metric_matrix, dtype=float),
            np.array(agent.start, dtype=float),
            np.array(agent.goal, dtype=float),
        )
        for agent in problem.agents
    )
    barriers = []
    for item in problem.interactions:
        if type(item.potential) is not CollisionBarrier:
            raise VerifyError(f"{source}: verify knows collision barriers only, got {item.potential.describe()}")
        label = f"{names[item.first]}-{names[item.second]}"
        barriers.append(
            _Barrier(item.first, item.second, float(item.potential.safety_distance), float(item.potential.sigma), label)
        )
    obstacles = []
    for obstacle in problem.obstacles:
        if type(obstacle.potential) is not ObstacleBarrier:
            raise VerifyError(f"{source}: verify knows obstacle balls only, got {obstacle.potential.describe()}")
        barrier = obstacle.potential
        for index, name in enumerate(names):
            if obstacle.agents is None or name in obstacle.agents:
                center = np.array(barrier.center, dtype=float)
                label = f"{name}@{obstacle.name}"
                obstacles.append(_Obstacle(index, center, float(barrier.radius), float(barrier.sigma), label))
    for agent in agents:
        if agent.group.name not in ("SE2", "SO3", "SE3"):
            raise VerifyError(f"{source}: verify knows SE2, SO3 and SE3, not {agent.group.name}")
    tolerance = scenario.solver.tolerance if scenario.solver.tolerance is not None else 1e-10
    return _Team(agents, tuple(barriers), float(problem.horizon), float(tolerance), tuple(obstacles))


def _restrict(team: _Team, names: Sequence[str]) -> _Team:
    """The agents ``names`` (in team order) with the barriers among them and their obstacles."""
    keep = [index for index, agent in enumerate(team.agents) if agent.name in names]
    position = {index: new for new, index in enumerate(keep)}
    barriers = tuple(
        dataclasses.replace(item, first=position[item.first], second=position[item.second])
        for item in team.barriers
        if item.first in position and item.second in position
    )
    obstacles = tuple(
        dataclasses.replace(item, agent=position[item.agent]) for item in team.obstacles if item.agent in position
    )
    return dataclasses.replace(
        team, agents=tuple(team.agents[index] for index in keep), barriers=barriers, obstacles=obstacles
    )


def _match(team: _Team, saved: _Saved, source: str, label: str = "solution.npz:") -> None:
    """Raise :class:`VerifyError` unless ``saved`` holds ``team``'s agents, groups and shapes."""
    names = tuple(agent.name for agent in team.agents)
    if names != saved.names:
        raise VerifyError(f"{source}: agents {list(names)} are not the result's {list(saved.names)}")
    for index, agent in enumerate(team.agents):
        size = agent.group.matrix_size
        if agent.group.name != saved.groups[index]:
            raise VerifyError(
                f"{source}: agent {agent.name} lives on {agent.group.name}, the result on {saved.groups[index]}"
            )
        if saved.configurations[index].shape[1] != size:
            raise VerifyError(f"{label} configurations_{index}: expected {size}x{size} matrices")
        if saved.controls[index].shape[1] != len(agent.actuated):
            raise VerifyError(
                f"{label} controls_{index}: expected {len(agent.actuated)} columns, one per actuated direction"
            )
    for part in (*saved.parts, *saved.plans):
        _match(_restrict(team, part.names), part, source, f"{label} stage {'+'.join(part.names)}:")


def _load(directory: Path, scenario) -> tuple[_Team, _Saved]:
    if not directory.is_dir():
        raise VerifyError(f"RESULT_DIR: no such directory: {str(directory)!r}")
    saved = _read_saved(directory)
    if isinstance(scenario, Scenario):
        team, source = _read_team(scenario, "scenario"), "scenario"
    else:
        path = Path(scenario) if scenario is not None else directory / "scenario.toml"
        if not path.is_file():
            hint = "" if scenario is not None else " (pass --scenario FILE)"
            raise VerifyError(f"{path}: missing{hint}")
        team, source = _read_team(load_scenario(path), str(path)), str(path)
    _match(team, saved, source)
    # The NLP tolerance the run used (a --tolerance on the command line is not in the scenario).
    used = _read_json(directory / "summary.json").get("settings", {})
    if isinstance(used, dict) and isinstance(used.get("tolerance"), (int, float)) and used["tolerance"] > 0:
        team = dataclasses.replace(team, nlp_tolerance=float(used["tolerance"]))
    return team, saved


# --- the group, independently ------------------------------------------------------------------
def _expm(matrices: np.ndarray) -> np.ndarray:
    """``exp`` of a stack of matrices ``(..., N, N)``: each scaled by a power of two to a 1-norm
    of at most 1/2, the Taylor polynomial, then as many squarings; NaN where not finite."""
    matrices = np.asarray(matrices, dtype=float)
    flat = matrices.reshape(-1, *matrices.shape[-2:])
    result = np.full_like(flat, np.nan)
    norms = np.abs(flat).sum(axis=-2).max(axis=-1)
    finite = np.isfinite(norms)
    squarings = np.zeros(len(flat), dtype=int)
    squarings[finite] = np.ceil(np.log2(np.maximum(norms[finite], 0.5) / 0.5)).astype(int)
    for count in np.unique(squarings[finite]):
        chosen = finite & (squarings == count)
        scaled = flat[chosen] / 2.0**count
        total = np.broadcast_to(np.eye(flat.shape[-1]), scaled.shape).copy()
        term = total.copy()
        for degree in range(1, TAYLOR_DEGREE + 1):
            term = term @ scaled / degree
            total += term
        for _ in range(count):
            total = total @ total
        result[chosen] = total
    return result.reshape(matrices.shape)


def _spline(times: np.ndarray, values: np.ndarray):
    """The not-a-knot cubic spline of knot values ``(M, m)``; NaN everywhere when one is not finite."""
    if np.isfinite(values).all():
        return scipy.interpolate.CubicSpline(times, values, axis=0)
    return lambda t: np.full((*np.shape(t), values.shape[1]), np.nan)


def _algebra_matrices(agent: _Agent, controls: np.ndarray) -> np.ndarray:
    """``sum_w u^w E_w`` ``(..., N, N)`` of controls ``(..., m)``."""
    return np.einsum("...a,aij->...ij", controls, agent.group.basis[list(agent.actuated)])


def _positions(agent: _Agent, matrices: np.ndarray) -> np.ndarray:
    """What the barrier keeps apart (theory §3): the translation column on SE(n), the pointing
    direction ``R e₁`` on SO(3)."""
    if agent.group.name == "SO3":
        return matrices[..., :, 0]
    return matrices[..., :-1, -1]


def _between_log_norm(agent: _Agent, first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """``|log(first_k^{-1} second_k)|`` ``(M,)``, NaN where either is not finite."""
    finite = np.isfinite(first).all(axis=(1, 2)) & np.isfinite(second).all(axis=(1, 2))
    norms = np.full(first.shape[0], np.nan)
    if finite.any():
        logs = batch(agent.group).between_log(first[finite], second[finite])
        norms[finite] = np.linalg.norm(logs, axis=1)
    return norms


# --- the motion between the knots ---------------------------------------------------------------
#: The two Gauss-Legendre points of [0, 1], for the fourth-order Magnus step.
GAUSS_POINTS = (0.5 - math.sqrt(3.0) / 6.0, 0.5 + math.sqrt(3.0) / 6.0)


def _flows(agent: _Agent, saved: _Saved, index: int, fractions: np.ndarray) -> np.ndarray:
    """``g(t_k + s h_k)`` ``(K, S, N, N)`` for every interval k and fraction s of ``fractions``, from
    the knot ``g_k``: ``g_k exp(s h_k u_k)`` for a direct result; for a continuous one the
    fourth-order Magnus step ``g_k exp(Ω)`` of ``ġ = g ξ(t)`` over ``[t_k, t_k + s h_k]``,
    ``Ω = δ/2 (A₁ + A₂) + √3/12 δ² [A₁, A₂]`` with ``A`` the controls' cubic spline at the two
    Gauss points (the bracket's order is that of right multiplication, ġ = g ξ)."""
    times, knots, controls = saved.times, saved.configurations[index], saved.controls[index]
    h = np.diff(times)
    steps = h[:, None] * fractions[None, :]
    if not saved.continuous:
        exponents = _algebra_matrices(agent, controls)[:, None] * steps[:, :, None, None]
    else:
        spline = _spline(times, controls)
        first, second = (_algebra_matrices(agent, spline(times[:-1, None] + point * steps)) for point in GAUSS_POINTS)
        delta = steps[:, :, None, None]
        bracket = first @ second - second @ first
        exponents = delta / 2.0 * (first + second) + math.sqrt(3.0) / 12.0 * delta**2 * bracket
    return knots[:-1, None] @ _expm(exponents)


def _dense(team: _Team, saved: _Saved) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """Dense samples of the motion: times ``(K S + 1,)``, configurations ``(K S + 1, N, N)`` and
    controls ``(K S + 1, m)`` per agent (S = :data:`SAMPLES_PER_INTERVAL`); the knots are among
    them, as saved."""
    fractions = np.arange(SAMPLES_PER_INTERVAL) / SAMPLES_PER_INTERVAL
    times = saved.times
    dense_times = np.append((times[:-1, None] + np.diff(times)[:, None] * fractions[None, :]).ravel(), times[-1])
    configurations, controls = [], []
    for index, agent in enumerate(team.agents):
        flow = _flows(agent, saved, index, fractions)
        configurations.append(np.concatenate([flow.reshape(-1, *flow.shape[2:]), saved.configurations[index][-1:]]))
        if saved.continuous:
            spline = _spline(times, saved.controls[index])
            controls.append(spline(dense_times))
        else:
            per_sample = np.repeat(saved.controls[index], SAMPLES_PER_INTERVAL, axis=0)
            controls.append(np.concatenate([per_sample, saved.controls[index][-1:]]))
    return dense_times, configurations, controls


def _motion_at(agent: _Agent, saved: _Saved, index: int, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A continuous result's configurations ``(S, N, N)`` and controls ``(S, m)`` at any
    ``times`` ``(S,)``: the Magnus step of :func:`_flows` from the last knot at or before each."""
    knots = saved.times
    k = np.clip(np.searchsorted(knots, times, side="right") - 1, 0, len(knots) - 2)
    delta = (times - knots[k])[:, None, None]
    spline = _spline(knots, saved.controls[index])
    first, second = (_algebra_matrices(agent, spline(knots[k] + point * delta[:, 0, 0])) for point in GAUSS_POINTS)
    exponents = delta / 2.0 * (first + second) + math.sqrt(3.0) / 12.0 * delta**2 * (first @ second - second @ first)
    return saved.configurations[index][k] @ _expm(exponents), spline(times)


# --- the cost's parts ------------------------------------------------------------------------------
def _kinetic(agent: _Agent, controls: np.ndarray) -> np.ndarray:
    """``C(u) = ½ uᵀ M u`` ``(M,)`` of controls ``(M, m)``."""
    return 0.5 * np.einsum("ka,ab,kb->k", controls, agent.metric, controls)


def _potential(team: _Team, configurations: Sequence[np.ndarray]) -> np.ndarray:
    """``V = sum σ / (2 φ)``, ``φ = |p_i - p_j|² - d²``, plus the obstacles' ``σ / (2 ψ)``,
    ``ψ = |p_i - c|² - r²`` ``(M,)``; +inf where some φ or ψ <= 0."""
    total = np.zeros(configurations[0].shape[0])
    terms = []
    for barrier in team.barriers:
        first, second = team.agents[barrier.first], team.agents[barrier.second]
        delta = _positions(first, configurations[barrier.first]) - _positions(second, configurations[barrier.second])
        terms.append((np.sum(delta**2, axis=1) - barrier.distance**2, barrier.sigma))
    for obstacle in team.obstacles:
        delta = _positions(team.agents[obstacle.agent], configurations[obstacle.agent]) - obstacle.center
        terms.append((np.sum(delta**2, axis=1) - obstacle.radius**2, obstacle.sigma))
    for margin, sigma in terms:
        with np.errstate(divide="ignore"):
            total = total + np.where(margin > 0, sigma / (2.0 * np.where(margin > 0, margin, 1.0)), np.inf)
    return total


def _simpson(values: np.ndarray, times: np.ndarray) -> float:
    """Composite Simpson's rule on the dense samples: each knot interval holds an even number
    :data:`SAMPLES_PER_INTERVAL` of equal steps."""
    per = SAMPLES_PER_INTERVAL
    h = np.diff(times[::per]) / per
    weights = np.ones(per + 1)
    weights[1:-1:2], weights[2:-1:2] = 4.0, 2.0
    blocks = np.lib.stride_tricks.sliding_window_view(values, per + 1)[::per]
    return float(np.sum(h / 3.0 * (blocks @ weights)))


# --- the checks --------------------------------------------------------------------------------------
def _on_group_check(team: _Team, saved: _Saved) -> Check:
    worst, where = 0.0, ""
    for index, agent in enumerate(team.agents):
        matrices = saved.configurations[index]
        size = matrices.shape[1]
        rotation = matrices if agent.group.name == "SO3" else matrices[:, :-1, :-1]
        defect = np.linalg.norm(np.swapaxes(rotation, 1, 2) @ rotation - np.eye(rotation.shape[1]), axis=(1, 2))
        defect = defect + (np.abs(np.linalg.det(rotation) - 1.0) > 0.5)
        if agent.group.name != "SO3":
            bottom = np.zeros(size)
            bottom[-1] = 1.0
            defect = defect + np.linalg.norm(matrices[:, -1, :] - bottom, axis=1)
        k = int(np.argmax(np.where(np.isnan(defect), np.inf, defect)))
        if not defect[k] <= worst:
            worst, where = float(defect[k]), f"{agent.name}, knot {k}"
    if saved.continuous:
        tolerance = TOLERANCES["continuous on the group"] * (1.0 + team.horizon)
    else:
        tolerance = (len(saved.times) - 1) * _direct_tolerance(team)
    return Check("on the group", worst, tolerance, "<=", where)


def _dynamics_check(team: _Team, saved: _Saved) -> Check:
    """The worst ratio of a knot's distance from the flow of the previous one to its tolerance."""
    h = np.diff(saved.times)
    worst = (-1.0, 0.0, 1.0, "")
    for index, agent in enumerate(team.agents):
        predicted = _flows(agent, saved, index, np.ones(1))[:, 0]
        residual = _between_log_norm(agent, predicted, saved.configurations[index][1:])
        if saved.continuous:
            speed = np.linalg.norm(saved.controls[index], axis=1)
            tolerance = TOLERANCES["continuous residual"] * h * (1.0 + np.maximum(speed[:-1], speed[1:]))
        else:
            tolerance = np.full(h.shape, _direct_tolerance(team))
        ratio = np.where(np.isnan(residual), np.inf, residual / tolerance)
        k = int(np.argmax(ratio))
        if ratio[k] > worst[0]:
            worst = (ratio[k], residual[k], tolerance[k], f"{agent.name}, interval {k} (t = {saved.times[k]:.4g})")
    return Check("dynamics", float(worst[1]), float(worst[2]), "<=", worst[3])


def _direct_tolerance(team: _Team) -> float:
    return max(TOLERANCES["direct constraints"], 100.0 * team.nlp_tolerance)


def _boundary_check(team: _Team, saved: _Saved) -> Check:
    tolerance = TOLERANCES["continuous boundary"] if saved.continuous else _direct_tolerance(team)
    worst, where = 0.0, ""
    for index, agent in enumerate(team.agents):
        knots = saved.configurations[index]
        ends = _between_log_norm(agent, np.array([agent.start, agent.goal]), np.array([knots[0], knots[-1]]))
        for label, value in zip(("start", "goal"), ends, strict=True):
            if not value <= worst:
                worst, where = float(value), f"{agent.name}, {label}"
    return Check("boundary", worst, tolerance, "<=", where)


def _cost(team: _Team, saved: _Saved, dense) -> tuple[float, float]:
    """``J`` recomputed and its absolute tolerance. Direct: ``sum_k h C(u_k)`` (exact for
    constant controls) plus the trapezoid rule on V at the knots, theory §8's objective.
    Continuous: Simpson's rule on the dense samples."""
    h = np.diff(saved.times)
    if saved.continuous:
        dense_times, configurations, controls = dense
        integrand = _potential(team, configurations)
        for index, agent in enumerate(team.agents):
            integrand = integrand + _kinetic(agent, controls[index])
        cost = _simpson(integrand, dense_times)
        # |ΔJ| <= 1e-6 (T + J), the residual bound on the cost row.
        return cost, TOLERANCES["continuous cost"] * (team.horizon + abs(cost))
    cost = sum(float(h @ _kinetic(agent, saved.controls[index])) for index, agent in enumerate(team.agents))
    potential = _potential(team, saved.configurations)
    cost += float(np.sum(0.5 * h * (potential[:-1] + potential[1:])))
    return cost, TOLERANCES["direct cost"] * abs(cost)


def _cost_check(costs: dict[str, float], cost: float, tolerance: float) -> Check:
    """The saved costs against the recomputed one, relative to it."""
    scale = max(abs(cost), 1e-300)
    errors = {name: abs(value - cost) / scale for name, value in costs.items()}
    name = max(errors, key=lambda key: errors[key] if not math.isnan(errors[key]) else math.inf)
    where = f"{name}: {costs[name]:.12g}, recomputed {cost:.12g}"
    return Check("cost", float(errors[name]), float(tolerance / scale), "<=", where)


def _separation_check(team: _Team, dense) -> Check:
    """The pair closest to its safety distance (smallest distance / d) on the dense samples."""
    dense_times, configurations, _ = dense
    worst = (math.inf, math.inf, 0.0, "no pair has a barrier")
    for barrier in team.barriers:
        first, second = team.agents[barrier.first], team.agents[barrier.second]
        delta = _positions(first, configurations[barrier.first]) - _positions(second, configurations[barrier.second])
        distance = np.linalg.norm(delta, axis=1)
        k = int(np.argmin(np.where(np.isnan(distance), -np.inf, distance)))
        ratio = distance[k] / barrier.distance
        if not ratio >= worst[0]:
            worst = (ratio, float(distance[k]), barrier.distance, f"{barrier.label}, t = {dense_times[k]:.4g}")
    if not team.barriers:
        return Check("separation", math.inf, 0.0, ">=", worst[3])
    return Check("separation", worst[1], worst[2], ">=", worst[3])


def _clearance_check(team: _Team, dense) -> Check:
    """The agent closest to an obstacle's keep-out radius (smallest |p - c| / r) on the dense samples."""
    dense_times, configurations, _ = dense
    worst = (math.inf, math.inf, 0.0, "")
    for obstacle in team.obstacles:
        delta = _positions(team.agents[obstacle.agent], configurations[obstacle.agent]) - obstacle.center
        distance = np.linalg.norm(delta, axis=1)
        k = int(np.argmin(np.where(np.isnan(distance), -np.inf, distance)))
        ratio = distance[k] / obstacle.radius
        if not ratio >= worst[0]:
            worst = (ratio, float(distance[k]), obstacle.radius, f"{obstacle.label}, t = {dense_times[k]:.4g}")
    return Check("obstacle clearance", worst[1], worst[2], ">=", worst[3])


def _hamiltonian_check(team: _Team, saved: _Saved) -> Check:
    """``H = sum C(u) - V(g)`` at the knots, where both are saved: ``max |H_k - H_0| / max(1, |H_0|)``."""
    hamiltonian = -_potential(team, saved.configurations)
    for index, agent in enumerate(team.agents):
        hamiltonian = hamiltonian + _kinetic(agent, saved.controls[index])
    drift = np.abs(hamiltonian - hamiltonian[0]) / max(1.0, abs(float(hamiltonian[0])))
    k = int(np.argmax(np.where(np.isnan(drift), np.inf, drift)))
    return Check(
        "hamiltonian", float(drift[k]), TOLERANCES["hamiltonian"], "<=", f"knot {k} (t = {saved.times[k]:.4g})"
    )


def verify_result(directory: str | Path, scenario: str | Path | Scenario | None = None) -> Verification:
    """Re-check the result ``lieswarm solve`` wrote into ``directory``, independently of the solvers.

    Parameters
    ----------
    directory
        A folder holding ``solution.npz`` and ``summary.json``.
    scenario
        The scenario file (or a loaded :class:`~lieswarm.io.scenario.Scenario`); default
        ``directory/scenario.toml``.

    Returns
    -------
    Verification
        One :class:`Check` per row: ``on the group``, ``dynamics``, ``boundary``, ``cost``,
        ``separation``, with obstacles ``obstacle clearance``, and, for indirect results, ``hamiltonian``.

    Raises
    ------
    VerifyError
        A missing or unreadable folder or file, or a scenario that does not describe the result.
    ScenarioError
        An invalid scenario file (one line per problem).
    """
    directory = Path(directory)
    team, saved = _load(directory, scenario)
    with np.errstate(invalid="ignore", over="ignore"):
        if saved.plans and len(saved.plans) == len(team.agents):
            checks = _checks_of_plans(team, saved)
        elif saved.parts and not all(np.array_equal(part.times, saved.times) for part in saved.parts):
            checks = _checks_of_parts(team, saved)
        else:
            checks, cost, tolerance = _motion_checks(team, saved)
            checks.insert(3, _cost_check(saved.costs, cost, tolerance))
    return Verification(str(directory), saved.method, tuple(checks))


def _motion_checks(team: _Team, saved: _Saved) -> tuple[list[Check], float, float]:
    """Every check but the cost's, and the recomputed cost with its absolute tolerance."""
    dense = _dense(team, saved)
    checks = [
        _on_group_check(team, saved),
        _dynamics_check(team, saved),
        _boundary_check(team, saved),
        _separation_check(team, dense),
    ]
    if team.obstacles:
        checks.append(_clearance_check(team, dense))
    if saved.method == "indirect" and saved.continuous:
        checks.append(_hamiltonian_check(team, saved))
    return checks, *_cost(team, saved, dense)


def _checks_of_parts(team: _Team, saved: _Saved) -> list[Check]:
    """A team solved as independent groups on different grids: each group checked on its own
    arrays (the worst of each check kept), their costs summed against the team's, and the
    team's knots against each group's (``merged``)."""
    rows: dict[str, list[Check]] = {}
    total, tolerance, merged = 0.0, 0.0, Check("merged", 0.0, TOLERANCES["merged"], "<=", "")
    for part in saved.parts:
        sub = _restrict(team, part.names)
        checks, cost, part_tolerance = _motion_checks(sub, part)
        total, tolerance = total + cost, tolerance + part_tolerance
        label = "+".join(part.names)
        for check in checks:
            rows.setdefault(check.name, []).append(dataclasses.replace(check, where=f"group {label}: {check.where}"))
        merged = max(merged, _merged_check(team, saved, part), key=lambda check: check.value / check.tolerance)
    checks = [min(found, key=_margin) for found in rows.values()]
    checks.insert(3, _cost_check(saved.costs, total, tolerance))
    return [*checks, merged]


def _margin(check: Check) -> float:
    """How far inside its tolerance a check is: tolerance / value, or value / tolerance for a
    lower bound (NaN: -inf, the worst)."""
    small, large = (check.value, check.tolerance) if check.relation == "<=" else (check.tolerance, check.value)
    if math.isnan(check.value):
        return -math.inf
    return math.inf if small == 0 else large / small


def _merged_check(team: _Team, saved: _Saved, part: _Saved) -> Check:
    """``|log(g_part^{-1} g_team)|`` at the group's knots, each matched with the team's nearest knot."""
    nearest = np.clip(np.searchsorted(saved.times, part.times), 1, len(saved.times) - 1)
    nearest = np.where(
        np.abs(saved.times[nearest - 1] - part.times) < np.abs(saved.times[nearest] - part.times), nearest - 1, nearest
    )
    worst = Check("merged", 0.0, TOLERANCES["merged"], "<=", "")
    for position, name in enumerate(part.names):
        index = saved.names.index(name)
        gaps = _between_log_norm(
            team.agents[index], part.configurations[position], saved.configurations[index][nearest]
        )
        k = int(np.argmax(np.where(np.isnan(gaps), np.inf, gaps)))
        if not gaps[k] <= worst.value:
            worst = Check("merged", float(gaps[k]), TOLERANCES["merged"], "<=", f"{name}, t = {part.times[k]:.4g}")
    return worst


def _checks_of_plans(team: _Team, saved: _Saved) -> list[Check]:
    """A prioritized result: each agent's dynamics and boundary on its own plan's mesh; the
    separations and the cost on the team's grid refined :data:`SAMPLES_PER_INTERVAL` times,
    every agent's motion read off its plan; the team's knots against the plans (``merged``)."""
    fractions = np.arange(SAMPLES_PER_INTERVAL) / SAMPLES_PER_INTERVAL
    times = saved.times
    dense_times = np.append((times[:-1, None] + np.diff(times)[:, None] * fractions[None, :]).ravel(), times[-1])
    rows: dict[str, list[Check]] = {}
    configurations: list = [None] * len(team.agents)
    controls: list = [None] * len(team.agents)
    merged = Check("merged", 0.0, TOLERANCES["merged"], "<=", "")
    for plan in saved.plans:
        sub = _restrict(team, plan.names)
        for check in (_on_group_check(sub, plan), _dynamics_check(sub, plan), _boundary_check(sub, plan)):
            rows.setdefault(check.name, []).append(check)
        index = saved.names.index(plan.names[0])
        configurations[index], controls[index] = _motion_at(sub.agents[0], plan, 0, dense_times)
        gaps = _between_log_norm(
            sub.agents[0], configurations[index][::SAMPLES_PER_INTERVAL], saved.configurations[index]
        )
        k = int(np.argmax(np.where(np.isnan(gaps), np.inf, gaps)))
        if not gaps[k] <= merged.value:
            merged = Check("merged", float(gaps[k]), TOLERANCES["merged"], "<=", f"{plan.names[0]}, t = {times[k]:.4g}")
    dense = (dense_times, configurations, controls)
    cost, tolerance = _cost(team, saved, dense)
    checks = [min(found, key=_margin) for found in rows.values()]
    clearance = [_clearance_check(team, dense)] if team.obstacles else []
    return [*checks, _cost_check(saved.costs, cost, tolerance), _separation_check(team, dense), *clearance, merged]
