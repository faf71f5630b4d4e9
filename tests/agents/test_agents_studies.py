"""The studies that need the agents (agents/studies/, ``python -m agents.studies NAME``): each runs on a tiny case
and its output holds what the study rests on; the runner lists them and names a bad one."""

import subprocess
import sys
from pathlib import Path

import pytest

from agents.studies import STUDIES
from ttb_env.cli.study import run_study

ROOT = Path(__file__).resolve().parents[2]
ID = "ttb_env/TrainTrackBridge-v1"  # (short episodes)


def _rows(out: str, first: str):
    return [[c.strip() for c in ln.strip("|").split("|")] for ln in out.splitlines() if ln.startswith(f"| {first}")]


def test_the_runner_lists_the_studies_and_refuses_an_unknown_one():
    run = lambda *a: subprocess.run([sys.executable, "-m", "agents.studies", *a], cwd=ROOT,  # noqa: E731
                                    capture_output=True, text=True, timeout=120)
    r = run("--help")
    assert r.returncode == 0 and all(name in r.stdout for name in STUDIES)
    r = run("nope")
    assert r.returncode == 2 and "nope" in r.stderr


def test_learning_signal_a_deviation_held_for_no_step_has_no_advantage(capsys):
    """The branches restart from one snapshot: a deviation held 0 steps is passive, to the bit."""
    assert run_study(STUDIES, "learning-signal", ["--env", ID, "--seeds", "1", "--every", "20", "--steps", "41",
                                                  "--horizon", "10", "--holds", "0", "2", "--gammas", "0.9"],
                     "python -m agents.studies") == 0
    out = capsys.readouterr().out
    assert "2 branch points" in out
    for dev in ("k-1", "c-1", "sky"):
        (held0,), (held2,) = ([r for r in _rows(out, dev) if r[1] == h] for h in ("0", "2"))
        assert float(held0[3]) == 0.0 and float(held0[4]) == 0.0
        assert 0.0 <= float(held2[5]) <= 1.0


def test_skyhook_landscape_the_default_gains_change_nothing(capsys):
    assert run_study(STUDIES, "skyhook-landscape", ["--env", ID, "--seeds", "1", "--c-sky", "7e4", "3.5e4",
                                                    "--f-c", "0.05", "--u-k", "-1"], "python -m agents.studies") == 0
    out = capsys.readouterr().out
    default = float(out.split("default skyhook a_w ")[1].split()[0])
    rows = {r[0]: r for r in _rows(out, "7e+04") + _rows(out, "3.5e+04")}
    assert float(rows["7e+04"][3]) == pytest.approx(default, abs=1e-5) and float(rows["7e+04"][4]) == 0.0
    assert float(rows["3.5e+04"][3]) != pytest.approx(default, abs=1e-5)


def test_reward_baseline_noise_the_twin_removes_the_track(capsys):
    """Passive with exploration noise beside its passive twin: the relative return is far less noisy."""
    assert run_study(STUDIES, "reward-baseline-noise", ["--env", ID, "--n-envs", "2", "--steps", "80",
                                                        "--gammas", "0.9"], "python -m agents.studies") == 0
    rows = _rows(capsys.readouterr().out, "passive+noise")
    assert len(rows) == 1
    s_env, s_fit, gain = float(rows[0][2]), float(rows[0][5]), float(rows[0][6].rstrip("x"))
    assert s_fit < s_env and gain > 1.0
