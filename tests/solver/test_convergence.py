"""Convergence of the paper-case outputs in dt, mr and mb (figures in docs/convergence.md)."""

import pytest

from ttb_env.params import SolverParams, paper_car, paper_sprung
from ttb_env.physics.track import TrackBridgeModel
from ttb_env.solver.passage import simulate

KEYS = ["bridge_midspan_displacement_max", "bridge_midspan_moment_max", "rail_midspan_displacement_max",
        "rail_relative_midspan_displacement_max", "first_car_body_acceleration_max"]


def rel(a, b):
    return max(abs(a[k] / b[k] - 1) for k in KEYS)


@pytest.mark.parametrize("preset", [paper_sprung, paper_car])
def test_default_dt_converged_to_0p1_percent(preset):
    sc = preset()
    tb = TrackBridgeModel(sc.bridge, sc.track, sc.solver.mb, sc.solver.mr)
    dt0 = sc.solver.dt
    r = [simulate(sc.replace(solver=SolverParams(dt=dt0 * f)), track_model=tb).summary() for f in (1.0, 0.5, 0.25)]
    e_default, e_half = rel(r[0], r[1]), rel(r[1], r[2])
    assert e_default < 1e-3
    assert e_half < e_default  # the error falls as dt halves


def test_outputs_converge_with_rail_and_bridge_modes():
    """Paper case, 20 m/s: successive refinements change the outputs less and less (the dynamic peaks: the
    quasi-static response, which these do not read, is not computed)."""
    sc = paper_sprung()

    def run(mb, mr):
        return simulate(sc.replace(solver=SolverParams(mb=mb, mr=mr, dt=1e-3)), static=False).summary()

    by_mr = [run(8, mr) for mr in (8, 32, 128)]
    d = [abs(by_mr[i]["bridge_midspan_displacement_max"] / by_mr[2]["bridge_midspan_displacement_max"] - 1)
         for i in (0, 1)]
    assert max(d) < 0.02  # the bridge barely feels the rail truncation
    # the relative rail displacement needs many rail modes (point loads on a beam on a bed) ...
    rr = [r["rail_relative_midspan_displacement_max"] for r in by_mr]
    assert abs(rr[1] / rr[2] - 1) < abs(rr[0] / rr[2] - 1)
    # ... and tends to Hetenyi's relative deflection under one axle, 215.8 kN * lam / (2 kf)
    t = sc.track
    w0 = 22000 * 9.81 * t.lam / (2 * t.kf)
    assert abs(rr[2] / w0 - 1) < 0.1
    by_mb = [simulate(sc.replace(solver=SolverParams(mb=mb, mr=16, dt=2.4e-4)), static=False
                      ).summary()["bridge_midspan_moment_max"] for mb in (3, 8, 16)]
    assert abs(by_mb[1] / by_mb[2] - 1) < abs(by_mb[0] / by_mb[2] - 1) < 0.1
