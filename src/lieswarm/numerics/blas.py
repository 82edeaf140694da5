"""Small dense linear algebra on one BLAS thread.

scipy's L-BFGS-B (the point-mass relaxation of :mod:`lieswarm.guesses.relaxation`) calls OpenBLAS on vectors
of a few hundred entries. OpenBLAS spreads such calls over its threads, and while another
process keeps a core busy those threads wait for it: on 2-core machines with one other solver
running, a relaxation of a 6-agent swap runs 8 times slower than on one thread.
:func:`one_blas_thread` sets the OpenBLAS builds that scipy's and numpy's wheels bundle to one
thread for the calling thread only (``openblas_set_num_threads_local``, OpenBLAS 0.3.27 and
later) and restores them after. Elsewhere (other BLAS libraries, older OpenBLAS) it does nothing.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import glob
import os
from collections.abc import Callable, Iterator

import numpy
import scipy

__all__ = ["one_blas_thread"]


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
