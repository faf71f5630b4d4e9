"""The compiled Newmark step of :class:`~ttb_env.solver.batched.BatchedCMSSolver`: one env's step as
loops (``_nb_env_step``), its drivers (``_nb_env``, ``_nb_steps``, ``_nb_steps_par``), the axle rows by
quintic Hermite interpolation of the shape table (``_nb_rows``) and the vehicle blocks of a suspension setting
(``_nb_blocks``).

Pure functions of plain arrays, compiled by numba (:mod:`ttb_env.jit`); the exact
:class:`~ttb_env.solver.cms.CMSSolver` is the reference they are tested against.
"""

from __future__ import annotations

import numpy as np

from ..jit import jit, prange
from .dense import _check_room, _cut, _cut2, _nb_gauss_solve, _nb_inv_at


@jit()
def _nb_workspace_size(Na, nB, n, ni, Nv):
    """``(floats, ints)`` of the scratch of :func:`_nb_workspace_at` (in its order; its last ``3 n`` floats hold the
    line's compact copy of ``q, q', q''``, :func:`~ttb_env.solver.line_kernels._nb_line_env_step`)."""
    nf = 5 * Na * nB + 3 * Na + 2 * n + 5 * Na + ni + Nv * ni + nB + Na * Na + Na + n + 2 * Na + ni + 6 * Na \
        + nB * nB + max(Na, nB)
    return nf + 3 * n, Na + max(Na, nB)


@jit(inline="always")
def _nb_workspace_at(buf, ibuf, Na, nB, n, ni, Nv):
    """Scratch arrays of :func:`_nb_env_step` as views of ``buf`` (float64) and ``ibuf`` (int64), of at
    least :func:`_nb_workspace_size` entries (the compiled interval keeps them in its packed arena, so
    that a call allocates nothing; smaller buffers are refused)."""
    nf, nint = _nb_workspace_size(Na, nB, n, ni, Nv)
    _check_room(buf, nf)
    _check_room(ibuf, nint)
    o = 0
    G, o = _cut2(buf, o, Na, nB)
    Gd, o = _cut2(buf, o, Na, nB)
    Gdd, o = _cut2(buf, o, Na, nB)
    Z, o = _cut2(buf, o, Na, nB)
    W, o = _cut2(buf, o, Na, nB)
    r, o = _cut(buf, o, Na)
    rd, o = _cut(buf, o, Na)
    rdd, o = _cut(buf, o, Na)
    u, o = _cut(buf, o, n)
    w, o = _cut(buf, o, n)
    Gw, o = _cut(buf, o, Na)
    GuB, o = _cut(buf, o, Na)
    GdwB, o = _cut(buf, o, Na)
    za, o = _cut(buf, o, Na)
    zeta, o = _cut(buf, o, Na)
    bi, o = _cut(buf, o, ni)
    yi, o = _cut(buf, o, Nv * ni)
    y0, o = _cut(buf, o, nB)
    small, o = _cut2(buf, o, Na, Na)
    rhs, o = _cut(buf, o, Na)
    q1, o = _cut(buf, o, n)
    GxB, o = _cut(buf, o, Na)
    GdxB, o = _cut(buf, o, Na)
    back, o = _cut(buf, o, ni)
    wt, o = _cut2(buf, o, Na, 6)
    Aeff, o = _cut2(buf, o, nB, nB)
    tmp, o = _cut(buf, o, max(Na, nB))
    qs, o = _cut(buf, o, 3 * n)
    node, oi = _cut(ibuf, 0, Na)
    perm, oi = _cut(ibuf, oi, max(Na, nB))
    return (G, Gd, Gdd, Z, W, r, rd, rdd, u, w, Gw, GuB, GdwB, za, zeta, bi, yi, y0, small, rhs, q1, GxB, GdxB, back, wt,
            Aeff, node, perm, tmp, qs)


@jit(inline="always")
def _nb_ramp(e, t, t_start, ramp, irract):
    """Fade-in factor ``s = sin^2(pi t' / 2T)`` of env ``e``'s irregularity at time ``t`` [s] and its first two
    time derivatives (zeros without a ramp or an irregularity)."""
    s0 = s1 = sg = 0.0
    if ramp > 0.0 and irract[e]:  # fade-in factor sin^2 of the irregularity and its time derivatives
        tt = t - t_start[e]
        tau = min(max(tt, 0.0), ramp)
        om = np.pi / (2.0 * ramp)
        s0 = np.sin(om * tau) ** 2
        s1 = om * np.sin(2 * om * tau) if tt < ramp else 0.0
        sg = 2 * om * om * np.cos(2 * om * tau) if tt < ramp else 0.0
    return s0, s1, sg


@jit(inline="always")
def _nb_irr_axle(e, ax, x, v, s0, s1, sg, ramp, irr, r, rd, rdd):
    """Irregularity ``r, r', r''`` [m, m/s, m/s^2] of env ``e`` under axle ``ax`` at ``x`` [m] from its spline
    (times the fade-in factor ``s0`` and its rates ``s1``, ``sg`` where ``ramp > 0``), into ``r, rd, rdd``."""
    irrC, irrxb, irrn, irrx0, irrh, irract = irr
    if irract[e]:
        m = irrn[e]
        jj = int(np.floor((x - irrx0[e]) / irrh[e]))
        if jj < 0:
            jj = 0
        elif jj > m - 1:
            jj = m - 1
        for _ in range(3):
            if x < irrxb[e, jj] and jj > 0:
                jj -= 1
            elif x >= irrxb[e, jj + 1] and jj < m - 1:
                jj += 1
        sl = x - irrxb[e, jj]
        c3, c2, c1, c0 = irrC[e, jj, 0], irrC[e, jj, 1], irrC[e, jj, 2], irrC[e, jj, 3]
        s2 = sl * sl
        rv = c0 + c1 * sl + c2 * s2 + c3 * (s2 * sl)
        r1 = v * (c1 + c2 * sl * 2.0 + c3 * s2 * 3.0)
        r2 = v * v * (c2 * 2.0 + c3 * sl * 6.0)
        if ramp > 0.0:
            r[ax] = s0 * rv
            rd[ax] = s0 * r1 + s1 * rv
            rdd[ax] = s0 * r2 + 2 * s1 * r1 + sg * rv
        else:
            r[ax] = rv
            rd[ax] = r1
            rdd[ax] = r2
    else:
        r[ax] = 0.0
        rd[ax] = 0.0
        rdd[ax] = 0.0


@jit(inline="always")
def _nb_hermite_at(x, on, l0, lb, hL, hB, nL, nBr, tx, th, wt):
    """Interval ``i`` (returned) of ``x`` [m] in a shape table's grid (``nL`` intervals of ``hL`` on ``[-l0, 0]``,
    ``nBr`` of ``hB`` on ``[0, lb]``, ``nL`` of ``hL`` on ``[lb, lb + l0]``; nodes ``tx``, lengths ``th``) and its
    quintic Hermite weights times ``on`` into ``wt`` (6,) (:func:`~ttb_env.solver.tables.hermite_weights`)."""
    n_int = th.shape[0]
    if x < 0.0:
        f = (x + l0) / hL
    elif x < lb:
        f = nL + x / hB
    else:
        f = nL + nBr + (x - lb) / hL
    i = int(np.floor(f))
    if i < 0:
        i = 0
    elif i > n_int - 1:
        i = n_int - 1
    h = th[i]
    tl = (x - tx[i]) / h
    t2 = tl * tl
    t3 = t2 * tl
    t4 = t3 * tl
    t5 = t4 * tl
    wt[0] = on * (1.0 - 10.0 * t3 + 15.0 * t4 - 6.0 * t5)
    wt[1] = on * (h * (tl - 6.0 * t3 + 8.0 * t4 - 3.0 * t5))
    wt[2] = on * (h * h * 0.5 * (t2 - 3.0 * t3 + 3.0 * t4 - t5))
    wt[3] = on * (10.0 * t3 - 15.0 * t4 + 6.0 * t5)
    wt[4] = on * (h * (-4.0 * t3 + 7.0 * t4 - 3.0 * t5))
    wt[5] = on * (h * h * 0.5 * (t3 - 2.0 * t4 + t5))
    return i


@jit()
def _nb_rows(e, k, state, const, table, irr, want_z, work):
    """Axle rows of env ``e`` at its step ``k``: ``G = S(x_a)``, ``Gd = v S'``, ``Gdd = v^2 S''`` (Na, nB)
    by quintic Hermite interpolation of the shape table ``D`` (zero outside the window), ``Z = (A0^{-1}
    S^T)^T`` from ``Zn`` if ``want_z``, and the irregularity ``r, rd, rdd`` [m, m/s, m/s^2] under the
    axles from its spline (with the fade-in factor); ``wt`` (Na, 6), ``node`` (Na,) scratch."""
    q, qd, qdd, step_index, speed, x0, t_start = state
    d, dt, a, ramp, wlo, whi = const
    D, Zn, tx, th, l0, lb, hL, hB, nL, nBr = table
    irract = irr[5]
    G, Gd, Gdd, Z, r, rd, rdd, wt, node = work[0], work[1], work[2], work[3], work[5], work[6], work[7], work[24], \
        work[26]
    nB = D.shape[2]
    Na = d.shape[0]
    v = speed[e]
    t = t_start[e] + dt * k
    s0, s1, sg = _nb_ramp(e, t, t_start, ramp, irract)
    # (two passes: first the scalar work of every axle (node, Hermite weights, irregularity), whose
    # iterations are independent, then the interpolation of the rows, vectorised over the track DOFs)
    vv = v * v
    for ax in range(Na):
        x = x0[e] + v * t - d[ax]
        on = 1.0 if (x >= wlo and x <= whi and x >= -l0 and x <= lb + l0) else 0.0
        node[ax] = _nb_hermite_at(x, on, l0, lb, hL, hB, nL, nBr, tx, th, wt[ax])
        _nb_irr_axle(e, ax, x, v, s0, s1, sg, ramp, irr, r, rd, rdd)
    for ax in range(Na):
        i = node[ax]
        w0, w1, w2, w3, w4, w5 = wt[ax, 0], wt[ax, 1], wt[ax, 2], wt[ax, 3], wt[ax, 4], wt[ax, 5]
        for j in range(nB):
            g0 = w0 * D[i, 0, j] + w1 * D[i, 1, j] + w2 * D[i, 2, j] + \
                w3 * D[i + 1, 0, j] + w4 * D[i + 1, 1, j] + w5 * D[i + 1, 2, j]
            g1 = w0 * D[i, 1, j] + w1 * D[i, 2, j] + w2 * D[i, 3, j] + \
                w3 * D[i + 1, 1, j] + w4 * D[i + 1, 2, j] + w5 * D[i + 1, 3, j]
            g2 = w0 * D[i, 2, j] + w1 * D[i, 3, j] + w2 * D[i, 4, j] + \
                w3 * D[i + 1, 2, j] + w4 * D[i + 1, 3, j] + w5 * D[i + 1, 4, j]
            G[ax, j] = g0
            Gd[ax, j] = v * g1
            Gdd[ax, j] = vv * g2
        if want_z:
            for j in range(nB):
                Z[ax, j] = w0 * Zn[i, 0, j] + w1 * Zn[i, 1, j] + w2 * Zn[i, 2, j] + \
                    w3 * Zn[i + 1, 0, j] + w4 * Zn[i + 1, 1, j] + w5 * Zn[i + 1, 2, j]


@jit()
def _nb_env_step(e, s, work, state, const, table, track, veh, irr, outs):
    """Step ``s`` (index into the history outputs) of env ``e``: one Newmark step (the algorithm of
    ``CMSSolver._kernel`` with tabulated shapes); ``work`` from :func:`_nb_workspace_at`.  The arguments are
    grouped (tuples, unpacked below): ``state = (q, q', q'', step_index, speed, x0, t_start)``, ``const = (d,
    dt, a, ramp, wlo, whi)`` (axle distances, time step, Newmark coefficients, irregularity fade-in, shape
    window), ``table`` (the shape table and its grid), ``track`` (the track solve's maps), ``veh`` (the vehicle
    blocks), ``irr`` (the irregularity splines), ``outs = (cout, want_c, qout, want_q, aout, want_a, xout,
    want_x)`` (optional histories of contact forces, states, accelerations and axle states)."""
    step_index = state[3]
    k = step_index[e] + 1
    step_index[e] = k
    # ---- axle rows by quintic Hermite interpolation, irregularity by its spline
    _nb_rows(e, k, state, const, table, irr, not track[2], work)
    _nb_env_solve(e, e, s, work, state, const, track, veh, outs)


@jit(inline="always")
def _nb_env_solve(e, es, s, work, state, const, track, veh, outs):
    """The Newmark step of env ``e`` given its axle rows ``G, G', G'', Z`` and irregularity ``r, r', r''`` in
    ``work`` at the new step (the rest of :func:`_nb_env_step`, shared with the line's step): predictors,
    elimination of the vehicle DOFs, the track solve, back-substitution, update, histories and contact.  The state
    ``q, q', q''`` is row ``es`` of ``state``'s arrays (``e`` for the single span; the line passes a compact copy of
    the DOFs its configuration moves), everything else (vehicle blocks, outputs) row ``e``."""
    q, qd, qdd = state[0], state[1], state[2]
    d, dt, a = const[0], const[1], const[2]
    T_M, T_C, direct, TR, arrow, AR, BB, RR = track
    Mi, m_a, Kii, Kia, Kaa, Cii, Cia, Caa, fi0, fa0, Aii_inv, Rm, RAi, Wg, Wgd = veh
    cout, want_c, qout, want_q, aout, want_a, xout, want_x = outs
    nB = work[0].shape[1]
    Na = d.shape[0]
    Nv = Kii.shape[1]
    ni = Kii.shape[2]
    na = Kaa.shape[2]
    n = q.shape[1]
    a0, a1, a2, a3, a4, a5 = a[0], a[1], a[2], a[3], a[4], a[5]
    G, Gd, Gdd, Z, W, r, rd, rdd, u, w, Gw, GuB, GdwB, za, zeta, bi, yi, y0, small, rhs, q1, GxB, GdxB, back, wt, \
        Aeff, node, perm, tmp, _qs = work
    # ---- Newmark predictors
    for j in range(n):
        u[j] = a0 * q[es, j] + a2 * qd[es, j] + a3 * qdd[es, j]
        w[j] = a1 * q[es, j] + a4 * qd[es, j] + a5 * qdd[es, j]
    # G w, G' w, G u over the track DOFs
    for ax in range(Na):
        gw = gdw = gu = 0.0
        for j in range(nB):
            gw += G[ax, j] * w[j]
            gdw += Gd[ax, j] * w[j]
            gu += G[ax, j] * u[j]
        Gw[ax], GdwB[ax], GuB[ax] = gw, gdw, gu
    # ---- vehicle elimination, per vehicle
    for jv in range(Nv):
        oa = jv * na
        oi = nB + jv * ni
        for ka in range(na):
            acc = fa0[e, jv, ka]
            for kb in range(na):
                acc += Caa[e, jv, ka, kb] * Gw[oa + kb] - Kaa[e, jv, ka, kb] * r[oa + kb] \
                    - Caa[e, jv, ka, kb] * rd[oa + kb]
            for ki in range(ni):
                acc += Cia[e, jv, ki, ka] * w[oi + ki]
            acc += m_a[ka] * (GuB[oa + ka] + 2.0 * GdwB[oa + ka] - rdd[oa + ka])
            za[oa + ka] = acc
        for ki in range(ni):
            acc = fi0[e, jv, ki]
            for kj in range(ni):
                acc += Mi[ki, kj] * u[oi + kj] + Cii[e, jv, ki, kj] * w[oi + kj]
            for ka in range(na):
                acc += Cia[e, jv, ki, ka] * Gw[oa + ka] - Kia[e, jv, ki, ka] * r[oa + ka] \
                    - Cia[e, jv, ki, ka] * rd[oa + ka]
            bi[ki] = acc
        for ki in range(ni):
            acc = 0.0
            for kj in range(ni):
                acc += Aii_inv[e, jv, ki, kj] * bi[kj]
            yi[jv * ni + ki] = acc
        for ka in range(na):
            acc = za[oa + ka]
            for ki in range(ni):
                acc -= RAi[e, jv, ka, ki] * bi[ki]
            zeta[oa + ka] = acc
        # W rows of this vehicle
        for ka in range(na):
            mk = m_a[ka]
            for j in range(nB):
                W[oa + ka, j] = mk * Gdd[oa + ka, j]
            for kb in range(na):
                wg = Wg[e, jv, ka, kb]
                wgd = Wgd[e, jv, ka, kb]
                for j in range(nB):
                    W[oa + ka, j] += wg * G[oa + kb, j] + wgd * Gd[oa + kb, j]
    # ---- track solve
    if direct:
        # track, direct: (A0 + G^T W) xB = M_B uB + C_B wB + G^T zeta, Gaussian elimination (nB x nB);
        # cost O(Na nB^2 + nB^3), linear in the number of axles (for Na > ~nB cheaper than Woodbury)
        for j in range(nB):
            acc = 0.0
            for l in range(nB):
                acc += TR[1, j, l] * u[l] + TR[2, j, l] * w[l]
            q1[j] = acc
            for l in range(nB):
                Aeff[j, l] = TR[0, j, l]
        for ax in range(Na):
            zt = zeta[ax]
            for j in range(nB):
                gj = G[ax, j]
                q1[j] += gj * zt
                for l in range(nB):
                    Aeff[j, l] += gj * W[ax, l]
        _nb_gauss_solve(Aeff, q1, nB, perm, tmp)
    else:
        # track: y0 = T_M uB + T_C wB + Z^T zeta  (T_M uB + T_C wB = A0^{-1} (M_B uB + C_B wB))
        if arrow:  # O(mb mr): arrow-structured M_B, C_B, A0 (Schur complement S on the bridge modes)
            mbb = BB.shape[1]
            mrr = nB - mbb
            # b_r = M_rr u_r + C_rr w_r + M_br^T u_b + C_br^T w_b (the rail-mode loop inside: contiguous rows
            # of AR, every sum still in the order i = 0, 1, ...)
            for r_ in range(mrr):
                y0[mbb + r_] = RR[0, r_] * u[mbb + r_] + RR[1, r_] * w[mbb + r_]
            for i_ in range(mbb):
                ui = u[i_]
                wi = w[i_]
                for r_ in range(mrr):
                    y0[mbb + r_] += AR[0, i_, r_] * ui + AR[1, i_, r_] * wi
            # t = b_b - A_br D^{-1} b_r, with b_b = M_bb u_b + C_bb w_b + M_br u_r + C_br w_r
            for i_ in range(mbb):  # (the bridge-mode loop inside: mb independent sums)
                q1[i_] = 0.0
            for k_ in range(mbb):
                for i_ in range(mbb):
                    q1[i_] += BB[0, i_, k_] * u[k_] + BB[1, i_, k_] * w[k_]
            for r_ in range(mrr):
                ur = u[mbb + r_]
                wr = w[mbb + r_]
                rr = RR[2, r_]
                yr = y0[mbb + r_]
                for i_ in range(mbb):
                    q1[i_] += AR[0, i_, r_] * ur + AR[1, i_, r_] * wr - AR[2, i_, r_] * rr * yr
            for i_ in range(mbb):  # x_b = S^{-1} t (t in q1 as scratch)
                acc = 0.0
                for k_ in range(mbb):
                    acc += BB[2, i_, k_] * q1[k_]
                y0[i_] = acc
            for i_ in range(mbb):  # x_r = D^{-1} (b_r - A_br^T x_b)
                xb = y0[i_]
                for r_ in range(mrr):
                    y0[mbb + r_] -= AR[2, i_, r_] * xb
            for r_ in range(mrr):
                y0[mbb + r_] *= RR[2, r_]
        else:
            for j in range(nB):
                acc = 0.0
                for l in range(nB):
                    acc += T_M[j, l] * u[l] + T_C[j, l] * w[l]
                y0[j] = acc
        for ax in range(Na):
            zt = zeta[ax]
            for j in range(nB):
                y0[j] += Z[ax, j] * zt
        # Woodbury capacitance system (I + W Z^T) s = W y0 (Na x Na), Gaussian elimination with partial pivoting
        for aa in range(Na):  # (row aa of W Z^T accumulated over j: every sum in the order j = 0, 1, ...)
            for bb in range(Na):
                small[aa, bb] = 0.0
            c = 0.0
            for j in range(nB):
                wj = W[aa, j]
                for bb in range(Na):
                    small[aa, bb] += wj * Z[bb, j]
                c += wj * y0[j]
            small[aa, aa] += 1.0
            rhs[aa] = c
        _nb_gauss_solve(small, rhs, Na, perm, tmp)
        for j in range(nB):
            q1[j] = y0[j]
        for ax in range(Na):
            ra = rhs[ax]
            for j in range(nB):
                q1[j] -= Z[ax, j] * ra
    # ---- back-substitution of the vehicle DOFs
    # G x, G' x and, for the contact forces below, G'' x (into za, free from here on)
    for ax in range(Na):
        gx = gdx = gddx = 0.0
        for j in range(nB):
            gx += G[ax, j] * q1[j]
            gdx += Gd[ax, j] * q1[j]
            gddx += Gdd[ax, j] * q1[j]
        GxB[ax], GdxB[ax], za[ax] = gx, gdx, gddx
    for jv in range(Nv):
        oa = jv * na
        for ki in range(ni):
            acc = 0.0
            for ka in range(na):
                acc += Rm[e, jv, ka, ki] * GxB[oa + ka] + Cia[e, jv, ki, ka] * GdxB[oa + ka]
            back[ki] = acc
        for ki in range(ni):
            acc = yi[jv * ni + ki]
            for kj in range(ni):
                acc -= Aii_inv[e, jv, ki, kj] * back[kj]
            q1[nB + jv * ni + ki] = acc
    # ---- Newmark update
    for j in range(n):
        qdd1 = a0 * (q1[j] - q[es, j]) - a2 * qd[es, j] - a3 * qdd[es, j]
        qd[es, j] = qd[es, j] + dt * (0.5 * qdd[es, j] + 0.5 * qdd1)
        qdd[es, j] = qdd1
        q[es, j] = q1[j]
    if want_q:
        for j in range(n):
            qout[s, e, j] = q[es, j]
    if want_a:
        for j in range(n):
            aout[s, e, j] = qdd[es, j]
    # ---- contact kinematics and forces
    if want_c or want_x:  # axle state and contact forces (Eq. 21) with the new state and rows
        # G q'_new = a1 G q_new - G w and G q''_new = a0 G q_new - G u (Newmark: q'_new = a1 q_new - w,
        # q''_new = a0 q_new - u), with G q_new, G' q_new from the back-substitution and G w, G u, G' w
        # from the predictors: one new product (G'' q_new) per axle instead of six
        for jv in range(Nv):
            oa = jv * na
            oi = nB + jv * ni
            for ka in range(na):
                ax = oa + ka
                sgddq = za[ax]
                gx = GxB[ax]
                gdx = GdxB[ax]
                GxB[ax] = gx + r[ax]
                GdxB[ax] = gdx + a1 * gx - Gw[ax] + rd[ax]
                rhs[ax] = sgddq + 2.0 * (a1 * gdx - GdwB[ax]) + a0 * gx - GuB[ax] + rdd[ax]
                if want_x:
                    xout[s, e, 0, ax] = GxB[ax]
                    xout[s, e, 1, ax] = GdxB[ax]
            if not want_c:
                continue
            for ka in range(na):
                ax = oa + ka
                acc = fa0[e, jv, ka] - m_a[ka] * rhs[ax]
                for ki in range(ni):
                    acc -= Cia[e, jv, ki, ka] * qd[es, oi + ki] + Kia[e, jv, ki, ka] * q[es, oi + ki]
                for kb in range(na):
                    acc -= Caa[e, jv, ka, kb] * GdxB[oa + kb] + Kaa[e, jv, ka, kb] * GxB[oa + kb]
                cout[s, e, ka + oa] = acc


@jit()
def _nb_env(e, n_steps, state, const, table, track, veh, irr, outs):
    """``n_steps`` Newmark steps of env ``e`` (scratch allocated once); the arguments as
    :func:`_nb_env_step`'s."""
    nB = table[0].shape[2]
    Na = const[0].shape[0]
    Nv = veh[2].shape[1]
    ni = veh[2].shape[2]
    n = state[0].shape[1]
    nf, nint = _nb_workspace_size(Na, nB, n, ni, Nv)
    buf, ibuf = np.empty(nf), np.empty(nint, np.int64)
    work = _nb_workspace_at(buf, ibuf, Na, nB, n, ni, Nv)
    for s in range(n_steps):
        _nb_env_step(e, s, work, state, const, table, track, veh, irr, outs)


@jit()
def _nb_steps(n_steps, state, const, table, track, veh, irr, outs):
    """:func:`_nb_env` for every env in turn."""
    for e in range(state[0].shape[0]):
        _nb_env(e, n_steps, state, const, table, track, veh, irr, outs)


@jit(parallel=True)
def _nb_steps_par(n_steps, state, const, table, track, veh, irr, outs):
    """:func:`_nb_steps` with the envs spread over numba's threads (each env writes only its rows)."""
    for e in prange(state[0].shape[0]):
        _nb_env(e, n_steps, state, const, table, track, veh, irr, outs)


@jit()
def _nb_loads(e, setting, fi0, fa0):
    """The load vectors ``fi0, fa0`` (N, Nv, n_i / n_a) of env ``e``: gravity and preload ``f0 + B^T ((k - k0)
    Delta_s)`` minus the extra element forces ``B^T f_el`` (bump stops; zeros add nothing), ``setting`` as in
    :func:`_nb_blocks`."""
    k, c, B, k0, delta_s, f0, f_el = setting
    n_e, n_v = B.shape
    ni = fi0.shape[2]
    for jv in range(k.shape[1]):
        for i in range(n_v):
            acc = f0[i]
            for el in range(n_e):
                acc += B[el, i] * (k[e, jv, el] - k0[el]) * delta_s[el]
            for el in range(n_e):
                acc -= B[el, i] * f_el[e, jv, el]
            if i < ni:
                fi0[e, jv, i] = acc
            else:
                fa0[e, jv, i - ni] = acc


@jit()
def _nb_blocks(e, setting, veh, a0, a1, scratch):
    """Vehicle blocks ``veh`` (as :func:`_nb_env_step`'s) of env ``e`` from its ``setting = (k, c, B, k0,
    delta_s, f0, f_el)`` (``k, c`` [N/m, N s/m], ``f_el`` [N] (N, Nv, n_e)): the formulas of
    ``BatchedCMSSolver._build_train_blocks``, the loads by :func:`_nb_loads`.
    ``scratch = (Kv, Cv, Aii, inv, LU, perm, e1, col)``: ``Kv, Cv`` (n_v, n_v), ``Aii, inv``, ``LU`` (n_i, n_i),
    ``perm`` (n_i, int64), ``e1``, ``col`` (n_i,)."""
    k, c, B = setting[0], setting[1], setting[2]
    Mi, m_a, Kii, Kia, Kaa, Cii, Cia, Caa, fi0, fa0, Aii_inv, Rm, RAi, Wg, Wgd = veh
    Kv, Cv, Aii, inv, LU, perm, e1, col = scratch
    n_e, n_v = B.shape
    Nv = k.shape[1]
    ni = Kii.shape[2]
    na = Kaa.shape[2]
    for jv in range(Nv):
        for i in range(n_v):
            for j in range(n_v):
                Kv[i, j] = 0.0
                Cv[i, j] = 0.0
        for el in range(n_e):  # K_v = sum_el k_el b_el b_el^T (likewise C_v); b_el is sparse
            ke = k[e, jv, el]
            ce = c[e, jv, el]
            for i in range(n_v):
                bi = B[el, i]
                if bi != 0.0:
                    for j in range(n_v):
                        bb = bi * B[el, j]
                        Kv[i, j] += bb * ke
                        Cv[i, j] += bb * ce
        for i in range(ni):
            for j in range(ni):
                Kii[e, jv, i, j] = Kv[i, j]
                Cii[e, jv, i, j] = Cv[i, j]
                Aii[i, j] = Kv[i, j] + a0 * Mi[i, j] + a1 * Cv[i, j]
            for j in range(na):
                Kia[e, jv, i, j] = Kv[i, ni + j]
                Cia[e, jv, i, j] = Cv[i, ni + j]
        for i in range(na):
            for j in range(na):
                Kaa[e, jv, i, j] = Kv[ni + i, ni + j]
                Caa[e, jv, i, j] = Cv[ni + i, ni + j]
        _nb_inv_at(Aii, inv, LU, perm, e1, col)
        for i in range(ni):
            for j in range(ni):
                Aii_inv[e, jv, i, j] = inv[i, j]
        for a in range(na):          # R = (Kia + a1 Cia)^T, RAi = R Aii^{-1}
            for i in range(ni):
                Rm[e, jv, a, i] = Kv[i, ni + a] + a1 * Cv[i, ni + a]
            for i in range(ni):
                acc = 0.0
                for j in range(ni):
                    acc += Rm[e, jv, a, j] * inv[j, i]
                RAi[e, jv, a, i] = acc
        for a in range(na):          # Wg = Kaa + a1 Caa + a0 Ma - RAi R^T ; Wgd = Caa + 2 a1 Ma - RAi Cia
            for b in range(na):
                s1 = 0.0
                s2 = 0.0
                for i in range(ni):
                    s1 += RAi[e, jv, a, i] * Rm[e, jv, b, i]
                    s2 += RAi[e, jv, a, i] * Cv[i, ni + b]
                ma = m_a[a] if a == b else 0.0
                Wg[e, jv, a, b] = Kv[ni + a, ni + b] + a1 * Cv[ni + a, ni + b] + a0 * ma - s1
                Wgd[e, jv, a, b] = Cv[ni + a, ni + b] + 2.0 * a1 * ma - s2
    _nb_loads(e, setting, fi0, fa0)
