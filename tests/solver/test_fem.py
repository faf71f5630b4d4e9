"""Finite-element solver (ttb_env/solver/fem.py): closed forms, kernel, interface, agreement with CMS."""

import math

import numpy as np
import pytest
import scipy.linalg as sl
from scipy.sparse.linalg import spsolve, splu

from ttb_env.params import (G_ACC, BridgeParams, FullCarVehicle, RigidCarVehicle, Scenario, SolverParams,
                            SprungMassVehicle, TrackParams, TrainParams, paper_car, paper_sprung)
from ttb_env.solver.cms import CMSSolver
from ttb_env.solver.passage import simulate
from ttb_env.solver.fe_elements import BandedSPD, hermite
from ttb_env.solver.fem import FESimulationResult, FESolver, FETrackBridgeModel, check_element_size, simulate_fe

# --------------------------------------------------------------------------- elements and mesh


def test_hermite_shape_functions_interpolate_and_differentiate():
    h = 0.37
    xi = np.linspace(0, 1, 11)
    N = hermite(xi, h)
    assert np.allclose(N[0], [1, 0, 0, 0]) and np.allclose(N[-1], [0, 0, 1, 0])
    assert np.allclose(hermite(xi[[0, -1]], h, 1), [[0, 1, 0, 0], [0, 0, 0, 1]])
    assert np.allclose(N[:, 0] + N[:, 2], 1.0)  # rigid translation
    eps = 1e-6
    for nu in (1, 2, 3):
        fd = (hermite(xi[1:-1] + eps, h, nu - 1) - hermite(xi[1:-1] - eps, h, nu - 1)) / (2 * eps * h)
        assert np.allclose(hermite(xi[1:-1], h, nu), fd, rtol=1e-6, atol=1e-6 / h**nu)


@pytest.mark.parametrize("h", [0.0, -0.25, math.nan, math.inf, 0.3, 15.0, "fine", None])
def test_bad_element_size_rejected_with_name_value_and_range(h):
    with pytest.raises(ValueError) as e:
        FETrackBridgeModel(BridgeParams(), TrackParams(), h)
    msg = str(e.value)
    assert "h = " in msg and repr(h) in msg and "valid range" in msg


def test_element_size_must_divide_span_and_overhang():
    assert check_element_size(0.25, 20.0, 40.0) == (0.25, 80, 160)
    assert check_element_size(20 / 67, 20.0, 40.0)[1:] == (67, 134)
    with pytest.raises(ValueError, match=r"does not divide lb = 20 m and l0 = 40 m.*nearest below: h = 0.29850"):
        check_element_size(0.3, 20.0, 40.0)
    with pytest.raises(ValueError, match=r"FESolver: h = 0.25 .*l0 = 40.1"):
        check_element_size(0.25, 20.0, 40.1)


def test_mesh_is_banded_symmetric_positive_definite_and_constrained():
    fe = FETrackBridgeModel(BridgeParams(), TrackParams(), 0.5)
    assert fe.nB == 2 * (fe.n_rail_el - 1) + 2 * (fe.n_bridge_el + 1) - 2
    for A in (fe.M, fe.K, fe.C):
        assert abs(A - A.T).max() < 1e-12 * abs(A).max()
    assert BandedSPD(fe.K).bandwidth == 7 and BandedSPD(fe.M).bandwidth <= 7  # node-by-node numbering
    coarse = FETrackBridgeModel(BridgeParams(), TrackParams(), 2.0)
    assert np.linalg.eigvalsh(coarse.C.toarray()).min() > -1e-9 * abs(coarse.C).max()
    # clamped rail ends, bridge supports at zero displacement, rotations free there
    assert np.all(fe.rail_dof[[0, -1]] == -1) and np.all(fe.bridge_dof[[0, -1], 0] == -1)
    assert np.all(fe.bridge_dof[[0, -1], 1] >= 0)
    x = np.array([-fe.l0, 0.0, fe.lb, fe.lb + fe.l0])
    u = np.random.default_rng(1).normal(size=fe.nB)
    assert np.allclose(fe.shape_rail(x[[0, 3]]) @ u, 0) and np.allclose(fe.shape_bridge(x[1:3]) @ u, 0)
    # total mass: rail + bridge
    ones = np.zeros(fe.nB)
    ones[fe.rail_dof[1:-1, 0]] = 1.0
    ones[fe.bridge_dof[1:-1, 0]] = 1.0
    # a unit translation of every node (ends held) carries nearly the whole mass
    m_tot = TrackParams().mass * (fe.lb + 2 * fe.l0) + BridgeParams().mass * fe.lb
    assert 0.9 < ones @ fe.M @ ones / m_tot < 1.0


# --------------------------------------------------------------------------- closed forms


def test_bridge_frequencies_from_fe_eigenproblem():
    b = BridgeParams()
    ref = (np.arange(1, 9) * math.pi / b.lb) ** 2 * math.sqrt(b.EI / b.mass)
    errs = []
    for h in (0.5, 0.25):
        K, M = FETrackBridgeModel(b, TrackParams(), h).bridge_matrices()
        w = np.sqrt(sl.eigh(K.toarray(), M.toarray(), eigvals_only=True)[:8])
        errs.append(np.abs(w / ref - 1))
    assert errs[-1].max() < 1e-5 and errs[-1][0] < 1e-8
    assert np.all(errs[-1] > 0) and np.all(errs[0][1:] / errs[1][1:] > 15)  # upper bounds, O(h^4)
    assert abs(w[0] / (2 * math.pi) - 7.12) < 0.01


def _static_point_load(fe, x, P):
    return BandedSPD(fe.K).solve(fe.shape_rail(x) * P)


def test_bridge_midspan_deflection_and_moment_under_point_load_on_stiff_bed():
    """Stiff rail bed: u_b(lb/2) -> P lb³/48 EI; moment -> P lb/4 less the bed spreading P/(4 lam)."""
    b, t, P = BridgeParams(), TrackParams(kf=1e9), 1e5
    fe = FETrackBridgeModel(b, t, 0.25)
    u = _static_point_load(fe, b.lb / 2, P)
    assert abs(fe.shape_bridge(b.lb / 2) @ u / (P * b.lb**3 / (48 * b.EI)) - 1) < 2e-3
    M_ref = P * b.lb / 4 - P / (4 * t.lam)  # Hetényi distribution of the bed reaction: mean |x| = 1/(2 lam)
    Mc = fe.moment_rows(b.lb / 2)[0] @ u
    assert abs(Mc / M_ref - 1) < 1e-3
    # consistent recovery converged at h = 0.25; curvature recovery O(h²) towards it
    fine = FETrackBridgeModel(b, t, 0.0625)
    uf = _static_point_load(fine, b.lb / 2, P)
    Mf = fine.moment_rows(b.lb / 2)[0] @ uf
    assert abs(Mc / Mf - 1) < 1e-5
    err = [abs(m.moment_rows(b.lb / 2, "curvature")[0] @ v / Mf - 1) for m, v in ((fe, u), (fine, uf))]
    assert err[1] < err[0] / 8 and err[0] < 2e-3
    # support reactions: moment vanishes at the supports, is continuous across nodes
    x = np.array([0.0, b.lb, 7.5 - 1e-9, 7.5, 7.5 + 1e-9])
    Mx = fe.moment_rows(x)[0] @ u
    assert np.abs(Mx[:2]).max() < 1e-8 * Mc and np.ptp(Mx[2:]) < 1e-6 * Mc


def test_rail_on_bed_matches_hetenyi():
    """Point load on the approach rail, far from ends and bridge: w0 = P lam / (2 kf)."""
    b, t, P = BridgeParams(), TrackParams(), 1e5
    w0 = P * t.lam / (2 * t.kf)
    errs = []
    for h in (0.5, 0.25):
        fe = FETrackBridgeModel(b, t, h)
        x = -t.l0 / 2
        u = _static_point_load(fe, x, P)
        errs.append(abs(fe.shape_rail(x) @ u / w0 - 1))
        d = np.linspace(-3, 3, 25)
        ref = w0 * np.exp(-t.lam * np.abs(d)) * (np.cos(t.lam * np.abs(d)) + np.sin(t.lam * np.abs(d)))
        prof_err = np.abs(fe.shape_rail(x + d) @ u - ref).max() / w0
    assert errs[1] < 1e-4 and errs[0] / errs[1] > 12 and prof_err < 1e-4


def _equilibrium_acceleration(s):
    M, C, K, f = s.system(s._rows(s.step_index))
    return splu(M).solve(f - C @ s.qd - K @ s.q)


def test_undamped_free_track_bridge_conserves_energy_under_newmark():
    """The FE kernel itself, train parked off the model: the track–bridge system alone."""
    sc = Scenario(track=TrackParams(cf=0.0), train=TrainParams(SprungMassVehicle(axle_offsets=(0.0,)), 1, 24.0),
                  speed=0.0, x_start=-1e3)
    s = FESolver(sc, h=0.5)
    nB, M, K = s.nB, s.fe.M, s.fe.K
    rng = np.random.default_rng(0)
    s.q[:nB] = rng.normal(size=nB) * 1e-4
    s.qd[:nB] = rng.normal(size=nB) * 1e-3
    s.qdd = _equilibrium_acceleration(s)
    energy = lambda: 0.5 * s.qd[:nB] @ M @ s.qd[:nB] + 0.5 * s.q[:nB] @ K @ s.q[:nB]
    e0, es = energy(), []
    for _ in range(1500):
        s.step()
        es.append(energy())
    assert np.abs(np.array(es) / e0 - 1).max() < 1e-10
    # the rail-bed damping back on: a rail released from its static deflection under a load rings down
    s2 = FESolver(sc.replace(track=TrackParams()), h=0.5)
    s2.q[:nB] = _static_point_load(s2.fe, -20.0, 1e5)
    s2.qdd = _equilibrium_acceleration(s2)
    e_start = 0.5 * s2.q[:nB] @ K @ s2.q[:nB]
    s2.step(300)
    assert 0.5 * s2.qd[:nB] @ M @ s2.qd[:nB] + 0.5 * s2.q[:nB] @ K @ s2.q[:nB] < 0.5 * e_start


def test_sprung_mass_at_rest_on_track_stays_in_static_equilibrium():
    sc = Scenario(train=TrainParams(SprungMassVehicle(axle_offsets=(0.0,)), 1, 24.0), speed=0.0, x_start=7.0,
                  solver=SolverParams(initial="static"))
    s = FESolver(sc)
    q0 = s.q.copy()
    assert np.abs(s.qdd).max() < 1e-6  # round-off / the small rotational inertia of the elements
    s.step(2000)
    assert np.abs(s.q - q0).max() < 1e-9 * np.abs(q0).max()
    P = sc.train.vehicle.mv * G_ACC
    assert abs(s.contact_forces()[0] / P - 1) < 1e-10
    u = _static_point_load(s.fe, 7.0, P)
    assert np.allclose(s.bridge_displacement(np.array([5.0, 10.0])), s.fe.shape_bridge(np.array([5.0, 10.0])) @ u,
                       rtol=1e-10)
    # and the same static state as the CMS solver with many rail modes (to its truncation)
    c = CMSSolver(sc.replace(solver=SolverParams(mb=8, mr=200, initial="static")))
    assert abs(c.bridge_displacement(10.0) / s.bridge_displacement(10.0) - 1) < 2e-3
    # the track deflection under the axle needs many rail modes (test_track.py): 200 give it to ~1 %
    assert abs(s.q[-1] - c.q[-1]) < 1e-2 * abs(c.q[-1] - s.vehicle.v_static[0])
    # the paper's initial state (track at rest, vehicle on rigid support) is NOT equilibrium here
    s2 = FESolver(sc.replace(solver=SolverParams(initial="rigid")))
    s2.step(200)
    assert np.abs(s2.q - q0).max() > 1e-3 * np.abs(q0).max()


# --------------------------------------------------------------------------- kernel and interface


@pytest.mark.parametrize("veh,irr", [(SprungMassVehicle(), False), (FullCarVehicle(), True),
                                     (RigidCarVehicle(axle_mass=900.0), True)])
def test_structured_kernel_equals_generic_newmark_on_assembled_system(veh, irr):
    """The Schur/Woodbury kernel against the sparse assembly of Eq. (30) + textbook Newmark."""
    prof = (lambda x, nu=0: 1e-3 * 0.3**nu * np.sin(0.3 * x + nu * np.pi / 2)) if irr else None
    sc = Scenario(train=TrainParams(veh, 3, 27.0), speed=50.0, x_start=-30.0)
    a, b = FESolver(sc, prof, h=0.5), FESolver(sc, prof, h=0.5)
    a.set_suspension(k=1.5 * a.k, c=0.7 * a.c)
    b.set_suspension(k=1.5 * b.k, c=0.7 * b.c)
    c = b.coef.a
    for k in range(1, 150):
        a.step()
        M, C, K, f = b.system(b._rows(k))
        rhs = f + M @ (c[0] * b.q + c[2] * b.qd + c[3] * b.qdd) + C @ (c[1] * b.q + c[4] * b.qd + c[5] * b.qdd)
        q1 = spsolve((K + c[0] * M + c[1] * C).tocsc(), rhs)
        qdd1 = c[0] * (q1 - b.q) - c[2] * b.qd - c[3] * b.qdd
        b.q, b.qd, b.qdd = q1, b.qd + b.dt * 0.5 * (b.qdd + qdd1), qdd1
    assert np.abs(a.q - b.q).max() < 1e-9 * np.abs(b.q).max()
    assert np.abs(a.qdd - b.qdd).max() < 1e-7 * np.abs(b.qdd).max()


def test_kernel_without_precomputed_inverse_columns_is_identical(monkeypatch):
    import ttb_env.solver.fem as fem

    sc = paper_car().replace(speed=60.0)
    a = FESolver(sc, h=0.5)
    monkeypatch.setattr(fem, "GREEN_MAX_BYTES", 0)
    b = FESolver(sc, h=0.5)
    assert a._Y is not None and b._Y is None
    a.step(300), b.step(300)
    assert np.abs(a.q - b.q).max() < 1e-11 * np.abs(a.q).max()
    t = np.linspace(1, 2, 7)
    assert np.allclose(a.static_states(t), b.static_states(t), rtol=0, atol=1e-11 * np.abs(a.q).max())


def test_static_states_equal_direct_sparse_solve():
    sc = Scenario(train=TrainParams(FullCarVehicle(), 2, 30.0), speed=30.0)
    s = FESolver(sc, irregularity=lambda x: 1e-3 * np.sin(0.2 * x), h=0.5)
    t = np.array([0.0, 0.7, 1.9, 2.6, 4.0])
    Q = s.static_states(t, chunk=2)
    for i, ti in enumerate(t):
        K, f = s.static_system(s.axle_rows(ti))
        q = spsolve(K, f)
        assert np.abs(Q[i] - q).max() < 1e-10 * np.abs(q).max()


def test_irregularity_ramp_fades_the_profile_in():
    prof = lambda x, nu=0: 1e-3 * 0.5**nu * np.sin(0.5 * x + nu * np.pi / 2)
    sc = paper_sprung().replace(speed=30.0)
    s = FESolver(sc, prof, h=0.5, irregularity_ramp=0.4)
    assert np.all(s.axle_rows(0.0)[4] == 0) and np.allclose(s.axle_rows(0.5)[4], prof(s.axle_positions(0.5)))
    with pytest.raises(ValueError, match="irregularity_ramp"):
        FESolver(sc, prof, h=0.5, irregularity_ramp=-1.0)


def test_changing_suspension_keeps_preload_and_ride_height():
    sc = Scenario(train=TrainParams(RigidCarVehicle(), 1, 24.0), speed=0.0, x_start=19.0,
                  solver=SolverParams(initial="static"))
    s = FESolver(sc, h=0.5)
    q0 = s.q.copy()
    s.set_suspension(k=3 * s.k, c=0.1 * s.c)
    s.step(500)
    assert np.abs(s.q - q0).max() < 1e-9 * np.abs(q0).max()
    with pytest.raises(ValueError, match="set_suspension: k .*valid range"):
        s.set_suspension(k=-1.0)


def test_step_interface_matches_simulate_fe_and_is_deterministic():
    sc = paper_sprung().replace(speed=60.0)
    res = simulate_fe(sc, duration=1.2, static=False, h=0.5)
    s = FESolver(sc, h=0.5)
    s.advance(1.0)
    k = s.step_index
    assert np.array_equal(s.q, res.q[k]) and s.t == pytest.approx(res.t[k])
    s.reset()
    s.step(k)
    assert np.array_equal(s.q, res.q[k])
    assert np.array_equal(res.q, simulate_fe(sc, duration=1.2, static=False, h=0.5).q)
    # outputs at the current state
    d, v, a = s.vehicle_state()
    assert d.shape == (s.Nv, s.n_i)
    assert s.bridge_displacement(10.0) == pytest.approx(res.bridge_displacement(10.0)[k])
    assert s.bridge_moment(10.0) == pytest.approx(res.bridge_moment(10.0)[k])
    assert s.rail_relative_displacement(10.0) == pytest.approx(res.rail_relative_displacement(10.0)[k])
    assert np.allclose(s.contact_forces(), res.contact_forces()[k])
    va, vad = s.axle_state()
    x = s.axle_positions(s.t)
    on = (x >= -sc.track.l0) & (x <= sc.bridge.lb + sc.track.l0)
    assert np.allclose(va[on], s.rail_displacement(x[on])) and np.all(va[~on] == 0)
    stroke, rate = s.suspension_state()
    assert stroke.shape == (s.Nv, s.vehicle.n_e) and np.all(np.isfinite(rate))
    with pytest.raises(ValueError, match="duration"):
        simulate_fe(sc.replace(speed=0.0))
    with pytest.raises(ValueError, match="moment = 'mid'"):
        FESolver(sc, moment="mid")


def test_summary_keys_match_cms():
    sc = paper_car().replace(speed=60.0)
    fe = simulate_fe(sc, duration=0.3, h=0.5)
    assert isinstance(fe, FESimulationResult)
    s_fe, s_cm = fe.summary(), simulate(sc, duration=0.3).summary()
    assert set(s_fe) == set(s_cm) | {"h"} and s_fe["mb"] is None and s_fe["h"] == 0.5
    assert s_fe["dofs"] == fe.solver.n and s_fe["n_steps"] == s_cm["n_steps"] == 300
    assert fe.dmf()[0] == pytest.approx(s_fe["dmf_displacement"])


def test_contact_forces_carry_the_train_weight():
    res = simulate_fe(paper_car().replace(speed=20.0), h=0.5, static=False)
    F = res.contact_forces()
    x = res.solver.axle_positions(res.t)
    W = 43900 * G_ACC / 2
    assert np.all(np.isfinite(F))
    on_bridge = (x >= 0) & (x <= 20.0)
    assert np.allclose(F[on_bridge], W, rtol=0.01)  # 20 m/s: dynamic increment of a few per mille
    # entering/leaving the modelled rail at its clamped ends, the axle climbs out of its own deflection
    # bowl (~1.1 mm): a suspension force change ~ kv * 1.1 mm ~ 5 % (a hard spot of the finite-rail model)
    assert np.allclose(F[x >= -40.0], W, rtol=0.05)


def test_bridge_window_starts_late_and_drops_off_bridge_axles():
    sc = paper_sprung().replace(speed=80.0, solver=SolverParams(window="bridge"))
    s = FESolver(sc, h=0.5)
    assert s.t_start == pytest.approx(sc.track.l0 / 80.0)
    rows = s.axle_rows(s.t_start + 0.1)
    x = s.axle_positions(s.t_start + 0.1)
    on = (x >= 0) & (x <= sc.bridge.lb)
    assert np.all(np.any(rows[1][on] != 0, axis=-1)) and np.all(rows[1][~on] == 0)


# --------------------------------------------------------------------------- agreement with the CMS solver
# Converged reference figures (see the module docstring of fem.py and the report): at 20 m/s the FE
# (h <= 0.25 m) and the CMS solver (mb = 24, mr = 128, dt = 1.2e-4 s) agree on the peak mid-span bridge
# displacement and moment to 0.02 %; the settings below are the coarse-but-sufficient ones.


def _peaks(res):
    return np.abs(res.bridge_displacement(10.0)).max(), np.abs(res.bridge_moment(10.0)).max()


def test_quasi_static_influence_agrees_with_converged_cms():
    """Static train positions of a passage: CMS with 32 bridge modes (the static bridge needs no rail modes)."""
    sc = paper_sprung(mb=32, mr=8, dt=5e-5)
    c, f = CMSSolver(sc), FESolver(sc.replace(solver=SolverParams()), h=0.5)
    t = np.linspace(0.0, 10.7, 1500)
    from ttb_env.solver.passage import static_response

    Qc, Qf = static_response(c, t)[:, : c.nB], f.static_states(t)[:, : f.nB]
    for x in (3.0, 10.0, 15.0):
        uc, uf = Qc @ c.tb.shape_bridge(x), Qf @ f.fe.shape_bridge(x)
        Mc, Mf = Qc @ c.tb.shape_moment(x), Qf @ f.fe.moment_rows(x)[0]
        assert np.abs(uc - uf).max() < 1e-4 * np.abs(uf).max()  # measured 1.3e-5
        assert np.abs(Mc - Mf).max() < 5e-4 * np.abs(Mf).max()  # measured <= 1.5e-4 (mb = 32 truncation)


AGREE = {  # name: (scenario, kwargs) -- CMS mb = 8, mr = 128 (the rail needs many modes), FE h = 0.5 m, dt = 1e-3 s
    "sprung-20": (paper_sprung(mr=128), {}),
    "car-20": (paper_car(mr=128), {}),
    "sprung-120-bridge-static": (paper_sprung(mr=128, window="bridge", initial="static").replace(speed=120.0), {}),
    "fullcar-40-irregular": (Scenario(train=TrainParams(FullCarVehicle(), 2, 26.0), speed=40.0,
                                      solver=SolverParams(mr=128)),
                             {"irregularity": lambda x, nu=0: 5e-4 * (2 * np.pi / 6) ** nu
                              * np.sin(2 * np.pi * x / 6 + nu * np.pi / 2)}),
}


@pytest.mark.parametrize("name", list(AGREE))
def test_passage_peaks_agree_with_cms(name):
    """Max mid-span bridge displacement and moment, FE vs CMS, within 1 % (measured: <= 0.005 % and <= 0.15 %)."""
    sc, kw = AGREE[name]
    uc, Mc = _peaks(simulate(sc, static=False, **kw))
    uf, Mf = _peaks(simulate_fe(sc, static=False, h=0.5, **kw))
    assert abs(uf / uc - 1) < 1e-3
    assert abs(Mf / Mc - 1) < 5e-3  # mostly the mb = 8 truncation of the CMS moment


@pytest.mark.slow
@pytest.mark.parametrize("preset", [paper_sprung, paper_car])
@pytest.mark.parametrize("speed", [60.0, 120.0])
def test_passage_peaks_agree_with_cms_at_high_speed(preset, speed):
    """60 and 120 m/s, CMS mb = 16, mr = 128 vs FE h = 0.25 m, dt = 2.5e-4 s: within 1 % (measured <= 0.1 %)."""
    sc = preset(mb=16, mr=128, dt=2.5e-4).replace(speed=speed)
    uc, Mc = _peaks(simulate(sc, static=False))
    uf, Mf = _peaks(simulate_fe(sc, static=False, h=0.25))
    assert abs(uf / uc - 1) < 2e-3 and abs(Mf / Mc - 1) < 5e-3


def test_axle_mass_with_too_few_steps_per_element_warns():
    sc = Scenario(train=TrainParams(FullCarVehicle(), 1, 26.0), speed=80.0)
    with pytest.warns(RuntimeWarning, match=r"3.12 < 10 time steps.*dt <= 0.000313 s"):
        FESolver(sc, h=0.25)
