"""agents.twin: the training reward relative to a passive twin on the same episodes (issue 32)."""

import numpy as np
import pytest

import ttb_env  # noqa: F401  (registers the ids)
from agents.twin import PassiveTwinVecEnv, check_reward_baseline
from agents.vecenv import SB3VecEnvAdapter
from ttb_env.envs.vector import TrainTrackBridgeVectorEnv
from ttb_env.io import InputError

KW = dict(speed_range=(85.0, 90.0))  # single-bridge episodes of ~100 control steps: resets within the test


def _twin_env(n):
    ad = SB3VecEnvAdapter(num_envs=n, **KW)
    env = PassiveTwinVecEnv(ad, TrainTrackBridgeVectorEnv(n, **KW))
    env.seed(5)
    return env


def test_relative_reward_is_the_env_reward_minus_passive_on_the_same_episodes():
    """Against an independent passive run with the same seeds: r' = r(actions) - r(passive) at every step,
    through the resets (the twin draws each new episode from the training sub-env's generator state)."""
    n = 2
    env = _twin_env(n)
    ref = SB3VecEnvAdapter(num_envs=n, **KW)
    ref.seed(5)
    env.reset(), ref.reset()
    rng = np.random.default_rng(0)
    shape = (n,) + env.action_space.shape
    resets = 0
    for t in range(300):
        act = rng.uniform(-1, 1, shape).astype(np.float32) if t % 2 else np.zeros(shape, np.float32)
        _, rel, done, infos = env.step(act)
        _, r_pas, done_pas, _ = ref.step(np.zeros(shape, np.float32))
        r_env = np.array([i["reward_env"] for i in infos])
        assert np.array_equal(done, done_pas)  # same episodes (lengths) as passive
        np.testing.assert_allclose(rel, (r_env - r_pas).astype(np.float32), rtol=0, atol=1e-6)
        resets += int(done.sum())
    assert resets >= n


def test_passive_policy_has_zero_relative_reward():
    env = _twin_env(3)
    env.reset()
    zero = np.zeros((3,) + env.action_space.shape, np.float32)
    rel = [env.step(zero)[1] for _ in range(250)]
    assert np.all(np.asarray(rel) == 0.0)


def test_reward_baseline_option_checked():
    assert check_reward_baseline("Passive") == "passive"
    with pytest.raises(InputError, match=r"--reward-baseline = 'twin' is invalid: valid values are \['none', 'passive', 'passive-fit', 'policy'\]"):
        check_reward_baseline("twin")


def test_fitted_beta_is_the_regression_coefficient():
    """``passive-fit``: beta = Cov(r, r_twin) / Var(r_twin) of the steps seen (1 for passive itself, the
    least-squares coefficient of the rewards for another setting)."""
    from agents import twin

    n = 2
    ad = SB3VecEnvAdapter(num_envs=n, **KW)
    env = PassiveTwinVecEnv(ad, TrainTrackBridgeVectorEnv(n, **KW), fit=True)
    env.seed(5)
    env.reset()
    zero = np.zeros((n,) + env.action_space.shape, np.float32)
    for _ in range(twin.FIT_WARMUP + 20):
        env.step(zero)
    assert env.beta == pytest.approx(1.0, abs=1e-6)
    soft = -np.ones_like(zero)  # the softest setting: a reward other than passive's, correlated with it
    env = PassiveTwinVecEnv(SB3VecEnvAdapter(num_envs=n, **KW), TrainTrackBridgeVectorEnv(n, **KW), fit=True)
    env.seed(5)
    env.reset()
    r, rt = [], []
    for _ in range(twin.FIT_WARMUP):
        _, rel, _, infos = env.step(soft)
        e = np.array([i["reward_env"] for i in infos], np.float32)
        r.append(e), rt.append((e - rel) / infos[0]["reward_beta"])  # the twin's reward
    # over the first FIT_WARMUP steps the moments are plain means: beta is the sample regression coefficient
    r, rt = np.concatenate(r), np.concatenate(rt)
    assert env.beta == pytest.approx(np.cov(r, rt, bias=True)[0, 1] / rt.var(), rel=1e-4)
    assert 0.0 < env.beta < 1.0
