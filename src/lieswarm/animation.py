"""GIF animations of a :class:`~lieswarm.solution.Solution` (matplotlib + Pillow)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lieswarm.plotting import agent_colours, planar_positions, pyplot, safety_distance_of
from lieswarm.solution import Solution

__all__ = ["animate"]


def animate(solution: Solution, path: str | Path, *, frames: int = 80, fps: int = 20) -> Path:
    """Write an animated GIF of the agents moving along their paths.

    Each agent is drawn as a disc of radius d/2 (so that two discs touch at the safety
    distance) with a heading arrow for SE(2); its path so far trails behind it.
    """
    from matplotlib.animation import FuncAnimation, PillowWriter  # matplotlib is imported on use only

    plt = pyplot()  # Agg unless a non-interactive backend is already chosen

    path = Path(path)
    count = len(solution.agent_names)
    positions = [planar_positions(solution, index) for index in range(count)]
    times = solution.times
    samples = np.linspace(times[0], times[-1], frames)
    colours = agent_colours(count)
    radius = (safety_distance_of(solution) or 0.0) / 2
    figure, ax = plt.subplots(figsize=(5.5, 5.5))
    everything = np.vstack([p[:, :2] for p in positions])
    margin = max(radius, 0.5)
    ax.set_xlim(everything[:, 0].min() - margin, everything[:, 0].max() + margin)
    ax.set_ylim(everything[:, 1].min() - margin, everything[:, 1].max() + margin)
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    trails = [ax.plot([], [], "-", color=colours[i], lw=1.2)[0] for i in range(count)]
    discs = [plt.Circle((0, 0), radius or 0.1, color=colours[i], alpha=0.35) for i in range(count)]
    for disc in discs:
        ax.add_patch(disc)
    arrows = []
    title = ax.set_title("")

    def interpolate(points, t):
        return np.array([np.interp(t, times, points[:, axis]) for axis in range(2)])

    def draw(frame):
        t = samples[frame]
        for arrow in arrows:
            arrow.remove()
        arrows.clear()
        for index in range(count):
            mask = times <= t
            trails[index].set_data(positions[index][mask, 0], positions[index][mask, 1])
            here = interpolate(positions[index], t)
            discs[index].center = (here[0], here[1])
            if solution.group_names[index] == "SE2":
                heading = np.interp(t, times, solution.poses[index][:, 2])
                length = max(radius, 0.2)
                arrows.append(
                    ax.arrow(
                        here[0],
                        here[1],
                        length * np.cos(heading),
                        length * np.sin(heading),
                        head_width=0.3 * length,
                        color=colours[index],
                        length_includes_head=True,
                    )
                )
        title.set_text(f"t = {t:.2f}")
        return [*trails, *discs, *arrows, title]

    animation = FuncAnimation(figure, draw, frames=frames, blit=False)
    animation.save(path, writer=PillowWriter(fps=fps))
    plt.close(figure)
    return path
