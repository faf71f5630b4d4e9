"""Compiled kernels of the irregularity profiles (:mod:`ttb_env.physics.irregularity`): the complex amplitudes
and the cubic-spline sweeps, numpy's operations in numpy's order, no fused multiply-adds (the same numbers)."""

from __future__ import annotations

import math

import numpy as np

from ..jit import jit


@jit(contract=False)
def _nb_phasors(amplitude, phase):
    """The complex amplitudes ``c_k = A_k cos(phi_k) + i A_k sin(phi_k)`` [m], shape (N,), of amplitudes ``A_k``
    [m] and phases ``phi_k`` [rad] (N,): numpy's ``A * np.cos(phi)``, ``A * np.sin(phi)`` (the same libm
    functions; each pair by one ``sincos``)."""
    c = np.empty(phase.shape[0], np.complex128)
    for k in range(phase.shape[0]):
        c[k] = complex(amplitude[k] * math.cos(phase[k]), amplitude[k] * math.sin(phase[k]))
    return c


@jit()
def _nb_solve_141(b, n_exact, gamma):
    """``ttb_env.physics.irregularity._solve_1_4_1`` compiled: the Thomas sweeps of ``tridiag(1, 4, 1) x
    = b`` with the exact pivots on the first ``n_exact`` rows and their limit ``gamma`` beyond."""
    n = b.shape[0]
    k = min(n, n_exact)
    g = np.empty(k)
    delta = np.empty(n)
    prev = 0.0
    gam = 0.0
    for i in range(n):
        if i < k:
            gam = 1.0 / (4.0 - gam)
            g[i] = gam
            prev = gam * (b[i] - prev)
        else:
            prev = gamma * b[i] - gamma * prev
        delta[i] = prev
    x = np.empty(n)
    x[n - 1] = delta[n - 1]
    for i in range(n - 2, -1, -1):
        x[i] = delta[i] - (g[i] if i < k else gamma) * x[i + 1]
    return x


@jit(contract=False)
def _nb_clamped_spline(y, h, s0, s1, n_exact, gamma):
    """The PPoly coefficients (4, n - 1) of ``ttb_env.physics.irregularity.clamped_spline_uniform`` (values
    ``y`` (n,) on a uniform grid of spacing ``h`` [m], end slopes ``s0, s1``), compiled: numpy's operations
    in numpy's order, no fused multiply-adds, the node slopes by :func:`_nb_solve_141` (the same numbers)."""
    n = y.shape[0]
    rhs = np.empty(n - 2)
    for i in range(n - 2):
        rhs[i] = 3.0 * (y[i + 2] - y[i]) / h
    rhs[0] -= s0
    rhs[n - 3] -= s1
    mi = _nb_solve_141(rhs, n_exact, gamma)
    c = np.empty((4, n - 1))
    for i in range(n - 1):
        m0 = s0 if i == 0 else mi[i - 1]
        m1 = s1 if i == n - 2 else mi[i]
        slope = (y[i + 1] - y[i]) / h
        t = (m0 + m1 - 2.0 * slope) / h
        c[0, i] = t / h
        c[1, i] = (slope - m0) / h - t
        c[2, i] = m0
        c[3, i] = y[i]
    return c
