"""Figures of a :class:`~lieswarm.solution.Solution`. matplotlib is imported on first use.

Every ``plot_*`` function returns the matplotlib ``Figure`` and writes it when ``path`` is given.
Given the :class:`~lieswarm.model.problem.FormationProblem` (``problem=``), a figure also draws
the obstacles and names each control by its basis direction; without it, it draws the motion alone.
:func:`plot_result` writes every figure of a saved result (``lieswarm plot``, ``solve --plot``).

The figures are sized for a paper: :data:`COLUMN` inches wide (one column), :data:`WIDE` for the
views side by side, fonts of 7-8 pt; each agent keeps its colour (:func:`~lieswarm.views.agent_colours`,
by its place in the team) in every figure and in the animation. The views themselves (the plane,
3-D space, the sphere) are :mod:`lieswarm.views`'.
"""

from __future__ import annotations

import textwrap
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lieswarm.groups import GROUPS
from lieswarm.io.outputs import FIGURE_FORMATS, FIGURES, SavedResult
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.windings import class_difference, pair_windings
from lieswarm.solution import Solution
from lieswarm.views import (
    GOAL_MARK,
    START_MARK,
    STYLE,
    Scene,
    agent_colours,
    cap_circle,
    draw_plane,
    draw_space,
    draw_sphere,
    planar_positions,
    positions_of,
    pyplot,
    safety_distance_of,
    style,
    view_direction,
)

# The views' names the figures have always offered are offered here too.
__all__ = [
    "COLUMN",
    "CONTROL_NAMES",
    "DPI",
    "STYLE",
    "WIDE",
    "Scene",
    "agent_colours",
    "applicable_figures",
    "cap_circle",
    "certificate_plans",
    "control_labels",
    "planar_positions",
    "plot_alternatives",
    "plot_certificate",
    "plot_controls",
    "plot_diagnostics",
    "plot_result",
    "plot_separations",
    "plot_side_by_side",
    "plot_solution",
    "plot_trajectories",
    "positions_of",
    "pyplot",
    "safety_distance_of",
    "save_figure",
    "style",
    "verdict_word",
]

#: Width of a figure that fills one column of a two-column paper (inches).
COLUMN = 3.4
#: Width of a figure across both columns (inches).
WIDE = 7.0
#: Pixels per inch of the PNG figures.
DPI = 200
#: Each built-in group's basis directions (theory §1), with their units, for the control axes.
CONTROL_NAMES = {
    "SE2": (("turn rate", "rad/s"), ("forward speed", "length/s"), ("lateral speed", "length/s")),
    "SO3": (("roll rate", "rad/s"), ("pitch rate", "rad/s"), ("yaw rate", "rad/s")),
    "SE3": (
        ("roll rate", "rad/s"),
        ("pitch rate", "rad/s"),
        ("yaw rate", "rad/s"),
        ("forward speed", "length/s"),
        ("lateral speed", "length/s"),
        ("vertical speed", "length/s"),
    ),
}
#: File metadata left out so that two writes of one figure give the same bytes.
_METADATA = {"png": {"Software": None}, "pdf": {"CreationDate": None, "Producer": None}, "svg": {"Date": None}}


def control_labels(solution: Solution, index: int, problem: FormationProblem | None = None) -> list[str]:
    """The axis labels of agent ``index``'s control components: basis direction and unit."""
    group_name = solution.group_names[index]
    width = solution.controls[index].shape[1]
    actuated: Sequence[int] | None = None
    if problem is not None and solution.agent_names[index] in problem.names:
        actuated = problem.agents[problem.index(solution.agent_names[index])].actuated
    elif group_name in GROUPS:
        default = GROUPS[group_name].default_actuated
        actuated = default if len(default) == width else range(width)
    names = CONTROL_NAMES.get(group_name)
    if actuated is None or names is None or len(actuated) != width:
        return [f"u{component + 1}" for component in range(width)]
    return [f"{names[a][0]} [{names[a][1]}]" for a in actuated]


def save_figure(figure, path: str | Path | None):
    """Write ``figure`` to ``path`` (format from its suffix) with no date in the file; return the figure."""
    if path is not None:
        path = Path(path)
        kind = path.suffix.lstrip(".").lower()
        figure.savefig(path, dpi=DPI, metadata=_METADATA.get(kind))
    return figure


def _legend(figure, scene: Scene, extra: Sequence = ()) -> None:
    """One legend below the axes: the agents' colours, then ``extra`` handles."""
    from matplotlib.lines import Line2D  # matplotlib is imported on use only

    names = scene.solution.agent_names
    if len(names) > 12 and not extra:
        return
    handles = [Line2D([], [], color=scene.colour(name), label=name) for name in names] if len(names) <= 12 else []
    handles += list(extra)
    # About seven short entries fit across WIDE inches, five across a COLUMN.
    across = 7 if figure.get_figwidth() > 1.5 * COLUMN else 5
    figure.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), across), frameon=False)


def _boundary_handles() -> list:
    from matplotlib.lines import Line2D  # matplotlib is imported on use only

    return [
        Line2D([], [], **START_MARK, color="0.3", label="start"),
        Line2D([], [], **GOAL_MARK, color="0.3", label="goal"),
    ]


def plot_trajectories(
    solution: Solution,
    path: str | Path | None = None,
    *,
    problem: FormationProblem | None = None,
    ax=None,
    title: str | None = None,
    show_headings: bool = True,
):
    """The motion: SE(2) paths in the plane; SE(3) in 3-D with body frames beside the top view;
    SO(3) pointing paths on the unit sphere. With ``ax`` (a 3-D one for SO(3)), one view is drawn
    into it (SE(3): the top view)."""
    plt = pyplot()
    scene = Scene(solution, problem)
    with style():
        if ax is not None:
            (draw_sphere if scene.kind == "sphere" else draw_plane)(ax, scene, **_plane_options(scene, show_headings))
            ax.set_title(title or "")
            return ax.figure
        if scene.kind == "space":
            figure = plt.figure(figsize=(WIDE, 3.6), layout="constrained")
            # Room between the panels: the constrained layout does not see the 3-D panel's z label.
            figure.get_layout_engine().set(wspace=0.12)
            space = figure.add_subplot(1, 2, 1, projection="3d")
            stretch = draw_space(space, scene)
            scale = f", heights ×{stretch:.2g}" if stretch > 1.05 else ""
            space.set_title(f"3-D, body frames at regular times{scale}")
            top = figure.add_subplot(1, 2, 2)
            draw_plane(top, scene, headings=show_headings)
            top.set_title("top view" + (f"\n{scene.closest_note()}" if scene.closest_note() else ""))
        elif scene.kind == "sphere":
            figure = plt.figure(figsize=(COLUMN, 3.6), layout="constrained")
            sphere = figure.add_subplot(projection="3d")
            draw_sphere(sphere, scene)
            sphere.set_title(scene.closest_note().replace("discs of d/2", "keep-out caps"), fontsize=7)
        else:
            figure, top = plt.subplots(figsize=(COLUMN, 3.6), layout="constrained")
            draw_plane(top, scene, headings=show_headings)
            top.set_title(scene.closest_note(), fontsize=7)
        figure.suptitle(title or f"{solution.method}: J = {solution.cost:.6g} ({verdict_word(solution)})")
        _legend(figure, scene, _boundary_handles())
        return save_figure(figure, path)


def verdict_word(solution: Solution) -> str:
    """``certified`` when the solution's certificate passed, else its status (``converged``, ...)."""
    return "certified" if solution.certified else solution.status.value


def _plane_options(scene: Scene, show_headings: bool) -> dict:
    return {} if scene.kind == "sphere" else {"headings": show_headings}


def plot_controls(solution: Solution, path: str | Path | None = None, *, problem: FormationProblem | None = None):
    """Each control direction of each agent against time, one panel per direction, labelled with
    the basis direction and its unit (direct solutions: constant on each interval)."""
    plt = pyplot()
    scene = Scene(solution, problem)
    rows: dict[str, list[tuple[int, int]]] = {}
    for index in range(len(solution.agent_names)):
        for component, label in enumerate(control_labels(solution, index, problem)):
            rows.setdefault(label, []).append((index, component))
    with style():
        figure, axes = plt.subplots(
            len(rows), 1, figsize=(COLUMN, 0.4 + 1.15 * len(rows)), sharex=True, squeeze=False, layout="constrained"
        )
        edges = np.append(solution.times[:-1], solution.times[-1])
        for ax, (label, members) in zip(axes[:, 0], rows.items(), strict=True):
            for index, component in members:
                values = solution.controls[index][:, component]
                colour = scene.colour(solution.agent_names[index])
                if solution.method == "direct" and len(values) == len(edges) - 1:
                    ax.stairs(values, edges, color=colour, lw=1.0)
                else:
                    ax.plot(solution.control_times, values, color=colour, lw=1.0)
            ax.set_ylabel(label.replace(" [", "\n["))
        axes[-1, 0].set_xlabel("t [s]")
        _legend(figure, scene)
        return save_figure(figure, path)


def plot_separations(
    solution: Solution,
    path: str | Path | None = None,
    safety_distance: float | None = None,
    *,
    problem: FormationProblem | None = None,
):
    """Distance of every interacting pair against time, with its safety distance (a chord for
    SO(3)); with obstacles, a second panel of every agent's clearance ``|p - c| - r`` to each
    obstacle it meets, with the line at 0. Each pair's line is drawn in its two agents' colours.

    Pairs whose safety distances differ (``solution.stats["pair_safety_distances"]``) get their
    own dashed line, in the pair's first colour; ``safety_distance`` draws one line for all.
    """
    plt = pyplot()
    scene = Scene(solution, problem)
    clearances = scene.clearances()
    with style():
        figure, axes = plt.subplots(
            2 if clearances else 1, 1, figsize=(COLUMN, 4.4 if clearances else 2.8), sharex=True, layout="constrained"
        )
        axes = np.atleast_1d(axes)
        _draw_pair_distances(axes[0], scene, safety_distance)
        if clearances:
            _draw_clearances(axes[1], scene, clearances)
        axes[-1].set_xlabel("t [s]")
        return save_figure(figure, path)


#: Above this many curves, a separations panel names only the :data:`NAMED_CURVES` closest (in the
#: agents' colours, in the legend) and draws the others as thin grey lines.
MANY_CURVES = 8
NAMED_CURVES = 4
#: The safety lines: solid black, a style no pair or clearance curve has.
SAFETY_LINE = {"color": "k", "ls": "-", "lw": 1.6}
#: A curve left unnamed in a crowded panel.
OTHER_LINE = {"color": "0.72", "lw": 0.6}


def _named(minima: Sequence[float]) -> set[int]:
    """The indices of the curves to name: all, or the :data:`NAMED_CURVES` smallest ``minima``
    when there are more than :data:`MANY_CURVES`."""
    if len(minima) <= MANY_CURVES:
        return set(range(len(minima)))
    return {int(k) for k in np.argsort(minima, kind="stable")[:NAMED_CURVES]}


def _draw_clearances(ax, scene: Scene, clearances: list) -> None:
    """Each agent's clearance to each obstacle; the line style tells the obstacle (legend)."""
    solution = scene.solution
    styles = ["-", "--", "-.", ":"]
    names = [obstacle.name for obstacle, _, _ in scene.obstacles()]
    named = _named([float(np.min(clearance)) for _, _, clearance in clearances])
    for number, (label, index, clearance) in enumerate(clearances):
        if number in named:
            line = styles[names.index(label.split("@", 1)[1]) % len(styles)]
            colour = scene.colour(solution.agent_names[index])
            ax.plot(solution.times, clearance, color=colour, ls=line, lw=1.0, label=label, zorder=3)
        else:
            ax.plot(solution.times, clearance, **OTHER_LINE, zorder=2)
    if len(named) < len(clearances):
        ax.plot([], [], **OTHER_LINE, label=f"{len(clearances) - len(named)} other clearances")
    ax.axhline(0.0, **SAFETY_LINE, label="obstacle surface", gid="safety")
    ax.set_ylabel("clearance |p − c| − r")
    title = "agent@obstacle, the line style per obstacle"
    if len(named) < len(clearances):
        title = f"the {len(named)} closest, " + title
    ax.legend(loc="best", ncol=2, title=title, title_fontsize=6.5, fontsize=6.5)


def _draw_pair_distances(ax, scene: Scene, safety_distance: float | None) -> None:
    solution = scene.solution
    pairs = scene.pairs()
    distances = {label: scene.pair_distance(label) for label, _, _ in pairs}
    own_lines = safety_distance is None and len(set(distances.values())) > 1
    from matplotlib.legend_handler import HandlerTuple  # matplotlib is imported on use only

    separations = [
        np.linalg.norm(scene.positions[first] - scene.positions[second], axis=1) for _, first, second in pairs
    ]
    named = _named([float(np.min(distance)) for distance in separations])
    handles, labels = [], []
    for (label, first, second), distance in zip(pairs, separations, strict=True):
        colours = [scene.colour(solution.agent_names[index]) for index in (first, second)]
        if own_lines and distances[label]:
            ax.axhline(distances[label], color=colours[0], ls=SAFETY_LINE["ls"], lw=0.9, gid="safety")
        if label not in {pairs[k][0] for k in named}:
            ax.plot(solution.times, distance, **OTHER_LINE, zorder=2)
            continue
        # The first agent's colour, striped with the second's: a pair reads as its two agents.
        (solid,) = ax.plot(solution.times, distance, color=colours[0], lw=1.4, zorder=3)
        (striped,) = ax.plot(solution.times, distance, color=colours[1], lw=1.4, ls=(0, (2, 2)), zorder=3)
        handles.append((solid, striped))
        labels.append(label)
    if len(named) < len(pairs):
        handles.append(ax.plot([], [], **OTHER_LINE)[0])
        labels.append(f"{len(pairs) - len(named)} other pairs")
    d = safety_distance or safety_distance_of(solution)
    if own_lines:
        handles.append(ax.plot([], [], color="0.3", ls=SAFETY_LINE["ls"], lw=0.9)[0])
        labels.append("each pair's safety distance (its colour)")
    elif d:
        handles.append(ax.axhline(d, **SAFETY_LINE, gid="safety"))
        labels.append("safety distance d")
    ax.set_ylabel("chord |p_i − p_j|" if scene.kind == "sphere" else "distance |p_i − p_j|")
    if not pairs:
        ax.text(0.5, 0.5, "no interacting pairs", transform=ax.transAxes, ha="center", va="center")
    if len(named) < len(pairs):
        ax.set_title(f"the {len(named)} closest of {len(pairs)} pairs named", fontsize=7)
    if handles:
        # Below the panels, where no line runs.
        ax.figure.legend(
            handles,
            labels,
            loc="outside lower center",
            ncol=3,
            frameon=False,
            handler_map={tuple: HandlerTuple(ndivide=1)},
        )


def certificate_plans(solution: Solution) -> list[Solution]:
    """The continuous solutions a certificate figure draws: the solution itself (indirect), or each
    agent's plan (prioritized) or group (independent groups) that has one."""
    if "hamiltonian" in solution.stats:
        return [solution]
    return [stage for stage in solution.stages.values() if "hamiltonian" in stage.stats]


def plot_certificate(solution: Solution, path: str | Path | None = None, *, problem: FormationProblem | None = None):
    """The certificate as a picture (theory §6): H(t) − H(0) along the continuous solution, the
    collocation residual on each interval of its mesh against its tolerance, and the difference
    between the direct controls (on K and 2K intervals) and the continuous ones at the direct
    controls' times: it shrinks as the grid refines. A prioritized plan draws each agent's plan
    in its colour (H then moves with the agents it yields to: dH/dt = −∂V/∂t)."""
    plt = pyplot()
    scene = Scene(solution, problem)
    plans = certificate_plans(solution)
    with style():
        figure, axes = plt.subplots(3, 1, figsize=(COLUMN, 5.2), sharex=True, layout="constrained")
        tolerances = solution.certificate.tolerances if solution.certificate is not None else {}
        for plan in plans:
            colour = scene.colour(plan.agent_names[0]) if len(plan.agent_names) == 1 else "k"
            values = np.asarray(plan.stats["hamiltonian"], dtype=float)
            times = np.asarray(plan.stats.get("hamiltonian_times", np.linspace(0, plan.times[-1], len(values))))
            axes[0].plot(times, values - values[0], color=colour, lw=1.0)
            residuals = np.asarray(plan.stats.get("bvp_rms_residuals", []), dtype=float)
            if len(residuals) == len(plan.times) - 1:
                middles = (plan.times[:-1] + plan.times[1:]) / 2
                axes[1].semilogy(middles, np.maximum(residuals, 1e-18), ".", color=colour, ms=2)
            _draw_control_gaps(axes[2], scene, plan)
        if tolerances.get("bvp_residual"):
            axes[1].axhline(tolerances["bvp_residual"], color="k", ls="--", lw=0.8, label="tolerance")
            axes[1].legend(loc="best")
        axes[0].set_ylabel("H(t) − H(0)")
        if len(plans) > 1 and solution.method == "prioritized":
            note = "a plan against moving agents: dH/dt = −∂V/∂t"
            axes[0].text(0.02, 0.95, note, transform=axes[0].transAxes, va="top", fontsize=6.5, color="0.3")
        axes[0].ticklabel_format(axis="y", style="sci", scilimits=(-2, 2))
        axes[1].set_ylabel("collocation residual\n(RMS per mesh interval)")
        axes[2].set_ylabel("|u_direct − u|")
        axes[2].set_xlabel("t [s]")
        if not plans:
            axes[0].text(0.5, 0.5, "no continuous solution to certify", transform=axes[0].transAxes, ha="center")
        verdict = "certified" if solution.certified else "not certified"
        figure.suptitle(f"{solution.method}: {verdict}")
        _legend(figure, scene, _grid_handles())
        return save_figure(figure, path)


def _grid_handles() -> list:
    from matplotlib.lines import Line2D  # matplotlib is imported on use only

    return [
        Line2D([], [], color="0.3", ls="-", label="direct K"),
        Line2D([], [], color="0.3", ls="--", label="direct 2K"),
    ]


def _draw_control_gaps(ax, scene: Scene, plan: Solution) -> None:
    """The norm, per agent, of the direct solve's controls minus the continuous ones there."""
    for stage_name, line in (("direct", "-"), ("direct_2K", "--")):
        stage = plan.stages.get(stage_name)
        if stage is None:
            continue
        for index, name in enumerate(plan.agent_names):
            if name not in stage.agent_names:
                continue
            direct = stage.controls[stage.agent_names.index(name)]
            continuous = np.column_stack(
                [np.interp(stage.control_times, plan.control_times, column) for column in plan.controls[index].T]
            )
            if direct.shape != continuous.shape:
                continue
            gap = np.linalg.norm(direct - continuous, axis=1)
            ax.semilogy(stage.control_times, np.maximum(gap, 1e-18), color=scene.colour(name), ls=line, lw=0.9)


def plot_alternatives(
    solution: Solution,
    alternatives: Sequence[tuple[dict, Solution]],
    path: str | Path | None = None,
    *,
    problem: FormationProblem | None = None,
    count: int = 4,
):
    """The chosen optimum beside the cheapest few others the exploration found (``alternatives``:
    ``(entry of alternatives.json, its motion)``), each titled with its cost, grid and class."""
    plt = pyplot()
    shown = [({"cost": solution.cost, "intervals": solution.intervals}, solution), *alternatives[: count - 1]]
    scene = Scene(solution, problem)
    sphere = scene.kind == "sphere"
    with style():
        figure = plt.figure(figsize=(WIDE, min(1.0 + WIDE / len(shown), 3.6)), layout="constrained")
        reference = shown[0][1]
        for panel, (entry, motion) in enumerate(shown, 1):
            ax = figure.add_subplot(1, len(shown), panel, **({"projection": "3d"} if sphere else {}))
            view = Scene(motion, problem, eye=view_direction(scene) if sphere else None)
            view.colours = scene.colours
            (draw_sphere if sphere else draw_plane)(ax, view, **({} if sphere else {"discs": False, "headings": False}))
            ax.set_title(_alternative_title(panel, entry, motion, reference, problem))
        total = len(alternatives) + 1
        which = f"all {total}" if len(shown) == total else f"the cheapest {len(shown)} of {total}"
        figure.suptitle(f"{which} distinct optima of the exploration (alternatives.json has them all)")
        _legend(figure, scene)
        return save_figure(figure, path)


def _alternative_title(rank: int, entry: dict, motion: Solution, reference: Solution, problem) -> str:
    if rank == 1:
        grid = "continuous" if motion.method != "direct" else f"K={motion.intervals}"
        return f"{rank}. J = {entry['cost']:.6g}\nchosen ({grid})"
    grid = f"K={motion.intervals}" + ("" if entry.get("refined", True) else ", coarse grid")
    head = f"{rank}. J = {entry['cost']:.6g}\n{grid}"
    if problem is None or "windings" not in entry:
        return head
    from_reference = {label: float("nan") if value is None else value for label, value in entry["windings"].items()}
    base = _windings_of(problem, reference, from_reference)
    text = ("group " + entry["group"] + ": " if "group" in entry else "") + class_difference(
        from_reference, base, limit=3
    )
    # A panel of WIDE / 4 inches holds about 26 characters of the 8 pt title.
    return f"{head}\n" + textwrap.fill(text, 26)


def _windings_of(problem: FormationProblem, solution: Solution, like: dict) -> dict:
    windings = pair_windings(problem, solution)
    return {label: windings.get(label, float("nan")) for label in like}


def plot_diagnostics(solution: Solution, path: str | Path | None = None):
    """Hamiltonian drift and costates of an indirect solution (its evidence, theory §6)."""
    plt = pyplot()
    with style():
        figure, axes = plt.subplots(2, 1, figsize=(COLUMN, 4.0), sharex=True, layout="constrained")
        hamiltonian = solution.stats.get("hamiltonian")
        if hamiltonian is not None:
            values = np.asarray(hamiltonian)
            times = np.asarray(
                solution.stats.get("hamiltonian_times", np.linspace(solution.times[0], solution.times[-1], len(values)))
            )
            axes[0].plot(times, values - values[0])
            axes[0].set_ylabel("H(t) - H(0)")
        else:
            axes[0].text(0.5, 0.5, "no Hamiltonian recorded (direct solve)", ha="center", transform=axes[0].transAxes)
        for costates in solution.costates:
            axes[1].plot(solution.costate_times, costates, lw=1.0)
        axes[1].set_ylabel("costate μ")
        axes[1].set_xlabel("t [s]")
        return save_figure(figure, path)


def applicable_figures(solution: Solution, alternatives: Sequence = ()) -> list[str]:
    """The names of :data:`~lieswarm.io.outputs.FIGURES` that say something about this result:
    ``certificate`` for a continuous (indirect, prioritized) solution, ``alternatives`` after an
    exploration that found others."""
    names = ["trajectories", "controls", "separations"]
    if certificate_plans(solution):
        names.append("certificate")
    if alternatives:
        names.append("alternatives")
    return [name for name in FIGURES if name in names]


def plot_solution(
    solution: Solution,
    directory: str | Path,
    *,
    problem: FormationProblem | None = None,
    alternatives: Sequence[tuple[dict, Solution]] = (),
    format: str = FIGURE_FORMATS[0],
) -> list[Path]:
    """Write every figure that applies (:func:`applicable_figures`) into ``directory`` as
    ``NAME.FORMAT``; return their paths in :data:`~lieswarm.io.outputs.FIGURES` order."""
    if format not in FIGURE_FORMATS:
        raise ValueError(f"format: expected one of {', '.join(FIGURE_FORMATS)}, got {format!r}")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    drawers = {
        "trajectories": lambda path: plot_trajectories(solution, path, problem=problem),
        "controls": lambda path: plot_controls(solution, path, problem=problem),
        "separations": lambda path: plot_separations(solution, path, problem=problem),
        "certificate": lambda path: plot_certificate(solution, path, problem=problem),
        "alternatives": lambda path: plot_alternatives(solution, alternatives, path, problem=problem),
    }
    written = []
    for name in applicable_figures(solution, alternatives):
        path = directory / f"{name}.{format}"
        pyplot().close(drawers[name](path))
        written.append(path)
    return written


def plot_result(
    result: SavedResult, directory: str | Path | None = None, format: str = FIGURE_FORMATS[0]
) -> list[Path]:
    """Every figure of a saved result (:func:`lieswarm.io.outputs.load_result`), written into
    ``directory`` (default: the result's folder): what ``lieswarm plot`` and ``solve --plot`` write."""
    return plot_solution(
        result.solution,
        result.directory if directory is None else directory,
        problem=result.scenario.problem,
        alternatives=result.alternatives,
        format=format,
    )


def plot_side_by_side(
    solutions: Sequence[Solution],
    titles: Sequence[str],
    path: str | Path | None = None,
    *,
    problem: FormationProblem | None = None,
):
    """Several solutions of one scenario next to each other (e.g. two local optima)."""
    plt = pyplot()
    sphere = Scene(solutions[0], problem).kind == "sphere"
    with style():
        figure = plt.figure(figsize=(WIDE * len(solutions) / 3, 0.8 + WIDE / 3), layout="constrained")
        for panel, (solution, title) in enumerate(zip(solutions, titles, strict=True), 1):
            ax = figure.add_subplot(1, len(solutions), panel, **({"projection": "3d"} if sphere else {}))
            plot_trajectories(solution, ax=ax, title=title, problem=problem)
        _legend(figure, Scene(solutions[0], problem), _boundary_handles())
        return save_figure(figure, path)
