"""Fixed-seed trajectories of every registered id, single and vector, through the public API only.

``python tests/_trajectories.py OUT.npz ID...`` writes them for the given ids; ``tests/envs/test_trajectories.py``
replays them and compares with the stored files: :data:`RELEASES` (the ids of ``tests/data/trajectories_29eb3cb.npz``
recorded at commit 29eb3cb, before the architecture's rewrite; the line ids recorded when they were released).
"""

from __future__ import annotations

import sys

import gymnasium as gym
import numpy as np

import ttb_env
from ttb_env.envs import ENV_CONFIGS

N_VEC = 16           #: sub-envs of the vector rollouts
VEC_STEPS = 300      #: vector steps (several autoresets on every id)
SINGLE_EXTRA = 40    #: steps of the second episode of the single rollouts
EXACT_STEPS = 40     #: steps of the rollout recorded with the exact physics
#: ids with a rollout recorded with the exact physics (their files hold it; a file written anew stores the compiled
#: env's rollout under that name)
EXACT_IDS = ("ttb_env/TrainTrackBridge-v0", "ttb_env/TrainTrackBridge-v1", "ttb_env/TrainTrackBridge-v2")
#: the stored trajectories (file in tests/data) and the ids each holds
RELEASES = {"trajectories_29eb3cb.npz": ("ttb_env/TrainTrackBridge-v0", "ttb_env/PaperCar-v0",
                                         "ttb_env/FullCarComfort-v0"),
            "trajectories_line_v0.npz": ("ttb_env/Line-v0", "ttb_env/Viaduct-v0"),
            "trajectories_v1.npz": ("ttb_env/Line-v1", "ttb_env/Viaduct-v1", "ttb_env/TrainTrackBridge-v1",
                                    "ttb_env/FullCarComfort-v1"),
            "trajectories_v2.npz": ("ttb_env/Line-v2", "ttb_env/Viaduct-v2", "ttb_env/TrainTrackBridge-v2"),
            "trajectories_v3.npz": ("ttb_env/Line-v3", "ttb_env/Viaduct-v3")}
#: ids whose single rollout stops after this many steps (their episodes are thousands of steps long)
SINGLE_MAX = {"ttb_env/Line-v0": 1500, "ttb_env/Line-v1": 1500, "ttb_env/Line-v2": 1500, "ttb_env/Line-v3": 1500}


def _actions(rng, shape):
    # beyond [-1, 1] on purpose: clipping is part of the transition
    return rng.uniform(-1.2, 1.2, size=shape)


def _put(store, prefix, t, info, mask=None):
    for key, value in info.items():
        if key.startswith("_"):
            continue
        if mask is not None:
            m = np.asarray(info["_" + key], bool) & mask
            if key == "en1990_level":
                value = np.where(m, np.asarray(value, dtype=object), "").astype(str)
            else:
                v = np.asarray(value, dtype=np.float64)  # (N,) or, for the settings, (N, Nv, n_ctrl)
                value = np.where(m.reshape(m.shape + (1,) * (v.ndim - 1)), v, np.nan)
        elif key == "en1990_level":
            value = np.asarray(str(value))
        else:
            value = np.asarray(value, dtype=np.float64)
        store.setdefault(f"{prefix}/info/{key}", {})[t] = value


def _stack(store, n_steps, shape_of):
    out = {}
    for name, by_t in store.items():
        first = next(iter(by_t.values()))
        fill = "" if first.dtype.kind == "U" else np.nan
        arr = np.full((n_steps,) + first.shape, fill, dtype=first.dtype if fill == "" else np.float64)
        if fill == "":
            arr = arr.astype("<U16")
        for t, v in by_t.items():
            arr[t] = v
        out[name] = arr
    return out


def rollout_single(env_id, backend="auto", n_extra=SINGLE_EXTRA, max_steps=None):
    """One whole episode (seed 7) then ``n_extra`` steps of a second one (seed 8).

    ``backend`` names the stored rollout that this one is compared with: ``"auto"`` the env's own, ``"exact"``
    the one recorded with the exact physics (``CMSSolver``, analytic shapes), which the envs had as a second
    backend until issue 33: the env, which steps only the compiled physics, replays it to the round-off of the
    shape tables."""
    env = gym.make(env_id).unwrapped
    rng = np.random.default_rng(1234)
    p = f"single/{backend}/{env_id}"
    obs, rew, term, trunc, store = [], [], [], [], {}
    o, info = env.reset(seed=7)
    obs.append(o)
    _put(store, p, 0, info)
    t, second = 0, False
    while True:
        o, r, te, tr, info = env.step(_actions(rng, env.action_space.shape))
        t += 1
        obs.append(o), rew.append(r), term.append(te), trunc.append(tr)
        _put(store, p, t, info)
        if max_steps is not None and t >= max_steps:
            break
        if (te or tr) and not second:
            o, info = env.reset(seed=8)
            t += 1
            obs.append(o), rew.append(np.nan), term.append(False), trunc.append(False)
            _put(store, p, t, info)
            second, left = True, n_extra
            continue
        if second:
            left -= 1
            if left == 0 or te or tr:
                break
    env.close()
    n = len(obs)
    out = {f"{p}/obs": np.array(obs, np.float64), f"{p}/reward": np.array([np.nan] + rew, np.float64),
           f"{p}/terminated": np.array([False] + term), f"{p}/truncated": np.array([False] + trunc)}
    out.update(_stack(store, n, None))
    return out


def rollout_vector(env_id, num_envs=N_VEC, n_steps=VEC_STEPS):
    """``n_steps`` steps of the natively batched env (seed 0, NEXT_STEP autoreset)."""
    env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
    rng = np.random.default_rng(4321)
    p = f"vector/{env_id}"
    obs, rew, term, trunc, store = [], [], [], [], {}
    o, info = env.reset(seed=0)
    obs.append(o)
    every = np.ones(num_envs, bool)
    _put(store, p, 0, info, every)
    for t in range(1, n_steps + 1):
        o, r, te, tr, info = env.step(_actions(rng, env.action_space.shape))
        obs.append(o), rew.append(r), term.append(te), trunc.append(tr)
        _put(store, p, t, info, every)
    env.close()
    n = n_steps + 1
    z = np.zeros(num_envs, bool)
    out = {f"{p}/obs": np.array(obs, np.float64), f"{p}/reward": np.array([np.full(num_envs, np.nan)] + rew),
           f"{p}/terminated": np.array([z] + term), f"{p}/truncated": np.array([z] + trunc)}
    out.update(_stack(store, n, None))
    return out


def all_rollouts(ids=tuple(ENV_CONFIGS)):
    out = {}
    for env_id in ids:
        out.update(rollout_single(env_id, max_steps=SINGLE_MAX.get(env_id)))
        out.update(rollout_vector(env_id))
    for env_id in EXACT_IDS:
        if env_id in ids:
            out.update(rollout_single(env_id, backend="exact", max_steps=EXACT_STEPS))
    return out


if __name__ == "__main__":
    data = all_rollouts(tuple(sys.argv[2:]) or tuple(ENV_CONFIGS))
    np.savez_compressed(sys.argv[1], **data)
    print(f"{len(data)} arrays, ttb_env from {ttb_env.__file__}")
