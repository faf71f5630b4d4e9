"""Ride-comfort metrics: ISO 2631-1 weighting, weighted r.m.s., EN 1990 limits.

All quantities are SI: accelerations in m/s^2, frequencies in Hz, sampling rates in Hz,
times in s. The Sperling ride index is :mod:`ttb_env.sperling`'s (it uses the validation
helpers here).

Contents
--------
ISO 2631-1:1997 frequency weighting (Wk vertical, Wd horizontal)
    :func:`iso2631_analog` (analogue transfer function), :func:`iso2631_sos` (digital
    second-order sections), :class:`WeightingFilter` (streaming, stateful),
    :func:`weighted_rms` (a_w), :func:`iso2631_comfort_reaction` (Annex C words).
EN 1990 Annex A2 (railway bridges)
    :data:`EN1990_BV`, :data:`EN1990_DECK_ACC_BALLASTED`, :data:`EN1990_DECK_ACC_DIRECT`,
    :func:`en1990_comfort_level`.

The ISO 2631-1 weighting
------------------------
With ``s = j 2 pi f`` and ``w_i = 2 pi f_i``, ``W(s) = K Hh Hl Ht Hs`` where

* band-limit high-pass ``Hh = s^2 / (s^2 + w1 s / Q1 + w1^2)``,
* band-limit low-pass ``Hl = w2^2 / (s^2 + w2 s / Q2 + w2^2)``,
* acceleration-velocity transition ``Ht = (1 + s/w3) / (1 + s/(Q4 w4) + s^2/w4^2)``,
* upward step ``Hs = (1 + s/(Q5 w5) + s^2/w5^2) / (1 + s/(Q6 w6) + s^2/w6^2) (w5/w6)^2``.

======  ===========  ===========  =====  ===========  ===========  ===========  ==
        f1 (Q1)      f2 (Q2)      f3     f4 (Q4)      f5 (Q5)      f6 (Q6)      K
======  ===========  ===========  =====  ===========  ===========  ===========  ==
Wk      0.4 (1/√2)   100 (1/√2)   12.5   12.5 (0.63)  2.37 (0.91)  3.35 (0.91)  1
Wd      0.4 (1/√2)   100 (1/√2)   2.0    2.0 (0.63)   --           --           1
======  ===========  ===========  =====  ===========  ===========  ===========  ==

``Q1 = Q2 = 1/sqrt(2)`` exactly (ISO 2631-1 prints 0.71; ISO 8041 Table gives the exact
value). Wd has no upward step (``Hs = 1``).

Sources and checks. Parameters: project file ``docs/standards.md`` and, as a second
source, the ISO 8041 parameter table reproduced in the Larson Davis HVM200 Reference
Manual (Table 3.1, "source: ISO 8041"; public copies on manualshive.com and
easymanua.ls), which agrees on every value. Tabulated |W|
(ISO 2631-1:1997 Table 3, factor x 1000), used in the tests: Wk 0.5 Hz 418, 1 Hz 482,
2 Hz 531, 4 Hz 967, 6.3 Hz 1054, 8 Hz 1036, 12.5 Hz 902, 20 Hz 636, 40 Hz 314, 80 Hz 132
(the same Wk values appear in several public ISO 2631 lookup tables); Wd 0.5 Hz 853,
1 Hz 1011, 2 Hz 890, 4 Hz 512. The analogue function here reproduces all of them to
better than 0.3 %.

Digital realisation (decision, see :func:`iso2631_sos`)
-------------------------------------------------------
A plain bilinear (Tustin) transform, even pre-warped per section, cannot reproduce the
weighting at the coarse rates this project uses: at ``fs = 100 Hz`` its magnitude error
reaches -28 % at 30 Hz (Wk) and -31 % (Wd), because Tustin compresses the whole axis
into [0, fs/2] and the weighting still falls only as 1/f there. The default
``method="matched"`` therefore

1. discretises the two low-frequency sections ``Hh`` (0.4 Hz) and ``Hs`` (2.37/3.35 Hz)
   by the bilinear transform pre-warped at ``f1`` and ``sqrt(f5 f6)``; at these
   frequencies the warping is negligible (< 0.1 % for fs >= 20 Hz), and
2. realises the product ``Ht Hl`` (4 poles) with its poles mapped exactly,
   ``z = exp(p / fs)``, and a 4th-order minimum-phase numerator fitted by linear least
   squares on ``|B(e^{jw})|^2`` to the analogue magnitude (relative error, 0-0.45 fs),
   followed by spectral factorisation. When the 100 Hz band limit is at or above
   0.9 fs/2 (``fs <= 222 Hz``) its poles cannot be placed (they would alias); they are put
   at ``z = 0`` instead, so that pair becomes an FIR correction that reproduces the band
   limit's in-band droop (e.g. -5 % at 30 Hz). Above fs/2 nothing can be represented;
   a sampled signal has no content there.

Magnitude agreement with the analogue weighting (measured, 0.5 Hz .. min(80 Hz, 0.3 fs)):
max error 0.3 % for Wk and 0.4 % for Wd at fs = 100, 200, 1000 Hz (<= 1.5 % up to
0.45 fs). Phase is *not* matched: the digital output leads the analogue one by about
half a sample to one sample (e.g. 2 deg/Hz at fs = 100 Hz, i.e. ~5.6 ms; 63 deg at
30 Hz). The weighted r.m.s. a_w depends on magnitude only; phase-sensitive measures
(peak of the weighted signal, MTVV) of content near fs/2 differ slightly from an
analogue weighting. ``method="bilinear"`` (all sections pre-warped Tustin, the low-pass
dropped with a warning when ``f2 >= 0.9 fs/2``) is kept for comparison; it is accurate
(1.4 % at 80 Hz) only from about fs = 1 kHz.

EN 1990 Annex A2
----------------
A2.4.4.2.1: peak deck vertical acceleration <= 3.5 m/s^2 (ballasted track),
<= 5 m/s^2 (direct fastening), for frequencies up to max(30 Hz, 1.5 f1, f3).
A2.4.4.3 / Table A2.9: car-body vertical acceleration ``b_v`` 1.0 m/s^2 very good,
1.3 m/s^2 good, 2.0 m/s^2 acceptable.

ISO 2631-1 Annex C comfort reactions
------------------------------------
< 0.315 m/s^2 not uncomfortable; 0.315-0.63 a little uncomfortable; 0.5-1 fairly
uncomfortable; 0.8-1.6 uncomfortable; 1.25-2.5 very uncomfortable; > 2 extremely
uncomfortable. The ranges overlap; :func:`iso2631_comfort_reaction` returns the most
severe applicable reaction (each band starts at its lower limit), and
:func:`iso2631_comfort_reactions` returns all applicable ones.
"""

from __future__ import annotations

import math
import numbers
import warnings

import numpy as np
from scipy import signal as _sps

from .jit import jit

__all__ = [
    "ISO2631_PARAMETERS",
    "iso2631_analog",
    "iso2631_sos",
    "WeightingFilter",
    "weighted_rms",
    "iso2631_comfort_reaction",
    "iso2631_comfort_reactions",
    "EN1990_BV",
    "EN1990_DECK_ACC_BALLASTED",
    "EN1990_DECK_ACC_DIRECT",
    "en1990_comfort_level",
]

# --------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------

_Q_BAND = 1.0 / math.sqrt(2.0)

#: ISO 2631-1 / ISO 8041 weighting parameters (frequencies in Hz). ``f5 = f6 = inf``
#: means "no upward step" (Hs = 1).
ISO2631_PARAMETERS = {
    "Wk": dict(f1=0.4, Q1=_Q_BAND, f2=100.0, Q2=_Q_BAND, f3=12.5, f4=12.5, Q4=0.63,
               f5=2.37, Q5=0.91, f6=3.35, Q6=0.91, K=1.0),
    "Wd": dict(f1=0.4, Q1=_Q_BAND, f2=100.0, Q2=_Q_BAND, f3=2.0, f4=2.0, Q4=0.63,
               f5=math.inf, Q5=1.0, f6=math.inf, Q6=1.0, K=1.0),
}

#: Lowest sampling rate accepted by the digital weighting [Hz]. Below it the weighting's
#: defining frequencies (up to 12.5 Hz) approach or pass the Nyquist frequency.
FS_MIN = 20.0

_METHODS = ("matched", "bilinear")

#: EN 1990 A2 Table A2.9: car-body vertical acceleration b_v [m/s^2] per comfort level.
EN1990_BV = {"very good": 1.0, "good": 1.3, "acceptable": 2.0}
#: EN 1990 A2.4.4.2.1: peak deck vertical acceleration limit, ballasted track [m/s^2].
EN1990_DECK_ACC_BALLASTED = 3.5
#: EN 1990 A2.4.4.2.1: peak deck vertical acceleration limit, direct fastening [m/s^2].
EN1990_DECK_ACC_DIRECT = 5.0

# (lower limit [m/s^2], reaction) per ISO 2631-1 Annex C, in increasing severity.
_ISO2631_REACTIONS = (
    (0.0, 0.315, "not uncomfortable"),
    (0.315, 0.63, "a little uncomfortable"),
    (0.5, 1.0, "fairly uncomfortable"),
    (0.8, 1.6, "uncomfortable"),
    (1.25, 2.5, "very uncomfortable"),
    (2.0, math.inf, "extremely uncomfortable"),
)

# --------------------------------------------------------------------------------------
# Validation helpers
# --------------------------------------------------------------------------------------


def _real_scalar(name, value):
    """Return ``value`` as a finite float or raise ValueError naming ``name``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Real, np.ndarray)):
        raise ValueError(f"{name} must be a finite real number; got {value!r}")
    if isinstance(value, np.ndarray):
        if value.ndim != 0:
            raise ValueError(f"{name} must be a scalar; got an array of shape {value.shape}")
        value = value.item()
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be a finite real number; got {value!r}")
    return value


def _positive_fs(fs, minimum=0.0):
    fs = _real_scalar("fs", fs)
    if fs <= 0.0 or fs < minimum:
        rng = f">= {minimum:g} Hz" if minimum > 0.0 else "> 0 Hz"
        raise ValueError(f"fs={fs!r} Hz is invalid: the sampling rate must be {rng}")
    return fs


def _weighting_name(weighting, table=None):
    """The key of ``table`` (default :data:`ISO2631_PARAMETERS`) that ``weighting`` names, case-insensitively."""
    table = ISO2631_PARAMETERS if table is None else table
    if isinstance(weighting, str):
        for key in table:
            if weighting.strip().lower() == key.lower():
                return key
    raise ValueError(
        f"weighting={weighting!r} is unknown: valid values are {tuple(table)}"
    )


def _method_name(method):
    if method not in _METHODS:
        raise ValueError(f"method={method!r} is unknown: valid values are {_METHODS}")
    return method


def _finite_array(name, value, ndim=None, min_value=None, min_size=1):
    arr = np.asarray(value, dtype=float)
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name} must be a {ndim}-D array; got shape {arr.shape}")
    if arr.size < min_size:
        raise ValueError(f"{name} must have at least {min_size} element(s); got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must contain only finite values (no NaN/inf)")
    if min_value is not None and arr.size and arr.min() < min_value:
        raise ValueError(
            f"{name} must be >= {min_value:g}; got a minimum of {arr.min()!r}"
        )
    return arr


# --------------------------------------------------------------------------------------
# Analogue weighting
# --------------------------------------------------------------------------------------


def iso2631_analog(f, weighting="Wk"):
    """Analogue ISO 2631-1 frequency weighting ``W(j 2 pi f) = K Hh Hl Ht Hs``.

    Parameters
    ----------
    f : float or array_like, any shape
        Frequency [Hz], finite and >= 0.
    weighting : {"Wk", "Wd"}
        Wk: vertical (z) seated/standing comfort; Wd: horizontal (x, y).

    Returns
    -------
    W : complex ndarray, shape of ``f``
        Dimensionless complex weighting (0-d array for scalar ``f``).

    Raises
    ------
    ValueError
        Unknown ``weighting``; non-finite or negative ``f``.
    """
    return weighting_response(f, ISO2631_PARAMETERS[_weighting_name(weighting)])


def weighting_response(f, p):
    """``K Hh Hl Ht Hs`` at ``s = j 2 pi f`` [Hz] for the parameters ``p`` (``f1 .. f6`` [Hz], ``Q1 .. Q6``, ``K``;
    ``f5 = inf``: no upward step), the form shared by ISO 2631-1, ISO 2631-4 and EN 12299 (complex ndarray)."""
    f = _finite_array("f", f, min_value=0.0, min_size=0)
    s = 2j * np.pi * f
    w1, w2, w3, w4 = (2.0 * np.pi * p[k] for k in ("f1", "f2", "f3", "f4"))
    Hh = s**2 / (s**2 + w1 * s / p["Q1"] + w1**2)
    Hl = w2**2 / (s**2 + w2 * s / p["Q2"] + w2**2)
    Ht = (1.0 + s / w3) / (1.0 + s / (p["Q4"] * w4) + s**2 / w4**2)
    if math.isfinite(p["f5"]):
        w5, w6 = 2.0 * np.pi * p["f5"], 2.0 * np.pi * p["f6"]
        Hs = ((1.0 + s / (p["Q5"] * w5) + s**2 / w5**2)
              / (1.0 + s / (p["Q6"] * w6) + s**2 / w6**2) * (w5 / w6) ** 2)
    else:
        Hs = 1.0
    return np.asarray(p["K"] * Hh * Hl * Ht * Hs, dtype=complex)


def _analog_sections(p):
    """Polynomial coefficients (in s, highest power first) of each analogue section of the
    weighting with parameters ``p`` (a row of :data:`ISO2631_PARAMETERS`, or of
    :data:`ttb_env.ride_comfort.RIDE_PARAMETERS`: one definition for both standards).

    Returns
    -------
    dict
        name -> (b, a, f_char) with ``b``, ``a`` arrays of length 3 and ``f_char`` the
        characteristic frequency [Hz] of the section. Names: "Hh", "Hl", "Ht" and, where
        ``p["f5"]`` is finite (Wk; Wb's upward step), "Hs". The gain K is not included.
    """
    w1, w2, w3, w4 = (2.0 * np.pi * p[k] for k in ("f1", "f2", "f3", "f4"))
    out = {
        "Hh": (np.array([1.0, 0.0, 0.0]), np.array([1.0, w1 / p["Q1"], w1**2]), p["f1"]),
        "Hl": (np.array([0.0, 0.0, w2**2]), np.array([1.0, w2 / p["Q2"], w2**2]), p["f2"]),
        "Ht": (np.array([0.0, 1.0 / w3, 1.0]),
               np.array([1.0 / w4**2, 1.0 / (p["Q4"] * w4), 1.0]), p["f4"]),
    }
    if math.isfinite(p["f5"]):
        w5, w6 = 2.0 * np.pi * p["f5"], 2.0 * np.pi * p["f6"]
        g = (w5 / w6) ** 2
        out["Hs"] = (g * np.array([1.0 / w5**2, 1.0 / (p["Q5"] * w5), 1.0]),
                     np.array([1.0 / w6**2, 1.0 / (p["Q6"] * w6), 1.0]),
                     math.sqrt(p["f5"] * p["f6"]))
    return out


# --------------------------------------------------------------------------------------
# Digital weighting
# --------------------------------------------------------------------------------------


def _bilinear_prewarped(b, a, f_warp, fs):
    """Tustin transform of one analogue biquad at rate ``fs``, exact at ``f_warp`` [Hz].

    Pre-warping uses ``s = c (z - 1)/(z + 1)`` with ``c = w0 / tan(w0 / (2 fs))``, i.e.
    scipy's bilinear with the effective rate ``c / 2``. Returns one SOS row (6,).
    """
    w0 = 2.0 * np.pi * f_warp
    fs_eff = w0 / (2.0 * math.tan(w0 / (2.0 * fs)))
    bz, az = _sps.bilinear(b, a, fs=fs_eff)
    bz = np.concatenate([np.zeros(3 - len(bz)), bz])
    az = np.concatenate([np.zeros(3 - len(az)), az])
    return np.concatenate([bz, az]) / az[0]


def _magnitude_matched(sections, fs, poles_at_origin, f_fit_max):
    """Digital filter with exactly mapped poles and a least-squares magnitude numerator.

    Poles ``z = exp(p / fs)`` of each analogue section (or ``z = 0`` where
    ``poles_at_origin``); numerator ``B(z^-1)`` of the total order ``n`` such that
    ``|B(e^{jw})|^2 = c0 + 2 sum_k ck cos(k w)`` best fits ``|H_a(j w fs)|^2 |A(e^{jw})|^2``
    in relative terms over 0..``f_fit_max``; ``B`` is its minimum-phase spectral factor.

    Returns
    -------
    bz, az : ndarray, shape (n + 1,)
        Numerator and denominator in powers of z^-1.
    """
    zp = []
    for (b, a, _), origin in zip(sections, poles_at_origin):
        p = np.roots(a)
        zp.append(np.zeros(len(p)) if origin else np.exp(p / fs))
    zp = np.concatenate(zp)
    n = len(zp)
    az = np.real(np.poly(zp))

    f = np.concatenate([[0.0], np.geomspace(0.05, f_fit_max, 400)])
    w = 2.0 * np.pi * f / fs
    s = 2j * np.pi * f
    Ha = np.ones_like(s)
    for b, a, _ in sections:
        Ha *= np.polyval(b, s) / np.polyval(a, s)
    A = np.polyval(az, np.exp(1j * w)) / np.exp(1j * w * n)
    target = np.abs(Ha * A) ** 2
    basis = np.stack([np.ones_like(w)] + [2.0 * np.cos(k * w) for k in range(1, n + 1)], 1)
    c, *_ = np.linalg.lstsq(basis / target[:, None], np.ones_like(w), rcond=None)

    roots = np.roots(np.concatenate([c[::-1], c[1:]]))  # z^n R(z), palindromic
    inside = roots[np.abs(roots) < 1.0]
    if len(inside) != n:
        raise RuntimeError(
            f"magnitude-matched ISO 2631 design failed at fs={fs!r} Hz "
            f"(fitted |B|^2 not positive); use method='bilinear'"
        )
    bz = np.real(np.poly(inside))
    r0 = c[0] + 2.0 * c[1:].sum()  # |B(1)|^2
    bz *= math.sqrt(r0) / abs(np.polyval(bz, 1.0))
    return bz, az


def iso2631_sos(fs, weighting="Wk", method="matched"):
    """Digital ISO 2631-1 weighting filter as second-order sections.

    Parameters
    ----------
    fs : float
        Sampling rate [Hz], finite and >= ``FS_MIN`` (20 Hz).
    weighting : {"Wk", "Wd"}
        Weighting curve (see module docstring).
    method : {"matched", "bilinear"}
        "matched" (default): Hh and Hs by pre-warped bilinear transform (at f1 and
        sqrt(f5 f6)), Ht*Hl with exact pole mapping and a least-squares magnitude-matched
        minimum-phase numerator; the 100 Hz band-limit poles are placed at z = 0 when
        ``f2 >= 0.9 fs/2`` (its in-band droop is still fitted). Magnitude within 0.5 % of
        the analogue weighting over 0.5 Hz..min(80 Hz, 0.3 fs); phase leads by about
        0.5-1 sample. "bilinear": all four sections by the bilinear transform pre-warped
        at f1, f2, f4 and sqrt(f5 f6); the low-pass section is dropped, with a
        ``UserWarning``, when ``f2 >= 0.9 fs/2`` (the weighting above Nyquist is not
        represented). Accurate only for fs of about 1 kHz and more (-28 % at 30 Hz for
        fs = 100 Hz).

    Returns
    -------
    sos : ndarray, shape (n_sections, 6)
        Rows ``[b0, b1, b2, 1, a1, a2]`` for :func:`scipy.signal.sosfilt`; input and
        output in the same unit (m/s^2).

    Raises
    ------
    ValueError
        Non-finite or too small ``fs``; unknown ``weighting`` or ``method``.
    """
    name = _weighting_name(weighting)
    method = _method_name(method)
    fs = _positive_fs(fs, FS_MIN)
    p = ISO2631_PARAMETERS[name]
    sec = _analog_sections(p)
    drop_lowpass = p["f2"] >= 0.9 * fs / 2.0
    rows = [_bilinear_prewarped(*sec["Hh"], fs)]
    if "Hs" in sec:
        rows.append(_bilinear_prewarped(*sec["Hs"], fs))
    if method == "bilinear":
        rows.append(_bilinear_prewarped(*sec["Ht"], fs))
        if drop_lowpass:
            warnings.warn(
                f"iso2631_sos: the {p['f2']:g} Hz band-limit low-pass is at or above "
                f"0.9 x Nyquist for fs={fs:g} Hz and is dropped; the weighting above "
                f"fs/2 is not represented and the bilinear high-frequency error is large",
                UserWarning, stacklevel=2)
        else:
            rows.append(_bilinear_prewarped(*sec["Hl"], fs))
        sos = np.array(rows)
    else:
        bz, az = _magnitude_matched([sec["Ht"], sec["Hl"]], fs,
                                    poles_at_origin=[False, drop_lowpass],
                                    f_fit_max=0.45 * fs)
        sos = np.vstack([np.array(rows), _sps.tf2sos(bz, az)])
    sos[0, :3] *= p["K"]
    return sos


def _df2t_step_matrix(coef):
    """Matrix ``M`` of one DF2T time step of a cascade: ``[z'; y] = M [z; u]``.

    ``coef`` holds ``(b0, b1, b2, a1, a2)`` per section; the state ``z`` stacks the two
    DF2T delays of each section (shape ``2 n``), ``u`` is the input and ``y`` the output.
    """
    n = len(coef)

    def one_step(v):
        z, x = v[:2 * n].reshape(n, 2).copy(), v[2 * n]
        for i, (b0, b1, b2, a1, a2) in enumerate(coef):
            y = b0 * x + z[i, 0]
            z[i, 0] = b1 * x - a1 * y + z[i, 1]
            z[i, 1] = b2 * x - a2 * y
            x = y
        return np.concatenate([z.ravel(), [x]])

    return np.column_stack([one_step(e) for e in np.eye(2 * n + 1)])


class WeightingFilter:
    """Stateful (streaming) ISO 2631-1 weighting filter.

    Processes one time step at a time with :meth:`step` (scalar, or a 1-D array of
    independent channels filtered in parallel), or a whole record with :meth:`filter`.
    Deterministic and picklable (plain floats and arrays only); a pickled filter resumes
    exactly where it stopped.

    Parameters
    ----------
    fs : float
        Sampling rate [Hz], >= 20 Hz (e.g. 100 Hz for a 10 ms control step).
    weighting : {"Wk", "Wd"}
    method : {"matched", "bilinear"}
        Digital design, see :func:`iso2631_sos`.

    Attributes
    ----------
    sos : ndarray, shape (n_sections, 6)
        The second-order sections.
    fs, weighting, method
        As given (weighting normalised to "Wk"/"Wd").

    Notes
    -----
    The state starts at rest (zero), so a record that starts with a non-zero
    acceleration shows a start-up transient (the 0.4 Hz high-pass settles in a few s).
    Implementation: direct form II transposed (DF2T), the recursion of
    :func:`scipy.signal.sosfilt`, per section ``y = b0 x + z0``,
    ``z0 <- b1 x - a1 y + z1``, ``z1 <- b2 x - a2 y``. For a scalar sample it runs as a
    plain-Python loop over the sections (cheaper than one ``sosfilt`` call with ``zi``).
    For a channel array the same cascade is applied as one linear map ``[z'; y] = M [z; u]``
    (``M`` of size ``2 n_sections + 1``, built from the DF2T recursion), one matrix product
    per step. Both agree with :meth:`filter` to round-off (relative 1e-13).
    """

    def __init__(self, fs, weighting="Wk", method="matched"):
        self.weighting = _weighting_name(weighting)
        self.method = _method_name(method)
        self.fs = _positive_fs(fs, FS_MIN)
        self.sos = iso2631_sos(self.fs, self.weighting, self.method)
        # (b0, b1, b2, a1, a2) per section as Python floats for the scalar loop
        self._coef = tuple(
            (float(r[0]), float(r[1]), float(r[2]), float(r[4]), float(r[5]))
            for r in self.sos
        )
        self._M = _df2t_step_matrix(self._coef)
        self.reset()

    @property
    def n_sections(self):
        """Number of second-order sections (int)."""
        return len(self._coef)

    def reset(self):
        """Return the filter to rest (zero state); the channel layout is forgotten."""
        self._n_channels = None  # None: unset, 0: scalar stream, n: n channels
        self._z = None

    def step(self, a):
        """Filter one time step.

        Parameters
        ----------
        a : float or array_like, shape (n_channels,)
            Unweighted acceleration sample(s) [m/s^2]. The first call fixes the layout
            (scalar or ``n_channels``); later calls must match it until :meth:`reset`.

        Returns
        -------
        float or ndarray, shape (n_channels,)
            Weighted acceleration [m/s^2].

        Raises
        ------
        ValueError
            Non-finite input, more than 1 dimension, or a layout different from the
            previous calls.
        """
        if isinstance(a, numbers.Real) and not isinstance(a, bool):
            return self._step_scalar(a)
        arr = np.asarray(a, dtype=float)
        if arr.ndim == 0:
            return self._step_scalar(arr.item())
        if arr.ndim != 1:
            raise ValueError(
                f"a must be a scalar or a 1-D array of channels; got shape {arr.shape}")
        return self._step_array(arr)

    def _step_scalar(self, x):
        x = float(x)
        if not math.isfinite(x):
            raise ValueError(f"a must be finite; got {x!r}")
        if self._n_channels is None:
            self._n_channels = 0
            self._z = [[0.0, 0.0] for _ in self._coef]
        elif self._n_channels != 0:
            raise ValueError(
                f"a must have shape ({self._n_channels},) like the previous steps; got a "
                f"scalar (call reset() to change the channel layout)")
        for (b0, b1, b2, a1, a2), z in zip(self._coef, self._z):
            y = b0 * x + z[0]
            z[0] = b1 * x - a1 * y + z[1]
            z[1] = b2 * x - a2 * y
            x = y
        return x

    def _step_array(self, x):
        if not np.all(np.isfinite(x)):
            raise ValueError("a must contain only finite values (no NaN/inf)")
        n = x.shape[0]
        if self._n_channels is None:
            self._n_channels = n
            self._z = np.zeros((2 * self.n_sections + 1, n))
        elif self._n_channels != n:
            got = "a scalar stream" if self._n_channels == 0 else f"shape ({self._n_channels},)"
            raise ValueError(
                f"a has shape ({n},) but previous steps used {got} "
                f"(call reset() to change the channel layout)")
        # [z_next; y] = M [z; u], the DF2T cascade written as one linear map
        self._z[-1] = x
        self._z = self._M @ self._z
        return self._z[-1].copy()

    def filter(self, signal, axis=0):
        """Weight a whole record, starting from rest; the streaming state is untouched.

        Parameters
        ----------
        signal : array_like, shape (n_samples,) or (n_samples, n_channels) or any
            Unweighted acceleration [m/s^2], sampled at ``fs``.
        axis : int
            Time axis (default 0).

        Returns
        -------
        ndarray, same shape as ``signal``
            Weighted acceleration [m/s^2].
        """
        x = _finite_array("signal", signal, min_size=1)
        if x.ndim == 0:
            raise ValueError("signal must be an array with a time axis; got a scalar")
        return _sps.sosfilt(self.sos, x, axis=axis)

    def __repr__(self):
        return (f"WeightingFilter(fs={self.fs!r}, weighting={self.weighting!r}, "
                f"method={self.method!r})")


def weighted_rms(a, fs, weighting="Wk", method="matched", settle_time=0.0):
    """ISO 2631-1 frequency-weighted r.m.s. acceleration ``a_w = sqrt(mean(a_w(t)^2))``.

    Parameters
    ----------
    a : array_like, shape (n_samples,)
        Unweighted acceleration record [m/s^2], uniformly sampled at ``fs``.
    fs : float
        Sampling rate [Hz], >= 20 Hz.
    weighting : {"Wk", "Wd"}
    method : {"matched", "bilinear"}
        Digital design, see :func:`iso2631_sos`.
    settle_time : float
        Initial duration [s] excluded from the mean (the filter starts at rest;
        default 0: the whole record is used, as ISO 2631-1 prescribes).

    Returns
    -------
    float
        a_w [m/s^2].
    """
    x = _finite_array("a", a, ndim=1)
    fs = _positive_fs(fs, FS_MIN)
    settle_time = _real_scalar("settle_time", settle_time)
    n_skip = int(round(settle_time * fs))
    if settle_time < 0.0 or n_skip >= x.size:
        raise ValueError(
            f"settle_time={settle_time!r} s is invalid: expected 0 <= settle_time < "
            f"record duration ({x.size / fs:g} s)")
    y = _sps.sosfilt(iso2631_sos(fs, weighting, method), x)
    return float(np.sqrt(np.mean(y[n_skip:] ** 2)))


def iso2631_comfort_reactions(a_w):
    """All ISO 2631-1 Annex C comfort reactions whose (overlapping) range holds ``a_w``.

    Parameters
    ----------
    a_w : float
        Weighted r.m.s. acceleration (or total vibration value) [m/s^2], >= 0.

    Returns
    -------
    tuple of str
        In increasing severity, e.g. ``("a little uncomfortable", "fairly uncomfortable")``
        for 0.55 m/s^2. Lower limits are inclusive, upper limits exclusive, except that
        "extremely uncomfortable" needs ``a_w > 2``.
    """
    a_w = _real_scalar("a_w", a_w)
    if a_w < 0.0:
        raise ValueError(f"a_w={a_w!r} m/s^2 is invalid: expected a value >= 0")
    out = []
    for lo, hi, label in _ISO2631_REACTIONS:
        inside = (a_w > lo) if math.isinf(hi) else (lo <= a_w < hi)
        if inside:
            out.append(label)
    return tuple(out)


def iso2631_comfort_reaction(a_w):
    """Most severe ISO 2631-1 Annex C comfort reaction applicable to ``a_w``.

    Parameters
    ----------
    a_w : float
        Weighted r.m.s. acceleration [m/s^2], >= 0.

    Returns
    -------
    str
        "not uncomfortable" (< 0.315), "a little uncomfortable" ([0.315, 0.5)),
        "fairly uncomfortable" ([0.5, 0.8)), "uncomfortable" ([0.8, 1.25)),
        "very uncomfortable" ([1.25, 2.0]), "extremely uncomfortable" (> 2.0).
    """
    return iso2631_comfort_reactions(a_w)[-1]


# --------------------------------------------------------------------------------------
# EN 1990
# --------------------------------------------------------------------------------------


def en1990_comfort_level(peak_body_acc):
    """EN 1990 A2 (Table A2.9) passenger-comfort level from the peak car-body acceleration.

    Parameters
    ----------
    peak_body_acc : float
        Peak vertical car-body acceleration ``b_v`` [m/s^2], >= 0 (pass ``max(|a|)``).

    Returns
    -------
    str
        "very good" (<= 1.0), "good" (<= 1.3), "acceptable" (<= 2.0), else
        "not acceptable".
    """
    b = _real_scalar("peak_body_acc", peak_body_acc)
    if b < 0.0:
        raise ValueError(
            f"peak_body_acc={b!r} m/s^2 is invalid: expected a peak magnitude >= 0")
    for level, limit in EN1990_BV.items():
        if b <= limit:
            return level
    return "not acceptable"


@jit(contract=False)
def _nb_sosfilt(sos, x):
    """``y = scipy.signal.sosfilt(sos, x, axis=0)`` (zero initial state) of ``x`` (n, m): the cascade of
    second-order sections (``a0 = 1``) in direct form II transposed over each column, with scipy's
    operations in scipy's order and no fused multiply-adds (the same numbers as ``sosfilt`` to round-off)."""
    n_sec = sos.shape[0]
    z = np.zeros((n_sec, 2))
    y = np.empty(x.shape)
    for col in range(x.shape[1]):
        z[:, :] = 0.0
        for i in range(x.shape[0]):
            xc = x[i, col]
            for s in range(n_sec):
                xn = sos[s, 0] * xc + z[s, 0]
                z[s, 0] = sos[s, 1] * xc - sos[s, 4] * xn + z[s, 1]
                z[s, 1] = sos[s, 2] * xc - sos[s, 5] * xn
                xc = xn
            y[i, col] = xc
    return y


@jit(contract=False)
def _nb_sos_absmax(sos, x):
    """``max |y|`` of ``y = scipy.signal.sosfilt(sos, x, axis=0)`` (:func:`_nb_sosfilt`), 0 for an empty ``x``."""
    y = _nb_sosfilt(sos, x)
    return np.abs(y).max() if y.size else 0.0
