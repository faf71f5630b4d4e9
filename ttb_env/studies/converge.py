"""``ttb converge``: convergence of the peak outputs in the rail modes ``mr``, the bridge modes ``mb`` and the
time step ``dt`` of the substructure solver and the element size ``h`` of the FE solver, against the
converged FE answer (finest ``h``, same ``dt``): CSV and Markdown tables and two PNG plots."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .cases import KN, MAX_JOBS_DEFAULT, Case, run_cases
from .output import pyplot, save_png, write_csv


QUANTITIES = (("ub_max", "u_b max [m]", "ub"), ("Mb_max", "M_b max [kN m]", "Mb"),
              ("urel_max", "u_r−u_b max [m]", "urel"), ("acc_max", "body acc max [m/s²]", "acc"),
              ("acc_bridge_max", "body acc over span [m/s²]", "acc_bridge"))


def converge_plan(preset: str, speed: float, quick: bool = False, physics: str = "fast"):
    """The converge runs: list of ``(study, Case)``; FE references ``("fe-ref", Case)`` at every ``dt`` used.
    ``physics``: of the CMS runs (:class:`~ttb_env.studies.cases.Case`), "fast" or "exact"."""
    C = lambda **kw: Case(preset=preset, speed=speed, static=False, physics=physics, **kw)  # noqa: E731
    if quick:
        mr_s, mr_base = (4, 8, 16), dict(mb=4, dt=1e-3)
        mb_s, mb_base = (2, 4), dict(mr=16, dt=1e-3)
        dt_s, dt_base = (2e-3, 1e-3), dict(mb=4, mr=16)
        h_s, h_dt = (2.0, 1.0), 1e-3
    else:
        mr_s, mr_base = (8, 16, 32, 64, 128, 256), dict(mb=8, dt=1e-3)
        mb_s, mb_base = (1, 2, 4, 8, 16), dict(mr=128, dt=2.5e-4)
        dt_s, dt_base = (1e-3, 5e-4, 2.5e-4, 1.25e-4), dict(mb=8, mr=128)
        h_s, h_dt = (2.0, 1.0, 0.5, 0.25, 0.125), 1e-3
    plan = [("mr", C(mr=m, **mr_base)) for m in mr_s]
    plan += [("mb", C(mb=m, **mb_base)) for m in mb_s]
    plan += [("dt", C(dt=d, **dt_base)) for d in dt_s]
    plan += [("h", C(solver="fe", h=h, dt=h_dt)) for h in h_s]
    h_ref = min(h_s)
    dts = sorted({c.dt for _, c in plan})
    plan += [("fe-ref", C(solver="fe", h=h_ref, dt=d)) for d in dts if d != h_dt]
    return plan, h_ref


def converge(preset: str, speed: float, out, quick: bool = False, jobs: int = MAX_JOBS_DEFAULT,
             progress: bool = True, cache=None, physics: str = "fast") -> Path:
    """Run the convergence study; write table (CSV, Markdown) and plots; return the CSV path.
    ``physics``: of the CMS runs, "fast" (default) or "exact" (:func:`ttb_env.solver.passage.simulate`)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    plan, h_ref = converge_plan(preset, speed, quick, physics)
    R = run_cases([c for _, c in plan], jobs, progress, desc=f"converge {preset}", cache=cache)
    refs = {c.dt: R[c] for _, c in plan if c.solver == "fe" and c.h == h_ref}
    stem = f"conv_{preset}_v{speed:g}"
    header = (["study", "solver", "mb", "mr", "dt_s", "h_m"] + [q for q, _, _ in QUANTITIES]
              + [f"err_{s}" for _, _, s in QUANTITIES] + ["fe_ref_h_m", "fe_ref_dt_s", "wall_s", "total_s", "n_steps"])
    rows = []
    for study, c in plan:
        r, ref = R[c], refs[c.dt]
        errs = [r[q] / ref[q] - 1.0 for q, _, _ in QUANTITIES]
        rows.append([study, c.solver, c.mb if c.solver == "cms" else "", c.mr if c.solver == "cms" else "", c.dt,
                     c.h if c.solver == "fe" else ""] + [r[q] for q, _, _ in QUANTITIES] + errs
                    + [h_ref, c.dt, r["wall_s"], r["total_s"], r["n_steps"]])
    cpu = sum(r["total_s"] for r in R.values())
    notes = [f"ttb converge: {preset}, {speed:g} m/s, rail window (Eq. 6), {'quick' if quick else 'full'} grids, "
             f"{physics} CMS physics; "
             f"{len(R)} runs, {cpu:.0f} s of summed run time (one process each)",
             "peaks at bridge mid-span; body = first sprung mass / first car body at its centre; "
             "acc_bridge_max = while that body's centre is over the span",
             f"err_* = value / FE reference - 1, FE reference = finest h ({h_ref:g} m) at the same dt",
             "wall_s = time integration only; total_s = whole run (model build, integration, quasi-static response)"]
    write_csv(out / f"{stem}_table.csv", header, rows, notes)
    _converge_markdown(out / f"{stem}_table.md", plan, R, refs, notes)
    _converge_plots(out, stem, plan, R, refs, preset, speed)
    return out / f"{stem}_table.csv"


def _setting(study, c: Case) -> str:
    if c.solver == "fe":
        return f"FE h={c.h:g} m, dt={c.dt:g}" + (" (reference)" if study == "fe-ref" else "")
    return f"CMS mb={c.mb}, mr={c.mr}, dt={c.dt:g}"


def _converge_markdown(path: Path, plan, R, refs, notes) -> None:
    lines = [f"<!-- {n} -->" for n in notes]
    head = ["study", "setting"] + [lab for _, lab, _ in QUANTITIES] + ["integration [s]", "total [s]"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for study, c in plan:
        r, ref = R[c], refs[c.dt]
        cells = []
        for q, _, _ in QUANTITIES:
            v = r[q] / KN if q == "Mb_max" else r[q]
            e = 100 * (r[q] / ref[q] - 1)
            cells.append(f"{v:.5g} ({e:+.2f} %)")
        lines.append(f"| {study} | {_setting(study, c)} | " + " | ".join(cells)
                     + f" | {r['wall_s']:.2f} | {r['total_s']:.2f} |")
    lines.append("")
    lines.append("Percentages: error against the FE reference at the same time step.")
    path.write_text("\n".join(lines) + "\n")


def _logx(ax, x) -> None:
    """Log-2 x axis with a labelled tick at each value (no minor ticks)."""
    from matplotlib.ticker import NullLocator

    ax.set_xscale("log", base=2)
    ax.set_xticks(list(x))
    ax.set_xticklabels([f"{v:g}" for v in x])
    ax.xaxis.set_minor_locator(NullLocator())


def _converge_plots(out: Path, stem: str, plan, R, refs, preset: str, speed: float) -> None:
    plt = pyplot()
    studies = [("mr", "rail modes mr", "mr"), ("mb", "bridge modes mb", "mb"), ("dt", "time step dt [s]", "dt"),
               ("h", "FE element size h [m]", "h")]
    by = {s: [c for st, c in plan if st == s] for s, _, _ in studies}
    nq = len(QUANTITIES)
    fig, axes = plt.subplots(nq, len(studies), figsize=(13, 2.25 * nq + 0.6), constrained_layout=True,
                             sharey="row")
    for j, (s, xlabel, attr) in enumerate(studies):
        cs = by[s]
        x = [getattr(c, attr) for c in cs]
        base = cs[0]
        for i, (q, lab, _) in enumerate(QUANTITIES):
            ax = axes[i, j]
            sc = 1 / KN if q == "Mb_max" else 1.0
            ax.plot(x, [R[c][q] * sc for c in cs], "o-", ms=4, color="tab:blue" if s != "h" else "tab:green")
            refv = sorted({(c.dt, refs[c.dt][q]) for c in cs})
            for k, (d, v) in enumerate(refv):
                ax.axhline(v * sc, color="k", ls="--" if k == 0 else ":", lw=0.8,
                           label=f"FE ref (dt={d:g})" if i == 0 else None)
            _logx(ax, x)
            if q in ("ub_max", "Mb_max"):
                ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 4), useOffset=False)
            if i == nq - 1:
                ax.set_xlabel(xlabel)
            if j == 0:
                ax.set_ylabel(lab)
            if i == 0:
                fixed = (f"mb={base.mb}, dt={base.dt:g}" if s == "mr" else f"mr={base.mr}, dt={base.dt:g}" if s == "mb"
                         else f"mb={base.mb}, mr={base.mr}" if s == "dt" else f"FE, dt={base.dt:g}")
                ax.set_title(f"{xlabel.split(' [')[0]} ({fixed})")
                ax.legend(loc="best", fontsize=7)
            if q == "acc_max" or q == "acc_bridge_max" or q == "urel_max":
                ax.set_yscale("log")
    fig.suptitle(f"ttb converge — {preset}, {speed:g} m/s: peak outputs (dashed: converged FE answer)", fontsize=10)
    save_png(fig, out / f"{stem}_values.png")

    from matplotlib.ticker import FormatStrFormatter

    fig, axes = plt.subplots(2, len(studies), figsize=(13, 6.4), constrained_layout=True)
    markers = "os^vD"
    for j, (s, xlabel, attr) in enumerate(studies):
        cs = by[s]
        x = [getattr(c, attr) for c in cs]
        ax = axes[0, j]
        for (q, lab, _), m in zip(QUANTITIES, markers):
            e = [abs(R[c][q] / refs[c.dt][q] - 1) * 100 for c in cs]
            e = [v if v > 0 else np.nan for v in e]  # the reference itself (0 by definition) is left out
            ax.plot(x, e, m + "-", ms=4, lw=1, label=lab.split(" [")[0])
        _logx(ax, x)
        ax.set_yscale("log")
        ax.set_title(("FE h: error vs finest h" if s == "h" else f"CMS {xlabel.split(' [')[0]}: error vs FE") )
        if j == 0:
            ax.set_ylabel("|error| [%]")
            ax.legend(loc="lower left", fontsize=7)
        ax = axes[1, j]
        ax.plot(x, [R[c]["wall_s"] for c in cs], "o-", ms=4, label="time integration")
        ax.plot(x, [R[c]["total_s"] for c in cs], "s--", ms=4, label="whole run")
        _logx(ax, x)
        ax.set_yscale("log")
        ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))
        ax.yaxis.set_minor_formatter(FormatStrFormatter("%g"))
        ax.set_xlabel(xlabel)
        if j == 0:
            ax.set_ylabel("run time [s] (one process)")
            ax.legend(loc="upper left", fontsize=7)
    fig.suptitle(f"ttb converge — {preset}, {speed:g} m/s: error against the converged FE answer (same dt) "
                 f"and run times", fontsize=10)
    save_png(fig, out / f"{stem}_errors.png")
