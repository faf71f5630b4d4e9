"""``ttb converge``: convergence of the peak outputs in ``mr``, ``mb``, ``dt`` (CMS) and ``h`` (FE);
CSV + Markdown table and PNG plots (:mod:`ttb_env.studies.converge`)."""

from __future__ import annotations

import argparse
import sys
import time

from ..params import PRESETS
from ..studies import MAX_JOBS_DEFAULT, converge
from .common import jobs


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``converge`` on the ``ttb`` parser's ``subparsers``."""
    c = subparsers.add_parser("converge", help="convergence of the peak outputs in mr, mb, dt (CMS) and h (FE); "
                                               "CSV + Markdown table and PNG plots")
    c.add_argument("--preset", choices=sorted(PRESETS), default="paper-sprung", help="default %(default)s")
    c.add_argument("--speed", type=float, default=20.0, help="train speed [m/s] (default %(default)s)")
    c.add_argument("--out", default="converge", help="output folder (default %(default)s)")
    c.add_argument("--quick", action="store_true", help="coarse grids (seconds; for tests)")
    c.add_argument("--jobs", type=jobs, default=MAX_JOBS_DEFAULT, help="processes (default %(default)s)")
    c.add_argument("--cache", help="npz file of run results, read without pickle (reused and extended)")
    c.add_argument("--exact", action="store_true",
                   help="run the substructure (CMS) passages with the exact step-by-step CMSSolver instead of the "
                        "fast compiled solver (equal to ~1e-8 relative)")
    c.add_argument("--no-progress", action="store_true")
    c.set_defaults(func=run)
    return c


def run(a) -> int:
    """Run the convergence study of the parsed arguments ``a``; print its Markdown table."""
    from ..io import check_output_file, check_output_folder

    check_output_folder(a.out, "--out")
    if a.cache is not None:
        check_output_file(a.cache, "--cache")
    t0 = time.perf_counter()
    path = converge(a.preset, a.speed, a.out, a.quick, a.jobs, not a.no_progress, a.cache,
                    physics="exact" if a.exact else "fast")
    print(path.with_suffix(".md").read_text())
    print(f"wrote {path}, {path.with_suffix('.md').name} and the PNGs in {time.perf_counter() - t0:.1f} s",
          file=sys.stderr)
    return 0
