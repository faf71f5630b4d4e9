"""The core of every environment: ``N`` envs of one :class:`~ttb_env.envs.task.Task`, their state in the
named groups of :mod:`ttb_env.envs.schema`, stepped by the one transition of
:mod:`ttb_env.envs.transition`.

:class:`EnvCore` is what the single env (``N = 1``) and the vector env (``N`` and autoreset) wrap; it
knows nothing of Gymnasium's API.  One physics: the :class:`~ttb_env.solver.batched.BatchedCMSSolver`
(or :class:`~ttb_env.solver.batched_line.BatchedLineSolver`; shapes tabulated, quintic Hermite, ~1e-10
relative), the whole control interval of every env in one compiled call.  The exact solver
(:class:`~ttb_env.solver.cms.CMSSolver`, analytic shapes) is the reference of the tests and what rendering
draws: :meth:`EnvCore.exact_view` hands it the compiled state.
"""

from __future__ import annotations

import math

import numpy as np

from .. import comfort, ride_comfort, sperling
from ..comfort import _nb_sos_absmax
from ..params import check_memory
from ..physics.irregularity import IrregularityProfile
from ..solver.batched import BatchedCMSSolver
from ..solver.batched_line import BatchedLineSolver
from ..solver.cms import CMSSolver
from ..solver.line import LineSolver
from . import snapshot
from . import transition as T
from .observation import (A_SCALE, INFO_KEYS, LINE_SCALE, PREVIEW_SCALE, RATE_SCALE, SETTING_INFO_KEYS, SPEED_SCALE,
                          TRACK_SCALE, VEL_HP_HZ, VEL_SCALE)
from .schema import CFG, ENV_F, ENV_I, ENV_S, OUT, Arena, O

#: the env group's field names (the core owns these; the others are the solver's)
_ENV_NAMES = ENV_F + ENV_I + ENV_S

_SK, _SC, _SF = SETTING_INFO_KEYS


def num_threads() -> int:
    """numba's thread count."""
    import numba

    return int(numba.get_num_threads())


class EnvCore:
    """``num_envs`` envs of ``task``: state, resets and the compiled transition.

    Parameters
    ----------
    task : Task
    num_envs : int
    parallel : bool
        Spread the envs over numba's threads in contiguous chunks (same results).
    shape_dx : float
        Node spacing of the tabulated shapes [m].
    """

    def __init__(self, task, num_envs: int = 1, parallel: bool = False, shape_dx: float = 0.1):
        self.task = t = task
        self.N = N = int(num_envs)
        vm = t.vehicle_model
        self.n_act, self.n_obs = t.action_space.shape[0], t.observation_space.shape[0]
        check_memory(f"num_envs = {N} envs", N * self.bytes_per_env(task))
        self.u_now = np.zeros((N, self.n_act), np.float32)
        self.obs = np.zeros((N, self.n_obs), np.float32)
        self.speed = np.zeros(N)
        self.n_steps_episode = np.zeros(N, np.int64)
        self.episode_profiles = [None] * N
        self.episode_token = np.zeros(N, np.int64)  # each env's episode (:mod:`.snapshot`; 0: none yet)
        self._episode_tables = [None] * N  # each env's episode tables as a snapshot holds them (made on demand)
        self.records_valid = np.ones(N, bool)  # False: restored from a snapshot without its records
        self.config_digest = snapshot.config_digest(t.config)
        filt = comfort.WeightingFilter(t.fs, "Wk")
        self.sos = np.ascontiguousarray(filt.sos)
        # the reward's own filter when it is not Wk (EN 12299 Wb); else an unused cascade
        sos_r = ride_comfort.ride_weighting_sos(t.fs, "Wb") if t.config["reward_weighting"] == "Wb" else \
            np.zeros((1, 6))
        nB = t.track_model.nB
        self.n_state = nB + t.Nv * vm.n_i
        Na = t.Nv * vm.n_a
        n_e, n_v = vm.B.shape
        self.iz = (nB + np.arange(t.Nv) * vm.n_i + t.body_z).astype(np.int64)
        self.ip = (nB + np.arange(t.Nv) * vm.n_i + t.body_p).astype(np.int64)
        self.rows_b, self._disp_row0, self._disp_stride = t.deck_rows()  # (n_cfg, n_rows, mb): deck rows on q_b
        n_rows = self.rows_b.shape[1]
        n_chunks = 1
        if parallel:
            n_threads = num_threads()
            n_chunks = min(N, 4 * n_threads) if n_threads > 1 else 1
        self.n_chunks = n_chunks
        n_rec = t.episode_steps(t.speed_range[0]) * t.n_sub + 1
        z = np.zeros
        env = dict(cfg=self._cfg_vector(), rows_b=self.rows_b, sos=self.sos,
                   fz=z((filt._M.shape[0], N * 2 * t.Nv)), v_est=z((N, 2 * t.Nv)),
                   sum_az2=z((N, t.Nv)), sum_aw2=z((N, t.Nv)), peak_az=z((N, t.Nv)), bridge_acc_peak=z(N),
                   bridge_disp_peak=z(N), min_contact=z(N), max_stroke=z(N), effort_sum=z(N),
                   rec_az=z((N, n_rec, t.Nv)), rec_deck=z((N, n_rec, n_rows)), out=z((N, len(OUT))),
                   scratch=z((n_chunks, int(T.env_scratch_size(t.Nv, n_e, n_v, self.n_act)))),
                   ctrl_idx=np.asarray(t.ctrl_idx, np.int64), iz=self.iz, ip=self.ip,
                   elapsed=z(N, np.int64), n_clipped=z(N, np.int64), rec_i=z(N, np.int64),
                   n_tot=z(N, np.int64), n_sub=t.n_sub, span_x=t.span_x(),
                   sos_r=np.ascontiguousarray(sos_r), fz_r=z((2 * sos_r.shape[0] + 1, N * 2 * t.Nv)),
                   q0=np.tile(t.q0, t.Nv), min_q_ratio=z(N), bump_peak=z(N), bump_on=z((N, t.Nv * n_e), np.int64),
                   bump_n=z(N, np.int64), pv_buf=z((N, self._preview_samples(t.speed_range[0]))),
                   pv_D=t.preview_D if t.preview_k else z(1), pv_x=t.preview_x if t.preview_k else z(1),
                   pv_n=z(N, np.int64), pv_dof=np.array([t.preview_dof], np.int64),
                   sinfo=z((N, len(SETTING_INFO_KEYS), t.Nv, len(t.ctrl_idx))),
                   tp_tab=z((N, t.track_grid[2] if t.track_k else 1)),
                   tp_d=t.track_d if t.track_k else z(1), tp_x=t.track_x if t.track_k else z(1))
        self._env = env
        vehicle = dict(k0=vm.k0, c0=vm.c0, B=np.ascontiguousarray(vm.B, float), delta_s=vm.delta_s,
                       cout=z((1, N, Na)), xout=z((1, N, 2, Na)), k_cmd=z((N, t.Nv, n_e)), c_cmd=z((N, t.Nv, n_e)),
                       f_el=z((N, t.Nv, n_e)), bs_s0=t.bump_s0, bs_k=t.bump_k, bs_dp=t.bump_dp)
        self._exact_views = {}  # (profile, speed, solver) per env: exact_view's
        if t.line is None:
            self.solver = BatchedCMSSolver(t.base_scenario, N, t.track_model, t.irr_ramp, shape_dx=shape_dx)
        else:
            self.solver = BatchedLineSolver(t.base_scenario, N, t.track_model, t.irr_ramp, shape_dx=shape_dx,
                                            switch_every=t.n_sub)
        self._vehicle = vehicle
        self._act0 = z((N, self.n_act))
        self._dummy3 = z((1, 1, 1))
        self._zero_cfg = z(N, np.int64)  # (one span: every env in configuration 0)
        self.A = None
        self._checked = False
        self._pack()

    def _preview_samples(self, v_min):
        """Length of the preview's ring buffer for speeds down to ``v_min`` [m/s]: the longest delay, the last
        bogie's distance behind the first car's front bogie at ``v_min``, in solver steps, plus two (1 without
        a preview)."""
        t = self.task
        if not t.preview_k:
            return 1
        return int(math.ceil(t.preview_D.max() / (v_min * t.base_scenario.solver.dt))) + 2

    @staticmethod
    def bytes_per_env(task) -> float:
        """Estimated memory of one env [bytes]: records, state and histories, vehicle blocks, irregularity
        table (its visited range at the spacing lambda_min / 40 of the band's shortest wave), track survey,
        observation."""
        vm, n_sub = task.vehicle_model, task.n_sub
        n = task.n_state
        n_rec = task.episode_steps(task.speed_range[0]) * n_sub + 1
        lo, hi = task.visit_range(task.speed_range[1])
        n_irr = (hi - lo) * 40.0 / task.irr_band[0] + 200
        blocks = task.Nv * (13 * vm.n_i ** 2 + 8 * vm.n_i * vm.n_a + 4 * vm.n_a ** 2)
        n_rows = task.deck_rows()[0].shape[1]
        n_survey = task.track_grid[2] if task.track_k else 0
        return 8.0 * (n_rec * (task.Nv + n_rows) + 12 * n + blocks + 5 * n_irr + n_survey
                      + task.observation_space.shape[0])

    # the groups' fields by name (one arena holds them all): core.E.sum_az2, core.P.q, core.F.D
    E = P = F = property(lambda self: self.A, doc="The arena (:class:`~ttb_env.envs.schema.Arena`) of the groups.")
    n_clipped = property(lambda self: self.A._views["n_clipped"], doc="Commands clipped so far, per env (N,).")

    def _cfg_vector(self):
        t, cfg = self.task, self.task.config
        vals = dict(k_lo=t.k_range[0], k_hi=t.k_range[1], c_lo=t.c_range[0], c_hi=t.c_range[1],
                    stroke_limit=cfg["stroke_limit"], a_ref=cfg["a_ref"], w_pitch=cfg["w_pitch"],
                    w_stroke=cfg["w_stroke"], w_effort=cfg["w_effort"],
                    safety_stroke_factor=cfg["safety_stroke_factor"], safety_penalty=cfg["safety_penalty"],
                    weighted={"none": 0, "Wk": 1, "Wb": 2}[cfg["reward_weighting"]], L_pivot=t.L_pivot,
                    x_end_last=t.x_end_last,
                    vel_estimates=bool(cfg["velocity_estimates"]), full_state=bool(cfg["full_state"]),
                    vel_hp_c=2.0 * math.pi * VEL_HP_HZ, A_SCALE=A_SCALE, RATE_SCALE=RATE_SCALE,
                    SPEED_SCALE=SPEED_SCALE, VEL_SCALE=VEL_SCALE, line_info=t.line_info, LINE_SCALE=LINE_SCALE,
                    disp_row0=self._disp_row0, disp_stride=self._disp_stride, actuator_lag=t.actuator_lag,
                    tau_k=t.hardware.tau_k, tau_c=t.hardware.tau_c, rate_k=t.hardware.rate_k,
                    rate_c=t.hardware.rate_c, bump_stops=t.bump_stops, preview=t.preview_k > 0,
                    PREVIEW_SCALE=PREVIEW_SCALE, track_preview=t.track_k > 0, TRACK_SCALE=TRACK_SCALE,
                    tp_x0=t.track_grid[0], tp_h=t.track_grid[1])
        return np.array([float(vals[name]) for name in CFG])

    # ---------------------------------------------------------------- packing

    def _fast_groups(self):
        """The phys and fast groups of the batched solver (packing rebinds its arrays to their views)."""
        s = self.solver
        irr, blk = s.irr, s._blocks
        ref = lambda owner, *names: {n: (owner, n) for n in names}  # noqa: E731
        line = isinstance(s, BatchedLineSolver)
        phys = dict(self._vehicle, d=s.d, dt=s.dt, **ref(s, "q", "qd", "qdd", "step_index", "speed", "x0", "t_start",
                                                          "k", "c"),
                    line_cfg=(s, "cfg") if line else self._zero_cfg)
        nf, ni = T.fast_scratch_size(s.Na, s.nB, s.n, s.n_i, s.Nv, s.vehicle.B.shape[1])
        one, two, three, four = np.zeros(1), np.zeros((1, 1)), self._dummy3, np.zeros((1, 1, 1, 1))
        i1, i2 = np.zeros(1, np.int64), np.zeros((1, 1), np.int64)
        if line:  # the line's fields, the single span's tables unused
            kinds = dict(D=three, Zn=three, tx=one, th=one, T_M=two, T_C=two, TR=three, AR=three, BB=three, RR=two,
                         l0=0.0, lb=0.0, hL=1.0, hB=1.0, nL=1, nBr=1, direct=False, arrow=True,
                         rk=s.rk, ramp_=s.ramp_, sxs=s.sxs, Dpsi=s.Dpsi, px=s.px, ph=s.ph, pseg=s.pseg, LAR=s.ARc,
                         LBB=s.BBc, LRR=s.RR, LEZ=s.EZc, rsin=s.rsin, stype=s.stype, scol=s.scol, cj0=s.cj0,
                         cj1=s.cj1, cmb=s.cmb, cmap=s.cmap, ccol=s.ccol, P=s.model.phi_r.P)
        else:
            tab = s.table
            kinds = dict(D=tab.D, Zn=s.Z_nodes, tx=tab.x, th=tab.h, T_M=s.T_M, T_C=s.T_C, TR=s.TR, AR=s.AR, BB=s.BB,
                         RR=s.RR, l0=tab.tb.l0, lb=tab.tb.lb, hL=tab.hL, hB=tab.hB, nL=tab.nL, nBr=tab.nBr,
                         direct=s.direct, arrow=s.arrow, rk=one, ramp_=one, sxs=one, Dpsi=four, px=two, ph=two,
                         pseg=two, LAR=four, LBB=four, LRR=three, LEZ=three, rsin=i1, stype=i1, scol=i1, cj0=i1,
                         cj1=i1, cmb=i1, cmap=i2, ccol=i2, P=1.0)
        fast = dict(a=np.array(s._a), Mi=s.vehicle.M_i, m_a=s.m_a, f0=s.vehicle.loads(s.vehicle.k0),
                    dummy3=self._dummy3, dummy2=two, fscratch=np.zeros((self.n_chunks, nf)),
                    iscratch=np.zeros((self.n_chunks, ni), np.int64),
                    ramp=s.ramp, wlo=s.window[0], whi=s.window[1], **kinds,
                    smm=(s, "start_maps_mat"), smv=(s, "start_maps_vec"), pending=(s, "start_pending"),
                    irrC=(irr, "C"), irrxb=(irr, "xb"), irrn=(irr, "n_int"), irrx0=(irr, "x_first"),
                    irrh=(irr, "step"), **{n: (blk, n) for n in
                                           ("Kii", "Kia", "Kaa", "Cii", "Cia", "Caa", "fi0", "fa0", "Aii_inv", "R",
                                            "RAi", "Wg", "Wgd")})
        return phys, fast

    def _pack(self, env=None):
        """Pack the arena of every group (``env``: the env group's values, default the current ones)."""
        env = self._env if env is None else env
        phys, fast = self._fast_groups()
        self.A = Arena(("env", "phys", "fast"), dict(env, **phys, **fast))
        self._env = None
        self._checked = True

    def _packed(self):
        """The arena of the compiled calls, ``(F, LF, I, LI, S)``, packed again where a reset rebound an array."""
        if not self._checked:
            if not self.A.valid():
                self._pack(self._env_values())
            self._checked = True
        return self.A.packed

    def _env_values(self):
        """The env group's fields (the current views)."""
        return {n: self.A._views[n] for n in _ENV_NAMES}

    def __getstate__(self):
        state = self.__dict__.copy()  # the arena is rebuilt after unpickling or copying
        state.pop("A", None)
        state["_exact_views"] = {}  # (drawing aids, built again on demand)
        state["_arena_values"] = self._env_values()
        return state

    def __setstate__(self, state):
        values = state.pop("_arena_values")
        self.__dict__.update(state)
        self._pack(values)

    # ---------------------------------------------------------------- resets

    def reset(self, idx, draws):
        """Start new episodes of envs ``idx`` with ``draws`` (speed [m/s], irregularity, seed) each."""
        idx = np.asarray(idx, np.intp)
        if len(idx) == 0:
            return
        t = self.task
        vs = [v for v, _, _ in draws]  # (floats)
        speeds = np.array(vs)
        n_steps = np.array([t.episode_steps(v) for v in vs])
        n_tot = n_steps * t.n_sub + 1
        grow = int(n_tot.max()) > self.E.rec_az.shape[1]  # a speed below speed_range (reset option): longer records
        if grow:  # (checked before any state changes)
            per_step = sum(a.shape[0] * a.shape[2] for a in (self.E.rec_az, self.E.rec_deck))  # (floats a step)
            check_memory(f"options['speed'] = {min(vs)!r} m/s ({int(n_tot.max())} solver steps an episode)",
                         8.0 * int(n_tot.max()) * per_step)
        self.speed[idx] = speeds
        self.n_steps_episode[idx] = n_steps
        if grow:
            self._grow_records(int(n_tot.max()))
        if self._preview_samples(min(vs)) > self.E.pv_buf.shape[1]:  # and a longer preview record
            self._grow_records(self.E.rec_az.shape[1], self._preview_samples(min(vs)))
        self.E.n_tot[idx] = n_tot
        self.episode_token[idx] = snapshot.new_tokens(len(idx))
        self.records_valid[idx] = True
        profiles = self._profiles(draws)
        for i, p in zip(idx, profiles):
            self.episode_profiles[i] = p
        self._survey(idx, draws, profiles)
        veh = self.solver.vehicle  # (its own base arrays: known as the base at once)
        self.solver.reset(idx, speed=speeds, x0=t.x0, irregularity=profiles, x_range=t.visit_range(speeds.max()),
                          k=veh.k0, c=veh.c0, defer=True)
        self._checked = False  # the reset may rebind arrays: check the packed arguments again
        mask = np.zeros(self.N, bool)
        mask[idx] = True
        self._drivers()[0](True, mask, self._act0, self.u_now, self.obs, self.solver.irr.active, *self._packed())

    def _grow_records(self, need, need_preview=0):
        vals = {n: getattr(self.A, n) for n in self.A._views}
        for name in ("rec_az", "rec_deck"):
            a = vals[name]
            vals[name] = np.concatenate([a, np.zeros((a.shape[0], need - a.shape[1], a.shape[2]))], axis=1)
        old, n = vals["pv_buf"], vals["pv_n"]
        n_old, n_new = old.shape[1], max(need_preview, old.shape[1])
        if n_new > n_old:  # every env's last samples into the longer ring, at their new places
            new = np.zeros((old.shape[0], n_new))
            for e in range(old.shape[0]):
                i = np.arange(max(0, n[e] - n_old), n[e])
                new[e, i % n_new] = old[e, i % n_old]
            vals["pv_buf"] = new
        self._pack({n: vals[n] for n in _ENV_NAMES})

    def _profiles(self, draws):
        """The episodes' irregularity profiles (None: flat) tabulated on the part of their grid the axles visit;
        the profiles of one grid together (one batched chirp-z transform)."""
        t, out, groups = self.task, [], {}
        for v, irr, irr_seed in draws:
            p = t.sample_profile(irr, irr_seed, v)
            out.append(p)
            if p is not None:
                groups.setdefault(t.visited_grid(p, v), []).append(p)
        workers = num_threads() if self.n_chunks > 1 else 1  # (parallel: transforms in threads)
        for (x_first, x_last, m), profs in groups.items():
            IrregularityProfile._tabulate_uniform(profs, x_first, (x_last - x_first) / (m - 1), m, x_last,
                                                  min(workers, len(profs)))
        return out

    def _survey(self, idx, draws, profiles):
        """The episodes' track surveys (:meth:`Task.survey`) into the env group's ``tp_tab`` (track preview only)."""
        if not self.task.track_k:
            return
        tab = self.E.tp_tab
        for i, (_, _, irr_seed), p in zip(idx, draws, profiles):
            tab[i] = self.task.survey(p, irr_seed)

    def _exact_solver(self, v, profile):
        """The exact solver of an episode at speed ``v`` [m/s] over ``profile`` (None: flat), at its start."""
        t = self.task
        scenario = t.base_scenario.replace(speed=v)
        if t.line is None:
            return CMSSolver(scenario, profile, t.track_model, t.irr_ramp)
        return LineSolver(scenario, profile, t.irr_ramp, t.track_model, switch_every=t.n_sub)

    def exact_view(self, i: int = 0):
        """An exact solver (:class:`~ttb_env.solver.cms.CMSSolver` or :class:`~ttb_env.solver.line.LineSolver`,
        analytic shapes) of env ``i``'s episode holding its current state: the fast physics' ``q, q', q''`` [the
        solver's DOF units], step, configuration of the line, suspension settings and bump-stop forces.  What
        the renderer draws; built once per episode, nothing of the env's own state is changed."""
        f, prof, v = self.solver, self.episode_profiles[i], float(self.speed[i])
        cache = self._exact_views.get(i)
        if cache is None or cache[0] is not prof or cache[1] != v:
            cache = self._exact_views[i] = (prof, v, self._exact_solver(v, prof))
        s = cache[2]
        if self.task.line is not None:
            s._use(f.keys[f.cfg[i]])
        s.set_suspension(k=self.P.k[i].copy(), c=self.P.c[i].copy())
        s.set_element_forces(self.P.f_el[i].copy())
        s.q, s.qd, s.qdd = f.q[i].copy(), f.qd[i].copy(), f.qdd[i].copy()
        s.step_index = int(f.step_index[i])
        s.t = s.t_start + s.step_index * s.dt
        s._cache_start = None
        return s

    # ---------------------------------------------------------------- snapshots

    def get_state(self, i: int = 0, records: bool = True, python: dict | None = None):
        """The state of env ``i`` (:func:`ttb_env.envs.snapshot.get_state`)."""
        return snapshot.get_state(self, i, records, python)

    def set_state(self, state, idx):
        """Envs ``idx`` continue from ``state`` (:func:`ttb_env.envs.snapshot.set_state`)."""
        snapshot.set_state(self, state, idx)

    def override_track(self, idx, x_from, x_to, tables, fade):
        """Envs ``idx`` ride another episode's track on ``[x_from, x_to]`` [m] (:func:`ttb_env.envs.snapshot.
        override_track`); returns what :meth:`restore_track` takes."""
        return snapshot.override_track(self, idx, x_from, x_to, tables, fade)

    def restore_track(self, saved):
        """Undo :meth:`override_track`."""
        snapshot.restore_track(self, saved)

    # ---------------------------------------------------------------- steps

    def _drivers(self):
        """The compiled interval of the task's model, serial and on threads (:mod:`~ttb_env.envs.transition`:
        ``span_interval`` or ``line_interval``): each compiles its own model's step only."""
        if self.task.line is None:
            return T.span_interval, T.span_interval_parallel
        return T.line_interval, T.line_interval_parallel

    def step(self, actions, active):
        """One control interval of the ``active`` envs (``actions``: float64 (N, n_act), C-contiguous);
        returns the transition's ``out`` (N, len(OUT)) (observations land in :attr:`obs`)."""
        if self.task.line is not None:  # spans entering or leaving the model at the interval's start
            self.solver.switch(active)
        args = self._packed()
        serial, parallel = self._drivers()
        if self.n_chunks > 1:
            parallel(self.n_chunks, active, actions, self.u_now, self.obs, self.solver.irr.active, *args)
        else:
            serial(False, active, actions, self.u_now, self.obs, self.solver.irr.active, *args)
        self.solver._rows_cache = None
        return self.A._views["out"]

    # ---------------------------------------------------------------- metrics

    def reset_info(self):
        """The info arrays (N,) of envs at the start of their episodes (reward terms zero): the transition's
        report of the start in ``out`` (:meth:`step_info`)."""
        return self.step_info(self.A._views["out"])

    def settings_info(self, i=None):
        """The actual stiffness [N/m] and damping [N s/m] of every controlled element and its bump stop's force [N],
        each (N, Nv, n_ctrl) (:data:`~ttb_env.envs.observation.SETTING_INFO_KEYS`), as the transition reported them
        at the end of the last interval (``sinfo``); of env ``i`` alone, each (Nv, n_ctrl), if given."""
        S = self.settings_rows()
        if i is None:
            return {key: S[:, j].copy() for j, key in enumerate(SETTING_INFO_KEYS)}
        s = S[i].copy()  # (one copy, the three arrays its rows)
        return {_SK: s[0], _SC: s[1], _SF: s[2]}

    def settings_rows(self):
        """The transition's report of the settings, (N, 3, Nv, n_ctrl) (:meth:`settings_info`'s values as rows of
        one array; a view of the arena)."""
        return self.A._views["sinfo"]

    def step_info(self, out):
        """The info arrays (N,) after a step, from the transition's ``out``."""
        info = {k: out[:, j].copy() for j, k in enumerate(INFO_KEYS)}  # (out's first columns)
        info["n_clipped"] = self.E.n_clipped.copy()  # (as integers)
        return info

    def final_info(self, i):
        """``(sperling_wz, bridge_acc_peak_en1990, nmv_z, cc_z_max, en1990_level)`` of env ``i``'s episode, from
        its records: Sperling's ride index (worst car), the peak deck acceleration [m/s²] low-passed as EN 1990
        A2 prescribes, EN 12299's vertical mean comfort ``6 a_ZP95`` [-] and largest continuous comfort ``Cc_z``
        [m/s²] (worst car; an episode shorter than one 5 s block counts as one block of its own length; NaN for a
        non-finite record of at most 16 samples), the EN 1990 comfort level of the peak body acceleration.  The
        metric functions validate the records: a longer non-finite record raises their ``ValueError``."""
        E, fs = self.E, self.task.fs
        if not self.records_valid[i]:  # restored without its records: what they give is unknown
            return math.nan, math.nan, math.nan, math.nan, comfort.en1990_comfort_level(float(E.peak_az[i].max()))
        nrec = min(E.rec_i[i], E.n_tot[i])
        rec, deck = E.rec_az[i, :nrec], E.rec_deck[i, :nrec]
        wz = sperling.sperling_wz(rec, fs) if len(rec) > 16 else [0.0]  # (one value per car)
        if len(deck) >= 8:
            en = float(_nb_sos_absmax(self.task.en1990_sos(), deck))
        else:
            en = float(np.abs(deck).max()) if len(deck) else 0.0
        if len(rec) <= 16:
            nmv = cc = 0.0 if np.isfinite(rec).all() else math.nan
        else:  # (a record shorter than one 5 s block: one block of its own length)
            block = min(ride_comfort.EN12299_BLOCK, len(rec) / fs)
            nmv, cc = (float(v.max()) for v in ride_comfort.vertical_comfort(rec, fs, block))
        return float(max(wz)), en, nmv, cc, comfort.en1990_comfort_level(float(E.peak_az[i].max()))

    def recorded_body_acceleration(self, i=0):
        """Time [s], shape (n,), and car-body centre vertical acceleration [m/s²], shape (n, Nv), of env ``i``
        since its reset."""
        E = self.E
        n = int(min(E.rec_i[i], E.n_tot[i]))
        return self.solver.t_start[i] + self.task.base_scenario.solver.dt * np.arange(n), E.rec_az[i, :n].copy()

