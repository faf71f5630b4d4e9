"""Finite-element solver against the substructure solver: passage time and peak outputs.

One paper-case passage at 20 m/s (dt = 1e-3 s) with the CMS solver (mb = mr = 8)
and the FE solver (default element size h = 0.25 m, consistent moment recovery).
Prints the integration wall time of each (best of ``--repeat``; the quasi-static
solve is excluded, as in ``SimulationResult.wall_time_s``), their ratio, the wall
time of the whole ``simulate*`` call (quasi-static response included), and the
relative FE − CMS difference of the peak outputs of ``summary()``.

    python benchmarks/bench_fem.py [--repeat 3] [--h 0.25] [--mr 8] [--speed 20]

Note: with mr = 8 the CMS rail cannot represent the local rail deflection under an
axle (Hetényi's bowl, ~1.1 mm here), so the rail and vehicle outputs differ from the
FE ones by far more than the bridge outputs do; use ``--mr 128`` to see them approach.
"""

from __future__ import annotations

import argparse
import time

from ttb_env.params import paper_car, paper_sprung
from ttb_env.solver.passage import simulate
from ttb_env.solver.fem import simulate_fe

KEYS = ["bridge_midspan_displacement_max", "bridge_midspan_moment_max", "bridge_midspan_acceleration_max",
        "static_bridge_midspan_displacement_max", "static_bridge_midspan_moment_max", "dmf_displacement",
        "dmf_moment", "rail_midspan_displacement_max", "rail_relative_midspan_displacement_max",
        "first_car_body_acceleration_max", "min_contact_force"]


def timed(fn, repeat):
    best, res, total = float("inf"), None, float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        r = fn()
        total = min(total, time.perf_counter() - t0)
        if r.wall_time_s < best:
            best, res = r.wall_time_s, r
    return res, best, total


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--h", type=float, default=0.25, help="FE element size [m] (default 0.25)")
    ap.add_argument("--mb", type=int, default=8, help="CMS bridge modes (default 8)")
    ap.add_argument("--mr", type=int, default=8, help="CMS rail modes (default 8)")
    ap.add_argument("--speed", type=float, default=20.0, help="train speed [m/s] (default 20)")
    a = ap.parse_args(argv)
    out = {}
    for name, preset in (("paper-sprung", paper_sprung), ("paper-car", paper_car)):
        sc = preset(mb=a.mb, mr=a.mr).replace(speed=a.speed)
        cms, t_cms, tot_cms = timed(lambda: simulate(sc), a.repeat)
        fe, t_fe, tot_fe = timed(lambda: simulate_fe(sc, h=a.h), a.repeat)
        sc_, sf = cms.summary(), fe.summary()
        print(f"\n{name}, {a.speed:g} m/s, dt = {sc.solver.dt:g} s, {sc_['n_steps']} steps")
        print(f"  {'':<28}{'dofs':>7}{'passage [s]':>13}{'per step [us]':>15}{'whole call [s]':>16}")
        print(f"  {'CMS mb=%d mr=%d' % (a.mb, a.mr):<28}{sc_['dofs']:>7}{t_cms:>13.3f}"
              f"{t_cms / sc_['n_steps'] * 1e6:>15.1f}{tot_cms:>16.3f}")
        print(f"  {'FE h=%g m' % fe.solver.h:<28}{sf['dofs']:>7}{t_fe:>13.3f}"
              f"{t_fe / sf['n_steps'] * 1e6:>15.1f}{tot_fe:>16.3f}")
        print(f"  FE / CMS passage time ratio: {t_fe / t_cms:.2f}  (whole call: {tot_fe / tot_cms:.2f})")
        print(f"  {'output':<42}{'CMS':>14}{'FE':>14}{'FE/CMS - 1':>12}")
        for k in KEYS:
            print(f"  {k:<42}{sc_[k]:>14.6g}{sf[k]:>14.6g}{sf[k] / sc_[k] - 1:>+12.2%}")
        out[name] = dict(cms_s=t_cms, fe_s=t_fe, ratio=t_fe / t_cms, cms=sc_, fe=sf)
    return out


if __name__ == "__main__":
    main()
