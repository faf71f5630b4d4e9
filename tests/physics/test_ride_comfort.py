"""Tests of ttb_env.ride_comfort: EN 12299 Wb weighting, N_MV, Cc, comfort scale, dQ/Q0."""

import math
import pickle

import numpy as np
import pytest
from scipy import signal

from ttb_env.comfort import _analog_sections, iso2631_analog, iso2631_sos
from ttb_env.ride_comfort import (
    EN12299_COMFORT_SCALE,
    RIDE_PARAMETERS,
    RideWeightingFilter,
    block_rms,
    cc,
    cc_times,
    en12299_comfort_class,
    n_mv,
    n_mv_vertical,
    p95,
    ride_weighting_analog,
    ride_weighting_sos,
    wb_magnitude,
    vertical_comfort,
    wb_weighting,
    weighted_acceleration,
    wheel_unloading,
)

# ISO 8041-1:2017 Annex B, Table B.1 (Wb): design-goal weighting factor and phase [deg] at
# the exact one-third-octave centre 10^(n/10) Hz, band number n -> (factor, phase), factors
# to 4 significant figures (transcription in jmrplens/phonometry,
# tests/reference_data/vibration.py). Nominal bands quoted in the module docstring:
# 0.5 Hz (n=-3) 0.3347, 1 Hz (0) 0.3853, 2 Hz (3) 0.4168, 4 Hz (6) 0.885,
# 6.3 Hz (8) 1.054, 8 Hz (9) 1.026, 16 Hz (12) 0.8144, 31.5 Hz (15) 0.4906.
WB_TABLE_B1 = {
    -10: (0.02494, 160.0), -9: (0.03941, 154.5), -8: (0.06198, 147.4), -7: (0.09645, 138.1),
    -6: (0.1464, 126.0), -5: (0.2113, 110.7), -4: (0.2800, 93.14), -3: (0.3347, 75.73),
    -2: (0.3666, 60.94), -1: (0.3808, 49.84), 0: (0.3853, 42.42), 1: (0.3864, 38.51),
    2: (0.3916, 38.27), 3: (0.4168, 41.76), 4: (0.4960, 46.57), 5: (0.6653, 45.79),
    6: (0.8850, 34.64), 7: (1.026, 17.75), 8: (1.054, 1.77), 9: (1.026, -11.94),
    10: (0.9745, -24.56), 11: (0.9042, -37.1), 12: (0.8144, -49.93), 13: (0.7088, -62.89),
    14: (0.5973, -75.75), 15: (0.4906, -88.55), 16: (0.3950, -101.7), 17: (0.3118, -116.0),
    18: (0.2389, -132.2), 19: (0.1734, -150.9), 20: (0.1154, -171.3), 21: (0.06929, -191.3),
    22: (0.03818, -208.5), 23: (0.01999, -222.2), 24: (0.01020, -232.8),
    25: (0.005154, -240.8), 26: (0.002591, -247.1),
}
# Same source, Tables B.2 (Wc) and B.3 (Wd), a few rows: band number n -> factor.
WC_TABLE_B2 = {-3: 0.8442, 0: 0.991, 3: 1.012, 6: 1.024, 9: 0.8941, 12: 0.5166, 15: 0.2549}
WD_TABLE_B3 = {-3: 0.854, 0: 1.011, 3: 0.8913, 6: 0.5143, 9: 0.255, 12: 0.1266, 15: 0.06299}
# ISO 8041 Table 1: weighting factor at the reference frequency 100 rad/s (15.915 Hz).
REF_100_RAD_S = {"Wb": 0.8126, "Wc": 0.5145, "Wd": 0.1261}


def _half_unit_4sf(v):
    """Half a unit of the 4th significant figure of ``v`` (the table's print rounding)."""
    v = np.asarray(v, float)
    return 0.5 * 10.0 ** (np.floor(np.log10(v)) - 3)


def _sine(f0, amp, duration, fs, t0=0.0):
    t = np.arange(int(round(duration * fs))) / fs
    return amp * np.sin(2.0 * np.pi * f0 * (t - t0)) * (t >= t0)


# ----------------------------------------------------------------------------- analogue

def test_wb_matches_iso8041_table_b1_magnitude_and_phase():
    n = np.array(list(WB_TABLE_B1))
    ref = np.array([v[0] for v in WB_TABLE_B1.values()])
    ph_ref = np.array([v[1] for v in WB_TABLE_B1.values()])
    W = ride_weighting_analog(10.0 ** (n / 10.0), "Wb")
    # every row within its print rounding (4 significant figures)
    assert np.all(np.abs(np.abs(W) - ref) <= _half_unit_4sf(ref) * 1.001)
    np.testing.assert_allclose(wb_magnitude(10.0 ** (n / 10.0)), np.abs(W), rtol=0, atol=0)
    # the printed phase (one continuous branch) modulo 360 deg, within 0.06 deg
    d = (np.degrees(np.angle(W)) - ph_ref + 180.0) % 360.0 - 180.0
    assert np.max(np.abs(d)) < 0.06


@pytest.mark.parametrize("weighting,table", [("Wc", WC_TABLE_B2), ("Wd", WD_TABLE_B3)])
def test_wc_wd_match_iso8041_tables(weighting, table):
    n = np.array(list(table))
    ref = np.array(list(table.values()))
    got = np.abs(ride_weighting_analog(10.0 ** (n / 10.0), weighting))
    assert np.all(np.abs(got - ref) <= _half_unit_4sf(ref) * 1.001)


def test_wd_is_comforts_wd():
    f = np.geomspace(0.1, 200.0, 40)
    np.testing.assert_allclose(ride_weighting_analog(f, "Wd"), iso2631_analog(f, "Wd"),
                               rtol=1e-14)
    np.testing.assert_array_equal(ride_weighting_sos(100.0, "Wd"), iso2631_sos(100.0, "Wd"))


@pytest.mark.parametrize("weighting", ["Wb", "Wc", "Wd"])
def test_reference_value_at_100_rad_s(weighting):
    got = float(np.abs(ride_weighting_analog(100.0 / (2.0 * math.pi), weighting)))
    assert abs(got - REF_100_RAD_S[weighting]) <= _half_unit_4sf(REF_100_RAD_S[weighting])


def test_rejected_parameter_sets_do_not_match_the_table():
    """The values of the task brief (Q4 0.63, Q5 = Q6 = 0.8) and of docs/standards.md
    (K = 0.4 with the normalised step) are wrong; BS 6841's K = 0.4 with the
    un-normalised step is the same curve as ISO 8041's K = 1.024."""
    n = np.array(list(WB_TABLE_B1))
    f = 10.0 ** (n / 10.0)
    ref = np.array([v[0] for v in WB_TABLE_B1.values()])
    s = 2j * np.pi * f

    def wb(Q4, Q5, Q6, K, normalised=True):
        w1, w2, w3, w4, w5, w6 = (2 * np.pi * x for x in (0.4, 100.0, 16.0, 16.0, 2.5, 4.0))
        q = 1 / math.sqrt(2)
        H = (s**2 / (s**2 + w1 * s / q + w1**2) * w2**2 / (s**2 + w2 * s / q + w2**2)
             * (1 + s / w3) / (1 + s / (Q4 * w4) + s**2 / w4**2)
             * (1 + s / (Q5 * w5) + s**2 / w5**2) / (1 + s / (Q6 * w6) + s**2 / w6**2))
        return np.abs(K * H * ((w5 / w6) ** 2 if normalised else 1.0))

    assert np.max(np.abs(wb(0.63, 0.8, 0.8, 1.024) / ref - 1)) > 0.10    # brief: 13 % off
    assert np.max(np.abs(wb(0.55, 0.9, 0.95, 0.4) / ref - 1)) > 0.5      # summary: x 0.39
    np.testing.assert_allclose(wb(0.55, 0.9, 0.95, 0.4, normalised=False),
                               wb(0.55, 0.9, 0.95, 1.024), rtol=1e-12)   # BS 6841 form
    np.testing.assert_allclose(wb(0.55, 0.9, 0.95, 1.024), wb_magnitude(f), rtol=1e-12)


@pytest.mark.parametrize("weighting", ["Wb", "Wc"])
def test_analog_sections_are_the_same_function(weighting):
    f = np.geomspace(0.1, 200.0, 50)
    s = 2j * np.pi * f
    H = RIDE_PARAMETERS[weighting]["K"] * np.ones_like(s)
    for b, a, _ in _analog_sections(RIDE_PARAMETERS[weighting]).values():
        H *= np.polyval(b, s) / np.polyval(a, s)
    np.testing.assert_allclose(H, ride_weighting_analog(f, weighting), rtol=1e-12)


def test_analog_shape_dtype_and_dc():
    W = ride_weighting_analog(np.ones((2, 3)))
    assert W.shape == (2, 3) and np.iscomplexobj(W)
    assert wb_magnitude(0.0) == 0.0 and np.ndim(wb_magnitude(1.0)) == 0


# ----------------------------------------------------------------------------- digital

@pytest.mark.parametrize("fs", [20.0, 50.0, 100.0, 200.0, 500.0, 1000.0, 2000.0, 10000.0])
@pytest.mark.parametrize("weighting", ["Wb", "Wc", "Wd"])
def test_digital_matches_analog_below_fs_over_4(fs, weighting):
    sos = ride_weighting_sos(fs, weighting)
    assert sos.ndim == 2 and sos.shape[1] == 6 and np.all(sos[:, 3] == 1.0)
    tol = 0.004 if weighting == "Wd" else 0.003
    f = np.geomspace(0.1, min(fs / 4.0, 400.0), 300)
    _, h = signal.sosfreqz(sos, worN=f, fs=fs)
    err = np.abs(h) / np.abs(ride_weighting_analog(f, weighting)) - 1.0
    assert np.max(np.abs(err)) < tol
    f = np.geomspace(0.5, min(0.45 * fs, 400.0), 300)
    _, h = signal.sosfreqz(sos, worN=f, fs=fs)
    assert np.max(np.abs(np.abs(h) / np.abs(ride_weighting_analog(f, weighting)) - 1.0)) < 0.02
    for row in sos:  # stable
        assert np.all(np.abs(np.roots(np.r_[1.0, row[4:]])) < 1.0)


def test_wb_weighting_is_the_wb_design_and_a_copy():
    a = wb_weighting(100.0)
    np.testing.assert_array_equal(a, ride_weighting_sos(100.0, "Wb"))
    a[:] = 0.0  # the caller's copy: the cached design is untouched
    assert np.any(wb_weighting(100.0) != 0.0)


@pytest.mark.parametrize("weighting,f0", [("Wb", 1.0), ("Wb", 4.0), ("Wb", 8.0),
                                          ("Wb", 16.0), ("Wd", 1.0), ("Wc", 8.0)])
def test_sine_rms_after_weighting_is_A_W_over_sqrt2(weighting, f0):
    fs, A = 100.0, 0.7
    y = weighted_acceleration(_sine(f0, A, 30.0, fs), fs, weighting)
    rms = np.sqrt(np.mean(y[int(10 * fs):] ** 2))  # 20 s steady state, whole periods
    expect = A * float(np.abs(ride_weighting_analog(f0, weighting))) / math.sqrt(2.0)
    assert abs(rms / expect - 1.0) < 0.003


def test_weighted_acceleration_channels_are_independent():
    fs = 100.0
    a = np.column_stack([_sine(2.0, 1.0, 10.0, fs), _sine(9.0, 0.3, 10.0, fs)])
    y = weighted_acceleration(a, fs)
    for j in range(2):
        np.testing.assert_allclose(y[:, j], weighted_acceleration(a[:, j], fs), rtol=1e-13)


def test_streaming_filter_equals_record_filter_and_pickles():
    fs = 100.0
    x = np.random.default_rng(0).standard_normal(300)
    filt = RideWeightingFilter(fs, "Wb")
    ref = signal.sosfilt(wb_weighting(fs), x)
    got = np.array([filt.step(v) for v in x[:150]])
    clone = pickle.loads(pickle.dumps(filt))
    got = np.concatenate([got, [clone.step(v) for v in x[150:]]])
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-15)
    filt.reset()
    chans = np.array([filt.step(np.array([v, 2 * v])) for v in x])
    np.testing.assert_allclose(chans[:, 1], 2 * ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(filt.filter(x), ref)
    assert "Wb" in repr(filt)


# ----------------------------------------------------------------------------- blocks, P95

def test_block_rms_and_p95_by_hand():
    fs = 10.0  # 50 samples per 5 s block
    levels = np.array([3.0, -1.0, 2.0, 5.0, 4.0, 0.5])
    a_w = np.concatenate([np.repeat(levels, 50), np.full(30, 99.0)])  # + a partial block
    a_w[50:100:2] *= -1.0  # sign changes do not change the r.m.s.
    r = block_rms(a_w, fs)
    np.testing.assert_allclose(r, np.abs(levels), rtol=1e-15)  # partial block dropped
    # sorted 0.5 1 2 3 4 5; h = 0.95 * 5 = 4.75 -> 4 + 0.75 * (5 - 4)
    assert p95(r) == pytest.approx(4.75, rel=1e-15)
    # 60 blocks (EN 12299 5 min): v_56 + 0.05 (v_57 - v_56) of the sorted values
    v = np.arange(1.0, 61.0) ** 1.5
    assert p95(np.random.default_rng(1).permutation(v)) == pytest.approx(
        v[56] + 0.05 * (v[57] - v[56]), rel=1e-14)
    # one block: its own value; 2-D: per column
    assert p95([2.5]) == 2.5
    np.testing.assert_allclose(p95(np.column_stack([r, 2 * r])), [4.75, 9.5], rtol=1e-15)


def test_block_rms_unequal_rms_inside_a_block():
    fs = 10.0
    a_w = np.r_[np.full(25, 3.0), np.full(25, 4.0)]  # one block: sqrt((9 + 16) / 2)
    assert block_rms(a_w, fs)[0] == pytest.approx(math.sqrt(12.5), rel=1e-15)


def test_30_s_episode_gives_6_blocks():
    fs = 100.0
    assert block_rms(np.ones(3000), fs).shape == (6,)
    assert block_rms(np.ones(3499), fs).shape == (6,)
    assert block_rms(np.ones((3600, 4)), fs).shape == (7, 4)
    assert block_rms(np.ones(2999), fs).shape == (5,)


def test_n_mv_vertical_is_6_p95_of_weighted_block_rms():
    fs = 100.0
    a = np.random.default_rng(2).standard_normal(int(47 * fs))
    expect = 6.0 * p95(block_rms(weighted_acceleration(a, fs, "Wb"), fs))
    assert n_mv_vertical(a, fs) == pytest.approx(expect, rel=1e-14)
    two = n_mv_vertical(np.column_stack([a, 3 * a]), fs)
    np.testing.assert_allclose(two, [expect, 3 * expect], rtol=1e-13)


# ----------------------------------------------------------------------------- N_MV

@pytest.mark.parametrize("f0", [1.0, 4.0, 8.0])
def test_n_mv_vertical_of_a_stationary_sine(f0):
    fs, A = 100.0, 0.5
    a = _sine(f0, A, 300.0, fs)  # 60 blocks; the start-up block is not among v_56, v_57
    expect = 6.0 * A * float(wb_magnitude(f0)) / math.sqrt(2.0)
    assert n_mv_vertical(a, fs) == pytest.approx(expect, rel=0.003)


def test_n_mv_of_three_stationary_sines():
    fs = 100.0
    ax, ay, az = (_sine(f0, A, 300.0, fs) for f0, A in ((1.0, 0.2), (2.0, 0.3), (8.0, 0.4)))
    wd = lambda f: float(np.abs(ride_weighting_analog(f, "Wd")))  # noqa: E731
    expect = 6.0 / math.sqrt(2.0) * math.sqrt((0.2 * wd(1.0)) ** 2 + (0.3 * wd(2.0)) ** 2
                                              + (0.4 * float(wb_magnitude(8.0))) ** 2)
    assert n_mv(ax, ay, az, fs) == pytest.approx(expect, rel=0.003)
    z = np.zeros_like(ax)
    assert n_mv(z, z, az, fs) == pytest.approx(n_mv_vertical(az, fs), rel=1e-14)
    # x and y use Wd, z uses Wb: swapping x and z changes the result
    assert n_mv(az, ay, ax, fs) != pytest.approx(n_mv(ax, ay, az, fs), rel=0.01)


def test_n_mv_scales_linearly_and_zero():
    fs = 100.0
    a = np.random.default_rng(3).standard_normal(int(30 * fs))
    assert n_mv_vertical(2.5 * a, fs) == pytest.approx(2.5 * n_mv_vertical(a, fs), rel=1e-13)
    assert n_mv_vertical(np.zeros(500), fs) == 0.0


# ----------------------------------------------------------------------------- Cc

def test_cc_of_a_switched_on_sine():
    """A sine switched on at t0 = 10 s (a step of amplitude): Cc is exactly 0 up to t0,
    rises as sqrt((t - t0) / 5 s) and then stays at A |Wb| / sqrt(2)."""
    fs, A, f0, t0 = 100.0, 1.0, 8.0, 10.0
    a = _sine(f0, A, 40.0, fs, t0=t0)
    c, t = cc(a, fs, "Wb"), cc_times(a.size, fs)
    np.testing.assert_allclose(t, np.arange(5.0, 40.5, 1.0), rtol=0, atol=1e-12)
    assert c.shape == t.shape
    ss = A * float(wb_magnitude(f0)) / math.sqrt(2.0)
    assert np.all(c[t <= t0] == 0.0)
    ramp = (t > t0) & (t < t0 + 5.0)
    np.testing.assert_allclose(c[ramp] ** 2, ss**2 * (t[ramp] - t0) / 5.0, rtol=0,
                               atol=0.01 * ss**2)
    np.testing.assert_allclose(c[t >= t0 + 5.0], ss, rtol=0.003)


def test_cc_equals_brute_force_and_block_values():
    fs = 50.0
    a = np.random.default_rng(4).standard_normal(int(23.4 * fs))
    y = weighted_acceleration(a, fs, "Wd")
    c, t = cc(a, fs, "Wd"), cc_times(a.size, fs)
    assert t[-1] == 23.0 and t.size == 19
    brute = [np.sqrt(np.mean(y[int(round(tk * fs)) - 250: int(round(tk * fs))] ** 2)) for tk in t]
    np.testing.assert_allclose(c, brute, rtol=1e-10)
    np.testing.assert_allclose(c[::5], block_rms(y, fs), rtol=1e-10)  # Cc(5 s), Cc(10 s), ...
    c2 = cc(np.column_stack([a, -a]), fs, "Wd", window=2.0, step=0.5)
    assert c2.shape == (cc_times(a.size, fs, 2.0, 0.5).size, 2)
    np.testing.assert_allclose(c2[:, 0], c2[:, 1], rtol=1e-12)


def test_cc_exactly_one_window():
    fs = 100.0
    c = cc(np.ones(500), fs, "Wb")
    assert c.shape == (1,)


# ----------------------------------------------------------------------------- scale

@pytest.mark.parametrize("value,label", [
    (0.0, "very comfortable"), (0.999, "very comfortable"), (1.0, "comfortable"),
    (1.999, "comfortable"), (2.0, "medium"), (3.999, "medium"), (4.0, "uncomfortable"),
    (4.999, "uncomfortable"), (5.0, "very uncomfortable"), (42.0, "very uncomfortable"),
])
def test_en12299_comfort_class(value, label):
    assert en12299_comfort_class(value) == label


def test_comfort_scale_constant():
    assert [u for u, _ in EN12299_COMFORT_SCALE][:-1] == [1.0, 2.0, 4.0, 5.0]


# ----------------------------------------------------------------------------- dQ/Q0

def test_wheel_unloading_of_a_constructed_history():
    q0 = np.array([60e3, 80e3, 70e3])
    t = np.linspace(0.0, 1.0, 201)
    q = q0 + np.column_stack([0.30 * q0[0] * np.sin(2 * np.pi * 3 * t),     # min 0.30
                              0.45 * q0[1] * np.cos(2 * np.pi * 5 * t),     # min 0.45
                              0.10 * q0[2] * np.ones_like(t)])              # never unloaded
    q[120, 2] = 0.52 * q0[2]  # one sample of wheel 2: (Q0 - Q)/Q0 = 0.48
    assert wheel_unloading(q, q0) == pytest.approx(0.48, rel=1e-12)
    q[50, 0] = 0.0  # loss of contact
    assert wheel_unloading(q, q0) == pytest.approx(1.0, rel=1e-15)
    q[60, 1] = -8e3  # tension (linear contact model): above 1
    assert wheel_unloading(q, q0) == pytest.approx(1.1, rel=1e-12)
    # never below the static load: negative
    assert wheel_unloading(np.full((4, 2), 110.0), [100.0, 100.0]) == pytest.approx(-0.1)


# ----------------------------------------------------------------------------- bad inputs

_OK = np.ones(600)


@pytest.mark.parametrize("call,match", [
    (lambda: ride_weighting_analog([1.0, np.nan]), r"\bf\b"),
    (lambda: ride_weighting_analog(-1.0), r"\bf\b"),
    (lambda: ride_weighting_analog(1.0, "Wk"), "weighting"),
    (lambda: wb_magnitude(np.inf), r"\bf\b"),
    (lambda: wb_weighting(10.0), "fs"),
    (lambda: wb_weighting(np.nan), "fs"),
    (lambda: wb_weighting("100"), "fs"),
    (lambda: ride_weighting_sos(100.0, "Wz"), "weighting"),
    (lambda: weighted_acceleration([0.0, np.inf], 100.0), r"\ba\b"),
    (lambda: weighted_acceleration(np.ones((2, 2, 2)), 100.0), r"\ba\b.*2-D"),
    (lambda: RideWeightingFilter(5.0), "fs"),
    (lambda: block_rms(np.ones(499), 100.0), r"a_w has 499 samples.*500 samples"),
    (lambda: block_rms(_OK, 100.0, block=0.0), "block"),
    (lambda: block_rms(_OK, 100.0, block=np.nan), "block"),
    (lambda: block_rms(_OK, 100.0, block=1e-4), "block"),
    (lambda: block_rms(_OK, -1.0), "fs"),
    (lambda: p95([]), "values"),
    (lambda: p95([1.0, np.nan]), "values"),
    (lambda: n_mv_vertical(np.ones(499), 100.0), r"a_z has 499 samples.*5 s.*500 samples"),
    (lambda: n_mv_vertical(np.r_[_OK, np.nan], 100.0), "a_z"),
    (lambda: n_mv_vertical(np.ones((600, 2, 1)), 100.0), "a_z"),
    (lambda: n_mv_vertical(_OK, 10.0), "fs"),
    (lambda: n_mv_vertical(_OK, 100.0, block=-5.0), "block"),
    (lambda: n_mv(_OK, _OK, np.ones(601), 100.0), "a_zp"),
    (lambda: n_mv(_OK, np.ones(500), _OK, 100.0), "a_yp"),
    (lambda: n_mv(np.r_[_OK[:-1], np.inf], _OK, _OK, 100.0), "a_xp"),
    (lambda: n_mv(np.ones(400), np.ones(400), np.ones(400), 100.0),
     r"a_xp has 400 samples.*500 samples"),
    (lambda: cc(np.ones(499), 100.0, "Wb"), r"a has 499 samples.*window of 5 s.*500 samples"),
    (lambda: cc(_OK, 100.0, "Wx"), "weighting"),
    (lambda: cc(_OK, 100.0, "Wb", window=0.0), "window"),
    (lambda: cc(_OK, 100.0, "Wb", step=-1.0), "step"),
    (lambda: cc([[np.nan]], 100.0, "Wb"), r"\ba\b"),
    (lambda: cc_times(10, 100.0), "n_samples"),
    (lambda: cc_times(1.5, 100.0), "n_samples"),
    (lambda: en12299_comfort_class(-0.1), "n_mv_value"),
    (lambda: en12299_comfort_class(np.nan), "n_mv_value"),
    (lambda: en12299_comfort_class("2"), "n_mv_value"),
    (lambda: wheel_unloading(np.ones(5), np.ones(1)), r"\bq\b.*2-D"),
    (lambda: wheel_unloading(np.ones((0, 2)), np.ones(2)), r"\bq\b"),
    (lambda: wheel_unloading(np.ones((5, 2)), np.ones(3)), "q0"),
    (lambda: wheel_unloading(np.ones((5, 2)), np.ones((1, 2))), "q0"),
    (lambda: wheel_unloading(np.ones((5, 2)), [1.0, 0.0]), "q0"),
    (lambda: wheel_unloading(np.ones((5, 2)), [1.0, np.nan]), "q0"),
    (lambda: wheel_unloading([[1.0, np.inf]], [1.0, 1.0]), r"\bq\b"),
])
def test_invalid_input_raises_value_error_naming_parameter(call, match):
    with pytest.raises(ValueError, match=match):
        call()


@pytest.mark.parametrize("seconds, block", [(23.7, 5.0), (1.05, 1.05)])
def test_vertical_comfort_is_n_mv_vertical_and_the_largest_cc(seconds, block):
    """One Wb filtering for both (the env's end-of-episode metrics): the numbers of the two functions, exactly."""
    fs = 200.0
    t = np.arange(int(seconds * fs)) / fs
    rng = np.random.default_rng(4)
    a = np.stack([0.3 * np.sin(2 * np.pi * 1.1 * t) + 0.05 * rng.standard_normal(t.size),
                  0.1 * np.sin(2 * np.pi * 6.0 * t) * (t > 0.3 * seconds)], axis=1)
    nmv, cmax = vertical_comfort(a, fs, block=block)
    np.testing.assert_array_equal(nmv, n_mv_vertical(a, fs, block=block))
    np.testing.assert_array_equal(cmax, cc(a, fs, "Wb", window=block).max(axis=0))
    assert nmv[0] > nmv[1] > 0
    with pytest.raises(ValueError, match="block"):
        vertical_comfort(a[:10], fs, block=block)
