"""The noise of a learner's returns with and without a passive twin (issue 32, ``train.py --reward-baseline``).

    python -m agents.studies reward-baseline-noise              # Line-v1, 8 training sub-envs (seeds 0-7), 2 500 steps

A policy (``passive+noise``: the zero command with white noise of std 0.37, PPO's from-scratch exploration;
``const+noise``: the best constant of docs/training.md, u_k = -1, u_c = -2/3, with the same noise;
``skyhook+noise``) runs on the batched env beside its passive twin (:class:`agents.twin.PassiveTwinVecEnv`).
For each discount, the std over steps and sub-envs of the discounted return (Monte Carlo, to the end of the
run) of the env's reward, of the reward relative to the twin (``beta = 1``) and relative with the fitted
``beta`` (``passive-fit``, the regression coefficient of the rewards).  The advantage of any deviation is the
same for all three (the twin does not depend on the actions), so the ratio of the stds is the gain in
signal-to-noise ratio (``python -m agents.studies learning-signal``: the advantages).
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import ttb_env  # noqa: F401
from agents.baselines import Skyhook
from agents.twin import PassiveTwinVecEnv
from agents.vecenv import SB3VecEnvAdapter
from ttb_env.envs.config import DEFAULT_ENV_ID

SIGMA = 0.37  # std of the exploration noise [-] (exp(log_std_init = -1) of ppo.yml's from-scratch entry)


def discounted(x, gamma, tail):
    """Discounted returns of the rows of ``x`` (steps, envs) from every step, the last ``tail`` steps cut."""
    out, acc = np.zeros_like(x), np.zeros(x.shape[1])
    for t in range(len(x) - 1, -1, -1):
        acc = x[t] + gamma * acc
        out[t] = acc
    return out[: len(x) - tail]


def main(argv=None, prog=None) -> int:
    p = argparse.ArgumentParser(prog=prog, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default=DEFAULT_ENV_ID)
    p.add_argument("--n-envs", type=int, default=8)
    p.add_argument("--steps", type=int, default=2500, help="control steps of the run")
    p.add_argument("--gammas", type=float, nargs="+", default=[0.9, 0.98, 0.99])
    a = p.parse_args(argv)

    def vector_env():
        return gym.make_vec(a.env, num_envs=a.n_envs, vectorization_mode="vector_entry_point").unwrapped

    ad = SB3VecEnvAdapter(vector_env())
    env = PassiveTwinVecEnv(ad, vector_env())
    probe = gym.make(a.env)
    n, n_act = a.n_envs, env.action_space.shape[0]
    const = np.r_[-np.ones(n_act // 2), np.full(n_act - n_act // 2, -2 / 3)]
    rng = np.random.default_rng(0)
    print(f"{a.env}: {n} sub-envs x {a.steps} steps, exploration noise std {SIGMA}")
    print("| policy | gamma | std of G, env reward | relative (beta 1) | beta fitted | relative (fitted) | gain |")
    print("|---|---|---|---|---|---|---|")
    for name in ("passive+noise", "const+noise", "skyhook+noise"):
        env.seed(0)
        obs = env.reset()
        sky = [Skyhook.from_env(probe) for _ in range(n)]
        r_env, r_twin = [], []
        for _ in range(a.steps):
            if name == "passive+noise":
                base = np.zeros((n, n_act))
            elif name == "const+noise":
                base = np.tile(const, (n, 1))
            else:
                base = np.stack([s.predict(o)[0] for s, o in zip(sky, obs)])
            act = np.clip(base + SIGMA * rng.standard_normal((n, n_act)), -1, 1)
            obs, rel, _, infos = env.step(act)
            e = np.array([i["reward_env"] for i in infos])
            r_env.append(e), r_twin.append(e - rel)
        r_env, r_twin = np.array(r_env), np.array(r_twin)
        beta = np.cov(r_env.ravel(), r_twin.ravel())[0, 1] / r_twin.var()
        for g in a.gammas:
            tail = int(5 / (1 - g))
            ge, gt = discounted(r_env, g, tail), discounted(r_twin, g, tail)
            s0, s1, s2 = ge.std(), (ge - gt).std(), (ge - beta * gt).std()
            print(f"| {name} | {g:g} | {s0:.2f} | {s1:.2f} | {beta:.2f} | {s2:.2f} | {s0 / s2:.1f}x |")
    return 0
