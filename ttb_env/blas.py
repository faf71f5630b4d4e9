"""BLAS results that do not depend on its thread count.

A multithreaded BLAS (OpenBLAS, MKL) may split a long product into a different order of sums for
each thread count, so the same model built on two machines (or with ``OPENBLAS_NUM_THREADS`` set or
not) differed in the last bits, and the pinned trajectories of ``tests/test_trajectories.py`` by up to
~1e-9 relative downstream.  The products whose inner dimension is long enough to be threaded, the
quadrature integrals of the track models (thousands of nodes), run through :func:`one_thread`: one
``threadpoolctl`` limit per model build, whose cost (~0.3 ms) is paid once per model, not per step.
"""

from __future__ import annotations

import functools

from threadpoolctl import threadpool_limits


def one_thread(fn):
    """Decorator: ``fn`` runs with every loaded BLAS limited to one thread (restored after it)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with threadpool_limits(limits=1, user_api="blas"):
            return fn(*args, **kwargs)

    return wrapper
