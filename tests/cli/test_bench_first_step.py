"""benchmarks/bench_first_step.py: its help, bad options named, the compile table from numba's events, and one
warm process (the package's usual cache) with its table and JSON."""

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))

import bench_first_step  # noqa: E402


def test_bench_first_step_help_and_bad_options(capsys):
    with pytest.raises(SystemExit) as e:
        bench_first_step.main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "--repeat" in out and "--kernels" in out and "ttb_env/Line-v1" in out
    with pytest.raises(SystemExit):
        bench_first_step.main(["--repeat", "0"])
    assert "--repeat = 0 is invalid" in capsys.readouterr().err


def test_kernel_table_charges_callees_to_themselves():
    """Nested compile events (a caller compiling its callee inside its own compilation): each kernel's own
    seconds exclude its callees', and they add up to the outer event's span."""
    import numba
    from numba.core import event

    @numba.njit
    def callee(x):
        return x + 1

    @numba.njit
    def caller(x):
        return callee(x) * 2

    with event.install_recorder("numba:compile") as rec:
        assert caller(1) == 4
    rows = {r["kernel"].rsplit(".", 1)[-1]: r for r in bench_first_step._kernel_table(rec.buffer)}
    assert set(rows) == {"caller", "callee"} and all(r["compilations"] == 1 for r in rows.values())
    assert all(r["own_s"] > 0 and r["signatures"] == 1 for r in rows.values())
    ends = [t for t, _ in rec.buffer]
    assert sum(r["own_s"] for r in rows.values()) == pytest.approx(max(ends) - min(ends), rel=1e-9)


def test_bench_first_step_warm_run(tmp_path, capsys):
    path = tmp_path / "out.json"
    res = bench_first_step.main(["--warm-only", "--repeat", "1", "--json", str(path)])
    out = capsys.readouterr().out
    rows = [ln for ln in out.splitlines() if ln.startswith("| ") and not ln.startswith("| phase")]
    assert [r.split("|")[1].strip() for r in rows] == list(bench_first_step.PHASES) + ["total", "cpu"], out
    saved = json.loads(path.read_text())
    assert saved["id"] == "ttb_env/Line-v1" and saved["cold"] == [] and len(saved["warm"]) == 1
    run = res["warm"][0]
    assert all(run[k] > 0 for k in bench_first_step.PHASES + ("total", "cpu"))
    assert sum(run[k] for k in bench_first_step.PHASES) < run["total"]  # (the interpreter's start outside)
