"""The compiled Newmark step over a line (the ring rail of :mod:`ttb_env.physics.line_track`).

The step of one env is :func:`~ttb_env.solver.step_kernels._nb_env_solve` (the same algorithm as the
single span's) after :func:`_nb_line_rows_c`, which builds the axle rows of the env's configuration (the
spans in the model):

* the ring's Fourier columns by the recurrence ``e^{i n theta} = e^{i (n-1) theta} e^{i theta}``
  (exact to ~n round-offs; no table);
* each span's ``psi`` columns by quintic Hermite interpolation of its span type's table (the
  :class:`~ttb_env.solver.tables.ShapeTable` of ``psi`` alone, on ``[-L_psi, lb + L_psi]``);
* ``Z = (A0^{-1} G^T)^T`` by the configuration's arrow structure (Schur complement on the span modes):
  ``x_b = S^{-1} (g_b - A_br D^{-1} g_r)``, ``x_r = D^{-1} (g_r - A_br^T x_b)``.

A configuration moves only the modes of its spans (``cmb[c]`` of the ``mbt`` slot columns; 0.7 spans on average
on the default line) and the ring: the slots outside it are decoupled and at rest.  The step therefore works
in the configuration's *compact* columns (its slots' modes in the order of the full columns, then the ring):
rows, arrow blocks and a compact copy of the env's state, written back after the solve, so that no sum runs
over the zero columns (the same sums as over the full columns, less their zero terms).

``line = (cfg, P, rk, ramp_, rsin, sxs, stype, scol, Dpsi, px, ph, pseg, cj0, cj1, cmb, cmap, ccol)``: each
env's configuration (N,), the ring's circumference [m], wavenumbers (mr,) [1/m], amplitudes (mr,) and sine
flags (mr,), each span's left support [m], type and first column in ``q_B`` (n_spans,), the span types'
tables (n_types, n_nodes, 5, mb), nodes (n_types, n_nodes), interval lengths (n_types, n_nodes - 1) and grids
``(L_psi, lb, hL, hB, nL, nBr)`` (n_types, 6), each configuration's spans ``cj0 <= j < cj1`` (n_cfg,), its
modes in the model ``cmb`` (n_cfg,), their full columns ``cmap`` (n_cfg, mbt) and the compact first column of
each of its spans ``ccol`` (n_cfg, max spans).  ``tracks = (AR, BB, RR, EZ)`` stacked over the configurations:
the arrow blocks of :class:`~ttb_env.solver.batched.BatchedCMSSolver` and ``EZ = A_br D^{-1}`` on the
configuration's compact columns, packed at the start of each configuration's row
(:meth:`~ttb_env.solver.batched_line.BatchedLineSolver.compact_blocks`; ``RR`` (n_cfg, 3, mr) as it is).
"""

from __future__ import annotations

import numpy as np

from ..jit import jit, prange
from .dense import _cut2, _lead2, _lead3
from .step_kernels import _nb_env_solve, _nb_hermite_at, _nb_irr_axle, _nb_ramp, _nb_workspace_at, _nb_workspace_size


@jit()
def _nb_line_rows_c(e, k, state, const, line, tracks, irr, work):
    """Axle rows ``G, G', G''`` (Na, nc), ``Z`` and the irregularity of env ``e`` at its step ``k``, in the compact
    columns of its configuration ``c``: the modes of its slots in the model (``cmb[c]``, in the order of the
    full columns ``cmap[c]``), then the ring's ``mr``; ``work`` carved for ``nB = nc``."""
    speed, x0, t_start = state[4], state[5], state[6]
    d, dt, ramp, wlo, whi = const[0], const[1], const[3], const[4], const[5]
    cfg, P, rk, ramp_, rsin, sxs, stype, scol, Dpsi, px, ph, pseg, cj0, cj1, cmb, cmap, ccol = line
    AR, BB, RR, EZ = tracks
    G, Gd, Gdd, Z, r, rd, rdd, wt, tmp = work[0], work[1], work[2], work[3], work[5], work[6], work[7], work[24], \
        work[28]
    c = cfg[e]
    nc = G.shape[1]
    Na = d.shape[0]
    mr = rk.shape[0]
    mbc = nc - mr
    mb = Dpsi.shape[3]
    ARc, BBc, EZc = _compact_blocks(AR, BB, EZ, c, mbc)
    v = speed[e]
    vv = v * v
    t = t_start[e] + dt * k
    s0, s1, sg = _nb_ramp(e, t, t_start, ramp, irr[5])
    for ax in range(Na):
        x = x0[e] + v * t - d[ax]
        _nb_irr_axle(e, ax, x, v, s0, s1, sg, ramp, irr, r, rd, rdd)
        for j in range(nc):
            G[ax, j] = 0.0
            Gd[ax, j] = 0.0
            Gdd[ax, j] = 0.0
        if not (x >= wlo and x <= whi):
            for j in range(nc):
                Z[ax, j] = 0.0
            continue
        # ---- the ring's Fourier columns
        xm = x - P * np.floor(x / P)
        th = 2.0 * np.pi * xm / P
        c1, s1_ = np.cos(th), np.sin(th)
        cn, sn = 1.0, 0.0
        G[ax, mbc] = ramp_[0]
        for i in range(1, mr):
            if rsin[i] == 0:  # cos of harmonic n = (i + 1) // 2: advance the rotation
                cn, sn = cn * c1 - sn * s1_, sn * c1 + cn * s1_
                A, kk = ramp_[i], rk[i]
                G[ax, mbc + i] = A * cn
                Gd[ax, mbc + i] = -v * A * kk * sn
                Gdd[ax, mbc + i] = -vv * A * kk * kk * cn
            else:
                A, kk = ramp_[i], rk[i]
                G[ax, mbc + i] = A * sn
                Gd[ax, mbc + i] = v * A * kk * cn
                Gdd[ax, mbc + i] = -vv * A * kk * kk * sn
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
            o = ccol[c, j - cj0[c]]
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
        # ---- Z = A0^{-1} G^T by the arrow structure of the configuration (inner loops over contiguous rows;
        # the spans in the order of the line, each sum as over the full columns)
        for j in range(cj0[c], cj1[c]):
            oc = ccol[c, j - cj0[c]]
            for ib in range(oc, oc + mb):
                acc = G[ax, ib]
                for ir in range(mr):
                    acc -= EZc[ib, ir] * G[ax, mbc + ir]
                tmp[ib] = acc
        for j in range(cj0[c], cj1[c]):
            oc = ccol[c, j - cj0[c]]
            for ib in range(oc, oc + mb):
                acc = 0.0
                for j2 in range(cj0[c], cj1[c]):
                    oc2 = ccol[c, j2 - cj0[c]]
                    for kb in range(oc2, oc2 + mb):
                        acc += BBc[2, ib, kb] * tmp[kb]
                Z[ax, ib] = acc
        for ir in range(mr):
            Z[ax, mbc + ir] = G[ax, mbc + ir]
        for j in range(cj0[c], cj1[c]):
            oc = ccol[c, j - cj0[c]]
            for ib in range(oc, oc + mb):
                zb = Z[ax, ib]
                for ir in range(mr):
                    Z[ax, mbc + ir] -= ARc[2, ib, ir] * zb
        for ir in range(mr):
            Z[ax, mbc + ir] *= RR[c, 2, ir]


@jit(inline="always")
def _compact_blocks(AR, BB, EZ, c, mbc):
    """The arrow blocks of configuration ``c`` on its ``mbc`` modes in the model: ``(3, mbc, mr)``,
    ``(3, mbc, mbc)``, ``(mbc, mr)`` C-contiguous views of the start of the rows ``AR[c]``, ``BB[c]``, ``EZ[c]``
    (:meth:`~ttb_env.solver.batched_line.BatchedLineSolver.compact_blocks` packs them there)."""
    mr = AR.shape[3]
    return _lead3(AR[c], 3, mbc, mr), _lead3(BB[c], 3, mbc, mbc), _lead2(EZ[c], mbc, mr)


@jit(inline="always")
def _full_col(cmap, c, jj, mbc, nc, mbt, nB):
    """The full column (or DOF) of compact column ``jj`` of configuration ``c``: its ``mbc`` span modes
    (``cmap[c]``), then the ring's (from ``mbt``), then the vehicle DOFs (from ``nB``)."""
    if jj < mbc:
        return cmap[c, jj]
    if jj < nc:
        return mbt + jj - mbc
    return nB + jj - nc


@jit()
def _nb_line_rows(e, k, state, const, line, tracks, irr, work):
    """Axle rows ``G, G', G''`` (Na, nB), ``Z`` and the irregularity of env ``e`` at its step ``k`` over every
    column of the line's model (zero in the slots outside the configuration): :func:`_nb_line_rows_c`
    spread to the full columns (the start of an episode and a switch of configuration read them)."""
    cfg, rk, cmb, cmap = line[0], line[2], line[14], line[15]
    c = cfg[e]
    Na, nB = work[0].shape[0], work[0].shape[1]
    mr = rk.shape[0]
    mbc = cmb[c]
    nc = mbc + mr
    mbt = nB - mr
    full = (work[0], work[1], work[2], work[3])
    comp = (_lead2(work[0], Na, nc), _lead2(work[1], Na, nc), _lead2(work[2], Na, nc), _lead2(work[3], Na, nc))
    _nb_line_rows_c(e, k, state, const, line, tracks, irr, comp + work[4:])
    for p in range(4):  # (in place, from the end: every full position lies at or after its compact one)
        F, Cm = full[p], comp[p]
        for ax in range(Na - 1, -1, -1):
            for jj in range(nc - 1, -1, -1):
                F[ax, _full_col(cmap, c, jj, mbc, nc, mbt, nB)] = Cm[ax, jj]
            for f in range(mbt):
                on = False
                for jj in range(mbc):
                    if cmap[c, jj] == f:
                        on = True
                if not on:
                    F[ax, f] = 0.0


@jit()
def _nb_line_env_step(e, s, fbuf, ibuf, state, const, line, tracks, veh, irr, outs, dummy2, dummy3):
    """Step ``s`` of env ``e`` over the line: its rows in the compact columns of its configuration, the common
    solve on a compact copy of its state (the slots outside the configuration are decoupled and at rest: they
    stay zero), the state back.  ``fbuf``, ``ibuf``: scratch of :func:`_nb_workspace_size` for the full model."""
    q, qd, qdd, step_index = state[0], state[1], state[2], state[3]
    k = step_index[e] + 1
    step_index[e] = k
    cfg, rk, cmb, cmap = line[0], line[2], line[14], line[15]
    c = cfg[e]
    mr = rk.shape[0]
    mbc = cmb[c]
    nc = mbc + mr
    Na = const[0].shape[0]
    Nv, ni = veh[2].shape[1], veh[2].shape[2]
    n = q.shape[1]
    nv = Nv * ni
    nB = n - nv
    mbt = nB - mr
    ncs = nc + nv
    work = _nb_workspace_at(fbuf, ibuf, Na, nc, ncs, ni, Nv)  # (carved for the compact sizes)
    qc, o = _cut2(work[29], 0, 1, ncs)  # (the compact state as row 0 of (1, ncs) arrays)
    qdc, o = _cut2(work[29], o, 1, ncs)
    qddc, o = _cut2(work[29], o, 1, ncs)
    _nb_line_rows_c(e, k, state, const, line, tracks, irr, work)
    for jj in range(ncs):
        f = _full_col(cmap, c, jj, mbc, nc, mbt, nB)
        qc[0, jj] = q[e, f]
        qdc[0, jj] = qd[e, f]
        qddc[0, jj] = qdd[e, f]
    ARc, BBc, _ = _compact_blocks(tracks[0], tracks[1], tracks[3], c, mbc)
    _nb_env_solve(e, 0, s, work, (qc, qdc, qddc), const, (dummy2, dummy2, False, dummy3, True, ARc, BBc,
                                                              tracks[2][c]), veh, outs)
    for jj in range(ncs):
        f = _full_col(cmap, c, jj, mbc, nc, mbt, nB)
        q[e, f] = qc[0, jj]
        qd[e, f] = qdc[0, jj]
        qdd[e, f] = qddc[0, jj]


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
    dummy2, dummy3 = np.zeros((1, 1)), np.zeros((1, 1, 1))
    for s in range(n_steps):
        _nb_line_env_step(e, s, buf, ibuf, state, const, line, tracks, veh, irr, outs, dummy2, dummy3)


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
