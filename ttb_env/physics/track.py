"""Reduced track–bridge matrices ``M_B, C_B, K_B`` of Eq. (18) (method.md §3, Appendix A).

All integrals are evaluated by composite Gauss–Legendre quadrature on panels of at
most 0.5 m aligned with the bridge supports (where ``psi''''`` and the rail-bed
coupling jump), which is exact to round-off for the smooth integrands on each
segment.  Unknowns ``q_B = [q_b (mb); q_r (mr)]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..blas import one_thread
from ..params import BridgeParams, TrackParams
from .beams import BridgeModes, PseudoStatic, RailModes

PANEL_LENGTH = 0.5  #: longest quadrature panel [m]


def gauss_panels(a: float, b: float, n_quad: int, panel: float = PANEL_LENGTH):
    """Composite Gauss–Legendre nodes and weights on ``[a, b]``, shapes (N,), (N,)."""
    n_pan = max(1, int(np.ceil((b - a) / panel - 1e-9)))
    edges = np.linspace(a, b, n_pan + 1)
    t, w = np.polynomial.legendre.leggauss(n_quad)
    h = 0.5 * np.diff(edges)[:, None]
    mid = 0.5 * (edges[:-1] + edges[1:])[:, None]
    return (mid + h * t).ravel(), (h * w).ravel()


def integral(f, g, w):
    """``∫ f g^T`` by the quadrature weights ``w``: (N, m) x (N, n) -> (m, n).  A product over thousands of
    nodes: call it under :func:`ttb_env.blas.one_thread` (the same sums for every BLAS thread count)."""
    return (f * w[:, None]).T @ g


@dataclass
class TrackBridgeModel:
    """Modal bases plus the reduced matrices of the track–bridge substructure.

    Attributes
    ----------
    phi_b, phi_r, psi : callables
        Bases (``x``, ``nu``) -> array ``x.shape + (m,)``.
    M_B, C_B, K_B : ndarray, shape (mb + mr, mb + mr)
        Reduced mass [-], damping [1/s] and stiffness [1/s²] matrices (Eq. 18).
    K_cross : ndarray, shape (mb, mr)
        The stiffness cross term, computed from its definition; zero up to the
        accuracy of ``psi`` (a check, not used in the solver).
    dK_b_alt : ndarray, shape (mb, mb)
        ``kf ∫_0^lb phi_b phi_b^T − ∫ (EI psi'' psi''^T + kf psi psi^T)``: the
        symmetric form of ``dK_b`` (a check).
    """

    bridge: BridgeParams
    track: TrackParams
    mb: int
    mr: int
    n_quad: int = 12

    def __post_init__(self):
        b, t = self.bridge, self.track
        self.lb, self.l0 = b.lb, t.l0
        self.phi_b = BridgeModes(b.lb, b.EI, b.mass, self.mb)
        self.phi_r = RailModes(t.l0, b.lb + 2 * t.l0, t.EI, t.mass, t.kf, self.mr)
        self.psi = PseudoStatic(self.phi_b, t.l0, t.EI, t.kf)
        self._assemble()

    @property
    def nB(self) -> int:
        return self.mb + self.mr

    @one_thread
    def _assemble(self):
        b, t, mb = self.bridge, self.track, self.mb
        xL, wL = gauss_panels(-t.l0, 0.0, self.n_quad)
        xB, wB = gauss_panels(0.0, b.lb, self.n_quad)
        xR, wR = gauss_panels(b.lb, b.lb + t.l0, self.n_quad)
        xO, wO = np.concatenate([xL, xR]), np.concatenate([wL, wR])
        x_all, w_all = np.concatenate([xL, xB, xR]), np.concatenate([wL, wB, wR])

        pb_B = self.phi_b(xB)
        ps_B, ps_O, ps_all = self.psi(xB), self.psi(xO), self.psi(x_all)
        pr_B, pr_all = self.phi_r(xB), self.phi_r(x_all)

        mr_, cr_, kf, cf = t.mass, t.damping, t.kf, t.cf
        dM_b = mr_ * integral(ps_all, ps_all, w_all)
        M_br = mr_ * integral(ps_all, pr_all, w_all)
        N_b = b.damping * integral(pb_B, pb_B, wB)
        d = pb_B - ps_B
        dC_b = cf * integral(d, d, wB) + cf * integral(ps_O, ps_O, wO) + cr_ * integral(ps_all, ps_all, w_all)
        C_br = -cf * integral(pb_B, pr_B, wB) + (cf + cr_) * integral(ps_all, pr_all, w_all)
        N_r = (cf + cr_) * integral(pr_all, pr_all, w_all)
        dK_b = kf * integral(pb_B, pb_B, wB) - kf * integral(pb_B, ps_B, wB)

        self.dK_b = dK_b
        self.dK_b_alt = (kf * integral(pb_B, pb_B, wB)
                         - t.EI * integral(self.psi(x_all, 2), self.psi(x_all, 2), w_all)
                         - kf * integral(ps_all, ps_all, w_all))
        self.K_cross = (t.EI * integral(self.psi(x_all, 2), self.phi_r(x_all, 2), w_all)
                        + kf * integral(ps_all, pr_all, w_all) - kf * integral(pb_B, pr_B, wB))

        om_b, om_r = self.phi_b.omega, self.phi_r.omega
        self.M_B = np.block([[np.eye(mb) + dM_b, M_br], [M_br.T, np.eye(self.mr)]])
        self.C_B = np.block([[N_b + dC_b, C_br], [C_br.T, N_r]])
        K_bb = np.diag(om_b**2) + 0.5 * (dK_b + dK_b.T)  # symmetric part; the skew part is quadrature round-off
        self.K_B = np.block([[K_bb, np.zeros((mb, self.mr))], [np.zeros((self.mr, mb)), np.diag(om_r**2)]])

    # ---------------------------------------------------------------- field recovery

    def shape_rail(self, x, nu: int = 0) -> np.ndarray:
        """Row(s) ``[psi^(nu)(x)^T, phi_r^(nu)(x)^T]`` mapping ``q_B`` to ``u_r^(nu)(x)``, shape x.shape + (nB,)."""
        return np.concatenate([self.psi(x, nu), self.phi_r(x, nu)], axis=-1)

    def shape_rail_derivatives(self, x, nus=(0, 1, 2)) -> list:
        """``[shape_rail(x, nu) for nu in nus]``, evaluating the rail modes' transcendentals once."""
        pr = self.phi_r.derivatives(x, nus)
        return [np.concatenate([self.psi(x, nu), p], axis=-1) for nu, p in zip(nus, pr)]

    def shape_bridge(self, x, nu: int = 0) -> np.ndarray:
        """Row(s) ``[phi_b^(nu)(x)^T, 0]`` mapping ``q_B`` to ``u_b^(nu)(x)``, shape x.shape + (nB,)."""
        pb = self.phi_b(x, nu)
        return np.concatenate([pb, np.zeros(pb.shape[:-1] + (self.mr,))], axis=-1)

    def shape_moment(self, x) -> np.ndarray:
        """Row(s) mapping ``q_B`` to the bridge bending moment ``−E_b I_b u_b''`` [N m] (sagging +)."""
        return -self.bridge.EI * self.shape_bridge(x, 2)
