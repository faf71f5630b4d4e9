"""``ttb reproduce``: Figs. 4–11 of Biondi, Muscolino & Sofi (2005), §5, as ``figN.png`` + ``figN.csv``.

Every figure is a list of :class:`~ttb_env.studies.cases.Case` runs (``figN_cases``) and a plot
of their results (``figN_make``); :func:`reproduce` runs the cases of all requested figures as
one shared parallel batch.  Windows and model variants: :mod:`ttb_env.studies`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..params import PRESETS
from .cases import KN, LAST_RUN, MAX_JOBS_DEFAULT, NOBRIDGE_FACTOR, NOTRACK_KF, NOTRACK_SCALE, Case, run_cases
from .output import pyplot, save_png, write_csv


def _settings_note(cfg) -> str:
    return f"CMS mb={cfg.mb}, mr={cfg.mr}, dt={cfg.dt:g} s"


def _merge_histories(series: dict, dt: float):
    """Union time grid of several histories ``name -> (tau, y)`` sampled on multiples of ``dt``; NaN-padded."""
    idx = {k: np.rint(np.asarray(tau) / dt).astype(np.int64) for k, (tau, _) in series.items()}
    grid = np.unique(np.concatenate(list(idx.values())))
    cols = {}
    for k, (_, y) in series.items():
        col = np.full(grid.size, np.nan)
        col[np.searchsorted(grid, idx[k])] = y
        cols[k] = col
    return grid * dt, cols


SPEEDS_FULL = np.arange(2.0, 240.0 + 1e-9, 2.0)
SPEEDS_QUICK = np.array([20.0, 56.0, 85.0, 120.0, 168.0, 200.0, 240.0])
KF_KN_FULL = np.array([5e3, 1e4, 2e4, 3e4, 5e4, 7.5e4, 1e5, 1.316e5, 1.5e5, 2e5, 2.5e5, 3e5, 3.5e5, 4e5,
                       4.5e5, 5e5])  # both rails [kN/m²]
KF_KN_QUICK = np.array([1e4, 1.316e5, 5e5])
KF_FIG9B_KN = (5.0e3, 1.0e4, 1.316e5)  # the paper's Fig. 9b legend [kN/m²], both rails
V_HIST = 20.0  # speed of the paper's time histories [m/s]


@dataclass(frozen=True)
class ReproduceConfig:
    mb: int = 8
    mr: int = 8
    dt: float = 1e-3
    quick: bool = False
    physics: str = "fast"  #: of every CMS run (:class:`~ttb_env.studies.cases.Case`): "fast" or "exact"

    @property
    def speeds(self):
        return SPEEDS_QUICK if self.quick else SPEEDS_FULL

    @property
    def kfs(self):
        return KF_KN_QUICK if self.quick else KF_KN_FULL

    def case(self, **kw) -> Case:
        kw.setdefault("mb", self.mb)
        kw.setdefault("mr", self.mr)
        kw.setdefault("dt", self.dt)
        kw.setdefault("physics", self.physics)
        return Case(**kw)


def _kf(kf_kn):
    """kN/m² -> N/m²; the preset's own value maps to ``None`` so that the runs are shared."""
    from ..params import TrackParams

    v = float(kf_kn) * KN
    return None if abs(v / TrackParams().kf - 1) < 1e-9 else v


# ---------------------------------------------------------------- Fig. 4


def fig4_cases(cfg):
    return [cfg.case(speed=v, window=w) for w in ("bridge", "rail") for v in cfg.speeds]


def fig4_make(cfg, R, out: Path):
    plt = pyplot()
    V = cfg.speeds
    get = lambda w, k: np.array([R[cfg.case(speed=v, window=w)][k] for v in V])  # noqa: E731
    du_b, dm_b, du_r, dm_r = get("bridge", "dmf_u"), get("bridge", "dmf_M"), get("rail", "dmf_u"), get("rail", "dmf_M")
    write_csv(out / "fig4.csv", ["speed_m_s", "dmf_u_bridge_window", "dmf_M_bridge_window", "dmf_u_rail_window",
                                  "dmf_M_rail_window", "ub_static_max_m", "Mb_static_max_Nm"],
               zip(V, du_b, dm_b, du_r, dm_r, get("bridge", "ub_static_max"), get("bridge", "Mb_static_max")),
               [f"Fig. 4: DMF (Eq. 33) of the bridge mid-span displacement and moment, sprung-mass train; "
                f"{_settings_note(cfg)}",
                "bridge window = Eq. (32) (the paper's choice for bridge responses); rail window = Eq. (6)"])
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    for ax, yb, yr, lab in ((axes[0], du_b, du_r, r"$D_{u_b}$"), (axes[1], dm_b, dm_r, r"$D_{M_b}$")):
        ax.plot(V, yb, "-", color="tab:blue", lw=1.4, label="bridge window, Eq. (32) (as the paper)")
        ax.plot(V, yr, "--", color="tab:orange", lw=1.1, label="rail window, Eq. (6)")
        i = int(np.argmax(yb))
        ax.annotate(f"{yb[i]:.2f} at {V[i]:.0f} m/s", (V[i], yb[i]), xytext=(8, -4), textcoords="offset points",
                    fontsize=8)
        ax.set_xlim(0, 240)
        ax.set_ylim(0, 7)
        ax.set_xlabel("v [m/s]")
        ax.set_ylabel(lab)
        ax.legend(loc="upper left")
    axes[0].set_title("(a) mid-span displacement")
    axes[1].set_title("(b) mid-span bending moment")
    fig.suptitle(f"Fig. 4 — dynamic magnification factors at bridge mid-span, sprung-mass train ({_settings_note(cfg)})",
                 fontsize=10)
    save_png(fig, out / "fig4.png")


# ---------------------------------------------------------------- Fig. 5


def fig5_cases(cfg):
    return [cfg.case(speed=v, variant=var) for var in ("coupled", "no-bridge") for v in cfg.speeds]


def fig5_make(cfg, R, out: Path):
    plt = pyplot()
    V = cfg.speeds
    get = lambda var, k: np.array([R[cfg.case(speed=v, variant=var)][k] for v in V])  # noqa: E731
    d_c, d_n = get("coupled", "dmf_ur"), get("no-bridge", "dmf_ur")
    write_csv(out / "fig5.csv", ["speed_m_s", "dmf_ur_bridge_considered", "dmf_ur_bridge_ignored",
                                  "ur_static_max_bridge_considered_m", "ur_static_max_bridge_ignored_m"],
               zip(V, d_c, d_n, get("coupled", "ur_static_max"), get("no-bridge", "ur_static_max")),
               [f"Fig. 5: DMF of the rail mid-span displacement, sprung-mass train, rail window; {_settings_note(cfg)}",
                f"bridge ignored = track on a rigid base (bridge E and mass x {NOBRIDGE_FACTOR:g}: same frequencies, "
                f"deflection / {NOBRIDGE_FACTOR:g})"])
    fig, ax = plt.subplots(figsize=(6.4, 4.0), constrained_layout=True)
    ax.plot(V, d_c, "-", color="tab:blue", lw=1.4, label="bridge considered")
    ax.plot(V, d_n, "--", color="tab:red", lw=1.4, label="bridge ignored (track on rigid base)")
    i = int(np.argmax(d_c))
    ax.annotate(f"{d_c[i]:.2f} at {V[i]:.0f} m/s", (V[i], d_c[i]), xytext=(8, -4), textcoords="offset points",
                fontsize=8)
    ax.set_xlim(0, 240)
    ax.set_xlabel("v [m/s]")
    ax.set_ylabel(r"$D_{u_r}$ (rail, mid-span)")
    ax.legend(loc="upper left")
    ax.set_title(f"Fig. 5 — rail mid-span DMF with and without the bridge\n(rail window; {_settings_note(cfg)})")
    save_png(fig, out / "fig5.png")


# ---------------------------------------------------------------- Fig. 6


def fig6_cases(cfg):
    return [cfg.case(speed=V_HIST, window="rail", history=True)]


def fig6_make(cfg, R, out: Path):
    plt = pyplot()
    r = R[fig6_cases(cfg)[0]]
    t0 = PRESETS["paper-sprung"]().track.l0 / V_HIST
    tau = r["t"] - t0
    write_csv(out / "fig6.csv", ["t_minus_t0_s", "ub_mid_m", "ur_mid_m", "Mb_mid_Nm"],
               zip(tau, r["ub"], r["ur"], r["Mb"]),
               [f"Fig. 6: mid-span time histories at {V_HIST:g} m/s, sprung-mass train, rail window (Eq. 6), "
                f"t0 = l0 / v = {t0:g} s; {_settings_note(cfg)}"])
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 6.0), constrained_layout=True, sharex=True)
    ax = axes[0]
    ax.plot(tau, r["ub"], "-", color="tab:blue", lw=1.3, label="bridge")
    ax.plot(tau, r["ur"], "--", color="tab:red", lw=1.1, label="rail")
    ax.set_ylabel("mid-span displacement [m]")
    ax.legend(loc="upper right")
    ax.set_title(f"(a) bridge and rail displacement (max {r['ub_max']:.3e} m and {r['ur_max']:.3e} m)")
    ax = axes[1]
    ax.plot(tau, r["Mb"] / KN, "-", color="tab:blue", lw=1.3)
    ax.set_ylabel(r"$M_b(l_b/2)$ [kN m]")
    ax.set_xlabel(r"$t - t_0$ [s]   ($t_0 = l_0 / v$ = %g s: first axle at the left support)" % t0)
    ax.set_title(f"(b) bridge bending moment (max {r['Mb_max'] / KN:.4g} kN m)")
    for a in axes:
        a.axvline(0, color="k", lw=0.7, ls=":")
        a.ticklabel_format(axis="y", style="sci", scilimits=(-3, 4))
    fig.suptitle(f"Fig. 6 — mid-span time histories, sprung-mass train, v = {V_HIST:g} m/s\n"
                 f"(rail window; {_settings_note(cfg)})", fontsize=10)
    save_png(fig, out / "fig6.png")


# ---------------------------------------------------------------- Figs. 7, 8, 9a (kf sweeps at 20 m/s)


def fig7_cases(cfg):
    return [cfg.case(speed=V_HIST, kf=_kf(k)) for k in cfg.kfs]


def fig7_make(cfg, R, out: Path):
    plt = pyplot()
    K = cfg.kfs
    y = np.array([R[cfg.case(speed=V_HIST, kf=_kf(k))]["urel_max"] for k in K])
    write_csv(out / "fig7.csv", ["kf_kN_m2_both_rails", "urel_max_m"], zip(K, y),
               [f"Fig. 7: max |u_r - u_b| at mid-span vs rail-bed stiffness, sprung-mass train, {V_HIST:g} m/s, "
                f"rail window; {_settings_note(cfg)}"])
    fig, ax = plt.subplots(figsize=(6.4, 4.0), constrained_layout=True)
    ax.semilogy(K, y, "o-", color="tab:blue", ms=4)
    ax.axvline(131.6e3, color="k", ls=":", lw=0.8)
    ax.text(131.6e3, ax.get_ylim()[1], " paper's kf", va="top", fontsize=8)
    ax.set_xlim(0, 5.2e5)
    ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
    ax.set_xlabel(r"$k_f$ [kN/m$^2$] (both rails)")
    ax.set_ylabel(r"$\tilde u_{r,MAX}$ = max $|u_r - u_b|$ at mid-span [m]")
    ax.set_title(f"Fig. 7 — max relative rail displacement at mid-span, v = {V_HIST:g} m/s\n"
                 f"(rail window; {_settings_note(cfg)})")
    save_png(fig, out / "fig7.png")


def fig8_cases(cfg):
    return [cfg.case(speed=V_HIST, kf=_kf(k), window=w) for w in ("bridge", "rail") for k in cfg.kfs]


def fig8_make(cfg, R, out: Path):
    plt = pyplot()
    K = cfg.kfs
    get = lambda w, k: np.array([R[cfg.case(speed=V_HIST, kf=_kf(x), window=w)][k] for x in K])  # noqa: E731
    ub_b, Mb_b, ub_r, Mb_r = get("bridge", "ub_max"), get("bridge", "Mb_max"), get("rail", "ub_max"), get("rail", "Mb_max")
    write_csv(out / "fig8.csv", ["kf_kN_m2_both_rails", "ub_max_bridge_window_m", "Mb_max_bridge_window_Nm",
                                  "ub_max_rail_window_m", "Mb_max_rail_window_Nm", "ub_static_max_m",
                                  "Mb_static_max_Nm"],
               zip(K, ub_b, Mb_b, ub_r, Mb_r, get("rail", "ub_static_max"), get("rail", "Mb_static_max")),
               [f"Fig. 8: max bridge mid-span displacement and moment vs kf, sprung-mass train, {V_HIST:g} m/s; "
                f"{_settings_note(cfg)}",
                "bridge window = Eq. (32) (the paper's choice for bridge responses); rail window = Eq. (6)"])
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    for ax, yb, yr, lab, sc in ((axes[0], ub_b, ub_r, r"$u_{b,MAX}$ [m]", 1.0),
                                (axes[1], Mb_b, Mb_r, r"$M_{b,MAX}$ [kN m]", 1 / KN)):
        ax.plot(K, yb * sc, "o-", color="tab:blue", ms=4, label="bridge window, Eq. (32) (as the paper)")
        ax.plot(K, yr * sc, "s--", color="tab:orange", ms=3.5, label="rail window, Eq. (6)")
        ax.set_xlim(0, 5.2e5)
        ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
        ax.set_xlabel(r"$k_f$ [kN/m$^2$] (both rails)")
        ax.set_ylabel(lab)
        ax.legend(loc="best")
    axes[0].ticklabel_format(axis="y", style="sci", scilimits=(0, 0))
    axes[0].set_title("(a) max mid-span displacement")
    axes[1].set_title("(b) max mid-span bending moment")
    fig.suptitle(f"Fig. 8 — bridge peaks vs rail-bed stiffness, sprung-mass train, v = {V_HIST:g} m/s "
                 f"({_settings_note(cfg)})", fontsize=10)
    save_png(fig, out / "fig8.png")


# ---------------------------------------------------------------- Fig. 9


def _fig9b_series(cfg):
    s = [(f"kf = {k:,.0f} kN/m²", k, dict(kf=_kf(k))) for k in KF_FIG9B_KN]
    return s + [("track structure ignored", float("nan"), dict(variant="no-track"))]


def fig9_cases(cfg):
    a = [cfg.case(speed=V_HIST, kf=_kf(k)) for k in cfg.kfs]
    b = [cfg.case(speed=v, **kw) for _, _, kw in _fig9b_series(cfg) for v in cfg.speeds]
    return a + b


def fig9_make(cfg, R, out: Path):
    plt = pyplot()
    K, V = cfg.kfs, cfg.speeds
    ra = [R[cfg.case(speed=V_HIST, kf=_kf(k))] for k in K]
    rows = [("a", k, V_HIST, "coupled", r["acc_max"], r["acc_bridge_max"]) for k, r in zip(K, ra)]
    fig, axes = plt.subplots(1, 2, figsize=(10.5, 4.0), constrained_layout=True)
    ax = axes[0]
    ax.plot(K, [r["acc_max"] for r in ra], "o-", color="tab:blue", ms=4, label="whole passage (as the paper)")
    ax.plot(K, [r["acc_bridge_max"] for r in ra], "s--", color="tab:green", ms=3.5,
            label="while the mass is over the span")
    ax.set_xlim(0, 5.2e5)
    ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
    ax.set_xlabel(r"$k_f$ [kN/m$^2$] (both rails)")
    ax.set_ylabel(r"$\ddot v_{1,MAX}$ [m/s$^2$]")
    ax.set_yscale("log")
    ax.legend(loc="best")
    ax.set_title(f"(a) vs rail-bed stiffness, v = {V_HIST:g} m/s")
    ax = axes[1]
    colors = ["tab:red", "tab:orange", "tab:blue", "k"]
    for (name, kf_kn, kw), col in zip(_fig9b_series(cfg), colors):
        rb = [R[cfg.case(speed=v, **kw)] for v in V]
        ax.plot(V, [r["acc_max"] for r in rb], "-", color=col, lw=1.3, label=name)
        ax.plot(V, [r["acc_bridge_max"] for r in rb], "--", color=col, lw=0.9)
        rows += [("b", kf_kn, v, "track ignored" if np.isnan(kf_kn) else "coupled", r["acc_max"],
                  r["acc_bridge_max"]) for v, r in zip(V, rb)]
    ax.set_xlim(0, 240)
    ax.set_xlabel("v [m/s]")
    ax.set_ylabel(r"$\ddot v_{1,MAX}$ [m/s$^2$]")
    ax.plot([], [], "-", color="0.4", lw=1.3, label="(solid: whole passage, as the paper)")
    ax.plot([], [], "--", color="0.4", lw=0.9, label="(dashed: while the mass is over the span)")
    ax.legend(loc="upper left", ncol=2, fontsize=7.5)
    ax.set_ylim(0, None)
    ax.set_ylim(0, ax.get_ylim()[1] * 1.25)
    ax.set_title("(b) vs train speed")
    write_csv(out / "fig9.csv", ["panel", "kf_kN_m2_both_rails", "speed_m_s", "model", "acc_max_m_s2",
                                  "acc_over_span_max_m_s2"], rows,
               [f"Fig. 9: max acceleration of the first sprung mass, rail window; {_settings_note(cfg)}",
                "acc_max = whole passage (from the entry at x = -l0); acc_over_span_max = while the mass is over the span",
                f"track ignored = rail EI and mass x {NOTRACK_SCALE:g}, kf = {NOTRACK_KF:g} N/m2 (mass on the bare deck)"])
    fig.suptitle(f"Fig. 9 — max acceleration of the first sprung mass (rail window; {_settings_note(cfg)})",
                 fontsize=10)
    save_png(fig, out / "fig9.png")


# ---------------------------------------------------------------- Figs. 10, 11 (two train models)

MODELS = (("paper-sprung", "train model of Fig. 3b (sprung masses)"), ("paper-car", "train model of Fig. 3c (2-DOF cars)"))


def fig10_cases(cfg):
    return [cfg.case(preset=p, speed=V_HIST, window=w, history=True) for p, _ in MODELS for w in ("bridge", "rail")]


def fig10_make(cfg, R, out: Path):
    plt = pyplot()
    t0 = PRESETS["paper-sprung"]().track.l0 / V_HIST
    series, peaks = {}, {}
    for p, _ in MODELS:
        for w in ("bridge", "rail"):
            r = R[cfg.case(preset=p, speed=V_HIST, window=w, history=True)]
            series[f"ub_mid_m_{p}_{w}_window"] = (r["t"] - t0, r["ub"])
            peaks[p, w] = r["ub_max"]
    tau, cols = _merge_histories(series, cfg.dt)
    write_csv(out / "fig10.csv", ["t_minus_t0_s"] + list(cols), zip(tau, *cols.values()),
               [f"Fig. 10: bridge mid-span displacement, two train models, {V_HIST:g} m/s, t0 = {t0:g} s; "
                f"{_settings_note(cfg)}", "bridge window = Eq. (32) (the paper's, starts at t0); rail window = Eq. (6)"])
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(7.5, 5.6), constrained_layout=True, sharex=True,
                                  gridspec_kw={"height_ratios": [1.0, 0.55]})
    for (p, lab), col, ls, lw in zip(MODELS, ("tab:blue", "tab:red"), ("-", "--"), (2.2, 1.2)):
        ax.plot(tau, cols[f"ub_mid_m_{p}_bridge_window"], ls, color=col, lw=lw,
                label=f"{lab}, max {peaks[p, 'bridge']:.4e} m")
        ax.plot(tau, cols[f"ub_mid_m_{p}_rail_window"], ":", color=col, lw=0.9,
                label=f"  same, rail window Eq. (6), max {peaks[p, 'rail']:.4e} m")
    ax.axvline(0, color="k", lw=0.7, ls=":")
    ax.set_xlim(-0.5, None)
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + 0.45 * (hi - lo))  # room for the legend
    ax.ticklabel_format(axis="y", style="sci", scilimits=(0, 0))
    ax.set_ylabel(r"$u_b(l_b/2, t - t_0)$ [m]")
    ax.legend(loc="upper right")
    ax.set_title("(a) bridge mid-span displacement (solid/dashed: bridge window Eq. (32), as the paper)")
    c = cols
    ax2.plot(tau, c["ub_mid_m_paper-car_bridge_window"] - c["ub_mid_m_paper-sprung_bridge_window"], "-",
             color="tab:purple", lw=1.0, label="Fig. 3c − Fig. 3b model (bridge window)")
    ax2.plot(tau, c["ub_mid_m_paper-sprung_bridge_window"] - c["ub_mid_m_paper-sprung_rail_window"], "-",
             color="tab:green", lw=1.0, label="bridge − rail window (Fig. 3b model)")
    ax2.axvline(0, color="k", lw=0.7, ls=":")
    ax2.ticklabel_format(axis="y", style="sci", scilimits=(0, 0))
    ax2.set_ylabel("difference [m]")
    ax2.set_xlabel(r"$t - t_0$ [s]")
    lo, hi = ax2.get_ylim()
    ax2.set_ylim(lo, hi + 0.5 * (hi - lo))
    ax2.legend(loc="upper center", ncol=2)
    ax2.set_title("(b) differences")
    fig.suptitle(f"Fig. 10 — bridge mid-span displacement for two train models, v = {V_HIST:g} m/s "
                 f"({_settings_note(cfg)})", fontsize=10)
    save_png(fig, out / "fig10.png")


def fig11_cases(cfg):
    return [cfg.case(preset=p, speed=V_HIST, window="rail", history=True) for p, _ in MODELS]


def fig11_make(cfg, R, out: Path):
    plt = pyplot()
    t0 = PRESETS["paper-sprung"]().track.l0 / V_HIST
    series, res = {}, {}
    for p, _ in MODELS:
        r = res[p] = R[cfg.case(preset=p, speed=V_HIST, window="rail", history=True)]
        series[f"disp_m_{p}"] = (r["t"] - t0, r["body_disp"])
        series[f"acc_m_s2_{p}"] = (r["t"] - t0, r["body_acc"])
    tau, cols = _merge_histories(series, cfg.dt)
    write_csv(out / "fig11.csv", ["t_minus_t0_s"] + list(cols), zip(tau, *cols.values()),
               [f"Fig. 11: first vehicle (first sprung mass / first car body at its centre), displacement from "
                f"static equilibrium on rigid support and acceleration, {V_HIST:g} m/s, rail window, t0 = {t0:g} s; "
                f"{_settings_note(cfg)}"])
    fig, axes = plt.subplots(2, 1, figsize=(7.5, 6.2), constrained_layout=True, sharex=True)
    for (p, lab), col, ls in zip(MODELS, ("tab:blue", "tab:red"), ("-", "--")):
        r = res[p]
        axes[0].plot(tau, cols[f"disp_m_{p}"], ls, color=col, lw=1.2, label=f"{lab}, max {r['disp_max']:.3e} m")
        axes[1].plot(tau, cols[f"acc_m_s2_{p}"], ls, color=col, lw=1.0,
                     label=f"{lab}, max {r['acc_max']:.3g} (over span {r['acc_bridge_max']:.3g}) m/s²")
    axes[0].set_ylabel(r"$v_1(t - t_0)$ [m]")
    axes[1].set_ylabel(r"$\ddot v_1(t - t_0)$ [m/s$^2$]")
    axes[0].ticklabel_format(axis="y", style="sci", scilimits=(0, 0))
    axes[1].set_xlabel(r"$t - t_0$ [s]   (t − t0 = −%g s: the train enters the modelled rail at x = −l0; "
                       r"0: first axle at the left support)" % t0)
    axes[1].set_xlim(tau[0], 5.0)
    for ax in axes:
        ax.axvline(0, color="k", lw=0.7, ls=":")
        ax.axvspan(0, 2.5, color="0.9", zorder=-1)
        lo, hi = ax.get_ylim()
        ax.set_ylim(lo, hi + 0.35 * (hi - lo))  # room for the legend
        ax.legend(loc="upper left", fontsize=7.5)
    axes[0].set_title("(a) vertical displacement from static equilibrium (shaded: the paper's plotted range 0–2.5 s)")
    axes[1].set_title("(b) vertical acceleration")
    fig.suptitle(f"Fig. 11 — first vehicle, two train models, v = {V_HIST:g} m/s (rail window; {_settings_note(cfg)})",
                 fontsize=10)
    save_png(fig, out / "fig11.png")


FIGURES = {4: (fig4_cases, fig4_make), 5: (fig5_cases, fig5_make), 6: (fig6_cases, fig6_make),
           7: (fig7_cases, fig7_make), 8: (fig8_cases, fig8_make), 9: (fig9_cases, fig9_make),
           10: (fig10_cases, fig10_make), 11: (fig11_cases, fig11_make)}


def reproduce(figures, out, cfg: ReproduceConfig = ReproduceConfig(), jobs: int = MAX_JOBS_DEFAULT,
              progress: bool = True, cache=None) -> dict:
    """Make the given figures in ``out``; one shared parallel batch of runs.  Returns ``{N: seconds}`` and totals."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    cases = [c for n in figures for c in FIGURES[n][0](cfg)]
    R = run_cases(cases, jobs, progress, desc=f"reproduce {','.join(map(str, figures))}", cache=cache)
    t_runs = time.perf_counter() - t0
    for n in figures:
        FIGURES[n][1](cfg, R, out)
    cpu = sum(r["total_s"] for r in R.values())
    return {"runs": len(R), "cached": LAST_RUN["cached"], "wall_s": time.perf_counter() - t0, "runs_wall_s": t_runs,
            "runs_cpu_s": cpu}
