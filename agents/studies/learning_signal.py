"""What a learner from scratch sees (issue 32, point 1): the advantage of a deviation from passive, by branching.

    python -m agents.studies learning-signal                      # Line-v1, validation seeds 900-902
    python -m agents.studies learning-signal --seeds 1 --every 600 --holds 1 10

A learner from scratch starts at passive (a zero action) and must find, from its own noisy returns, that other
commands pay.  At every ``--every``-th control step of passive episodes on the validation seeds, the env is
snapshot (``env.get_state``) and continued ``--horizon`` steps: once passive, and once per deviation held for
``h`` steps (``--holds``) and passive after it.  The same track follows both branches (common random numbers),
so the difference of their discounted returns is the deviation's own effect: the advantage a learner with
discount ``gamma`` has to find, against the spread of passive's discounted return over the same starts (what
the track ahead, unobserved, adds to every sample of it).

Deviations: ``k-1`` the softest stiffness command (u_k = -1, damping passive), ``c-1`` the softest damping
command (u_c = -1, stiffness passive), ``sky`` skyhook's action (its estimator run along the passive episode).
Prints, per deviation, hold and discount, the mean advantage, its standard error and the fraction of starts
where it is positive, then the spread of passive's discounted return.
"""

from __future__ import annotations

import argparse
import copy

import gymnasium as gym
import numpy as np

import ttb_env  # noqa: F401
from agents.baselines import Skyhook
from ttb_env.envs.config import DEFAULT_ENV_ID
from ttb_env.seeds import validation_seeds

DEVIATIONS = ("k-1", "c-1", "sky")


def main(argv=None, prog=None) -> int:
    p = argparse.ArgumentParser(prog=prog, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default=DEFAULT_ENV_ID)
    p.add_argument("--seeds", type=int, default=3, help="validation episodes (seeds 900, 901, ...)")
    p.add_argument("--every", type=int, default=300, help="control steps between branch points")
    p.add_argument("--steps", type=int, default=3300, help="control steps of each passive episode used")
    p.add_argument("--horizon", type=int, default=400, help="control steps of each branch")
    p.add_argument("--holds", type=int, nargs="+", default=[1, 10, 100, 400], help="control steps of a deviation")
    p.add_argument("--gammas", type=float, nargs="+", default=[0.9, 0.98, 0.99, 0.995, 1.0])
    a = p.parse_args(argv)
    env = gym.make(a.env)
    u = env.unwrapped
    n_act = env.action_space.shape[0]
    n_k = n_act // 2  # the stiffness commands first, then the damping commands (the env's action layout)
    passive = np.zeros(n_act, np.float32)
    disc = {g: g ** np.arange(a.horizon) for g in a.gammas}

    def action(name, obs, sky):
        if name == "sky":
            return sky.predict(obs)[0]
        out = passive.copy()
        out[slice(0, n_k) if name == "k-1" else slice(n_k, n_act)] = -1.0
        return out

    def branch(state, obs, sky0, name=None, hold=0):
        u.set_state(state)
        sky = copy.deepcopy(sky0)
        rewards = np.zeros(a.horizon)
        for t in range(a.horizon):
            act = action(name, obs, sky) if name is not None and t < hold else passive
            if name == "sky" and t >= hold:
                sky.predict(obs)  # the estimator follows the episode
            obs, r, term, _, _ = env.step(act)
            rewards[t] = r
            if term:
                break
        return rewards

    base = {g: [] for g in a.gammas}
    adv = {(n, h, g): [] for n in DEVIATIONS for h in a.holds for g in a.gammas}
    for seed in list(validation_seeds(a.seeds)):
        obs, _ = env.reset(seed=seed)
        sky = Skyhook.from_env(env)
        for t in range(a.steps):
            if t >= a.every and t % a.every == 0:
                state = u.get_state(records=False)
                r0 = branch(state, obs, sky)
                for g in a.gammas:
                    base[g].append(float(r0 @ disc[g]))
                for n in DEVIATIONS:
                    for h in a.holds:
                        d = branch(state, obs, sky, n, h) - r0
                        for g in a.gammas:
                            adv[n, h, g].append(float(d @ disc[g]))
                u.set_state(state)
            sky.predict(obs)
            obs, _, term, _, _ = env.step(passive)
            if term:
                break
    print(f"{a.env}: {len(base[a.gammas[0]])} branch points, horizon {a.horizon} control steps")
    print("| deviation | hold [steps] | gamma | advantage | s.e. | fraction > 0 |")
    print("|---|---|---|---|---|---|")
    for (n, h, g), v in adv.items():
        v = np.asarray(v)
        print(f"| {n} | {h} | {g:g} | {v.mean():+.3f} | {v.std() / np.sqrt(len(v)):.3f} | {(v > 0).mean():.2f} |")
    print("| passive's discounted return | | gamma | mean | std over starts | |")
    for g in a.gammas:
        print(f"| | | {g:g} | {np.mean(base[g]):.2f} | {np.std(base[g]):.2f} | |")
    return 0
