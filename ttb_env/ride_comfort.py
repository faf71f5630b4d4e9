"""Railway ride comfort (EN 12299: Wb weighting, mean comfort N_MV, continuous comfort Cc)
and running safety (wheel unloading ratio dQ/Q0).

All quantities are SI: accelerations in m/s^2, forces in N, frequencies and sampling rates
in Hz, times and durations in s. Every function is a pure function of plain arrays
(except :class:`RideWeightingFilter`, a streaming filter for use inside an environment).

Contents
--------
Frequency weightings (EN 12299 / ISO 2631-4 / ISO 8041)
    :data:`RIDE_PARAMETERS`, :func:`ride_weighting_analog` (analogue transfer function),
    :func:`wb_magnitude`, :func:`ride_weighting_sos` and :func:`wb_weighting` (digital
    second-order sections), :func:`weighted_acceleration`, :class:`RideWeightingFilter`.
EN 12299 comfort
    :func:`block_rms` (consecutive 5 s r.m.s. values), :func:`p95` (95th percentile),
    :func:`n_mv` (mean comfort, standard method), :func:`n_mv_vertical` (its vertical
    term), :func:`cc` and :func:`cc_times` (continuous comfort Cc(t)),
    :func:`en12299_comfort_class` (the N_MV comfort scale).
Running safety
    :func:`wheel_unloading` (dQ/Q0).

The weightings
--------------
Same structure as ISO 2631-1 (see :mod:`ttb_env.comfort`): with ``s = j 2 pi f`` and
``w_i = 2 pi f_i``, ``W(s) = K Hh Hl Ht Hs`` where

* band-limit high-pass ``Hh = s^2 / (s^2 + w1 s / Q1 + w1^2)`` (2nd-order Butterworth),
* band-limit low-pass ``Hl = w2^2 / (s^2 + w2 s / Q2 + w2^2)`` (2nd-order Butterworth),
* acceleration-velocity transition ``Ht = (1 + s/w3) / (1 + s/(Q4 w4) + s^2/w4^2)``,
* upward step ``Hs = (1 + s/(Q5 w5) + s^2/w5^2) / (1 + s/(Q6 w6) + s^2/w6^2) (w5/w6)^2``.

======  ===========  ===========  =====  ===========  ===========  ===========  =====
        f1 (Q1)      f2 (Q2)      f3     f4 (Q4)      f5 (Q5)      f6 (Q6)      K
======  ===========  ===========  =====  ===========  ===========  ===========  =====
Wb      0.4 (1/√2)   100 (1/√2)   16     16 (0.55)    2.5 (0.9)    4 (0.95)     1.024
Wc      0.4 (1/√2)   100 (1/√2)   8      8 (0.63)     --           --           1
Wd      0.4 (1/√2)   100 (1/√2)   2      2 (0.63)     --           --           1
======  ===========  ===========  =====  ===========  ===========  ===========  =====

Use in EN 12299: Wb for the vertical (z) floor acceleration, Wd for the horizontal (x, y)
floor accelerations (N_MV, Cc_x, Cc_y), Wc for the seat-back x direction (complete methods
N_VA / N_VD, not implemented here). Wd is exactly :mod:`ttb_env.comfort`'s ISO 2631-1 Wd
(its parameters and digital filter are reused, not redefined).

Sources and verification (read this before changing a number)
-------------------------------------------------------------
The text of EN 12299:2009 and ISO 2631-4:2001 was not available; the parameters were
taken and checked from three independent public reproductions of ISO 8041, which defines
the same Wb as ISO 2631-4 (its Note 1: "for Wb, Table A.1 of ISO 2631-4:2001 rounds Q1 to
2 decimal places; the value here is exact"):

1. Parameters: ISO 8041 table "Parameters and transfer functions of the frequency
   weightings" as reproduced in the Larson Davis HVM200 Reference Manual, Table 3.1
   ("source: ISO 8041"; public copies on manualshive.com / easymanua.ls): Wb f1 = 0.4,
   Q1 = 1/√2, f2 = 100, Q2 = 1/√2, f3 = f4 = 16, Q4 = 0.55, f5 = 2.5, Q5 = 0.9, f6 = 4,
   Q6 = 0.95, K = 1.024; Wc f3 = f4 = 8, Q4 = 0.63, K = 1.
2. Magnitude and phase table: ISO 8041-1:2017 Annex B, Table B.1 (Wb), B.2 (Wc),
   B.3 (Wd), design-goal factors at the exact one-third-octave centres 10^(n/10) Hz to
   4 significant figures (as transcribed in the tests of the open-source *phonometry*
   project, jmrplens/phonometry, ``tests/reference_data/vibration.py``). The analogue
   function here reproduces all 37 rows of Table B.1 (0.1-398 Hz) within their print
   rounding (largest deviation 0.05 %, at 6.31 Hz: 1.0545 vs 1.054), and the printed
   phase within 0.06 deg. The values used in the tests (factor, at the exact centre of the
   nominal band): 0.5 Hz 0.3347, 1 Hz 0.3853, 2 Hz 0.4168, 4 Hz 0.885, 6.3 Hz 1.054,
   8 Hz 1.026, 16 Hz 0.8144, 31.5 Hz 0.4906, 100 Hz 0.1154 (and all other rows).
3. Reference value: ISO 8041 Table 1, |Wb| = 0.8126 at 100 rad/s (15.915 Hz) (listed by
   ZETLab's "frequency weighting functions" page together with Wc 0.5145 and Wd 0.1261,
   which :mod:`ttb_env.comfort`'s Wd reproduces, 0.12608). Reproduced: 0.81258.

Discrepancies found
~~~~~~~~~~~~~~~~~~~
* ``docs/standards.md`` (shared summary) gives Q4 = 0.55, Q5 = 0.9, Q6 = 0.95 (correct) but
  K = 0.4 together with the normalised upward step ``Hs ... (w5/w6)^2``: that is wrong by a
  factor 2.56 (|W(6.3 Hz)| = 0.41 instead of 1.054). K = 0.4 is the BS 6841:1987 gain,
  which belongs to the *un-normalised* step (without ``(w5/w6)^2``):
  0.4 = 1.024 (2.5/4)^2 exactly, so both forms give the same curve. With the normalised
  step used here (ISO 2631-4 / ISO 8041 form), K = 1.024. It also rounds Q1 to 0.71
  (exact 1/√2) and does not state Q2 (also 1/√2).
* The task brief gave Q4 = 0.63 ("Q3 = Q4"), Q5 = 0.8, Q6 = 0.8 with K = 1.024. Those
  values disagree with Table B.1 by up to 13 % (at 15.85 Hz: 0.923 vs 0.8144) and give
  0.921 instead of 0.8126 at the 100 rad/s reference; they are not used. (Q4 = 0.63 is the
  ISO 2631-1 Wc/Wd/Wk transition value; the transition has no "Q3": its numerator
  ``1 + s/w3`` is first order.)
* The rest of the summary's EN 12299 section agrees with what is implemented: Wb vertical,
  Wd horizontal; Cc(t) the r.m.s. over the preceding 5 s; N_MV from the 95th percentiles of
  consecutive 5 s r.m.s. values (EN 12299 zones: 5 min = 60 blocks); the comfort scale.
  The wheel-unloading limit it mentions (about 0.6, "check EN 14363") was not verified and
  is not coded here.

Digital realisation
-------------------
Designed with :mod:`ttb_env.comfort`'s helpers (imported, not copied): the band-limit
high-pass ``Hh`` by the bilinear transform pre-warped at f1, and the product of the other
sections with its poles mapped exactly (``z = exp(p / fs)``) and a least-squares, minimum-
phase, magnitude-matched numerator (``ttb_env.comfort._magnitude_matched``). For Wb the
upward step ``Hs`` is included in that fit (``Hs Ht Hl``, 6 poles) below fs = 1 kHz:
pre-warping ``Hs`` separately (as ``comfort`` does for Wk) leaves 5.6 % error at fs = 20 Hz
and 0.9 % at fs = 50 Hz, the joint fit 0.06 % and 0.11 %; from 1 kHz, where the 6th-order
fit becomes ill-conditioned, ``Hs`` is pre-warped bilinear (at sqrt(f5 f6), warping
negligible there) and ``Ht Hl`` fitted. When the 100 Hz band limit is at or above
0.9 fs/2 its poles are put at z = 0 (it becomes an FIR correction of its in-band droop),
as in :func:`ttb_env.comfort.iso2631_sos`.

Measured magnitude agreement with the analogue weighting, 0.1 Hz <= f <= min(fs/4, 400 Hz),
fs from 20 Hz to 50 kHz: within 0.25 % (Wb), 0.27 % (Wc) and 0.31 % (Wd, ``comfort``'s
filter); the tests assert 0.3 % (Wb, Wc) and 0.4 % (Wd). Up to 0.45 fs: within 2 %.
Phase is not matched: the digital Wb output leads the analogue one by an almost constant
time, measured 0.35 samples at fs = 50 Hz, 0.53 at 100 Hz, 0.75 at 200 Hz, 1.07 at 1 kHz
(e.g. 5.3 ms, 15 deg at 8 Hz, for fs = 100 Hz); r.m.s. values depend on magnitude only.

EN 12299 comfort indices
------------------------
``a_w`` is the weighted acceleration, the filter starting at rest at the first sample
(the whole record is used, as a measurement would; the 0.4 Hz band limit settles in
about 3 s, so the first block of a record that starts with motion contains a start-up
transient).

* Block r.m.s.: consecutive, non-overlapping blocks of ``n_b = round(block fs)`` samples
  (default 5 s) from the first sample; a trailing partial block is dropped; a record
  shorter than one block is refused (``ValueError`` naming the argument and the samples
  needed). A record of at least 30 s gives at least 6 blocks.
* ``a_P95``: the 95th percentile of the block values, linear interpolation between order
  statistics (``numpy.percentile``, default method): with values sorted ascending
  ``v_0 <= ... <= v_{m-1}``, ``h = 0.95 (m - 1)``, ``a_P95 = v_floor(h) + (h - floor(h))
  (v_floor(h)+1 - v_floor(h))``. For EN 12299's 60 blocks: ``v_56 + 0.05 (v_57 - v_56)``.
  With one block, ``a_P95`` is that block's value.
* Mean comfort, standard method (floor, standing/seated passengers):
  ``N_MV = 6 sqrt((a_XP95^Wd)^2 + (a_YP95^Wd)^2 + (a_ZP95^Wb)^2)``; vertical part
  ``6 a_ZP95^Wb`` (what a vertical-only model can report).
* Continuous comfort ``Cc(t) = sqrt(mean(a_w^2))`` over the ``n_w = round(window fs)``
  samples preceding ``t``: with sample ``i`` standing for the interval
  ``[i/fs, (i+1)/fs)``, the value at ``t`` uses samples ``round(t fs) - n_w ..
  round(t fs) - 1``. Evaluated at ``t_k = window + k step`` (default every 1 s; the update
  interval is this module's choice) while ``round(t_k fs) <= n_samples``. Hence with the
  defaults ``Cc(5 s), Cc(10 s), ...`` equal the N_MV block values.
* Comfort scale for N_MV (EN 12299): N < 1 very comfortable, 1 <= N < 2 comfortable,
  2 <= N < 4 medium, 4 <= N < 5 uncomfortable, N >= 5 very uncomfortable.

Wheel unloading
---------------
``dQ/Q0 = max over wheels and time of (Q0 - Q(t)) / Q0``, with Q the vertical wheel-rail
contact force (compression positive) and Q0 the static wheel load. 1 means a wheel lost
contact (Q = 0); a value above 1 means a tension force, which a linear contact model
without lift-off can produce; a negative value means no wheel was ever unloaded below its
static load.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy import signal as _sps

from .comfort import (
    FS_MIN,
    ISO2631_PARAMETERS,
    WeightingFilter,
    _Q_BAND,
    _analog_sections,
    _bilinear_prewarped,
    _df2t_step_matrix,
    _finite_array,
    _magnitude_matched,
    _nb_sosfilt,
    _positive_fs,
    _real_scalar,
    _weighting_name as _iso_weighting_name,
    iso2631_sos,
    weighting_response,
)
from .jit import jit

__all__ = [
    "RIDE_PARAMETERS",
    "EN12299_BLOCK",
    "EN12299_COMFORT_SCALE",
    "ride_weighting_analog",
    "wb_magnitude",
    "ride_weighting_sos",
    "wb_weighting",
    "weighted_acceleration",
    "RideWeightingFilter",
    "block_rms",
    "p95",
    "n_mv",
    "vertical_comfort",
    "n_mv_vertical",
    "cc",
    "cc_times",
    "en12299_comfort_class",
    "wheel_unloading",
]

# --------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------

#: Weighting parameters (frequencies in Hz), ISO 8041 / ISO 2631-4 / EN 12299; see the
#: module docstring for sources. ``f5 = f6 = inf`` means "no upward step" (Hs = 1).
#: "Wd" is a copy of :data:`ttb_env.comfort.ISO2631_PARAMETERS` ["Wd"].
RIDE_PARAMETERS = {
    "Wb": dict(f1=0.4, Q1=_Q_BAND, f2=100.0, Q2=_Q_BAND, f3=16.0, f4=16.0, Q4=0.55,
               f5=2.5, Q5=0.9, f6=4.0, Q6=0.95, K=1.024),
    "Wc": dict(f1=0.4, Q1=_Q_BAND, f2=100.0, Q2=_Q_BAND, f3=8.0, f4=8.0, Q4=0.63,
               f5=math.inf, Q5=1.0, f6=math.inf, Q6=1.0, K=1.0),
    "Wd": dict(ISO2631_PARAMETERS["Wd"]),
}

#: EN 12299 block (and Cc window) duration [s].
EN12299_BLOCK = 5.0

#: EN 12299 comfort scale for N_MV: (upper limit, exclusive; class name), increasing.
EN12299_COMFORT_SCALE = (
    (1.0, "very comfortable"),
    (2.0, "comfortable"),
    (4.0, "medium"),
    (5.0, "uncomfortable"),
    (math.inf, "very uncomfortable"),
)

# Below this sampling rate [Hz] the Wb upward step is included in the magnitude-matched
# fit; from it on it is pre-warped bilinear (the 6th-order fit is ill-conditioned there).
_FS_JOINT_FIT_MAX = 1000.0

# --------------------------------------------------------------------------------------
# Validation helpers
# --------------------------------------------------------------------------------------


def _weighting_name(weighting):
    return _iso_weighting_name(weighting, RIDE_PARAMETERS)


def _positive_duration(name, value):
    value = _real_scalar(name, value)
    if value <= 0.0:
        raise ValueError(f"{name}={value!r} s is invalid: expected a duration > 0 s")
    return value


def _n_samples(name, duration, fs):
    """Number of samples ``round(duration fs)`` (>= 1) of a duration [s] at ``fs`` [Hz]."""
    n = int(round(duration * fs))
    if n < 1:
        raise ValueError(
            f"{name}={duration!r} s is shorter than one sample at fs={fs:g} Hz")
    return n


def _record(name, value):
    """A finite 1-D (n_samples,) or 2-D (n_samples, n_channels) record as float array."""
    x = _finite_array(name, value)
    if x.ndim not in (1, 2):
        raise ValueError(
            f"{name} must be a 1-D (n_samples,) or 2-D (n_samples, n_channels) array; "
            f"got shape {x.shape}")
    return x


def _check_length(name, n_samples, n_needed, fs, duration, what):
    if n_samples < n_needed:
        raise ValueError(
            f"{name} has {n_samples} samples ({n_samples / fs:g} s at fs={fs:g} Hz) but "
            f"{what} of {duration:g} s needs at least {n_needed} samples")


# --------------------------------------------------------------------------------------
# Analogue weightings
# --------------------------------------------------------------------------------------


def ride_weighting_analog(f, weighting="Wb"):
    """Analogue frequency weighting ``W(j 2 pi f) = K Hh Hl Ht Hs`` (module docstring).

    Parameters
    ----------
    f : float or array_like, any shape
        Frequency [Hz], finite and >= 0.
    weighting : {"Wb", "Wc", "Wd"}
        Wb: vertical (EN 12299 z, ISO 2631-4); Wc: seat back x; Wd: horizontal x, y.

    Returns
    -------
    W : complex ndarray, shape of ``f``
        Dimensionless complex weighting (0-d array for scalar ``f``).

    Raises
    ------
    ValueError
        Unknown ``weighting``; non-finite or negative ``f``.
    """
    return weighting_response(f, RIDE_PARAMETERS[_weighting_name(weighting)])


def wb_magnitude(f):
    """Magnitude ``|Wb(j 2 pi f)|`` of the analogue EN 12299 / ISO 2631-4 Wb weighting.

    Parameters
    ----------
    f : float or array_like, any shape
        Frequency [Hz], finite and >= 0.

    Returns
    -------
    ndarray, shape of ``f``
        Dimensionless weighting factor (0-d array for scalar ``f``); e.g. 0.3853 at 1 Hz,
        1.054 at 6.31 Hz (the maximum), 0.8126 at 100 rad/s.
    """
    return np.abs(ride_weighting_analog(f, "Wb"))


# --------------------------------------------------------------------------------------
# Digital weightings
# --------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=32)
def _design(fs, name):
    """Second-order sections of weighting ``name`` at ``fs`` [Hz] (validated); read-only."""
    if name == "Wd":
        sos = iso2631_sos(fs, "Wd")
    else:
        p = RIDE_PARAMETERS[name]
        sec = _analog_sections(p)
        drop_lowpass = p["f2"] >= 0.9 * fs / 2.0
        rows = [_bilinear_prewarped(*sec["Hh"], fs)]
        fitted = [sec["Ht"], sec["Hl"]]
        at_origin = [False, drop_lowpass]
        if "Hs" in sec:
            if fs < _FS_JOINT_FIT_MAX:
                fitted.insert(0, sec["Hs"])
                at_origin.insert(0, False)
            else:
                rows.append(_bilinear_prewarped(*sec["Hs"], fs))
        bz, az = _magnitude_matched(fitted, fs, poles_at_origin=at_origin,
                                    f_fit_max=0.45 * fs)
        sos = np.vstack([np.array(rows), _sps.tf2sos(bz, az)])
        sos[0, :3] *= p["K"]
    sos = np.ascontiguousarray(sos, dtype=float)
    sos.setflags(write=False)
    return sos


def ride_weighting_sos(fs, weighting="Wb"):
    """Digital frequency weighting as second-order sections.

    Parameters
    ----------
    fs : float
        Sampling rate [Hz], finite and >= 20 Hz (``ttb_env.comfort.FS_MIN``).
    weighting : {"Wb", "Wc", "Wd"}
        "Wd" returns :func:`ttb_env.comfort.iso2631_sos` ``(fs, "Wd")`` unchanged.

    Returns
    -------
    sos : ndarray, shape (n_sections, 6)
        Rows ``[b0, b1, b2, 1, a1, a2]`` for :func:`scipy.signal.sosfilt`; input and output
        in the same unit (m/s^2). Magnitude within 0.3 % (Wd: 0.4 %) of
        :func:`ride_weighting_analog` for 0.1 Hz <= f <= min(fs/4, 400 Hz), within 2 % up
        to 0.45 fs; phase not matched (module docstring).

    Raises
    ------
    ValueError
        Non-finite or too small ``fs``; unknown ``weighting``.
    """
    name = _weighting_name(weighting)
    fs = _positive_fs(fs, FS_MIN)
    return np.array(_design(fs, name))


def wb_weighting(fs):
    """Digital EN 12299 / ISO 2631-4 Wb weighting as second-order sections.

    Parameters
    ----------
    fs : float
        Sampling rate [Hz], finite and >= 20 Hz.

    Returns
    -------
    sos : ndarray, shape (n_sections, 6)
        See :func:`ride_weighting_sos`.
    """
    return ride_weighting_sos(fs, "Wb")


def weighted_acceleration(a, fs, weighting="Wb"):
    """Frequency-weighted acceleration, the filter starting at rest.

    Parameters
    ----------
    a : array_like, shape (n_samples,) or (n_samples, n_channels)
        Unweighted acceleration [m/s^2] sampled at ``fs``; channels filtered independently.
    fs : float
        Sampling rate [Hz], >= 20 Hz.
    weighting : {"Wb", "Wc", "Wd"}

    Returns
    -------
    ndarray, shape of ``a``
        Weighted acceleration [m/s^2].
    """
    x = _record("a", a)
    return _weighted(x, fs, weighting)


def _weighted(x, fs, weighting):
    return _filtered(x, _positive_fs(fs, FS_MIN), _weighting_name(weighting))


def _filtered(x, fs, name):
    """Record ``x`` (n_samples, ...) filtered by weighting ``name`` at ``fs`` [Hz] (both valid)."""
    y = _nb_sosfilt(_design(fs, name), np.ascontiguousarray(x, float).reshape(x.shape[0], -1))
    return y.reshape(x.shape)


class RideWeightingFilter(WeightingFilter):
    """Stateful (streaming) Wb / Wc / Wd weighting filter.

    The :class:`ttb_env.comfort.WeightingFilter` machinery (``step``, ``filter``,
    ``reset``, attributes ``sos`` and ``n_sections``; deterministic and picklable) with
    the sections of :func:`ride_weighting_sos`.

    Parameters
    ----------
    fs : float
        Sampling rate [Hz], >= 20 Hz.
    weighting : {"Wb", "Wc", "Wd"}
    """

    def __init__(self, fs, weighting="Wb"):
        self.weighting = _weighting_name(weighting)
        self.method = "matched"
        self.fs = _positive_fs(fs, FS_MIN)
        self.sos = ride_weighting_sos(self.fs, self.weighting)
        self._coef = tuple(
            (float(r[0]), float(r[1]), float(r[2]), float(r[4]), float(r[5]))
            for r in self.sos
        )
        self._M = _df2t_step_matrix(self._coef)
        self.reset()

    def __repr__(self):
        return f"RideWeightingFilter(fs={self.fs!r}, weighting={self.weighting!r})"


# --------------------------------------------------------------------------------------
# EN 12299 comfort
# --------------------------------------------------------------------------------------


def _block_rms(name, x, fs, block):
    """r.m.s. of consecutive full blocks of a validated record ``x`` (weighted)."""
    n_b = _n_samples("block", block, fs)
    _check_length(name, x.shape[0], n_b, fs, block, "one block")
    return _nb_block_rms(x.reshape(x.shape[0], -1), n_b).reshape((x.shape[0] // n_b,) + x.shape[1:])


@jit(contract=False)
def _nb_block_rms(y, n_b):
    """r.m.s. of the ``n // n_b`` consecutive full blocks of ``n_b`` samples of every column of ``y`` (n, c):
    (n // n_b, c), each ``sqrt(sum(y^2) / n_b)`` summed in order, without fused multiply-adds."""
    m = y.shape[0] // n_b
    out = np.empty((m, y.shape[1]))
    for col in range(y.shape[1]):
        for k in range(m):
            acc = 0.0
            for i in range(k * n_b, (k + 1) * n_b):
                acc += y[i, col] * y[i, col]
            out[k, col] = np.sqrt(acc / n_b)
    return out


@jit(contract=False)
def _nb_window_rms(y, ends, n_w):
    """Running r.m.s. of every column of ``y`` (n, c) over the windows of ``n_w`` samples ending (exclusive) at
    ``ends``: ``sqrt(max(0, (S[end] - S[end - n_w]) / n_w))`` with ``S`` the cumulative sum of ``y^2`` from 0
    (``numpy.cumsum``'s order, no fused multiply-adds); (len(ends), c)."""
    n, c = y.shape
    S = np.zeros(n + 1)
    out = np.empty((ends.shape[0], c))
    for col in range(c):
        for i in range(n):
            S[i + 1] = S[i] + y[i, col] * y[i, col]
        for k in range(ends.shape[0]):
            ms = (S[ends[k]] - S[ends[k] - n_w]) / n_w
            out[k, col] = np.sqrt(max(ms, 0.0))
    return out


def block_rms(a_w, fs, block=EN12299_BLOCK):
    """r.m.s. values of consecutive, non-overlapping blocks of an (already weighted) record.

    Parameters
    ----------
    a_w : array_like, shape (n_samples,) or (n_samples, n_channels)
        Acceleration [m/s^2] sampled at ``fs`` (normally weighted).
    fs : float
        Sampling rate [Hz], > 0.
    block : float
        Block duration [s], > 0 (default 5 s); a block is ``round(block fs)`` samples.

    Returns
    -------
    ndarray, shape (n_blocks,) or (n_blocks, n_channels)
        r.m.s. of each block [m/s^2], ``n_blocks = n_samples // round(block fs)`` (a trailing
        partial block is dropped; 30 s give 6 blocks of 5 s).

    Raises
    ------
    ValueError
        Non-finite values, wrong shape, or fewer samples than one block (the message names
        ``a_w`` and the samples needed).
    """
    x = _record("a_w", a_w)
    fs = _positive_fs(fs)
    block = _positive_duration("block", block)
    return _block_rms("a_w", x, fs, block)


def p95(values):
    """95th percentile along axis 0 (linear interpolation between order statistics).

    Parameters
    ----------
    values : array_like, shape (n_values,) or (n_values, n_channels)
        Finite values (e.g. block r.m.s. values [m/s^2]), at least one.

    Returns
    -------
    float or ndarray, shape (n_channels,)
        ``v_j + (h - j) (v_{j+1} - v_j)`` with ``v`` sorted ascending, ``h = 0.95 (n - 1)``,
        ``j = floor(h)`` (:func:`numpy.percentile`, method "linear"); same unit as ``values``.
    """
    v = _record("values", values)
    out = np.percentile(v, 95.0, axis=0)
    return float(out) if v.ndim == 1 else out


def _p95_of(name, a, fs, weighting, block):
    return _p95_of_weighted(name, _weighted(a, fs, weighting), fs, block)


def _p95_of_weighted(name, y, fs, block):
    """95th percentile of the block r.m.s. values of a weighted record ``y`` (validated)."""
    return np.percentile(_block_rms(name, y, fs, block), 95.0, axis=0)


def n_mv_vertical(a_z, fs, block=EN12299_BLOCK):
    """Vertical part of the EN 12299 mean comfort (standard method), ``6 a_ZP95^Wb``.

    Parameters
    ----------
    a_z : array_like, shape (n_samples,) or (n_samples, n_channels)
        Unweighted vertical floor acceleration [m/s^2] sampled at ``fs`` (channels, e.g. one
        per car, evaluated independently); at least one block long.
    fs : float
        Sampling rate [Hz], >= 20 Hz.
    block : float
        Block duration [s] (default 5 s, EN 12299).

    Returns
    -------
    float or ndarray, shape (n_channels,)
        ``6 a_ZP95^Wb`` (dimensionless comfort index): 6 times the 95th percentile
        (:func:`p95`) of the block r.m.s. values (:func:`block_rms`) of the Wb-weighted
        acceleration.

    Raises
    ------
    ValueError
        Non-finite values, wrong shape, fs < 20 Hz, or a record shorter than one block.
    """
    a = _record("a_z", a_z)
    fs = _positive_fs(fs, FS_MIN)
    block = _positive_duration("block", block)
    out = 6.0 * _p95_of("a_z", a, fs, "Wb", block)
    return float(out) if a.ndim == 1 else out


def n_mv(a_xp, a_yp, a_zp, fs, block=EN12299_BLOCK):
    """EN 12299 mean comfort, standard method, ``N_MV``.

    ``N_MV = 6 sqrt((a_XP95^Wd)^2 + (a_YP95^Wd)^2 + (a_ZP95^Wb)^2)``.

    Parameters
    ----------
    a_xp, a_yp, a_zp : array_like, shape (n_samples,) or (n_samples, n_channels)
        Unweighted longitudinal (x), lateral (y) and vertical (z) floor accelerations
        [m/s^2], same shape, sampled at ``fs``; at least one block long.
    fs : float
        Sampling rate [Hz], >= 20 Hz.
    block : float
        Block duration [s] (default 5 s).

    Returns
    -------
    float or ndarray, shape (n_channels,)
        N_MV (dimensionless); see :func:`en12299_comfort_class` for its scale.

    Raises
    ------
    ValueError
        Non-finite values, wrong or different shapes, fs < 20 Hz, or records shorter than
        one block.
    """
    ax, ay, az = (_record(n, v) for n, v in (("a_xp", a_xp), ("a_yp", a_yp), ("a_zp", a_zp)))
    for name, arr in (("a_yp", ay), ("a_zp", az)):
        if arr.shape != ax.shape:
            raise ValueError(
                f"{name} must have the shape of a_xp {ax.shape}; got {arr.shape}")
    fs = _positive_fs(fs, FS_MIN)
    block = _positive_duration("block", block)
    px = _p95_of("a_xp", ax, fs, "Wd", block)
    py = _p95_of("a_yp", ay, fs, "Wd", block)
    pz = _p95_of("a_zp", az, fs, "Wb", block)
    out = 6.0 * np.sqrt(px**2 + py**2 + pz**2)
    return float(out) if ax.ndim == 1 else out


@functools.lru_cache(maxsize=64)
def _cc_ends(n_samples, fs, window, step):
    """End indices (exclusive) ``round(t_k fs)`` of the Cc windows (read-only) and the window length."""
    n_w = _n_samples("window", window, fs)
    k_max = int(math.floor((n_samples / fs - window) / step + 1e-9))
    ends = np.rint((window + step * np.arange(k_max + 1)) * fs).astype(np.int64)
    ends = ends[(ends >= n_w) & (ends <= n_samples)]
    ends.flags.writeable = False
    return ends, n_w


def cc_times(n_samples, fs, window=EN12299_BLOCK, step=1.0):
    """Times [s] at which :func:`cc` evaluates Cc for a record of ``n_samples`` samples.

    Parameters
    ----------
    n_samples : int
        Record length (samples), >= ``round(window fs)``.
    fs : float
        Sampling rate [Hz], > 0.
    window, step : float
        Cc window and update interval [s], > 0.

    Returns
    -------
    ndarray, shape (n_values,)
        ``t_k = window + k step`` [s] (time 0 at the start of the first sample) with
        ``round(t_k fs) <= n_samples``; rounded to whole samples (``round(t_k fs) / fs``).
    """
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)):
        raise ValueError(f"n_samples must be an integer; got {n_samples!r}")
    fs = _positive_fs(fs)
    window = _positive_duration("window", window)
    step = _positive_duration("step", step)
    n_w = _n_samples("window", window, fs)
    _check_length("n_samples", int(n_samples), n_w, fs, window, "one window")
    ends, _ = _cc_ends(int(n_samples), fs, window, step)
    return ends / fs


def cc(a, fs, weighting, window=EN12299_BLOCK, step=1.0):
    """EN 12299 continuous comfort ``Cc(t)``: running r.m.s. of the weighted acceleration.

    Parameters
    ----------
    a : array_like, shape (n_samples,) or (n_samples, n_channels)
        Unweighted floor acceleration [m/s^2] sampled at ``fs``, at least one window long.
    fs : float
        Sampling rate [Hz], >= 20 Hz.
    weighting : {"Wb", "Wc", "Wd"}
        "Wb" for Cc_z (vertical), "Wd" for Cc_x and Cc_y.
    window : float
        Averaging window [s], the duration preceding each evaluation time (default 5 s).
    step : float
        Update interval [s] (default 1 s).

    Returns
    -------
    ndarray, shape (n_values,) or (n_values, n_channels)
        Cc [m/s^2] at the times :func:`cc_times` ``(n_samples, fs, window, step)``:
        ``t_k = window + k step``; value k is the r.m.s. of samples
        ``round(t_k fs) - round(window fs) .. round(t_k fs) - 1`` of the weighted record.

    Raises
    ------
    ValueError
        Non-finite values, wrong shape, fs < 20 Hz, unknown weighting, non-positive window
        or step, or a record shorter than one window.
    """
    x = _record("a", a)
    fs = _positive_fs(fs, FS_MIN)
    window = _positive_duration("window", window)
    step = _positive_duration("step", step)
    n_w = _n_samples("window", window, fs)
    _check_length("a", x.shape[0], n_w, fs, window, "one window")
    return _cc_of_weighted(_weighted(x, fs, weighting), fs, window, step)


def _cc_of_weighted(y, fs, window, step):
    """:func:`cc` of a weighted record ``y`` (validated, at least one window long)."""
    ends, n_w = _cc_ends(y.shape[0], fs, window, step)
    return _nb_window_rms(y.reshape(y.shape[0], -1), ends, n_w).reshape(ends.shape + y.shape[1:])


def vertical_comfort(a_z, fs, block=EN12299_BLOCK, step=1.0):
    """:func:`n_mv_vertical` and the largest :func:`cc` (Wb, window ``block``, ``step``) of every channel of
    ``a_z`` from one Wb filtering (the same numbers; what the environments report at an episode's end).

    Parameters as :func:`n_mv_vertical` (``a_z`` (n_samples, n_channels)).  Returns ``(n_mv_z, cc_z_max)``,
    each (n_channels,): the comfort index [-] and the largest continuous comfort [m/s^2].
    """
    a = _record("a_z", a_z)
    fs = _positive_fs(fs, FS_MIN)
    block, step = _positive_duration("block", block), _positive_duration("step", step)
    y = _filtered(a, fs, "Wb")
    return 6.0 * _p95_of_weighted("a_z", y, fs, block), _cc_of_weighted(y, fs, block, step).max(axis=0)


def en12299_comfort_class(n_mv_value):
    """EN 12299 comfort scale for the mean comfort index N_MV.

    Parameters
    ----------
    n_mv_value : float
        N_MV (or its vertical part), finite and >= 0 (dimensionless).

    Returns
    -------
    str
        "very comfortable" (N < 1), "comfortable" (1 <= N < 2), "medium" (2 <= N < 4),
        "uncomfortable" (4 <= N < 5), "very uncomfortable" (N >= 5).
    """
    n = _real_scalar("n_mv_value", n_mv_value)
    if n < 0.0:
        raise ValueError(f"n_mv_value={n!r} is invalid: expected a comfort index >= 0")
    for upper, label in EN12299_COMFORT_SCALE:
        if n < upper:
            return label
    return EN12299_COMFORT_SCALE[-1][1]  # pragma: no cover - inf is never reached


# --------------------------------------------------------------------------------------
# Running safety
# --------------------------------------------------------------------------------------


def wheel_unloading(q, q0):
    """Wheel unloading ratio ``dQ/Q0 = max over wheels and time of (Q0 - Q) / Q0``.

    Parameters
    ----------
    q : array_like, shape (n_samples, n_wheels)
        Vertical wheel-rail contact forces [N] (compression positive), at least one sample.
    q0 : array_like, shape (n_wheels,)
        Static wheel loads [N], finite and > 0.

    Returns
    -------
    float
        dQ/Q0 (dimensionless): 1 at loss of contact (Q = 0), above 1 for a tensile contact
        force, negative if no wheel ever dropped below its static load.

    Raises
    ------
    ValueError
        Non-finite values, wrong shapes, no samples, or a non-positive static load.
    """
    Q = _finite_array("q", q)
    if Q.ndim != 2 or Q.shape[0] < 1 or Q.shape[1] < 1:
        raise ValueError(
            f"q must be a 2-D array (n_samples, n_wheels) with n_samples, n_wheels >= 1; "
            f"got shape {Q.shape}")
    Q0 = _finite_array("q0", q0)
    if Q0.shape != (Q.shape[1],):
        raise ValueError(
            f"q0 must have shape (n_wheels,) = ({Q.shape[1]},) to match q {Q.shape}; "
            f"got shape {Q0.shape}")
    if np.any(Q0 <= 0.0):
        raise ValueError(
            f"q0 must contain static wheel loads > 0 N; got a minimum of {Q0.min()!r}")
    return float(np.max((Q0 - Q) / Q0))
