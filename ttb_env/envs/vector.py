"""Natively batched vector environment and a Stable-Baselines3 ``VecEnv`` adapter.

:class:`TrainTrackBridgeVectorEnv` runs ``num_envs`` copies of
:class:`~ttb_env.envs.ttb.TrainTrackBridgeEnv` on one
:class:`~ttb_env.solver.batched.BatchedCMSSolver`: same observations, actions, rewards,
``info`` (as a dict of arrays with ``_key`` masks, gymnasium's vector convention),
episode logic and seeding as ``gymnasium.vector.SyncVectorEnv`` over single envs:

* ``reset(seed=s)`` seeds sub-env ``i`` with ``s + i`` (a list seeds each); every
  sub-env draws its speed and irregularity from its own ``np_random`` exactly as a
  single env does, so episode ``k`` of sub-env ``i`` is the single env's episode ``k``;
* autoreset: ``metadata["autoreset_mode"] = AutoresetMode.NEXT_STEP`` (gymnasium 1.x's
  default): the step after a sub-env's episode ended returns that sub-env's reset
  observation and reset info with reward 0, ``terminated = truncated = False``, its
  action ignored;
* ``options={"reset_mask": mask}`` resets only the masked sub-envs.

Results agree with single envs to the interpolation error of the tabulated shapes
(``docs/performance.md``: about 1e-10 relative in the states; tested to 1e-6 on
whole episodes), not bit for bit.  One deliberate difference: a non-finite state,
which makes the single env's solver raise ``FloatingPointError``, terminates only that
sub-env here as a safety violation (zero observation, ``safety_penalty``).

Registered as the ``vector_entry_point`` of every id, so
``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")`` builds it.
:class:`SB3VecEnvAdapter` exposes it as a Stable-Baselines3 ``VecEnv`` (immediate reset,
``terminal_observation`` in ``infos``).
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from .. import comfort
from . import kernel
from ..physics.irregularity import IrregularityProfile
from ..solver.batched import BatchedCMSSolver
from .ttb import A_SCALE, RATE_SCALE, SPEED_SCALE, VEL_HP_HZ, VEL_SCALE, TrainTrackBridgeEnv, _scale

_BASE_KEYS = ("reward_acc", "reward_stroke", "reward_effort", "reward_safety", "n_clipped", "t", "speed",
              "body_acc_rms", "body_acc_peak", "a_w", "bridge_acc_peak", "bridge_disp_peak",
              "min_contact_force", "max_stroke", "control_effort")


def linspace_part_range(start, stop, num, lo, hi, pad=0):
    """``(j0, j1, first, last)``: the part of ``np.linspace(start, stop, num)`` from ``pad`` points before
    its first point ``>= lo`` to ``pad`` points after its first point ``>= hi`` (``np.searchsorted``
    positions) as its indices and end points, equal to the slice's bit for bit but without building the
    grid (``linspace``'s points are ``j * step + start``, the last ``stop``)."""
    step = (stop - start) / (num - 1)

    def point(j):
        return stop if j == num - 1 else float(j) * step + start

    def first_at_least(x):  # np.searchsorted(grid, x): the number of points < x
        k = min(max(int(math.ceil((x - start) / step)), 0), num)
        while k > 0 and point(k - 1) >= x:
            k -= 1
        while k < num and point(k) < x:
            k += 1
        return k

    j0, j1 = max(0, first_at_least(lo) - pad), min(num - 1, first_at_least(hi) + pad)
    return j0, j1, point(j0), point(j1)


class TrainTrackBridgeVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` train–track–bridge suspension-control envs stepped in lock step.

    Parameters
    ----------
    num_envs : int
    render_mode : None
        Rendering is not supported by the batched env (use a single env).
    backend : {"auto", "numpy", "numba"}
        Solver kernel (see :class:`~ttb_env.solver.batched.BatchedCMSSolver`).
    shape_dx : float
        Node spacing of the tabulated shapes [m].
    fused : bool
        With the numba backend, run each control interval (commands, vehicle blocks, solver
        steps, filter, metrics, rewards, observation) as one compiled call
        (:mod:`ttb_env.envs.kernel`); ``False`` keeps the numpy bookkeeping around the compiled
        solver steps (the reference it is tested against).
    parallel : bool
        With the numba backend, spread the envs over numba's threads (``NUMBA_NUM_THREADS``, default
        one per core) in contiguous chunks; results are identical to the serial run.
    **kwargs
        Any key of :func:`ttb_env.envs.config.default_config`, as for the single env.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, render_mode=None, backend: str = "auto", shape_dx: float = 0.1,
                 fused: bool = True, parallel: bool = False, **kwargs):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs = {num_envs!r} is invalid: valid range is [1, inf)")
        if render_mode is not None:
            raise ValueError(f"render_mode = {render_mode!r} is invalid for the vector env: valid value is None")
        self.render_mode = None
        self.proto = proto = TrainTrackBridgeEnv(backend="exact", **kwargs)  # validates the configuration, gives the spaces
        self.config = proto.config
        self.num_envs = N = int(num_envs)
        self.single_observation_space = proto.observation_space
        self.single_action_space = proto.action_space
        self.observation_space = batch_space(proto.observation_space, N)
        self.action_space = batch_space(proto.action_space, N)
        self.spec = None
        self.n_sub = proto.n_sub
        self.Nv, self.n_ctrl, self.ctrl_idx = proto.Nv, int(proto.n_ctrl), proto.ctrl_idx
        self.fs = proto.fs
        self.solver = s = BatchedCMSSolver(proto.base_scenario, N, proto.track_model, proto._irr_ramp,
                                           shape_dx=shape_dx, backend=backend)
        vm = proto.vehicle_model
        self._ni, self._nB = s.n_i, s.nB
        self._iz = s.nB + np.arange(self.Nv) * s.n_i + proto._body_z
        self._ip = s.nB + np.arange(self.Nv) * s.n_i + proto._body_p
        self._filt = comfort.WeightingFilter(self.fs, "Wk")
        self._fM = self._filt._M
        self._fz = np.zeros((self._fM.shape[0], N * 2 * self.Nv))
        self._k0, self._c0 = vm.k0, vm.c0
        self._xb = np.array([0.25, 0.5, 0.75]) * proto.base_scenario.bridge.lb
        self._rows_b = np.ascontiguousarray(s.tb.shape_bridge(self._xb)[:, : s.mb])  # (3, mb): deck rows on q_b
        d_last = s.d[-1]
        self._d_last = d_last
        self._x0 = proto.base_scenario.x0
        self.distance = proto.x_end_last + d_last - self._x0
        v_min = proto.speed_range[0]
        self._n_rec = self._episode_steps(v_min) * self.n_sub + 1
        self._np_randoms = [None] * N
        self._np_random_seeds = [None] * N
        n_act, n_obs = proto.action_space.shape[0], proto.observation_space.shape[0]
        self._u = np.zeros((N, n_act), np.float32)
        self._obs = np.zeros((N, n_obs), np.float32)
        z = lambda *shape, dtype=float: np.zeros((N,) + shape, dtype)  # noqa: E731
        self._speed, self._n_steps_episode, self._elapsed, self._n_clipped = z(), z(dtype=np.int64), \
            z(dtype=np.int64), z(dtype=np.int64)
        self._rec_i = z(dtype=np.int64)
        self._n_tot = z(dtype=np.int64)
        self._rec_az = np.zeros((N, self._n_rec, self.Nv))
        self._rec_deck = np.zeros((N, self._n_rec, 3))
        self._sum_az2, self._sum_aw2, self._peak_az = z(self.Nv), z(self.Nv), z(self.Nv)
        self._v_est = z(2 * self.Nv)  # leaky-integrated [a_z; L theta''] of every car, as the single env
        self._bridge_acc_peak, self._bridge_disp_peak, self._min_contact = z(), z(), z()
        self._max_stroke, self._effort_sum = z(), z()
        self._autoreset = np.zeros(N, bool)
        self._started = False
        self.episode_irregularity = [None] * N
        self.episode_profiles = [None] * N  # IrregularityProfile of each sub-env's episode (None: flat)
        self.episode_irregularity_seed = np.zeros(N, np.int64)
        self.closed = False
        # compiled interval (numba backend): constants and scratch arrays
        self.fused = bool(fused)
        if s.backend == "numba" and self.fused:
            self._kcfg = kernel.config_vector(self.config, proto, (A_SCALE, RATE_SCALE, SPEED_SCALE, VEL_HP_HZ,
                                                                   VEL_SCALE))
            self._kctrl = np.asarray(self.ctrl_idx, np.int64)
            self._kiz, self._kip = self._iz.astype(np.int64), self._ip.astype(np.int64)
            self._ka = np.array(s._a)
            self._kf0 = vm.loads(vm.k0)
            self._kout = np.zeros((N, len(kernel.OUT_FIELDS)))
            self._kact0 = np.zeros((N, n_act))  # (the act argument of the start, not read)
            self._kargs = None
            self._kp, self._kp_checked = None, False
            n_threads = kernel.num_threads() if parallel else 1
            self._n_chunks = min(N, 4 * n_threads) if n_threads > 1 else 1
            self._kcout = np.zeros((1, N, s.Na))
            self._kxout = np.zeros((1, N, 2, s.Na))
            self._kd3 = np.zeros((1, 1, 1))

    # ---------------------------------------------------------------- helpers

    def _episode_steps(self, v):
        return int(math.ceil(self.distance / v / (self.solver.dt * self.n_sub) - 1e-9))

    def _rng(self, i):
        if self._np_randoms[i] is None:
            self._np_randoms[i], self._np_random_seeds[i] = seeding.np_random(None)
        return self._np_randoms[i]

    @property
    def np_random_seed(self):
        return tuple(self._np_random_seeds)

    def _draw(self, i, options):
        """Speed, irregularity name and seed of sub-env ``i``'s next episode (as ``TrainTrackBridgeEnv.reset``)."""
        return self.proto.draw_episode(self._rng(i), options)

    def _profiles(self, draws):
        """:meth:`_profile` of each ``(irr, irr_seed, v)`` in ``draws``; the profiles on one grid (all
        speeds up to ``v_max``) are tabulated together (one batched chirp-z transform)."""
        out, groups = [], {}
        for irr, irr_seed, v in draws:
            pg = self._profile(irr, irr_seed, v)
            out.append(None if pg is None else pg[0])
            if pg is not None:
                groups.setdefault(pg[1], []).append(pg[0])
        workers = kernel.num_threads() if getattr(self, "_n_chunks", 1) > 1 else 1  # (parallel: transforms in threads)
        for (x_first, x_last, m), profs in groups.items():
            IrregularityProfile._tabulate_uniform(profs, x_first, (x_last - x_first) / (m - 1), m, x_last,
                                                  min(workers, len(profs)))
        return out

    def _profile(self, irr, irr_seed, v):
        """The episode's irregularity profile, drawn exactly as the single env draws it, not yet tabulated,
        and its grid ``(x_first, x_last, points)`` [m, m, -] (uniform), or None for a flat track.

        The single env splines it on the grid of ``IrregularityProfile.precompute()`` over its whole
        tabulation range; here only the part of that same grid the axles visit (plus 48 nodes each
        side) is splined.  A cubic spline's dependence on data ``k`` nodes away decays like
        ``0.268^k``, so on the visited range the two splines agree to round-off (at half the cost).
        """
        proto = self.proto
        if irr == "none" or proto._irr_scale == 0:
            return None
        tr, bs = proto.base_scenario.track, proto.base_scenario
        x_lo = -tr.l0 - bs.train.length - 10.0
        x_hi = proto._irr_x_hi(v)
        p = IrregularityProfile.sample(irr, np.random.default_rng(irr_seed), x_lo, x_hi,
                                       wavelength_band=proto._irr_band, n_components=proto._irr_n,
                                       scale=proto._irr_scale)
        dx = 2.0 * math.pi / float(p.omega.max()) / 40.0  # precompute()'s default spacing
        n = max(int(math.ceil((x_hi - x_lo) / dx)) + 1, 4)
        j0, j1, x_first, x_last = linspace_part_range(x_lo, x_hi, n, *self._visit_range(v), pad=48)
        return p, (x_first, x_last, j1 - j0 + 1)  # (the part of np.linspace(x_lo, x_hi, n) the axles visit, + 48)

    def _visit_range(self, v):
        """Positions [m] the axles can reach in an episode at speed ``v`` (one env step of margin)."""
        v = max(v, self.proto.speed_range[1])  # the same range every episode (one transform plan)
        return (self._x0 - self._d_last - 1.0,
                self.proto.x_end_last + self._d_last + v * self.solver.dt * self.n_sub + 1.0)

    def _reset_envs(self, idx, seeds, options):
        """Reset sub-envs ``idx`` (seeds: per env or None); returns nothing, fills the state arrays."""
        options = dict(options or {})
        bad = set(options) - {"speed", "irregularity", "irregularity_seed"}
        if bad:
            raise ValueError(f"reset options {sorted(bad)} are invalid: valid are speed, irregularity, "
                             f"irregularity_seed, reset_mask")
        idx = np.asarray(idx, np.intp)
        if len(idx) == 0:
            return
        draws, speeds = [], []
        for i, sd in zip(idx, seeds):
            if sd is not None:
                self._np_randoms[i], self._np_random_seeds[i] = seeding.np_random(int(sd))
            v, irr, irr_seed = self._draw(i, options)
            self.episode_irregularity[i], self.episode_irregularity_seed[i] = irr, irr_seed
            draws.append((irr, irr_seed, v))
            speeds.append(v)
        profiles = self._profiles(draws)
        for i, p in zip(idx, profiles):
            self.episode_profiles[i] = p
        speeds = np.array(speeds)
        s = self.solver
        x_range = self._visit_range(speeds.max())
        fused = s.backend == "numba" and self.fused
        s.reset(idx, speed=speeds, x0=self._x0, irregularity=profiles, x_range=x_range,
                k=self._k0, c=self._c0, defer=fused)  # (fused: the state by the maps set in interval_start)
        self._speed[idx] = speeds
        self._n_steps_episode[idx] = [self._episode_steps(v) for v in speeds]
        self._n_tot[idx] = self._n_steps_episode[idx] * self.n_sub + 1
        need = int(self._n_tot[idx].max())
        if need > self._rec_az.shape[1]:  # a speed below speed_range (reset option): longer records
            grow = lambda a: np.concatenate([a, np.zeros((a.shape[0], need - a.shape[1], a.shape[2]))], axis=1)  # noqa: E731
            self._rec_az, self._rec_deck = grow(self._rec_az), grow(self._rec_deck)
            self._n_rec = need
        self._kp_checked = False  # the reset may rebind arrays: check the packed arguments again
        mask = np.zeros(self.num_envs, bool)
        mask[idx] = True
        if fused:  # the rest compiled: the interval's own code, start mode
            kernel.interval_start(mask, self._kact0, *self._packed_args())
            return
        self._u[idx] = 0.0
        cols = (idx[:, None] * 2 * self.Nv + np.arange(2 * self.Nv)).ravel()
        self._fz[:, cols] = 0.0
        for arr in (self._n_clipped, self._elapsed, self._rec_i, self._sum_az2, self._sum_aw2, self._peak_az, self._v_est,
                    self._bridge_acc_peak, self._bridge_disp_peak, self._max_stroke, self._effort_sum):
            arr[idx] = 0
        self._min_contact[idx] = math.inf
        cf = np.full((self.num_envs, s.Na), np.inf)
        cf[idx] = s.contact_forces(idx)
        self._substep_metrics(s.qdd, s.q, cf, mask)
        self._obs[idx] = self._observe(idx)

    def _filter(self, az, ap, mask):
        """Streaming Wk filter of every env's [az, ap] channels (one GEMM); only ``mask`` envs advance."""
        N, Nv = self.num_envs, self.Nv
        x = np.concatenate([az, ap], axis=1).reshape(-1)
        z = self._fz.copy()
        z[-1] = x
        z = self._fM @ z
        if mask.all():
            self._fz[...] = z  # in place: the compiled interval's packed arena holds these arrays
        else:
            cols = np.repeat(mask, 2 * Nv)
            self._fz[:, cols] = z[:, cols]
        y = z[-1].reshape(N, 2 * Nv)
        return y[:, :Nv], y[:, Nv:]

    def _substep_metrics(self, qdd, q, contact, mask):
        """``_body_signals`` + ``_record_sample`` + ``_update_track_metrics`` of the single env, for ``mask`` envs.

        Returns the unweighted and weighted body signals ``az, ap, wz, wp`` (N, Nv)."""
        az = qdd[:, self._iz]
        ap = qdd[:, self._ip] * self.proto.L_pivot
        m1 = mask[:, None]
        both = np.concatenate([az, ap], axis=1)
        dt = self.solver.dt
        self._v_est[...] = np.where(m1, self._v_est + dt * (both - 2 * np.pi * VEL_HP_HZ * self._v_est), self._v_est)
        wz, wp = self._filter(az, ap, mask)
        i = self._rec_i
        e = np.flatnonzero(mask & (i < self._n_tot))
        self._rec_az[e, i[e]] = az[e]
        self._sum_az2 += np.where(m1, az ** 2, 0.0)
        self._sum_aw2 += np.where(m1, wz ** 2, 0.0)
        np.maximum(self._peak_az, np.where(m1, np.abs(az), 0.0), out=self._peak_az)
        self._rec_i += mask
        mb = self.solver.mb
        deck = qdd[:, :mb] @ self._rows_b.T
        e = np.flatnonzero(mask & (self._rec_i - 1 < self._n_tot))
        self._rec_deck[e, self._rec_i[e] - 1] = deck[e]
        acc = np.abs(deck).max(axis=1)
        disp = np.abs(q[:, :mb] @ self._rows_b[1])
        self._bridge_acc_peak[...] = np.where(mask, np.maximum(self._bridge_acc_peak, acc), self._bridge_acc_peak)
        self._bridge_disp_peak[...] = np.where(mask, np.maximum(self._bridge_disp_peak, disp), self._bridge_disp_peak)
        self._min_contact[...] = np.where(mask, np.minimum(self._min_contact, contact.min(axis=1)), self._min_contact)
        return az, ap, wz, wp

    def _substeps_metrics(self, qdd_h, q_h, cf_h, alive_h):
        """:meth:`_substep_metrics` for all sub-steps of an env step at once (histories (ns, N, .))."""
        ns, N = alive_h.shape
        az_h = qdd_h[:, :, self._iz]
        ap_h = qdd_h[:, :, self._ip] * self.proto.L_pivot
        dt, c = self.solver.dt, 2 * np.pi * VEL_HP_HZ
        wz_h = np.empty_like(az_h)
        wp_h = np.empty_like(ap_h)
        for j in range(ns):  # sequential filters
            m = alive_h[j]
            both = np.concatenate([az_h[j], ap_h[j]], axis=1)
            if m.all():
                self._v_est[...] = self._v_est + dt * (both - c * self._v_est)
            else:
                self._v_est[...] = np.where(m[:, None], self._v_est + dt * (both - c * self._v_est), self._v_est)
            wz_h[j], wp_h[j] = self._filter(az_h[j], ap_h[j], m)
        a1 = alive_h[..., None]
        # records: sample j of env e goes to index rec_i[e] + (number of alive sub-steps before j)
        pos = self._rec_i[None, :] + np.cumsum(alive_h, axis=0) - alive_h
        ok = alive_h & (pos < self._n_tot[None, :])
        jj, ee = np.nonzero(ok)
        self._rec_az[ee, pos[jj, ee]] = az_h[jj, ee]
        mb = self.solver.mb
        deck_h = qdd_h[:, :, :mb] @ self._rows_b.T
        self._rec_deck[ee, pos[jj, ee]] = deck_h[jj, ee]
        self._rec_i += alive_h.sum(axis=0)
        self._sum_az2 += np.where(a1, az_h ** 2, 0.0).sum(axis=0)
        self._sum_aw2 += np.where(a1, wz_h ** 2, 0.0).sum(axis=0)
        np.maximum(self._peak_az, np.where(a1, np.abs(az_h), 0.0).max(axis=0), out=self._peak_az)
        acc = np.where(alive_h, np.abs(deck_h).max(axis=2), 0.0).max(axis=0)
        disp = np.where(alive_h, np.abs(q_h[:, :, :mb] @ self._rows_b[1]), 0.0).max(axis=0)
        np.maximum(self._bridge_acc_peak, acc, out=self._bridge_acc_peak)
        np.maximum(self._bridge_disp_peak, disp, out=self._bridge_disp_peak)
        np.minimum(self._min_contact, np.where(alive_h, cf_h.min(axis=2), np.inf).min(axis=0), out=self._min_contact)
        return az_h, ap_h, wz_h, wp_h

    def _observe(self, idx, axle=None):
        """Observations of sub-envs ``idx``; ``axle``: their axle state if known."""
        s, cfg = self.solver, self.config
        qdd = s.qdd[idx]
        stroke, rate = s.suspension_state(axle, idx)
        stroke, rate = stroke[:, :, self.ctrl_idx], rate[:, :, self.ctrl_idx]
        E, Nv, m = len(idx), self.Nv, self.Nv * self.n_ctrl
        u = self._u[idx]
        per = np.concatenate([
            qdd[:, self._iz][:, :, None] / A_SCALE,
            qdd[:, self._ip][:, :, None] * self.proto.L_pivot / A_SCALE,
            stroke / cfg["stroke_limit"],
            rate / RATE_SCALE,
            u[:, :m].reshape(E, Nv, -1),
            u[:, m:].reshape(E, Nv, -1),
        ], axis=2).reshape(E, -1)
        x_last = s.axle_positions(idx=idx)[:, -1]
        x_first = self._x0 - self._d_last
        frac = (x_last - x_first) / (self.proto.x_end_last - x_first)
        parts = [per, np.clip(frac, 0.0, 1.0)[:, None], (self._speed[idx] / SPEED_SCALE)[:, None]]
        if cfg.get("velocity_estimates"):
            parts.append(self._v_est[idx] / VEL_SCALE)
        if cfg["full_state"]:
            parts += [s.q[idx], s.qd[idx]]
        return np.concatenate(parts, axis=1).astype(np.float32)

    def _base_info(self, r_acc, r_stroke, r_effort, r_safety):
        n = np.maximum(self._rec_i, 1)[:, None]
        return {
            "reward_acc": r_acc, "reward_stroke": r_stroke, "reward_effort": r_effort, "reward_safety": r_safety,
            "n_clipped": self._n_clipped.copy(), "t": self.solver.t.astype(float), "speed": self._speed.copy(),
            "body_acc_rms": np.sqrt(self._sum_az2 / n).max(axis=1),
            "body_acc_peak": self._peak_az.max(axis=1),
            "a_w": np.sqrt(self._sum_aw2 / n).max(axis=1),
            "bridge_acc_peak": self._bridge_acc_peak.copy(),
            "bridge_disp_peak": self._bridge_disp_peak.copy(),
            "min_contact_force": self._min_contact.copy(),
            "max_stroke": self._max_stroke.copy(),
            "control_effort": self._effort_sum / np.maximum(self._elapsed, 1),
        }

    def _final_info(self, i):
        """The last step's extra metrics of sub-env ``i`` (as ``TrainTrackBridgeEnv._info(final=True)``)."""
        nrec = min(self._rec_i[i], self._n_tot[i])
        rec = self._rec_az[i, :nrec]
        deck = self._rec_deck[i, :nrec]
        # records of a finite run (the rule): Sperling's computation without re-validating its input and,
        # compiled, the EN 1990 filter (same numbers); a non-finite record takes the checked functions
        checked = not (np.isfinite(rec).all() and np.isfinite(deck).all())
        if len(rec) <= 16:
            wz = [0.0]
        elif checked:
            wz = comfort.sperling_wz(rec, self.fs)  # (one value per car)
        else:
            wz = comfort._sperling_wz_rows(np.ascontiguousarray(rec.T), float(self.fs), "vertical", 0.5, 30.0)
        if len(deck) < 8:
            en = float(np.abs(deck).max()) if len(deck) else 0.0
        elif not checked and self.solver.backend == "numba":
            en = float(kernel._nb_sos_absmax(self.proto.en1990_sos(), deck))
        else:
            from scipy.signal import sosfilt

            en = float(np.abs(sosfilt(self.proto.en1990_sos(), deck, axis=0)).max())
        peak = float(self._peak_az[i].max())
        return float(max(wz)), en, comfort.en1990_comfort_level(peak)

    # ---------------------------------------------------------------- gymnasium API

    def reset(self, *, seed=None, options=None):
        """Reset every sub-env (or those of ``options["reset_mask"]``); seeds as ``SyncVectorEnv``."""
        N = self.num_envs
        if seed is None:
            seeds = [None] * N
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(N)]
        else:
            seeds = list(seed)
            if len(seeds) != N:
                raise ValueError(f"If seeds are passed as a list the length must match num_envs={N} "
                                 f"but got length={len(seeds)}.")
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(N, bool)
        else:
            mask = np.asarray(mask)
            if mask.shape != (N,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({N},) with a True value")
        idx = np.flatnonzero(mask)
        self._reset_envs(idx, [seeds[i] for i in idx], options)
        self._autoreset[idx] = False
        self._started = True
        z = np.zeros(N)
        info = self._base_info(z, z.copy(), z.copy(), z.copy())
        return self._obs.copy(), _masked(info, mask)

    def _step_core(self, actions, active):
        """Step the ``active`` sub-envs: the compiled interval (numba backend) or the numpy path."""
        N = self.num_envs
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (N,) + self.single_action_space.shape:
            raise ValueError(f"actions shape {np.shape(actions)} is invalid: expected "
                             f"{(N,) + self.single_action_space.shape}")
        if not np.all(np.isfinite(a[active])):
            raise ValueError("actions are invalid: every command must be finite, in [-1, 1]")
        if self.solver.backend == "numba" and self.fused:
            return self._step_core_fused(a, active)
        return self._step_core_numpy(a, active)

    def _step_core_fused(self, a, active):
        """:meth:`_step_core_numpy` as one compiled call (:func:`ttb_env.envs.kernel.interval`)."""
        clipped = np.where(active, np.count_nonzero(np.abs(a) > 1.0, axis=1), 0)
        out = self._interval(a, active)
        reward = out[:, 0].copy()
        violation, done = out[:, 5] > 0.5, out[:, 8] > 0.5
        info = self._base_info(out[:, 1].copy(), out[:, 2].copy(), out[:, 3].copy(), out[:, 4].copy())
        info.update(clipped=clipped.astype(np.int64), safety_violation=violation, lift_off=out[:, 6] > 0.5,
                    over_stroke=out[:, 7] > 0.5)
        info = _masked(info, active)
        self._final_infos(info, np.flatnonzero(active & done))
        return reward, done & active, info

    def _interval(self, a, active):
        """Run the compiled interval on validated float64 actions ``a`` (N, n_act); returns the
        kernel's ``out`` array (N, len(OUT_FIELDS)).  Observations land in ``self._obs``."""
        self._packed_args()
        # C-contiguous always: numba would otherwise run a non-contiguous ("A" layout) specialisation
        # compiled earlier in the process, whose summation order differs at round-off level, and the
        # results would depend on the call history (not reproducible across processes)
        if not a.flags.c_contiguous:
            a = np.ascontiguousarray(a)
        if not active.flags.c_contiguous:
            active = np.ascontiguousarray(active)
        if self._n_chunks > 1:
            kernel.interval_parallel(self._n_chunks, active, a, *self._kargs)
        else:
            kernel.interval(active, a, *self._kargs)
        self.solver._rows_cache = None
        return self._kout

    def _packed_args(self):
        """The compiled interval's arguments after ``active, act`` (:meth:`PackedArgs.args`), packed again
        where a reset rebound an array (a grown table)."""
        kp = self._kp
        if kp is None or not self._kp_checked:
            if kp is None or not kp.valid():
                kp = self._kp = kernel.PackedArgs(self._kernel_spec())
            self._kp_checked = True
            self._kargs = kp.args()
        return self._kargs

    def _kernel_spec(self):
        """The arguments of :func:`~ttb_env.envs.kernel.interval` by name (:class:`~ttb_env.envs.kernel.PackedArgs`):
        constants as values, the state that Python also touches as ``(owner, key)`` references."""
        s = self.solver
        tab, irr, blk = s.table, s.irr, s._blocks
        spec = dict(n_sub=self.n_sub, cfg=self._kcfg, ctrl_idx=self._kctrl, iz=self._kiz, ip=self._kip,
                    rows_b=self._rows_b, sos=np.ascontiguousarray(self._filt.sos), d=s.d, dt=s.dt,
                    a=self._ka, ramp=s.ramp, wlo=s.window[0], whi=s.window[1], D=tab.D, Zn=s.Z_nodes, tx=tab.x,
                    th=tab.h, l0=tab.tb.l0, lb=tab.tb.lb, hL=tab.hL, hB=tab.hB, nL=tab.nL, nBr=tab.nBr, T_M=s.T_M,
                    T_C=s.T_C, direct=s.direct, TR=s.TR, arrow=s.arrow, AR=s.AR, BB=s.BB, RR=s.RR,
                    Mi=s.vehicle.M_i, m_a=s.m_a, B=s.vehicle.B, k0=self._k0, c0=self._c0,
                    delta_s=s.vehicle.delta_s, f0=self._kf0, dummy3=self._kd3)
        # scratch of the interval, one row per chunk of envs (a call allocates nothing)
        n_e, n_v = s.vehicle.B.shape
        nf, nint = kernel._interval_scratch_size(s.Na, s.nB, s.n, s.n_i, s.Nv, n_v, n_e, self.single_action_space.shape[0])
        rows = max(1, self._n_chunks)
        spec["scratch"], spec["iscratch"] = np.zeros((rows, nf)), np.zeros((rows, nint), np.int64)
        for name in ("q", "qd", "qdd", "step_index", "speed", "x0", "t_start", "k", "c"):
            spec[name] = (s, name)
        spec["smm"], spec["smv"], spec["pending"] = (s, "start_maps_mat"), (s, "start_maps_vec"), (s, "start_pending")
        for name in ("Kii", "Kia", "Kaa", "Cii", "Cia", "Caa", "fi0", "fa0", "Aii_inv", "R", "RAi", "Wg", "Wgd"):
            spec[name] = (blk, name)
        for name, attr in (("irrC", "C"), ("irrxb", "xb"), ("irrn", "n_int"), ("irrx0", "x_first"),
                           ("irrh", "step"), ("irract", "active")):
            spec[name] = (irr, attr)
        for name, attr in (("u_now", "_u"), ("fz", "_fz"), ("v_est", "_v_est"), ("sum_az2", "_sum_az2"),
                           ("sum_aw2", "_sum_aw2"), ("peak_az", "_peak_az"), ("bridge_acc_peak", "_bridge_acc_peak"),
                           ("bridge_disp_peak", "_bridge_disp_peak"), ("min_contact", "_min_contact"),
                           ("max_stroke", "_max_stroke"), ("effort_sum", "_effort_sum"), ("elapsed", "_elapsed"),
                           ("n_clipped", "_n_clipped"), ("rec_i", "_rec_i"), ("n_tot", "_n_tot"),
                           ("rec_az", "_rec_az"), ("rec_deck", "_rec_deck"), ("cout", "_kcout"), ("xout", "_kxout"),
                           ("obs", "_obs"), ("out", "_kout")):
            spec[name] = (self, attr)
        return spec

    def __getstate__(self):
        state = self.__dict__.copy()  # the packed arena is rebuilt after unpickling or copying
        state["_kp"], state["_kargs"], state["_kp_checked"] = None, None, False
        return state

    def _final_infos(self, info, fin):
        """Add the last step's metrics of the sub-envs ``fin`` to ``info``."""
        if not len(fin):
            return
        N = self.num_envs
        wz = np.zeros(N)
        en = np.zeros(N)
        lvl = np.full(N, None, dtype=object)
        for i in fin:
            wz[i], en[i], lvl[i] = self._final_info(i)
        fm = np.zeros(N, bool)
        fm[fin] = True
        info.update(_masked({"sperling_wz": wz, "bridge_acc_peak_en1990": en, "en1990_level": lvl}, fm))

    def _step_core_numpy(self, a, active):
        """Step the ``active`` sub-envs (the others are advanced too but their results are discarded);
        ``a``: validated float64 actions (N, n_act)."""
        self._kp_checked = False
        N, cfg, s = self.num_envs, self.config, self.solver
        a = np.where(active[:, None], a, 0.0)
        clipped = np.count_nonzero(np.abs(a) > 1.0, axis=1)
        self._n_clipped += np.where(active, clipped, 0)
        a = np.clip(a, -1.0, 1.0)
        self._u[active] = a[active].astype(np.float32)
        # suspension settings
        m = self.Nv * self.n_ctrl
        uk, uc = a[:, :m].reshape(N, self.Nv, -1), a[:, m:].reshape(N, self.Nv, -1)
        k = np.broadcast_to(self._k0, (N, self.Nv, len(self._k0))).copy()
        c = np.broadcast_to(self._c0, (N, self.Nv, len(self._c0))).copy()
        k[:, :, self.ctrl_idx] = self._k0[self.ctrl_idx] * _scale(uk, *self.proto.k_range)
        c[:, :, self.ctrl_idx] = self._c0[self.ctrl_idx] * _scale(uc, *self.proto.c_range)
        changed = active & ((k != s.k).any(axis=(1, 2)) | (c != s.c).any(axis=(1, 2)))
        if changed.any():
            ch = np.flatnonzero(changed)
            s.set_suspension(k[ch], c[ch], idx=ch)
        # solver steps with the per-step histories the metrics need
        ns = self.n_sub
        qdd_h = np.empty((ns, N, s.n))
        q_h = np.empty((ns, N, s.n))
        cf_h = np.empty((ns, N, s.Na))
        ax_h = np.empty((ns, N, 2, s.Na))
        s.step(ns, contact_out=cf_h, q_out=q_h, qdd_out=qdd_h, axle_out=ax_h)
        weighted = cfg["reward_weighting"] == "Wk"
        # alive[j]: the env is stepped and its state was finite before sub-step j (the single env stops
        # at the first non-finite state)
        fin = np.isfinite(q_h).all(axis=2)
        alive_h = np.empty((ns, N), bool)
        alive_h[0] = active
        if ns > 1:
            alive_h[1:] = active & np.logical_and.accumulate(fin[:-1], axis=0)
        az, ap, wz, wp = self._substeps_metrics(qdd_h, q_h, cf_h, alive_h)
        a1 = alive_h[..., None]
        ms_z = np.where(a1, (wz if weighted else az) ** 2, 0.0).sum(axis=0)
        ms_p = np.where(a1, (wp if weighted else ap) ** 2, 0.0).sum(axis=0)
        alive = alive_h[-1] & fin[-1]
        safe = alive | ~active
        ms_z /= ns
        ms_p /= ns
        with np.errstate(invalid="ignore", over="ignore"):
            r_acc = np.mean(ms_z + cfg["w_pitch"] * ms_p, axis=1) / cfg["a_ref"] ** 2
            stroke, _ = s.suspension_state((ax_h[-1, :, 0], ax_h[-1, :, 1]), np.arange(N))
            stroke = stroke[:, :, self.ctrl_idx]
            sc = stroke / cfg["stroke_limit"]
            r_stroke = np.mean(np.maximum(0.0, np.abs(sc) - 1.0) ** 2, axis=(1, 2))
        r_effort = np.mean(a ** 2, axis=1)
        self._elapsed += active
        self._effort_sum += np.where(active, r_effort, 0.0)
        with np.errstate(invalid="ignore"):
            self._max_stroke[...] = np.where(active, np.maximum(self._max_stroke, np.abs(stroke).max(axis=(1, 2))),
                                        self._max_stroke)
            lift_off = self._min_contact < 0.0
            over_stroke = np.any(np.abs(sc) > cfg["safety_stroke_factor"], axis=(1, 2))
        violation = ~safe | lift_off | over_stroke | ~np.isfinite(r_acc)
        r_safety = np.where(violation, -cfg["safety_penalty"], 0.0)
        r_acc = np.where(np.isfinite(r_acc), r_acc, 0.0)
        reward = -(r_acc + cfg["w_stroke"] * r_stroke + cfg["w_effort"] * r_effort) + r_safety
        x_last = s.axle_positions()[:, -1]
        done = violation | (x_last >= self.proto.x_end_last - 1e-9)
        info = self._base_info(r_acc, r_stroke, r_effort, r_safety.astype(float))
        info.update(clipped=clipped.astype(np.int64), safety_violation=violation, lift_off=lift_off,
                    over_stroke=over_stroke)
        obs = self._observe(np.arange(N), (ax_h[-1, :, 0], ax_h[-1, :, 1]))
        obs[~safe] = 0.0
        self._obs[...] = np.where(active[:, None], obs, self._obs)
        info = _masked(info, active)
        self._final_infos(info, np.flatnonzero(active & done))
        return reward, done & active, info

    def step(self, actions):
        """Step every sub-env; sub-envs whose episode ended at the previous step are reset instead (NEXT_STEP)."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        N = self.num_envs
        rs = self._autoreset.copy()
        active = ~rs
        reward, done, info = self._step_core(actions, active)
        reward = np.where(active, reward, 0.0)
        if rs.any():
            idx = np.flatnonzero(rs)
            self._reset_envs(idx, [None] * len(idx), None)
            z = np.zeros(N)
            rinfo = _masked(self._base_info(z, z.copy(), z.copy(), z.copy()), rs)
            for key in _BASE_KEYS:  # base keys: stepped envs' values and reset envs' values
                info[key] = np.where(rs, rinfo[key], info[key])
                info["_" + key] = info["_" + key] | rs
        terminated = done.copy()
        truncated = np.zeros(N, bool)
        self._autoreset = terminated | truncated
        return self._obs.copy(), reward.astype(np.float64), terminated, truncated, info

    def close_extras(self, **kwargs):
        self.solver = None

    def render(self):
        return None


def _masked(info, mask):
    """Add gymnasium's ``_key`` masks; values of unmasked envs are zeroed like ``VectorEnv._add_info``."""
    out = {}
    everyone = bool(mask.all())
    for key, val in info.items():
        val = np.asarray(val)
        if everyone:
            v = val
        elif val.dtype == object:
            v = np.where(mask, val, None).astype(object)
        else:
            v = np.where(mask, val, np.zeros((), val.dtype))
        out[key] = v
        out["_" + key] = mask.copy()
    return out


# --------------------------------------------------------------------------- Stable-Baselines3


def _sb3_vecenv_base():
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv

    return VecEnv


try:  # SB3 is optional (the "rl" extra)
    _VecEnvBase = _sb3_vecenv_base()
except Exception:  # pragma: no cover
    _VecEnvBase = object


class SB3VecEnvAdapter(_VecEnvBase):
    """Stable-Baselines3 ``VecEnv`` over a :class:`TrainTrackBridgeVectorEnv` (or its constructor kwargs).

    SB3 semantics: ``step_wait`` resets finished sub-envs at once, returns the new
    episode's first observation and puts the last one in ``infos[i]["terminal_observation"]``
    (``TimeLimit.truncated`` when truncated and not terminated); ``reset()`` uses the seeds of
    :meth:`seed` (sub-env ``i`` gets ``seed + i``) and the options of ``set_options``.
    """

    def __init__(self, venv: TrainTrackBridgeVectorEnv | None = None, num_envs: int | None = None, **kwargs):
        if venv is None:
            venv = TrainTrackBridgeVectorEnv(num_envs or 1, **kwargs)
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions = None
        self.render_mode = None

    def reset(self):
        seeds = [None if sd is None else int(sd) for sd in self._seeds]
        opts = self._options[0] if self._options and self._options[0] else None
        obs, _ = self.venv.reset(seed=seeds, options=opts)
        self.venv._autoreset[:] = False
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions):
        self._actions = np.asarray(actions)

    def step_wait(self):
        venv = self.venv
        N = self.num_envs
        rew, done, info = venv._step_core(self._actions, np.ones(N, bool))
        obs = venv._obs.copy()
        truncated = np.zeros(N, bool)
        infos = _unbatch(info, N)
        idx = np.flatnonzero(done)
        if len(idx):
            for i in idx:
                infos[i]["terminal_observation"] = obs[i].copy()
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not done[i])
            venv._reset_envs(idx, [None] * len(idx), None)
            obs[idx] = venv._obs[idx]
        return obs, rew.astype(np.float32), done.copy(), infos

    def close(self):
        self.venv.close()

    def _indices(self, indices):
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, (int, np.integer)):
            return [int(indices)]
        return indices

    def get_attr(self, attr_name, indices=None):
        val = getattr(self.venv, attr_name, None)
        if val is None:
            val = getattr(self.venv.proto, attr_name)
        out = []
        for i in self._indices(indices):
            if isinstance(val, np.ndarray) and val.shape[:1] == (self.num_envs,):
                out.append(val[i])
            elif isinstance(val, list) and len(val) == self.num_envs:
                out.append(val[i])
            else:
                out.append(val)
        return out

    def set_attr(self, attr_name, value, indices=None):
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        fn = getattr(self.venv, method_name)
        res = fn(*method_args, **method_kwargs)
        return [res for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False for _ in self._indices(indices)]

    def get_images(self):
        return [None for _ in range(self.num_envs)]


def _unbatch(info, N):
    """Dict of arrays with ``_key`` masks -> list of per-env dicts of Python scalars."""
    out = [dict() for _ in range(N)]
    for key, val in info.items():
        if key.startswith("_"):
            continue
        mask = info.get("_" + key)
        lst = val.tolist()
        for i in (range(N) if mask is None else np.flatnonzero(mask)):
            out[i][key] = lst[i]
    return out
