"""Does stepping envs as a structure of arrays (env index innermost, SIMD across envs) pay on this machine?

    OPENBLAS_NUM_THREADS=1 python benchmarks/soa_experiment.py [--id ttb_env/Line-v1] [--num-envs 64] [--lanes 8 16 32]

An experiment for the batched env (docs/performance.md, "SIMD across envs"): the fast Newmark step of
``ttb_env.solver.step_kernels._nb_env_solve`` (arrow track solve) written again over blocks of ``LANES``
envs with the env index innermost, so that every operation of the step runs across the envs of a block
(``for l in range(LANES)`` innermost: what LLVM vectorises).  The rows ``G, G', G'', Z`` and the
irregularity of each env come from the package's own row kernels (``_nb_line_rows`` / ``_nb_rows``),
copied into the lanes (``block_load``); the state goes back into the envs' rows after the step
(``block_store``).  Envs are grouped by track configuration (one block, one configuration).  On a line the
block step works over every column of the model, while the package's step works in each configuration's
compact columns (``ttb_env.solver.line_kernels``): compare on the single span for the layout alone.

The script checks that the block step gives the package's step (states, contact forces, axle states:
printed relative differences; bit-identical where LLVM fuses the same multiply-adds) and times both in
alternation in one process, per env and solver step, with the block step split into its load (rows,
copies) and its solve.  It is not part of the package: the vector env keeps the package's step, because
on the machine this was written on (2-core AMD EPYC, AVX2, ``dgemm`` ~6 G multiply-adds/s per core) the
block step was slower (docs/performance.md).  Kernels here use numba directly (not ``ttb_env.jit``'s
cache): they compile in every run (~30 s).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numba  # noqa: E402
import numpy as np  # noqa: E402

from ttb_env.solver.dense import _nb_gauss_solve  # noqa: E402
from ttb_env.solver.line_kernels import _nb_line_env_step, _nb_line_rows, _nb_line_steps  # noqa: E402
from ttb_env.solver.step_kernels import _nb_rows, _nb_steps, _nb_workspace_at, _nb_workspace_size  # noqa: E402


def jit():
    """numba's ``njit`` with the package's floating-point options (multiply-adds fused, nothing reordered)."""
    return numba.njit(fastmath={"contract"}, nogil=True)


#: envs of one block (set by ``--lanes`` before the first compilation: numba freezes it into the code)
LANES = 8


@jit()
def lane_work_size(Na, nB, n, ni, Nv, na):
    """Entries of the block scratch (float64) of :func:`lane_work_at`."""
    L = LANES
    per = (5 * Na * nB + 3 * Na + 3 * n + 2 * n + 5 * Na + ni + Nv * ni + nB + Na * Na + Na + n + 2 * Na + ni
           + 2 * Nv * na * na + 2 * Nv * ni * na + 2 * Nv * ni * ni + 2 * Nv * na * ni + 2 * Nv * na * na
           + Nv * ni + Nv * na)
    return per * L + Na * Na + 2 * Na


@jit()
def lane_work_at(buf, Na, nB, n, ni, Nv, na):
    """The block scratch as views of ``buf`` (lanes innermost)."""
    L = LANES
    o = 0
    G = buf[o:o + Na * nB * L].reshape((Na, nB, L)); o += Na * nB * L
    Gd = buf[o:o + Na * nB * L].reshape((Na, nB, L)); o += Na * nB * L
    Gdd = buf[o:o + Na * nB * L].reshape((Na, nB, L)); o += Na * nB * L
    Z = buf[o:o + Na * nB * L].reshape((Na, nB, L)); o += Na * nB * L
    W = buf[o:o + Na * nB * L].reshape((Na, nB, L)); o += Na * nB * L
    r = buf[o:o + Na * L].reshape((Na, L)); o += Na * L
    rd = buf[o:o + Na * L].reshape((Na, L)); o += Na * L
    rdd = buf[o:o + Na * L].reshape((Na, L)); o += Na * L
    q = buf[o:o + n * L].reshape((n, L)); o += n * L
    qd = buf[o:o + n * L].reshape((n, L)); o += n * L
    qdd = buf[o:o + n * L].reshape((n, L)); o += n * L
    u = buf[o:o + n * L].reshape((n, L)); o += n * L
    w = buf[o:o + n * L].reshape((n, L)); o += n * L
    Gw = buf[o:o + Na * L].reshape((Na, L)); o += Na * L
    GuB = buf[o:o + Na * L].reshape((Na, L)); o += Na * L
    GdwB = buf[o:o + Na * L].reshape((Na, L)); o += Na * L
    za = buf[o:o + Na * L].reshape((Na, L)); o += Na * L
    zeta = buf[o:o + Na * L].reshape((Na, L)); o += Na * L
    bi = buf[o:o + ni * L].reshape((ni, L)); o += ni * L
    yi = buf[o:o + Nv * ni * L].reshape((Nv * ni, L)); o += Nv * ni * L
    y0 = buf[o:o + nB * L].reshape((nB, L)); o += nB * L
    small = buf[o:o + Na * Na * L].reshape((Na, Na, L)); o += Na * Na * L
    rhs = buf[o:o + Na * L].reshape((Na, L)); o += Na * L
    q1 = buf[o:o + n * L].reshape((n, L)); o += n * L
    GxB = buf[o:o + Na * L].reshape((Na, L)); o += Na * L
    GdxB = buf[o:o + Na * L].reshape((Na, L)); o += Na * L
    back = buf[o:o + ni * L].reshape((ni, L)); o += ni * L
    Kaa = buf[o:o + Nv * na * na * L].reshape((Nv, na, na, L)); o += Nv * na * na * L
    Caa = buf[o:o + Nv * na * na * L].reshape((Nv, na, na, L)); o += Nv * na * na * L
    Kia = buf[o:o + Nv * ni * na * L].reshape((Nv, ni, na, L)); o += Nv * ni * na * L
    Cia = buf[o:o + Nv * ni * na * L].reshape((Nv, ni, na, L)); o += Nv * ni * na * L
    Cii = buf[o:o + Nv * ni * ni * L].reshape((Nv, ni, ni, L)); o += Nv * ni * ni * L
    Aii_inv = buf[o:o + Nv * ni * ni * L].reshape((Nv, ni, ni, L)); o += Nv * ni * ni * L
    Rm = buf[o:o + Nv * na * ni * L].reshape((Nv, na, ni, L)); o += Nv * na * ni * L
    RAi = buf[o:o + Nv * na * ni * L].reshape((Nv, na, ni, L)); o += Nv * na * ni * L
    Wg = buf[o:o + Nv * na * na * L].reshape((Nv, na, na, L)); o += Nv * na * na * L
    Wgd = buf[o:o + Nv * na * na * L].reshape((Nv, na, na, L)); o += Nv * na * na * L
    fi0 = buf[o:o + Nv * ni * L].reshape((Nv, ni, L)); o += Nv * ni * L
    fa0 = buf[o:o + Nv * na * L].reshape((Nv, na, L)); o += Nv * na * L
    sm = buf[o:o + Na * Na].reshape((Na, Na)); o += Na * Na
    rh = buf[o:o + Na]; o += Na
    tmp = buf[o:o + Na]; o += Na
    lane = (G, Gd, Gdd, Z, W, r, rd, rdd, q, qd, qdd, u, w, Gw, GuB, GdwB, za, zeta, bi, yi, y0, small, rhs, q1,
            GxB, GdxB, back)
    vl = (Kaa, Caa, Kia, Cia, Cii, Aii_inv, Rm, RAi, Wg, Wgd, fi0, fa0)
    return lane, vl, (sm, rh, tmp)


@jit()
def block_load(ev, nl, c, state, veh, work, lane, vl, rows_line, line, tracks, const, table, irr, RB):
    """Rows and state of the block's envs ``ev[:nl]`` (env ``ev[0]`` fills the unused lanes) into the lanes;
    each env's step index advanced (as the single env's step)."""
    q, qd, qdd, step_index = state[0], state[1], state[2], state[3]
    Mi, m_a, Kii, Kia, Kaa, Cii, Cia, Caa, fi0, fa0, Aii_inv, Rm, RAi, Wg, Wgd = veh
    G, Gd, Gdd, Z, W, r, rd, rdd, ql, qdl, qddl = lane[:11]
    Kaal, Caal, Kial, Cial, Ciil, Aiil, Rml, RAil, Wgl, Wgdl, fi0l, fa0l = vl
    wG, wGd, wGdd, wZ, wr, wrd, wrdd = work[0], work[1], work[2], work[3], work[5], work[6], work[7]
    Na, nB = G.shape[0], G.shape[1]
    n = q.shape[1]
    Nv, ni, na = Kaa.shape[1], Kia.shape[2], Kaa.shape[2]
    for l in range(LANES):
        e = ev[l] if l < nl else ev[0]
        if l < nl:
            step_index[e] += 1
        k = step_index[e]
        if rows_line:
            _nb_line_rows(e, k, state, const, line, tracks, irr, work)
        else:
            _nb_rows(e, k, state, const, table, irr, True, work)
        for ax in range(Na):
            for j in range(nB):
                RB[l, 0, ax, j] = wG[ax, j]
                RB[l, 1, ax, j] = wGd[ax, j]
                RB[l, 2, ax, j] = wGdd[ax, j]
                RB[l, 3, ax, j] = wZ[ax, j]
            r[ax, l] = wr[ax]
            rd[ax, l] = wrd[ax]
            rdd[ax, l] = wrdd[ax]
        for j in range(n):
            ql[j, l] = q[e, j]
            qdl[j, l] = qd[e, j]
            qddl[j, l] = qdd[e, j]
        for jv in range(Nv):
            for a in range(na):
                for b in range(na):
                    Kaal[jv, a, b, l] = Kaa[e, jv, a, b]
                    Caal[jv, a, b, l] = Caa[e, jv, a, b]
                    Wgl[jv, a, b, l] = Wg[e, jv, a, b]
                    Wgdl[jv, a, b, l] = Wgd[e, jv, a, b]
                for i in range(ni):
                    Rml[jv, a, i, l] = Rm[e, jv, a, i]
                    RAil[jv, a, i, l] = RAi[e, jv, a, i]
                fa0l[jv, a, l] = fa0[e, jv, a]
            for i in range(ni):
                for a in range(na):
                    Kial[jv, i, a, l] = Kia[e, jv, i, a]
                    Cial[jv, i, a, l] = Cia[e, jv, i, a]
                for j in range(ni):
                    Ciil[jv, i, j, l] = Cii[e, jv, i, j]
                    Aiil[jv, i, j, l] = Aii_inv[e, jv, i, j]
                fi0l[jv, i, l] = fi0[e, jv, i]
    for ax in range(Na):
        for j in range(nB):
            for l in range(LANES):
                G[ax, j, l] = RB[l, 0, ax, j]
                Gd[ax, j, l] = RB[l, 1, ax, j]
                Gdd[ax, j, l] = RB[l, 2, ax, j]
                Z[ax, j, l] = RB[l, 3, ax, j]


@jit()
def block_solve(c, const, Mi, m_a, AR, BB, RR, lane, vl, sc, perm):
    """The Newmark step of the block's lanes given their rows (``_nb_env_solve`` with the arrow track solve of
    configuration ``c``, every operation across the lanes)."""
    G, Gd, Gdd, Z, W, r, rd, rdd, q, qd, qdd, u, w, Gw, GuB, GdwB, za, zeta, bi, yi, y0, small, rhs, q1, \
        GxB, GdxB, back = lane
    Kaa, Caa, Kia, Cia, Cii, Aii_inv, Rm, RAi, Wg, Wgd, fi0, fa0 = vl
    sm, rh, tmp = sc
    dt, a = const[1], const[2]
    Na, nB = G.shape[0], G.shape[1]
    n = q.shape[0]
    Nv, ni, na = Kaa.shape[0], Kia.shape[1], Kaa.shape[1]
    a0, a1, a2, a3, a4, a5 = a[0], a[1], a[2], a[3], a[4], a[5]
    L = q.shape[1]
    for j in range(n):
        for l in range(L):
            u[j, l] = a0 * q[j, l] + a2 * qd[j, l] + a3 * qdd[j, l]
            w[j, l] = a1 * q[j, l] + a4 * qd[j, l] + a5 * qdd[j, l]
    for ax in range(Na):
        for l in range(L):
            Gw[ax, l] = 0.0
            GuB[ax, l] = 0.0
            GdwB[ax, l] = 0.0
        for j in range(nB):
            for l in range(L):
                Gw[ax, l] += G[ax, j, l] * w[j, l]
                GuB[ax, l] += G[ax, j, l] * u[j, l]
                GdwB[ax, l] += Gd[ax, j, l] * w[j, l]
    # ---- vehicle elimination
    for jv in range(Nv):
        oa = jv * na
        oi = nB + jv * ni
        for ka in range(na):
            for l in range(L):
                za[oa + ka, l] = fa0[jv, ka, l]
            for kb in range(na):
                for l in range(L):
                    za[oa + ka, l] += Caa[jv, ka, kb, l] * Gw[oa + kb, l] - Kaa[jv, ka, kb, l] * r[oa + kb, l] \
                        - Caa[jv, ka, kb, l] * rd[oa + kb, l]
            for ki in range(ni):
                for l in range(L):
                    za[oa + ka, l] += Cia[jv, ki, ka, l] * w[oi + ki, l]
            mk = m_a[ka]
            for l in range(L):
                za[oa + ka, l] += mk * (GuB[oa + ka, l] + 2.0 * GdwB[oa + ka, l] - rdd[oa + ka, l])
        for ki in range(ni):
            for l in range(L):
                bi[ki, l] = fi0[jv, ki, l]
            for kj in range(ni):
                mij = Mi[ki, kj]
                for l in range(L):
                    bi[ki, l] += mij * u[oi + kj, l] + Cii[jv, ki, kj, l] * w[oi + kj, l]
            for ka in range(na):
                for l in range(L):
                    bi[ki, l] += Cia[jv, ki, ka, l] * Gw[oa + ka, l] - Kia[jv, ki, ka, l] * r[oa + ka, l] \
                        - Cia[jv, ki, ka, l] * rd[oa + ka, l]
        for ki in range(ni):
            for l in range(L):
                yi[jv * ni + ki, l] = 0.0
            for kj in range(ni):
                for l in range(L):
                    yi[jv * ni + ki, l] += Aii_inv[jv, ki, kj, l] * bi[kj, l]
        for ka in range(na):
            for l in range(L):
                zeta[oa + ka, l] = za[oa + ka, l]
            for ki in range(ni):
                for l in range(L):
                    zeta[oa + ka, l] -= RAi[jv, ka, ki, l] * bi[ki, l]
        for ka in range(na):
            mk = m_a[ka]
            for j in range(nB):
                for l in range(L):
                    W[oa + ka, j, l] = mk * Gdd[oa + ka, j, l]
            for kb in range(na):
                for j in range(nB):
                    for l in range(L):
                        W[oa + ka, j, l] += Wg[jv, ka, kb, l] * G[oa + kb, j, l] + Wgd[jv, ka, kb, l] * Gd[oa + kb, j, l]
    # ---- track solve by the arrow structure (configuration c): y0 = A0^{-1} (M_B u + C_B w)
    mbb = BB.shape[2]
    mrr = nB - mbb
    for r_ in range(mrr):
        rr0, rr1 = RR[c, 0, r_], RR[c, 1, r_]
        for l in range(L):
            y0[mbb + r_, l] = rr0 * u[mbb + r_, l] + rr1 * w[mbb + r_, l]
    for i_ in range(mbb):
        for r_ in range(mrr):
            ar0, ar1 = AR[c, 0, i_, r_], AR[c, 1, i_, r_]
            for l in range(L):
                y0[mbb + r_, l] += ar0 * u[i_, l] + ar1 * w[i_, l]
    for i_ in range(mbb):
        for l in range(L):
            q1[i_, l] = 0.0
        for k_ in range(mbb):
            b0, b1 = BB[c, 0, i_, k_], BB[c, 1, i_, k_]
            for l in range(L):
                q1[i_, l] += b0 * u[k_, l] + b1 * w[k_, l]
        for r_ in range(mrr):
            ar0, ar1, ar2, rr = AR[c, 0, i_, r_], AR[c, 1, i_, r_], AR[c, 2, i_, r_], RR[c, 2, r_]
            for l in range(L):
                q1[i_, l] += ar0 * u[mbb + r_, l] + ar1 * w[mbb + r_, l] - ar2 * rr * y0[mbb + r_, l]
    for i_ in range(mbb):
        for l in range(L):
            y0[i_, l] = 0.0
        for k_ in range(mbb):
            b2 = BB[c, 2, i_, k_]
            for l in range(L):
                y0[i_, l] += b2 * q1[k_, l]
    for i_ in range(mbb):
        for r_ in range(mrr):
            ar2 = AR[c, 2, i_, r_]
            for l in range(L):
                y0[mbb + r_, l] -= ar2 * y0[i_, l]
    for r_ in range(mrr):
        rr2 = RR[c, 2, r_]
        for l in range(L):
            y0[mbb + r_, l] *= rr2
    for ax in range(Na):
        for j in range(nB):
            for l in range(L):
                y0[j, l] += Z[ax, j, l] * zeta[ax, l]
    # ---- Woodbury capacitance system, then q_B
    for aa in range(Na):
        for l in range(L):
            rhs[aa, l] = 0.0
        for j in range(nB):
            for l in range(L):
                rhs[aa, l] += W[aa, j, l] * y0[j, l]
        for bb in range(Na):
            for l in range(L):
                small[aa, bb, l] = 0.0
            for j in range(nB):
                for l in range(L):
                    small[aa, bb, l] += W[aa, j, l] * Z[bb, j, l]
        for l in range(L):
            small[aa, aa, l] += 1.0
    for l in range(L):
        for aa in range(Na):
            rh[aa] = rhs[aa, l]
            for bb in range(Na):
                sm[aa, bb] = small[aa, bb, l]
        _nb_gauss_solve(sm, rh, Na, perm, tmp)
        for aa in range(Na):
            rhs[aa, l] = rh[aa]
    for j in range(nB):
        for l in range(L):
            q1[j, l] = y0[j, l]
    for ax in range(Na):
        for j in range(nB):
            for l in range(L):
                q1[j, l] -= Z[ax, j, l] * rhs[ax, l]
    # ---- back-substitution of the vehicle DOFs
    for ax in range(Na):
        for l in range(L):
            GxB[ax, l] = 0.0
            GdxB[ax, l] = 0.0
        for j in range(nB):
            for l in range(L):
                GxB[ax, l] += G[ax, j, l] * q1[j, l]
                GdxB[ax, l] += Gd[ax, j, l] * q1[j, l]
    for jv in range(Nv):
        oa = jv * na
        for ki in range(ni):
            for l in range(L):
                back[ki, l] = 0.0
            for ka in range(na):
                for l in range(L):
                    back[ki, l] += Rm[jv, ka, ki, l] * GxB[oa + ka, l] + Cia[jv, ki, ka, l] * GdxB[oa + ka, l]
        for ki in range(ni):
            for l in range(L):
                q1[nB + jv * ni + ki, l] = yi[jv * ni + ki, l]
            for kj in range(ni):
                for l in range(L):
                    q1[nB + jv * ni + ki, l] -= Aii_inv[jv, ki, kj, l] * back[kj, l]
    # ---- Newmark update
    for j in range(n):
        for l in range(L):
            qdd1 = a0 * (q1[j, l] - q[j, l]) - a2 * qd[j, l] - a3 * qdd[j, l]
            qd[j, l] = qd[j, l] + dt * (0.5 * qdd[j, l] + 0.5 * qdd1)
            qdd[j, l] = qdd1
            q[j, l] = q1[j, l]
    # ---- contact kinematics (G'' q_new into za) and forces (into rhs); axle state in GxB, GdxB
    for ax in range(Na):
        for l in range(L):
            za[ax, l] = 0.0
        for j in range(nB):
            for l in range(L):
                za[ax, l] += Gdd[ax, j, l] * q1[j, l]
    for ax in range(Na):
        for l in range(L):
            gx = GxB[ax, l]
            gdx = GdxB[ax, l]
            GxB[ax, l] = gx + r[ax, l]
            GdxB[ax, l] = gdx + a1 * gx - Gw[ax, l] + rd[ax, l]
            za[ax, l] = za[ax, l] + 2.0 * (a1 * gdx - GdwB[ax, l]) + a0 * gx - GuB[ax, l] + rdd[ax, l]
    for jv in range(Nv):
        oa = jv * na
        oi = nB + jv * ni
        for ka in range(na):
            ax = oa + ka
            mk = m_a[ka]
            for l in range(L):
                rhs[ax, l] = fa0[jv, ka, l] - mk * za[ax, l]
            for ki in range(ni):
                for l in range(L):
                    rhs[ax, l] -= Cia[jv, ki, ka, l] * qd[oi + ki, l] + Kia[jv, ki, ka, l] * q[oi + ki, l]
            for kb in range(na):
                for l in range(L):
                    rhs[ax, l] -= Caa[jv, ka, kb, l] * GdxB[oa + kb, l] + Kaa[jv, ka, kb, l] * GxB[oa + kb, l]


@jit()
def block_store(ev, nl, state, lane, cout, xout):
    """The block's new state, axle state and contact forces back into the envs' rows."""
    q, qd, qdd = state[0], state[1], state[2]
    ql, qdl, qddl = lane[8], lane[9], lane[10]
    GxB, GdxB, rhs = lane[24], lane[25], lane[22]
    n = q.shape[1]
    Na = GxB.shape[0]
    for l in range(nl):
        e = ev[l]
        for j in range(n):
            q[e, j] = ql[j, l]
            qd[e, j] = qdl[j, l]
            qdd[e, j] = qddl[j, l]
        for ax in range(Na):
            xout[0, e, 0, ax] = GxB[ax, l]
            xout[0, e, 1, ax] = GdxB[ax, l]
            cout[0, e, ax] = rhs[ax, l]


@jit()
def run_blocks(M, EV, NL, CB, state, veh, work, lane, vl, rows_line, line, tracks, const, table, irr, sc, perm, cout,
               xout, what, RB, stracks):
    """``M`` steps of the blocks (EV (nb, LANES), NL (nb,), CB (nb,)); ``what``: 0 all, 1 load only, 2 solve only;
    ``tracks``: the row kernels', ``stracks = (AR, BB, RR)``: the arrow blocks over every column (the block solve's)."""
    for m in range(M):
        for b in range(EV.shape[0]):
            if what != 2:
                block_load(EV[b], NL[b], CB[b], state, veh, work, lane, vl, rows_line, line, tracks, const, table, irr, RB)
            if what != 1:
                block_solve(CB[b], const, veh[0], veh[1], stracks[0], stracks[1], stracks[2], lane, vl, sc, perm)
            if what == 0:
                block_store(EV[b], NL[b], state, lane, cout, xout)


def blocks_of(cfg, N, is_line):
    """Blocks of at most ``LANES`` envs of one configuration each: ``EV`` (nb, LANES) env indices (unused lanes
    0), ``NL`` (nb,) envs per block, ``CB`` (nb,) configurations."""
    order = np.argsort(cfg, kind="stable") if is_line else np.arange(N)
    ev, nl, cb = [], [], []
    i = 0
    while i < N:
        c = cfg[order[i]] if is_line else 0
        j = i
        while j < N and j - i < LANES and (not is_line or cfg[order[j]] == c):
            j += 1
        row = np.zeros(LANES, np.int64)
        row[:j - i] = order[i:j]
        ev.append(row)
        nl.append(j - i)
        cb.append(int(c))
        i = j
    return np.array(ev), np.array(nl, np.int64), np.array(cb, np.int64)


def experiment(env_id, N, steps, rounds):
    """Equality and timings of the block step against the package's step for ``N`` envs of ``env_id``."""
    import gymnasium as gym

    import ttb_env  # noqa: F401

    v = gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point")
    v.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(30):  # settings and states away from the start
        v.step(rng.uniform(-1, 1, (N,) + v.single_action_space.shape).astype(np.float32))
    s = v.unwrapped.core.solver
    is_line = hasattr(s, "cfg")
    args = s.kernel_args(1)
    if is_line:
        _, state, const, line, tracks, veh, irr, outs = args
        table = (np.zeros((2, 5, 1)), np.zeros((2, 3, 1)), np.zeros(2), np.zeros(1), 0.0, 0.0, 0.0, 0.0, 1, 1)
        ltracks = tracks
        stracks = (s.AR, s.BB, s.RR)  # (the package's step packs them on each configuration's compact columns)
    else:
        _, state, const, table, track, veh, irr, outs = args
        if not track[4]:
            raise SystemExit(f"{env_id}: the block step has only the arrow track solve (this id uses another)")
        line = (np.zeros(N, np.int64), 1.0, np.zeros(1), np.zeros(1), np.zeros(1, np.int64), np.zeros(1),
                np.zeros(1, np.int64), np.zeros(1, np.int64), np.zeros((1, 2, 5, 1)), np.zeros((1, 2)),
                np.zeros((1, 1)), np.zeros((1, 6)), np.zeros(1, np.int64), np.zeros(1, np.int64),
                np.zeros(1, np.int64), np.zeros((1, 1), np.int64), np.zeros((1, 1), np.int64))
        ltracks = (track[5][None], track[6][None], track[7][None], np.zeros((1, 1, 1)))
        stracks = ltracks[:3]
    Na, nB, n, ni, Nv = s.Na, s.nB, s.n, s.n_i, s.Nv
    na = veh[4].shape[2]
    nf, nint = _nb_workspace_size(Na, nB, n, ni, Nv)
    wbufs = (np.zeros(nf), np.zeros(nint, np.int64))
    work = _nb_workspace_at(*wbufs, Na, nB, n, ni, Nv)
    lbuf = np.zeros(lane_work_size(Na, nB, n, ni, Nv, na))
    lane, vl, sc = lane_work_at(lbuf, Na, nB, n, ni, Nv, na)
    perm, RB = np.zeros(Na, np.int64), np.zeros((LANES, 4, Na, nB))
    cout, xout = np.zeros((1, N, Na)), np.zeros((1, N, 2, Na))
    EV, NL, CB = blocks_of(line[0], N, is_line)
    save = [a.copy() for a in (s.q, s.qd, s.qdd, s.step_index)]

    def restore():
        for a, b in zip((s.q, s.qd, s.qdd, s.step_index), save):
            a[...] = b

    def block_steps(m, what=0):
        run_blocks(m, EV, NL, CB, state, veh, work, lane, vl, is_line, line, ltracks, const, table, irr, sc, perm,
                   cout, xout, what, RB, stracks)

    def package_steps(m):
        (_nb_line_steps if is_line else _nb_steps)(m, *args[1:])

    # ---- equality: 3 steps of each, the package's with its contact and axle outputs
    refc, refx = np.zeros((1, N, Na)), np.zeros((1, N, 2, Na))
    outs_r = (refc, True, np.zeros((1, 1, 1)), False, np.zeros((1, 1, 1)), False, refx, True)
    d2, d3 = np.zeros((1, 1)), np.zeros((1, 1, 1))
    restore()
    for _ in range(3):
        if is_line:
            for e in range(N):
                _nb_line_env_step(e, 0, *wbufs, state, const, line, tracks, veh, irr, outs_r, d2, d3)
        else:
            _nb_steps(1, state, const, table, track, veh, irr, outs_r)
    ref = [a.copy() for a in (s.q, s.qd, s.qdd)]
    restore()
    t0 = time.perf_counter()
    block_steps(3)
    compile_s = time.perf_counter() - t0
    rel = lambda a, b: float(np.abs(a - b).max() / max(np.abs(a).max(), 1e-300))  # noqa: E731
    diffs = {k: rel(a, b) for k, a, b in zip(("q", "qd", "qdd"), ref, (s.q, s.qd, s.qdd))}
    diffs.update(contact=rel(refc, cout), axle=rel(refx, xout))
    # ---- timings in alternation (us per env and solver step)
    package_steps(1)
    t_pkg, t_blk, t_load, t_solve = [], [], [], []
    for _ in range(rounds):
        for what, out in ((0, t_blk), (1, t_load), (2, t_solve)):
            restore()
            t0 = time.perf_counter()
            block_steps(steps, what)
            out.append((time.perf_counter() - t0) / (steps * N) * 1e6)
        restore()
        t0 = time.perf_counter()
        package_steps(steps)
        t_pkg.append((time.perf_counter() - t0) / (steps * N) * 1e6)
    restore()
    return dict(blocks=len(NL), lanes_used=float(NL.sum() / (len(NL) * LANES)), compile_s=compile_s, diffs=diffs,
                package=min(t_pkg), block=min(t_blk), load=min(t_load), solve=min(t_solve))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--id", default="ttb_env/Line-v1")
    ap.add_argument("--num-envs", type=int, default=64)
    ap.add_argument("--lanes", type=int, default=16, help="envs per block (default %(default)s)")
    ap.add_argument("--steps", type=int, default=10, help="solver steps per timed run")
    ap.add_argument("--rounds", type=int, default=5, help="alternating rounds (the best of each is printed)")
    a = ap.parse_args()
    if a.lanes < 1 or a.num_envs < 1:
        raise SystemExit(f"--lanes = {a.lanes}, --num-envs = {a.num_envs} are invalid: valid range is [1, inf)")
    global LANES
    LANES = a.lanes
    import llvmlite.binding as llvm

    r = experiment(a.id, a.num_envs, a.steps, a.rounds)
    print(f"{a.id}: {a.num_envs} envs in {r['blocks']} blocks of {LANES} lanes ({100 * r['lanes_used']:.0f} % "
          f"of the lanes used); CPU {llvm.get_host_cpu_name()}, load average {os.getloadavg()[0]:.1f}; "
          f"compilation {r['compile_s']:.0f} s")
    print("block step against the package's step, relative to each quantity's largest magnitude: "
          + ", ".join(f"{k} {v:.1e}" for k, v in r["diffs"].items()))
    print("| step (best of the alternating rounds) | us per env and solver step |")
    print("|---|---|")
    print(f"| package (one env after another, vectorised over the track DOFs) | {r['package']:.2f} |")
    print(f"| block of {LANES} envs, SIMD across envs | {r['block']:.2f} (x{r['package'] / r['block']:.2f}) |")
    print(f"| - its load (each env's rows by the package's kernel, copies into the lanes) | {r['load']:.2f} |")
    print(f"| - its solve (across the lanes) | {r['solve']:.2f} |")


if __name__ == "__main__":
    main()
