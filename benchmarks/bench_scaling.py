"""Solver cost against the model size: bridge modes ``mb``, rail modes ``mr``, vehicles ``Nv``.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_scaling.py [--duration 0.5] [--batch 64] [--plot docs/img/perf_scaling.png]

For each size (the default env otherwise: ICE3 full cars, German low-interference
irregularity) it measures solver steps per second of the single ``CMSSolver`` (its
chunked axle rows included; the plain baseline) and, per env, of ``BatchedCMSSolver``
with ``--batch`` envs and each compiled track solve ("woodbury", "direct" and the
"auto" choice), and fits the growth exponent ``p`` of the time per step ``~ size^p``
over the upper sizes.  Per step and env the Woodbury path costs ``O(Na nB + Na^2 nB + Na^3)``
(the free track map is ``O(mb mr)`` thanks to the arrow structure of the track matrices),
the direct path ``O(Na nB^2 + nB^3)``: at a fixed number of contacts Woodbury is linear in
``mr``; at a fixed track the direct path is linear in ``Nv``, and "auto" takes the cheaper.
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

SWEEPS = {"mb": [1, 2, 5, 10], "mr": [16, 32, 64, 128, 256], "n_vehicles": [1, 2, 4, 8, 16]}
#: other settings of a sweep: mode mb = 10 (712 Hz) needs dt <= 0.7 ms, so the mb sweep runs at dt = 0.5 ms
FIXED = {"mb": {"dt": 5e-4}, "mr": {}, "n_vehicles": {}}


def _rate(step, duration, n_per=1):
    step()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < duration:
        step()
        n += n_per
    return n / (time.perf_counter() - t0)


def measure(cfg, duration, batch):
    from ttb_env.envs.ttb import TrainTrackBridgeEnv
    from ttb_env.solver.batched import BatchedCMSSolver
    from ttb_env.solver.cms import CMSSolver

    env = TrainTrackBridgeEnv(**cfg)
    env.reset(seed=0, options={"speed": 70.0})
    s = CMSSolver(env.scenario, env.profile, env.track_model, env.task.irr_ramp)
    single = _rate(s.step, duration)
    out = dict(single=single, nB=s.nB, Na=s.Na, n=s.n)
    for ts in ("auto", "woodbury", "direct"):
        B = BatchedCMSSolver(env.base_scenario, batch, env.track_model, env.task.irr_ramp, track_solve=ts)
        B.reset(speed=70.0, irregularity=[env.profile] * batch)
        out["batched_per_env" if ts == "auto" else f"batched_{ts}"] = _rate(lambda: B.step(5), duration, 5 * batch)
        if ts == "auto":
            out["auto"] = "direct" if B.direct else "woodbury"
    return out


def exponent(x, t):
    """Least-squares slope of log t against log x over the upper three points."""
    x, t = np.log(np.asarray(x[-3:], float)), np.log(np.asarray(t[-3:], float))
    return float(np.polyfit(x, t, 1)[0])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=0.5)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--plot", default=None, help="write the figure here (e.g. docs/img/perf_scaling.png)")
    ap.add_argument("--json", default=None)
    ap.add_argument("--replot", metavar="JSON", help="only plot the results of an earlier --json run")
    args = ap.parse_args(argv)
    if args.replot:
        with open(args.replot) as f:
            res = json.load(f)
        sweeps = {}
    else:
        res, sweeps = {}, SWEEPS
    for key, values in sweeps.items():
        rows = []
        for v in values:
            r = measure({key: v, **FIXED[key]}, args.duration, args.batch)
            r[key] = v
            rows.append(r)
        res[key] = rows
        t1 = [1e6 / r["single"] for r in rows]
        tb = [1e6 / r["batched_per_env"] for r in rows]
        print(f"\n{key}: us per solver step (single CMSSolver | batched, per env, N={args.batch}, compiled)")
        print(f"| {key:>10s} | {'nB':>4s} | {'Na':>3s} | {'single us':>9s} | {'batched us':>10s} | {'auto':>8s} "
              f"| {'woodbury us':>11s} | {'direct us':>9s} |")
        print(f"|{'-' * 12}|{'-' * 6}|{'-' * 5}|{'-' * 11}|{'-' * 12}|{'-' * 10}|{'-' * 13}|{'-' * 11}|")
        for r, a, b in zip(rows, t1, tb):
            wd = [f"{1e6 / r[k]:.2f}" if k in r else "-" for k in ("batched_woodbury", "batched_direct")]
            print(f"| {r[key]:10d} | {r['nB']:4d} | {r['Na']:3d} | {a:9.1f} | {b:10.2f} | {r.get('auto', '-'):>8s} "
                  f"| {wd[0]:>11s} | {wd[1]:>9s} |")
        p1, pb = exponent(values, t1), exponent(values, tb)
        print(f"growth exponent over the upper sizes: single {p1:.2f}, batched {pb:.2f}")
        per = [t / v for t, v in zip(tb, values)]  # a linear bound c * size holds with c = max(per)
        print(f"batched time per unit of {key}: {min(per):.3g}-{max(per):.3g} us (largest at {key} = "
              f"{values[int(np.argmax(per))]})")
        res[key + "_exponent"] = {"single": p1, "batched": pb}
    if args.json:  # atomically
        with open(args.json + ".partial", "w") as f:
            json.dump(res, f, indent=1)
        os.replace(args.json + ".partial", args.json)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.ticker import NullFormatter

        fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), constrained_layout=True)
        labels = {"mb": "bridge modes mb", "mr": "rail modes mr", "n_vehicles": "vehicles Nv (4 axles each)"}
        for ax, key in zip(axes, SWEEPS):
            rows = res[key]
            x = np.array([r[key] for r in rows], float)
            t1 = np.array([1e6 / r["single"] for r in rows])
            tb = np.array([1e6 / r["batched_per_env"] for r in rows])
            ax.loglog(x, t1, "o-", label="CMSSolver (single)")
            ax.loglog(x, tb, "s-", label=f"BatchedCMSSolver, per env (N={args.batch}, auto)")
            for k_, m_ in (("batched_woodbury", "^"), ("batched_direct", "v")):
                if all(k_ in r for r in rows):
                    ax.loglog(x, [1e6 / r[k_] for r in rows], m_ + "--", lw=0.8, ms=4, label=k_.split("_")[1])
            ax.loglog(x, tb[1] * x / x[1], "k:", lw=1, label="linear")
            ax.set_xticks(x)
            ax.set_xticklabels([f"{v:g}" for v in x])
            ax.xaxis.set_minor_formatter(NullFormatter())
            ax.set_xlabel(labels[key])
            ax.set_ylabel("us per solver step")
            ax.set_title(f"{key}: exponent {res[key + '_exponent']['single']:.2f} / "
                         f"{res[key + '_exponent']['batched']:.2f}", fontsize=9)
            ax.grid(True, which="both", alpha=0.3)
        axes[0].legend(fontsize=8)
        fig.suptitle(f"Solver cost per step (default env otherwise, mb sweep at dt = 0.5 ms; 2-core machine; "
                     f"batched per env at N = {args.batch})",
                     fontsize=10)
        tmp = args.plot + ".partial.png"
        fig.savefig(tmp, dpi=110)
        os.replace(tmp, args.plot)
        print("wrote", args.plot)
    return res


if __name__ == "__main__":
    main()
