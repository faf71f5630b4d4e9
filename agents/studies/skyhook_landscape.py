"""How much is left around skyhook? Its validation a_w over a grid of its own gains (issue 18's limits).

    python -m agents.studies skyhook-landscape                       # Line-v1, validation seeds 900-909
    python -m agents.studies skyhook-landscape --env ttb_env/Viaduct-v1 --seeds 10

A residual agent starts at skyhook (``agents.residual``) and can reach, among others, every skyhook with
other gains.  This script evaluates continuous skyhook on the validation seeds (the seeds tuning sees)
for ``c_sky`` x ``f_c`` x ``u_k`` around the tuned defaults (``agents.baselines.Skyhook``: ``c_sky`` = 7e4
N s/m, ``f_c`` = 0.05 Hz, ``u_k`` = -1) and prints each point's a_w [m/s²] and its paired change against
the default [%] (mean over the same episodes).  A flat landscape says that the gain to be had lies outside
the skyhook family (other information, other structure), not in re-tuning it.
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

from agents.baselines import Skyhook
from agents.evaluation import evaluate
from ttb_env.envs.config import DEFAULT_ENV_ID
from ttb_env.seeds import validation_seeds


def main(argv=None, prog=None) -> int:
    p = argparse.ArgumentParser(prog=prog, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default=DEFAULT_ENV_ID)
    p.add_argument("--seeds", type=int, default=10, help="validation episodes (seeds 900, 901, ...)")
    p.add_argument("--c-sky", type=float, nargs="+", default=[3.5e4, 7e4, 1.4e5, 2.8e5], help="[N s/m]")
    p.add_argument("--f-c", type=float, nargs="+", default=[0.05, 0.3], help="[Hz]")
    p.add_argument("--u-k", type=float, nargs="+", default=[-1.0, 0.0], help="stiffness command [-]")
    a = p.parse_args(argv)
    import gymnasium as gym

    env = gym.make(a.env)
    seeds = validation_seeds(a.seeds)
    t0 = time.time()
    base = evaluate(Skyhook.from_env(env), a.env, seeds)
    ref = np.array([e["a_w"] for e in base])
    print(f"{a.env}, validation seeds {seeds[0]}..{seeds[-1]}: default skyhook a_w {ref.mean():.5f} m/s²")
    print("| c_sky [N s/m] | f_c [Hz] | u_k | a_w [m/s²] | vs default [%] |\n|---|---|---|---|---|")
    for c, f, k in itertools.product(a.c_sky, a.f_c, a.u_k):
        eps = evaluate(Skyhook.from_env(env, c_sky=c, f_c=f, u_k=k), a.env, seeds)
        aw = np.array([e["a_w"] for e in eps])
        print(f"| {c:.3g} | {f:g} | {k:g} | {aw.mean():.5f} | {100 * (1 - aw / ref).mean():+.1f} |", flush=True)
    print(f"({time.time() - t0:.0f} s)")
    return 0
