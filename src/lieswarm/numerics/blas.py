"""Linear algebra on one BLAS thread: faster for small calls, and the same answer on any machine.

scipy's L-BFGS-B (the point-mass relaxation of :mod:`lieswarm.guesses.relaxation`) calls OpenBLAS on vectors
of a few hundred entries. OpenBLAS spreads such calls over its threads, and while another
process keeps a core busy those threads wait for it: on 2-core machines with one other solver
running, a relaxation of a 6-agent swap runs 8 times slower than on one thread.
:func:`one_blas_thread` sets the OpenBLAS builds that scipy's and numpy's wheels bundle to one
thread for the calling thread only (``openblas_set_num_threads_local``, OpenBLAS 0.3.27 and
later) and restores them after. Elsewhere (other BLAS libraries, older OpenBLAS) it does nothing.

:func:`pinned_blas_threads` also pins the OpenBLAS that CasADi's wheel bundles for IPOPT's
linear solver (MUMPS). Its thread count changes the order of floating-point sums inside the
factorisations, so that a crowded swap could end in another local optimum on a machine with
another core count; ``lieswarm.solve`` runs on one thread of every OpenBLAS it finds, and
gives the same answer whatever ``OPENBLAS_NUM_THREADS`` says. CasADi's OpenBLAS (0.3.24) has
only the process-wide setter: it is set for the solve and restored after.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import glob
import os
from collections.abc import Callable, Iterator

import casadi
import numpy
import scipy

__all__ = ["one_blas_thread", "pinned_blas_threads"]


@functools.cache
def _thread_setters() -> tuple[Callable[[int], int], ...]:
    """``openblas_set_num_threads_local`` of every OpenBLAS bundled with scipy and numpy."""
    setters = []
    for package in (scipy, numpy):
        here = os.path.dirname(package.__file__)
        # Linux and Windows wheels keep their libraries beside the package, macOS ones inside.
        directories = [os.path.join(os.path.dirname(here), f"{package.__name__}.libs"), os.path.join(here, ".dylibs")]
        for path in sorted(
            path for directory in directories for path in glob.glob(os.path.join(directory, "*openblas*"))
        ):
            try:
                setter = ctypes.CDLL(path).openblas_set_num_threads_local
            except (OSError, AttributeError):
                continue
            setter.argtypes = [ctypes.c_int]
            setter.restype = ctypes.c_int
            setters.append(setter)
    return tuple(setters)


@contextlib.contextmanager
def one_blas_thread() -> Iterator[int]:
    """Run the block with one OpenBLAS thread in the calling thread; yields how many OpenBLAS
    libraries were set (0 where none is found)."""
    setters = _thread_setters()
    previous = [setter(1) for setter in setters]
    try:
        yield len(setters)
    finally:
        for setter, count in zip(setters, previous, strict=True):
            setter(count)


@functools.cache
def _process_setters() -> tuple[tuple[Callable[[int], None], Callable[[], int]], ...]:
    """``(openblas_set_num_threads, openblas_get_num_threads)`` of the OpenBLAS bundled with CasADi."""
    here = os.path.dirname(casadi.__file__)
    # The wheel holds copies (not links) named .so, .so.0 and .so.0.3; IPOPT and MUMPS need the
    # soname, .so.0. Loading another copy would start a second OpenBLAS with its own threads.
    candidates = sorted(path for path in glob.glob(os.path.join(here, "*openblas*.so.*")) if path[-1].isdigit())
    named = [path for path in candidates if path.rsplit(".so.", 1)[1].isdigit()]
    pairs = []
    for path in named[:1]:
        try:
            library = ctypes.CDLL(path)
            setter, getter = library.openblas_set_num_threads, library.openblas_get_num_threads
        except (OSError, AttributeError):
            continue
        setter.argtypes, setter.restype = [ctypes.c_int], None
        getter.argtypes, getter.restype = [], ctypes.c_int
        pairs.append((setter, getter))
    return tuple(pairs)


@contextlib.contextmanager
def pinned_blas_threads() -> Iterator[int]:
    """Run the block on one thread of every OpenBLAS found (scipy's, numpy's, CasADi's); yields
    how many libraries were pinned."""
    pairs = _process_setters()
    previous = [getter() for _, getter in pairs]
    for setter, _ in pairs:
        setter(1)
    try:
        with one_blas_thread() as count:
            yield count + len(pairs)
    finally:
        for (setter, _), threads in zip(pairs, previous, strict=True):
            setter(threads)
