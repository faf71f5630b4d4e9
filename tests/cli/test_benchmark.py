"""Benchmark suites: reproducible, same numbers on joblib and on a local Dask cluster, sane aggregation;
the best-constant oracle equals single-env episodes of its setting and beats passive and softest."""

import functools
import hashlib
import json
import math

import numpy as np
import pytest

from agents.baselines import Passive
from agents.evaluation import comparison_table, load_policy
from ttb_env.benchmark import (
    ORACLE_NAME,
    SUITES,
    ConstantCommand,
    OracleGrid,
    aggregate,
    best_constant_episode,
    bootstrap_ci,
    get_suite,
    grid_episodes,
    run_episode,
    run_suite,
)
from ttb_env.benchmark.oracle import constant_action
from ttb_env.benchmark.report import leaderboard
from ttb_env.benchmark.suites import (
    LINE_V1_ID,
    STANDARD_V1_SEED0,
    VIADUCT_V1_ID,
    mixed_line,
)
from ttb_env.cli import main

KEYS = ("a_w", "body_acc_peak", "sperling_wz", "bridge_acc_peak_en1990", "max_stroke", "min_contact_force",
        "return")


def _numbers(eps):
    return [(e["policy"], e["scenario"]) + tuple(e[k] for k in KEYS) for e in eps]


def test_suites_are_fully_specified_and_varied():
    std = get_suite("standard")
    names = [s.name for s in std.scenarios]
    assert len(names) == len(set(names))
    assert {s.irregularity for s in std.scenarios} >= {"german-low", "german-high"}
    assert {s.env_kwargs.get("bridge_lb", 20.0) for s in std.scenarios} == {20.0, 30.0}
    assert len({s.speed for s in std.scenarios}) >= 5
    assert len({s.irregularity_seed for s in std.scenarios}) == len(std.scenarios)
    with pytest.raises(ValueError, match="suite"):
        get_suite("huge")


#: digests of the released suites' scenarios: a released suite never changes (a change is a new version)
RELEASED = {"smoke-v0": "b743739fb403217121b4466029711348abced63346cdcb2b27bc4c860be8923e",
            "standard-v0": "0a9ebfe965842074c138f800ca80eea8f2ee354bda31f19ee016e051513c993e",
            "lines-v0": "ea7f437603e02965c65f2aff38f09d27f2543a1b6e6bf280ebb760294ed0208a",
            "standard-v1": "d532e7e261de68a249868e4aa1212ad3bacc68cd447cf88e11f93f8fa1d8891f",
            "standard-v2": "f0115f16c8a17b45d7e3b3599d35781e02b7f978d94482be1bd38b8e14bf8859",
            "standard-v3": "11adccd89a60ca4a912399ff65d51bdd7798496199de2e7563229351c9e05b1a"}
WITH_ORACLE = ("standard-v1", "standard-v2", "standard-v3")  #: suites whose board has the best-constant oracle


def test_released_suites_never_change():
    for sid, digest in RELEASED.items():
        s = get_suite(sid)
        assert s.id == sid and s.oracle == (sid in WITH_ORACLE)
        got = hashlib.sha256(json.dumps([sc.to_dict() for sc in s.scenarios], sort_keys=True, default=str).encode())
        assert got.hexdigest() == digest, sid
    assert get_suite("standard") is get_suite("standard-v0") and get_suite("lines") is get_suite("lines-v0")


def test_standard_v1_is_lines_with_fixed_unused_seeds_and_json_toml_data():
    import tomli_w

    from ttb_env.line import line_from_dict
    from ttb_env.seeds import seed_range

    s = get_suite("standard-v1")
    assert s.id == "standard-v1" and s.oracle and 16 <= len(s.scenarios) <= 24
    names = [sc.name for sc in s.scenarios]
    assert len(set(names)) == len(names)
    assert {sc.env_id for sc in s.scenarios} == {LINE_V1_ID, VIADUCT_V1_ID}
    assert {sc.irregularity for sc in s.scenarios} == {"german-low", "german-high", "fra-5"}
    assert {48.6, 72.9} <= {sc.speed for sc in s.scenarios if sc.env_id == VIADUCT_V1_ID}
    assert max(sc.speed for sc in s.scenarios) >= 88.0
    assert {sc.env_kwargs.get("n_vehicles", 2) for sc in s.scenarios} == {2, 4}
    seeds = [sc.seed for sc in s.scenarios] + [sc.irregularity_seed for sc in s.scenarios]
    assert min(seeds) >= STANDARD_V1_SEED0 and all(seed_range(x) == "test" for x in seeds)
    assert len({sc.seed for sc in s.scenarios}) == len(s.scenarios)
    others = [sc for sc in s.scenarios if isinstance(sc.env_kwargs.get("line"), dict)]
    assert others and line_from_dict(others[0].env_kwargs["line"]) == mixed_line()
    assert others[0].make_kwargs()["line"] == mixed_line()
    for sc in s.scenarios:  # plain data: JSON and TOML
        json.dumps(sc.to_dict())
        tomli_w.dumps({k: v for k, v in sc.to_dict().items() if v is not None})
        json.dumps(sc.full_config())


def test_oracle_grid_validation():
    g = OracleGrid()
    assert len(g.u_k) == 5 and len(g.u_c) == 7 and (0.0, 0.0) in g.points and (-1.0, -1.0) in g.points
    assert OracleGrid.parse("3x2").points == [(k, c) for k in (-1.0, 0.0, 1.0) for c in (-1.0, 1.0)]
    assert OracleGrid.regular(1, 1).points == [(0.0, 0.0)]
    for bad, match in (("5", "oracle grid"), ("ax7", "oracle grid"), ("0x7", "n_k = 0"), ("5x200", "n_c = 200")):
        with pytest.raises(ValueError, match=match):
            OracleGrid.parse(bad)
    with pytest.raises(ValueError, match=r"u_k value 2.0 .*\[-1, 1\]"):
        OracleGrid(u_k=(0.0, 2.0))
    with pytest.raises(ValueError, match="u_c = \\(\\) is invalid"):
        OracleGrid(u_c=())
    with pytest.raises(ValueError, match="oracle = 3"):
        run_suite(SUITES["smoke"], ["passive"], load_policy, oracle=3, progress=False)
    with pytest.raises(ValueError, match="best-constant"):
        run_suite(SUITES["smoke"], {ORACLE_NAME: Passive.from_env}, oracle=False, progress=False)


def test_oracle_equals_single_env_episodes_and_beats_passive_and_softest():
    sc = SUITES["smoke"].scenarios[1]            # the 30 m span at its resonance, German high
    grid = OracleGrid.regular(3, 3)              # holds passive (0, 0) and softest (-1, -1)
    rows = grid_episodes(sc, grid)
    assert [(r["u_k"], r["u_c"]) for r in rows] == grid.points
    for r in (rows[0], rows[4], rows[7]):        # (-1, -1), (0, 0), (1, 0): single envs with that constant action
        e = run_episode("c", ConstantCommand(r["u_k"], r["u_c"]), sc)
        for k in ("a_w", "body_acc_peak", "sperling_wz", "max_stroke", "min_contact_force", "return"):
            assert math.isclose(r[k], e[k], rel_tol=1e-9, abs_tol=1e-12), (r["u_k"], r["u_c"], k)
    best = best_constant_episode(sc, grid)
    assert best["policy"] == ORACLE_NAME and best["a_w"] == min(r["a_w"] for r in rows if not r["safety_violation"])
    assert best["oracle_grid"]["a_w"] == np.array([r["a_w"] for r in rows]).reshape(3, 3).tolist()
    env = sc.make_env()
    obs, _ = env.reset(seed=sc.seed, options=sc.options)
    softest = load_policy("softest", env)
    assert np.array_equal(softest.predict(obs)[0], constant_action(env, -1.0, -1.0))   # softest is on the grid
    for name in ("passive", "softest"):
        e = run_episode(name, functools.partial(load_policy, name), sc)
        assert best["a_w"] <= e["a_w"] * (1 + 1e-9), name


def test_oracle_on_a_standard_v1_scenario_with_actuator_dynamics_and_the_new_metrics():
    sc = next(s for s in get_suite("standard-v1").scenarios if s.env_id == VIADUCT_V1_ID and s.speed == 88.0)
    rows = grid_episodes(sc, OracleGrid(u_k=(0.0,), u_c=(-1.0, 0.5)))
    e = run_episode("c", ConstantCommand(0.0, 0.5), sc)
    for k in ("a_w", "nmv_z", "wheel_unloading", "bump_stop_impacts", "max_stroke", "return"):
        assert e[k] is not None and math.isclose(rows[1][k], e[k], rel_tol=1e-9, abs_tol=1e-12), k


def test_smoke_suite_reproducible_and_cli_outputs(tmp_path):
    suite = SUITES["smoke"]
    a = run_suite(suite, ["passive", "skyhook"], load_policy, n_jobs=2, progress=False)
    b = run_suite(suite, ["passive", "skyhook"], load_policy, n_jobs=1, progress=False)
    assert _numbers(a) == _numbers(b)
    # the benchmark takes the policies it is given: a factory gives the same episodes as a name + loader
    c = run_suite(suite, {"passive": Passive.from_env}, n_jobs=1, progress=False)
    assert _numbers(c) == [n for n in _numbers(a) if n[0] == "passive"]
    with pytest.raises(ValueError, match="loader"):
        run_suite(suite, ["passive"], progress=False)
    agg = aggregate(a)
    assert agg["passive"]["a_w_improvement_pct"][0] == 0.0
    assert all(np.isfinite(agg[p]["a_w"][0]) for p in agg)
    out = tmp_path / "res"
    assert main(["bench", "--suite", "smoke", "--policy", "passive", "--policy", "skyhook", "--out", str(out),
                 "--no-progress", "--n-jobs", "2", "--oracle", "--oracle-grid", "2x2"]) == 0
    for f in ("episodes.json", "episodes.csv", "summary.json", "leaderboard.md", "a_w_by_scenario.png",
              "worst_scenario.png"):
        assert (out / f).exists(), f
    eps = json.loads((out / "episodes.json").read_text())["episodes"]
    assert _numbers([e for e in eps if e["policy"] != ORACLE_NAME]) == _numbers(a)
    best = [e for e in eps if e["policy"] == ORACLE_NAME]
    assert [e["scenario"] for e in best] == [sc.name for sc in suite.scenarios]
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["oracle"]) == {sc.name for sc in suite.scenarios}
    assert set(summary["policies"]["skyhook"]["paired"]) == {"passive", ORACLE_NAME}
    header = (out / "episodes.csv").read_text().splitlines()[0].split(",")
    assert {"u_k", "u_c", "nmv_z", "bump_stop_impacts", "wheel_unloading"} <= set(header)
    assert "oracle_grid" not in header
    board = (out / "leaderboard.md").read_text()
    assert f"a_w vs {ORACLE_NAME}" in board and "N_MV z" in board and "ΔQ/Q0" in board
    for bad in (["--oracle-grid", "5by7"], ["--suite", "standard-v9"]):
        with pytest.raises(SystemExit) as e:
            main(["bench", "--suite", "smoke", "--policy", "passive", "--out", str(out), *bad])
        assert e.value.code == 2
    with pytest.raises(SystemExit) as e:   # a loader that does not exist fails before any episode runs
        main(["bench", "--suite", "smoke", "--policy", "passive", "--out", str(out), "--loader", "agents.nope:f"])
    assert e.value.code == 2
    # --stored: an earlier run's rows of other policies join this run's outputs, as they were
    out2 = tmp_path / "res2"
    assert main(["bench", "--suite", "smoke", "--policy", "passive", "--out", str(out2), "--no-progress",
                 "--n-jobs", "1", "--no-oracle", "--stored", str(out / "episodes.json")]) == 0
    eps2 = json.loads((out2 / "episodes.json").read_text())["episodes"]
    assert _numbers([e for e in eps2 if e["policy"] in ("passive", "skyhook")]) == _numbers(a)
    assert "skyhook" in (out2 / "leaderboard.md").read_text()
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"suite": "standard-v2", "episodes": []}))
    with pytest.raises(SystemExit) as e:   # another suite's episodes: refused, naming the file
        main(["bench", "--suite", "smoke", "--policy", "passive", "--out", str(out2), "--stored", str(other)])
    assert e.value.code == 2


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_numbers():
    pytest.importorskip("dask.distributed")
    from dask.distributed import LocalCluster

    suite = SUITES["smoke"]
    local = run_suite(suite, ["passive"], load_policy, n_jobs=1, progress=False, oracle="2x2")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        remote = run_suite(suite, ["passive"], load_policy, backend="dask", address=cluster.scheduler_address,
                           progress=False, oracle="2x2")
    assert _numbers(remote) == _numbers(local)
    assert [(e["u_k"], e["u_c"]) for e in remote if e["policy"] == ORACLE_NAME] == \
        [(e["u_k"], e["u_c"]) for e in local if e["policy"] == ORACLE_NAME]


def _ep(policy, scenario, a_w, **kw):
    e = {"policy": policy, "scenario": scenario, "a_w": a_w, "body_acc_peak": 0.1, "body_acc_rms": 0.05,
         "sperling_wz": 1.5, "bridge_acc_peak_en1990": 1.0, "max_stroke": 0.01, "min_contact_force": 6e4,
         "control_effort": 0.1, "return": -1.0, "en1990_level": "very good", "deck_acc_ok": True}
    e.update(kw)
    return e


def test_aggregate_pairs_against_passive_and_the_oracle_and_missing_metrics_are_blank():
    eps = []
    for i, aw in enumerate((0.10, 0.20, 0.30, 0.40)):
        sc = f"s{i}"
        eps += [_ep("passive", sc, aw), _ep("skyhook", sc, 0.5 * aw, nmv_z=1.2, bump_stop_impacts=0.0),
                _ep(ORACLE_NAME, sc, 0.6 * aw, u_k=-1.0, u_c=-1.0, oracle_n_safe=4,
                    oracle_grid={"u_k": [-1.0, 1.0], "u_c": [-1.0, 1.0]})]
    agg = aggregate(eps)
    sky = agg["skyhook"]
    assert sky["a_w_improvement_pct"] == sky["paired"]["passive"]["improvement_pct"]
    assert sky["paired"]["passive"]["improvement_pct"][0] == pytest.approx(50.0)
    assert sky["paired"][ORACLE_NAME]["improvement_pct"][0] == pytest.approx(100 * (1 - 0.5 / 0.6))
    m, lo, hi = sky["paired"][ORACLE_NAME]["diff"]
    assert m == pytest.approx(-0.1 * 0.25) and lo <= m <= hi < 0
    assert sky["nmv_z"][0] == pytest.approx(1.2)
    assert all(math.isnan(x) for x in agg["passive"]["nmv_z"])            # the env did not report it
    assert all(math.isnan(x) for x in agg["passive"]["wheel_unloading"])
    board = leaderboard(SUITES["smoke"], eps)
    row = next(r for r in board.splitlines() if r.startswith("| ") and "`passive`" in r and "|---" not in r)
    assert "—" in row
    assert "| s0 | -1 | -1 |" in board                                    # the oracle's setting per scenario
    # the evaluation table has the same columns, blank where missing
    res = {"passive": [dict(e, seed=i, speed=70.0) for i, e in enumerate(eps) if e["policy"] == "passive"],
           "skyhook": [dict(e, seed=i, speed=70.0) for i, e in enumerate(eps) if e["policy"] == "skyhook"]}
    table = comparison_table(res)
    assert "N_MV z" in table and "bump-stop impacts" in table and "ΔQ/Q0" in table and "max stroke" in table
    assert "1.200 ± 0.000" in table and "—" in table
    rows = table.splitlines()
    assert len({r.count("|") for r in rows}) == 1                 # header, separator and rows: same cells
    assert "a_w vs skyhook [95 % CI]" in rows[0] and "| +0.0 % [+0.0, +0.0] |" in rows[-1]


def test_bootstrap_ci_brackets_the_mean():
    rng = np.random.default_rng(0)
    v = rng.normal(1.0, 0.2, 50)
    m, lo, hi = bootstrap_ci(v)
    assert lo < m < hi and abs(m - v.mean()) < 1e-12
    assert hi - lo < 0.2  # ~ 4 sigma / sqrt(50)
    assert bootstrap_ci([2.0, 2.0]) == (2.0, 2.0, 2.0)
    assert all(math.isnan(x) for x in bootstrap_ci([1.0, None, 2.0]))
    assert all(math.isnan(x) for x in bootstrap_ci([]))


def test_train_py_oracle_per_seed_is_the_best_single_env_episode_of_its_grid():
    """agents.evaluation.best_constant (train.py's oracle row): (seed, point) episodes batched across seeds,
    each equal to the single env's episode of that constant command; per seed the lowest a_w is kept."""
    import gymnasium as gym

    from agents.evaluation import best_constant, evaluate

    env_id, kw = "ttb_env/TrainTrackBridge-v1", {"mr": 8, "irregularity_components": 200}
    grid = OracleGrid(u_k=(-1.0, 0.0), u_c=(-1.0, 0.5))
    seeds = [1000, 1001]
    best = best_constant(env_id, seeds, grid, kw, batch=3)      # chunks that straddle the two seeds
    env = gym.make(env_id, **kw)
    for s, b in zip(seeds, best):
        per = [evaluate(ConstantCommand(k, c)(env), env_id, [s], kw, batch=1)[0] for k, c in grid.points]
        j = int(np.argmin([e["a_w"] for e in per]))
        assert (b["seed"], b["u_k"], b["u_c"]) == (s, *grid.points[j])
        assert math.isclose(b["a_w"], per[j]["a_w"], rel_tol=1e-9) and math.isclose(b["return"], per[j]["return"],
                                                                                   rel_tol=1e-9)


def test_gap_closed_is_the_paired_share_of_the_gap():
    from ttb_env.benchmark.runner import gap_closed

    sky = [{"scenario": s, "a_w": a} for s, a in (("a", 1.0), ("b", 2.0), ("c", 3.0))]
    ceil = [{"scenario": s, "a_w": a} for s, a in (("a", 0.9), ("b", 1.8))]  # (no "c": not paired)
    half = [{"scenario": s, "a_w": a} for s, a in (("a", 0.95), ("b", 1.9), ("c", 0.0))]
    g = gap_closed(half, sky, ceil)
    assert g["n"] == 2 and g["gap_closed"][0] == pytest.approx(0.5)
    assert g["gap_closed"][1] == pytest.approx(0.5) == g["gap_closed"][2]  # (each scenario closes half)
    assert gap_closed(ceil, sky, ceil)["gap_closed"][0] == pytest.approx(1.0)
    assert gap_closed(sky, sky, ceil)["gap_closed"][0] == 0.0
    worse = [{"scenario": s, "a_w": a} for s, a in (("a", 1.1), ("b", 2.2))]
    assert gap_closed(worse, sky, ceil)["gap_closed"][0] == pytest.approx(-1.0)
    assert all(math.isnan(x) for x in gap_closed(half, sky, sky)["gap_closed"])  # (no gap: undefined)


def test_standard_v2_is_standard_v1_on_the_v2_ids():
    import gymnasium as gym

    v1, v2 = get_suite("standard-v1"), get_suite("standard-v2")
    assert v2.id == "standard-v2" and v2.oracle and len(v2.scenarios) == len(v1.scenarios)
    for a, b in zip(v1.scenarios, v2.scenarios):
        assert b.env_id == a.env_id[:-2] + "v2" and gym.spec(b.env_id) is not None
        assert (a.name, a.speed, a.irregularity, a.irregularity_seed, a.seed, a.env_kwargs) == \
            (b.name, b.speed, b.irregularity, b.irregularity_seed, b.seed, b.env_kwargs)


def test_stored_rows_of_the_same_rides_are_the_planners_only(tmp_path):
    """standard-v3 rides standard-v2's episodes (only the observed preview differs): a stored standard-v2 run gives
    its planner rows (with a cost) and nothing else; a run of other rides is refused, naming the file."""
    from ttb_env.benchmark import get_suite
    from ttb_env.cli.bench import read_stored

    v3 = get_suite("standard-v3")
    assert "standard-v2" in v3.same_rides
    v2_scenarios = {s.name: s for s in get_suite("standard-v2").scenarios}
    for s in v3.scenarios:  # the same rides: only the id's version (its observation) differs
        o = v2_scenarios[s.name]
        assert (s.speed, s.irregularity, s.irregularity_seed, s.seed, s.env_kwargs) == \
            (o.speed, o.irregularity, o.irregularity_seed, o.seed, o.env_kwargs)
        assert s.env_id.replace("-v3", "-v2") == o.env_id
    name = v3.scenarios[0].name
    path = tmp_path / "episodes.json"
    rows = [{"policy": "ceiling", "scenario": name, "a_w": 0.03, "cost": {"env_steps": 1}},
            {"policy": "preview-sh", "scenario": name, "a_w": 0.04}]
    path.write_text(json.dumps({"suite": "standard-v2", "episodes": rows}))
    got = read_stored(path, v3)
    assert [(e["policy"], e["stored_from"]) for e in got] == [("ceiling", "standard-v2")]
    assert read_stored(path, get_suite("standard-v2")) == rows  # (its own suite: every row, as it was)
    path.write_text(json.dumps({"suite": "standard-v2", "episodes": rows[1:]}))
    with pytest.raises(ValueError, match="no planner rows"):
        read_stored(path, v3)
    path.write_text(json.dumps({"suite": "standard-v1", "episodes": rows}))
    with pytest.raises(ValueError, match=r"--stored = .*episodes.json.* is invalid: not the episodes.json of a "
                                         r"standard-v3 run or of standard-v2"):
        read_stored(path, v3)
