"""Sperling ride index Wz: the frequency weighting ``B(f)``, the spectral and the classic form.

All quantities are SI: accelerations in m/s^2, frequencies in Hz, sampling rates in Hz. The
only exception is inside the Sperling formulas, whose classic form is defined for
accelerations in cm/s^2; the functions here take m/s^2 and convert internally (factor 100).

Contents: :func:`sperling_weight_B`, :func:`sperling_F`, :func:`sperling_wz` (spectral form),
:func:`sperling_wz_sine` (classic single-frequency form). The input validation is
:mod:`ttb_env.comfort`'s (imported, not copied).

Sperling ride index
-------------------
Classic single-frequency form (Sperling; e.g. Garg & Dukkipati, *Dynamics of Railway
Vehicle Systems*, 1984): ``Wz = 0.896 (a^3 F(f) / f)^0.1`` with ``a`` the peak
acceleration amplitude in cm/s^2 and
vertical ``F = 0.325 f^2`` (0.5 <= f < 5.9 Hz), ``400/f^2`` (5.9 <= f < 20 Hz),
``1`` (f >= 20 Hz); lateral ``F = 0.8 f^2`` (0.5 <= f < 5.4), ``650/f^2`` (5.4 <= f < 26),
``1`` (f >= 26) (the lateral values come from secondary sources only).

Spectral form implemented by :func:`sperling_wz` (project ``docs/standards.md``)::

    Wz = ( 2 * integral_{band} (100 a(f))^2 B(f)^2 df )^0.15

where ``a(f)^2 = G_a(f)`` is the ONE-SIDED power spectral density of the acceleration in
(m/s^2)^2/Hz, i.e. ``integral G_a df = mean(a^2)`` (Parseval). Discretely, with
``X_k = rfft(a)`` of an N-sample record, the power per bin is
``P_k = G_a(f_k) df = c_k |X_k|^2 / N^2`` with ``c_k = 2`` except ``c_0 = c_{N/2} = 1``,
and ``Wz = (2e4 * sum_{band} P_k B(f_k)^2)^0.15``. For a sine of amplitude A (m/s^2)
``sum P_k = A^2/2``, hence ``Wz = (100 A B(f))^0.3``: this is the normalisation that makes
the spectral form reproduce the classic formula (same as integrating a Welch PSD with the
factor 2, as in common Sperling implementations). The two forms agree within 1 % over
0.75-10 Hz, 3.5 % at 0.5 Hz and 5 % at 20 Hz (vertical), since ``B`` is a rational fit of
``0.896^(10/3) (F/f)^(1/3)``. ``B_v`` is given by the formula below; the lateral weighting
is ``B_h = 1.25 B_v`` (secondary sources). The default integration band is 0.5-30 Hz
(truncated at fs/2), the conventional Sperling range.

Scale: 1 just noticeable, 2 clearly noticeable, 2.5 more pronounced but not unpleasant,
3 strong, irregular but tolerable, 3.25 very irregular, 3.5 extremely irregular,
unpleasant, 4 extremely unpleasant, harmful over time.
"""

from __future__ import annotations

import functools

import numpy as np

from .comfort import _finite_array, _positive_fs, _real_scalar
from .jit import jit

__all__ = ["sperling_weight_B", "sperling_wz", "sperling_wz_sine", "sperling_F"]

_SPERLING_DIRECTIONS = ("vertical", "lateral")


def _direction_name(direction):
    if direction not in _SPERLING_DIRECTIONS:
        raise ValueError(
            f"direction={direction!r} is unknown: valid values are {_SPERLING_DIRECTIONS}"
        )
    return direction


def sperling_weight_B(f, direction="vertical"):
    """Sperling frequency weighting ``B(f)`` for the spectral Wz.

    ``B_v(f) = 0.588 sqrt((1.911 f^2 + (0.25 f^2)^2) / ((1 - 0.277 f^2)^2
    + (1.563 f - 0.0368 f^3)^2))``; lateral ``B_h = 1.25 B_v``.

    Parameters
    ----------
    f : float or array_like, any shape
        Frequency [Hz], finite and >= 0.
    direction : {"vertical", "lateral"}

    Returns
    -------
    ndarray, shape of ``f``
        Dimensionless weight (0-d array for scalar ``f``).
    """
    direction = _direction_name(direction)
    f = _finite_array("f", f, min_value=0.0, min_size=0)
    Bv = 0.588 * np.sqrt((1.911 * f**2 + (0.25 * f**2) ** 2)
                         / ((1.0 - 0.277 * f**2) ** 2 + (1.563 * f - 0.0368 * f**3) ** 2))
    return Bv if direction == "vertical" else 1.25 * Bv


def sperling_F(f, direction="vertical"):
    """Frequency factor ``F(f)`` of the classic Sperling formula.

    Parameters
    ----------
    f : float or array_like
        Frequency [Hz], >= 0.5.
    direction : {"vertical", "lateral"}
        vertical: 0.325 f^2 (f < 5.9), 400/f^2 (5.9 <= f < 20), 1 (f >= 20);
        lateral: 0.8 f^2 (f < 5.4), 650/f^2 (5.4 <= f < 26), 1 (f >= 26).

    Returns
    -------
    ndarray, shape of ``f``
    """
    direction = _direction_name(direction)
    f = _finite_array("f", f, min_value=0.5, min_size=0)
    if direction == "vertical":
        return np.where(f < 5.9, 0.325 * f**2, np.where(f < 20.0, 400.0 / f**2, 1.0))
    return np.where(f < 5.4, 0.8 * f**2, np.where(f < 26.0, 650.0 / f**2, 1.0))


def sperling_wz_sine(a_amp, f, direction="vertical"):
    """Classic single-frequency Sperling index ``Wz = 0.896 (a^3 F(f) / f)^0.1``.

    Parameters
    ----------
    a_amp : float
        Peak amplitude of a harmonic acceleration [m/s^2], >= 0 (converted to cm/s^2).
    f : float
        Its frequency [Hz], >= 0.5.
    direction : {"vertical", "lateral"}

    Returns
    -------
    float
        Wz (dimensionless).
    """
    a_amp = _real_scalar("a_amp", a_amp)
    if a_amp < 0.0:
        raise ValueError(f"a_amp={a_amp!r} m/s^2 is invalid: expected a value >= 0")
    f = _real_scalar("f", f)
    if f < 0.5:
        raise ValueError(f"f={f!r} Hz is invalid: the classic Sperling formula needs f >= 0.5 Hz")
    a_cm = 100.0 * a_amp
    return float(0.896 * (a_cm**3 * float(sperling_F(f, direction)) / f) ** 0.1)


def sperling_wz(a, fs, direction="vertical", band=(0.5, 30.0)):
    """Sperling ride index by the spectral form ``Wz = (2 int (100 a(f))^2 B^2 df)^0.15``.

    ``a(f)^2`` is the one-sided PSD of the record (rectangular window, whole record),
    so that a sine of amplitude A gives ``Wz = (100 A B(f))^0.3``; see the module
    docstring for the exact discrete normalisation.

    Parameters
    ----------
    a : array_like, shape (n_samples,) or (n_samples, n_records)
        Acceleration record [m/s^2] sampled at ``fs`` (at least 2 samples), or several records
        of equal length as columns. Its mean is irrelevant (``B(0) = 0`` and the band excludes
        0 Hz).
    fs : float
        Sampling rate [Hz], > 0.
    direction : {"vertical", "lateral"}
    band : (float, float)
        Integration band [Hz], ``0 <= f_lo < f_hi``; truncated at fs/2. Default 0.5-30 Hz.

    Returns
    -------
    float or ndarray, shape (n_records,)
        Wz (dimensionless); 0 for a record with no content in the band. Each column of a 2-D
        ``a`` gives the same value as the column alone.
    """
    x = _finite_array("a", a)
    if x.ndim not in (1, 2) or x.shape[0] < 2:
        raise ValueError(f"a must be a 1-D or 2-D array of at least 2 samples along axis 0; got shape {x.shape}")
    fs = _positive_fs(fs)
    direction = _direction_name(direction)
    f_lo, f_hi = _band(band)
    rows = np.ascontiguousarray(x.T) if x.ndim == 2 else x[None]   # (n_records, n): one record per row
    n = rows.shape[1]
    sel, B2 = _sperling_band(n, fs, direction, f_lo, f_hi)
    wz = _nb_weighted_power(np.fft.rfft(rows, axis=-1), sel, B2, n) ** 0.15
    return float(wz[0]) if x.ndim == 1 else wz


@jit()
def _nb_weighted_power(X, sel, B2, n):
    """``2e4 sum_k P_k B2_k`` over the bins ``sel`` of every row of ``X`` (n_records, n // 2 + 1), the ``rfft`` of
    ``n``-sample records: the one-sided power per bin ``P_k = c_k |X_k|^2 / n^2``, ``c_k = 2`` except for bin 0
    and (``n`` even) the Nyquist bin (module docstring)."""
    out = np.empty(X.shape[0])
    for r in range(X.shape[0]):
        acc = 0.0
        for j in range(sel.shape[0]):
            k = sel[j]
            p = abs(X[r, k]) ** 2 / (n * n)
            if k > 0 and not (n % 2 == 0 and k == n // 2):
                p *= 2.0
            acc += p * B2[j]
        out[r] = 2.0e4 * acc
    return out


@functools.lru_cache(maxsize=64)
def _sperling_band(n, fs, direction, f_lo, f_hi):
    """The in-band bins of an ``n``-sample record's ``rfft`` at ``fs`` [Hz] and their ``B(f)^2``
    (cached: an environment evaluates records of a few lengths over and over)."""
    f = np.fft.rfftfreq(n, d=1.0 / fs)
    sel = np.flatnonzero((f >= f_lo) & (f <= f_hi))
    B2 = sperling_weight_B(f[sel], direction) ** 2
    sel.setflags(write=False)
    B2.setflags(write=False)
    return sel, B2


def _band(band):
    try:
        f_lo, f_hi = band
    except (TypeError, ValueError):
        raise ValueError(f"band must be a pair (f_lo, f_hi) in Hz; got {band!r}") from None
    f_lo = _real_scalar("band[0]", f_lo)
    f_hi = _real_scalar("band[1]", f_hi)
    if not 0.0 <= f_lo < f_hi:
        raise ValueError(f"band={band!r} Hz is invalid: expected 0 <= f_lo < f_hi")
    return f_lo, f_hi
