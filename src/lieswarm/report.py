"""``lieswarm report``: one self-contained HTML page of a saved result.

The page needs no network to open: plotly's JavaScript is embedded once, the static figures are
PNG data URIs. It shows the scenario, the verdict and certificate table, cost, energies and
separations, the alternatives the exploration found, the reduced equations, the static figures
and an interactive view of the motion (a time slider and a play button; 3-D for SE(3), on the
unit sphere for SO(3); hovering shows agent, time and pose). plotly is imported on first use.
"""

from __future__ import annotations

import base64
import contextlib
import html
import json
import os
import re
import string
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from lieswarm import plotting, views
from lieswarm.groups import GROUPS
from lieswarm.io import outputs
from lieswarm.io.scenario import Scenario
from lieswarm.model.problem import FormationProblem
from lieswarm.numerics import equations
from lieswarm.numerics.windings import class_difference
from lieswarm.solution import Solution
from lieswarm.solvers.certificate import LOWER_BOUNDS
from lieswarm.solvers.prioritized import restricted_problem

__all__ = [
    "MAX_FRAMES",
    "ReportError",
    "ReportInput",
    "certificate_rows",
    "heading_triangle",
    "interactive_figure",
    "load_result",
    "render_report",
    "static_figures",
    "touching_chord",
    "write_report",
]

#: Frames of the interactive view at most: a smooth slider, and a page of a few MB.
MAX_FRAMES = 121
#: Body axes drawn for SE(3), as a fraction of the scene's size.
AXIS_FRACTION = 0.12
#: Points on a drawn circle (safety discs, obstacles, keep-out circles on the sphere).
CIRCLE_POINTS = 48


class ReportError(ValueError):
    """A result folder that cannot be reported on, or a report that cannot be written (one line)."""


@dataclass
class ReportInput:
    """What the report shows: a result folder written by ``lieswarm solve``, read back.

    Parameters
    ----------
    saved
        The folder as :func:`lieswarm.io.outputs.load_result` reads it (for the figures).
    problem
        The scenario's problem, restricted to the agents the solution holds (a failed
        prioritized plan holds the agents planned up to the failure only).
    alternatives
        ``alternatives.json``: the other optima the exploration found; empty without it.
    """

    saved: outputs.ReportInput
    problem: FormationProblem
    alternatives: list[dict[str, Any]] = field(default_factory=list)

    @property
    def solution(self) -> Solution:
        return self.saved.solution

    @property
    def scenario(self) -> Scenario:
        return self.saved.scenario

    @property
    def summary(self) -> dict[str, Any]:
        return self.saved.summary


def load_result(directory: str | Path) -> ReportInput:
    """Read the result folder ``directory``.

    Raises
    ------
    ReportError
        A missing folder or file, an unreadable one, or a scenario that does not name the
        solution's agents.
    ScenarioError
        An invalid ``scenario.toml``.
    """
    try:
        saved = outputs.load_result(directory)
    except outputs.ResultError as error:
        raise ReportError(str(error)) from None
    path = saved.directory / "alternatives.json"
    alternatives = []
    if path.is_file():
        try:
            alternatives = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as error:
            raise ReportError(f"{path}: cannot read: {error}") from None
        if not isinstance(alternatives, list) or not all(isinstance(entry, dict) for entry in alternatives):
            raise ReportError(f"{path}: expected a list of optima")
    names = saved.scenario.problem.names
    missing = [name for name in saved.solution.agent_names if name not in names]
    if missing:
        raise ReportError(f"{saved.directory / 'scenario.toml'}: has no agent {missing[0]!r}, which solution.npz holds")
    problem = saved.scenario.problem
    if list(saved.solution.agent_names) != list(names):
        problem = restricted_problem(problem, [names.index(name) for name in saved.solution.agent_names])
    return ReportInput(saved, problem, alternatives)


def static_figures(result: ReportInput) -> list[tuple[str, bytes]]:
    """The static figures of ``result`` (those ``lieswarm plot`` writes), each its name and PNG bytes."""
    with tempfile.TemporaryDirectory(prefix="lieswarm-report-") as folder:
        paths = plotting.plot_result(result.saved, folder, "png")
        return [(path.stem, path.read_bytes()) for path in paths]


def _frame_indices(times: np.ndarray) -> np.ndarray:
    """At most :data:`MAX_FRAMES` knot indices, the nearest knots to evenly spread times (an
    indirect solution's mesh is finer where the motion bends), the first and last included."""
    samples = np.linspace(times[0], times[-1], min(len(times), MAX_FRAMES))
    nearest = np.clip(np.searchsorted(times, samples), 1, len(times) - 1)
    nearest -= samples - times[nearest - 1] < times[nearest] - samples
    return np.unique(nearest)


def _colour(rgba: Sequence[float], alpha: float = 1.0) -> str:
    red, green, blue = (round(255 * float(value)) for value in rgba[:3])
    return f"rgba({red},{green},{blue},{alpha:g})"


def _hover_text(solution: Solution, index: int) -> list[str]:
    """One hover line per knot: agent, time and pose (the group's pose coordinates)."""
    group = GROUPS.get(solution.group_names[index])
    poses = solution.poses[index]
    labels = group.pose_labels if group is not None else [f"q{i}" for i in range(poses.shape[1])]
    name = html.escape(solution.agent_names[index])
    return [
        f"<b>{name}</b><br>t = {time:.3f}<br>"
        + "<br>".join(f"{label} = {value:.4g}" for label, value in zip(labels, pose, strict=False))
        for time, pose in zip(solution.times, poses, strict=True)
    ]


def _circle(center: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    angles = np.linspace(0, 2 * np.pi, CIRCLE_POINTS)
    return center[0] + radius * np.cos(angles), center[1] + radius * np.sin(angles)


def touching_chord(chord: float) -> float:
    """The chord of half the angle that ``chord`` subtends at the sphere's centre: two circles of
    it around two directions touch when the directions are ``chord`` apart."""
    return 2 * float(np.sin(np.arcsin(min(chord / 2, 1.0)) / 2))


def _kind(solution: Solution) -> str:
    """``plane`` (SE(2), and 2-D custom positions), ``space`` (SE(3)) or ``sphere`` (SO(3))."""
    if set(solution.group_names) == {"SO3"}:
        return "sphere"
    dimension = max(views.positions_of(solution, index).shape[1] for index in range(len(solution.agent_names)))
    return "space" if dimension >= 3 else "plane"


@dataclass(frozen=True)
class _View:
    """What every trace of the interactive view shares."""

    solution: Solution
    kind: str
    colours: list
    #: The safety distance d (None without barriers): SE(2) agents carry discs of radius d/2,
    #: SO(3) directions keep-out circles of half the angle a chord d subtends, so that two touch at d.
    safety: float | None
    #: The length of the drawn body axes.
    scale: float
    #: Per agent, the hover text at every knot (:func:`_hover_text`).
    hover: list[list[str]]


def _obstacle_traces(problem: FormationProblem, kind: str) -> list:
    """The obstacles with a centre: discs (SE(2)), balls (SE(3)), keep-out circles on the sphere (SO(3))."""
    traces = []
    for obstacle in problem.obstacles:
        center = obstacle.center
        if center is None:
            continue
        radius = float(obstacle.potential.radius)
        style = {"name": f"obstacle {html.escape(obstacle.name)}", "hoverinfo": "name", "showlegend": False}
        if kind == "plane":
            x, y = _circle(center, radius)
            traces.append(_trace("scatter", x=x, y=y, fill="toself", mode="lines", line={"color": "grey"}, **style))
        elif kind == "space":
            u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 24), np.linspace(0, np.pi, 12))
            traces.append(
                _trace(
                    "surface",
                    x=center[0] + radius * np.cos(u) * np.sin(v),
                    y=center[1] + radius * np.sin(u) * np.sin(v),
                    z=center[2] + radius * np.cos(v),
                    colorscale=[[0, "grey"], [1, "grey"]],
                    showscale=False,
                    opacity=0.4,
                    **style,
                )
            )
        else:
            ring = views.cap_circle(center, radius, CIRCLE_POINTS)
            line = {"color": "grey", "width": 6}
            traces.append(
                _trace("scatter3d", x=ring[:, 0], y=ring[:, 1], z=ring[:, 2], mode="lines", line=line, **style)
            )
    return traces


def _path_trace(view: _View, index: int):
    """Agent ``index``'s whole path, faint, hovering agent, time and pose at every knot."""
    points = views.positions_of(view.solution, index)
    style = {
        "mode": "lines",
        "name": html.escape(view.solution.agent_names[index]),
        "legendgroup": str(index),
        "line": {"color": _colour(view.colours[index], 0.6), "width": 3},
        "text": view.hover[index],
        "hovertemplate": "%{text}<extra></extra>",
    }
    if view.kind == "plane":
        return _trace("scatter", x=points[:, 0], y=points[:, 1], **style)
    return _trace("scatter3d", x=points[:, 0], y=points[:, 1], z=points[:, 2], **style)


def _segments(starts: np.ndarray, ends: np.ndarray) -> tuple[list, list, list]:
    """Line segments from each row of ``starts`` to the same row of ``ends``, as one trace's
    coordinates (segments apart, separated by gaps)."""
    coordinates: tuple[list, list, list] = ([], [], [])
    for start, end in zip(starts, ends, strict=True):
        for axis, values in enumerate(coordinates):
            values.extend([float(start[axis]), float(end[axis]), None])
    return coordinates


def _moving_traces(view: _View, index: int, knot: int) -> list:
    """Agent ``index`` at ``knot``: its marker (hovering agent, time and pose) and its safety
    disc (SE(2)), body axes (SE(3)) or keep-out circle and body y-axis (SO(3))."""
    solution = view.solution
    point = views.positions_of(solution, index)[knot]
    colour = _colour(view.colours[index])
    style = {
        "name": html.escape(solution.agent_names[index]),
        "legendgroup": str(index),
        "showlegend": False,
        "text": [view.hover[index][knot]],
        "hovertemplate": "%{text}<extra></extra>",
    }
    outline = {"color": colour, "width": 2 if view.kind == "plane" else 5}
    if view.kind == "plane":
        marker = {"size": 7, "color": colour, "symbol": "circle"}
        traces = [_trace("scatter", x=[point[0]], y=[point[1]], mode="markers", marker=marker, **style)]
        if view.safety:
            x, y = _circle(point, view.safety / 2)
            traces.append(
                _trace(
                    "scatter", x=x, y=y, mode="lines", fill="toself", line=outline, hoverinfo="skip", **_quiet(style)
                )
            )
        # Over the disc, so that the disc's fill does not veil it.
        if solution.group_names[index] == "SE2":
            corners = heading_triangle(point[:2], solution.poses[index][knot, 2], _heading_length(view))
            traces.append(
                _trace(
                    "scatter",
                    x=corners[:, 0],
                    y=corners[:, 1],
                    mode="lines",
                    fill="toself",
                    fillcolor=colour,
                    line={"color": colour, "width": 1},
                    hoverinfo="skip",
                    meta="heading",
                    **_quiet(style),
                )
            )
        return traces
    rotation = solution.configurations[index][knot][:3, :3]
    marker = _trace(
        "scatter3d",
        x=[point[0]],
        y=[point[1]],
        z=[point[2]],
        mode="markers",
        marker={"size": 6, "color": colour},
        **style,
    )
    if view.kind == "space":
        x, y, z = _segments(np.repeat(point[None], 3, axis=0), point[None] + view.scale * rotation.T)
    else:
        ring = views.cap_circle(point, touching_chord(view.safety), CIRCLE_POINTS) if view.safety else np.empty((0, 3))
        # The body y-axis, a tangent of the sphere at the pointing direction: the roll.
        x, y, z = _segments(point[None], point[None] + view.scale * rotation[:, 1][None])
        x, y, z = [*x, *ring[:, 0].tolist()], [*y, *ring[:, 1].tolist()], [*z, *ring[:, 2].tolist()]
    axes = _trace("scatter3d", x=x, y=y, z=z, mode="lines", line=outline, hoverinfo="skip", **_quiet(style))
    return [marker, axes]


def heading_triangle(point: np.ndarray, heading: float, length: float) -> np.ndarray:
    """A narrow isosceles triangle ``(4, 2)`` (closed: the tip again last) pointing along
    ``heading`` (radians, counterclockwise from x) from ``point`` ``(2,)``: its tip ``length``
    ahead, its base ``length / 3`` behind and ``length / 2`` wide. Unlike an equilateral marker it
    looks different turned by 120°."""
    ahead = np.array([np.cos(heading), np.sin(heading)])
    side = np.array([-ahead[1], ahead[0]])
    tip = point + length * ahead
    back = point - length / 3 * ahead
    return np.array([tip, back + length / 4 * side, back - length / 4 * side, tip])


def _heading_length(view: _View) -> float:
    """The heading triangle's length: inside the agent's safety disc (0.8 of d/2), else half the
    body axes' length."""
    return 0.8 * view.safety / 2 if view.safety else 0.5 * view.scale


def _quiet(style: dict[str, Any]) -> dict[str, Any]:
    """``style`` without its hover text (for shapes that only show where an agent is)."""
    return {key: value for key, value in style.items() if key not in ("text", "hovertemplate")}


def _scene_scale(solution: Solution, kind: str) -> float:
    if kind == "sphere":
        return 0.25
    points = np.vstack([views.positions_of(solution, index) for index in range(len(solution.agent_names))])
    return AXIS_FRACTION * float(np.max(np.ptp(points, axis=0)) or 1.0)


def _ranges(view: _View, problem: FormationProblem) -> list[list[float]]:
    """Each axis's range: every path, safety disc, body axis and obstacle inside, with a margin."""
    if view.kind == "sphere":
        return [[-1.3, 1.3]] * 3
    points = np.vstack([views.positions_of(view.solution, index) for index in range(len(view.solution.agent_names))])
    low, high = points.min(axis=0), points.max(axis=0)
    reach = max((view.safety or 0.0) / 2, view.scale if view.kind == "space" else 0.0)
    for obstacle in problem.obstacles:
        if obstacle.center is not None and len(obstacle.center) == len(low):
            low = np.minimum(low, obstacle.center - obstacle.potential.radius)
            high = np.maximum(high, obstacle.center + obstacle.potential.radius)
    margin = reach + 0.05 * float(np.max(high - low) or 1.0)
    return [[float(a - margin), float(b + margin)] for a, b in zip(low, high, strict=True)]


def _sphere_trace():
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 48), np.linspace(0, np.pi, 24))
    return _trace(
        "surface",
        x=np.cos(u) * np.sin(v),
        y=np.sin(u) * np.sin(v),
        z=np.cos(v),
        colorscale=[[0, "rgb(225,228,235)"], [1, "rgb(245,246,250)"]],
        showscale=False,
        opacity=0.55,
        hoverinfo="skip",
        name="unit sphere",
    )


def _animation_controls(times: Sequence[float]) -> dict[str, Any]:
    """A play/pause button and a time slider, one step per frame."""
    still = {"mode": "immediate", "frame": {"duration": 0, "redraw": True}, "transition": {"duration": 0}}
    playing = {
        "mode": "immediate",
        "fromcurrent": True,
        "frame": {"duration": 60, "redraw": True},
        "transition": {"duration": 0},
    }
    names = [f"{time:.4g}" for time in times]
    return {
        "updatemenus": [
            {
                "type": "buttons",
                "direction": "left",
                "x": 0.0,
                "y": 0.0,
                "xanchor": "left",
                "yanchor": "top",
                "pad": {"t": 62, "r": 10},
                "showactive": False,
                "buttons": [
                    {"label": "▶ play", "method": "animate", "args": [None, playing]},
                    {"label": "❚❚ pause", "method": "animate", "args": [[None], still]},
                ],
            }
        ],
        "sliders": [
            {
                "active": 0,
                "x": 0.18,
                "len": 0.82,
                "y": 0.0,
                "yanchor": "top",
                "pad": {"t": 52},
                "currentvalue": {"prefix": "t = ", "font": {"size": 14}},
                "steps": [{"label": name, "method": "animate", "args": [[name], still]} for name in names],
            }
        ],
    }


def interactive_figure(result: ReportInput):
    """The motion of ``result`` as a plotly figure with a time slider and a play button.

    SE(2) agents are triangles pointing along their headings with their safety discs (radius
    d/2); SE(3) agents carry their body axes in a 3-D scene; SO(3) pointing directions move on the
    unit sphere with their keep-out circles and body y-axes. Hovering a path or an agent shows
    the agent, the time and the pose.

    Returns
    -------
    dict
        A plotly figure (``data``, ``layout``, ``frames``: at most :data:`MAX_FRAMES`, named by
        their times), for ``plotly.io.to_html`` or ``plotly.graph_objects.Figure``.
    """
    solution = result.solution
    kind = _kind(solution)
    count = len(solution.agent_names)
    safety = views.safety_distance_of(solution)
    hover = [_hover_text(solution, index) for index in range(count)]
    view = _View(solution, kind, views.agent_colours(count), safety, _scene_scale(solution, kind), hover)
    static = [_sphere_trace()] if kind == "sphere" else []
    static += [_path_trace(view, index) for index in range(count)] + _obstacle_traces(result.problem, kind)
    knots = _frame_indices(solution.times)

    def moving(knot: int) -> list:
        return [trace for index in range(count) for trace in _moving_traces(view, index, knot)]

    first = moving(int(knots[0]))
    indices = list(range(len(static), len(static) + len(first)))
    frames = [{"data": moving(int(knot)), "traces": indices, "name": f"{solution.times[knot]:.4g}"} for knot in knots]
    layout = {
        "height": 640,
        "margin": {"l": 40, "r": 20, "t": 40, "b": 140},
        "legend": {"title": {"text": "agents"}},
        "hovermode": "closest",
        "title": {"text": f"{html.escape(result.scenario.name)}: the motion", "x": 0.01},
        **_animation_controls(solution.times[knots]),
    }
    # Fixed ranges: the view stays put while the agents move.
    ranges = _ranges(view, result.problem)
    if kind == "plane":
        layout["xaxis"] = {"title": {"text": "x"}, "range": ranges[0], "autorange": False}
        layout["yaxis"] = {"title": {"text": "y"}, "range": ranges[1], "scaleanchor": "x", "scaleratio": 1}
    else:
        titles = ("pointing x", "pointing y", "pointing z") if kind == "sphere" else ("x", "y", "z")
        axes = {
            f"{axis}axis": {"title": {"text": text}, "range": span, "autorange": False}
            for axis, text, span in zip("xyz", titles, ranges, strict=True)
        }
        sizes = np.array([high - low for low, high in ranges])
        # A flat team keeps some height, so that its climbs and body axes show.
        ratio = dict(zip("xyz", np.maximum(sizes / sizes.max(), 0.35).tolist(), strict=True))
        # A little closer than plotly's default camera: the scene fills more of the view.
        eye = {"x": 1.5, "y": 1.1, "z": 0.9} if kind == "sphere" else {"x": 1.05, "y": -1.35, "z": 0.75}
        camera = {"eye": eye}
        layout["scene"] = {"aspectmode": "manual", "aspectratio": ratio, "camera": camera, **axes}
    return {"data": static + first, "layout": layout, "frames": frames}


def _trace(kind: str, **properties) -> dict[str, Any]:
    """A plotly trace as a plain dict (plotly's own objects validate every property: seconds per report)."""
    return {"type": kind, **properties}


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]], classes: Sequence[str] = ()) -> str:
    """An HTML table; cells are escaped, a row's class (``pass``/``fail``) colours it."""
    head = "".join(f"<th>{html.escape(str(cell))}</th>" for cell in header)
    body = []
    for number, row in enumerate(rows):
        style = f' class="{classes[number]}"' if number < len(classes) and classes[number] else ""
        body.append(f"<tr{style}>" + "".join(f"<td>{html.escape(str(cell))}</td>" for cell in row) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _numbers(values: Sequence[float]) -> str:
    return "[" + ", ".join(f"{float(value) + 0.0:.6g}" for value in values) + "]"


def _number(value: Any, digits: int = 10) -> str:
    return f"{value:.{digits}g}" if isinstance(value, int | float) else "—" if value is None else str(value)


def _scenario_section(result: ReportInput) -> str:
    scenario, problem = result.scenario, result.problem
    group = problem.agents[0].group
    facts = (
        f"<p>group <b>{html.escape(group.name)}</b>, horizon T = {problem.horizon:g}, metric "
        f"{html.escape(str(scenario.metric))}, actuated "
        f"{html.escape(', '.join(group.basis_names[index] for index in problem.agents[0].actuated))}; "
        f"poses are [{html.escape(', '.join(group.pose_labels))}].</p>"
    )
    agents = _table(
        ("agent", "start", "goal", "σ"),
        [
            (agent.name, _numbers(agent.start_pose), _numbers(agent.goal_pose), f"{agent.sigma:g}")
            for agent in problem.agents
        ],
    )
    pairs = _table(
        ("pair", "potential"),
        [(problem.pair_label(item.first, item.second), item.potential.describe()) for item in problem.interactions],
    )
    parts = [
        facts,
        agents,
        f"<h3>Interacting pairs ({len(problem.interactions)}, graph {html.escape(scenario.graph)})</h3>",
        pairs,
    ]
    if problem.obstacles:
        rows = [
            (
                item.name,
                "—" if item.center is None else _numbers(item.center),
                _number(getattr(item.potential, "radius", None)),
                ", ".join(item.agents or ("every agent",)),
            )
            for item in problem.obstacles
        ]
        parts += ["<h3>Obstacles</h3>", _table(("obstacle", "centre", "radius", "acts on"), rows)]
    return "\n".join(parts)


def certificate_rows(certificate: dict[str, Any]) -> tuple[list[tuple], list[str]]:
    """One row per figure of ``certificate`` (a ``summary.json`` certificate) with its bound, ``> t``
    for :data:`~lieswarm.solvers.certificate.LOWER_BOUNDS` and ``≤ t`` for the others, marked
    ``fail`` when a failure names it; and each row's class (``pass``/``fail``)."""
    failures = certificate.get("failures") or []
    rows, classes = [], []
    for name, tolerance in (certificate.get("tolerances") or {}).items():
        failed = any(re.search(rf"\b{re.escape(name)}\b", failure) for failure in failures)
        bound = "> " if name in LOWER_BOUNDS else "≤ "
        rows.append(
            (
                name.replace("_", " "),
                _number(certificate.get(name), 3),
                bound + f"{tolerance:g}",
                "fails" if failed else "passes",
            )
        )
        classes.append("fail" if failed else "pass")
    return rows, classes


def _verdict_section(result: ReportInput) -> str:
    solution, summary = result.solution, result.summary
    certificate = summary.get("certificate")
    if solution.certificate is not None:
        verdict = solution.certificate.verdict()
        tone = "pass" if solution.certified else "fail"
    elif summary.get("requested_method", solution.method) != "direct":
        verdict, tone = f"not certified: {solution.status.value} (no continuous solution to check)", "fail"
    elif not solution.converged:
        verdict, tone = f"not converged: {solution.status.value}", "fail"
    else:
        verdict, tone = "direct method: no certificate (solve with --method indirect for one)", "neutral"
    parts = [
        f'<p class="verdict {tone}">{html.escape(verdict)}</p>',
        f"<p>{html.escape(solution.method)} solution, status <b>{html.escape(solution.status.value)}</b>"
        + ("" if solution.converged else f": {html.escape(solution.message)}")
        + f"; K = {summary.get('intervals', solution.intervals)}, {solution.iterations} iterations"
        + (
            f", solved in {summary['solve_time_s']:.3g} s"
            if isinstance(summary.get("solve_time_s"), int | float)
            else ""
        )
        + ".</p>",
    ]
    if isinstance(certificate, dict):
        rows, classes = certificate_rows(certificate)
        extra = [
            ("direct cost (K)", _number(certificate.get("direct_cost")), "", ""),
            ("direct cost extrapolated", _number(certificate.get("direct_cost_extrapolated")), "", ""),
            ("indirect cost", _number(certificate.get("indirect_cost")), "", ""),
        ]
        parts.append(_table(("certificate", "value", "tolerance", "check"), rows + extra, classes))
        for failure in certificate.get("failures") or []:
            parts.append(f'<p class="fail">{html.escape(failure)}</p>')
    return "\n".join(parts)


def _cost_section(result: ReportInput) -> str:
    solution = result.solution
    energies = _table(
        ("term", "value"),
        [("J (total cost)", _number(solution.cost)), ("potential ∫ΣV", _number(solution.potential))]
        + [(f"energy ∫C of {name}", _number(value)) for name, value in solution.energies.items()],
    )
    pair_distances = dict(solution.stats.get("pair_safety_distances") or {})
    safety = views.safety_distance_of(solution)
    rows = [
        (label, _number(entry["distance"], 6), _number(entry["time"], 4), _number(pair_distances.get(label, safety), 6))
        for label, entry in solution.min_separation.items()
    ]
    separations = _table(("pair", "closest distance", "at t", "safety distance"), rows)
    along = result.summary.get("min_separation_along_motion")
    note = (
        f"<p>Between the knots (the motion g<sub>k</sub> exp(s h u<sub>k</sub>), sampled) the closest distance is {along:.6g}.</p>"
        if isinstance(along, int | float)
        else ""
    )
    return f"{energies}\n<h3>Separations</h3>\n{separations}\n{note}"


def _alternatives_section(result: ReportInput) -> str:
    """The exploration's optima as the terminal table (``Exploration.table``) lists them: in
    ``alternatives.json``'s order (refined by cost, then those left on the coarse grid), with each
    optimum's direct cost on its own K; rank 1 is the chosen optimum."""
    if not result.alternatives:
        return "<p>No exploration ran (or it found a single optimum): no alternatives.</p>"
    reference = result.summary.get("windings") or {}
    certificate = result.summary.get("certificate")
    # The terminal's rank 1 is the exploration's optimum: the direct cost on K (the certificate's
    # direct cost when an indirect solution was built on it).
    chosen_cost = certificate.get("direct_cost") if isinstance(certificate, dict) else None
    chosen = (
        1,
        _number(result.solution.cost if chosen_cost is None else chosen_cost),
        # The grid asked for (an indirect solution's own mesh is finer).
        result.summary.get("intervals", result.solution.intervals),
        result.solution.status.value,
        "reference",
        "the chosen optimum",
        "",
    )
    rows, classes = [chosen], [""]
    refined_intervals = chosen[2]
    for rank, entry in enumerate(result.alternatives, 2):
        if refined_intervals is not None and entry.get("intervals") != refined_intervals:
            rows.append(
                ("", "", "", "", "not refined: costs on the coarse grid, comparable only among themselves", "", "")
            )
            classes.append("neutral")
            refined_intervals = None
        windings = {label: np.nan if value is None else value for label, value in (entry.get("windings") or {}).items()}
        difference = class_difference(windings, reference) if windings and set(windings) == set(reference) else "—"
        rows.append(
            (
                rank,
                _number(entry.get("cost")),
                entry.get("intervals", ""),
                entry.get("status", ""),
                difference,
                entry.get("guess", ""),
                entry.get("note", ""),
            )
        )
        classes.append("")
    prefix = (
        "<p>Every distinct local optimum the exploration found (alternatives.json), in the order of the "
        "terminal's table: those refined on the requested grid by cost, then those left on the coarse grid. "
        "Costs are the direct method's on each optimum's K"
        + ("" if result.solution.method == "direct" else f"; the {html.escape(result.solution.method)} J is above")
        + ".</p>"
    )
    return prefix + _table(("rank", "cost", "K", "status", "class against rank 1", "guess", "note"), rows, classes)


#: What each figure shows, under it in the page.
CAPTIONS = {
    "trajectories": "The paths: starts (hollow circles), goals (squares), headings or body frames along "
    "them, the discs of radius d/2 of the closest pair's two agents at the same instant.",
    "controls": "The controls u(t) of every agent, one panel per actuated direction.",
    "separations": "Every interacting pair's distance against its safety distance.",
    "certificate": "The certificate's evidence: H(t) − H(0), the collocation residual along the mesh, "
    "and the direct solutions' distance to the continuous one.",
    "alternatives": "The chosen optimum beside the next ones the exploration found.",
}


def _figures_section(result: ReportInput) -> str:
    parts = []
    for name, png in static_figures(result):
        data = base64.b64encode(png).decode("ascii")
        caption = CAPTIONS.get(name, name)
        parts.append(
            f'<figure><img alt="{html.escape(name)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>"
        )
    return "\n".join(parts)


def _template() -> string.Template:
    return string.Template(resources.files("lieswarm").joinpath("templates", "report.html").read_text(encoding="utf-8"))


def render_report(result: ReportInput) -> str:
    """The report of ``result``: one HTML page that opens without network."""
    figure = interactive_figure(result)
    # plotly.js once, inline; no MathJax, no map tiles: nothing is fetched when the page opens.
    import plotly.io  # plotly is imported on first use only

    view = plotly.io.to_html(
        figure,
        validate=False,
        full_html=False,
        include_plotlyjs=True,
        include_mathjax=False,
        auto_play=False,
        div_id="motion",
        config={"displaylogo": False, "responsive": True},
    )
    return _template().substitute(
        title=html.escape(result.scenario.name),
        scenario=_scenario_section(result),
        verdict=_verdict_section(result),
        cost=_cost_section(result),
        alternatives=_alternatives_section(result),
        view=view,
        figures=_figures_section(result),
        equations=html.escape(equations.render_text(result.problem)),
    )


def write_report(directory: str | Path, out: str | Path | None = None) -> Path:
    """Write the report of the result folder ``directory`` to ``out`` (default ``directory/report.html``).

    Raises
    ------
    ReportError
        See :func:`load_result`; also an ``out`` that is a folder or cannot be written. Nothing
        is written then: the page goes to a hidden sibling first, renamed into place when whole.
    ScenarioError
        An invalid ``scenario.toml``.
    """
    result = load_result(directory)
    path = Path(out) if out is not None else Path(directory) / "report.html"
    if path.is_dir():
        raise ReportError(f"{path}: is a folder: give a file name (e.g. {str(path / 'report.html')!r})")
    if not path.parent.is_dir():
        raise ReportError(f"{path}: its folder {str(path.parent)!r} does not exist")
    page = render_report(result)
    temporary = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        temporary.write_text(page, encoding="utf-8")
        os.replace(temporary, path)
    except OSError as error:
        with contextlib.suppress(OSError):
            temporary.unlink(missing_ok=True)
        raise ReportError(f"{path}: cannot write it: {error.strerror or error}") from None
    return path
