"""The exploration's table: one line per optimum, its class told against the cheapest (issue 21)."""

from __future__ import annotations

from types import SimpleNamespace

from lieswarm.explore.results import SINGLE_SOLVE, TABLE_WIDTH, Exploration, Optimum
from lieswarm.solution import Status

LABELS = [f"a{i}-a{j}" for i in range(1, 11) for j in range(i + 1, 11)]


def optimum(cost: float, flipped: set[str], *, intervals: int = 200, note: str = "", guess: str = "") -> Optimum:
    """An optimum of a 10-agent circle swap whose pairs pass left (+1/2) but ``flipped``
    (-1/2), on a record holding what the table reads of a solution."""
    solution = SimpleNamespace(cost=cost, intervals=intervals, status=Status.CONVERGED)
    windings = {label: -0.5 if label in flipped else 0.5 for label in LABELS}
    classes = tuple(-1 if label in flipped else 0 for label in LABELS)
    return Optimum(solution, windings, classes, guess or f"polish: #{len(flipped)}", note=note)


def exploration(*optima: Optimum) -> Exploration:
    return Exploration(list(optima), tried=len(optima), converged=len(optima), coarse_intervals=25)


def test_each_optimum_is_one_line_with_its_cost_status_and_the_pairs_it_flips():
    table = exploration(
        optimum(110.5491718, set()),
        optimum(110.7020955, {"a2-a3"}),
        optimum(110.7074085, {"a3-a5", "a9-a10"}),
        optimum(111.1190588, {"a2-a3", "a2-a5"}, intervals=25, note="coarse cost more than 0.5% above the cheapest"),
    ).table()
    header, first, second, third, unrefined_heading, fourth = table.splitlines()
    assert header.split()[:4] == ["rank", "cost", "K", "status"]
    assert first.split()[:5] == ["1", "110.5491718", "200", "converged", "reference"]
    assert second.split()[:4] == ["2", "110.7020955", "200", "converged"]
    assert "1 pair flipped: a2-a3 " in second
    assert "2 pairs flipped: a3-a5, a9-a10 " in third
    assert unrefined_heading.strip().startswith("not refined: costs on the coarse grid (K=25)")
    assert fourth.split()[:3] == ["4", "111.1190588", "25"] and "2 pairs flipped: a2-a3, a2-a5" in fourth
    assert all(len(line) <= TABLE_WIDTH for line in table.splitlines())
    # The columns line up: every difference starts where its header does.
    column = header.index("class against rank 1")
    assert first.index("reference") == second.index("1 pair") == fourth.index("2 pairs") == column


def test_a_long_guess_is_cut_to_the_width_and_the_rows_can_be_capped():
    long_guess = "detour sides " + "LR" * 40
    optima = [optimum(100.0 + rank, {LABELS[rank]}, guess=long_guess) for rank in range(12)]
    table = exploration(*optima).table(rows=10, width=98)
    lines = table.splitlines()
    assert len(lines) == 1 + 10
    assert all(len(line) <= 98 for line in lines)
    assert all(line.endswith("…") for line in lines[2:])
    assert lines[-1].split()[0] == "10"


def test_a_long_difference_names_fewer_pairs_to_fit_and_leaves_the_guess_out():
    many = set(LABELS[:30])
    table = exploration(optimum(100.0, set()), optimum(101.0, many, guess="flip a1-a2")).table(width=80)
    line = table.splitlines()[2]
    assert len(line) <= 80
    assert "30 pairs flipped: a1-a2, a1-a3" in line and "more" in line
    # Six names would not fit 80 columns: the count grows instead.
    assert "and 24 more" not in line
    assert "flip a1-a2" not in line
    # At the default width all six fit.
    wide = exploration(optimum(100.0, set()), optimum(101.0, many)).table().splitlines()[2]
    assert "30 pairs flipped: a1-a2, a1-a3, a1-a4, a1-a5, a1-a6, a1-a7 and 24 more" in wide


def test_an_exploration_without_optima_is_its_header():
    assert exploration().table().splitlines()[0].split()[:4] == ["rank", "cost", "K", "status"]
    assert len(exploration().table().splitlines()) == 1


def test_an_agent_turned_the_other_way_is_told_and_its_rotation_class_saved():
    agents = [f"a{i}" for i in range(1, 11)]
    base = optimum(110.5491718, set())
    base.rotations = dict.fromkeys(agents, 0)
    turned = optimum(110.7020955, {"a2-a3"})
    turned.rotations = {**base.rotations, "a4": -1}
    turned.classes += tuple(turned.rotations.values())
    second = exploration(base, turned).table().splitlines()[2]
    assert "1 pair flipped: a2-a3; a4 turns the other way " in second
    saved = turned.to_dict()
    # alternatives.json: the pairs' classes, and the agents' rotation classes by name apart.
    assert saved["classes"] == [-1 if label == "a2-a3" else 0 for label in LABELS]
    assert saved["rotations"] == turned.rotations


def test_a_wide_terminal_shows_the_guess_and_note_whole():
    note = "coarse cost more than 0.5% above the cheapest"
    optima = [optimum(100.0, set()), optimum(101.0, {"a1-a2"}, intervals=25, note=note, guess="detour sides LRLLR")]
    narrow, wide = (exploration(*optima).table(width=width) for width in (70, 198))
    assert f"detour sides LRLLR [{note}]" in wide and "…" not in wide
    assert "…" in narrow or "detour" not in narrow


def test_the_count_of_optima_says_which_came_from_the_single_solve():
    plain = exploration(optimum(100.0, set()), optimum(101.0, {"a1-a2"}))
    assert plain.optima_count() == "2 distinct optima"
    extra = exploration(optimum(100.0, set()), optimum(101.0, {"a1-a2"}, guess=SINGLE_SOLVE))
    extra.converged = 1
    assert extra.optima_count() == "2 distinct optima (1 from the single solve, not a guess)"
