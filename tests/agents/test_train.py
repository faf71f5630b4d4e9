"""train.py / evaluate.py: every algorithm trains, saves, loads, resumes and evaluates; kill + resume;
a user's error is one line on stderr with exit status 2, naming the option (issue 20, point 3)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SLOW = pytest.mark.slow  # (the other cases of a parametrized check run by default)
sys.path.insert(0, str(ROOT))

import train  # noqa: E402
from agents.checkpoints import find_checkpoints  # noqa: E402

SMALL = ["mr=8", "irregularity_components=200"]
#: the one-span id with suspensions as built: 1-3 s episodes (the default, Line-v1, runs 37-82 s ones)
SHORT = ["--env", "ttb_env/TrainTrackBridge-v1"]
ENV = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")


def _state(out):
    """``state.json`` of the newest checkpoint in ``out`` (None if there is none)."""
    cps = find_checkpoints(out / "checkpoint", legacy=False)
    return json.loads((cps[0].path / "state.json").read_text()) if cps else None


@pytest.mark.parametrize("algo", ["ppo", *(pytest.param(a, marks=SLOW) for a in ("sac", "td3", "tqc", "ppo_lstm"))])
def test_train_save_load_resume_evaluate(tmp_path, algo):
    out = tmp_path / algo
    args = ["--algo", algo, "--preset", "smoke", "--timesteps", "300", "--n-envs", "1", "--out", str(out), *SHORT,
            "--eval-freq", "0", "--eval-episodes", "1", "--checkpoint-freq", "100", "--no-progress",
            "--env-kwargs", *SMALL] + (["--oracle-grid", "none"] if algo == "td3" else [])
    assert train.main(args) == 0
    state = _state(out)
    assert state["num_timesteps"] >= 300
    if algo not in ("ppo", "ppo_lstm"):
        assert state["files"]["replay_buffer"]["path"] == "replay_buffer.npz"   # plain arrays, no pickle
    res = json.loads((out / "evaluation.json").read_text())
    oracle = "best constant (oracle, u_k = -1 x 7 u_c)"
    if algo == "td3":  # no oracle: softest is a row of its own, once
        assert set(res) == {"passive", "softest (constant)", "skyhook", "hybrid", "sh-add", f"{algo} (force actions) (trained)"}
    else:
        assert set(res) == {"passive", "softest (constant)", "skyhook", "hybrid", "sh-add", oracle,
                            f"{algo} (force actions) (trained)"}
        # softest (-1, -1) is on the oracle's grid: chosen after the episode, the oracle is never worse
        assert all(o["a_w"] <= s["a_w"] * (1 + 1e-12) for o, s in zip(res[oracle], res["softest (constant)"]))
    # resume to a larger budget: continues from the checkpoint, does not restart
    assert train.main(args[:5] + ["500"] + args[6:] + ["--resume"]) == 0
    assert _state(out)["num_timesteps"] >= 500
    # evaluate.py loads the model (algorithm from run.json) and a baseline on the same episodes
    import evaluate

    assert evaluate.main([str(out / "model.zip"), "passive", "--episodes", "1", *SHORT, "--env-kwargs", *SMALL,
                          "--out", str(out / "ev")]) == 0
    ev = json.loads((out / "ev" / "evaluation.json").read_text())
    assert ev["passive"][0]["seed"] == ev["model"][0]["seed"] == 1000
    assert np.isfinite(ev["model"][0]["a_w"])
    if algo == "ppo":  # a model of another env: refused by name and shapes before it predicts
        assert evaluate.main([str(out / "model.zip"), "--episodes", "1", "--env", "ttb_env/PaperCar-v0"]) == 2
        assert evaluate.main([str(out / "model.zip"), "--episodes", "1", *SHORT, "--env-kwargs", "n_vehicles=3"]) == 2


@pytest.mark.slow
def test_killed_run_resumes_from_its_last_checkpoint(tmp_path):
    out = tmp_path / "killed"
    freq = 200
    cmd = [sys.executable, str(ROOT / "train.py"), "--algo", "sac", "--preset", "smoke", "--timesteps", "4000", *SHORT,
           "--n-envs", "1", "--out", str(out), "--eval-freq", "0", "--eval-episodes", "1",
           "--checkpoint-freq", str(freq), "--no-progress", "--env-kwargs", *SMALL]
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    p = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    t0 = time.time()
    while time.time() - t0 < 240:
        state = _state(out)
        if state is not None and state["num_timesteps"] >= 2 * freq:
            break
        time.sleep(0.2)
    p.send_signal(signal.SIGKILL)
    p.wait()
    at_kill = _state(out)["num_timesteps"]
    assert at_kill >= 2 * freq
    # whatever was being written at the kill, the last complete checkpoint loads (replay buffer included)
    r = subprocess.run(cmd + ["--resume", "--timesteps", str(at_kill + 200)], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert f"resuming from {out / 'checkpoint' / f'step-{at_kill:09d}'} at {at_kill} steps" in r.stderr
    final = _state(out)["num_timesteps"]
    assert final >= at_kill + 200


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
    with pytest.raises(ValueError, match="no_colon"):
        parse_hyperparams(["no_colon"])


@pytest.mark.slow
def test_best_model_on_validation_seeds_is_kept(tmp_path):
    """Periodic evaluations use the validation seeds (not the held-out test seeds); the best one is kept
    and compared in the final table."""
    from agents.evaluation import HELD_OUT_SEEDS, VALIDATION_SEEDS

    assert not set(VALIDATION_SEEDS) & set(HELD_OUT_SEEDS)
    out = tmp_path / "best"
    args = ["--algo", "ppo", "--preset", "smoke", "--timesteps", "384", "--n-envs", "1", "--out", str(out), *SHORT,
            "--eval-freq", "128", "--eval-episodes", "8", "--checkpoint-freq", "128", "--no-progress",
            "--env-kwargs", *SMALL]
    assert train.main(args) == 0      # 8 test episodes: the final table's tasks run in two worker processes
    log = np.genfromtxt(out / "eval_log.csv", delimiter=",", names=True)
    best = json.loads((out / "best" / "best.json").read_text())
    assert len(log) >= 2 and best["mean_return"] == pytest.approx(log["mean_return"].max(), rel=1e-5)
    assert best["timesteps"] == int(log["timesteps"][np.argmax(log["mean_return"])])
    assert np.all(np.diff(log["wall_s"]) > 0) and log["wall_s"][0] > 0   # training wall time at each validation
    res = json.loads((out / "evaluation.json").read_text())
    assert f"ppo (force actions) (best on validation, {best['timesteps']} steps)" in res
    assert [e["seed"] for e in res["skyhook"]] == list(range(1000, 1008))
    oracle = res["best constant (oracle, u_k = -1 x 7 u_c)"]
    assert [e["seed"] for e in oracle] == list(range(1000, 1008))      # the two halves of the grid, in order
    assert all(o["a_w"] <= s["a_w"] * (1 + 1e-12) for o, s in zip(oracle, res["softest (constant)"]))
    from agents.evaluation import evaluate, load_policy

    import gymnasium as gym

    kw = {k: int(v) for k, v in (kv.split("=") for kv in SMALL)}
    env = gym.make("ttb_env/TrainTrackBridge-v1", **kw)
    again = evaluate(load_policy("softest", env), "ttb_env/TrainTrackBridge-v1", [1000, 1007], kw)
    for e, s in zip(again, [res["softest (constant)"][0], res["softest (constant)"][7]]):
        assert e["a_w"] == pytest.approx(s["a_w"], rel=1e-9)          # softest from the grid is softest
    refs = json.loads((out / "validation_baselines.json").read_text())   # reference lines of the curve
    assert set(refs) == {"passive", "softest", "skyhook"} and refs["softest"]["a_w"] < refs["passive"]["a_w"]
    assert (out / "learning_curve.png").stat().st_size > 0
    from test_runs import RUN_FILES

    assert {p.name for p in out.iterdir()} == RUN_FILES     # the files a resumed run ends with too


# --------------------------------------------------------------------------- a user's errors


def _script(*argv, timeout=120):
    return subprocess.run([sys.executable, *map(str, argv)], cwd=ROOT, env=ENV, capture_output=True, text=True,
                          timeout=timeout)


def _one_line_error(r, prog, *names):
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: error: ") and "Traceback" not in r.stderr, r.stderr
    for n in names:
        assert n in lines[0], (n, lines[0])
    return lines[0]


@pytest.mark.parametrize("argv, names", [
    (["--timesteps", "0"], ["--timesteps", ">= 1"]),
    (["--checkpoint-freq", "-1"], ["--checkpoint-freq"]),
    (["--n-envs", "0"], ["--n-envs"]),
    pytest.param(["--eval-freq", "-5"], ["--eval-freq"], marks=SLOW),
    pytest.param(["--eval-episodes", "0"], ["--eval-episodes"], marks=SLOW),
    pytest.param(["--keep-checkpoints", "1"], ["--keep-checkpoints"], marks=SLOW),
    pytest.param(["--seed", "950"], ["--seed", "validation seed"], marks=SLOW),
    pytest.param(["--hyperparams", "n_steps"], ["--hyperparams", "n_steps"], marks=SLOW),
    pytest.param(["--hyperparams", "n_epochs:-1"], ["n_epochs"], marks=SLOW),
    (["--hyperparams", "policy_kwargs:dict(a=__import__('os').system('touch PWNED'))"], ["policy_kwargs", "__import__"]),
    pytest.param(["--env-kwargs", "speed_range"], ["--env-kwargs", "speed_range"], marks=SLOW),
    pytest.param(["--env-kwargs", "render_mode=human"], ["--env-kwargs", "render_mode", "'human'"], marks=SLOW),
    pytest.param(["--out", str(ROOT / "train.py")], ["--out", "is a file"], marks=SLOW),
    pytest.param(["--action", "torque"], ["--action", "'torque'", "setting", "force"], marks=SLOW),
    pytest.param(["--action", "force", "--residual", "skyhook"], ["--action", "--residual"], marks=SLOW),
    pytest.param(["--critic", "oracle"], ["--critic", "'oracle'", "privileged"], marks=SLOW),
    pytest.param(["--critic", "privileged", "--algo", "td3"], ["--critic", "td3"], marks=SLOW),
])
def test_train_option_errors_are_one_line_before_any_work(tmp_path, argv, names):
    out = tmp_path / "run"
    r = _script(ROOT / "train.py", "--out", out, "--preset", "smoke", *argv)
    _one_line_error(r, "train.py", *names)
    assert not out.exists() and not (ROOT / "PWNED").exists()        # refused before anything is written


@pytest.mark.slow
def test_train_env_config_errors_name_the_option(tmp_path):
    """Checked in this process before any worker starts (a SubprocVecEnv worker's failure would show only
    as ConnectionResetError / EOFError)."""
    for argv, names in ((["--n-envs", "2", "--env-kwargs", "nonsense=1"], ["--env-kwargs", "nonsense"]),
                        (["--n-envs", "2", "--env-kwargs", "mr=-3"], ["--env-kwargs", "mr"]),
                        (["--env", "ttb_env/Nope-v0"], ["env", "ttb_env/Nope-v0"]),
                        (["--hyperparams", "not_a_ppo_key:1"], ["not_a_ppo_key", "PPO"])):
        r = _script(ROOT / "train.py", "--out", tmp_path / "run", "--preset", "smoke", *argv)
        line = _one_line_error(r, "train.py", *names)
        assert "ConnectionResetError" not in line and "EOFError" not in line


def test_a_replay_buffer_too_large_for_memory_is_refused_before_the_model(tmp_path):
    """(Not with --preset smoke, whose own buffer_size replaces the option's.)"""
    r = _script(ROOT / "train.py", "--out", tmp_path / "run", "--algo", "sac", "--timesteps", "100",
                "--hyperparams", "buffer_size:100000000000")
    _one_line_error(r, "train.py", "buffer_size", "GiB")
    assert not (tmp_path / "run" / "checkpoint").exists()


@pytest.mark.parametrize("argv, names", [
    (["passive", "--episodes", "0"], ["--episodes", ">= 1"]),
    pytest.param(["passive", "--seed0", "-1"], ["--seed0"], marks=SLOW),
    pytest.param(["passive", "--speed", "-3"], ["--speed"], marks=SLOW),
    pytest.param(["passive", "--speed", "1e7", "--env-kwargs", "mr=8", "irregularity_components=200"], ["speed"],
                 marks=SLOW),
    (["no/such/model.zip"], ["policy", "no/such/model.zip"]),
    pytest.param(["passive", "--video", "no/such/dir/x.gif"], ["--video", "no/such/dir"], marks=SLOW),
    pytest.param(["passive", "--video", "x.mp4"], ["--video", "'x.mp4'", ".gif"], marks=SLOW),  # before it is rendered
])
def test_evaluate_option_errors_are_one_line(argv, names):
    _one_line_error(_script(ROOT / "evaluate.py", *argv), "evaluate.py", *names)



def test_residual_and_from_scratch_runs_read_their_own_hyperparameter_entries():
    """``train.py --residual`` reads the entry ``<id>:residual`` (agents.sb3.RESIDUAL_KEY), a run from scratch the
    id's own; where a file has no residual entry (sac.yml) a residual run reads the id's; the error for an id
    without an entry lists env ids only."""
    import yaml

    from agents.sb3 import HYPERPARAMS_DIR, RESIDUAL_KEY, TWIN_KEY, load_hyperparams
    from ttb_env.io import InputError
    from train import build_parser, prepare

    def hp(*argv):
        return prepare(build_parser().parse_args(list(argv))).hp

    from ttb_env.envs.config import DEFAULT_ENV_ID

    table = yaml.safe_load((HYPERPARAMS_DIR / "ppo.yml").read_text())
    env = DEFAULT_ENV_ID
    scratch, residual = hp("--algo", "ppo"), hp("--algo", "ppo", "--residual", "skyhook")
    for key in ("use_sde", "n_steps", "batch_size", "n_epochs", "gamma"):
        assert residual[key] == table[env + RESIDUAL_KEY][key], key
    assert scratch["use_sde"] != residual["use_sde"]
    assert env + RESIDUAL_KEY not in yaml.safe_load((HYPERPARAMS_DIR / "sac.yml").read_text())
    assert hp("--algo", "sac", "--residual", "skyhook") == hp("--algo", "sac", "--action", "setting")
    # from scratch the defaults are force actions and the passive twin: the entry <id>:force (agents.sb3.FORCE_KEY)
    from agents.sb3 import FORCE_KEY

    for key in ("target_kl", "n_steps", "batch_size"):
        assert scratch[key] == table[env + FORCE_KEY][key], key
    assert scratch["policy_kwargs"]["net_arch"] == {"pi": [], "vf": [256, 256]}   # a linear actor
    plain = hp("--algo", "ppo", "--action", "setting", "--reward-baseline", "none")
    for key in ("use_sde", "n_steps", "batch_size", "n_epochs", "gamma"):
        assert plain[key] == table[env][key], key
    twin = hp("--algo", "ppo", "--action", "setting", "--reward-baseline", "passive-fit")  # <id>:twin (TWIN_KEY)
    assert twin["n_steps"] == table[env + TWIN_KEY]["n_steps"] != plain["n_steps"]
    assert hp("--algo", "sac", "--reward-baseline", "passive") == hp("--algo", "sac")  # sac.yml has no twin entry: the :force one either way
    with pytest.raises(InputError, match="has no ppo hyperparameters") as e:
        load_hyperparams("ppo", "ttb_env/NoSuch-v0")
    assert env in str(e.value) and RESIDUAL_KEY not in str(e.value) and TWIN_KEY not in str(e.value)
