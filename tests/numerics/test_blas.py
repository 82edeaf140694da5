"""Every OpenBLAS on one thread during a solve, so that the answer is the same on any machine."""

from __future__ import annotations

import ctypes
import glob
import os
import subprocess
import sys
from pathlib import Path

import casadi
import numpy as np
import pytest

from lieswarm.numerics.blas import pinned_blas_threads

ROOT = Path(__file__).resolve().parents[2]


def casadi_openblas_threads() -> int:
    """The thread count of the OpenBLAS that IPOPT's MUMPS uses, read independently of blas.py."""
    path = os.path.join(os.path.dirname(casadi.__file__), "libcasadi-tp-openblas.so.0")
    # CasADi's wheels bundle it under this name (MUMPS's soname); a build without it would leave
    # IPOPT's linear algebra unpinned, and the same-answer claim unproven: fail, not skip.
    assert glob.glob(path), f"no {path}: pinned_blas_threads cannot reach IPOPT's OpenBLAS in this CasADi build"
    library = ctypes.CDLL(path)
    library.openblas_get_num_threads.restype = ctypes.c_int
    return library.openblas_get_num_threads()


def test_the_solvers_openblas_runs_on_one_thread_inside_and_as_before_after():
    before = casadi_openblas_threads()
    with pinned_blas_threads() as pinned:
        assert pinned >= 1
        assert casadi_openblas_threads() == 1
    assert casadi_openblas_threads() == before


@pytest.mark.slow
def test_a_crowded_swap_gives_the_same_bytes_with_one_or_two_blas_threads(tmp_path):
    # A 10-agent circle swap, direct on K = 100: IPOPT's MUMPS factorisations run on CasADi's
    # OpenBLAS, whose thread count otherwise changes the last digits of the optimum (measured:
    # J = 112.41604888913903 on one thread, ...3910 on two).
    radius = 6.0
    lines = ['name = "swap10"', 'group = "SE2"', "horizon = 10.0", "[formation]", 'graph = "complete"']
    for index in range(10):
        angle = 2 * np.pi * index / 10
        start = [radius * np.cos(angle), radius * np.sin(angle), angle + np.pi]
        goal = [-radius * np.cos(angle), -radius * np.sin(angle), angle + np.pi]
        lines += ["[[agent]]", f'name = "a{index}"', f"start = {[float(v) for v in start]}"]
        lines += [f"goal = {[float(v) for v in goal]}"]
    scenario = tmp_path / "swap10.toml"
    scenario.write_text("\n".join(lines) + "\n")
    results = []
    for threads in ("1", "2"):
        out = tmp_path / f"threads{threads}"
        environment = dict(os.environ, PYTHONPATH=str(ROOT / "src"), OPENBLAS_NUM_THREADS=threads)
        command = [sys.executable, "-m", "lieswarm", "solve", str(scenario), "--quiet", "--out", str(out)]
        command += ["--method", "direct", "--intervals", "100", "--explore", "0"]
        subprocess.run(command, env=environment, check=True, capture_output=True, timeout=900)
        results.append({name: (out / name).read_bytes() for name in ("trajectory.csv", "solution.npz")})
    assert results[0] == results[1]
