"""Figures: every figure of an SE(2), an SO(3) and an SE(3) result is a whole file of the expected
size with something drawn on it; obstacles, named controls, the certificate and the alternatives
are drawn; ``lieswarm plot`` on a saved result writes what ``solve --plot`` wrote, pixel for pixel."""

from __future__ import annotations

import json
import shutil

import matplotlib
import numpy as np
import PIL.Image as Image
import pytest

from lieswarm import cli
from lieswarm.groups import SE2, SE3, SO3
from lieswarm.io import outputs
from lieswarm.io.scenario import load_scenario
from lieswarm.solvers import direct, indirect

matplotlib.use("Agg")

from lieswarm import animation, plotting
from pictures import crossing, run, with_obstacle

GROUPS = [SE2(), SO3(), SE3()]
IDS = ["SE2", "SO3", "SE3"]


@pytest.fixture(scope="module", params=GROUPS, ids=IDS)
def solved(request):
    problem = crossing(request.param)
    solution = direct.solve(problem, intervals=16)
    assert solution.converged, solution.message
    return solution, with_obstacle(problem)


def pixels(path) -> np.ndarray:
    with Image.open(path) as image:
        return np.asarray(image.convert("RGB"))


def drawn(path) -> bool:
    """More than a blank page: at least 2 % of the pixels differ from the most common colour."""
    values = pixels(path).reshape(-1, 3)
    _, counts = np.unique(values, axis=0, return_counts=True)
    return counts.max() < 0.98 * len(values)


def expected_size(figure) -> tuple[int, int]:
    width, height = figure.get_size_inches() * plotting.DPI
    return round(width), round(height)


@pytest.mark.parametrize("name", ["trajectories", "controls", "separations"])
def test_each_figure_is_a_whole_png_of_its_size_with_something_drawn(tmp_path, solved, name):
    solution, problem = solved
    function = getattr(plotting, f"plot_{name}")
    figure = function(solution, tmp_path / f"{name}.png", problem=problem)
    path = tmp_path / f"{name}.png"
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with Image.open(path) as image:
        assert image.size == expected_size(figure)
    assert drawn(path)
    matplotlib.pyplot.close(figure)


def test_the_trajectories_are_drawn_in_the_groups_own_space(solved):
    solution, problem = solved
    figure = plotting.plot_trajectories(solution, problem=problem)
    projections = [getattr(ax, "name", "") for ax in figure.axes]
    expected = {"SE2": ["rectilinear"], "SO3": ["3d"], "SE3": ["3d", "rectilinear"]}[solution.group_names[0]]
    assert projections == expected
    matplotlib.pyplot.close(figure)


def test_obstacles_are_drawn_where_they_are(solved):
    solution, problem = solved
    figure = plotting.plot_trajectories(solution, problem=problem)
    group = solution.group_names[0]
    if group == "SO3":
        # The cone's rim: points at chord r = 0.3 from the sun's direction, among the 3-D lines.
        rims = [
            np.column_stack(line.get_data_3d()) for line in figure.axes[0].get_lines() if line.get_gid() == "obstacle"
        ]
        # Its front and back halves, each NaN where the other is drawn.
        assert len(rims) == 2
        for rim in rims:
            np.testing.assert_allclose(np.linalg.norm(rim - [0, 0, 1], axis=1)[~np.isnan(rim[:, 0])], 0.3)
    else:
        top = figure.axes[-1]
        circles = [patch for patch in top.patches if patch.get_gid() == "obstacle"]
        assert [(tuple(circle.center), circle.radius) for circle in circles] == [((0.0, 2.0), 0.5)]
    matplotlib.pyplot.close(figure)


def test_controls_are_labelled_by_basis_direction_and_unit(solved):
    solution, problem = solved
    figure = plotting.plot_controls(solution, problem=problem)
    labels = [ax.get_ylabel().replace("\n", " ") for ax in figure.axes]
    expected = {
        "SE2": ["turn rate [rad/s]", "forward speed [length/s]"],
        "SO3": ["roll rate [rad/s]", "pitch rate [rad/s]", "yaw rate [rad/s]"],
        "SE3": ["roll rate [rad/s]", "pitch rate [rad/s]", "yaw rate [rad/s]", "forward speed [length/s]"],
    }[solution.group_names[0]]
    assert labels == expected
    matplotlib.pyplot.close(figure)


def test_separations_draw_pair_distances_and_obstacle_clearances(solved):
    solution, problem = solved
    figure = plotting.plot_separations(solution, problem=problem)
    assert len(figure.axes) == 2
    clearance_lines = [line for line in figure.axes[1].get_lines() if line.get_label().endswith(("@rock", "@sun"))]
    assert sorted(line.get_label().split("@")[0] for line in clearance_lines) == ["a0", "a1"]
    for line, index in zip(clearance_lines, (0, 1), strict=True):
        positions = plotting.positions_of(solution, index)
        obstacle = problem.obstacles[0]
        expected = np.linalg.norm(positions - obstacle.center, axis=1) - obstacle.potential.radius
        np.testing.assert_allclose(line.get_ydata(), expected)
    matplotlib.pyplot.close(figure)


def test_every_agent_keeps_its_colour_in_every_figure(solved):
    solution, problem = solved
    colours = plotting.Scene(solution, problem).colours
    figure = plotting.plot_controls(solution, problem=problem)
    legend = figure.legends[0]
    legend_colours = {
        text.get_text(): handle.get_color() for text, handle in zip(legend.texts, legend.legend_handles, strict=True)
    }
    for name in solution.agent_names:
        assert matplotlib.colors.to_rgba(legend_colours[name]) == colours[name]
    matplotlib.pyplot.close(figure)


def test_separations_draw_each_pairs_own_safety_distance(tmp_path):
    # One line at the largest d would make a pair with a smaller d look like a violation.
    from lieswarm import load_scenario

    scenario = tmp_path / "mixed.toml"
    scenario.write_text(
        'name = "mixed"\ngroup = "SE2"\nhorizon = 6.0\n[formation]\ngraph = "edges"\nsafety_distance = 0.6\n'
        '[[agent]]\nname = "a"\nstart = [-3.0, 0.0, 0.0]\ngoal = [3.0, 0.0, 0.0]\n'
        '[[agent]]\nname = "b"\nstart = [3.0, 0.3, 3.141592653589793]\ngoal = [-3.0, 0.3, 3.141592653589793]\n'
        '[[agent]]\nname = "c"\nstart = [0.0, 3.0, -1.5707963267948966]\ngoal = [0.0, -3.0, -1.5707963267948966]\n'
        '[[edge]]\nagents = ["a", "b"]\nsafety_distance = 1.2\n[[edge]]\nagents = ["b", "c"]\n'
    )
    solution = direct.solve(load_scenario(scenario).problem, intervals=30)
    assert solution.converged, solution.message
    assert solution.stats["pair_safety_distances"] == {"a-b": 1.2, "b-c": 0.6}
    figure = plotting.plot_separations(solution)
    safety = sorted({float(line.get_ydata()[0]) for line in figure.axes[0].get_lines() if line.get_gid() == "safety"})
    assert safety == [0.6, 1.2]
    matplotlib.pyplot.close(figure)


def test_the_alternatives_stand_beside_the_chosen_one_with_their_costs(tmp_path, solved):
    solution, problem = solved
    coarse = direct.solve(crossing(problem.agents[0].group), intervals=8)
    entry = {"cost": coarse.cost, "intervals": 8, "refined": False, "windings": {"a0-a1": 0.5}}
    figure = plotting.plot_alternatives(solution, [(entry, coarse)], tmp_path / "alternatives.png", problem=problem)
    titles = [ax.get_title() for ax in figure.axes]
    assert titles[0] == f"1. J = {solution.cost:.6g}\nchosen (K=16)"
    assert titles[1].startswith(f"2. J = {coarse.cost:.6g}\nK=8, coarse grid\n")
    assert drawn(tmp_path / "alternatives.png")
    matplotlib.pyplot.close(figure)


def test_a_direct_result_has_no_certificate_figure(tmp_path, solved):
    solution, problem = solved
    written = plotting.plot_solution(solution, tmp_path, problem=problem)
    assert [path.name for path in written] == ["trajectories.png", "controls.png", "separations.png"]


@pytest.mark.parametrize("kind", ["pdf", "svg"])
def test_figures_in_other_formats_are_the_same_bytes_twice(tmp_path, kind):
    problem = crossing(SE2())
    solution = direct.solve(problem, intervals=16)
    first = plotting.plot_solution(solution, tmp_path / "one", problem=problem, format=kind)
    second = plotting.plot_solution(solution, tmp_path / "two", problem=problem, format=kind)
    assert [path.suffix for path in first] == [f".{kind}"] * 3
    assert first[0].read_bytes()[:5] == (b"%PDF-" if kind == "pdf" else b"<?xml")
    for one, two in zip(first, second, strict=True):
        assert one.read_bytes() == two.read_bytes()


def test_an_unknown_format_is_refused(tmp_path, solved):
    solution, _ = solved
    with pytest.raises(ValueError, match="format: expected one of png, pdf, svg"):
        plotting.plot_solution(solution, tmp_path, format="jpg")
    assert not list(tmp_path.iterdir())


@pytest.fixture(scope="module")
def certified():
    problem = crossing(SE2())
    solution = indirect.solve(problem, intervals=30)
    assert solution.certified, solution.message
    return solution, problem


@pytest.mark.slow
def test_the_certificate_figure_draws_the_drift_the_residuals_and_the_control_gaps(tmp_path, certified):
    solution, problem = certified
    figure = plotting.plot_certificate(solution, tmp_path / "certificate.png", problem=problem)
    drift, residuals, gaps = figure.axes
    (line,) = drift.get_lines()
    values = np.asarray(solution.stats["hamiltonian"])
    np.testing.assert_array_equal(line.get_ydata(), values - values[0])
    # One residual per interval of the mesh, under the certificate's tolerance.
    dots = residuals.get_lines()[0].get_ydata()
    assert len(dots) == len(solution.times) - 1
    assert np.max(dots) <= solution.certificate.tolerances["bvp_residual"]
    # Both agents against the direct solves on K and 2K: four lines, the 2K ones closer.
    lines = gaps.get_lines()
    assert len(lines) == 4
    assert np.median(lines[2].get_ydata()) < np.median(lines[0].get_ydata())
    assert drawn(tmp_path / "certificate.png")
    matplotlib.pyplot.close(figure)


@pytest.mark.slow
def test_the_diagnostics_plot_the_hamiltonian_over_the_horizon(tmp_path, certified):
    solution, problem = certified
    figure = plotting.plot_diagnostics(solution, tmp_path / "diagnostics.png")
    times = figure.axes[0].get_lines()[0].get_xdata()
    assert times[0] == 0.0 and times[-1] == pytest.approx(problem.horizon)
    matplotlib.pyplot.close(figure)


SCENARIOS = {
    "SE2": (
        'name = "pair-se2"\ngroup = "SE2"\nhorizon = 4.0\n[formation]\nsafety_distance = 1.0\n'
        '[[agent]]\nname = "a"\nstart = [-2.0, 0.2, 0.0]\ngoal = [2.0, 0.2, 0.0]\n'
        '[[agent]]\nname = "b"\nstart = [2.0, -0.2, 3.141592653589793]\ngoal = [-2.0, -0.2, 3.141592653589793]\n'
    ),
    "SO3": (
        'name = "pair-so3"\ngroup = "SO3"\nhorizon = 4.0\n[formation]\nsafety_distance = 0.4\n'
        '[[agent]]\nname = "a"\nstart = [1.0, 0.0, 0.0, 0.0]\ngoal = [0.8253356149096783, 0.0, 0.0, 0.5646424733950354]\n'
        '[[agent]]\nname = "b"\nstart = [0.8253356149096783, 0.0, 0.0, 0.5646424733950354]\ngoal = [1.0, 0.0, 0.0, 0.0]\n'
    ),
    "SE3": (
        'name = "pair-se3"\ngroup = "SE3"\nhorizon = 4.0\n[formation]\nsafety_distance = 1.0\n'
        '[[agent]]\nname = "a"\nstart = [-2.0, 0.2, 0.1, 1.0, 0.0, 0.0, 0.0]\ngoal = [2.0, 0.2, -0.1, 1.0, 0.0, 0.0, 0.0]\n'
        '[[agent]]\nname = "b"\nstart = [2.0, -0.2, 0.0, 0.0, 0.0, 0.0, 1.0]\ngoal = [-2.0, -0.2, 0.0, 0.0, 0.0, 0.0, 1.0]\n'
    ),
}
SAVED = ("solution.npz", "scenario.toml", "summary.json", "alternatives.json", "alternatives.npz")


def solve_with_pictures(tmp_path, group: str, scenario_text: str):
    """``lieswarm solve --plot --animate`` of a two-agent scenario (indirect, with its exploration)."""
    scenario = tmp_path / f"{group}.toml"
    scenario.write_text(scenario_text + '[solver]\nmethod = "indirect"\nintervals = 30\n')
    out = tmp_path / f"solved-{group}"
    code = cli.main(["solve", str(scenario), "--out", str(out), "--quiet", "--plot", "--animate"])
    assert code == 0
    return out


@pytest.mark.slow
@pytest.mark.parametrize("group", IDS)
def test_plot_on_a_saved_result_writes_what_solve_plot_wrote(tmp_path, group, capsys):
    solved_folder = solve_with_pictures(tmp_path, group, SCENARIOS[group])
    figures = sorted(path.name for path in solved_folder.glob("*.png"))
    # The exploration of the SE(3) pair finds one class only (its mirror image is the same cost).
    others = json.loads((solved_folder / "alternatives.json").read_text())
    assert bool(others) == (group != "SE3")
    expected = [name for name in outputs.FIGURES if name != "alternatives" or others]
    assert figures == sorted(f"{name}.png" for name in expected)
    saved = tmp_path / "saved"
    saved.mkdir()
    for name in SAVED:
        shutil.copy(solved_folder / name, saved / name)
    capsys.readouterr()
    assert cli.main(["plot", str(saved)]) == 0
    assert capsys.readouterr().out.startswith(f"wrote {saved}/trajectories.png, controls.png")
    for name in figures:
        assert drawn(saved / name), name
        np.testing.assert_array_equal(pixels(saved / name), pixels(solved_folder / name), err_msg=name)
    # The animation too: T = 4 s at the default 20 frames per second, frame for frame.
    assert cli.main(["animate", str(saved)]) == 0
    with Image.open(saved / "animation.gif") as again, Image.open(solved_folder / "animation.gif") as first:
        assert again.n_frames == first.n_frames == animation.frame_count(4.0, animation.DEFAULT_FPS) == 81
        for frame in (0, 40, 80):
            again.seek(frame)
            first.seek(frame)
            np.testing.assert_array_equal(np.asarray(again.convert("RGB")), np.asarray(first.convert("RGB")))


def test_plot_refuses_a_folder_it_cannot_read_in_one_line(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    cases = [
        (["plot", str(tmp_path / "missing")], "RESULT_DIR: no such directory"),
        (["plot", str(empty)], "solution.npz: missing"),
        (["plot", str(empty), "--format", "jpg"], "argument --format: invalid choice: 'jpg'"),
    ]
    for arguments, message in cases:
        assert run(arguments) == 2, arguments
        error = capsys.readouterr().err
        assert message in error and error.count("\n") == 1, error
    assert not list(empty.iterdir())
    assert not (tmp_path / "missing").exists()


@pytest.mark.parametrize("group", [SE2(), SE3()], ids=["SE2", "SE3"])
def test_the_closest_pairs_discs_are_drawn_at_one_instant(group):
    # SE(2) and SE(3) draw discs in the plane (the top view); the sphere draws caps as lines.
    problem = crossing(group)
    solution = direct.solve(problem, intervals=16)
    assert solution.converged, solution.message
    problem = with_obstacle(problem)
    scene = plotting.Scene(solution, problem)
    label, first, second, knot, distance = scene.closest_pair()
    figure = plotting.plot_trajectories(solution, problem=problem)
    discs = [patch for patch in figure.axes[-1].patches if patch.get_gid() == "disc"]
    # Both agents' positions at the same knot, d/2 each: the discs touch exactly when the pair is at d.
    expected = [scene.positions[index][knot, :2] for index in (first, second)]
    np.testing.assert_allclose([disc.center for disc in discs], expected, atol=1e-12)
    assert [disc.radius for disc in discs] == [distance / 2] * 2
    assert label in figure.axes[-1].get_title() and f"t = {solution.times[knot]:.3g} s" in figure.axes[-1].get_title()
    matplotlib.pyplot.close(figure)


def test_a_start_under_a_goal_stays_visible():
    # A hollow start circle larger than the filled goal square: the square fits inside the ring.
    assert plotting.START_MARK["mfc"] == "none" and plotting.START_MARK["ms"] > 1.5 * plotting.GOAL_MARK["ms"]


def test_a_big_team_names_only_its_closest_pairs_and_the_safety_line_has_its_own_style(tmp_path):
    scenario = tmp_path / "six.toml"
    agents = "".join(
        f'[[agent]]\nname = "a{k}"\nstart = [{np.cos(2 * np.pi * k / 6) * 3:.4f}, {np.sin(2 * np.pi * k / 6) * 3:.4f}, 0.0]\n'
        f"goal = [{-np.cos(2 * np.pi * k / 6) * 3:.4f}, {-np.sin(2 * np.pi * k / 6) * 3:.4f}, 0.0]\n"
        for k in range(6)
    )
    scenario.write_text('name = "six"\ngroup = "SE2"\nhorizon = 6.0\n[formation]\nsafety_distance = 0.5\n' + agents)
    solution = direct.solve(load_scenario(scenario).problem, intervals=12)
    figure = plotting.plot_separations(solution)
    texts = [text.get_text() for text in figure.legends[0].texts]
    pairs = len(solution.min_separation)
    assert pairs == 15 and f"{pairs - plotting.NAMED_CURVES} other pairs" in texts and "safety distance d" in texts
    named = texts[: plotting.NAMED_CURVES]
    closest = {label: entry["distance"] for label, entry in solution.min_separation.items()}
    # The named pairs are the closest (the knots' minima: within 1e-6 of the recorded minima, the
    # ties of this symmetric swap aside).
    assert max(closest[label] for label in named) <= min(v for k, v in closest.items() if k not in named) + 1e-6
    (safety,) = [line for line in figure.axes[0].get_lines() if line.get_gid() == "safety"]
    others = [line for line in figure.axes[0].get_lines() if line.get_gid() != "safety"]
    assert all(
        (line.get_color(), line.get_linestyle()) != (safety.get_color(), safety.get_linestyle()) for line in others
    )
    matplotlib.pyplot.close(figure)


def test_titles_say_certified_when_the_certificate_passed(solved):
    solution, _ = solved
    assert plotting.verdict_word(solution) == solution.status.value
    certified = type("Certified", (), {"certified": True, "status": solution.status})()
    assert plotting.verdict_word(certified) == "certified"
