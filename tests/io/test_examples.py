"""The built-in examples: shipped with the package, listed with a line each, written out on request."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from lieswarm.cli import main
from lieswarm.io import examples
from lieswarm.io.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
PACKAGED = ROOT / "src" / "lieswarm" / "examples"


def test_the_repositorys_examples_folder_is_the_packaged_one():
    # examples/ is a link, so that README commands (examples/three_unicycles.toml) keep working.
    assert (ROOT / "examples").resolve() == PACKAGED.resolve()
    repository = {
        path.name for path in (ROOT / "examples").glob("*.toml") if not path.name.startswith(examples.SWEEP_PREFIX)
    }
    assert repository == {f"{item.name}.toml" for item in examples.examples()}
    assert {"three_unicycles.toml", "three_agent_crossing.toml"} <= repository


def test_the_package_data_includes_every_example():
    text = (ROOT / "pyproject.toml").read_text()
    assert '"examples/*.toml"' in text and '"templates/*.html"' in text


@pytest.mark.parametrize("item", examples.examples(), ids=lambda item: item.name)
def test_every_example_loads_and_has_a_one_line_description(item):
    load_scenario(PACKAGED / f"{item.name}.toml")
    assert item.description and "\n" not in item.description
    assert item.description.endswith(".") and len(item.description) < 200


def test_the_description_is_the_first_sentence_of_the_leading_comment():
    item = examples.example("three_unicycles")
    assert item.description == "Three unicycles swap places across a circle (the paper's application, theory §5)."
    # A comment's sentence may run over several lines; "e.g." and "3.5" do not end it.
    text = "# Two agents, e.g. robots, 3.5 m apart\n# swap places. More text.\nname = 'x'\n"
    assert examples.description_of(text) == "Two agents, e.g. robots, 3.5 m apart swap places."
    assert examples.description_of("name = 'x'\n# late comment.\n") == ""


def test_lieswarm_examples_lists_every_example_with_its_line(capsys):
    assert main(["examples"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(examples.examples())
    for line, item in zip(lines, examples.examples(), strict=True):
        assert line.split()[0] == item.name and line.endswith(item.description)


def test_lieswarm_example_writes_the_file_and_refuses_to_overwrite_it(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["example", "three_unicycles"]) == 0
    written = tmp_path / "three_unicycles.toml"
    assert written.read_text() == (PACKAGED / "three_unicycles.toml").read_text()
    assert main(["example", "three_pointers_so3.toml", "--out", "mine.toml"]) == 0
    assert (tmp_path / "mine.toml").read_text() == (PACKAGED / "three_pointers_so3.toml").read_text()
    capsys.readouterr()

    written.write_text("my own edits\n")
    assert main(["example", "three_unicycles"]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "--force" in error
    assert written.read_text() == "my own edits\n"
    assert main(["example", "three_unicycles", "--force"]) == 0
    assert written.read_text() == (PACKAGED / "three_unicycles.toml").read_text()
    assert sorted(os.listdir(tmp_path)) == ["mine.toml", "three_unicycles.toml"]


def test_an_unknown_example_exits_2_naming_the_known_ones_and_writes_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["example", "four_unicycles"]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "'four_unicycles'" in error
    assert all(item.name in error for item in examples.examples())
    assert main(["example", "three_unicycles", "--out", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert main(["example", "three_unicycles", "--out", str(tmp_path / "missing" / "x.toml")]) == 2
    assert "cannot write" in capsys.readouterr().err
    assert os.listdir(tmp_path) == []


def test_lieswarm_version_prints_the_installed_version(capsys):
    with pytest.raises(SystemExit) as caught:
        main(["--version"])
    assert caught.value.code == 0
    out = capsys.readouterr().out.strip()
    name, version = out.split(" ", 1)
    assert name == "lieswarm" and version[0].isdigit() and version.count(".") >= 2
