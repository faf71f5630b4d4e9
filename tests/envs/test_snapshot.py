"""Snapshots (ttb_env.envs.snapshot): a restored env continues bit for bit as the original, in the same env,
after pickling, in a fresh env and in sub-envs of a vector env; other configurations are refused."""

import math
import pickle

import gymnasium as gym
import numpy as np
import pytest

import ttb_env  # noqa: F401

ID = "ttb_env/Line-v1"
KW = dict(speed_range=(80.0, 90.0))  # (shorter episodes)


def _env(**kw):
    return gym.make(ID, **{**KW, **kw}).unwrapped


def _actions(env, n, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(-1, 1, (n,) + env.action_space.shape).astype(np.float32)


def _run(env, actions):
    """Observations, rewards, ends and every numeric info value of the steps of ``actions`` (stops at an end)."""
    out = []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs.copy(), r, term, {k: np.asarray(v).copy() for k, v in info.items() if k != "en1990_level"}))
        if term:
            break
    return out


def _assert_same(a, b):
    assert len(a) == len(b)
    for (o1, r1, t1, i1), (o2, r2, t2, i2) in zip(a, b):
        assert np.array_equal(o1, o2) and r1 == r2 and t1 == t2
        assert i1.keys() == i2.keys()
        for k in i1:
            assert np.array_equal(i1[k], i2[k], equal_nan=True), k


@pytest.fixture(scope="module")
def branch():
    """An env 60 steps into an episode, its state, the next 120 actions and what they gave."""
    env = _env()
    env.reset(seed=5)
    for a in _actions(env, 60, 1):
        env.step(a)
    state = env.get_state()
    acts = _actions(env, 120, 2)
    return env, state, acts, _run(env, acts)


def test_continuation_is_bit_for_bit(branch):
    env, state, acts, ref = branch
    env.set_state(state)
    _assert_same(_run(env, acts), ref)
    env.reset(seed=11)  # another episode in between: its tables are written back
    env.step(acts[0])
    env.set_state(state)
    _assert_same(_run(env, acts), ref)


def test_pickled_state_in_a_fresh_env(branch):
    _, state, acts, ref = branch
    fresh = _env()  # never reset
    fresh.set_state(pickle.loads(pickle.dumps(state)))
    _assert_same(_run(fresh, acts), ref)


def test_single_state_into_vector_subenvs(branch):
    _, state, acts, ref = branch
    vec = gym.make_vec(ID, num_envs=3, vectorization_mode="vector_entry_point", **KW).unwrapped
    vec.reset(seed=40)
    other = _env()
    other.reset(seed=41)  # sub-env 1's episode, as a single env
    vec.set_state(state, [0, 2])
    a1 = _actions(other, len(ref), 3)
    ref1 = _run(other, a1)
    for k, (o, r, t, info) in enumerate(ref):
        obs, rew, term, _, vinfo = vec.step(np.stack([acts[k], a1[k], acts[k]]))
        for e in (0, 2):
            assert np.array_equal(obs[e], o) and rew[e] == r and term[e] == t
            assert vinfo["a_w"][e] == info["a_w"] and np.array_equal(vinfo["suspension_c"][e], info["suspension_c"])
        assert np.array_equal(obs[1], ref1[k][0]) and rew[1] == ref1[k][1]


def test_state_without_records(branch):
    """Without records the continuation's physics and running metrics are the same; the end-of-episode metrics
    that read the records are NaN, not wrong."""
    env, state, acts, _ = branch
    env.set_state(state)
    lean = env.get_state(records=False)
    full = env.get_state()
    n = env.n_steps_episode
    acts = np.zeros((n,) + env.action_space.shape, np.float32)
    env.set_state(full)
    ref = _run(env, acts)
    env.set_state(lean)
    got = _run(env, acts)
    assert ref[-1][2] and got[-1][2]  # (both ran to the episode's end)
    for (o1, r1, _, i1), (o2, r2, _, i2) in zip(ref, got):
        assert np.array_equal(o1, o2) and r1 == r2 and i1["a_w"] == i2["a_w"]
    assert math.isfinite(ref[-1][3]["sperling_wz"]) and math.isnan(got[-1][3]["sperling_wz"])
    assert math.isnan(got[-1][3]["nmv_z"])


def test_other_configuration_is_refused(branch):
    _, state, _, _ = branch
    with pytest.raises(ValueError, match="speed_range"):
        _env(speed_range=(70.0, 90.0)).set_state(state)
    with pytest.raises(ValueError, match="EnvState"):
        _env().set_state({"q": 0})


def test_ended_state_autoresets_in_the_vector_env():
    env = _env()
    env.reset(seed=2)
    a = np.zeros(env.action_space.shape, np.float32)
    while not env.step(a)[2]:
        pass
    state = env.get_state(records=False)
    vec = gym.make_vec(ID, num_envs=2, vectorization_mode="vector_entry_point", **KW).unwrapped
    vec.set_state(state, [0, 1])
    obs, rew, term, _, info = vec.step(np.zeros((2,) + a.shape, np.float32))
    assert not term.any() and np.all(rew == 0.0)  # NEXT_STEP: both reset instead of stepping
    assert np.all(obs[:, env.observation_layout.position] == 0.0)  # (a new episode's first observation)


def test_track_preview_state_into_vector_subenvs():
    """The v2 ids' survey table travels with the state (an episode table)."""
    env = gym.make("ttb_env/Line-v2", **KW).unwrapped
    env.reset(seed=8)
    acts = _actions(env, 40, 4)
    for a in acts[:20]:
        env.step(a)
    state = env.get_state(records=False)
    ref = _run(env, acts[20:])
    vec = gym.make_vec("ttb_env/Line-v2", num_envs=2, vectorization_mode="vector_entry_point", **KW).unwrapped
    vec.reset(seed=9)
    vec.set_state(state, 1)
    for k, (o, r, _, _) in enumerate(ref):
        obs, rew, _, _, _ = vec.step(np.stack([acts[20 + k]] * 2))
        assert np.array_equal(obs[1], o) and rew[1] == r


def test_override_track_changes_only_the_future_and_is_undone():
    """A planner's unknown future: another draw of the track beyond x; the envs ride their own track before it,
    and restoring gives the episode's tables back exactly."""
    env = _env()
    opts = dict(speed=85.0, irregularity="german-low")
    env.reset(seed=0, options={**opts, "irregularity_seed": 1})
    acts = _actions(env, 60, 5)
    state = env.get_state(records=False)
    alt = _env()
    alt.reset(seed=0, options={**opts, "irregularity_seed": 2})
    other = alt.get_state(records=False).tables
    vec = gym.make_vec(ID, num_envs=2, vectorization_mode="vector_entry_point", **KW).unwrapped
    vec.set_state(state, [0, 1])
    before = vec.core.E.irrC.copy()
    x = float(vec.solver.axle_positions()[0].max())  # the front axle
    far = vec.core.override_track([1], x + 1e3, x + 1.2e3, other, 5.0)  # beyond the 60 steps' reach (~51 m)
    near = vec.core.override_track([0], x + 10.0, x + 200.0, other, 5.0)
    ref = _run(env, acts)
    o_near, o_far = [], []
    for a in acts:
        obs, *_ = vec.step(np.stack([a, a]))
        o_near.append(obs[0])
        o_far.append(obs[1])
    assert all(np.array_equal(o, r[0]) for o, r in zip(o_far, ref))
    assert not all(np.array_equal(o, r[0]) for o, r in zip(o_near, ref))
    vec.core.restore_track(near)
    vec.core.restore_track(far)
    assert np.array_equal(vec.core.E.irrC, before)
