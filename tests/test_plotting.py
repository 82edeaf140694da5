"""Figures and animations: every function writes its file, for each group and both methods."""

from __future__ import annotations

import numpy as np
import pytest

from lieswarm import Agent, Formation, FormationProblem
from lieswarm.groups import SE2, SE3, SO3
from lieswarm.solvers import direct, indirect

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")

from lieswarm import animation, plotting  # noqa: E402


def _crossing(group):
    if group.name == "SE2":
        starts = [np.array([-2.0, 0.2, 0.0]), np.array([2.0, -0.2, np.pi])]
        goals = [np.array([2.0, 0.2, 0.0]), np.array([-2.0, -0.2, np.pi])]
        distance = 1.0
    elif group.name == "SO3":
        starts = [group.exp(np.array([0.0, 0.0, 0.0])), group.exp(np.array([0.0, 0.0, 1.2]))]
        goals = [starts[1], starts[0]]
        distance = 0.4
    else:
        starts = [
            group.exp(np.array([0.0, 0.0, 0.0, -2.0, 0.2, 0.0])),
            group.exp(np.array([0.0, 0.0, np.pi, 2.0, 0.2, 0.0])),
        ]
        goals = [
            group.exp(np.array([0.0, 0.0, 0.0, 2.0, 0.2, 0.0])),
            group.exp(np.array([0.0, 0.0, np.pi, -2.0, 0.2, 0.0])),
        ]
        distance = 1.0
    agents = [Agent(f"a{k}", group, starts[k], goals[k]) for k in range(2)]
    return FormationProblem(agents, 4.0, Formation.complete(["a0", "a1"], safety_distance=distance))


@pytest.mark.slow
@pytest.mark.parametrize("group", [SE2(), SO3(), SE3()], ids=["SE2", "SO3", "SE3"])
def test_every_figure_and_the_animation_are_written(tmp_path, group):
    solution = direct.solve(_crossing(group), intervals=30)
    assert solution.converged, solution.message
    written = plotting.plot_solution(solution, tmp_path)
    assert [path.name for path in written] == ["trajectories.png", "controls.png", "separations.png"]
    for path in written:
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    gif = animation.animate(solution, tmp_path / "motion.gif", frames=6)
    from PIL import Image

    with Image.open(gif) as image:
        assert image.format == "GIF" and image.n_frames == 6


def test_diagnostics_of_an_indirect_solution_plot_the_hamiltonian_over_the_horizon(tmp_path):
    problem = _crossing(SE2())
    solution = indirect.solve(problem, intervals=40)
    assert solution.certified, solution.message
    figure = plotting.plot_diagnostics(solution, tmp_path / "diagnostics.png")
    line = figure.axes[0].get_lines()[0]
    times, drift = line.get_xdata(), line.get_ydata()
    assert times[0] == 0.0 and times[-1] == pytest.approx(problem.horizon)
    # The plotted drift is the certificate's (relative, |H(0)| > 1 here up to a factor).
    assert (
        np.max(np.abs(drift))
        <= solution.certificate.hamiltonian_drift * max(1.0, abs(solution.stats["hamiltonian"][0])) * 1.000001
    )
    assert (tmp_path / "diagnostics.png").read_bytes().startswith(b"\x89PNG\r\n\x1a\n")  # a whole PNG header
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
    dashed = sorted(
        {
            float(line.get_ydata()[0])
            for line in figure.axes[0].get_lines()
            if line.get_linestyle() == "--" and len(line.get_ydata())
        }
    )
    assert dashed == [0.6, 1.2]
    matplotlib.pyplot.close(figure)
