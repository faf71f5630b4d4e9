"""The coupled train–track–bridge substructure solver (method.md §5).

Unknowns ``q = [q_b (mb); q_r (mr); v_i of vehicle 1; ...; v_i of vehicle Nv]``
(Eq. 28).  Axle displacements are condensed out by the time-dependent
compatibility ``v_a = G(t) q_B + r(x_a(t))`` (Eq. 26a, with the rail
irregularity ``r`` as an extension), which gives the time-dependent system (30)

    M(t) q'' + C(t) q' + K(t) q = f(t)

assembled block by block as in method.md §5 and integrated with Newmark's
constant-average-acceleration method.  :class:`CMSSolver` is steppable (reset,
step, read, change suspension settings); :func:`simulate` runs a whole passage.

Physics of :func:`simulate`
---------------------------
``physics="fast"`` (the default) integrates the passage with the compiled
:class:`~ttb_env.solver.batched.BatchedCMSSolver` (one env, one compiled call for all
steps; shapes tabulated by quintic Hermite interpolation, spacing chosen per track model
so that their relative error is <= :data:`FAST_SHAPE_TOL`): every output equals the
exact path's to ~1e-8 relative (tested <= 1e-6).  The post-processing (quasi-static
response, outputs along the bridge, ...) uses the exact :class:`CMSSolver` of the same
scenario.  Where the fast solver cannot reproduce the exact inputs (:func:`fast_physics_support`:
a callable irregularity other than a cubic spline, a precomputed profile whose spline does not
cover the axles' path, a track model other than :class:`TrackBridgeModel`, ...) the exact path
runs instead and the result says so (``physics``, ``physics_fallback``).  ``physics="exact"``
is the step-by-step :class:`CMSSolver` (analytic shapes, numpy).
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.linalg.lapack import dgesv

from ..params import Scenario
from ..physics.track import TrackBridgeModel
from ..physics.vehicles import build_vehicle
from .newmark import NewmarkCoefficients, initial_acceleration


# --------------------------------------------------------------------------- irregularity input


class _Zero:
    def __call__(self, x, nu=0):
        return np.zeros(np.shape(x))


class _Sampled:
    """Cubic-spline interpolant of a sampled profile ``(x [m], r [m])``; zero-slope extension."""

    def __init__(self, x, r):
        x, r = np.asarray(x, float), np.asarray(r, float)
        if x.ndim != 1 or x.shape != r.shape or x.size < 4 or not np.all(np.diff(x) > 0):
            raise ValueError(f"irregularity: sampled profile needs 1-D increasing x and r of equal length >= 4, "
                             f"got shapes {x.shape}, {r.shape}")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(r))):
            raise ValueError("irregularity: sampled profile contains non-finite values")
        self.spline = CubicSpline(x, r)
        self.lo, self.hi = x[0], x[-1]

    def __call__(self, x, nu=0):
        x = np.asarray(x, float)
        return np.where((x < self.lo) | (x > self.hi), 0.0 if nu else self.spline(np.clip(x, self.lo, self.hi)),
                        self.spline(np.clip(x, self.lo, self.hi), nu))


class _NumDiff:
    """Plain callable ``r(x)``: derivatives by central differences (step 1 mm)."""

    H = 1e-3

    def __init__(self, f):
        self.f = f

    def __call__(self, x, nu=0):
        x = np.asarray(x, float)
        f, h = self.f, self.H
        if nu == 0:
            return np.asarray(f(x), float) * np.ones_like(x)
        if nu == 1:
            return (np.asarray(f(x + h)) - np.asarray(f(x - h))) / (2 * h)
        return (np.asarray(f(x + h)) - 2 * np.asarray(f(x)) + np.asarray(f(x - h))) / (h * h)


def as_profile(irregularity):
    """Normalise the irregularity input to a callable ``r(x, nu)`` [m, m/m, 1/m].

    Accepts ``None`` (zero), a callable ``r(x, nu=0)`` (used as it is if it takes
    ``nu``), a plain callable ``r(x)`` (derivatives by central differences), or a
    sampled profile ``(x, r)`` (cubic spline).  ``r`` is positive downwards (a dip).
    """
    if irregularity is None:
        return _Zero()
    if isinstance(irregularity, tuple) and len(irregularity) == 2:
        return _Sampled(*irregularity)
    if callable(irregularity):
        try:
            np.asarray(irregularity(np.zeros(1), nu=1))
            return irregularity
        except TypeError:
            return _NumDiff(irregularity)
    raise ValueError(f"irregularity = {irregularity!r} is invalid: expected None, a callable r(x[, nu]) "
                     f"or a sampled profile (x, r)")


# --------------------------------------------------------------------------- solver


def block_diagonal(blocks) -> np.ndarray:
    """Block-diagonal matrix from a stack of equal blocks, shape (N, a, b) -> (N a, N b)."""
    blocks = np.asarray(blocks)
    N, a, b = blocks.shape
    out = np.zeros((N, a, N, b))
    j = np.arange(N)
    out[j, :, j, :] = blocks
    return out.reshape(N * a, N * b)


class CMSSolver:
    """Steppable substructure (component-mode synthesis) solver.

    Parameters
    ----------
    scenario : Scenario
        Bridge, track, train, speed and solver settings.
    irregularity : None, callable or (x, r), optional
        Vertical rail irregularity ``r(x)`` [m], positive downwards (see :func:`as_profile`).
    track_model : TrackBridgeModel, optional
        Reuse precomputed modal matrices (must match the scenario's bridge, track, ``mb``, ``mr``).
    irregularity_ramp : float, optional
        Fade-in time ``T`` [s] of the irregularity: ``r(x, t) = s(t) r(x)`` with
        ``s = sin²(pi t' / 2T)`` for ``t' = t − t_start < T``, 1 after (0 = none).  It
        avoids the jolt of a train that starts at full speed on an irregular track
        with its bodies at rest.

    Attributes
    ----------
    t : float
        Current time [s].
    q, qd, qdd : ndarray, shape (n,)
        Generalised coordinates and their rates at ``t``.
    k, c : ndarray, shape (Nv, n_e)
        Current suspension stiffness [N/m] and damping [N s/m] of every element of every vehicle.
    BETA, GAMMA : float
        Newmark constants (constant average acceleration).
    """

    BETA = 0.25
    GAMMA = 0.5
    CHUNK = 512  #: time steps of axle kinematics evaluated per vectorised batch

    def __init__(self, scenario: Scenario, irregularity=None, track_model: TrackBridgeModel | None = None,
                 irregularity_ramp: float = 0.0):
        self.scenario = sc = scenario
        sp = sc.solver
        if track_model is None:
            track_model = TrackBridgeModel(sc.bridge, sc.track, sp.mb, sp.mr, sp.n_quad)
        self.tb = track_model
        self._setup_train(irregularity, irregularity_ramp, self.tb.nB)
        self._build_train_blocks()
        self.reset()

    def _setup_train(self, irregularity, irregularity_ramp: float, nB: int) -> None:
        """Vehicle model, irregularity, Newmark constants, axle layout, window and nominal settings.

        Shared with the FE solver (``nB`` = its number of track unknowns).
        """
        sc = self.scenario
        sp = sc.solver
        self.vehicle = build_vehicle(sc.train.vehicle)
        self.profile = as_profile(irregularity)
        self._has_irr = irregularity is not None
        if not (np.isfinite(irregularity_ramp) and irregularity_ramp >= 0):
            raise ValueError(f"irregularity_ramp = {irregularity_ramp!r} is invalid: valid range is [0, inf) [s]")
        self.ramp = float(irregularity_ramp)
        self.speed = sc.speed
        self.dt = sp.dt
        self.coef = NewmarkCoefficients(sp.dt, self.BETA, self.GAMMA)
        self._a = self.coef.a
        veh, Nv = self.vehicle, sc.train.n_vehicles
        self.Nv, self.n_i, self.n_a = Nv, veh.n_i, veh.n_a
        self.nB = nB
        self.Ni, self.Na = Nv * veh.n_i, Nv * veh.n_a
        self.n = self.nB + self.Ni
        self.d = np.array(sc.train.axle_distances)  # (Na,)
        self.x0 = sc.x0
        self.window = sc.axle_window
        self.t_start = 0.0
        if sp.window == "bridge" and self.speed > 0 and self.x0 < 0:
            self.t_start = -self.x0 / self.speed  # Eq. (32): start when the first axle reaches x = 0
        self.k = np.tile(veh.k0, (Nv, 1))
        self.c = np.tile(veh.c0, (Nv, 1))
        self.f_el = np.zeros((Nv, veh.n_e))  # extra element forces [N], compression positive (bump stops)
        self._m_a = np.tile(veh.m_a, Nv)

    # ---------------------------------------------------------------- passage geometry

    @property
    def t_end(self) -> float:
        """Time at which the last axle leaves the window region [s] (``inf`` at rest)."""
        if self.speed == 0:
            return np.inf
        return (self.window[1] - self.x0 + self.d[-1]) / self.speed

    @property
    def n_steps_passage(self) -> int:
        """Number of steps from ``t_start`` to ``t_end``."""
        return int(np.ceil((self.t_end - self.t_start) / self.dt - 1e-9))

    def axle_positions(self, t) -> np.ndarray:
        """``x_jk(t) = x0 + v t − d_jk`` [m], shape ``np.shape(t) + (Na,)`` (Eq. 5)."""
        return self.x0 + self.speed * np.asarray(t, float)[..., None] - self.d

    def axle_rows(self, t):
        """Compatibility rows and irregularity under the axles at time(s) ``t``.

        Returns
        -------
        G, Gd, Gdd : ndarray, shape ``np.shape(t) + (Na, nB)``
            ``chi [psi^T, phi_r^T](x_a)`` and its first two time derivatives
            (``v d/dx``, ``v² d²/dx²``; the window is piecewise constant).
        r, rd, rdd : ndarray, shape ``np.shape(t) + (Na,)``
            Irregularity [m] and its time derivatives under each axle.
        """
        x = self.axle_positions(t)
        chi = ((x >= self.window[0]) & (x <= self.window[1]))[..., None]
        v = self.speed
        S0, S1, S2 = self.tb.shape_rail_derivatives(x, (0, 1, 2))
        G, Gd, Gdd = chi * S0, chi * v * S1, chi * v * v * S2
        return (G, Gd, Gdd) + self._axle_irregularity(x, t)

    def _axle_irregularity(self, x, t):
        """Irregularity [m] under axles at ``x`` [m] at times ``t`` and its time derivatives
        ``v r'``, ``v² r''`` (faded in over ``irregularity_ramp``); zeros on a flat track."""
        v = self.speed
        if self._has_irr:
            r, rd, rdd = self.profile(x, 0), v * self.profile(x, 1), v * v * self.profile(x, 2)
            if self.ramp > 0:
                r, rd, rdd = self._apply_ramp(np.asarray(t, float)[..., None], r, rd, rdd)
        else:
            r = rd = rdd = np.zeros(x.shape)
        return r, rd, rdd

    def dense_axle_rows(self, t):
        """``(G, Gd, Gdd, r, rd, rdd)`` as dense arrays (what :func:`contact_forces` takes)."""
        return self.axle_rows(t)[:6]

    def _apply_ramp(self, t, r, rd, rdd):
        """``s(t) r`` and its first two time derivatives (product rule), ``s = sin²(pi t' / 2T)``."""
        T = self.ramp
        tau = np.clip(t - self.t_start, 0.0, T)
        w = np.pi / (2.0 * T)
        inside = (t - self.t_start) < T
        s0 = np.sin(w * tau) ** 2
        s1 = np.where(inside, w * np.sin(2 * w * tau), 0.0)
        s2 = np.where(inside, 2 * w * w * np.cos(2 * w * tau), 0.0)
        return s0 * r, s0 * rd + s1 * r, s0 * rdd + 2 * s1 * rd + s2 * r

    # ---------------------------------------------------------------- suspension

    def _build_train_blocks(self):
        """Block-diagonal train matrices from the per-vehicle settings ``k``, ``c`` (vectorised)."""
        veh, ni, Nv = self.vehicle, self.n_i, self.Nv
        B = veh.B
        Ks = np.einsum("ei,je,ek->jik", B, self.k, B)  # (Nv, n_v, n_v): B^T diag(k_j) B
        Cs = np.einsum("ei,je,ek->jik", B, self.c, B)

        self.K_ii, self.K_ia, self.K_aa = (block_diagonal(Ks[:, :ni, :ni]), block_diagonal(Ks[:, :ni, ni:]),
                                           block_diagonal(Ks[:, ni:, ni:]))
        self.C_ii, self.C_ia, self.C_aa = (block_diagonal(Cs[:, :ni, :ni]), block_diagonal(Cs[:, :ni, ni:]),
                                           block_diagonal(Cs[:, ni:, ni:]))
        if not hasattr(self, "M_ii"):
            self.M_ii = block_diagonal(np.broadcast_to(veh.M_i, (Nv, ni, ni)))
        self._loads()
        self._prepare_kernel()

    def _loads(self):
        """The vehicles' load vectors ``f_i0``, ``f_a0``: gravity, the preload term of the settings ``k`` and the
        extra element forces ``f_el``, ``f_v = f_grav + B^T ((k − k0) Delta_s − f_el)`` per vehicle."""
        fs = np.stack([self.vehicle.loads(kj) for kj in self.k]) - self.f_el @ self.vehicle.B
        self.f_i0 = fs[:, :self.n_i].ravel()
        self.f_a0 = fs[:, self.n_i:].ravel()

    def _prepare_kernel(self):
        """Constant parts of Newmark's effective matrix ``A = K + a0 M + a1 C`` (re-formed on a settings change).

        ``A`` has the block form ``[[A0 + G^T H, G^T R], [R^T G + C_ia G', A_ii]]`` with
        ``A0 = K_B + a0 M_B + a1 C_B`` and ``A_ii`` constant.  Eliminating the vehicle DOFs
        leaves ``A0 + G^T W`` on the track coordinates: a rank-``Na`` update of a constant
        matrix, solved with the Woodbury identity.  ``A0`` itself is an arrow matrix (the
        rail–rail block is diagonal because the rail modes are orthogonal and ``kf``, ``cf``
        are uniform), so ``A0^{-1}`` costs ``O(mb mr)`` per column.
        """
        a0, a1 = self._a[:2]
        if not hasattr(self, "_arrow"):
            self._prepare_track_kernel()
        Aii = self.K_ii + a0 * self.M_ii + a1 * self.C_ii
        n_i = self.n_i
        blocks = Aii.reshape(self.Nv, n_i, self.Nv, n_i)[np.arange(self.Nv), :, np.arange(self.Nv), :]
        self._Aii_inv = block_diagonal(np.linalg.inv(blocks))
        Ma = np.diag(self._m_a)
        R = (self.K_ia + a1 * self.C_ia).T                        # (Na, Ni): axle rows of K + a1 C
        RAi = R @ self._Aii_inv
        self._R, self._RAi = R, RAi
        self._Wg = self.K_aa + a1 * self.C_aa + a0 * Ma - RAi @ R.T   # W = Wg G + Wgd G' + m_a G''
        self._Wgd = self.C_aa + 2.0 * a1 * Ma - RAi @ self.C_ia

    def _prepare_track_kernel(self):
        """Track part of the kernel (depends on dt only)."""
        a0, a1 = self._a[:2]
        tb, mb = self.tb, self.tb.mb
        A0 = tb.K_B + a0 * tb.M_B + a1 * tb.C_B
        d = np.diag(A0)[mb:].copy()
        off = A0[mb:, mb:] - np.diag(d)
        self._arrow = bool(np.abs(off).max() <= 1e-12 * np.abs(d).max())
        if self._arrow:
            self._d = d
            self._Abr, self._Arb = A0[:mb, mb:].copy(), A0[mb:, :mb].copy()
            self._Sb_inv = np.linalg.inv(A0[:mb, :mb] - self._Abr @ (self._Arb / d[:, None]))
        else:
            self._A0_inv = np.linalg.inv(A0)
        self._massive = bool(np.any(self._m_a))
        self._eye_a = np.eye(self.Na)
        self._arrow_mc = False
        if self._arrow:  # M_B u + C_B w with the diagonal rail-rail blocks (I and N_r)
            self._Mb, self._Mbr = tb.M_B[:mb, :mb], tb.M_B[:mb, mb:]
            self._Cb, self._Cbr = tb.C_B[:mb, :mb], tb.C_B[:mb, mb:]
            self._Cr_diag = np.diag(tb.C_B)[mb:].copy()
            self._arrow_mc = np.abs(tb.C_B[mb:, mb:] - np.diag(self._Cr_diag)).max() <= \
                1e-12 * max(np.abs(self._Cr_diag).max(), 1e-300) and np.allclose(tb.M_B[mb:, mb:], np.eye(self.tb.mr))

    def _MC_B(self, uB, wB):
        """``M_B uB + C_B wB`` in ``O(mb mr)`` using the arrow structure."""
        if not self._arrow_mc:
            return self.tb.M_B @ uB + self.tb.C_B @ wB
        mb = self.tb.mb
        ub, ur, wb, wr = uB[:mb], uB[mb:], wB[:mb], wB[mb:]
        top = self._Mb @ ub + self._Mbr @ ur + self._Cb @ wb + self._Cbr @ wr
        bot = ub @ self._Mbr + ur + wb @ self._Cbr + self._Cr_diag * wr
        return np.concatenate([top, bot])

    def _A0_solve(self, Y):
        """``A0^{-1} Y`` for ``Y`` of shape (..., nB, m) or (nB,)."""
        if not self._arrow:
            return self._A0_inv @ Y
        mb = self.tb.mb
        d = self._d if Y.ndim == 1 else self._d[:, None]
        yb, yr = Y[..., :mb, :] if Y.ndim > 1 else Y[:mb], Y[..., mb:, :] if Y.ndim > 1 else Y[mb:]
        xb = self._Sb_inv @ (yb - self._Abr @ (yr / d))
        xr = (yr - self._Arb @ xb) / d
        return np.concatenate([xb, xr], axis=-2 if Y.ndim > 1 else 0)

    def set_suspension(self, k=None, c=None):
        """Change suspension stiffness ``k`` [N/m] and/or damping ``c`` [N s/m].

        Each is broadcast to shape ``(Nv, n_e)`` (element order: ``vehicle.element_names``).
        The static preload stays carried (method.md §6).  Takes effect from the next step.
        """
        for name, val in (("k", k), ("c", c)):
            if val is None:
                continue
            arr = np.broadcast_to(np.asarray(val, float), (self.Nv, self.vehicle.n_e)).copy()
            if not np.all(np.isfinite(arr)) or np.any(arr < 0) or (name == "k" and np.any(arr <= 0)):
                raise ValueError(f"set_suspension: {name} = {val!r} is invalid: valid range is "
                                 f"{'(0' if name == 'k' else '[0'}, inf) [{'N/m' if name == 'k' else 'N s/m'}]")
            setattr(self, name, arr)
        self._build_train_blocks()

    def set_element_forces(self, f_el):
        """Extra element forces [N] (compression positive, e.g. bump stops), shape (Nv, n_e): the load
        ``-B^T f_el`` of each vehicle.  Takes effect from the next step."""
        f = np.broadcast_to(np.asarray(f_el, float), (self.Nv, self.vehicle.n_e))
        if not np.all(np.isfinite(f)):
            raise ValueError(f"set_element_forces: f_el = {f_el!r} is invalid: valid values are finite [N]")
        self.f_el = f.copy()
        self._loads()

    # ---------------------------------------------------------------- system matrices

    def system(self, rows):
        """Assemble ``M, C, K, f`` of Eq. (30) from the axle rows (see :meth:`axle_rows`).

        Parameters
        ----------
        rows : tuple (G, Gd, Gdd, r, rd, rdd) at one time

        Returns
        -------
        M, C, K : ndarray (n, n); f : ndarray (n,)
        """
        G, Gd, Gdd, r, rd, rdd = rows[:6]
        tb, nB = self.tb, self.nB
        ma = self._m_a[:, None]
        M = np.empty((self.n, self.n))
        C = np.empty_like(M)
        K = np.empty_like(M)
        Gt = G.T
        M[:nB, :nB] = tb.M_B + Gt @ (ma * G)
        M[:nB, nB:] = 0.0
        M[nB:, :nB] = 0.0
        M[nB:, nB:] = self.M_ii
        C[:nB, :nB] = tb.C_B + Gt @ (self.C_aa @ G + 2.0 * ma * Gd)
        C[:nB, nB:] = Gt @ self.C_ia.T
        C[nB:, :nB] = self.C_ia @ G
        C[nB:, nB:] = self.C_ii
        K[:nB, :nB] = tb.K_B + Gt @ (self.K_aa @ G + self.C_aa @ Gd + ma * Gdd)
        K[:nB, nB:] = Gt @ self.K_ia.T
        K[nB:, :nB] = self.K_ia @ G + self.C_ia @ Gd
        K[nB:, nB:] = self.K_ii
        f = np.empty(self.n)
        f[:nB] = Gt @ (self.f_a0 - self.K_aa @ r - self.C_aa @ rd - self._m_a * rdd)
        f[nB:] = self.f_i0 - self.K_ia @ r - self.C_ia @ rd
        return M, C, K, f

    def static_system(self, G, r):
        """Quasi-static stiffness and load for axle rows ``G`` (Na, nB) and irregularity ``r`` (Na,)."""
        tb, nB = self.tb, self.nB
        K = np.empty((self.n, self.n))
        K[:nB, :nB] = tb.K_B + G.T @ self.K_aa @ G
        K[:nB, nB:] = G.T @ self.K_ia.T
        K[nB:, :nB] = self.K_ia @ G
        K[nB:, nB:] = self.K_ii
        f = np.concatenate([G.T @ (self.f_a0 - self.K_aa @ r), self.f_i0 - self.K_ia @ r])
        return K, f

    def static_state(self, t=None) -> np.ndarray:
        """Static equilibrium ``q`` of the coupled system with the train where it is at ``t``, shape (n,)."""
        t = self.t if t is None else t
        G, _, _, r, _, _ = self.axle_rows(t)
        K, f = self.static_system(G, r)
        return np.linalg.solve(K, f)

    # ---------------------------------------------------------------- stepping

    def reset(self):
        """Back to the initial state at ``t_start`` (suspension settings are kept)."""
        self.step_index = 0
        self.t = self.t_start
        self._cache_start = None
        n, nB = self.n, self.nB
        if self.scenario.solver.initial == "static":
            self.q = self.static_state(self.t_start)
        else:
            self.q = np.zeros(n)
            # vehicles in static equilibrium on rigid support (axles at the irregularity under them;
            # r is the third last of the axle rows, for this solver and the FE solver alike)
            r = self.axle_rows(self.t_start)[-3]
            self.q[nB:] = np.linalg.solve(self.K_ii, self.f_i0 - self.K_ia @ r)
        self.qd = np.zeros(n)
        self.qdd = self._initial_acceleration()

    def _initial_acceleration(self):
        """``q''`` from Eq. (30) at the current step (the start, after a reset), given ``q`` and ``q'``."""
        M, C, K, f = self.system(self._rows(self.step_index)[:6])
        return initial_acceleration(M, C, K, f, self.q, self.qd)

    def _rows(self, k: int):
        """Axle rows at step index ``k`` (``t = t_start + k dt``), from a vectorised cache."""
        c0 = self._cache_start
        if c0 is None or not (c0 <= k < c0 + self.CHUNK):
            self._cache = self._chunk(self.t_start + self.dt * np.arange(k, k + self.CHUNK))
            self._cache_start = c0 = k
        i = k - c0
        return tuple(a[i] for a in self._cache)

    def _chunk(self, ts):
        """What the kernel needs at times ``ts``: the axle rows plus ``Z = A0^{-1} G^T`` (chunk, nB, Na)."""
        rows = self.axle_rows(ts)
        return rows + (self._A0_solve(np.swapaxes(rows[0], -1, -2)),)

    def step(self, n_steps: int = 1):
        """Advance ``n_steps`` Newmark steps of ``dt``; returns ``self``."""
        for _ in range(int(n_steps)):
            k = self.step_index + 1
            self.q, self.qd, self.qdd = self._kernel(self._rows(k), self.q, self.qd, self.qdd)
            self.step_index = k
            self.t = self.t_start + k * self.dt
        return self

    def _kernel(self, rows, q, qd, qdd):
        """One Newmark step, exploiting the block structure of Eq. (30) (see :meth:`_prepare_kernel`).

        Same result as ``newmark_step(*self.system(rows), ...)`` to round-off (tested).
        """
        G, Gd, Gdd, r, rd, rdd, Z = rows
        a0, a1, a2, a3, a4, a5 = self._a
        nB = self.nB
        u = a0 * q + a2 * qd + a3 * qdd
        w = a1 * q + a4 * qd + a5 * qdd
        uB, wB, wi = u[:nB], w[:nB], w[nB:]
        Gw = G @ wB
        za = self.f_a0 + self.C_aa @ Gw + self.C_ia.T @ wi  # axle-row forces, mapped by G^T
        bi = self.f_i0 + self.M_ii @ u[nB:] + self.C_ii @ wi + self.C_ia @ Gw
        if self._massive:
            za += self._m_a * (G @ uB + 2.0 * (Gd @ wB) - rdd)
        if self._has_irr:
            za -= self.K_aa @ r + self.C_aa @ rd
            bi -= self.K_ia @ r + self.C_ia @ rd
        # eliminate the vehicle DOFs, then Woodbury on A0 + G^T W
        yi = self._Aii_inv @ bi
        bB = self._MC_B(uB, wB) + G.T @ (za - self._RAi @ bi)
        W = self._Wg @ G + self._Wgd @ Gd
        if self._massive:
            W += self._m_a[:, None] * Gdd
        y0 = self._A0_solve(bB)
        small = self._eye_a + W @ Z
        _, _, corr, info = dgesv(small, W @ y0)
        if info != 0:
            raise np.linalg.LinAlgError(f"singular Woodbury capacitance matrix at t = {self.t + self.dt:.6g} s")
        xB = y0 - Z @ corr
        xi = yi - self._Aii_inv @ (self._R.T @ (G @ xB) + self.C_ia @ (Gd @ xB))
        q1 = np.concatenate([xB, xi])
        if not np.isfinite(q1.sum()):
            raise FloatingPointError(f"non-finite state at t = {self.t + self.dt:.6g} s")
        qdd1 = a0 * (q1 - q) - a2 * qd - a3 * qdd
        qd1 = qd + self.dt * ((1.0 - self.GAMMA) * qdd + self.GAMMA * qdd1)
        return q1, qd1, qdd1

    def advance(self, duration: float):
        """Advance by ``duration`` [s] (rounded to whole steps, at least one); returns ``self``."""
        return self.step(max(1, int(round(duration / self.dt))))

    # ---------------------------------------------------------------- outputs at the current state

    @property
    def q_B(self):
        return self.q[: self.nB]

    def bridge_displacement(self, x) -> np.ndarray:
        """Bridge deflection ``u_b(x)`` [m], shape of ``x``."""
        return self.tb.shape_bridge(x) @ self.q_B

    def bridge_acceleration(self, x) -> np.ndarray:
        """Bridge deck acceleration [m/s²] at ``x``."""
        return self.tb.shape_bridge(x) @ self.qdd[: self.nB]

    def bridge_moment(self, x) -> np.ndarray:
        """Bridge bending moment ``−E_b I_b u_b''`` [N m] at ``x`` (sagging positive)."""
        return self.tb.shape_moment(x) @ self.q_B

    def rail_displacement(self, x) -> np.ndarray:
        """Rail deflection ``u_r(x)`` [m] (Eq. 9)."""
        return self.tb.shape_rail(x) @ self.q_B

    def rail_relative_displacement(self, x) -> np.ndarray:
        """Rail deflection relative to the bridge ``u_r − u_b`` [m] (Eq. 10)."""
        return (self.tb.shape_rail(x) - self.tb.shape_bridge(x)) @ self.q_B

    def vehicle_state(self):
        """Internal DOFs: displacement, velocity, acceleration, each shape (Nv, n_i) [m, rad, ...]."""
        nB = self.nB
        return tuple(a[nB:].reshape(self.Nv, self.n_i) for a in (self.q, self.qd, self.qdd))

    def contact_forces(self) -> np.ndarray:
        """Wheel–rail contact forces [N], downward on the rail, shape (Na,)."""
        return contact_forces(self, self._rows(self.step_index)[:6], self.q, self.qd, self.qdd)

    def axle_state(self):
        """Axle displacement [m] and velocity [m/s], ``v_a = G q_B + r``, each shape (Na,)."""
        G, Gd, _, r, rd, _, _ = self._rows(self.step_index)
        qB, qBd = self.q[: self.nB], self.qd[: self.nB]
        return G @ qB + r, Gd @ qB + G @ qBd + rd

    def suspension_state(self):
        """Dynamic stroke ``Delta − Delta_s`` [m] and stroke rate [m/s] of every element, each shape (Nv, n_e).

        Positive = compression beyond the static compression.
        """
        va, vad = self.axle_state()
        n_i, n_a, B = self.n_i, self.n_a, self.vehicle.B
        vi, vid = self.q[self.nB:].reshape(self.Nv, n_i), self.qd[self.nB:].reshape(self.Nv, n_i)
        v = np.concatenate([vi, va.reshape(self.Nv, n_a)], axis=1)
        vd = np.concatenate([vid, vad.reshape(self.Nv, n_a)], axis=1)
        return v @ B.T - self.vehicle.delta_s, vd @ B.T


def contact_forces(s: CMSSolver, rows, q, qd, qdd):
    """Axle-row equilibrium (21): ``f_r = f_a − m_a v_a'' − (C_ai v_i' + C_aa v_a' + K_ai v_i + K_aa v_a)``.

    Broadcasts over leading time axes: ``rows`` arrays ``(..., Na, nB)``, states ``(..., n)``.
    """
    G, Gd, Gdd, r, rd, rdd = rows
    nB = s.nB
    qB, qBd, qBdd = q[..., :nB, None], qd[..., :nB, None], qdd[..., :nB, None]
    va = (G @ qB)[..., 0] + r
    vad = (Gd @ qB + G @ qBd)[..., 0] + rd
    vadd = (Gdd @ qB + 2 * Gd @ qBd + G @ qBdd)[..., 0] + rdd
    vi, vid = q[..., nB:], qd[..., nB:]
    return (s.f_a0 - s._m_a * vadd - vid @ s.C_ia - vad @ s.C_aa.T - vi @ s.K_ia - va @ s.K_aa.T)


# --------------------------------------------------------------------------- whole passage


@dataclass
class SimulationResult:
    """Time histories of a passage (SI units).

    Attributes
    ----------
    t : ndarray (nt,)
        Time [s].
    q, qd, qdd : ndarray (nt, n)
        Generalised coordinates and rates.
    q_static : ndarray (nt, n)
        Quasi-static response with the train at the same positions.
    wall_time_s : float
        Time spent integrating [s] (static solve excluded).
    physics : str
        Which physics integrated the passage: ``"fast"`` (compiled, tabulated shapes) or ``"exact"``.
    physics_fallback : str or None
        Why the exact physics ran although the fast one was asked for (None otherwise).
    contact_history : ndarray (nt, Na) or None
        Contact forces [N] computed while integrating (the fast physics); None: computed on demand.
    """

    solver: CMSSolver
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    q_static: np.ndarray
    wall_time_s: float
    physics: str = "exact"
    physics_fallback: str | None = None
    contact_history: np.ndarray | None = None

    @property
    def nB(self):
        return self.solver.nB

    def bridge_displacement(self, x, static=False):
        """``u_b(x, t)`` [m], shape (nt,) for scalar ``x``."""
        q = self.q_static if static else self.q
        return q[:, : self.nB] @ self.solver.tb.shape_bridge(x)

    def bridge_moment(self, x, static=False):
        """``M_b(x, t)`` [N m], sagging positive."""
        tb, nB = self.solver.tb, self.nB
        if hasattr(tb, "moment_rows"):  # e.g. the FE model's equilibrium recovery, which needs qd and qdd
            Rq, Rqd, Rqdd = tb.moment_rows(x)
            if static:
                return self.q_static[:, :nB] @ Rq
            return self.q[:, :nB] @ Rq + self.qd[:, :nB] @ Rqd + self.qdd[:, :nB] @ Rqdd
        q = self.q_static if static else self.q
        return q[:, :nB] @ tb.shape_moment(x)

    def bridge_acceleration(self, x):
        """Deck acceleration [m/s²] at ``x``."""
        return self.qdd[:, : self.nB] @ self.solver.tb.shape_bridge(x)

    def rail_displacement(self, x, static=False):
        q = self.q_static if static else self.q
        return q[:, : self.nB] @ self.solver.tb.shape_rail(x)

    def rail_relative_displacement(self, x):
        tb = self.solver.tb
        return self.q[:, : self.nB] @ (tb.shape_rail(x) - tb.shape_bridge(x))

    def vehicle(self, kind="d"):
        """Internal vehicle DOFs, shape (nt, Nv, n_i); ``kind`` in ``d`` (disp.), ``v`` (vel.), ``a`` (acc.)."""
        s = self.solver
        arr = {"d": self.q, "v": self.qd, "a": self.qdd}[kind]
        return arr[:, s.nB:].reshape(len(self.t), s.Nv, s.n_i)

    def body_acceleration(self, vehicle=0, body=0, ahead=0.0):
        """Vertical acceleration [m/s²] of a point ``ahead`` [m] of a body's centre (body 0 = car body)."""
        row = self.solver.vehicle.body_point_row(body, ahead)
        return self.vehicle("a")[:, vehicle, :] @ row

    def body_displacement(self, vehicle=0, body=0, ahead=0.0):
        """Vertical displacement [m] of a point of a body, measured from the undeformed geometry."""
        row = self.solver.vehicle.body_point_row(body, ahead)
        return self.vehicle("d")[:, vehicle, :] @ row

    def contact_forces(self, chunk: int | None = None):
        """Wheel–rail contact forces [N] (downward on the rail), shape (nt, Na).

        Evaluated in chunks of time steps (the dense axle rows are ``(chunk, Na, nB)``), unless the
        integration recorded them (:attr:`contact_history`, the fast physics).
        """
        if self.contact_history is not None:
            return self.contact_history.copy()
        s = self.solver
        chunk = chunk or max(1, int(2e6 // (s.Na * s.nB)))
        out = np.empty((len(self.t), s.Na))
        for a in range(0, len(self.t), chunk):
            sl = slice(a, a + chunk)
            out[sl] = contact_forces(s, s.dense_axle_rows(self.t[sl]), self.q[sl], self.qd[sl], self.qdd[sl])
        return out

    def dmf(self, x=None):
        """Dynamic magnification factors (33) of bridge displacement and moment at ``x`` (default mid-span)."""
        x = 0.5 * self.solver.scenario.bridge.lb if x is None else x
        du = np.abs(self.bridge_displacement(x)).max() / np.abs(self.bridge_displacement(x, True)).max()
        dm = np.abs(self.bridge_moment(x)).max() / np.abs(self.bridge_moment(x, True)).max()
        return du, dm

    def summary(self) -> dict:
        """The scalar outputs of ``ttb simulate`` (SI units)."""
        s = self.solver
        xm = 0.5 * s.scenario.bridge.lb
        du, dm = self.dmf(xm)
        body = self.body_acceleration(0, 0, 0.0)
        return {
            "speed": s.speed,
            "dt": s.dt,
            "dofs": s.n,
            "mb": s.tb.mb,
            "mr": s.tb.mr,
            "n_steps": len(self.t) - 1,
            "bridge_midspan_displacement_max": float(np.abs(self.bridge_displacement(xm)).max()),
            "bridge_midspan_moment_max": float(np.abs(self.bridge_moment(xm)).max()),
            "bridge_midspan_acceleration_max": float(np.abs(self.bridge_acceleration(xm)).max()),
            "rail_midspan_displacement_max": float(np.abs(self.rail_displacement(xm)).max()),
            "rail_relative_midspan_displacement_max": float(np.abs(self.rail_relative_displacement(xm)).max()),
            "first_car_body_acceleration_max": float(np.abs(body).max()),
            "static_bridge_midspan_displacement_max": float(np.abs(self.bridge_displacement(xm, True)).max()),
            "static_bridge_midspan_moment_max": float(np.abs(self.bridge_moment(xm, True)).max()),
            "dmf_displacement": float(du),
            "dmf_moment": float(dm),
            "min_contact_force": float(self.contact_forces().min()),
            "wall_time_s": self.wall_time_s,
        }


def static_response(solver: CMSSolver, t, chunk: int | None = None) -> np.ndarray:
    """Quasi-static ``q`` with the train at its positions at times ``t`` (batched solves), shape (nt, n)."""
    t = np.asarray(t, float)
    chunk = chunk or max(1, min(2048, int(2e7 // solver.n**2)))  # at most ~160 MB of stacked matrices
    out = np.empty((t.size, solver.n))
    batched = type(solver).static_system is CMSSolver.static_system  # (the FE solver has its own)
    for a in range(0, t.size, chunk):
        tt = t[a: a + chunk]
        G, _, _, r, _, _ = solver.axle_rows(tt)
        if batched:
            Ks, fs = _static_systems(solver, G, r)
        else:
            Ks, fs = (np.array(v) for v in zip(*(solver.static_system(G[i], r[i]) for i in range(len(tt)))))
        out[a: a + chunk] = np.linalg.solve(Ks, fs[..., None])[..., 0]
    return out


def _static_systems(s: CMSSolver, G, r):
    """:meth:`CMSSolver.static_system` for a stack of axle rows ``G`` (nt, Na, nB) and ``r`` (nt, Na) at once:
    ``K`` (nt, n, n), ``f`` (nt, n) (the same products, batched)."""
    nB, nt = s.nB, G.shape[0]
    Gt = np.swapaxes(G, -1, -2)
    K = np.empty((nt, s.n, s.n))
    K[:, :nB, :nB] = s.tb.K_B + Gt @ (s.K_aa @ G)
    K[:, :nB, nB:] = Gt @ s.K_ia.T
    K[:, nB:, :nB] = s.K_ia @ G
    K[:, nB:, nB:] = s.K_ii
    f = np.concatenate([(Gt @ (s.f_a0 - r @ s.K_aa.T)[..., None])[..., 0], s.f_i0 - r @ s.K_ia.T], axis=-1)
    return K, f


def passage_steps(s, duration: float | None = None) -> int:
    """Steps of solver ``s`` over its passage (until the last axle leaves the window) or over ``duration`` [s]."""
    if duration is None:
        if s.speed == 0:
            raise ValueError("duration = None is invalid at speed 0: give a duration > 0 [s]")
        return s.n_steps_passage
    if not np.isfinite(duration) or duration <= 0:
        raise ValueError(f"duration = {duration!r} is invalid: valid range is (0, inf) [s]")
    return int(np.ceil(duration / s.dt - 1e-9))


def run_passage(s, duration: float | None = None):
    """Step solver ``s`` from its initial state over the passage (or ``duration`` [s]), recording every step.

    Returns ``t`` (nt,), ``q, qd, qdd`` (nt, n) and the integration wall time [s].
    """
    n = passage_steps(s, duration)
    Q, Qd, Qdd = (np.empty((n + 1, s.n)) for _ in range(3))
    Q[0], Qd[0], Qdd[0] = s.q, s.qd, s.qdd
    t0 = _time.perf_counter()
    for k in range(1, n + 1):
        s.step()
        Q[k], Qd[k], Qdd[k] = s.q, s.qd, s.qdd
    wall = _time.perf_counter() - t0
    return s.t_start + s.dt * np.arange(n + 1), Q, Qd, Qdd, wall


# --------------------------------------------------------------------------- the fast physics


PHYSICS = ("fast", "exact")  #: the physics of :func:`simulate` (module docstring)
#: largest relative interpolation error of the tabulated shapes ``S, S', S''`` of the fast physics
#: (the results then differ from the exact path's by ~10x that)
FAST_SHAPE_TOL = 1e-8
_FAST_DX = (0.1, 0.05, 0.025, 0.0125, 0.00625)  #: candidate table spacings [m], coarsest first


def fast_shape_dx(tb) -> float | None:
    """Spacing [m] of the shape table of the fast physics for track model ``tb``: the coarsest of
    ``0.1 / 2^p`` m whose measured interpolation error (``ShapeTable.max_error``, 2000 points, the
    worst of ``S, S', S''``) is <= :data:`FAST_SHAPE_TOL`; None if even the finest is not.

    The a-priori start is the quintic Hermite bound, ``~(h k)^6`` with the shortest wavelength of the
    rail modes ``k ~ mr pi / (lb + 2 l0)``; the result is cached on ``tb``."""
    cache = tb.__dict__.setdefault("_fast_shape_dx", {})
    if FAST_SHAPE_TOL in cache:
        return cache[FAST_SHAPE_TOL]
    from .batched import ShapeTable

    # measured (paper track, lb + 2 l0 = 100 m): error 2e-9 at h mr / length = 0.05 (mr = 128, 256); the
    # error falls as h^6, so the search starts one halving coarser than that rule and refines
    guess = 0.13 * (tb.lb + 2.0 * tb.l0) / max(tb.mr, 1)
    out = None
    for dx in [d for d in _FAST_DX if d <= guess] or _FAST_DX[-1:]:
        if ShapeTable.for_model(tb, dx).max_error(2000).max() <= FAST_SHAPE_TOL:
            out = dx
            break
    cache[FAST_SHAPE_TOL] = out
    return out


def _kernel_interval(xb, x):
    """Interval of positions ``x`` in breakpoints ``xb`` as the compiled kernel finds it (a uniform-grid guess
    and at most three one-interval corrections: ``step_kernels._nb_irr_axle``)."""
    m = len(xb) - 1
    step = (xb[-1] - xb[0]) / m
    j = np.clip(np.floor((x - xb[0]) / step), 0, m - 1).astype(np.intp)
    for _ in range(3):
        j = np.where((x < xb[j]) & (j > 0), j - 1, np.where((x >= xb[j + 1]) & (j < m - 1), j + 1, j))
    return j


def _spline_located(pp, x) -> bool:
    """Whether the kernel finds scipy's interval (``xb[j] <= x < xb[j+1]``, ends extended) at every ``x``."""
    xb = pp.x
    m = len(xb) - 1
    true = np.clip(np.searchsorted(xb, x, side="right") - 1, 0, m - 1)
    return bool(np.array_equal(_kernel_interval(xb, x), true))


def _fast_irregularity(irregularity, x):
    """The irregularity input as the batched solver's spline table takes it, giving the exact path's
    ``r, r', r''`` at the axle positions ``x`` [m] to round-off: ``(profile, edges, None)`` with the positions
    [m] where ``r'`` jumps (the ends of a sampled profile), or ``(None, (), reason)``."""
    from scipy.interpolate import PPoly

    edges = ()
    if irregularity is None:
        return None, edges, None
    spl = getattr(irregularity, "_spline", None)
    if hasattr(irregularity, "precomputed_range") and not isinstance(irregularity, PPoly):
        # an IrregularityProfile: the exact path uses its spline inside the grid, the exact sum outside
        rng = irregularity.precomputed_range
        if rng is None or not isinstance(spl, PPoly):
            return None, edges, ("the irregularity profile is not precomputed: the exact path sums its components, "
                                 "the fast solver would spline them (an approximation)")
        if x.min() < rng[0] or x.max() > rng[1]:
            return None, edges, (f"the irregularity profile's spline covers [{rng[0]:g}, {rng[1]:g}] m but the axles "
                                 f"visit [{x.min():g}, {x.max():g}] m: outside it the exact path sums the components")
        pp = spl
    elif isinstance(irregularity, PPoly):
        pp = irregularity
        if pp.extrapolate is not True:
            return None, edges, (f"the irregularity spline extrapolates as {pp.extrapolate!r}, the fast solver only "
                                 f"as True")
    elif isinstance(irregularity, tuple) and len(irregularity) == 2:
        sampled = _Sampled(*irregularity)  # (validates; zero-slope extension outside the samples)
        cs, lo, hi = sampled.spline, sampled.lo, sampled.hi
        h = (hi - lo) / (len(cs.x) - 1)  # pads of the mean spacing keep the kernel's interval guess uniform
        n_lo = int(np.ceil(max(0.0, lo - x.min()) / h)) + 1
        n_hi = int(np.ceil(max(0.0, x.max() - hi) / h)) + 1
        if n_lo + n_hi > 10_000_000:
            return None, edges, "the axles run too far beyond the sampled irregularity for the fast solver's table"
        xb = np.concatenate([lo - h * np.arange(n_lo, 0, -1), cs.x, hi + h * np.arange(1, n_hi + 1)])
        c = np.zeros((4, len(xb) - 1))
        c[3, :n_lo] = float(cs(lo))
        c[:, n_lo:n_lo + cs.c.shape[1]] = cs.c
        c[3, n_lo + cs.c.shape[1]:] = float(cs(hi))
        pp = PPoly(c, xb)
        # at x = hi the exact path takes the spline's end slope, the padded table the flat extension: steps with
        # an axle there (to round-off) are done by the exact path (run_passage_fast), as are those at x = lo
        edges = (lo, hi)
    else:
        return None, edges, ("the irregularity is a callable: the exact path evaluates it as it is, the fast solver "
                             "would sample and spline it (give a cubic spline, a sampled (x, r) or a precomputed "
                             "profile)")
    if pp.c.ndim != 2 or pp.c.shape[0] > 4 or pp.c.dtype != np.float64:
        return None, (), f"the irregularity spline has coefficients of shape {pp.c.shape}: the fast solver takes cubics"
    if pp.c.shape[0] < 4:
        pp = PPoly(np.vstack([np.zeros((4 - pp.c.shape[0], pp.c.shape[1])), pp.c]), pp.x)
    if not _spline_located(pp, x.ravel()):
        return None, (), "the irregularity spline's breakpoints are too uneven for the fast solver's interval search"
    return pp, edges, None


EDGE_TOL = 1e-9  #: an axle this close [m] to a jump of the rows (a window edge) takes its step by the exact path
MAX_EXACT_STEPS = 1000  #: more such steps than this: the whole passage by the exact path


def fast_physics_support(s: CMSSolver, irregularity=None, duration: float | None = None):
    """Whether the fast physics reproduces the exact path of solver ``s`` (built from the same inputs) over
    the passage (or ``duration`` [s]).  Returns the inputs of :func:`run_passage_fast`, ``(profile, shape_dx,
    exact_steps, None)``, or ``(None, None, None, reason)``.

    ``exact_steps``: the steps ``k`` whose axle rows jump within round-off of an axle position: an axle
    within :data:`EDGE_TOL` of a window edge, of a clamped rail end (``S''`` jumps) or of the end of a sampled
    irregularity (``r'`` jumps) at ``t_k``.  Whether it is in or out there is decided by the last bit of
    ``x0 + v t - d``, which the compiled kernel (fused multiply-adds) and numpy may round differently.
    """
    from ..physics.track import TrackBridgeModel

    none = (None, None, None)
    if type(s) is not CMSSolver:
        return none + (f"the solver is a {type(s).__name__}, not the substructure CMSSolver",)
    if not isinstance(s.tb, TrackBridgeModel):
        return none + (f"the track model is a {type(s.tb).__name__}: the fast solver tabulates the closed-form "
                       f"shapes of a TrackBridgeModel",)
    dx = fast_shape_dx(s.tb)
    if dx is None:
        return none + (f"no shape table spacing down to {_FAST_DX[-1]} m reaches the relative error "
                       f"{FAST_SHAPE_TOL:g} for mb = {s.tb.mb}, mr = {s.tb.mr}",)
    n = passage_steps(s, duration)
    x = s.axle_positions(s.t_start + s.dt * np.arange(n + 1))
    prof, irr_edges, why = _fast_irregularity(irregularity, x)
    if why is not None:
        return none + (why,)
    edges = np.array(sorted({*s.window, -s.tb.l0, s.tb.lb + s.tb.l0, *irr_edges}))
    near = (np.abs(x[..., None] - edges) <= EDGE_TOL * np.maximum(1.0, np.abs(edges))).any(axis=(1, 2))
    steps = np.flatnonzero(near[1:]) + 1
    if steps.size > MAX_EXACT_STEPS:
        return none + (f"{steps.size} steps have an axle on a window edge (to {EDGE_TOL:g} m), more than "
                       f"{MAX_EXACT_STEPS}: the fast solver would do them one by one",)
    return prof, dx, steps, None


def run_passage_fast(s: CMSSolver, profile, shape_dx: float, exact_steps=(), duration: float | None = None):
    """:func:`run_passage` of solver ``s`` (at its initial state) with the compiled batched solver (one env;
    one compiled call for all the steps between two of ``exact_steps``, which the exact ``s`` takes; the
    inputs from :func:`fast_physics_support`).

    Returns ``t`` (nt,), ``q, qd, qdd`` (nt, n), the contact forces (nt, Na) [N] and the wall time [s] of the
    integration.  ``qd`` is rebuilt from ``qdd`` by Newmark's update ``qd_{k+1} = qd_k + dt (qdd_k +
    qdd_{k+1}) / 2`` (the kernel's).  ``s`` is left at the final state, as by :func:`run_passage`.
    """
    from .batched import BatchedCMSSolver

    n = passage_steps(s, duration)
    b = BatchedCMSSolver(s.scenario, 1, track_model=s.tb, irregularity_ramp=s.ramp, shape_dx=shape_dx)
    if profile is not None:
        b.reset(irregularity=profile)
    if b.t_start[0] != s.t_start:
        raise RuntimeError(f"fast physics: start time {b.t_start[0]} s differs from the exact path's {s.t_start} s")
    Q, Qd, Qdd = (np.empty((n + 1, s.n)) for _ in range(3))
    F = np.empty((n + 1, s.Na))
    Q[0], Qd[0], Qdd[0] = s.q, s.qd, s.qdd
    F[0] = s.contact_forces()
    c1, c2 = s.dt * (1.0 - s.GAMMA), s.dt * s.GAMMA
    s.CHUNK = 2  # (the exact steps read the rows of one step and the next, not of 512)
    t0 = _time.perf_counter()
    k = 0
    for stop in [int(e) for e in exact_steps if 0 < e <= n] + [n + 1]:
        if stop - 1 > k:  # fast steps k+1 .. stop-1, from the state at k
            b.q[0], b.qd[0], b.qdd[0], b.step_index[0] = Q[k], Qd[k], Qdd[k], k
            sl = slice(k + 1, stop)
            b.step(stop - 1 - k, contact_out=F[sl, None, :], q_out=Q[sl, None, :], qdd_out=Qdd[sl, None, :])
            inc = np.empty((stop - k, s.n))
            inc[0] = Qd[k]
            np.multiply(Qdd[k:stop - 1], c1, out=inc[1:])
            inc[1:] += c2 * Qdd[k + 1:stop]
            np.cumsum(inc, axis=0, out=Qd[k:stop])
            Qd[stop - 1] = b.qd[0]  # (the kernel's own; the rebuilt one differs by round-off)
            k = stop - 1
        if stop <= n:  # step k -> stop = k + 1 by the exact path
            s.q, s.qd, s.qdd = Q[k].copy(), Qd[k].copy(), Qdd[k].copy()
            s.step_index, s.t = k, s.t_start + k * s.dt
            s.step()
            Q[stop], Qd[stop], Qdd[stop] = s.q, s.qd, s.qdd
            F[stop] = s.contact_forces()
            k = stop
    wall = _time.perf_counter() - t0
    del s.CHUNK
    s._cache_start = None
    s.q, s.qd, s.qdd = Q[-1].copy(), Qd[-1].copy(), Qdd[-1].copy()
    s.step_index = n
    s.t = s.t_start + n * s.dt
    return s.t_start + s.dt * np.arange(n + 1), Q, Qd, Qdd, F, wall


def simulate(scenario: Scenario, irregularity=None, duration: float | None = None, static: bool = True,
             track_model=None, irregularity_ramp: float = 0.0, physics: str = "fast") -> SimulationResult:
    """Run a whole passage (or ``duration`` [s]) and return the time histories.

    The passage lasts from ``t_start`` (0, or ``l0 / v`` for the bridge window) until
    the last axle leaves the window region.  ``static=True`` also computes the
    quasi-static response at the same train positions (for Eq. 33).

    ``physics``: ``"fast"`` (default: the compiled batched solver, equal to the exact path to ~1e-8
    relative; where it cannot reproduce the inputs, the exact path with the reason in the result's
    ``physics_fallback``) or ``"exact"`` (the step-by-step :class:`CMSSolver`); see the module docstring.
    """
    if physics not in PHYSICS:
        raise ValueError(f"physics = {physics!r} is invalid: valid values are {list(PHYSICS)}")
    s = CMSSolver(scenario, irregularity, track_model, irregularity_ramp)
    why, F = None, None
    if physics == "fast":
        prof, dx, steps, why = fast_physics_support(s, irregularity, duration)
        if why is None:
            t, Q, Qd, Qdd, F, wall = run_passage_fast(s, prof, dx, steps, duration)
    if physics == "exact" or why is not None:
        t, Q, Qd, Qdd, wall = run_passage(s, duration)
    Qs = static_response(s, t) if static else np.full_like(Q, np.nan)
    return SimulationResult(s, t, Q, Qd, Qdd, Qs, wall, "exact" if F is None else "fast", why, F)
