"""Tests of ttb_env.physics.irregularity: PSDs and random profiles."""

import math
import pickle

import numpy as np
import pytest
from scipy.integrate import quad

from ttb_env.physics.irregularity import (
    DEFAULT_BANDS,
    FRA_A_V,
    SPECTRA,
    IrregularityProfile,
    ZeroProfile,
    default_band,
    psd,
    psd_fra,
    psd_german,
    std_from_psd,
    variance_from_psd,
    zero_profile,
)


# ----------------------------------------------------------------------------- PSDs

def test_fra_units_converted_from_cm2():
    # class 6: A_v = 0.0339 cm^2 rad/m = 3.39e-6 m^2 rad/m
    assert FRA_A_V[6] == pytest.approx(3.39e-6)
    Om, Oc = 1.0, 0.8245
    assert float(psd_fra(Om, 6)) == pytest.approx(0.25 * 3.39e-6 * Oc**2 / (Om**2 * (Om**2 + Oc**2)))


def test_german_formula():
    Om, Oc, Or = 0.5, 0.8246, 0.0206
    assert float(psd_german(Om, "high")) == pytest.approx(
        1.080e-6 * Oc**2 / ((Om**2 + Or**2) * (Om**2 + Oc**2)))


def test_dispatcher_and_shapes():
    Om = np.geomspace(0.01, 10.0, 12).reshape(3, 4)
    np.testing.assert_array_equal(psd(Om, "german-low"), psd_german(Om, "low"))
    np.testing.assert_array_equal(psd(Om, "fra-3"), psd_fra(Om, 3))
    assert psd(Om, "fra-1").shape == (3, 4)
    assert set(SPECTRA) == {"german-low", "german-high"} | {f"fra-{c}" for c in range(1, 7)}


def test_orderings():
    Om = np.geomspace(0.05, 6.0, 30)
    assert np.all(psd(Om, "german-high") > psd(Om, "german-low"))
    for c in range(1, 6):
        assert np.all(psd_fra(Om, c + 1) < psd_fra(Om, c))
    assert std_from_psd("german-high") > std_from_psd("german-low")
    assert std_from_psd("fra-6") < std_from_psd("fra-1")


@pytest.mark.parametrize("spectrum", SPECTRA)
def test_closed_form_variance_matches_quadrature(spectrum):
    lam_min, lam_max = 2.0, 80.0
    q, _ = quad(lambda O: float(psd(O, spectrum)), 2 * np.pi / lam_max, 2 * np.pi / lam_min,
                limit=200)
    assert variance_from_psd(spectrum, (lam_min, lam_max)) == pytest.approx(q, rel=1e-8)
    assert std_from_psd(spectrum, (lam_min, lam_max)) == pytest.approx(math.sqrt(q), rel=1e-8)


def test_default_bands():
    assert DEFAULT_BANDS["german"] == (1.0, 120.0) and DEFAULT_BANDS["fra"] == (1.0, 120.0)
    assert default_band("fra-4") == (1.0, 120.0)
    assert variance_from_psd("fra-4") == variance_from_psd("fra-4", (1.0, 120.0))


# ----------------------------------------------------------------------------- profiles

@pytest.mark.parametrize("spectrum", ["german-low", "fra-5"])
def test_sample_variance_matches_psd_integral(spectrum):
    band = (1.0, 60.0)
    x = np.arange(0.0, 20 * band[1], band[0] / 8)   # 20 longest wavelengths
    variances = []
    for seed in range(4):
        prof = IrregularityProfile.sample(spectrum, np.random.default_rng(seed),
                                          wavelength_band=band, n_components=1000)
        variances.append(np.var(prof(x)))
    target = variance_from_psd(spectrum, band)
    assert np.mean(variances) == pytest.approx(target, rel=0.10)
    # the long-record (property) variance of a sample is the midpoint rule of the integral
    assert prof.variance == pytest.approx(target, rel=1e-3)


def test_variance_over_one_repeat_length_is_exact():
    prof = IrregularityProfile.sample("german-high", np.random.default_rng(7),
                                      wavelength_band=(2.0, 50.0), n_components=400)
    L = prof.repeat_length
    x = np.linspace(0.0, L, 40001)[:-1]
    assert np.mean(prof(x) ** 2) == pytest.approx(prof.variance, rel=0.01)


def test_derivatives_match_finite_differences():
    prof = IrregularityProfile.sample("fra-6", np.random.default_rng(3))
    x = np.linspace(-30.0, 70.0, 57)
    h = 1e-4
    d1_fd = (prof(x + h) - prof(x - h)) / (2 * h)
    d2_fd = (prof(x + h, 1) - prof(x - h, 1)) / (2 * h)
    d1, d2 = prof(x, 1), prof(x, 2)
    assert np.max(np.abs(d1 - d1_fd)) < 1e-6 * np.max(np.abs(d1))
    assert np.max(np.abs(d2 - d2_fd)) < 1e-5 * np.max(np.abs(d2))
    np.testing.assert_allclose(prof.derivatives(x), np.stack([prof(x), d1, d2]), rtol=0,
                               atol=1e-14)


def test_against_direct_cosine_sum():
    prof = IrregularityProfile.sample("german-low", np.random.default_rng(11), n_components=300)
    x = np.array([-12.3, 0.0, 4.56, 250.0])
    arg = np.outer(x, prof.omega) + prof.phase
    A, O = prof.amplitude, prof.omega
    np.testing.assert_allclose(prof(x), np.cos(arg) @ A, atol=1e-13)
    np.testing.assert_allclose(prof(x, 1), -np.sin(arg) @ (A * O), atol=1e-13)
    np.testing.assert_allclose(prof(x, 2), -np.cos(arg) @ (A * O**2), atol=1e-13)
    # amplitudes follow the spectral-representation formula
    dO = O[1] - O[0]
    assert O[0] == pytest.approx(2 * np.pi / 120.0 + 0.5 * dO)
    np.testing.assert_allclose(A, np.sqrt(2 * psd(O, "german-low") * dO))


def test_shapes_scalars_scale():
    prof = IrregularityProfile.sample("fra-6", np.random.default_rng(0), n_components=200)
    assert isinstance(prof(1.5), float)
    assert prof(np.zeros((2, 5)), 2).shape == (2, 5)
    assert prof.derivatives(np.zeros((4,))).shape == (3, 4)
    doubled = IrregularityProfile.sample("fra-6", np.random.default_rng(0), n_components=200,
                                         scale=2.0)
    np.testing.assert_allclose(doubled(np.arange(10.0)), 2 * prof(np.arange(10.0)))


def test_determinism_and_pickle():
    a = IrregularityProfile.sample("german-high", np.random.default_rng(42))
    b = IrregularityProfile.sample("german-high", np.random.default_rng(42))
    c = IrregularityProfile.sample("german-high", np.random.default_rng(43))
    x = np.linspace(0.0, 100.0, 50)
    np.testing.assert_array_equal(a(x), b(x))
    assert not np.allclose(a(x), c(x))
    a.precompute(np.linspace(-10.0, 110.0, 4001))
    clone = pickle.loads(pickle.dumps(a))
    np.testing.assert_array_equal(clone(x, 2), a(x, 2))


def test_precompute_matches_exact_sum():
    prof = IrregularityProfile.sample("german-high", np.random.default_rng(5), x_min=-60.0,
                                      x_max=160.0)
    xt = np.random.default_rng(6).uniform(-60.0, 160.0, 3000)
    exact = [prof.exact(xt, nu) for nu in range(3)]
    prof.precompute()                      # default: x_range, dx = lambda_min / 40
    assert prof.precomputed_range == (-60.0, 160.0)
    tol = (1e-4, 1e-3, 1e-2)               # relative to the std of r, r', r''
    for nu in range(3):
        err = np.max(np.abs(prof(xt, nu) - exact[nu]))
        assert err < tol[nu] * np.std(exact[nu])
    # points outside the grid use the exact sum
    assert prof(500.0) == prof.exact(500.0)
    mixed = np.array([0.0, 500.0])
    assert prof(mixed)[1] == prof.exact(500.0)
    # a non-uniform grid is tabulated by the direct sum and is as accurate
    grid = np.sort(np.r_[np.linspace(0.0, 20.0, 700), 10.0123])
    prof.precompute(grid)
    xs = np.linspace(0.5, 19.5, 200)
    assert np.max(np.abs(prof(xs) - prof.exact(xs))) < 1e-4 * prof.std
    prof.clear_precompute()
    assert prof.precomputed_range is None


@pytest.mark.parametrize("n", [3, 4, 25, 26, 27, 500])
def test_fast_uniform_spline_equals_scipy_cubic_spline(n):
    """The clamped spline of precompute() on uniform grids (compiled Thomas sweeps) is scipy's CubicSpline
    with the same end slopes, to round-off; its coefficients are CubicSpline's formulas on its node slopes,
    bit for bit; the node slopes solve the tridiagonal system (against a dense solve)."""
    from scipy.interpolate import CubicSpline

    from ttb_env.physics import irregularity
    from ttb_env.physics.irregularity import clamped_spline_uniform

    rng = np.random.default_rng(n)
    x = -3.0 + 0.05 * np.arange(n)
    y = rng.normal(size=n)
    s0, s1 = rng.normal(size=2)
    fast = clamped_spline_uniform(x[0], 0.05, y, s0, s1)
    ref = CubicSpline(x, y, bc_type=((1, s0), (1, s1)))
    assert np.abs(fast.c - ref.c).max() <= 1e-12 * np.abs(ref.c).max()
    xs = np.linspace(x[0], x[-1], 7 * n)
    for nu in (0, 1, 2):
        assert np.abs(fast(xs, nu) - ref(xs, nu)).max() <= 1e-12 * np.abs(ref(xs, nu)).max()
    with pytest.raises(ValueError, match="n = 2"):
        clamped_spline_uniform(0.0, 1.0, [1.0, 2.0], 0.0, 0.0)
    h, m = 0.05, np.empty(n)  # the compiled spline repeats numpy's formulas in order: same numbers
    m[0], m[-1] = s0, s1
    rhs = 3.0 * (y[2:] - y[:-2]) / h
    rhs[0] -= m[0]
    rhs[-1] -= m[-1]
    m[1:-1] = irregularity._solve_1_4_1(rhs)
    slope = (y[1:] - y[:-1]) / h
    t = (m[:-1] + m[1:] - 2.0 * slope) / h
    assert np.array_equal(fast.c, [t / h, (slope - m[:-1]) / h - t, m[:-1], y[:-1]])
    if n > 2:
        A = 4.0 * np.eye(n - 2) + np.eye(n - 2, k=1) + np.eye(n - 2, k=-1)
        assert np.allclose(m[1:-1], np.linalg.solve(A, rhs), rtol=1e-12, atol=1e-12 * np.abs(m).max())


def test_precompute_many_equals_one_by_one():
    """Profiles tabulated together (one batched chirp-z transform) get exactly the splines they get
    one by one, on uniform and non-uniform grids, and match the exact sum."""
    grid = np.linspace(-20.0, 60.0, 3201)
    rough = np.sort(np.concatenate([grid[::2], [0.013, 30.0071]]))
    for g in (grid, rough):
        ps = [IrregularityProfile.sample(sp, np.random.default_rng(k), -20.0, 60.0)
              for k, sp in enumerate(["german-low", "german-high", "fra-5"])]
        qs = [IrregularityProfile.sample(sp, np.random.default_rng(k), -20.0, 60.0)
              for k, sp in enumerate(["german-low", "german-high", "fra-5"])]
        assert IrregularityProfile.precompute_many(ps, g) is ps
        for p, q in zip(ps, qs):
            q.precompute(g)
            assert np.array_equal(p._spline.c, q._spline.c) and p.precomputed_range == q.precomputed_range
            x = np.linspace(-10.0, 50.0, 301)
            assert np.abs(p(x) - p.exact(x)).max() < 1e-4 * p.std
    with pytest.raises(ValueError, match="strictly increasing"):
        IrregularityProfile.precompute_many(ps, grid[::-1])


@pytest.mark.parametrize("n_components, m", [(1, 7), (2000, 4998), (300, 40), (64, 2000)])
def test_chirp_z_tabulation_equals_the_direct_sum(n_components, m):
    """The uniform-grid tabulation (Bluestein's chirp-z with folded phase factors) is the harmonic sum
    to round-off, for more points than components and fewer, and the end slopes are the exact r'."""
    p = IrregularityProfile.sample("german-high", np.random.default_rng(n_components), -60.0, 160.0,
                                   n_components=n_components)
    x0, h = -57.3, 0.0251
    grid = x0 + h * np.arange(m)
    fast = p._sum_uniform(x0, h, m)
    direct = p._sum(grid, 0)
    assert np.abs(fast - direct).max() <= 1e-11 * max(p.std, 1e-300)
    p._tabulate_uniform([p], x0, h, m, float(grid[-1]))
    for x in (x0, float(grid[-1])):
        assert p(x, 1) == pytest.approx(p.exact(x, 1), rel=1e-10, abs=1e-12 * p.std)


def test_zero_profile():
    assert zero_profile(3.0) == 0.0
    assert isinstance(zero_profile, ZeroProfile)
    np.testing.assert_array_equal(zero_profile(np.ones((2, 3)), nu=2), np.zeros((2, 3)))
    assert zero_profile.derivatives(np.ones(4)).shape == (3, 4)
    assert pickle.loads(pickle.dumps(zero_profile)) == zero_profile


# ----------------------------------------------------------------------------- bad input

@pytest.mark.parametrize("call,match", [
    (lambda: psd(1.0, "german-medium"), "spectrum"),
    (lambda: psd(1.0, "fra-7"), "spectrum"),
    (lambda: psd(1.0, 3), "spectrum"),
    (lambda: psd_fra(1.0, 0), "track_class"),
    (lambda: psd_fra(1.0, 2.5), "track_class"),
    (lambda: psd_german(1.0, "medium"), "level"),
    (lambda: psd_german([0.0, 1.0]), "Omega"),
    (lambda: psd_fra(np.nan), "Omega"),
    (lambda: std_from_psd("fra-1", (10.0, 1.0)), "wavelength_band"),
    (lambda: std_from_psd("fra-1", (0.0, 10.0)), "wavelength_band"),
    (lambda: std_from_psd("fra-1", (1.0,)), "wavelength_band"),
    (lambda: std_from_psd("fra-9"), "spectrum"),
    (lambda: IrregularityProfile.sample("fra-1", 42), "rng"),
    (lambda: IrregularityProfile.sample("nope", np.random.default_rng()), "spectrum"),
    (lambda: IrregularityProfile.sample("fra-1", np.random.default_rng(),
                                        wavelength_band=(5.0, 5.0)), "wavelength_band"),
    (lambda: IrregularityProfile.sample("fra-1", np.random.default_rng(),
                                        n_components=0), "n_components"),
    (lambda: IrregularityProfile.sample("fra-1", np.random.default_rng(), scale=-1.0), "scale"),
    (lambda: IrregularityProfile.sample("fra-1", np.random.default_rng(), x_min=5.0,
                                        x_max=1.0), "x_min"),
    (lambda: IrregularityProfile.sample("fra-1", np.random.default_rng())(1.0, nu=3), "nu"),
    (lambda: IrregularityProfile.sample("fra-1", np.random.default_rng())(np.nan), "x must"),
    (lambda: IrregularityProfile.sample("fra-1", np.random.default_rng()).precompute(), "x_grid"),
    (lambda: IrregularityProfile.sample("fra-1", np.random.default_rng()).precompute(
        [0.0, 2.0, 1.0, 3.0]), "x_grid"),
    (lambda: zero_profile(1.0, nu=-1), "nu"),
])
def test_invalid_input_raises_value_error_naming_parameter(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_complex_amplitudes_are_numpys_cos_and_sin():
    """The compiled complex amplitudes ``A_k exp(i phi_k)`` are numpy's ``A cos(phi)``, ``A sin(phi)`` bit for bit
    (a sampled profile, and one built from strided arrays)."""
    p = IrregularityProfile.sample("german-low", np.random.default_rng(3), n_components=777)
    omega, amp, phase = (np.repeat(a, 2)[::2] for a in (p.omega, p.amplitude, p.phase))  # (strided views)
    for q in (p, IrregularityProfile(omega, amp, phase)):
        assert np.array_equal(q._c.real, q.amplitude * np.cos(q.phase))
        assert np.array_equal(q._c.imag, q.amplitude * np.sin(q.phase))
