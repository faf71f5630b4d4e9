"""Batched (and compiled) solver of trains over a line with the ring rail (method.md §9).

:class:`BatchedLineSolver` is :class:`~ttb_env.solver.batched.BatchedCMSSolver` on the track model of a
line (:class:`~ttb_env.physics.line_track.LineTrackModel`, ``rail = "ring"``): ``N`` envs over the same
line, each in its own *configuration* (the spans in the model near its train).  Every configuration of
the line is known in advance (the spans' entry and exit positions), so its matrices and arrow blocks are
built once; each env carries the index of its configuration.  The compiled step
(:mod:`ttb_env.solver.line_kernels`) evaluates the ring's columns by recurrence, the spans' ``psi`` by
the tables of their span types and ``Z = A0^{-1} G^T`` by the configuration's arrow structure.

Configurations change only at the steps that are multiples of ``switch_every`` (the control interval
in the environments), as in :class:`~ttb_env.solver.line.LineSolver` with the same ``switch_every``: the
configuration chosen is the one the train needs at the end of the block, the slots that change owner
are zeroed and the accelerations made consistent with the new equations (a dense solve, in Python:
a switch is rare).
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import numba as _numba
from ..line import LineScenario
from ..physics.line_track import LineTrackModel
from .batched import BatchedCMSSolver
from .line_kernels import _nb_line_rows, _nb_line_steps, _nb_line_steps_par
from .newmark import initial_acceleration
from .step_kernels import _nb_workspace_at, _nb_workspace_size
from .tables import ShapeTable, arrow_blocks

__all__ = ["BatchedLineSolver", "line_keys"]


def line_keys(model: LineTrackModel, starts: bool = False):
    """Every configuration key of the line, in the order the train meets them (``starts``: also the position [m]
    of the first axle from which each applies, -inf for the first; a span leaving at ``off`` counts from
    ``off`` itself, a bound: the key there is looked up exactly)."""
    xs = sorted(set(model._on) | set(model._off))
    keys, at = [model.active_key(-math.inf)], [-math.inf]
    for x in xs:
        for y in (x, x + 1e-6):  # entering at on (inclusive), leaving just after off
            k = model.active_key(y)
            if k != keys[-1]:
                keys.append(k)
                at.append(x)
    return (keys, at) if starts else keys


class _PsiModel:
    """The ``psi`` of one span type as a track model of :class:`ShapeTable` (grid on ``[-L_psi, lb + L_psi]``)."""

    def __init__(self, span):
        self.span = span
        self.lb, self.l0 = span.bridge.lb, span.psi.l0
        self.nB = span.modes.mb

    def shape_rail_derivatives(self, x, nus):
        return [self.span.psi(x, nu) for nu in nus]


class BatchedLineSolver(BatchedCMSSolver):
    """``N`` trains over one line (ring rail), stepped together by the compiled kernel.

    Parameters
    ----------
    scenario : LineScenario
        Line (``rail = "ring"``), train, default speed and start, solver settings.
    n_envs : int
    model : LineTrackModel, optional
        Reuse an existing model of the same scenario (its configurations are cached there).
    irregularity_ramp : float
        Fade-in time of the irregularity [s].
    shape_dx : float
        Largest node spacing of the ``psi`` tables [m].
    parallel : bool
        Spread the envs over numba's threads.
    switch_every : int
        Configurations change only at steps that are multiples of it.

    Attributes
    ----------
    cfg : ndarray (N,) of int
        Each env's configuration (an index into :attr:`keys`).
    keys, configs : list
        Every configuration of the line (keys ``(j0, j1 + 1)``) and its
        :class:`~ttb_env.physics.line_track.LineConfiguration`.
    switches : ndarray (N,) of int
        Configuration changes of each env since its reset.
    """

    def __init__(self, scenario: LineScenario, n_envs: int, model: LineTrackModel | None = None,
                 irregularity_ramp: float = 0.0, shape_dx: float = 0.1, parallel: bool = False,
                 switch_every: int = 1):
        if not isinstance(scenario, LineScenario) or scenario.rail != "ring":
            raise ValueError(f"BatchedLineSolver: scenario = {scenario!r} is invalid: valid is a LineScenario "
                             f"with rail = 'ring'")
        if isinstance(switch_every, bool) or not isinstance(switch_every, (int, np.integer)) or switch_every < 1:
            raise ValueError(f"switch_every = {switch_every!r} is invalid: valid range is integers >= 1")
        self.model = model or LineTrackModel(scenario)
        self.switch_every = int(switch_every)
        self._n_envs = int(n_envs)
        super().__init__(scenario, n_envs, None, irregularity_ramp, shape_dx, parallel, "woodbury")

    # ---------------------------------------------------------------- set-up

    def _setup_track_model(self, track_model):
        m = self.model
        self.keys, at = line_keys(m, starts=True)
        self._cfg_end = np.array(at[1:] + [math.inf])  # first-axle position [m] from which the next one applies
        self.key_index = {k: i for i, k in enumerate(self.keys)}
        self.configs = [m.configuration(k) for k in self.keys]
        n1 = len(m.spans) + 1
        self._codes = np.array([j0 * n1 + j1 for j0, j1 in self.keys], np.int64)  # increasing along the line
        c0 = self.key_index[m.active_key(self.scenario.x0)]
        self.cfg = np.full(self._n_envs, c0, np.int64)
        self._k_next = np.zeros(self._n_envs, np.int64)  # block start at which each env checks its configuration
        self.switches = np.zeros(self._n_envs, np.int64)
        self.tb = self.configs[c0]

    def _setup_track(self, shape_dx):
        a0, a1 = self._a[:2]
        m, mbt, mr = self.model, self.tb.mb, self.tb.mr
        n_cfg = len(self.configs)
        self.AR = np.zeros((n_cfg, 3, mbt, mr))
        self.BB = np.zeros((n_cfg, 3, mbt, mbt))
        self.RR = np.zeros((n_cfg, 3, mr))
        self.EZ = np.zeros((n_cfg, mbt, mr))
        self.A0_invs = np.zeros((n_cfg, mbt + mr, mbt + mr))
        for c, tb in enumerate(self.configs):
            A0 = tb.K_B + a0 * tb.M_B + a1 * tb.C_B
            self.AR[c], self.BB[c], self.RR[c] = arrow_blocks(tb, A0)
            self.EZ[c] = self.AR[c, 2] * self.RR[c, 2]  # A_br D^{-1}
            self.A0_invs[c] = np.linalg.inv(A0)
        self.arrow, self.direct = True, False
        self.T_M = self.T_C = np.zeros((1, 1))
        self.TR = np.zeros((1, 1, 1))
        # span types: one psi table per distinct span
        types, stype = [], []
        for s in m.spans:
            for ti, t in enumerate(types):
                if t.tb.span.bridge.same_span(s.bridge) and t.tb.span.psi.l0 == s.psi.l0:
                    stype.append(ti)
                    break
            else:
                types.append(ShapeTable(_PsiModel(s), shape_dx))
                stype.append(len(types) - 1)
        nn = max((t.x.size for t in types), default=2)
        mbs = m.mb_span
        nT = max(1, len(types))
        self.Dpsi = np.zeros((nT, nn, 5, mbs))
        self.px = np.zeros((nT, nn))
        self.ph = np.ones((nT, nn - 1))
        self.pseg = np.zeros((nT, 6))
        for ti, t in enumerate(types):
            k = t.x.size
            self.Dpsi[ti, :k] = t.D
            self.px[ti, :k] = t.x
            self.ph[ti, :k - 1] = t.h
            self.pseg[ti] = (t.tb.l0, t.tb.lb, t.hL, t.hB, t.nL, t.nBr)
        self.psi_tables = types
        self.sxs = np.array([s.xs for s in m.spans], float)
        self.stype = np.array(stype, np.int64)
        self.scol = np.array([m.slot(s.j).start for s in m.spans], np.int64)
        if not m.spans:  # (arrays of one unused span: the kernel's loops over spans stay empty)
            self.sxs, self.stype, self.scol = np.zeros(1), np.zeros(1, np.int64), np.zeros(1, np.int64)
        self.cj0 = np.array([k[0] for k in self.keys], np.int64)
        self.cj1 = np.array([k[1] for k in self.keys], np.int64)
        self.compact_blocks(mbs)
        ring = m.phi_r
        self.rk, self.ramp_ = ring.k.copy(), ring._amp.copy()
        self.rsin = ring._sin.astype(np.int64)
        self.table = None

    def compact_blocks(self, mb):
        """Each configuration's compact columns (the compiled step works in them,
        :mod:`~ttb_env.solver.line_kernels`): ``cmb`` (n_cfg,) its modes in the model (``mb`` per span),
        ``cmap`` (n_cfg, mbt) their full columns, increasing, ``ccol`` (n_cfg, max spans) each span's first
        compact column, and ``ARc, BBc, EZc`` (the shapes of ``AR, BB, EZ``): the arrow blocks on those columns,
        ``(3, cmb, mr)``, ``(3, cmb, cmb)`` and ``(cmb, mr)`` packed at the start of each configuration's row.
        The slots outside a configuration are decoupled from it (their blocks' off-diagonal parts zero)."""
        n_cfg, mbt, mr = self.AR.shape[0], self.AR.shape[2], self.AR.shape[3]
        n_sp = max(1, int((self.cj1 - self.cj0).max(initial=0)))
        self.cmb = np.zeros(n_cfg, np.int64)
        self.cmap = np.zeros((n_cfg, mbt), np.int64)
        self.ccol = np.zeros((n_cfg, n_sp), np.int64)
        self.ARc, self.BBc, self.EZc = np.zeros_like(self.AR), np.zeros_like(self.BB), np.zeros_like(self.EZ)
        for c in range(n_cfg):
            spans = range(self.cj0[c], self.cj1[c])
            cols = np.array(sorted(int(self.scol[j]) + i for j in spans for i in range(mb)), np.int64)
            m = cols.size
            self.cmb[c], self.cmap[c, :m] = m, cols
            for i, j in enumerate(spans):
                self.ccol[c, i] = int(np.searchsorted(cols, self.scol[j]))
            self.ARc[c].reshape(-1)[:3 * m * mr] = self.AR[c][:, cols, :].reshape(-1)
            self.BBc[c].reshape(-1)[:3 * m * m] = self.BB[c][:, cols][:, :, cols].reshape(-1)
            self.EZc[c].reshape(-1)[:m * mr] = self.EZ[c][cols].reshape(-1)

    def _edges(self):
        return np.array(self.window)

    # ---------------------------------------------------------------- rows (exact shapes, Python side)

    def _shape_rows(self, x, c=None):
        """``S, S', S''`` (exact shapes) and ``Z = (A0^{-1} S^T)^T`` of configuration ``c`` (default: that of
        ``self.tb``) at ``x`` [m], zero off the line; each ``x.shape + (nB,)``."""
        tb = self.tb if c is None else self.configs[c]
        c = self.configs.index(tb) if c is None else c
        lo, hi = self.window
        on = ((x >= lo) & (x <= hi)).astype(float)[..., None]
        S = [on * a for a in tb.shape_rail_derivatives(x, (0, 1, 2))]
        Z = S[0] @ self.A0_invs[c].T
        return S[0], S[1], S[2], Z

    def rows(self, step_index=None, idx=None):
        """As :meth:`BatchedCMSSolver.rows`, each env in its configuration (exact shapes)."""
        envs = np.arange(self.N) if idx is None else np.atleast_1d(np.asarray(idx, np.intp))
        k = self.step_index[envs] if step_index is None else np.broadcast_to(step_index, envs.shape)
        t = self.t_start[envs] + self.dt * k
        x = self.x0[envs][:, None] + self.speed[envs][:, None] * t[:, None] - self.d
        out = [np.zeros((len(envs), self.Na, self.nB)) for _ in range(4)]
        for c in np.unique(self.cfg[envs]):
            sel = self.cfg[envs] == c
            for o, a in zip(out, self._shape_rows(x[sel], int(c))):
                o[sel] = a
        v = self.speed[envs][:, None, None]
        r, rd, rdd = self._irregularity(x, t, envs)
        return out[0], v * out[1], v * v * out[2], r, rd, rdd, out[3]

    # ---------------------------------------------------------------- configurations

    def config_index(self, x_front):
        """Configuration indices (into :attr:`keys`) with the first axle at ``x_front`` [m] (an array)."""
        x = np.asarray(x_front, float)
        j0, j1 = self.model.active_ranges(x)
        code = j0 * (len(self.model.spans) + 1) + j1
        i = np.searchsorted(self._codes, code)
        if np.any(i >= len(self._codes)) or np.any(self._codes[np.minimum(i, len(self._codes) - 1)] != code):
            raise RuntimeError(f"BatchedLineSolver: no configuration for x = {x!r}")  # (cannot happen)
        return i

    def env_state(self) -> dict:
        """:meth:`BatchedCMSSolver.env_state` and the configuration plan: the block start at which each env
        looks at its configuration again, and its count of switches."""
        return {**super().env_state(), "k_next": self._k_next, "switches": self.switches}

    def switch(self, mask=None):
        """Change the configuration of the envs of ``mask`` (a boolean array over the envs; default all) that are
        at a block start and need another: zero the slots that change owner, keep the rest of the state, solve
        Eq. (30) for ``q''``.  Only envs whose train may have reached their configuration's end are looked at
        (a step index precomputed per env).  Returns the envs switched."""
        if self.N == 1 and self._k_next[0] > self.step_index[0]:  # (the single env's step: nothing due)
            return []
        due = self._k_next <= self.step_index
        if mask is not None:
            due &= np.asarray(mask, bool)
        if not due.any():
            return []
        idx = np.flatnonzero(due)
        m = self.switch_every
        k = self.step_index[idx]
        x = self.x0[idx] + self.speed[idx] * (self.t_start[idx] + self.dt * (k + m))
        need = self.config_index(x)
        change = (k % m == 0) & (need != self.cfg[idx])
        done = []
        for e, c in zip(idx[change], need[change]):
            for sl in self.model.changed_slots(self.keys[self.cfg[e]], self.keys[c]):
                self.q[e, sl] = self.qd[e, sl] = self.qdd[e, sl] = 0.0
            self.cfg[e] = c
            self.switches[e] += 1
            done.append(e)
        if done:
            self._consistent_accelerations(np.array(done))
        self._plan(idx)
        return done

    def _plan(self, idx):
        """The next block start at which envs ``idx`` (at a block start) may need another configuration: the first
        whose end position reaches their configuration's end (checked exactly there)."""
        m = self.switch_every
        v = self.speed[idx]
        end = self._cfg_end[self.cfg[idx]]
        k = self.step_index[idx]
        with np.errstate(divide="ignore", invalid="ignore"):
            need = (end - self.x0[idx] - v * self.t_start[idx]) / (v * self.dt) - m  # steps: x(k' + m) >= end
        nxt = np.where(np.isfinite(need) & (v > 0), np.floor(np.maximum(need, 0.0) / m) * m, np.iinfo(np.int64).max // 2)
        self._k_next[idx] = np.maximum(nxt.astype(np.int64), k + m)

    def _consistent_accelerations(self, idx):
        """``q''`` of envs ``idx`` from Eq. (30) at their current step, each in its configuration (the rows by
        the compiled step's own interpolation)."""
        V = self._dense_vehicle(idx)
        work = self._row_work()
        args = self.kernel_args(0)
        G, Gd, Gdd, r, rd, rdd = (work[i] for i in (0, 1, 2, 5, 6, 7))
        for i, e in enumerate(idx):
            _nb_line_rows(int(e), int(self.step_index[e]), *args[1:3], args[3], args[4], args[6], work)
            one = tuple(a[None] for a in (G, Gd, Gdd, r, rd, rdd))
            M, C, K, f = self._system(one, {k: v[i:i + 1] for k, v in V.items()}, tb=self.configs[self.cfg[e]])
            self.qdd[e] = initial_acceleration(M[0], C[0], K[0], f[0], self.q[e], self.qd[e])
        self._rows_cache = self._rows_idx_cache = None

    def _row_work(self):
        """Scratch of the compiled rows (kept: a switch needs them again)."""
        if getattr(self, "_work", None) is None:
            nf, ni = _nb_workspace_size(self.Na, self.nB, self.n, self.n_i, self.Nv)
            self._work_bufs = (np.zeros(nf), np.zeros(ni, np.int64))
            self._work = _nb_workspace_at(*self._work_bufs, self.Na, self.nB, self.n, self.n_i, self.Nv)
        return self._work

    def reset(self, idx=None, speed=None, x0=None, irregularity=None, **kw):
        """As :meth:`BatchedCMSSolver.reset`; each env starts in the configuration of its start position (the
        envs of one configuration reset together, with their speeds and irregularity profiles)."""
        idx_ = np.arange(self.N) if idx is None else np.atleast_1d(np.asarray(idx, np.intp))
        if x0 is not None:
            self.x0[idx_] = np.broadcast_to(np.asarray(x0, float), idx_.shape)
        speeds = None if speed is None else np.broadcast_to(np.asarray(speed, float), idx_.shape)
        per_env = isinstance(irregularity, (list, np.ndarray))
        cfg = self.config_index(self.x0[idx_])
        self.switches[idx_] = 0
        self._k_next[idx_] = 0
        for c in np.unique(cfg):
            m = cfg == c
            self.cfg[idx_[m]] = c
            self.tb = self.configs[c]
            irr = [p for p, keep in zip(irregularity, m) if keep] if per_env else irregularity
            super().reset(idx_[m], speed=None if speeds is None else speeds[m], x0=None, irregularity=irr, **kw)
        return self

    # ---------------------------------------------------------------- stepping

    def step(self, n_steps: int = 1, contact_out=None, **hist):
        """Advance every env ``n_steps`` Newmark steps, switching configurations at block starts."""
        if contact_out is not None or hist:
            raise ValueError("BatchedLineSolver.step: histories are not supported; step and read instead")
        left = int(n_steps)
        m = self.switch_every
        while left > 0:
            self.switch()
            todo = min(left, int((m - self.step_index % m).min()))
            fn = _nb_line_steps_par if (self.parallel and self.N > 1 and _numba.get_num_threads() > 1) \
                else _nb_line_steps
            fn(*self.kernel_args(todo))
            left -= todo
        self._rows_cache = None
        return self

    def kernel_args(self, n_steps, contact_out=None, q_out=None, qdd_out=None, axle_out=None):
        """The arguments of :func:`~ttb_env.solver.line_kernels._nb_line_steps` (no histories)."""
        irr, blk = self.irr, self._blocks
        dummy = np.zeros((1, 1, 1))
        state = (self.q, self.qd, self.qdd, self.step_index, self.speed, self.x0, self.t_start)
        const = (self.d, self.dt, np.array(self._a), self.ramp, self.window[0], self.window[1])
        line = (self.cfg, float(self.model.phi_r.P), self.rk, self.ramp_, self.rsin, self.sxs, self.stype,
                self.scol, self.Dpsi, self.px, self.ph, self.pseg, self.cj0, self.cj1, self.cmb, self.cmap, self.ccol)
        tracks = (self.ARc, self.BBc, self.RR, self.EZc)
        veh = (self.vehicle.M_i, self.m_a) + tuple(blk[n] for n in ("Kii", "Kia", "Kaa", "Cii", "Cia", "Caa", "fi0",
                                                                   "fa0", "Aii_inv", "R", "RAi", "Wg", "Wgd"))
        irrs = (irr.C, irr.xb, irr.n_int, irr.x_first, irr.step, irr.active)
        outs = (dummy, False, dummy, False, dummy, False, np.zeros((1, 1, 1, 1)), False)
        return n_steps, state, const, line, tracks, veh, irrs, outs

    def span_displacement(self, e: int, xi: float = 0.5) -> np.ndarray:
        """Deflection [m] of every span at the fraction ``xi`` of its length for env ``e`` (0 off the model)."""
        m = self.model
        out = np.zeros(len(m.spans))
        for j in self.configs[self.cfg[e]].active:
            s = m.spans[j]
            out[j] = s.modes(np.array(xi * s.bridge.lb)) @ self.q[e, m.slot(j)]
        return out

