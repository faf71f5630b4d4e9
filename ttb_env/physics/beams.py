"""Modal bases of the bridge and the rail, and the pseudo-static shapes ``psi`` (method.md §2).

Coordinates: ``x`` [m] along the track from the left bridge support; the bridge
spans ``[0, lb]``, the rail ``[-l0, lb + l0]`` (length ``lr = lb + 2 l0``).
Displacements are positive downwards.  Every function takes an array ``x`` of
any shape and returns an array of shape ``x.shape + (m,)`` (one column per mode);
``nu`` is the order of the derivative with respect to ``x`` (0..4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

# --------------------------------------------------------------------------- bridge


@dataclass(frozen=True)
class BridgeModes:
    """Mass-normalised modes of a simply supported beam.

    ``phi_b,i(x) = sqrt(2 / (mass lb)) sin(i pi x / lb)`` on ``[0, lb]`` (zero outside),
    ``omega_b,i = (i pi / lb)² sqrt(EI / mass)`` [rad/s].
    """

    lb: float
    EI: float
    mass: float
    mb: int

    @property
    def k(self) -> np.ndarray:
        """Wavenumbers ``i pi / lb`` [1/m], shape (mb,)."""
        return np.arange(1, self.mb + 1) * math.pi / self.lb

    @property
    def omega(self) -> np.ndarray:
        """Circular frequencies [rad/s], shape (mb,)."""
        return self.k**2 * math.sqrt(self.EI / self.mass)

    def __call__(self, x, nu: int = 0) -> np.ndarray:
        x = np.asarray(x, dtype=float)[..., None]
        k = self.k
        amp = math.sqrt(2.0 / (self.mass * self.lb)) * k**nu
        # d^nu/dx^nu sin(kx) = k^nu sin(kx + nu pi/2)
        out = amp * np.sin(k * x + nu * math.pi / 2)
        return np.where((x >= 0.0) & (x <= self.lb), out, 0.0)


# --------------------------------------------------------------------------- rail


def clamped_clamped_roots(m: int) -> np.ndarray:
    """First ``m`` positive roots ``beta_i lr`` of ``cos(z) cosh(z) = 1``.

    Solved as ``cos z = sech z`` (no overflow) in ``(i pi, (i + 1) pi)``.
    """
    f = lambda z: math.cos(z) - 2.0 / (math.exp(z) + math.exp(-z)) if z < 700 else math.cos(z)
    return np.array([brentq(f, i * math.pi, (i + 1) * math.pi, xtol=1e-14, rtol=1e-15) for i in range(1, m + 1)])


@dataclass(frozen=True)
class RailModes:
    """Mass-normalised clamped–clamped modes of the rail on its bed (Eqs. 11–12).

    With ``s = x + l0`` and ``z = beta s``, the classic shape
    ``cosh z − cos z − sigma (sinh z − sin z)`` is evaluated in the exponentially
    scaled form ``(1 + sigma)/2 e^(−z) + (1 − sigma)/2 e^(z) − cos z + sigma sin z``
    with ``(1 − sigma) e^z`` written through ``e^(z − beta lr)``, so that it is exact
    for any number of modes.  ``∫ shape² ds = lr``, hence the factor ``1/sqrt(mass lr)``.
    ``omega_r,i² = (EI beta_i⁴ + kf) / mass``.
    """

    l0: float
    lr: float
    EI: float
    mass: float
    kf: float
    mr: int

    def __post_init__(self):
        bl = clamped_clamped_roots(self.mr)
        e1, e2 = np.exp(-bl), np.exp(-2 * bl)
        den = 1.0 - e2 - 2.0 * np.sin(bl) * e1  # 2 e^{-bl} (sinh bl − sin bl)
        object.__setattr__(self, "_beta", bl / self.lr)
        object.__setattr__(self, "_sigma", (1.0 + e2 - 2.0 * np.cos(bl) * e1) / den)
        # (1 − sigma) e^{z} = c_plus e^{z − bl}
        object.__setattr__(self, "_c_plus", 2.0 * (np.cos(bl) - np.sin(bl) - e1) / den)

    @property
    def beta(self) -> np.ndarray:
        """Wavenumbers ``beta_i`` [1/m], shape (mr,)."""
        return self._beta

    @property
    def omega(self) -> np.ndarray:
        """Circular frequencies [rad/s], shape (mr,)."""
        return np.sqrt((self.EI * self._beta**4 + self.kf) / self.mass)

    def derivatives(self, x, nus=(0, 1, 2)) -> list:
        """``[phi_r^(nu)(x) for nu in nus]`` sharing one evaluation of the exponentials and sines."""
        x = np.asarray(x, dtype=float)[..., None]
        b, sig = self._beta, self._sigma
        s = x + self.l0
        inside = (s >= 0.0) & (s <= self.lr)
        z = b * np.clip(s, 0.0, self.lr)
        em, ep = np.exp(-z), np.exp(z - b * self.lr)
        c, sn = np.cos(z), np.sin(z)
        norm = 1.0 / math.sqrt(self.mass * self.lr)
        out = []
        for nu in nus:
            # cos(z + nu pi/2), sin(z + nu pi/2) by quarter-turn rotation
            cn, snn = [(c, sn), (-sn, c), (-c, -sn), (sn, -c)][nu % 4]
            shape = 0.5 * (1.0 + sig) * (-1.0) ** nu * em + 0.5 * self._c_plus * ep - cn + sig * snn
            out.append(np.where(inside, shape * (b**nu * norm), 0.0))
        return out

    def __call__(self, x, nu: int = 0) -> np.ndarray:
        x = np.asarray(x, dtype=float)[..., None]
        b, sig = self._beta, self._sigma
        s = x + self.l0
        inside = (s >= 0.0) & (s <= self.lr)
        s = np.clip(s, 0.0, self.lr)
        z = b * s
        bl = b * self.lr
        sgn = (-1.0) ** nu
        shape = (0.5 * (1.0 + sig) * sgn * np.exp(-z)
                 + 0.5 * self._c_plus * np.exp(z - bl)
                 - np.cos(z + nu * math.pi / 2)
                 + sig * np.sin(z + nu * math.pi / 2))
        out = shape * b**nu / math.sqrt(self.mass * self.lr)
        return np.where(inside, out, 0.0)


# --------------------------------------------------------------------------- psi


@dataclass(frozen=True)
class PseudoStatic:
    """Pseudo-static shape functions ``psi_i`` of Eq. (14), in closed form per segment.

    ``EI psi'''' + kf psi = kf phi_b,i W(x)`` on ``[-l0, lb + l0]`` with
    ``psi = psi' = 0`` at both ends (``lb + l0_right`` if given).  On each of the three segments (left approach,
    bridge, right approach) ``psi`` is a particular solution (on the bridge
    ``kf phi_b / (EI k⁴ + kf)``) plus ``Re/Im`` of ``e^{(±1 + i) lam (x − anchor)}``,
    each exponential anchored at the segment end where it is largest, so that
    nothing overflows; ``lam = (kf / 4 EI)^(1/4)``.  The 12 constants per mode
    follow from the 4 end conditions and the continuity of ``psi .. psi'''`` at
    ``x = 0`` and ``x = lb``.
    """

    bridge: BridgeModes
    l0: float
    EI: float
    kf: float
    l0_right: float | None = None  #: rail beyond the right support [m] if not ``l0`` (a span on a line)

    @property
    def lr_right(self) -> float:
        """Rail beyond the right support [m]."""
        return self.l0 if self.l0_right is None else self.l0_right

    def __post_init__(self):
        lam = (self.kf / (4.0 * self.EI)) ** 0.25
        lb, l0, l1 = self.bridge.lb, self.l0, self.lr_right
        segs = np.array([[-l0, 0.0], [0.0, lb], [lb, lb + l1]])
        mb = self.bridge.mb
        k = self.bridge.k
        amp = math.sqrt(2.0 / (self.bridge.mass * lb)) * self.kf / (self.EI * k**4 + self.kf)
        object.__setattr__(self, "_lam", lam)
        object.__setattr__(self, "_segs", segs)
        object.__setattr__(self, "_amp", amp)
        # unknowns per mode: for segment s, [Re e-, Im e-, Re e+, Im e+]

        def basis(seg, x, nu):
            """Row of the 12 unknowns' contributions to psi^(nu)(x) inside segment seg."""
            r = np.zeros(12)
            r[4 * seg: 4 * seg + 4] = self._basis(seg, np.array(x), nu)
            return r

        A = np.zeros((12, 12))
        B = np.zeros((12, mb))
        n = 0
        for nu in (0, 1):  # clamped ends
            A[n] = basis(0, -l0, nu); n += 1
            A[n] = basis(2, lb + l1, nu); n += 1
        for nu in range(4):  # continuity at 0 and lb (particular part on the bridge moves to the rhs)
            A[n] = basis(0, 0.0, nu) - basis(1, 0.0, nu)
            B[n] = self._particular(np.array(0.0), nu)
            n += 1
            A[n] = basis(1, lb, nu) - basis(2, lb, nu)
            B[n] = -self._particular(np.array(lb), nu)
            n += 1
        coef = np.linalg.solve(A, B)  # (12, mb)
        object.__setattr__(self, "_coef", coef.reshape(3, 4, mb))

    def _basis(self, seg, x, nu):
        """Homogeneous basis of segment ``seg`` at ``x``: shape x.shape + (4,)."""
        a, b = self._segs[seg]
        lam = self._lam
        pm = (-1.0 + 1j) * lam  # decays to the right, anchored at a
        pp = (1.0 + 1j) * lam   # decays to the left, anchored at b
        em = pm**nu * np.exp(pm * (x - a))
        ep = pp**nu * np.exp(pp * (x - b))
        return np.stack([em.real, em.imag, ep.real, ep.imag], axis=-1)

    def _particular(self, x, nu):
        k = self.bridge.k
        return self._amp * k**nu * np.sin(k * x[..., None] + nu * math.pi / 2)

    def __call__(self, x, nu: int = 0) -> np.ndarray:
        """``psi^(nu)(x)``, shape ``x.shape + (mb,)``; zero outside the rail."""
        x = np.asarray(x, dtype=float)
        lb, l0 = self.bridge.lb, self.l0
        out = np.zeros(x.shape + (self.bridge.mb,))
        masks = (x < 0.0) & (x >= -l0), (x >= 0.0) & (x <= lb), (x > lb) & (x <= lb + self.lr_right)
        for seg, m in enumerate(masks):
            if not np.any(m):
                continue
            xs = x[m]
            val = self._basis(seg, xs, nu) @ self._coef[seg]
            if seg == 1:
                val = val + self._particular(xs, nu)
            out[m] = val
        return out

    def residual(self, x) -> np.ndarray:
        """``EI psi'''' + kf psi − kf phi_b W`` at ``x`` [N/m² per unit q_b], shape x.shape + (mb,)."""
        return self.EI * self(x, 4) + self.kf * self(x) - self.kf * self.bridge(x)
