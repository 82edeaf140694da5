"""Regenerate the figures in docs/figures: ``python docs/make_figures.py [EXAMPLE ...]``.

For every example (``examples/*.toml``, or those named), the figures ``lieswarm solve --plot``
writes, as ``docs/figures/<example>-<figure>.png``; the crossing also with ``--method
prioritized`` (``three_agent_crossing-prioritized-<figure>.png``), the unicycles' animation
(``three_unicycles-animation.gif``), and theory.md's two optima of the crossing side by side
(``two_optima.png``).
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

from lieswarm import FormationProblem, animation, cli, load_scenario, plotting
from lieswarm.explore import explore
from lieswarm.io.outputs import load_result

ROOT = Path(__file__).resolve().parent.parent
FIGURES = Path(__file__).resolve().parent / "figures"
#: The extra runs beside each example's own: (example, label, extra options of lieswarm solve).
VARIANTS = (("three_agent_crossing", "prioritized", ("--method", "prioritized")),)
#: The animation shown in the docs, at a rate that keeps the file small.
ANIMATED = ("three_unicycles", 10)


def crossing() -> FormationProblem:
    return load_scenario(ROOT / "examples" / "three_agent_crossing.toml").problem


def two_optima() -> Path:
    """The crossing's cheapest optimum beside its roundabout class (theory.md)."""
    problem = crossing()
    exploration = explore(problem, count=16, intervals=100)
    cheapest = exploration.optima[0]
    roundabout = next(o for o in exploration.optima if len({round(w, 1) for w in o.windings.values()}) == 1)
    titles = []
    for optimum, label in ((cheapest, "cheapest"), (roundabout, "roundabout class")):
        windings = ", ".join(f"{pair} {value:+.2f}" for pair, value in optimum.windings.items())
        titles.append(f"{label}: J = {optimum.cost:.5f}\n{windings}")
    path = FIGURES / "two_optima.png"
    plotting.pyplot().close(
        plotting.plot_side_by_side([cheapest.solution, roundabout.solution], titles, path, problem=problem)
    )
    return path


def example_figures(stem: str, label: str, options: tuple[str, ...], scratch: Path) -> list[Path]:
    """Solve ``examples/<stem>.toml`` with ``--plot`` (and ``options``) and copy its figures here."""
    out = scratch / f"{stem}-{label}"
    code = cli.main(
        ["solve", str(ROOT / "examples" / f"{stem}.toml"), "--out", str(out), "--quiet", "--plot", *options]
    )
    if code != 0:
        raise SystemExit(f"{stem} ({label}): lieswarm solve exited with {code}")
    prefix = stem if label == "default" else f"{stem}-{label}"
    written = []
    for figure in sorted(out.glob("*.png")):
        target = FIGURES / f"{prefix}-{figure.name}"
        shutil.copy(figure, target)
        written.append(target)
    if (stem, label) == (ANIMATED[0], "default"):
        result = load_result(out)
        target = FIGURES / f"{stem}-animation.gif"
        animation.animate(result.solution, target, problem=result.scenario.problem, fps=ANIMATED[1])
        written.append(target)
    return written


def main(names: list[str]) -> None:
    FIGURES.mkdir(exist_ok=True)
    # sweep_*.toml are sweep files, not scenarios (lieswarm.io.examples.SWEEP_PREFIX).
    stems = names or sorted(
        path.stem for path in (ROOT / "examples").glob("*.toml") if not path.name.startswith("sweep_")
    )
    runs = [(stem, "default", ()) for stem in stems] + [variant for variant in VARIANTS if variant[0] in stems]
    with tempfile.TemporaryDirectory() as scratch:
        for stem, label, options in runs:
            for path in example_figures(stem, label, options, Path(scratch)):
                print(f"wrote {path.relative_to(ROOT)}")
    if not names:
        print(f"wrote {two_optima().relative_to(ROOT)}")


if __name__ == "__main__":
    main(sys.argv[1:])
