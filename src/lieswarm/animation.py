"""Animations of a :class:`~lieswarm.solution.Solution`: GIF through Pillow, MP4 through imageio-ffmpeg.

The agents move as oriented shapes (a triangle along the heading in the plane; body axes in 3-D
and on the sphere), with their trails, their safety discs (radius d/2: two discs touch at the
safety distance; on the sphere, the caps of half the keep-out angle), the obstacles and a clock.
One frame every ``1/fps`` seconds of the horizon. The artists are made once and moved from frame
to frame; each frame is rendered by the Agg canvas and handed to the writer as pixels.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lieswarm.io.outputs import ANIMATION_FORMATS
from lieswarm.model.problem import FormationProblem
from lieswarm.solution import Solution
from lieswarm.views import Scene, cap_circle, draw_plane, draw_space, draw_sphere, pyplot, style

__all__ = ["DEFAULT_FPS", "FRAME_DPI", "FRAME_INCHES", "animate", "frame_count", "frame_times", "triangle_size"]

#: Frames per second unless asked otherwise (``--fps``).
DEFAULT_FPS = 20
#: The side of one view of a frame (inches) and its pixels per inch: 480 pixels, a multiple of
#: 16 as the MP4 encoder's blocks want.
FRAME_INCHES = 4.8
FRAME_DPI = 100
#: The trail behind each agent: this fraction of the horizon.
TRAIL = 1.0


def frame_count(horizon: float, fps: float) -> int:
    """Frames of an animation of ``horizon`` seconds at ``fps``: one every ``1/fps`` s, both ends included."""
    return max(round(horizon * fps), 1) + 1


def frame_times(solution: Solution, fps: float) -> np.ndarray:
    """The times ``(F,)`` of the frames, from the first knot to the last."""
    start, end = float(solution.times[0]), float(solution.times[-1])
    return np.linspace(start, end, frame_count(end - start, fps))


def _interpolated(solution: Solution, index: int, times: np.ndarray) -> np.ndarray:
    """Agent ``index``'s configurations ``(F, N, N)`` at ``times``, entry by entry between knots
    (the rotation part re-orthonormalised, so that the body axes stay unit and square)."""
    matrices = solution.configurations[index]
    flat = matrices.reshape(len(matrices), -1)
    values = np.column_stack([np.interp(times, solution.times, column) for column in flat.T])
    values = values.reshape(len(times), *matrices.shape[1:])
    if solution.group_names[index] in ("SO3", "SE3"):
        u, _, vt = np.linalg.svd(values[:, :3, :3])
        values[:, :3, :3] = u @ vt
    return values


def animate(
    solution: Solution,
    path: str | Path,
    *,
    problem: FormationProblem | None = None,
    fps: float = DEFAULT_FPS,
    frames: int | None = None,
) -> Path:
    """Write an animation of the agents moving along their paths to ``path`` (``.gif`` or ``.mp4``).

    Parameters
    ----------
    solution
        The motion.
    path
        The file; its suffix picks the format (:data:`~lieswarm.io.outputs.ANIMATION_FORMATS`).
    problem
        Its problem (draws the obstacles), or None.
    fps
        Frames per second (> 0); the animation lasts the horizon T.
    frames
        The number of frames, spread over the horizon; default :func:`frame_count` of T and ``fps``.

    Raises
    ------
    ValueError
        A suffix other than ``.gif`` and ``.mp4``, or ``fps`` or ``frames`` not positive.
    """
    path = Path(path)
    kind = path.suffix.lstrip(".").lower()
    if kind not in ANIMATION_FORMATS:
        raise ValueError(f"out: expected a file ending in .gif or .mp4, got {path.name!r}")
    if not (fps > 0 and np.isfinite(fps)):
        raise ValueError(f"fps: expected a number of frames per second > 0, got {fps!r}")
    if frames is not None and frames < 1:
        raise ValueError(f"frames: expected at least 1 frame, got {frames!r}")
    times = frame_times(solution, fps) if frames is None else np.linspace(solution.times[0], solution.times[-1], frames)
    plt = pyplot()
    with style():
        figure, movers, clock = _stage(Scene(solution, problem), times)
        try:
            pixels = (_render(figure, movers, clock, times, frame) for frame in range(len(times)))
            (_write_gif if kind == "gif" else _write_mp4)(pixels, path, fps)
        finally:
            plt.close(figure)
    return path


def _render(figure, movers, clock, times: np.ndarray, frame: int) -> np.ndarray:
    """One frame's pixels ``(H, W, 3)``: the still background, then the moving artists over it."""
    canvas = figure.canvas
    if not hasattr(figure, "lieswarm_background"):
        canvas.draw()  # everything not animated, once
        figure.lieswarm_background = canvas.copy_from_bbox(figure.bbox)
    canvas.restore_region(figure.lieswarm_background)
    for mover in movers:
        for artist in mover(frame):
            artist.axes.draw_artist(artist)
    digits = 2 if len(times) < 2 else max(2, int(np.ceil(-np.log10(max(times[1] - times[0], 1e-9)))))
    clock.set_text(f"t = {times[frame]:.{digits}f} s of {times[-1]:g} s")
    figure.draw_artist(clock)
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def _write_gif(pixels, path: Path, fps: float) -> None:
    from PIL import Image  # Pillow is imported on use only, with matplotlib

    images = []
    for frame in pixels:
        image = Image.fromarray(frame)
        if not images:
            # One palette for every frame, from the first (it holds every agent's colour): the
            # sphere's shading keeps its gradient, and mapping to a given palette is fast.
            palette = image.quantize(colors=255, method=Image.Quantize.MEDIANCUT)
        images.append(image.quantize(palette=palette, dither=Image.Dither.NONE))
    # GIF stores each frame's duration in hundredths of a second.
    images[0].save(
        path, save_all=True, append_images=images[1:], duration=max(round(1000 / fps), 10), loop=0, optimize=False
    )


def _write_mp4(pixels, path: Path, fps: float) -> None:
    import imageio_ffmpeg  # imported on use only: its ffmpeg binary is needed for MP4 alone

    writer = None
    try:
        for frame in pixels:
            if writer is None:
                height, width = frame.shape[:2]
                writer = imageio_ffmpeg.write_frames(
                    str(path), (width, height), fps=fps, codec="libx264", pix_fmt_out="yuv420p", quality=7
                )
                writer.send(None)
            writer.send(np.ascontiguousarray(frame).tobytes())
    finally:
        if writer is not None:
            writer.close()


def _stage(scene: Scene, times: np.ndarray):
    """The figure of the animation, its movers (``frame -> artists``, each moving its own artists and returning them)
    and the clock's text."""
    plt = pyplot()
    side = FRAME_INCHES
    if scene.kind == "space":
        figure = plt.figure(figsize=(2 * side, side), dpi=FRAME_DPI, layout="constrained")
        views = [figure.add_subplot(1, 2, 1, projection="3d"), figure.add_subplot(1, 2, 2)]
    elif scene.kind == "sphere":
        figure = plt.figure(figsize=(side, side), dpi=FRAME_DPI, layout="constrained")
        views = [figure.add_subplot(projection="3d")]
    else:
        figure = plt.figure(figsize=(side, side), dpi=FRAME_DPI, layout="constrained")
        views = [figure.add_subplot()]
    solution = scene.solution
    matrices = [_interpolated(solution, index, times) for index in range(len(solution.agent_names))]
    movers = []
    if scene.kind == "space":
        movers += _space_movers(views[0], scene, matrices, times)
        movers += _plane_movers(views[1], scene, matrices, times)
    elif scene.kind == "sphere":
        movers += _sphere_movers(views[0], scene, matrices, times)
    else:
        movers += _plane_movers(views[0], scene, matrices, times)
    clock = figure.suptitle("t = 0.00 s", fontsize=9)
    # The layout is fixed before the first frame: it must not move while the agents do.
    figure.canvas.draw()
    figure.set_layout_engine("none")
    clock.set_animated(True)
    return figure, movers, clock


def triangle_size(extent: float, radius: float | None) -> float:
    """The scale of an agent's triangle (tip 1.6, back 0.8 of it from the agent, half-width 0.8):
    3.5 % of the scene's ``extent``, but no more than fits inside the agent's safety disc of
    ``radius`` d/2 (tip at 0.72 of it), so that the disc shows around the triangle."""
    size = 0.035 * extent
    return size if radius is None else min(size, 0.45 * radius)


def _trail_start(times: np.ndarray, frame: int) -> int:
    return int(np.searchsorted(times, times[frame] - TRAIL * (times[-1] - times[0])))


def _plane_movers(ax, scene: Scene, matrices, times):
    """The plane view: the static paths faint, then per agent its trail, safety disc and triangle."""
    plt = pyplot()
    faint = Scene(scene.solution, scene.problem)
    faint.colours = {name: (*colour[:3], 0.25) for name, colour in scene.colours.items()}
    draw_plane(ax, faint, headings=False, discs=False)
    ax.autoscale_view()
    low, high = ax.get_xlim(), ax.get_ylim()
    margin = max((scene.closest_approach(index) or (0, 0.0))[1] for index in range(len(scene.positions))) / 2
    ax.set_xlim(low[0] - margin, low[1] + margin)
    ax.set_ylim(high[0] - margin, high[1] + margin)
    ax.set_aspect("equal", adjustable="box")
    extent = np.ptp(np.vstack([p[:, :2] for p in scene.positions]), axis=0).max() or 1.0
    movers = []
    for index, name in enumerate(scene.solution.agent_names):
        colour = scene.colour(name)
        frames = matrices[index]
        size_n = frames.shape[1]
        points = frames[:, :2, size_n - 1]
        forward = frames[:, :2, 0]
        norms = np.linalg.norm(forward, axis=1, keepdims=True)
        forward = np.where(norms > 1e-9, forward / np.maximum(norms, 1e-12), [1.0, 0.0])
        (trail,) = ax.plot([], [], "-", color=colour, lw=1.6, animated=True)
        closest = scene.closest_approach(index)
        radius = closest[1] / 2 if closest else None
        size = triangle_size(extent, radius)
        disc = plt.Circle((0, 0), radius or size, color=colour, alpha=0.25 if radius else 0.0, lw=0, animated=True)
        ax.add_patch(disc)
        triangle = plt.Polygon(np.zeros((3, 2)), closed=True, color=colour, animated=True)
        ax.add_patch(triangle)

        def move(frame, points=points, forward=forward, trail=trail, disc=disc, triangle=triangle, size=size):
            start = _trail_start(times, frame)
            trail.set_data(points[start : frame + 1, 0], points[start : frame + 1, 1])
            disc.center = tuple(points[frame])
            ahead = forward[frame]
            side = np.array([-ahead[1], ahead[0]])
            tip = points[frame] + 1.6 * size * ahead
            back = points[frame] - 0.8 * size * ahead
            triangle.set_xy(np.array([tip, back + 0.8 * size * side, back - 0.8 * size * side]))
            return disc, trail, triangle

        movers.append(move)
    return movers


def _space_movers(ax, scene: Scene, matrices, times):
    """The 3-D view: faint paths, then per agent its trail and its body axes (x long)."""
    faint = Scene(scene.solution, scene.problem)
    faint.colours = {name: (*colour[:3], 0.2) for name, colour in scene.colours.items()}
    draw_space(ax, faint, frames=False)
    size = np.ptp(np.vstack(scene.positions), axis=0).max() or 1.0
    movers = []
    for index, name in enumerate(scene.solution.agent_names):
        colour = scene.colour(name)
        frames = matrices[index]
        points = frames[:, :3, 3]
        (trail,) = ax.plot([], [], [], "-", color=colour, lw=1.6, animated=True)
        axes = [ax.plot([], [], [], "-", color=colour, lw=width, animated=True)[0] for width in (2.4, 1.2, 1.2)]

        def move(frame, points=points, frames=frames, trail=trail, axes=axes):
            start = _trail_start(times, frame)
            trail.set_data_3d(*points[start : frame + 1].T)
            for axis, line in enumerate(axes):
                length = (0.12 if axis == 0 else 0.06) * size
                line.set_data_3d(*np.stack([points[frame], points[frame] + length * frames[frame, :3, axis]]).T)
            return trail, *axes

        movers.append(move)
    return movers


def _sphere_movers(ax, scene: Scene, matrices, times):
    """The sphere: faint paths, then per agent its trail, pointing dot, body y and z axes (tangent
    at the pointing direction) and its keep-out cap."""
    faint = Scene(scene.solution, scene.problem)
    faint.colours = {name: (*colour[:3], 0.25) for name, colour in scene.colours.items()}
    draw_sphere(ax, faint, discs=False)
    movers = []
    for index, name in enumerate(scene.solution.agent_names):
        colour = scene.colour(name)
        frames = matrices[index]
        points = frames[:, :, 0]
        (trail,) = ax.plot([], [], [], "-", color=colour, lw=1.8, animated=True)
        (dot,) = ax.plot([], [], [], "o", color=colour, ms=5, animated=True)
        axes = [ax.plot([], [], [], "-", color=colour, lw=1.2, animated=True)[0] for _ in range(2)]
        closest = scene.closest_approach(index)
        half = 2.0 * np.sin(np.arcsin(closest[1] / 2.0) / 2.0) if closest else None
        (cap,) = ax.plot([], [], [], "-", color=colour, lw=0.9, animated=True)

        def move(frame, points=points, frames=frames, trail=trail, dot=dot, axes=axes, cap=cap, half=half):
            start = _trail_start(times, frame)
            trail.set_data_3d(*points[start : frame + 1].T)
            dot.set_data_3d(*points[frame : frame + 1].T)
            for axis, line in enumerate(axes, 1):
                line.set_data_3d(*np.stack([points[frame], points[frame] + 0.18 * frames[frame, :, axis]]).T)
            if half is not None:
                cap.set_data_3d(*cap_circle(points[frame], half).T)
            return trail, cap, *axes, dot

        movers.append(move)
    return movers
