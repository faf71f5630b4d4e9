"""ttb_env/envs/observation.py: the env's scales, observation layout, command map and info keys are the ones
the environments use (one definition, read by the baselines, the evaluation and the benchmark)."""

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import ttb_env  # noqa: F401  (registers the ids)
from ttb_env.envs import observation as ob

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

ENV_ID = "ttb_env/TrainTrackBridge-v0"
SMALL = {"mr": 8, "irregularity_components": 200}


BOUNDS = [(0.5, 1.5), (0.2, 3.0), (0.3, 1.0), (1.0, 2.7), (1.0, 1.0), (0.123456789, 4.56789)]


def test_scales_are_the_envs():
    from ttb_env.envs import ttb

    assert (ob.A_SCALE, ob.RATE_SCALE, ob.SPEED_SCALE, ob.VEL_SCALE, ob.VEL_HP_HZ) == (1.0, 0.1, 100.0, 0.01, 0.1)
    for name in ("A_SCALE", "RATE_SCALE", "SPEED_SCALE", "VEL_SCALE", "VEL_HP_HZ"):
        if hasattr(ttb, name):  # until ttb.py imports them from observation.py: kept equal here
            assert getattr(ttb, name) == getattr(ob, name), name


def test_command_map_is_piecewise_linear_through_its_bounds():
    rng = np.random.default_rng(0)
    u = np.concatenate([rng.uniform(-1, 1, 4000), [-1.0, -0.5, -0.0, 0.0, 0.5, 1.0, 1e-300, -1e-300]])
    for lo, hi in BOUNDS:
        m = ob.command_to_multiple(u, lo, hi)
        assert m.dtype == np.float64 and m.shape == u.shape
        np.testing.assert_allclose(m, np.where(u >= 0, 1 + u * (hi - 1), 1 + u * (1 - lo)), rtol=1e-15, atol=0)
        # the array function is the compiled scalar map, element by element
        np.testing.assert_array_equal(m[:50], [ob.to_multiple(x, lo, hi) for x in u[:50]])
    assert ob.command_to_multiple(0.0, 0.5, 1.5) == 1.0
    assert ob.command_to_multiple(-1.0, 0.5, 1.5) == 0.5 and ob.command_to_multiple(1.0, 0.5, 1.5) == 1.5
    assert ob.command_to_multiple(np.zeros((2, 3)), 0.5, 1.5).shape == (2, 3)


def test_multiple_to_command_inverts_and_clips():
    u = np.linspace(-1, 1, 41)
    for lo, hi in BOUNDS:
        m = ob.command_to_multiple(u, lo, hi)
        back = ob.multiple_to_command(m, lo, hi)
        # where a bound equals 1 the map is flat on that side and its inverse gives 0
        expect = np.where(u >= 0, u if hi > 1 else 0.0, u if lo < 1 else 0.0)
        np.testing.assert_allclose(back, expect, atol=1e-12)
    assert ob.multiple_to_command(10.0, 0.2, 3.0) == 1.0 and ob.multiple_to_command(0.0, 0.2, 3.0) == -1.0


def test_env_applies_the_command_map():
    """End to end: the env's suspension after a step is the passive value times the map's multiple."""
    env = gym.make(ENV_ID, **SMALL)
    u = env.unwrapped
    env.reset(seed=0)
    a = np.linspace(-1, 1, env.action_space.shape[0])
    env.step(a)
    s = u.solver
    m = u.Nv * u.n_ctrl
    uk, uc = a[:m].reshape(u.Nv, -1), a[m:].reshape(u.Nv, -1)
    idx = u.ctrl_idx
    k = np.asarray(s.k).reshape(u.Nv, -1)[:, idx]
    c = np.asarray(s.c).reshape(u.Nv, -1)[:, idx]
    # one definition of the map: the env's settings are the passive values times the map's multiples, bit for bit
    np.testing.assert_array_equal(k, u.vehicle_model.k0[idx] * ob.command_to_multiple(uk, *u.k_range))
    np.testing.assert_array_equal(c, u.vehicle_model.c0[idx] * ob.command_to_multiple(uc, *u.c_range))


@pytest.mark.parametrize("kw", [{"velocity_estimates": False}, {"velocity_estimates": True},
                                {"velocity_estimates": False, "full_state": True},
                                {"velocity_estimates": True, "full_state": True, "controlled": "all"}])
def test_layout_indexes_the_observation(kw):
    from agents.baselines import env_observation_layout

    env = gym.make(ENV_ID, **SMALL, **kw)
    u = env.unwrapped
    lay = env_observation_layout(env)
    assert lay.n_obs == env.observation_space.shape[0]
    assert (lay.Nv, lay.n_ctrl) == (u.Nv, u.n_ctrl) and lay.stroke_scale == u.config["stroke_limit"]
    # every entry indexed exactly once
    parts = [lay.a_z, lay.pitch, lay.stroke, lay.stroke_rate, lay.u_k, lay.u_c, [lay.position, lay.speed],
             lay.v_bounce, lay.v_pitch, np.arange(lay.n_obs)[lay.state]]
    flat = np.sort(np.concatenate([np.ravel(p) for p in parts]).astype(int))
    np.testing.assert_array_equal(flat, np.arange(lay.n_obs))
    obs, _ = env.reset(seed=3, options={"speed": 61.0})
    a = np.linspace(-0.9, 0.7, env.action_space.shape[0]).astype(np.float32)
    for _ in range(4):
        obs, *_ = env.step(a)
    m = u.Nv * u.n_ctrl
    np.testing.assert_array_equal(obs[lay.u_k], a[:m].reshape(u.Nv, -1))
    np.testing.assert_array_equal(obs[lay.u_c], a[m:].reshape(u.Nv, -1))
    assert obs[lay.speed] * lay.speed_scale == pytest.approx(61.0)
    assert 0.0 < obs[lay.position] < 1.0
    assert np.all(np.abs(obs[lay.stroke]) < 1.0) and np.any(obs[lay.stroke_rate] != 0.0)
    assert np.any(obs[lay.a_z] != 0.0) and np.any(obs[lay.pitch] != 0.0)
    if u.config["velocity_estimates"]:
        assert lay.v_bounce.shape == lay.v_pitch.shape == (u.Nv,) and np.any(obs[lay.v_bounce] != 0.0)
    else:
        assert lay.v_bounce.size == lay.v_pitch.size == 0
    if u.config["full_state"]:
        assert lay.n_state > 0 and obs[lay.state].size == 2 * lay.n_state
    else:
        assert obs[lay.state].size == 0


def test_layout_is_pure_and_checks_its_arguments():
    a = ob.observation_layout(2, 2, True, True, 30)
    b = ob.observation_layout(2, 2, True, True, 30)
    for f in ("a_z", "pitch", "stroke", "stroke_rate", "u_k", "u_c", "v_bounce", "v_pitch"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    assert a.n_obs == 2 * 10 + 2 + 4 + 60 and a.per_car == 10 and a.n_act == 8
    np.testing.assert_array_equal(a.a_z, [0, 10])
    np.testing.assert_array_equal(a.stroke, [[2, 3], [12, 13]])
    np.testing.assert_array_equal(a.u_c, [[8, 9], [18, 19]])
    assert (a.position, a.speed) == (20, 21) and list(a.v_bounce) == [22, 23] and list(a.v_pitch) == [24, 25]
    assert a.state == slice(26, 86)
    with pytest.raises(ValueError, match="Nv"):
        ob.observation_layout(0, 2)


def _run(env, seed=0):
    obs, info0 = env.reset(seed=seed)
    infos = []
    while True:
        obs, r, term, trunc, info = env.step(np.zeros(env.action_space.shape, np.float32))
        infos.append(info)
        if term or trunc:
            return info0, infos


def test_info_keys_are_the_envs():
    env = gym.make(ENV_ID, **SMALL, speed_range=(90.0, 90.0))
    info0, infos = _run(env)
    assert list(info0) == list(ob.INFO_KEYS) + list(ob.SETTING_INFO_KEYS)
    assert list(infos[0]) == list(ob.INFO_KEYS) + list(ob.SETTING_INFO_KEYS) + list(ob.INFO_FLAG_KEYS)
    assert set(infos[-1]) == set(ob.INFO_KEYS) | set(ob.SETTING_INFO_KEYS) | set(ob.INFO_FLAG_KEYS) | \
        set(ob.FINAL_INFO_KEYS)
    assert set(ob.METRIC_KEYS) <= set(ob.INFO_KEYS) and set(ob.FINAL_METRIC_KEYS) <= set(ob.FINAL_INFO_KEYS)
    for k in ob.METRIC_KEYS + ob.FINAL_METRIC_KEYS:
        assert np.isfinite(infos[-1][k]), k


def test_consumers_read_keys_the_env_defines():
    from agents import evaluation, sb3
    from ttb_env.benchmark import runner

    env_keys = set(ob.INFO_KEYS) | set(ob.FINAL_INFO_KEYS)
    assert set(evaluation.EPISODE_INFO_KEYS) <= env_keys
    assert set(sb3.COMFORT_KEYS) <= env_keys
    assert set(runner.METRICS) - {"return"} <= env_keys
