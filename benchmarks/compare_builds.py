"""Env steps per second of this checkout against an earlier git revision, measured in alternation.

    OPENBLAS_NUM_THREADS=1 python benchmarks/compare_builds.py --base REV [--id ttb_env/TrainTrackBridge-v0] [--rounds 4] [--num-envs N] [--paired]

On a shared machine whose speed drifts by tens of per cent within minutes, two builds measured
minutes apart cannot be compared; measured in alternation (a run of this checkout, a run of
``REV``, again, ...) both see the same drift.  Each run is a fresh process that imports ``ttb_env``
from its tree (``PYTHONPATH``) and times whole episodes of the default (compiled) single env with
random actions, resets included, as in training (``--num-envs N``: the batched vector env of ``N``
sub-envs, ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``, its time per env
step once every sub-env has ended its first episode): the best of 8 runs of 0.4 s (the figure
least disturbed by load).  ``REV`` is checked out into a temporary git worktree (removed at the end); a
first untimed round compiles both builds' kernels.  Prints each round and the median ratio.

``--paired``: in each round the two builds run at the same time, each on its own core (pinned, the cores
swapped every round), so that both see the same state of a machine whose speed changes from second to second
(a neighbour on the host; sequential rounds then differ by tens of per cent); the figure is of a machine with
both cores busy.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def child(env_id: str, num_envs: int = 0, runs: int = 8, seconds: float = 0.4, clock: str = "wall") -> float:
    """Best seconds per env step over ``runs`` runs of whole episodes (this process's ``ttb_env``;
    ``num_envs`` > 0: the batched vector env, seconds per env step of all its sub-envs together).
    ``clock="cpu"``: the process's CPU time instead of wall time (less disturbed by other processes on a
    busy machine, though still by their use of the caches)."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    global time_now
    time_now = time.process_time if clock == "cpu" else time.perf_counter
    import gymnasium as gym
    import numpy as np

    import ttb_env  # noqa: F401

    if num_envs:
        env = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
        acts = np.random.default_rng(0).uniform(-1, 1, (16,) + env.action_space.shape)

        from bench_env import steady_state  # (this checkout's benchmarks/, on sys.path as the script's folder)

        env.reset(seed=0)  # once, then past every sub-env's first episode: resets at their steady rate
        steady_state(env, num_envs, env.action_space.shape)

        def run(duration):
            n, t0 = 0, time_now()
            while time_now() - t0 < duration or n < 2:
                env.step(acts[n % 16])
                n += 1
            return (time_now() - t0) / (n * num_envs)
    else:
        env = gym.make(env_id)
        acts = np.random.default_rng(0).uniform(-1, 1, (256,) + env.action_space.shape)

        def run(duration):
            n, t0 = 0, time_now()
            env.reset(seed=0)
            while True:
                _, _, term, trunc, _ = env.step(acts[n % 256])
                n += 1
                if term or trunc:
                    env.reset()
                    if time_now() - t0 > duration:
                        return (time_now() - t0) / n

    run(0.5)
    return min(run(seconds) for _ in range(runs))


time_now = time.perf_counter


def _start(tree: str, env_id: str, num_envs: int, clock: str = "wall", cpu=None) -> subprocess.Popen:
    """A child measuring ``tree``'s build (pinned to core ``cpu`` if given)."""
    env = dict(os.environ, PYTHONPATH=tree, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    pin = None if cpu is None else (lambda: os.sched_setaffinity(0, {cpu}))
    return subprocess.Popen([sys.executable, os.path.join(HERE, "compare_builds.py"), "--child", "--id", env_id,
                             "--num-envs", str(num_envs), "--clock", clock],
                            cwd=tree, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=pin)


def _result(p: subprocess.Popen) -> float:
    out, err = p.communicate()
    if p.returncode:
        raise RuntimeError(f"measuring child failed ({p.returncode}):\n{err}")
    return float(out.strip().splitlines()[-1])


def _measure(tree: str, env_id: str, num_envs: int, clock: str = "wall") -> float:
    return _result(_start(tree, env_id, num_envs, clock))


def _measure_pair(trees, env_id: str, num_envs: int, clock: str, cpus) -> tuple:
    """Both trees' figures measured at the same time, ``trees[i]`` on core ``cpus[i]``."""
    ps = [_start(t, env_id, num_envs, clock, c) for t, c in zip(trees, cpus)]
    return tuple(_result(p) for p in ps)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--base", help="git revision to compare against (e.g. a commit hash)")
    ap.add_argument("--id", default="ttb_env/TrainTrackBridge-v0")
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--num-envs", type=int, default=0, help="time the batched vector env of N sub-envs (default: one env)")
    ap.add_argument("--clock", choices=["wall", "cpu"], default="wall",
                    help="wall time, or the process's CPU time (for a machine busy with other work)")
    ap.add_argument("--paired", action="store_true",
                    help="run both builds at the same time, each on its own core (cores swapped every round)")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        print(child(a.id, a.num_envs, clock=a.clock))
        return
    if not a.base:
        ap.error("--base REV is required")
    if a.rounds < 1:
        ap.error(f"--rounds = {a.rounds} is invalid: valid range is >= 1")
    if a.num_envs < 0:
        ap.error(f"--num-envs = {a.num_envs} is invalid: valid range is >= 0 (0: one env)")
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    if a.paired and len(cpus) < 2:
        ap.error(f"--paired needs two cores: this process may run on {len(cpus)}")
    tmp = tempfile.mkdtemp(prefix="ttb_base_")
    wt = os.path.join(tmp, "tree")
    subprocess.run(["git", "worktree", "add", "--detach", wt, a.base], cwd=ROOT, check=True, capture_output=True)
    try:
        _measure(ROOT, a.id, a.num_envs), _measure(wt, a.id, a.num_envs)  # compiles both builds' kernels
        ratios = []
        what = f"batched, N = {a.num_envs}" if a.num_envs else "one env"
        how = ", the builds at the same time on two cores" if a.paired else ""
        print(f"{a.id} ({what}): us per env step (whole episodes, resets included; best of 8 runs of 0.4 s, "
              f"{a.clock} clock{how})")
        print(f"| round | this checkout | {a.base[:12]:>12s} | base / this |")
        print("|-------|---------------|--------------|-------------|")
        for r in range(a.rounds):
            if a.paired:
                pair = (cpus[r % 2], cpus[(r + 1) % 2])
                t_new, t_base = _measure_pair((ROOT, wt), a.id, a.num_envs, a.clock, pair)
            else:
                t_new, t_base = _measure(ROOT, a.id, a.num_envs, a.clock), _measure(wt, a.id, a.num_envs, a.clock)
            ratios.append(t_base / t_new)
            print(f"| {r + 1:5d} | {t_new * 1e6:13.1f} | {t_base * 1e6:12.1f} | {t_base / t_new:11.2f} |")
        ratios.sort()
        med = ratios[len(ratios) // 2] if len(ratios) % 2 else 0.5 * sum(ratios[len(ratios) // 2 - 1:len(ratios) // 2 + 1])
        print(f"median speed-up of this checkout over {a.base[:12]}: x{med:.2f}; load average "
              f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", wt], cwd=ROOT, capture_output=True)


if __name__ == "__main__":
    main()
