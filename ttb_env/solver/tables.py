"""Tables of the batched solvers: the track solve's arrow blocks, the tabulated rail shapes, the
irregularity splines.

* :func:`arrow_blocks`: the blocks of the compiled arrow-structured track solve of a track model;
* :func:`hermite_weights`, :class:`ShapeTable`: the rail-level shapes ``[psi, phi_r]`` and their
  derivatives by piecewise quintic Hermite interpolation (one table per track model);
* ``_SplineTable``: the envs' irregularity profiles as piecewise-cubic coefficient tables.

Used by :class:`~ttb_env.solver.batched.BatchedCMSSolver` and
:class:`~ttb_env.solver.batched_line.BatchedLineSolver`.  Units SI: positions ``x``, spacings ``dx``, ``h`` [m]
(``x`` from the left bridge support), the shapes the track model's, ``r`` [m], ``r'`` [-], ``r''`` [1/m].

Axle kinematics (tabulated shapes)
----------------------------------
Evaluating ``[psi, phi_r]`` and two derivatives at every axle of every env every step
is the expensive part of the single solver (exponentials, sines for every mode).  Here
it is tabulated once per track model on a grid with nodes at ``-l0, 0, lb, lb + l0``
(spacing at most ``shape_dx``, default 0.1 m; shared by all envs and all solvers of the
same model) and evaluated by **piecewise quintic Hermite interpolation** from the exact
``f, f', f''`` at the nodes, separately for each of ``S, S', S''`` (so the table holds
the derivatives 0..4).  ``Z = A0^{-1} G^T`` is tabulated the same way (interpolation
commutes with the constant linear map).  The error bound of quintic Hermite
interpolation is ``h^6 max|f^(6)| / 46080``; with the shortest length scale of the
shapes, ``1 / (sqrt(2) lambda) = 0.5 m`` for the default rail bed, it is about 1e-9 of
the shape's magnitude at ``h = 0.1 m`` (measured: :meth:`ShapeTable.max_error`, tested
< 1e-8 relative).  This is the exactness given up: the results differ from
``CMSSolver``'s by that relative amount (tested < 1e-6 on whole episodes), instead of
round-off.

Irregularity
------------
Per env, a profile that is (or has) a cubic spline — :class:`IrregularityProfile`
after ``precompute()`` (what the environment uses), a ``scipy`` ``PPoly`` /
``CubicSpline``, or a sampled ``(x, r)`` profile — is copied as its piecewise-cubic
coefficient table (optionally trimmed to ``x_range``) and evaluated with the same
coefficients as the spline itself, so ``r, r', r''`` agree with the single solver's to
round-off.  Other callables are sampled on a 1 cm grid and splined (an approximation).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.interpolate import CubicSpline, PPoly

from ..physics.track import TrackBridgeModel

__all__ = ["ShapeTable", "hermite_weights", "arrow_blocks"]


# --------------------------------------------------------------------------- the track solve's arrow blocks


def arrow_blocks(tb, A0):
    """The blocks of the compiled arrow-structured track solve of a track model ``tb`` (``M_B``, ``C_B``, ``mb``;
    the rail-rail blocks diagonal) and its Newmark matrix ``A0 = K_B + a0 M_B + a1 C_B``: ``AR = [M_br, C_br,
    A_br]`` (3, mb, mr), ``BB = [M_bb, C_bb, S^{-1}]`` (3, mb, mb) with the Schur complement ``S = A_bb -
    A_br D^{-1} A_br^T``, ``RR = [diag M_rr, diag C_rr, D^{-1}]`` (3, mr)."""
    mb = tb.mb
    d_inv = 1.0 / np.diag(A0)[mb:]
    A_br = A0[:mb, mb:]
    S_inv = np.linalg.inv(A0[:mb, :mb] - (A_br * d_inv) @ A_br.T)
    AR = np.stack([tb.M_B[:mb, mb:], tb.C_B[:mb, mb:], A_br])
    BB = np.stack([tb.M_B[:mb, :mb], tb.C_B[:mb, :mb], S_inv])
    RR = np.stack([np.diag(tb.M_B)[mb:], np.diag(tb.C_B)[mb:], d_inv])
    return AR, BB, RR


# --------------------------------------------------------------------------- quintic Hermite


def hermite_weights(t, h):
    """Quintic Hermite weights at local coordinate ``t`` in [0, 1] of an interval of length ``h``.

    Returns ``(..., 6)`` weights of ``(f0, f0', f0'', f1, f1', f1'')``: the degree-5
    polynomial matching value, slope and curvature at both ends.
    """
    t = np.asarray(t, float)
    t2 = t * t
    t3 = t2 * t
    t4 = t3 * t
    t5 = t4 * t
    h = np.asarray(h, float)
    return np.stack([
        1.0 - 10.0 * t3 + 15.0 * t4 - 6.0 * t5,
        h * (t - 6.0 * t3 + 8.0 * t4 - 3.0 * t5),
        h * h * 0.5 * (t2 - 3.0 * t3 + 3.0 * t4 - t5),
        10.0 * t3 - 15.0 * t4 + 6.0 * t5,
        h * (-4.0 * t3 + 7.0 * t4 - 3.0 * t5),
        h * h * 0.5 * (t3 - 2.0 * t4 + t5),
    ], axis=-1)


class ShapeTable:
    """Tabulated rail-level shapes ``S = [psi, phi_r]`` of a track model and their derivatives.

    Nodes: three uniform segments ``[-l0, 0]``, ``[0, lb]``, ``[lb, lb + l0]`` (nodes at the
    supports, where ``psi^(5)`` jumps, and at the clamped rail ends), spacing ``<= dx``.
    ``D[j, nu]`` = ``S^(nu)(x_j)`` for ``nu = 0..4`` (exact, from the model's closed forms).
    ``S^(nu)(x)``, ``nu = 0, 1, 2``, is the quintic Hermite interpolant of
    ``(S^(nu), S^(nu+1), S^(nu+2))`` at the interval's ends.  Outside ``[-l0, lb + l0]``
    the shapes are zero (like the model's).

    Use :meth:`for_model` to share one table per track model and ``dx``.
    """

    def __init__(self, tb: TrackBridgeModel, dx: float = 0.1):
        if not (math.isfinite(dx) and dx > 0):
            raise ValueError(f"shape_dx = {dx!r} is invalid: valid range is (0, inf) [m]")
        self.tb = tb
        self.dx = float(dx)
        lb, l0 = tb.lb, tb.l0
        nL, nB_ = max(1, math.ceil(l0 / dx - 1e-9)), max(1, math.ceil(lb / dx - 1e-9))
        self.nL, self.nBr = nL, nB_
        self.hL, self.hB = l0 / nL, lb / nB_
        xL = -l0 + self.hL * np.arange(nL)
        xB = self.hB * np.arange(nB_)
        xR = lb + self.hL * np.arange(nL + 1)
        xR[-1] = lb + l0
        self.x = np.concatenate([xL, xB, xR])
        self.n_int = len(self.x) - 1
        self.h = np.diff(self.x)
        D = np.stack(tb.shape_rail_derivatives(self.x, (0, 1, 2, 3, 4)), axis=1)  # (n_nodes, 5, nB)
        # psi is evaluated segment-wise with the bridge segment closed: at x = 0 and lb the
        # left/right limits of derivatives 0..4 agree (continuity), so one value per node is right.
        self.D = D
        self.lo, self.hi = -l0, lb + l0
        self._mapped = {}

    @classmethod
    def for_model(cls, tb: TrackBridgeModel, dx: float = 0.1) -> "ShapeTable":
        per = tb.__dict__.setdefault("_batched_shape_tables", {})  # lives as long as the model
        if dx not in per:
            per[dx] = cls(tb, dx)
        return per[dx]

    def locate(self, x):
        """Interval index ``i`` and local coordinate ``t`` in [0, 1] of positions ``x`` (any shape)."""
        x = np.asarray(x, float)
        l0, lb = self.tb.l0, self.tb.lb
        fL = (x + l0) / self.hL
        fB = self.nL + x / self.hB
        fR = self.nL + self.nBr + (x - lb) / self.hL
        f = np.where(x < 0.0, fL, np.where(x < lb, fB, fR))
        i = np.clip(np.floor(f).astype(np.intp), 0, self.n_int - 1)
        t = (x - self.x[i]) / self.h[i]
        return i, t

    def mapped(self, key, matrix):
        """Node table of ``matrix @ S^(nu)`` for ``nu = 0..2`` (e.g. ``A0^{-1}``), cached under ``key``."""
        if key not in self._mapped:
            self._mapped[key] = np.einsum("ij,njk->nki", matrix, np.swapaxes(self.D[:, :3], 1, 2))
        return self._mapped[key]

    def weights(self, x):
        """``(i, w)``: interval and Hermite weights ``(..., 6)`` at ``x``, and the in-rail mask."""
        i, t = self.locate(x)
        w = hermite_weights(t, self.h[i])
        inside = (np.asarray(x) >= self.lo) & (np.asarray(x) <= self.hi)
        return i, w * inside[..., None]

    def evaluate(self, x, nus=(0, 1, 2)):
        """``[S^(nu)(x) for nu in nus]`` by interpolation, each ``x.shape + (nB,)``."""
        i, w = self.weights(x)
        out = []
        for nu in nus:
            a, b = self.D[i, nu:nu + 3], self.D[i + 1, nu:nu + 3]   # (..., 3, nB)
            out.append(np.einsum("...k,...kj->...j", w[..., :3], a) + np.einsum("...k,...kj->...j", w[..., 3:], b))
        return out

    def max_error(self, n: int = 20000, seed: int = 0):
        """Largest interpolation error of ``S, S', S''`` at ``n`` random points, relative to each
        derivative's largest magnitude over the nodes, shape (3,)."""
        x = np.random.default_rng(seed).uniform(self.lo, self.hi, n)
        approx = self.evaluate(x)
        exact = self.tb.shape_rail_derivatives(x, (0, 1, 2))
        scale = np.abs(self.D[:, :3]).max(axis=(0, 2))
        return np.array([np.abs(a - e).max() / s for a, e, s in zip(approx, exact, scale)])


# --------------------------------------------------------------------------- irregularity tables


class _SplineTable:
    """Piecewise-cubic tables of the envs' irregularity profiles, padded to one array.

    ``C[e, j]`` holds ``(c3, c2, c1, c0)`` of interval ``j`` of env ``e`` (scipy ``PPoly``
    order: ``r = c3 s^3 + c2 s^2 + c1 s + c0``, ``s = x - xb[j]``), ``xb`` the breakpoints.
    """

    def __init__(self, n_envs):
        self.n = n_envs
        self.C = np.zeros((n_envs, 1, 4))
        self.xb = np.zeros((n_envs, 2))
        self.xb[:, 1] = 1.0
        self.n_int = np.ones(n_envs, np.intp)
        self.x_first = np.zeros(n_envs)
        self.step = np.ones(n_envs)
        self.active = np.zeros(n_envs, bool)

    def _grow(self, m):
        if m > self.C.shape[1]:
            C = np.zeros((self.n, m, 4))
            C[:, : self.C.shape[1]] = self.C
            xb = np.zeros((self.n, m + 1))
            xb[:, : self.xb.shape[1]] = self.xb
            self.C, self.xb = C, xb

    def set(self, e, profile, x_range=None):
        if profile is None:
            self.active[e] = False
            return
        pp = _as_ppoly(profile, x_range)
        xb, c = pp.x, pp.c  # c: (4, m)
        if x_range is not None:
            lo, hi = x_range
            j0 = max(0, int(xb.searchsorted(lo, side="right")) - 2)
            j1 = min(len(xb) - 1, int(xb.searchsorted(hi, side="left")) + 2)
            xb, c = xb[j0:j1 + 1], c[:, j0:j1]
        m = c.shape[1]
        self._grow(m)
        self.C[e, :m] = c.T
        self.C[e, m:] = 0.0
        self.xb[e, : m + 1] = xb
        self.xb[e, m + 1:] = xb[-1]
        self.n_int[e] = m
        self.x_first[e] = xb[0]
        self.step[e] = (xb[-1] - xb[0]) / m
        self.active[e] = True

    def locate(self, x, envs):
        """Interval of each position ``x`` (E, A) of envs ``envs`` (E,): binary-search semantics
        (``xb[j] <= x < xb[j+1]``, the end intervals extended)."""
        rows = np.broadcast_to(envs[:, None], x.shape)
        if len(envs) <= 4:  # a few envs (resets): a binary search of each row's breakpoints is cheaper
            j = np.empty(x.shape, np.intp)
            for k, e in enumerate(envs):
                m = int(self.n_int[e])
                j[k] = np.clip(np.searchsorted(self.xb[e, :m + 1], x[k], side="right") - 1, 0, m - 1)
            return rows, j
        xf, st, m = self.x_first[envs][:, None], self.step[envs][:, None], self.n_int[envs][:, None]
        j = np.clip(np.floor((x - xf) / st).astype(np.intp), 0, m - 1)
        for _ in range(3):  # exact fix-up against the stored breakpoints (uniform grids: once at most)
            lo = self.xb[rows, j]
            hi = self.xb[rows, j + 1]
            j = np.where((x < lo) & (j > 0), j - 1, np.where((x >= hi) & (j < m - 1), j + 1, j))
        return rows, j

    def evaluate(self, x, envs):
        """``r, r', r''`` [m, -, 1/m] at positions ``x`` (E, A) of envs ``envs``; zero where inactive."""
        rows, j = self.locate(x, envs)
        s = x - self.xb[rows, j]
        c = self.C[rows, j]  # (E, A, 4)
        c3, c2, c1, c0 = c[..., 0], c[..., 1], c[..., 2], c[..., 3]
        s2 = s * s
        # scipy's evaluate_poly1 order: sum_k c_k s^k accumulated from the constant term
        r = c0 + c1 * s + c2 * s2 + c3 * (s2 * s)
        r1 = c1 + c2 * s * 2.0 + c3 * s2 * 3.0
        r2 = c2 * 2.0 + c3 * s * 6.0
        act = self.active[envs][:, None]
        return r * act, r1 * act, r2 * act


def _as_ppoly(profile, x_range=None) -> PPoly:
    """The piecewise-cubic spline behind an irregularity input (see the module docstring)."""
    if isinstance(profile, PPoly):
        return profile
    if isinstance(profile, tuple) and len(profile) == 2:
        x, r = (np.asarray(a, float) for a in profile)
        return CubicSpline(x, r)
    spl = getattr(profile, "_spline", None)
    if isinstance(spl, PPoly):
        if x_range is not None and profile.precomputed_range is not None:
            lo, hi = profile.precomputed_range
            if x_range[0] < lo or x_range[1] > hi:
                raise ValueError(f"irregularity: the profile's spline covers [{lo}, {hi}] m, "
                                 f"the batch needs {x_range}")
        return spl
    if hasattr(profile, "precompute") and x_range is not None:
        grid = np.arange(x_range[0] - 1.0, x_range[1] + 1.0, 0.025)
        profile.precompute(x_grid=grid)
        return profile._spline
    if callable(profile) and x_range is not None:
        x = np.arange(x_range[0] - 1.0, x_range[1] + 1.0, 0.01)
        return CubicSpline(x, np.asarray(profile(x), float))
    raise ValueError(f"irregularity = {profile!r} is invalid for the batched solver: expected None, an "
                     f"IrregularityProfile (precomputed), a scipy PPoly/CubicSpline, a sampled (x, r), or a "
                     f"callable together with x_range")
