"""Figures of a :class:`~lieswarm.solution.Solution`. matplotlib is imported on first use.

Every ``plot_*`` function returns the matplotlib ``Figure`` and writes it when ``path`` is given.
Given the :class:`~lieswarm.model.problem.FormationProblem` (``problem=``), a figure also draws
the obstacles and names each control by its basis direction; without it, it draws the motion alone.
:func:`plot_result` writes every figure of a saved result (``lieswarm plot``, ``solve --plot``).

The figures are sized for a paper: :data:`COLUMN` inches wide (one column), :data:`WIDE` for the
views side by side, fonts of 7-8 pt; each agent keeps its colour (:func:`agent_colours`, by its
place in the team) in every figure and in the animation.
"""

from __future__ import annotations

import contextlib
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lieswarm.groups import GROUPS
from lieswarm.io.outputs import FIGURE_FORMATS, FIGURES, SavedResult
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics.windings import class_difference, pair_windings
from lieswarm.solution import Solution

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
]

#: Width of a figure that fills one column of a two-column paper (inches).
COLUMN = 3.4
#: Width of a figure across both columns (inches).
WIDE = 7.0
#: Pixels per inch of the PNG figures.
DPI = 200
#: matplotlib settings of every figure and the animation: fonts that stay readable at
#: :data:`COLUMN` width, and files whose bytes depend on the figure alone (no dates, a fixed SVG salt).
STYLE = {
    "font.size": 8,
    "axes.titlesize": 8,
    "axes.labelsize": 8,
    "legend.fontsize": 7,
    "xtick.labelsize": 7,
    "ytick.labelsize": 7,
    "lines.linewidth": 1.2,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "svg.hashsalt": "lieswarm",
    "svg.fonttype": "none",
}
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
#: Heading marks and body frames along each path: at this many regular times inside the horizon.
MARKS = 7
#: File metadata left out so that two writes of one figure give the same bytes.
_METADATA = {"png": {"Software": None}, "pdf": {"CreationDate": None, "Producer": None}, "svg": {"Date": None}}


def pyplot():
    """``matplotlib.pyplot``, on the Agg backend unless a non-interactive one is already chosen."""
    import matplotlib  # matplotlib is imported on first use only: it costs about a second

    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg", "ps", "cairo"):
        with contextlib.suppress(Exception):  # a GUI backend already in use
            matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def style():
    """A context in which figures take :data:`STYLE`."""
    return pyplot().rc_context(STYLE)


def agent_colours(count: int) -> list:
    """``count`` distinct RGBA colours: tab10 for up to ten agents, spread over turbo beyond."""
    plt = pyplot()
    cmap = plt.get_cmap("tab10" if count <= 10 else "turbo")
    return [cmap(i if count <= 10 else i / max(count - 1, 1)) for i in range(count)]


def planar_positions(solution: Solution, index: int) -> np.ndarray:
    """Planar positions of agent ``index``: x, y (SE(2), SE(3) projected) or the SO(3) pointing direction."""
    group = solution.group_names[index]
    configurations = solution.configurations[index]
    if group == "SO3":
        return configurations[:, :, 0]
    size = configurations.shape[1]
    return configurations[:, : size - 1, size - 1]


def positions_of(solution: Solution, index: int) -> np.ndarray:
    """The positions ``(M, d)`` the barriers keep apart: translations, or SO(3) pointing directions."""
    group = GROUPS.get(solution.group_names[index])
    if group is None:
        return planar_positions(solution, index)
    return group().positions(solution.configurations[index])


def safety_distance_of(solution: Solution) -> float | None:
    """The safety distance d recorded in ``solution.stats``, or None when there is none."""
    value = solution.stats.get("safety_distance")
    return float(value) if value else None


def cap_circle(direction: np.ndarray, chord: float, count: int = 60) -> np.ndarray:
    """The points ``(count, 3)`` of the unit sphere at chord ``chord`` from the unit ``direction``."""
    direction = np.asarray(direction, dtype=float)
    direction = direction / np.linalg.norm(direction)
    height = 1.0 - chord**2 / 2.0  # cos of the angle whose chord is ``chord``
    radius = np.sqrt(max(1.0 - height**2, 0.0))
    helper = np.eye(3)[int(np.argmin(np.abs(direction)))]
    first = np.cross(direction, helper)
    first /= np.linalg.norm(first)
    second = np.cross(direction, first)
    angles = np.linspace(0.0, 2 * np.pi, count)
    return height * direction + radius * (np.outer(np.cos(angles), first) + np.outer(np.sin(angles), second))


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


@dataclass
class Scene:
    """What every figure and the animation of one solution share: the team's colours by name,
    the safety distances, and the obstacles to draw.

    Parameters
    ----------
    solution
        The motion.
    problem
        Its problem, or None (no obstacles, generic control names).
    """

    solution: Solution
    problem: FormationProblem | None = None
    #: SO(3): the direction the sphere is seen from (default :func:`view_direction`'s).
    eye: np.ndarray | None = None

    def __post_init__(self):
        team = list(self.problem.names) if self.problem is not None else list(self.solution.agent_names)
        team += [name for name in self.solution.agent_names if name not in team]
        self.colours = dict(zip(team, agent_colours(len(team)), strict=True))
        self.group = self.solution.group_names[0]
        self.positions = [positions_of(self.solution, index) for index in range(len(self.solution.agent_names))]

    def colour(self, name: str):
        return self.colours[name]

    @property
    def kind(self) -> str:
        """``"plane"`` (SE(2), custom groups), ``"space"`` (SE(3)) or ``"sphere"`` (SO(3))."""
        return {"SE3": "space", "SO3": "sphere"}.get(self.group, "plane")

    def pair_distance(self, label: str) -> float | None:
        distances = self.solution.stats.get("pair_safety_distances") or {}
        value = distances.get(label, safety_distance_of(self.solution))
        return float(value) if value else None

    def pairs(self) -> list[tuple[str, int, int]]:
        """The interacting pairs of the solution: ``(label, index, index)``."""
        index = {name: k for k, name in enumerate(self.solution.agent_names)}
        found = []
        for label in self.solution.min_separation:
            first, _, second = label.partition("-")
            if first in index and second in index:
                found.append((label, index[first], index[second]))
        return found

    def closest_approach(self, index: int) -> tuple[int, float] | None:
        """The knot at which agent ``index`` comes closest to any partner, and that pair's d."""
        best = None
        for label, first, second in self.pairs():
            if index not in (first, second):
                continue
            distance = np.linalg.norm(self.positions[first] - self.positions[second], axis=1)
            knot = int(np.argmin(distance))
            if best is None or distance[knot] < best[0]:
                best = (distance[knot], knot, self.pair_distance(label))
        if best is None or best[2] is None:
            return None
        return best[1], best[2]

    def obstacles(self) -> list:
        """The problem's obstacles that have a place to draw (a centre): ``(obstacle, centre, radius)``."""
        if self.problem is None:
            return []
        return [
            (obstacle, np.asarray(obstacle.center, dtype=float), float(obstacle.potential.radius))
            for obstacle in self.problem.obstacles
            if obstacle.center is not None
        ]

    def clearances(self) -> list[tuple[str, int, np.ndarray]]:
        """Each (agent, obstacle) it acts on: ``(label, agent index, |p - c| - r over time)``."""
        found = []
        for obstacle, centre, radius in self.obstacles():
            for index, name in enumerate(self.solution.agent_names):
                if obstacle.acts_on(name):
                    clearance = np.linalg.norm(self.positions[index] - centre, axis=1) - radius
                    found.append((f"{name}@{obstacle.name}", index, clearance))
        return found


def mark_knots(times: np.ndarray, count: int = MARKS) -> np.ndarray:
    """Knot indices nearest to ``count`` regular times strictly inside the horizon."""
    targets = np.linspace(times[0], times[-1], count + 2)[1:-1]
    return np.unique(np.searchsorted(times, targets).clip(0, len(times) - 1))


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
        Line2D([], [], ls="", marker="o", color="0.3", label="start"),
        Line2D([], [], ls="", marker="s", color="0.3", label="goal"),
    ]


def draw_plane(ax, scene: Scene, *, headings: bool = True, discs: bool = True) -> None:
    """The paths in the x-y plane (SE(3) seen from above): starts, goals, heading marks at regular
    times, each agent's disc of radius d/2 at its closest approach (two discs touch at distance d),
    and the obstacles' keep-out discs."""
    plt = pyplot()
    solution = scene.solution
    extent = np.ptp(np.vstack([p[:, :2] for p in scene.positions]), axis=0).max() or 1.0
    for obstacle, centre, radius in scene.obstacles():
        ax.add_patch(
            plt.Circle(centre[:2], radius, facecolor="0.75", edgecolor="0.35", lw=0.8, zorder=1, gid="obstacle")
        )
        ax.annotate(obstacle.name, centre[:2], ha="center", va="center", fontsize=6, color="0.2", zorder=5)
    for index, name in enumerate(solution.agent_names):
        points, colour = scene.positions[index], scene.colour(name)
        ax.plot(points[:, 0], points[:, 1], "-", color=colour, zorder=3)
        ax.plot(points[0, 0], points[0, 1], "o", color=colour, ms=4, zorder=4)
        ax.plot(points[-1, 0], points[-1, 1], "s", color=colour, ms=4, zorder=4)
        if headings:
            knots = mark_knots(solution.times)
            forward = solution.configurations[index][knots, :2, 0]
            ax.quiver(
                points[knots, 0],
                points[knots, 1],
                forward[:, 0],
                forward[:, 1],
                color=colour,
                angles="xy",
                scale_units="xy",
                scale=1.0 / (0.06 * extent),
                width=0.006,
                zorder=4,
            )
        closest = scene.closest_approach(index) if discs else None
        if closest is not None:
            knot, distance = closest
            ax.add_patch(plt.Circle(points[knot, :2], distance / 2, color=colour, alpha=0.22, lw=0, zorder=2))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x")
    ax.set_ylabel("y")


def draw_space(ax, scene: Scene, *, frames: bool = True) -> float:
    """SE(3) paths in 3-D with body frames at regular times (x axis long, y and z short; not with
    ``frames=False``) and the obstacles' keep-out balls. Returns how much the heights are
    stretched (1 when the axes are to scale): a flat team's box keeps some height."""
    solution = scene.solution
    everything = np.vstack(scene.positions)
    size = np.ptp(everything, axis=0).max() or 1.0
    for obstacle, centre, radius in scene.obstacles():
        _wire_sphere(ax, centre, radius)
        ax.text(*centre, obstacle.name, fontsize=6, color="0.2")
    for index, name in enumerate(solution.agent_names):
        points, colour = scene.positions[index], scene.colour(name)
        ax.plot(*points.T, color=colour)
        ax.plot(*points[0], "o", color=colour, ms=4)
        ax.plot(*points[-1], "s", color=colour, ms=4)
        for knot in mark_knots(solution.times) if frames else ():
            rotation = solution.configurations[index][knot, :3, :3]
            for axis, (length, width) in enumerate(((0.09, 1.4), (0.05, 0.7), (0.05, 0.7))):
                tip = points[knot] + length * size * rotation[:, axis]
                ax.plot(*np.stack([points[knot], tip]).T, color=colour, lw=width, alpha=1.0 if axis == 0 else 0.7)
    low, high = everything.min(axis=0), everything.max(axis=0)
    for _, centre, radius in scene.obstacles():
        low, high = np.minimum(low, centre - radius), np.maximum(high, centre + radius)
    # A flat team keeps some height: its climbs stay visible.
    box = np.maximum(high - low, 0.35 * size)
    stretch = float(box[2] / max(high[2] - low[2], 1e-12))
    ax.set_box_aspect(box.copy(), zoom=1.1)  # matplotlib rescales the array it is given
    ax.locator_params(nbins=4)
    ax.set_xlim(low[0], high[0])
    ax.set_ylim(low[1], high[1])
    ax.set_zlim(low[2], high[2])
    ax.set_xlabel("x", labelpad=-8)
    ax.set_ylabel("y", labelpad=-8)
    ax.set_zlabel("z", labelpad=-8)
    ax.tick_params(pad=-3)
    return stretch


def _wire_sphere(ax, centre: np.ndarray, radius: float) -> None:
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 24), np.linspace(0, np.pi, 12))
    ax.plot_surface(
        centre[0] + radius * np.cos(u) * np.sin(v),
        centre[1] + radius * np.sin(u) * np.sin(v),
        centre[2] + radius * np.cos(v),
        color="0.7",
        alpha=0.35,
        linewidth=0,
    )


#: The sphere is seen from this many degrees above the mean pointing direction, so that a circle
#: about the pole (an obstacle at the zenith) is not seen edge-on when the paths keep to the equator.
VIEW_TILT = 20.0


def view_direction(scene: Scene) -> np.ndarray:
    """The unit vector from the sphere's centre towards the viewer: the mean pointing direction,
    tilted up by :data:`VIEW_TILT` degrees."""
    mean = np.vstack(scene.positions).mean(axis=0)
    norm = np.linalg.norm(mean)
    mean = mean / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])
    elevation = np.radians(min(np.degrees(np.arcsin(np.clip(mean[2], -1, 1))) + VIEW_TILT, 90.0))
    azimuth = np.arctan2(mean[1], mean[0])
    return np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])


def draw_sphere(ax, scene: Scene, *, discs: bool = True) -> None:
    """SO(3) pointing directions on a shaded unit sphere, seen from their mean direction: the paths
    (dotted behind the sphere), starts, goals, each agent's keep-out cap at its closest approach
    (angular radius half that of chord d: two caps touch at chord d) and the obstacles' cones
    (the circle at chord r around their direction)."""
    eye = view_direction(scene) if scene.eye is None else scene.eye
    ax.view_init(elev=np.degrees(np.arcsin(np.clip(eye[2], -1, 1))), azim=np.degrees(np.arctan2(eye[1], eye[0])))
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 48), np.linspace(0, np.pi, 24))
    sphere = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)])
    shade = np.clip(np.tensordot(eye, sphere, axes=1), 0, 1)
    colours = pyplot().get_cmap("Greys")(0.08 + 0.22 * shade)
    colours[..., 3] = 0.35
    ax.computed_zorder = False  # the sphere below, the paths over it (3-D sorting would mix them)
    ax.set_proj_type("ortho")
    ax.plot_surface(*sphere, facecolors=colours, linewidth=0, shade=False, zorder=0)

    def curve(points, **options):
        front = points @ eye >= -0.05
        ax.plot(*np.where(front[:, None], points, np.nan).T, **options)
        ax.plot(*np.where(front[:, None], np.nan, points).T, **{**options, "ls": ":", "alpha": 0.5})

    for axis in np.eye(3):
        curve(cap_circle(axis, np.sqrt(2.0), 90), color="0.6", lw=0.4)  # the great circles of the axes
    for obstacle, centre, radius in scene.obstacles():
        curve(cap_circle(centre, radius), color="0.3", lw=1.0, gid="obstacle")
        ax.text(*(1.05 * centre / np.linalg.norm(centre)), obstacle.name, fontsize=6, color="0.2")
    solution = scene.solution
    for index, name in enumerate(solution.agent_names):
        points, colour = scene.positions[index], scene.colour(name)
        curve(points, color=colour)
        for knot, marker in ((0, "o"), (-1, "s")):
            ax.plot(*points[knot], marker, color=colour, ms=4, alpha=1.0 if points[knot] @ eye >= 0 else 0.4)
        closest = scene.closest_approach(index) if discs else None
        if closest is not None:
            knot, chord = closest
            half = 2.0 * np.sin(np.arcsin(chord / 2.0) / 2.0)  # chord of half the keep-out angle
            curve(cap_circle(points[knot], half), color=colour, lw=0.8, alpha=0.8)
    ax.set_box_aspect((1, 1, 1), zoom=1.35)
    for setter in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
        setter(-1.0, 1.0)
    ax.set_axis_off()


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
            space = figure.add_subplot(1, 2, 1, projection="3d")
            stretch = draw_space(space, scene)
            scale = f", heights ×{stretch:.2g}" if stretch > 1.05 else ""
            space.set_title(f"3-D, body frames at regular times{scale}")
            top = figure.add_subplot(1, 2, 2)
            draw_plane(top, scene, headings=show_headings)
            top.set_title("top view, discs of d/2 at the closest approach")
        elif scene.kind == "sphere":
            figure = plt.figure(figsize=(COLUMN, 3.6), layout="constrained")
            draw_sphere(figure.add_subplot(projection="3d"), scene)
        else:
            figure, top = plt.subplots(figsize=(COLUMN, 3.6), layout="constrained")
            draw_plane(top, scene, headings=show_headings)
        figure.suptitle(title or f"{solution.method}: J = {solution.cost:.6g} ({solution.status.value})")
        _legend(figure, scene, _boundary_handles())
        return save_figure(figure, path)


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
            styles = ["-", "--", "-.", ":"]
            names = [obstacle.name for obstacle, _, _ in scene.obstacles()]
            for label, index, clearance in clearances:
                line = styles[names.index(label.split("@", 1)[1]) % len(styles)]
                colour = scene.colour(solution.agent_names[index])
                axes[1].plot(solution.times, clearance, color=colour, ls=line, lw=1.0, label=label)
            axes[1].axhline(0.0, color="k", ls="--", lw=0.8)
            axes[1].set_ylabel("clearance |p − c| − r")
            if len(clearances) <= 8:
                axes[1].legend(loc="best", ncol=2)
        axes[-1].set_xlabel("t [s]")
        return save_figure(figure, path)


def _draw_pair_distances(ax, scene: Scene, safety_distance: float | None) -> None:
    solution = scene.solution
    pairs = scene.pairs()
    distances = {label: scene.pair_distance(label) for label, _, _ in pairs}
    own_lines = safety_distance is None and len(set(distances.values())) > 1
    from matplotlib.legend_handler import HandlerTuple  # matplotlib is imported on use only

    handles, labels = [], []
    for label, first, second in pairs:
        distance = np.linalg.norm(scene.positions[first] - scene.positions[second], axis=1)
        colours = [scene.colour(solution.agent_names[index]) for index in (first, second)]
        # The first agent's colour, striped with the second's: a pair reads as its two agents.
        (solid,) = ax.plot(solution.times, distance, color=colours[0], lw=1.4)
        (striped,) = ax.plot(solution.times, distance, color=colours[1], lw=1.4, ls=(0, (2, 2)))
        handles.append((solid, striped))
        labels.append(label)
        if own_lines and distances[label]:
            ax.axhline(distances[label], color=colours[0], ls="--", lw=0.8, gid="safety")
    d = safety_distance or safety_distance_of(solution)
    if own_lines:
        handles.append(ax.plot([], [], color="k", ls="--", lw=0.8)[0])
        labels.append("each pair's safety distance")
    elif d:
        handles.append(ax.axhline(d, color="k", ls="--", lw=0.8, gid="safety"))
        labels.append("safety distance d")
    ax.set_ylabel("chord |p_i − p_j|" if scene.kind == "sphere" else "distance |p_i − p_j|")
    if not pairs:
        ax.text(0.5, 0.5, "no interacting pairs", transform=ax.transAxes, ha="center", va="center")
    if len(pairs) > 10:
        handles, labels = handles[len(pairs) :], labels[len(pairs) :]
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
