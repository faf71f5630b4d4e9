"""The environment's transition, written once: one control interval of env ``e``, compiled.

    actuation -> n_sub solver steps -> per-sample bookkeeping -> reward, termination -> observation

Every stage is a function of env ``e`` over the named groups of :mod:`ttb_env.envs.schema`
(``E``: the env's state, ``P``: what it reads from the physics, ``F``: the fast step's data):

* :func:`_actuate`: commands ``u`` in [-1, 1] -> ``k = k0 (1 + u (k_max/k0 - 1))`` for ``u >= 0``,
  ``k0 (1 + u (1 - k_min/k0))`` below (likewise ``c``), clipped and counted: the settings, or with
  actuator dynamics their targets, which :func:`_actuator` follows before every solver step;
* :func:`_sample`: after each solver step, the body signals ``[a_z; L theta'']``, their leaky-integrated
  velocity estimates, the ISO 2631 ``Wk`` filter (direct form II transposed per section, as
  ``scipy.signal.sosfilt``), records, sums, peaks, deck acceleration and displacement, smallest
  contact force;
* :func:`_bump`: after each solver step, the bump-stop forces of the next one, contacts and impacts;
* :func:`_finish`: the reward terms, safety flags, episode end, the running metrics (``out``) and
  the observation (:func:`_observe`; the preview :func:`_observe_preview`, the surveyed track ahead
  :func:`_observe_track`).

One physics feeds it: the tabulated fast step (:func:`span_interval`, :func:`line_interval`: every stage and the
solver steps in one compiled call, a loop over the envs, serial or on numba's threads; also the start of an
episode at a reset).  The model's own part, one span's or a line's (:func:`_model`), is chosen
by a constant argument of the driver :func:`_interval_range`, and each model has its entry points, so an env
compiles its own model's step only.
"""

from __future__ import annotations

import numpy as np

from ..jit import jit as _jit
from ..jit import numba
from ..jit import prange as _prange
from ..physics.suspension import bump_force, lag_step
from ..solver.dense import _check_room, _cut, _cut2, _view1, _view2, _view3, _view4
from ..solver.line_kernels import _nb_line_env_step, _nb_line_rows
from ..solver.step_kernels import _nb_blocks, _nb_env_step, _nb_loads, _nb_rows, _nb_workspace_at, _nb_workspace_size
from .observation import to_command, to_multiple
from .schema import C, EF, EI, ES, FF, FI, FS, O, PF, PI, PS

# --------------------------------------------------------------------------- named views of the groups
# (plain calls, each compiled once: inlined by numba at each of their ~220 call sites they made every stage's
# compilation slower, and LLVM inlines them anyway)


@_jit()
def _v1(G, k):
    """Float field ``k`` of group ``G = (F, LF, I, LI, S)`` as a 1-D view (``_v2`` .. ``_v4``: 2-D .. 4-D)."""
    L = G[1]
    return _view1(G[0], L[k, 0], L[k, 1])


@_jit()
def _v2(G, k):
    L = G[1]
    return _view2(G[0], L[k, 0], L[k, 1], L[k, 2])


@_jit()
def _v3(G, k):
    L = G[1]
    return _view3(G[0], L[k, 0], L[k, 1], L[k, 2], L[k, 3])


@_jit()
def _v4(G, k):
    L = G[1]
    return _view4(G[0], L[k, 0], L[k, 1], L[k, 2], L[k, 3], L[k, 4])


@_jit()
def _i1(G, k):
    """Int field ``k`` of group ``G`` as a 1-D view (``_i2``: 2-D)."""
    L = G[3]
    return _view1(G[2], L[k, 0], L[k, 1])


@_jit()
def _i2(G, k):
    L = G[3]
    return _view2(G[2], L[k, 0], L[k, 1], L[k, 2])


@_jit(inline="always")
def _sos(sos, fz, col, x):
    """One sample ``x`` through the cascade ``sos`` (DF2T per section, as ``scipy.signal.sosfilt``) with state
    column ``col`` of ``fz`` (rows ``2 sc, 2 sc + 1`` per section, then the last output); returns the output."""
    n_sec = sos.shape[0]
    for sc in range(n_sec):
        y = sos[sc, 0] * x + fz[2 * sc, col]
        fz[2 * sc, col] = sos[sc, 1] * x - sos[sc, 4] * y + fz[2 * sc + 1, col]
        fz[2 * sc + 1, col] = sos[sc, 2] * x - sos[sc, 5] * y
        x = y
    fz[2 * n_sec, col] = x
    return x


@_jit()
def env_scratch_size(Nv, n_e, n_v, n_act):
    """Floats of one row of the env group's scratch (carved in :func:`_interval_range`'s order)."""
    return 6 * Nv + 2 * Nv * n_e + 2 * n_v + n_act


@_jit()
def fast_scratch_size(Na, nB, n, ni, Nv, n_v):
    """``(floats, ints)`` of one row of the fast group's scratch: the solver step's, then the vehicle blocks'."""
    nf, nint = _nb_workspace_size(Na, nB, n, ni, Nv)
    return nf + 2 * n_v * n_v + 3 * ni * ni + 2 * ni, nint + ni


# --------------------------------------------------------------------------- the stages of one env


@_jit()
def _zero(e, u_now, A):
    """The env state of ``e`` at the start of an episode: commands, filters, velocity estimates, counters,
    sums, peaks, bump-stop forces, contacts and the row ``out[e]`` (reward terms, flags) zero; smallest contact
    force and wheel-load ratio ``inf``; the settings' targets those of the reset."""
    fz, fz_r, v_est = _v2(A, EF.fz), _v2(A, EF.fz_r), _v2(A, EF.v_est)
    for i in range(u_now.shape[1]):
        u_now[e, i] = 0.0
    for j in range(v_est.shape[1]):
        v_est[e, j] = 0.0
        col = e * v_est.shape[1] + j
        for i in range(fz.shape[0]):
            fz[i, col] = 0.0
        for i in range(fz_r.shape[0]):
            fz_r[i, col] = 0.0
    k, c, k_cmd, c_cmd, f_el = _v3(A, PF.k), _v3(A, PF.c), _v3(A, PF.k_cmd), _v3(A, PF.c_cmd), _v3(A, PF.f_el)
    bump_on = _i2(A, EI.bump_on)
    for jv in range(k.shape[1]):
        for el in range(k.shape[2]):
            k_cmd[e, jv, el] = k[e, jv, el]
            c_cmd[e, jv, el] = c[e, jv, el]
            f_el[e, jv, el] = 0.0
            bump_on[e, jv * k.shape[2] + el] = 0
    _v1(A, EF.min_q_ratio)[e] = np.inf
    _v1(A, EF.bump_peak)[e] = 0.0
    _i1(A, EI.bump_n)[e] = 0
    _i1(A, EI.pv_n)[e] = 0
    for name in (EF.sum_az2, EF.sum_aw2, EF.peak_az):
        a = _v2(A, name)
        for jv in range(a.shape[1]):
            a[e, jv] = 0.0
    for name in (EF.bridge_acc_peak, EF.bridge_disp_peak, EF.max_stroke, EF.effort_sum):
        _v1(A, name)[e] = 0.0
    _v1(A, EF.min_contact)[e] = np.inf
    for name in (EI.elapsed, EI.n_clipped, EI.rec_i):
        _i1(A, name)[e] = 0
    out = _v2(A, EF.out)
    for j in range(out.shape[1]):
        out[e, j] = 0.0


@_jit()
def _actuate(e, act, u_now, A, ua):
    """Commands of env ``e`` -> its suspension settings ``k, c`` [N/m, N s/m] (with actuator dynamics: their
    targets ``k_cmd, c_cmd``, which :func:`_actuator` follows); ``ua``: the clipped commands.
    Returns ``(bad, clipped, changed)``: a non-finite command (nothing else done), the number clipped,
    whether any setting changed."""
    cfg, k0, c0, ctrl_idx = _v1(A, EF.cfg), _v1(A, PF.k0), _v1(A, PF.c0), _i1(A, EI.ctrl_idx)
    if cfg[C.actuator_lag] > 0.5:
        k, c = _v3(A, PF.k_cmd), _v3(A, PF.c_cmd)
    else:
        k, c = _v3(A, PF.k), _v3(A, PF.c)
    Nv, n_ctrl, n_act = k.shape[1], ctrl_idx.shape[0], act.shape[1]
    m = Nv * n_ctrl
    for i in range(n_act):
        if not np.isfinite(act[e, i]):
            return True, 0, False
    clipped = 0
    for i in range(n_act):
        ui = act[e, i]
        if abs(ui) > 1.0:
            clipped += 1
        ui = min(max(ui, -1.0), 1.0)
        ua[i] = ui
        u_now[e, i] = ui
    _i1(A, EI.n_clipped)[e] += clipped
    changed = False
    for jv in range(Nv):
        for ic in range(n_ctrl):
            el = ctrl_idx[ic]
            kn = k0[el] * to_multiple(ua[jv * n_ctrl + ic], cfg[C.k_lo], cfg[C.k_hi])
            cn = c0[el] * to_multiple(ua[m + jv * n_ctrl + ic], cfg[C.c_lo], cfg[C.c_hi])
            if kn != k[e, jv, el] or cn != c[e, jv, el]:
                changed = True
            k[e, jv, el] = kn
            c[e, jv, el] = cn
    return False, clipped, changed and cfg[C.actuator_lag] < 0.5


@_jit()
def _actuator(e, A):
    """Actuator dynamics of env ``e`` over the next solver step: every controlled element's ``k, c`` one step
    ``dt`` along its first-order lag towards the targets, rate-limited (:func:`~ttb_env.physics.suspension.lag_step`).
    Returns whether any setting changed (False without actuator dynamics)."""
    cfg = _v1(A, EF.cfg)
    if cfg[C.actuator_lag] < 0.5:
        return False
    k0, c0, ctrl_idx, dt = _v1(A, PF.k0), _v1(A, PF.c0), _i1(A, EI.ctrl_idx), A[4][PS.dt]
    k, c, k_cmd, c_cmd = _v3(A, PF.k), _v3(A, PF.c), _v3(A, PF.k_cmd), _v3(A, PF.c_cmd)
    changed = False
    for jv in range(k.shape[1]):
        for ic in range(ctrl_idx.shape[0]):
            el = ctrl_idx[ic]
            kn = lag_step(k[e, jv, el], k_cmd[e, jv, el], dt, cfg[C.tau_k], cfg[C.rate_k] * k0[el])
            cn = lag_step(c[e, jv, el], c_cmd[e, jv, el], dt, cfg[C.tau_c], cfg[C.rate_c] * c0[el])
            if kn != k[e, jv, el] or cn != c[e, jv, el]:
                changed = True
            k[e, jv, el] = kn
            c[e, jv, el] = cn
    return changed


@_jit()
def _bump(e, A, n_i, stroke, rate, vv, vd):
    """Bump stops of env ``e`` after a solver step: every element's stroke and rate (:func:`_strokes`), the
    stop's force ``f_el`` [N] for the next step at the stroke extrapolated to it (``s + dt s'``,
    :func:`~ttb_env.physics.suspension.bump_force`), contacts (``|s| > s0``) and impacts (contacts begun),
    the peak force.  Returns whether any force changed (False without bump stops)."""
    if _v1(A, EF.cfg)[C.bump_stops] < 0.5:
        return False
    f_el, s0, kb, dp, dt = _v3(A, PF.f_el), _v1(A, PF.bs_s0), _v1(A, PF.bs_k), _v1(A, PF.bs_dp), A[4][PS.dt]
    bump_on, bump_n, bump_peak = _i2(A, EI.bump_on), _i1(A, EI.bump_n), _v1(A, EF.bump_peak)
    _strokes(e, A, n_i, stroke, rate, vv, vd)
    n_e = f_el.shape[2]
    changed = False
    for jv in range(f_el.shape[1]):
        for el in range(n_e):
            if not np.isfinite(s0[el]):
                continue
            f = bump_force(stroke[jv, el] + dt * rate[jv, el], s0[el], kb[el], dp[el])
            if f != f_el[e, jv, el]:
                changed = True
            f_el[e, jv, el] = f
            if abs(f) > bump_peak[e]:
                bump_peak[e] = abs(f)
            on = 1 if abs(stroke[jv, el]) > s0[el] else 0
            if on == 1 and bump_on[e, jv * n_e + el] == 0:
                bump_n[e] += 1
            bump_on[e, jv * n_e + el] = on
    return changed


@_jit()
def _report_settings(e, A):
    """The actual settings ``k, c`` [N/m, N s/m] and bump-stop forces ``f_el`` [N] of env ``e``'s controlled
    elements into ``sinfo[e]`` (3, Nv, n_ctrl): what ``info`` reports (``SETTING_INFO_KEYS``)."""
    sinfo, ctrl_idx = _v4(A, EF.sinfo), _i1(A, EI.ctrl_idx)
    k, c, f_el = _v3(A, PF.k), _v3(A, PF.c), _v3(A, PF.f_el)
    for jv in range(k.shape[1]):
        for ic in range(ctrl_idx.shape[0]):
            el = ctrl_idx[ic]
            sinfo[e, 0, jv, ic] = k[e, jv, el]
            sinfo[e, 1, jv, ic] = c[e, jv, el]
            sinfo[e, 2, jv, ic] = f_el[e, jv, el]


@_jit(inline="always")
def _setting(A):
    """``(k, c, B, k0, delta_s, f0, f_el)``: what the vehicle blocks and loads are formed from (``_nb_blocks``)."""
    return (_v3(A, PF.k), _v3(A, PF.c), _v2(A, PF.B), _v1(A, PF.k0), _v1(A, PF.delta_s), _v1(A, FF.f0),
            _v3(A, PF.f_el))


@_jit()
def _loads(e, A, veh):
    """The vehicle load vectors ``fi0, fa0`` of env ``e`` after its bump-stop forces changed (``_nb_loads``)."""
    _nb_loads(e, _setting(A), veh[8], veh[9])


@_jit()
def _sample(e, A, sig, wsig, ms):
    """The per-sample bookkeeping of env ``e`` after a solver step (or at the start): body signals
    ``sig = [a_z; L theta'']`` of every car, their leaky-integrated velocity estimates, the ISO 2631
    ``Wk`` filter (DF2T per section, state layout of ``WeightingFilter._M``) into ``wsig``, the records,
    sums and peaks, deck acceleration and displacement, the smallest contact force (``cout[0, e]``);
    ``ms`` accumulates the squared (weighted or not) signals."""
    cfg, sos, fz, v_est = _v1(A, EF.cfg), _v2(A, EF.sos), _v2(A, EF.fz), _v2(A, EF.v_est)
    sos_r, fz_r, q0, min_q = _v2(A, EF.sos_r), _v2(A, EF.fz_r), _v1(A, EF.q0), _v1(A, EF.min_q_ratio)
    rows_b = _v3(A, EF.rows_b)[_i1(A, PI.line_cfg)[e]]  # deck rows of the env's spans in the model
    sum_az2, sum_aw2, peak_az = _v2(A, EF.sum_az2), _v2(A, EF.sum_aw2), _v2(A, EF.peak_az)
    bridge_acc_peak, bridge_disp_peak = _v1(A, EF.bridge_acc_peak), _v1(A, EF.bridge_disp_peak)
    min_contact, rec_az, rec_deck = _v1(A, EF.min_contact), _v3(A, EF.rec_az), _v3(A, EF.rec_deck)
    iz, ip, rec_i, n_tot = _i1(A, EI.iz), _i1(A, EI.ip), _i1(A, EI.rec_i), _i1(A, EI.n_tot)
    q, qdd, cout, dt = _v2(A, PF.q), _v2(A, PF.qdd), _v3(A, PF.cout), A[4][PS.dt]
    L, vc, weighting = cfg[C.L_pivot], cfg[C.vel_hp_c], int(cfg[C.weighted] + 0.5)  # 0 none, 1 Wk, 2 Wb
    Nv = iz.shape[0]
    mb = rows_b.shape[1]
    for jv in range(Nv):
        sig[jv] = qdd[e, iz[jv]]
        sig[Nv + jv] = qdd[e, ip[jv]] * L
    for j in range(2 * Nv):
        v_est[e, j] += dt * (sig[j] - vc * v_est[e, j])
        col = e * 2 * Nv + j  # Wk cascade (state layout of WeightingFilter._M)
        wsig[j] = _sos(sos, fz, col, sig[j])
        if weighting == 1:
            ms[j] += wsig[j] * wsig[j]
        elif weighting == 2:  # the reward's own filter
            y = _sos(sos_r, fz_r, col, sig[j])
            ms[j] += y * y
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
    if cfg[C.preview] > 0.5:  # the first car's front-bogie acceleration, into the env's ring buffer
        pv_buf, pv_n = _v2(A, EF.pv_buf), _i1(A, EI.pv_n)
        pv_buf[e, pv_n[e] % pv_buf.shape[1]] = qdd[e, _i1(A, EI.pv_dof)[0]]
        pv_n[e] += 1
    disp_max = 0.0  # mid-span rows: every disp_stride-th from disp_row0
    for p in range(int(cfg[C.disp_row0]), rows_b.shape[0], int(cfg[C.disp_stride])):
        disp = 0.0
        for j in range(mb):
            disp += rows_b[p, j] * q[e, j]
        if abs(disp) > disp_max:
            disp_max = abs(disp)
    if acc_max > bridge_acc_peak[e]:
        bridge_acc_peak[e] = acc_max
    if disp_max > bridge_disp_peak[e]:
        bridge_disp_peak[e] = disp_max
    for ax in range(cout.shape[2]):
        if cout[0, e, ax] < min_contact[e]:
            min_contact[e] = cout[0, e, ax]
        ratio = cout[0, e, ax] / q0[ax]
        if ratio < min_q[e]:
            min_q[e] = ratio


@_jit()
def _strokes(e, A, n_i, stroke, rate, vv, vd):
    """Dynamic stroke ``Delta - Delta_s`` [m] and stroke rate [m/s] of every suspension element of env ``e``
    into ``stroke, rate`` (Nv, n_e), from the vehicle DOFs (``n_i`` per car) and the axle state
    ``xout[0, e]``; ``vv, vd`` (n_v,) scratch."""
    q, qd, xout, B, delta_s = _v2(A, PF.q), _v2(A, PF.qd), _v4(A, PF.xout), _v2(A, PF.B), _v1(A, PF.delta_s)
    Nv = stroke.shape[0]
    n_e, n_v = B.shape
    na = n_v - n_i
    nB = q.shape[1] - Nv * n_i
    for jv in range(Nv):
        oi = nB + jv * n_i
        for i in range(n_i):
            vv[i] = q[e, oi + i]
            vd[i] = qd[e, oi + i]
        for i in range(na):
            vv[n_i + i] = xout[0, e, 0, jv * na + i]
            vd[n_i + i] = xout[0, e, 1, jv * na + i]
        for el in range(n_e):
            s1 = 0.0
            s2 = 0.0
            for i in range(n_v):
                s1 += B[el, i] * vv[i]
                s2 += B[el, i] * vd[i]
            stroke[jv, el] = s1 - delta_s[el]
            rate[jv, el] = s2


@_jit()
def _observe_line(ob, o, x, span_x, scale):
    """``ob[o:o + 4]``: distance from ``x`` [m] (the first axle) to the start and to the end of the span it is on or
    the next one ahead (``span_x`` (n_spans, 2): start and end of every deck), over ``scale`` and clipped to
    +-10; 1 if ``x`` is on that deck; its span over ``scale``.  Past the last span: 10, 10, 0, 0."""
    lo, hi = 0, span_x.shape[0]
    while lo < hi:  # first span whose deck ends at or after x
        mid = (lo + hi) // 2
        if span_x[mid, 1] < x:
            lo = mid + 1
        else:
            hi = mid
    if lo == span_x.shape[0]:
        ob[o], ob[o + 1], ob[o + 2], ob[o + 3] = 10.0, 10.0, 0.0, 0.0
        return
    a, b = span_x[lo, 0], span_x[lo, 1]
    ob[o] = min(max((a - x) / scale, -10.0), 10.0)
    ob[o + 1] = min(max((b - x) / scale, -10.0), 10.0)
    ob[o + 2] = 1.0 if a <= x <= b else 0.0
    ob[o + 3] = (b - a) / scale


@_jit()
def _observe_preview(e, A, ob, o, v, dt):
    """``ob[o:]``: for every bogie ``p`` at ``pv_D[p]`` [m] behind the first car's front bogie and every preview
    distance ``pv_x[k]`` [m], that bogie's acceleration record (ring buffer ``pv_buf``, ``pv_n`` samples) at the
    time it was ``pv_D[p] - pv_x[k]`` behind its present place (linear interpolation; 0 before the record
    starts), over ``PREVIEW_SCALE``."""
    pv_buf, pv_D, pv_x = _v2(A, EF.pv_buf), _v1(A, EF.pv_D), _v1(A, EF.pv_x)
    n, n_buf = _i1(A, EI.pv_n)[e], pv_buf.shape[1]
    scale = _v1(A, EF.cfg)[C.PREVIEW_SCALE]
    K = pv_x.shape[0]
    for p in range(pv_D.shape[0]):
        for k in range(K):
            pos = (n - 1) - (pv_D[p] - pv_x[k]) / (v * dt)  # sample index (fractional) of the record
            val = 0.0
            if pos >= 0.0:
                i0 = int(pos)
                f = pos - i0
                a0 = pv_buf[e, i0 % n_buf]
                a1 = pv_buf[e, (i0 + 1) % n_buf] if i0 + 1 <= n - 1 else a0
                val = a0 + f * (a1 - a0)
            ob[o + p * K + k] = val / scale


@_jit()
def _observe_track(e, A, ob, o, x):
    """``ob[o:]``: for every car ``j`` (leading wheelset ``tp_d[j]`` [m] behind the first axle at ``x`` [m]) and
    every distance ``tp_x[k]`` [m] ahead of it, the episode's track survey ``tp_tab[e]`` (grid ``tp_x0 + i tp_h``
    [m]; linear between its points, its end values beyond them) there, over ``TRACK_SCALE``."""
    cfg, tab, tp_d, tp_x = _v1(A, EF.cfg), _v2(A, EF.tp_tab), _v1(A, EF.tp_d), _v1(A, EF.tp_x)
    x0, h, scale = cfg[C.tp_x0], cfg[C.tp_h], cfg[C.TRACK_SCALE]
    n, K = tab.shape[1], tp_x.shape[0]
    for j in range(tp_d.shape[0]):
        for k in range(K):
            s = min(max((x - tp_d[j] + tp_x[k] - x0) / h, 0.0), n - 1.0)  # grid index (fractional)
            i0 = min(int(s), n - 2)
            f = s - i0
            ob[o + j * K + k] = (tab[e, i0] + f * (tab[e, i0 + 1] - tab[e, i0])) / scale


@_jit()
def _observe(e, u_now, obs, A, stroke, rate):
    """The observation of env ``e`` into ``obs[e]`` (float32; layout in ``TrainTrackBridgeEnv``'s docstring),
    from its state, the strokes and rates of :func:`_strokes` and its last commands ``u_now[e]``."""
    cfg, v_est, ctrl_idx, iz, ip = _v1(A, EF.cfg), _v2(A, EF.v_est), _i1(A, EI.ctrl_idx), _i1(A, EI.iz), _i1(A, EI.ip)
    q, qd, qdd, speed, x0, t_start, d = _v2(A, PF.q), _v2(A, PF.qd), _v2(A, PF.qdd), _v1(A, PF.speed), \
        _v1(A, PF.x0), _v1(A, PF.t_start), _v1(A, PF.d)
    step_index, dt = _i1(A, PI.step_index), A[4][PS.dt]
    Nv = iz.shape[0]
    n_ctrl = ctrl_idx.shape[0]
    m = Nv * n_ctrl
    n = q.shape[1]
    stroke_limit, L, x_end_last = cfg[C.stroke_limit], cfg[C.L_pivot], cfg[C.x_end_last]
    A_S, R_S, S_S, V_S = cfg[C.A_SCALE], cfg[C.RATE_SCALE], cfg[C.SPEED_SCALE], cfg[C.VEL_SCALE]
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
    if cfg[C.vel_estimates] > 0.5:
        for j in range(2 * Nv):
            obs[e, o + j] = v_est[e, j] / V_S
        o += 2 * Nv
    if cfg[C.line_info] > 0.5:  # the line ahead of the first axle: next span's start and end, on it, its span
        _observe_line(obs[e], o, x_last + d[d.shape[0] - 1], _v2(A, EF.span_x), cfg[C.LINE_SCALE])
        o += 4
    if cfg[C.actuator_lag] > 0.5:  # the actual settings, as commands
        k, c, k0, c0 = _v3(A, PF.k), _v3(A, PF.c), _v1(A, PF.k0), _v1(A, PF.c0)
        for jv in range(Nv):
            for ic in range(n_ctrl):
                el = ctrl_idx[ic]
                obs[e, o + jv * n_ctrl + ic] = to_command(k[e, jv, el] / k0[el], cfg[C.k_lo], cfg[C.k_hi])
                obs[e, o + m + jv * n_ctrl + ic] = to_command(c[e, jv, el] / c0[el], cfg[C.c_lo], cfg[C.c_hi])
        o += 2 * m
    if cfg[C.preview] > 0.5:
        _observe_preview(e, A, obs[e], o, speed[e], dt)
        o += _v1(A, EF.pv_D).shape[0] * _v1(A, EF.pv_x).shape[0]
    if cfg[C.track_preview] > 0.5:  # the surveyed track ahead of every car's leading wheelset
        _observe_track(e, A, obs[e], o, x_last + d[d.shape[0] - 1])
        o += Nv * _v1(A, EF.tp_x).shape[0]
    if cfg[C.full_state] > 0.5:
        for j in range(n):
            obs[e, o + j] = q[e, j]
            obs[e, o + n + j] = qd[e, j]


@_jit()
def _finish(e, safe, clipped, ua, n_i, u_now, obs, A, ms, stroke, rate, vv, vd):
    """End of env ``e``'s control interval: reward terms, safety flags, episode end and the running metrics
    into ``out[e]`` (:data:`~ttb_env.envs.schema.OUT`), then the observation (zero after a non-finite
    state).  ``safe``: the state stayed finite; ``ms``: the interval's summed squared signals."""
    cfg, ctrl_idx, out = _v1(A, EF.cfg), _i1(A, EI.ctrl_idx), _v2(A, EF.out)
    min_contact, max_stroke, effort_sum = _v1(A, EF.min_contact), _v1(A, EF.max_stroke), _v1(A, EF.effort_sum)
    elapsed = _i1(A, EI.elapsed)
    speed, x0, t_start, d = _v1(A, PF.speed), _v1(A, PF.x0), _v1(A, PF.t_start), _v1(A, PF.d)
    step_index, dt = _i1(A, PI.step_index), A[4][PS.dt]
    n_sub = A[4][ES.n_sub]
    Nv = stroke.shape[0]
    n_ctrl = ctrl_idx.shape[0]
    n_act = u_now.shape[1]
    stroke_limit, a_ref, w_pitch = cfg[C.stroke_limit], cfg[C.a_ref], cfg[C.w_pitch]
    w_stroke, w_effort = cfg[C.w_stroke], cfg[C.w_effort]
    r_acc = 0.0
    for jv in range(Nv):
        r_acc += (ms[jv] + w_pitch * ms[Nv + jv]) / n_sub
    r_acc = r_acc / Nv / (a_ref * a_ref)
    # strokes and rates of every element, from the axle state of the last step
    r_stroke = 0.0
    mx = 0.0
    over = False
    _strokes(e, A, n_i, stroke, rate, vv, vd)
    for jv in range(Nv):
        for ic in range(n_ctrl):
            st = stroke[jv, ctrl_idx[ic]]
            scl = st / stroke_limit
            ex = abs(scl) - 1.0
            if ex > 0.0:
                r_stroke += ex * ex
            if abs(st) > mx or not np.isfinite(st):
                mx = abs(st)
            if abs(scl) > cfg[C.safety_stroke_factor]:
                over = True
    r_stroke /= (Nv * n_ctrl)
    r_effort = 0.0
    for i in range(n_act):
        r_effort += ua[i] * ua[i]
    r_effort /= n_act
    elapsed[e] += 1
    effort_sum[e] += r_effort
    if mx > max_stroke[e] or not np.isfinite(mx):
        max_stroke[e] = mx
    lift_off = min_contact[e] < 0.0
    violation = (not safe) or lift_off or over or not np.isfinite(r_acc)
    r_safety = -cfg[C.safety_penalty] if violation else 0.0
    if not np.isfinite(r_acc):
        r_acc = 0.0
    t = t_start[e] + dt * step_index[e]
    x_last = x0[e] + speed[e] * t - d[d.shape[0] - 1]
    out[e, O.reward] = -(r_acc + w_stroke * r_stroke + w_effort * r_effort) + r_safety
    out[e, O.reward_acc] = r_acc
    out[e, O.reward_stroke] = r_stroke
    out[e, O.reward_effort] = r_effort
    out[e, O.reward_safety] = r_safety
    out[e, O.safety_violation] = 1.0 if violation else 0.0
    out[e, O.lift_off] = 1.0 if lift_off else 0.0
    out[e, O.over_stroke] = 1.0 if over else 0.0
    out[e, O.done] = 1.0 if (violation or x_last >= cfg[C.x_end_last] - 1e-9) else 0.0
    out[e, O.clipped] = clipped
    _report(e, A)
    if not safe:
        for i in range(obs.shape[1]):
            obs[e, i] = 0.0
        return
    _observe(e, u_now, obs, A, stroke, rate)


@_jit()
def _report(e, A):
    """What every ``info`` of env ``e`` reports (at a step and at a reset): time [s], speed [m/s], clipped count
    and the running metrics of its episode (worst car) into ``out[e]``, the settings into ``sinfo[e]``
    (:func:`_report_settings`)."""
    out, sum_az2, sum_aw2, peak_az = _v2(A, EF.out), _v2(A, EF.sum_az2), _v2(A, EF.sum_aw2), _v2(A, EF.peak_az)
    min_contact, max_stroke, effort_sum = _v1(A, EF.min_contact), _v1(A, EF.max_stroke), _v1(A, EF.effort_sum)
    elapsed, rec_i = _i1(A, EI.elapsed), _i1(A, EI.rec_i)
    speed, t_start, step_index, dt = _v1(A, PF.speed), _v1(A, PF.t_start), _i1(A, PI.step_index), A[4][PS.dt]
    out[e, O.t] = t_start[e] + dt * step_index[e]
    out[e, O.speed] = speed[e]
    out[e, O.n_clipped] = _i1(A, EI.n_clipped)[e]
    nrec = max(rec_i[e], 1)
    w_rms = 0.0
    w_peak = 0.0
    w_aw = 0.0
    for jv in range(sum_az2.shape[1]):
        w_rms = max(w_rms, sum_az2[e, jv])
        w_peak = max(w_peak, peak_az[e, jv])
        w_aw = max(w_aw, sum_aw2[e, jv])
    out[e, O.body_acc_rms] = np.sqrt(w_rms / nrec)
    out[e, O.body_acc_peak] = w_peak
    out[e, O.a_w] = np.sqrt(w_aw / nrec)
    out[e, O.bridge_acc_peak] = _v1(A, EF.bridge_acc_peak)[e]
    out[e, O.bridge_disp_peak] = _v1(A, EF.bridge_disp_peak)[e]
    out[e, O.min_contact_force] = min_contact[e]
    out[e, O.max_stroke] = max_stroke[e]
    out[e, O.control_effort] = effort_sum[e] / max(elapsed[e], 1)
    out[e, O.wheel_unloading] = 1.0 - _v1(A, EF.min_q_ratio)[e]
    out[e, O.bump_stop_impacts] = _i1(A, EI.bump_n)[e]
    out[e, O.bump_stop_force_peak] = _v1(A, EF.bump_peak)[e]
    _report_settings(e, A)


# --------------------------------------------------------------------------- the fast physics' stages


@_jit()
def _fast_groups(A, irract):
    """The fast step's arrays as the grouped arguments of ``_nb_env_step`` (state, const, table, track,
    veh, irr) and of the line's ``_nb_line_env_step`` (``line``, ``ltracks``), viewed once per call."""
    S = A[4]
    state = (_v2(A, PF.q), _v2(A, PF.qd), _v2(A, PF.qdd), _i1(A, PI.step_index), _v1(A, PF.speed), _v1(A, PF.x0),
             _v1(A, PF.t_start))
    const = (_v1(A, PF.d), A[4][PS.dt], _v1(A, FF.a), S[FS.ramp], S[FS.wlo], S[FS.whi])
    table = (_v3(A, FF.D), _v3(A, FF.Zn), _v1(A, FF.tx), _v1(A, FF.th), S[FS.l0], S[FS.lb], S[FS.hL], S[FS.hB],
             int(S[FS.nL]), int(S[FS.nBr]))
    track = (_v2(A, FF.T_M), _v2(A, FF.T_C), S[FS.direct] > 0.5, _v3(A, FF.TR), S[FS.arrow] > 0.5, _v3(A, FF.AR),
             _v3(A, FF.BB), _v2(A, FF.RR))
    veh = (_v2(A, FF.Mi), _v1(A, FF.m_a), _v4(A, FF.Kii), _v4(A, FF.Kia), _v4(A, FF.Kaa), _v4(A, FF.Cii),
           _v4(A, FF.Cia), _v4(A, FF.Caa), _v3(A, FF.fi0), _v3(A, FF.fa0), _v4(A, FF.Aii_inv), _v4(A, FF.R),
           _v4(A, FF.RAi), _v4(A, FF.Wg), _v4(A, FF.Wgd))
    irr = (_v3(A, FF.irrC), _v2(A, FF.irrxb), _i1(A, FI.irrn), _v1(A, FF.irrx0), _v1(A, FF.irrh), irract)
    line = (_i1(A, PI.line_cfg), S[FS.P], _v1(A, FF.rk), _v1(A, FF.ramp_), _i1(A, FI.rsin), _v1(A, FF.sxs),
            _i1(A, FI.stype), _i1(A, FI.scol), _v4(A, FF.Dpsi), _v2(A, FF.px), _v2(A, FF.ph), _v2(A, FF.pseg),
            _i1(A, FI.cj0), _i1(A, FI.cj1), _i1(A, FI.cmb), _i2(A, FI.cmap), _i2(A, FI.ccol))
    ltracks = (_v4(A, FF.LAR), _v4(A, FF.LBB), _v3(A, FF.LRR), _v3(A, FF.LEZ))
    return state, const, table, track, veh, irr, line, ltracks


@_jit()
def _start_state(e, A, work, groups):
    """Start of env ``e``'s episode after the batched solver's reset, its axle rows and irregularity at the start
    in ``work`` (the model's ``start`` part, :func:`_model`): if ``pending[e]``, the initial state
    from the linear maps (``BatchedCMSSolver._reset_by_maps``): ``q = q0 + Q_r r``, ``q' = 0``,
    ``q'' = a0 + A_r r + A_rd r' + A_rdd r'' - v (b1 + B1 r) - v^2 (b2 + B2 r)`` with ``smm = [Q_r, A_r,
    A_rd, A_rdd, B1, B2]`` (6, n, Na), ``smv = [q0, a0, b1, b2]`` (4, n) and the irregularity ``r, r', r''``
    under the axles; then the axle state ``v_a = G q_B + r``, ``v_a' = G' q_B + G q_B' + r'`` into
    ``xout[0, e]`` and the contact forces of Eq. (21) into ``cout[0, e]``."""
    state, const, table, track, veh, irr, line, ltracks = groups
    q, qd, qdd, step_index, speed = state[0], state[1], state[2], state[3], state[4]
    cout, xout, d, m_a = _v3(A, PF.cout), _v4(A, PF.xout), const[0], veh[1]
    Kia, Kaa, Cia, Caa, fa0 = veh[3], veh[4], veh[6], veh[7], veh[9]
    smm, smv, pending = _v3(A, FF.smm), _v2(A, FF.smv), _i1(A, FI.pending)
    Na = d.shape[0]
    Nv = Kaa.shape[1]
    na = Kaa.shape[2]
    ni = Kia.shape[2]
    G, Gd, Gdd, r, rd, rdd, wt = work[0], work[1], work[2], work[5], work[6], work[7], work[24]
    nB = G.shape[1]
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
def _blocks(e, A, veh, fsc, isc, o, oi):
    """The vehicle blocks ``veh`` of env ``e`` from its settings ``k, c`` and its loads with the bump-stop forces
    ``f_el`` (``BatchedCMSSolver._build_train_blocks``'s formulas); scratch carved from ``fsc``, ``isc`` at
    offsets ``o``, ``oi`` (their room checked by the caller: :func:`fast_scratch_size`)."""
    a = _v1(A, FF.a)
    B = _v2(A, PF.B)
    n_v = B.shape[1]
    ni = veh[2].shape[2]
    Kv, o = _cut2(fsc, o, n_v, n_v)
    Cv, o = _cut2(fsc, o, n_v, n_v)
    Aii, o = _cut2(fsc, o, ni, ni)
    inv, o = _cut2(fsc, o, ni, ni)
    LU, o = _cut2(fsc, o, ni, ni)
    inv_e, o = _cut(fsc, o, ni)
    inv_col, o = _cut(fsc, o, ni)
    inv_perm, oi = _cut(isc, oi, ni)
    _nb_blocks(e, _setting(A), veh, a[0], a[1], (Kv, Cv, Aii, inv, LU, inv_perm, inv_e, inv_col))


@_jit()
def _env_scratch(A, ch, n_act):
    """The env's scratch arrays, carved from row ``ch`` of its scratch (sizes: :func:`env_scratch_size`)."""
    Nv = _i1(A, EI.iz).shape[0]
    n_e, n_v = _v2(A, PF.B).shape
    esc = _v2(A, EF.scratch)[ch]
    _check_room(esc, env_scratch_size(Nv, n_e, n_v, n_act))
    sig, o = _cut(esc, 0, 2 * Nv)
    wsig, o = _cut(esc, o, 2 * Nv)
    ms, o = _cut(esc, o, 2 * Nv)
    stroke, o = _cut2(esc, o, Nv, n_e)
    rate, o = _cut2(esc, o, Nv, n_e)
    vv, o = _cut(esc, o, n_v)
    vd, o = _cut(esc, o, n_v)
    ua, o = _cut(esc, o, n_act)
    return sig, wsig, ms, stroke, rate, vv, vd, ua


#: the models, one span and a line (``model`` of :func:`_interval_range`: a compile-time constant)
SPAN, LINE = 0, 1


def _model(model, start, e, A, work, fsc, isc, groups, outs, dummy2, dummy3):
    """The model's part of env ``e``'s interval: at the start of an episode (``start``) the axle rows and
    irregularity at its current step into ``work``, else one Newmark step.  One span (:data:`SPAN`:
    :func:`~ttb_env.solver.step_kernels._nb_rows`, :func:`~ttb_env.solver.step_kernels._nb_env_step`) or a line
    (:data:`LINE`: :func:`~ttb_env.solver.line_kernels._nb_line_rows`, and
    :func:`~ttb_env.solver.line_kernels._nb_line_env_step` in the compact columns of its configuration, scratch
    ``fsc``, ``isc``).  Compiled code only, ``model`` a constant: the overload below compiles that model's part
    alone, so an env never compiles the other model's step."""
    raise NotImplementedError("_model is called from compiled code only")


def _span_model(model, start, e, A, work, fsc, isc, groups, outs, dummy2, dummy3):
    state, const, table, track, veh, irr, line, ltracks = groups
    if start:
        _nb_rows(e, state[3][e], state, const, table, irr, False, work)
    else:
        _nb_env_step(e, 0, work, state, const, table, track, veh, irr, outs)


def _line_model(model, start, e, A, work, fsc, isc, groups, outs, dummy2, dummy3):
    state, const, table, track, veh, irr, line, ltracks = groups
    if start:
        _nb_line_rows(e, state[3][e], state, const, line, ltracks, irr, work)
    else:
        _nb_line_env_step(e, 0, fsc, isc, state, const, line, ltracks, veh, irr, outs, dummy2, dummy3)


@numba.extending.overload(_model, prefer_literal=True, inline="always")
def _model_overload(model, start, e, A, work, fsc, isc, groups, outs, dummy2, dummy3):
    if not isinstance(model, numba.types.IntegerLiteral) or model.literal_value not in (SPAN, LINE):
        raise numba.core.errors.TypingError(f"model = {model} is invalid: valid values are the constants SPAN, LINE")
    return _line_model if model.literal_value == LINE else _span_model


@_jit()
def _interval_range(e_lo, e_hi, active, act, start, u_now, obs, irract, model, A, ch):
    """One control interval of the ``active`` envs among ``e_lo <= e < e_hi`` (``start``: instead, the first
    sample of their episodes after the solver's reset, see :func:`span_interval`), the solver's part that of
    ``model`` (:data:`SPAN` or :data:`LINE`, a constant: :func:`_model`).  Chunk ``ch`` works in row ``ch`` of the
    scratch."""
    groups = _fast_groups(A, irract)  # the fast step's arrays, viewed once per call
    state, const, table, track, veh, irr, line, ltracks = groups
    q = state[0]
    dummy3, pending = _v3(A, FF.dummy3), _i1(A, FI.pending)
    dummy2 = _v2(A, FF.dummy2)
    outs = (_v3(A, PF.cout), True, dummy3, False, dummy3, False, _v4(A, PF.xout), True)
    n_sub = int(A[4][ES.n_sub])
    out = _v2(A, EF.out)
    Nv, ni = veh[2].shape[1], veh[2].shape[2]
    n = q.shape[1]
    nB = n - Nv * ni
    Na = const[0].shape[0]
    # scratch: views of this chunk's rows (a call allocates nothing)
    fsc, isc = _v2(A, FF.fscratch)[ch], _i2(A, FI.iscratch)[ch]
    nf_all, ni_all = fast_scratch_size(Na, nB, n, ni, Nv, _v2(A, PF.B).shape[1])
    _check_room(fsc, nf_all)  # (the solver step's scratch, then the vehicle blocks': _blocks carves unchecked)
    _check_room(isc, ni_all)
    work = _nb_workspace_at(fsc, isc, Na, nB, n, ni, Nv)
    fo, fi = _nb_workspace_size(Na, nB, n, ni, Nv)
    sig, wsig, ms, stroke, rate, vv, vd, ua = _env_scratch(A, ch, act.shape[1])
    for e in range(e_lo, e_hi):
        if not active[e]:
            continue
        if start:  # ---- first sample of an episode (state set by the solver's reset): no commands, no steps
            _zero(e, u_now, A)  # (no bump-stop forces yet: the reset's loads are those of the settings)
            if pending[e]:  # the reset left the base suspension's blocks and the state by the maps to this call
                _blocks(e, A, veh, fsc, isc, fo, fi)
            _model(model, start, e, A, work, fsc, isc, groups, outs, dummy2, dummy3)  # (start: True, a variable)
            _start_state(e, A, work, groups)
            _sample(e, A, sig, wsig, ms)
            _strokes(e, A, ni, stroke, rate, vv, vd)
            _observe(e, u_now, obs, A, stroke, rate)
            _report(e, A)
            continue
        bad, clipped, changed = _actuate(e, act, u_now, A, ua)
        out[e, O.bad_action] = 1.0 if bad else 0.0
        if bad:
            continue
        if changed:
            _blocks(e, A, veh, fsc, isc, fo, fi)
        for j in range(2 * Nv):
            ms[j] = 0.0
        safe = not bad  # (True, as a computed value: a literal would compile _finish twice)
        for s in range(n_sub):
            if _actuator(e, A):
                _blocks(e, A, veh, fsc, isc, fo, fi)
            _model(model, start, e, A, work, fsc, isc, groups, outs, dummy2, dummy3)  # (start: False, a variable)
            _sample(e, A, sig, wsig, ms)
            if _bump(e, A, ni, stroke, rate, vv, vd):
                _loads(e, A, veh)
            for j in range(n):
                if not np.isfinite(q[e, j]):
                    safe = False
            if not safe:
                break
        _finish(e, safe, clipped, ua, ni, u_now, obs, A, ms, stroke, rate, vv, vd)


# --------------------------------------------------------------------------- the entry points, one per model


@_jit()
def span_interval(start, active, act, u_now, obs, irract, F, LF, I, LI, S):
    """One control interval of every active env of one span, serially (:func:`_interval_range` of
    :data:`SPAN`); with ``start``, instead, the start of their episodes after their solver's reset: the
    initial state from the linear maps and the base suspension's vehicle blocks where the reset left them to
    this call (``BatchedCMSSolver.reset(defer=True)``, the ``pending`` flags), env state zeroed, the first
    sample's bookkeeping and the observation (``act`` is not read).  ``F, LF, I, LI, S``: the arena
    (:attr:`Arena.packed`)."""
    _interval_range(0, active.shape[0], active, act, start, u_now, obs, irract, SPAN, (F, LF, I, LI, S), 0)


@_jit()
def line_interval(start, active, act, u_now, obs, irract, F, LF, I, LI, S):
    """:func:`span_interval` over a line (:data:`LINE`)."""
    _interval_range(0, active.shape[0], active, act, start, u_now, obs, irract, LINE, (F, LF, I, LI, S), 0)


@_jit(parallel=True)
def span_interval_parallel(n_chunks, active, act, u_now, obs, irract, F, LF, I, LI, S):
    """:func:`span_interval` with the envs split into ``n_chunks`` contiguous chunks run on numba's threads
    (every env writes only its own rows; each chunk has its own scratch rows)."""
    A = (F, LF, I, LI, S)
    N = active.shape[0]
    if n_chunks > A[1][EF.scratch, 1] or n_chunks > A[1][FF.fscratch, 1]:
        raise ValueError("n_chunks exceeds the rows of the scratch")
    for ch in _prange(n_chunks):
        _interval_range(ch * N // n_chunks, (ch + 1) * N // n_chunks, active, act, False, u_now, obs, irract,
                        SPAN, A, ch)


@_jit(parallel=True)
def line_interval_parallel(n_chunks, active, act, u_now, obs, irract, F, LF, I, LI, S):
    """:func:`span_interval_parallel` over a line (:data:`LINE`)."""
    A = (F, LF, I, LI, S)
    N = active.shape[0]
    if n_chunks > A[1][EF.scratch, 1] or n_chunks > A[1][FF.fscratch, 1]:
        raise ValueError("n_chunks exceeds the rows of the scratch")
    for ch in _prange(n_chunks):
        _interval_range(ch * N // n_chunks, (ch + 1) * N // n_chunks, active, act, False, u_now, obs, irract,
                        LINE, A, ch)
