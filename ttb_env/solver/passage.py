"""A whole passage of a train over the bridge: :func:`simulate`, its time histories (:class:`SimulationResult`),
the quasi-static response (:func:`static_response`) and the passage's steps (:func:`run_passage`,
:func:`run_passage_fast`), on the substructure solver of :mod:`ttb_env.solver.cms`.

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

from ..params import Scenario, check_memory
from .cms import CMSSolver, _Sampled, contact_forces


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
    """Steps of solver ``s`` over its passage (until the last axle leaves the window) or over ``duration`` [s];
    a passage whose records (``q, q', q''``, the quasi-static response, the contact forces and the outputs
    derived from them: ~6 n + 2 Na values a step) would not fit in memory is refused before anything runs."""
    if duration is None:
        if s.speed == 0:
            raise ValueError("duration = None is invalid at speed 0: give a duration > 0 [s]")
        n = s.n_steps_passage
        what = f"a passage at speed = {s.speed!r} m/s ({n} steps of dt = {s.dt!r} s)"
    else:
        if not np.isfinite(duration) or duration <= 0:
            raise ValueError(f"duration = {duration!r} is invalid: valid range is (0, inf) [s]")
        n = int(np.ceil(duration / s.dt - 1e-9))
        what = f"a passage of duration = {duration!r} s ({n} steps of dt = {s.dt!r} s)"
    check_memory(what, 8.0 * (n + 1) * (6 * s.n + 2 * s.Na))
    return n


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
    from .tables import ShapeTable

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
    stops = [int(e) for e in exact_steps if 0 < e <= n]
    t0 = _time.perf_counter()
    if stops:  # the exact steps' rows in one vectorised call (each step reads only its own)
        rows = s._chunk(s.t_start + s.dt * np.asarray(stops, float))
    s.CHUNK = 1
    k = 0
    for i_stop, stop in enumerate(stops + [n + 1]):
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
            s._cache, s._cache_start = tuple(a[i_stop:i_stop + 1] for a in rows), stop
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
