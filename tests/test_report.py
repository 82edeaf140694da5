"""``lieswarm report``: one self-contained page, its interactive view, and bad input refused."""

from __future__ import annotations

import base64
import dataclasses
import html
import io
import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from lieswarm import plotting, report, views
from lieswarm.cli import main
from lieswarm.io import outputs
from lieswarm.model.obstacles import Obstacle
from lieswarm.numerics import equations
from lieswarm.solvers import certificate

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def solved(folder: Path, example: str, *options: str) -> Path:
    """``folder`` holding the result of ``lieswarm solve`` on ``example`` (direct, few intervals)."""
    arguments = ["solve", str(EXAMPLES / f"{example}.toml"), "--method", "direct", "--intervals", "24"]
    assert main([*arguments, *options, "--out", str(folder), "--quiet"]) == 0
    return folder


@pytest.fixture(scope="module")
def unicycles(tmp_path_factory) -> Path:
    # The built-in exploration runs, so that the folder has alternatives.json.
    return solved(tmp_path_factory.mktemp("report") / "unicycles", "three_unicycles")


@pytest.fixture(scope="module")
def page(unicycles) -> str:
    assert main(["report", str(unicycles)]) == 0
    return (unicycles / "report.html").read_text(encoding="utf-8")


def test_the_page_opens_without_network(page):
    # Nothing is fetched: no script, style sheet or image from elsewhere; plotly's code is inline, once.
    assert not re.search(r"<script[^>]*\bsrc=", page)
    assert not re.search(r"<link[^>]*\bhref=", page)
    assert not re.search(r"<img[^>]*\bsrc=\"(?!data:image/png;base64,)", page)
    assert page.count("plotly.js v") == 1 and "Plotly.newPlot" in page


def test_the_page_holds_verdict_costs_separations_alternatives_and_equations(page, unicycles):
    summary = json.loads((unicycles / "summary.json").read_text())
    alternatives = json.loads((unicycles / "alternatives.json").read_text())
    assert alternatives, "the exploration found a single optimum: the alternatives table is not tested"
    assert "direct method: no certificate" in page
    assert f"{summary['cost']:.10g}" in page
    for name, energy in summary["energy"].items():
        assert f"energy ∫C of {name}</td><td>{energy:.10g}" in page
    for label, entry in summary["pair_min_separation"].items():
        assert f"<td>{label}</td><td>{entry['distance']:.6g}</td>" in page
    section = page.split('id="alternatives"')[1].split("<h2")[0]
    assert section.count("<tr>") == 1 + 1 + len(alternatives)  # the header, the chosen optimum, the others
    for entry in alternatives:
        assert f"{entry['cost']:.10g}" in section
    problem = report.load_result(unicycles).problem
    text = equations.render_text(problem)
    assert f"<pre>{html.escape(text)}</pre>" in page


def test_the_static_figures_are_embedded_pictures_that_are_not_blank(page, unicycles):
    images = re.findall(r'<img alt="([^"]+)" src="data:image/png;base64,([^"]+)"', page)
    result = report.load_result(unicycles)
    expected = plotting.applicable_figures(result.solution, result.saved.alternatives)
    assert [caption for caption, _ in images] == expected and "alternatives" in expected
    for _, data in images:
        picture = np.asarray(Image.open(io.BytesIO(base64.b64decode(data))).convert("L"), dtype=float)
        assert min(picture.shape) > 200 and picture.std() > 5


def test_the_interactive_view_moves_the_agents_through_evenly_spread_times(unicycles):
    result = report.load_result(unicycles)
    solution = result.solution
    figure = report.interactive_figure(result)
    frames = figure["frames"]
    assert 2 <= len(frames) <= report.MAX_FRAMES
    times = np.array([float(frame["name"]) for frame in frames])
    assert times[0] == solution.times[0] and times[-1] == pytest.approx(solution.times[-1], rel=1e-4)
    # Each frame is the knot nearest to evenly spread times: off by at most one knot spacing.
    spacing = np.max(np.diff(solution.times))
    assert np.all(np.abs(np.diff(times) - (times[-1] - times[0]) / (len(times) - 1)) <= spacing + 1e-9)
    slider = figure["layout"]["sliders"][0]
    assert [step["args"][0][0] for step in slider["steps"]] == [frame["name"] for frame in frames]
    assert [button["label"] for button in figure["layout"]["updatemenus"][0]["buttons"]] == ["▶ play", "❚❚ pause"]
    for frame in (frames[0], frames[len(frames) // 2], frames[-1]):
        knot = int(np.argmin(np.abs(solution.times - float(frame["name"]))))
        markers = [trace for trace in frame["data"] if trace.get("mode") == "markers"]
        assert len(markers) == len(solution.agent_names)
        assert len(frame["traces"]) == len(frame["data"])
        for index, marker in enumerate(markers):
            x, y, heading = solution.poses[index][knot]
            assert (marker["x"][0], marker["y"][0]) == pytest.approx((x, y), abs=1e-12)
            assert marker["text"][0].startswith(f"<b>{solution.agent_names[index]}</b><br>t = ")
            assert f"theta = {heading:.4g}" in marker["text"][0]
        # Each agent's heading: a narrow triangle from its position towards its angle θ.
        triangles = [trace for trace in frame["data"] if trace.get("meta") == "heading"]
        assert len(triangles) == len(solution.agent_names)
        for index, triangle in enumerate(triangles):
            x, y, heading = solution.poses[index][knot]
            corners = np.column_stack([triangle["x"], triangle["y"]])
            tip, base = corners[0], corners[1:3].mean(axis=0)
            assert np.arctan2(*(tip - base)[::-1]) == pytest.approx(np.angle(np.exp(1j * heading)), abs=1e-9)
            # The tip is the one corner far from the others: the shape points one way only.
            assert np.linalg.norm(tip - base) > 2 * np.linalg.norm(corners[1] - corners[2])
            along = tip - (x, y)
            assert along[0] * np.sin(heading) - along[1] * np.cos(heading) == pytest.approx(0, abs=1e-9)


@pytest.mark.slow
def test_a_failed_solve_is_reported_as_such(tmp_path, capsys):
    arguments = ["solve", str(EXAMPLES / "three_unicycles.toml"), "--method", "direct", "--intervals", "20"]
    assert main([*arguments, "--max-iterations", "2", "--explore", "0", "--out", str(tmp_path), "--quiet"]) == 1
    page = report.render_report(report.load_result(tmp_path))
    assert '<p class="verdict fail">not converged: iteration_limit</p>' in page
    assert "hit the iteration limit" in page


def test_obstacles_are_drawn_where_they_are_and_listed_in_the_scenario(unicycles):
    result = report.load_result(unicycles)
    rock = Obstacle.ball("rock", (0.5, -2.0), 0.4)
    with_rock = dataclasses.replace(result, problem=result.problem.with_obstacles([rock]))
    figure = report.interactive_figure(with_rock)
    (trace,) = [trace for trace in figure["data"] if trace.get("name") == "obstacle rock"]
    outline = np.column_stack([trace["x"], trace["y"]])
    assert np.allclose(np.linalg.norm(outline - [0.5, -2.0], axis=1), 0.4)
    x_range, y_range = figure["layout"]["xaxis"]["range"], figure["layout"]["yaxis"]["range"]
    assert x_range[0] < 0.1 and x_range[1] > 0.9 and y_range[0] < -2.4 < 2.4 < y_range[1]
    section = report.render_report(with_rock).split('id="scenario"')[1]
    assert (
        "<h3>Obstacles</h3>" in section and "<td>rock</td><td>[0.5, -2]</td><td>0.4</td><td>every agent</td>" in section
    )


def test_a_report_written_into_the_result_folder_does_not_stop_a_new_solve_there(unicycles, page):
    assert (unicycles / "report.html").is_file()
    assert outputs.replacement_refusal(unicycles, "three-unicycles") is None


def test_bad_input_exits_2_with_one_line_and_writes_nothing(unicycles, page, tmp_path, capsys):
    broken = shutil.copytree(unicycles, tmp_path / "broken")
    (broken / "solution.npz").write_bytes(b"not a zip file")
    missing = shutil.copytree(unicycles, tmp_path / "missing")
    (missing / "scenario.toml").unlink()
    other = shutil.copytree(unicycles, tmp_path / "other")
    scenario = (other / "scenario.toml").read_text()
    (other / "scenario.toml").write_text(scenario.replace('name = "a3"', 'name = "b3"'))
    folders = (broken, missing, other, unicycles, tmp_path)
    before = {path: sorted(os.listdir(path)) for path in folders}
    cases = [
        (["report", str(tmp_path / "nowhere")], "no such directory"),
        (["report", str(missing)], "scenario.toml: missing"),
        (["report", str(broken)], "solution.npz: cannot read"),
        (["report", str(other)], "has no agent 'a3'"),
        (["report", str(unicycles), "--out", str(tmp_path / "no" / "report.html")], "does not exist"),
        (["report", str(unicycles), "--out", str(tmp_path)], "is a folder"),
    ]
    for arguments, fragment in cases:
        assert main(arguments) == 2, arguments
        error = capsys.readouterr().err
        assert error.count("\n") == 1 and fragment in error, (arguments, error)
        assert "Traceback" not in error
    assert {path: sorted(os.listdir(path)) for path in folders} == before


def test_keep_out_circles_of_two_directions_a_chord_apart_touch():
    chord = 0.5
    first = np.array([1.0, 0.0, 0.0])
    # The unit direction at chord 0.5 from the first, in the x-y plane.
    angle = 2 * np.arcsin(chord / 2)
    second = np.array([np.cos(angle), np.sin(angle), 0.0])
    rings = [views.cap_circle(direction, report.touching_chord(chord), 401) for direction in (first, second)]
    gaps = np.linalg.norm(rings[0][:, None] - rings[1][None], axis=2)
    # Sampled circles: they touch within the spacing of their points (2π/400 of a small circle).
    assert gaps.min() < 1e-3
    assert report.touching_chord(2.0) == pytest.approx(np.sqrt(2))


@pytest.mark.slow
@pytest.mark.parametrize(("example", "kind"), [("three_pointers_so3", "sphere"), ("four_drones_se3", "space")])
def test_so3_moves_on_the_unit_sphere_and_se3_in_space(example, kind, tmp_path):
    folder = solved(tmp_path / "result", example, "--explore", "0")
    result = report.load_result(folder)
    figure = report.interactive_figure(result)
    assert {trace["type"] for trace in figure["data"]} <= {"scatter3d", "surface"}
    scene = figure["layout"]["scene"]
    for frame in figure["frames"]:
        knot = int(np.argmin(np.abs(result.solution.times - float(frame["name"]))))
        markers = [trace for trace in frame["data"] if trace.get("mode") == "markers"]
        for index, marker in enumerate(markers):
            point = np.array([marker["x"][0], marker["y"][0], marker["z"][0]])
            configuration = result.solution.configurations[index][knot]
            expected = configuration[:3, 0] if kind == "sphere" else configuration[:3, 3]
            assert point == pytest.approx(expected, abs=1e-12)
            for axis, value in zip("xyz", point, strict=True):
                low, high = scene[f"{axis}axis"]["range"]
                assert low < value < high
    assert main(["report", str(folder), "--out", str(tmp_path / "page.html")]) == 0
    page = (tmp_path / "page.html").read_text()
    assert page.count("<img ") == len(plotting.applicable_figures(result.solution)) and "scatter3d" in page


def test_a_heading_triangle_turned_by_120_degrees_differs():
    first = report.heading_triangle(np.zeros(2), 0.3, 1.0)
    turned = report.heading_triangle(np.zeros(2), 0.3 + 2 * np.pi / 3, 1.0)
    # An equilateral marker about its centre would map onto itself; this one does not.
    assert not np.allclose(sorted(map(tuple, first[:3].round(9))), sorted(map(tuple, turned[:3].round(9))))
    np.testing.assert_allclose(first[0], [np.cos(0.3), np.sin(0.3)])


def test_the_certificate_table_takes_each_bound_from_the_certificate():
    tolerances = dict(certificate.CERTIFICATE_TOLERANCES)
    rows, classes = report.certificate_rows({"tolerances": tolerances, "failures": ["min_obstacle_margin -1 <= 0"]})
    bounds = {row[0]: row[2] for row in rows}
    for name, tolerance in tolerances.items():
        sign = ">" if name in certificate.LOWER_BOUNDS else "≤"
        assert bounds[name.replace("_", " ")] == f"{sign} {tolerance:g}"
    assert bounds["min obstacle margin"] == "> 0" and bounds["min margin"] == "> 0"
    assert bounds["bvp residual"] == "≤ 1e-06"
    assert [row[3] for row in rows if row[0] == "min obstacle margin"] == ["fails"]
    assert classes.count("fail") == 1


def test_the_alternatives_table_follows_the_terminal_order(page, unicycles):
    alternatives = json.loads((unicycles / "alternatives.json").read_text())
    section = page.split('id="alternatives"')[1].split("<h2")[0]
    # alternatives.json's order is Exploration.optima's (refined by cost, then the coarse ones).
    positions = [
        section.index(f"<td>{rank}</td><td>{entry['cost']:.10g}</td>") for rank, entry in enumerate(alternatives, 2)
    ]
    assert positions == sorted(positions)
    refined = [entry for entry in alternatives if entry.get("refined", True)]
    if len(refined) < len(alternatives):
        assert section.index("not refined: costs on the coarse grid") > section.index(
            f"{refined[-1]['cost']:.10g}" if refined else "reference"
        )
    assert "<th>class against rank 1</th>" in section
