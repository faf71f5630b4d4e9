"""Reduced track matrices (method.md §3) and static closed forms."""

import math

import numpy as np
import pytest

from ttb_env.params import BridgeParams, TrackParams
from ttb_env.physics.track import TrackBridgeModel


@pytest.mark.parametrize("mr", [8, 60])
def test_stiffness_cross_terms_vanish_and_dKb_symmetric(paper, mr):
    m = TrackBridgeModel(paper.bridge, paper.track, 8, mr)
    t, b = paper.track, paper.bridge
    # scale of the two terms that must cancel: kf * int phi_b phi_r ~ kf / sqrt(m_b m_r) * lb / sqrt(lr lb)
    scale = t.kf / math.sqrt(b.mass * t.mass)
    assert np.abs(m.K_cross).max() < 1e-9 * scale
    assert np.abs(m.dK_b - m.dK_b.T).max() < 1e-10 * np.abs(m.dK_b).max()
    assert np.abs(m.dK_b - m.dK_b_alt).max() < 1e-9 * np.abs(m.dK_b).max()
    for A in (m.M_B, m.C_B, m.K_B):
        assert np.allclose(A, A.T, rtol=0, atol=1e-12 * np.abs(A).max())
    assert np.linalg.eigvalsh(m.M_B).min() > 0 and np.linalg.eigvalsh(m.K_B).min() > 0
    assert np.linalg.eigvalsh(m.C_B).min() > -1e-9 * np.abs(m.C_B).max()


def _static_point_load(m, x, P):
    return np.linalg.solve(m.K_B, m.shape_rail(x) * P)


def test_bridge_midspan_deflection_converges_to_simple_beam_formula():
    """Full coupled static solve, stiff rail bed: u_b(lb/2) -> P lb^3 / 48 EI."""
    b = BridgeParams()
    t = TrackParams(kf=1e9, l0=40.0)
    P = 1e5
    ref = P * b.lb**3 / (48 * b.EI)
    errs = []
    for mb in (2, 8, 32):
        m = TrackBridgeModel(b, t, mb, 200)
        q = _static_point_load(m, b.lb / 2, P)
        errs.append(abs(m.shape_bridge(b.lb / 2) @ q / ref - 1))
    assert errs[-1] < 2e-3  # the stiff-bedded rail adds a little stiffness
    assert errs[0] > errs[-1]


def test_rail_on_bed_converges_to_hetenyi(paper):
    """Point load on the approach rail, far from ends and bridge: w0 = P beta / (2 kf)."""
    t = paper.track
    P = 1e5
    w0 = P * t.lam / (2 * t.kf)
    errs = []
    for mr in (50, 100, 200, 400):
        m = TrackBridgeModel(paper.bridge, t, 8, mr)
        x = -t.l0 / 2
        errs.append(abs(m.shape_rail(x) @ _static_point_load(m, x, P) / w0 - 1))
    assert all(e2 < e1 for e1, e2 in zip(errs, errs[1:]))
    assert errs[-1] < 2e-3
    # and the deflection profile decays like Hetenyi's e^{-lam |x|}(cos + sin)
    m = TrackBridgeModel(paper.bridge, t, 8, 400)
    q = _static_point_load(m, -t.l0 / 2, P)
    d = np.linspace(-2, 2, 9)
    w = m.shape_rail(-t.l0 / 2 + d) @ q
    ref = w0 * np.exp(-t.lam * np.abs(d)) * (np.cos(t.lam * np.abs(d)) + np.sin(t.lam * np.abs(d)))
    assert np.abs(w - ref).max() < 5e-3 * w0


def test_undamped_free_track_bridge_conserves_energy_under_newmark():
    from ttb_env.solver.newmark import NewmarkCoefficients, initial_acceleration, newmark_step

    m = TrackBridgeModel(BridgeParams(), TrackParams(cf=0.0), 6, 12)
    M, K = m.M_B, m.K_B
    C = np.zeros_like(M)
    rng = np.random.default_rng(0)
    q = rng.normal(size=m.nB) * 1e-4
    qd = rng.normal(size=m.nB) * 1e-3
    f = np.zeros(m.nB)
    qdd = initial_acceleration(M, C, K, f, q, qd)
    energy = lambda q, qd: 0.5 * qd @ M @ qd + 0.5 * q @ K @ q
    e0 = energy(q, qd)
    coef = NewmarkCoefficients(1e-3)
    es = []
    for _ in range(3000):
        q, qd, qdd = newmark_step(M, C, K, f, q, qd, qdd, coef)
        es.append(energy(q, qd))
    assert np.abs(np.array(es) / e0 - 1).max() < 1e-10
    # with the rail-bed damping back on, energy must decay
    mC = TrackBridgeModel(BridgeParams(), TrackParams(), 6, 12)
    q2, qd2 = rng.normal(size=m.nB) * 1e-4, np.zeros(m.nB)
    qdd2 = initial_acceleration(mC.M_B, mC.C_B, mC.K_B, f, q2, qd2)
    e_start = 0.5 * q2 @ mC.K_B @ q2
    for _ in range(500):
        q2, qd2, qdd2 = newmark_step(mC.M_B, mC.C_B, mC.K_B, f, q2, qd2, qdd2, coef)
    assert 0.5 * qd2 @ mC.M_B @ qd2 + 0.5 * q2 @ mC.K_B @ q2 < 0.5 * e_start


def test_track_model_is_the_same_for_every_blas_thread_count():
    """The quadrature integrals (products over thousands of nodes) run on one BLAS thread: a model built while
    BLAS may use 2 threads equals the single-thread one bit for bit (multithreaded OpenBLAS splits such a
    product's sums differently: ~1e-15 relative, ~1e-9 in the pinned trajectories; ttb_env.blas)."""
    from threadpoolctl import threadpool_limits

    from ttb_env.line import LineScenario
    from ttb_env.envs.task import Task
    from ttb_env.envs.config import ENV_CONFIGS
    from ttb_env.physics.line_track import LineTrackModel

    tb = Task(**ENV_CONFIGS["ttb_env/FullCarComfort-v0"]).track_model  # 5 + 32 modes, 5 520 nodes
    line = Task(**ENV_CONFIGS["ttb_env/Viaduct-v1"]).base_scenario
    built = {}
    for n in (1, 2):
        with threadpool_limits(limits=n, user_api="blas"):
            m = TrackBridgeModel(tb.bridge, tb.track, tb.mb, tb.mr, tb.n_quad)
            lm = LineTrackModel(line)
            built[n] = [m.M_B, m.C_B, m.K_B, m.K_cross, *lm.span_blocks(0).values(), *lm.pair_blocks(0, 1).values()]
    for a, b in zip(built[1], built[2]):
        np.testing.assert_array_equal(a, b)
