"""The animation: one frame every 1/fps seconds of the horizon, of the expected size, moving from
frame to frame, for an SE(2), an SO(3) and an SE(3) result; GIF and MP4; bad input refused."""

from __future__ import annotations

import itertools

import matplotlib
import numpy as np
import PIL.Image as Image
import pytest

from lieswarm import cli
from lieswarm.groups import SE2, SE3, SO3
from lieswarm.solvers import direct

matplotlib.use("Agg")

from lieswarm import animation
from pictures import crossing, run, with_obstacle


@pytest.fixture(scope="module", params=[SE2(), SO3(), SE3()], ids=["SE2", "SO3", "SE3"])
def solved(request):
    problem = crossing(request.param)
    solution = direct.solve(problem, intervals=16)
    assert solution.converged, solution.message
    return solution, with_obstacle(problem)


def frames_of(path) -> list[np.ndarray]:
    with Image.open(path) as image:
        frames = []
        for index in range(image.n_frames):
            image.seek(index)
            frames.append(np.asarray(image.convert("RGB")))
    return frames


def test_frames_follow_the_horizon_and_the_rate():
    assert animation.frame_count(10.0, 20) == 201  # 10 s at 20 fps, both ends included
    assert animation.frame_count(4.0, 2.5) == 11


def test_a_gif_has_its_frames_its_size_and_moves(tmp_path, solved):
    solution, problem = solved
    path = animation.animate(solution, tmp_path / "motion.gif", problem=problem, frames=5)
    with Image.open(path) as image:
        assert image.format == "GIF" and image.n_frames == 5
        assert image.info["duration"] == 1000 / animation.DEFAULT_FPS
        side = round(animation.FRAME_INCHES * animation.FRAME_DPI)
        assert image.size == ((2 * side, side) if solution.group_names[0] == "SE3" else (side, side))
    frames = frames_of(path)
    # Not blank, and the agents (and the clock) move: every frame differs from the one before.
    assert all(len(np.unique(frame.reshape(-1, 3), axis=0)) > 8 for frame in frames)
    assert all(np.any(before != after) for before, after in itertools.pairwise(frames))


def test_an_mp4_has_its_frames(tmp_path):
    import imageio_ffmpeg

    problem = crossing(SE2())
    solution = direct.solve(problem, intervals=16)
    path = animation.animate(solution, tmp_path / "motion.mp4", fps=2.5)
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(path))
    assert frames == animation.frame_count(problem.horizon, 2.5) == 11
    assert seconds == pytest.approx(11 / 2.5)


@pytest.mark.parametrize(
    ("name", "options", "message"),
    [
        ("motion.avi", {}, "out: expected a file ending in .gif or .mp4"),
        ("motion.gif", {"fps": 0}, "fps: expected a number of frames per second > 0"),
        ("motion.gif", {"fps": float("nan")}, "fps: expected a number of frames per second > 0"),
        ("motion.gif", {"frames": 0}, "frames: expected at least 1 frame"),
    ],
)
def test_bad_input_is_refused_before_anything_is_written(tmp_path, name, options, message):
    solution = direct.solve(crossing(SE2()), intervals=8)
    with pytest.raises(ValueError, match=message):
        animation.animate(solution, tmp_path / name, **options)
    assert not list(tmp_path.iterdir())


def test_animate_refuses_bad_input_in_one_line(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    cases = [
        (["animate", str(tmp_path / "missing")], "RESULT_DIR: no such directory"),
        (["animate", str(empty)], "solution.npz: missing"),
        (["animate", str(empty), "--fps", "0"], "argument --fps: expected a number of frames per second > 0"),
        (["animate", str(empty), "--fps", "-3"], "argument --fps: expected a number of frames per second > 0"),
        (["animate", str(empty), "--out", "motion.avi"], "argument --out: expected a file ending in .gif or .mp4"),
    ]
    for arguments, message in cases:
        assert run(arguments) == 2, arguments
        error = capsys.readouterr().err
        assert message in error and error.count("\n") == 1, error
    assert not list(empty.iterdir())
    assert cli.EXIT_INVALID == 2


def test_the_triangle_fits_inside_its_safety_disc():
    # The warehouse: a 12 m scene, discs of d/2 = 0.4 m; the triangle's tip (1.6 sizes ahead) and its
    # back corners (0.8 behind, 0.8 aside: 1.13 sizes out) stay inside the disc.
    size = animation.triangle_size(12.0, 0.4)
    assert 1.6 * size < 0.4 and np.hypot(0.8, 0.8) * size < 0.4
    assert animation.triangle_size(6.0, 5.0) == pytest.approx(0.035 * 6.0)
    assert animation.triangle_size(6.0, None) == pytest.approx(0.035 * 6.0)
