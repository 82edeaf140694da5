"""The package as a user installs it: a wheel in a fresh virtual environment, outside the checkout.

Its dependencies come from the environment running the tests (a ``.pth`` line puts that
environment's site-packages after the new one's), so nothing is downloaded for them; the wheel's
own build fetches its build requirements as ``pip install`` does.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def run(command: list[str], cwd: Path, environment: dict[str, str]) -> subprocess.CompletedProcess:
    done = subprocess.run(command, cwd=cwd, env=environment, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, f"{' '.join(command)} exited {done.returncode}:\n{done.stdout}\n{done.stderr}"
    return done


@pytest.mark.slow
def test_an_installed_wheel_writes_an_example_and_solves_it_certified(tmp_path):
    environment = {key: value for key, value in os.environ.items() if key not in ("PYTHONPATH", "PYTHONHOME")}
    # The wheel is built from a copy, so that the build leaves nothing in the checkout.
    source = tmp_path / "source"
    shutil.copytree(ROOT / "src", source / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, source / name)
    wheels = tmp_path / "wheels"
    run([sys.executable, "-m", "pip", "wheel", ".", "--no-deps", "--quiet", "-w", str(wheels)], source, environment)
    (wheel,) = wheels.glob("lieswarm-*.whl")

    venv = tmp_path / "venv"
    run([sys.executable, "-m", "venv", str(venv)], tmp_path, environment)
    python = venv / "bin" / "python"
    purelib = Path(
        run(
            [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], tmp_path, environment
        ).stdout.strip()
    )
    (purelib / "test-environment.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    run([str(python), "-m", "pip", "install", "--no-deps", "--quiet", str(wheel)], tmp_path, environment)

    work = tmp_path / "work"
    work.mkdir()
    where = run([str(python), "-c", "import lieswarm; print(lieswarm.__file__)"], work, environment).stdout.strip()
    assert Path(where).is_relative_to(venv), where
    lieswarm = str(venv / "bin" / "lieswarm")
    version = run([lieswarm, "--version"], work, environment).stdout.strip()
    assert version.startswith("lieswarm ") and version.split()[1][0].isdigit()
    listed = run([lieswarm, "examples"], work, environment).stdout
    assert "three_unicycles" in listed and "three_agent_crossing" in listed
    run([lieswarm, "example", "three_unicycles", "--out", "X.toml"], work, environment)
    assert (work / "X.toml").read_text() == (ROOT / "examples" / "three_unicycles.toml").read_text()
    solved = run([lieswarm, "solve", "X.toml", "--quiet", "--out", "result"], work, environment)
    assert "converged" in solved.stdout and "\ncertified: " in solved.stdout, solved.stdout
    summary = json.loads((work / "result" / "summary.json").read_text())
    assert summary["converged"] and summary["certificate"]["certified"]
    run([lieswarm, "report", "result"], work, environment)
    assert (work / "result" / "report.html").stat().st_size > 1_000_000  # plotly's code is in it
