"""The ``ttb`` command line: the parser and :func:`main`; one module per subcommand.

* ``simulate``: one passage, the peak responses as JSON (:mod:`ttb_env.cli.simulate`);
* ``bench``: a benchmark suite for several policies (:mod:`ttb_env.cli.bench`);
* ``converge``: convergence in ``mr``, ``mb``, ``dt`` and the FE ``h`` (:mod:`ttb_env.cli.converge`);
* ``reproduce``: the paper's Figs. 4-11 (:mod:`ttb_env.cli.reproduce`);
* ``study``: the studies behind the docs' other figures and tables (:mod:`ttb_env.cli.study`).

Each module has ``add_parser(subparsers)`` (its options; heavy imports stay inside its ``run``) and
``run(args) -> int``.  ``python -m ttb_env.cli`` is ``ttb``; ``python -m ttb_env.studies`` has only
``converge``, ``reproduce`` and ``study``.
"""

from __future__ import annotations

import argparse

from . import bench, converge, reproduce, simulate, study
from .simulate import SIMULATE_KEYS

#: the subcommands of ``ttb``, in the order of ``ttb --help``
COMMANDS = (simulate, bench, converge, reproduce, study)

__all__ = ["COMMANDS", "SIMULATE_KEYS", "build_parser", "main", "run"]


def build_parser(commands=COMMANDS, description: str = "Train-track-bridge dynamics (substructure method)."
                 ) -> argparse.ArgumentParser:
    """The ``ttb`` parser with the subcommands of the modules ``commands``."""
    p = argparse.ArgumentParser(prog="ttb", description=description)
    sub = p.add_subparsers(dest="command", required=True)
    for c in commands:
        c.add_parser(sub)
    return p


def run(parser: argparse.ArgumentParser, argv=None) -> int:
    """Parse ``argv`` and run the chosen subcommand; a ``ValueError`` (bad input) exits with status 2."""
    a = parser.parse_args(argv)
    try:
        return a.func(a)
    except ValueError as e:
        parser.exit(2, f"ttb: error: {e}\n")


def main(argv=None) -> int:
    """``ttb``: run the subcommand of ``argv`` (default: the process's arguments); its exit status."""
    return run(build_parser(), argv)
