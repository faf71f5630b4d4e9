"""Benchmark outputs: JSON and CSV of every episode, a Markdown leaderboard, plots (all written atomically)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..io import atomic_save, atomic_write_text
from .oracle import ORACLE_NAME
from .runner import CEILING, GAP_FROM, aggregate, fmt_ci
from .suites import Suite


def _num(x, fmt, scale=1.0, missing="—"):
    return format(x * scale, fmt) if x is not None and math.isfinite(x) else missing


def leaderboard(suite: Suite, episodes, reference="passive", wall_time_s=None) -> str:
    """The Markdown leaderboard of ``episodes``: policies ranked by mean ``a_w``; improvements paired over the
    same episodes against ``reference`` and against the best-constant oracle where it ran; the oracle's
    setting per scenario."""
    agg = aggregate(episodes, reference)
    order = sorted(agg, key=lambda p: agg[p]["a_w"][0])
    oracle = ORACLE_NAME in agg
    lines = [f"# Leaderboard: suite `{suite.id}` ({len(suite.scenarios)} scenarios)", "",
             suite.description, "",
             f"Mean over episodes with 95 % percentile-bootstrap confidence intervals of the mean; "
             f"improvement = paired mean of 100 (1 - a_w / a_w,ref) over the same episodes against `{reference}`"
             + (f" and against `{ORACLE_NAME}` (the oracle: per scenario, the constant setting (u_k, u_c) of a "
                f"grid with the lowest a_w, chosen after the episode; no causal constant policy beats it)"
                if oracle else "") + ". "
             "a_w: ISO 2631-1 Wk-weighted r.m.s. car-body acceleration of the worst car [m/s²]; "
             "N_MV z: EN 12299 mean comfort index of the vertical direction [-]; max stroke: largest |stroke| of "
             "a controlled element [m]; bump-stop impacts: count per episode; ΔQ/Q0: largest wheel unloading [-] "
             "(— where the env does not report it, or an episode ended early); safety viol.: episodes ended by a "
             "safety violation (wheel lift-off or stroke beyond the safety limit); peak: peak car-body acceleration [m/s²]; Wz: Sperling ride "
             "index; deck acc: peak deck acceleration low-passed at max(30 Hz, 1.5 f1, f3) (EN 1990 A2), mean; "
             "deck ok: share of episodes with peak deck acceleration <= 3.5 m/s² (EN 1990 A2, ballasted); "
             "EN 1990 level: share of episodes with peak body acceleration <= 1.0 (very good) m/s².", "",
             f"| rank | policy | a_w | a_w vs {reference} [%] | "
             + (f"a_w vs {ORACLE_NAME} [%] | " if oracle else "")
             + "N_MV z | max stroke [m] | bump-stop impacts | ΔQ/Q0 | safety viol. | peak acc | Wz | deck acc [m/s²] | "
               "min contact [kN] | effort | deck ok | very good |",
             "|---|---|---|---|" + ("---|" if oracle else "") + "---|---|---|---|---|---|---|---|---|---|---|---|"]
    for i, p in enumerate(order, 1):
        d = agg[p]
        pr = d["paired"]
        imp = fmt_ci(pr[reference]["improvement_pct"], 3) if reference in pr else "—"
        imp_o = (fmt_ci(pr[ORACLE_NAME]["improvement_pct"], 3) + " | ") if oracle else ""
        lines.append(f"| {i} | `{p}` | {fmt_ci(d['a_w'])} | {imp} | {imp_o}"
                     f"{_num(d['nmv_z'][0], '.3f')} | {d['max_stroke'][0]:.4f} | "
                     f"{_num(d['bump_stop_impacts'][0], '.2f')} | {_num(d['wheel_unloading'][0], '.3f')} | "
                     f"{d['safety_violations']}/{d['n_episodes']} | "
                     f"{fmt_ci(d['body_acc_peak'], 3)} | "
                     f"{fmt_ci(d['sperling_wz'], 3)} | {d['bridge_acc_peak_en1990'][0]:.3f} | "
                     f"{d['min_contact_force'][0] / 1e3:.1f} | {d['control_effort'][0]:.3f} | "
                     f"{100 * d['deck_acc_ok_share']:.0f} % | {100 * d['en1990_share']['very good']:.0f} % |")
    if CEILING in agg and GAP_FROM in agg:
        lines += ["", f"Gap closed between `{GAP_FROM}` and `{CEILING}` (the clairvoyant planner, "
                      f"`agents.ceiling`): sum over the scenarios of (a_w,{GAP_FROM} − a_w) / sum of "
                      f"(a_w,{GAP_FROM} − a_w,{CEILING}), paired, 95 % bootstrap CI over the scenarios "
                      f"(1: the ceiling's level, 0: {GAP_FROM}'s, < 0: worse than {GAP_FROM}):", "",
                  "| policy | gap closed [-] | scenarios |", "|---|---|---|"]
        for p in order:
            g = agg[p]["gap_closed"]
            lines.append(f"| `{p}` | {fmt_ci(g['gap_closed'], 3)} | {g['n']} |")
        costs = [e["cost"] for e in episodes if e["policy"] == CEILING and "cost" in e]
        if costs:
            lines += ["", f"The ceiling's cost: {sum(c['env_steps'] for c in costs)} env steps, "
                          f"{sum(c['planner_steps'] for c in costs)} planner sub-env steps, "
                          f"{sum(c['wall_s'] for c in costs):.0f} s of wall time (settings: {costs[0]['planner']})."]
    stored_from = {e["policy"]: e["stored_from"] for e in episodes if "stored_from" in e}
    if stored_from:
        lines += ["", "Rows ridden in another suite of the same rides (the same scenarios, dynamics and seeds; a "
                      "planner acts on the env's state, not on the observation that differs): "
                  + "; ".join(f"`{p}` from `{s}`" for p, s in sorted(stored_from.items())) + "."]
    refs = [r for r in dict.fromkeys((reference, ORACLE_NAME)) if r in agg]
    if refs:
        lines += ["", "Paired differences of a_w (policy − reference, same episodes) [m/s²], mean [95 % CI]:", "",
                  "| policy | " + " | ".join(f"Δa_w vs {r}" for r in refs) + " |",
                  "|---|" + "---|" * len(refs)]
        for p in order:
            lines.append(f"| `{p}` | " + " | ".join(fmt_ci(agg[p]["paired"][r]["diff"], 3) for r in refs) + " |")
    if oracle:
        ref_aw = {e["scenario"]: e["a_w"] for e in episodes if e["policy"] == reference}
        best = [e for e in episodes if e["policy"] == ORACLE_NAME]
        grid = best[0].get("oracle_grid") if best else None
        size = f"{len(grid['u_k'])} x {len(grid['u_c'])} " if grid else ""
        lines += ["", (f"The oracle's constant setting per scenario ({size}grid of u_k x u_c in [-1, 1]; safe: grid "
                       f"points without a safety violation):"), "",
                  f"| scenario | u_k | u_c | a_w [m/s²] | {reference} a_w [m/s²] | safe |", "|---|---|---|---|---|---|"]
        for e in best:
            g = e.get("oracle_grid")
            n = f"{e['oracle_n_safe']}/{len(g['u_k']) * len(g['u_c'])}" if g else str(e.get("oracle_n_safe", ""))
            lines.append(f"| {e['scenario']} | {e['u_k']:+.3g} | {e['u_c']:+.3g} | {e['a_w']:.4f} | "
                         f"{_num(ref_aw.get(e['scenario']), '.4f')} | {n} |")
    if wall_time_s is not None:
        lines += ["", f"Wall time: {wall_time_s:.1f} s."]
    return "\n".join(lines) + "\n"


def _csv_value(v):
    return "" if v is None else str(v)


def write_all(suite: Suite, episodes, out, worst_history=None, wall_time_s=None, reference="passive"):
    """``episodes.json``, ``episodes.csv``, ``summary.json``, ``leaderboard.md``, ``a_w_by_scenario.png``,
    ``worst_scenario.png`` in ``out``.  The CSV has every scalar key of any episode (blank where an
    episode has none, e.g. the oracle's ``u_k``, ``u_c`` for the policies); the oracle's whole grid
    (``oracle_grid``) is in ``episodes.json``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    flat = [{k: v for k, v in e.items() if k not in ("t", "body_acc")} for e in episodes]
    scenarios = {sc.name: sc.full_config() for sc in suite.scenarios}
    atomic_write_text(out / "episodes.json", json.dumps({"suite": suite.id, "episodes": flat, "scenarios": scenarios},
                                                        indent=1, default=str))
    keys = [k for k in dict.fromkeys(k for e in flat for k in e)
            if not any(isinstance(e.get(k), (dict, list, tuple)) for e in flat)]
    rows = [",".join(keys)] + [",".join(_csv_value(e.get(k)) for k in keys) for e in flat]
    atomic_write_text(out / "episodes.csv", "\n".join(rows) + "\n")
    agg = aggregate(flat, reference)
    oracle = {e["scenario"]: {"u_k": e["u_k"], "u_c": e["u_c"], "a_w": e["a_w"], "n_safe": e["oracle_n_safe"]}
              for e in flat if e["policy"] == ORACLE_NAME}
    summary = {"suite": suite.id, "wall_time_s": wall_time_s, "reference": reference, "policies": agg}
    if oracle:
        summary["oracle"] = oracle
    atomic_write_text(out / "summary.json", json.dumps(_json_safe(summary), indent=1))
    atomic_write_text(out / "leaderboard.md", leaderboard(suite, flat, reference, wall_time_s))
    _plots(suite, flat, out, worst_history)


def _json_safe(x):
    """NaN / inf -> None (strict JSON)."""
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _plots(suite, flat, out: Path, worst_history):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pols = list(dict.fromkeys(e["policy"] for e in flat))
    scen = [s.name for s in suite.scenarios]
    val = {(e["policy"], e["scenario"]): e["a_w"] for e in flat}
    fig, ax = plt.subplots(figsize=(max(8, 0.45 * len(scen) * max(1, len(pols)) / 2), 4.2), constrained_layout=True)
    w = 0.8 / len(pols)
    x = np.arange(len(scen))
    for i, p in enumerate(pols):
        ax.bar(x + i * w, [val.get((p, s), np.nan) for s in scen], w, label=p)
    ax.set_xticks(x + 0.4 - w / 2, scen, rotation=70, ha="right", fontsize=7)
    ax.set_ylabel("a_w [m/s²] (worst car)")
    ax.set_title(f"suite {suite.id}: ISO 2631-1 weighted r.m.s. car-body acceleration")
    ax.legend(fontsize=8)
    atomic_save(out / "a_w_by_scenario.png", lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)
    if worst_history:
        fig, ax = plt.subplots(figsize=(8, 3.4), constrained_layout=True)
        for p, e in worst_history["episodes"].items():
            ax.plot(e["t"], e["body_acc"], lw=1, label=p)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("car-1 body acc. [m/s²]")
        ax.set_title(f"worst scenario (largest passive a_w): {worst_history['scenario']}")
        ax.legend(fontsize=8)
        atomic_save(out / "worst_scenario.png", lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
        plt.close(fig)
