"""Validation of the substructure line solver against the FE line solver (issue 16, point 4).

One line of 555 m with two single spans (15 m, 40 m) and a viaduct of four 24 m spans (1 m joints),
every span a ``typical_span``; two ICE3 coaches standing on the first track segment in static
equilibrium of the whole coupled system at t = 0 (``x_start`` = train length + 10 m). Four runs of the same passage:

* ``fe``: :func:`ttb_env.solver.fem_line.simulate_fe_line` (Hermite rail and spans, element size ``h``);
* ``clamped``: :func:`ttb_env.solver.line.simulate_line`, the clamped modes of the whole line's rail;
* ``ring``: the same with the ring rail (Fourier modes, only the spans near the train in the model);
* ``ring-fine`` ("ring, 4 k"): the ring with four times the highest rail wavenumber.

The rail bases keep modes up to the wavenumber ``K_RAIL`` = 0.7 1/m (``LineScenario.rail_wavenumber_max``).

Part 1 (agreement): three speeds (one the viaduct's resonance v = f1 L / 2), a smooth track and one
German low-interference irregularity (the same profile object for every solver): every span's peak
|mid-span deflection| and the ISO 2631-1 Wk-weighted r.m.s. a_w of the first car's body-centre vertical
acceleration, with the wall time of each run. Every passage ends when the first axle is 10 m before the
end of the line (the last axle then 65 m past the last span), so no axle leaves the line.

Part 2 (convergence, at the speed and track where the ring's span peaks differ most from the FE): span
modes ``mb`` 4 vs 8, twice (and, for the ring, four times) the rail wavenumber, dt halved for every solver,
and the FE mesh halved (h = 0.25 m with dt / 2, the reference of the last columns).

Part 3 (DMF): the dynamic amplification of the viaduct's spans against speed with the ring rail and no
irregularity, DMF = max |u_mid(t)| / max |u_mid,static| per span, the static one from
``LineSolver.static_state`` over the train positions; figure and CSV, with the resonance speeds
v = f1 L / i of the viaduct marked.

    ttb study fe-line-agreement [--quick] [--out-dir docs/img] [--update-docs docs/lines.md]

``--quick``: one speed, a coarser FE mesh and time step, three DMF speeds, outputs named ``*_quick``.
``--update-docs FILE`` replaces the tables between the markers of the section "Validation against the FE
solver" of FILE (refused with ``--quick``). Units SI; wall times are of one run on one core
(``OPENBLAS_NUM_THREADS=1`` recommended) and include building the models.
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from ttb_env.comfort import weighted_rms
from ttb_env.io import atomic_save, atomic_write_text
from ttb_env.line import Line, LineScenario, Track, resonance_speeds, typical_span
from ttb_env.params import VEHICLE_PRESETS, SolverParams, TrainParams
from ttb_env.physics.irregularity import IrregularityProfile
from ttb_env.solver.fem_line import simulate_fe_line
from ttb_env.solver.line import LineSolver, simulate_line

BEGIN = "<!-- fe_line_agreement: begin (tables written by ttb study fe-line-agreement) -->"
END = "<!-- fe_line_agreement: end -->"
K_RAIL = 0.7        #: target wavenumber [1/m] of the highest rail mode of both rail bases
END_CLEARANCE = 10.0  #: a passage ends with the first axle this far [m] before the end of the line
SEED = 16           #: seed of the irregularity sample


# --------------------------------------------------------------------------- set-up


def make_line() -> Line:
    """Track 120 | 15 m | Track 80 | 4 x 24 m (1 m joints) | Track 80 | 40 m | Track 120: 555 m."""
    return Line((Track(120.0), typical_span(15.0), Track(80.0), *(typical_span(24.0, gap=1.0),) * 4, Track(80.0),
                 typical_span(40.0), Track(120.0)), name="fe-agreement")


def make_train() -> TrainParams:
    vehicle, spacing = VEHICLE_PRESETS["ice3"]
    return TrainParams(vehicle, 2, spacing)


def rail_modes(line: Line, train: TrainParams, rail: str, k: float = K_RAIL) -> int:
    """``mr`` whose highest rail wavenumber is closest to ``k`` [1/m]: ``(mr + 1/2) pi / L`` clamped,
    ``2 pi (mr // 2) / P`` on the ring (``mr`` odd)."""
    if rail == "clamped":
        return max(1, int(round(k * line.length / math.pi - 0.5)))
    P = LineScenario(line, train=train, rail="ring", solver=SolverParams(mb=1, mr=1)).P
    return 2 * max(1, int(round(k * P / (2.0 * math.pi)))) + 1


def scenario(line, train, speed, solver, mb, mr, dt) -> LineScenario:
    """The passage: first axle at train length + 10 m, static start. The FE ignores ``mb``, ``mr``."""
    if solver == "fe":
        rail, mb, mr = "clamped", 1, 1
    else:
        rail = solver
    return LineScenario(line, train=train, speed=speed, x_start=train.length + END_CLEARANCE, rail=rail,
                        solver=SolverParams(mb=mb, mr=mr, dt=dt, initial="static"))


def duration(line, train, speed) -> float:
    """Until the first axle is ``END_CLEARANCE`` before the end of the line [s]."""
    return (line.length - END_CLEARANCE - (train.length + END_CLEARANCE)) / speed


def run(line, train, speed, solver, profile, dt, mb=8, mr=None, h=0.5) -> dict:
    """One passage; peaks of every span [m], a_w [m/s²], wall time [s] (building included)."""
    mr = rail_modes(line, train, solver) if (mr is None and solver != "fe") else mr
    sc = scenario(line, train, speed, solver, mb, mr, dt)
    T = duration(line, train, speed)
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if solver == "fe":
            r = simulate_fe_line(sc, profile, h=h, duration=T, keep_q=False)
            acc = r.vehicle_acceleration()[:, 0, :] @ r.solver.vehicle.body_point_row(0, 0.0)
        else:
            r = simulate_line(sc, profile, duration=T)
            acc = r.body_acceleration(0)
    wall = time.perf_counter() - t0
    for w in caught:
        print(f"  warning ({solver}, v = {speed:g} m/s): {w.message}", file=sys.stderr)
    return dict(solver=solver, speed=speed, track="german-low" if profile is not None else "smooth", dt=dt,
                mb=mb if solver != "fe" else None, mr=mr if solver != "fe" else None,
                k_max=sc.rail_wavenumber_max() if solver != "fe" else None, h=h if solver == "fe" else None,
                peaks=np.abs(r.u_mid).max(axis=0), a_w=weighted_rms(acc, 1.0 / dt),
                acc_peak=float(np.abs(acc).max()), wall=wall, steps=len(r.t) - 1, warnings=len(caught))


def make_profile(line: Line) -> IrregularityProfile:
    rng = np.random.default_rng(SEED)
    return IrregularityProfile.sample("german-low", rng, -10.0, line.length + 10.0).precompute()


# --------------------------------------------------------------------------- DMF


def static_midspan(line, train, mb, mr, dt, fronts) -> np.ndarray:
    """Static mid-span deflection [m] of every span with the first axle at each of ``fronts`` [m] (ring rail),
    shape (len(fronts), n_spans).

    ``LineSolver.static_state(t)`` solves the static system of the configuration *in use* (the spans in the
    model now), not of the one the train needs at ``t``; so the positions are grouped by the configuration
    they need and each group is solved by a solver started in it (checked)."""
    sc = scenario(line, train, 20.0, "ring", mb, mr, dt)
    model = LineSolver(sc).model
    keys = [model.active_key(x) for x in fronts]
    out = np.zeros((len(fronts), len(model.spans)))
    i = 0
    while i < len(fronts):
        j = i
        while j < len(fronts) and keys[j] == keys[i]:
            j += 1
        s = LineSolver(sc.replace(x_start=float(fronts[i])), model=model)
        if tuple(s.tb.active) != tuple(range(*keys[i])):
            raise RuntimeError(f"configuration {tuple(s.tb.active)} in use, {keys[i]} needed")
        for k in range(i, j):
            s.q = s.static_state((fronts[k] - fronts[i]) / sc.speed)
            out[k] = s.span_displacement()
        i = j
    return out


def static_peaks(line, train, mb, mr, dt, spans) -> tuple:
    """Max |static mid-span deflection| [m] of each span in ``spans`` over the passage, and the first-axle
    position [m] where it occurs: a 0.25 m sweep, refined to 0.01 m around each span's maximum."""
    lo = line.bridges[spans[0]].x_start - 1.0
    hi = line.bridges[spans[-1]].x_end + train.length + 1.0
    xs = np.arange(lo, hi, 0.25)
    u = np.abs(static_midspan(line, train, mb, mr, dt, xs))
    peaks, where = [], []
    for j in spans:
        x0 = xs[np.argmax(u[:, j])]
        fine = np.arange(x0 - 0.5, x0 + 0.5 + 1e-9, 0.01)
        uf = np.abs(static_midspan(line, train, mb, mr, dt, fine))[:, j]
        peaks.append(uf.max())
        where.append(fine[np.argmax(uf)])
    return np.array(peaks), np.array(where)


def dmf_sweep(line, train, speeds, mb, mr, dt, spans, u_static):
    """Ring rail, smooth track: max |u_mid| of each viaduct span over a passage at each speed / static.
    A passage ends when the last axle is 10 m past the viaduct."""
    x0 = train.length + END_CLEARANCE
    x_end = line.bridges[spans[-1]].x_end + 10.0 + train.length
    model = None
    rows = []
    for v in speeds:
        sc = scenario(line, train, float(v), "ring", mb, mr, dt)
        t0 = time.perf_counter()
        r = simulate_line(sc, None, duration=(x_end - x0) / v, model=model)
        model = r.solver.model
        u = np.abs(r.u_mid[:, spans]).max(axis=0)
        rows.append(dict(speed=float(v), u=u, dmf=u / u_static, wall=time.perf_counter() - t0))
    return rows


def local_peaks(v, y):
    """Local maxima of ``y(v)`` (interior points), refined by a parabola through three points."""
    out = []
    for i in range(1, len(v) - 1):
        if y[i] > y[i - 1] and y[i] >= y[i + 1]:
            (a, b, c), (ya, yb, yc) = v[i - 1:i + 2], y[i - 1:i + 2]
            den = (a - b) * (a - c) * (b - c)
            A = (c * (yb - ya) + b * (ya - yc) + a * (yc - yb)) / den
            B = (c * c * (ya - yb) + b * b * (yc - ya) + a * a * (yb - yc)) / den
            vp = -B / (2 * A) if A < 0 else b
            out.append((float(vp), float(A * vp * vp + B * vp + (ya - A * a * a - B * a))))
    return out


# --------------------------------------------------------------------------- tables


def pct(a, b) -> float:
    return 100.0 * (a / b - 1.0)


LABELS = {"fe": "FE", "clamped": "clamped", "ring": "ring", "ring-fine": "ring, 4 k"}


def agreement_tables(line, results, speeds, labels) -> str:
    """Span peaks and a_w of every run of part 1 against the FE (``labels``: the runs' ``label`` keys, FE first)."""
    spans = line.bridges
    names = [f"{p.segment.lb:g} m @ {p.x_start:g} m" for p in spans]
    others = labels[1:]
    out = io.StringIO()
    w = out.write
    w("Peak |mid-span deflection| of every span [mm] and its difference from the FE [%]:\n\n")
    w("| v [m/s] | track | span | " + " | ".join(LABELS[k] for k in labels) + " | " +
      " | ".join(f"{LABELS[k]} − FE" for k in others) + " |\n")
    w("|---|---|---|" + "---|" * (len(labels) + len(others)) + "\n")
    for v in speeds:
        for track in ("smooth", "german-low"):
            R = {r["label"]: r for r in results if r["speed"] == v and r["track"] == track}
            for j, name in enumerate(names):
                fe = R["fe"]["peaks"][j]
                w(f"| {v:.1f} | {track} | {name} | " + " | ".join(f"{R[k]['peaks'][j] * 1e3:.4f}" for k in labels) +
                  " | " + " | ".join(f"{pct(R[k]['peaks'][j], fe):+.3f}" for k in others) + " |\n")
    w("\nCar-body a_w (ISO 2631-1 Wk, first car, body centre) [m/s²], its difference from the FE [%], "
      "and the wall time of each run [s]:\n\n")
    w("| v [m/s] | track | " + " | ".join(f"a_w {LABELS[k]}" for k in labels) + " | " +
      " | ".join(f"{LABELS[k]} − FE" for k in others) + " | " +
      " | ".join(f"wall {LABELS[k]}" for k in labels) + " |\n")
    w("|---|---|" + "---|" * (2 * len(labels) + len(others)) + "\n")
    for v in speeds:
        for track in ("smooth", "german-low"):
            R = {r["label"]: r for r in results if r["speed"] == v and r["track"] == track}
            fe = R["fe"]["a_w"]
            w(f"| {v:.1f} | {track} | " + " | ".join(f"{R[k]['a_w']:.5f}" for k in labels) + " | " +
              " | ".join(f"{pct(R[k]['a_w'], fe):+.3f}" for k in others) + " | " +
              " | ".join(f"{R[k]['wall']:.0f}" for k in labels) + " |\n")
    w("\nLargest differences from the FE over all speeds, tracks and spans: " + "; ".join(
        f"{LABELS[k]}: span peaks {p:.2f} % (target 1 %), a_w {q:.2f} % (target 2 %)"
        for k, (p, q) in worst_differences(results, others).items()) + ".\n")
    return out.getvalue()


def worst_differences(results, labels, track=None) -> dict:
    """Per label: the largest |difference| from the FE [%] of a span peak and of a_w over the runs of part 1."""
    fe = {(r["speed"], r["track"]): r for r in results if r["label"] == "fe"}
    out = {}
    for k in labels:
        pairs = [(r, fe[(r["speed"], r["track"])]) for r in results if r["label"] == k
                 and (track is None or r["track"] == track)]
        out[k] = (max(np.abs(pct(r["peaks"], f["peaks"])).max() for r, f in pairs),
                  max(abs(pct(r["a_w"], f["a_w"])) for r, f in pairs))
    return out


def convergence_table(conv, ref) -> str:
    """Each setting against its solver's baseline (the first row of that solver) and against ``ref``."""
    out = io.StringIO()
    w = out.write
    w("| solver | setting | mb | mr (k_max [1/m]) | dt [s] | h [m] | Δ peak vs baseline [%] | "
      "Δ a_w vs baseline [%] | "
      "Δ peak vs finest FE [%] | Δ a_w vs finest FE [%] | wall [s] |\n")
    w("|---|---|---|---|---|---|---|---|---|---|---|\n")
    base = {}
    for label, r in conv:
        b = base.setdefault(r["solver"], r)
        dp, da = np.abs(pct(r["peaks"], b["peaks"])).max(), pct(r["a_w"], b["a_w"])
        fp, fa = np.abs(pct(r["peaks"], ref["peaks"])).max(), pct(r["a_w"], ref["a_w"])
        mr = "—" if r["mr"] is None else f"{r['mr']} ({r['k_max']:.2f})"
        w(f"| {r['solver']} | {label} | {r['mb'] or '—'} | {mr} | {r['dt']:g} | {r['h'] or '—'} | "
          f"{'—' if r is b else f'{dp:.3f}'} | {'—' if r is b else f'{da:+.3f}'} | "
          f"{'(reference)' if r is ref else f'{fp:.3f}'} | {'(reference)' if r is ref else f'{fa:+.3f}'} | "
          f"{r['wall']:.0f} |\n")
    w("\n(Δ peak: the largest |difference| over the six spans.)\n")
    return out.getvalue()


def dmf_table(peaks, f1, lb, coach) -> str:
    """The DMF peaks against the nearest v = f1 L / i (span L) and v = f1 d / i (coach length d)."""
    out = io.StringIO()
    w = out.write
    w(f"| DMF peak at v [m/s] | DMF (largest of the 4 spans) | nearest f1 L / i [m/s] (i), L = {lb:g} m | "
      f"difference [%] | "
      f"nearest f1 d / i [m/s] (i), d = {coach:g} m | difference [%] |\n")
    w("|---|---|---|---|---|---|\n")
    for vp, yp in peaks:
        cells = []
        for length in (lb, coach):
            i = max(1, int(round(f1 * length / vp)))
            vr = f1 * length / i
            cells.append(f"{vr:.1f} ({i}) | {pct(vp, vr):+.1f}")
        w(f"| {vp:.1f} | {yp:.3f} | " + " | ".join(cells) + " |\n")
    return out.getvalue()


def _csv(head, rows) -> str:
    buf = io.StringIO()
    wr = csv.writer(buf, lineterminator="\n")
    wr.writerow(head)
    wr.writerows(rows)
    return buf.getvalue()


def csv_runs(results) -> str:
    n = len(results[0][1]["peaks"])
    head = ["part", "setting", "solver", "speed_m_s", "track", "mb", "mr", "k_max_1_m", "dt_s", "h_m"] + \
        [f"peak_span{j + 1}_mm" for j in range(n)] + ["a_w_m_s2", "body_acc_peak_m_s2", "steps", "wall_s"]
    f = lambda x: "" if x is None else f"{x:.6g}"  # noqa: E731
    rows = [[part, label, r["solver"], f"{r['speed']:.4g}", r["track"], f(r["mb"]), f(r["mr"]), f(r["k_max"]),
             f"{r['dt']:g}", f(r["h"])] + [f"{p * 1e3:.6f}" for p in r["peaks"]] +
            [f"{r['a_w']:.6g}", f"{r['acc_peak']:.6g}", str(r["steps"]), f"{r['wall']:.2f}"]
            for (part, label), r in results]
    return _csv(head, rows)


def csv_dmf(rows, u_static) -> str:
    n = len(u_static)
    head = ["speed_m_s"] + [f"dmf_span{j + 1}" for j in range(n)] + ["dmf_max"] + \
        [f"u_dyn_span{j + 1}_mm" for j in range(n)] + [f"u_static_span{j + 1}_mm" for j in range(n)] + ["wall_s"]
    return _csv(head, [[f"{r['speed']:.4g}"] + [f"{d:.6f}" for d in r["dmf"]] + [f"{r['dmf'].max():.6f}"] +
                       [f"{u * 1e3:.6f}" for u in r["u"]] + [f"{u * 1e3:.6f}" for u in u_static] + [f"{r['wall']:.2f}"]
                       for r in rows])


def dmf_figure(path, rows, res, f1, lb, coach):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    v = np.array([r["speed"] for r in rows])
    D = np.array([r["dmf"] for r in rows])
    fig, ax = plt.subplots(figsize=(8, 4.2), constrained_layout=True)
    for j in range(D.shape[1]):
        ax.plot(v, D[:, j], "-", marker="." if len(v) < 30 else None, lw=1.3, label=f"viaduct span {j + 1}")
    lo, hi = v.min(), v.max()
    for i, vr in enumerate(res, start=1):
        if lo <= vr <= hi:
            ax.axvline(vr, color="k", ls="--", lw=0.9)
            ax.text(vr, ax.get_ylim()[1], f" i={i}", va="top", ha="left", fontsize=8)
    for i in range(1, 11):
        vd = f1 * coach / i
        if lo <= vd <= hi:
            ax.axvline(vd, color="0.6", ls=":", lw=0.9)
    ax.plot([], [], "k--", lw=0.9, label=f"v = f1 L / i (f1 = {f1:.2f} Hz, L = {lb:g} m)")
    ax.plot([], [], ":", color="0.6", lw=0.9, label=f"v = f1 d / i (d = {coach:g} m, coach length)")
    ax.set_xlabel("train speed v [m/s]")
    ax.set_ylabel("DMF = max |u_mid| / max |u_mid, static|")
    ax.set_title("4 x 24 m viaduct, two ICE3 coaches, ring rail, smooth track")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(0.0, 0.9))
    atomic_save(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)


def update_docs(path: Path, text: str) -> None:
    doc = path.read_text(encoding="utf-8")
    if doc.count(BEGIN) != 1 or doc.count(END) != 1 or doc.index(BEGIN) > doc.index(END):
        raise SystemExit(f"--update-docs: {path} must hold the markers {BEGIN!r} and {END!r} once, in order")
    a, b = doc.index(BEGIN) + len(BEGIN), doc.index(END)
    atomic_write_text(path, doc[:a] + "\n\n" + text.rstrip() + "\n\n" + doc[b:])


# --------------------------------------------------------------------------- main


def main(argv=None, prog=None) -> int:
    ap = argparse.ArgumentParser(prog=prog, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="smoke run: one speed, h = 1 m, dt = 1e-3 s, 3 DMF speeds")
    ap.add_argument("--out-dir", default="docs/img", help="folder of the figure and the CSV files")
    ap.add_argument("--update-docs", default=None, metavar="FILE", help="write the tables into FILE (docs/lines.md)")
    ap.add_argument("--dmf-step", type=float, default=1.0, help="speed step of the DMF sweep [m/s]")
    ap.add_argument("--skip-convergence", action="store_true", help="skip part 2")
    a = ap.parse_args(argv)
    if a.quick and a.update_docs:
        ap.error("--update-docs is refused with --quick")
    out_dir = Path(a.out_dir)
    if not out_dir.is_dir():
        ap.error(f"--out-dir = {a.out_dir!r} is invalid: not a folder")
    suffix = "_quick" if a.quick else ""

    line, train = make_line(), make_train()
    via = line.viaducts()[0]
    f1, lb = via.f1, via.span.lb
    res = resonance_speeds(f1, lb, 6)
    v_res = res[1]  # i = 2: 72.9 m/s
    speeds = [v_res] if a.quick else [55.0, v_res, 90.0]
    dt, h = (1e-3, 1.0) if a.quick else (5e-4, 0.5)
    mb = 6 if a.quick else 8  # dt <= half the period of mode mb of the 15 m span (LineScenario's check)
    profile = make_profile(line)
    print(f"line {line.length:g} m; spans " + ", ".join(
        f"{p.segment.lb:g} m at {p.x_start:g}-{p.x_end:g} m (f1 = {p.segment.frequency(1):.2f} Hz)"
        for p in line.bridges))
    print(f"viaduct: {via.n} x {lb:g} m, f1 = {f1:.3f} Hz, v = f1 L / i = " +
          ", ".join(f"{x:.1f}" for x in res) + " m/s; train " + f"{train.length:.2f} m, 2 ICE3 coaches")
    for rail in ("clamped", "ring"):
        sc = scenario(line, train, v_res, rail, mb, rail_modes(line, train, rail), dt)
        print(f"{rail}: mr = {sc.solver.mr}, highest rail wavenumber {sc.rail_wavenumber_max():.3f} 1/m"
              + (f", ring P = {sc.P:g} m" if rail == "ring" else ""))
    print(f"irregularity: german-low, seed {SEED}, std {profile.std * 1e3:.2f} mm; dt = {dt:g} s, FE h = {h:g} m\n")

    # ---- part 1
    t_all = time.perf_counter()
    mr_fine = rail_modes(line, train, "ring", 4 * K_RAIL)
    labels = ["fe", "clamped", "ring", "ring-fine"]
    results = []
    for v in speeds:
        for prof in (None, profile):
            for label in labels:
                solver = "ring" if label == "ring-fine" else label
                r = run(line, train, v, solver, prof, dt, mb=mb, h=h, mr=mr_fine if label == "ring-fine" else None)
                r["label"] = label
                results.append(r)
                print(f"  {label:9s} v = {v:5.1f} {r['track']:10s} peaks [mm] " +
                      " ".join(f"{p * 1e3:.4f}" for p in r["peaks"]) + f"  a_w {r['a_w']:.5f}  {r['wall']:.0f} s",
                      flush=True)
    t1 = agreement_tables(line, results, speeds, labels)
    print(f"ring, 4 k: the ring with mr = {mr_fine} (4 x the rail wavenumber)\n\n" + t1)

    # ---- part 2: at the speed and track of the largest span-peak difference of the ring
    conv = []
    if not a.quick and not a.skip_convergence:
        fe_of = {(r["speed"], r["track"]): r for r in results if r["label"] == "fe"}
        worst = max((r for r in results if r["label"] == "ring"),
                    key=lambda r: np.abs(pct(r["peaks"], fe_of[(r["speed"], r["track"])]["peaks"])).max())
        vc, pc = worst["speed"], (profile if worst["track"] == "german-low" else None)
        base = {r["label"]: r for r in results if r["speed"] == vc and r["track"] == worst["track"]}
        fine = run(line, train, vc, "fe", pc, dt / 2, h=h / 2)
        conv = [("baseline", base["fe"]), ("dt / 2", run(line, train, vc, "fe", pc, dt / 2, h=h)),
                ("h / 2, dt / 2", fine)]
        for rail in ("clamped", "ring"):
            mr = rail_modes(line, train, rail)
            conv += [("baseline", base[rail]),
                     ("mb = 4", run(line, train, vc, rail, pc, dt, mb=4)),
                     ("dt / 2", run(line, train, vc, rail, pc, dt / 2, mb=mb, mr=mr)),
                     ("2 x rail wavenumber", run(line, train, vc, rail, pc, dt, mb=mb,
                                                 mr=rail_modes(line, train, rail, 2 * K_RAIL)))]
        conv += [("4 x rail wavenumber", base["ring-fine"]),
                 ("4 x rail wavenumber, dt / 2", run(line, train, vc, "ring", pc, dt / 2, mb=mb, mr=mr_fine))]
        r4, r4h = base["ring-fine"], conv[-1][1]
        note = (f"\nThe ring with 4 x the rail wavenumber: dt / 2 changes its span peaks by at most "
                f"{np.abs(pct(r4h['peaks'], r4['peaks'])).max():.3f} % and a_w by "
                f"{pct(r4h['a_w'], r4['a_w']):+.3f} %.\n")
        t2 = (f"At v = {vc:.1f} m/s on the {worst['track']} track (the largest span-peak difference of the ring "
              f"in the agreement table); finest FE: h = {h / 2:g} m, dt = {dt / 2:g} s.\n\n" +
              convergence_table(conv, fine) + note)
        print("Convergence:\n\n" + t2)
    else:
        t2 = ""

    # ---- part 3
    vspan = [j for j, p in enumerate(line.bridges) if p in via.spans]
    mb_d, dt_d = 6, 1e-3
    mr_d = rail_modes(line, train, "ring")
    t0 = time.perf_counter()
    u_st, x_st = static_peaks(line, train, mb_d, mr_d, dt_d, vspan)
    t_static = time.perf_counter() - t0
    print("static peaks of the viaduct spans [mm]: " + " ".join(f"{u * 1e3:.4f}" for u in u_st) +
          " (first axle at " + " ".join(f"{x:.2f}" for x in x_st) + f" m; {t_static:.0f} s)")
    if a.quick:
        dmf_speeds = np.array([40.0, v_res, 100.0])
    else:
        dmf_speeds = np.round(np.arange(20.0, 120.0 + 1e-9, a.dmf_step), 6)
    t0 = time.perf_counter()
    rows = dmf_sweep(line, train, dmf_speeds, mb_d, mr_d, dt_d, vspan, u_st)
    t_sweep = time.perf_counter() - t0
    # checks of the sweep's settings at the resonance: mb = 8, dt / 2; and a quasi-static passage
    checks = []
    if not a.quick:
        ref = dmf_sweep(line, train, [v_res], 8, mr_d, dt_d / 2, vspan, u_st)[0]
        here = dmf_sweep(line, train, [v_res], mb_d, mr_d, dt_d, vspan, u_st)[0]
        checks.append(f"at v = {v_res:.1f} m/s the DMF with mb = {mb_d}, dt = {dt_d:g} s differs from mb = 8, "
                      f"dt = {dt_d / 2:g} s by at most {np.abs(100 * (here['dmf'] / ref['dmf'] - 1)).max():.3f} %")
        slow = dmf_sweep(line, train, [5.0], mb_d, mr_d, dt_d, vspan, u_st)[0]
        checks.append("a passage at 5 m/s gives DMF " + ", ".join(f"{d:.4f}" for d in slow["dmf"]) +
                      f" ({slow['wall']:.0f} s)")
    vv = np.array([r["speed"] for r in rows])
    dmax = np.array([r["dmf"].max() for r in rows])
    peaks = local_peaks(vv, dmax)
    t3 = dmf_table(peaks, f1, lb, VEHICLE_PRESETS["ice3"][1]) if peaks else "(no interior DMF peak in the speeds run)\n"
    if a.quick:
        t3 += "(--quick: three speeds, the peak is not resolved)\n"
    t3 += ("\nStatic peaks of the four spans: " + ", ".join(f"{u * 1e3:.4f}" for u in u_st) + " mm. "
           f"Sweep: {len(rows)} speeds, {vv.min():g}–{vv.max():g} m/s, mb = {mb_d}, mr = {mr_d}, dt = {dt_d:g} s, "
           f"{t_sweep:.0f} s in all (static sweep {t_static:.0f} s).")
    t3 += "".join(f" Check: {c}." for c in checks) + "\n"
    print("\nDMF of the viaduct (ring rail, smooth track):\n\n" + t3)

    png = out_dir / f"viaduct_dmf{suffix}.png"
    dmf_figure(png, rows, resonance_speeds(f1, lb, 10), f1, lb, VEHICLE_PRESETS["ice3"][1])
    atomic_write_text(out_dir / f"viaduct_dmf{suffix}.csv", csv_dmf(rows, u_st))
    tagged = [(("agreement", r["label"]), r) for r in results] + [
        (("convergence", lab), r) for lab, r in conv if not any(r is q for q in results)]
    atomic_write_text(out_dir / f"fe_line_agreement{suffix}.csv", csv_runs(tagged))
    print(f"wrote {png}, {out_dir / f'viaduct_dmf{suffix}.csv'}, {out_dir / f'fe_line_agreement{suffix}.csv'}; "
          f"{time.perf_counter() - t_all:.0f} s in all")
    if a.update_docs:
        text = (f"### Agreement\n\n`ring, 4 k`: the ring rail with mr = {mr_fine} (highest rail wavenumber "
                f"4 x {K_RAIL:g} 1/m).\n\n" + t1 + "\n### Convergence of the settings\n\n" + t2 +
                "\n### DMF of the viaduct\n\n" + t3)
        update_docs(Path(a.update_docs), text)
        print(f"updated {a.update_docs}")
    return 0
