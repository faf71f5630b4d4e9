"""Convergence of the paper-case outputs in dt, mr and mb (the figures of docs/convergence.md).

    python benchmarks/convergence.py [--preset paper-sprung] [--speed 20]
"""

from __future__ import annotations

import argparse

from ttb_env.params import PRESETS, SolverParams
from ttb_env.solver.passage import simulate

KEYS = [("bridge_midspan_displacement_max", "u_b [m]"), ("bridge_midspan_moment_max", "M_b [N m]"),
        ("rail_midspan_displacement_max", "u_r [m]"), ("rail_relative_midspan_displacement_max", "u_r-u_b [m]"),
        ("first_car_body_acceleration_max", "body acc [m/s2]"), ("dmf_displacement", "DMF u"),
        ("dmf_moment", "DMF M")]


def row(label, s, ref=None):
    cells = [f"{s[k]:.5g}" + (f" ({100 * (s[k] / ref[k] - 1):+.2f}%)" if ref else "") for k, _ in KEYS]
    return f"| {label} | " + " | ".join(cells) + f" | {s['wall_time_s']:.2f} |"


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--preset", default="paper-sprung", choices=sorted(PRESETS))
    ap.add_argument("--speed", type=float, default=20.0)
    a = ap.parse_args()
    base = PRESETS[a.preset]().replace(speed=a.speed)
    head = "| setting | " + " | ".join(h for _, h in KEYS) + " | wall [s] |\n|" + "---|" * (len(KEYS) + 2)
    print(f"## {a.preset}, {a.speed:g} m/s\n\n### time step (mb = mr = 8; change against the next finer step)\n")
    print(head)
    runs = {dt: simulate(base.replace(solver=SolverParams(dt=dt))).summary() for dt in (1e-3, 5e-4, 2.5e-4)}
    for dt, nxt in ((1e-3, 5e-4), (5e-4, 2.5e-4), (2.5e-4, None)):
        print(row(f"dt = {dt:g} s", runs[dt], None) if nxt is None else
              row(f"dt = {dt:g} s vs {nxt:g}", runs[dt], runs[nxt]))
    print("\n### rail modes (mb = 8, dt = 1e-3 s; change against mr = 256)\n")
    print(head)
    ref = simulate(base.replace(solver=SolverParams(mr=256))).summary()
    for mr in (8, 16, 32, 64, 128):
        print(row(f"mr = {mr}", simulate(base.replace(solver=SolverParams(mr=mr))).summary(), ref))
    print(row("mr = 256", ref))
    print("\n### bridge modes (mr = 32, dt = 2.4e-4 s; change against mb = 16)\n")
    print(head)
    ref = simulate(base.replace(solver=SolverParams(mb=16, mr=32, dt=2.4e-4))).summary()
    for mb in (1, 2, 4, 8):
        print(row(f"mb = {mb}", simulate(base.replace(solver=SolverParams(mb=mb, mr=32, dt=2.4e-4))).summary(), ref))
    print(row("mb = 16", ref))


if __name__ == "__main__":
    main()
