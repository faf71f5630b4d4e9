"""What this machine could do at best for an env: its arithmetic and memory rates against the work of one env step.

    OPENBLAS_NUM_THREADS=1 python benchmarks/machine_limits.py [--ids ttb_env/Line-v1 ttb_env/TrainTrackBridge-v0] [--cores 2]

Measures on one core, in the same run:

* the peak rate of multiply-adds, as a large ``float64`` matrix product reaches it (BLAS ``dgemm``,
  1024 x 1024; what hand-written loops over 8 axles and 37-56 modes can only approach);
* the rate at which one core streams ``float64`` arrays of 1, 3, 16 and 256 MB (the fastest of three
  numpy reductions, each the best of 20), i.e. from L2, the L2/L3 boundary, L3 and memory;

and divides the work of one env step of each ``--ids`` (default: the line id and the single span's) by them:

* its **multiply-adds**: ``n_sub`` solver steps counted from the model sizes as ``profile_env.py`` counts
  them (:func:`profile_env.flops_per_solver_step`: predictors, vehicle elimination, the Woodbury track
  solve over the arrow blocks, back-substitution, contact); the axle rows of the single span by quintic
  Hermite interpolation of ``S^(0..2)`` and ``Z`` (``24 Na nB``), those of a line
  (``solver/line_kernels.py``) as :func:`profile_env.line_row_work` counts them over whole episodes: the ring's
  Fourier columns by recurrence (``mr`` per axle), the ``psi`` columns of the spans whose support holds
  each axle (``mb`` per span), ``Z`` by the configuration's arrow blocks (over the spans in the model);
* its **memory traffic**, the bytes of tables and state it reads or writes: the shape tables its axle
  rows read (two table nodes of ``S^(0..4)`` and ``Z^(0..2)`` per interval an axle crosses, or of each
  holding span's ``psi^(0..4)`` on a line: at the top speed an axle crosses ``v dt n_sub / dx``
  intervals per env step; with many envs at different positions the table, shared, is read from beyond
  L2), the arrow blocks of the track solve (a line: those of the env's configuration; shared by the envs
  of one configuration), the solver state ``q, q', q''`` (read and written), the env's vehicle blocks and
  the irregularity's cubic coefficients of the intervals crossed.  Not counted: the scratch of the
  step (``G, G', G'', Z, W``: L1-resident) and the transition's filters and records.

The quotients bound the env steps per second of any implementation of this algorithm on one core and
on ``--cores`` cores (each core its own rate, which is optimistic for the memory): no overhead, no
resets, perfect vectorisation.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


def best_of(fn, reps):
    """Least seconds of ``reps`` calls of ``fn``."""
    best = math.inf
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def gemm_rate(n=1024, reps=5):
    """Multiply-adds per second of an ``n x n`` float64 matrix product on this thread."""
    a = np.random.default_rng(0).standard_normal((n, n))
    b = a.copy()
    a @ b
    return n ** 3 / best_of(lambda: a @ b, reps)


def stream_rate(megabytes, reps=20):
    """Bytes per second one core reads from a float64 array of ``megabytes`` MB: the fastest of three
    numpy reductions (``max``, ``sum``, a dot product with a second array, which reads twice the bytes)."""
    a = np.ones(int(megabytes * 2 ** 20) // 8)
    b = np.ones_like(a)
    a.max(), a.sum(), a @ b
    return max(a.nbytes / best_of(a.max, reps), a.nbytes / best_of(a.sum, reps),
               2 * a.nbytes / best_of(lambda: a @ b, reps))


def env_step_work(env_id):
    """The work of one env step of ``env_id`` (compiled backend, one env): a dict of its multiply-adds
    (``macs`` and their parts), the bytes of tables and state it reads and writes (``bytes`` and their parts,
    ``table_bytes`` the shape tables alone) and a description."""
    import gymnasium as gym

    import ttb_env  # noqa: F401
    from profile_env import flops_per_solver_step, line_row_work

    env = gym.make(env_id, backend="compiled").unwrapped
    env.reset(seed=0)
    s, n_sub = env._core.solver, env.n_sub
    line = hasattr(s, "Dpsi")                                     # BatchedLineSolver: ring rail, psi tables
    lw = line_row_work(env) if line else None
    parts = flops_per_solver_step(s, lw["spans"] * lw["mb"] if line else None)  # (a line: its compact columns)
    v_max = float(env.speed_range[1])
    path = v_max * s.dt * n_sub                                   # [m] an axle travels per env step at the top speed
    if line:
        parts["rows"] = lw["rows"]                                # (the solve's parts as the single span's)
        h = min(float(t.h.min()) for t in s.psi_tables)
        nodes = math.ceil(path / h) + 1
        mr, mb = lw["mr"], lw["mb"]
        table_bytes = s.Na * lw["holding"] * nodes * 5 * mb * 8   # S^(0..4) of psi at each node
        mbm = mb * lw["spans"]
        blocks = (3 * mbm * mr + 3 * mbm * mbm + 3 * mr + mbm * mr) * 8  # the configuration's compact AR, BB, RR, EZ
        shared = sum(a.nbytes for a in (s.Dpsi, s.AR, s.BB, s.RR, s.EZ))
        table_desc = (f"{lw['holding']:.2f} spans' psi per axle ({nodes} nodes of 5 planes x {mb} modes), "
                      f"{lw['spans']:.2f} spans in the model, axles on the line {lw['on']:.0%}")
    else:
        tab = s.table
        planes = tab.D.shape[1] + s.Z_nodes.shape[1]              # S^(0..4) and Z^(0..2) per node
        nodes = math.ceil(path / float(tab.h.min())) + 1
        table_bytes = s.Na * nodes * planes * s.nB * 8
        blocks = sum(getattr(s, k).nbytes for k in ("AR", "BB", "RR") if s.arrow)
        shared = tab.D.nbytes + s.Z_nodes.nbytes + blocks
        table_desc = f"{nodes} nodes of {planes} planes per axle"
    macs = n_sub * sum(parts.values())
    state = 6 * s.n * 8                                           # q, q', q'' read and written
    vehicle = sum(a.nbytes for a in s._blocks.values()) / s.N   # the env's vehicle blocks, read
    irr_nodes = math.ceil(path / float(np.min(s.irr.step))) + 1
    irregularity = s.Na * irr_nodes * 4 * 8                      # cubic coefficients of the intervals crossed
    byts = dict(tables=table_bytes, blocks=blocks, state=state, vehicle=vehicle, irregularity=irregularity)
    total = sum(byts.values())
    desc = (f"{env_id}: {s.Na} axles, nB = {s.nB} (mb {s.mb}, mr {s.nB - s.mb}), n = {s.n}, {n_sub} solver steps "
            f"per env step; {macs:,.0f} multiply-adds per env step ("
            + ", ".join(f"{k} {n_sub * v:,.0f}" for k, v in parts.items())
            + f"); {total / 1e3:.0f} KB read or written per env step at {v_max:.0f} m/s ("
            + ", ".join(f"{k} {v / 1e3:.1f}" for k, v in byts.items())
            + f" KB; {table_desc}; shared tables {shared / 1e6:.2f} MB, "
            f"env state {env._core.bytes_per_env(env._core.task) / 1e6:.1f} MB per env)")
    return dict(id=env_id, macs=macs, macs_parts={k: n_sub * v for k, v in parts.items()}, bytes=total,
                bytes_parts=byts, table_bytes=table_bytes, shared_bytes=shared, desc=desc)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ids", "--id", nargs="+", dest="ids", default=["ttb_env/Line-v1", "ttb_env/TrainTrackBridge-v0"],
                    help="env ids (default: %(default)s)")
    ap.add_argument("--cores", type=int, default=2, help="cores of the bound (each at the one-core rates)")
    args = ap.parse_args(argv)
    if args.cores < 1:
        ap.error(f"--cores {args.cores} is invalid: expected an integer >= 1")
    works = [env_step_work(i) for i in args.ids]
    gemm = gemm_rate()
    streams = [(mb, stream_rate(mb)) for mb in (1, 3, 16, 256)]
    print(f"one core: dgemm 1024 {gemm / 1e9:.1f} G multiply-adds/s; streaming read "
          + ", ".join(f"{mb} MB {r / 1e9:.1f} GB/s" for mb, r in streams)
          + f"; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    out = []
    for w in works:
        print("\n" + w["desc"])
        print("| bound (no overhead, no resets, perfect vectorisation) | env steps/s, one core | "
              f"{args.cores} cores |")
        print("|---|---|---|")
        rows = [("arithmetic at the dgemm rate", gemm / w["macs"])]
        rows += [(f"shape-table reads at the {mb} MB streaming rate", r / w["table_bytes"]) for mb, r in streams]
        rows += [(f"all bytes counted at the {mb} MB streaming rate", r / w["bytes"]) for mb, r in streams]
        for name, rate in rows:
            print(f"| {name} | {rate:,.0f} | {args.cores * rate:,.0f} |")
        out.append(dict(w, bounds=dict(rows)))
    return dict(gemm=gemm, streams=dict(streams), ids=out)


if __name__ == "__main__":
    main()
