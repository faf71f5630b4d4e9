"""Vertical track irregularity: one-sided PSDs and random profiles.

Units are SI: distance ``x`` in m, wavelength ``lambda`` in m, angular spatial frequency
``Omega = 2 pi / lambda`` in rad/m, one-sided PSD ``S(Omega)`` in m^2/(rad/m), so that
``integral_0^inf S(Omega) dOmega`` is the variance of the profile in m^2.

Sign convention: the irregularity ``r(x)`` is positive DOWNWARDS (a dip in the rail is
``r > 0``), like every vertical displacement of the project (``docs/method.md``: "vertical
displacements are positive downwards"). A wheel riding on the rigid, irregular rail is
displaced by ``+r`` (downwards).

Spectra
-------
German high-speed spectra, low and high interference (``"german-low"``, ``"german-high"``)::

    S(Omega) = A_v Omega_c^2 / ((Omega^2 + Omega_r^2) (Omega^2 + Omega_c^2))

``Omega_c = 0.8246 rad/m``, ``Omega_r = 0.0206 rad/m``, ``A_v = 4.032e-7`` (low) and
``1.080e-6`` (high) m rad.

US Federal Railroad Administration classes 1-6 (``"fra-1"`` ... ``"fra-6"``, class 6
best)::

    S(Omega) = k A_v Omega_c^2 / (Omega^2 (Omega^2 + Omega_c^2))

``k = 0.25``, ``Omega_c = 0.8245 rad/m``, ``A_v`` = 1.2107, 1.0181, 0.6816, 0.5376,
0.2095, 0.0339 cm^2 rad/m for classes 1..6. The published ``A_v`` is in cm^2 rad/m and
gives S in cm^2/(rad/m); it is converted here to m^2 rad/m by the factor 1e-4
(:data:`FRA_A_V`). Sources: project ``docs/standards.md`` (secondary); the constants are
the ones used throughout the train-bridge interaction literature (e.g. Lei & Noda 2002),
which was not re-read for this module. The 1e-4 cm^2 -> m^2 conversion agrees with a
public rail-irregularity implementation (citing Zhang 2001 / Podworna 2015) that uses
``A_v = 2.095e-5`` m^2 rad/m, i.e. class 5 x 1e-4. No primary FRA or DB document was
available, so the table values remain unverified against a primary source.

Default wavelength band (decision)
----------------------------------
:data:`DEFAULT_BANDS` uses 1-120 m for both families. Reasons: the German spectra are
usually quoted for about 0.5-80 m and the FRA ones for 1.5-300 m, but what matters here is
what the model can respond to. Wavelengths below ~1 m excite (v / lambda) frequencies above
the vehicle/bridge modes the coupled model retains and above the 80 Hz ISO 2631 band at
speeds up to ~80 m/s; they are also smoothed by the wheel-rail contact. Wavelengths above
~120 m are quasi-static for the vehicle: at v <= 100 m/s they excite <= 0.8 Hz, below the
car-body bounce frequency and in the 0.4 Hz band-limit region of the ISO weighting, and over
a modelled track of ~100 m they are close to a rigid slope. Because the FRA spectrum grows
as Omega^-4 at long wavelengths, its r.m.s. depends strongly on ``lambda_max``: always state
the band (see :func:`std_from_psd`). Standard deviations for the default band 1-120 m
(and for 1.5-300 m): german-low 2.57 mm (3.80), german-high 4.21 mm (6.22), fra-1
22.9 mm (37.3), fra-2 21.0, fra-3 17.2, fra-4 15.2, fra-5 9.5, fra-6 3.83 mm (6.24).

Random profile
--------------
Spectral representation (:class:`IrregularityProfile`)::

    r(x) = sum_k sqrt(2 S(Omega_k) dOmega) cos(Omega_k x + phi_k),
    Omega_k = Omega_l + (k - 1/2) dOmega,  k = 1..N,  dOmega = (Omega_u - Omega_l) / N,

with ``phi_k ~ U(0, 2 pi)`` drawn from a supplied :class:`numpy.random.Generator`,
``Omega_l = 2 pi / lambda_max`` and ``Omega_u = 2 pi / lambda_min``. Its spatial mean
square over a long record is ``sum_k S(Omega_k) dOmega`` (the midpoint rule for
``integral S dOmega`` over the band). The sample is quasi-periodic: its complex envelope
repeats after ``2 pi / dOmega`` (about 2 km for the defaults), so records should be
shorter than that.
Derivatives are analytic: ``r' = -sum A_k Omega_k sin(...)``,
``r'' = -sum A_k Omega_k^2 cos(...)``.
"""

from __future__ import annotations

import functools
import math
import numbers

import numpy as np
from scipy.interpolate import CubicSpline, PPoly
from scipy import fft as _fft

# (compiled: CubicSpline's formulas and numpy's cos/sin, the same numbers)
from .spline_kernels import _nb_clamped_spline, _nb_phasors, _nb_solve_141

__all__ = [
    "GERMAN_A_V",
    "GERMAN_OMEGA_C",
    "GERMAN_OMEGA_R",
    "FRA_A_V_CM2",
    "FRA_A_V",
    "FRA_K",
    "FRA_OMEGA_C",
    "SPECTRA",
    "DEFAULT_BANDS",
    "psd_german",
    "psd_fra",
    "psd",
    "default_band",
    "variance_from_psd",
    "std_from_psd",
    "IrregularityProfile",
    "ZeroProfile",
    "zero_profile",
]

# --------------------------------------------------------------------------------------
# Constants
# --------------------------------------------------------------------------------------

#: German spectra: A_v [m rad] per interference level.
GERMAN_A_V = {"low": 4.032e-7, "high": 1.080e-6}
#: German spectra: cut-off spatial frequency Omega_c [rad/m].
GERMAN_OMEGA_C = 0.8246
#: German spectra: Omega_r [rad/m].
GERMAN_OMEGA_R = 0.0206

#: FRA classes: A_v as published [cm^2 rad/m].
FRA_A_V_CM2 = {1: 1.2107, 2: 1.0181, 3: 0.6816, 4: 0.5376, 5: 0.2095, 6: 0.0339}
#: FRA classes: A_v converted to SI [m^2 rad/m] (x 1e-4).
FRA_A_V = {c: 1e-4 * a for c, a in FRA_A_V_CM2.items()}
#: FRA spectra: factor k [-].
FRA_K = 0.25
#: FRA spectra: Omega_c [rad/m].
FRA_OMEGA_C = 0.8245

#: Valid spectrum names for :func:`psd` and :meth:`IrregularityProfile.sample`.
SPECTRA = ("german-low", "german-high") + tuple(f"fra-{c}" for c in range(1, 7))

#: Default wavelength band (lambda_min, lambda_max) [m] per family (see module docstring).
DEFAULT_BANDS = {"german": (1.0, 120.0), "fra": (1.0, 120.0)}

_CHUNK = 256  # points per block in the exact sum (keeps the (n, N) work array ~4 MB)

# --------------------------------------------------------------------------------------
# Validation helpers
# --------------------------------------------------------------------------------------


def _omega_array(Omega):
    arr = np.asarray(Omega, dtype=float)
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        shown = repr(Omega) if arr.size <= 8 else f"an array with min {np.nanmin(arr)!r}"
        raise ValueError(f"Omega must contain only finite values > 0 rad/m; got {shown}")
    return arr


def _parse_spectrum(spectrum):
    """``"german-low"`` -> ("german", "low"); ``"fra-3"`` -> ("fra", 3)."""
    if isinstance(spectrum, str):
        name = spectrum.strip().lower()
        if name in SPECTRA:
            family, _, tag = name.partition("-")
            return family, (int(tag) if family == "fra" else tag)
    raise ValueError(f"spectrum={spectrum!r} is unknown: valid values are {SPECTRA}")


def _real(name, value):
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a finite real number; got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be a finite real number; got {value!r}")
    return value


def _wavelength_band(band, spectrum):
    if band is None:
        return default_band(spectrum)
    try:
        lam_min, lam_max = band
    except (TypeError, ValueError):
        raise ValueError(
            f"wavelength_band must be a pair (lambda_min, lambda_max) in m; got {band!r}"
        ) from None
    lam_min = _real("wavelength_band[0]", lam_min)
    lam_max = _real("wavelength_band[1]", lam_max)
    if not 0.0 < lam_min < lam_max:
        raise ValueError(
            f"wavelength_band={band!r} m is invalid: expected 0 < lambda_min < lambda_max")
    return lam_min, lam_max


def _nu(nu):
    if isinstance(nu, (bool, np.bool_)) or not isinstance(nu, numbers.Integral) or nu not in (0, 1, 2):
        raise ValueError(f"nu={nu!r} is invalid: the derivative order must be 0, 1 or 2")
    return int(nu)


def _x_array(x):
    arr = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError("x must contain only finite positions [m] (no NaN/inf)")
    return arr


# --------------------------------------------------------------------------------------
# PSDs
# --------------------------------------------------------------------------------------


def psd_german(Omega, level="low"):
    """German high-speed vertical irregularity PSD (one-sided).

    ``S = A_v Omega_c^2 / ((Omega^2 + Omega_r^2)(Omega^2 + Omega_c^2))``.

    Parameters
    ----------
    Omega : float or array_like, any shape
        Angular spatial frequency [rad/m], finite and > 0.
    level : {"low", "high"}
        Interference level (low: better track).

    Returns
    -------
    ndarray, shape of ``Omega``
        S [m^2/(rad/m)] (0-d array for scalar input).
    """
    if level not in GERMAN_A_V:
        raise ValueError(f"level={level!r} is unknown: valid values are {tuple(GERMAN_A_V)}")
    Om = _omega_array(Omega)
    Av, Oc, Or = GERMAN_A_V[level], GERMAN_OMEGA_C, GERMAN_OMEGA_R
    return Av * Oc**2 / ((Om**2 + Or**2) * (Om**2 + Oc**2))


def psd_fra(Omega, track_class=6):
    """FRA vertical (profile) irregularity PSD (one-sided), classes 1-6.

    ``S = k A_v Omega_c^2 / (Omega^2 (Omega^2 + Omega_c^2))`` with ``A_v`` in m^2 rad/m
    (the published cm^2 value x 1e-4).

    Parameters
    ----------
    Omega : float or array_like, any shape
        Angular spatial frequency [rad/m], finite and > 0.
    track_class : int
        FRA class 1..6 (6 best).

    Returns
    -------
    ndarray, shape of ``Omega``
        S [m^2/(rad/m)] (0-d array for scalar input).
    """
    if (isinstance(track_class, (bool, np.bool_)) or not isinstance(track_class, numbers.Integral)
            or track_class not in FRA_A_V):
        raise ValueError(
            f"track_class={track_class!r} is invalid: expected an integer 1..6")
    Om = _omega_array(Omega)
    Av, Oc = FRA_A_V[int(track_class)], FRA_OMEGA_C
    return FRA_K * Av * Oc**2 / (Om**2 * (Om**2 + Oc**2))


def psd(Omega, spectrum):
    """One-sided irregularity PSD by name.

    Parameters
    ----------
    Omega : float or array_like, any shape
        Angular spatial frequency [rad/m], finite and > 0.
    spectrum : str
        One of :data:`SPECTRA`: "german-low", "german-high", "fra-1" ... "fra-6".

    Returns
    -------
    ndarray, shape of ``Omega``
        S [m^2/(rad/m)].
    """
    family, tag = _parse_spectrum(spectrum)
    return psd_german(Omega, tag) if family == "german" else psd_fra(Omega, tag)


def default_band(spectrum):
    """Default wavelength band ``(lambda_min, lambda_max)`` [m] for ``spectrum``."""
    family, _ = _parse_spectrum(spectrum)
    return DEFAULT_BANDS[family]


def _psd_antiderivative(Om, spectrum):
    """Closed-form antiderivative of S(Omega) [m^2] (up to a constant)."""
    family, tag = _parse_spectrum(spectrum)
    if family == "german":
        Av, Oc, Or = GERMAN_A_V[tag], GERMAN_OMEGA_C, GERMAN_OMEGA_R
        # 1/((O^2+r^2)(O^2+c^2)) = (1/(O^2+r^2) - 1/(O^2+c^2)) / (c^2 - r^2)
        return Av * Oc**2 / (Oc**2 - Or**2) * (
            math.atan(Om / Or) / Or - math.atan(Om / Oc) / Oc)
    Av, Oc = FRA_A_V[tag], FRA_OMEGA_C
    # 1/(O^2 (O^2+c^2)) = (1/O^2 - 1/(O^2+c^2)) / c^2
    return FRA_K * Av * (-1.0 / Om - math.atan(Om / Oc) / Oc)


def variance_from_psd(spectrum, band=None):
    """Variance ``integral S(Omega) dOmega`` over a wavelength band (closed form).

    Parameters
    ----------
    spectrum : str
        One of :data:`SPECTRA`.
    band : (float, float), optional
        ``(lambda_min, lambda_max)`` [m], ``0 < lambda_min < lambda_max``; integrates over
        ``2 pi / lambda_max <= Omega <= 2 pi / lambda_min``. Default: :func:`default_band`.

    Returns
    -------
    float
        Variance [m^2].
    """
    lam_min, lam_max = _wavelength_band(band, spectrum)
    O_l, O_u = 2.0 * math.pi / lam_max, 2.0 * math.pi / lam_min
    return _psd_antiderivative(O_u, spectrum) - _psd_antiderivative(O_l, spectrum)


def std_from_psd(spectrum, band=None):
    """Standard deviation ``sqrt(integral S dOmega)`` [m] over a wavelength band.

    Parameters as :func:`variance_from_psd`.
    """
    return math.sqrt(variance_from_psd(spectrum, band))


# --------------------------------------------------------------------------------------
# Profiles
# --------------------------------------------------------------------------------------


class ZeroProfile:
    """A perfectly smooth track: ``r(x) = 0`` and all its derivatives are 0.

    Call as ``profile(x, nu=0)`` like :class:`IrregularityProfile`; returns zeros of the
    shape of ``x`` (a float for scalar ``x``) [m, -, 1/m for nu = 0, 1, 2].
    """

    variance = 0.0
    std = 0.0

    def __call__(self, x, nu=0):
        _nu(nu)
        arr = _x_array(x)
        return 0.0 if arr.ndim == 0 else np.zeros(arr.shape)

    def derivatives(self, x):
        """Zeros of shape ``(3,) + x.shape`` (r, r', r'')."""
        return np.zeros((3,) + _x_array(x).shape)

    def __eq__(self, other):
        return isinstance(other, ZeroProfile)

    def __hash__(self):
        return hash(ZeroProfile)

    def __repr__(self):
        return "ZeroProfile()"


#: Shared instance of :class:`ZeroProfile`.
zero_profile = ZeroProfile()


@functools.lru_cache(maxsize=64)
def _components(spectrum, lam_min, lam_max, n, scale):
    """``Omega_k`` [rad/m], ``A_k = scale sqrt(2 S(Omega_k) dOmega)`` [m] of :meth:`IrregularityProfile.sample`
    (read-only arrays, shared by every sample of the same spectrum, band, count and scale) and their step."""
    O_l, O_u = 2.0 * math.pi / lam_max, 2.0 * math.pi / lam_min
    dO = (O_u - O_l) / n
    omega = O_l + (np.arange(1, n + 1) - 0.5) * dO
    amplitude = scale * np.sqrt(2.0 * psd(omega, spectrum) * dO)
    if not (np.all(np.isfinite(amplitude)) and np.all(amplitude >= 0.0) and np.all(omega > 0.0)):
        raise ValueError(f"spectrum {spectrum!r} gives invalid components in the band ({lam_min}, {lam_max}) m")
    omega.flags.writeable = False
    amplitude.flags.writeable = False
    return omega, amplitude, _uniform_step(omega)


def _uniform_step(omega):
    """``Omega_2 - Omega_1`` [rad/m] if the components are equally spaced (to 1e-9 relative), else None."""
    if omega.size < 2:
        return None
    d_om = np.diff(omega)
    return float(omega[1] - omega[0]) if bool(np.abs(d_om - d_om[0]).max() <= 1e-9 * abs(d_om[0])) else None


class _ChirpPlan:
    """``r_j = Re[exp(i Omega_1 x_j) sum_k c_k exp(i (k-1) dOmega x_j)]`` on the uniform grid
    ``x_j = x0 + j h``, j = 0..m-1, for components ``Omega_k = Omega_1 + (k-1) dOmega``, k = 1..n, by
    Bluestein's chirp-z algorithm with every factor that does not depend on ``c`` folded into three
    cached arrays.

    With ``w = exp(i dOmega h)`` and ``jk = (j^2 + k^2 - (j-k)^2) / 2`` (k from 0 here):
    ``r_j = Re[P_j sum_k a_k c_k b_{j-k}]``, ``a_k = exp(i (k dOmega x0 + theta k^2/2))``,
    ``b_l = exp(-i theta l^2/2)``, ``P_j = exp(i (Omega_1 x_j + theta j^2/2))``, ``theta = dOmega h``:
    one linear convolution of length ``n + m - 1`` by two FFTs (``scipy.fft``, of its ``next_fast_len``).
    Exact to round-off (tested against the direct sum: ~2e-13 of the profile's std, scipy's ``CZT``
    with its powers of ``w`` ~8e-12).
    """

    def __init__(self, n: int, m: int, d_om: float, h: float, om0: float, x0: float):
        self.n, self.m = n, m
        self.L = L = _fft.next_fast_len(n + m - 1)
        theta = d_om * h
        k = np.arange(n, dtype=float)
        self.a = np.exp(1j * (k * d_om * x0 + theta * (0.5 * k * k)))
        lags = np.zeros(L)  # b_l at index l mod L, l = -(n-1) .. m-1
        lm = np.arange(m, dtype=float)
        lags[:m] = lm
        lags[L - (n - 1):] = np.arange(-(n - 1), 0, dtype=float)
        b = np.exp(-1j * theta * (0.5 * lags * lags))
        if L > n + m - 1:
            b[m:L - (n - 1)] = 0.0
        self.B = _fft.fft(b)
        self.P = np.exp(1j * (om0 * (x0 + h * lm) + theta * (0.5 * lm * lm)))
        for arr in (self.a, self.B, self.P):
            arr.flags.writeable = False

    def __call__(self, c, workers=1):
        """``r`` [m] of the complex amplitudes ``c`` (..., n): shape (..., m).  ``workers``: threads of
        ``scipy.fft`` over the leading axes (each row's numbers are the same for any count)."""
        u = np.zeros(c.shape[:-1] + (self.L,), complex)  # (padded here: transformed in place)
        np.multiply(c, self.a, out=u[..., :self.n])
        y = _fft.fft(u, axis=-1, overwrite_x=True, workers=workers)
        y *= self.B
        y = _fft.ifft(y, axis=-1, overwrite_x=True, workers=workers)[..., :self.m]
        return (y * self.P).real


@functools.lru_cache(maxsize=32)
def _chirp_plan(n: int, m: int, d_om: float, h: float, om0: float, x0: float) -> _ChirpPlan:
    """A cached :class:`_ChirpPlan` (environments tabulate every episode's profile on the same grid)."""
    return _ChirpPlan(n, m, d_om, h, om0, x0)


@functools.lru_cache(maxsize=32)
def _phasors(om0, d_om, n, x):
    """``exp(i Omega_k x)`` with ``Omega_k = om0 + k d_om``, k = 0..n-1, by the cumulative product of
    :meth:`IrregularityProfile._harmonics` (read-only)."""
    z = np.empty(n, dtype=complex)
    z[0] = np.exp(1j * om0 * x)
    z[1:] = np.exp(1j * d_om * x)
    out = np.cumprod(z)
    out.flags.writeable = False
    return out


@functools.lru_cache(maxsize=32)
def _slope_weights(om0, d_om, n, x_first, x_last):
    """``i Omega_k exp(i Omega_k x)`` at the two grid ends, shape (n, 2) (read-only): the end slopes of
    every profile of one component set and grid as one product ``Re(c @ W)``."""
    om = om0 + d_om * np.arange(n)
    out = np.stack([1j * om * _phasors(om0, d_om, n, x_first), 1j * om * _phasors(om0, d_om, n, x_last)], axis=1)
    out.flags.writeable = False
    return out


#: Limit of the Thomas algorithm's pivots of ``tridiag(1, 4, 1)``: ``gamma_i -> 2 - sqrt(3)``.
_GAMMA = 2.0 - math.sqrt(3.0)
_N_EXACT = 24  # rows solved with the exact pivots; beyond, |gamma_i - _GAMMA| < 1e-25


def _solve_1_4_1(b):
    """Solve ``x_{i-1} + 4 x_i + x_{i+1} = b_i`` (``x_{-1} = x_n = 0``), shape (n,), n >= 1.

    The Thomas algorithm (no pivoting needed: strictly diagonally dominant): forward
    ``delta_i = gamma_i (b_i - delta_{i-1})``, back ``x_i = delta_i - gamma_i x_{i+1}``, with pivots
    ``gamma_0 = 1/4``, ``gamma_i = 1 / (4 - gamma_{i-1})``, which converge to ``2 - sqrt(3)`` (error
    factor ~0.072 per row): exact on the first ``_N_EXACT`` rows, the limit beyond; compiled
    (:func:`ttb_env.physics.spline_kernels._nb_solve_141`).
    """
    return _nb_solve_141(np.ascontiguousarray(b, dtype=float), _N_EXACT, _GAMMA)


def clamped_spline_uniform(x0, h, y, slope_first, slope_last) -> PPoly:
    """The cubic spline through ``y`` on the uniform grid ``x_j = x0 + j h`` [m] with given end
    slopes (clamped ends): ``scipy.interpolate.CubicSpline(x, y, bc_type=((1, s0), (1, s1)))``
    without its general set-up, which dominates for long grids (equal to round-off, tested).

    The node slopes ``m_j`` solve ``m_{j-1} + 4 m_j + m_{j+1} = 3 (y_{j+1} - y_{j-1}) / h``
    (:func:`_solve_1_4_1`); on interval ``j`` the cubic is the Hermite interpolant of ``y_j, y_{j+1},
    m_j, m_{j+1}`` (CubicSpline's coefficient formulas).

    Parameters
    ----------
    x0, h : float
        First node [m] and spacing [m] (> 0).
    y : ndarray, shape (n,)
        Values at the nodes [m], n >= 3.
    slope_first, slope_last : float
        ``dy/dx`` [-] at the first and last node.

    Returns
    -------
    scipy.interpolate.PPoly
        Breakpoints ``x_j``, coefficients (4, n - 1) in PPoly order.
    """
    y = np.asarray(y, dtype=float)
    n = y.size
    if n < 3 or not h > 0:
        raise ValueError(f"clamped_spline_uniform: n = {n}, h = {h!r} are invalid: valid are n >= 3, h > 0")
    c = _nb_clamped_spline(np.ascontiguousarray(y), float(h), float(slope_first), float(slope_last), _N_EXACT,
                           _GAMMA)
    return PPoly.construct_fast(c, _uniform_nodes(float(x0), float(h), n), extrapolate=True)


@functools.lru_cache(maxsize=32)
def _uniform_nodes(x0, h, n):
    """The nodes ``x0 + h * np.arange(n)`` [m] (read-only; shared by the splines of one grid: every episode's)."""
    x = x0 + h * np.arange(n)
    x.flags.writeable = False
    return x


class IrregularityProfile:
    """One sample of a vertical irregularity profile ``r(x)`` (positive downwards).

    ``r(x) = sum_k A_k cos(Omega_k x + phi_k)`` with ``A_k = scale sqrt(2 S(Omega_k) dOmega)``.
    Create it with :meth:`sample`; the constructor takes the components directly.

    Parameters
    ----------
    omega : array_like, shape (N,)
        Component spatial frequencies Omega_k [rad/m], finite and > 0.
    amplitude : array_like, shape (N,)
        Amplitudes A_k [m], finite and >= 0 (``scale`` already applied).
    phase : array_like, shape (N,)
        Phases phi_k [rad], finite.
    spectrum, wavelength_band, scale, x_range
        Metadata only (stored, not used by the formula).

    Attributes
    ----------
    omega, amplitude, phase : ndarray, shape (N,)
    spectrum : str or None
    wavelength_band : (float, float) or None
        (lambda_min, lambda_max) [m].
    scale : float
    x_range : (float or None, float or None)
        (x_min, x_max) [m] supplied at sampling; also the default grid of
        :meth:`precompute`.

    Notes
    -----
    Evaluation builds ``exp(i Omega_k x_j)`` for all points and components by a cumulative
    product (equally spaced Omega_k) and contracts it with the complex amplitudes, at about
    the same cost for one derivative or all three (:meth:`derivatives`). :meth:`precompute`
    tabulates the profile on a grid and replaces it by a cubic spline, for points inside the
    grid; points outside fall back to the exact sum. Picklable; deterministic for a given
    generator state. Spline and exact values differ by the interpolation error only
    (see :meth:`precompute`), so do not mix the two within one finite-difference.
    """

    def __init__(self, omega, amplitude, phase, *, spectrum=None, wavelength_band=None,
                 scale=1.0, x_range=(None, None)):
        omega = np.asarray(omega, dtype=float)
        amplitude = np.asarray(amplitude, dtype=float)
        phase = np.asarray(phase, dtype=float)
        if omega.ndim != 1 or omega.size == 0:
            raise ValueError(f"omega must be a non-empty 1-D array; got shape {omega.shape}")
        if amplitude.shape != omega.shape or phase.shape != omega.shape:
            raise ValueError(
                f"amplitude and phase must have the shape of omega {omega.shape}; got "
                f"{amplitude.shape} and {phase.shape}")
        if not (np.all(np.isfinite(omega)) and np.all(omega > 0.0)):
            raise ValueError("omega must contain only finite values > 0 rad/m")
        if not (np.all(np.isfinite(amplitude)) and np.all(amplitude >= 0.0)):
            raise ValueError("amplitude must contain only finite values >= 0 m")
        if not np.all(np.isfinite(phase)):
            raise ValueError("phase must contain only finite values [rad]")
        self._set(omega, amplitude, phase, spectrum, wavelength_band, scale, x_range, _uniform_step(omega))

    def _set(self, omega, amplitude, phase, spectrum, wavelength_band, scale, x_range, d_omega):
        self.omega = omega
        self.amplitude = amplitude
        self.phase = phase
        self.spectrum = spectrum
        self.wavelength_band = wavelength_band
        self.scale = float(scale)
        self.x_range = tuple(x_range)
        self._d_omega = d_omega  # dOmega [rad/m] of equally spaced components, else None
        self._cw = None  # complex amplitudes c_k = A_k exp(i phi_k), on first use
        self._wv_cache = None
        self._spline = None
        self._grid = None

    @property
    def _c(self):
        """Complex amplitudes ``c_k = A_k exp(i phi_k)`` [m], shape (N,)."""
        if self._cw is None:  # (cos and sin compiled rather than numpy's complex exp: the same numbers)
            self._cw = _nb_phasors(self.amplitude, self.phase)
        return self._cw

    @property
    def _wv(self):
        """``Re/Im``-interleaved weights of ``r^(nu)``, shape (3, 2N): ``r^(nu)(x) = Re sum_k c_k
        (i Omega_k)^nu exp(i Omega_k x)`` as the real product of ``exp(i Omega_k x)`` viewed as
        [Re, Im] pairs with [Re w, -Im w] (avoids complex BLAS, slow for small sizes)."""
        if self._wv_cache is None:
            c, om = self._c, self.omega
            weights = np.stack([c, 1j * om * c, -(om**2) * c], axis=0)  # (3, N)
            wv = np.empty((3, 2 * om.size))
            wv[:, 0::2] = weights.real
            wv[:, 1::2] = -weights.imag
            self._wv_cache = (wv, np.ascontiguousarray(wv.T))
        return self._wv_cache[0]

    @property
    def _wv_all(self):
        """:attr:`_wv` transposed, shape (2N, 3)."""
        _ = self._wv  # builds both
        return self._wv_cache[1]

    # ---------------------------------------------------------------- construction
    @classmethod
    def sample(cls, spectrum, rng, x_min=None, x_max=None, wavelength_band=None,
               n_components=2000, scale=1.0):
        """Draw one profile from a named spectrum.

        Parameters
        ----------
        spectrum : str
            One of :data:`SPECTRA` ("german-low", "german-high", "fra-1" ... "fra-6").
        rng : numpy.random.Generator
            Source of the phases ``phi_k ~ U(0, 2 pi)`` (exactly ``n_components`` draws).
        x_min, x_max : float, optional
            Extent of the track the profile is meant for [m]. Not used by the formula;
            stored in ``x_range`` and used as the default grid of :meth:`precompute`.
        wavelength_band : (float, float), optional
            ``(lambda_min, lambda_max)`` [m], ``0 < lambda_min < lambda_max``. Default
            :data:`DEFAULT_BANDS` of the family (1-120 m).
        n_components : int
            Number of harmonic components N >= 1 (default 2000).
        scale : float
            Amplitude multiplier >= 0 (1: the spectrum as published; 0: a flat track).

        Returns
        -------
        IrregularityProfile
        """
        _parse_spectrum(spectrum)
        if not isinstance(rng, np.random.Generator):
            raise ValueError(
                f"rng must be a numpy.random.Generator (e.g. numpy.random.default_rng(seed)); "
                f"got {type(rng).__name__}")
        lam_min, lam_max = _wavelength_band(wavelength_band, spectrum)
        if (type(n_components) is not int and (isinstance(n_components, (bool, np.bool_))
                                                or not isinstance(n_components, numbers.Integral))
                or n_components < 1):
            raise ValueError(f"n_components={n_components!r} is invalid: expected an integer >= 1")
        scale = _real("scale", scale)
        if scale < 0.0:
            raise ValueError(f"scale={scale!r} is invalid: expected a value >= 0")
        x_lo = None if x_min is None else _real("x_min", x_min)
        x_hi = None if x_max is None else _real("x_max", x_max)
        if x_lo is not None and x_hi is not None and not x_lo < x_hi:
            raise ValueError(f"x_min={x_lo!r}, x_max={x_hi!r} m are invalid: expected x_min < x_max")

        n = int(n_components)
        omega, amplitude, d_omega = _components(spectrum.strip().lower(), lam_min, lam_max, n, scale)
        phase = rng.uniform(0.0, 2.0 * math.pi, size=n)
        out = cls.__new__(cls)  # (the components are checked once per cache entry, the phases are finite)
        out._set(omega, amplitude, phase, spectrum.strip().lower(), (lam_min, lam_max), scale, (x_lo, x_hi), d_omega)
        return out

    # ---------------------------------------------------------------- properties
    @property
    def n_components(self):
        """Number of harmonic components N (int)."""
        return self.omega.size

    @property
    def variance(self):
        """Spatial mean square of the sample over a long record, ``sum A_k^2 / 2`` [m^2]."""
        return float(0.5 * np.sum(self.amplitude**2))

    @property
    def std(self):
        """``sqrt(variance)`` [m]."""
        return math.sqrt(self.variance)

    @property
    def repeat_length(self):
        """Length [m] after which the envelope repeats, ``2 pi / dOmega`` (inf if N = 1)."""
        if self.omega.size < 2:
            return math.inf
        return 2.0 * math.pi / float(self.omega[1] - self.omega[0])

    # ---------------------------------------------------------------- evaluation
    def exact(self, x, nu=0):
        """``d^nu r / dx^nu`` by the harmonic sum, never the spline.

        Parameters and returns as :meth:`__call__`.
        """
        nu = _nu(nu)
        arr = _x_array(x)
        out = self._sum(arr.ravel(), nu)
        return float(out[0]) if arr.ndim == 0 else out.reshape(arr.shape)

    def _harmonics(self, xc):
        """``Z[j, k] = exp(i Omega_k x_j)``, shape (len(xc), N).

        For equally spaced components ``Z[j, k] = exp(i Omega_1 x_j) exp(i dOmega x_j)^(k-1)``
        by a cumulative product (one complex multiply per entry instead of a cosine and a
        sine; relative round-off ~ N eps); otherwise ``exp(i outer(x, Omega))``.
        """
        om = self.omega
        if self._d_omega is None:
            return np.exp(1j * np.multiply.outer(xc, om))
        Z = np.empty((xc.size, om.size), dtype=complex)
        Z[:, 0] = np.exp(1j * om[0] * xc)
        Z[:, 1:] = np.exp(1j * self._d_omega * xc)[:, None]
        return np.cumprod(Z, axis=1, out=Z)

    def _sum(self, xf, nu):
        """``r^(nu)`` for a flat array of positions: ``Re(Z c_nu)``, chunked."""
        out = np.empty(xf.size)
        w = self._wv[nu]
        for i in range(0, xf.size, _CHUNK):
            out[i:i + _CHUNK] = self._harmonics(xf[i:i + _CHUNK]).view(float) @ w
        return out

    def _sum_uniform(self, x0, h, n):
        """``r`` on the uniform grid ``x_j = x0 + j h``, j = 0..n-1, by a chirp-z transform.

        With equally spaced ``Omega_k = Omega_1 + (k - 1) dOmega``,
        ``r_j = Re[exp(i Omega_1 x_j) sum_k d_k w^(j (k-1))]`` where
        ``d_k = A_k exp(i (phi_k + (k-1) dOmega x0))`` and ``w = exp(i dOmega h)``:
        O((n + N) log(n + N)) instead of O(n N). Falls back to the direct sum when the
        components are not equally spaced.
        """
        om = self.omega
        if self._d_omega is None:
            return self._sum(x0 + h * np.arange(n), 0)
        d_om = self._d_omega
        # the factors other than c_k are the same for every profile of one grid and component set
        # (environments: every episode), so the plan that holds them is cached
        return _chirp_plan(om.size, int(n), d_om, float(h), float(om[0]), float(x0))(self._c)

    def _slope(self, x):
        """Exact ``r'(x)`` [-] at one point (the phasors ``exp(i Omega_k x)`` cached: environments ask
        for the same grid ends every episode)."""
        om = self.omega
        if self._d_omega is None:
            return float(self._sum(np.array([x]), 1)[0])
        return float(np.real((1j * om * self._c) @ _phasors(float(om[0]), self._d_omega, om.size, x)))

    def __call__(self, x, nu=0):
        """Profile ``r(x)`` [m] (nu=0), slope ``r'(x)`` [-] (nu=1) or curvature
        ``r''(x)`` [1/m] (nu=2).

        Parameters
        ----------
        x : float or array_like, any shape
            Positions along the track [m], finite.
        nu : {0, 1, 2}
            Derivative order with respect to x.

        Returns
        -------
        float or ndarray, shape of ``x``
            Exact (analytic) values, or spline values for points inside the
            :meth:`precompute` grid.
        """
        nu = _nu(nu)
        arr = _x_array(x)
        xf = arr.ravel()
        if self._spline is None:
            out = self._sum(xf, nu)
        else:
            lo, hi = self._grid
            inside = (xf >= lo) & (xf <= hi)
            if inside.all():
                out = self._spline(xf, nu)
            else:
                out = np.empty(xf.size)
                out[inside] = self._spline(xf[inside], nu)
                out[~inside] = self._sum(xf[~inside], nu)
        return float(out[0]) if arr.ndim == 0 else out.reshape(arr.shape)

    def derivatives(self, x):
        """``r, r', r''`` at once, by the exact sum (about the cost of one evaluation).

        Parameters
        ----------
        x : float or array_like, any shape
            Positions [m].

        Returns
        -------
        ndarray, shape (3,) + x.shape
            [r [m], r' [-], r'' [1/m]].
        """
        arr = _x_array(x)
        xf = arr.ravel()
        out = np.empty((3, xf.size))
        for i in range(0, xf.size, _CHUNK):
            out[:, i:i + _CHUNK] = (self._harmonics(xf[i:i + _CHUNK]).view(float) @ self._wv_all).T
        return out.reshape((3,) + arr.shape)

    # ---------------------------------------------------------------- fast path
    def precompute(self, x_grid=None, dx=None):
        """Tabulate the profile and evaluate it by cubic spline from now on.

        The spline interpolates the exact ``r`` on the grid with the exact end slopes
        (clamped ends); ``nu = 1, 2`` are the spline's derivatives. Points outside the
        grid keep using the exact sum. A uniform grid is tabulated by a chirp-z transform
        (:class:`_ChirpPlan`, two ``scipy.fft`` transforms, exact to round-off), a non-uniform one by
        the direct sum (far slower for long grids).

        Parameters
        ----------
        x_grid : array_like, shape (M,), optional
            Strictly increasing, finite grid [m], M >= 4. Default: ``x_range`` of the
            sample with spacing ``dx``.
        dx : float, optional
            Grid spacing [m] when ``x_grid`` is None; default ``lambda_min / 40`` (for the
            shortest component: error about 2e-6 of its amplitude in r, 0.1 % in r'' ).

        Returns
        -------
        IrregularityProfile
            ``self`` (modified in place).

        Notes
        -----
        Accuracy for the default spacing (tested): ``|r_spline - r| < 1e-4 std(r)``,
        ``|r'_spline - r'| < 1e-3 std(r')``, ``|r''_spline - r''| < 1e-2 std(r'')``.
        """
        if x_grid is None:
            x_lo, x_hi = self.x_range
            if x_lo is None or x_hi is None:
                raise ValueError(
                    "x_grid is required when the profile was sampled without x_min and x_max")
            lam_min = 2.0 * math.pi / float(self.omega.max())
            if dx is None:
                dx = lam_min / 40.0
            dx = _real("dx", dx)
            if dx <= 0.0:
                raise ValueError(f"dx={dx!r} m is invalid: expected a spacing > 0")
            n = max(int(math.ceil((x_hi - x_lo) / dx)) + 1, 4)
            x_grid = np.linspace(x_lo, x_hi, n)
        return IrregularityProfile.precompute_many([self], x_grid)[0]

    @staticmethod
    def precompute_many(profiles, x_grid):
        """:meth:`precompute` of several profiles on one grid ``x_grid`` (shape (M,), strictly
        increasing) at once: on a uniform grid, profiles with the same equally spaced components
        (samples of one band and count) are tabulated by one batched chirp-z transform (what the
        vector environment does for the episodes it resets together).  Returns ``profiles``."""
        grid = np.asarray(x_grid, dtype=float)
        if grid.ndim != 1 or grid.size < 4:
            raise ValueError(f"x_grid must be a 1-D array of >= 4 points; got shape {grid.shape}")
        steps = np.diff(grid)
        if not np.all(np.isfinite(grid)) or not np.all(steps > 0.0):
            raise ValueError("x_grid must be finite and strictly increasing")
        h = (grid[-1] - grid[0]) / (grid.size - 1)
        uniform = bool(np.abs(steps - h).max() <= 1e-9 * h)
        if not uniform:
            for p in profiles:
                s0, s1 = p._slope(float(grid[0])), p._slope(float(grid[-1]))
                p._spline = CubicSpline(grid, p._sum(grid, 0), bc_type=((1, s0), (1, s1)))
                p._grid = (float(grid[0]), float(grid[-1]))
            return profiles
        return IrregularityProfile._tabulate_uniform(profiles, float(grid[0]), float(h), grid.size, float(grid[-1]))

    @staticmethod
    def _tabulate_uniform(profiles, x0, h, m, x_last, workers=1):
        """:meth:`precompute_many` on the uniform grid ``x0 + j h`` [m], j = 0..m-1 (last point ``x_last``),
        without validating it (the vector environment's grids): profiles with the same equally spaced
        components by one batched chirp-z transform (``workers`` threads) and their end slopes by one
        product each."""
        p0 = profiles[0]
        if p0._d_omega is not None and all(
                p.omega is p0.omega or np.array_equal(p.omega, p0.omega) for p in profiles[1:]):
            om, d_om = p0.omega, p0._d_omega
            C = p0._c[None] if len(profiles) == 1 else np.stack([p._c for p in profiles])
            R = _chirp_plan(om.size, m, d_om, h, float(om[0]), x0)(C, workers)
            W = _slope_weights(float(om[0]), d_om, om.size, x0, x_last)
            slopes = [(p._c @ W).real for p in profiles]  # (one product per profile: the same numbers in a batch)
        else:
            R = [p._sum_uniform(x0, h, m) for p in profiles]
            slopes = [(p._slope(x0), p._slope(x_last)) for p in profiles]
        for p, r, (s0, s1) in zip(profiles, R, slopes):
            p._spline = clamped_spline_uniform(x0, h, r, float(s0), float(s1))
            p._grid = (x0, x_last)
        return profiles

    def clear_precompute(self):
        """Drop the spline; evaluate by the exact sum again. Returns ``self``."""
        self._spline = None
        self._grid = None
        return self

    @property
    def precomputed_range(self):
        """(x_first, x_last) [m] of the spline grid, or None."""
        return self._grid

    def __repr__(self):
        return (f"IrregularityProfile(spectrum={self.spectrum!r}, "
                f"wavelength_band={self.wavelength_band!r}, n_components={self.n_components}, "
                f"scale={self.scale!r}, std={self.std:.3e} m)")
