"""Independent finite-element solver of the same train–track–bridge system (method.md §1, §4–§5).

The rail (on ``[-l0, lb + l0]``, clamped at both ends) and the bridge (on
``[0, lb]``, zero displacement at both supports, rotations free) are meshed with
2-node Hermite-cubic Euler–Bernoulli beam elements (``w`` and ``theta = w'`` per
node) of **one uniform size** ``h`` (default 0.25 m), so that rail and bridge nodes
coincide over the bridge.  ``h`` must divide ``lb`` and ``l0`` into whole numbers of
elements.  All element matrices are the consistent ones:

* bending ``EI ∫ N''^T N''``, mass ``rho A ∫ N^T N``, structural damping
  ``c A ∫ N^T N`` (viscous damping per unit length as in the parameters);
* rail bed as a consistent Winkler foundation: on the bridge
  ``kf ∫ [N; −N]^T [N; −N]`` on ``[u_r; u_b]`` of the rail element and the bridge
  element under it (the ``+/−`` blocks), outside it ``kf ∫ N^T N`` rail to ground;
  likewise ``cf``.

The vehicles are exactly those of the substructure solver (``build_vehicle``,
suspension elements, preload term ``B^T ((k − k0) Delta_s)``).  Each axle is tied to
the rail by the time-dependent compatibility (method.md §5)

    v_a = chi N_rail(x_a(t)) u_T + r(x_a),

where ``N_rail`` are the Hermite shape functions of the rail element under the axle
(the FE counterpart of ``[psi^T, phi_r^T]``) and ``u_T`` the free track DOFs; its
time derivatives ``v N'`` and ``v² N''`` give the convective terms, exactly as in
:mod:`ttb_env.solver.cms`.  The unknowns are ``q = [u_T (nB); v_i of vehicle 1; …]``.

Newmark's constant average acceleration is applied to the full time-dependent
system (30) with the matrices at ``t + dt``, as in ``CMSSolver``.
The effective track matrix ``A_T = K_T + a0 M_T + a1 C_T`` is constant, symmetric
positive definite and banded (DOFs numbered node by node along ``x``, rail and
bridge interleaved: half-bandwidth 7).  It is factorised once by banded Cholesky
(LAPACK ``dpbtrf``; SuperLU's solve was slower per right-hand side, and far
slower for many), its inverse columns at the rail DOFs are precomputed (6 MB at
h = 0.25 m for the paper), and the axle/vehicle coupling, which lives on the
``Na`` axle rows, is handled per step by a Schur complement of size ``Na + Ni``
(a Woodbury-type correction), see :meth:`FESolver._kernel`.  The quasi-static
response (Eq. 33) uses the same scheme with ``K_T``.

Bridge bending moment ``M_b = −E_b I_b u_b''`` (sagging positive).  Two recoveries:

* ``"consistent"`` (default): element equilibrium.  The nodal forces the rest of
  the structure exerts on a bridge element are ``P = K_e u_e − ∫ N^T p`` with the
  element's distributed load ``p = kf (u_r − u_b) + cf (u̇_r − u̇_b) − rho_b A_b ü_b
  − c_b A_b u̇_b`` (the same consistent matrices as in the assembly); then
  ``M(s) = P_2 − P_1 s − ∫_0^s (s − sigma) p(sigma) d sigma`` in the element.  It is
  continuous across nodes (they are in equilibrium), zero at the supports, and it
  uses the accelerations and velocities as well as the displacements.  Point load on
  a stiff bed, paper bridge: h = 0.25 m is within 1e-5 of h = 0.0625 m.
* ``"curvature"``: ``−EI N''(x) u_e`` of the element containing ``x`` (linear in the
  element, error ``O(h²)``: 1.1e-3 at h = 0.25 m in the same case); at a node the
  average of the two adjacent elements (which does not cancel the ``O(h²)`` error:
  both sides miss the same fixed-end moment of the distributed bed reaction).

Units SI, displacements positive downwards, ``x`` from the left bridge support.
"""

from __future__ import annotations

import math
import warnings
from fractions import Fraction

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from ..params import BridgeParams, Scenario, TrackParams
from .cms import CMSSolver, contact_forces
from .fe_elements import (BandedSPD, BandedSym, _moment_kernel, assemble_coo, element_coo, element_mass,
                          element_stiffness, hermite)
from .passage import SimulationResult, run_passage

DEFAULT_H = 0.25  #: default element size [m]
MAX_TRACK_DOFS = 400_000  #: largest admissible mesh (free track DOFs)
MOMENT_METHODS = ("consistent", "curvature")
MIN_STEPS_PER_ELEMENT = 10  #: with axle mass, warn below this many time steps per element crossing
GREEN_MAX_BYTES = 128e6  #: largest precomputed block of inverse columns at the rail DOFs [bytes]


# --------------------------------------------------------------------------- mesh and matrices


def check_element_size(h, lb: float, l0: float) -> tuple[float, int, int]:
    """Validate the element size ``h`` [m] against the span ``lb`` and the rail overhang ``l0``.

    Returns
    -------
    h : float
        The element size, adjusted by round-off to exactly ``lb / n_b``.
    n_b, n_0 : int
        Elements on the bridge and on each approach.

    Raises
    ------
    ValueError
        If ``h`` is not a finite number in ``(0, min(lb / 2, l0)]``, does not divide
        ``lb`` and ``l0`` into whole numbers of elements, or gives more than
        ``MAX_TRACK_DOFS`` DOFs.
    """
    hmax = min(lb / 2.0, l0)
    hmin = (lb + 2 * l0) / (MAX_TRACK_DOFS / 3.0)
    hint = _suggest_h(h, lb, l0)
    rng = (f"({hmin:.3g}, {hmax:g}] [m], a whole fraction of both lb = {lb:g} m and l0 = {l0:g} m"
           + (f" (nearest below: h = {hint:.10g})" if hint else ""))
    try:
        hv = float(h)
    except (TypeError, ValueError):
        raise ValueError(f"FESolver: h = {h!r} is invalid: valid range is {rng}") from None
    if not math.isfinite(hv) or hv <= 0 or hv > hmax * (1 + 1e-12) or hv < hmin:
        raise ValueError(f"FESolver: h = {h!r} is invalid: valid range is {rng}")
    n_b, n_0 = round(lb / hv), round(l0 / hv)
    if abs(n_b * hv - lb) > 1e-9 * lb or abs(n_0 * hv - l0) > 1e-9 * l0:
        raise ValueError(f"FESolver: h = {h!r} is invalid: it does not divide lb = {lb:g} m and l0 = {l0:g} m "
                         f"into whole numbers of elements; valid range is {rng}")
    return lb / n_b, n_b, n_0


def _suggest_h(h, lb, l0):
    try:
        a, b = Fraction(lb).limit_denominator(10**6), Fraction(l0).limit_denominator(10**6)
        g = Fraction(math.gcd(a.numerator * b.denominator, b.numerator * a.denominator), a.denominator * b.denominator)
        hv = float(h)
        if not (math.isfinite(hv) and hv > 0) or float(g) < 1e-6:
            return None
        return float(g) / max(2, math.ceil(float(g) / hv - 1e-9)) if hv < float(g) else min(float(g), lb / 2)
    except (TypeError, ValueError, OverflowError, ZeroDivisionError):
        return None


class HermiteMesh:
    """Field interpolation on Hermite rail and bridge meshes (base of the one-span and the line model): a
    subclass gives ``nB``, ``_rd`` / ``_bd`` (DOFs of each rail / bridge element, (n_el, 4), ``-1`` =
    constrained), ``_locate(x, which)`` -> (element, xi in [0, 1], inside) and ``_element_h(e, which)`` [m]."""

    def sparse_rows(self, x, which: str = "rail", nu: int = 0):
        """Interpolation rows in sparse form: ``u^(nu)(x) = sum_j vals[..., j] * u_T[idx[..., j]]``.

        Parameters
        ----------
        x : array_like
            Positions [m].
        which : {"rail", "bridge"}
        nu : int
            Derivative order with respect to ``x``.

        Returns
        -------
        idx : ndarray of int, shape ``x.shape + (4,)``
            Free-DOF indices (constrained DOFs point at 0 with a zero value).
        vals : ndarray, shape ``x.shape + (4,)``
            Shape-function values; zero outside the beam.
        """
        e, xi, inside = self._locate(x, which)
        idx = self._rd[e] if which == "rail" else self._bd[e]
        vals = hermite(xi, self._element_h(e, which), nu) * inside[..., None]
        vals = np.where(idx >= 0, vals, 0.0)
        return np.maximum(idx, 0), vals

    def _dense(self, idx, vals):
        """Scatter sparse rows ``(idx, vals)`` (``idx < 0`` = constrained, dropped) to dense ``lead + (nB,)``."""
        idx, vals = np.broadcast_arrays(np.asarray(idx), np.asarray(vals, float))
        vals = np.where(idx >= 0, vals, 0.0)
        idx = np.maximum(idx, 0)
        lead = idx.shape[:-1]
        m = int(np.prod(lead)) if lead else 1
        flat = (np.arange(m).reshape(lead + (1,)) * self.nB + idx).ravel() if lead else idx.ravel()
        return np.bincount(flat, weights=vals.ravel(), minlength=m * self.nB).reshape(lead + (self.nB,))

    def shape_rail(self, x, nu: int = 0) -> np.ndarray:
        """Dense row(s) mapping ``u_T`` to the rail ``u_r^(nu)(x)``, shape ``x.shape + (nB,)``."""
        return self._dense(*self.sparse_rows(x, "rail", nu))

    def shape_bridge(self, x, nu: int = 0) -> np.ndarray:
        """Dense row(s) mapping ``u_T`` to the bridge ``u_b^(nu)(x)`` (0 off ``[0, lb]``), shape ``x.shape + (nB,)``."""
        return self._dense(*self.sparse_rows(x, "bridge", nu))


class FETrackBridgeModel(HermiteMesh):
    """Finite-element mesh and sparse matrices of the rail–rail-bed–bridge substructure.

    Parameters
    ----------
    bridge : BridgeParams
    track : TrackParams
    h : float
        Element size [m] (rail and bridge), dividing ``lb`` and ``l0``.

    Attributes
    ----------
    h, h_min : float
        Element size [m] (uniform: both the same).
    n_rail_el, n_bridge_el : int
        Rail and bridge element counts.
    nB : int
        Free track DOFs (rail and bridge, interleaved node by node along ``x``).
    rail_dof : ndarray of int, shape (n_rail_el + 1, 2)
        Free-DOF index of ``(w, theta)`` of each rail node, −1 where constrained.
    bridge_dof : ndarray of int, shape (n_bridge_el + 1, 2)
        The same for the bridge nodes.
    M, C, K : scipy.sparse.csc_matrix, shape (nB, nB)
        Consistent mass [kg], damping [N s/m] and stiffness [N/m] matrices (SI, per
        unit nodal displacement [m] or rotation [rad]).
    mb, mr : None
        No modes (kept for duck-typing with ``TrackBridgeModel`` in ``SimulationResult``).
    """

    mb = None
    mr = None

    def __init__(self, bridge: BridgeParams, track: TrackParams, h: float = DEFAULT_H):
        self.bridge, self.track = bridge, track
        self.lb, self.l0 = bridge.lb, track.l0
        self.h, nb, n0 = check_element_size(h, bridge.lb, track.l0)
        self.h_min = self.h
        self.n_bridge_el, self.n0 = nb, n0
        self.n_rail_el = nr = nb + 2 * n0
        rail_dof = -np.ones((nr + 1, 2), int)
        bridge_dof = -np.ones((nb + 1, 2), int)
        c = 0
        for i in range(nr + 1):  # node by node along x: small bandwidth
            if 0 < i < nr:  # both rail ends clamped
                rail_dof[i] = (c, c + 1)
                c += 2
            j = i - n0
            if 0 <= j <= nb:
                if 0 < j < nb:  # bridge supports: w = 0, theta free
                    bridge_dof[j, 0] = c
                    c += 1
                bridge_dof[j, 1] = c
                c += 1
        self.rail_dof, self.bridge_dof, self.nB = rail_dof, bridge_dof, c
        self._assemble()

    # ---------------------------------------------------------------- assembly

    def _element_dofs(self, which: str) -> np.ndarray:
        d = self.rail_dof if which == "rail" else self.bridge_dof
        return np.hstack([d[:-1], d[1:]])  # (n_el, 4): [w1, th1, w2, th2]

    def _assemble(self):
        b, t, h = self.bridge, self.track, self.h
        Ke, Ne = element_stiffness(h), element_mass(h)
        rd, bd = self._element_dofs("rail"), self._element_dofs("bridge")
        on = np.arange(self.n0, self.n0 + self.n_bridge_el)  # rail elements over the bridge
        off = np.setdiff1d(np.arange(self.n_rail_el), on)
        rb = rd[on]  # rail element dofs above bridge element j
        coo = element_coo

        def bed(coef):  # Winkler layer of modulus coef: on [u_r; u_b] over the bridge, to ground outside
            return [coo(rd[off], rd[off], Ne, coef), coo(rb, rb, Ne, coef), coo(bd, bd, Ne, coef),
                    coo(rb, bd, Ne, -coef), coo(bd, rb, Ne, -coef)]

        n = self.nB
        self.M = assemble_coo([coo(rd, rd, Ne, t.mass), coo(bd, bd, Ne, b.mass)], n)
        self.K = assemble_coo([coo(rd, rd, Ke, t.EI), coo(bd, bd, Ke, b.EI)] + bed(t.kf), n)
        self.C = assemble_coo([coo(rd, rd, Ne, t.damping), coo(bd, bd, Ne, b.damping)] + bed(t.cf), n)
        self._rd, self._bd = rd, bd

    def bridge_matrices(self):
        """Stiffness [N/m] and mass [kg] of the bridge alone on its supports (no rail, no bed).

        Returns
        -------
        K, M : scipy.sparse.csc_matrix, shape (n, n) over the free bridge DOFs
        """
        dofs = np.unique(self.bridge_dof[self.bridge_dof >= 0])
        sub = lambda A: A[dofs][:, dofs]
        b, bd = self.bridge, self._bd
        K = assemble_coo([element_coo(bd, bd, element_stiffness(self.h), b.EI)], self.nB)
        M = assemble_coo([element_coo(bd, bd, element_mass(self.h), b.mass)], self.nB)
        return sub(K).tocsc(), sub(M).tocsc()

    # ---------------------------------------------------------------- field interpolation

    def _locate(self, x, which: str):
        """Element, local coordinate and inside-mask of points ``x`` on the rail or bridge mesh."""
        x = np.asarray(x, float)
        if which == "rail":
            lo, ne = -self.l0, self.n_rail_el
        else:
            lo, ne = 0.0, self.n_bridge_el
        s = (x - lo) / self.h
        inside = (s >= -1e-12) & (s <= ne + 1e-12)
        e = np.clip(np.floor(s), 0, ne - 1).astype(int)
        xi = np.clip(s - e, 0.0, 1.0)
        return e, xi, inside

    def _element_h(self, e, which: str):  # the uniform element length [m]
        return self.h

    def shape_moment(self, x) -> np.ndarray:
        """Row(s) mapping ``u_T`` to ``−E_b I_b u_b''`` [N m] by the ``"curvature"`` recovery.

        Element curvature of the element containing ``x``; at an interior node the
        average of the two adjacent elements.  Shape ``x.shape + (nB,)``.
        """
        return self.moment_rows(x, "curvature")[0]

    def moment_rows(self, x, method: str = "consistent"):
        """Rows mapping the track state to the bridge bending moment ``−E_b I_b u_b''`` [N m].

        Parameters
        ----------
        x : array_like
            Positions [m]; the moment is zero off ``[0, lb]``.
        method : {"consistent", "curvature"}
            Recovery (see the module docstring).

        Returns
        -------
        Rq, Rqd, Rqdd : ndarray, shape ``x.shape + (nB,)``
            ``M_b(x) = Rq @ u_T + Rqd @ u̇_T + Rqdd @ ü_T`` (``Rqd = Rqdd = 0`` for ``"curvature"``).
        """
        if method not in MOMENT_METHODS:
            raise ValueError(f"moment method = {method!r} is invalid: valid range is one of {list(MOMENT_METHODS)}")
        x = np.asarray(x, float)
        b, t, h = self.bridge, self.track, self.h
        e, xi, inside = self._locate(x, "bridge")
        bd = self._bd[e]
        if method == "curvature":
            s = (x / h)
            at_node = inside & (np.abs(s - np.round(s)) < 1e-9) & (np.round(s) > 0) & (np.round(s) < self.n_bridge_el)
            row = -b.EI * hermite(xi, h, 2)
            # at an interior node: average with the element on the left (xi = 1 there)
            e_left = np.where(at_node, np.round(s).astype(int) - 1, e)
            row_l = -b.EI * hermite(np.ones_like(xi), h, 2)
            Rq = self._dense(bd, np.where(at_node[..., None], 0.5 * row, row) * inside[..., None])
            Rq += self._dense(self._bd[e_left], np.where(at_node[..., None], 0.5 * row_l, 0.0))
            return Rq, np.zeros_like(Rq), np.zeros_like(Rq)
        props = dict(EI=b.EI, mass=b.mass, damping=b.damping, kf=t.kf, cf=t.cf)
        return consistent_moment_rows(self, bd, self._rd[e + self.n0], xi, h, inside, props)


def _element_rows(fn, h, rows):
    """Rows ``rows`` of the element matrix ``fn(h)``, ``h`` [m] a float or an array (one per point)."""
    if np.ndim(h) == 0:
        return fn(h)[rows]
    hu, inv = np.unique(np.asarray(h, float), return_inverse=True)
    return np.stack([fn(v) for v in hu])[inv.reshape(np.shape(h))][..., rows, :]


def consistent_moment_rows(mesh, bd, rdofs, xi, h, inside, props):
    """Rows ``Rq, Rqd, Rqdd`` (shape ``lead + (nB,)``, ``M_b = Rq u_T + Rqd u̇_T + Rqdd ü_T`` [N m]) of the
    ``"consistent"`` moment recovery (module docstring) at points of local coordinate ``xi`` (``lead``)
    in bridge elements of DOFs ``bd`` under rail elements of DOFs ``rdofs`` (``lead + (4,)``), length
    ``h`` [m], zero where not ``inside``; ``props``: the bridge's ``EI`` [N m²], ``mass`` [kg/m],
    ``damping`` [N s/m²] and the bed's ``kf`` [N/m²], ``cf`` [N s/m²], floats or arrays of shape ``lead``."""
    col = lambda v: v if np.ndim(v) == 0 else np.asarray(v)[..., None]  # noqa: E731
    EI, mass, damping, kf, cf = (col(props[k]) for k in ("EI", "mass", "damping", "kf", "cf"))
    s = xi * h
    Ke, Ne = _element_rows(element_stiffness, h, [0, 1]), _element_rows(element_mass, h, [0, 1])
    W = Ne[..., 1, :] - s[..., None] * Ne[..., 0, :] + _moment_kernel(xi, h)  # (..., 4)
    ins = inside[..., None]
    kb = (EI * (Ke[..., 1, :] - s[..., None] * Ke[..., 0, :]) + kf * W) * ins
    Rq = mesh._dense(bd, kb) + mesh._dense(rdofs, -kf * W * ins)
    Rqd = mesh._dense(bd, (cf + damping) * W * ins) + mesh._dense(rdofs, -cf * W * ins)
    Rqdd = mesh._dense(bd, mass * W * ins)
    return Rq, Rqd, Rqdd


# --------------------------------------------------------------------------- solver


class FESolver:
    """Steppable finite-element solver with the public interface of :class:`~ttb_env.solver.cms.CMSSolver`.

    Parameters
    ----------
    scenario : Scenario
        Bridge, track, train, speed and solver settings (``solver.dt``, ``window``,
        ``initial`` are used; ``mb``, ``mr``, ``n_quad`` have no meaning here).
    irregularity : None, callable or (x, r), optional
        Vertical rail irregularity ``r(x)`` [m], positive downwards (see :func:`~ttb_env.solver.cms.as_profile`).
    h : float, optional
        Element size [m] of the rail and bridge meshes (default 0.25 m); must divide
        ``lb`` and ``l0`` into whole numbers of elements.
    moment : {"consistent", "curvature"}, optional
        Bending-moment recovery used by :meth:`bridge_moment` (module docstring).
    irregularity_ramp : float, optional
        Fade-in time ``T`` [s] of the irregularity, ``r(x, t) = s(t) r(x)`` with
        ``s = sin²(pi t' / 2T)`` for ``t' = t − t_start < T`` (as ``CMSSolver``; 0 = none).

    Notes
    -----
    With axle (wheelset) mass the convective term ``m_a v² N''(x_a)`` of the moving
    mass sees the curvature of the Hermite rail, which jumps at the nodes: the axle
    is kicked at the node-passing frequency ``v / h``.  Keep at least
    ``MIN_STEPS_PER_ELEMENT`` (10) time steps per element crossing, ``dt <= h / (10 v)``
    (a ``RuntimeWarning`` says so otherwise).  Measured, full car at 80 m/s: 12.5
    steps per element are within 0.06 % of the converged bridge peaks, 6 steps
    within 0.5 %, 3 steps 1.5 % off.  Massless axles (the paper) need no such care.

    Attributes
    ----------
    t : float
        Current time [s].
    q, qd, qdd : ndarray, shape (n,)
        ``[u_T; v_i]`` (free track nodal displacements [m] and rotations [rad], then the
        vehicles' internal DOFs) and their rates at ``t``.
    k, c : ndarray, shape (Nv, n_e)
        Current suspension stiffness [N/m] and damping [N s/m].
    nB : int
        Free track DOFs (the analogue of ``mb + mr``); ``n = nB + Nv n_i``.
    fe, tb : FETrackBridgeModel
        Mesh and matrices (``tb`` is an alias, for code written against ``CMSSolver``).
    """

    BETA = 0.25
    GAMMA = 0.5
    CHUNK = 512  #: time steps of axle kinematics evaluated per vectorised batch

    # Identical behaviour to the substructure solver: reuse its code (no copies).  These
    # functions only use the train/vehicle attributes both solvers share (``k, c, vehicle,
    # Nv, n_i, n_a, nB, q, qd, qdd, x0, d, window, speed, dt, t_start, ramp``) and call
    # back ``_prepare_kernel`` / ``axle_state``, which are this class's own.
    t_end = CMSSolver.t_end
    n_steps_passage = CMSSolver.n_steps_passage
    axle_positions = CMSSolver.axle_positions
    set_suspension = CMSSolver.set_suspension
    _build_train_blocks = CMSSolver._build_train_blocks
    _loads = CMSSolver._loads
    _apply_ramp = CMSSolver._apply_ramp
    _axle_irregularity = CMSSolver._axle_irregularity
    advance = CMSSolver.advance
    vehicle_state = CMSSolver.vehicle_state
    suspension_state = CMSSolver.suspension_state

    def __init__(self, scenario: Scenario, irregularity=None, h: float = DEFAULT_H, moment: str = "consistent",
                 irregularity_ramp: float = 0.0):
        if not isinstance(scenario, Scenario):
            raise ValueError(f"FESolver: scenario = {scenario!r} is invalid: valid range is a Scenario")
        if moment not in MOMENT_METHODS:
            raise ValueError(f"FESolver: moment = {moment!r} is invalid: valid range is one of {list(MOMENT_METHODS)}")
        self.scenario = sc = scenario
        self.fe = self.tb = FETrackBridgeModel(sc.bridge, sc.track, h)
        self.h = self.fe.h
        self.moment = moment
        CMSSolver._setup_train(self, irregularity, irregularity_ramp, self.fe.nB)
        self._setup_track()

    def _setup_track(self):
        """Track factors (``A_T``, Green's columns), train blocks, initial state from ``fe`` (``nB``,
        ``rail_dof``, ``M``, ``C``, ``K``, ``h_min``); shared with ``fem_line.FELineSolver``."""
        a0, a1 = self._a[:2]
        fe = self.fe
        self._rail_free = np.unique(fe.rail_dof[fe.rail_dof >= 0])
        self._pos = -np.ones(self.nB, int)
        self._pos[self._rail_free] = np.arange(self._rail_free.size)
        self._use_green = self.nB * self._rail_free.size * 8 <= GREEN_MAX_BYTES
        self._chol = BandedSPD(fe.K + a0 * fe.M + a1 * fe.C)  # constant effective track matrix A_T
        self._M_band, self._C_band = BandedSym(fe.M), BandedSym(fe.C)
        self._Y = self._inverse_rail_columns(self._chol)
        self._chol_static = self._Y_static = None
        self._mrows = {}
        self._build_train_blocks()
        h = fe.h_min
        if np.any(self._m_a > 0) and self.speed > 0 and h / (self.speed * self.dt) < MIN_STEPS_PER_ELEMENT:
            warnings.warn(f"{type(self).__name__}: with axle mass an axle crosses an element of h = {h:g} m in "
                          f"{h / (self.speed * self.dt):.3g} < {MIN_STEPS_PER_ELEMENT} time steps; the "
                          f"moving-mass term m_a v² N'' (the Hermite rail curvature jumps at the nodes) is then "
                          f"under-resolved (bridge peaks off by ~0.1-1.5 %): use dt <= "
                          f"{h / (MIN_STEPS_PER_ELEMENT * self.speed):.3g} s or a larger h", RuntimeWarning,
                          stacklevel=3)
        self.reset()

    # ---------------------------------------------------------------- axle kinematics

    def axle_rows(self, t):
        """Compatibility rows (sparse form) and irregularity under the axles at time(s) ``t``.

        Returns
        -------
        idx : ndarray of int, shape ``np.shape(t) + (Na, 4)``
            Free rail DOFs of the element under each axle.
        N, Nd, Ndd : ndarray, shape ``np.shape(t) + (Na, 4)``
            ``chi N_rail(x_a)`` and its time derivatives ``chi v N'``, ``chi v² N''``
            (the FE counterparts of ``G``, ``Gd``, ``Gdd`` of ``CMSSolver.axle_rows``).
        r, rd, rdd : ndarray, shape ``np.shape(t) + (Na,)``
            Irregularity [m] under each axle and its time derivatives.
        """
        x = self.axle_positions(t)
        chi = ((x >= self.window[0]) & (x <= self.window[1]))[..., None]
        v = self.speed
        idx, N = self.fe.sparse_rows(x, "rail", 0)
        _, N1 = self.fe.sparse_rows(x, "rail", 1)
        _, N2 = self.fe.sparse_rows(x, "rail", 2)
        return (idx, chi * N, chi * v * N1, chi * v * v * N2) + self._axle_irregularity(x, t)

    def dense_rows(self, rows):
        """Convert :meth:`axle_rows` output to the dense ``(G, Gd, Gdd, r, rd, rdd)`` of ``CMSSolver``."""
        idx, N, Nd, Ndd, r, rd, rdd = rows
        d = self.fe._dense
        return d(idx, N), d(idx, Nd), d(idx, Ndd), r, rd, rdd

    def dense_axle_rows(self, t):
        """Dense ``(G, Gd, Gdd, r, rd, rdd)`` at time(s) ``t``, shapes ``np.shape(t) + (Na, nB)`` / ``+ (Na,)``."""
        return self.dense_rows(self.axle_rows(t))

    def _G_sparse(self, idx, vals):
        rows = np.repeat(np.arange(self.Na), 4)
        return sp.csr_matrix((vals.ravel(), (rows, idx.ravel())), shape=(self.Na, self.nB))

    # ---------------------------------------------------------------- Green's columns

    def _inverse_rail_columns(self, chol):
        """``A^{-1}`` restricted to the rail-DOF columns, shape (nB, n_rail), or None if too large."""
        if not self._use_green:
            return None
        E = np.zeros((self.nB, self._rail_free.size))
        E[self._rail_free, np.arange(self._rail_free.size)] = 1.0
        return chol.solve(E)

    def _green(self, chol, Y, idx, N):
        """``Z = A^{-1} G^T`` for axle rows ``(idx, N)`` of shape ``lead + (Na, 4)``; returns ``(nB,) + lead + (Na,)``.

        A gather from the precomputed inverse columns ``Y`` when available, else one
        banded solve per axle row.
        """
        if Y is not None:
            return np.einsum("i...j,...j->i...", Y[:, self._pos[idx]], N)
        lead = idx.shape[:-1]
        m = int(np.prod(lead))
        if m == 0:
            return np.zeros((self.nB,) + lead)
        flat = (idx.reshape(m, 4) * m + np.arange(m)[:, None]).ravel()
        B = np.bincount(flat, weights=N.ravel(), minlength=self.nB * m).reshape(self.nB, m)
        return chol.solve(B).reshape((self.nB,) + lead)

    # ---------------------------------------------------------------- vehicle blocks

    def _prepare_kernel(self):
        """Vehicle parts of Newmark's effective matrix (re-formed on a suspension change)."""
        a0, a1 = self._a[:2]
        Ma = np.diag(self._m_a)
        self._A_ii = self.K_ii + a0 * self.M_ii + a1 * self.C_ii
        self._P = self.K_aa + a1 * self.C_aa + a0 * Ma  # multiplies G
        self._Q = self.C_aa + 2.0 * a1 * Ma             # multiplies G'
        self._R = (self.K_ia + a1 * self.C_ia).T        # (Na, Ni)
        self._massive = bool(np.any(self._m_a))

    # ---------------------------------------------------------------- assembled system (reference)

    def system(self, rows):
        """Assemble the sparse ``M, C, K, f`` of Eq. (30) from :meth:`axle_rows` at one time.

        The stepping kernel never forms these; they serve the initial acceleration and tests.

        Returns
        -------
        M, C, K : scipy.sparse.csc_matrix, shape (n, n); f : ndarray, shape (n,)
        """
        idx, N, Nd, Ndd, r, rd, rdd = rows
        fe, S = self.fe, sp.csr_matrix
        G, Gd, Gdd = (self._G_sparse(idx, v) for v in (N, Nd, Ndd))
        Ma = sp.diags(self._m_a)
        Gt = G.T.tocsr()
        Caa, Cia, Kaa, Kia = S(self.C_aa), S(self.C_ia), S(self.K_aa), S(self.K_ia)
        M = sp.bmat([[fe.M + Gt @ Ma @ G, None], [None, S(self.M_ii)]])
        C = sp.bmat([[fe.C + Gt @ (Caa @ G + 2.0 * Ma @ Gd), Gt @ Cia.T], [Cia @ G, S(self.C_ii)]])
        K = sp.bmat([[fe.K + Gt @ (Kaa @ G + Caa @ Gd + Ma @ Gdd), Gt @ Kia.T], [Kia @ G + Cia @ Gd, S(self.K_ii)]])
        f = np.concatenate([Gt @ (self.f_a0 - self.K_aa @ r - self.C_aa @ rd - self._m_a * rdd),
                            self.f_i0 - self.K_ia @ r - self.C_ia @ rd])
        return M.tocsc(), sp.csc_matrix(C), sp.csc_matrix(K), f

    def static_system(self, rows):
        """Sparse quasi-static stiffness and load (no convective terms) from :meth:`axle_rows` at one time."""
        idx, N, _, _, r, _, _ = rows
        G, S = self._G_sparse(idx, N), sp.csr_matrix
        Gt = G.T.tocsr()
        Kaa, Kia = S(self.K_aa), S(self.K_ia)
        K = sp.bmat([[self.fe.K + Gt @ Kaa @ G, Gt @ Kia.T], [Kia @ G, S(self.K_ii)]])
        f = np.concatenate([Gt @ (self.f_a0 - self.K_aa @ r), self.f_i0 - self.K_ia @ r])
        return K.tocsc(), f

    # ---------------------------------------------------------------- static states

    def static_states(self, t, chunk: int | None = None) -> np.ndarray:
        """Quasi-static ``q`` with the train where it is at each time of ``t``, shape (nt, n).

        The track stiffness ``K_T`` is factorised once; per time the axle coupling is
        a Schur complement of size ``Na + Ni`` (batched over ``chunk`` times).
        """
        t = np.atleast_1d(np.asarray(t, float))
        nB, Na = self.nB, self.Na
        if self._chol_static is None:
            self._chol_static = BandedSPD(self.fe.K)
            self._Y_static = self._inverse_rail_columns(self._chol_static)
        if chunk is None:
            chunk = max(1, int(2.5e6 // (nB * Na * 4)))
        out = np.empty((t.size, self.n))
        eye = np.eye(Na)
        for a in range(0, t.size, chunk):
            idx, N, _, _, r, _, _ = self.axle_rows(t[a: a + chunk])
            c = idx.shape[0]
            Z = self._green(self._chol_static, self._Y_static, idx, N)  # (nB, c, Na)
            GZ = np.einsum("ckj,ckjm->ckm", N, Z[idx, np.arange(c)[:, None, None]])
            b = self.f_a0 - r @ self.K_aa.T  # (c, Na)
            Gx = np.einsum("ckm,cm->ck", GZ, b)
            S = np.zeros((c, Na + self.Ni, Na + self.Ni))
            S[:, :Na, :Na] = eye + self.K_aa @ GZ
            S[:, :Na, Na:] = -self.K_ia.T
            S[:, Na:, :Na] = -self.K_ia @ GZ
            S[:, Na:, Na:] = self.K_ii
            rhs = np.concatenate([Gx @ self.K_aa.T, self.f_i0 - r @ self.K_ia.T - Gx @ self.K_ia.T], axis=1)
            sol = np.linalg.solve(S, rhs[..., None])[..., 0]
            out[a: a + c, :nB] = np.einsum("icm,cm->ci", Z, b - sol[:, :Na])
            out[a: a + c, nB:] = sol[:, Na:]
        return out

    def static_state(self, t=None) -> np.ndarray:
        """Static equilibrium ``q`` of the coupled system with the train where it is at ``t``, shape (n,)."""
        return self.static_states(self.t if t is None else t)[0]

    # ---------------------------------------------------------------- stepping

    reset = CMSSolver.reset

    def _initial_acceleration(self):
        """``q''`` from the equations of motion at the start (sparse mass matrix)."""
        M, C, K, f = self.system(self._rows(0))
        return splu(M).solve(f - C @ self.qd - K @ self.q)

    _rows = CMSSolver._rows
    step = CMSSolver.step

    def _chunk(self, ts):
        """What the kernel needs at times ``ts``: the (sparse) axle rows."""
        return self.axle_rows(ts)

    def _kernel(self, rows, q, qd, qdd):
        """One Newmark step of Eq. (30) with the matrices at ``t + dt``.

        Same arithmetic as ``newmark_step(*self.system(rows), ...)`` (tested against it).
        With ``A_T`` the constant effective track matrix, the step solves

            A_T x_T + G^T y = r_T,   y = H x_T + R x_i,   E x_T + A_ii x_i = r_i,

        (``H = P G + Q G' + m_a G''``, ``E = R^T G + C_ia G'``) by one banded Cholesky
        solve ``x̄ = A_T^{-1} r_T``, ``Z = A_T^{-1} G^T`` gathered from the precomputed
        inverse columns at the rail DOFs (or solved for when the mesh is too fine to
        store them, see ``GREEN_MAX_BYTES``) and the dense ``(Na + Ni)`` system
        ``[[I + H Z, −R], [−E Z, A_ii]] [y; x_i] = [H x̄; r_i − E x̄]``; then ``x_T = x̄ − Z y``.
        """
        idx, N, Nd, Ndd, r, rd, rdd = rows
        a0, a1, a2, a3, a4, a5 = self._a
        nB, Na = self.nB, self.Na
        u = a0 * q + a2 * qd + a3 * qdd
        w = a1 * q + a4 * qd + a5 * qdd
        uT, wT, wi = u[:nB], w[:nB], w[nB:]
        wg = wT[idx]
        Gw = (N * wg).sum(-1)
        za = self.f_a0 + self.C_aa @ Gw + self.C_ia.T @ wi
        zi = self.f_i0 + self.M_ii @ u[nB:] + self.C_ii @ wi + self.C_ia @ Gw
        if self._massive:
            za += self._m_a * ((N * uT[idx]).sum(-1) + 2.0 * (Nd * wg).sum(-1) - rdd)
        if self._has_irr:
            za -= self.K_aa @ r + self.C_aa @ rd
            zi -= self.K_ia @ r + self.C_ia @ rd
        rT = self._M_band.matvec(uT) + self._C_band.matvec(wT) + np.bincount(idx.ravel(), (N * za[:, None]).ravel(), nB)
        xbar = self._chol.solve(rT)
        Z = self._green(self._chol, self._Y, idx, N)  # A_T^{-1} G^T, (nB, Na); zero columns off the window
        Zg = Z[idx]  # (Na, 4, Na)
        GZ, GdZ = np.einsum("pkj,kjm->pkm", np.stack([N, Nd]), Zg)
        xg = xbar[idx]
        Gx, Gdx = (N * xg).sum(-1), (Nd * xg).sum(-1)
        HZ = self._P @ GZ + self._Q @ GdZ
        Hx = self._P @ Gx + self._Q @ Gdx
        if self._massive:
            HZ += self._m_a[:, None] * np.einsum("kj,kjm->km", Ndd, Zg)
            Hx += self._m_a * (Ndd * xg).sum(-1)
        RT = self._R.T
        S = np.empty((Na + self.Ni, Na + self.Ni))
        S[:Na, :Na] = HZ
        S[:Na, :Na][np.diag_indices(Na)] += 1.0
        S[:Na, Na:] = -self._R
        S[Na:, :Na] = -(RT @ GZ + self.C_ia @ GdZ)
        S[Na:, Na:] = self._A_ii
        rhs = np.concatenate([Hx, zi - RT @ Gx - self.C_ia @ Gdx])
        try:
            sol = np.linalg.solve(S, rhs)
        except np.linalg.LinAlgError as err:
            raise np.linalg.LinAlgError(f"Newmark coupling system is singular at t = {self.t:.6g} s") from err
        q1 = np.empty(self.n)
        q1[:nB] = xbar - Z @ sol[:Na]
        q1[nB:] = sol[Na:]
        if not np.all(np.isfinite(q1)):
            raise FloatingPointError(f"non-finite state at t = {self.t + self.dt:.6g} s")
        qdd1 = a0 * (q1 - q) - a2 * qd - a3 * qdd
        qd1 = qd + self.dt * ((1.0 - self.GAMMA) * qdd + self.GAMMA * qdd1)
        return q1, qd1, qdd1

    # ---------------------------------------------------------------- outputs at the current state
    # (``tb`` is the FE model, so the CMS readers apply as they are)

    q_B = CMSSolver.q_B  # free track DOFs: nodal displacements [m] and rotations [rad]
    bridge_displacement = CMSSolver.bridge_displacement
    bridge_acceleration = CMSSolver.bridge_acceleration
    rail_displacement = CMSSolver.rail_displacement
    rail_relative_displacement = CMSSolver.rail_relative_displacement

    def bridge_moment(self, x) -> np.ndarray:
        """Bridge bending moment ``−E_b I_b u_b''`` [N m] at ``x`` (sagging positive), by the ``moment`` recovery."""
        Rq, Rqd, Rqdd = self.fe.moment_rows(x, self.moment)
        nB = self.nB
        return Rq @ self.q[:nB] + Rqd @ self.qd[:nB] + Rqdd @ self.qdd[:nB]

    def axle_state(self):
        """Axle displacement [m] and velocity [m/s], ``v_a = chi N_rail(x_a) u_T + r``, each shape (Na,)."""
        idx, N, Nd, _, r, rd, _ = self._rows(self.step_index)
        qB, qBd = self.q[: self.nB], self.qd[: self.nB]
        return (N * qB[idx]).sum(-1) + r, (Nd * qB[idx] + N * qBd[idx]).sum(-1) + rd

    def contact_forces(self) -> np.ndarray:
        """Wheel–rail contact forces [N], downward on the rail, shape (Na,) (axle-row equilibrium, Eq. 21)."""
        return contact_forces(self, self.dense_rows(self._rows(self.step_index)), self.q, self.qd, self.qdd)


# --------------------------------------------------------------------------- whole passage


class FESimulationResult(SimulationResult):
    """Time histories of an FE passage; same methods and ``summary()`` keys as :class:`SimulationResult`.

    ``summary()`` reports ``mb = mr = None`` (no modes) and adds ``"h"``, the element size [m].
    """

    def _moment_rows(self, x):
        key = (np.asarray(x, float).tobytes(), np.shape(x), self.solver.moment)
        cache = self.solver._mrows
        if key not in cache:
            cache[key] = self.solver.fe.moment_rows(x, self.solver.moment)
        return cache[key]

    def bridge_moment(self, x, static=False):
        """``M_b(x, t)`` [N m], sagging positive (recovery: ``solver.moment``)."""
        Rq, Rqd, Rqdd = self._moment_rows(x)
        nB = self.nB
        if static:
            return self.q_static[:, :nB] @ Rq
        return self.q[:, :nB] @ Rq + self.qd[:, :nB] @ Rqd + self.qdd[:, :nB] @ Rqdd

    def contact_forces(self, chunk: int | None = None):
        """Wheel–rail contact forces [N] (downward on the rail), shape (nt, Na)."""
        s = self.solver
        chunk = chunk or max(1, int(2e6 // (s.Na * s.nB)))
        out = np.empty((len(self.t), s.Na))
        for a in range(0, len(self.t), chunk):
            sl = slice(a, a + chunk)
            rows = s.dense_axle_rows(self.t[sl])
            out[sl] = contact_forces(s, rows, self.q[sl], self.qd[sl], self.qdd[sl])
        return out

    def summary(self) -> dict:
        """The scalar outputs of ``ttb simulate`` (SI units), plus ``h`` [m]."""
        out = super().summary()
        out["h"] = self.solver.h
        return out


def simulate_fe(scenario: Scenario, irregularity=None, duration: float | None = None, static: bool = True,
                h: float = DEFAULT_H, moment: str = "consistent", irregularity_ramp: float = 0.0) -> FESimulationResult:
    """Run a whole passage (or ``duration`` [s]) with the finite-element solver.

    Same conventions as :func:`ttb_env.solver.passage.simulate`: from ``t_start`` until the
    last axle leaves the window region; ``static=True`` adds the quasi-static response
    (same train positions, no convective terms) for Eq. (33).

    Parameters
    ----------
    scenario : Scenario
    irregularity : None, callable or (x, r), optional
    duration : float, optional
        Simulated time [s]; required at speed 0.
    static : bool
        Also compute the quasi-static response.
    h : float
        Element size [m] (default 0.25 m).
    moment : {"consistent", "curvature"}
        Bending-moment recovery.
    irregularity_ramp : float
        Fade-in time of the irregularity [s] (see :class:`FESolver`).

    Returns
    -------
    FESimulationResult
    """
    s = FESolver(scenario, irregularity, h=h, moment=moment, irregularity_ramp=irregularity_ramp)
    t, Q, Qd, Qdd, wall = run_passage(s, duration)
    Qs = s.static_states(t) if static else np.full_like(Q, np.nan)
    return FESimulationResult(s, t, Q, Qd, Qdd, Qs, wall)
