"""Independent finite-element solver of a train passing over a whole railway line (several bridges, viaducts).

The line (:class:`ttb_env.line.Line`) is modelled in line coordinates ``x`` [m] in ``[0, L]``
(``L = line.length``):

* **one rail** (the two rails lumped, per-rail values doubled): Hermite-cubic Euler–Bernoulli
  beam elements over the whole line, clamped at ``x = 0`` and ``x = L``;
* **every span** its own Hermite beam on ``[x_start, x_end]`` (its supports), displacement zero
  and rotation free at both supports, with its own ``EI``, mass ``rho_b A_b`` and viscous damping
  ``c_b A_b`` (consistent matrices ``c_b A_b ∫ N^T N``, proportional to its mass matrix, exactly as
  :class:`~ttb_env.solver.fem.FETrackBridgeModel` does);
* **the rail bed** (``kf``, ``cf`` of each segment; a joint takes its span's) as a consistent
  Winkler layer on ``u_r − u_b`` over each deck ``[x_start, x_end]`` and on ``u_r`` (rigid ground)
  everywhere else: plain track and the joints (``gap``) after the spans.

**Mesh.**  The line is cut into pieces: each ``Track``, each span's deck and each non-zero joint.
A piece of length ``l`` gets ``n = ceil(l / h − 1e-9)`` elements of the same size ``l / n``, so
every element is at most ``h`` and nodes fall on every support and segment boundary; rail and
span nodes coincide over every deck.  ``h`` must lie in ``(h_lo, shortest segment]`` (segments:
the ``Track`` lengths and the span lengths ``lb``; a joint shorter than ``h`` gets one element;
``h_lo`` keeps the free DOFs under ``MAX_TRACK_DOFS``).  DOFs are numbered node by node along
``x`` (rail ``w, theta``, then the span node(s) there), so the track matrices are banded
(half-bandwidth at most 8 where two spans meet at one support with no joint).

**Sharing with the one-span FE solver (no copies).**  The field interpolation (sparse and dense
shape rows) is :class:`~ttb_env.solver.fem.HermiteMesh`, the base of both models; the element
matrices and their sparse assembly are :mod:`~ttb_env.solver.fe_elements`' (``element_stiffness``,
``element_mass``, ``element_coo``, ``assemble_coo``).  :class:`FELineSolver` **is** a
:class:`~ttb_env.solver.fem.FESolver` on this model: it only replaces the constructor (the model,
and the train set up by ``CMSSolver._setup_train`` with the axle window ``[0, L]``, the paper's
``chi`` of Eq. 6 on the line); the banded Cholesky factor of Newmark's effective track matrix,
the Green's columns, the Schur-complement kernel, the static states, contact forces, suspension
control, all outputs are FESolver's methods unchanged (``FESolver._setup_track`` builds the
track part for both).  So a line of one span between two equal approaches reproduces
:class:`~ttb_env.solver.fem.FESolver` on the equivalent :class:`~ttb_env.params.Scenario` to
round-off (``tests/solver/test_fem_line.py``).  ``CMSSolver._setup_train`` reads the span and approach
of a one-bridge ``Scenario``; it is handed a view of the :class:`~ttb_env.line.LineScenario`
(:class:`_LineTrainView`) in which the whole line is the window: ``lb = L``, ``l0 = 0``.

What a ``LineScenario`` field means here: ``train``, ``speed``, ``x0`` (line coordinate of the
first axle at ``t = 0``), ``solver.dt`` and ``solver.initial`` as for one bridge; ``mb``, ``mr``,
``n_quad``, ``rail``, ``ring_length``, ``lead``, ``trail`` are settings of the modal line solver
and have no meaning here (the FE rail is always the whole clamped line), but ``LineScenario``
still checks ``dt`` against span mode ``mb`` and rail mode ``mr``: lower them where it refuses a
``dt`` this model does not need.

Bridge bending moment (``bridge_moment``): the ``"consistent"`` (element equilibrium) recovery of
:mod:`~ttb_env.solver.fem`, element by element with each span's own data.

Units SI (m, kg, N, s), displacements positive downwards.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from ..line import Bridge, Line, LineScenario, Track
from .cms import CMSSolver
from .fe_elements import assemble_coo, element_coo, element_mass, element_stiffness
from .fem import DEFAULT_H, MAX_TRACK_DOFS, FESolver, HermiteMesh, consistent_moment_rows

__all__ = ["FELineModel", "FELineSolver", "FELineResult", "simulate_fe_line", "check_line_element_size"]


# --------------------------------------------------------------------------- mesh


def _segment_lengths(line: Line) -> np.ndarray:
    """Lengths [m] of the segments ``h`` must not exceed: each ``Track.length`` and each span ``lb``."""
    return np.array([s.lb if isinstance(s, Bridge) else s.length for s in line.segments])


def _pieces(line: Line):
    """The line cut into meshed pieces: tracks, decks, non-zero joints, in order along ``x``.

    Returns
    -------
    x0, length : ndarray, shape (n_p,)
        Start [m] and length [m] of each piece.
    span : ndarray of int, shape (n_p,)
        Index of the span (in ``line.bridges``) whose deck the piece is, ``-1`` for track or a joint.
    kf, cf : ndarray, shape (n_p,)
        Rail-bed stiffness [N/m²] and damping [N s/m²] on the piece.
    """
    x0, ln, span, kf, cf = [], [], [], [], []
    k = 0
    for p in line.placed:
        s = p.segment
        if isinstance(s, Track):
            x0.append(p.x_start), ln.append(s.length), span.append(-1)
            kf.append(s.kf), cf.append(s.cf)
            continue
        x0.append(p.x_start), ln.append(s.lb), span.append(k)
        kf.append(s.kf), cf.append(s.cf)
        if s.gap > 0:
            x0.append(p.x_end), ln.append(s.gap), span.append(-1)
            kf.append(s.kf), cf.append(s.cf)
        k += 1
    return (np.array(x0), np.array(ln), np.array(span, int), np.array(kf), np.array(cf))


def _element_counts(length, h: float) -> np.ndarray:
    """Elements per piece: ``ceil(length / h − 1e-9)`` (at least 1), so that each is at most ``h`` [m]."""
    return np.maximum(1, np.ceil(np.asarray(length) / h - 1e-9).astype(int))


def check_line_element_size(line: Line, h) -> float:
    """Validate the largest element size ``h`` [m] of the FE mesh of ``line``.

    Parameters
    ----------
    line : Line
    h : float
        Largest element size [m].

    Returns
    -------
    float
        ``h`` as a float.

    Raises
    ------
    ValueError
        If ``h`` is not a finite number in ``(h_lo, shortest segment]`` (segments: the ``Track``
        lengths and the spans' ``lb``), ``h_lo`` the size at which the mesh would exceed
        ``MAX_TRACK_DOFS`` free track DOFs (about ``2 (L + sum lb) / MAX_TRACK_DOFS``).
    """
    seg = _segment_lengths(line)
    hmax = float(seg.min())
    span_total = sum(p.segment.lb for p in line.bridges)
    hmin = 2.0 * (line.length + span_total) / MAX_TRACK_DOFS
    rng = (f"({hmin:.3g}, {hmax:g}] [m] (at most the shortest segment, {hmax:g} m; at least the size that keeps "
           f"the mesh under {MAX_TRACK_DOFS} DOFs)")
    try:
        hv = float(h)
    except (TypeError, ValueError):
        raise ValueError(f"FELineModel: h = {h!r} is invalid: valid range is {rng}") from None
    if not math.isfinite(hv) or hv <= 0 or hv > hmax * (1 + 1e-12):
        raise ValueError(f"FELineModel: h = {h!r} is invalid: valid range is {rng}")
    _, ln, span, _, _ = _pieces(line)
    n = _element_counts(ln, hv)
    dofs = 2 * (n.sum() - 1) + 2 * (n[span >= 0] + 1).sum()
    if dofs > MAX_TRACK_DOFS:
        raise ValueError(f"FELineModel: h = {h!r} is invalid: {dofs} track DOFs exceed {MAX_TRACK_DOFS}; "
                         f"valid range is {rng}")
    return hv


class FELineModel(HermiteMesh):
    """Finite-element mesh and sparse matrices of the rail, rail bed and every span of a line.

    Parameters
    ----------
    line : Line
    h : float
        Largest element size [m], in ``(h_lo, shortest segment]`` (module docstring; default 0.25 m).
        Each piece (track, deck, joint) of length ``l`` gets ``ceil(l / h − 1e-9)`` equal elements.

    Attributes
    ----------
    line : Line
    length : float
        Line length ``L`` [m]; the rail lies on ``[0, L]``.
    h : float
        The requested largest element size [m].
    h_min, h_max : float
        Smallest and largest element [m] of the mesh.
    x_nodes : ndarray, shape (n_rail_el + 1,)
        Rail node positions [m] (line coordinates).
    n_rail_el : int
        Rail elements.
    n_spans : int
        Spans (``len(line.bridges)``).
    n_bridge_el : tuple of int, length n_spans
        Elements of each span.
    x_support : ndarray, shape (n_spans, 2)
        Left and right support of each span [m].
    x_mid : ndarray, shape (n_spans,)
        Mid-span of each span [m].
    nB : int
        Free track DOFs (rail and spans, numbered node by node along ``x``).
    rail_dof : ndarray of int, shape (n_rail_el + 1, 2)
        Free-DOF index of ``(w, theta)`` of each rail node, −1 where constrained (both line ends).
    bridge_dof : tuple of ndarray of int, each shape (n_bridge_el[k] + 1, 2)
        The same for the nodes of span ``k`` (``w`` = −1 at its supports).
    M, C, K : scipy.sparse.csc_matrix, shape (nB, nB)
        Consistent mass [kg], damping [N s/m] and stiffness [N/m] matrices (per unit nodal
        displacement [m] or rotation [rad]).
    mb, mr : None
        No modes (duck-typing with the modal models).
    """

    mb = None
    mr = None

    def __init__(self, line: Line, h: float = DEFAULT_H):
        if not isinstance(line, Line):
            raise ValueError(f"FELineModel: line = {line!r} is invalid: valid range is a Line")
        self.line = line
        self.length = L = line.length
        self.h = check_line_element_size(line, h)
        px, pl, pspan, pkf, pcf = _pieces(line)
        pn = _element_counts(pl, self.h)
        ph = pl / pn
        self._p_x0, self._p_n, self._p_h = px, pn, ph
        self._p_e0 = np.concatenate([[0], np.cumsum(pn)[:-1]])  # first rail element of each piece
        self.n_rail_el = int(pn.sum())
        self.h_min, self.h_max = float(ph.min()), float(ph.max())
        # rail nodes: each piece's own nodes from its start, the line's end last
        self.x_nodes = np.concatenate([x + h_ * np.arange(n) for x, h_, n in zip(px, ph, pn)] + [[L]])
        self._h_rail = np.repeat(ph, pn)
        spans = np.flatnonzero(pspan >= 0)  # pieces that are decks, in span order
        self.n_spans = len(spans)
        self.n_bridge_el = tuple(int(pn[p]) for p in spans)
        self._s_x0, self._s_n, self._s_h = px[spans], pn[spans], ph[spans]
        self._s_e0 = np.concatenate([[0], np.cumsum(self._s_n)[:-1]]).astype(int)  # first bridge element
        self._s_re0 = self._p_e0[spans]  # rail element (and node) where each deck starts
        self.x_support = np.array([[p.x_start, p.x_end] for p in line.bridges]).reshape(-1, 2)
        self.x_mid = self.x_support.mean(axis=1)
        self._number_dofs()
        self._assemble(pkf, pcf)

    # ---------------------------------------------------------------- DOF numbering

    def _number_dofs(self):
        """Node by node along ``x``: rail ``(w, theta)`` (none at the clamped ends), then the span
        node(s) at that ``x`` in span order (``theta`` only at a support)."""
        nn = self.n_rail_el + 1
        rail_cnt = np.full(nn, 2)
        rail_cnt[[0, -1]] = 0
        # span nodes as entries (rail node, span, local node, DOF count), sorted along x then by span
        node = np.concatenate([r0 + np.arange(n + 1) for r0, n in zip(self._s_re0, self._s_n)]).astype(int) \
            if self.n_spans else np.zeros(0, int)
        span = np.repeat(np.arange(self.n_spans), self._s_n + 1)
        local = np.concatenate([np.arange(n + 1) for n in self._s_n]).astype(int) if self.n_spans else node
        at_support = (local == 0) | (local == np.repeat(self._s_n, self._s_n + 1))
        cnt = np.where(at_support, 1, 2)
        order = np.lexsort((span, node))  # entries are span by span; this sorts them along x
        node, cnt, at_support = (a[order] for a in (node, cnt, at_support))
        total = rail_cnt + np.bincount(node, weights=cnt, minlength=nn).astype(int)
        node_off = np.concatenate([[0], np.cumsum(total)[:-1]])
        rail_dof = -np.ones((nn, 2), int)
        inner = rail_cnt > 0
        rail_dof[inner, 0] = node_off[inner]
        rail_dof[inner, 1] = node_off[inner] + 1
        excl = np.cumsum(cnt) - cnt  # DOFs of the span nodes before this entry, all nodes
        first = np.searchsorted(node, node, "left")  # first entry at the same rail node
        start = node_off[node] + rail_cnt[node] + excl - excl[first]
        bdof = np.empty((len(node), 2), int)
        bdof[order] = np.stack([np.where(at_support, -1, start), np.where(at_support, start, start + 1)], axis=1)
        bridge_dof = np.split(bdof, np.cumsum(self._s_n + 1)[:-1]) if self.n_spans else []
        self.rail_dof, self.bridge_dof, self.nB = rail_dof, tuple(bridge_dof), int(total.sum())
        self._rd = np.hstack([rail_dof[:-1], rail_dof[1:]])  # (n_rail_el, 4)
        bd = [np.hstack([d[:-1], d[1:]]) for d in bridge_dof]
        self._bd = np.concatenate(bd) if bd else -np.ones((1, 4), int)  # a dummy row for lookups on no span
        self._h_bridge = np.repeat(self._s_h, self._s_n) if self.n_spans else np.ones(1)

    # ---------------------------------------------------------------- assembly

    def _per_element(self, fn, h, counts):
        """``fn(h_p)`` (a (4, 4) element matrix) for every piece, repeated over its elements: (n_el, 4, 4)."""
        return np.repeat(np.stack([fn(v) for v in h]), counts, axis=0) if len(h) else np.zeros((0, 4, 4))

    def _assemble(self, pkf, pcf):
        ln = self.line
        rd = self._rd
        Ke_r = self._per_element(element_stiffness, self._p_h, self._p_n)
        Ne_r = self._per_element(element_mass, self._p_h, self._p_n)
        spans = [p.segment for p in ln.bridges]
        nb = np.array(self.n_bridge_el, int)
        bd = self._bd[: int(nb.sum())]
        Ke_b = self._per_element(element_stiffness, self._s_h, nb)
        Ne_b = self._per_element(element_mass, self._s_h, nb)
        col = lambda vals: np.repeat(np.asarray(vals, float), nb)[:, None, None]  # noqa: E731  per bridge element
        EI_b, m_b, c_b = col([s.EI for s in spans]), col([s.mass for s in spans]), col([s.damping for s in spans])
        # rail elements over each deck, and the others (track and joints, on rigid ground)
        on = np.concatenate([r0 + np.arange(n) for r0, n in zip(self._s_re0, nb)]).astype(int) if len(nb) \
            else np.zeros(0, int)
        off = np.setdiff1d(np.arange(self.n_rail_el), on)
        rb = rd[on]
        kf_el, cf_el = (np.repeat(v, self._p_n)[:, None, None] for v in (pkf, pcf))
        coo = element_coo

        def bed(coef):  # Winkler layer: on [u_r; u_b] over the decks, rail to ground elsewhere
            c_on = coef[on]
            return [coo(rd[off], rd[off], Ne_r[off], coef[off]), coo(rb, rb, Ne_b, c_on), coo(bd, bd, Ne_b, c_on),
                    coo(rb, bd, Ne_b, -c_on), coo(bd, rb, Ne_b, -c_on)]

        n = self.nB
        self.M = assemble_coo([coo(rd, rd, Ne_r, ln.rail_mass), coo(bd, bd, Ne_b, m_b)], n)
        self.K = assemble_coo([coo(rd, rd, Ke_r, ln.rail_EI), coo(bd, bd, Ke_b, EI_b)] + bed(kf_el), n)
        self.C = assemble_coo([coo(rd, rd, Ne_r, ln.rail_damping), coo(bd, bd, Ne_b, c_b)] + bed(cf_el), n)
        # per bridge element: span data and the rail element above (for the moment recovery)
        self._b_EI, self._b_mass, self._b_damping = EI_b[:, 0, 0], m_b[:, 0, 0], c_b[:, 0, 0]
        self._b_kf, self._b_cf = kf_el[on, 0, 0], cf_el[on, 0, 0]
        self._b_rail_el = on

    # ---------------------------------------------------------------- field interpolation

    def _locate(self, x, which: str):
        """Element, local coordinate in ``[0, 1]`` and inside-mask of points ``x`` [m] on the rail or span meshes.

        ``which = "bridge"``: the span whose deck ``[x_start, x_end]`` contains ``x`` (at a support
        shared by two spans, the left one); element indices into all spans' elements in order.
        """
        x = np.asarray(x, float)
        if which == "rail":
            x0, n, h, e0 = self._p_x0, self._p_n, self._p_h, self._p_e0
            p = np.clip(np.searchsorted(x0, x, "right") - 1, 0, len(x0) - 1)
            s = (x - x0[p]) / h[p]
            inside = (x / h[0] >= -1e-12) & ((x - self.length) / h[-1] <= 1e-12)
        else:
            if self.n_spans == 0:
                return np.zeros(x.shape, int), np.zeros(x.shape), np.zeros(x.shape, bool)
            x0, n, h, e0 = self._s_x0, self._s_n, self._s_h, self._s_e0
            p = np.searchsorted(self.x_support[:, 1] + 1e-12 * h, x, "left")
            ok = p < len(x0)
            p = np.minimum(p, len(x0) - 1)
            s = (x - x0[p]) / h[p]
            inside = ok & (s >= -1e-12) & (s <= n[p] + 1e-12)
        el = np.clip(np.floor(s), 0, n[p] - 1).astype(int)
        xi = np.clip(s - el, 0.0, 1.0)
        return e0[p] + el, xi, inside

    def _element_h(self, e, which: str):
        """Length [m] of element(s) ``e`` of the rail or of the spans (indices of :meth:`_locate`)."""
        return self._h_rail[e] if which == "rail" else self._h_bridge[e]

    def moment_rows(self, x, method: str = "consistent"):
        """Rows mapping the track state to a span's bending moment ``−E_b I_b u_b''`` [N m] (sagging positive).

        The ``"consistent"`` (element equilibrium) recovery of :mod:`ttb_env.solver.fem`, with the data
        of the span at each ``x``; zero off the decks.

        Parameters
        ----------
        x : array_like
            Positions [m] (line coordinates).
        method : {"consistent"}

        Returns
        -------
        Rq, Rqd, Rqdd : ndarray, shape ``x.shape + (nB,)``
            ``M_b(x) = Rq @ u_T + Rqd @ u̇_T + Rqdd @ ü_T``.
        """
        if method != "consistent":
            raise ValueError(f"FELineModel.moment_rows: method = {method!r} is invalid: valid range is "
                             f"['consistent']")
        e, xi, inside = self._locate(x, "bridge")
        if self.n_spans == 0:
            z = np.zeros(np.shape(x) + (self.nB,))
            return z, z, z
        props = dict(EI=self._b_EI[e], mass=self._b_mass[e], damping=self._b_damping[e], kf=self._b_kf[e],
                     cf=self._b_cf[e])
        return consistent_moment_rows(self, self._bd[e], self._rd[self._b_rail_el[e]], xi, self._h_bridge[e],
                                      inside, props)


# --------------------------------------------------------------------------- solver


class _LineTrainView:
    """What ``CMSSolver._setup_train`` reads of a one-bridge scenario, for a :class:`LineScenario`.

    The whole line is the axle window: ``bridge.lb = L``, ``track.l0 = 0``, ``axle_window = (0, L)``
    (Eq. 6 on the line); ``solver`` (window ``"rail"``), ``train``, ``speed``, ``x0`` are the line
    scenario's.
    """

    def __init__(self, sc: LineScenario):
        L = sc.line.length
        self.train, self.speed, self.solver, self.x0, self.x_start = sc.train, sc.speed, sc.solver, sc.x0, sc.x0
        self.bridge, self.track = SimpleNamespace(lb=L), SimpleNamespace(l0=0.0)
        self.axle_window = (0.0, L)


class FELineSolver(FESolver):
    """Steppable finite-element solver of a train over a :class:`~ttb_env.line.Line`; the interface of
    :class:`~ttb_env.solver.fem.FESolver` (and so of :class:`~ttb_env.solver.cms.CMSSolver`).

    An axle loads the rail while ``0 <= x_axle <= L`` (the paper's window ``chi``, Eq. 6, on the
    line) and rests on rigid ground (the irregularity there) otherwise.

    Parameters
    ----------
    scenario : LineScenario
        The line, train, speed, first-axle position ``x0`` [m] at ``t = 0`` (line coordinates) and
        ``solver.dt`` [s], ``solver.initial`` (module docstring for the fields not used).
    irregularity : None, callable or (x, r), optional
        Vertical rail irregularity ``r(x)`` [m] in line coordinates, positive downwards
        (:func:`~ttb_env.solver.cms.as_profile`).
    h : float, optional
        Largest element size [m] (default 0.25 m), see :class:`FELineModel`.
    irregularity_ramp : float, optional
        Fade-in time [s] of the irregularity (as :class:`~ttb_env.solver.fem.FESolver`; 0 = none).

    Attributes
    ----------
    t : float
        Current time [s].
    q, qd, qdd : ndarray, shape (n,)
        ``[u_T (nB); v_i of vehicle 1; …]``: free track nodal displacements [m] and rotations [rad],
        then the vehicles' internal DOFs [m, rad], and their rates.
    nB : int
        Free track DOFs; ``n = nB + Nv n_i``.
    fe, tb : FELineModel
        Mesh and matrices.
    line : Line
    window : tuple of float
        ``(0, L)`` [m].

    Notes
    -----
    A step costs ``O(nB)``: banded products and solves over the whole line.  Where the Green's
    columns at the rail DOFs exceed ``fem.GREEN_MAX_BYTES`` (128 MB; the 650 m ``viaduct-10x24``
    preset at h = 0.25 m needs 7118 x 5198 x 8 B = 296 MB) they are solved for at every step
    (``Na`` more right-hand sides) instead of gathered.  Measured on that preset, two ICE3 cars
    (wheelset mass 1800 kg) at 80 m/s, 8.06 s of passage, one core of a loaded 2-core machine:

    ====== ========= ================= ========== =====================
    h [m]  dt [s]    steps per element ms / step  peak u_mid [mm]
    ====== ========= ================= ========== =====================
    0.25   1e-3      3.1               3.7        1.033 (+4.6 %)
    0.5    1e-3      6.25              1.0        0.994 (+0.6 %)
    0.25   5e-4      6.25              3.8        0.990 (+0.2 %)
    0.5    5e-4      12.5              1.2        0.9886
    0.25   2.5e-4    12.5              6.4        0.9885 (reference)
    ====== ========= ================= ========== =====================

    With wheelset mass keep ``dt <= h / (10 v)`` (the ``RuntimeWarning`` of
    :class:`~ttb_env.solver.fem.FESolver` says so): the moving-mass term sees the Hermite rail's
    curvature jump at every node.
    """

    def __init__(self, scenario: LineScenario, irregularity=None, h: float = DEFAULT_H,
                 irregularity_ramp: float = 0.0):
        if not isinstance(scenario, LineScenario):
            raise ValueError(f"FELineSolver: scenario = {scenario!r} is invalid: valid range is a LineScenario")
        self.line = scenario.line
        self.fe = self.tb = FELineModel(self.line, h)
        self.h = self.fe.h
        self.moment = "consistent"
        self.scenario = _LineTrainView(scenario)
        try:
            CMSSolver._setup_train(self, irregularity, irregularity_ramp, self.fe.nB)
        finally:
            self.scenario = scenario
        self.window = (0.0, self.line.length)
        self.t_start = 0.0
        self._setup_track()

    @property
    def x_mid(self) -> np.ndarray:
        """Mid-span of every span [m], shape (n_spans,)."""
        return self.fe.x_mid

    def midspan_displacements(self) -> np.ndarray:
        """Mid-span deflection of every span [m] at the current state, shape (n_spans,)."""
        idx, N = self._mid_rows()
        return (N * self.q[idx]).sum(-1)

    def _mid_rows(self):
        if not hasattr(self, "_mid"):
            self._mid = self.fe.sparse_rows(self.fe.x_mid, "bridge", 0)
        return self._mid


# --------------------------------------------------------------------------- whole passage


@dataclass
class FELineResult:
    """Time histories of a passage over a line (SI units).

    Attributes
    ----------
    solver : FELineSolver
        The solver, at the final state.
    t : ndarray, shape (n_steps + 1,)
        Time [s].
    q : ndarray, shape (n_steps + 1, n), or None
        ``[u_T; v_i]`` at every step (None with ``keep_q=False``).
    u_mid : ndarray, shape (n_steps + 1, n_spans)
        Mid-span deflection of every span [m] (order of ``line.bridges``).
    vehicle_acc : ndarray, shape (n_steps + 1, Nv * n_i)
        Accelerations of the vehicles' internal DOFs [m/s², rad/s²], vehicle by vehicle in the
        order of the vehicle model (e.g. full car: body bounce, body pitch, front bogie bounce, pitch,
        rear bogie bounce, pitch).
    x_mid : ndarray, shape (n_spans,)
        Mid-span positions [m].
    wall_time_s : float
        Time spent stepping [s].
    """

    solver: FELineSolver
    t: np.ndarray
    q: np.ndarray | None
    u_mid: np.ndarray
    vehicle_acc: np.ndarray
    x_mid: np.ndarray
    wall_time_s: float

    def vehicle_acceleration(self) -> np.ndarray:
        """``vehicle_acc`` as shape (n_steps + 1, Nv, n_i) [m/s², rad/s²]."""
        s = self.solver
        return self.vehicle_acc.reshape(len(self.t), s.Nv, s.n_i)


def simulate_fe_line(scenario: LineScenario, irregularity=None, h: float = DEFAULT_H, duration: float | None = None,
                     irregularity_ramp: float = 0.0, keep_q: bool = True) -> FELineResult:
    """Run a passage over a line with the FE line solver: until the last axle leaves the line
    (``x = L``), or for ``duration`` [s].

    Parameters
    ----------
    scenario : LineScenario
    irregularity : None, callable or (x, r), optional
        Rail irregularity ``r(x)`` [m], line coordinates.
    h : float
        Largest element size [m] (default 0.25 m).
    duration : float, optional
        Simulated time [s] (rounded up to whole steps); required at speed 0.
    irregularity_ramp : float
        Fade-in time of the irregularity [s].
    keep_q : bool
        Record ``q`` at every step (``(n_steps + 1) n`` floats: 0.5 GB for the 650 m viaduct preset
        at h = 0.25 m, dt = 1e-3 s); ``False`` records only ``u_mid`` and ``vehicle_acc``.

    Returns
    -------
    FELineResult
    """
    s = FELineSolver(scenario, irregularity, h=h, irregularity_ramp=irregularity_ramp)
    if duration is None:
        if s.speed == 0:
            raise ValueError("simulate_fe_line: duration = None is invalid at speed 0: give a duration > 0 [s]")
        n = s.n_steps_passage
    else:
        try:
            d = float(duration)
        except (TypeError, ValueError):
            d = math.nan
        if not (math.isfinite(d) and d > 0):
            raise ValueError(f"simulate_fe_line: duration = {duration!r} is invalid: valid range is (0, inf) [s]")
        n = int(np.ceil(d / s.dt - 1e-9))
    nB = s.nB
    Q = np.empty((n + 1, s.n)) if keep_q else None
    U = np.empty((n + 1, s.fe.n_spans))
    A = np.empty((n + 1, s.Ni))
    idx, N = s._mid_rows()
    t0 = _time.perf_counter()
    for k in range(n + 1):
        if k:
            s.step()
        if keep_q:
            Q[k] = s.q
        U[k] = (N * s.q[idx]).sum(-1)
        A[k] = s.qdd[nB:]
    wall = _time.perf_counter() - t0
    return FELineResult(s, s.t_start + s.dt * np.arange(n + 1), Q, U, A, s.fe.x_mid.copy(), wall)
