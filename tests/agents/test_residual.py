"""Residual policies (issue 18): the base controller's action plus a bounded learned correction; a zero
correction is the base controller's episode, exactly (single env, SB3 VecEnv over the batched env, and
the policy-side combiner on the plain env, batched evaluation included); train.py --residual."""

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ttb_env  # noqa: F401
from agents import baselines
from agents.residual import ResidualEnv, ResidualPolicy, ResidualVecEnv, combine
from ttb_env.rollout import rollout

ROOT = Path(__file__).resolve().parents[2]
SLOW = pytest.mark.slow  # (the other cases of a parametrized check run by default)
ENV_ID = "ttb_env/TrainTrackBridge-v1"
KW = dict(mr=8, irregularity_components=200)


def _env():
    return gym.make(ENV_ID, **KW)


class Zero:
    """A model whose correction is zero (SB3 ``predict`` interface)."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(obs)
        return np.zeros(obs.shape[:-1] + (8,), np.float32), None


def _episode(env, actions_of):
    """Step ``env`` from reset(seed=1000) with ``actions_of(obs)`` to the end; (return, final info, commands)."""
    obs, _ = env.reset(seed=1000)
    ret = 0.0
    while True:
        obs, r, term, trunc, info = env.step(actions_of(obs))
        ret += r
        if term or trunc:
            return ret, info


def test_zero_residual_is_the_base_episode_exactly():
    env = _env()
    for name, cls, gains in (("skyhook", baselines.Skyhook, {}), ("hybrid", baselines.Hybrid, {}),
                             ("softest", baselines.ConstantDamping, {"u_c": -1.0, "u_k": -1.0})):
        ref = rollout(env, cls.from_env(env, **gains), 1000)
        renv = ResidualEnv(_env(), base=name, scale=0.5)
        assert renv.observation_space == env.observation_space and renv.action_space.shape == (8,)
        ret, info = _episode(renv, lambda o: np.zeros(8, np.float32))
        assert ret == ref.ret and info["a_w"] == ref.info["a_w"], name
        # the policy-side combiner on the plain env
        ep = rollout(env, ResidualPolicy(Zero(), name, 0.5, env=env), 1000)
        assert ep.ret == ref.ret and ep.info["a_w"] == ref.info["a_w"] and ep.steps == ref.steps, name


def test_residual_env_commands_and_observed_base():
    renv = ResidualEnv(_env(), base="skyhook", scale=0.25, observe_base=True)
    assert renv.observation_space.shape == (34 + 8,)
    obs, _ = renv.reset(seed=3)
    ub = renv.base_action.copy()
    assert np.array_equal(obs[-8:], ub) and renv.observation_space.contains(obs)
    a = np.linspace(-1, 1, 8).astype(np.float32)
    assert np.array_equal(renv.action(a), np.clip(ub + np.float32(0.25) * a, -1, 1))
    assert np.array_equal(renv.action(5 * a), renv.action(np.clip(5 * a, -1, 1)))   # the correction is bounded
    seen = []
    inner_step = renv.env.step
    renv.env.step = lambda u: (seen.append(np.array(u)), inner_step(u))[1]
    obs, *_ = renv.step(a)
    assert np.array_equal(seen[0], combine(ub, a, 0.25)) and np.array_equal(obs[-8:], renv.base_action)
    assert combine(np.ones(2), np.ones(2), 2.0).max() == 1.0


@pytest.mark.parametrize("kw, names", [
    (dict(base="nope"), ["base", "'nope'", "skyhook"]),
    (dict(scale=0.0), ["scale", "0.0", "(0, 2]"]),
    (dict(scale=2.5), ["scale", "2.5", "(0, 2]"]),
    (dict(scale=float("nan")), ["scale", "nan"]),
])
def test_bad_residual_parameters_are_named(kw, names):
    with pytest.raises(ValueError) as e:
        ResidualEnv(_env(), **kw)
    for n in names:
        assert n in str(e.value)


def _adapter(n, seed=10):
    from agents.vecenv import SB3VecEnvAdapter

    venv = SB3VecEnvAdapter(gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **KW).unwrapped)
    venv.seed(seed)
    return venv


def test_residual_vecenv_over_the_batched_env():
    """Zero corrections: each sub-env's first episode is the single env's skyhook episode of its seed; a
    sub-env reset by the VecEnv (dones) restarts its row of the base's estimator."""
    env = _env()
    sky = baselines.Skyhook.from_env(env, auto_reset=False)   # only the dones can reset its estimator
    refs = [rollout(env, baselines.Skyhook.from_env(env, auto_reset=False), s) for s in (10, 11, 12)]
    venv = ResidualVecEnv(_adapter(3), base=sky, scale=0.5)
    obs = venv.reset()
    ret, done = np.zeros(3), np.zeros(3, bool)
    fresh = baselines.Skyhook.from_env(env, auto_reset=False)
    restarted = 0
    for _ in range(max(r.steps for r in refs) + 5):
        obs, rew, dones, infos = venv.step(np.zeros((3, 8), np.float32))
        ret[~done] += rew[~done]
        for i in np.flatnonzero(dones):
            if not done[i]:
                assert ret[i] == pytest.approx(refs[i].ret, rel=1e-6) and infos[i]["a_w"] == pytest.approx(
                    refs[i].info["a_w"], rel=1e-6)
            a0, _ = fresh.predict(obs[i], state=None, episode_start=np.array([True]))
            assert np.array_equal(venv.base_action[i], a0)           # the row restarted from rest
            restarted += 1
        done |= dones
    assert done.all() and restarted >= 3
    # observe_base: the terminal observation carries the base action too
    venv = ResidualVecEnv(_adapter(2), base="skyhook", scale=0.5, observe_base=True, env=env)
    obs = venv.reset()
    assert obs.shape == (2, 42) and venv.observation_space.shape == (42,)
    for _ in range(200):
        obs, rew, dones, infos = venv.step(np.zeros((2, 8), np.float32))
        if dones.any():
            i = int(np.flatnonzero(dones)[0])
            assert infos[i]["terminal_observation"].shape == (42,)
            break
    else:
        pytest.fail("no episode ended")


def test_zero_ppo_correction_evaluates_as_the_base(tmp_path):
    """A PPO model trained on ResidualVecEnv (+ VecNormalize) whose action head is zeroed, evaluated on the plain
    env by agents.evaluation.evaluate (batched and one by one) and by load_policy (run.json names the residual)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.evaluation import evaluate, load_policy
    from agents.normalization import save_stats

    env = _env()
    vn = VecNormalize(ResidualVecEnv(_adapter(2), "hybrid", 0.3, env=env), gamma=0.9)
    model = PPO("MlpPolicy", vn, n_steps=32, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(64)
    with torch.no_grad():
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.zero_()
    vn.training = False
    seeds = [1000, 1001, 1002]
    ref = evaluate(baselines.Hybrid.from_env(env), ENV_ID, seeds, KW)
    pol = ResidualPolicy(model, "hybrid", 0.3, vn, env=env)
    for batch in (32, 1):
        got = evaluate(pol, ENV_ID, seeds, KW, batch=batch)
        assert [g["return"] for g in got] == [r["return"] for r in ref]
        assert [g["a_w"] for g in got] == [r["a_w"] for r in ref]
    model.save(tmp_path / "model.zip")
    save_stats(vn, tmp_path / "vecnormalize.json")
    (tmp_path / "run.json").write_text(json.dumps({"algo": "ppo", "env": ENV_ID, "residual": "hybrid",
                                                   "residual_scale": 0.3}))
    loaded = load_policy(str(tmp_path / "model.zip"), env, device="cpu")
    assert isinstance(loaded, ResidualPolicy) and loaded.scale == 0.3
    got = evaluate(loaded, ENV_ID, seeds[:1], KW, batch=1)
    assert got[0]["return"] == ref[0]["return"]


ENV = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")


@pytest.mark.slow
def test_train_residual(tmp_path):
    import train

    out = tmp_path / "res"
    args = ["--algo", "ppo", "--env", ENV_ID, "--preset", "smoke", "--timesteps", "128", "--n-envs", "2",
            "--out", str(out), "--eval-freq", "0", "--eval-episodes", "2", "--checkpoint-freq", "1000",
            "--no-progress", "--residual", "groundhook", "--residual-scale", "0.2", "--env-kwargs",
            *[f"{k}={v}" for k, v in KW.items()]]
    assert train.main(args) == 0
    run = json.loads((out / "run.json").read_text())
    assert run["residual"] == "groundhook" and run["residual_scale"] == 0.2
    res = json.loads((out / "evaluation.json").read_text())
    assert {"groundhook", "ppo + groundhook residual (trained)"} <= set(res)
    # the run's model comes back as a residual policy (evaluate.py, the benchmark)
    from agents.evaluation import load_policy

    assert isinstance(load_policy(str(out / "model.zip"), _env(), device="cpu"), ResidualPolicy)
    # --resume with another residual is refused, naming the option
    r = subprocess.run([sys.executable, str(ROOT / "train.py"), *args, "--residual", "skyhook", "--resume"],
                       cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "residual" in r.stderr, r.stderr[-500:]


@pytest.mark.parametrize("argv, names", [
    (["--residual", "nope"], ["--residual", "'nope'", "skyhook"]),
    pytest.param(["--residual", "skyhook", "--residual-scale", "3"], ["--residual-scale", "3", "(0, 2]"], marks=SLOW),
    pytest.param(["--residual-scale", "0.5"], ["--residual-scale", "--residual"], marks=SLOW),
])
def test_train_residual_option_errors(tmp_path, argv, names):
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, str(ROOT / "train.py"), "--out", str(out), "--preset", "smoke", *argv],
                       cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=120)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and lines[0].startswith("train.py: error: "), r.stderr
    for n in names:
        assert n in lines[0], (n, lines[0])
    assert not out.exists()
