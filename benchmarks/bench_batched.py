"""The batched env against the single env and against MuJoCo's HalfCheetah-v5, in one run.

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_batched.py [--id ttb_env/Line-v1] [--sizes 16 64 256 1024]
        [--duration 2] [--threads 2] [--no-mujoco] [--json out.json]

Every figure is env steps per second (all sub-envs together) with uniformly random actions:

* the single env, compiled, through ``gymnasium.make`` (measured at the start and again at the end: the
  load of a shared machine drifts);
* the natively batched env, ``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``
  with NEXT_STEP autoresets, at each ``--sizes`` N on one core (serial) and on ``--threads`` cores
  (``parallel=True``: contiguous chunks of envs on numba's threads, their count set explicitly);
* MuJoCo's ``HalfCheetah-v5`` (one env, ``gymnasium[mujoco]``: ``pip install -e ".[bench]"``), a common
  yardstick of a cheap simulated step; without mujoco the column is left out.

**Resets.** The rates count the resets at their steady share.  The batched env is warmed up until every
sub-env has ended its first episode (the episodes then spread over their phases) or for ``--warmup``
seconds; when the warm-up ended first (a line id's episodes are 3 800-8 300 steps: at N = 1024 the
first episode would end only after minutes), the measured window holds few or no resets, and the
resets' cost is added at the mean episode length from the measured time of resetting a few sub-envs of the
running env (``reset_mask``, the path of the autoresets; the first reset of all N envs, which also allocates
their tables, is not a reset's cost) (the ``resets`` column says which).  The single env is timed the same way: its steps (resets
outside the clock) plus its measured reset time at the mean episode length.  HalfCheetah's resets
(every 1 000 steps, cheap) are in its window.  Compare the ratios within one run, not absolute figures
across runs: the machine may be shared (the load average is printed).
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

DEFAULT_SIZES = (16, 64, 256, 1024)


def mem_available() -> float | None:
    """Bytes of memory available now (``MemAvailable`` of ``/proc/meminfo``), or None."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024.0
    except OSError:  # pragma: no cover - not Linux
        return None
    return None  # pragma: no cover


def _actions(space, rng):
    lo, hi = space.low, space.high
    return lambda: rng.uniform(lo, hi).astype(space.dtype)


def bench_single(env_id, duration):
    """The compiled single env: ``dict(rate, steps_rate, reset_s, episode_steps, resets)``.  ``steps_rate`` is
    the env steps per second of the steps alone (the resets, on the same random actions' episodes, off the
    clock); ``rate`` adds the mean reset time spread over the mean episode length."""
    import gymnasium as gym

    env = gym.make(env_id, backend="compiled")
    rng = np.random.default_rng(0)
    act = _actions(env.action_space, rng)
    core = getattr(env.unwrapped, "_core", None)
    resets, lengths = [], []

    def reset(seed=None):
        t0 = time.perf_counter()
        env.reset(seed=seed)
        resets.append(time.perf_counter() - t0)
        if core is not None:
            lengths.append(float(core.n_steps_episode[0]))

    env.reset(seed=0)            # loads the compiled kernels (outside the figures)
    t_w = time.perf_counter() + min(0.5, duration / 4)
    while time.perf_counter() < t_w:  # warm-up (caches, clock)
        _, _, term, trunc, _ = env.step(act())
        if term or trunc:
            env.reset()
    resets.clear()
    reset(0)
    reset(1)                     # at least two timed resets, whatever the window holds
    n, t_steps, t_end = 0, 0.0, time.perf_counter() + duration
    while time.perf_counter() < t_end:
        t0 = time.perf_counter()
        for _ in range(32):
            _, _, term, trunc, _ = env.step(act())
            n += 1
            if term or trunc:
                break
        t_steps += time.perf_counter() - t0
        if term or trunc:
            reset()
    env.close()
    steps_rate = n / t_steps
    t_reset = float(np.mean(resets))
    ep = float(np.mean(lengths)) if lengths else float("inf")
    return dict(rate=1.0 / (1.0 / steps_rate + t_reset / ep), steps_rate=steps_rate, reset_s=t_reset,
                episode_steps=ep, resets=len(resets) - 2)


def bench_mujoco(duration, env_id="HalfCheetah-v5"):
    """Env steps per second of MuJoCo's ``env_id`` (random actions, resets in the window), or None without
    mujoco."""
    import gymnasium as gym

    try:
        import mujoco  # noqa: F401

        env = gym.make(env_id)
    except (ImportError, gym.error.DependencyNotInstalled) as e:
        print(f"({env_id} not measured: mujoco is not installed ({type(e).__name__}); install the bench extra: "
              f"pip install -e \".[bench]\")")
        return None
    act = _actions(env.action_space, np.random.default_rng(0))
    env.reset(seed=0)
    env.step(act())
    n, t0 = 0, time.perf_counter()
    while True:
        _, _, term, trunc, _ = env.step(act())
        n += 1
        if term or trunc:
            env.reset()
        el = time.perf_counter() - t0
        if el >= duration:
            break
    env.close()
    return n / el


def bench_vector(env_id, n, duration, warmup, parallel):
    """The batched env of ``n`` sub-envs (``parallel``: over numba's threads): ``dict(rate, window_rate,
    steady, resets_in_window, ...)``."""
    import gymnasium as gym

    gc.collect()
    t0 = time.perf_counter()
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", parallel=parallel)
    t1 = time.perf_counter()
    venv.reset(seed=0)
    t_reset = time.perf_counter() - t1
    core = getattr(venv, "core", None)
    chunks = int(getattr(core, "n_chunks", 1))
    ep = float(np.mean(core.n_steps_episode)) if core is not None else float("inf")
    rng = np.random.default_rng(1)
    space = venv.action_space
    act = _actions(space, rng)
    # warm-up: until every sub-env has ended an episode, or for `warmup` seconds (at least one step)
    ended = np.zeros(n, bool)
    t_w, k = time.perf_counter() + warmup, 0
    while True:
        _, _, term, trunc, _ = venv.step(act())
        ended |= np.asarray(term) | np.asarray(trunc)
        k += 1
        if ended.all() or time.perf_counter() >= t_w:
            break
    steady = bool(ended.all())
    n_steps, resets, t0w = 0, 0, time.perf_counter()
    while True:
        _, _, term, trunc, _ = venv.step(act())
        n_steps += 1
        resets += int(np.count_nonzero(np.asarray(term) | np.asarray(trunc)))
        el = time.perf_counter() - t0w
        if el >= duration:
            break
    # the resets as the autoresets do them: a few sub-envs at a time on the running env (the first reset of all
    # N envs above also allocates their tables, so it over-states a reset: ~3x on Line-v1)
    k_r = min(n, 4)
    t_auto = []
    for r in range(2):
        mask = np.zeros(n, bool)
        mask[(np.arange(k_r) + r * k_r) % n] = True
        t2 = time.perf_counter()
        venv.reset(seed=[1000 + i for i in range(n)], options={"reset_mask": mask})
        t_auto.append((time.perf_counter() - t2) / k_r)
    venv.close()
    del venv
    gc.collect()
    window_rate = n * n_steps / el
    per_env_reset = float(np.mean(t_auto))
    rate = window_rate if steady else 1.0 / (1.0 / window_rate + per_env_reset / ep)
    return dict(rate=rate, window_rate=window_rate, steady=steady, warmup_steps=k, batch_steps=n_steps,
                resets_in_window=resets, reset_s_per_env=per_env_reset, episode_steps=ep, build_s=t1 - t0,
                first_reset_s_per_env=t_reset / n, chunks=chunks)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--id", default="ttb_env/Line-v1", help="env id (default: %(default)s)")
    ap.add_argument("--sizes", type=int, nargs="+", default=list(DEFAULT_SIZES),
                    help="numbers of sub-envs of the batched env (default: %(default)s)")
    ap.add_argument("--duration", type=float, default=2.0, help="seconds per measurement (default: %(default)s)")
    ap.add_argument("--warmup", type=float, default=None,
                    help="most seconds of the batched env's warm-up before its window (default: --duration)")
    ap.add_argument("--threads", type=int, default=None,
                    help="numba threads of the parallel rows (default: the machine's cores, at most numba's limit)")
    ap.add_argument("--no-mujoco", action="store_true", help="leave out the HalfCheetah-v5 column")
    ap.add_argument("--json", help="write the results to this file (atomically)")
    args = ap.parse_args(argv)
    if not args.duration > 0:
        ap.error(f"--duration {args.duration} is invalid: expected a number > 0")
    if any(n < 1 for n in args.sizes):
        ap.error(f"--sizes {args.sizes} is invalid: expected integers >= 1")
    warmup = args.duration if args.warmup is None else args.warmup
    if not warmup >= 0:
        ap.error(f"--warmup {args.warmup} is invalid: expected a number >= 0")
    import numba

    from ttb_env.io import atomic_write_text, check_output_file

    if args.json:
        check_output_file(args.json, "--json")
    limit = int(numba.config.NUMBA_NUM_THREADS)
    threads = min(os.cpu_count() or 1, limit) if args.threads is None else args.threads
    if not 1 <= threads <= limit:
        ap.error(f"--threads {args.threads} is invalid: expected 1 to {limit} (numba's limit, NUMBA_NUM_THREADS)")
    numba.set_num_threads(threads)
    import gymnasium as gym

    import ttb_env  # noqa: F401

    # memory per sub-env, as the env's own check counts it
    probe = gym.make(args.id, backend="compiled").unwrapped
    core = getattr(probe, "_core", None)
    per_env = float(core.bytes_per_env(core.task)) if core is not None else 0.0
    probe.close()
    del probe, core
    gc.collect()

    res = dict(id=args.id, cpu_count=os.cpu_count(), threads=threads, duration=args.duration, warmup=warmup,
               load_avg_start=os.getloadavg(), bytes_per_env=per_env, rows=[], skipped=[])
    print(f"{args.id}: single env, batched N = {', '.join(map(str, args.sizes))} on 1 and {threads} cores; "
          f"{args.duration:g} s per measurement; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    sys.stdout.flush()
    single0 = bench_single(args.id, args.duration)
    cheetah = None if args.no_mujoco else bench_mujoco(args.duration)
    rows = [("single env (compiled)", 1, 1, single0)]
    for n in args.sizes:
        avail = mem_available()
        if avail is not None and n * per_env > 0.8 * avail:
            msg = (f"N = {n} skipped: about {n * per_env / 2**30:.1f} GiB for its envs, more than 80 % of the "
                   f"{avail / 2**30:.1f} GiB available now (leave it out of --sizes)")
            print(msg)
            res["skipped"].append(dict(n=n, reason=msg))
            continue
        for cores in sorted({1, threads}):
            try:
                r = bench_vector(args.id, n, args.duration, warmup, parallel=cores > 1)
            except (ValueError, MemoryError) as e:  # the env's own memory check, or an allocation
                msg = f"N = {n} on {cores} cores skipped: {e}"
                print(msg)
                res["skipped"].append(dict(n=n, cores=cores, reason=msg))
                continue
            name = "batched (serial)" if cores == 1 else f"batched ({r['chunks']} chunks)"
            rows.append((name, n, cores, r))
            sys.stdout.flush()
    single1 = bench_single(args.id, args.duration)
    rows.append(("single env again (end)", 1, 1, single1))
    base = single0["rate"]

    def resets_note(r, single):
        if single:
            return f"{r['reset_s'] * 1e3:.0f} ms per {r['episode_steps']:.0f} steps"
        if r["steady"]:
            return f"in window ({r['resets_in_window']})"
        return (f"+ est. {r['reset_s_per_env'] * 1e3:.0f} ms per {r['episode_steps']:.0f} steps "
                f"({r['window_rate']:.0f} without)")

    print(f"\n{args.id}  (single env {single0['rate']:.0f} env steps/s at the start, {single1['rate']:.0f} at the end"
          + (f"; HalfCheetah-v5 {cheetah:.0f}" if cheetah else "")
          + f"; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; numba threads {threads})")
    head = f"| {'setup':24s} | {'N':>5s} | {'cores':>5s} | {'env steps/s':>11s} | {'x single env':>12s} |"
    rule = f"|{'-' * 26}|{'-' * 7}|{'-' * 7}|{'-' * 13}|{'-' * 14}|"
    if cheetah:
        head += f" {'x HalfCheetah':>13s} |"
        rule += f"{'-' * 15}|"
    print(head + " resets |")
    print(rule + "--------|")
    for name, n, cores, r in rows:
        line = f"| {name:24s} | {n:5d} | {cores:5d} | {r['rate']:11.0f} | {r['rate'] / base:12.2f} |"
        if cheetah:
            line += f" {r['rate'] / cheetah:13.2f} |"
        print(line + f" {resets_note(r, name.startswith('single'))} |")
    if cheetah:
        print(f"| {'HalfCheetah-v5 (MuJoCo)':24s} | {1:5d} | {1:5d} | {cheetah:11.0f} | {cheetah / base:12.2f} |"
              f" {1:13.2f} | in window |")
    res.update(single_start=single0, single_end=single1, halfcheetah=cheetah, load_avg_end=os.getloadavg())
    res["rows"] = [dict(setup=name, n=n, cores=cores, ratio_single=r["rate"] / base,
                        ratio_halfcheetah=(r["rate"] / cheetah) if cheetah else None, **r)
                   for name, n, cores, r in rows]
    if args.json:
        atomic_write_text(args.json, json.dumps(res, indent=1))
    return res


if __name__ == "__main__":
    main()
