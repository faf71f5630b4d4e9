"""tune.py: trials on a shared optuna journal from parallel processes, scored on validation seeds only."""

import csv
import json

import optuna
import pytest
import yaml

import tune
from agents.sb3 import split_hyperparams

SMALL = ["mr=8", "irregularity_components=200"]


def test_sampled_hyperparameters_are_train_py_values():
    t = optuna.trial.FixedTrial({"learning_rate": 3e-4, "n_steps": 64, "batch_size": 1024, "n_epochs": 5,
                                 "gamma": 0.95, "gae_lambda": 0.9, "clip_range": 0.2, "log_std_init": -2.0,
                                 "net": 64, "residual_scale": 0.5})
    hp, scale = tune.sample(t, "ppo", residual=True, n_envs=4)
    assert hp["learning_rate"] == "lin_0.0003" and scale == 0.5
    assert hp["batch_size"] == 256                        # at most one rollout: n_steps x n_envs
    assert hp["policy_kwargs"] == "dict(log_std_init=-2.000, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
    t = optuna.trial.FixedTrial({"learning_rate": 1e-3, "batch_size": 256, "gamma": 0.98, "tau": 0.02,
                                 "gradient_steps": 4, "learning_starts": 1000, "log_std_init": -3.0, "net": 128})
    hp, scale = tune.sample(t, "sac", residual=False, n_envs=8)
    assert scale is None and "residual_scale" not in hp and hp["train_freq"] == 1
    assert hp["policy_kwargs"] == "dict(log_std_init=-3.000, net_arch=[128, 128])"


@pytest.mark.slow
def test_two_processes_share_one_study_and_never_see_test_seeds(tmp_path):
    out = tmp_path / "study"
    argv = ["--algo", "sac", "--env", "ttb_env/TrainTrackBridge-v1", "--residual", "skyhook", "--trials", "2",
            "--timesteps", "300", "--eval-freq", "150", "--n-jobs", "2", "--out", str(out),
            "--env-kwargs", *SMALL]
    assert tune.main(argv) == 0
    rows = list(csv.DictReader((out / "trials.csv").open()))
    assert len(rows) == 2 and {r["state"] for r in rows} == {"COMPLETE"}
    assert len({r["learning_rate"] for r in rows}) == 2          # two workers, two different draws
    for r in rows:
        trial = out / f"trial-{int(r['number']):04d}"
        assert not (trial / "evaluation.json").exists()           # no comparison on the test seeds
        log = list(csv.DictReader((trial / "eval_log.csv").open()))
        assert [int(x["timesteps"]) for x in log] == [150, 300]
        assert float(r["a_w"]) == pytest.approx(float(log[-1]["a_w"]), rel=1e-5)   # the last validation
        sky = json.loads((trial / "validation_baselines.json").read_text())["skyhook"]["a_w"]
        assert float(r["vs_skyhook_pct"]) == pytest.approx(100 * (1 - float(r["a_w"]) / sky), rel=1e-4)
    # a residual study writes the residual entry (agents.sb3.RESIDUAL_KEY)
    best = yaml.safe_load((out / "best.yml").read_text())["ttb_env/TrainTrackBridge-v1:residual"]
    best_row = min(rows, key=lambda r: float(r["a_w"]))
    assert best["learning_rate"] == pytest.approx(float(best_row["learning_rate"]))
    split_hyperparams(dict(best))                                  # a valid rl-zoo3 entry for train.py
    assert tune.main(argv[:-3] + ["--n-jobs", "1"]) == 0           # the study is complete: no new trial
    assert len(list(csv.DictReader((out / "trials.csv").open()))) == 2


@pytest.mark.parametrize("argv, names", [
    (["--trials", "0"], ["--trials", ">= 1"]),
    (["--timesteps", "100", "--eval-freq", "200"], ["--eval-freq", "200"]),
    (["--seed", "950"], ["--seed", "950"]),
    (["--residual", "nope"], ["--residual", "nope"]),
    (["--storage", "/nonexistent/dir/x.journal"], ["--storage", "/nonexistent/dir", "does not exist"]),
])
def test_option_errors_name_the_option(argv, names, capsys, tmp_path):
    assert tune.main([*argv, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("tune.py: error: ") and all(n in err for n in names), err
