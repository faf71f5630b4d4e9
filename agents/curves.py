"""Learning curves over training seeds, with confidence intervals, and the time to reach skyhook (issue 18).

    python -m agents.curves --group "PPO residual" runs/ppo-s0 runs/ppo-s1 runs/ppo-s2 \\
                            --group "SAC residual" runs/sac-s0 runs/sac-s1 runs/sac-s2 --plot curves.png

Reads each run folder of ``train.py``: ``eval_log.csv`` (the validation evaluations on seeds 900-909:
``timesteps``, ``a_w`` [m/s²], ``wall_s`` [s] of training so far) and ``validation_baselines.json``
(passive, softest and skyhook on the same seeds), and ``evaluation.json`` (the final table on the test
seeds) where there is one.  Per group of runs (one configuration, several training
seeds): the mean validation ``a_w`` at each evaluation step with a 95 % Student-t confidence interval over
the seeds, and per run the first evaluation at or below skyhook's validation ``a_w`` (its steps and wall
time), if any.  Prints a markdown table; ``--plot`` draws the curves against steps and wall time.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agents.checkpoints import VALIDATION_BASELINES, eval_log_columns, read_validation_baselines
from agents.evaluation import fmt_pct_ci
from ttb_env.io import InputError, read_json


@dataclass
class Run:
    """One training run's validation curve: ``timesteps`` [-], ``a_w`` [m/s²], ``wall_s`` [s] (NaN where the
    log has no wall time), and the baselines' validation ``a_w`` [m/s²] (``refs``: name -> value)."""

    folder: Path
    timesteps: np.ndarray
    a_w: np.ndarray
    wall_s: np.ndarray
    refs: dict
    test: dict | None = None   # train.py's evaluation.json: policy -> per-episode records on the test seeds


def load_run(folder) -> Run:
    """The :class:`Run` of a ``train.py`` output folder (``InputError`` naming it when its log is missing)."""
    folder = Path(folder)
    log = folder / "eval_log.csv"
    if not log.exists():
        raise InputError(f"run = {str(folder)!r} is invalid: it has no eval_log.csv (trained with --eval-freq 0?)")
    data = eval_log_columns(log)
    names = tuple(data)
    if "timesteps" not in names or "a_w" not in names:
        raise InputError(f"run = {str(folder)!r} is invalid: its eval_log.csv has no timesteps/a_w columns")
    wall = data["wall_s"] if "wall_s" in names else np.full(len(data["timesteps"]), math.nan)
    refs_file = folder / VALIDATION_BASELINES
    refs = ({k: v["a_w"] for k, v in read_validation_baselines(refs_file).items()} if refs_file.exists() else {})
    test = read_json(folder / "evaluation.json", "evaluation.json") if (folder / "evaluation.json").exists() else None
    return Run(folder, data["timesteps"].astype(int), data["a_w"].astype(float), wall.astype(float), refs, test)


def test_vs(run: Run, reference: str = "skyhook", model: str = "final") -> float | None:
    """The paired a_w improvement of the run's final (``model="final"``: the ``(trained)`` row of train.py's
    ``evaluation.json``) or best-on-validation model (``"best"``) over ``reference`` on its held-out test
    episodes [%], or None without one."""
    if not run.test or reference not in run.test:
        return None
    tag = "(trained)" if model == "final" else "(best on validation"
    name = next((k for k in run.test if tag in k), None)
    if name is None:
        return None
    ref = {e["seed"]: e["a_w"] for e in run.test[reference]}
    return float(np.mean([100 * (1 - e["a_w"] / ref[e["seed"]]) for e in run.test[name] if e["seed"] in ref]))


def mean_ci(values, confidence: float = 0.95) -> tuple[float, float, float]:
    """Mean of ``values`` and its Student-t confidence interval ``(mean, low, high)`` (over training seeds:
    few, so t rather than a bootstrap); one value gives ``(v, v, v)``."""
    from scipy import stats

    v = np.asarray(values, float)
    m = float(v.mean())
    if v.size < 2:
        return m, m, m
    h = float(stats.t.ppf(0.5 + confidence / 2, v.size - 1) * v.std(ddof=1) / math.sqrt(v.size))
    return m, m - h, m + h


def curve(runs: list[Run], confidence: float = 0.95) -> dict:
    """The group's curve at the evaluation steps every run has: ``timesteps``, ``mean``, ``low``, ``high``
    (validation a_w [m/s²]) and ``wall_s`` (mean over the runs [s])."""
    steps = sorted(set.intersection(*(set(r.timesteps.tolist()) for r in runs)))
    if not steps:
        raise InputError("runs have no evaluation step in common: give runs of one configuration")
    rows = []
    for s in steps:
        vals = [r.a_w[r.timesteps == s][0] for r in runs]
        walls = [r.wall_s[r.timesteps == s][0] for r in runs]
        rows.append((s, *mean_ci(vals, confidence), float(np.mean(walls))))
    t, m, lo, hi, w = map(np.array, zip(*rows))
    return {"timesteps": t.astype(int), "mean": m, "low": lo, "high": hi, "wall_s": w}


def time_to_level(run: Run, level: float) -> tuple[int, float] | None:
    """``(timesteps, wall_s)`` of the run's first evaluation with ``a_w <= level`` [m/s²]; None if never."""
    hit = np.flatnonzero(run.a_w <= level)
    if hit.size == 0:
        return None
    i = int(hit[0])
    return int(run.timesteps[i]), float(run.wall_s[i])


#: issue 32's target: this share of skyhook's a_w improvement over passive
TARGET_SHARE = 0.9


def target_level(refs: dict, share: float = TARGET_SHARE) -> float | None:
    """The validation a_w [m/s²] at ``share`` of skyhook's improvement over passive (None without both levels)."""
    if "passive" not in refs or "skyhook" not in refs:
        return None
    return refs["passive"] - share * (refs["passive"] - refs["skyhook"])


def share_of_skyhook(run: Run, a_w: float) -> float | None:
    """``(a_w,passive - a_w) / (a_w,passive - a_w,skyhook)`` on the run's validation seeds [-]."""
    if "passive" not in run.refs or "skyhook" not in run.refs:
        return None
    return (run.refs["passive"] - a_w) / (run.refs["passive"] - run.refs["skyhook"])


def summary_table(groups: dict[str, list[Run]], reference: str = "skyhook") -> str:
    """Markdown: per group the seeds, the final and the best-so-far validation a_w (mean [95 % CI] over the
    seeds), the final one against ``reference``'s on the same seeds [%], the final model against
    ``reference`` on the held-out test episodes (:func:`test_vs`, mean [95 % CI] over the seeds) and per seed
    when it first reached ``reference``'s validation level (steps, wall time); the final and best share of
    skyhook's improvement over passive on the validation seeds, and when each seed first reached
    :data:`TARGET_SHARE` of it."""
    lines = [f"| agent | seeds | final validation a_w [m/s²] | best validation a_w [m/s²] | final vs {reference} | "
             f"test: final vs {reference} | test: best vs {reference} | reached {reference} (steps, wall) | "
             f"share of skyhook's gain: final, best | reached {TARGET_SHARE:.0%} of it (steps, wall) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, runs in groups.items():
        final = mean_ci([r.a_w[-1] for r in runs])
        best = mean_ci([r.a_w.min() for r in runs])
        vs = [100 * (1 - r.a_w[-1] / r.refs[reference]) for r in runs if reference in r.refs]
        vs_txt = fmt_pct_ci(mean_ci(vs)) if vs else "—"
        test_txt = []
        for model in ("final", "best"):
            tv = [t for t in (test_vs(r, reference, model) for r in runs) if t is not None]
            test_txt.append(fmt_pct_ci(mean_ci(tv)) if tv else "—")
        test_txt = " | ".join(test_txt)
        hits, target_hits = [], []
        for r in runs:
            t = time_to_level(r, r.refs[reference]) if reference in r.refs else None
            hits.append(_hit(t))
            level = target_level(r.refs)
            target_hits.append("—" if level is None else _hit(time_to_level(r, level)))
        shares = [(share_of_skyhook(r, r.a_w[-1]), share_of_skyhook(r, r.a_w.min())) for r in runs]
        share_txt = ("—" if shares[0][0] is None else
                     f"{_pct(mean_ci([f for f, _ in shares]))}, {_pct(mean_ci([b for _, b in shares]))}")
        lines.append(f"| {name} | {len(runs)} | {final[0]:.4f} [{final[1]:.4f}, {final[2]:.4f}] | "
                     f"{best[0]:.4f} [{best[1]:.4f}, {best[2]:.4f}] | {vs_txt} | {test_txt} | {'; '.join(hits)} | "
                     f"{share_txt} | {'; '.join(target_hits)} |")
    return "\n".join(lines)


def _hit(t) -> str:
    return "never" if t is None else (f"{t[0]} ({t[1]:.0f} s)" if math.isfinite(t[1]) else f"{t[0]}")


def _pct(ci) -> str:
    """A share (mean, low, high) as ``m % [l, h]`` (one seed: ``m %``)."""
    m, lo, hi = (100 * v for v in ci)
    return f"{m:.0f} %" if lo == hi else f"{m:.0f} % [{lo:.0f}, {hi:.0f}]"


def plot(groups: dict[str, list[Run]], path) -> None:
    """Validation a_w against environment steps and against wall time, mean and 95 % CI band per group, with
    the baselines' levels (atomic write)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ttb_env.io import atomic_save

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    refs, lo, hi = {}, math.inf, -math.inf
    for name, runs in groups.items():
        c = curve(runs)
        for a, x in ((ax[0], c["timesteps"]), (ax[1], c["wall_s"])):
            line, = a.plot(x, c["mean"], "o-", ms=3, label=f"{name} (n = {len(runs)})")
            a.fill_between(x, c["low"], c["high"], color=line.get_color(), alpha=0.2)
        refs.update(runs[0].refs)
        lo, hi = min(lo, c["low"].min()), max(hi, c["high"].max())
    styles = {"passive": ("0.4", "--"), "softest": ("tab:green", ":"), "skyhook": ("tab:purple", "-.")}
    for name, v in refs.items():
        col, ls = styles.get(name, ("k", "--"))
        for a in ax:
            a.axhline(v, color=col, ls=ls, lw=1, label=f"{name} ({v:.4f})" if a is ax[0] else None)
    level = target_level(refs)
    if level is not None:
        for a in ax:
            a.axhline(level, color="tab:red", ls=(0, (1, 3)), lw=1,
                      label=f"{TARGET_SHARE:.0%} of skyhook's gain ({level:.4f})" if a is ax[0] else None)
    # the range of the curves and of the best baseline (the others, far above, are in the legend)
    best = min(refs.values(), default=lo)
    lo, hi = min(lo, best), max(hi, best)
    pad = 0.15 * (hi - lo) + 1e-6
    for a in ax:
        a.set_ylim(lo - pad, hi + pad)
    ax[0].set_xlabel("environment steps")
    ax[1].set_xlabel("wall time of training [s]")
    for a in ax:
        a.set_ylabel("validation a_w [m/s²] (seeds 900-909)")
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=7)
    atomic_save(Path(path), lambda tmp: fig.savefig(tmp, dpi=110, format=Path(path).suffix.lstrip(".") or "png"))
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--group", nargs="+", action="append", metavar=("NAME", "RUN"), required=True,
                   help="a name and the run folders of one configuration (one per training seed)")
    p.add_argument("--plot", help="figure file (png, svg, pdf)")
    a = p.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        groups = {}
        for g in a.group:
            if len(g) < 2:
                raise InputError(f"--group {g[0]!r} is invalid: give a name and at least one run folder")
            groups[g[0]] = [load_run(f) for f in g[1:]]
        print(summary_table(groups))
        if a.plot:
            plot(groups, a.plot)
    except InputError as e:
        print(f"python -m agents.curves: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
