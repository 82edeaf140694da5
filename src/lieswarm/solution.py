"""Solver results: trajectories, costs, status with actionable messages, and the certificate."""

from __future__ import annotations

import enum
import io
import json
import os
import zipfile
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["NPZ_DATE", "Certificate", "Solution", "SolveError", "Status", "jsonable", "write_npz"]


class Status(enum.Enum):
    """How a solve ended. ``status.message`` says what happened and what to try."""

    CONVERGED = "converged"
    ACCEPTABLE = "acceptable"
    ITERATION_LIMIT = "iteration_limit"
    INFEASIBLE = "infeasible"
    RESTORATION_FAILED = "restoration_failed"
    NUMERICAL_ERROR = "numerical_error"
    GUESS_COLLIDES = "guess_collides"
    COLLIDES_BETWEEN_KNOTS = "collides_between_knots"
    LEFT_BARRIER_DOMAIN = "left_barrier_domain"
    BVP_MESH_LIMIT = "bvp_mesh_limit"
    BVP_SINGULAR = "bvp_singular"
    BVP_OUT_OF_MEMORY = "bvp_out_of_memory"
    NOT_CERTIFIED = "not_certified"
    INTERRUPTED = "interrupted"
    TIME_LIMIT = "time_limit"
    WORKER_ERROR = "worker_error"

    @property
    def message(self) -> str:
        return _MESSAGES[self]

    @property
    def is_successful(self) -> bool:
        return self is Status.CONVERGED


_MESSAGES = {
    Status.CONVERGED: "converged",
    Status.WORKER_ERROR: (
        "the solve raised an exception in its worker, quoted above: it is a bug or a resource "
        "limit (memory) rather than a property of the problem; rerun that problem alone to see it"
    ),
    Status.ACCEPTABLE: (
        "stopped at IPOPT's acceptable tolerance, not the requested one: the result is approximate; "
        "try more intervals, a looser tolerance (--tolerance), or in Python a warm start from a "
        "coarser solve (warm_start=...)"
    ),
    Status.ITERATION_LIMIT: (
        "hit the iteration limit before converging: raise it (--max-iterations, or max_iterations "
        "in the [solver] table or in Python), lengthen the horizon if the agents must crowd, or in "
        "Python warm-start from a coarser solve (fewer intervals)"
    ),
    Status.INFEASIBLE: (
        "the NLP appears locally infeasible: check that each goal is reachable with the actuated "
        "directions, that the safety distances leave room to pass, and try another initial guess"
    ),
    Status.RESTORATION_FAILED: (
        "IPOPT's feasibility restoration failed: the guess is probably poor; try other guesses "
        "(explore=N, or guess=... from lieswarm.guesses), more intervals, or a smaller safety distance"
    ),
    Status.NUMERICAL_ERROR: (
        "the solver stopped on a numerical error (NaN/inf or a failed step): check the scenario "
        "scales (distances, horizon, sigma) and try more intervals"
    ),
    Status.GUESS_COLLIDES: (
        "the initial guess (given, or the nearest of those built) puts some pair closer than its "
        "safety distance at a knot, where the barrier is undefined: pass a guess that keeps every "
        "pair apart, lengthen the horizon or reduce the safety distance"
    ),
    Status.COLLIDES_BETWEEN_KNOTS: (
        "the NLP converged, but the motion brings a pair inside its safety distance (or an agent inside an "
        "obstacle) between two knots, "
        "where the barrier is not evaluated: use more intervals, or weigh the cheapest control more in "
        "the metric (a cheap control lets an agent jump past another within one interval)"
    ),
    Status.LEFT_BARRIER_DOMAIN: (
        "an iterate of the boundary-value solver left the barrier's domain (a pair came closer than "
        "its safety distance): refine the direct solution (more intervals) before the indirect stage"
    ),
    Status.BVP_MESH_LIMIT: (
        "the boundary-value solver hit its mesh-node limit: raise max_nodes, or warm-start it from a "
        "direct solve with more intervals"
    ),
    Status.BVP_SINGULAR: (
        "the boundary-value solver met a singular Jacobian: the direct solution may sit near a "
        "degenerate extremal; try more intervals or another initial guess"
    ),
    Status.BVP_OUT_OF_MEMORY: (
        "the boundary-value solver ran out of memory factorising its collocation Jacobian (its "
        "blocks grow with the square of the number of states: teams of about 25 agents and more): "
        "for teams this large use the direct method (--method direct), whose solution is kept here, "
        "or split the team into groups that do not interact"
    ),
    Status.NOT_CERTIFIED: (
        "the indirect solve finished but a certificate check failed (see certificate.failures): "
        "refine with more intervals or a tighter tolerance"
    ),
    Status.INTERRUPTED: "interrupted by the user",
    Status.TIME_LIMIT: (
        "the run reached its time limit before it finished: the result is the best found so far, "
        "not a complete solve; raise the limit (--time-limit, [solver] time_limit, time_limit=), "
        "or ask for less work (fewer --intervals, a smaller --explore)"
    ),
}


class SolveError(RuntimeError):
    """Raised with ``throw=True`` when a solve does not succeed. Holds the solution."""

    def __init__(self, solution: Solution):
        self.solution = solution
        super().__init__(f"{solution.status.value}: {solution.message}")


@dataclass
class Certificate:
    """Evidence that a solution satisfies the necessary conditions (theory §5–§6).

    Every figure is compared with its documented tolerance in :attr:`tolerances`;
    ``certified`` is true only when all pass.
    """

    bvp_residual: float
    boundary_residual: float
    hamiltonian_drift: float
    direct_cost: float
    direct_cost_extrapolated: float
    indirect_cost: float
    direct_indirect_gap: float
    min_separation: float
    min_margin: float
    tolerances: dict[str, float]
    failures: list[str] = field(default_factory=list)
    #: The direct grids ``[K, 2K]`` of ``direct_cost`` and the Richardson extrapolation (finer
    #: than the requested K when the gap alone failed there and the pair moved on).
    direct_intervals: list[int] | None = None
    #: The gap of the direct extrapolation against the same extrapolation of the continuous
    #: solution's own direct cost (:func:`lieswarm.solvers.certificate.sampled_direct_cost`),
    #: measured when ``direct_indirect_gap`` alone is above its tolerance; None otherwise.
    sampled_gap: float | None = None
    #: The smallest obstacle margin ψ = |p − c|² − r² (theory §9) along the motion; +inf without
    #: obstacle barriers.
    min_obstacle_margin: float = float("inf")

    @property
    def certified(self) -> bool:
        """True when a certificate was computed and every one of its checks passed."""
        return not self.failures

    #: Figures that are +inf when no pair has a barrier: null in JSON, like summary.json's
    #: top-level ``min_separation``.
    _UNBOUNDED = ("min_separation", "min_margin", "min_obstacle_margin")

    def to_dict(self, strict: bool = True) -> dict[str, Any]:
        data = {item.name: getattr(self, item.name) for item in fields(self)}
        data["certified"] = self.certified
        for name in self._UNBOUNDED:
            if data[name] == float("inf"):
                data[name] = None
        return jsonable(data, strict)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Certificate:
        names = {item.name for item in fields(cls)}
        values = {key: _float_or_value(value) for key, value in data.items() if key in names}
        for name in cls._UNBOUNDED:
            if name in values and values[name] is None:
                values[name] = float("inf")
        return cls(**values)

    def verdict(self) -> str:
        if self.certified:
            return (
                f"certified: bvp residual {self.bvp_residual:.1e}, boundary {self.boundary_residual:.1e}, "
                f"Hamiltonian drift {self.hamiltonian_drift:.1e}, direct/indirect gap {self.direct_indirect_gap:.1e}"
                + ("" if self.sampled_gap is None else f" (against the sampled solution {self.sampled_gap:.1e})")
            )
        return "not certified: " + "; ".join(self.failures)


@dataclass(eq=False)
class Solution:
    """The result of a solve.

    Arrays are per agent (lists indexed like the problem's agents), because agents may live
    on different groups.

    Attributes
    ----------
    times
        Knot times ``(M,)``.
    configurations
        Per agent, ``(M, N, N)`` matrices at the knots.
    control_times
        Times ``(Mc,)`` of the controls: interval midpoints for the direct method (controls
        are constant on each interval), the knots for the indirect one.
    controls
        Per agent, ``(Mc, m)``.
    costate_times, costates
        Body-frame costates ``μ`` ``(Mμ, n)`` per agent (theory §8 for the direct method).
    cost
        ``J``: the discrete objective for the direct method, the integral along the continuous
        solution for the indirect one.
    energies
        ``∫ C_i`` per agent name. ``potential`` is the potential part of ``J``.
    min_separation
        Per pair ``"a-b"``: ``{"distance": ..., "time": ...}``.
    status, message
        How the solve ended; the message suggests a fix when it failed.
    certificate
        The :class:`Certificate` of an indirect or prioritized solve. None for the direct method,
        and whenever there is no continuous solution to check (the direct stage or the
        boundary-value stage failed): :attr:`certified` is then False. Neither raises.
    """

    method: str
    agent_names: list[str]
    group_names: list[str]
    times: np.ndarray
    configurations: list[np.ndarray]
    poses: list[np.ndarray]
    control_times: np.ndarray
    controls: list[np.ndarray]
    costate_times: np.ndarray
    costates: list[np.ndarray]
    cost: float
    energies: dict[str, float]
    potential: float
    min_separation: dict[str, dict[str, float]]
    status: Status
    message: str
    iterations: int
    timings: dict[str, float]
    intervals: int
    boundary_residual: float = float("nan")
    barrier_multipliers: np.ndarray | None = None
    certificate: Certificate | None = None
    stats: dict[str, Any] = field(default_factory=dict)
    stages: dict[str, Solution] = field(default_factory=dict)
    #: For indirect solutions, ``t -> y(t)`` of the boundary-value state (not saved to .npz).
    interpolant: Any = field(default=None, repr=False, compare=False)
    #: The :class:`~lieswarm.explore.Exploration` that chose this optimum, if any (not saved).
    exploration: Any = field(default=None, repr=False, compare=False)

    def __eq__(self, other: object) -> bool:
        """Field by field, arrays by value (``load(save(s)) == s``); the interpolant and the
        exploration, which are not saved, are not compared."""
        if not isinstance(other, Solution):
            return NotImplemented
        return all(_same(getattr(self, item.name), getattr(other, item.name)) for item in fields(self) if item.compare)

    __hash__ = None  # mutable, compared by value

    @property
    def converged(self) -> bool:
        return self.status.is_successful

    @property
    def certified(self) -> bool:
        """True when a certificate was computed and every one of its checks passed."""
        return self.certificate is not None and self.certificate.certified

    @property
    def smallest_separation(self) -> float:
        if not self.min_separation:
            return float("inf")
        return min(entry["distance"] for entry in self.min_separation.values())

    def pose_trajectory(self, name: str) -> np.ndarray:
        return self.poses[self.agent_names.index(name)]

    # --- persistence ------------------------------------------------------------------------
    _ARRAY_LISTS = ("configurations", "poses", "controls", "costates")

    def save(self, path: str | Path, *, timings: bool = True) -> None:
        """Write every field to a ``.npz`` file; :meth:`load` restores it exactly.

        The file's bytes depend on the fields alone: its zip entries carry a fixed date
        (:data:`NPZ_DATE`), not the time of writing. ``timings=False`` leaves out the clock
        readings (``timings``, here and in every stage), the one field that differs between two
        runs of the same solve, so that their files are byte for byte the same; the solution
        read back then has empty ``timings``.
        """
        arrays: dict[str, np.ndarray] = {
            "times": self.times,
            "control_times": self.control_times,
            "costate_times": self.costate_times,
        }
        for name in self._ARRAY_LISTS:
            for index, array in enumerate(getattr(self, name)):
                arrays[f"{name}_{index}"] = np.asarray(array)
        if self.barrier_multipliers is not None:
            arrays["barrier_multipliers"] = self.barrier_multipliers
        metadata = {
            "method": self.method,
            "agent_names": self.agent_names,
            "group_names": self.group_names,
            "cost": self.cost,
            "energies": self.energies,
            "potential": self.potential,
            "min_separation": self.min_separation,
            "status": self.status.value,
            "message": self.message,
            "iterations": self.iterations,
            "timings": self.timings if timings else {},
            "intervals": self.intervals,
            "boundary_residual": self.boundary_residual,
            "certificate": self.certificate.to_dict(strict=False) if self.certificate else None,
            "stats": self.stats,
            "stages": list(self.stages),
        }
        arrays["metadata"] = np.array(json.dumps(jsonable(metadata, strict=False)))
        for stage_name, stage in self.stages.items():
            stage_arrays = stage._to_arrays(timings)
            for key, value in stage_arrays.items():
                arrays[f"stage.{stage_name}.{key}"] = value
        write_npz(path, arrays)

    def _to_arrays(self, timings: bool = True) -> dict[str, np.ndarray]:
        buffer = io.BytesIO()
        self.save(buffer, timings=timings)
        return {"blob": np.frombuffer(buffer.getvalue(), dtype=np.uint8)}

    @classmethod
    def load(cls, path) -> Solution:
        """The solution written by :meth:`save` (which, like ``numpy.savez``, adds ``.npz``)."""
        if isinstance(path, (str, Path)):
            path = Path(path)
            if not path.exists() and path.suffix != ".npz" and path.with_name(path.name + ".npz").exists():
                path = path.with_name(path.name + ".npz")
        with np.load(path, allow_pickle=False) as data:
            metadata = json.loads(str(data["metadata"]))
            count = len(metadata["agent_names"])
            lists = {name: [np.array(data[f"{name}_{index}"]) for index in range(count)] for name in cls._ARRAY_LISTS}
            stages = {}
            for stage_name in metadata.get("stages", []):
                blob = data[f"stage.{stage_name}.blob"].tobytes()
                stages[stage_name] = cls.load(io.BytesIO(blob))
            certificate = metadata.get("certificate")
            return cls(
                method=metadata["method"],
                agent_names=metadata["agent_names"],
                group_names=metadata["group_names"],
                times=np.array(data["times"]),
                control_times=np.array(data["control_times"]),
                costate_times=np.array(data["costate_times"]),
                cost=metadata["cost"],
                energies=metadata["energies"],
                potential=metadata["potential"],
                min_separation=metadata["min_separation"],
                status=Status(metadata["status"]),
                message=metadata["message"],
                iterations=metadata["iterations"],
                timings=metadata["timings"],
                intervals=metadata["intervals"],
                boundary_residual=metadata["boundary_residual"],
                barrier_multipliers=(np.array(data["barrier_multipliers"]) if "barrier_multipliers" in data else None),
                certificate=Certificate.from_dict(certificate) if certificate else None,
                stats=metadata["stats"],
                stages=stages,
                **lists,
            )

    def summary(self) -> dict[str, Any]:
        """The fields of ``summary.json`` that come from the solution itself."""
        data = {
            "method": self.method,
            "intervals": self.intervals,
            "status": self.status.value,
            "converged": self.converged,
            "message": self.message,
            "cost": self.cost,
            "energy": self.energies,
            "potential": self.potential,
            # No interacting pair: null rather than an infinite distance.
            "min_separation": self.smallest_separation if np.isfinite(self.smallest_separation) else None,
            "pair_min_separation": self.min_separation,
            "boundary_residual": self.boundary_residual,
            "iterations": self.iterations,
            "timings": self.timings,
        }
        along = self.stats.get("min_separation_along_motion")
        if along:
            # Direct solutions: the knots' figures above, and the motion between them (sampled).
            data["min_separation_along_motion"] = min(entry["distance"] for entry in along.values())
            data["pair_min_separation_along_motion"] = along
        if self.certificate is not None:
            data["certificate"] = self.certificate.to_dict()
        return jsonable(data)


#: The date stamped on every entry of a saved ``.npz`` (zip's earliest): ``numpy.savez``
#: stamps the time of writing, which would make two saves of one solution differ.
NPZ_DATE = (1980, 1, 1, 0, 0, 0)


def write_npz(path: Any, arrays: dict[str, np.ndarray]) -> None:
    """``numpy.savez_compressed(path, **arrays)`` with the fixed date :data:`NPZ_DATE` on each
    entry (a file object, or a path to which ``.npz`` is added when missing, as numpy does)."""
    if not hasattr(path, "write"):
        path = os.fspath(path)
        if not path.endswith(".npz"):
            path += ".npz"
    with zipfile.ZipFile(path, mode="w", compression=zipfile.ZIP_DEFLATED) as archive:
        for key, value in arrays.items():
            info = zipfile.ZipInfo(key + ".npy", date_time=NPZ_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            # zip64 always, as numpy writes it (numpy gh-10776: entries over 2 GiB).
            with archive.open(info, "w", force_zip64=True) as entry:
                np.lib.format.write_array(entry, np.asanyarray(value), allow_pickle=False)


def _same(a: Any, b: Any) -> bool:
    """Equality of nested fields: arrays by value, sequences and dicts element by element,
    NaN equal to NaN (a saved and reloaded solution compares equal to the original)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.shape == b.shape and bool(
            np.array_equal(a, b, equal_nan=a.dtype.kind in "fc" and b.dtype.kind in "fc")
        )
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[key], b[key]) for key in a)
    if isinstance(a, float) and isinstance(b, float) and np.isnan(a) and np.isnan(b):
        return True
    return bool(a == b)


def jsonable(value: Any, strict: bool = True) -> Any:
    """``value`` with NumPy scalars and arrays, tuples and enums turned into plain JSON types.

    Parameters
    ----------
    value
        Nested dicts, lists, tuples, arrays and scalars.
    strict
        Turn NaN and inf into the strings ``"nan"``, ``"inf"``, ``"-inf"`` (valid JSON for any
        reader); otherwise they stay floats (Python's ``json`` reads them back).
    """
    if isinstance(value, dict):
        return {str(key): jsonable(item, strict) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(item, strict) for item in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist(), strict)
    if isinstance(value, (np.floating, float)):
        value = float(value)
        if np.isfinite(value) or not strict:
            return value
        return str(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.bool_,)):
        return bool(value)
    if isinstance(value, enum.Enum):
        return value.value
    return value


def _float_or_value(value: Any) -> Any:
    if isinstance(value, str) and value in ("nan", "inf", "-inf"):
        return float(value)
    return value
