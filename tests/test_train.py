"""train.py / evaluate.py: every algorithm trains, saves, loads, resumes and evaluates; kill + resume."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import train  # noqa: E402

SMALL = ["mr=8", "irregularity_components=200"]


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3", "tqc"])
def test_train_save_load_resume_evaluate(tmp_path, algo):
    out = tmp_path / algo
    args = ["--algo", algo, "--preset", "smoke", "--timesteps", "300", "--n-envs", "1", "--out", str(out),
            "--eval-freq", "0", "--eval-episodes", "1", "--checkpoint-freq", "100", "--no-progress",
            "--env-kwargs", *SMALL]
    assert train.main(args) == 0
    state = json.loads((out / "checkpoint" / "state.json").read_text())
    assert state["num_timesteps"] >= 300
    if algo != "ppo":
        assert "replay_buffer" in state["files"]
    res = json.loads((out / "evaluation.json").read_text())
    assert set(res) == {"passive", "softest (constant)", "skyhook", f"{algo} (trained)"}
    # resume to a larger budget: continues from the checkpoint, does not restart
    assert train.main(args[:5] + ["500"] + args[6:] + ["--resume"]) == 0
    assert json.loads((out / "checkpoint" / "state.json").read_text())["num_timesteps"] >= 500
    # evaluate.py loads the model (algorithm from run.json) and a baseline on the same episodes
    import evaluate

    assert evaluate.main([str(out / "model.zip"), "passive", "--episodes", "1", "--env-kwargs", *SMALL,
                          "--out", str(out / "ev")]) == 0
    ev = json.loads((out / "ev" / "evaluation.json").read_text())
    assert ev["passive"][0]["seed"] == ev["model"][0]["seed"] == 1000
    assert np.isfinite(ev["model"][0]["a_w"])


def test_killed_run_resumes_from_its_last_checkpoint(tmp_path):
    out = tmp_path / "killed"
    freq = 200
    cmd = [sys.executable, str(ROOT / "train.py"), "--algo", "sac", "--preset", "smoke", "--timesteps", "4000",
           "--n-envs", "1", "--out", str(out), "--eval-freq", "0", "--eval-episodes", "1",
           "--checkpoint-freq", str(freq), "--no-progress", "--env-kwargs", *SMALL]
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    p = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    state_file = out / "checkpoint" / "state.json"
    t0 = time.time()
    while time.time() - t0 < 240:
        if state_file.exists() and json.loads(state_file.read_text())["num_timesteps"] >= 3 * freq:
            break
        time.sleep(0.2)
    p.send_signal(signal.SIGKILL)
    p.wait()
    at_kill = json.loads(state_file.read_text())["num_timesteps"]
    assert at_kill >= 3 * freq
    # whatever was being written at the kill, the last complete checkpoint loads
    r = subprocess.run(cmd + ["--resume", "--timesteps", str(at_kill + 300)], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert f"resuming from {out / 'checkpoint'} at {at_kill} steps" in r.stderr
    final = json.loads(state_file.read_text())["num_timesteps"]
    assert final >= at_kill + 300


def test_hyperparameter_overrides_and_linear_schedules():
    import pickle

    from agents.sb3 import linear_schedule, split_hyperparams
    from train import parse_hyperparams

    hp = parse_hyperparams(["learning_rate:lin_1e-3", "use_sde:True", "n_steps:256", "clip_range:lin_0.2"])
    assert hp == {"learning_rate": "lin_1e-3", "use_sde": True, "n_steps": 256, "clip_range": "lin_0.2"}
    kw, *_ = split_hyperparams(hp)
    lr = pickle.loads(pickle.dumps(kw["learning_rate"]))   # saved models pickle their schedules
    assert lr(1.0) == pytest.approx(1e-3) and lr(0.25) == pytest.approx(2.5e-4) and kw["clip_range"](0.5) == 0.1
    for bad in ("3e-4", "lin_x", "lin_-1", "cos_1e-3"):
        with pytest.raises(ValueError, match="learning_rate"):
            linear_schedule(bad)
    with pytest.raises(SystemExit):
        parse_hyperparams(["no_colon"])


def test_best_model_on_validation_seeds_is_kept(tmp_path):
    """Periodic evaluations use the validation seeds (not the held-out test seeds); the best one is kept
    and compared in the final table."""
    from agents.evaluation import HELD_OUT_SEEDS, VALIDATION_SEEDS

    assert not set(VALIDATION_SEEDS) & set(HELD_OUT_SEEDS)
    out = tmp_path / "best"
    args = ["--algo", "ppo", "--preset", "smoke", "--timesteps", "384", "--n-envs", "1", "--out", str(out),
            "--eval-freq", "128", "--eval-episodes", "1", "--checkpoint-freq", "128", "--no-progress",
            "--env-kwargs", *SMALL]
    assert train.main(args) == 0
    log = np.genfromtxt(out / "eval_log.csv", delimiter=",", names=True)
    best = json.loads((out / "best" / "best.json").read_text())
    assert len(log) >= 2 and best["mean_return"] == pytest.approx(log["mean_return"].max(), rel=1e-5)
    assert best["timesteps"] == int(log["timesteps"][np.argmax(log["mean_return"])])
    res = json.loads((out / "evaluation.json").read_text())
    assert f"ppo (best on validation, {best['timesteps']} steps)" in res
    refs = json.loads((out / "validation_baselines.json").read_text())   # reference lines of the curve
    assert set(refs) == {"passive", "softest", "skyhook"} and refs["softest"]["a_w"] < refs["passive"]["a_w"]
    assert (out / "learning_curve.png").stat().st_size > 0
