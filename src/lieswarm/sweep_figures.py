"""Figures of a sweep's runs (:class:`~lieswarm.sweeps.store.Run`). matplotlib is imported on first use.

Every function returns the matplotlib ``Figure`` and writes it (PNG) when ``path`` is given.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lieswarm.sweeps.store import Run
from lieswarm.views import pyplot

__all__ = ["plot_certification", "plot_parameter", "plot_solve_times", "swept_parameters"]

#: Parameters that identify a random team rather than vary along a sweep.
IDENTIFIERS = ("seed", "index")


def swept_parameters(runs: Sequence[Run]) -> list[str]:
    """The parameters that take more than one value among ``runs``, in the sweep's order."""
    names: dict[str, set] = {}
    for run in runs:
        for name, value in run.parameters.items():
            names.setdefault(name, set()).add(json.dumps(value))
    return [name for name, values in names.items() if len(values) > 1 and name not in IDENTIFIERS]


def _number(value) -> float:
    return float("nan") if value is None else float(value)


def _save(figure, path: str | Path | None) -> None:
    if path is not None:
        figure.savefig(path, dpi=110)


def _lines(runs: Sequence[Run], parameter: str, others: list[str]) -> dict[str, list[Run]]:
    """The runs grouped by the values of the ``others`` parameters, each group sorted along ``parameter``."""
    groups: dict[str, list[Run]] = {}
    for run in runs:
        label = ", ".join(f"{name} = {run.parameters.get(name)}" for name in others)
        groups.setdefault(label, []).append(run)
    for members in groups.values():
        members.sort(key=lambda run: _sort_key(run.parameters.get(parameter)))
    return groups


def _sort_key(value) -> tuple:
    return (0, float(value), "") if isinstance(value, (int, float)) else (1, 0.0, str(value))


def plot_parameter(runs: Sequence[Run], parameter: str, path: str | Path | None = None):
    """Cost and minimum separation against ``parameter``, one line per value of the other swept
    parameters (points where several runs share a value); a failed run is a gap in its line and
    a cross on the axis."""
    plt = pyplot()
    others = [name for name in swept_parameters(runs) if name != parameter]
    figure, axes = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    groups = _lines(runs, parameter, others)
    for label, members in groups.items():
        xs = [str(run.parameters.get(parameter)) for run in members]
        numeric = all(isinstance(run.parameters.get(parameter), (int, float)) for run in members)
        if numeric:
            xs = [float(run.parameters[parameter]) for run in members]
        # Several runs at one value (random teams): points, not a line through them.
        style = "-" if len(set(xs)) == len(xs) else "none"
        for axis, field in zip(axes, ("cost", "min_separation"), strict=True):
            values = [_number(getattr(run, field)) if run.converged else math.nan for run in members]
            axis.plot(xs, values, marker="o", linestyle=style, label=label or None)
            failed = [x for x, run in zip(xs, members, strict=True) if not run.converged]
            if failed:
                axis.plot(failed, [0.0] * len(failed), "x", color="tab:red")
    axes[0].set_ylabel("cost J")
    axes[1].set_ylabel("minimum separation")
    for axis in axes:
        axis.set_xlabel(parameter)
        axis.grid(alpha=0.3)
    if others and len(groups) <= 12:
        axes[0].legend(fontsize=7)
    figure.suptitle(f"cost and minimum separation against {parameter} (converged runs; x: failed)")
    _save(figure, path)
    return figure


def plot_certification(runs: Sequence[Run], path: str | Path | None = None):
    """The share of runs certified (for a method with a certificate) or converged, in all and
    for each value of every swept parameter."""
    plt = pyplot()
    parameters = swept_parameters(runs)
    figure, axes = plt.subplots(1, 1 + len(parameters), figsize=(3.2 * (1 + len(parameters)), 3.6), squeeze=False)
    axes = axes[0]
    ok = [_success(run) for run in runs]
    axes[0].bar(["all"], [np.mean(ok) if ok else 0.0], color="tab:green")
    axes[0].set_title(f"{sum(ok)} of {len(ok)} runs", fontsize=9)
    axes[0].set_ylabel(_success_label(runs))
    for axis, parameter in zip(axes[1:], parameters, strict=True):
        values = sorted(
            {json.dumps(run.parameters.get(parameter)) for run in runs}, key=lambda v: _sort_key(json.loads(v))
        )
        shares = [
            np.mean([_success(run) for run in runs if json.dumps(run.parameters.get(parameter)) == v]) for v in values
        ]
        axis.bar([str(json.loads(v)) for v in values], shares, color="tab:green")
        axis.set_xlabel(parameter)
        axis.tick_params(axis="x", labelrotation=45, labelsize=7)
    for axis in axes:
        axis.set_ylim(0, 1.05)
    figure.tight_layout()
    _save(figure, path)
    return figure


def _success(run: Run) -> bool:
    """Certified where a certificate was due, else converged."""
    return bool(run.certified) if run.certified is not None else run.converged


def _success_label(runs: Sequence[Run]) -> str:
    return "certified" if any(run.certified is not None for run in runs) else "converged"


def plot_solve_times(runs: Sequence[Run], path: str | Path | None = None):
    """The distribution of the runs' solve times (seconds, on their workers)."""
    plt = pyplot()
    times = np.array([run.solve_time_s for run in runs if run.solve_time_s is not None], dtype=float)
    figure, axis = plt.subplots(figsize=(6, 3.6), constrained_layout=True)
    if times.size:
        axis.hist(times, bins=min(30, max(5, times.size // 2)), color="tab:blue")
        axis.axvline(float(np.median(times)), color="black", linestyle="--", label=f"median {np.median(times):.3g} s")
        axis.legend(fontsize=8)
    axis.set_xlabel("solve time (s)")
    axis.set_ylabel("runs")
    axis.set_title(f"solve times of {times.size} runs")
    _save(figure, path)
    return figure
