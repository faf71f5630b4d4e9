"""FE line solver (ttb_env/solver/fem_line.py): mesh, one span = FESolver, statics, convergence, bad input."""

import dataclasses
import math

import numpy as np
import pytest

from ttb_env.line import Line, LineScenario, Track, line_preset, typical_span
from ttb_env.params import G_ACC, Scenario, SolverParams, SprungMassVehicle, TrainParams
from ttb_env.solver.fem import FESolver, FETrackBridgeModel
from ttb_env.solver.fem_line import FELineModel, FELineSolver, check_line_element_size, simulate_fe_line


def _three_spans(gap: float = 1.0, lb: float = 24.0) -> Line:
    span = typical_span(lb, gap=gap)
    return Line((Track(20.0), span, span, span, Track(20.0)))


# --------------------------------------------------------------------------- mesh


def test_mesh_nodes_on_every_boundary_elements_at_most_h_banded_symmetric():
    span = typical_span(15.4, gap=0.7)
    shared = dataclasses.replace(span, gap=0.0)  # its right support is the next span's left one
    line = Line((Track(12.3), span, shared, span, Track(11.9)))
    h = 0.5
    fe = FELineModel(line, h)
    bounds = {0.0, line.length} | {x for p in line.placed for x in (p.x_start, p.x_end, p.x_next)}
    for x in bounds:
        assert np.abs(fe.x_nodes - x).min() < 1e-9
    he = np.diff(fe.x_nodes)
    assert he.max() <= h * (1 + 1e-12) and he.min() > 0.9 * 0.7 / 2  # joint 0.7 m: 2 elements of 0.35 m
    assert fe.h_max <= h and fe.n_bridge_el == (31, 31, 31)  # ceil(15.4 / 0.5) = 31 elements per span
    for A in (fe.M, fe.K, fe.C):
        assert abs(A - A.T).max() <= 1e-12 * abs(A).max()
    from ttb_env.solver.fe_elements import BandedSPD

    assert BandedSPD(fe.K).bandwidth <= 8  # node-by-node numbering (8 where two spans share a support)
    # clamped rail ends; every support w = 0 with its rotation free; no bridge off the decks
    assert np.all(fe.rail_dof[[0, -1]] == -1)
    for d in fe.bridge_dof:
        assert np.all(d[[0, -1], 0] == -1) and np.all(d[[0, -1], 1] >= 0) and np.all(d[1:-1] >= 0)
    dofs = np.concatenate([fe.rail_dof[fe.rail_dof >= 0]] + [d[d >= 0] for d in fe.bridge_dof])
    assert np.array_equal(np.sort(dofs), np.arange(fe.nB))
    u = np.random.default_rng(0).normal(size=fe.nB)
    sup = fe.x_support.ravel()
    assert np.allclose(fe.shape_bridge(sup) @ u, 0.0) and np.allclose(fe.shape_rail([0.0, line.length]) @ u, 0.0)
    joints = np.array([p.x_end + 0.35 for p in line.bridges if p.segment.gap > 0] + [5.0, line.length - 5.0])
    assert np.all(fe.shape_bridge(joints) == 0.0)
    # the rail is C1 across a piece boundary (track -> deck), the span's slope jumps from one span to the next
    x = line.placed[1].x_start
    for nu in (0, 1):
        jump = (fe.shape_rail(x - 1e-9, nu) - fe.shape_rail(x + 1e-9, nu)) @ u
        assert abs(jump) < 1e-6 * (1 + abs(fe.shape_rail(x, nu) @ u))


def test_one_span_line_matrices_equal_the_one_span_fe_model():
    line = line_preset("paper")
    b, tr = line.as_single_span()
    one, fl = FETrackBridgeModel(b, tr, 0.5), FELineModel(line, 0.5)
    assert one.nB == fl.nB and np.array_equal(one.rail_dof, fl.rail_dof)
    assert np.array_equal(one.bridge_dof, fl.bridge_dof[0])
    for A, B in ((one.M, fl.M), (one.K, fl.K), (one.C, fl.C)):
        assert abs(A - B).max() <= 1e-14 * abs(A).max()


# --------------------------------------------------------------------------- one span = FESolver


def test_one_span_line_reproduces_fe_solver():
    """Paper line (55 | 20 m span | 55): line coordinates = paper coordinates + l0; same train, irregularity."""
    line = line_preset("paper")
    b, tr = line.as_single_span()
    train = TrainParams(SprungMassVehicle(), 3, 24.0)
    xs = np.linspace(-60.0, 200.0, 2601)
    r = 1e-3 * np.sin(0.7 * xs) + 5e-4 * np.cos(2.3 * xs)  # a sampled profile, paper coordinates
    ls = LineScenario(line, train, speed=50.0, x_start=35.0)  # the last 4 axles enter the line later
    sc = Scenario(b, tr, train, 50.0, x_start=ls.x0 - tr.l0)
    a = FELineSolver(ls, (xs + tr.l0, r), h=0.5)
    c = FESolver(sc, (xs, r), h=0.5)
    assert a.window == (0.0, line.length) and a.t_end == pytest.approx(c.t_end, rel=1e-14)
    worst = {}
    for _ in range(5):
        a.step(100)
        c.step(100)
        pairs = (("q", a.q, c.q), ("qdd", a.qdd, c.qdd), ("contact", a.contact_forces(), c.contact_forces()),
                 ("suspension", a.suspension_state()[0], c.suspension_state()[0]))
        for name, fa, fc in pairs:
            worst[name] = max(worst.get(name, 0.0), np.abs(fa - fc).max() / np.abs(fc).max())
    assert a.t == c.t and a.step_index == 500
    assert max(worst.values()) <= 1e-10, worst
    xp = np.array([2.5, 10.0, 17.5])
    assert np.allclose(a.bridge_displacement(xp + tr.l0), c.bridge_displacement(xp), rtol=1e-10, atol=0)
    assert np.allclose(a.rail_displacement(xp + tr.l0 - 30.0), c.rail_displacement(xp - 30.0), rtol=1e-10, atol=0)
    assert np.allclose(a.bridge_moment(xp + tr.l0), c.bridge_moment(xp), rtol=1e-9, atol=0)
    assert np.abs(a.bridge_displacement(10.0 + tr.l0)) > 1e-5  # the train is on the span: a real comparison


# --------------------------------------------------------------------------- statics


@pytest.mark.parametrize("gap", [1.0, 0.0])
def test_static_point_load_on_the_middle_span_of_three(gap):
    """One 22 t sprung mass at rest at mid-span of span 2 (``initial="static"``).

    * Span 2's mid-span deflection equals, to round-off, the closed form of a simply supported beam
      under the load the rail bed transmits, ``∫ kf (u_r − u_b) G(L/2, x) dx`` with the beam's
      influence function ``G(L/2, x) = x (3 L² − 4 x²) / (48 EI)`` (Hermite elements with consistent
      loads are nodally exact), and its moment ``∫ p min(x, L − x) / 2 dx``.
    * It is within 1e-3 of ``P L³ / (48 EI)``: the rail spreads the load (Hetényi's reaction
      ``p(e)`` has ``∫ p e² = 0`` and ``∫ p |e|³ = −1.5 P / lam³``: −6 / (lam L)³ = −1.6e-4) and the
      continuous rail restrains the span's end rotations (order ``EI_r lam L / EI_b`` ≈ 1.5e-3, at
      most); measured −4.8e-4.
    * The other spans stay near zero: the rail bent over the supports lifts them by 4e-5 of the
      loaded span's deflection across a 1 m joint, 1.4e-4 where the spans share a support (asserted
      below 5e-4).
    """
    line = _three_spans(gap)
    veh = SprungMassVehicle(axle_offsets=(0.0,))
    fe = FELineModel(line, 0.5)
    ls = LineScenario(line, TrainParams(veh, 1), speed=0.0, x_start=float(fe.x_mid[1]),
                      solver=SolverParams(initial="static"))
    s = FELineSolver(ls, h=0.5)
    s.step(3)  # at rest: stays in static equilibrium
    span = line.bridges[1].segment
    P, L, EI = veh.mv * G_ACC, span.lb, span.EI
    u = s.bridge_displacement(fe.x_mid)
    assert np.allclose(s.contact_forces(), P, rtol=1e-9)
    # load transmitted by the bed, 4-point Gauss per element (exact for the cubic fields and influence)
    a, b = fe.x_support[1]
    g, w = np.polynomial.legendre.leggauss(4)
    xn = np.linspace(a, b, fe.n_bridge_el[1] + 1)
    xq = (0.5 * (xn[:-1] + xn[1:])[:, None] + 0.5 * np.diff(xn)[:, None] * g).ravel()
    wq = (0.5 * np.diff(xn)[:, None] * w).ravel()
    p = span.kf * (s.rail_displacement(xq) - s.bridge_displacement(xq))
    e = np.minimum(xq - a, b - xq)
    assert abs((wq * p).sum() / P - 1.0) < 1e-4  # nearly all of P reaches the loaded span
    assert u[1] == pytest.approx((wq * p * e * (3 * L**2 - 4 * e**2)).sum() / (48 * EI), rel=1e-7)
    assert s.bridge_moment(fe.x_mid[1]) == pytest.approx((wq * p * e / 2).sum(), rel=1e-6)
    rel = u[1] / (P * L**3 / (48 * EI)) - 1.0
    assert -1e-3 < rel < 0.0, rel
    assert np.all(np.abs(u[[0, 2]]) < 5e-4 * u[1]), u


# --------------------------------------------------------------------------- dynamics


def test_peak_midspan_displacement_converges_in_h():
    """Two sprung-mass vehicles at 60 m/s over two 15.4 m spans (joints 0.7 m; piece lengths that no h divides).

    Peak mid-span deflection of each span at h = 0.5 m and 0.25 m agree within 2e-4 (measured 4e-5
    and 1.3e-5; against h = 0.125 m: 1e-4 at h = 1 m, 5e-5 at 0.5 m, 1.2e-5 at 0.25 m).
    """
    span = typical_span(15.4, gap=0.7)
    line = Line((Track(12.3), span, span, Track(11.9)))
    train = TrainParams(SprungMassVehicle(), 2, 24.0)
    ls = LineScenario(line, train, speed=60.0, solver=SolverParams(mb=4, dt=1e-3))
    peaks = []
    for h in (0.5, 0.25):
        r = simulate_fe_line(ls, h=h)
        n = len(r.t)
        assert r.u_mid.shape == (n, 2) and r.vehicle_acc.shape == (n, 4) and r.q.shape == (n, r.solver.n)
        assert r.t[-1] >= (line.length + train.length) / 60.0 - 1e-9  # until the last axle has left the line
        assert np.allclose(r.u_mid[-1], r.q[-1, :r.solver.nB] @ r.solver.fe.shape_bridge(r.x_mid).T)
        peaks.append(np.abs(r.u_mid).max(axis=0))
    static = 2 * 22000 * G_ACC * span.lb**3 / (48 * span.EI)  # two axles' weight, order of magnitude
    assert np.all((peaks[1] > 0.2 * static) & (peaks[1] < 3 * static))
    assert np.allclose(peaks[0], peaks[1], rtol=2e-4, atol=0), peaks


def test_steppable_interface_reset_advance_and_suspension():
    span = typical_span(15.4, gap=0.7)
    line = Line((Track(12.3), span, span, Track(11.9)))
    ls = LineScenario(line, TrainParams(SprungMassVehicle(), 2, 24.0), speed=50.0, x_start=30.0,
                      solver=SolverParams(mb=4, dt=1e-3))
    s = FELineSolver(ls, h=1.0)
    assert s.axle_positions(0.1).shape == (4,) and s.axle_positions(0.1)[0] == pytest.approx(35.0)
    s.step(40)
    q40 = s.q.copy()
    z, zd, zdd = s.vehicle_state()
    assert z.shape == (2, 2) and s.contact_forces().shape == (4,) and s.suspension_state()[0].shape == (2, 2)
    s.reset()
    assert s.t == 0.0 and s.step_index == 0
    s.advance(0.04)
    assert s.step_index == 40 and np.array_equal(s.q, q40)  # deterministic
    s.set_suspension(k=2.0 * s.k)
    s.step(5)
    assert np.isfinite(s.q).all() and s.midspan_displacements().shape == (2,)
    assert np.allclose(s.midspan_displacements(), s.bridge_displacement(s.x_mid))


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("h", [0.0, -0.25, math.nan, math.inf, 20.5, "fine", None])
def test_bad_element_size_names_h_value_and_range(h):
    line = line_preset("paper")  # shortest segment: the 20 m span
    with pytest.raises(ValueError) as e:
        FELineSolver(LineScenario(line), h=h)
    msg = str(e.value)
    assert "h = " in msg and repr(h) in msg and "valid range" in msg and "20] [m]" in msg
    assert check_line_element_size(line, 20.0) == 20.0


@pytest.mark.parametrize("bad", ["paper", None, Scenario()])
def test_bad_scenario_rejected(bad):
    with pytest.raises(ValueError, match=r"FELineSolver: scenario = .* is invalid: valid range is a LineScenario"):
        FELineSolver(bad)
    with pytest.raises(ValueError, match=r"FELineModel: line = .* is invalid: valid range is a Line"):
        FELineModel(bad)


def test_bad_duration_rejected():
    ls = LineScenario(line_preset("paper"), speed=0.0)
    with pytest.raises(ValueError, match="duration = None is invalid at speed 0"):
        simulate_fe_line(ls, h=2.0)
    for bad in (-1.0, math.nan, "1 s"):
        with pytest.raises(ValueError, match=r"duration = .* is invalid: valid range is \(0, inf\) \[s\]"):
            simulate_fe_line(ls, h=2.0, duration=bad)
