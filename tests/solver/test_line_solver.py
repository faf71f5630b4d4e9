"""The substructure solver over a line (physics/line_track.py, solver/line.py; method.md §9)."""

import numpy as np
import pytest

from conftest import gauss
from ttb_env.line import Bridge, Line, LineScenario, Track, typical_span
from ttb_env.params import VEHICLE_PRESETS, RigidCarVehicle, Scenario, SolverParams, TrainParams
from ttb_env.physics.line_track import LineTrackModel, RingModes
from ttb_env.solver.cms import CMSSolver
from ttb_env.solver.line import LineSolver, simulate_line

ICE3, ICE3_LEN = VEHICLE_PRESETS["ice3"]


def _wave(shift):
    """A smooth irregularity (two wavelengths) [m] in a frame shifted by ``shift`` [m], with its x-derivatives."""
    def r(x, nu=0):
        x = np.asarray(x, float) + shift
        out = 0.0
        for amp, lam in ((2e-3, 37.0), (5e-4, 6.3)):
            k = 2 * np.pi / lam
            out = out + amp * k**nu * np.sin(k * x + nu * np.pi / 2)
        return out
    return r


def _viaduct_line(n=4):
    return Line((Track(120.0), *(typical_span(24.0, gap=1.0),) * n, Track(120.0)))


@pytest.mark.parametrize("speed", [25.0, 80.0])
def test_one_span_line_reproduces_the_paper_solver(speed):
    """Track(l0), Bridge, Track(l0) with the clamped rail is CMSSolver's model: same q and contact forces."""
    l0 = 40.0
    line = Line((Track(l0), Bridge(), Track(l0)))
    bridge, track = line.as_single_span()
    train = TrainParams(RigidCarVehicle(), 3, 24.0)
    sp = SolverParams(mb=8, mr=24, dt=1e-3)
    a = CMSSolver(Scenario(bridge=bridge, track=track, train=train, speed=speed, solver=sp), _wave(l0))
    b = LineSolver(LineScenario(line, train=train, speed=speed, solver=sp), _wave(0.0))
    err_q = err_f = 0.0
    for _ in range(500):
        a.step()
        b.step()
        err_q = max(err_q, np.abs(a.q - b.q).max() / np.abs(a.q).max())
        fa = a.contact_forces()
        err_f = max(err_f, np.abs(fa - b.contact_forces()).max() / np.abs(fa).max())
    assert err_q <= 1e-10 and err_f <= 1e-10
    assert np.abs(a.bridge_displacement(10.0) - b.span_displacement()[0]) <= 1e-10 * np.abs(a.q_B).max()


def test_ring_modes_are_orthonormal_periodic_and_solve_the_rail_equation():
    P, EI, m, kf = 180.0, 8.6e6, 103.0, 1.316e8
    ring = RingModes(P, EI, m, kf, 9)
    x, w = gauss(0.0, P, 360)
    phi = ring(x)
    assert np.allclose(m * (phi * w[:, None]).T @ phi, np.eye(9), atol=1e-12)
    for nu in range(3):
        assert np.allclose(ring(x[:50] + P, nu), ring(x[:50], nu), atol=1e-12 * np.abs(ring(x, nu)).max())
    # EI phi'''' + kf phi = omega^2 m phi
    resid = EI * ring(x, 4) + kf * phi - m * ring.omega**2 * phi
    assert np.abs(resid).max() <= 1e-9 * kf * np.abs(phi).max()


@pytest.mark.parametrize("rail", ["clamped", "ring"])
def test_line_blocks_stiffness_cross_terms_vanish_and_couplings_are_symmetric(rail):
    """Rail-span stiffness cross terms are zero (psi solves Eq. 14) and the span-span K is symmetric."""
    sc = LineScenario(_viaduct_line(3), train=TrainParams(ICE3, 2, ICE3_LEN), solver=SolverParams(mb=4, mr=41),
                      rail=rail)
    model = LineTrackModel(sc)
    for j in range(3):
        b = model.span_blocks(j)
        assert np.abs(b["K_cross"]).max() <= 1e-9 * np.abs(b["K"]).max()
    p = model.pair_blocks(0, 1)
    assert p is not None and np.abs(p["K"]).max() > 0  # neighbours touch through psi
    assert np.abs(p["K_skew"]).max() <= 1e-9 * np.abs(p["K"]).max()
    assert model.pair_blocks(0, 2) is not None or rail == "ring"
    cfg = model.configuration(model.active_key(150.0))
    for A in (cfg.M_B, cfg.C_B, cfg.K_B):
        assert np.allclose(A, A.T, atol=1e-12 * np.abs(A).max())
    assert np.all(np.linalg.eigvalsh(cfg.M_B) > 0) and np.all(np.linalg.eigvalsh(cfg.K_B) > 0)


def _run(rail, mr, **kw):
    train = TrainParams(ICE3, 2, ICE3_LEN)
    sc = LineScenario(_viaduct_line(), train=train, speed=60.0, x_start=train.length + 10.0, rail=rail,
                      solver=SolverParams(mb=5, mr=mr, dt=1e-3, initial="static"), **kw)
    return simulate_line(sc, _wave(0.0), duration=3.5)


def test_ring_rail_agrees_with_the_clamped_rail_and_spans_enter_and_leave_without_transient():
    """Over a 4-span viaduct: the ring (spans entering and leaving) and the clamped rail of the whole line
    (every span always in the model) give the same car body and spans; the ring's result does not depend on
    how far ahead and behind the spans are kept (no transient where a span enters or leaves)."""
    clamped = _run("clamped", 60)
    near = _run("ring", 61, lead=10.0, trail=10.0, ring_length=400.0)
    far = _run("ring", 61, lead=80.0, trail=80.0, ring_length=400.0)
    assert near.switches > far.switches >= 2 and clamped.switches == 0
    for v in (0, 1):
        a_near, a_far, a_cl = (r.body_acceleration(v) for r in (near, far, clamped))
        scale = np.abs(a_far).max()
        assert np.abs(a_near - a_far).max() <= 1e-3 * scale      # measured 1e-5
        assert np.abs(a_far - a_cl).max() <= 0.03 * scale        # two rail bases (modal truncation)
    peak = lambda r: np.abs(r.u_mid).max(0)  # noqa: E731
    assert np.all(peak(far) > 2e-4)
    assert np.allclose(peak(near), peak(far), rtol=1e-3)
    assert np.allclose(peak(far), peak(clamped), rtol=0.02)


def test_bad_line_scenarios_are_refused_with_the_parameter_named():
    line = _viaduct_line(2)
    with pytest.raises(ValueError, match=r"LineScenario.rail = 'loop' is invalid"):
        LineScenario(line, rail="loop")
    with pytest.raises(ValueError, match=r"LineScenario.ring_length = 50.0 is invalid: valid range is \["):
        LineScenario(line, rail="ring", ring_length=50.0)
    with pytest.raises(ValueError, match=r"LineScenario.lead = 1.0 is invalid"):
        LineScenario(line, rail="ring", lead=1.0)
    soft = Line((Track(120.0), Bridge(kf=1e8), Track(120.0)))
    with pytest.raises(ValueError, match=r"line.segments\[1\].kf = 100000000.0 is invalid: .*one rail bed"):
        LineScenario(soft)
    with pytest.raises(ValueError, match=r"LineSolver: scenario = .* is invalid: valid is a LineScenario"):
        LineSolver(Scenario())


@pytest.mark.slow
def test_batched_line_solver_equals_the_line_solver():
    """The compiled batched step over a line (ring columns by recurrence, psi tables, Z by the arrow blocks,
    configurations switched at block starts) follows the exact LineSolver with the same switch_every."""
    from ttb_env.solver.batched_line import BatchedLineSolver

    train = TrainParams(ICE3, 2, ICE3_LEN)
    line = Line((Track(120.0), *(typical_span(24.0, gap=1.0),) * 3, Track(40.0), typical_span(15.0), Track(120.0)))
    xs = np.linspace(-50.0, line.length + 50.0, 8001)
    prof = (xs, _wave(0.0)(xs))
    sc = LineScenario(line, train=train, speed=60.0, rail="ring", x_start=train.length + 10.0, lead=10.0,
                      trail=10.0, solver=SolverParams(mb=4, mr=31, dt=1e-3, initial="static"))
    speeds = (60.0, 85.0)
    fast = BatchedLineSolver(sc, 2, switch_every=5)
    fast.reset(speed=np.array(speeds), irregularity=prof)
    exact = [LineSolver(sc.replace(speed=v), prof, switch_every=5, model=fast.model) for v in speeds]
    err = 0.0
    mbt = fast.AR.shape[2]
    for _ in range(6):
        fast.step(500)
        for i, s in enumerate(exact):
            s.step(500)
            err = max(err, np.abs(fast.q[i] - s.q).max() / np.abs(s.q).max())
            # the step works in the configuration's compact columns: the slots outside it stay at rest, exactly
            c = fast.cfg[i]
            off = np.setdiff1d(np.arange(mbt), fast.cmap[c, :fast.cmb[c]])
            assert fast.cmb[c] == fast.model.mb_span * (fast.cj1[c] - fast.cj0[c])
            assert not np.any(fast.q[i, off]) and not np.any(fast.qd[i, off]) and not np.any(fast.qdd[i, off])
    assert err <= 1e-9
    assert list(fast.switches) == [s.switches for s in exact] and min(fast.switches) >= 4


def test_ring_line_solver_agrees_with_the_fe_line_solver():
    """Two ICE3 coaches at 70 m/s over two 24 m spans on an irregular rail (``_wave``): the ring line solver
    (mb = 6, highest rail wavenumber 0.69 1/m) and the independent FE line solver (h = 1 m) give the same
    span peaks and car-body a_w (measured: peaks 0.015 %, a_w 0.7 %; ttb study fe-line-agreement on a
    555 m line: peaks <= 0.5 %, a_w <= 0.5 %)."""
    from ttb_env.comfort import weighted_rms
    from ttb_env.solver.fem_line import simulate_fe_line

    train = TrainParams(ICE3, 2, ICE3_LEN)
    line = Line((Track(60.0), typical_span(24.0, gap=1.0), typical_span(24.0, gap=1.0), Track(60.0)))
    v, dt, x0 = 70.0, 1e-3, train.length + 5.0
    T = (line.bridges[-1].x_end + 10.0 + train.length - x0) / v  # until the last axle is 10 m past the spans
    sc = LineScenario(line, train=train, speed=v, x_start=x0, rail="ring",
                      solver=SolverParams(mb=6, mr=65, dt=dt, initial="static"))
    ring = simulate_line(sc, _wave(0.0), duration=T)
    fe = simulate_fe_line(sc.replace(rail="clamped"), _wave(0.0), h=1.0, duration=T, keep_q=False)
    peak_ring, peak_fe = np.abs(ring.u_mid).max(0), np.abs(fe.u_mid).max(0)
    assert np.all(peak_fe > 9e-4)  # ~0.98 mm: both spans loaded
    assert np.allclose(peak_ring, peak_fe, rtol=5e-3, atol=0.0)
    a_ring = weighted_rms(ring.body_acceleration(0), 1.0 / dt)
    a_fe = weighted_rms(fe.vehicle_acceleration()[:, 0, :] @ fe.solver.vehicle.body_point_row(0, 0.0), 1.0 / dt)
    assert a_fe > 5e-3 and abs(a_ring / a_fe - 1.0) <= 0.02


def test_static_state_takes_the_spans_the_train_needs_at_that_time():
    train = TrainParams(ICE3, 2, ICE3_LEN)
    sc = LineScenario(_viaduct_line(2), train=train, speed=20.0, x_start=train.length + 10.0, rail="ring",
                      solver=SolverParams(mb=4, mr=31, dt=1e-3, initial="static"))
    s = LineSolver(sc)
    t = (150.0 - sc.x0) / sc.speed            # first axle on the first span
    there = LineSolver(sc.replace(x_start=150.0))
    q = s.static_state(t)
    assert np.allclose(q, there.static_state(), rtol=0, atol=1e-12 * np.abs(q).max())
    assert np.abs(q[: s.tb.mb]).max() > 0     # the loaded span deflects (its slot, that configuration's)


def test_batched_line_reset_of_envs_in_different_configurations():
    """Envs starting where different spans are in the model reset in groups, each with its own speed and
    irregularity profile, to the state an exact solver started there has; a bad speed is refused."""
    from ttb_env.solver.batched_line import BatchedLineSolver

    train = TrainParams(ICE3, 2, ICE3_LEN)
    xs = np.linspace(-50.0, 500.0, 4001)
    prof = (xs, _wave(0.0)(xs))
    sc = LineScenario(_viaduct_line(2), train=train, speed=60.0, rail="ring", x_start=train.length + 10.0,
                      solver=SolverParams(mb=4, mr=31, dt=1e-3, initial="static"))
    fast = BatchedLineSolver(sc, 2)
    x0 = np.array([train.length + 10.0, 150.0])
    fast.reset(speed=np.array([60.0, 80.0]), x0=x0, irregularity=[None, prof])
    assert fast.cfg[0] != fast.cfg[1]
    for e, (v, p) in enumerate(((60.0, None), (80.0, prof))):
        ref = LineSolver(sc.replace(speed=v, x_start=float(x0[e])), p, model=fast.model)
        assert np.allclose(fast.q[e], ref.q, rtol=0, atol=1e-9 * np.abs(ref.q).max())
    with pytest.raises(ValueError, match=r"speed = .* is invalid"):
        fast.reset(speed=np.array([-1.0, 60.0]), x0=x0)
