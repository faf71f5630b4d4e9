"""Loaders that run no code (issue 20, point 4) and clear errors for bad files (point 3).

The AST reader of ``policy_kwargs`` / ``normalize`` / ``--hyperparams`` (agents/literals.py), the
VecNormalize statistics as JSON (agents/normalization.py) and their loading next to a model, the
old pickle only behind ``allow_pickle``, a model of another env refused by name and shapes, the
studies' ``--cache`` as npz, and the readers' one-line errors for corrupt files.
"""

import json
import os
import pickle
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from agents.literals import read_expression, read_value  # noqa: E402
from ttb_env.io import InputError, read_json, read_npz  # noqa: E402

# --------------------------------------------------------------------------- the expression reader


def test_reader_builds_the_yaml_expressions_without_eval():
    import torch as th

    from agents.sb3 import load_hyperparams, split_hyperparams

    assert read_expression("dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), log_std_init=-0.5)", "policy_kwargs") == \
        {"net_arch": {"pi": [64, 64], "vf": [64, 64]}, "log_std_init": -0.5}
    v = read_expression("dict(activation_fn=nn.Tanh, optimizer_class=th.optim.AdamW, x=(1, +2.5, None, 'a'), "
                        "y={'k': True}, z=torch.nn.ReLU)", "policy_kwargs")
    assert v == {"activation_fn": th.nn.Tanh, "optimizer_class": th.optim.AdamW, "x": (1, 2.5, None, "a"),
                 "y": {"k": True}, "z": th.nn.ReLU}
    for algo in ("ppo", "sac", "td3", "tqc"):   # every shipped YAML entry is admitted
        for env_id in ("ttb_env/TrainTrackBridge-v0", "ttb_env/PaperCar-v0"):
            hp, n_envs, n_timesteps, norm, _ = split_hyperparams(load_hyperparams(algo, env_id))
            assert isinstance(hp["policy_kwargs"], dict) and isinstance(norm, dict) and n_envs >= 1
    assert split_hyperparams({"normalize": "dict(norm_obs=True, norm_reward=True, gamma=0.9)"})[3] == \
        {"norm_obs": True, "norm_reward": True, "gamma": 0.9}
    assert split_hyperparams({"normalize": True})[3] == {} and split_hyperparams({"normalize": "False"})[3] is None


@pytest.mark.parametrize("text, part", [
    ("__import__('os').system('touch PWNED')", "__import__"),
    ("dict(a=().__class__.__base__.__subclasses__())", "__subclasses__"),
    ("dict(activation_fn=nn.Module)", "nn.Module"),
    ("dict(f=open('x'))", "open"),
    ("dict(f=lambda: 1)", "lambda"),
    ("dict(**{'a': 1})", "dict(**"),
    ("dict(a=2 ** 1000)", "2 ** 1000"),
    ("dict(a=[x for x in (1, 2)])", "for x in"),
    ("dict(a=os)", "os"),
])
def test_reader_refuses_code_naming_the_key_and_the_part(tmp_path, monkeypatch, text, part):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError) as e:
        read_expression(text, "policy_kwargs")
    msg = str(e.value)
    assert msg.startswith("policy_kwargs = ") and part in msg and "\n" not in msg
    assert not (tmp_path / "PWNED").exists() and not (tmp_path / "x").exists()


def test_hyperparams_values_words_and_malformed_items():
    from agents.sb3 import split_hyperparams
    from train import parse_hyperparams

    hp = parse_hyperparams(["learning_rate:lin_1e-3", "use_sde:True", "n_steps:256", "net:[64, 64]", "ent_coef:auto",
                            "policy_kwargs:dict(activation_fn=nn.ReLU)"])
    import torch as th

    assert hp == {"learning_rate": "lin_1e-3", "use_sde": True, "n_steps": 256, "net": [64, 64], "ent_coef": "auto",
                  "policy_kwargs": {"activation_fn": th.nn.ReLU}}
    assert read_value("MlpPolicy", "policy") == "MlpPolicy"
    for bad, name in ((["no_colon"], "no_colon"), (["policy_kwargs:dict(a=exec('1'))"], "policy_kwargs"),
                      (["normalize:getattr(x, 'y')"], "normalize"), (["2x:1"], "2x")):
        with pytest.raises(ValueError, match=name):
            parse_hyperparams(bad)
    for key, value in (("n_steps", 0), ("batch_size", -1), ("n_epochs", 1.5), ("gamma", 1.5), ("tau", 0.0),
                       ("learning_rate", -1e-3), ("train_freq", 0), ("n_envs", 0), ("n_timesteps", "x"),
                       ("normalize", "[1]"), ("policy_kwargs", "[1]")):
        with pytest.raises(ValueError, match=f"^{key} = "):
            split_hyperparams({key: value})


# --------------------------------------------------------------------------- VecNormalize statistics as JSON


def _vecnorm(steps=30):
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = VecNormalize(DummyVecEnv([lambda: gym.make("Pendulum-v1")]), gamma=0.9, clip_obs=5.0)
    venv.seed(0)
    venv.reset()
    for _ in range(steps):
        venv.step(np.array([venv.action_space.sample()]))
    return venv


def test_vecnormalize_json_round_trip_is_exact(tmp_path):
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from agents import normalization

    vn = _vecnorm()
    path = normalization.save_stats(vn, tmp_path / "vecnormalize.json")
    d = json.loads(path.read_text())
    assert d["format"] == "ttb_env.vecnormalize" and d["gamma"] == 0.9 and d["clip_obs"] == 5.0
    assert set(d["obs_rms"]) == {"shape", "mean", "var", "count"} and d["obs_rms"]["shape"] == [3]
    frozen = normalization.load_stats(path)
    obs = np.random.default_rng(0).normal(size=(4, 3)).astype(np.float32) * 3
    assert np.array_equal(frozen.normalize_obs(obs), vn.normalize_obs(obs))   # bit for bit
    assert frozen.normalize_obs(obs).dtype == np.float32
    fresh = VecNormalize(DummyVecEnv([lambda: gym.make("Pendulum-v1")]))
    normalization.restore(fresh, path)
    for k in ("obs_rms", "ret_rms"):
        a, b = getattr(fresh, k), getattr(vn, k)
        assert np.array_equal(a.mean, b.mean) and np.array_equal(a.var, b.var) and a.count == b.count
    assert (fresh.gamma, fresh.clip_obs, fresh.epsilon, fresh.norm_reward) == (0.9, 5.0, vn.epsilon, True)


@pytest.mark.parametrize("content, why", [
    ("{not json", "not valid JSON"),
    ('{"format": "other"}', "not a vecnormalize.json"),
    (None, "var"),
])
def test_corrupt_statistics_are_one_line_errors(tmp_path, content, why):
    from agents import normalization

    path = tmp_path / "vecnormalize.json"
    if content is None:
        d = normalization.stats_dict(_vecnorm(3))
        d["obs_rms"]["var"] = [1.0]
        content = json.dumps(d)
    path.write_text(content)
    with pytest.raises(InputError) as e:
        normalization.load_stats(path)
    assert str(path) in str(e.value) and why in str(e.value) and "\n" not in str(e.value)


def _model_folder(tmp_path, env_id="Pendulum-v1", pickle_stats=False, run_env=None):
    """A PPO model of ``env_id`` (untrained) saved as train.py does, with its statistics."""
    from stable_baselines3 import PPO

    from agents import normalization

    folder = tmp_path / "run"
    folder.mkdir()
    vn = _vecnorm(5)
    PPO("MlpPolicy", gym.make(env_id), n_steps=64, batch_size=32, seed=0, device="cpu").save(folder / "model.zip")
    if pickle_stats:
        vn.save(str(folder / "vecnormalize.pkl"))
    else:
        normalization.save_stats(vn, folder / "vecnormalize.json")
    (folder / "run.json").write_text(json.dumps({"algo": "ppo", "env": run_env or env_id}))
    return folder, vn


def test_load_policy_reads_json_statistics_and_pickle_only_when_allowed(tmp_path):
    from agents.evaluation import load_policy

    folder, vn = _model_folder(tmp_path)
    env = gym.make("Pendulum-v1")
    pol = load_policy(str(folder / "model.zip"), env)
    obs = np.array([0.5, -0.5, 1.0], np.float32)
    assert np.array_equal(pol.vecnorm.normalize_obs(obs), vn.normalize_obs(obs))
    assert pol.predict(obs)[0].shape == (1,)

    (tmp_path / "old").mkdir()
    old, vn_old = _model_folder(tmp_path / "old", pickle_stats=True)
    with pytest.raises(InputError) as e:
        load_policy(str(old / "model.zip"), env)
    assert "vecnormalize.pkl" in str(e.value) and "--allow-pickle" in str(e.value)
    pol = load_policy(str(old / "model.zip"), env, allow_pickle=True)
    assert np.array_equal(pol.vecnorm.normalize_obs(obs), vn_old.normalize_obs(obs))
    # the conversion tool writes the JSON file next to it, which is then read without the flag
    from agents.normalization import main as convert

    assert convert([str(old / "vecnormalize.pkl")]) == 0
    (old / "vecnormalize.pkl").unlink()
    assert np.array_equal(load_policy(str(old / "model.zip"), env).vecnorm.normalize_obs(obs),
                          vn_old.normalize_obs(obs))


def test_model_of_another_env_is_refused_by_name_and_shapes(tmp_path):
    from agents.evaluation import load_policy

    folder, _ = _model_folder(tmp_path)
    with pytest.raises(InputError) as e:
        load_policy(str(folder / "model.zip"), gym.make("MountainCarContinuous-v0"))
    msg = str(e.value)
    assert "Pendulum-v1" in msg and "MountainCarContinuous-v0" in msg and "(3,)" in msg and "(2,)" in msg
    # same shapes, another id: refused by the id of its run.json
    (folder / "run.json").write_text(json.dumps({"algo": "ppo", "env": "ttb_env/PaperCar-v0"}))
    with pytest.raises(InputError, match="trained on ttb_env/PaperCar-v0.*target env Pendulum-v1"):
        load_policy(str(folder / "model.zip"), gym.make("Pendulum-v1"))
    # a corrupt model file is one clear error
    bad = tmp_path / "bad" / "model.zip"
    bad.parent.mkdir()
    bad.write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(InputError, match="could not load it"):
        load_policy(str(bad), gym.make("Pendulum-v1"))
    with pytest.raises(InputError, match="policy = 'nope.zip' is invalid"):
        load_policy("nope.zip", gym.make("Pendulum-v1"))


# --------------------------------------------------------------------------- the studies' cache


def test_study_cache_is_npz_read_without_pickle(tmp_path):
    from ttb_env.studies import Case
    from ttb_env.studies.cases import load_cache, save_cache

    a, b = Case(speed=30.0), Case(speed=40.0, kf=2e8, history=True, solver="fe")
    res = {a: {"ub_max": 1.5e-3, "dmf_u": float("nan"), "n_steps": 120},
           b: {"ub_max": 2.0e-3, "t": np.linspace(0, 1, 5), "ub": np.arange(5.0), "n_steps": np.int64(7)}}
    path = tmp_path / "runs.cache"            # any suffix: no ".npz" appended
    save_cache(path, res)
    assert sorted(os.listdir(tmp_path)) == ["runs.cache"] and path.read_bytes()[:2] == b"PK"
    back = load_cache(path)
    assert set(back) == {a, b} and back[a]["ub_max"] == 1.5e-3 and np.isnan(back[a]["dmf_u"])
    assert np.array_equal(back[b]["ub"], np.arange(5.0)) and back[b]["n_steps"] == 7
    old = tmp_path / "old.pkl"
    with open(old, "wb") as fh:
        pickle.dump({a: res[a]}, fh)
    with pytest.raises(InputError, match="pickle cache of an earlier version.*not read"):
        load_cache(old)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(InputError, match="junk.npz"):
        load_cache(junk)


def test_reproduce_with_a_pickle_cache_is_a_one_line_error(tmp_path, capsys):
    from ttb_env import cli

    old = tmp_path / "old.pkl"
    old.write_bytes(pickle.dumps({"x": 1}))
    with pytest.raises(SystemExit) as e:
        cli.main(["reproduce", "--figure", "4", "--quick", "--out", str(tmp_path), "--cache", str(old),
                  "--no-progress"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "--cache" in err and len(err.strip().splitlines()) == 1


# --------------------------------------------------------------------------- the readers


def test_readers_name_the_file(tmp_path):
    p = tmp_path / "state.json"
    with pytest.raises(InputError, match="checkpoint state .*state.json' does not exist"):
        read_json(p, "checkpoint state")
    p.write_text('{"num_timesteps": 3,')
    with pytest.raises(InputError, match="state.json' is corrupt \\(not valid JSON"):
        read_json(p, "checkpoint state")
    q = tmp_path / "a.npz"
    np.savez(q, x=np.arange(3), o=np.array([{"a": 1}], dtype=object))
    with pytest.raises(InputError, match="a.npz"):   # an object array would need pickle: refused
        read_npz(q)
    np.savez(q, x=np.arange(3))
    assert np.array_equal(read_npz(q)["x"], np.arange(3))


def test_benchmark_loader_runs_a_model_on_any_id_with_its_spaces(tmp_path):
    """A model trained on one line runs on another line's id (same spaces) in the benchmark; a scenario with
    other spaces (four cars) is NotApplicable there, while load_policy keeps refusing another id."""
    import gymnasium as gym
    from stable_baselines3 import PPO

    from agents.evaluation import load_benchmark_policy, load_policy
    from ttb_env.io import InputError, NotApplicable

    env = gym.make("ttb_env/Line-v1")
    run = tmp_path / "run"
    run.mkdir()
    PPO("MlpPolicy", env, n_steps=64, batch_size=32, device="cpu").save(run / "model.zip")
    (run / "run.json").write_text('{"algo": "ppo", "env": "ttb_env/Line-v1"}')
    other = gym.make("ttb_env/Viaduct-v1")
    pol = load_benchmark_policy(str(run / "model.zip"), other)
    obs, _ = other.reset(seed=0)
    assert pol.predict(obs)[0].shape == other.action_space.shape
    with pytest.raises(InputError, match="trained on ttb_env/Line-v1"):
        load_policy(str(run / "model.zip"), other)
    with pytest.raises(NotApplicable):
        load_benchmark_policy(str(run / "model.zip"), gym.make("ttb_env/Viaduct-v1", n_vehicles=4))
