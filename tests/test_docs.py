"""Every code block of README.md and docs/*.md is run or checked.

- ``python`` blocks are executed (from the repository root, where they find ``examples/``);
- ``bash`` and ``console`` blocks: their ``lieswarm ...`` commands run through the command line
  in a temporary directory holding a copy of ``examples/`` (and ``scenario.toml``, a copy of the
  first example); set-up commands (venv, pip, pytest) are not run;
- ``toml`` blocks are parsed, and those that define agents load as scenarios;
- ``yaml`` blocks (the workers' Dask settings) equal :data:`lieswarm.parallel.WORKER_CONFIG`;
- ``text`` blocks are ``lieswarm check``'s output for the scenario just above them, compared
  line for line, or error messages in the documented ``FILE: FIELD: message`` form, each
  reproduced exactly from a file made out of the complete examples;
- blocks without a language are the command line's synopsis: every option they show exists.

The blocks that solve are marked slow.
"""

from __future__ import annotations

import importlib
import re
import shlex
import shutil
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

from lieswarm import parallel
from lieswarm.cli import build_parser, main, summarize
from lieswarm.io.scenario import ScenarioError, load_scenario, parse_scenario
from lieswarm.io.schema import ScenarioFile
from lieswarm.sweeps.spec import parse_sweep

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```(\w*)\n(.*?)^```\n", re.S | re.M)


@dataclass(frozen=True)
class Block:
    """A fenced code block: where it is, its language, its text and the prose before it."""

    path: Path
    line: int
    language: str
    text: str
    before: str
    previous: Block | None

    @property
    def label(self) -> str:
        return f"{self.path.name}:{self.line}"


def blocks_of(path: Path) -> list[Block]:
    document = path.read_text()
    found: list[Block] = []
    end = 0
    for match in FENCE.finditer(document):
        line = document.count("\n", 0, match.start()) + 1
        previous = found[-1] if found else None
        found.append(Block(path, line, match.group(1), match.group(2), document[end : match.start()], previous))
        end = match.end()
    return found


BLOCKS = [block for path in DOCUMENTS for block in blocks_of(path)]


def _solves(block: Block) -> bool:
    return "solve(" in block.text or "lieswarm solve" in block.text or "lieswarm sweep " in block.text


def _params(language: str):
    return [
        pytest.param(block, id=block.label, marks=[pytest.mark.slow] if _solves(block) else [])
        for block in BLOCKS
        if block.language == language
    ]


def test_every_block_has_a_language_this_file_checks():
    assert BLOCKS and {block.language for block in BLOCKS} <= {"python", "bash", "console", "toml", "text", "yaml", ""}


@pytest.mark.parametrize("block", _params("python"))
def test_python_blocks_run(block, monkeypatch):
    monkeypatch.chdir(ROOT)
    # dont_inherit: the block runs without this file's `from __future__ import annotations`.
    exec(compile(block.text, block.label, "exec", dont_inherit=True), {"__name__": "docs"})


def _commands(block: Block) -> list[list[str]]:
    """The ``lieswarm`` commands of a shell block (a ``$`` prompt dropped, ``&&`` chains split)."""
    commands = []
    for line in block.text.splitlines():
        for part in line.removeprefix("$ ").split("&&"):
            words = shlex.split(part)
            if words and words[0] == "lieswarm":
                commands.append(words[1:])
    return commands


#: Documents whose shell blocks are steps of one session: they run in order, in one folder.
SEQUENTIAL = ("quickstart.md",)


@pytest.mark.parametrize(
    "block", [param for param in _params("bash") + _params("console") if param.values[0].path.name not in SEQUENTIAL]
)
def test_shell_blocks_run_their_lieswarm_commands(block, tmp_path, monkeypatch, capsys):
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    shutil.copy(ROOT / "examples" / "three_unicycles.toml", tmp_path / "scenario.toml")
    monkeypatch.chdir(tmp_path)
    _run_commands(block, capsys)


@pytest.mark.slow
@pytest.mark.parametrize("name", SEQUENTIAL)
def test_a_sessions_steps_run_in_order_in_an_empty_folder(name, tmp_path, monkeypatch, capsys):
    # A new user's folder: nothing from the checkout, the examples come from the package.
    monkeypatch.chdir(tmp_path)
    shell = [block for block in BLOCKS if block.path.name == name and block.language in ("bash", "console")]
    assert shell
    for block in shell:
        _run_commands(block, capsys)
    # Every file the page names in the result folder is there.
    page = (ROOT / "docs" / name).read_text()
    files = r"[\w-]+\.(?:png|gif|html|json|csv|npz)"
    for result in sorted(set(re.findall(r"`(results/[\w-]+)/`", page))):
        for file in re.findall(rf"`({files})`", page):
            assert (tmp_path / result / file).is_file(), f"{name}: {result}/{file} missing"
    for path in re.findall(rf"`(results/[\w-]+/{files})`", page):
        assert (tmp_path / path).is_file(), f"{name}: {path} missing"


def _run_commands(block: Block, capsys) -> None:
    for arguments in _commands(block):
        try:
            code = main(arguments)
        except SystemExit as exit:  # `lieswarm --version` ends through argparse, as --help does
            code = exit.code
        assert code == 0, f"lieswarm {shlex.join(arguments)} exited with {code}: {capsys.readouterr().err}"


def test_the_readme_runs_the_main_job():
    # Its set-up commands are not run here, but the solve they end with is.
    readme = [block for block in BLOCKS if block.path.name == "README.md"]
    assert _commands(readme[0]) == [["solve", "examples/three_unicycles.toml", "--method", "indirect"]]


@pytest.mark.parametrize("block", _params("toml"))
def test_toml_blocks_parse_and_scenarios_load(block):
    data = tomllib.loads(block.text)
    if "grid" in data or "random" in data:  # a sweep file (docs/sweeps.md), its scenario among the examples
        parse_sweep(data, source=block.label, base=ROOT / "examples")
        return
    assert set(data) <= set(ScenarioFile.model_fields), block.label
    if any(data.get("agent", [])):  # the layout sketch's tables are empty
        parse_scenario(data, source=block.label)


def _flattened(settings: dict, prefix: str = "") -> dict:
    flat = {}
    for key, value in settings.items():
        if isinstance(value, dict):
            flat |= _flattened(value, f"{prefix}{key}.")
        else:
            flat[f"{prefix}{key}"] = value
    return flat


@pytest.mark.parametrize("block", _params("yaml"))
def test_yaml_blocks_are_the_local_clusters_worker_settings(block):
    # The one YAML block, docs/sweeps.md's worker settings, must say what the local cluster uses.
    assert _flattened(yaml.safe_load(block.text)) == parallel.WORKER_CONFIG


@pytest.mark.parametrize("block", _params("text"))
def test_text_blocks_are_what_the_command_line_prints(block):
    if block.before.rstrip().endswith("`lieswarm check` prints:"):
        assert block.previous is not None and block.previous.language == "toml"
        scenario = parse_scenario(tomllib.loads(block.previous.text))
        assert summarize(scenario) == block.text.rstrip("\n")
        return
    keys = set(ScenarioFile.model_fields)
    for line in block.text.splitlines():
        match = re.match(r"^e\d+\.toml: ([^:]+): \S", line)
        assert match, f"{block.label}: {line!r} is not of the form FILE: FIELD: message"
        field = match.group(1)
        known = field == "invalid TOML" or "unknown field" in line or re.split(r"[.\[ ]", field)[0] in keys
        assert known, line


def _help(command: str, capsys) -> str:
    with pytest.raises(SystemExit):
        build_parser().parse_args([command, "--help"])
    return capsys.readouterr().out


@pytest.mark.parametrize("block", _params(""))
def test_the_synopsis_shows_existing_options_only(block, capsys):
    known: set[str] = set()
    for line in block.text.splitlines():
        words = line.split()
        if words and words[0] == "lieswarm":
            known = set(re.findall(r"--[a-z-]+", _help(words[1], capsys)))
        shown = set(re.findall(r"--[a-z-]+", line))
        assert shown and shown <= known, f"{block.label}: {sorted(shown - known)}"


def _example(name: str) -> str:
    """The text of the format reference's complete example called ``name``."""
    examples = [block for block in BLOCKS if block.language == "toml" and "[[agent]]\nname" in block.text]
    return next(block.text for block in examples if f'name = "{name}"' in block.text)


def _edited(base: str, *edits: tuple[str, str]) -> str:
    for old, new in edits:
        assert base.count(old) == 1, old
        base = base.replace(old, new)
    return base


def _documented_error_files() -> dict[str, str]:
    """A file for each documented error example (``e1.toml`` ...), made from the complete examples."""
    se2, so3, se3 = _example("three-unicycles"), _example("two-instruments"), _example("three-drones")
    a2_sigma = "sigma = 2.0                   # sigma of pair a1-a2"
    no_edge = ('[[edge]]\nagents = ["a1", "a3"]\nsafety_distance = 1.2\nsigma = 0.5\n', "")
    return {
        "e1": _edited(se2, ("horizon = 10.0", "horizn = 10.0")),
        "e8": _edited(
            se2,
            ("horizon = 10.0", "horizon = inf"),
            ('graph = "complete"', 'graph = "ring"'),
            (a2_sigma, 'sigma = "big"'),
            ("intervals = 200", "intervals = 1"),
        ),
        "e13": _edited(
            se3, ("start = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]", "start = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, nan]")
        ),
        "e14": _edited(se2, (a2_sigma, 'color = "red"')) + '\n[[edge]]\nagents = ["a1", "a2"]\nsigma = true\n',
        "e15": 'group = "SE2"\nhorizon = 10.0\nagent = []\n',
        "e16": _edited(se2, ("intervals = 200", "intervals = 200.0")),
        "e10": 'name = "e10"\ngroup = "SE2"\nhorizon = 100 s\n',
        "e2": _edited(
            se2, ("start = [-1.5, 2.598076211353316, -1.0471975511965976]", "start = [-1.5, 2.598076211353316]")
        ),
        "e5": _edited(se2, ('metric = "trace"', "metric = [1.0, 2.0, 3.0]")),
        "e6": _edited(se2, ("actuated = [0, 1]", "actuated = [0, 3]")),
        "e3": _edited(se2, ('name = "a3"', 'name = "a1"'), no_edge),
        "e7": _edited(se2, ('agents = ["a1", "a3"]', 'agents = ["a1", "a4"]')),
        "e9": _edited(se2, ('solver = "ipopt"', 'solver = "ipopt"\npriority = ["a1", "a2", "a2"]')),
        "e12": _edited(so3, ("start = [1.0, 0.0, 0.0, 0.0]", "start = [1.0, 0.1, 0.0, 0.0]")),
        "e11": _edited(so3, ("safety_distance = 0.5", "safety_distance = 2")),
        "e4": _edited(
            se2, ("start = [-1.5, -2.598076211353316, 1.0471975511965976]", "start = [3.0, 0.5, 1.0471975511965976]")
        ),
        "e17": se2
        + '\n[[obstacle]]\nname = "pillar-1"\ncenter = [0.0, 0.0, 1.0]\nradius = 0.7\n'
        + '\n[[obstacle]]\ncenter = [0.0, 0.0]\nradius = 0.7\nagents = ["a4"]\n',
        "e18": se2 + '\n[[obstacle]]\nname = "pillar-1"\ncenter = [2.5, 0.0]\nradius = 0.7\n',
        "e19": so3 + '\n[[obstacle]]\nname = "sun"\ncenter = [0.0, 0.0, 1.1]\nradius = 0.5\n',
        "e20": se2 + '\n[[obstacle]]\nname = "pillar-1"\ncenter = [0.0, 0.0]\nradius = 0.0\n',
    }


def test_the_documented_errors_are_real_output(tmp_path):
    documented: dict[str, list[str]] = {}
    for block in BLOCKS:
        if block.path.name == "scenario-format.md" and block.language == "text" and ".toml: " in block.text:
            for line in block.text.splitlines():
                name, _, message = line.partition(".toml: ")
                documented.setdefault(name, []).append(message)
    files = _documented_error_files()
    assert set(documented) == set(files)
    for name, text in files.items():
        path = tmp_path / f"{name}.toml"
        path.write_text(text)
        with pytest.raises(ScenarioError) as caught:
            load_scenario(path)
        assert caught.value.errors == documented[name], name


def _resolves(reference: str) -> bool:
    """Whether a dotted ``lieswarm.…`` name is a module or an attribute reached from one."""
    parts = reference.split(".")
    for split in range(len(parts), 0, -1):
        try:
            target = importlib.import_module(".".join(parts[:split]))
        except ImportError:
            continue
        for name in parts[split:]:
            if not hasattr(target, name):
                return False
            target = getattr(target, name)
        return True
    return False


def test_the_names_the_docs_cite_exist():
    pages = [
        ROOT / "README.md",
        ROOT / "CHANGELOG.md",
        ROOT / "benchmarks" / "RESULTS.md",
        *sorted((ROOT / "docs").glob("*.md")),
    ]
    cited = {name for page in pages for name in re.findall(r"`(lieswarm(?:\.\w+)+)", page.read_text())}
    missing = sorted(name for name in cited if not _resolves(name))
    assert cited and not missing, missing


def test_the_pictures_the_docs_show_exist():
    shown = [(page, target) for page in DOCUMENTS for target in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", page.read_text())]
    missing = [f"{page.name}: {target}" for page, target in shown if not (page.parent / target).is_file()]
    assert shown and not missing, missing
