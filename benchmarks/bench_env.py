"""Environment throughput: single env, SB3 DummyVecEnv / SubprocVecEnv, and the batched vector env.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_env.py [--duration 2] [--ids ID ...] [--json out.json]

Every figure is env steps per second (all sub-envs together) with uniformly random
actions, autoresets included, measured for ``--duration`` seconds after a warm-up (the batched
env: after every sub-env has ended its first episode, so that the measured window has the
steady share of resets; all sub-envs start together, and at N = 1024 the first episode ends
only after ~100 steps of ~40 ms), and
given as a ratio to the baseline measured in the same run: the single env (one compiled call per
step).  The batched env is measured serially and, at ``--parallel-sizes``, with
its envs spread over numba's threads in chunks.  The machine may be
shared: compare ratios, not absolute figures, across runs.  Memory per env is what
``tracemalloc`` sees allocated by building and resetting the env(s) (numpy arrays included),
divided by the env count.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def _timed(step, duration):
    step()  # warm-up
    n, t0 = 0, time.perf_counter()
    while True:
        n += step()
        el = time.perf_counter() - t0
        if el >= duration:
            return n / el


def bench_single(env_id, duration):
    import gymnasium as gym

    import tracemalloc

    gym.make(env_id).unwrapped.reset(seed=0)  # imports, compiles / loads kernels outside the trace
    tracemalloc.start()
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)
    mem = tracemalloc.get_traced_memory()[0] / 2**20
    tracemalloc.stop()
    rng = np.random.default_rng(0)
    shape = env.action_space.shape

    def step():
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, shape).astype(np.float32))
        if term or trunc:
            env.reset()
        return 1

    return _timed(step, duration), mem


def _random_vec_step(venv, n, shape):
    """One step of ``venv`` (``n`` envs) with uniformly random actions of ``shape``; returns ``n``."""
    rng = np.random.default_rng(0)

    def step():
        venv.step(rng.uniform(-1, 1, shape).astype(np.float32))
        return n

    return step


def steady_state(venv, n, shape, max_steps=5000):
    """Step the vector env ``venv`` (``n`` sub-envs, gymnasium API) with random actions until every
    sub-env has ended at least one episode (at most ``max_steps`` steps); returns the steps taken.
    Afterwards the episodes are spread over their phases and resets happen at their steady rate."""
    rng = np.random.default_rng(1)
    ended = np.zeros(n, bool)
    for k in range(max_steps):
        _, _, term, trunc, _ = venv.step(rng.uniform(-1, 1, shape).astype(np.float32))
        ended |= np.asarray(term) | np.asarray(trunc)
        if ended.all():
            return k + 1
    return max_steps


def bench_sb3(env_id, n, kind, duration):
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    def make():
        import gymnasium as gym

        import ttb_env  # noqa: F401  (a SubprocVecEnv worker starts without it)

        return gym.make(env_id)

    fns = [make for _ in range(n)]
    venv = DummyVecEnv(fns) if kind == "dummy" else SubprocVecEnv(fns)
    venv.seed(0)
    venv.reset()
    try:
        return _timed(_random_vec_step(venv, n, (n,) + venv.action_space.shape), duration)
    finally:
        venv.close()


def bench_batched(env_id, n, duration, parallel=False):
    import gymnasium as gym

    from ttb_env.envs.vector import TrainTrackBridgeVectorEnv

    import tracemalloc

    gc.collect()
    tracemalloc.start()
    t0 = time.perf_counter()
    venv = TrainTrackBridgeVectorEnv(n, parallel=parallel, **gym.spec(env_id).kwargs)
    venv.reset(seed=0)
    t_reset = time.perf_counter() - t0
    mem = tracemalloc.get_traced_memory()[0] / 2**20 / n  # includes the shared tables, spread over n
    tracemalloc.stop()
    shape = (n,) + venv.single_action_space.shape
    steady_state(venv, n, shape)
    rate = _timed(_random_vec_step(venv, n, shape), duration)
    chunks = venv.core.n_chunks
    kind = f"{chunks} chunks" if chunks > 1 else ("serial, 1 thread" if parallel else "serial")
    out = dict(rate=rate, mem_mb_per_env=mem, build_reset_s=t_reset, kind=kind)
    venv.close()
    gc.collect()
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=2.0, help="seconds per measurement")
    ap.add_argument("--ids", nargs="+", default=["ttb_env/TrainTrackBridge-v0", "ttb_env/PaperCar-v0"])
    ap.add_argument("--sb3-sizes", type=int, nargs="+", default=[2, 8])
    ap.add_argument("--batch-sizes", type=int, nargs="+", default=[1, 16, 256, 1024])
    ap.add_argument("--no-subproc", action="store_true", help="skip SubprocVecEnv")
    ap.add_argument("--parallel-sizes", type=int, nargs="*", default=[256, 1024],
                    help="batch sizes also measured with the envs spread over numba's threads")
    ap.add_argument("--json", help="write the results to this file")
    args = ap.parse_args(argv)
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass
    import ttb_env  # noqa: F401

    results = {"cpu_count": os.cpu_count(), "load_avg_start": os.getloadavg(), "ids": {}}
    for env_id in args.ids:
        rows = []
        base, mem1 = bench_single(env_id, args.duration)
        rows.append(("single env", 1, base, mem1))
        for n in args.sb3_sizes:
            rows.append(("SB3 DummyVecEnv", n, bench_sb3(env_id, n, "dummy", args.duration), None))
        if not args.no_subproc:
            for n in args.sb3_sizes:
                rows.append(("SB3 SubprocVecEnv", n, bench_sb3(env_id, n, "subproc", args.duration), None))
        extra = {}
        for n in args.batch_sizes:
            r = bench_batched(env_id, n, args.duration)
            rows.append((f"batched ({r['kind']})", n, r["rate"], r["mem_mb_per_env"]))
            extra[n] = r
        for n in args.parallel_sizes:  # envs spread over numba's threads
            r = bench_batched(env_id, n, args.duration, parallel=True)
            rows.append((f"batched ({r['kind']})", n, r["rate"], r["mem_mb_per_env"]))
        # the single-env baseline again at the end: the load may have changed
        base2, _ = bench_single(env_id, args.duration)
        print(f"\n{env_id}  (baseline {base:.0f} env steps/s at the start, {base2:.0f} at the end; "
              f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
        print(f"| {'setup':28s} | {'N':>5s} | {'env steps/s':>12s} | {'x single':>8s} | {'MB/env':>7s} |")
        print(f"|{'-' * 30}|{'-' * 7}|{'-' * 14}|{'-' * 10}|{'-' * 9}|")
        for name, n, rate, mem in rows:
            ms = f"{mem:7.2f}" if mem is not None else "      -"
            print(f"| {name:28s} | {n:5d} | {rate:12.0f} | {rate / base:8.2f} | {ms} |")
        results["ids"][env_id] = {"baseline_start": base, "baseline_end": base2,
                                  "rows": [dict(setup=a, n=b, rate=c, ratio=c / base, mem_mb_per_env=d)
                                           for a, b, c, d in rows],
                                  "batched_build_reset_s": {n: r["build_reset_s"] for n, r in extra.items()}}
        sys.stdout.flush()
    results["load_avg_end"] = os.getloadavg()
    if args.json:  # atomically: a partial file never replaces a complete one
        tmp = args.json + ".partial"
        with open(tmp, "w") as f:
            json.dump(results, f, indent=1)
        os.replace(tmp, args.json)
    return results


if __name__ == "__main__":
    main()
