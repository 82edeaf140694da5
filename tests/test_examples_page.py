"""The numbers docs/examples.md gives are what the examples give today."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import lieswarm
from lieswarm.io import examples

PAGE = (Path(__file__).resolve().parent.parent / "docs" / "examples.md").read_text()
#: The page's table of examples: name and J.
TABLE = dict(re.findall(r"^\| `(\w+)` \| [^|]+ \| \d+ \| ([\d.]+) \|", PAGE, re.M))
#: The crossing's comparison: method and J.
COMPARISON = dict(re.findall(r"^\| `--method (\w+)`[^|]*\| ([\d.]+) \|", PAGE, re.M))
#: J is printed to 10 digits; a certified J is settled far below this (its direct/indirect gap is
#: under 1e-5 and the runs are deterministic), so a change here is a change of the solution.
RELATIVE = 1e-8


def test_the_page_has_every_example_and_both_methods():
    assert set(TABLE) == {item.name for item in examples.examples()}
    assert set(COMPARISON) == {"indirect", "prioritized"}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(TABLE))
def test_each_examples_cost_is_the_one_the_page_gives(name):
    scenario = lieswarm.load_scenario(Path(examples.__file__).parent.parent / "examples" / f"{name}.toml")
    solution = lieswarm.solve(scenario)
    assert solution.certified
    assert solution.cost == pytest.approx(float(TABLE[name]), rel=RELATIVE)


@pytest.mark.slow
def test_the_crossings_prioritized_plan_costs_what_the_page_gives():
    scenario = lieswarm.load_scenario(Path(examples.__file__).parent.parent / "examples" / "three_agent_crossing.toml")
    solution = lieswarm.solve(scenario, method="prioritized")
    assert solution.certified
    assert solution.cost == pytest.approx(float(COMPARISON["prioritized"]), rel=RELATIVE)
    assert float(COMPARISON["indirect"]) == pytest.approx(float(TABLE["three_agent_crossing"]), rel=RELATIVE)
