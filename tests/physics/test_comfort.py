"""Tests of ttb_env.comfort (ISO 2631-1 weighting, a_w, EN 1990 levels) and ttb_env.sperling (Sperling Wz)."""

import math
import pickle

import numpy as np
import pytest
from scipy import signal

from ttb_env.comfort import (
    EN1990_BV,
    EN1990_DECK_ACC_BALLASTED,
    EN1990_DECK_ACC_DIRECT,
    ISO2631_PARAMETERS,
    WeightingFilter,
    _analog_sections,
    en1990_comfort_level,
    iso2631_analog,
    iso2631_comfort_reaction,
    iso2631_comfort_reactions,
    iso2631_sos,
    weighted_rms,
)
from ttb_env.sperling import sperling_weight_B, sperling_wz, sperling_wz_sine

# ISO 2631-1:1997 Table 3 values (factor x 1000). Wk: also in public ISO 2631 lookup tables;
# Wd: the values quoted in the brief plus ones the analogue formula reproduces to 0.05 %.
WK_TABLE = {0.5: 418, 1.0: 482, 2.0: 531, 4.0: 967, 6.3: 1054, 8.0: 1036, 12.5: 902,
            20.0: 636, 40.0: 314, 80.0: 132}
WD_TABLE = {0.5: 853, 1.0: 1011, 2.0: 890, 4.0: 512}


# ----------------------------------------------------------------------------- analogue

@pytest.mark.parametrize("weighting,table", [("Wk", WK_TABLE), ("Wd", WD_TABLE)])
def test_analog_matches_iso_table(weighting, table):
    f = np.array(list(table))
    ref = np.array(list(table.values())) / 1000.0
    got = np.abs(iso2631_analog(f, weighting))
    np.testing.assert_allclose(got, ref, rtol=0.02)
    # in fact much closer than the 2 % asked for
    assert np.max(np.abs(got / ref - 1.0)) < 0.005


def test_analog_headline_values():
    assert abs(abs(iso2631_analog(1.0)) - 0.482) < 0.01
    assert abs(abs(iso2631_analog(6.3)) - 1.054) < 0.02
    assert abs(abs(iso2631_analog(20.0)) - 0.636) < 0.015


@pytest.mark.parametrize("weighting", ["Wk", "Wd"])
def test_analog_sections_are_the_same_function(weighting):
    f = np.geomspace(0.1, 200.0, 50)
    s = 2j * np.pi * f
    H = np.ones_like(s)
    for b, a, _ in _analog_sections(ISO2631_PARAMETERS[weighting]).values():
        H *= np.polyval(b, s) / np.polyval(a, s)
    np.testing.assert_allclose(H, iso2631_analog(f, weighting), rtol=1e-12)


def test_analog_shape_and_dtype():
    W = iso2631_analog(np.ones((2, 3)))
    assert W.shape == (2, 3) and np.iscomplexobj(W)
    assert iso2631_analog(0.0) == 0.0  # band-limit high-pass


# ----------------------------------------------------------------------------- digital

@pytest.mark.parametrize("fs", [100.0, 200.0, 1000.0])
@pytest.mark.parametrize("weighting", ["Wk", "Wd"])
def test_digital_matches_analog(fs, weighting):
    sos = iso2631_sos(fs, weighting)
    assert sos.ndim == 2 and sos.shape[1] == 6
    f = np.geomspace(0.5, min(80.0, 0.3 * fs), 200)
    _, h = signal.sosfreqz(sos, worN=f, fs=fs)
    ratio = np.abs(h) / np.abs(iso2631_analog(f, weighting))
    np.testing.assert_allclose(ratio, 1.0, atol=0.02)
    # stable
    for row in sos:
        assert np.all(np.abs(np.roots(row[3:])) < 1.0)


def test_bilinear_method_accurate_only_at_high_fs():
    f = np.geomspace(0.5, 80.0, 100)
    _, h = signal.sosfreqz(iso2631_sos(1000.0, "Wk", method="bilinear"), worN=f, fs=1000.0)
    np.testing.assert_allclose(np.abs(h) / np.abs(iso2631_analog(f)), 1.0, atol=0.02)
    # at fs = 100 Hz the low-pass is dropped (with a warning) and Tustin warping is large
    with pytest.warns(UserWarning, match="dropped"):
        sos = iso2631_sos(100.0, "Wk", method="bilinear")
    _, h30 = signal.sosfreqz(sos, worN=[30.0], fs=100.0)
    assert abs(h30[0]) / abs(iso2631_analog(30.0)) < 0.8


def _poles(sos):
    return np.concatenate([np.roots(row[3:]) if row[5] != 0 or row[4] != 0 else np.zeros(2)
                           for row in sos])


def test_band_limit_poles_at_origin_only_at_low_fs():
    # 100 Hz >= 0.9 fs/2 (fs <= 222 Hz): the low-pass poles sit at z = 0 (an FIR pair)
    n_origin = lambda fs: int(np.sum(np.abs(_poles(iso2631_sos(fs, "Wk"))) < 1e-9))
    assert n_origin(100.0) == 2
    assert n_origin(200.0) == 2
    assert n_origin(1000.0) == 0


# ----------------------------------------------------------------------------- streaming

def test_step_equals_filter_scalar():
    rng = np.random.default_rng(0)
    x = rng.normal(size=3000)
    wf = WeightingFilter(100.0, "Wk")
    y_step = np.array([wf.step(v) for v in x])
    y_rec = wf.filter(x)
    np.testing.assert_allclose(y_step, y_rec, rtol=0, atol=1e-12 * np.abs(y_rec).max())
    assert isinstance(wf.step(0.1), float)


@pytest.mark.parametrize("weighting", ["Wk", "Wd"])
def test_step_equals_filter_channels(weighting):
    rng = np.random.default_rng(1)
    x = rng.normal(size=(2000, 3))
    wf = WeightingFilter(100.0, weighting)
    y_step = np.array([wf.step(row) for row in x])
    y_rec = wf.filter(x, axis=0)
    assert y_step.shape == (2000, 3)
    np.testing.assert_allclose(y_step, y_rec, rtol=0, atol=1e-12 * np.abs(y_rec).max())
    # channels are independent: channel 1 alone gives the same
    np.testing.assert_allclose(y_rec[:, 1], wf.filter(x[:, 1]), atol=1e-14)


def test_reset_pickle_determinism():
    rng = np.random.default_rng(2)
    x = rng.normal(size=600)
    wf = WeightingFilter(100.0)
    first = [wf.step(v) for v in x[:300]]
    clone = pickle.loads(pickle.dumps(wf))
    rest_a = [wf.step(v) for v in x[300:]]
    rest_b = [clone.step(v) for v in x[300:]]
    assert rest_a == rest_b
    wf.reset()
    assert [wf.step(v) for v in x[:300]] == first


def test_step_layout_errors():
    wf = WeightingFilter(100.0)
    wf.step(np.zeros(2))
    with pytest.raises(ValueError, match="reset"):
        wf.step(np.zeros(3))
    with pytest.raises(ValueError, match="reset"):
        wf.step(0.0)
    with pytest.raises(ValueError, match="a must"):
        wf.step(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="a must"):
        wf.step(np.array([0.0, np.nan]))
    wf.reset()
    with pytest.raises(ValueError, match="a must be finite"):
        wf.step(float("inf"))


# ----------------------------------------------------------------------------- a_w

@pytest.mark.parametrize("weighting", ["Wk", "Wd"])
@pytest.mark.parametrize("f0", [1.0, 4.0, 6.3, 16.0])
def test_weighted_rms_of_sine(weighting, f0):
    fs, A = 100.0, 0.7
    t = np.arange(0.0, 120.0, 1.0 / fs)
    a = A * np.sin(2 * np.pi * f0 * t)
    expected = A / math.sqrt(2.0) * abs(iso2631_analog(f0, weighting))
    got = weighted_rms(a, fs, weighting, settle_time=10.0)
    assert got == pytest.approx(expected, rel=0.02)


def test_weighted_rms_scales_linearly_and_zero():
    fs = 200.0
    a = np.random.default_rng(3).normal(size=4000)
    assert weighted_rms(3.0 * a, fs) == pytest.approx(3.0 * weighted_rms(a, fs), rel=1e-12)
    assert weighted_rms(np.zeros(100), fs) == 0.0


# ----------------------------------------------------------------------------- Sperling

@pytest.mark.parametrize("f0", [1.0, 2.0, 4.0, 8.0])
def test_sperling_spectral_equals_classic_for_sine(f0):
    fs, A = 200.0, 0.3
    t = np.arange(0.0, 64.0, 1.0 / fs)  # 64 s: integer number of periods, no leakage
    a = A * np.sin(2 * np.pi * f0 * t)
    assert sperling_wz(a, fs) == pytest.approx(sperling_wz_sine(A, f0), rel=0.02)


@pytest.mark.parametrize("f0", [0.5, 12.0, 15.0, 20.0])
def test_sperling_forms_agree_within_6_percent_at_band_edges(f0):
    # B(f) is a rational fit of the classic factor: 3.5 % off at 0.5 Hz, 5 % at 20 Hz
    fs, A = 200.0, 0.3
    t = np.arange(0.0, 64.0, 1.0 / fs)
    a = A * np.cos(2 * np.pi * f0 * t)
    assert sperling_wz(a, fs) == pytest.approx(sperling_wz_sine(A, f0), rel=0.06)


@pytest.mark.parametrize("f0", [0.8, 3.3, 7.7])
def test_sperling_spectral_closed_form_for_sine(f0):
    # exact normalisation: a sine of amplitude A gives (100 A B(f))^0.3, also off-bin
    fs, A = 100.0, 0.25
    t = np.arange(0.0, 100.0, 1.0 / fs)
    a = A * np.sin(2 * np.pi * f0 * t + 0.3)
    expected = (100.0 * A * float(sperling_weight_B(f0))) ** 0.3
    assert sperling_wz(a, fs) == pytest.approx(expected, rel=0.01)


def test_sperling_records_as_columns_match_the_closed_form_each():
    # several records at once (as the environments evaluate every car): each column gives its own
    # sine's closed form and the value of the column alone; the cached band weights follow fs and n
    fs, A = 100.0, np.array([0.25, 0.1, 0.0])
    f0 = np.array([0.8, 3.3, 7.7])
    t = np.arange(0.0, 100.0, 1.0 / fs)[:, None]
    a = A * np.sin(2 * np.pi * f0 * t + 0.3)
    wz = sperling_wz(a, fs)
    assert wz.shape == (3,)
    assert wz[:2] == pytest.approx((100.0 * A[:2] * sperling_weight_B(f0[:2])) ** 0.3, rel=0.01)
    assert wz[2] == 0.0
    for j in range(3):
        assert wz[j] == pytest.approx(sperling_wz(a[:, j], fs), rel=1e-13)
    assert sperling_wz(a[::2, 0], fs / 2) == pytest.approx(wz[0], rel=0.01)  # other n and fs
    with pytest.raises(ValueError, match="at least 2 samples"):
        sperling_wz(a[:1], fs)


def test_sperling_lateral_and_B():
    assert float(sperling_weight_B(3.0, "lateral")) == pytest.approx(
        1.25 * float(sperling_weight_B(3.0)))
    assert float(sperling_weight_B(0.0)) == 0.0
    assert sperling_wz_sine(0.0, 2.0) == 0.0
    # Wz ~ a^0.3
    assert sperling_wz_sine(2.0, 3.0) / sperling_wz_sine(1.0, 3.0) == pytest.approx(2 ** 0.3)


# ----------------------------------------------------------------------------- EN 1990, ISO Annex C

def test_en1990_constants_and_levels():
    assert EN1990_BV == {"very good": 1.0, "good": 1.3, "acceptable": 2.0}
    assert EN1990_DECK_ACC_BALLASTED == 3.5 and EN1990_DECK_ACC_DIRECT == 5.0
    assert en1990_comfort_level(0.0) == "very good"
    assert en1990_comfort_level(1.0) == "very good"
    assert en1990_comfort_level(1.0000001) == "good"
    assert en1990_comfort_level(1.3) == "good"
    assert en1990_comfort_level(1.31) == "acceptable"
    assert en1990_comfort_level(2.0) == "acceptable"
    assert en1990_comfort_level(2.01) == "not acceptable"


def test_iso2631_reactions():
    assert iso2631_comfort_reaction(0.1) == "not uncomfortable"
    assert iso2631_comfort_reaction(0.315) == "a little uncomfortable"
    assert iso2631_comfort_reaction(0.55) == "fairly uncomfortable"
    assert iso2631_comfort_reactions(0.55) == ("a little uncomfortable", "fairly uncomfortable")
    assert iso2631_comfort_reaction(1.0) == "uncomfortable"
    assert iso2631_comfort_reaction(2.0) == "very uncomfortable"
    assert iso2631_comfort_reaction(2.1) == "extremely uncomfortable"
    assert iso2631_comfort_reactions(2.1) == ("very uncomfortable", "extremely uncomfortable")


# ----------------------------------------------------------------------------- bad input

@pytest.mark.parametrize("call,match", [
    (lambda: iso2631_analog(1.0, "Wx"), "weighting"),
    (lambda: iso2631_analog([1.0, np.nan]), "f must"),
    (lambda: iso2631_analog(-1.0), "f must"),
    (lambda: iso2631_sos(0.0), "fs"),
    (lambda: iso2631_sos(-100.0), "fs"),
    (lambda: iso2631_sos(float("nan")), "fs"),
    (lambda: iso2631_sos(10.0), "fs"),
    (lambda: iso2631_sos(100.0, method="tustin"), "method"),
    (lambda: WeightingFilter(0.0), "fs"),
    (lambda: WeightingFilter(100.0, "Wz"), "weighting"),
    (lambda: weighted_rms(np.zeros((10, 2)), 100.0), "a must"),
    (lambda: weighted_rms([1.0, np.inf], 100.0), "a must"),
    (lambda: weighted_rms(np.zeros(100), 100.0, settle_time=5.0), "settle_time"),
    (lambda: weighted_rms(np.zeros(100), 100.0, settle_time=-1.0), "settle_time"),
    (lambda: sperling_wz(np.zeros(100), 0.0), "fs"),
    (lambda: sperling_wz(np.zeros(100), 100.0, direction="up"), "direction"),
    (lambda: sperling_wz(np.zeros(100), 100.0, band=(30.0, 0.5)), "band"),
    (lambda: sperling_wz(np.zeros(100), 100.0, band=(1.0,)), "band"),
    (lambda: sperling_wz([np.nan, 1.0], 100.0), "a must"),
    (lambda: sperling_wz_sine(1.0, 0.1), "f="),
    (lambda: sperling_wz_sine(-1.0, 2.0), "a_amp"),
    (lambda: en1990_comfort_level(-0.1), "peak_body_acc"),
    (lambda: en1990_comfort_level(float("nan")), "peak_body_acc"),
    (lambda: en1990_comfort_level("high"), "peak_body_acc"),
    (lambda: iso2631_comfort_reaction(-1.0), "a_w"),
])
def test_invalid_input_raises_value_error_naming_parameter(call, match):
    with pytest.raises(ValueError, match=match):
        call()
