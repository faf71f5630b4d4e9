"""Modal bases against closed forms (method.md §2)."""

import math

import numpy as np
import pytest
from conftest import gauss

from ttb_env.physics.beams import BridgeModes, PseudoStatic, RailModes, clamped_clamped_roots


def test_clamped_clamped_roots_match_tabulated_values():
    # Blevins, Formulas for natural frequency and mode shape, Table 8-1
    ref = [4.73004074, 7.85320462, 10.9956078, 14.1371655, 17.2787597]
    assert np.allclose(clamped_clamped_roots(5), ref, rtol=0, atol=1e-7)
    # asymptote (i + 1/2) pi for large i
    r = clamped_clamped_roots(200)
    assert abs(r[-1] - 200.5 * math.pi) < 1e-12
    assert np.all(np.diff(r) > 3.1)


def test_bridge_frequencies_and_orthonormality(paper):
    b = paper.bridge
    m = BridgeModes(b.lb, b.EI, b.mass, 10)
    x, w = gauss(0, b.lb)
    phi, phi2 = m(x), m(x, 2)
    mass = b.mass * (phi * w[:, None]).T @ phi
    stiff = b.EI * (phi2 * w[:, None]).T @ phi2
    assert np.allclose(mass, np.eye(10), atol=1e-12)
    # Rayleigh quotient of each mode = omega^2 = (i pi / l)^4 EI / m (closed form)
    om_ref = (np.arange(1, 11) * math.pi / b.lb) ** 2 * math.sqrt(b.EI / b.mass)
    assert np.allclose(np.sqrt(np.diag(stiff)), om_ref, rtol=1e-10)
    assert abs(m.omega[0] / (2 * math.pi) - 7.12) < 0.01  # standards.md anchor
    # simply supported: zero displacement and moment at the ends
    assert np.allclose(m(np.array([0.0, b.lb])), 0, atol=1e-12)
    assert np.allclose(m(np.array([0.0, b.lb]), 2), 0, atol=1e-9)


@pytest.mark.parametrize("mr", [8, 200])
def test_rail_modes_orthonormal_clamped_and_solve_eq11(paper, mr):
    t, lb = paper.track, paper.bridge.lb
    lr = lb + 2 * t.l0
    m = RailModes(t.l0, lr, t.EI, t.mass, t.kf, mr)
    x, w = gauss(-t.l0, lb + t.l0, n_panels=800)
    phi = m(x)
    assert np.all(np.isfinite(phi))
    mass = t.mass * (phi * w[:, None]).T @ phi
    assert np.abs(mass - np.eye(mr)).max() < 1e-10
    ends = np.array([-t.l0, lb + t.l0])
    scale = 1 / math.sqrt(t.mass * lr)
    assert np.abs(m(ends)).max() < 1e-10 * scale
    assert np.abs(m(ends, 1)).max() < 1e-10 * scale * m.beta[-1]
    # Eq. (11): EI phi'''' + (kf - omega^2 m) phi = 0
    res = t.EI * m(x, 4) + (t.kf - m.omega**2 * t.mass) * phi
    assert np.abs(res).max() < 1e-9 * (t.EI * m.beta**4 * scale).max()
    # Eq. (12): omega_i^2 = (EI beta^4 + kf) / m
    assert np.allclose(m.omega**2, (t.EI * m.beta**4 + t.kf) / t.mass)


def test_psi_solves_eq14_with_clamped_ends_and_smooth_joints(paper):
    b, t = paper.bridge, paper.track
    bm = BridgeModes(b.lb, b.EI, b.mass, 8)
    psi = PseudoStatic(bm, t.l0, t.EI, t.kf)
    x = np.linspace(-t.l0, b.lb + t.l0, 4001)
    scale = t.kf * math.sqrt(2 / (b.mass * b.lb))
    assert np.abs(psi.residual(x)).max() < 1e-10 * scale
    ends = np.array([-t.l0, b.lb + t.l0])
    assert np.abs(psi(ends)).max() < 1e-14 and np.abs(psi(ends, 1)).max() < 1e-14
    for x0 in (0.0, b.lb):  # continuity of psi .. psi''' at the supports
        for nu in range(4):
            jump = psi(np.array([x0 - 1e-9]), nu) - psi(np.array([x0 + 1e-9]), nu)
            assert np.abs(jump).max() < 1e-6 * np.abs(psi(x, nu)).max()
    # far from the supports on a stiff bed, psi follows the bridge mode: psi ~ kf phi / (EI k^4 + kf)
    k = bm.k[0]
    mid = psi(np.array([b.lb / 2]))[0, 0] / bm(np.array([b.lb / 2]))[0, 0]
    assert abs(mid - t.kf / (t.EI * k**4 + t.kf)) < 1e-6


def test_psi_against_independent_bvp_solution(paper):
    """scipy's solve_bvp on Eq. (14), mode 1, as an independent reference."""
    from scipy.integrate import solve_bvp

    b, t = paper.bridge, paper.track
    bm = BridgeModes(b.lb, b.EI, b.mass, 2)
    psi = PseudoStatic(bm, t.l0, t.EI, t.kf)
    lo, hi = -t.l0, b.lb + t.l0
    A = math.sqrt(2 / (b.mass * b.lb))

    def rhs(x, y):
        load = np.where((x >= 0) & (x <= b.lb), t.kf * A * np.sin(math.pi * x / b.lb), 0.0)
        return np.vstack([y[1], y[2], y[3], (load - t.kf * y[0]) / t.EI])

    def bc(ya, yb):
        return np.array([ya[0], ya[1], yb[0], yb[1]])

    xs = np.unique(np.concatenate([np.linspace(lo, hi, 3001), [0.0, b.lb]]))
    sol = solve_bvp(rhs, bc, xs, np.zeros((4, xs.size)), tol=1e-8, max_nodes=200000)
    assert sol.success
    xe = np.linspace(lo, hi, 777)
    ref = sol.sol(xe)[0]
    assert np.abs(psi(xe)[:, 0] - ref).max() < 1e-4 * np.abs(ref).max()
