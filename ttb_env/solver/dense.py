"""Small dense linear algebra of the compiled kernels, and views carved from flat buffers.

Pure functions of plain arrays, compiled by numba (:mod:`ttb_env.jit`).
"""

from __future__ import annotations

import numpy as np

from ..jit import jit


@jit()
def _nb_lu(A, perm, n):
    """LU factorisation with partial pivoting of ``A[:n, :n]`` in place (``P A = L U``, unit ``L`` below
    the diagonal); ``perm[:n]`` receives the row order ``P``."""
    for i in range(n):
        perm[i] = i
    for c in range(n):
        p = c
        best = abs(A[c, c])
        for rr in range(c + 1, n):
            if abs(A[rr, c]) > best:
                best = abs(A[rr, c])
                p = rr
        if p != c:
            for cc in range(n):
                tmp = A[c, cc]
                A[c, cc] = A[p, cc]
                A[p, cc] = tmp
            tp = perm[c]
            perm[c] = perm[p]
            perm[p] = tp
        piv = A[c, c]
        for rr in range(c + 1, n):
            fct = A[rr, c] / piv
            A[rr, c] = fct
            if fct != 0.0:
                for cc in range(c + 1, n):
                    A[rr, cc] -= fct * A[c, cc]


@jit(inline="always")
def _nb_lu_solve(LU, perm, b, x, n):
    """``x[:n] = A^{-1} b`` from :func:`_nb_lu`'s factors (``x`` must not be ``b``)."""
    for i in range(n):
        acc = b[perm[i]]
        for k in range(i):
            acc -= LU[i, k] * x[k]
        x[i] = acc
    for i in range(n - 1, -1, -1):
        acc = x[i]
        for k in range(i + 1, n):
            acc -= LU[i, k] * x[k]
        x[i] = acc / LU[i, i]


@jit()
def _nb_gauss_solve(A, b, n, perm, tmp):
    """Solve ``A[:n, :n] x = b[:n]`` in place (``b`` becomes ``x``, ``A`` is overwritten) by Gaussian
    elimination with partial pivoting (:func:`_nb_lu`): the small dense systems of the compiled kernels.
    ``perm`` (int64), ``tmp`` (float64): scratch of at least ``n`` entries."""
    _nb_lu(A, perm, n)
    for i in range(n):
        tmp[i] = b[i]
    _nb_lu_solve(A, perm, tmp, b, n)


# Views of a flat (1-D) buffer ``buf`` from offset ``o``: ``buf[o:o + size]``, given C-order strides by ``as_strided``
# for 2-D .. 4-D rather than by ``reshape`` (numba's ``reshape`` calls a C helper, costly in the short stages of the
# transition).  Each view is an ordinary array that holds a reference to ``buf``.  A view does not check that it lies
# in ``buf``: a check that can raise, made at every view, keeps numba from pruning the views' reference counts, and
# the stages make thousands of views per control interval.  Whoever lays a buffer out checks it once instead: the
# arena by construction (:class:`~ttb_env.envs.schema.Arena`), every carving of scratch at its start
# (:func:`_check_room`).

@jit(inline="always")
def _check_room(buf, n):
    """Refuses a scratch buffer ``buf`` of fewer than ``n`` entries (before views of ``n`` entries are carved)."""
    if buf.shape[0] < n:
        raise ValueError("scratch buffer too small for the arrays carved from it")


@jit(inline="always")
def _view1(buf, o, m):
    """``buf[o:o + m]``."""
    return buf[o:o + m]


@jit(inline="always")
def _view2(buf, o, m1, m2):
    """``buf[o:o + m1 m2]`` as an (m1, m2) C-ordered array."""
    s = buf.itemsize
    return np.lib.stride_tricks.as_strided(buf[o:o + m1 * m2], (m1, m2), (m2 * s, s))


@jit(inline="always")
def _view3(buf, o, m1, m2, m3):
    """``buf[o:o + m1 m2 m3]`` as an (m1, m2, m3) C-ordered array."""
    s = buf.itemsize
    return np.lib.stride_tricks.as_strided(buf[o:o + m1 * m2 * m3], (m1, m2, m3), (m2 * m3 * s, m3 * s, s))


@jit(inline="always")
def _view4(buf, o, m1, m2, m3, m4):
    """``buf[o:o + m1 m2 m3 m4]`` as an (m1, m2, m3, m4) C-ordered array."""
    s = buf.itemsize
    return np.lib.stride_tricks.as_strided(buf[o:o + m1 * m2 * m3 * m4], (m1, m2, m3, m4),
                                           (m2 * m3 * m4 * s, m3 * m4 * s, m4 * s, s))


@jit(inline="always")
def _lead2(a, m1, m2):
    """The first ``m1 m2`` entries of the C-contiguous array ``a`` (in memory order) as an (m1, m2) array."""
    s = a.itemsize
    return np.lib.stride_tricks.as_strided(a, (m1, m2), (m2 * s, s))


@jit(inline="always")
def _lead3(a, m1, m2, m3):
    """The first ``m1 m2 m3`` entries of the C-contiguous array ``a`` (in memory order) as an (m1, m2, m3) array."""
    s = a.itemsize
    return np.lib.stride_tricks.as_strided(a, (m1, m2, m3), (m2 * m3 * s, m3 * s, s))


@jit(inline="always")
def _cut(buf, o, m):
    """``buf[o:o + m]`` and the next offset (scratch carved from one buffer, its room checked by the caller)."""
    return _view1(buf, o, m), o + m


@jit(inline="always")
def _cut2(buf, o, m1, m2):
    """``buf[o:o + m1 m2]`` as an (m1, m2) array and the next offset."""
    return _view2(buf, o, m1, m2), o + m1 * m2


@jit()
def _nb_inv(A, out):
    """``out = A^{-1}`` (small dense ``A``, not modified): :func:`_nb_inv_at` with new scratch."""
    n = A.shape[0]
    _nb_inv_at(A, out, np.empty((n, n)), np.empty(n, np.int64), np.empty(n), np.empty(n))


@jit()
def _nb_inv_at(A, out, LU, perm, e, col):
    """``out = A^{-1}`` (small dense ``A``, not modified): one LU factorisation (:func:`_nb_lu`), then
    the ``n`` unit columns by forward and back substitution (~4/3 n^3 flops).  ``LU`` (n, n), ``perm``
    (n, int64), ``e``, ``col`` (n,): scratch."""
    n = A.shape[0]
    for i in range(n):
        e[i] = 0.0
        for j in range(n):
            LU[i, j] = A[i, j]
    _nb_lu(LU, perm, n)
    for j in range(n):
        e[j] = 1.0
        _nb_lu_solve(LU, perm, e, col, n)
        e[j] = 0.0
        for i in range(n):
            out[i, j] = col[i]
