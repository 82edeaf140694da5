"""What ``lieswarm solve`` writes: ``summary.json``, ``trajectory.csv``, ``solution.npz``,
``scenario.toml``, ``alternatives.json`` and ``alternatives.npz``, the output folder they go into,
and :func:`load_result`, which reads a result back (``lieswarm plot`` and ``animate``).

A run's folder is replaced whole and at once (:class:`OutputFolder`): the outputs are written
into a hidden sibling, ``.NAME.tmp-<pid>-<hex>``, which is swapped into place at the end, so that
a crash, a ``kill -9`` or an interrupt leaves either the previous complete result or nothing at
``NAME``. A lock on the hidden sibling ``.NAME.lock`` (``fcntl.flock``, released by the system
when its process dies) keeps a second run out of the folder while the first one runs.
"""

from __future__ import annotations

import contextlib
import csv
import ctypes
import dataclasses
import errno
import functools
import io
import json
import os
import re
import secrets
import shutil
import sys
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from lieswarm import runtime
from lieswarm.groups import GROUPS
from lieswarm.io.scenario import Scenario, SolverSettings, load_scenario
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.windings import pair_windings, winding_classes
from lieswarm.solution import Solution, jsonable, write_npz
from lieswarm.solvers.common import merged_clearances, obstacle_clearance_report
from lieswarm.solvers.prioritized import restricted_problem

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: no advisory locks, runs are not kept apart
    fcntl = None

__all__ = [
    "ANIMATION_FORMATS",
    "FIGURES",
    "FIGURE_FORMATS",
    "OUTPUT_FILES",
    "TIMING_KEYS",
    "OutputFolder",
    "OutputFolderError",
    "ResultError",
    "SavedResult",
    "exchange_paths",
    "explorations_of",
    "load_result",
    "obstacle_min_clearance",
    "replacement_refusal",
    "request_fields",
    "unwritable_reason",
    "without_timings",
    "write_outputs",
    "write_trajectory_csv",
]

#: The figures ``lieswarm plot`` and ``solve --plot`` write, by name (``NAME.FORMAT``).
FIGURES = ("trajectories", "controls", "separations", "certificate", "alternatives")
#: The file formats of the figures; the first is the default.
FIGURE_FORMATS = ("png", "pdf", "svg")
#: The animation's file formats (``animation.FORMAT``); the first is the default.
ANIMATION_FORMATS = ("gif", "mp4")

#: Every file ``lieswarm solve`` (and ``plot``, ``animate``) may write into its output directory.
OUTPUT_FILES = (
    "summary.json",
    "trajectory.csv",
    "solution.npz",
    "scenario.toml",
    "alternatives.json",
    "alternatives.npz",
    *(f"{name}.{kind}" for name in FIGURES for kind in FIGURE_FORMATS),
    *(f"animation.{kind}" for kind in ANIMATION_FORMATS),
    "report.html",
)

#: The ``summary.json`` keys that hold clock readings in seconds, at any depth: ``timings``,
#: ``solve_time_s`` and each exploration report's ``time_s``. They are the only fields that
#: differ between two runs of one scenario with the same options (see :func:`without_timings`).
TIMING_KEYS = frozenset({"timings", "solve_time_s", "time_s"})


def without_timings(data: Any) -> Any:
    """``data`` (a summary as read from ``summary.json``) without its :data:`TIMING_KEYS`, at any depth."""
    if isinstance(data, dict):
        return {key: without_timings(value) for key, value in data.items() if key not in TIMING_KEYS}
    if isinstance(data, list):
        return [without_timings(item) for item in data]
    return data


def unwritable_reason(directory: Path) -> str | None:
    """Why the outputs could not be written into ``directory`` (checked before solving), or None.

    The folder is replaced beside itself, so its parent must be writable too.
    """
    if directory.exists():
        if not directory.is_dir():
            return f"expected a directory for the outputs, {str(directory)!r} is a file"
        parent = Path(os.path.realpath(directory)).parent
        if not os.access(parent, os.W_OK | os.X_OK):
            return f"cannot replace {str(directory)!r}: {str(parent)!r} is not writable"
        return None
    parent = directory.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        return f"cannot create {str(directory)!r}: {str(parent)!r} is a file"
    if not os.access(parent, os.W_OK | os.X_OK):
        return f"cannot create {str(directory)!r}: {str(parent)!r} is not writable"
    return None


def replacement_refusal(directory: Path, scenario_name: str, *, force: bool = False) -> str | None:
    """Why a run of ``scenario_name`` may not replace ``directory`` whole, or None when it may.

    It may replace a folder that does not exist, an empty one, and one that holds an earlier
    result of the same scenario (a ``summary.json`` naming it, beside other :data:`OUTPUT_FILES`
    only); with ``force``, also another scenario's result. A folder that holds anything else (a
    user's own files, a folder lieswarm did not write) is never replaced: the reason names one
    of its files.
    """
    shown = str(directory)
    if not directory.exists():
        return None
    if not directory.is_dir():
        return f"expected a directory for the outputs, {shown!r} is a file"
    names = sorted(os.listdir(directory))
    if not names:
        return None
    try:
        summary = json.loads((directory / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        summary = None
    scenario = summary.get("scenario") if isinstance(summary, dict) else None
    foreign = names if not isinstance(scenario, str) else [name for name in names if name not in OUTPUT_FILES]
    if foreign:
        return (
            f"{shown!r} holds {foreign[0]!r}, which lieswarm did not write; a run replaces its output folder "
            f"whole, so give a new or empty folder, or move {foreign[0]!r} away"
        )
    if scenario != scenario_name and not force:
        return (
            f"{shown!r} holds the result of scenario {scenario!r}, not {scenario_name!r}: "
            "pass --force to replace it, or give another folder"
        )
    return None


class OutputFolderError(Exception):
    """Why a run may not write into its output folder (one line, said before solving)."""


class OutputFolder:
    """The output folder of one run, replaced whole and at once.

    :meth:`claim` locks the folder and checks that it may be replaced; the outputs go into
    :meth:`staging`, a hidden sibling; :meth:`commit` swaps it into place. As a context manager,
    leaving without a commit (an exception, an interrupt) removes the staging folder and the
    parent folders the claim made, and leaves the folder as it was.

    Parameters
    ----------
    target : Path
        The folder, its symbolic links resolved.
    shown : str
        The folder as the user named it, for messages.
    created : list of Path
        Parent folders the claim made, outermost first.
    """

    def __init__(self, target: Path, shown: str, created: list[Path]):
        self.target = target
        self.shown = shown
        self.committed = False
        self._created = created
        self._staging: Path | None = None
        self._lock: int | None = None

    @classmethod
    def claim(cls, directory: str | Path, scenario_name: str, *, force: bool = False) -> OutputFolder:
        """Lock ``directory`` for this run and check that it may be replaced (see
        :func:`replacement_refusal`); the hidden siblings a killed run left are removed.

        Raises
        ------
        OutputFolderError
            When another run holds the folder, when it is the current directory (or holds it),
            or when it may not be replaced.
        OSError
            When its parent cannot be made.
        """
        shown = str(directory)
        target = Path(os.path.realpath(directory))
        here = Path.cwd().resolve()
        if target == here or target in here.parents:
            raise OutputFolderError(
                f"{shown!r} is the current directory or holds it, and a run replaces its output folder whole: "
                f"give a folder of its own (e.g. {str(Path(directory) / 'results')!r})"
            )
        created = [parent for parent in reversed(target.parents) if not parent.exists()]
        for parent in created:
            os.makedirs(parent, exist_ok=True)
        folder = cls(target, shown, created)
        try:
            folder._lock = _lock(target.parent / f".{target.name}.lock", shown)
            reason = replacement_refusal(Path(directory), scenario_name, force=force)
            if reason:
                raise OutputFolderError(reason)
            for path in folder.leftovers():
                shutil.rmtree(path, ignore_errors=True)
        except BaseException:
            folder.release()
            raise
        return folder

    def leftovers(self) -> list[Path]:
        """The hidden staging and old siblings of the folder: a run killed at the wrong moment
        leaves them (held under the lock, any that exist are another run's remains)."""
        pattern = re.compile(rf"\.{re.escape(self.target.name)}\.(tmp|old)-[0-9]+-[0-9a-f]{{8}}")
        return sorted(self.target.parent / name for name in os.listdir(self.target.parent) if pattern.fullmatch(name))

    def staging(self) -> Path:
        """The hidden sibling folder the outputs are written into (made on first call)."""
        if self._staging is None:
            while True:
                path = self._sibling("tmp")
                try:
                    os.mkdir(path)
                    break
                except FileExistsError:
                    continue
            if self.target.is_dir():
                # The new folder keeps the permissions the user gave the old one.
                with contextlib.suppress(OSError):
                    shutil.copymode(self.target, path)
            self._staging = path
        return self._staging

    def commit(self) -> None:
        """Put the staging folder in the target's place, at once, and remove the old folder.

        On Linux the two are exchanged by one ``renameat2(RENAME_EXCHANGE)``: the target always
        holds one complete result. Elsewhere the old folder is renamed away first, and a kill in
        between leaves nothing at the target. SIGINT and SIGTERM wait until it is done.
        """
        staging = self.staging()
        _sync(staging)
        with runtime.deferred_interrupts():
            old = None
            if self.target.is_dir() and exchange_paths(staging, self.target):
                old = staging
            else:
                if self.target.is_dir():
                    old = self._sibling("old")
                    os.rename(self.target, old)
                try:
                    os.rename(staging, self.target)
                except OSError:
                    if old is not None:
                        os.rename(old, self.target)
                    raise
            self._staging = None
            self.committed = True
            _sync_directory(self.target.parent)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)

    def release(self) -> None:
        """Remove the staging folder (unless committed), unlock, and remove the parent folders
        the claim made when nothing was committed into them."""
        if self._staging is not None:
            shutil.rmtree(self._staging, ignore_errors=True)
            self._staging = None
        if self._lock is not None:
            lock_path = self.target.parent / f".{self.target.name}.lock"
            # Removed while still held: a run that opened it meanwhile sees it gone and retries.
            with contextlib.suppress(OSError):
                os.unlink(lock_path)
            os.close(self._lock)
            self._lock = None
        if not self.committed:
            for parent in reversed(self._created):
                with contextlib.suppress(OSError):
                    os.rmdir(parent)
            self._created = []

    def _sibling(self, kind: str) -> Path:
        return self.target.parent / f".{self.target.name}.{kind}-{os.getpid()}-{secrets.token_hex(4)}"

    def __enter__(self) -> OutputFolder:
        return self

    def __exit__(self, *exc) -> None:
        with runtime.deferred_interrupts():
            self.release()


def _lock(path: Path, shown: str) -> int | None:
    """An exclusive ``flock`` on ``path`` (made if missing), holding this process's id.

    Raises
    ------
    OutputFolderError
        When another process holds it.
    """
    if fcntl is None:  # pragma: no cover
        return None
    while True:
        handle = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(handle, 32).decode(errors="replace").strip()
            os.close(handle)
            who = f" (pid {holder})" if holder.isdigit() else ""
            raise OutputFolderError(
                f"another lieswarm run{who} is writing into {shown!r}: wait for it to end, or give another folder"
            ) from None
        try:
            current = os.path.samestat(os.fstat(handle), os.stat(path))
        except FileNotFoundError:
            current = False
        if current:
            os.ftruncate(handle, 0)
            os.write(handle, f"{os.getpid()}\n".encode())
            return handle
        # The holder removed the file as it finished: lock the one now at the path.
        os.close(handle)


#: ``renameat2`` flag and directory descriptor (linux/fs.h, fcntl.h).
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


@functools.cache
def _renameat2():
    if not sys.platform.startswith("linux"):
        return None
    try:
        function = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return None
    function.argtypes = (ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint)
    function.restype = ctypes.c_int
    return function


def exchange_paths(first: Path, second: Path) -> bool:
    """Swap two existing paths in one step (Linux ``renameat2`` with ``RENAME_EXCHANGE``).

    Returns False where the system or the file system cannot (the caller then renames in two
    steps); raises OSError for any other failure.
    """
    function = _renameat2()
    if function is None:
        return False
    if function(_AT_FDCWD, os.fsencode(first), _AT_FDCWD, os.fsencode(second), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.EOPNOTSUPP):
        return False
    raise OSError(code, os.strerror(code), str(second))


def _sync(directory: Path) -> None:
    """Flush the files of ``directory`` and the folder itself to the disk, so that a system
    crash after the rename cannot leave a folder of empty files."""
    for root, _, names in os.walk(directory):
        for name in names:
            handle = os.open(os.path.join(root, name), os.O_RDONLY)
            try:
                os.fsync(handle)
            finally:
                os.close(handle)
        _sync_directory(Path(root))


def _sync_directory(directory: Path) -> None:
    """Flush a folder's entries, where the system can (not on Windows, nor on every file system)."""
    try:
        handle = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        with contextlib.suppress(OSError):
            os.fsync(handle)
    finally:
        os.close(handle)


def request_fields(solution: Solution, settings: SolverSettings) -> dict[str, Any]:
    """The summary fields that record what was asked: the grid K, the method requested and
    every option the run used (``settings``: the scenario's ``[solver]`` table with the command
    line's overrides), so that a result can be re-checked against its own tolerance.

    A continuous (indirect) solution's own mesh is reported beside K as ``solution_intervals``;
    ``certificate`` is null when a certificate was due but the indirect stage failed.
    """
    method = settings.method
    extra: dict[str, Any] = {
        "intervals": settings.intervals,
        "requested_method": method,
        "settings": dataclasses.asdict(settings),
    }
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
    scenario_source: bytes | None = None,
) -> dict:
    """Write ``summary.json``, ``trajectory.csv`` and ``solution.npz`` into ``directory``; with an
    exploration, also ``alternatives.json`` (the other optima found, by cost) and
    ``alternatives.npz`` (their motions, :func:`write_alternatives`); with ``scenario_source``
    (the scenario file's bytes), ``scenario.toml``.

    Two runs of one solve write the same bytes, ``summary.json``'s :data:`TIMING_KEYS` aside:
    ``solution.npz`` holds no timings (``Solution.save(timings=False)``), ``summary.json`` has them.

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
        if problem.obstacles:
            summary = _with_clearances(summary, problem, solution)
    explorations = explorations_of(solution)
    if "groups" in solution.stats:
        summary["groups"] = [dict(entry) for entry in solution.stats["groups"]]
    alternatives = []
    motions = []
    for label, exploration in explorations:
        report = {
            "guesses": exploration.tried,
            "converged": exploration.converged,
            "timed_out": exploration.timed_out,
            "budget_spent": exploration.budget_spent,
            "distinct_optima": len(exploration.optima),
            "coarse_intervals": exploration.coarse_intervals,
            "time_s": exploration.timings.get("total_s"),
        }
        if label is None:
            summary["exploration"] = report
        else:
            next(entry for entry in summary["groups"] if "+".join(entry["agents"]) == label)["exploration"] = report
        chosen = exploration.best
        others = [optimum for optimum in exploration.optima if optimum is not chosen]
        alternatives += [{**({"group": label} if label is not None else {}), **optimum.to_dict()} for optimum in others]
        motions += [optimum.solution for optimum in others]
    if explorations:
        (directory / "alternatives.json").write_text(
            json.dumps(jsonable(alternatives), indent=2, allow_nan=False) + "\n"
        )
        write_alternatives(motions, directory / "alternatives.npz")
    summary.update(extra or {})
    (directory / "summary.json").write_text(json.dumps(jsonable(summary), indent=2, allow_nan=False) + "\n")
    write_trajectory_csv(solution, directory / "trajectory.csv")
    solution.save(directory / "solution.npz", timings=False)
    if scenario_source is not None:
        (directory / "scenario.toml").write_bytes(scenario_source)
    return summary


def obstacle_min_clearance(problem: FormationProblem, solution: Solution) -> dict[str, dict]:
    """``summary.json``'s ``obstacle_min_clearance``: per obstacle, the smallest ``|p − c| − r``
    over the agents it acts on, which agent and when: at the solution's samples, and along the
    motion where the solve sampled it more densely (``stats["obstacle_min_clearance"]``: between
    the direct method's knots, the indirect solution's dense sample)."""
    names = list(problem.names)
    configurations = [None] * problem.size
    for name, path in zip(solution.agent_names, solution.configurations, strict=True):
        configurations[names.index(name)] = path
    at_samples = obstacle_clearance_report(problem, solution.times, configurations)
    return merged_clearances(at_samples, solution.stats.get("obstacle_min_clearance"))


def _with_clearances(summary: dict, problem: FormationProblem, solution: Solution) -> dict:
    """``summary`` with ``obstacle_min_clearance`` beside the pair separations."""
    result = {}
    for key, value in summary.items():
        result[key] = value
        if key == "pair_min_separation":
            result["obstacle_min_clearance"] = obstacle_min_clearance(problem, solution)
    result.setdefault("obstacle_min_clearance", obstacle_min_clearance(problem, solution))
    return result


def write_alternatives(solutions: list[Solution], path: Path) -> None:
    """The motions of the optima in ``alternatives.json``, in its order: entry ``k`` is
    ``alternative_k``, the bytes of ``Solution.save`` (without its stages and timings)."""
    arrays = {}
    for index, solution in enumerate(solutions):
        buffer = io.BytesIO()
        dataclasses.replace(solution, stages={}).save(buffer, timings=False)
        arrays[f"alternative_{index}"] = np.frombuffer(buffer.getvalue(), dtype=np.uint8)
    write_npz(path, arrays)


class ResultError(ValueError):
    """A result folder that cannot be read back: one line naming the file."""


@dataclasses.dataclass
class SavedResult:
    """A result read back from its folder by :func:`load_result`.

    Attributes
    ----------
    directory
        The folder.
    solution
        ``solution.npz``.
    scenario
        ``scenario.toml``, loaded.
    summary
        ``summary.json`` (empty when missing).
    alternatives
        The other optima of the exploration, cheapest first: each ``(entry of alternatives.json,
        its Solution from alternatives.npz)``; empty without them.
    """

    directory: Path
    solution: Solution
    scenario: Scenario
    summary: dict[str, Any]
    alternatives: list[tuple[dict[str, Any], Solution]]


def load_result(directory: str | Path) -> SavedResult:
    """Read back the result ``lieswarm solve`` wrote into ``directory``, without solving.

    Raises
    ------
    ResultError
        A missing folder, a missing or unreadable ``solution.npz`` or ``scenario.toml``.
    ScenarioError
        An invalid ``scenario.toml``.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise ResultError(f"RESULT_DIR: no such directory: {str(directory)!r}")
    path = directory / "solution.npz"
    if not path.is_file():
        raise ResultError(f"{path}: missing (not a folder written by lieswarm solve)")
    try:
        solution = Solution.load(path)
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as error:
        raise ResultError(f"{path}: cannot read: {error}") from None
    source = directory / "scenario.toml"
    if not source.is_file():
        raise ResultError(f"{source}: missing")
    scenario = load_scenario(source)
    summary = _read_optional_json(directory / "summary.json", {})
    entries = _read_optional_json(directory / "alternatives.json", [])
    alternatives = []
    motions = directory / "alternatives.npz"
    if entries and motions.is_file():
        try:
            with np.load(motions, allow_pickle=False) as data:
                for index, entry in enumerate(entries):
                    key = f"alternative_{index}"
                    if key in data.files:
                        alternatives.append((entry, Solution.load(io.BytesIO(data[key].tobytes()))))
        except (OSError, ValueError, KeyError, zipfile.BadZipFile) as error:
            raise ResultError(f"{motions}: cannot read: {error}") from None
    return SavedResult(directory, solution, scenario, summary, alternatives)


def _read_optional_json(path: Path, default: Any) -> Any:
    if not path.is_file():
        return default
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise ResultError(f"{path}: cannot read: {error}") from None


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
