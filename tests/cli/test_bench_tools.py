"""The speed tools of benchmarks/ (bench_batched.py and bench_training.py have their own files): each runs on a tiny
case and prints or returns its figures with their ratios against the run's baseline; bad options are named."""

import json
import math
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))

import bench_env  # noqa: E402
import bench_fem  # noqa: E402
import bench_line  # noqa: E402
import bench_scaling  # noqa: E402
import bench_snapshot  # noqa: E402
import bench_solver  # noqa: E402
import compare_builds  # noqa: E402
import stress_envs  # noqa: E402


def _positive(x) -> bool:
    return isinstance(x, float) and math.isfinite(x) and x > 0


def test_bench_env_tiny_run(tmp_path, capsys):
    path = tmp_path / "env.json"
    res = bench_env.main(["--duration", "0.02", "--ids", "ttb_env/TrainTrackBridge-v0", "--sb3-sizes", "1",
                          "--batch-sizes", "2", "--no-subproc", "--parallel-sizes", "--json", str(path)])
    rows = res["ids"]["ttb_env/TrainTrackBridge-v0"]["rows"]
    assert [r["setup"] for r in rows][:2] == ["single env", "SB3 DummyVecEnv"]
    assert [r["n"] for r in rows] == [1, 1, 2]
    assert all(_positive(r["rate"]) for r in rows) and rows[0]["ratio"] == 1.0   # the baseline is the first row
    assert all(r["ratio"] == pytest.approx(r["rate"] / rows[0]["rate"]) for r in rows)
    assert json.loads(path.read_text())["ids"]["ttb_env/TrainTrackBridge-v0"]["rows"][2]["n"] == 2
    assert "| batched" in capsys.readouterr().out


def test_bench_solver_tiny_run(capsys):
    res = bench_solver.main(["--repeat", "1", "--cases", "1", "--speed", "120"])
    (case,) = res.values()
    assert case["steps"] > 0 and all(_positive(case[k]) for k in ("exact_s", "fast_s", "baseline_s"))
    assert case["fast_ratio"] == pytest.approx(case["fast_s"] / case["baseline_s"])
    assert "paper-sprung 120 m/s mb=mr=8" in capsys.readouterr().out


def test_bench_fem_tiny_run(capsys):
    res = bench_fem.main(["--repeat", "1", "--h", "2.0"])
    assert sorted(res) == ["paper-car", "paper-sprung"]
    for r in res.values():
        assert _positive(r["ratio"]) and r["ratio"] == pytest.approx(r["fe_s"] / r["cms_s"])
        # the two independent solvers agree on the bridge (the rail differs with mr = 8: the module's note)
        assert r["fe"]["bridge_midspan_displacement_max"] == pytest.approx(r["cms"]["bridge_midspan_displacement_max"],
                                                                           rel=0.02)
    assert "FE / CMS passage time ratio" in capsys.readouterr().out


def test_bench_line_tiny_run(monkeypatch, capsys):
    monkeypatch.setattr(bench_line, "LENGTHS", (0.5, 1.0))
    res = bench_line.main(["--steps", "20", "--rounds", "1"])
    assert res["TrainTrackBridge-v0"]["cost_ratio"] == 1.0 and res["TrainTrackBridge-v0"]["length_m"] is None
    lengths = [res[f"{km:g} km"]["length_m"] for km in bench_line.LENGTHS]
    assert lengths == sorted(lengths) and lengths[0] > 0
    assert all(_positive(r["steps_per_s"]) and _positive(r["cost_ratio"]) for r in res.values())
    assert "cost / default env" in capsys.readouterr().out


def test_bench_snapshot_tiny_run(capsys):
    med = bench_snapshot.main(["--rounds", "1", "--reps", "8", "--vector", "2"])
    assert sorted(med) == ["full", "lean", "step", "vec_set", "vec_step"] and all(_positive(v) for v in med.values())
    assert "steps" in capsys.readouterr().out


def test_bench_scaling_tiny_sweep(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(bench_scaling, "SWEEPS", {"mr": [8, 12, 16]})
    path = tmp_path / "scaling.json"
    res = bench_scaling.main(["--duration", "0.01", "--batch", "2", "--json", str(path)])
    rows = res["mr"]
    assert [r["mr"] for r in rows] == [8, 12, 16] and all(r["auto"] in ("direct", "woodbury") for r in rows)
    assert all(_positive(r[k]) for r in rows for k in ("single", "batched_per_env", "batched_woodbury", "batched_direct"))
    assert math.isfinite(res["mr_exponent"]["single"]) and math.isfinite(res["mr_exponent"]["batched"])
    assert json.loads(path.read_text())["mr"][2]["mr"] == 16
    assert "growth exponent" in capsys.readouterr().out


def test_compare_builds_child_measures_this_tree():
    assert _positive(compare_builds.child("ttb_env/TrainTrackBridge-v0", runs=1, seconds=0.02))


@pytest.mark.parametrize("argv, name", [([], "--base"), (["--base", "HEAD", "--rounds", "0"], "--rounds"),
                                        (["--base", "HEAD", "--num-envs", "-1"], "--num-envs")])
def test_compare_builds_bad_options(argv, name, capsys):
    with pytest.raises(SystemExit) as e:
        compare_builds.main(argv)
    assert e.value.code == 2 and name in capsys.readouterr().err


def test_stress_envs_tiny_run(capsys):
    assert stress_envs.main(["--configs", "3", "--steps", "5"]) == 0
    out = capsys.readouterr().out
    assert "internal errors" in out and "nondeterministic" in out
