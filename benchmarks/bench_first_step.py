"""First use: a fresh process doing ``gymnasium.make(ID)``, ``reset(seed=0)`` and one ``step()``, on an empty
numba cache (cold: everything compiled) and again on the cache that run left (warm: what every later start sees).

    python benchmarks/bench_first_step.py [--id ttb_env/Line-v1] [--repeat 2] [--kernels] [--json out.json]
    python benchmarks/bench_first_step.py --warm-only [--repeat 3]    # the usual cache of the package

Each repeat runs, in alternation, one cold process (``NUMBA_CACHE_DIR`` set to a new empty directory, so that
nothing is read from the package's own cache) and one warm process (the same directory again).  Every process
reports the seconds of its phases: ``import`` (gymnasium and ttb_env), ``make``, ``reset``, ``step``; ``total``
is the wall time of the whole process as the parent saw it (the interpreter's start included) and ``cpu`` the
process's own CPU seconds (the figure that a loaded machine distorts least).  Printed: a table of each phase's
median over the repeats, cold and warm, and their ratio.

``--kernels`` also reports, for the cold runs, where the compilation goes: every compiled kernel (numba's
``numba:compile`` events) with its seconds of compilation of its own (its callees' compilations, which happen
inside it, subtracted), its specialisations (``dispatcher.signatures``) and its cache hits and misses,
largest first.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

PHASES = ("import", "make", "reset", "step")


# --------------------------------------------------------------------------- the measured process


def _kernel_table(buffer):
    """Per kernel, from the ``numba:compile`` events (START/END pairs, nested for callees): its own seconds of
    compilation (inclusive minus its direct callees'), the number of compilations."""
    from numba.core.event import EventStatus

    stack, own = [], {}
    for t, e in buffer:
        if e.status == EventStatus.START:
            stack.append([e.data["dispatcher"], t, 0.0])
            continue
        disp, t0, inner = stack.pop()
        incl = t - t0
        name = f"{disp.py_func.__module__}.{disp.py_func.__qualname__}"
        row = own.setdefault(name, [0.0, 0, disp])
        row[0] += incl - inner
        row[1] += 1
        if stack:
            stack[-1][2] += incl
    rows = []
    for name, (sec, n, disp) in own.items():
        rows.append(dict(kernel=name, own_s=sec, compilations=n, signatures=len(disp.signatures),
                         cache_hits=int(sum(disp._cache_hits.values())),
                         cache_misses=int(sum(disp._cache_misses.values()))))
    return sorted(rows, key=lambda r: -r["own_s"])


def child(env_id, kernels):
    """The measured process: its phases' seconds (and with ``kernels`` the compile table) as one JSON line."""
    t0 = time.perf_counter()
    import gymnasium as gym
    import numpy as np

    import ttb_env  # noqa: F401  (registers the ids)

    out = {"import": time.perf_counter() - t0}
    recorder = None
    if kernels:
        from numba.core import event

        recorder = event.install_recorder("numba:compile")
        listener = recorder.__enter__()
    t = time.perf_counter()
    env = gym.make(env_id)
    out["make"] = time.perf_counter() - t
    t = time.perf_counter()
    env.reset(seed=0)
    out["reset"] = time.perf_counter() - t
    t = time.perf_counter()
    env.step(np.zeros(env.action_space.shape, np.float32))
    out["step"] = time.perf_counter() - t
    if recorder is not None:
        recorder.__exit__(None, None, None)
        out["kernels"] = _kernel_table(listener.buffer)
    out["cpu"] = time.process_time()
    print(json.dumps(out))


# --------------------------------------------------------------------------- the parent


def run_once(env_id, cache_dir, kernels=False):
    """One fresh process (``cache_dir``: its ``NUMBA_CACHE_DIR``, None: the package's usual cache); its report
    with ``total``, the process's wall time seen from here [s]."""
    env = dict(os.environ)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    cmd = [sys.executable, os.path.abspath(__file__), "--child", "--id", env_id] + (["--kernels"] if kernels else [])
    t = time.perf_counter()
    r = subprocess.run(cmd, env=env, capture_output=True, text=True)
    total = time.perf_counter() - t
    if r.returncode != 0:
        raise RuntimeError(f"the measured process failed ({r.returncode}):\n{r.stderr[-3000:]}")
    rep = json.loads(r.stdout.strip().splitlines()[-1])
    rep["total"] = total
    return rep


def _median(runs, key):
    return statistics.median(r[key] for r in runs) if runs else None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--id", default="ttb_env/Line-v1", help="the env id (default: %(default)s)")
    ap.add_argument("--repeat", type=int, default=2, help="cold/warm pairs (default: %(default)s)")
    ap.add_argument("--warm-only", action="store_true",
                    help="only warm processes, on the package's usual cache (filled by the first if it is empty)")
    ap.add_argument("--kernels", action="store_true", help="the compile table of the cold runs")
    ap.add_argument("--json", help="write the results to this file")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        return child(a.id, a.kernels)
    if a.repeat < 1:
        ap.error(f"--repeat = {a.repeat} is invalid: valid range is [1, inf)")
    cold, warm = [], []
    for i in range(a.repeat):
        if a.warm_only:
            warm.append(run_once(a.id, None))
            continue
        with tempfile.TemporaryDirectory(prefix="numba-cache-") as d:
            cold.append(run_once(a.id, d, a.kernels))
            warm.append(run_once(a.id, d))
        print(f"repeat {i + 1}/{a.repeat}: cold {cold[-1]['total']:.1f} s, warm {warm[-1]['total']:.1f} s "
              f"(load average {os.getloadavg()[0]:.1f})", flush=True)
    keys = PHASES + ("total", "cpu")
    summary = {k: {"cold": _median(cold, k), "warm": _median(warm, k)} for k in keys}
    print(f"\n{a.id}: make + reset + one step in a fresh process, medians of {a.repeat} "
          f"({os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f})")
    print(f"| {'phase':8s} | {'cold [s]':>9s} | {'warm [s]':>9s} | {'cold/warm':>9s} |")
    print(f"|{'-' * 10}|{'-' * 11}|{'-' * 11}|{'-' * 11}|")
    for k in keys:
        c, w = summary[k]["cold"], summary[k]["warm"]
        cs = f"{c:9.2f}" if c is not None else f"{'-':>9s}"
        rs = f"{c / w:9.1f}" if c is not None and w else f"{'-':>9s}"
        print(f"| {k:8s} | {cs} | {w:9.2f} | {rs} |")
    if a.kernels and cold:
        rows = cold[0]["kernels"]
        print(f"\ncompilation of the first cold run: {sum(r['own_s'] for r in rows):.1f} s in {len(rows)} kernels")
        print(f"| {'kernel':58s} | {'own [s]':>8s} | {'compiled':>8s} | {'signatures':>10s} |")
        print(f"|{'-' * 60}|{'-' * 10}|{'-' * 10}|{'-' * 12}|")
        for r in rows:
            print(f"| {r['kernel'][-58:]:58s} | {r['own_s']:8.2f} | {r['compilations']:8d} | {r['signatures']:10d} |")
    res = {"id": a.id, "cpu_count": os.cpu_count(), "cold": cold, "warm": warm, "summary": summary}
    if a.json:
        with open(a.json, "w") as f:
            json.dump(res, f, indent=1)
    return res


if __name__ == "__main__":
    main()
