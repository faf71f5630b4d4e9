"""Reduced track matrices of a line: several spans under one rail (method.md §9).

The generalisation of :mod:`ttb_env.physics.track` (one span, Eq. 18) to a
:class:`~ttb_env.line.Line`: every span ``j`` has its own ``mb`` modes ``phi_b^(j)`` and
pseudo-static shapes ``psi^(j)`` (Eq. 14 on the rail around it), the rail has one set of
``mr`` modes ``phi_r``, and the rail displacement is

    u_r(x, t) = phi_r(x)^T q_r + sum_j psi^(j)(x - x_j)^T q_b^(j)        (9, one term per span)

The integrals of §3 then hold block by block (method.md §9): ``M``, ``C`` and ``K`` couple a
span with the rail and with its neighbours (whose ``psi`` overlap), and the stiffness cross
terms rail–span vanish as for one span.

Two rail bases (``LineScenario.rail``):

``"clamped"``  the clamped–clamped modes of the rail of the whole line (one span between two
               approaches is the paper's model; every span is always in the model);
``"ring"``     the Fourier modes of a rail ring of circumference ``P`` laid along the line
               (``phi_r(x + P) = phi_r(x)``: the rail ahead of the train wraps round to the rail far
               behind it, where both are at rest).  The modes are exact for a uniform bed and
               invariant under translation: nothing is re-anchored as the train advances.  Only the
               spans near the train are in the model (:meth:`LineTrackModel.active_key`), in a fixed
               number of slots; a span enters at rest and leaves with its state dropped.

Coordinates ``x`` [m] are the line's.  Unknowns ``q_B = [q_b of slot 0; ...; q_b of slot S-1; q_r]``;
span ``j`` occupies slot ``j mod S`` while it is in the model.
"""

from __future__ import annotations

import math

import numpy as np

from ..line import LineScenario
from .beams import BridgeModes, PseudoStatic, RailModes
from ..blas import one_thread
from .track import gauss_panels, integral


class RingModes:
    """Mass-normalised modes of a rail ring of circumference ``P`` [m] on a uniform bed.

    Mode ``i`` (``i = 0 .. mr-1``) has harmonic ``n = (i + 1) // 2`` and wavenumber ``k = 2 pi n / P``:
    ``1/sqrt(mass P)`` for ``i = 0``, ``sqrt(2 / (mass P)) cos(k x)`` for odd ``i`` and ``... sin(k x)`` for
    even ``i > 0``; ``omega_i² = (EI k⁴ + kf) / mass`` (exact: the ring on a uniform bed has these modes).
    """

    def __init__(self, P: float, EI: float, mass: float, kf: float, mr: int):
        self.P, self.EI, self.mass, self.kf, self.mr = float(P), float(EI), float(mass), float(kf), int(mr)
        i = np.arange(self.mr)
        n = (i + 1) // 2
        self.k = 2.0 * math.pi * n / self.P
        self._sin = (i % 2 == 0) & (i > 0)
        self._amp = np.where(n == 0, 1.0 / math.sqrt(mass * P), math.sqrt(2.0 / (mass * P)))

    @property
    def omega(self) -> np.ndarray:
        """Circular frequencies [rad/s], shape (mr,)."""
        return np.sqrt((self.EI * self.k**4 + self.kf) / self.mass)

    def derivatives(self, x, nus=(0, 1, 2)) -> list:
        """``[phi_r^(nu)(x) for nu in nus]``, each shape ``x.shape + (mr,)``."""
        theta = self.k * np.mod(np.asarray(x, dtype=float), self.P)[..., None]
        c, s = np.cos(theta), np.sin(theta)
        out = []
        for nu in nus:
            cn, sn = [(c, s), (-s, c), (-c, -s), (s, -c)][nu % 4]  # cos, sin of theta + nu pi/2
            out.append(np.where(self._sin, sn, cn) * (self._amp * self.k**nu))
        return out

    def __call__(self, x, nu: int = 0) -> np.ndarray:
        return self.derivatives(x, (nu,))[0]


class _Span:
    """One span on the line: its modes, its ``psi`` and the support ``[a, b]`` of ``psi`` [m]."""

    def __init__(self, j, placed, mb, rail_EI, kf, left, right):
        b = placed.segment
        self.j, self.placed, self.bridge = j, placed, b
        self.xs, self.xe = placed.x_start, placed.x_end
        self.modes = BridgeModes(b.lb, b.EI, b.mass, mb)
        self.psi = PseudoStatic(self.modes, left, rail_EI, kf, right)
        self.a, self.b = self.xs - left, self.xe + right


def _panels(edges, n_quad):
    """Gauss–Legendre nodes and weights on the sorted breakpoints ``edges`` (panels of at most 0.5 m each)."""
    parts = [gauss_panels(lo, hi, n_quad) for lo, hi in zip(edges[:-1], edges[1:]) if hi > lo]
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


class LineTrackModel:
    """Spans, rail basis and their reduced matrices for a :class:`~ttb_env.line.LineScenario`.

    Parameters
    ----------
    scenario : LineScenario
        Line, rail model (``"clamped"`` or ``"ring"``), ``solver.mb`` modes per span, ``solver.mr``
        rail modes, ``solver.n_quad`` Gauss points per 0.5 m panel, ``lead``/``trail`` (ring).

    Attributes
    ----------
    phi_r : RailModes or RingModes
        The rail basis.
    spans : list
        Every span of the line, in order.
    n_slots : int
        Span slots in ``q_B`` (the most spans in the model at once; at least 1).
    """

    def __init__(self, scenario: LineScenario):
        if not isinstance(scenario, LineScenario):
            raise ValueError(f"LineTrackModel: scenario = {scenario!r} is invalid: valid is a LineScenario")
        self.scenario = sc = scenario
        line, sp = sc.line, sc.solver
        bed = line.segments[0]
        self.EI, self.m_r, self.c_r = line.rail_EI, line.rail_mass, line.rail_damping
        self.kf, self.cf = bed.kf, bed.cf
        self.mb_span, self.mr, self.n_quad = sp.mb, sp.mr, sp.n_quad
        L, Lpsi = line.length, sc.L_psi
        self.ring = sc.rail == "ring"
        if self.ring:
            self.phi_r = RingModes(sc.P, self.EI, self.m_r, self.kf, self.mr)
        else:
            self.phi_r = RailModes(0.0, L, self.EI, self.m_r, self.kf, self.mr)
        self.spans = []
        for j, p in enumerate(line.bridges):
            left = Lpsi if self.ring else min(Lpsi, p.x_start)
            right = Lpsi if self.ring else min(Lpsi, L - p.x_end)
            self.spans.append(_Span(j, p, self.mb_span, self.EI, self.kf, left, right))
        # a span is in the model while the first axle's x is in [on_j, off_j] (ring) - always (clamped)
        Lt = sc.train.length
        self._on = np.array([s.a - sc.lead for s in self.spans], float)
        self._off = np.array([s.b + Lt + sc.trail for s in self.spans], float)
        self.n_slots = max(1, self._most_at_once())
        self._blocks, self._pairs, self._configs = {}, {}, {}

    @property
    def mb(self) -> int:
        """Span DOFs in ``q_B``: ``n_slots * solver.mb``."""
        return self.n_slots * self.mb_span

    @property
    def nB(self) -> int:
        """Track DOFs ``mb + mr`` (the same in every configuration)."""
        return self.mb + self.mr

    # ---------------------------------------------------------------- which spans are in the model

    def _most_at_once(self) -> int:
        if not self.ring:
            return len(self.spans)
        j0, j1 = self.active_ranges(self._on)
        return int((j1 - j0).max(initial=0))

    def active_ranges(self, x_front):
        """``(j0, j1 + 1)`` as two int arrays of ``x_front``'s shape: the spans in the model with the first axle at
        ``x_front`` [m] (the one rule: span ``j`` is in while ``on_j <= x_front <= off_j``)."""
        x = np.asarray(x_front, float)
        if not self.ring:
            return np.zeros(x.shape, np.int64), np.full(x.shape, len(self.spans), np.int64)
        j0 = np.searchsorted(self._off, x, "left")                 # first span not yet left
        return j0, np.maximum(j0, np.searchsorted(self._on, x, "right"))  # spans already entered

    def active_key(self, x_front: float) -> tuple:
        """Key of the configuration with the first axle at ``x_front`` [m]: the indices of the spans in the
        model, ``(j0, j1 + 1)`` (empty when ``j0 == j1 + 1``)."""
        j0, j1 = self.active_ranges(x_front)
        return int(j0), int(j1)

    def changed_slots(self, old_key: tuple, new_key: tuple) -> list:
        """Rows of ``q_B`` whose span changes between two configurations (the spans leaving and entering)."""
        return [self.slot(j) for j in sorted(set(range(*old_key)) ^ set(range(*new_key)))]

    def slot(self, j: int) -> slice:
        """Rows of span ``j`` in ``q_B`` while it is in the model."""
        s = (j % self.n_slots) * self.mb_span
        return slice(s, s + self.mb_span)

    # ---------------------------------------------------------------- integrals

    @one_thread
    def span_blocks(self, j: int) -> dict:
        """Blocks of span ``j`` alone (method.md §9), as in :class:`~ttb_env.physics.track.TrackBridgeModel`:
        ``M`` (mb, mb) [-], ``M_r`` (mb, mr), ``C``, ``C_r`` [1/s], ``K`` [1/s²], ``K_cross`` (mb, mr) (a check:
        zero up to the accuracy of ``psi``)."""
        if j in self._blocks:
            return self._blocks[j]
        s, nq = self.spans[j], self.n_quad
        xL, wL = gauss_panels(s.a, s.xs, nq)
        xB, wB = gauss_panels(s.xs, s.xe, nq)
        xR, wR = gauss_panels(s.xe, s.b, nq)
        xO, wO = np.concatenate([xL, xR]), np.concatenate([wL, wR])
        xA, wA = np.concatenate([xL, xB, xR]), np.concatenate([wL, wB, wR])
        pb_B = s.modes(xB - s.xs)
        ps_B, ps_O, ps_A = s.psi(xB - s.xs), s.psi(xO - s.xs), s.psi(xA - s.xs)
        pr_B, pr_A = self.phi_r(xB), self.phi_r(xA)
        kf, cf, cr, mr_ = self.kf, self.cf, self.c_r, self.m_r
        d = pb_B - ps_B
        dK = kf * integral(pb_B, pb_B, wB) - kf * integral(pb_B, ps_B, wB)
        out = {
            "M": np.eye(self.mb_span) + mr_ * integral(ps_A, ps_A, wA),
            "M_r": mr_ * integral(ps_A, pr_A, wA),
            "C": (s.bridge.damping * integral(pb_B, pb_B, wB) + cf * integral(d, d, wB)
                  + cf * integral(ps_O, ps_O, wO) + cr * integral(ps_A, ps_A, wA)),
            "C_r": -cf * integral(pb_B, pr_B, wB) + (cf + cr) * integral(ps_A, pr_A, wA),
            "K": np.diag(s.modes.omega**2) + 0.5 * (dK + dK.T),
            "K_cross": (self.EI * integral(s.psi(xA - s.xs, 2), self.phi_r(xA, 2), wA)
                        + kf * integral(ps_A, pr_A, wA) - kf * integral(pb_B, pr_B, wB)),
        }
        self._blocks[j] = out
        return out

    @one_thread
    def pair_blocks(self, j: int, l: int):
        """Coupling blocks of spans ``j < l`` whose ``psi`` overlap (``None`` if they do not): ``M``, ``C``,
        ``K`` (mb, mb), rows span ``j``, columns span ``l``; ``K_skew`` the asymmetry of the two forms of
        ``K`` (a check)."""
        key = (j, l)
        if key in self._pairs:
            return self._pairs[key]
        sj, sl = self.spans[j], self.spans[l]
        lo, hi = sl.a, sj.b
        if hi <= lo:
            self._pairs[key] = None
            return None
        edges = sorted({lo, hi, *(e for e in (sj.xs, sj.xe, sl.xs, sl.xe) if lo < e < hi)})
        x, w = _panels(edges, self.n_quad)
        pj, pl = sj.psi(x - sj.xs), sl.psi(x - sl.xs)
        wj, wl = sj.modes(x - sj.xs), sl.modes(x - sl.xs)   # W phi_b: zero off each deck
        kf, cf, cr = self.kf, self.cf, self.c_r
        K1 = -kf * integral(wj, pl, w)
        K2 = -kf * integral(pj, wl, w)   # the transpose of the (l, j) form
        out = {"M": self.m_r * integral(pj, pl, w),
               "C": cf * integral(wj - pj, wl - pl, w) + cr * integral(pj, pl, w),
               "K": 0.5 * (K1 + K2), "K_skew": 0.5 * (K1 - K2)}
        self._pairs[key] = out
        return out

    @one_thread
    def _rail_damping(self) -> np.ndarray:
        """``N_r = (cf + c_r) ∫ phi_r phi_r^T`` [1/s]: analytic on the ring, by quadrature on the clamped rail."""
        if self.ring:
            return (self.cf + self.c_r) / self.m_r * np.eye(self.mr)
        edges = sorted({0.0, self.scenario.line.length, *(e for s in self.spans for e in (s.xs, s.xe))})
        x, w = _panels(edges, self.n_quad)
        pr = self.phi_r(x)
        return (self.cf + self.c_r) * integral(pr, pr, w)

    # ---------------------------------------------------------------- configurations

    def configuration(self, key: tuple) -> "LineConfiguration":
        """The reduced model with the spans ``range(*key)`` in the model (cached)."""
        if key not in self._configs:
            self._configs[key] = LineConfiguration(self, key)
        return self._configs[key]


class LineConfiguration:
    """The track model with a given set of spans in it: the interface of
    :class:`~ttb_env.physics.track.TrackBridgeModel` that the solver uses.

    Attributes
    ----------
    key : tuple
        ``(j0, j1 + 1)``: the spans in the model.
    mb : int
        Span DOFs in ``q_B`` (``n_slots * solver.mb``; slots of spans not in the model stay at zero).
    mr, nB : int
        Rail modes; ``mb + mr``.
    M_B, C_B, K_B : ndarray, shape (nB, nB)
        Reduced mass [-], damping [1/s] and stiffness [1/s²] matrices.
    """

    def __init__(self, model: LineTrackModel, key: tuple):
        self.model, self.key = model, key
        self.active = list(range(*key))
        mbs, mr = model.mb_span, model.mr
        self.mb, self.mr = model.n_slots * mbs, mr
        self.nB = nB = self.mb + mr
        rail = slice(self.mb, nB)
        M, C, K = np.eye(nB), np.zeros((nB, nB)), np.zeros((nB, nB))
        om2 = model.spans[0].modes.omega**2 if model.spans else np.ones(mbs)
        for s in range(model.n_slots):  # empty slots: decoupled unit oscillators at rest
            K[s * mbs:(s + 1) * mbs, s * mbs:(s + 1) * mbs] = np.diag(om2)
        for j in self.active:
            b, sj = model.span_blocks(j), model.slot(j)
            M[sj, sj], C[sj, sj], K[sj, sj] = b["M"], b["C"], b["K"]
            M[sj, rail], C[sj, rail] = b["M_r"], b["C_r"]
            M[rail, sj], C[rail, sj] = b["M_r"].T, b["C_r"].T
            for l in self.active:
                p = model.pair_blocks(j, l) if l > j else None
                if p is None:
                    continue
                sl = model.slot(l)
                for A, name in ((M, "M"), (C, "C"), (K, "K")):
                    A[sj, sl], A[sl, sj] = p[name], p[name].T
        C[rail, rail] = model._rail_damping()
        K[rail, rail] = np.diag(model.phi_r.omega**2)
        self.M_B, self.C_B, self.K_B = M, C, K

    def _span_columns(self, x, nu, which):
        x = np.asarray(x, dtype=float)
        out = np.zeros(x.shape + (self.mb,))
        for j in self.active:
            s = self.model.spans[j]
            out[..., self.model.slot(j)] = (s.psi if which == "psi" else s.modes)(x - s.xs, nu)
        return out

    def shape_rail(self, x, nu: int = 0) -> np.ndarray:
        """Rows ``[psi^(nu) of every slot, phi_r^(nu)](x)`` mapping ``q_B`` to ``u_r^(nu)(x)``, shape x.shape + (nB,)."""
        return self.shape_rail_derivatives(x, (nu,))[0]

    def shape_rail_derivatives(self, x, nus=(0, 1, 2)) -> list:
        """``[shape_rail(x, nu) for nu in nus]``."""
        pr = self.model.phi_r.derivatives(x, nus)
        return [np.concatenate([self._span_columns(x, nu, "psi"), p], axis=-1) for nu, p in zip(nus, pr)]

    def shape_bridge(self, x, nu: int = 0) -> np.ndarray:
        """Rows mapping ``q_B`` to the deck displacement ``u_b^(nu)(x)`` of the span under ``x``, shape x.shape + (nB,)."""
        pb = self._span_columns(x, nu, "modes")
        return np.concatenate([pb, np.zeros(pb.shape[:-1] + (self.mr,))], axis=-1)

    def shape_moment(self, x) -> np.ndarray:
        """Rows mapping ``q_B`` to the bending moment ``−E_b I_b u_b''`` [N m] (sagging +) of the span under ``x``."""
        x = np.asarray(x, dtype=float)
        out = np.zeros(x.shape + (self.nB,))
        for j in self.active:
            s = self.model.spans[j]
            out[..., self.model.slot(j)] = -s.bridge.EI * s.modes(x - s.xs, 2)
        return out
