"""Does anything happen where spans enter or leave the model?  (issue 16, point 3)

    ttb study line-transient [--speeds 50 70 90] [--plot docs/img/line_transient.png]

Passive runs (all commands 0) of ``ttb_env/Line-v0`` over the whole default line, per speed:

* car-body ``a_w`` (ISO 2631-1 Wk, worst car) without irregularity against the same run on German
  low-interference track: the share of the ride that does not come from the track's irregularity (the
  bridges' own deflection, the bed, and any transient of the model);
* the same for a line of plain track only (the default line's length, no span): what the model itself adds
  to a flat ride (nothing enters or leaves it there; the ring has nothing to re-anchor);
* the same runs with the spans kept 80 m ahead and behind (``line_lead = line_trail = 80``) instead of
  10 m, on the same ring: the spans then enter and leave at other times and places, so any transient of
  their entry or exit would move; the largest difference of the car-body accelerations between the two,
  against their peak, measures it;
* the car-body acceleration spectrum (Welch) without irregularity for both, with the mean rate at
  which spans enter or leave the model marked: a transient would show as a difference between the
  two spectra.
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.signal import welch

import ttb_env  # noqa: F401
from ttb_env.envs.config import ENV_CONFIGS
from ttb_env.envs.ttb import TrainTrackBridgeEnv
from ttb_env.line import Line, Track, line_preset


def passive_run(env, speed, irregularity, seed=1000):
    """One whole passive episode; ``(t, a_body (n, Nv), a_w, switches)``."""
    env.reset(seed=seed, options={"speed": speed, "irregularity": irregularity})
    zero = np.zeros(env.action_space.shape)
    while True:
        _, _, term, trunc, info = env.step(zero)
        if term or trunc:
            break
    core = env._core
    t, a = core.recorded_body_acceleration(0)
    sw = core.solver.switches[0]
    return t, a, float(info["a_w"]), int(sw)


def main(argv=None, prog=None) -> int:
    ap = argparse.ArgumentParser(prog=prog, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--speeds", type=float, nargs="*", default=[50.0, 70.0, 90.0])
    ap.add_argument("--plot", default=None)
    a = ap.parse_args(argv)
    cfg = ENV_CONFIGS["ttb_env/Line-v0"]
    near = TrainTrackBridgeEnv(**cfg)
    P = near.task.base_scenario.P
    far = TrainTrackBridgeEnv(**dict(cfg, line_lead=80.0, line_trail=80.0, line_ring_length=max(P, 400.0)))
    near = TrainTrackBridgeEnv(**dict(cfg, line_ring_length=max(P, 400.0)))  # (the same ring for both)
    plain = TrainTrackBridgeEnv(**dict(cfg, line=Line((Track(line_preset("default").length),), name="plain")))
    rows, spectra = [], {}
    for v in a.speeds:
        t, a0, aw0, sw0 = passive_run(near, v, "none")
        _, a0f, aw0f, sw0f = passive_run(far, v, "none")
        _, a1, aw1, _ = passive_run(near, v, "german-low")
        _, a1f, aw1f, _ = passive_run(far, v, "german-low")
        _, _, awp0, _ = passive_run(plain, v, "none")
        _, _, awp1, _ = passive_run(plain, v, "german-low")
        d0 = np.abs(a0 - a0f).max() / np.abs(a0).max()
        d1 = np.abs(a1 - a1f).max() / np.abs(a1).max()
        rows.append((v, aw0, aw1, aw0 / aw1, awp0, awp1, d0, d1, sw0, sw0f, t[-1] - t[0]))
        fs = 1.0 / (t[1] - t[0])
        spectra[v] = (welch(a0[:, 0], fs, nperseg=4096), welch(a0f[:, 0], fs, nperseg=4096), sw0 / (t[-1] - t[0]),
                      sw0f / (t[-1] - t[0]))
    print(f"ring {max(P, 400.0):g} m for the lead/trail comparison (Line-v0's own: {P:g} m)")
    print("| v [m/s] | a_w flat [m/s²] | a_w German low [m/s²] | flat / irregular | plain track: flat / irregular "
          "| max Δa (lead 10 vs 80 m), flat | same, irregular | switches (10 m / 80 m) | duration [s] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for v, aw0, aw1, r, awp0, awp1, d0, d1, s0, s1, T in rows:
        print(f"| {v:g} | {aw0:.4f} | {aw1:.4f} | {100 * r:.2f} % | {awp0:.1e} / {awp1:.4f} = {100 * awp0 / awp1:.3f} % "
              f"| {d0:.1e} | {d1:.1e} | {s0} / {s1} | {T:.1f} |")
    if a.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from ttb_env.io import atomic_save

        fig, axes = plt.subplots(1, len(spectra), figsize=(4.2 * len(spectra), 3.4), squeeze=False)
        for ax, (v, ((f, p), (ff, pf), rate, rate_f)) in zip(axes[0], spectra.items()):
            ax.semilogy(f, p, label="spans kept 10 m ahead/behind")
            ax.semilogy(ff, pf, "--", label="80 m")
            for r_, ls in ((rate, ":"), (rate_f, "-.")):
                ax.axvline(r_, color="r", ls=ls, lw=0.8)
            ax.set_xlim(0, 20)
            ax.set_xlabel("frequency [Hz]")
            ax.set_title(f"car body, flat track, {v:g} m/s", fontsize=9)
        axes[0][0].set_ylabel("PSD of a_z [(m/s²)²/Hz]")
        axes[0][0].legend(fontsize=7)
        fig.suptitle("Car-body acceleration spectra; red: mean rate of span entries/exits", fontsize=9)
        fig.tight_layout()
        atomic_save(a.plot, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
        print("wrote", a.plot)
    return 0
