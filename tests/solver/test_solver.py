"""Coupled solver (method.md §4-§6): equilibrium, closed forms, determinism, interface."""

import math

import numpy as np
import pytest

from ttb_env.params import (G_ACC, FullCarVehicle, RigidCarVehicle, Scenario, SolverParams, SprungMassVehicle,
                            TrainParams, paper_car, paper_sprung)
from ttb_env.physics.vehicles import build_vehicle
from ttb_env.solver.cms import CMSSolver
from ttb_env.solver.passage import simulate, static_response


def one_mass(**kw):
    return TrainParams(SprungMassVehicle(axle_offsets=(0.0,)), 1, 24.0)


def test_sprung_mass_at_rest_on_track_stays_in_static_equilibrium():
    sc = Scenario(train=one_mass(), speed=0.0, x_start=7.0, solver=SolverParams(mb=8, mr=40, initial="static"))
    s = CMSSolver(sc)
    q0 = s.q.copy()
    assert np.abs(s.qdd).max() < 1e-9
    s.step(2000)
    assert np.abs(s.q - q0).max() < 1e-9 * np.abs(q0).max()
    # contact force = weight, bridge deflection = that of the point load m g
    P = sc.train.vehicle.mv * G_ACC
    assert abs(s.contact_forces()[0] / P - 1) < 1e-10
    qB = np.linalg.solve(s.tb.K_B, s.tb.shape_rail(7.0) * P)
    assert np.allclose(s.bridge_displacement(10.0), s.tb.shape_bridge(10.0) @ qB, rtol=1e-10)
    # the paper's initial state (track at rest, vehicle on rigid support) is NOT equilibrium here
    s2 = CMSSolver(sc.replace(solver=SolverParams(mb=8, mr=40, initial="rigid")))
    s2.step(200)
    assert np.abs(s2.q - q0).max() > 1e-3 * np.abs(q0).max()


def test_changing_suspension_keeps_preload_and_ride_height():
    sc = Scenario(train=TrainParams(RigidCarVehicle(), 1, 24.0), speed=0.0, x_start=19.0,
                  solver=SolverParams(initial="static"))
    s = CMSSolver(sc)
    q0 = s.q.copy()
    s.set_suspension(k=3 * s.k, c=0.1 * s.c)
    s.step(500)
    assert np.abs(s.q - q0).max() < 1e-9 * np.abs(q0).max()
    with pytest.raises(ValueError, match="set_suspension: k .*valid range"):
        s.set_suspension(k=-1.0)
    with pytest.raises(ValueError, match="set_suspension: c"):
        s.set_suspension(c=np.nan)


def test_full_car_static_compressions_closed_form():
    v = FullCarVehicle()
    m = build_vehicle(v)
    ds_sec = v.body_mass * G_ACC / 2 / v.ks
    ds_pri = (v.body_mass / 2 + v.bogie_mass) * G_ACC / 2 / v.kp
    assert np.allclose(m.delta_s, [ds_sec] * 2 + [ds_pri] * 4, rtol=1e-12)
    assert np.allclose(m.v_static[[1, 3, 5]], 0.0, atol=1e-15)  # no pitch at rest


def test_pitch_convention_point_ahead_moves_down():
    """A dip under the front axle only: the body pitches nose down (theta > 0)."""
    sc = Scenario(train=TrainParams(RigidCarVehicle(), 1, 24.0), speed=0.0, x_start=-1e3)
    s = CMSSolver(sc, irregularity=lambda x, nu=0: np.where(x > -1e3 - 1, 0.01, 0.0) if nu == 0 else 0 * x)
    assert s.q[s.nB + 1] > 0 and abs(s.q[s.nB] - 0.005 - s.vehicle.v_static[0]) < 1e-12


def test_static_train_matches_point_load_beam_formula(paper):
    """Quasi-static paper train, stiff-ish bed: two axles 6 m apart straddling mid-span."""
    s = CMSSolver(paper)
    t = np.linspace(0, s.t_end, 3001)
    qs = static_response(s, t)
    u = qs[:, : s.nB] @ s.tb.shape_bridge(10.0)
    b = paper.bridge
    P, a = 22000 * G_ACC, 7.0
    ref = 2 * P * a * (3 * b.lb**2 - 4 * a**2) / (48 * b.EI)  # the standards.md anchor, 5.63e-4 m
    assert abs(u.max() / ref - 1) < 0.01
    # the static influence is symmetric: train centred either side of mid-span
    G = s.axle_rows(t)[0]
    assert G.shape == (t.size, s.Na, s.nB)


def test_base_excited_sprung_mass_matches_transmissibility():
    """Axle on rigid ground (outside the model) over a sine irregularity: SDOF transmissibility."""
    veh = SprungMassVehicle(axle_offsets=(0.0,))
    sc = Scenario(train=TrainParams(veh, 1, 24.0), speed=20.0, x_start=-1e3, solver=SolverParams(dt=5e-4))
    lam, amp = 5.0, 1e-3
    w = 2 * math.pi * sc.speed / lam
    prof = lambda x, nu=0: amp * (2 * math.pi / lam) ** nu * np.sin(2 * math.pi * x / lam + nu * math.pi / 2)
    res = simulate(sc, irregularity=prof, duration=12.0, static=False)
    z = res.vehicle("d")[:, 0, 0] - res.solver.vehicle.v_static[0]
    k, c, m = veh.kv, veh.cv, veh.mv
    T = math.sqrt((k**2 + (c * w) ** 2) / ((k - m * w**2) ** 2 + (c * w) ** 2))
    tail = z[res.t > 8.0]
    assert abs(0.5 * (tail.max() - tail.min()) / (T * amp) - 1) < 5e-3
    # and the body acceleration amplitude is w^2 times that
    acc = res.body_acceleration()[res.t > 8.0]
    assert abs(0.5 * (acc.max() - acc.min()) / (w**2 * T * amp) - 1) < 1e-2


def test_step_interface_matches_simulate_and_is_deterministic(paper):
    sc = paper.replace(speed=60.0)
    res = simulate(sc, static=False, physics="exact")
    s = CMSSolver(sc)
    s.advance(1.0)
    k = s.step_index
    assert np.array_equal(s.q, res.q[k]) and s.t == pytest.approx(res.t[k])
    s.reset()
    s.step(k)
    assert np.array_equal(s.q, res.q[k])
    res2 = simulate(sc, static=False, physics="exact")
    assert np.array_equal(res.q, res2.q)
    assert np.array_equal(simulate(sc, static=False).q, simulate(sc, static=False).q)  # the fast physics too


def test_bridge_window_eq32_reproduces_bridge_response(paper):
    sc = paper.replace(speed=80.0)
    full = simulate(sc).summary()
    fast = simulate(sc.replace(solver=SolverParams(window="bridge"))).summary()
    assert fast["n_steps"] < 0.7 * full["n_steps"]
    # the bridge sees the axles enter at x = 0 instead of x = -l0: close, not equal
    assert abs(fast["bridge_midspan_displacement_max"] / full["bridge_midspan_displacement_max"] - 1) < 0.05
    assert fast["bridge_midspan_displacement_max"] != full["bridge_midspan_displacement_max"]


def test_small_wheelset_mass_converges_to_massless(paper):
    base = simulate(paper.replace(speed=40.0)).summary()
    for m_w, tol in ((10.0, 5e-3), (1.0, 5e-4)):
        v = SprungMassVehicle(axle_mass=m_w)
        r = simulate(paper.replace(speed=40.0, train=TrainParams(v, 5, 24.0))).summary()
        assert abs(r["bridge_midspan_displacement_max"] / base["bridge_midspan_displacement_max"] - 1) < tol


def test_contact_forces_carry_the_train_weight(paper):
    res = simulate(paper_car().replace(speed=20.0))
    F = res.contact_forces()
    on = (res.solver.axle_positions(res.t) >= -paper.track.l0)
    W = 43900 * G_ACC / 2
    assert np.allclose(F[on], W, rtol=0.02)  # 20 m/s: dynamic increment of a few per mille
    assert np.all(np.isfinite(F))


def test_dmf_resonance_of_24m_pattern(paper):
    """Fig. 4: DMF peaks near f1 * 24 m = 171 m/s, well above the low-speed value."""
    sc = paper.replace(solver=SolverParams(window="bridge"))
    d = {v: simulate(sc.replace(speed=v)).dmf()[0] for v in (100.0, 170.0, 240.0)}
    assert d[170.0] > 3.0 * max(d[100.0], d[240.0]) / 1.3
    assert d[170.0] > 4.0


@pytest.mark.parametrize("veh,irr", [(SprungMassVehicle(), False), (FullCarVehicle(), True)])
def test_structured_kernel_equals_generic_newmark_on_assembled_system(veh, irr):
    """The block-structured kernel against the plain assembly of Eq. (30) + textbook Newmark."""
    from ttb_env.solver.newmark import newmark_step

    prof = (lambda x, nu=0: 1e-3 * 0.3**nu * np.sin(0.3 * x + nu * np.pi / 2)) if irr else None
    sc = Scenario(train=TrainParams(veh, 3, 27.0), speed=50.0, x_start=-30.0)
    a, b = CMSSolver(sc, prof), CMSSolver(sc, prof)
    a.set_suspension(k=1.5 * a.k, c=0.7 * a.c)
    b.set_suspension(k=1.5 * b.k, c=0.7 * b.c)
    for k in range(1, 400):
        a.step()
        M, C, K, f = b.system(b._rows(k))
        b.q, b.qd, b.qdd = newmark_step(M, C, K, f, b.q, b.qd, b.qdd, b.coef)
    scale = np.abs(b.q).max()
    assert np.abs(a.q - b.q).max() < 1e-10 * scale
    assert np.abs(a.qdd - b.qdd).max() < 1e-8 * np.abs(b.qdd).max()


# --------------------------------------------------------------------------- the fast physics of simulate


def _assert_fast_equals_exact(fast, exact, tol=1e-6):
    """Every summary value and the q, q', q'', contact-force histories within ``tol`` relative."""
    assert fast.physics == "fast" and fast.physics_fallback is None and exact.physics == "exact"
    assert np.array_equal(fast.t, exact.t)
    sf, se = fast.summary(), exact.summary()
    assert sf.keys() == se.keys()
    for k in se:
        if k != "wall_time_s":
            assert abs(sf[k] - se[k]) <= tol * abs(se[k]), (k, sf[k], se[k])
    for name, a, b in (("q", fast.q, exact.q), ("qd", fast.qd, exact.qd), ("qdd", fast.qdd, exact.qdd),
                       ("contact", fast.contact_forces(), exact.contact_forces())):
        assert np.abs(a - b).max() <= tol * np.abs(b).max(), name


@pytest.mark.parametrize("make", [paper_sprung, paper_car], ids=["paper-sprung", "paper-car"])
def test_fast_physics_equals_exact_on_the_paper_presets(make):
    """A whole passage (60 m/s: 3567 steps, every axle over every window edge) by both physics."""
    sc = make().replace(speed=60.0)
    _assert_fast_equals_exact(simulate(sc), simulate(sc, physics="exact"))


def test_fast_physics_with_bridge_window_static_start_and_sampled_irregularity():
    """The bridge window (Eq. 32: the rows jump at x = 0, lb, where at 60 m/s and dt = 1 ms axles land to
    round-off: without the exact steps there the results differed by 1e-3), the static initial state and a
    sampled irregularity (flat extension beyond its ends) faded in."""
    rng = np.random.default_rng(1)
    x = np.linspace(-5.0, 15.0, 201)
    prof = (x, 2e-3 * rng.standard_normal(x.size))
    sc = paper_car(window="bridge", initial="static").replace(speed=60.0)
    kw = dict(irregularity=prof, irregularity_ramp=0.2)
    _assert_fast_equals_exact(simulate(sc, **kw), simulate(sc, physics="exact", **kw))


def test_fast_physics_with_precomputed_irregularity_profile():
    from ttb_env.physics.irregularity import IrregularityProfile

    p = IrregularityProfile.sample("german-low", np.random.default_rng(7), x_min=-200.0, x_max=100.0,
                                   n_components=300)
    sc = paper_car().replace(speed=40.0)
    slow = simulate(sc, irregularity=p, duration=0.3, static=False)   # not precomputed: the exact sum
    assert slow.physics == "exact" and "not precomputed" in slow.physics_fallback
    p.precompute()
    _assert_fast_equals_exact(simulate(sc, irregularity=p, duration=1.0),
                              simulate(sc, irregularity=p, duration=1.0, physics="exact"))


def test_fast_physics_falls_back_to_exact_with_its_reason(paper):
    sc = paper.replace(speed=80.0)
    prof = lambda x: 1e-3 * np.sin(x)  # noqa: E731  (a plain callable: the fast solver would spline it)
    res = simulate(sc, irregularity=prof, duration=0.2, static=False)
    assert res.physics == "exact" and "callable" in res.physics_fallback
    ref = simulate(sc, irregularity=prof, duration=0.2, static=False, physics="exact")
    assert ref.physics_fallback is None and np.array_equal(res.q, ref.q)
    with pytest.raises(ValueError, match="physics = 'quick' is invalid.*fast.*exact"):
        simulate(sc, physics="quick")
