"""The ``lieswarm`` command line. This module alone prints.

Exit codes: 0 success; 1 a solver that did not converge or certify, or stopped at its time
limit (outputs written); 2 invalid input, or an output folder that may not be replaced (one line
per error on stderr, nothing written); 130 interrupted (SIGINT or SIGTERM; ``lieswarm:
interrupted`` on stderr, the output folder as it was).
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import shutil
import signal
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.live import Live
from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeRemainingColumn
from rich.progress import Progress as RichProgress
from rich.table import Table

from lieswarm import animation, plotting, report, runtime
from lieswarm.explore import search as explore_search
from lieswarm.explore.results import TABLE_WIDTH
from lieswarm.io import examples as builtin_examples
from lieswarm.io import outputs
from lieswarm.io.scenario import Scenario, ScenarioError, describe_obstacles, dump_scenario, load_scenario
from lieswarm.model.problem import ProblemError
from lieswarm.numerics import equations
from lieswarm.pipeline import solve, solve_options
from lieswarm.solvers.common import METHODS, NLP_SOLVERS
from lieswarm.sweeps import report as sweep_report
from lieswarm.sweeps.run import SweepError, run_sweep
from lieswarm.sweeps.spec import load_sweep
from lieswarm.sweeps.store import Store, StoreError
from lieswarm.verify import VerifyError, verify_result

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_INVALID = 2
EXIT_INTERRUPTED = 130
#: The exploration table shows the cheapest optima only; alternatives.json has them all.
TABLE_ROWS = 10


class _OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (and exit code 2)."""

    def error(self, message: str):
        sys.stderr.write(f"{self.prog}: error: {message} (see {self.prog} --help)\n")
        sys.exit(EXIT_INVALID)


#: The ``solve`` options that override the scenario's ``[solver]`` table (argparse gives None
#: for an option not given, which leaves the file's value in place).
SOLVE_OVERRIDES = ("method", "intervals", "solver", "tolerance", "explore", "max_iterations", "time_limit")


def _add_scenario_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario file (TOML); see docs/scenario-format.md")
    parser.add_argument(
        "--normalize-quaternions",
        action="store_true",
        help="rescale start/goal quaternions to unit norm instead of rejecting them",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(
        prog="lieswarm",
        description="Optimal, collision-free motions for teams of agents on matrix Lie groups.",
    )
    parser.add_argument("--version", action="version", version=f"lieswarm {package_version()}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_OneLineParser)
    commands.required = True

    check = commands.add_parser("check", help="validate a scenario file and summarise it")
    _add_scenario_argument(check)

    solve = commands.add_parser(
        "solve",
        help="solve a scenario and write summary.json, trajectory.csv and solution.npz",
        description="Solve a scenario. Options override the file's [solver] table.",
    )
    _add_scenario_argument(solve)
    solve.add_argument("--method", choices=METHODS, help="solution method")
    solve.add_argument("--intervals", type=_positive_int(2), metavar="K", help="number of intervals K (>= 2)")
    solve.add_argument("--solver", choices=NLP_SOLVERS, help="NLP solver for the direct method")
    solve.add_argument("--tolerance", type=_positive_float, help="NLP tolerance (default 1e-10)")
    solve.add_argument(
        "--max-iterations",
        type=_positive_int(1),
        metavar="N",
        help="NLP iterations allowed to each direct solve (default 1000)",
    )
    solve.add_argument(
        "--explore",
        type=_positive_int(0),
        metavar="N",
        help="solve from N initial guesses and keep the cheapest local optimum (0 turns the default exploration off; "
        "with --method prioritized: plan in N priority orders, 0 plans each agent from one guess)",
    )
    solve.add_argument(
        "--time-limit",
        type=_seconds,
        metavar="SECONDS",
        help="stop the whole solve after this many seconds and write the best result found so far, "
        "with status time_limit (exit code 1)",
    )
    solve.add_argument(
        "--out",
        metavar="DIR",
        help="output directory (default results/<scenario name>/), replaced whole when the run ends; an existing "
        "one must be empty or hold an earlier result (see docs/usage.md, 'Output folders')",
    )
    solve.add_argument(
        "--force", action="store_true", help="replace an output directory that holds another scenario's result"
    )
    solve.add_argument("--quiet", action="store_true", help="no progress display")
    solve.add_argument("--plot", action="store_true", help="also write the figures as PNGs (what lieswarm plot writes)")
    solve.add_argument("--animate", action="store_true", help="also write animation.gif (what lieswarm animate writes)")

    equations = commands.add_parser("equations", help="print each agent's reduced equations, derived symbolically")
    _add_scenario_argument(equations)
    equations.add_argument("--latex", action="store_true", help="print LaTeX instead of Unicode text")

    verify = commands.add_parser(
        "verify",
        help="re-check a saved result (dynamics, boundary, cost, separation, Hamiltonian) without the solvers",
    )
    verify.add_argument("result", metavar="RESULT_DIR", help="a folder written by lieswarm solve")
    verify.add_argument("--scenario", metavar="FILE", help="the scenario file (default RESULT_DIR/scenario.toml)")
    _add_picture_commands(commands)
    _add_report_commands(commands)
    _add_sweep_commands(commands)
    return parser


def _add_picture_commands(commands) -> None:
    """``lieswarm plot`` and ``lieswarm animate``: pictures of a saved result, without solving."""
    plot = commands.add_parser(
        "plot",
        help="write the figures of a saved result (trajectories, controls, separations, certificate, alternatives)",
        description="Write the figures of a result folder from its solution.npz and scenario.toml, without solving.",
    )
    plot.add_argument("result", metavar="RESULT_DIR", help="a folder written by lieswarm solve")
    plot.add_argument(
        "--format", choices=outputs.FIGURE_FORMATS, default=outputs.FIGURE_FORMATS[0], help="file format (default png)"
    )
    animate = commands.add_parser(
        "animate",
        help="write an animation of a saved result (GIF or MP4)",
        description="Animate a result folder's motion from its solution.npz and scenario.toml, without solving.",
    )
    animate.add_argument("result", metavar="RESULT_DIR", help="a folder written by lieswarm solve")
    animate.add_argument(
        "--out", metavar="FILE", help="FILE.gif or FILE.mp4 (default RESULT_DIR/animation.gif)", type=_animation_file
    )
    animate.add_argument(
        "--fps",
        type=_frames_per_second,
        default=animation.DEFAULT_FPS,
        metavar="N",
        help="frames per second (default 20)",
    )


def _animation_file(text: str) -> str:
    if Path(text).suffix.lstrip(".").lower() not in outputs.ANIMATION_FORMATS:
        raise argparse.ArgumentTypeError(f"expected a file ending in .gif or .mp4, got {text!r}")
    return text


def _frames_per_second(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of frames per second > 0, got {text!r}") from None
    if not (value > 0 and np.isfinite(value)):
        raise argparse.ArgumentTypeError(f"expected a number of frames per second > 0, got {text!r}")
    return value


def package_version() -> str:
    """The installed package's version (``importlib.metadata``); ``unknown`` when it is not installed."""
    try:
        return importlib.metadata.version("lieswarm")
    except importlib.metadata.PackageNotFoundError:
        return "unknown (not installed)"


def _add_report_commands(commands) -> None:
    """``report``, ``examples`` and ``example``."""
    page = commands.add_parser(
        "report",
        help="write one self-contained HTML page of a saved result (figures, certificate, an interactive view)",
    )
    page.add_argument("result", metavar="RESULT_DIR", help="a folder written by lieswarm solve")
    page.add_argument("--out", metavar="FILE", help="the page to write (default RESULT_DIR/report.html)")
    commands.add_parser("examples", help="list the built-in example scenarios, one line each")
    example = commands.add_parser("example", help="write a built-in example scenario to a file, to start from")
    example.add_argument("name", metavar="NAME", help="an example's name, as lieswarm examples lists them")
    example.add_argument("--out", metavar="FILE", help="the file to write (default NAME.toml)")
    example.add_argument("--force", action="store_true", help="replace FILE if it exists")


def _add_sweep_commands(commands) -> None:
    """The ``sweep`` and ``sweep-report`` commands (docs/sweeps.md)."""
    sweep = commands.add_parser(
        "sweep",
        help="solve every point of a sweep file on a Dask cluster, each run stored in SQLite (resumable)",
        description="Solve the points of a sweep file not stored in the database yet; see docs/sweeps.md.",
    )
    sweep.add_argument("sweep_file", metavar="SWEEP.toml", help="the sweep file (TOML)")
    sweep.add_argument("--db", required=True, metavar="FILE.sqlite", help="the database (created when missing)")
    sweep.add_argument(
        "--workers",
        type=_positive_int(1),
        metavar="N",
        help="worker processes of the local cluster, one thread each (default: one per core)",
    )
    sweep.add_argument(
        "--scheduler", metavar="ADDRESS", help="run on an existing Dask cluster (e.g. tcp://host:8786) instead"
    )
    sweep.add_argument("--retry-failed", action="store_true", help="solve again the points whose stored run failed")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    report = commands.add_parser(
        "sweep-report",
        help="write a sweep database's runs as runs.csv, figures and an HTML page",
    )
    report.add_argument("database", metavar="FILE.sqlite", help="a database written by lieswarm sweep")
    report.add_argument("--out", metavar="DIR", help="output directory (default: FILE-report/ beside the database)")


def _positive_int(minimum: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {value}")
        return value

    return parse


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not (value > 0 and value < 1):
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1), got {text!r}")
    return value


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds > 0, got {text!r}") from None
    if not (value > 0 and np.isfinite(value)):
        raise argparse.ArgumentTypeError(f"expected a number of seconds > 0, got {text!r}")
    return value


def _load(arguments) -> Scenario:
    return load_scenario(arguments.scenario, normalize_quaternions=arguments.normalize_quaternions)


def _report_invalid(error: ScenarioError) -> int:
    prefix = f"{error.source}: " if error.source else ""
    for line in error.errors:
        sys.stderr.write(f"{prefix}{line}\n")
    return EXIT_INVALID


def _pose_warnings(scenario: Scenario) -> list[str]:
    """Poses that are valid but look like a common slip: SE(2) headings in degrees. (A scalar-last
    quaternion cannot be told from a legitimate one: [0, 0, 0, 1] is a half turn about z.)"""
    warnings = []
    labels = scenario.problem.agents[0].group.pose_labels
    for index, (start, goal) in enumerate(scenario.agent_poses):
        for key, pose in (("start", start), ("goal", goal)):
            values = np.asarray(pose, dtype=float)
            if "theta" in labels:
                heading = float(values[labels.index("theta")])
                if abs(heading) > 2 * np.pi:
                    warnings.append(
                        f"agent[{index}].{key}: heading {heading:g} rad is more than a full turn; headings are in "
                        f"radians (if {heading:g} was meant in degrees, it is {np.radians(heading):.6g} rad)"
                    )
    return warnings


def summarize(scenario: Scenario) -> str:
    """The text ``lieswarm check`` prints."""
    problem = scenario.problem
    group = problem.agents[0].group
    agent = problem.agents[0]
    names = group.basis_names
    lines = [f"scenario {scenario.name!r}: valid"]
    lines.append(f"  group {group.name}, horizon T = {problem.horizon:g}, metric {scenario.metric}")
    lines.append(
        "  actuated "
        + ", ".join(f"{names[index]}" for index in agent.actuated)
        + f"; metric matrix diag {[round(float(v), 12) for v in agent.metric_matrix.diagonal()]}"
    )
    lines.append(f"  agents ({problem.size}):")
    for item in problem.agents:
        start = ", ".join(f"{value + 0.0:.6g}" for value in item.start_pose)
        goal = ", ".join(f"{value + 0.0:.6g}" for value in item.goal_pose)
        lines.append(f"    {item.name}: start [{start}] -> goal [{goal}], sigma {item.sigma:g}")
    lines.append(f"  interacting pairs ({len(problem.interactions)}, graph {scenario.graph}):")
    for interaction in problem.interactions:
        start_distance = problem.separation([a.start for a in problem.agents], interaction.first, interaction.second)
        goal_distance = problem.separation([a.goal for a in problem.agents], interaction.first, interaction.second)
        lines.append(
            f"    {problem.pair_label(interaction.first, interaction.second)}: {interaction.potential.describe()}, "
            f"separation {start_distance:.4g} at start, {goal_distance:.4g} at goal"
        )
    lines.extend(describe_obstacles(problem))
    splitting = agent.splitting
    if splitting.holds:
        lines.append("  splitting [s,s]⊆s, [s,r]⊆r, [r,r]⊆s: holds (the paper's (u, λ) form applies)")
    else:
        lines.append("  splitting: does not hold (" + "; ".join(splitting.failures) + ")")
        lines.append("    the general Euler-Poincaré form μ' = ad*_u μ + F is used instead")
    if not agent.bracket_generating:
        dimension = agent.reachable_directions.shape[0]
        unreachable = [item.name for item in problem.agents if not item.goal_reachable()]
        if unreachable:
            lines.append(
                f"  warning: the actuated directions generate only {dimension} of {group.dimension} directions; "
                f"the goals of {', '.join(unreachable)} are not reachable from their starts"
            )
        else:
            lines.append(
                f"  note: the actuated directions generate {dimension} of {group.dimension} directions; every goal "
                "lies in the subgroup they reach"
            )
    groups = problem.independent_groups()
    if sum(len(members) > 1 for members in groups) > 1:
        lines.append(
            "  independent groups (solved apart, then merged): "
            + "; ".join("+".join(problem.agents[index].name for index in members) for members in groups)
        )
    lines.extend(f"  warning: {text}" for text in _pose_warnings(scenario))
    settings = scenario.solver
    extras = "".join(
        f", {label} {value}"
        for label, value in (
            ("tolerance", settings.tolerance),
            ("max_iterations", settings.max_iterations),
            ("explore", settings.explore),
            ("priority", settings.priority),
            ("time_limit", settings.time_limit),
        )
        if value is not None
    )
    lines.append(
        f"  solver: method {settings.method}, intervals {settings.intervals}, NLP solver {settings.solver}{extras}"
    )
    return "\n".join(lines)


def _command_check(arguments) -> int:
    scenario = _load(arguments)
    print(summarize(scenario))
    return EXIT_OK


class _Progress:
    """A live display of solver iterations on stderr (rich)."""

    def __init__(self, enabled: bool):
        self.enabled = (enabled and sys.stderr.isatty()) or (enabled and _force_progress())
        self._live = None
        self._last = None

    def __enter__(self):
        if self.enabled:
            # Forced (LIESWARM_PROGRESS=1) where stderr is not a terminal, e.g. an IDE's console or
            # a log: rich then draws the display as a terminal would.
            console = Console(stderr=True, force_terminal=True if _force_progress() else None)
            self._live = Live(self._render(), console=console, refresh_per_second=8, transient=True)
            self._live.__enter__()
        return self

    def __exit__(self, *exc):
        if self._live is not None:
            self._live.__exit__(*exc)

    def _render(self):
        table = Table(box=None, show_header=True, header_style="bold")
        for column in ("stage", "iteration", "objective", "infeasibility"):
            table.add_column(column, justify="right")
        if self._last is not None:
            info = self._last
            table.add_row(info.stage, str(info.iteration), f"{info.objective:.10g}", f"{info.infeasibility:.2e}")
        return table

    def __call__(self, info) -> None:
        self._last = info
        if self._live is not None:
            self._live.update(self._render())


def _force_progress() -> bool:
    return os.environ.get("LIESWARM_PROGRESS") == "1"


def _invalid_option(arguments, error: ValueError) -> str:
    """The message of an invalid option, naming where its value came from: the command line
    (``--explore``) or the file's ``[solver]`` table (``FILE: solver.explore``)."""
    text = str(error)
    field, _, reason = text.partition(": ")
    if field in (*SOLVE_OVERRIDES, "priority") and reason:
        if getattr(arguments, field, None) is not None:
            return f"--{field.replace('_', '-')}: {reason}"
        return f"{arguments.scenario}: solver.{field}: {reason}"
    return text


def _command_solve(arguments) -> int:
    scenario, source = _load_with_source(arguments)
    for text in _pose_warnings(scenario):
        sys.stderr.write(f"warning: {text}\n")
    overrides = {name: getattr(arguments, name) for name in SOLVE_OVERRIDES}
    try:
        # Checked before solving, so that an invalid option writes nothing.
        _, settings = solve_options(scenario, **overrides)
    except ValueError as error:
        sys.stderr.write(f"{_invalid_option(arguments, error)}\n")
        return EXIT_INVALID
    out = Path(arguments.out) if arguments.out else Path("results") / scenario.name
    where = "--out" if arguments.out else "name"
    try:
        reason = outputs.unwritable_reason(out)
        # Held until the run ends: a second run into the same folder is refused here.
        folder = None if reason else outputs.OutputFolder.claim(out, scenario.name, force=arguments.force)
    except outputs.OutputFolderError as error:
        reason = str(error)
    except OSError as error:
        reason = f"cannot create {str(out)!r}: {error.strerror or error}"
    if reason:
        sys.stderr.write(f"{where}: {reason}\n")
        return EXIT_INVALID
    with folder:
        with _Progress(not arguments.quiet) as progress:
            # lieswarm.solve (pipeline.solve, which the package exports): the file's [solver] table
            # with the options given on the command line.
            solution = solve(scenario, callback=progress if progress.enabled else None, **overrides)
        extra = outputs.request_fields(solution, settings)
        extra.update({key: solution.stats[key] for key in PRIORITIZED_FIELDS if key in solution.stats})
        try:
            staging = folder.staging()
            summary = outputs.write_outputs(
                solution, staging, scenario.name, extra=extra, problem=scenario.problem, scenario_source=source
            )
            pictures = _write_pictures(arguments, staging)
            folder.commit()
        except OSError as error:
            # What the check before solving cannot see (a full disk, a read-only or virtual file system).
            sys.stderr.write(f"{where}: cannot write the outputs into {str(out)!r}: {error.strerror or error}\n")
            return EXIT_INVALID
    _print_result(arguments, scenario, settings, solution, summary, out, pictures)
    return EXIT_OK if solution.converged and (solution.certificate is None or solution.certified) else EXIT_FAILED


def _write_pictures(arguments, directory: Path) -> list[Path]:
    """``solve --plot`` and ``--animate``: what ``lieswarm plot`` and ``animate`` write, from the
    result just written into ``directory`` and read back from it."""
    if not (arguments.plot or arguments.animate):
        return []
    result = outputs.load_result(directory)
    written = plotting.plot_result(result) if arguments.plot else []
    if arguments.animate:
        written.append(animation.animate(result.solution, directory / "animation.gif", problem=result.scenario.problem))
    return written


def _command_plot(arguments) -> int:
    try:
        result = outputs.load_result(arguments.result)
    except outputs.ResultError as error:
        sys.stderr.write(f"{error}\n")
        return EXIT_INVALID
    try:
        written = plotting.plot_result(result, format=arguments.format)
    except OSError as error:
        sys.stderr.write(f"RESULT_DIR: cannot write the figures into {arguments.result!r}: {error.strerror or error}\n")
        return EXIT_INVALID
    print(f"wrote {arguments.result}/" + ", ".join(path.name for path in written))
    return EXIT_OK


def _command_animate(arguments) -> int:
    try:
        result = outputs.load_result(arguments.result)
    except outputs.ResultError as error:
        sys.stderr.write(f"{error}\n")
        return EXIT_INVALID
    out = Path(arguments.out) if arguments.out else result.directory / "animation.gif"
    if not out.parent.is_dir():
        sys.stderr.write(f"--out: no such directory: {str(out.parent)!r}\n")
        return EXIT_INVALID
    try:
        animation.animate(result.solution, out, problem=result.scenario.problem, fps=arguments.fps)
    except OSError as error:
        sys.stderr.write(f"--out: cannot write {str(out)!r}: {error.strerror or error}\n")
        return EXIT_INVALID
    print(f"wrote {out}")
    return EXIT_OK


def _load_with_source(arguments) -> tuple[Scenario, bytes]:
    """The scenario and the bytes of its file, for ``scenario.toml``: read on either side of
    the load, so that a file edited meanwhile is reported rather than copied unlike what was
    solved. A file that cannot be read twice (a pipe) is written back as the scenario loaded."""
    path = Path(arguments.scenario)
    regular = path.is_file()
    try:
        before = path.read_bytes() if regular else None
    except OSError:
        before = None  # the load says why
    scenario = _load(arguments)
    if not regular:
        return scenario, dump_scenario(scenario).encode()
    try:
        after = path.read_bytes()
    except OSError as error:
        raise ScenarioError([f"cannot read the file: {error.strerror or error}"], str(path)) from None
    if after != before:
        raise ScenarioError(["the file changed while it was read; run again"], str(path))
    return scenario, after


def _print_result(
    arguments, scenario: Scenario, settings, solution, summary: dict, out: Path, pictures: Sequence[Path] = ()
) -> None:
    """What ``lieswarm solve`` prints on stdout after writing the outputs."""
    method, intervals = settings.method, settings.intervals
    separation = f"min separation {solution.smallest_separation:.6g}"
    along = summary.get("min_separation_along_motion")
    if along is not None and along < solution.smallest_separation:
        separation += f" at the knots, {along:.6g} between them"
    print(
        f"{scenario.name}: {method}, K={intervals}: {solution.status.value}; J = {solution.cost:.12g}; "
        f"{separation}; {summary['solve_time_s']:.3f} s"
    )
    if solution.certificate is not None:
        print(solution.certificate.verdict())
    elif method != "direct":
        print(f"not certified: {solution.status.value} (no continuous solution to check)")
    groups = solution.stats.get("groups")
    if groups:
        print(
            f"  solved as {len(groups)} independent groups (no interaction between them): "
            + ", ".join(
                f"{'+'.join(entry['agents'])} (J = {entry['cost']:.10g}, {entry['status']})" for entry in groups
            )
        )
    for line in _prioritized_lines(solution):
        print(line)
    explorations = outputs.explorations_of(solution)
    for label, exploration in explorations:
        print(
            f"  {'' if label is None else f'group {label}: '}explored {exploration.tried} guesses on "
            f"K={exploration.coarse_intervals}: {exploration.converged} converged, {exploration.optima_count()}"
            + (
                f", {exploration.timed_out} given up at their time limit (which depends on the machine's speed)"
                if exploration.timed_out
                else ""
            )
            + (", its search cut short by --time-limit" if exploration.cut_short else "")
            + (
                f", its search stopped at its price ({explore_search.DEFAULT_PRICE:g} single solves; "
                "--explore N explores further)"
                if exploration.budget_spent
                else ""
            )
        )
        # The table's header alone says nothing when no guess converged.
        if exploration.optima:
            # The terminal's width (COLUMNS when set), TABLE_WIDTH when the output is not a terminal.
            width = shutil.get_terminal_size((TABLE_WIDTH, 24)).columns
            for line in exploration.table(rows=TABLE_ROWS, width=width - 2).splitlines():
                print("  " + line)
            if solution.method != "direct":
                print(f"  costs: the direct method's on each K; J above is the {solution.method} solution's")
        if len(exploration.optima) > TABLE_ROWS:
            print(f"  ... {len(exploration.optima) - TABLE_ROWS} more in alternatives.json")
    if not solution.converged:
        print(f"  {solution.message}")
    written = "summary.json, trajectory.csv, solution.npz, scenario.toml" + (
        ", alternatives.json, alternatives.npz" if explorations else ""
    )
    written += "".join(f", {path.name}" for path in pictures)
    print(f"  wrote {out}/{written}")


#: The prioritized method's reports that ``summary.json`` carries: the side search's (per agent,
#: the sides tried and won) and, with ``--explore N``, the planning orders tried.
PRIORITIZED_FIELDS = ("sides", "side_search", "orders")


def _prioritized_lines(solution) -> list[str]:
    """The side choices and the orders tried of a prioritized result, one line each."""
    lines = []
    sides = solution.stats.get("sides")
    if sides:
        won = [
            f"{name} passes " + ", ".join(f"{other} {'L' if side > 0 else 'R'}" for other, side in chosen.items())
            for name, chosen in sides.items()
            if chosen
        ]
        lines.append("  side search: " + ("; ".join(won) if won else "every agent kept its default detour"))
    orders = solution.stats.get("orders")
    if orders:
        lines.append(f"  tried {len(orders)} priority orders:")
        lines += [
            f"    {','.join(entry['order'])}: J = {entry['cost']:.10g} ({entry['status']}"
            + (", certified)" if entry["certified"] else ", not certified)")
            + ("  <- returned" if entry["order"] == solution.stats.get("order") else "")
            for entry in orders
        ]
    return lines


def _command_equations(arguments) -> int:
    scenario = _load(arguments)
    if arguments.latex:
        print(equations.render_latex(scenario.problem), end="")
    else:
        print(equations.render_text(scenario.problem), end="")
    return EXIT_OK


def _command_verify(arguments) -> int:
    try:
        verification = verify_result(arguments.result, scenario=arguments.scenario)
    except VerifyError as error:
        sys.stderr.write(f"{error}\n")
        return EXIT_INVALID
    print(verification.verdict())
    print(verification.table())
    return EXIT_OK if verification.passed else EXIT_FAILED


def _command_report(arguments) -> int:
    try:
        path = report.write_report(arguments.result, arguments.out)
    except report.ReportError as error:
        sys.stderr.write(f"{error}\n")
        return EXIT_INVALID
    print(f"wrote {path}")
    return EXIT_OK


def _command_examples(arguments) -> int:
    known = builtin_examples.examples()
    width = max(len(item.name) for item in known)
    for item in known:
        print(f"{item.name:<{width}}  {item.description}")
    return EXIT_OK


def _command_example(arguments) -> int:
    try:
        path = builtin_examples.write_example(arguments.name, arguments.out, force=arguments.force)
    except builtin_examples.ExampleError as error:
        sys.stderr.write(f"{error}\n")
        return EXIT_INVALID
    print(f"wrote {path}")
    return EXIT_OK


class _SweepProgress:
    """The sweep's progress bar on stderr (rich): runs done of those to do, failed and running
    counts, and the time left."""

    def __init__(self, enabled: bool):
        self.bar = None
        if enabled:
            console = Console(stderr=True, force_terminal=True if _force_progress() else None)
            self.bar = RichProgress(
                TextColumn("sweep"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[failed]} failed, {task.fields[running]} running"),
                TimeRemainingColumn(),
                console=console,
            )
            self.task = self.bar.add_task("runs", total=None, failed=0, running=0)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.bar is not None and self.bar.live.is_started:
            self.bar.stop()

    def __call__(self, state) -> None:
        if self.bar is not None:
            if not self.bar.live.is_started:  # from the first report on: after the cluster is up
                self.bar.start()
            self.bar.update(
                self.task, total=state.total, completed=state.done, failed=state.failed, running=state.running
            )


def _print_slow_workers_warning(message, category, *_) -> None:
    sys.stderr.write(f"warning: {message}\n")


def _command_sweep(arguments) -> int:
    if arguments.scheduler is not None and arguments.workers is not None:
        sys.stderr.write("--workers: not used with --scheduler (the cluster has its own workers)\n")
        return EXIT_INVALID
    sweep = load_sweep(arguments.sweep_file)
    try:
        with _SweepProgress(not arguments.quiet) as progress, warnings.catch_warnings():
            warnings.showwarning = _print_slow_workers_warning
            result = run_sweep(
                sweep,
                arguments.db,
                workers=arguments.workers,
                scheduler=arguments.scheduler,
                retry_failed=arguments.retry_failed,
                progress=progress,
            )
    except StoreError as error:
        sys.stderr.write(f"--db: {error}\n")
        return EXIT_INVALID
    except SweepError as error:
        sys.stderr.write(f"{error}\n")
        return EXIT_INVALID
    with Store(arguments.db) as store:
        failed = sum(run.failed for run in store.runs() if run.key in {point.key for point in sweep.points})
    print(
        f"{arguments.sweep_file}: {result.points} points: {result.skipped} already stored, {result.solved} solved now "
        f"({result.failed} failed, {result.warm_started} warm-started from a neighbour); {failed} failed in all; "
        f"runs in {arguments.db}"
    )
    return EXIT_OK if failed == 0 else EXIT_FAILED


def _command_sweep_report(arguments) -> int:
    database = Path(arguments.database)
    if not database.is_file():
        sys.stderr.write(f"database: {str(database)!r} does not exist\n")
        return EXIT_INVALID
    out = Path(arguments.out) if arguments.out else database.with_name(database.stem + "-report")
    try:
        written = sweep_report.write_report(database, out)
    except StoreError as error:
        sys.stderr.write(f"database: {error}\n")
        return EXIT_INVALID
    except OSError as error:
        sys.stderr.write(f"--out: cannot write into {str(out)!r}: {error.strerror or error}\n")
        return EXIT_INVALID
    print(f"{database}: wrote {out}/" + ", ".join(path.name for path in written))
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    arguments = parser.parse_args(argv)
    handlers = {
        "check": _command_check,
        "solve": _command_solve,
        "equations": _command_equations,
        "verify": _command_verify,
        "plot": _command_plot,
        "animate": _command_animate,
        "report": _command_report,
        "examples": _command_examples,
        "example": _command_example,
        "sweep": _command_sweep,
        "sweep-report": _command_sweep_report,
    }
    try:
        # SIGINT and SIGTERM stop the run at the solver's next iteration (lieswarm.runtime).
        with runtime.handling_signals(signal.SIGINT, signal.SIGTERM):
            return handlers[arguments.command](arguments)
    except ScenarioError as error:
        return _report_invalid(error)
    except ProblemError as error:
        for issue in error.issues:
            sys.stderr.write(f"{issue}\n")
        return EXIT_INVALID
    except KeyboardInterrupt:
        sys.stderr.write("lieswarm: interrupted\n")
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # The reader of stdout went away (e.g. `| head`): stop quietly, as other tools do.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_FAILED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
