"""Run a suite for several policies (joblib locally, or Dask), aggregate with bootstrap confidence intervals.

The benchmark takes the policies it is given: either a mapping ``{name: policy}``, where each
value is a policy object (the SB3 ``predict`` interface) or a factory ``make(env) -> policy``,
or a list of *specs* (names, paths) with a ``loader(spec, env) -> policy`` that builds each in
the worker (picklable: a module-level function).  Loading baselines and trained models by name
is the caller's job (``agents.evaluation.load_policy``; ``ttb bench`` names it as its default
``--loader``): ``ttb_env`` does not import the ``agents`` package, which depends on it.
"""

from __future__ import annotations

import functools
import math
import sys

import numpy as np

from ..comfort import EN1990_BV
from ..io import NotApplicable
from ..rollout import rollout
from .metrics import ALL_METRICS, METRICS, OPTIONAL_METRICS, episode_metrics  # noqa: F401  (re-exported)
from .suites import BenchScenario, Suite

#: policies every improvement is paired against when they are in the results (passive, and the oracle)
REFERENCES = ("passive", "best-constant")


def policy_makers(policies, loader=None) -> dict:
    """``{name: make(env) -> policy}`` from the policies given to :func:`run_suite`.

    ``policies``: a mapping ``{name: policy object or factory(env)}``, or a sequence of specs
    (strings) turned into policies by ``loader(spec, env)``.
    """
    if isinstance(policies, dict):
        out = {}
        for k, v in policies.items():
            if hasattr(v, "predict") and not isinstance(v, type):
                v = _Given(v)
            elif not callable(v):
                raise ValueError(f"policy {k!r} = {v!r} is invalid: give a policy (with predict) or a factory(env)")
            out[str(k)] = v
        return out
    if loader is None:
        raise ValueError("policies given by name need loader(spec, env) -> policy (e.g. "
                         "agents.evaluation.load_policy), or pass a mapping {name: policy or factory(env)}")
    return {str(p): functools.partial(loader, p) for p in policies}


class _Given:
    """A factory that returns an already built policy (picklable when the policy is)."""

    def __init__(self, policy):
        self.policy = policy

    def __call__(self, env):
        return self.policy


def run_episode(name: str, make_policy, sc: BenchScenario, record: bool = False) -> dict:
    """One benchmark episode of the policy ``make_policy(env)`` on scenario ``sc``, reported as ``name``;
    returns its metrics (:func:`episode_metrics`, SI units; and the first car's body acceleration history
    ``t`` [s], ``body_acc`` [m/s²] if ``record``)."""
    env = sc.make_env()
    try:
        policy = make_policy(env)
    except NotApplicable as e:  # e.g. a model of two cars on a scenario of four: no episode
        env.close()
        return {"policy": name, "scenario": sc.name, "not_applicable": str(e)}
    ep = rollout(env, policy, sc.seed, sc.options)
    u = env.unwrapped
    out = {"policy": name, "scenario": sc.name}
    out.update(episode_metrics(ep.info, ep.ret))
    cost = getattr(policy, "last_cost", None)
    if cost is not None:  # a planner's (agents.ceiling): env steps, its sub-env steps, wall time [s], settings
        out["cost"] = cost
    if record:
        t, a = u.recorded_body_acceleration()
        out["t"], out["body_acc"] = t.tolist(), a[:, 0].tolist()
    env.close()
    return out


def run_suite(suite: Suite, policies, loader=None, backend: str = "joblib", n_jobs: int = -1,
              address: str | None = None, progress: bool = True, oracle=None) -> list[dict]:
    """Every (policy, scenario) episode, in a fixed order; the same seeds give the same numbers.

    ``policies`` and ``loader``: see :func:`policy_makers`.  ``backend="joblib"`` runs on local
    processes (``n_jobs``, -1 = all cores); ``"dask"`` submits the same tasks to a Dask cluster at
    ``address`` (or a local one when ``address`` is None).  ``oracle``: add the best-constant oracle's
    rows (policy ``best-constant``, :mod:`~ttb_env.benchmark.oracle`, one task per scenario: its whole
    grid in one vector env) after the policies' episodes: True (the default 5 x 7 grid), an
    :class:`~ttb_env.benchmark.oracle.OracleGrid` or ``"NKxNC"``; False: none; None: the suite's
    default (:attr:`Suite.oracle`).
    """
    from .oracle import ORACLE_NAME, as_grid, best_constant_episode

    makers = policy_makers(policies, loader)
    if ORACLE_NAME in makers:
        raise ValueError(f"policy name {ORACLE_NAME!r} is invalid: it is the oracle's row (pass oracle=True)")
    if backend not in ("joblib", "dask"):
        raise ValueError(f"backend = {backend!r} is invalid: valid values are 'joblib', 'dask'")
    grid = as_grid(suite.oracle if oracle is None else oracle)
    # the oracle's tasks (the longest) first, so that the pool is not left waiting on them at the end
    tasks = ([(best_constant_episode, (sc, grid)) for sc in suite.scenarios] if grid is not None else [])
    n_oracle = len(tasks)
    tasks += [(run_episode, (p, m, sc)) for p, m in makers.items() for sc in suite.scenarios]
    if backend == "joblib":
        from joblib import Parallel, delayed

        it = Parallel(n_jobs=n_jobs, return_as="generator")(delayed(f)(*args) for f, args in tasks)
        res = list(_progress(it, len(tasks), progress))
    else:
        try:
            from dask.distributed import Client, as_completed
        except ImportError as e:  # pragma: no cover - optional extra
            raise ValueError("backend = 'dask' needs the optional extra: pip install 'ttb_env[dask]'") from e
        client = Client(address) if address else Client(processes=True, n_workers=2, threads_per_worker=1)
        try:
            futs = [client.submit(f, *args, pure=False) for f, args in tasks]
            for _ in _progress(as_completed(futs), len(futs), progress):
                pass
            res = client.gather(futs)
        finally:
            client.close()
    res = list(res[n_oracle:]) + list(res[:n_oracle])
    skipped = [r for r in res if "not_applicable" in r]
    for r in skipped:
        print(f"ttb bench: policy {r['policy']!r} skipped on scenario {r['scenario']!r}: its spaces are not the "
              f"scenario's", file=sys.stderr)
    return [r for r in res if "not_applicable" not in r]


def _progress(it, total, show):
    if not show:
        yield from it
        return
    from tqdm import tqdm

    yield from tqdm(it, total=total, desc="episodes")


def bootstrap_ci(values, n_boot: int = 2000, seed: int = 0, confidence: float = 0.95):
    """Mean and percentile-bootstrap confidence interval of the mean (scipy.stats.bootstrap); NaN for all
    three when a value is missing (None or NaN) or there are none."""
    from scipy.stats import bootstrap

    v = np.array([np.nan if x is None else x for x in values], float)
    if v.size == 0 or not np.all(np.isfinite(v)):
        return math.nan, math.nan, math.nan
    if v.size < 2 or np.all(v == v[0]):
        return float(v.mean()), float(v.mean()), float(v.mean())
    res = bootstrap((v,), np.mean, n_resamples=n_boot, confidence_level=confidence, method="percentile",
                    random_state=np.random.default_rng(seed))
    return float(v.mean()), float(res.confidence_interval.low), float(res.confidence_interval.high)


def paired(eps, ref_eps, metric: str = "a_w") -> dict:
    """Paired comparison of ``eps`` with ``ref_eps`` on the scenarios both have: the improvement
    ``100 (1 - m / m_ref)`` [%] and the difference ``m - m_ref`` (units of the metric), each as mean and
    95 % bootstrap CI, and the number of pairs ``n``."""
    ref = {e["scenario"]: e for e in ref_eps}
    pairs = [(e[metric], ref[e["scenario"]][metric]) for e in eps if e["scenario"] in ref]
    return {"improvement_pct": bootstrap_ci([100 * (1 - m / r) for m, r in pairs]),
            "diff": bootstrap_ci([m - r for m, r in pairs]), "n": len(pairs)}


#: the row that bounds what a controller of the same elements can do (:mod:`agents.ceiling`), and the one that
#: "gap closed" starts from
CEILING, GAP_FROM = "ceiling", "skyhook"


def gap_closed(eps, from_eps, ceiling_eps, metric: str = "a_w", n_boot: int = 2000, seed: int = 0):
    """The share of the gap between ``from_eps`` (skyhook's episodes) and ``ceiling_eps`` (the ceiling's) that
    ``eps`` close, over the scenarios all three ran: ``sum(m_from - m) / sum(m_from - m_ceiling)`` [-] (1: the
    ceiling's level; 0: skyhook's; a ratio of paired sums, not a mean of per-episode ratios, whose gaps may be
    near 0), with a 95 % percentile-bootstrap CI over the scenarios, and the number of scenarios ``n``."""
    a = {e["scenario"]: e[metric] for e in from_eps}
    c = {e["scenario"]: e[metric] for e in ceiling_eps}
    rows = np.array([(a[e["scenario"]] - e[metric], a[e["scenario"]] - c[e["scenario"]]) for e in eps
                     if e["scenario"] in a and e["scenario"] in c], float).reshape(-1, 2)
    if len(rows) == 0 or not np.all(np.isfinite(rows)) or rows[:, 1].sum() <= 0.0:
        return {"gap_closed": (math.nan,) * 3, "n": len(rows)}
    ratio = rows[:, 0].sum() / rows[:, 1].sum()
    rng = np.random.default_rng(seed)
    pick = rng.integers(0, len(rows), (n_boot, len(rows)))
    num, den = rows[pick, 0].sum(axis=1), rows[pick, 1].sum(axis=1)
    boots = np.divide(num, den, out=np.full(n_boot, np.nan), where=den > 0)
    lo, hi = np.nanpercentile(boots, [2.5, 97.5])
    return {"gap_closed": (float(ratio), float(lo), float(hi)), "n": len(rows)}


def aggregate(episodes: list[dict], reference: str = "passive", references=REFERENCES) -> dict:
    """Per policy: mean and 95 % bootstrap CI of each metric (:data:`ALL_METRICS`; NaN where an episode
    lacks it), the paired improvement of ``a_w`` over ``reference`` [%] with its CI
    (``a_w_improvement_pct``), the paired comparisons of ``a_w`` against each policy of ``reference`` and
    ``references`` present in ``episodes`` (``paired[ref]``: :func:`paired`), the share of episodes at
    each EN 1990 comfort level and the share whose deck acceleration stays within 3.5 m/s²."""
    by = {}
    for e in episodes:
        by.setdefault(e["policy"], []).append(e)
    refs = [r for r in dict.fromkeys((reference, *references)) if r in by]
    out = {}
    for pol, eps in by.items():
        d = {k: bootstrap_ci([e.get(k) for e in eps]) for k in ALL_METRICS}
        d["paired"] = {r: paired(eps, by[r]) for r in refs}
        if reference in by:
            d["a_w_improvement_pct"] = d["paired"][reference]["improvement_pct"]
        levels = [e["en1990_level"] for e in eps]
        d["en1990_share"] = {lvl: levels.count(lvl) / len(levels) for lvl in list(EN1990_BV) + ["not acceptable"]}
        d["deck_acc_ok_share"] = sum(e["deck_acc_ok"] for e in eps) / len(eps)
        d["safety_violations"] = sum(bool(e.get("safety_violation", False)) for e in eps)
        d["n_episodes"] = len(eps)
        if CEILING in by and GAP_FROM in by:
            d["gap_closed"] = gap_closed(eps, by[GAP_FROM], by[CEILING])
        out[pol] = d
    return out


def fmt_ci(t, digits=4, missing="n/a"):
    m, lo, hi = t
    if not all(map(math.isfinite, (m, lo, hi))):
        return missing
    return f"{m:.{digits}g} [{lo:.{digits}g}, {hi:.{digits}g}]"
