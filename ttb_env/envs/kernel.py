"""Compiled environment interval: one control step of ``N`` envs in one numba call.

The vector environment's numpy path (:meth:`TrainTrackBridgeVectorEnv._step_core_numpy`)
costs ~150 small numpy calls per env step: mapping the commands to ``k, c``, rebuilding
the vehicle blocks, the solver steps, the ISO 2631 ``Wk`` filter, the running metrics,
the rewards and the observation.  At the sizes of these envs every call is dominated by
its overhead, so :func:`interval` does all of it in one compiled loop per env:

1. commands ``u`` -> ``k = k0 (1 + u (k_max/k0 - 1))`` (``u >= 0``) or ``k0 (1 + u (1 - k_min/k0))``
   (likewise ``c``) and, where they changed, the vehicle blocks of
   :meth:`~ttb_env.solver.batched.BatchedCMSSolver._build_train_blocks` (same formulas);
2. ``n_sub`` Newmark steps by :func:`ttb_env.solver.batched._nb_env_step`, each followed by the
   single env's per-sample bookkeeping (velocity estimates, ``Wk`` filter in direct form II
   transposed as ``scipy.signal.sosfilt``, records, sums, peaks, deck acceleration and
   displacement, smallest contact force), stopping at a non-finite state;
3. the reward terms, safety flags, episode end and the observation, as
   :meth:`TrainTrackBridgeEnv.step` defines them.

Only available with numba; the numpy path stays the reference (tested equal).
"""

from __future__ import annotations

import math

import numpy as np

from ..solver.batched import _jit, _nb_env_step, _nb_gauss_solve, _nb_workspace, _prange


#: Columns of :func:`interval`'s ``out``: the step's reward terms and flags, then the running
#: metrics of ``TrainTrackBridgeEnv``'s ``info`` (worst car), time [s] and this step's clipped count.
OUT_FIELDS = ("reward", "reward_acc", "reward_stroke", "reward_effort", "reward_safety", "safety_violation",
              "lift_off", "over_stroke", "done", "body_acc_rms", "body_acc_peak", "a_w", "bridge_acc_peak",
              "bridge_disp_peak", "min_contact_force", "max_stroke", "control_effort", "t", "clipped",
              "bad_action")
OUT_BAD_ACTION = 19


@_jit()
def _nb_inv(A, out):
    """``out = A^{-1}`` (small dense ``A``), one column at a time by :func:`_nb_gauss_solve`."""
    n = A.shape[0]
    Ac = np.empty((n, n))
    col = np.empty(n)
    for j in range(n):
        for i in range(n):
            col[i] = 1.0 if i == j else 0.0
            for k in range(n):
                Ac[i, k] = A[i, k]
        _nb_gauss_solve(Ac, col, n)
        for i in range(n):
            out[i, j] = col[i]


@_jit()
def _nb_blocks(e, k, c, B, k0, delta_s, f0, Mi, m_a, a0, a1,
               Kii, Kia, Kaa, Cii, Cia, Caa, fi0, fa0, Aii_inv, Rm, RAi, Wg, Wgd, Kv, Cv, Aii, inv):
    """Vehicle blocks of env ``e`` from its ``k``, ``c`` (N/m, N s/m; shape (Nv, n_e)): the
    formulas of ``BatchedCMSSolver._build_train_blocks``.  ``Kv, Cv`` (n_v, n_v), ``Aii, inv``
    (n_i, n_i): scratch."""
    n_e, n_v = B.shape
    Nv = k.shape[1]
    ni = Kii.shape[2]
    na = Kaa.shape[2]
    for jv in range(Nv):
        for i in range(n_v):
            for j in range(n_v):
                sk = 0.0
                sc = 0.0
                for el in range(n_e):
                    bb = B[el, i] * B[el, j]
                    sk += bb * k[e, jv, el]
                    sc += bb * c[e, jv, el]
                Kv[i, j] = sk
                Cv[i, j] = sc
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
        _nb_inv(Aii, inv)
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


@_jit()
def interval(*args):
    """One control interval of every active env, serially (see :func:`_interval_range`)."""
    _interval_range(0, args[0].shape[0], *args)


@_jit(parallel=True)
def interval_parallel(n_chunks, *args):
    """:func:`interval` with the envs split into ``n_chunks`` contiguous chunks run on numba's threads
    (every env writes only its own rows; each chunk has its own scratch arrays)."""
    N = args[0].shape[0]
    for ch in _prange(n_chunks):
        _interval_range(ch * N // n_chunks, (ch + 1) * N // n_chunks, *args)


@_jit()
def _interval_range(e_lo, e_hi, active, act, n_sub, cfg, ctrl_idx, iz, ip, rows_b, sos,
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
             cout, xout, dummy3, obs, out):
    """One control interval of the ``active`` envs among ``e_lo <= e < e_hi``.

    ``cfg``: float64 array ``[k_lo, k_hi, c_lo, c_hi, stroke_limit, a_ref, w_pitch, w_stroke, w_effort,
    safety_stroke_factor, safety_penalty, weighted, L_pivot, x_end_last, vel_estimates, full_state,
    vel_hp_c, A_SCALE, RATE_SCALE, SPEED_SCALE, VEL_SCALE]``.
    ``out`` (N, len(OUT_FIELDS)) receives :data:`OUT_FIELDS` per active env (flags as 0/1);
    ``obs`` (N, n_obs) float32 receives the observations (active envs only).
    """
    N = q.shape[0]
    Nv = k.shape[1]
    n_ctrl = ctrl_idx.shape[0]
    n_e = B.shape[0]
    n_v = B.shape[1]
    ni = Kii.shape[2]
    nB = D.shape[2]
    mb = rows_b.shape[1]
    na = Kaa.shape[2]
    n = q.shape[1]
    n_sec = sos.shape[0]
    m = Nv * n_ctrl
    k_lo, k_hi, c_lo, c_hi = cfg[0], cfg[1], cfg[2], cfg[3]
    stroke_limit, a_ref, w_pitch, w_stroke, w_effort = cfg[4], cfg[5], cfg[6], cfg[7], cfg[8]
    s_factor, s_penalty, weighted, L = cfg[9], cfg[10], cfg[11] > 0.5, cfg[12]
    x_end_last, vel_est_on, full_state, vc = cfg[13], cfg[14] > 0.5, cfg[15] > 0.5, cfg[16]
    A_S, R_S, S_S, V_S = cfg[17], cfg[18], cfg[19], cfg[20]
    a0, a1 = a[0], a[1]
    sig = np.empty(2 * Nv)
    wsig = np.empty(2 * Nv)
    ms = np.empty(2 * Nv)
    stroke = np.empty((Nv, n_e))
    rate = np.empty((Nv, n_e))
    vv = np.empty(n_v)
    vd = np.empty(n_v)
    ua = np.empty(act.shape[1])
    Kv = np.empty((n_v, n_v))
    Cv = np.empty((n_v, n_v))
    Aii = np.empty((ni, ni))
    inv = np.empty((ni, ni))
    work = _nb_workspace(d.shape[0], nB, n, ni, Nv)
    for e in range(e_lo, e_hi):
        if not active[e]:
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
                       Kii, Kia, Kaa, Cii, Cia, Caa, fi0, fa0, Aii_inv, Rm, RAi, Wg, Wgd, Kv, Cv, Aii, inv)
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


def num_threads() -> int:
    """numba's thread count (1 without numba)."""
    try:
        import numba

        return int(numba.get_num_threads())
    except ImportError:  # pragma: no cover
        return 1


def config_vector(env_cfg: dict, proto, consts) -> np.ndarray:
    """The ``cfg`` array of :func:`interval` from an env configuration and its prototype env."""
    A_SCALE, RATE_SCALE, SPEED_SCALE, VEL_HP_HZ, VEL_SCALE = consts
    return np.array([proto.k_range[0], proto.k_range[1], proto.c_range[0], proto.c_range[1],
                     env_cfg["stroke_limit"], env_cfg["a_ref"], env_cfg["w_pitch"], env_cfg["w_stroke"],
                     env_cfg["w_effort"], env_cfg["safety_stroke_factor"], env_cfg["safety_penalty"],
                     1.0 if env_cfg["reward_weighting"] == "Wk" else 0.0, proto.L_pivot, proto.x_end_last,
                     1.0 if env_cfg["velocity_estimates"] else 0.0, 1.0 if env_cfg["full_state"] else 0.0,
                     2.0 * math.pi * VEL_HP_HZ, A_SCALE, RATE_SCALE, SPEED_SCALE, VEL_SCALE], float)
