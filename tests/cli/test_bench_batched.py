"""benchmarks/bench_batched.py: its help, a tiny run (one size, no MuJoCo column) with its table and JSON, the
line that names the bench extra when mujoco is missing, and bad options named."""

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))

import bench_batched  # noqa: E402


def test_bench_batched_help(capsys):
    with pytest.raises(SystemExit) as e:
        bench_batched.main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "--sizes" in out and "--duration" in out and "ttb_env/Line-v1" in out


@pytest.mark.slow
def test_bench_batched_tiny_run(tmp_path, capsys):
    path = tmp_path / "out.json"
    res = bench_batched.main(["--duration", "0.05", "--sizes", "2", "--no-mujoco", "--json", str(path)])
    out = capsys.readouterr().out
    rows = [ln for ln in out.splitlines() if ln.startswith("| batched") or ln.startswith("| single")]
    assert len(rows) >= 3 and all(len(r.split("|")) == 8 for r in rows), out   # no HalfCheetah column
    assert "HalfCheetah" not in out
    saved = json.loads(path.read_text())
    assert saved["halfcheetah"] is None and saved["id"] == "ttb_env/Line-v1"
    assert [r["n"] for r in saved["rows"]][:2] == [1, 2] and all(r["rate"] > 0 for r in saved["rows"])
    assert res["rows"][0]["ratio_single"] == 1.0


def test_bench_batched_without_mujoco(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # (import mujoco raises ImportError)
    assert bench_batched.bench_mujoco(0.01) is None
    assert "bench extra" in capsys.readouterr().out


@pytest.mark.parametrize("argv, name", [(["--sizes", "0"], "--sizes"), (["--duration", "0"], "--duration"),
                                        (["--threads", "0"], "--threads")])
def test_bench_batched_bad_options(argv, name, capsys):
    with pytest.raises(SystemExit) as e:
        bench_batched.main(argv)
    assert e.value.code == 2 and name in capsys.readouterr().err
