"""The ``lieswarm`` command line. This module alone prints.

Exit codes: 0 success; 1 a solver that did not converge or certify (outputs written);
2 invalid input (one line per error on stderr, nothing written).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from lieswarm.scenario import Scenario, ScenarioError, load_scenario

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_INVALID = 2


class _OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (and exit code 2)."""

    def error(self, message: str):  # noqa: D401 - argparse API
        sys.stderr.write(f"{self.prog}: error: {message} (see {self.prog} --help)\n")
        sys.exit(EXIT_INVALID)


def _add_scenario_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", help="scenario file (TOML); see docs/scenario-format.md")
    parser.add_argument(
        "--normalize-quaternions",
        action="store_true",
        help="rescale start/goal quaternions to unit norm instead of rejecting them",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _OneLineParser(
        prog="lieswarm",
        description="Optimal, collision-free motions for teams of agents on matrix Lie groups.",
    )
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_OneLineParser)
    commands.required = True

    check = commands.add_parser("check", help="validate a scenario file and summarise it")
    _add_scenario_argument(check)
    return parser


def _load(arguments) -> Scenario:
    return load_scenario(arguments.scenario, normalize_quaternions=arguments.normalize_quaternions)


def _report_invalid(error: ScenarioError) -> int:
    prefix = f"{error.source}: " if error.source else ""
    for line in error.errors:
        sys.stderr.write(f"{prefix}{line}\n")
    return EXIT_INVALID


def summarize(scenario: Scenario) -> str:
    """The text ``lieswarm check`` prints."""
    problem = scenario.problem
    group = problem.agents[0].group
    agent = problem.agents[0]
    names = group.basis_names
    lines = [f"scenario {scenario.name!r}: valid"]
    lines.append(f"  group {group.name}, horizon T = {problem.horizon:g}, metric {scenario.metric}")
    lines.append(
        "  actuated "
        + ", ".join(f"{names[index]}" for index in agent.actuated)
        + f"; metric matrix diag {[round(float(v), 12) for v in agent.metric_matrix.diagonal()]}"
    )
    lines.append(f"  agents ({problem.size}):")
    for item in problem.agents:
        start = ", ".join(f"{value + 0.0:.6g}" for value in item.start_pose)
        goal = ", ".join(f"{value + 0.0:.6g}" for value in item.goal_pose)
        lines.append(f"    {item.name}: start [{start}] -> goal [{goal}], sigma {item.sigma:g}")
    lines.append(f"  interacting pairs ({len(problem.interactions)}, graph {scenario.graph}):")
    for interaction in problem.interactions:
        first, second = problem.agents[interaction.first], problem.agents[interaction.second]
        start_distance = problem.separation([a.start for a in problem.agents], interaction.first, interaction.second)
        goal_distance = problem.separation([a.goal for a in problem.agents], interaction.first, interaction.second)
        lines.append(
            f"    {first.name}-{second.name}: {interaction.potential.describe()}, "
            f"separation {start_distance:.4g} at start, {goal_distance:.4g} at goal"
        )
    splitting = agent.splitting
    if splitting.holds:
        lines.append("  splitting [s,s]⊆s, [s,r]⊆r, [r,r]⊆s: holds (the paper's (u, λ) form applies)")
    else:
        lines.append("  splitting: does not hold (" + "; ".join(splitting.failures) + ")")
        lines.append("    the general Euler-Poincaré form μ' = ad*_u μ + F is used instead")
    if not agent.bracket_generating:
        lines.append("  warning: the actuated directions do not generate the algebra; some goals are unreachable")
    settings = scenario.solver
    lines.append(f"  solver: method {settings.method}, intervals {settings.intervals}, NLP solver {settings.solver}")
    return "\n".join(lines)


def _command_check(arguments) -> int:
    scenario = _load(arguments)
    print(summarize(scenario))
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    arguments = parser.parse_args(argv)
    handlers = {"check": _command_check}
    try:
        return handlers[arguments.command](arguments)
    except ScenarioError as error:
        return _report_invalid(error)
    except KeyboardInterrupt:
        sys.stderr.write("lieswarm: interrupted\n")
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
