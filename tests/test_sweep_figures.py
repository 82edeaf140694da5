"""A sweep's figures: one line per value of the other parameters, failed runs marked."""

from __future__ import annotations

import matplotlib
import pytest

matplotlib.use("Agg")

from lieswarm import sweep_figures
from lieswarm.sweeps.store import Run


def run_at(position: int, horizon: float, sigma: float, converged: bool = True) -> Run:
    return Run(
        key=f"k{position}",
        position=position,
        parameters={"seed": 1, "horizon": horizon, "formation.sigma": sigma},
        status="converged" if converged else "infeasible",
        converged=converged,
        certified=None,
        cost=horizon + sigma,
        min_separation=sigma,
        solve_time_s=0.2,
        worker=None,
        finished_at="2026-01-01T00:00:00+00:00",
        summary="{}",
    )


RUNS = [
    run_at(0, 8.0, 0.5),
    run_at(1, 8.0, 1.0),
    run_at(2, 8.0, 2.0, converged=False),
    run_at(3, 10.0, 0.5),
    run_at(4, 10.0, 1.0),
    run_at(5, 10.0, 2.0),
]


def test_the_swept_parameters_leave_out_those_with_one_value():
    assert sweep_figures.swept_parameters(RUNS) == ["horizon", "formation.sigma"]


def test_cost_and_separation_against_a_parameter_one_line_per_other_value(tmp_path):
    figure = sweep_figures.plot_parameter(RUNS, "formation.sigma", tmp_path / "sigma.png")
    cost, separation = figure.axes
    lines = [line for line in cost.get_lines() if line.get_linestyle() == "-"]
    assert [line.get_label() for line in lines] == ["horizon = 8.0", "horizon = 10.0"]
    # The failed run is a gap in its line and a cross.
    assert list(lines[0].get_ydata()[:2]) == [8.5, 9.0] and str(lines[0].get_ydata()[2]) == "nan"
    assert any(line.get_marker() == "x" for line in separation.get_lines())
    assert (tmp_path / "sigma.png").stat().st_size > 1000


def test_the_certification_rate_and_the_solve_times(tmp_path):
    figure = sweep_figures.plot_certification(RUNS, tmp_path / "rate.png")
    overall = figure.axes[0].patches[0].get_height()
    assert overall == pytest.approx(5 / 6) and figure.axes[0].get_ylabel() == "converged"
    assert len(figure.axes) == 3
    figure = sweep_figures.plot_solve_times(RUNS, tmp_path / "times.png")
    assert "6 runs" in figure.axes[0].get_title()
