"""Fixed, versioned comfort benchmark: suites, runner (joblib / Dask), the best-constant oracle, metrics with
bootstrap CIs, reports."""

from .oracle import (
    ORACLE_NAME,
    ConstantCommand,
    OracleGrid,
    best_constant_episode,
    grid_episodes,
)
from .runner import (
    aggregate,
    bootstrap_ci,
    episode_metrics,
    paired,
    policy_makers,
    run_episode,
    run_suite,
)
from .suites import SUITES, BenchScenario, Suite, get_suite, suite_names


def bench(suite_name, policies, out, backend="joblib", n_jobs=-1, address=None, loader=None, progress=True,
          oracle=None, stored=None):
    """Run ``suite_name`` for ``policies`` and write every output to ``out``; returns the episodes and
    the wall time [s].

    ``policies``: a mapping ``{name: policy or factory(env)}``, or names / model paths with
    ``loader(spec, env) -> policy`` (:func:`~ttb_env.benchmark.runner.policy_makers`).  ``oracle``: the
    best-constant oracle row (:func:`~ttb_env.benchmark.runner.run_suite`; None: the suite's default).
    ``stored``: the episodes of earlier runs of the same suite (``episodes.json``'s ``episodes``); the rows of
    policies not run now join the outputs (e.g. the clairvoyant ceiling's, an hour of CPU), paired as they are.
    """
    import time

    from .report import write_all

    suite = get_suite(suite_name)
    makers = policy_makers(policies, loader)
    names = list(makers)
    t0 = time.perf_counter()
    eps = run_suite(suite, makers, None, backend, n_jobs, address, progress, oracle)
    wall = time.perf_counter() - t0
    worst = None
    ref = "passive" if "passive" in names else names[0]
    ref_eps = [e for e in eps if e["policy"] == ref]
    if ref_eps:
        name = max(ref_eps, key=lambda e: e["a_w"])["scenario"]
        sc = next(s for s in suite.scenarios if s.name == name)
        hist = {p: run_episode(p, m, sc, record=True) for p, m in makers.items()}
        best = next((e for e in eps if e["policy"] == ORACLE_NAME and e["scenario"] == name), None)
        if best is not None:
            hist[ORACLE_NAME] = run_episode(ORACLE_NAME, ConstantCommand(best["u_k"], best["u_c"]), sc, record=True)
        worst = {"scenario": name, "episodes": hist}
    ran = {e["policy"] for e in eps}
    eps = eps + [e for e in (stored or []) if e["policy"] not in ran]
    write_all(suite, eps, out, worst, wall, ref)
    return eps, wall


__all__ = [
    "ORACLE_NAME",
    "SUITES",
    "BenchScenario",
    "ConstantCommand",
    "OracleGrid",
    "Suite",
    "aggregate",
    "bench",
    "best_constant_episode",
    "bootstrap_ci",
    "episode_metrics",
    "get_suite",
    "grid_episodes",
    "paired",
    "policy_makers",
    "run_episode",
    "run_suite",
    "suite_names",
]
