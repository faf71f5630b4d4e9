"""The coupled train–track–bridge substructure solver (method.md §5).

Unknowns ``q = [q_b (mb); q_r (mr); v_i of vehicle 1; ...; v_i of vehicle Nv]``
(Eq. 28).  Axle displacements are condensed out by the time-dependent
compatibility ``v_a = G(t) q_B + r(x_a(t))`` (Eq. 26a, with the rail
irregularity ``r`` as an extension), which gives the time-dependent system (30)

    M(t) q'' + C(t) q' + K(t) q = f(t)

assembled block by block as in method.md §5 and integrated with Newmark's
constant-average-acceleration method.  :class:`CMSSolver` is steppable (reset,
step, read, change suspension settings).

A whole passage (:func:`~ttb_env.solver.passage.simulate`, its :class:`~ttb_env.solver.passage.SimulationResult`)
is :mod:`ttb_env.solver.passage`.
"""

from __future__ import annotations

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
