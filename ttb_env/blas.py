"""BLAS results that do not depend on its thread count.

A multithreaded BLAS (OpenBLAS, MKL) may split a long product into a different order of sums for
each thread count, so the same model built with ``OPENBLAS_NUM_THREADS`` set or not (or on machines
with other core counts) differed in the last bits, and the pinned trajectories of
``tests/envs/test_trajectories.py`` by up to ~1e-9 relative downstream.  The products whose inner dimension
is long enough to be threaded, the quadrature integrals of the track models (thousands of nodes), run
through :func:`one_thread`.
"""

from __future__ import annotations

import functools

import numpy as np  # noqa: F401  (loaded first: its BLAS is the one the controller below limits)
from threadpoolctl import ThreadpoolController


@functools.lru_cache(maxsize=1)
def _controller() -> ThreadpoolController:
    """The BLAS libraries loaded (numpy's, which computes the integrals' products), found once: a new
    controller scans every loaded library, far dearer than a limit set through this one."""
    return ThreadpoolController()


def one_thread(fn):
    """Decorator: ``fn`` runs with numpy's BLAS (and any other found at the first call) limited to one thread,
    restored after it."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with _controller().limit(limits=1, user_api="blas"):
            return fn(*args, **kwargs)

    return wrapper
