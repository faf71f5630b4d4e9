"""Convergence study and reproduction of the paper's Figs. 4–11: ``ttb converge`` and ``ttb reproduce``.

``ttb converge --preset paper-sprung --speed 20 --out DIR``
    Peak mid-span bridge displacement and moment, peak relative rail displacement and
    peak first car-body acceleration against the rail modes ``mr``, the bridge modes
    ``mb`` and the time step ``dt`` of the substructure (CMS) solver and the element
    size ``h`` of the finite-element (FE) solver; the error of every run against the
    converged FE answer (finest ``h``, same ``dt``) and the run times.  Writes
    ``conv_<preset>_v<speed>_table.csv`` / ``.md`` and ``..._values.png`` /
    ``..._errors.png``.

``ttb reproduce --figure N [N ...] | --all --out DIR``
    Figures 4–11 of Biondi, Muscolino & Sofi (2005), §5: ``figN.png`` and the
    ``figN.csv`` behind it.  Default ``mb = mr = 8`` (the paper's); ``--converged``
    uses ``mr = 128`` (converged rail and vehicle outputs, see ``ttb converge``).

Model variants used by the figures (all other data as the paper's §5):

* ``coupled``: the paper's train–track–bridge model.
* ``no-bridge`` (Fig. 5, "bridge ignored"): the track on a rigid base.  The bridge's
  ``E_b`` and ``rho_b A_b`` are both multiplied by ``NOBRIDGE_FACTOR`` = 1e6: its
  natural frequencies (hence the time-step rule) are unchanged while its deflection
  drops by 1e6, so the rail bed rests on a rigid deck and the rail is a finite beam on
  a uniform viscoelastic foundation over its whole length (changing the factor to
  1e4 or 1e8 changes the rail DMF by < 1e-5).
* ``no-track`` (Fig. 9b, "track structure ignored"): the vehicles run on the bare
  bridge deck.  The rail is reduced to a vanishing layer rigidly tied to the deck:
  ``E_r I_r`` and ``rho_r A_r`` times ``NOTRACK_SCALE`` = 1e-4 and ``kf`` =
  ``NOTRACK_KF`` = 1e11 N/m² (relative rail displacement ~3e-7 m).  Scaling the rail
  down as well is needed: a full-stiffness rail rigidly glued to deck and ground would
  act as a rotational restraint at the bridge supports (the bridge peaks then drift
  by ~1 % between kf = 1e10 and 1e13).  Measured: the outputs change by < 0.02 %
  between (1e-3, 1e10), (1e-4, 1e11) and (1e-6, 1e12).

Windows: the rail window (Eq. 6) everywhere except where the paper's quantity is a
bridge response — Figs. 4, 8 and 10 use the bridge window (Eq. 32, start at
``t0 = l0 / v``, axles load only while on ``[0, lb]``), as the paper does; those
figures also show the rail-window result (dashed) for comparison.  Vehicle, rail and
mixed outputs (Figs. 5, 6, 7, 9, 11) always use the rail window.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import os
import sys
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from .params import PRESETS, Scenario

KN = 1e3
NOBRIDGE_FACTOR = 1e6
NOTRACK_SCALE = 1e-4
NOTRACK_KF = 1e11
VARIANTS = ("coupled", "no-bridge", "no-track")
MAX_PNG_BYTES = 300_000
DPI = 110
MAX_JOBS_DEFAULT = 2
STATIC_SPACING = 0.02  #: train-position spacing of the quasi-static response [m] (peak error ~1e-4 for mr = 128)

# ============================================================================ one run


@dataclass(frozen=True)
class Case:
    """One passage to simulate (hashable: equal cases are run once and shared between figures).

    ``kf`` [N/m², both rails] ``None`` = the preset's; ``solver`` ``"cms"`` or ``"fe"``
    (``h`` is used by FE only, ``mb``/``mr`` by CMS only); ``history`` keeps the time
    histories of the mid-span and first-body outputs; ``static`` also computes the
    quasi-static response (for the DMFs, Eq. 33; costly for large ``mr``).
    """

    preset: str = "paper-sprung"
    speed: float = 20.0
    kf: float | None = None
    variant: str = "coupled"
    window: str = "rail"
    mb: int = 8
    mr: int = 8
    dt: float = 1e-3
    solver: str = "cms"
    h: float = 0.25
    history: bool = False
    static: bool = True

    def __post_init__(self):
        if self.preset not in PRESETS:
            raise ValueError(f"Case.preset = {self.preset!r} is invalid: valid range is one of {sorted(PRESETS)}")
        if self.variant not in VARIANTS:
            raise ValueError(f"Case.variant = {self.variant!r} is invalid: valid range is one of {list(VARIANTS)}")
        if self.solver not in ("cms", "fe"):
            raise ValueError(f"Case.solver = {self.solver!r} is invalid: valid range is 'cms' or 'fe'")
        if self.solver == "fe":  # mode counts mean nothing to FE: normalise so equal FE runs share a key
            object.__setattr__(self, "mb", 1)  # (mb = 1 also keeps the scenario's dt rule out of the way)
            object.__setattr__(self, "mr", 1)
        object.__setattr__(self, "speed", float(self.speed))
        object.__setattr__(self, "dt", float(self.dt))
        if self.kf is not None:
            object.__setattr__(self, "kf", float(self.kf))

    def scenario(self) -> Scenario:
        sc = PRESETS[self.preset](mb=self.mb, mr=self.mr, dt=self.dt, window=self.window)
        bridge, track = sc.bridge, sc.track
        if self.kf is not None:
            track = dataclasses.replace(track, kf=self.kf)
        if self.variant == "no-bridge":
            bridge = dataclasses.replace(bridge, E=bridge.E * NOBRIDGE_FACTOR, mass=bridge.mass * NOBRIDGE_FACTOR)
        elif self.variant == "no-track":
            track = dataclasses.replace(track, EI=track.EI * NOTRACK_SCALE, mass=track.mass * NOTRACK_SCALE,
                                        kf=NOTRACK_KF)
        return sc.replace(bridge=bridge, track=track, speed=self.speed)

    @property
    def cost(self) -> float:
        """Rough relative run time (for load balancing)."""
        sc = self.scenario()
        lb, l0 = sc.bridge.lb, sc.track.l0
        length = (lb if self.window == "bridge" else lb + 2 * l0) + sc.train.length
        steps = length / max(self.speed, 1e-3) / self.dt
        nB = self.mb + self.mr
        static = self.static * min(1.0, self.speed * self.dt / STATIC_SPACING)  # fraction of steps solved
        per = (1.0 + nB / 20.0 + (static * (nB / 30.0) ** 2) if self.solver == "cms"
               else 2.0 * 0.25 / self.h * (1.0 + static))
        return steps * per


@lru_cache(maxsize=8)
def _track_model(bridge, track, mb, mr, n_quad):
    from .physics.track import TrackBridgeModel

    return TrackBridgeModel(bridge, track, mb, mr, n_quad)


def run_case(case: Case) -> dict:
    """Simulate one case; return its peak outputs (and time histories if ``case.history``).

    Keys: ``ub_max``, ``Mb_max``, ``ur_max`` (mid-span bridge and rail displacement [m],
    moment [N m]), their static counterparts ``*_static_max`` and the DMFs ``dmf_u``,
    ``dmf_M``, ``dmf_ur`` (Eq. 33); ``urel_max`` (max |u_r − u_b| at mid-span [m]);
    ``acc_max`` (max |acceleration| of the first body of the first vehicle — the first
    sprung mass, or the first car body at its centre — over the whole run [m/s²]) and
    ``acc_bridge_max`` (the same while that body's centre is over the span);
    ``disp_max`` (max |displacement of that body from its static equilibrium on rigid
    support| [m]); ``wall_s`` (integration), ``total_s`` (whole call), ``n_steps``.
    """
    from .solver.cms import simulate
    from .solver.fem import simulate_fe

    from .solver.cms import static_response

    t0 = time.perf_counter()
    sc = case.scenario()
    if case.solver == "fe":
        res = simulate_fe(sc, h=case.h, static=False)
    else:
        tm = _track_model(sc.bridge, sc.track, sc.solver.mb, sc.solver.mr, sc.solver.n_quad)
        res = simulate(sc, track_model=tm, static=False)
    s = res.solver
    lb = sc.bridge.lb
    xm = 0.5 * lb
    if case.static:
        # quasi-static response (Eq. 33) at train positions STATIC_SPACING apart (not every time step)
        stride = max(1, int(STATIC_SPACING / max(case.speed * case.dt, 1e-12)))
        ts = res.t[np.unique(np.r_[np.arange(0, res.t.size, stride), res.t.size - 1])]
        qs = s.static_states(ts) if case.solver == "fe" else static_response(s, ts)
        sres = type(res)(s, ts, qs, qs, qs, qs, 0.0)
    total = time.perf_counter() - t0
    ub, Mb, ur = res.bridge_displacement(xm), res.bridge_moment(xm), res.rail_displacement(xm)
    urel = res.rail_relative_displacement(xm)
    acc = res.body_acceleration(0, 0)
    row = s.vehicle.body_point_row(0, 0.0)
    disp = res.body_displacement(0, 0) - row @ s.vehicle.v_static
    xc = s.axle_positions(res.t)[:, 0] - s.vehicle.bodies[0][2]
    on = (xc >= 0.0) & (xc <= lb)

    def mx(a):
        return float(np.abs(a).max())

    nan = float("nan")
    out = {
        "ub_max": mx(ub), "Mb_max": mx(Mb), "ur_max": mx(ur), "urel_max": mx(urel),
        "ub_static_max": mx(sres.bridge_displacement(xm, True)) if case.static else nan,
        "Mb_static_max": mx(sres.bridge_moment(xm, True)) if case.static else nan,
        "ur_static_max": mx(sres.rail_displacement(xm, True)) if case.static else nan,
        "acc_max": mx(acc), "acc_bridge_max": mx(acc[on]) if on.any() else nan, "disp_max": mx(disp),
        "wall_s": float(res.wall_time_s), "total_s": float(total), "n_steps": len(res.t) - 1,
        "t_start": float(s.t_start),
    }
    out["dmf_u"] = out["ub_max"] / out["ub_static_max"]
    out["dmf_M"] = out["Mb_max"] / out["Mb_static_max"]
    out["dmf_ur"] = out["ur_max"] / out["ur_static_max"]
    if case.history:
        out.update(t=res.t.copy(), ub=ub, Mb=Mb, ur=ur, urel=urel, body_acc=acc, body_disp=disp)
    return out


LAST_RUN = {"cases": 0, "cached": 0}  #: counts of the latest :func:`run_cases` call (distinct cases, reused from cache)


def run_cases(cases, jobs: int = MAX_JOBS_DEFAULT, progress: bool = True, desc: str = "runs",
              cache=None) -> dict:
    """Run the distinct ``cases`` on ``jobs`` processes (joblib) with a progress bar; ``{case: result}``.

    The costliest cases are submitted first (load balancing).  The worker processes
    inherit ``OPENBLAS_NUM_THREADS=1`` (set here unless already set) so that the BLAS
    of each process stays on one core.  ``cache``: a pickle file of earlier results;
    cases found there are not run again, new results are added to it.
    """
    import pickle

    from tqdm import tqdm

    uniq = list(dict.fromkeys(cases))
    known = {}
    if cache is not None and Path(cache).exists():
        with open(cache, "rb") as fh:
            known = pickle.load(fh)
    done = {c: known[c] for c in uniq if c in known}
    order = sorted((c for c in uniq if c not in done), key=lambda c: -c.cost)
    LAST_RUN.update(cases=len(uniq), cached=len(done))
    if not order:
        return done
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    jobs = max(1, min(int(jobs), len(order)))
    if jobs == 1:
        gen = (run_case(c) for c in order)
    else:
        from joblib import Parallel, delayed

        gen = Parallel(n_jobs=jobs, return_as="generator")(delayed(run_case)(c) for c in order)
    res = []
    with tqdm(gen, total=len(order), desc=desc, unit="run", disable=not progress, file=sys.stderr,
              dynamic_ncols=True) as bar:
        for r in bar:
            res.append(r)
    done.update(zip(order, res))
    if cache is not None:
        known.update(done)
        tmp = Path(str(cache) + ".tmp")
        with open(tmp, "wb") as fh:
            pickle.dump(known, fh)
        os.replace(tmp, cache)
    return done


# ============================================================================ output helpers


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 9, "axes.grid": True, "grid.alpha": 0.3, "legend.fontsize": 8,
                         "axes.titlesize": 9.5})
    return plt


def _savefig(fig, path: Path) -> None:
    """Save a PNG, lowering the resolution until it is below ``MAX_PNG_BYTES``."""
    plt = _plt()
    dpi = DPI
    while True:
        fig.savefig(path, dpi=dpi)
        if path.stat().st_size <= MAX_PNG_BYTES or dpi <= 50:
            break
        dpi = int(dpi * 0.8)
    plt.close(fig)


def _write_csv(path: Path, header, rows, comments=()) -> None:
    """CSV with ``# comment`` lines first; floats written with 8 significant digits."""
    with open(path, "w", newline="") as fh:
        for c in comments:
            fh.write(f"# {c}\n")
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow([f"{v:.8g}" if isinstance(v, (float, np.floating)) else v for v in r])


def read_csv(path) -> tuple[list, list]:
    """Read a CSV written here: ``(header, rows)`` with ``#`` lines skipped, numbers as floats."""
    with open(path) as fh:
        lines = [ln for ln in fh if not ln.startswith("#")]
    rd = list(csv.reader(lines))
    header, body = rd[0], rd[1:]

    def conv(x):
        try:
            return float(x)
        except ValueError:
            return x

    return header, [[conv(x) for x in r] for r in body]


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


# ============================================================================ ttb reproduce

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
        return Case(**kw)


def _kf(kf_kn):
    """kN/m² -> N/m²; the preset's own value maps to ``None`` so that the runs are shared."""
    from .params import TrackParams

    v = float(kf_kn) * KN
    return None if abs(v / TrackParams().kf - 1) < 1e-9 else v


# ---------------------------------------------------------------- Fig. 4


def fig4_cases(cfg):
    return [cfg.case(speed=v, window=w) for w in ("bridge", "rail") for v in cfg.speeds]


def fig4_make(cfg, R, out: Path):
    plt = _plt()
    V = cfg.speeds
    get = lambda w, k: np.array([R[cfg.case(speed=v, window=w)][k] for v in V])  # noqa: E731
    du_b, dm_b, du_r, dm_r = get("bridge", "dmf_u"), get("bridge", "dmf_M"), get("rail", "dmf_u"), get("rail", "dmf_M")
    _write_csv(out / "fig4.csv", ["speed_m_s", "dmf_u_bridge_window", "dmf_M_bridge_window", "dmf_u_rail_window",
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
    _savefig(fig, out / "fig4.png")


# ---------------------------------------------------------------- Fig. 5


def fig5_cases(cfg):
    return [cfg.case(speed=v, variant=var) for var in ("coupled", "no-bridge") for v in cfg.speeds]


def fig5_make(cfg, R, out: Path):
    plt = _plt()
    V = cfg.speeds
    get = lambda var, k: np.array([R[cfg.case(speed=v, variant=var)][k] for v in V])  # noqa: E731
    d_c, d_n = get("coupled", "dmf_ur"), get("no-bridge", "dmf_ur")
    _write_csv(out / "fig5.csv", ["speed_m_s", "dmf_ur_bridge_considered", "dmf_ur_bridge_ignored",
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
    _savefig(fig, out / "fig5.png")


# ---------------------------------------------------------------- Fig. 6


def fig6_cases(cfg):
    return [cfg.case(speed=V_HIST, window="rail", history=True)]


def fig6_make(cfg, R, out: Path):
    plt = _plt()
    r = R[fig6_cases(cfg)[0]]
    t0 = PRESETS["paper-sprung"]().track.l0 / V_HIST
    tau = r["t"] - t0
    _write_csv(out / "fig6.csv", ["t_minus_t0_s", "ub_mid_m", "ur_mid_m", "Mb_mid_Nm"],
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
    _savefig(fig, out / "fig6.png")


# ---------------------------------------------------------------- Figs. 7, 8, 9a (kf sweeps at 20 m/s)


def fig7_cases(cfg):
    return [cfg.case(speed=V_HIST, kf=_kf(k)) for k in cfg.kfs]


def fig7_make(cfg, R, out: Path):
    plt = _plt()
    K = cfg.kfs
    y = np.array([R[cfg.case(speed=V_HIST, kf=_kf(k))]["urel_max"] for k in K])
    _write_csv(out / "fig7.csv", ["kf_kN_m2_both_rails", "urel_max_m"], zip(K, y),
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
    _savefig(fig, out / "fig7.png")


def fig8_cases(cfg):
    return [cfg.case(speed=V_HIST, kf=_kf(k), window=w) for w in ("bridge", "rail") for k in cfg.kfs]


def fig8_make(cfg, R, out: Path):
    plt = _plt()
    K = cfg.kfs
    get = lambda w, k: np.array([R[cfg.case(speed=V_HIST, kf=_kf(x), window=w)][k] for x in K])  # noqa: E731
    ub_b, Mb_b, ub_r, Mb_r = get("bridge", "ub_max"), get("bridge", "Mb_max"), get("rail", "ub_max"), get("rail", "Mb_max")
    _write_csv(out / "fig8.csv", ["kf_kN_m2_both_rails", "ub_max_bridge_window_m", "Mb_max_bridge_window_Nm",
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
    _savefig(fig, out / "fig8.png")


# ---------------------------------------------------------------- Fig. 9


def _fig9b_series(cfg):
    s = [(f"kf = {k:,.0f} kN/m²", k, dict(kf=_kf(k))) for k in KF_FIG9B_KN]
    return s + [("track structure ignored", float("nan"), dict(variant="no-track"))]


def fig9_cases(cfg):
    a = [cfg.case(speed=V_HIST, kf=_kf(k)) for k in cfg.kfs]
    b = [cfg.case(speed=v, **kw) for _, _, kw in _fig9b_series(cfg) for v in cfg.speeds]
    return a + b


def fig9_make(cfg, R, out: Path):
    plt = _plt()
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
    _write_csv(out / "fig9.csv", ["panel", "kf_kN_m2_both_rails", "speed_m_s", "model", "acc_max_m_s2",
                                  "acc_over_span_max_m_s2"], rows,
               [f"Fig. 9: max acceleration of the first sprung mass, rail window; {_settings_note(cfg)}",
                "acc_max = whole passage (from the entry at x = -l0); acc_over_span_max = while the mass is over the span",
                f"track ignored = rail EI and mass x {NOTRACK_SCALE:g}, kf = {NOTRACK_KF:g} N/m2 (mass on the bare deck)"])
    fig.suptitle(f"Fig. 9 — max acceleration of the first sprung mass (rail window; {_settings_note(cfg)})",
                 fontsize=10)
    _savefig(fig, out / "fig9.png")


# ---------------------------------------------------------------- Figs. 10, 11 (two train models)

MODELS = (("paper-sprung", "train model of Fig. 3b (sprung masses)"), ("paper-car", "train model of Fig. 3c (2-DOF cars)"))


def fig10_cases(cfg):
    return [cfg.case(preset=p, speed=V_HIST, window=w, history=True) for p, _ in MODELS for w in ("bridge", "rail")]


def fig10_make(cfg, R, out: Path):
    plt = _plt()
    t0 = PRESETS["paper-sprung"]().track.l0 / V_HIST
    series, peaks = {}, {}
    for p, _ in MODELS:
        for w in ("bridge", "rail"):
            r = R[cfg.case(preset=p, speed=V_HIST, window=w, history=True)]
            series[f"ub_mid_m_{p}_{w}_window"] = (r["t"] - t0, r["ub"])
            peaks[p, w] = r["ub_max"]
    tau, cols = _merge_histories(series, cfg.dt)
    _write_csv(out / "fig10.csv", ["t_minus_t0_s"] + list(cols), zip(tau, *cols.values()),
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
    _savefig(fig, out / "fig10.png")


def fig11_cases(cfg):
    return [cfg.case(preset=p, speed=V_HIST, window="rail", history=True) for p, _ in MODELS]


def fig11_make(cfg, R, out: Path):
    plt = _plt()
    t0 = PRESETS["paper-sprung"]().track.l0 / V_HIST
    series, res = {}, {}
    for p, _ in MODELS:
        r = res[p] = R[cfg.case(preset=p, speed=V_HIST, window="rail", history=True)]
        series[f"disp_m_{p}"] = (r["t"] - t0, r["body_disp"])
        series[f"acc_m_s2_{p}"] = (r["t"] - t0, r["body_acc"])
    tau, cols = _merge_histories(series, cfg.dt)
    _write_csv(out / "fig11.csv", ["t_minus_t0_s"] + list(cols), zip(tau, *cols.values()),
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
    _savefig(fig, out / "fig11.png")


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


def cmd_reproduce(a) -> int:
    if not a.all and not a.figure:
        raise ValueError("reproduce: give --figure N (4..11) or --all")
    figs = sorted(FIGURES) if a.all else sorted(set(a.figure))
    mb, mr, dt = 8, (128 if a.converged else 8), 1e-3
    pick = lambda v, default: default if v is None else v  # noqa: E731
    cfg = ReproduceConfig(mb=pick(a.mb, mb), mr=pick(a.mr, mr), dt=pick(a.dt, dt), quick=a.quick)
    info = reproduce(figs, a.out, cfg, a.jobs, not a.no_progress, a.cache)
    for n in figs:
        print(f"wrote {Path(a.out) / f'fig{n}.png'} and fig{n}.csv", file=sys.stderr)
    print(f"{info['runs']} runs ({info['cached']} reused from the cache), {info['runs_cpu_s']:.1f} s of summed "
          f"run time, {info['wall_s']:.1f} s wall on {a.jobs} process(es)", file=sys.stderr)
    return 0


# ============================================================================ ttb converge

QUANTITIES = (("ub_max", "u_b max [m]", "ub"), ("Mb_max", "M_b max [kN m]", "Mb"),
              ("urel_max", "u_r−u_b max [m]", "urel"), ("acc_max", "body acc max [m/s²]", "acc"),
              ("acc_bridge_max", "body acc over span [m/s²]", "acc_bridge"))


def converge_plan(preset: str, speed: float, quick: bool = False):
    """The converge runs: list of ``(study, Case)``; FE references ``("fe-ref", Case)`` at every ``dt`` used."""
    C = lambda **kw: Case(preset=preset, speed=speed, static=False, **kw)  # noqa: E731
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


def _fe_ref(case: Case, refs: dict):
    return refs[case.dt]


def converge(preset: str, speed: float, out, quick: bool = False, jobs: int = MAX_JOBS_DEFAULT,
             progress: bool = True, cache=None) -> Path:
    """Run the convergence study; write table (CSV, Markdown) and plots; return the CSV path."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    plan, h_ref = converge_plan(preset, speed, quick)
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
    notes = [f"ttb converge: {preset}, {speed:g} m/s, rail window (Eq. 6), {'quick' if quick else 'full'} grids; "
             f"{len(R)} runs, {cpu:.0f} s of summed run time (one process each)",
             "peaks at bridge mid-span; body = first sprung mass / first car body at its centre; "
             "acc_bridge_max = while that body's centre is over the span",
             f"err_* = value / FE reference - 1, FE reference = finest h ({h_ref:g} m) at the same dt",
             "wall_s = time integration only; total_s = whole run (model build, integration, quasi-static response)"]
    _write_csv(out / f"{stem}_table.csv", header, rows, notes)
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
    plt = _plt()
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
    _savefig(fig, out / f"{stem}_values.png")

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
    _savefig(fig, out / f"{stem}_errors.png")


def cmd_converge(a) -> int:
    t0 = time.perf_counter()
    path = converge(a.preset, a.speed, a.out, a.quick, a.jobs, not a.no_progress, a.cache)
    print(path.with_suffix(".md").read_text())
    print(f"wrote {path}, {path.with_suffix('.md').name} and the PNGs in {time.perf_counter() - t0:.1f} s",
          file=sys.stderr)
    return 0


# ============================================================================ parser


def _jobs(s):
    v = int(s)
    if v < 1:
        raise argparse.ArgumentTypeError(f"--jobs = {s} is invalid: valid range is an integer >= 1")
    return v


def add_subcommands(subparsers) -> None:
    """Register ``converge`` and ``reproduce`` on the ``ttb`` parser's subparsers."""
    c = subparsers.add_parser("converge", help="convergence of the peak outputs in mr, mb, dt (CMS) and h (FE); "
                                               "CSV + Markdown table and PNG plots")
    c.add_argument("--preset", choices=sorted(PRESETS), default="paper-sprung", help="default %(default)s")
    c.add_argument("--speed", type=float, default=20.0, help="train speed [m/s] (default %(default)s)")
    c.add_argument("--out", default="converge", help="output folder (default %(default)s)")
    c.add_argument("--quick", action="store_true", help="coarse grids (seconds; for tests)")
    c.add_argument("--jobs", type=_jobs, default=MAX_JOBS_DEFAULT, help="processes (default %(default)s)")
    c.add_argument("--cache", help="pickle file of run results (reused and extended)")
    c.add_argument("--no-progress", action="store_true")
    c.set_defaults(func=cmd_converge)

    r = subparsers.add_parser("reproduce", help="reproduce Figs. 4-11 of Biondi et al. (2005): figN.png + figN.csv")
    g = r.add_mutually_exclusive_group()
    g.add_argument("--figure", type=int, nargs="+", choices=sorted(FIGURES), metavar="N",
                   help="figure number(s), 4..11")
    g.add_argument("--all", action="store_true", help="all figures 4..11")
    r.add_argument("--out", default="figures", help="output folder (default %(default)s)")
    r.add_argument("--quick", action="store_true", help="coarse speed / kf grids (for tests)")
    r.add_argument("--converged", action="store_true",
                   help="mr = 128 rail modes (converged rail and vehicle outputs) instead of the paper's mr = 8")
    r.add_argument("--mb", type=int, help="bridge modes (default 8)")
    r.add_argument("--mr", type=int, help="rail modes (default 8, or 128 with --converged)")
    r.add_argument("--dt", type=float, help="time step [s] (default 1e-3)")
    r.add_argument("--jobs", type=_jobs, default=MAX_JOBS_DEFAULT, help="processes (default %(default)s)")
    r.add_argument("--cache", help="pickle file of run results: reused, and extended with new runs (e.g. to "
                                   "re-plot without re-running)")
    r.add_argument("--no-progress", action="store_true")
    r.set_defaults(func=cmd_reproduce)


def build_parser() -> argparse.ArgumentParser:
    """Stand-alone parser with only these two subcommands (``python -m ttb_env.studies``)."""
    p = argparse.ArgumentParser(prog="ttb", description="Convergence study and reproduction of the paper's figures.")
    add_subcommands(p.add_subparsers(dest="command", required=True))
    return p


def main(argv=None) -> int:
    from .cli import run

    return run(build_parser(), argv)


if __name__ == "__main__":  # run the imported module's main, so that worker processes can unpickle the cases
    from ttb_env.studies import main as _main

    sys.exit(_main())
