"""Figures of a :class:`~lieswarm.solution.Solution`. matplotlib is imported on first use.

Every function returns the matplotlib ``Figure`` and writes it when ``path`` is given.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lieswarm.solution import Solution

__all__ = [
    "agent_colours",
    "planar_positions",
    "plot_controls",
    "plot_diagnostics",
    "plot_separations",
    "plot_side_by_side",
    "plot_solution",
    "plot_trajectories",
    "pyplot",
    "safety_distance_of",
]


def pyplot():
    """``matplotlib.pyplot``, on the Agg backend unless a non-interactive one is already chosen."""
    import matplotlib  # matplotlib is imported on first use only: it costs about a second

    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg", "ps", "cairo"):
        with contextlib.suppress(Exception):  # a GUI backend already in use
            matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def planar_positions(solution: Solution, index: int) -> np.ndarray:
    """Planar positions of agent ``index``: x, y (SE(2), SE(3) projected) or the SO(3) pointing direction."""
    group = solution.group_names[index]
    configurations = solution.configurations[index]
    if group == "SO3":
        return configurations[:, :, 0]
    size = configurations.shape[1]
    return configurations[:, : size - 1, size - 1]


def agent_colours(count: int) -> list:
    """``count`` distinct RGBA colours: tab10 for up to ten agents, spread over turbo beyond."""
    plt = pyplot()
    cmap = plt.get_cmap("tab10" if count <= 10 else "turbo")
    return [cmap(i if count <= 10 else i / max(count - 1, 1)) for i in range(count)]


def _save(figure, path):
    if path is not None:
        figure.savefig(Path(path), dpi=120, bbox_inches="tight")
    return figure


def safety_distance_of(solution: Solution) -> float | None:
    """The safety distance d recorded in ``solution.stats``, or None when there is none."""
    value = solution.stats.get("safety_distance")
    return float(value) if value else None


def plot_trajectories(
    solution: Solution,
    path: str | Path | None = None,
    *,
    ax=None,
    title: str | None = None,
    show_headings: bool = True,
    snapshots: Sequence[float] = (),
):
    """Paths in the plane (SE(3) projected on x-y; SO(3) pointing directions on a sphere view).

    Starts are circles, goals squares; arrows show headings along SE(2) paths. With
    ``snapshots`` (times), discs of radius d/2 mark where the agents are at those times, so
    that a pair closer than d would overlap.
    """
    plt = pyplot()
    figure = None
    if ax is None:
        figure, ax = plt.subplots(figsize=(6, 6))
    else:
        figure = ax.figure
    colours = agent_colours(len(solution.agent_names))
    radius = safety_distance_of(solution)
    for index, name in enumerate(solution.agent_names):
        points = planar_positions(solution, index)
        colour = colours[index]
        ax.plot(points[:, 0], points[:, 1], "-", color=colour, lw=1.6, label=name)
        ax.plot(points[0, 0], points[0, 1], "o", color=colour, ms=6)
        ax.plot(points[-1, 0], points[-1, 1], "s", color=colour, ms=6)
        if show_headings and solution.group_names[index] == "SE2":
            poses = solution.poses[index]
            step = max(len(poses) // 8, 1)
            for pose in poses[::step]:
                ax.arrow(
                    pose[0],
                    pose[1],
                    0.25 * np.cos(pose[2]),
                    0.25 * np.sin(pose[2]),
                    head_width=0.08,
                    color=colour,
                    alpha=0.7,
                    length_includes_head=True,
                )
        for time in snapshots:
            k = int(np.argmin(np.abs(solution.times - time)))
            if radius:
                ax.add_patch(plt.Circle(points[k, :2], radius / 2, color=colour, alpha=0.25))
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.set_xlabel("x" if "SO3" not in solution.group_names else "pointing x")
    ax.set_ylabel("y" if "SO3" not in solution.group_names else "pointing y")
    if len(solution.agent_names) <= 12:
        ax.legend(loc="best", fontsize=8)
    ax.set_title(title or f"{solution.method}: J = {solution.cost:.6g} ({solution.status.value})")
    return _save(figure, path)


def plot_controls(solution: Solution, path: str | Path | None = None):
    """Each control component of each agent against time."""
    plt = pyplot()
    width = max(control.shape[1] for control in solution.controls)
    figure, axes = plt.subplots(width, 1, figsize=(7, 2.2 * width), sharex=True, squeeze=False)
    colours = agent_colours(len(solution.agent_names))
    step = solution.method == "direct"
    for index, name in enumerate(solution.agent_names):
        control = solution.controls[index]
        for component in range(control.shape[1]):
            ax = axes[component, 0]
            if step:
                edges = np.append(solution.times[:-1], solution.times[-1])
                ax.stairs(control[:, component], edges, color=colours[index], label=name)
            else:
                ax.plot(solution.control_times, control[:, component], color=colours[index], label=name)
            ax.set_ylabel(f"u{component + 1}")
            ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("t")
    if len(solution.agent_names) <= 12:
        axes[0, 0].legend(fontsize=8, ncol=min(len(solution.agent_names), 6))
    return _save(figure, path)


def plot_separations(solution: Solution, path: str | Path | None = None, safety_distance: float | None = None):
    """Distance of every interacting pair against time, with the safety distance.

    Pairs whose safety distances differ (``solution.stats["pair_safety_distances"]``) get their
    own dashed line, in the pair's colour; ``safety_distance`` draws one line for all.
    """
    plt = pyplot()
    figure, ax = plt.subplots(figsize=(7, 3.5))
    index = {name: k for k, name in enumerate(solution.agent_names)}
    pair_distances = dict(solution.stats.get("pair_safety_distances") or {})
    own_lines = safety_distance is None and len({pair_distances.get(label) for label in solution.min_separation}) > 1
    for label in solution.min_separation:
        first, second = (index[name] for name in label.split("-", 1))
        distance = np.linalg.norm(planar_positions(solution, first) - planar_positions(solution, second), axis=1)
        (line,) = ax.plot(solution.times, distance, lw=1.0, label=label if len(solution.min_separation) <= 10 else None)
        if own_lines and pair_distances.get(label):
            ax.axhline(pair_distances[label], color=line.get_color(), ls="--", lw=1)
    d = safety_distance or safety_distance_of(solution)
    if own_lines:
        ax.plot([], [], color="k", ls="--", lw=1, label="each pair's safety distance")
    elif d:
        ax.axhline(d, color="k", ls="--", lw=1, label="safety distance")
    ax.set_xlabel("t")
    ax.set_ylabel("|p_i - p_j|")
    ax.grid(True, alpha=0.3)
    if not solution.min_separation:
        ax.text(0.5, 0.5, "no interacting pairs", transform=ax.transAxes, ha="center", va="center")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    return _save(figure, path)


def plot_diagnostics(solution: Solution, path: str | Path | None = None):
    """Hamiltonian drift and costates of an indirect solution (its evidence, theory §6)."""
    plt = pyplot()
    figure, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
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
    axes[1].set_xlabel("t")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return _save(figure, path)


def plot_solution(solution: Solution, directory: str | Path) -> list[Path]:
    """Write trajectories, controls and separations figures into ``directory``."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for name, function in (
        ("trajectories.png", plot_trajectories),
        ("controls.png", plot_controls),
        ("separations.png", plot_separations),
    ):
        figure = function(solution, directory / name)
        pyplot().close(figure)
        written.append(directory / name)
    return written


def plot_side_by_side(solutions: Sequence[Solution], titles: Sequence[str], path: str | Path | None = None):
    """Several solutions of one scenario next to each other (e.g. two local optima)."""
    plt = pyplot()
    figure, axes = plt.subplots(1, len(solutions), figsize=(5.2 * len(solutions), 5.2), squeeze=False)
    for ax, solution, title in zip(axes[0], solutions, titles, strict=True):
        plot_trajectories(solution, ax=ax, title=title)
    figure.tight_layout()
    return _save(figure, path)
