"""``ttb bench``: a benchmark suite for several policies; JSON, CSV, leaderboard and plots.

The benchmark (:mod:`ttb_env.benchmark`) takes the policies it is given; this command turns the
``--policy`` names and model files into policies with ``--loader MODULE:FUNCTION``, a picklable
``f(spec, env) -> policy`` imported by name when the command runs.  The default is the
project's loader of baselines and SB3 models, ``agents.evaluation:load_policy`` (the ``agents``
package sits above ``ttb_env``; nothing in ``ttb_env`` imports it).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

DEFAULT_LOADER = "agents.evaluation:load_benchmark_policy"


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``bench`` on the ``ttb`` parser's ``subparsers``."""
    b = subparsers.add_parser("bench", help="run a benchmark suite for several policies; JSON, CSV, leaderboard, plots")
    b.add_argument("--suite", default="standard-v3",
                   help="suite: standard-v3 (the default: standard-v1's scenarios on the v3 ids, 100 m of the track "
                        "ahead observed; the gap closed to the ceiling where it runs), standard-v2 (the same on the v2 "
                        "ids, 50 m ahead), standard-v1 (lines, the v1 ids, the "
                        "best-constant oracle), smoke, standard (= standard-v0), lines, or an id such as lines-v0 "
                        "(default %(default)s)")
    b.add_argument("--policy", action="append", required=True,
                   help="a policy name of the loader (the default's: agents.evaluation.policies_by_name(), e.g. passive, softest, "
                        "skyhook, sh-add, ceiling) or an SB3 model .zip; repeat for several")
    b.add_argument("--out", default="results", help="output folder (default %(default)s)")
    b.add_argument("--backend", choices=["joblib", "dask"], default="joblib")
    b.add_argument("--address", help="Dask scheduler address (backend dask; default: a local cluster)")
    b.add_argument("--n-jobs", type=int, default=-1, help="joblib processes (-1 = all cores)")
    b.add_argument("--no-progress", action="store_true")
    b.add_argument("--oracle", action=argparse.BooleanOptionalAction, default=None,
                   help="add the best-constant oracle row (per scenario, the constant (u_k, u_c) of a grid with the "
                        "lowest a_w; default: the suite's choice, on for standard-v1, -v2 and -v3)")
    b.add_argument("--oracle-grid", default="5x7", metavar="NKxNC",
                   help="the oracle's grid: NK stiffness x NC damping commands evenly spaced over [-1, 1], each "
                        "in [1, 101] (default %(default)s)")
    b.add_argument("--stored", action="append", default=[], metavar="EPISODES_JSON",
                   help="the episodes.json of an earlier run of the same suite: its rows of policies not run now "
                        "join the leaderboard (e.g. the ceiling's, an hour of CPU); repeat for several")
    b.add_argument("--loader", default=DEFAULT_LOADER, metavar="MODULE:FUNCTION",
                   help="turns each --policy into a policy, called as FUNCTION(spec, env) in the workers "
                        "(default %(default)s: the baselines and SB3 models; SB3 model files hold cloudpickled "
                        "objects: trusted files only)")
    b.add_argument("--allow-pickle", action="store_true",
                   help="let the loader read a model's older vecnormalize.pkl (passes allow_pickle=True; unpickling "
                        "runs code: trusted files only)")
    b.set_defaults(func=run)
    return b


def load_loader(name: str):
    """The function named ``"module:function"`` (imported now, so that a typo fails before any episode runs)."""
    mod, sep, fn = name.partition(":")
    if not sep or not mod or not fn:
        raise ValueError(f"--loader = {name!r} is invalid: give MODULE:FUNCTION, e.g. {DEFAULT_LOADER}")
    try:
        return getattr(importlib.import_module(mod), fn)
    except (ImportError, AttributeError) as e:
        raise ValueError(f"--loader = {name!r} is invalid: {e}") from None


def read_stored(path, suite) -> list:
    """The episodes of ``path`` (an ``episodes.json`` of ``ttb bench``), refused unless of ``suite`` and its
    scenarios (a clear error naming the file).  From a suite of the same rides (``suite.same_rides``: only the
    observation differs) only the planners' rows are taken, those with a ``cost`` (:mod:`agents.ceiling`: they act
    on the env's state through snapshots, not on its observation), marked ``stored_from`` that suite."""
    from ..io import read_json

    data = read_json(Path(path), "--stored")
    of = data.get("suite") if isinstance(data, dict) else None
    if of not in (suite.id, *suite.same_rides) or not isinstance(data.get("episodes"), list):
        also = f" or of {', '.join(suite.same_rides)} (the same rides)" if suite.same_rides else ""
        raise ValueError(f"--stored = {str(path)!r} is invalid: not the episodes.json of a {suite.id} run{also} "
                         f"(its suite: {of!r})")
    names = {s.name for s in suite.scenarios}
    bad = sorted({e.get("scenario") for e in data["episodes"]} - names)
    if bad:
        raise ValueError(f"--stored = {str(path)!r} is invalid: scenarios {bad[:3]} are not {suite.id}'s")
    if of == suite.id:
        return data["episodes"]
    rows = [{**e, "stored_from": of} for e in data["episodes"] if "cost" in e]
    if not rows:
        raise ValueError(f"--stored = {str(path)!r} is invalid: a {of} run holds no planner rows (with a cost) "
                         f"that stand for {suite.id}'s; other policies observe what differs between the two")
    return rows


def check_policies(suite_name: str, policies, loader) -> None:
    """Load every policy once in this process, on the suite's first scenario, so that a bad name or
    model file (or a model of another env) is one clear error before any worker starts."""
    from ..benchmark import get_suite

    from ..io import NotApplicable

    sc = get_suite(suite_name).scenarios[0]
    env = sc.make_env()
    try:
        for spec in policies:
            try:
                loader(spec, env)
            except NotApplicable:  # (another scenario's spaces may be its own: skipped per scenario)
                pass
    finally:
        env.close()


def run(a) -> int:
    """Run the suite for the policies of the parsed arguments ``a``; print the leaderboard."""
    import functools

    from ..benchmark import OracleGrid, bench, get_suite
    from ..io import check_output_folder

    check_output_folder(a.out, "--out")
    if a.n_jobs == 0:
        raise ValueError("--n-jobs = 0 is invalid: valid is an integer >= 1, or negative (-1 = all cores, joblib)")
    suite = get_suite(a.suite)
    try:
        grid = OracleGrid.parse(a.oracle_grid)
    except ValueError:
        raise ValueError(f"--oracle-grid = {a.oracle_grid!r} is invalid: give NKxNC, e.g. 5x7, with NK and NC "
                         f"integers in [1, 101]") from None
    oracle = grid if (suite.oracle if a.oracle is None else a.oracle) else False
    loader = load_loader(a.loader)
    if a.allow_pickle:
        loader = functools.partial(loader, allow_pickle=True)
    check_policies(a.suite, a.policy, loader)
    stored = [e for path in a.stored for e in read_stored(path, suite)]
    eps, wall = bench(a.suite, a.policy, a.out, a.backend, a.n_jobs, a.address, loader=loader,
                      progress=not a.no_progress, oracle=oracle, stored=stored)
    print((Path(a.out) / "leaderboard.md").read_text())
    print(f"{len(eps)} episodes in {wall:.1f} s; results in {a.out}", file=sys.stderr)
    return 0
