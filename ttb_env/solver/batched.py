"""Batched substructure solver: ``N`` independent scenarios advanced in lock step.

:class:`BatchedCMSSolver` integrates ``N`` copies of the coupled train–track–bridge
system of :class:`~ttb_env.solver.cms.CMSSolver` (same bridge, track, train and solver
settings) that differ in speed, rail irregularity, start position ``x0`` and suspension
settings ``k``, ``c``.  Each step is the same Newmark constant-average-acceleration step
as ``CMSSolver._kernel`` (block elimination of the vehicle DOFs, then Woodbury on the
track coordinates), written with a leading batch axis:

* the vehicle blocks are stored per vehicle, ``(N, Nv, n_i, n_i)`` etc.;
* the constant track part ``A0^{-1}`` is applied as dense ``(nB, nB)`` products on the
  ``(N, nB)`` states (one BLAS GEMM for all envs);
* the time-dependent part lives on the ``Na`` axle rows only: ``W`` (``Na x nB``) and the
  ``Na x Na`` capacitance matrix ``I + W Z``, solved per env (batched LU).

The axle kinematics are tabulated once per track model (:class:`~ttb_env.solver.tables.ShapeTable`,
piecewise quintic Hermite, about 1e-9 relative: the results differ from ``CMSSolver``'s by that
relative amount, tested < 1e-6 on whole episodes) and each env's irregularity is copied as its
piecewise-cubic spline table (``r, r', r''`` as the single solver's to round-off); both are
:mod:`ttb_env.solver.tables`'s, which describes them.

Kernel
------
Each step is one compiled loop over the envs (:mod:`ttb_env.solver.step_kernels`), tested
against :class:`~ttb_env.solver.cms.CMSSolver` (the exact shapes).
"""

from __future__ import annotations

import numpy as np

from ..jit import numba as _numba
from ..params import Scenario
from ..physics.track import TrackBridgeModel
from ..physics.vehicles import build_vehicle
from .newmark import NewmarkCoefficients
from .step_kernels import _nb_steps, _nb_steps_par
from .tables import ShapeTable, _SplineTable, arrow_blocks

__all__ = ["BatchedCMSSolver"]


# --------------------------------------------------------------------------- helpers


def _mv(A, x):
    """Batched matrix-vector product ``A @ x`` over leading axes."""
    return np.einsum("...ij,...j->...i", A, x)


def _mtv(A, x):
    """Batched ``A^T @ x``."""
    return np.einsum("...ji,...j->...i", A, x)


# --------------------------------------------------------------------------- solver


class BatchedCMSSolver:
    """``N`` independent :class:`~ttb_env.solver.cms.CMSSolver` scenarios stepped together.

    Parameters
    ----------
    scenario : Scenario
        Bridge, track, train and solver settings shared by all envs; its ``speed`` and
        ``x0`` are the defaults of every env (override per env in :meth:`reset`).
    n_envs : int
    track_model : TrackBridgeModel, optional
    irregularity_ramp : float
        Fade-in time of the irregularity [s] (as ``CMSSolver``), shared.
    shape_dx : float
        Largest node spacing of the shape table [m] (0.1: ~1e-9 relative interpolation error).
    parallel : bool
        With numba, spread the envs over numba's threads (``prange``).  Off by default: on the
        shared 2-core machine of the benchmarks it did not pay (docs/performance.md).
    track_solve : {"auto", "woodbury", "direct"}
        Track solve of the compiled kernel (:attr:`TRACK_SOLVES`).  Both are exact (equal to round-off).

    Attributes
    ----------
    q, qd, qdd : ndarray (N, n)
    speed, x0, t_start, t : ndarray (N,)
    step_index : ndarray (N,) of int
    k, c : ndarray (N, Nv, n_e)
    """

    BETA = 0.25
    GAMMA = 0.5
    #: how the compiled kernel solves the coupled track system ``(A0 + G^T W) x_B = b`` each step:
    #: "woodbury" (``Na x Na`` capacitance matrix, ``O(Na^2 nB + Na^3)``), "direct" (``nB x nB``
    #: elimination, ``O(Na nB^2 + nB^3)``: linear in the number of axles), "auto" (the cheaper)
    TRACK_SOLVES = ("auto", "woodbury", "direct")

    def __init__(self, scenario: Scenario, n_envs: int, track_model: TrackBridgeModel | None = None,
                 irregularity_ramp: float = 0.0, shape_dx: float = 0.1, parallel: bool = False, track_solve: str = "auto"):
        if int(n_envs) < 1:
            raise ValueError(f"n_envs = {n_envs!r} is invalid: valid range is [1, inf)")
        self.N = N = int(n_envs)
        self.scenario = sc = scenario
        sp = sc.solver
        self._setup_track_model(track_model)
        tb = self.tb
        if not (np.isfinite(irregularity_ramp) and irregularity_ramp >= 0):
            raise ValueError(f"irregularity_ramp = {irregularity_ramp!r} is invalid: valid range is [0, inf) [s]")
        self.ramp = float(irregularity_ramp)
        if track_solve not in self.TRACK_SOLVES:
            raise ValueError(f"track_solve = {track_solve!r} is invalid: valid values are {list(self.TRACK_SOLVES)}")
        self.track_solve = track_solve
        self.vehicle = veh = build_vehicle(sc.train.vehicle)
        self.dt = sp.dt
        self._a = NewmarkCoefficients(sp.dt, self.BETA, self.GAMMA).a
        self.Nv, self.n_i, self.n_a = sc.train.n_vehicles, veh.n_i, veh.n_a
        self.nB, self.mb = tb.nB, tb.mb
        self.Ni, self.Na = self.Nv * veh.n_i, self.Nv * veh.n_a
        self.n = self.nB + self.Ni
        self.d = np.array(sc.train.axle_distances)
        self.window = sc.axle_window
        self.initial = sp.initial
        self.m_a = veh.m_a.copy()
        self._massive = bool(np.any(self.m_a))
        self._setup_track(shape_dx)
        self.irr = _SplineTable(N)
        self.speed = np.full(N, float(sc.speed))
        self.x0 = np.full(N, float(sc.x0))
        self.t_start = np.array([self._t_start(sc.speed, sc.x0)] * N)
        self.step_index = np.zeros(N, np.int64)
        self.k = np.tile(veh.k0, (N, self.Nv, 1))
        self.c = np.tile(veh.c0, (N, self.Nv, 1))
        self.q = np.zeros((N, self.n))
        self.qd = np.zeros((N, self.n))
        self.qdd = np.zeros((N, self.n))
        self._blocks = {}
        self._build_train_blocks(np.arange(N))
        # blocks of the base suspension k0, c0 (every env's at construction; copied at resets)
        self._base_blocks = {name: b[:1].copy() for name, b in self._blocks.items()}
        self.parallel = bool(parallel)
        self._rows_cache = None
        self._rows_idx_cache = None  # (idx, their step indices, rows) of the last rows(idx=...) asked for
        self._maps_cache = {}  # canonical start positions (bytes) -> linear maps of the initial state
        # the maps of the last deferred reset, for a compiled start (reset(defer=True)): the matrices
        # [Q_r, A_r, A_rd, A_rdd, B1, B2] (6, n, Na), the vectors [q0, a0, b1, b2] (4, n), and per env
        # whether its initial state is still to be set from them (and its vehicle blocks from k0, c0)
        self.start_maps_mat = np.zeros((6, self.n, self.Na))
        self.start_maps_vec = np.zeros((4, self.n))
        self.start_pending = np.zeros(N, np.int64)
        self._start_maps_loaded = None
        self.reset()

    # ---------------------------------------------------------------- set-up

    def env_state(self) -> dict:
        """The solver's own per-env arrays (env axis 0) that an env's snapshot holds beside the env's arena
        (:mod:`ttb_env.envs.snapshot`): whether each env's irregularity is active."""
        return {"irr_active": self.irr.active}

    def state_restored(self):
        """Forget what was derived from the state (the cached axle rows): a snapshot wrote into it."""
        self._rows_cache = self._rows_idx_cache = None

    def _setup_track_model(self, track_model):
        """The track model (``self.tb``): the given one or the scenario's."""
        sc = self.scenario
        if track_model is None:
            sp = sc.solver
            track_model = TrackBridgeModel(sc.bridge, sc.track, sp.mb, sp.mr, sp.n_quad)
        self.tb = track_model

    def _setup_track(self, shape_dx):
        """The shape table and the track solve's maps."""
        self.table = ShapeTable.for_model(self.tb, shape_dx)
        self._prepare_track()

    def _edges(self):
        """Positions [m] where the rows jump (an axle on either side of one is not at a canonical start)."""
        return np.array([*self.window, self.table.lo, self.table.hi])

    def _t_start(self, v, x0):
        if self.scenario.solver.window == "bridge" and v > 0 and x0 < 0:
            return -x0 / v
        return 0.0

    def _prepare_track(self):
        a0, a1 = self._a[:2]
        tb = self.tb
        A0 = tb.K_B + a0 * tb.M_B + a1 * tb.C_B
        self.A0 = A0
        self.A0_inv = np.linalg.inv(A0)
        # free part of the track right-hand side, A0^{-1} (M_B u + C_B w), as two dense maps
        self.T_M = self.A0_inv @ tb.M_B
        self.T_C = self.A0_inv @ tb.C_B
        self.TR = np.stack([A0, tb.M_B, tb.C_B])
        Na, nB = self.Na, tb.nB
        # arrow structure (rail modes orthogonal: M_rr, C_rr, K_rr diagonal): the free track map
        # A0^{-1} (M_B u + C_B w) in O(mb mr) instead of O(nB^2), by the Schur complement on the bridge
        mb = tb.mb
        blocks = [m[mb:, mb:] - np.diag(np.diag(m[mb:, mb:])) for m in (tb.M_B, tb.C_B, A0)]
        self.arrow = bool(mb < nB and all(np.abs(b).max() <= 1e-12 * np.abs(m).max()
                                           for b, m in zip(blocks, (tb.M_B, tb.C_B, A0))))
        if self.arrow:
            self.AR, self.BB, self.RR = arrow_blocks(tb, A0)
        else:
            self.AR, self.BB, self.RR = np.zeros((3, 1, 1)), np.zeros((3, 1, 1)), np.zeros((3, 1))
        cost_woodbury = Na * Na * nB + Na ** 3 / 3 + 8 * Na * nB + 2 * nB * nB  # multiply-adds per step
        cost_direct = Na * nB * nB + nB ** 3 / 3 + 2 * nB * nB
        ts = self.track_solve
        self.direct = bool(ts == "direct" or (ts == "auto" and cost_direct < cost_woodbury))
        key = ("A0inv", float(self.dt))
        self.Zt_nodes = self.table.mapped(key, self.A0_inv)[:, 0]  # (n_nodes, nB): A0^{-1} S(x_j)
        # A0^{-1} S'(x_j), A0^{-1} S''(x_j) for the Hermite data of Z = A0^{-1} S
        self.Z_nodes = self.table.mapped(key, self.A0_inv)         # (n_nodes, 3, nB)

    def _build_train_blocks(self, idx):
        """Per-vehicle blocks of envs ``idx`` from their ``k``, ``c`` (vectorised over envs and vehicles)."""
        veh, ni = self.vehicle, self.n_i
        base = getattr(self, "_base_blocks", None)
        if base is not None and self._on_base_suspension(idx):
            self._use_base_blocks(idx)
            return
        a0, a1 = self._a[:2]
        B = veh.B
        k, c = self.k[idx], self.c[idx]                          # (E, Nv, n_e)
        Kv = np.einsum("ei,...e,ek->...ik", B, k, B)              # (E, Nv, n_v, n_v)
        Cv = np.einsum("ei,...e,ek->...ik", B, c, B)
        f = veh.loads(veh.k0)[None, None, :] + np.einsum("ei,...e->...i", B, (k - veh.k0) * veh.delta_s)
        blk = self._blocks
        if not blk:
            E = (self.N, self.Nv)
            for name, shape in (("Kii", (ni, ni)), ("Kia", (ni, self.n_a)), ("Kaa", (self.n_a, self.n_a)),
                                ("Cii", (ni, ni)), ("Cia", (ni, self.n_a)), ("Caa", (self.n_a, self.n_a)),
                                ("fi0", (ni,)), ("fa0", (self.n_a,)), ("Aii_inv", (ni, ni)),
                                ("R", (self.n_a, ni)), ("RAi", (self.n_a, ni)), ("Wg", (self.n_a, self.n_a)),
                                ("Wgd", (self.n_a, self.n_a))):
                blk[name] = np.zeros(E + shape)
        Kii, Kia, Kaa = Kv[..., :ni, :ni], Kv[..., :ni, ni:], Kv[..., ni:, ni:]
        Cii, Cia, Caa = Cv[..., :ni, :ni], Cv[..., :ni, ni:], Cv[..., ni:, ni:]
        Aii = Kii + a0 * veh.M_i + a1 * Cii
        Aii_inv = np.linalg.inv(Aii)
        R = np.swapaxes(Kia + a1 * Cia, -1, -2)                   # (E, Nv, n_a, n_i)
        RAi = R @ Aii_inv
        Ma = np.diag(veh.m_a)
        Wg = Kaa + a1 * Caa + a0 * Ma - RAi @ np.swapaxes(R, -1, -2)
        Wgd = Caa + 2.0 * a1 * Ma - RAi @ Cia
        for name, val in (("Kii", Kii), ("Kia", Kia), ("Kaa", Kaa), ("Cii", Cii), ("Cia", Cia), ("Caa", Caa),
                          ("fi0", f[..., :ni]), ("fa0", f[..., ni:]), ("Aii_inv", Aii_inv), ("R", R),
                          ("RAi", RAi), ("Wg", Wg), ("Wgd", Wgd)):
            blk[name][idx] = val

    def _use_base_blocks(self, idx):
        """The blocks of envs ``idx`` from the base suspension's, built once (their ``k, c`` must be ``k0, c0``)."""
        for name, b in self._base_blocks.items():
            self._blocks[name][idx] = b

    def _is_base_setting(self, k, c):
        """Whether the arguments ``k, c`` of :meth:`set_suspension` are the vehicle's base ``k0, c0`` themselves."""
        veh = self.vehicle
        if k is veh.k0 and c is veh.c0:
            return True
        return (k is not None and c is not None and np.shape(k) == veh.k0.shape and np.shape(c) == veh.c0.shape
                and np.array_equal(k, veh.k0) and np.array_equal(c, veh.c0))

    def _on_base_suspension(self, idx):
        """Whether every env of ``idx`` has the vehicle's base ``k0, c0`` on every element."""
        veh = self.vehicle
        return bool(np.array_equal(self.k[idx], np.broadcast_to(veh.k0, self.k[idx].shape))
                    and np.array_equal(self.c[idx], np.broadcast_to(veh.c0, self.c[idx].shape)))

    def set_suspension(self, k=None, c=None, idx=None):
        """Set ``k`` [N/m] and/or ``c`` [N s/m] of envs ``idx`` (default all); each broadcast to
        ``(len(idx), Nv, n_e)``.  Takes effect from the next step."""
        idx = np.arange(self.N) if idx is None else np.atleast_1d(np.asarray(idx, np.intp))
        veh = self.vehicle
        if self._is_base_setting(k, c):
            self.k[idx], self.c[idx] = veh.k0, veh.c0  # the base suspension (every reset)
            self._use_base_blocks(idx)
            return
        shape = (len(idx), self.Nv, self.vehicle.n_e)
        for name, val in (("k", k), ("c", c)):
            if val is None:
                continue
            arr = np.broadcast_to(np.asarray(val, float), shape)
            if not np.all(np.isfinite(arr)) or np.any(arr < 0) or (name == "k" and np.any(arr <= 0)):
                raise ValueError(f"set_suspension: {name} has invalid values: valid range is "
                                 f"{'(0' if name == 'k' else '[0'}, inf)")
            getattr(self, name)[idx] = arr
        self._build_train_blocks(idx)

    # ---------------------------------------------------------------- geometry and rows

    @property
    def t(self):
        return self.t_start + self.dt * self.step_index

    def axle_positions(self, step_index=None, idx=None):
        """``x0 + v t - d`` [m] of envs ``idx`` at their step ``step_index`` (default current), (E, Na)."""
        idx = slice(None) if idx is None else idx
        k = self.step_index[idx] if step_index is None else step_index
        t = self.t_start[idx] + self.dt * k
        return self.x0[idx][:, None] + self.speed[idx][:, None] * t[:, None] - self.d

    def rows(self, step_index=None, idx=None):
        """Axle rows ``(G, Gd, Gdd, r, rd, rdd, Z)`` of envs ``idx`` at step ``step_index`` (default: current).

        ``G, Gd, Gdd``: (E, Na, nB); ``r, rd, rdd``: (E, Na); ``Z = (A0^{-1} G^T)^T``: (E, Na, nB).
        """
        envs = np.arange(self.N) if idx is None else np.atleast_1d(np.asarray(idx, np.intp))
        k = self.step_index[envs] if step_index is None else np.broadcast_to(step_index, envs.shape)
        t = self.t_start[envs] + self.dt * k
        x = self.x0[envs][:, None] + self.speed[envs][:, None] * t[:, None] - self.d
        S0, S1, S2, Z = self._shape_rows(x)
        v = self.speed[envs][:, None, None]
        r, rd, rdd = self._irregularity(x, t, envs)
        return S0, v * S1, v * v * S2, r, rd, rdd, Z

    def _shape_rows(self, x):
        """``S, S', S''`` and ``Z = (A0^{-1} S^T)^T`` at axle positions ``x`` [m] (any leading shape, then
        Na) by the table's quintic Hermite interpolation, zero outside the window: each ``x.shape + (nB,)``."""
        tab = self.table
        i, w = tab.weights(x)
        lo, hi = self.window
        w = w * ((x >= lo) & (x <= hi)).astype(float)[..., None]
        D0, D1 = tab.D[i], tab.D[i + 1]                               # (..., Na, 5, nB)
        S = [np.einsum("...k,...kj->...j", w[..., :3], D0[..., nu:nu + 3, :])
             + np.einsum("...k,...kj->...j", w[..., 3:], D1[..., nu:nu + 3, :]) for nu in range(3)]
        Z = (np.einsum("...k,...kj->...j", w[..., :3], self.Z_nodes[i])
             + np.einsum("...k,...kj->...j", w[..., 3:], self.Z_nodes[i + 1]))
        return S[0], S[1], S[2], Z

    def _irregularity(self, x, t, envs):
        if not self.irr.active[envs].any():
            z = np.zeros(x.shape)
            return z, z, z
        r, r1, r2 = self.irr.evaluate(x, envs)
        v = self.speed[envs][:, None]
        rd, rdd = v * r1, v * v * r2
        if self.ramp > 0:
            T = self.ramp
            tt = t[:, None]
            ts = self.t_start[envs][:, None]
            tau = np.clip(tt - ts, 0.0, T)
            w = np.pi / (2.0 * T)
            inside = (tt - ts) < T
            s0 = np.sin(w * tau) ** 2
            s1 = np.where(inside, w * np.sin(2 * w * tau), 0.0)
            s2 = np.where(inside, 2 * w * w * np.cos(2 * w * tau), 0.0)
            r, rd, rdd = s0 * r, s0 * rd + s1 * r, s0 * rdd + 2 * s1 * rd + s2 * r
        return r, rd, rdd

    # ---------------------------------------------------------------- dense system (reset only)

    def _dense_vehicle(self, idx, blocks=None):
        """Block-diagonal dense vehicle matrices of envs ``idx``: dict of (E, ., .) arrays (``blocks``:
        per-env blocks as ``self._blocks``, the default)."""
        blk, Nv, ni = (self._blocks if blocks is None else blocks), self.Nv, self.n_i
        E = len(idx)
        j = np.arange(Nv)

        def bd(b, a, c):
            out = np.zeros((E, Nv, a, Nv, c))
            out[:, j, :, j, :] = np.swapaxes(b[idx], 0, 1)
            return out.reshape(E, Nv * a, Nv * c)

        out = {name: bd(blk[name], *blk[name].shape[-2:]) for name in ("Kii", "Kia", "Kaa", "Cii", "Cia", "Caa")}
        out["Mii"] = bd(np.broadcast_to(self.vehicle.M_i, (int(idx.max()) + 1, Nv, ni, ni)), ni, ni)
        out["fi0"] = blk["fi0"][idx].reshape(E, -1)
        out["fa0"] = blk["fa0"][idx].reshape(E, -1)
        return out

    def _system(self, rows, V, static=False, tb=None):
        """Dense ``M, C, K, f`` (or the static ``K, f``) of Eq. (30) for each env, shapes (E, n, n), (E, n)
        (``tb``: the track model, default ``self.tb``)."""
        G, Gd, Gdd, r, rd, rdd = rows[:6]
        tb = self.tb if tb is None else tb
        nB, n = self.nB, self.n
        E = G.shape[0]
        ma = np.tile(self.m_a, self.Nv)
        Gt = np.swapaxes(G, -1, -2)
        K = np.zeros((E, n, n))
        if static:
            K[:, :nB, :nB] = tb.K_B + Gt @ V["Kaa"] @ G
            K[:, :nB, nB:] = Gt @ np.swapaxes(V["Kia"], -1, -2)
            K[:, nB:, :nB] = V["Kia"] @ G
            K[:, nB:, nB:] = V["Kii"]
            f = np.concatenate([_mtv(G, V["fa0"] - _mv(V["Kaa"], r)), V["fi0"] - _mv(V["Kia"], r)], axis=-1)
            return K, f
        M = np.zeros((E, n, n))
        C = np.zeros((E, n, n))
        M[:, :nB, :nB] = tb.M_B + Gt @ (ma[:, None] * G)
        M[:, nB:, nB:] = V["Mii"]
        C[:, :nB, :nB] = tb.C_B + Gt @ (V["Caa"] @ G + 2.0 * ma[:, None] * Gd)
        C[:, :nB, nB:] = Gt @ np.swapaxes(V["Cia"], -1, -2)
        C[:, nB:, :nB] = V["Cia"] @ G
        C[:, nB:, nB:] = V["Cii"]
        K[:, :nB, :nB] = tb.K_B + Gt @ (V["Kaa"] @ G + V["Caa"] @ Gd + ma[:, None] * Gdd)
        K[:, :nB, nB:] = Gt @ np.swapaxes(V["Kia"], -1, -2)
        K[:, nB:, :nB] = V["Kia"] @ G + V["Cia"] @ Gd
        K[:, nB:, nB:] = V["Kii"]
        f = np.concatenate([_mtv(G, V["fa0"] - _mv(V["Kaa"], r) - _mv(V["Caa"], rd) - ma * rdd),
                            V["fi0"] - _mv(V["Kia"], r) - _mv(V["Cia"], rd)], axis=-1)
        return M, C, K, f

    # ---------------------------------------------------------------- reset and stepping

    def reset(self, idx=None, speed=None, x0=None, irregularity=None, k=None, c=None, x_range=None, defer=False):
        """(Re)start envs ``idx`` (default all) at their ``t_start``.

        ``speed``, ``x0``: scalars or arrays over ``idx`` (default: keep).  ``irregularity``:
        one profile for all of ``idx`` or a sequence (``None`` entries: flat track); omitted:
        keep.  ``k``, ``c``: new suspension settings (default: keep).  ``x_range``: (lo, hi) [m]
        of the positions the axles will visit, to trim the spline tables (default: whole spline).
        The initial state is as ``CMSSolver.reset`` (static equilibrium or vehicles on rigid support).

        ``defer=True`` (the compiled vector environment): where the reset puts envs on the base suspension
        ``k0, c0`` at the canonical start, whose initial state is linear in the irregularity under the axles
        (:meth:`_build_start_maps`), their state and vehicle blocks are left to a compiled start
        (``ttb_env.envs.transition.span_interval`` with ``start``: it evaluates the irregularity there anyway) and
        marked in :attr:`start_pending`; the caller must run it before anything reads the state.
        """
        idx = np.arange(self.N) if idx is None else np.atleast_1d(np.asarray(idx, np.intp))
        if speed is not None:
            speed = np.asarray(speed, float)
            if not ((speed > 0.0) & (speed < np.inf)).all():
                raise ValueError(f"speed = {speed!r} is invalid: valid range is (0, inf) [m/s]")
            self.speed[idx] = speed  # (broadcast over idx)
        if x0 is not None:
            self.x0[idx] = np.asarray(x0, float)
        for e in idx:
            self.t_start[e] = self._t_start(self.speed[e], self.x0[e])
        if irregularity is not None or (isinstance(irregularity, (list, tuple)) and len(irregularity) == 0):
            profs = irregularity if isinstance(irregularity, (list, np.ndarray)) else [irregularity] * len(idx)
            if len(profs) != len(idx):
                raise ValueError(f"irregularity: got {len(profs)} profiles for {len(idx)} envs")
            for e, p in zip(idx, profs):
                self.irr.set(e, p, x_range)
        veh = self.vehicle
        base = defer and self._is_base_setting(k, c)
        if base:  # the blocks are left to the compiled start if the maps apply (else copied below)
            self.k[idx], self.c[idx] = veh.k0, veh.c0
        elif k is not None or c is not None:
            self.set_suspension(k, c, idx)
        self.step_index[idx] = 0
        self.start_pending[idx] = 0
        if len(idx) == 0:
            return self
        maps = self._start_maps(idx, True if base else None)
        if base and maps is not None:
            self._load_start_maps(maps)
            self.start_pending[idx] = 1
            self._rows_idx_cache = None
            return self
        if base:
            self._use_base_blocks(idx)
        if maps is not None:
            self._reset_by_maps(idx, maps)
            return self
        V = self._dense_vehicle(idx)
        rows = self.rows(0, idx)
        self._rows_idx_cache = (idx.copy(), self.step_index[idx].copy(), rows)
        n, nB = self.n, self.nB
        q = np.zeros((len(idx), n))
        if self.initial == "static":
            K, f = self._system(rows, V, static=True)
            q = np.linalg.solve(K, f[..., None])[..., 0]
        else:
            q[:, nB:] = np.linalg.solve(V["Kii"], (V["fi0"] - _mv(V["Kia"], rows[3]))[..., None])[..., 0]
        M, C, K, f = self._system(rows, V)
        qd = np.zeros_like(q)
        qdd = np.linalg.solve(M, (f - _mv(C, qd) - _mv(K, q))[..., None])[..., 0]
        self.q[idx], self.qd[idx], self.qdd[idx] = q, qd, qdd
        return self

    # ---------------------------------------------------------------- initial state by linear maps

    def _start_maps(self, idx, base=None):
        """The linear maps of the initial state of envs ``idx`` (see :meth:`_reset_by_maps`), or None
        where they do not apply: an env not on the base suspension ``k0, c0`` (``base``: already known),
        or starting away from the canonical start positions (beyond 1e-9 m, or with an axle on the other
        side of a window edge)."""
        if not (self._on_base_suspension(idx) if base is None else base):
            return None
        x0 = self.x0[idx]
        bridge = self.scenario.solver.window == "bridge"
        c = np.where(bridge & (x0 < 0), 0.0, x0)  # canonical position of the train, t_start's intent
        if not (c == c[0]).all():
            return None
        x = (x0 + self.speed[idx] * self.t_start[idx])[:, None] - self.d   # axle_positions(0, idx), (E, Na)
        canon = c[0] - self.d
        dev = np.abs(x - canon).max()
        if dev > 1e-9:
            return None
        key = canon.tobytes()
        cache = self._maps_cache
        if key not in cache:
            if len(cache) > 16:
                cache.clear()
            cache[key] = self._build_start_maps(canon), np.abs(canon[:, None] - self._edges()).min()
        maps, margin = cache[key]  # (margin: the canonical axles' least distance to an edge [m])
        if not dev < margin:  # (an axle nearer an edge than dev: its side checked; else on the same sides)
            edges = self._edges()
            xe, ce = x[..., None], canon[:, None]
            if ((xe >= edges) != (ce >= edges)).any() or ((xe <= edges) != (ce <= edges)).any():
                return None
        return maps

    def _build_start_maps(self, xc):
        """Maps of the initial state at the canonical axle positions ``xc`` (Na,) [m], base suspension.

        With ``qd = 0`` and the rows ``G = S(xc)``, ``Gd = v S'``, ``Gdd = v^2 S''``, Eq. (30) gives
        ``q = q0 + Q_r r`` (static equilibrium ``K_s q = f_s``, or the vehicles on rigid supports) and
        ``M q'' = f - K q = (f_s - K_s q) + F_rd r' + F_rdd r'' - (v dK1 + v^2 dK2) q``, with
        ``dK1 = [G^T Caa S'; Cia S']``, ``dK2 = [G^T Ma S''; 0]`` on the track columns, ``F_rd = -[G^T Caa;
        Cia]``, ``F_rdd = -[G^T Ma; 0]``: every reset is then a few small products (no assembly, no
        solve).  Returns a dict of arrays."""
        nB, n, Na = self.nB, self.n, self.Na
        G, S1, S2, Z = self._shape_rows(xc)
        V = {k: v[0] for k, v in self._dense_vehicle(np.array([0]), self._base_blocks).items()}
        zr = np.zeros(Na)
        rows = (G[None], S1[None], S2[None], zr[None], zr[None], zr[None])
        K_s, f_s = self._system(rows, {k: v[None] for k, v in V.items()}, static=True)
        K_s, f_s = K_s[0], f_s[0]
        F_r = np.vstack([-G.T @ V["Kaa"], -V["Kia"]])                    # d f_s / d r
        if self.initial == "static":
            sol = np.linalg.solve(K_s, np.column_stack([f_s, F_r]))
            q0, Q_r = sol[:, 0], sol[:, 1:]
        else:
            sol = np.linalg.solve(V["Kii"], np.column_stack([V["fi0"], -V["Kia"]]))
            q0, Q_r = np.zeros(n), np.zeros((n, Na))
            q0[nB:], Q_r[nB:] = sol[:, 0], sol[:, 1:]
        ma = np.tile(self.m_a, self.Nv)
        M = np.zeros((n, n))
        M[:nB, :nB] = self.tb.M_B + G.T @ (ma[:, None] * G)
        M[nB:, nB:] = V["Mii"]
        dK1 = np.zeros((n, n))
        dK1[:nB, :nB] = G.T @ V["Caa"] @ S1
        dK1[nB:, :nB] = V["Cia"] @ S1
        dK2 = np.zeros((n, n))
        dK2[:nB, :nB] = G.T @ (ma[:, None] * S2)
        F_rd = np.vstack([-G.T @ V["Caa"], -V["Cia"]])
        F_rdd = np.vstack([-G.T * ma, np.zeros((n - nB, Na))])
        rhs = np.column_stack([f_s - K_s @ q0, F_r - K_s @ Q_r, F_rd, F_rdd, dK1 @ q0, dK1 @ Q_r, dK2 @ q0, dK2 @ Q_r])
        sol = np.linalg.solve(M, rhs)
        cut = np.cumsum([1, Na, Na, Na, 1, Na, 1])
        a0, A_r, A_rd, A_rdd, b1, B1, b2, B2 = np.split(sol, cut, axis=1)
        return dict(G=G, S1=S1, S2=S2, Z=Z, q0=q0, Q_r=Q_r, a0=a0[:, 0], A_r=A_r, A_rd=A_rd, A_rdd=A_rdd,
                    b1=b1[:, 0], B1=B1, b2=b2[:, 0], B2=B2)

    def _load_start_maps(self, m):
        """Copy the maps ``m`` into :attr:`start_maps_mat`, :attr:`start_maps_vec` (in place: the compiled
        kernels hold views of them) unless they are there already."""
        if self._start_maps_loaded is m:
            return
        for i, key in enumerate(("Q_r", "A_r", "A_rd", "A_rdd", "B1", "B2")):
            self.start_maps_mat[i] = m[key]
        for i, key in enumerate(("q0", "a0", "b1", "b2")):
            self.start_maps_vec[i] = m[key]
        self._start_maps_loaded = m

    def _reset_by_maps(self, idx, m):
        """Initial state of envs ``idx`` from the maps ``m`` of :meth:`_build_start_maps` (same state as the
        dense assembly and solves, to round-off; tested)."""
        E = len(idx)
        r, rd, rdd = self._irregularity(self.axle_positions(0, idx), self.t_start[idx], idx)
        v = self.speed[idx][:, None]
        q = m["q0"] + r @ m["Q_r"].T
        qdd = (m["a0"] + r @ m["A_r"].T + rd @ m["A_rd"].T + rdd @ m["A_rdd"].T
               - v * (m["b1"] + r @ m["B1"].T) - v * v * (m["b2"] + r @ m["B2"].T))
        self.q[idx], self.qd[idx], self.qdd[idx] = q, 0.0, qdd
        shape = (E,) + m["G"].shape
        vv = v[:, :, None]
        rows = (np.broadcast_to(m["G"], shape), vv * m["S1"], vv * vv * m["S2"], r, rd, rdd,
                np.broadcast_to(m["Z"], shape))
        self._rows_idx_cache = (idx.copy(), self.step_index[idx].copy(), rows)

    def step(self, n_steps: int = 1, contact_out=None, **hist):
        """Advance every env ``n_steps`` Newmark steps.

        ``contact_out``: optional array (n_steps, N, Na) receiving the contact forces after each
        step; ``q_out``, ``qdd_out``: optional arrays (n_steps, N, n) receiving ``q``, ``q''``;
        ``axle_out``: optional (n_steps, N, 2, Na) receiving the axle displacement and velocity.
        Returns ``self``.
        """
        return self._step_numba(int(n_steps), contact_out, **hist)

    def _step_numba(self, n_steps, contact_out=None, q_out=None, qdd_out=None, axle_out=None):
        """``n_steps`` steps of every env with the compiled kernel (:mod:`ttb_env.solver.step_kernels`)."""
        fn = _nb_steps_par if (self.parallel and self.N > 1 and _numba.get_num_threads() > 1) else _nb_steps
        fn(*self.kernel_args(n_steps, contact_out, q_out, qdd_out, axle_out))
        self._rows_cache = None
        return self

    def kernel_args(self, n_steps, contact_out=None, q_out=None, qdd_out=None, axle_out=None):
        """The arguments of the compiled stepping loops (``ttb_env.solver.step_kernels._nb_steps``, and ``_nb_env``
        after its env index) for ``n_steps`` steps with the optional history outputs."""
        tab, irr, blk = self.table, self.irr, self._blocks
        want_c, want_q, want_a = contact_out is not None, q_out is not None, qdd_out is not None
        want_x = axle_out is not None
        dummy = np.zeros((1, 1, 1))
        state = (self.q, self.qd, self.qdd, self.step_index, self.speed, self.x0, self.t_start)
        const = (self.d, self.dt, np.array(self._a), self.ramp, self.window[0], self.window[1])
        table = (tab.D, self.Z_nodes, tab.x, tab.h, tab.tb.l0, tab.tb.lb, tab.hL, tab.hB, tab.nL, tab.nBr)
        track = (self.T_M, self.T_C, self.direct, self.TR, self.arrow, self.AR, self.BB, self.RR)
        veh = (self.vehicle.M_i, self.m_a) + tuple(blk[n] for n in ("Kii", "Kia", "Kaa", "Cii", "Cia", "Caa", "fi0",
                                                                   "fa0", "Aii_inv", "R", "RAi", "Wg", "Wgd"))
        irrs = (irr.C, irr.xb, irr.n_int, irr.x_first, irr.step, irr.active)
        outs = (contact_out if want_c else dummy, want_c, q_out if want_q else dummy, want_q,
                qdd_out if want_a else dummy, want_a, axle_out if want_x else np.zeros((1, 1, 1, 1)), want_x)
        return n_steps, state, const, table, track, veh, irrs, outs

    # ---------------------------------------------------------------- outputs

    def _current_rows(self, idx=None):
        if idx is not None:
            idx = np.atleast_1d(np.asarray(idx, np.intp))
            c = self._rows_idx_cache
            if c is not None and np.array_equal(c[0], idx) and np.array_equal(c[1], self.step_index[idx]):
                return c[2]
            rows = self.rows(idx=idx)
            self._rows_idx_cache = (idx.copy(), self.step_index[idx].copy(), rows)
            return rows
        c = self._rows_cache
        if c is not None and np.array_equal(c[0], self.step_index):
            return c[1]
        rows = self.rows()
        self._rows_cache = (self.step_index.copy(), rows)
        return rows

    def _sel(self, idx):
        return slice(None) if idx is None else np.atleast_1d(np.asarray(idx, np.intp))

    def vehicle_state(self):
        """Internal DOFs: displacement, velocity, acceleration, each (N, Nv, n_i)."""
        nB = self.nB
        return tuple(a[:, nB:].reshape(self.N, self.Nv, self.n_i) for a in (self.q, self.qd, self.qdd))

    def axle_state(self, idx=None):
        """Axle displacement and velocity ``v_a = G q_B + r`` of envs ``idx`` (default all), each (E, Na)."""
        G, Gd, _, r, rd, _, _ = self._current_rows(idx)
        e = self._sel(idx)
        qB, qBd = self.q[e, : self.nB], self.qd[e, : self.nB]
        return _mv(G, qB) + r, _mv(Gd, qB) + _mv(G, qBd) + rd

    def contact_forces(self, idx=None):
        """Wheel–rail contact forces [N] (downward on the rail) of envs ``idx``, (E, Na) (Eq. 21)."""
        G, Gd, Gdd, r, rd, rdd, _ = self._current_rows(idx)
        e = self._sel(idx)
        nB, Nv, na = self.nB, self.Nv, self.n_a
        E = G.shape[0]
        blk = {k: v[e] for k, v in self._blocks.items() if k in ("fa0", "Cia", "Caa", "Kia", "Kaa")}
        q, qd, qdd = self.q[e], self.qd[e], self.qdd[e]
        qB, qBd, qBdd = q[:, :nB], qd[:, :nB], qdd[:, :nB]
        va = (_mv(G, qB) + r).reshape(E, Nv, na)
        vad = (_mv(Gd, qB) + _mv(G, qBd) + rd).reshape(E, Nv, na)
        vadd = (_mv(Gdd, qB) + 2.0 * _mv(Gd, qBd) + _mv(G, qBdd) + rdd).reshape(E, Nv, na)
        vi, vid = q[:, nB:].reshape(E, Nv, -1), qd[:, nB:].reshape(E, Nv, -1)
        f = (blk["fa0"] - self.m_a * vadd - _mtv(blk["Cia"], vid) - _mv(blk["Caa"], vad)
             - _mtv(blk["Kia"], vi) - _mv(blk["Kaa"], va))
        return f.reshape(E, -1)

    def suspension_state(self, axle=None, idx=None):
        """Dynamic stroke ``Delta − Delta_s`` [m] and stroke rate [m/s] of envs ``idx``, each (E, Nv, n_e).

        ``axle``: their axle state ``(va, vad)`` if already known (e.g. from ``step(axle_out=)``)."""
        va, vad = self.axle_state(idx) if axle is None else axle
        e = self._sel(idx)
        Nv, ni, na, B = self.Nv, self.n_i, self.n_a, self.vehicle.B
        q, qd = self.q[e], self.qd[e]
        E = q.shape[0]
        vi, vid = q[:, self.nB:].reshape(E, Nv, ni), qd[:, self.nB:].reshape(E, Nv, ni)
        v = np.concatenate([vi, va.reshape(E, Nv, na)], axis=-1)
        vd = np.concatenate([vid, vad.reshape(E, Nv, na)], axis=-1)
        return v @ B.T - self.vehicle.delta_s, vd @ B.T
