"""``ttb reproduce``: Figs. 4-11 of Biondi et al. (2005) as ``figN.png`` + ``figN.csv``
(:mod:`ttb_env.studies.figures`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..studies import FIGURES, MAX_JOBS_DEFAULT, ReproduceConfig, reproduce
from .common import jobs


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``reproduce`` on the ``ttb`` parser's ``subparsers``."""
    r = subparsers.add_parser("reproduce", help="reproduce Figs. 4-11 of Biondi et al. (2005): figN.png + figN.csv")
    g = r.add_mutually_exclusive_group()
    g.add_argument("--figure", type=int, nargs="+", choices=sorted(FIGURES), metavar="N",
                   help="figure number(s), 4..11")
    g.add_argument("--all", action="store_true", help="all figures 4..11")
    r.add_argument("--out", default="figures", help="output folder (default %(default)s)")
    r.add_argument("--quick", action="store_true", help="coarse speed / kf grids (for tests)")
    r.add_argument("--converged", action="store_true",
                   help="mr = 128 rail modes (converged rail and vehicle outputs) instead of the paper's mr = 8")
    r.add_argument("--mb", type=int, help="bridge modes (default 8)")
    r.add_argument("--mr", type=int, help="rail modes (default 8, or 128 with --converged)")
    r.add_argument("--dt", type=float, help="time step [s] (default 1e-3)")
    r.add_argument("--exact", action="store_true",
                   help="run the substructure passages with the exact step-by-step CMSSolver instead of the fast "
                        "compiled solver (equal to ~1e-8 relative)")
    r.add_argument("--jobs", type=jobs, default=MAX_JOBS_DEFAULT, help="processes (default %(default)s)")
    r.add_argument("--cache", help="npz file of run results, read without pickle: reused, and extended with new runs (e.g. to "
                                   "re-plot without re-running)")
    r.add_argument("--no-progress", action="store_true")
    r.set_defaults(func=run)
    return r


def run(a) -> int:
    """Make the figures of the parsed arguments ``a`` (mode counts, time step [s], grids)."""
    from ..io import check_output_file, check_output_folder

    if not a.all and not a.figure:
        raise ValueError("reproduce: give --figure N (4..11) or --all")
    check_output_folder(a.out, "--out")
    if a.cache is not None:
        check_output_file(a.cache, "--cache")
    figs = sorted(FIGURES) if a.all else sorted(set(a.figure))
    mb, mr, dt = 8, (128 if a.converged else 8), 1e-3
    pick = lambda v, default: default if v is None else v  # noqa: E731
    cfg = ReproduceConfig(mb=pick(a.mb, mb), mr=pick(a.mr, mr), dt=pick(a.dt, dt), quick=a.quick,
                          physics="exact" if a.exact else "fast")
    info = reproduce(figs, a.out, cfg, a.jobs, not a.no_progress, a.cache)
    for n in figs:
        print(f"wrote {Path(a.out) / f'fig{n}.png'} and fig{n}.csv", file=sys.stderr)
    print(f"{info['runs']} runs ({info['cached']} reused from the cache), {info['runs_cpu_s']:.1f} s of summed "
          f"run time, {info['wall_s']:.1f} s wall on {a.jobs} process(es)", file=sys.stderr)
    return 0
