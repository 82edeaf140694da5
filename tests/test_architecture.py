"""The house rules of docs/architecture.md, checked on the source itself.

Layers import only downwards, no import cycles, no function-level imports of lieswarm modules, no
private name used outside its module, short functions with few parameters.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import networkx as nx

SOURCE = Path(__file__).resolve().parent.parent / "src" / "lieswarm"

#: Layer of each module prefix, lowest first (docs/architecture.md). The longest prefix wins.
LAYERS = {
    "lieswarm.backend": 0,
    "lieswarm.runtime": 0,
    "lieswarm.groups": 1,
    "lieswarm.model": 2,
    "lieswarm.solution": 2,
    "lieswarm.testing": 2,
    "lieswarm.numerics": 3,
    "lieswarm.guesses": 4,
    "lieswarm.solvers": 5,
    "lieswarm.explore": 6,
    "lieswarm.io": 7,
    "lieswarm.sweeps": 7,
    "lieswarm.pipeline": 8,
    "lieswarm.cli": 9,
    "lieswarm.plotting": 9,
    "lieswarm.animation": 9,
    "lieswarm.views": 9,
    "lieswarm.report": 9,
    "lieswarm.parallel": 9,
    "lieswarm.verify": 9,
    "lieswarm.sweeps.run": 9,
    "lieswarm.sweeps.report": 9,
    "lieswarm.sweep_figures": 9,
    "lieswarm.__main__": 10,
    "lieswarm": 10,
}
#: Third-party modules that may be imported inside a function: optional or heavy, needed by few calls.
LAZY_ALLOWED = {"matplotlib", "sympy", "dask", "distributed", "PIL", "imageio_ffmpeg", "plotly", "selenium"}
MAX_FUNCTION_LINES = 80
MAX_PARAMETERS = 8
#: The mark a longer function carries in a comment on its first body lines, with its reason.
LONG_MARK = "# long:"


def module_name(path: Path) -> str:
    parts = list(path.relative_to(SOURCE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {module_name(path): path for path in sorted(SOURCE.rglob("*.py"))}
TREES = {name: ast.parse(path.read_text(), filename=str(path)) for name, path in MODULES.items()}


def layer_of(name: str) -> int:
    prefixes = [prefix for prefix in LAYERS if name == prefix or name.startswith(prefix + ".")]
    if not prefixes:
        raise AssertionError(f"{name} has no layer in LAYERS (add it and to docs/architecture.md)")
    return LAYERS[max(prefixes, key=len)]


def imported_modules(module: str, node: ast.AST) -> list[tuple[str, list[str]]]:
    """The lieswarm modules an import node brings in, each with the names taken from it."""
    if isinstance(node, ast.Import):
        return [(alias.name, []) for alias in node.names if alias.name.split(".")[0] == "lieswarm"]
    if not isinstance(node, ast.ImportFrom) or node.module is None or node.level:
        return []
    if node.module.split(".")[0] != "lieswarm":
        return []
    found = []
    for alias in node.names:
        candidate = f"{node.module}.{alias.name}"
        if candidate in MODULES:
            found.append((candidate, []))
        else:
            found.append((node.module, [alias.name]))
    return found


def module_level_nodes(tree: ast.Module):
    """Nodes outside every function (class bodies included), and nodes inside functions."""
    outside, inside = [], []

    def visit(node, in_function):
        for child in ast.iter_child_nodes(node):
            is_function = isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda)
            (inside if in_function else outside).append(child)
            visit(child, in_function or is_function)

    visit(tree, False)
    return outside, inside


def import_edges():
    for module, tree in TREES.items():
        outside, inside = module_level_nodes(tree)
        for node, nested in [(node, False) for node in outside] + [(node, True) for node in inside]:
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                continue
            for target, names in imported_modules(module, node):
                yield module, target, names, nested, node.lineno


EDGES = list(import_edges())


def test_every_module_has_a_layer():
    for module in MODULES:
        layer_of(module)


def test_imports_go_down_the_layers():
    upward = [
        f"{module}:{line} imports {target} (layer {layer_of(module)} -> {layer_of(target)})"
        for module, target, _, _, line in EDGES
        if module != "lieswarm" and layer_of(target) > layer_of(module)
    ]
    assert not upward, "\n".join(upward)


def test_no_import_cycle():
    graph = nx.DiGraph()
    for module, target, _, _, _ in EDGES:
        if module != "lieswarm" and not module.startswith(target + ".") and target != module:
            graph.add_edge(module, target)
    cycles = list(nx.simple_cycles(graph))
    assert not cycles, "\n".join(" -> ".join(cycle) for cycle in cycles)


def test_no_function_level_import_of_lieswarm():
    nested = [
        f"{module}:{line} imports {target} inside a function" for module, target, _, inside, line in EDGES if inside
    ]
    assert not nested, "\n".join(nested)


def test_function_level_imports_are_optional_heavy_dependencies():
    offenders = []
    for module, tree in TREES.items():
        _, inside = module_level_nodes(tree)
        for node in inside:
            if isinstance(node, ast.Import):
                roots = [alias.name.split(".")[0] for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                roots = [node.module.split(".")[0]]
            else:
                continue
            for root in roots:
                if root != "lieswarm" and root not in LAZY_ALLOWED:
                    offenders.append(f"{module}:{node.lineno} imports {root} inside a function")
    assert not offenders, "\n".join(offenders)


def test_no_private_name_used_outside_its_module():
    offenders = [
        f"{module}:{line} takes {name} from {target}"
        for module, target, names, _, line in EDGES
        for name in names
        if name.startswith("_") and not name.startswith("__")
    ]
    aliases = {}
    for module, target, names, _, _ in EDGES:
        if not names:
            aliases.setdefault(module, set()).add(target.rsplit(".", 1)[-1])
    for module, tree in TREES.items():
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Attribute)
                and isinstance(node.value, ast.Name)
                and node.value.id in aliases.get(module, ())
                and node.attr.startswith("_")
                and not node.attr.startswith("__")
            ):
                offenders.append(f"{module}:{node.lineno} uses {node.value.id}.{node.attr}")
    assert not offenders, "\n".join(offenders)


def functions():
    for module, tree in TREES.items():
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                yield module, node


def body_lines(node) -> int:
    """Lines of a function without its docstring."""
    first = node.body[0]
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
        if len(node.body) == 1:
            return 0
        first = node.body[1]
    return node.end_lineno - first.lineno + 1


def test_functions_are_short_or_say_why():
    offenders = []
    for module, node in functions():
        if body_lines(node) <= MAX_FUNCTION_LINES:
            continue
        source = MODULES[module].read_text().splitlines()[node.lineno - 1 : node.end_lineno]
        if not any(line.strip().startswith(LONG_MARK) for line in source[:60]):
            offenders.append(f"{module}:{node.lineno} {node.name} has {body_lines(node)} lines")
    assert not offenders, "\n".join(offenders)


def test_functions_take_few_parameters():
    offenders = []
    for module, node in functions():
        arguments = node.args
        names = [a.arg for a in arguments.posonlyargs + arguments.args + arguments.kwonlyargs]
        names = [name for name in names if name not in ("self", "cls")]
        if len(names) > MAX_PARAMETERS:
            offenders.append(f"{module}:{node.lineno} {node.name} takes {len(names)} parameters")
    assert not offenders, "\n".join(offenders)


#: Phrases that narrate history (it belongs to git and CHANGELOG.md, not to the code).
HISTORY = re.compile(
    r"\bstop \d+\b|\(was\b|\bwas \d[\d.]* ?(s|ms|x)\b|\bpreviously\b|\ban earlier (variant|version)\b",
    re.IGNORECASE,
)


def test_comments_do_not_narrate_history():
    offenders = [
        f"{module}:{number}: {line.strip()}"
        for module, path in MODULES.items()
        for number, line in enumerate(path.read_text().splitlines(), 1)
        if HISTORY.search(line)
    ]
    assert not offenders, "\n".join(offenders)
