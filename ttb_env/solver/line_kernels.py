"""The compiled Newmark step over a line (the ring rail of :mod:`ttb_env.physics.line_track`).

The step of one env is :func:`~ttb_env.solver.step_kernels._nb_env_solve` (the same algorithm as the
single span's) after :func:`_nb_line_rows`, which builds the axle rows of the env's configuration (the
spans in the model):

* the ring's Fourier columns by the recurrence ``e^{i n theta} = e^{i (n-1) theta} e^{i theta}``
  (exact to ~n round-offs; no table);
* each span's ``psi`` columns by quintic Hermite interpolation of its span type's table (the
  :class:`~ttb_env.solver.batched.ShapeTable` of ``psi`` alone, on ``[-L_psi, lb + L_psi]``);
* ``Z = (A0^{-1} G^T)^T`` by the configuration's arrow structure (Schur complement on the span modes):
  ``x_b = S^{-1} (g_b - A_br D^{-1} g_r)``, ``x_r = D^{-1} (g_r - A_br^T x_b)``.

``line = (cfg, P, rk, ramp_, rsin, sxs, stype, scol, Dpsi, px, ph, pseg, cj0, cj1)``: each env's
configuration (N,), the ring's circumference [m], wavenumbers (mr,) [1/m], amplitudes (mr,) and sine flags
(mr,), each span's left support [m], type and first column in ``q_B`` (n_spans,), the span types' tables
(n_types, n_nodes, 5, mb), nodes (n_types, n_nodes), interval lengths (n_types, n_nodes - 1) and grids
``(L_psi, lb, hL, hB, nL, nBr)`` (n_types, 6), and each configuration's spans ``cj0 <= j < cj1`` (n_cfg,).
``tracks = (AR, BB, RR, EZ)`` stacked over the configurations: the arrow blocks of
:class:`~ttb_env.solver.batched.BatchedCMSSolver` and ``EZ = A_br D^{-1}`` (n_cfg, mb, mr).
"""

from __future__ import annotations

import numpy as np

from ..jit import jit, prange
from .step_kernels import (_nb_env_solve, _nb_hermite_at, _nb_irr_axle, _nb_keep, _nb_ramp, _nb_workspace_at,
                           _nb_workspace_size)


@jit()
def _nb_line_rows(e, k, state, const, line, tracks, irr, work):
    """Axle rows ``G, G', G''`` (Na, nB), ``Z`` and the irregularity of env ``e`` at its step ``k``."""
    speed, x0, t_start = state[4], state[5], state[6]
    d, dt, ramp, wlo, whi = const[0], const[1], const[3], const[4], const[5]
    cfg, P, rk, ramp_, rsin, sxs, stype, scol, Dpsi, px, ph, pseg, cj0, cj1 = line
    AR, BB, RR, EZ = tracks
    G, Gd, Gdd, Z, r, rd, rdd, wt, tmp = work[0], work[1], work[2], work[3], work[5], work[6], work[7], work[24], \
        work[29]
    c = cfg[e]
    nB = G.shape[1]
    Na = d.shape[0]
    mr = rk.shape[0]
    mbt = nB - mr
    mb = Dpsi.shape[3]
    v = speed[e]
    vv = v * v
    t = t_start[e] + dt * k
    s0, s1, sg = _nb_ramp(e, t, t_start, ramp, irr[5])
    for ax in range(Na):
        x = x0[e] + v * t - d[ax]
        _nb_irr_axle(e, ax, x, v, s0, s1, sg, ramp, irr, r, rd, rdd)
        for j in range(nB):
            G[ax, j] = 0.0
            Gd[ax, j] = 0.0
            Gdd[ax, j] = 0.0
        if not (x >= wlo and x <= whi):
            for j in range(nB):
                Z[ax, j] = 0.0
            continue
        # ---- the ring's Fourier columns
        xm = x - P * np.floor(x / P)
        th = 2.0 * np.pi * xm / P
        c1, s1_ = np.cos(th), np.sin(th)
        cn, sn = 1.0, 0.0
        G[ax, mbt] = ramp_[0]
        for i in range(1, mr):
            if rsin[i] == 0:  # cos of harmonic n = (i + 1) // 2: advance the rotation
                cn, sn = cn * c1 - sn * s1_, sn * c1 + cn * s1_
                A, kk = ramp_[i], rk[i]
                G[ax, mbt + i] = A * cn
                Gd[ax, mbt + i] = -v * A * kk * sn
                Gdd[ax, mbt + i] = -vv * A * kk * kk * cn
            else:
                A, kk = ramp_[i], rk[i]
                G[ax, mbt + i] = A * sn
                Gd[ax, mbt + i] = v * A * kk * cn
                Gdd[ax, mbt + i] = -vv * A * kk * kk * sn
        # ---- the psi columns of the spans in the model whose support holds the axle
        for j in range(cj0[c], cj1[c]):
            ty = stype[j]
            L, lb = pseg[ty, 0], pseg[ty, 1]
            xi = x - sxs[j]
            if xi < -L or xi > lb + L:
                continue
            i = _nb_hermite_at(xi, 1.0, L, lb, pseg[ty, 2], pseg[ty, 3], int(pseg[ty, 4]), int(pseg[ty, 5]),
                               px[ty], ph[ty], wt[ax])
            w0, w1, w2, w3, w4, w5 = wt[ax, 0], wt[ax, 1], wt[ax, 2], wt[ax, 3], wt[ax, 4], wt[ax, 5]
            o = scol[j]
            for m in range(mb):
                g0 = w0 * Dpsi[ty, i, 0, m] + w1 * Dpsi[ty, i, 1, m] + w2 * Dpsi[ty, i, 2, m] + \
                    w3 * Dpsi[ty, i + 1, 0, m] + w4 * Dpsi[ty, i + 1, 1, m] + w5 * Dpsi[ty, i + 1, 2, m]
                g1 = w0 * Dpsi[ty, i, 1, m] + w1 * Dpsi[ty, i, 2, m] + w2 * Dpsi[ty, i, 3, m] + \
                    w3 * Dpsi[ty, i + 1, 1, m] + w4 * Dpsi[ty, i + 1, 2, m] + w5 * Dpsi[ty, i + 1, 3, m]
                g2 = w0 * Dpsi[ty, i, 2, m] + w1 * Dpsi[ty, i, 3, m] + w2 * Dpsi[ty, i, 4, m] + \
                    w3 * Dpsi[ty, i + 1, 2, m] + w4 * Dpsi[ty, i + 1, 3, m] + w5 * Dpsi[ty, i + 1, 4, m]
                G[ax, o + m] += g0
                Gd[ax, o + m] += v * g1
                Gdd[ax, o + m] += vv * g2
        # ---- Z = A0^{-1} G^T by the arrow structure of the configuration (inner loops over contiguous rows);
        # the slots of spans not in the model are decoupled and at rest: their rows of Z are zero
        for ib in range(mbt):
            Z[ax, ib] = 0.0
        for j in range(cj0[c], cj1[c]):
            for ib in range(scol[j], scol[j] + mb):
                acc = G[ax, ib]
                for ir in range(mr):
                    acc -= EZ[c, ib, ir] * G[ax, mbt + ir]
                tmp[ib] = acc
        for j in range(cj0[c], cj1[c]):
            for ib in range(scol[j], scol[j] + mb):
                acc = 0.0
                for j2 in range(cj0[c], cj1[c]):
                    for kb in range(scol[j2], scol[j2] + mb):
                        acc += BB[c, 2, ib, kb] * tmp[kb]
                Z[ax, ib] = acc
        for ir in range(mr):
            Z[ax, mbt + ir] = G[ax, mbt + ir]
        for j in range(cj0[c], cj1[c]):
            for ib in range(scol[j], scol[j] + mb):
                zb = Z[ax, ib]
                for ir in range(mr):
                    Z[ax, mbt + ir] -= AR[c, 2, ib, ir] * zb
        for ir in range(mr):
            Z[ax, mbt + ir] *= RR[c, 2, ir]


@jit()
def _nb_line_env_step(e, s, work, state, const, line, tracks, veh, irr, outs, dummy2, dummy3):
    """Step ``s`` of env ``e`` over the line: its rows in its configuration, then the common solve."""
    step_index = state[3]
    k = step_index[e] + 1
    step_index[e] = k
    _nb_line_rows(e, k, state, const, line, tracks, irr, work)
    c = line[0][e]
    AR, BB, RR = tracks[0], tracks[1], tracks[2]
    _nb_env_solve(e, s, work, state, const, (dummy2, dummy2, False, dummy3, True, AR[c], BB[c], RR[c]), veh, outs)


@jit()
def _nb_line_env(e, n_steps, state, const, line, tracks, veh, irr, outs):
    """``n_steps`` steps of env ``e`` over the line (scratch allocated once)."""
    nB = state[0].shape[1] - veh[2].shape[1] * veh[2].shape[2]
    Na = const[0].shape[0]
    Nv = veh[2].shape[1]
    ni = veh[2].shape[2]
    n = state[0].shape[1]
    nf, nint = _nb_workspace_size(Na, nB, n, ni, Nv)
    buf, ibuf = np.empty(nf), np.empty(nint, np.int64)
    work = _nb_workspace_at(buf, ibuf, Na, nB, n, ni, Nv)
    dummy2, dummy3 = np.zeros((1, 1)), np.zeros((1, 1, 1))
    for s in range(n_steps):
        _nb_line_env_step(e, s, work, state, const, line, tracks, veh, irr, outs, dummy2, dummy3)
    _nb_keep(buf)
    _nb_keep(ibuf)


@jit()
def _nb_line_steps(n_steps, state, const, line, tracks, veh, irr, outs):
    """:func:`_nb_line_env` for every env in turn."""
    for e in range(state[0].shape[0]):
        _nb_line_env(e, n_steps, state, const, line, tracks, veh, irr, outs)


@jit(parallel=True)
def _nb_line_steps_par(n_steps, state, const, line, tracks, veh, irr, outs):
    """:func:`_nb_line_steps` with the envs spread over numba's threads."""
    for e in prange(state[0].shape[0]):
        _nb_line_env(e, n_steps, state, const, line, tracks, veh, irr, outs)
