"""Cost of a snapshot (``get_state`` + ``set_state``) against env steps, measured in alternation.

    python benchmarks/bench_snapshot.py [--id ttb_env/Line-v1] [--rounds 20] [--reps 200] [--vector 32]

Each round times ``--reps`` env steps, then ``--reps`` pairs of ``get_state(records=False)`` + ``set_state``,
then the same with the records, in the same env, one after the other; the rounds alternate so that the
machine's drift falls on all of them alike.  Printed: the median time of each [µs] and its ratio to one env
step (the target: get + set <= 5 steps), and with ``--vector N`` the cost of writing one state into all N
sub-envs of a vector env against one batched step.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import ttb_env  # noqa: F401


def _per_call(fn, reps):
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t0) / reps * 1e6


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--id", default="ttb_env/Line-v1")
    ap.add_argument("--rounds", type=int, default=20)
    ap.add_argument("--reps", type=int, default=200)
    ap.add_argument("--vector", type=int, default=32, help="sub-envs of the vector measurement (0: none)")
    args = ap.parse_args(argv)
    env = gym.make(args.id).unwrapped
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (args.reps,) + env.action_space.shape).astype(np.float32)
    for a in acts[:50]:  # (past the start)
        env.step(a)
    base = env.get_state()

    def steps():
        env.set_state(base)  # (every round from the same point: the episode never ends)
        for a in acts:
            env.step(a)

    lean = lambda: env.set_state(env.get_state(records=False))  # noqa: E731
    full = lambda: env.set_state(env.get_state())  # noqa: E731
    vec = None
    if args.vector:
        vec = gym.make_vec(args.id, num_envs=args.vector, vectorization_mode="vector_entry_point").unwrapped
        idx = np.arange(args.vector)
        vec.set_state(base, idx)
        vacts = np.repeat(acts[:1], args.vector, axis=0)
        vec_set = lambda: vec.set_state(base, idx)  # noqa: E731
        vec_step = lambda: vec.step(vacts)  # noqa: E731
    t = {k: [] for k in ("step", "lean", "full", "vec_set", "vec_step")}
    for _ in range(args.rounds):
        t["step"].append(_per_call(steps, 1) / args.reps)
        t["lean"].append(_per_call(lean, args.reps))
        env.set_state(base)  # (with its records: a lean restore leaves none to copy)
        t["full"].append(_per_call(full, args.reps))
        if vec is not None:
            t["vec_set"].append(_per_call(vec_set, args.reps // 4))
            vec.set_state(base, idx)
            t["vec_step"].append(_per_call(vec_step, args.reps // 4))
    med = {k: float(np.median(v)) for k, v in t.items() if v}
    print(f"{args.id}: medians of {args.rounds} alternating rounds")
    print(f"  env step                               {med['step']:8.1f} µs")
    print(f"  get_state(records=False) + set_state   {med['lean']:8.1f} µs  = {med['lean'] / med['step']:.2f} steps")
    print(f"  get_state() + set_state (records)      {med['full']:8.1f} µs  = {med['full'] / med['step']:.2f} steps "
          f"(records of {base.records['rec_az'].shape[0]} samples)")
    if vec is not None:
        print(f"  vector set_state into {args.vector} sub-envs       {med['vec_set']:8.1f} µs  = "
              f"{med['vec_set'] / med['vec_step']:.2f} batched steps of {med['vec_step']:.0f} µs")
    return med


if __name__ == "__main__":
    main()
