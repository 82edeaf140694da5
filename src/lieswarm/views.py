"""One motion drawn into matplotlib axes, shared by the figures (:mod:`lieswarm.plotting`) and the
animation (:mod:`lieswarm.animation`): SE(2) (and custom groups) in the plane, SE(3) in 3-D and
seen from above, SO(3) pointing directions on the unit sphere. matplotlib is imported on first use.

A :class:`Scene` holds what every picture of one solution shares: each agent's colour (by its
place in the team), the safety distances, the positions and the obstacles to draw.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import numpy as np

from lieswarm.groups import GROUPS
from lieswarm.model.problem import FormationProblem
from lieswarm.solution import Solution

__all__ = [
    "GOAL_MARK",
    "MARKS",
    "START_MARK",
    "STYLE",
    "VIEW_TILT",
    "Scene",
    "agent_colours",
    "cap_circle",
    "draw_plane",
    "draw_space",
    "draw_sphere",
    "mark_knots",
    "planar_positions",
    "positions_of",
    "pyplot",
    "safety_distance_of",
    "style",
    "view_direction",
]

#: matplotlib settings of every figure and the animation: fonts that stay readable at
#: a paper column's width (3.4 in), and files whose bytes depend on the figure alone (no dates, a fixed SVG salt).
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
#: Heading marks and body frames along each path: at this many regular times inside the horizon.
MARKS = 7
#: A start: a hollow circle, larger than the goal's filled square, so that where agents swap
#: places both stay visible (the square inside the circle).
START_MARK = {"marker": "o", "ms": 6.5, "mfc": "none", "mew": 1.1, "ls": ""}
GOAL_MARK = {"marker": "s", "ms": 3.2, "ls": ""}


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

    def closest_pair(self) -> tuple[str, int, int, int, float] | None:
        """The pair that comes nearest to its safety distance d (smallest distance / d), with the
        knot where it does: ``(label, index, index, knot, d)``; None without a pair with a d."""
        best = None
        for label, first, second in self.pairs():
            safety = self.pair_distance(label)
            if not safety:
                continue
            distance = np.linalg.norm(self.positions[first] - self.positions[second], axis=1)
            knot = int(np.argmin(distance))
            if best is None or distance[knot] / safety < best[0]:
                best = (distance[knot] / safety, (label, first, second, knot, safety))
        return None if best is None else best[1]

    def closest_note(self) -> str:
        """What the discs (caps) drawn by :func:`draw_plane` and :func:`draw_sphere` show."""
        closest = self.closest_pair()
        if closest is None:
            return ""
        label, _, _, knot, _ = closest
        return f"discs of d/2: closest pair {label}, both at t = {self.solution.times[knot]:.3g} s"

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


def draw_plane(ax, scene: Scene, *, headings: bool = True, discs: bool = True) -> None:
    """The paths in the x-y plane (SE(3) seen from above): starts (hollow circles), goals (small
    squares, visible inside a start circle where agents swap places), heading marks at regular
    times, the discs of radius d/2 of the closest pair's two agents at the same instant
    (:meth:`Scene.closest_pair`; two discs touch at distance d), and the obstacles' keep-out discs."""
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
        ax.plot(points[0, 0], points[0, 1], **START_MARK, color=colour, zorder=5)
        ax.plot(points[-1, 0], points[-1, 1], **GOAL_MARK, color=colour, zorder=6)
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
    closest = scene.closest_pair() if discs else None
    if closest is not None:
        # Both agents of the pair at the same instant: two discs that touch at distance d.
        _, first, second, knot, distance = closest
        for index in (first, second):
            colour, centre = scene.colour(solution.agent_names[index]), scene.positions[index][knot, :2]
            ax.add_patch(plt.Circle(centre, distance / 2, facecolor=colour, alpha=0.25, lw=0, zorder=2, gid="disc"))
            ax.add_patch(plt.Circle(centre, distance / 2, fill=False, edgecolor=colour, lw=0.6, zorder=2))
            ax.plot(*centre, ".", color=colour, ms=3, zorder=4)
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
        ax.plot(*points[0], **START_MARK, color=colour)
        ax.plot(*points[-1], **GOAL_MARK, color=colour)
        for knot in mark_knots(solution.times) if frames else ():
            rotation = solution.configurations[index][knot, :3, :3]
            for axis, (length, width) in enumerate(((0.09, 1.4), (0.05, 0.7), (0.05, 0.7))):
                tip = points[knot] + length * size * rotation[:, axis]
                ax.plot(*np.stack([points[knot], tip]).T, color=colour, lw=width, alpha=1.0 if axis == 0 else 0.7)
    low, high = everything.min(axis=0), everything.max(axis=0)
    for _, centre, radius in scene.obstacles():
        low, high = np.minimum(low, centre - radius), np.maximum(high, centre + radius)
    # A margin so that the starts and goals at the box's corners are drawn whole.
    low, high = low - 0.04 * size, high + 0.04 * size
    # A flat team keeps some height: its climbs stay visible.
    box = np.maximum(high - low, 0.35 * size)
    stretch = float(box[2] / max(high[2] - low[2], 1e-12))
    # zoom 0.95: the box's near corners and tick labels stay inside the axes (1.1 cut them off).
    ax.set_box_aspect(box.copy(), zoom=0.95)  # matplotlib rescales the array it is given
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
    (dotted behind the sphere), starts, goals, the keep-out caps of the closest pair's two agents
    at the same instant (:meth:`Scene.closest_pair`)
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
        for knot, mark in ((0, START_MARK), (-1, GOAL_MARK)):
            ax.plot(*points[knot], **mark, color=colour, alpha=1.0 if points[knot] @ eye >= 0 else 0.4)
    closest = scene.closest_pair() if discs else None
    if closest is not None:
        _, first, second, knot, chord = closest
        half = 2.0 * np.sin(np.arcsin(chord / 2.0) / 2.0)  # chord of half the keep-out angle
        for index in (first, second):
            colour = scene.colour(solution.agent_names[index])
            curve(cap_circle(scene.positions[index][knot], half), color=colour, lw=0.9, alpha=0.9)
    ax.set_box_aspect((1, 1, 1), zoom=1.35)
    for setter in (ax.set_xlim, ax.set_ylim, ax.set_zlim):
        setter(-1.0, 1.0)
    ax.set_axis_off()
