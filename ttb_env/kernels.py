"""Every numba-compiled kernel of ttb_env, in one module.

* the Newmark step of :class:`~ttb_env.solver.batched.BatchedCMSSolver` (``_nb_env_step`` and
  its drivers ``_nb_env``, ``_nb_steps``, ``_nb_steps_par``);
* the environments' compiled control interval (``interval``, ``interval_parallel``,
  documented in :mod:`ttb_env.envs.kernel`).

They live together because numba's on-disk cache (``cache=True``) checks only the source
file of the function it loads: a kernel cached in one file would keep using an old copy of a
kernel it calls from another.  Pure functions of plain arrays; without numba the decorators
are no-ops and nothing here is called (the numpy paths are used instead).
"""

from __future__ import annotations

import numpy as np

# --------------------------------------------------------------------------- solver step
#
# The same step as BatchedCMSSolver._step_numpy, written as loops over one env (all its
# steps at once, so that env's data stay in cache), compiled by numba when it imports.
# Without numba the functions below stay plain Python and are never called.

#: LLVM fast-math flags of the compiled kernels: fused multiply-add contraction only (~2x faster
#: than strict IEEE here).  Not "reassoc": reassociated (vectorised) reductions were ~10 % faster
#: still, but freshly compiled and cache-loaded code then summed in different orders, so results
#: differed at 1e-11 between processes depending on whether numba's cache was warm.  Not
#: "nnan"/"ninf": non-finite states must stay detectable.  Round-off level only against numpy
#: (tested to 1e-11).
FASTMATH = {"contract"}

try:  # pragma: no cover - exercised when numba is installed
    import numba as _numba

    def _jit(parallel=False, inline="never", contract=True):
        return _numba.njit(cache=True, fastmath=FASTMATH if contract else False, parallel=parallel, nogil=True,
                           inline=inline)

    _prange = _numba.prange

    @_numba.extending.intrinsic
    def _voidptr(typingctx, addr):
        """The integer address ``addr`` as a ``void *`` (for :func:`_numba.carray` views of the arenas)."""
        def codegen(context, builder, sig, args):
            return builder.inttoptr(args[0], context.get_value_type(_numba.types.voidptr))
        return _numba.types.voidptr(addr), codegen

    _carray = _numba.carray
except Exception:  # pragma: no cover
    _numba = None

    def _jit(parallel=False, inline="never", contract=True):
        return lambda f: f

    _prange = range


@_jit()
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


@_jit(inline="always")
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


@_jit()
def _nb_gauss_solve(A, b, n, perm, tmp):
    """Solve ``A[:n, :n] x = b[:n]`` in place (``b`` becomes ``x``, ``A`` is overwritten) by Gaussian
    elimination with partial pivoting (:func:`_nb_lu`): the small dense systems of the compiled kernels.
    ``perm`` (int64), ``tmp`` (float64): scratch of at least ``n`` entries."""
    _nb_lu(A, perm, n)
    for i in range(n):
        tmp[i] = b[i]
    _nb_lu_solve(A, perm, tmp, b, n)


@_jit(inline="always")
def _cut(buf, o, m):
    """``buf[o:o + m]`` and the next offset (scratch carved from one buffer; refused past its end).  The
    view is a ``carray`` (:func:`_view`): it holds no reference to ``buf``, whose owner must keep it alive
    (a slice would: numba counts references of slices, ~1 us per interval call for its ~50 views)."""
    if o + m > buf.shape[0]:
        raise ValueError("scratch buffer too small")
    return _view(buf, o, (m,)), o + m


@_jit(inline="always")
def _view(buf, o, shape):
    """``buf[o:o + prod(shape)]`` as a C-contiguous array of ``shape`` (a tuple), without ``reshape``:
    numba's reshape calls a C helper (~50 ns a view, ~5 us for the ~90 views of one interval call),
    a ``carray`` on the address is free.  The view holds no reference: ``buf`` must outlive it (the
    packed arenas outlive every call)."""
    return _carray(_voidptr(buf.ctypes.data + buf.itemsize * o), shape, buf.dtype)


@_jit(inline="always")
def _cut2(buf, o, m1, m2):
    """``buf[o:o + m1 m2]`` as an (m1, m2) array and the next offset."""
    if o + m1 * m2 > buf.shape[0]:
        raise ValueError("scratch buffer too small")
    return _view(buf, o, (m1, m2)), o + m1 * m2


@_jit()
def _nb_workspace_size(Na, nB, n, ni, Nv):
    """``(floats, ints)`` of the scratch of :func:`_nb_workspace_at` (in its order)."""
    nf = 5 * Na * nB + 3 * Na + 2 * n + 5 * Na + ni + Nv * ni + nB + Na * Na + Na + n + 2 * Na + ni + 6 * Na \
        + nB * nB + nB * Na + max(Na, nB)
    return nf, Na + max(Na, nB)


@_jit()
def _nb_workspace_at(buf, ibuf, Na, nB, n, ni, Nv):
    """Scratch arrays of :func:`_nb_env_step` as views of ``buf`` (float64) and ``ibuf`` (int64), of at
    least :func:`_nb_workspace_size` entries (the compiled interval keeps them in its packed arena, so
    that a call allocates nothing); every cut refuses to pass the end of its buffer."""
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
    ZT, o = _cut2(buf, o, nB, Na)
    tmp, o = _cut(buf, o, max(Na, nB))
    node, oi = _cut(ibuf, 0, Na)
    perm, oi = _cut(ibuf, oi, max(Na, nB))
    return (G, Gd, Gdd, Z, W, r, rd, rdd, u, w, Gw, GuB, GdwB, za, zeta, bi, yi, y0, small, rhs, q1, GxB, GdxB, back, wt,
            Aeff, ZT, node, perm, tmp)


@_jit()
def _nb_keep(buf):
    """A use of ``buf`` (nothing else): called after the last use of views carved from ``buf``, so that
    numba releases ``buf`` only then (the carved views hold no reference to it)."""
    return buf.shape[0]


@_jit()
def _nb_rows(e, k, speed, x0, t_start, d, dt, ramp, wlo, whi, D, Zn, tx, th, l0, lb, hL, hB, nL, nBr, want_z,
             irrC, irrxb, irrn, irrx0, irrh, irract, G, Gd, Gdd, Z, r, rd, rdd, wt, node):
    """Axle rows of env ``e`` at its step ``k``: ``G = S(x_a)``, ``Gd = v S'``, ``Gdd = v^2 S''`` (Na, nB)
    by quintic Hermite interpolation of the shape table ``D`` (zero outside the window), ``Z = (A0^{-1}
    S^T)^T`` from ``Zn`` if ``want_z``, and the irregularity ``r, rd, rdd`` [m, m/s, m/s^2] under the
    axles from its spline (with the fade-in factor); ``wt`` (Na, 6), ``node`` (Na,) scratch."""
    nB = D.shape[2]
    Na = d.shape[0]
    n_int = th.shape[0]
    v = speed[e]
    t = t_start[e] + dt * k
    s0 = s1 = sg = 0.0
    if ramp > 0.0 and irract[e]:  # fade-in factor sin^2 of the irregularity and its time derivatives
        tt = t - t_start[e]
        tau = min(max(tt, 0.0), ramp)
        om = np.pi / (2.0 * ramp)
        s0 = np.sin(om * tau) ** 2
        s1 = om * np.sin(2 * om * tau) if tt < ramp else 0.0
        sg = 2 * om * om * np.cos(2 * om * tau) if tt < ramp else 0.0
    # (two passes: first the scalar work of every axle (node, Hermite weights, irregularity), whose
    # iterations are independent, then the interpolation of the rows, vectorised over the track DOFs)
    vv = v * v
    for ax in range(Na):
        x = x0[e] + v * t - d[ax]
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
        on = 1.0 if (x >= wlo and x <= whi and x >= -l0 and x <= lb + l0) else 0.0
        node[ax] = i
        wt[ax, 0] = on * (1.0 - 10.0 * t3 + 15.0 * t4 - 6.0 * t5)
        wt[ax, 1] = on * (h * (tl - 6.0 * t3 + 8.0 * t4 - 3.0 * t5))
        wt[ax, 2] = on * (h * h * 0.5 * (t2 - 3.0 * t3 + 3.0 * t4 - t5))
        wt[ax, 3] = on * (10.0 * t3 - 15.0 * t4 + 6.0 * t5)
        wt[ax, 4] = on * (h * (-4.0 * t3 + 7.0 * t4 - 3.0 * t5))
        wt[ax, 5] = on * (h * h * 0.5 * (t3 - 2.0 * t4 + t5))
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


@_jit()
def _nb_env_step(e, s, work, q, qd, qdd, step_index, speed, x0, t_start, d, dt, a, ramp, wlo, whi,
                 D, Zn, tx, th, l0, lb, hL, hB, nL, nBr, T_M, T_C, direct, TR, arrow, AR, BB, RR, Mi, m_a,
                 Kii, Kia, Kaa, Cii, Cia, Caa, fi0, fa0, Aii_inv, Rm, RAi, Wg, Wgd,
                 irrC, irrxb, irrn, irrx0, irrh, irract, cout, want_c, qout, want_q, aout, want_a, xout, want_x):
    """Step ``s`` (index into the history outputs) of env ``e``: one Newmark step, the
    algorithm of ``BatchedCMSSolver._step_numpy`` for one env; ``work`` from :func:`_nb_workspace_at`."""
    nB = D.shape[2]
    Na = d.shape[0]
    Nv = Kii.shape[1]
    ni = Kii.shape[2]
    na = Kaa.shape[2]
    n = q.shape[1]
    a0, a1, a2, a3, a4, a5 = a[0], a[1], a[2], a[3], a[4], a[5]
    G, Gd, Gdd, Z, W, r, rd, rdd, u, w, Gw, GuB, GdwB, za, zeta, bi, yi, y0, small, rhs, q1, GxB, GdxB, back, wt, \
        Aeff, ZT, node, perm, tmp = work
    k = step_index[e] + 1
    step_index[e] = k  # (read only above; set here so that the truncated copies of profile_env advance too)
    # ---- axle rows by quintic Hermite interpolation, irregularity by its spline
    _nb_rows(e, k, speed, x0, t_start, d, dt, ramp, wlo, whi, D, Zn, tx, th, l0, lb, hL, hB, nL, nBr, not direct,
             irrC, irrxb, irrn, irrx0, irrh, irract, G, Gd, Gdd, Z, r, rd, rdd, wt, node)
    # ---- Newmark predictors
    for j in range(n):
        u[j] = a0 * q[e, j] + a2 * qd[e, j] + a3 * qdd[e, j]
        w[j] = a1 * q[e, j] + a4 * qd[e, j] + a5 * qdd[e, j]
    # the sums over the track DOFs run with the axle loop inside: 3 Na independent accumulators
    # instead of 3 dependent chains (each sum still adds its terms in the order j = 0, 1, ...)
    for ax in range(Na):
        Gw[ax] = 0.0
        GuB[ax] = 0.0
        GdwB[ax] = 0.0
    for j in range(nB):
        wj = w[j]
        uj = u[j]
        for ax in range(Na):
            Gw[ax] += G[ax, j] * wj
            GuB[ax] += G[ax, j] * uj
            GdwB[ax] += Gd[ax, j] * wj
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
        # Woodbury capacitance system (Na x Na), Gaussian elimination with partial pivoting
        for j in range(nB):  # Z^T, so that the capacitance sums below run over contiguous axles
            for bb in range(Na):
                ZT[j, bb] = Z[bb, j]
        # (the track-DOF loop outside: Na + Na^2 independent sums instead of Na dependent chains, each sum
        # still in the order j = 0, 1, ...)
        for aa in range(Na):
            rhs[aa] = 0.0
            for bb in range(Na):
                small[aa, bb] = 0.0
        for j in range(nB):
            yj = y0[j]
            for aa in range(Na):
                waj = W[aa, j]
                rhs[aa] += waj * yj
                for bb in range(Na):
                    small[aa, bb] += waj * ZT[j, bb]
        for aa in range(Na):
            small[aa, aa] += 1.0
        _nb_gauss_solve(small, rhs, Na, perm, tmp)
        for j in range(nB):
            q1[j] = y0[j]
        for ax in range(Na):
            ra = rhs[ax]
            for j in range(nB):
                q1[j] -= Z[ax, j] * ra
    # ---- back-substitution of the vehicle DOFs
    for ax in range(Na):
        GxB[ax] = 0.0
        GdxB[ax] = 0.0
    for j in range(nB):
        qj = q1[j]
        for ax in range(Na):
            GxB[ax] += G[ax, j] * qj
            GdxB[ax] += Gd[ax, j] * qj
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
        qdd1 = a0 * (q1[j] - q[e, j]) - a2 * qd[e, j] - a3 * qdd[e, j]
        qd[e, j] = qd[e, j] + dt * (0.5 * qdd[e, j] + 0.5 * qdd1)
        qdd[e, j] = qdd1
        q[e, j] = q1[j]
    if want_q:
        for j in range(n):
            qout[s, e, j] = q[e, j]
    if want_a:
        for j in range(n):
            aout[s, e, j] = qdd[e, j]
    # ---- contact kinematics and forces
    if want_c or want_x:  # axle state and contact forces (Eq. 21) with the new state and rows
        # G q'_new = a1 G q_new - G w and G q''_new = a0 G q_new - G u (Newmark: q'_new = a1 q_new - w,
        # q''_new = a0 q_new - u), with G q_new, G' q_new from the back-substitution and G w, G u, G' w
        # from the predictors: one new product (G'' q_new) per axle instead of six
        for ax in range(Na):
            za[ax] = 0.0  # (za as scratch: G'' q_new)
        for j in range(nB):
            qj = q1[j]
            for ax in range(Na):
                za[ax] += Gdd[ax, j] * qj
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
                    acc -= Cia[e, jv, ki, ka] * qd[e, oi + ki] + Kia[e, jv, ki, ka] * q[e, oi + ki]
                for kb in range(na):
                    acc -= Caa[e, jv, ka, kb] * GdxB[oa + kb] + Kaa[e, jv, ka, kb] * GxB[oa + kb]
                cout[s, e, ka + oa] = acc


@_jit()
def _nb_env(e, n_steps, q, qd, qdd, step_index, speed, x0, t_start, d, dt, a, ramp, wlo, whi,
            D, Zn, tx, th, l0, lb, hL, hB, nL, nBr, T_M, T_C, direct, TR, arrow, AR, BB, RR, Mi, m_a,
            Kii, Kia, Kaa, Cii, Cia, Caa, fi0, fa0, Aii_inv, Rm, RAi, Wg, Wgd,
            irrC, irrxb, irrn, irrx0, irrh, irract, cout, want_c, qout, want_q, aout, want_a, xout, want_x):
    """``n_steps`` Newmark steps of env ``e`` (scratch allocated once)."""
    nB = D.shape[2]
    Na = d.shape[0]
    Nv = Kii.shape[1]
    ni = Kii.shape[2]
    n = q.shape[1]
    nf, nint = _nb_workspace_size(Na, nB, n, ni, Nv)
    buf, ibuf = np.empty(nf), np.empty(nint, np.int64)
    work = _nb_workspace_at(buf, ibuf, Na, nB, n, ni, Nv)  # (views without references to buf, ibuf)
    for s in range(n_steps):
        _nb_env_step(e, s, work, q, qd, qdd, step_index, speed, x0, t_start, d, dt, a, ramp, wlo, whi,
                     D, Zn, tx, th, l0, lb, hL, hB, nL, nBr, T_M, T_C, direct, TR, arrow, AR, BB, RR, Mi, m_a,
                     Kii, Kia, Kaa, Cii, Cia, Caa, fi0, fa0, Aii_inv, Rm, RAi, Wg, Wgd,
                     irrC, irrxb, irrn, irrx0, irrh, irract, cout, want_c, qout, want_q, aout, want_a, xout, want_x)
    _nb_keep(buf)  # buf and ibuf alive until here
    _nb_keep(ibuf)


@_jit()
def _nb_steps(*args):
    """:func:`_nb_env` for every env in turn; ``args`` as ``_nb_env``'s after ``e``."""
    for e in range(args[1].shape[0]):
        _nb_env(e, *args)


@_jit(parallel=True)
def _nb_steps_par(*args):
    """:func:`_nb_steps` with the envs spread over numba's threads (each env writes only its rows)."""
    for e in _prange(args[1].shape[0]):
        _nb_env(e, *args)


@_jit()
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


@_jit(contract=False)
def _nb_sos_absmax(sos, x):
    """``max |y|`` of ``y = scipy.signal.sosfilt(sos, x, axis=0)`` (zero initial state): the cascade of
    second-order sections (``a0 = 1``) in direct form II transposed over each column of ``x`` (n, m), with
    scipy's operations in scipy's order and no fused multiply-adds (the same numbers as ``sosfilt``)."""
    n_sec = sos.shape[0]
    z = np.zeros((n_sec, 2))
    peak = 0.0
    for col in range(x.shape[1]):
        z[:, :] = 0.0
        for i in range(x.shape[0]):
            xc = x[i, col]
            for s in range(n_sec):
                xn = sos[s, 0] * xc + z[s, 0]
                z[s, 0] = sos[s, 1] * xc - sos[s, 4] * xn + z[s, 1]
                z[s, 1] = sos[s, 2] * xc - sos[s, 5] * xn
                xc = xn
            if abs(xc) > peak:
                peak = abs(xc)
    return peak


@_jit(contract=False)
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


@_jit()
def _nb_put_coefficients(c, j0, m, C, e):
    """``C[e, :m] = c[:, j0:j0 + m].T`` and ``C[e, m:] = 0``: the spline table of the batched solver from
    PPoly coefficients ``c`` (4, M) (a plain copy; ``j0 + m <= M``, ``m <= C.shape[1]``)."""
    if j0 < 0 or m < 0 or j0 + m > c.shape[1] or m > C.shape[1]:
        raise ValueError("_nb_put_coefficients: the columns j0 ... j0 + m - 1 must lie in c and m rows in C[e]")
    for i in range(m):
        for k in range(4):
            C[e, i, k] = c[k, j0 + i]
    for i in range(m, C.shape[1]):
        for k in range(4):
            C[e, i, k] = 0.0


# --------------------------------------------------------------------------- environment interval

#: Columns of :func:`interval`'s ``out``: the step's reward terms and flags, then the running
#: metrics of ``TrainTrackBridgeEnv``'s ``info`` (worst car), time [s] and this step's clipped count.
OUT_FIELDS = ("reward", "reward_acc", "reward_stroke", "reward_effort", "reward_safety", "safety_violation",
              "lift_off", "over_stroke", "done", "body_acc_rms", "body_acc_peak", "a_w", "bridge_acc_peak",
              "bridge_disp_peak", "min_contact_force", "max_stroke", "control_effort", "t", "clipped",
              "bad_action")
OUT_BAD_ACTION = 19


@_jit()
def _nb_inv(A, out):
    """``out = A^{-1}`` (small dense ``A``, not modified): :func:`_nb_inv_at` with new scratch."""
    n = A.shape[0]
    _nb_inv_at(A, out, np.empty((n, n)), np.empty(n, np.int64), np.empty(n), np.empty(n))


@_jit()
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


@_jit()
def _nb_blocks(e, k, c, B, k0, delta_s, f0, Mi, m_a, a0, a1,
               Kii, Kia, Kaa, Cii, Cia, Caa, fi0, fa0, Aii_inv, Rm, RAi, Wg, Wgd, Kv, Cv, Aii, inv, LU, perm, e1, col):
    """Vehicle blocks of env ``e`` from its ``k``, ``c`` (N/m, N s/m; shape (Nv, n_e)): the
    formulas of ``BatchedCMSSolver._build_train_blocks``.  ``Kv, Cv`` (n_v, n_v), ``Aii, inv``, ``LU``
    (n_i, n_i), ``perm`` (n_i, int64), ``e1``, ``col`` (n_i,): scratch."""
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
        for i in range(n_v):
            acc = f0[i]
            for el in range(n_e):
                acc += B[el, i] * (k[e, jv, el] - k0[el]) * delta_s[el]
            if i < ni:
                fi0[e, jv, i] = acc
            else:
                fa0[e, jv, i - ni] = acc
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


@_jit()
def _scale(u, lo, hi):
    return 1.0 + u * (hi - 1.0) if u >= 0.0 else 1.0 + u * (1.0 - lo)


@_jit(inline="always")
def _f1(F, L, k):
    """Entry ``k`` of the packed arena ``F`` (layout ``L``: offset, shape) as a 1-D view (``_f2`` .. ``_f4``:
    2-D .. 4-D views, by :func:`_view`)."""
    return _view(F, L[k, 0], (L[k, 1],))


@_jit(inline="always")
def _f2(F, L, k):
    return _view(F, L[k, 0], (L[k, 1], L[k, 2]))


@_jit(inline="always")
def _f3(F, L, k):
    return _view(F, L[k, 0], (L[k, 1], L[k, 2], L[k, 3]))


@_jit(inline="always")
def _f4(F, L, k):
    return _view(F, L[k, 0], (L[k, 1], L[k, 2], L[k, 3], L[k, 4]))


@_jit()
def interval(active, act, irract, u_now, obs, F, LF, I, LI, S):
    """One control interval of every active env, serially (see :func:`_interval_packed`)."""
    _interval_packed(0, 0, active.shape[0], active, act, False, irract, u_now, obs, F, LF, I, LI, S)


@_jit()
def interval_start(active, act, irract, u_now, obs, F, LF, I, LI, S):
    """The start of an episode of every ``active`` env after its solver's reset: the initial state from the
    linear maps and the base suspension's vehicle blocks where the reset left them to this call
    (``BatchedCMSSolver.reset(defer=True)``, the packed ``pending`` flags), env state zeroed, the first
    sample's bookkeeping (contact forces, ``Wk`` filter, records, peaks) and the observation, by the
    interval's own code (``act`` is not read; see :func:`_interval_range`)."""
    _interval_packed(0, 0, active.shape[0], active, act, True, irract, u_now, obs, F, LF, I, LI, S)


@_jit(parallel=True)
def interval_parallel(n_chunks, active, act, irract, u_now, obs, F, LF, I, LI, S):
    """:func:`interval` with the envs split into ``n_chunks`` contiguous chunks run on numba's threads
    (every env writes only its own rows; each chunk has its own scratch arrays)."""
    N = active.shape[0]
    if n_chunks > LF[_SCRATCH, 1]:
        raise ValueError("n_chunks exceeds the rows of the packed scratch")
    for ch in _prange(n_chunks):
        _interval_packed(ch, ch * N // n_chunks, (ch + 1) * N // n_chunks, active, act, False, irract, u_now,
                         obs, F, LF, I, LI, S)


@_jit()
def _interval_packed(ch, e_lo, e_hi, active, act, start, irract, u_now, obs, F, LF, I, LI, S):
    """:func:`_interval_range` on the packed arguments (``ttb_env.envs.kernel.PackedArgs``): the
    float64 arrays are entries of ``F`` (layout ``LF``), the int64 ones of ``I`` (``LI``), in the
    order of :data:`PACKED_F` and :data:`PACKED_I`; the scalars are ``S`` (:data:`PACKED_S`).  A
    call then unboxes 11 arguments instead of ~90 (numba: ~70 ns each).  Chunk ``ch`` works in row
    ``ch`` of the packed scratch."""
    _interval_range(
        e_lo, e_hi, active, act, start, int(S[0]), _f1(F, LF, 0), _f1(I, LI, 0), _f1(I, LI, 1), _f1(I, LI, 2),
        _f2(F, LF, 1), _f2(F, LF, 2),
        _f2(F, LF, 3), _f2(F, LF, 4), _f2(F, LF, 5), _f1(I, LI, 3), _f1(F, LF, 6), _f1(F, LF, 7), _f1(F, LF, 8),
        _f1(F, LF, 9), S[1], _f1(F, LF, 10), S[2], S[3], S[4],
        _f3(F, LF, 11), _f3(F, LF, 12), _f1(F, LF, 13), _f1(F, LF, 14), S[5], S[6], S[7], S[8], int(S[9]),
        int(S[10]), _f2(F, LF, 15), _f2(F, LF, 16), S[11] > 0.5, _f3(F, LF, 17), S[12] > 0.5, _f3(F, LF, 18),
        _f3(F, LF, 19), _f2(F, LF, 20), _f2(F, LF, 21), _f1(F, LF, 22),
        _f4(F, LF, 23), _f4(F, LF, 24), _f4(F, LF, 25), _f4(F, LF, 26), _f4(F, LF, 27), _f4(F, LF, 28),
        _f3(F, LF, 29), _f3(F, LF, 30), _f4(F, LF, 31), _f4(F, LF, 32), _f4(F, LF, 33), _f4(F, LF, 34),
        _f4(F, LF, 35),
        _f3(F, LF, 36), _f2(F, LF, 37), _f1(I, LI, 4), _f1(F, LF, 38), _f1(F, LF, 39), irract,
        _f3(F, LF, 40), _f3(F, LF, 41), _f2(F, LF, 42), _f1(F, LF, 43), _f1(F, LF, 44), _f1(F, LF, 45),
        _f1(F, LF, 46),
        u_now, _f2(F, LF, 47), _f2(F, LF, 48), _f2(F, LF, 49), _f2(F, LF, 50), _f2(F, LF, 51),
        _f1(F, LF, 52), _f1(F, LF, 53), _f1(F, LF, 54), _f1(F, LF, 55), _f1(F, LF, 56),
        _f1(I, LI, 5), _f1(I, LI, 6), _f1(I, LI, 7), _f1(I, LI, 8), _f3(F, LF, 57), _f3(F, LF, 58),
        _f3(F, LF, 59), _f4(F, LF, 60), _f3(F, LF, 61), obs, _f2(F, LF, 62), _f2(F, LF, _SCRATCH)[ch],
        _f2(I, LI, _ISCRATCH)[ch], _f3(F, LF, _SMM), _f2(F, LF, _SMV), _f1(I, LI, _PENDING))


@_jit()
def _nb_start(e, work, q, qd, qdd, step_index, speed, x0, t_start, d, dt, ramp, wlo, whi, D, Zn, tx, th,
              l0, lb, hL, hB, nL, nBr, m_a, Kia, Kaa, Cia, Caa, fa0, irrC, irrxb, irrn, irrx0, irrh, irract,
              u_now, fz, v_est, sum_az2, sum_aw2, peak_az, bridge_acc_peak, bridge_disp_peak, min_contact,
              max_stroke, effort_sum, elapsed, n_clipped, rec_i, cout, xout, smm, smv, pending):
    """Start of env ``e``'s episode after the solver's reset: its env state zeroed (commands, ``Wk`` filter,
    velocity estimates, counters, sums, peaks; smallest contact force ``inf``), and the axle state
    ``v_a = G q_B + r``, ``v_a' = G' q_B + G q_B' + r'`` into ``xout[0, e]`` and the contact forces of
    Eq. (21) into ``cout[0, e]`` at its current step, by the direct products (``BatchedCMSSolver.contact_forces``).

    If ``pending[e]``, first the initial state from the linear maps (``BatchedCMSSolver._reset_by_maps``):
    ``q = q0 + Q_r r``, ``q' = 0``, ``q'' = a0 + A_r r + A_rd r' + A_rdd r'' - v (b1 + B1 r) - v^2 (b2 + B2 r)``
    with ``smm = [Q_r, A_r, A_rd, A_rdd, B1, B2]`` (6, n, Na), ``smv = [q0, a0, b1, b2]`` (4, n) and the
    irregularity ``r, r', r''`` under the axles at the start."""
    Na = d.shape[0]
    nB = D.shape[2]
    Nv = Kaa.shape[1]
    na = Kaa.shape[2]
    ni = Kia.shape[2]
    G, Gd, Gdd, Z, r, rd, rdd, wt, node = work[0], work[1], work[2], work[3], work[5], work[6], work[7], work[24], \
        work[27]
    for i in range(u_now.shape[1]):
        u_now[e, i] = 0.0
    for j in range(v_est.shape[1]):
        v_est[e, j] = 0.0
        col = e * v_est.shape[1] + j
        for i in range(fz.shape[0]):
            fz[i, col] = 0.0
    for jv in range(Nv):
        sum_az2[e, jv] = 0.0
        sum_aw2[e, jv] = 0.0
        peak_az[e, jv] = 0.0
    bridge_acc_peak[e] = 0.0
    bridge_disp_peak[e] = 0.0
    min_contact[e] = np.inf
    max_stroke[e] = 0.0
    effort_sum[e] = 0.0
    elapsed[e] = 0
    n_clipped[e] = 0
    rec_i[e] = 0
    _nb_rows(e, step_index[e], speed, x0, t_start, d, dt, ramp, wlo, whi, D, Zn, tx, th, l0, lb, hL, hB, nL, nBr,
             False, irrC, irrxb, irrn, irrx0, irrh, irract, G, Gd, Gdd, Z, r, rd, rdd, wt, node)
    if pending[e]:
        v = speed[e]
        for j in range(q.shape[1]):
            qj = smv[0, j]
            aj = smv[1, j]
            b1 = smv[2, j]
            b2 = smv[3, j]
            for ax in range(Na):
                ra = r[ax]
                qj += smm[0, j, ax] * ra
                aj += smm[1, j, ax] * ra + smm[2, j, ax] * rd[ax] + smm[3, j, ax] * rdd[ax]
                b1 += smm[4, j, ax] * ra
                b2 += smm[5, j, ax] * ra
            q[e, j] = qj
            qd[e, j] = 0.0
            qdd[e, j] = aj - v * b1 - v * v * b2
        pending[e] = 0
    for ax in range(Na):
        va = r[ax]
        vad = rd[ax]
        vadd = rdd[ax]
        for j in range(nB):
            va += G[ax, j] * q[e, j]
            vad += Gd[ax, j] * q[e, j] + G[ax, j] * qd[e, j]
            vadd += Gdd[ax, j] * q[e, j] + 2.0 * Gd[ax, j] * qd[e, j] + G[ax, j] * qdd[e, j]
        xout[0, e, 0, ax] = va
        xout[0, e, 1, ax] = vad
        wt[ax, 0] = vadd  # (wt as scratch)
    for jv in range(Nv):
        oa = jv * na
        oi = nB + jv * ni
        for ka in range(na):
            acc = fa0[e, jv, ka] - m_a[ka] * wt[oa + ka, 0]
            for ki in range(ni):
                acc -= Cia[e, jv, ki, ka] * qd[e, oi + ki] + Kia[e, jv, ki, ka] * q[e, oi + ki]
            for kb in range(na):
                acc -= Caa[e, jv, ka, kb] * xout[0, e, 1, oa + kb] + Kaa[e, jv, ka, kb] * xout[0, e, 0, oa + kb]
            cout[0, e, oa + ka] = acc


@_jit()
def _nb_sample(e, q, qdd, dt, L, vc, weighted, iz, ip, sos, rows_b, fz, v_est, sum_az2, sum_aw2, peak_az,
               bridge_acc_peak, bridge_disp_peak, min_contact, rec_i, n_tot, rec_az, rec_deck, cout, sig, wsig, ms):
    """The single env's per-sample bookkeeping of env ``e`` after a solver step (or at the start): body
    signals ``sig = [a_z; L theta'']`` of every car, their leaky-integrated velocity estimates, the ISO
    2631 ``Wk`` filter (DF2T per section, state layout of ``WeightingFilter._M``) into ``wsig``, the
    records, sums and peaks, deck acceleration and displacement, the smallest contact force (from
    ``cout[0, e]``); ``ms`` accumulates the squared (weighted or not) signals."""
    Nv = iz.shape[0]
    n_sec = sos.shape[0]
    mb = rows_b.shape[1]
    for jv in range(Nv):
        sig[jv] = qdd[e, iz[jv]]
        sig[Nv + jv] = qdd[e, ip[jv]] * L
    for j in range(2 * Nv):
        v_est[e, j] += dt * (sig[j] - vc * v_est[e, j])
        x = sig[j]          # Wk cascade, DF2T per section (state layout of WeightingFilter._M)
        col = e * 2 * Nv + j
        for sc in range(n_sec):
            y = sos[sc, 0] * x + fz[2 * sc, col]
            fz[2 * sc, col] = sos[sc, 1] * x - sos[sc, 4] * y + fz[2 * sc + 1, col]
            fz[2 * sc + 1, col] = sos[sc, 2] * x - sos[sc, 5] * y
            x = y
        fz[2 * n_sec, col] = x
        wsig[j] = x
        if weighted:
            ms[j] += wsig[j] * wsig[j]
        else:
            ms[j] += sig[j] * sig[j]
    ri = rec_i[e]
    keep = ri < n_tot[e] and ri < rec_az.shape[1]
    for jv in range(Nv):
        az = sig[jv]
        if keep:
            rec_az[e, ri, jv] = az
        sum_az2[e, jv] += az * az
        sum_aw2[e, jv] += wsig[jv] * wsig[jv]
        if abs(az) > peak_az[e, jv]:
            peak_az[e, jv] = abs(az)
    acc_max = 0.0
    for p in range(rows_b.shape[0]):
        dk = 0.0
        for j in range(mb):
            dk += rows_b[p, j] * qdd[e, j]
        if keep:
            rec_deck[e, ri, p] = dk
        if abs(dk) > acc_max:
            acc_max = abs(dk)
    rec_i[e] = ri + 1
    disp = 0.0
    for j in range(mb):
        disp += rows_b[1, j] * q[e, j]
    if acc_max > bridge_acc_peak[e]:
        bridge_acc_peak[e] = acc_max
    if abs(disp) > bridge_disp_peak[e]:
        bridge_disp_peak[e] = abs(disp)
    for ax in range(cout.shape[2]):
        if cout[0, e, ax] < min_contact[e]:
            min_contact[e] = cout[0, e, ax]


@_jit()
def _nb_strokes(e, q, qd, xout, B, delta_s, nB, ni, na, stroke, rate, vv, vd):
    """Dynamic stroke ``Delta - Delta_s`` [m] and stroke rate [m/s] of every suspension element of env ``e``
    into ``stroke, rate`` (Nv, n_e), from the vehicle DOFs and the axle state ``xout[0, e]``; ``vv, vd``
    (n_v,) scratch."""
    Nv = stroke.shape[0]
    n_e, n_v = B.shape
    for jv in range(Nv):
        oi = nB + jv * ni
        for i in range(ni):
            vv[i] = q[e, oi + i]
            vd[i] = qd[e, oi + i]
        for i in range(na):
            vv[ni + i] = xout[0, e, 0, jv * na + i]
            vd[ni + i] = xout[0, e, 1, jv * na + i]
        for el in range(n_e):
            s1 = 0.0
            s2 = 0.0
            for i in range(n_v):
                s1 += B[el, i] * vv[i]
                s2 += B[el, i] * vd[i]
            stroke[jv, el] = s1 - delta_s[el]
            rate[jv, el] = s2


@_jit()
def _nb_observe(e, q, qd, qdd, speed, x0, t_start, step_index, d, dt, cfg, ctrl_idx, iz, ip, stroke, rate,
                u_now, v_est, obs):
    """The observation of env ``e`` (as ``TrainTrackBridgeEnv._obs``) into ``obs[e]`` (float32), from its
    state, the strokes and rates of :func:`_nb_strokes` and its last commands ``u_now[e]``."""
    Nv = iz.shape[0]
    n_ctrl = ctrl_idx.shape[0]
    m = Nv * n_ctrl
    n = q.shape[1]
    stroke_limit, L, x_end_last = cfg[4], cfg[12], cfg[13]
    vel_est_on, full_state = cfg[14] > 0.5, cfg[15] > 0.5
    A_S, R_S, S_S, V_S = cfg[17], cfg[18], cfg[19], cfg[20]
    x_last = x0[e] + speed[e] * (t_start[e] + dt * step_index[e]) - d[d.shape[0] - 1]
    o = 0
    for jv in range(Nv):
        obs[e, o] = qdd[e, iz[jv]] / A_S
        obs[e, o + 1] = qdd[e, ip[jv]] * L / A_S
        o += 2
        for ic in range(n_ctrl):
            obs[e, o + ic] = stroke[jv, ctrl_idx[ic]] / stroke_limit
            obs[e, o + n_ctrl + ic] = rate[jv, ctrl_idx[ic]] / R_S
            obs[e, o + 2 * n_ctrl + ic] = u_now[e, jv * n_ctrl + ic]
            obs[e, o + 3 * n_ctrl + ic] = u_now[e, m + jv * n_ctrl + ic]
        o += 4 * n_ctrl
    x_first = x0[e] - d[d.shape[0] - 1]
    frac = (x_last - x_first) / (x_end_last - x_first)
    obs[e, o] = min(max(frac, 0.0), 1.0)
    obs[e, o + 1] = speed[e] / S_S
    o += 2
    if vel_est_on:
        for j in range(2 * Nv):
            obs[e, o + j] = v_est[e, j] / V_S
        o += 2 * Nv
    if full_state:
        for j in range(n):
            obs[e, o + j] = q[e, j]
            obs[e, o + n + j] = qd[e, j]


#: Order of the packed arguments of :func:`_interval_packed` (float64 arrays, int64 arrays, scalars).
PACKED_F = ("cfg", "rows_b", "sos", "q", "qd", "qdd", "speed", "x0", "t_start", "d", "a", "D", "Zn", "tx", "th",
            "T_M", "T_C", "TR", "AR", "BB", "RR", "Mi", "m_a", "Kii", "Kia", "Kaa", "Cii", "Cia", "Caa", "fi0",
            "fa0", "Aii_inv", "R", "RAi", "Wg", "Wgd", "irrC", "irrxb", "irrx0", "irrh", "k", "c", "B", "k0", "c0",
            "delta_s", "f0", "fz", "v_est", "sum_az2", "sum_aw2", "peak_az", "bridge_acc_peak",
            "bridge_disp_peak", "min_contact", "max_stroke", "effort_sum", "rec_az", "rec_deck", "cout", "xout",
            "dummy3", "out", "scratch", "smm", "smv")
PACKED_I = ("ctrl_idx", "iz", "ip", "step_index", "irrn", "elapsed", "n_clipped", "rec_i", "n_tot", "iscratch",
            "pending")
_SCRATCH = PACKED_F.index("scratch")      # (rows >= chunks, floats of _interval_scratch_size)
_ISCRATCH = PACKED_I.index("iscratch")    # (rows >= chunks, ints of _interval_scratch_size)
_SMM, _SMV, _PENDING = PACKED_F.index("smm"), PACKED_F.index("smv"), PACKED_I.index("pending")
PACKED_S = ("n_sub", "dt", "ramp", "wlo", "whi", "l0", "lb", "hL", "hB", "nL", "nBr", "direct", "arrow")


@_jit()
def _interval_scratch_size(Na, nB, n, ni, Nv, n_v, n_e, n_act):
    """``(floats, ints)`` of the scratch of :func:`_interval_range`: the solver step's
    (:func:`_nb_workspace_size`), then the interval's own (in the order carved there)."""
    nf, nint = _nb_workspace_size(Na, nB, n, ni, Nv)
    return nf + 6 * Nv + 2 * Nv * n_e + 2 * n_v + n_act + 2 * n_v * n_v + 3 * ni * ni + 2 * ni, nint + ni


@_jit()
def _interval_range(e_lo, e_hi, active, act, start, n_sub, cfg, ctrl_idx, iz, ip, rows_b, sos,
             # solver state and constants (as BatchedCMSSolver._step_numba passes them)
             q, qd, qdd, step_index, speed, x0, t_start, d, dt, a, ramp, wlo, whi,
             D, Zn, tx, th, l0, lb, hL, hB, nL, nBr, T_M, T_C, direct, TR, arrow, AR, BB, RR, Mi, m_a,
             Kii, Kia, Kaa, Cii, Cia, Caa, fi0, fa0, Aii_inv, Rm, RAi, Wg, Wgd,
             irrC, irrxb, irrn, irrx0, irrh, irract,
             # vehicle data for the blocks
             k, c, B, k0, c0, delta_s, f0,
             # env state (updated in place)
             u_now, fz, v_est, sum_az2, sum_aw2, peak_az, bridge_acc_peak, bridge_disp_peak, min_contact,
             max_stroke, effort_sum, elapsed, n_clipped, rec_i, n_tot, rec_az, rec_deck,
             # scratch and outputs
             cout, xout, dummy3, obs, out, wsf, wsi,
             # linear maps of the initial state (BatchedCMSSolver.reset(defer=True)) and the envs awaiting them
             smm, smv, pending):
    """One control interval of the ``active`` envs among ``e_lo <= e < e_hi`` (``start``: instead, the start
    of their episodes, see :func:`interval_start`).

    ``cfg``: float64 array ``[k_lo, k_hi, c_lo, c_hi, stroke_limit, a_ref, w_pitch, w_stroke, w_effort,
    safety_stroke_factor, safety_penalty, weighted, L_pivot, x_end_last, vel_estimates, full_state,
    vel_hp_c, A_SCALE, RATE_SCALE, SPEED_SCALE, VEL_SCALE]``.
    ``out`` (N, len(OUT_FIELDS)) receives :data:`OUT_FIELDS` per active env (flags as 0/1);
    ``obs`` (N, n_obs) float32 receives the observations (active envs only).  ``wsf``, ``wsi``: float64
    and int64 scratch of at least :func:`_interval_scratch_size` entries.
    """
    Nv = k.shape[1]
    n_ctrl = ctrl_idx.shape[0]
    n_e = B.shape[0]
    n_v = B.shape[1]
    ni = Kii.shape[2]
    nB = D.shape[2]
    na = Kaa.shape[2]
    n = q.shape[1]
    m = Nv * n_ctrl
    k_lo, k_hi, c_lo, c_hi = cfg[0], cfg[1], cfg[2], cfg[3]
    stroke_limit, a_ref, w_pitch, w_stroke, w_effort = cfg[4], cfg[5], cfg[6], cfg[7], cfg[8]
    s_factor, s_penalty, weighted, L = cfg[9], cfg[10], cfg[11] > 0.5, cfg[12]
    x_end_last, vc = cfg[13], cfg[16]
    a0, a1 = a[0], a[1]
    # scratch: views of this chunk's rows of the packed arena (a call allocates nothing)
    Na = d.shape[0]
    work = _nb_workspace_at(wsf, wsi, Na, nB, n, ni, Nv)
    o, oi = _nb_workspace_size(Na, nB, n, ni, Nv)
    sig, o = _cut(wsf, o, 2 * Nv)
    wsig, o = _cut(wsf, o, 2 * Nv)
    ms, o = _cut(wsf, o, 2 * Nv)
    stroke, o = _cut2(wsf, o, Nv, n_e)
    rate, o = _cut2(wsf, o, Nv, n_e)
    vv, o = _cut(wsf, o, n_v)
    vd, o = _cut(wsf, o, n_v)
    ua, o = _cut(wsf, o, act.shape[1])
    Kv, o = _cut2(wsf, o, n_v, n_v)
    Cv, o = _cut2(wsf, o, n_v, n_v)
    Aii, o = _cut2(wsf, o, ni, ni)
    inv, o = _cut2(wsf, o, ni, ni)
    LU, o = _cut2(wsf, o, ni, ni)
    inv_e, o = _cut(wsf, o, ni)
    inv_col, o = _cut(wsf, o, ni)
    inv_perm, oi = _cut(wsi, oi, ni)
    for e in range(e_lo, e_hi):
        if not active[e]:
            continue
        if start:  # ---- first sample of an episode (state set by the solver's reset): no commands, no steps
            if pending[e]:  # the reset left the base suspension's blocks and the state by the maps to this call
                _nb_blocks(e, k, c, B, k0, delta_s, f0, Mi, m_a, a0, a1, Kii, Kia, Kaa, Cii, Cia, Caa, fi0, fa0,
                           Aii_inv, Rm, RAi, Wg, Wgd, Kv, Cv, Aii, inv, LU, inv_perm, inv_e, inv_col)
            _nb_start(e, work, q, qd, qdd, step_index, speed, x0, t_start, d, dt, ramp, wlo, whi, D, Zn, tx, th,
                      l0, lb, hL, hB, nL, nBr, m_a, Kia, Kaa, Cia, Caa, fa0, irrC, irrxb, irrn, irrx0, irrh, irract,
                      u_now, fz, v_est, sum_az2, sum_aw2, peak_az, bridge_acc_peak, bridge_disp_peak, min_contact,
                      max_stroke, effort_sum, elapsed, n_clipped, rec_i, cout, xout, smm, smv, pending)
            _nb_sample(e, q, qdd, dt, L, vc, weighted, iz, ip, sos, rows_b, fz, v_est, sum_az2, sum_aw2, peak_az,
                       bridge_acc_peak, bridge_disp_peak, min_contact, rec_i, n_tot, rec_az, rec_deck, cout,
                       sig, wsig, ms)
            _nb_strokes(e, q, qd, xout, B, delta_s, nB, ni, na, stroke, rate, vv, vd)
            _nb_observe(e, q, qd, qdd, speed, x0, t_start, step_index, d, dt, cfg, ctrl_idx, iz, ip, stroke, rate,
                        u_now, v_est, obs)
            continue
        # ---- commands -> suspension settings (a non-finite command: flag it, leave the env as it is)
        bad = False
        for i in range(act.shape[1]):
            if not np.isfinite(act[e, i]):
                bad = True
        out[e, OUT_BAD_ACTION] = 1.0 if bad else 0.0
        if bad:
            continue
        clipped = 0
        for i in range(act.shape[1]):
            ui = act[e, i]
            if abs(ui) > 1.0:
                clipped += 1
            ui = min(max(ui, -1.0), 1.0)
            ua[i] = ui
            u_now[e, i] = ui
        n_clipped[e] += clipped
        changed = False
        for jv in range(Nv):
            for ic in range(n_ctrl):
                el = ctrl_idx[ic]
                kn = k0[el] * _scale(ua[jv * n_ctrl + ic], k_lo, k_hi)
                cn = c0[el] * _scale(ua[m + jv * n_ctrl + ic], c_lo, c_hi)
                if kn != k[e, jv, el] or cn != c[e, jv, el]:
                    changed = True
                k[e, jv, el] = kn
                c[e, jv, el] = cn
        if changed:
            _nb_blocks(e, k, c, B, k0, delta_s, f0, Mi, m_a, a0, a1,
                       Kii, Kia, Kaa, Cii, Cia, Caa, fi0, fa0, Aii_inv, Rm, RAi, Wg, Wgd, Kv, Cv, Aii, inv, LU, inv_perm,
                       inv_e, inv_col)
        # ---- solver steps and per-sample bookkeeping
        for j in range(2 * Nv):
            ms[j] = 0.0
        safe = True
        for s in range(n_sub):
            _nb_env_step(e, 0, work, q, qd, qdd, step_index, speed, x0, t_start, d, dt, a, ramp, wlo, whi,
                         D, Zn, tx, th, l0, lb, hL, hB, nL, nBr, T_M, T_C, direct, TR, arrow, AR, BB, RR, Mi, m_a,
                         Kii, Kia, Kaa, Cii, Cia, Caa, fi0, fa0, Aii_inv, Rm, RAi, Wg, Wgd,
                         irrC, irrxb, irrn, irrx0, irrh, irract, cout, True, dummy3, False, dummy3, False,
                         xout, True)
            _nb_sample(e, q, qdd, dt, L, vc, weighted, iz, ip, sos, rows_b, fz, v_est, sum_az2, sum_aw2, peak_az,
                       bridge_acc_peak, bridge_disp_peak, min_contact, rec_i, n_tot, rec_az, rec_deck, cout,
                       sig, wsig, ms)
            for j in range(n):
                if not np.isfinite(q[e, j]):
                    safe = False
            if not safe:
                break
        # ---- rewards and flags
        r_acc = 0.0
        for jv in range(Nv):
            r_acc += (ms[jv] + w_pitch * ms[Nv + jv]) / n_sub
        r_acc = r_acc / Nv / (a_ref * a_ref)
        # strokes and rates of every element, from the axle state of the last step
        r_stroke = 0.0
        mx = 0.0
        over = False
        _nb_strokes(e, q, qd, xout, B, delta_s, nB, ni, na, stroke, rate, vv, vd)
        for jv in range(Nv):
            for ic in range(n_ctrl):
                st = stroke[jv, ctrl_idx[ic]]
                scl = st / stroke_limit
                ex = abs(scl) - 1.0
                if ex > 0.0:
                    r_stroke += ex * ex
                if abs(st) > mx or not np.isfinite(st):
                    mx = abs(st)
                if abs(scl) > s_factor:
                    over = True
        r_stroke /= (Nv * n_ctrl)
        r_effort = 0.0
        for i in range(act.shape[1]):
            r_effort += ua[i] * ua[i]
        r_effort /= act.shape[1]
        elapsed[e] += 1
        effort_sum[e] += r_effort
        if mx > max_stroke[e] or not np.isfinite(mx):
            max_stroke[e] = mx
        lift_off = min_contact[e] < 0.0
        violation = (not safe) or lift_off or over or not np.isfinite(r_acc)
        r_safety = -s_penalty if violation else 0.0
        if not np.isfinite(r_acc):
            r_acc = 0.0
        reward = -(r_acc + w_stroke * r_stroke + w_effort * r_effort) + r_safety
        t = t_start[e] + dt * step_index[e]
        x_last = x0[e] + speed[e] * t - d[d.shape[0] - 1]
        done = violation or x_last >= x_end_last - 1e-9
        out[e, 0] = reward
        out[e, 1] = r_acc
        out[e, 2] = r_stroke
        out[e, 3] = r_effort
        out[e, 4] = r_safety
        out[e, 5] = 1.0 if violation else 0.0
        out[e, 6] = 1.0 if lift_off else 0.0
        out[e, 7] = 1.0 if over else 0.0
        out[e, 8] = 1.0 if done else 0.0
        # running metrics of the worst car (the info of TrainTrackBridgeEnv)
        nrec = max(rec_i[e], 1)
        w_rms = 0.0
        w_peak = 0.0
        w_aw = 0.0
        for jv in range(Nv):
            w_rms = max(w_rms, sum_az2[e, jv])
            w_peak = max(w_peak, peak_az[e, jv])
            w_aw = max(w_aw, sum_aw2[e, jv])
        out[e, 9] = np.sqrt(w_rms / nrec)
        out[e, 10] = w_peak
        out[e, 11] = np.sqrt(w_aw / nrec)
        out[e, 12] = bridge_acc_peak[e]
        out[e, 13] = bridge_disp_peak[e]
        out[e, 14] = min_contact[e]
        out[e, 15] = max_stroke[e]
        out[e, 16] = effort_sum[e] / max(elapsed[e], 1)
        out[e, 17] = t
        out[e, 18] = clipped
        # ---- observation
        if not safe:
            for i in range(obs.shape[1]):
                obs[e, i] = 0.0
            continue
        _nb_observe(e, q, qd, qdd, speed, x0, t_start, step_index, d, dt, cfg, ctrl_idx, iz, ip, stroke, rate,
                    u_now, v_est, obs)
