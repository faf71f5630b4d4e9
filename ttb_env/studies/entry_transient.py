"""Entry transient of the paper's model and its removal in the environments.

Compares, without irregularity and with passive suspensions:

* ``paper``: the paper's set-up — rail on [-l0, lb + l0] with l0 = 40 m, clamped ends, the train
  starting at x = -l0 with every axle on rigid ground, so each axle steps onto the deflecting rail;
* ``paper-long``: the same with the environments' long approach, so that the entry transient has
  decayed before the train reaches the bridge (isolates the artefact's effect on the bridge);
* ``env``: the environments' set-up — the approach long enough for the whole train, the train
  standing on it in static equilibrium of the whole coupled system at t = 0 (no axle enters).

Both use the same rail-mode density (modes per metre of rail), so their rails are equally
converged.  Prints the peak car-body acceleration on the approach and on the bridge, and the
bridge mid-span peaks of both; writes ``docs/img/entry_transient.png``.

    ttb study entry-transient [--modes-per-m 2.0] [--out docs/img/entry_transient.png]
"""

from __future__ import annotations

import argparse

import numpy as np

from ttb_env.envs.config import approach_length_auto
from ttb_env.params import Scenario, SolverParams, TrackParams, TrainParams, VEHICLE_PRESETS
from ttb_env.solver.passage import simulate


def cases(vehicle, n_veh, speed, modes_per_m, dt):
    veh, spacing = VEHICLE_PRESETS[vehicle]
    train = TrainParams(veh, n_veh, spacing)
    base = Scenario(train=train, speed=speed)
    lb = base.bridge.lb
    t0 = base.track
    out = {}
    l0_env = approach_length_auto(train.length, t0.l0_min)
    for name, l0, initial, x_start in (("paper", 40.0, "rigid", None),
                                       ("paper-long", l0_env, "rigid", None),
                                       ("env", l0_env, "static", -l0_env + t0.l0_min + train.length)):
        lr = lb + 2 * l0
        mr = int(round(modes_per_m * lr))
        sc = base.replace(track=TrackParams(l0=l0), x_start=x_start,
                          solver=SolverParams(mb=8, mr=mr, dt=dt, initial=initial))
        out[name] = simulate(sc)
    return out


def main(argv=None, prog=None) -> int:
    ap = argparse.ArgumentParser(prog=prog, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--modes-per-m", type=float, default=2.0, help="rail modes per metre of rail (2 = converged)")
    ap.add_argument("--out", default="docs/img/entry_transient.png")
    ap.add_argument("--quick", action="store_true", help="only the last run (two ICE3 coaches at 80 m/s; for tests)")
    a = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [("paper-car", 5, 20.0, 1e-3), ("paper-car", 5, 80.0, 1e-3), ("ice3", 2, 80.0, 1e-3)]
    if a.quick:
        runs = runs[-1:]
    fig, axes = plt.subplots(len(runs), 1, figsize=(9, 3.2 * len(runs)), constrained_layout=True, squeeze=False)
    print(f"{'vehicle':<10}{'v':>6}{'model':>11}{'mr':>5}{'peak acc approach':>19}{'peak acc bridge':>17}"
          f"{'u_b max [m]':>13}{'M_b max [N m]':>15}")
    for ax, (veh, nv, v, dt) in zip(axes[:, 0], runs):
        res = cases(veh, nv, v, a.modes_per_m, dt)
        ub = {}
        for name, r in res.items():
            s = r.solver
            lb = s.scenario.bridge.lb
            vm = s.vehicle
            off = vm.bodies[0][2]
            xc = s.axle_positions(r.t)[:, 0] - off   # first car-body centre [m]
            acc = r.body_acceleration(0)
            on_br = (xc > -5) & (xc < lb + 5)
            approach = xc < -10
            summ = r.summary()
            ub[name] = summ
            print(f"{veh:<10}{v:>6.0f}{name:>11}{s.tb.mr:>5}{np.abs(acc[approach]).max():>19.4f}"
                  f"{np.abs(acc[on_br]).max():>17.4f}{summ['bridge_midspan_displacement_max']:>13.4e}"
                  f"{summ['bridge_midspan_moment_max']:>15.4e}")
            label = {"paper": "paper: train enters at x=-l0=-40 m from rigid ground",
                     "paper-long": f"paper, l0={s.scenario.track.l0:.0f} m: enters far from the bridge",
                     "env": "env: train starts on the track in static equilibrium"}[name]
            ax.plot(xc, acc, lw=1, label=label, ls="--" if name == "paper-long" else "-")
        for ref in ("paper", "paper-long"):
            d = abs(ub["env"]["bridge_midspan_displacement_max"] / ub[ref]["bridge_midspan_displacement_max"] - 1)
            m = abs(ub["env"]["bridge_midspan_moment_max"] / ub[ref]["bridge_midspan_moment_max"] - 1)
            print(f"   bridge response change env vs {ref}: displacement {100 * d:.3f} %, moment {100 * m:.3f} %")
        ax.axvspan(0, 20, color="tab:blue", alpha=0.12, label="bridge")
        ax.axvline(-40, color="k", ls=":", lw=1)
        ax.set_xlabel("position of the first car-body centre [m]")
        ax.set_ylabel("car-1 body acc. [m/s²]")
        ax.set_title(f"{veh}, {nv} vehicles, {v:.0f} m/s, no irregularity, passive")
        ax.set_xlim(-60, 60)
        ax.legend(fontsize=8, loc="lower left")
    fig.savefig(a.out, dpi=110)
    print("wrote", a.out)
    return 0
