"""The built-in example scenarios, shipped with the package (``lieswarm/examples/*.toml``).

An example's description is the first sentence of the comment block its file starts with; the
repository's ``examples/`` folder is a link to the same files.
"""

from __future__ import annotations

import contextlib
import os
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

__all__ = ["SWEEP_PREFIX", "Example", "ExampleError", "description_of", "example", "examples", "write_example"]


class ExampleError(ValueError):
    """An unknown example, or a file it may not be written to (one line)."""


@dataclass(frozen=True)
class Example:
    """One built-in example.

    Parameters
    ----------
    name
        The file's stem (``three_unicycles``): what ``lieswarm example NAME`` takes.
    description
        The first sentence of the file's leading comment (empty when it has none).
    text
        The whole file.
    """

    name: str
    description: str
    text: str


#: A sentence ends at a full stop followed by a space or the comment's end ("3.5" goes on) ...
_FULL_STOP = re.compile(r"\.(?=\s|$)")
#: ... unless it ends one of these abbreviations.
_ABBREVIATIONS = ("e.g", "i.e", "cf", "etc", "vs")


def description_of(text: str) -> str:
    """The first sentence of the leading ``#`` comment block of ``text``, on one line."""
    lines = []
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        lines.append(line.lstrip("#").strip())
    comment = " ".join(part for part in lines if part)
    for match in _FULL_STOP.finditer(comment):
        if not comment[: match.start()].lower().endswith(_ABBREVIATIONS):
            return comment[: match.end()]
    return comment


def _folder():
    return resources.files("lieswarm").joinpath("examples")


#: Sweep files (docs/sweeps.md) sit beside the scenarios they sweep; they are not examples.
SWEEP_PREFIX = "sweep_"


def examples() -> list[Example]:
    """Every built-in example, by name (the sweep files, ``sweep_*.toml``, left out)."""
    found = []
    for entry in _folder().iterdir():
        if entry.name.endswith(".toml") and entry.is_file() and not entry.name.startswith(SWEEP_PREFIX):
            text = entry.read_text(encoding="utf-8")
            found.append(Example(entry.name.removesuffix(".toml"), description_of(text), text))
    return sorted(found, key=lambda item: item.name)


def example(name: str) -> Example:
    """The built-in example ``name`` (with or without ``.toml``).

    Raises
    ------
    ExampleError
        For an unknown name; the message lists the known ones.
    """
    known = examples()
    wanted = name.removesuffix(".toml")
    for item in known:
        if item.name == wanted:
            return item
    raise ExampleError(f"unknown example {name!r}; the examples are: {', '.join(item.name for item in known)}")


def write_example(name: str, out: str | Path | None = None, *, force: bool = False) -> Path:
    """Write example ``name`` to ``out`` (default ``NAME.toml`` in the current folder).

    Raises
    ------
    ExampleError
        For an unknown name, an existing ``out`` without ``force``, a folder at ``out``, or a
        file that cannot be written; nothing is written then.
    """
    item = example(name)
    path = Path(out) if out is not None else Path(f"{item.name}.toml")
    shown = str(path)
    if path.is_dir():
        raise ExampleError(f"{shown!r} is a folder: give a file name (e.g. {str(path / (item.name + '.toml'))!r})")
    if path.exists() and not force:
        raise ExampleError(f"{shown!r} exists: pass --force to replace it, or give another file")
    try:
        # Written beside the target and renamed, so that a failure leaves no half file.
        temporary = path.with_name(f".{path.name}.tmp-{os.getpid()}")
        temporary.write_text(item.text, encoding="utf-8")
        os.replace(temporary, path)
    except OSError as error:
        with contextlib.suppress(OSError):
            temporary.unlink(missing_ok=True)
        raise ExampleError(f"cannot write {shown!r}: {error.strerror or error}") from None
    return path
