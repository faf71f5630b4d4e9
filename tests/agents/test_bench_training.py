"""benchmarks/bench_training.py runs (tiny: one sub-env, one round) and prints its table; bad options are named."""

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))

import bench_training  # noqa: E402


@pytest.mark.slow
def test_bench_training_prints_the_table(capsys):
    assert bench_training.main(["--env", "ttb_env/TrainTrackBridge-v1", "--n-envs", "1", "--rounds", "1"]) == 0
    out = capsys.readouterr().out
    row = [ln for ln in out.splitlines() if ln.startswith("| 1 |")]
    assert len(row) == 1 and len(row[0].split("|")) == 11, out
    assert float(row[0].split("|")[5]) > 0     # the ratio batched / dummy


@pytest.mark.parametrize("argv, name", [(["--rounds", "0"], "--rounds"), (["--n-envs", "0"], "--n-envs"),
                                        (["--env", "ttb_env/Nope-v0"], "--env")])
def test_bench_training_bad_options(argv, name, capsys):
    with pytest.raises(SystemExit) as e:
        bench_training.main(argv)
    assert e.value.code == 2 and name in capsys.readouterr().err
