"""agents.privileged: a critic that sees the solver state and the exact track ahead, an actor that does not
(asymmetric actor-critic), issue 32."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th

import ttb_env  # noqa: F401  (registers the ids)
from agents.privileged import MaskedFlatten, VisibleModel, asymmetric_policy, privileged_env_kwargs

KW = dict(speed_range=(85.0, 90.0), mr=8, irregularity_components=200)
ID = "ttb_env/TrainTrackBridge-v1"


def test_the_plain_observation_is_the_prefix_of_the_privileged_one():
    """Same dynamics, same actions: the env's own observation is the first entries of the training one, step by
    step, and the extra entries hold the state and the exact track (no survey error)."""
    plain = gym.make(ID, **KW)
    priv = gym.make(ID, **privileged_env_kwargs(KW))
    o1, _ = plain.reset(seed=2)
    o2, _ = priv.reset(seed=2)
    n = o1.size
    assert o2.size > n and np.array_equal(o1, o2[:n])
    rng = np.random.default_rng(0)
    for _ in range(40):
        a = rng.uniform(-1, 1, plain.action_space.shape).astype(np.float32)
        o1, r1, *_ = plain.step(a)
        o2, r2, *_ = priv.step(a)
        assert np.array_equal(o1, o2[:n]) and r1 == r2
    cfg = priv.unwrapped.config
    assert cfg["full_state"] and cfg["track_preview_noise"] == 0.0 and cfg["track_preview_position_error"] == 0.0


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_the_actor_ignores_the_hidden_entries_and_the_critic_reads_them(algo, tmp_path):
    from stable_baselines3 import PPO, SAC

    from agents.vecenv import SB3VecEnvAdapter

    venv = SB3VecEnvAdapter(num_envs=2, **privileged_env_kwargs(KW))
    n_vis = gym.make(ID, **KW).observation_space.shape[0]
    Algo = PPO if algo == "ppo" else SAC
    model = Algo(asymmetric_policy(algo), venv, policy_kwargs={"n_visible": n_vis}, seed=0, device="cpu",
                 **({"n_steps": 8, "batch_size": 16} if algo == "ppo" else {"learning_starts": 10}))
    rng = np.random.default_rng(1)
    x = rng.normal(size=(4,) + venv.observation_space.shape).astype(np.float32)
    y = x.copy()
    y[:, n_vis:] = rng.normal(size=y[:, n_vis:].shape)  # other hidden entries
    a_x, _ = model.predict(x, deterministic=True)
    a_y, _ = model.predict(y, deterministic=True)
    assert np.array_equal(a_x, a_y)
    pol = model.policy
    tx, ty = th.as_tensor(x), th.as_tensor(y)
    with th.no_grad():
        if algo == "ppo":
            v_x, v_y = pol.predict_values(tx), pol.predict_values(ty)
        else:
            act = th.as_tensor(a_x)
            v_x, v_y = pol.critic(tx, act)[0], pol.critic(ty, act)[0]
    assert not th.allclose(v_x, v_y)
    # saved and loaded, the policy keeps its mask; on the plain observation it pads the hidden entries
    model.save(tmp_path / "model")
    loaded = Algo.load(tmp_path / "model", device="cpu")
    vm = VisibleModel(loaded, n_vis)
    assert vm.observation_space.shape == (n_vis,)
    a_v, _ = vm.predict(x[:, :n_vis], deterministic=True)
    assert np.array_equal(a_v, a_x)


def test_masked_flatten_checks_its_size():
    space = gym.spaces.Box(-1, 1, (5,))
    assert th.equal(MaskedFlatten(space, 3)(th.ones(2, 5)), th.tensor([[1.0, 1, 1, 0, 0]] * 2))
    with pytest.raises(ValueError, match=r"n_visible = 6 is invalid: valid range is \[1, 5\]"):
        MaskedFlatten(space, 6)
