"""agents.force: force actions realised by the semi-active damper (clipped-optimal), issue 32."""

import gymnasium as gym
import numpy as np
import pytest

import ttb_env  # noqa: F401  (registers the ids)
from agents.baselines import Layout, Skyhook
from agents.force import ForceEnv, force_scale, force_to_command
from ttb_env.envs.observation import command_to_multiple
from ttb_env.io import InputError

KW = dict(speed_range=(85.0, 90.0))


@pytest.fixture(scope="module")
def env():
    e = gym.make("ttb_env/TrainTrackBridge-v1", **KW)
    yield e
    e.close()


def _rollout_obs(env, steps=80, seed=3):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(1)
    out = [obs]
    for _ in range(steps):
        obs, *_ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        out.append(obs)
    return np.array(out)


def test_zero_force_action_is_the_passive_suspension(env):
    lay = Layout.from_env(env)
    obs = _rollout_obs(env)
    u = force_to_command(obs, np.zeros((len(obs), lay.n_act)), lay)
    assert np.array_equal(u, np.zeros_like(u))


def test_realised_force_is_the_demand_where_the_damper_can_dissipate_it(env):
    """The damping the command sets gives the demanded force c v_rel wherever that needs c in the damper's
    range; a demand against the stroke rate (energy in) gets the softest damper; one beyond c_max gets c_max."""
    lay = Layout.from_env(env)
    obs = _rollout_obs(env)
    n = lay.Nv * lay.n_ctrl
    rng = np.random.default_rng(2)
    f = rng.uniform(-1, 1, (len(obs), n))
    u = force_to_command(obs, np.concatenate([np.zeros((len(obs), n)), f], axis=1), lay)
    lo, hi = lay.c_range
    c0 = np.tile(lay.c0, lay.Nv)
    v = obs[:, lay.obs.stroke_rate.reshape(-1)].astype(float) * lay.obs.rate_scale
    demand = c0 * v + f * np.tile(force_scale(lay), lay.Nv)
    c = command_to_multiple(u[:, n:], lo, hi) * c0
    with np.errstate(divide="ignore", invalid="ignore"):
        m_wanted = demand / (c0 * v)
    inside = (m_wanted > lo * (1 + 1e-9)) & (m_wanted < hi * (1 - 1e-9))
    assert inside.sum() > 50
    np.testing.assert_allclose(c[inside] * v[inside], demand[inside], rtol=1e-5)
    energy_in = demand * v < 0
    assert energy_in.sum() > 10
    np.testing.assert_allclose(c[energy_in], lo * np.broadcast_to(c0, c.shape)[energy_in], rtol=1e-6)
    too_hard = (m_wanted >= hi) & (v != 0)
    assert too_hard.sum() > 10
    np.testing.assert_allclose(c[too_hard], hi * np.broadcast_to(c0, c.shape)[too_hard], rtol=1e-6)
    at_rest = v == 0  # the first observation: no force at any c, the passive setting held
    assert at_rest.sum() > 0 and np.all(u[:, n:][at_rest] == 0.0)


def test_skyhook_is_a_linear_force_law(env):
    """Skyhook's commands equal the force action f = (c_sky v_b - c0 v_rel) / F_REF (its own velocity estimate,
    the stiffness command u_k): the law that is a clipped ratio in commands is linear as a force demand."""
    lay = Layout.from_env(env)
    sky = Skyhook.from_env(env)
    obs, _ = env.reset(seed=11)
    n = lay.Nv * lay.n_ctrl
    compared = 0
    for _ in range(200):
        a, st = sky.predict(obs)
        v_b = (st[:, 0:1] + lay.arm * st[:, 1:2]).reshape(-1)
        v_rel = obs[lay.obs.stroke_rate.reshape(-1)] * lay.obs.rate_scale
        f = (sky.c_sky * v_b - np.tile(lay.c0, lay.Nv) * v_rel) / np.tile(force_scale(lay), lay.Nv)
        if np.all(np.abs(f) <= 1.0) and np.all(v_rel != 0):
            u = force_to_command(obs, np.concatenate([np.full(n, sky.u_k), f]), lay)
            np.testing.assert_allclose(u, a, rtol=0, atol=2e-6)
            compared += 1
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            break
    assert compared > 50


def test_force_env_steps_the_env_with_the_mapped_command():
    a_env = gym.make("ttb_env/TrainTrackBridge-v1", **KW)
    f_env = ForceEnv(gym.make("ttb_env/TrainTrackBridge-v1", **KW))
    lay = Layout.from_env(a_env)
    o1, _ = a_env.reset(seed=4)
    o2, _ = f_env.reset(seed=4)
    rng = np.random.default_rng(5)
    for _ in range(80):
        act = rng.uniform(-1, 1, f_env.action_space.shape)
        o1, r1, term, trunc, _ = a_env.step(force_to_command(o1, act, lay))
        o2, r2, *_ = f_env.step(act)
        assert np.array_equal(o1, o2) and r1 == r2
        if term or trunc:
            break


def test_bad_action_shape_named(env):
    lay = Layout.from_env(env)
    with pytest.raises(InputError, match=r"action shape \(3,\) is invalid: expected \(\.\.\., 8\)"):
        force_to_command(np.zeros(env.observation_space.shape), np.zeros(3), lay)
