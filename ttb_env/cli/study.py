"""``ttb study NAME [options]``: the studies behind the docs' figures and tables, one module each.

Every study is a module with ``main(argv, prog) -> int`` (its own options: ``ttb study NAME --help``).
The studies that need ``agents/`` (the baselines, SB3) run the same way by ``python -m agents.studies NAME``
(:mod:`agents.studies`): ``ttb_env`` never imports ``agents``.
"""

from __future__ import annotations

import argparse
import importlib

#: name -> (module, what it makes)
STUDIES = {
    "entry-transient": ("ttb_env.studies.entry_transient",
                        "the paper's entry transient and its removal in the envs (docs/entry_transient.md, "
                        "docs/img/entry_transient.png)"),
    "line-transient": ("ttb_env.studies.line_transient",
                       "no transient where spans enter or leave a line's model (docs/environments.md, "
                       "docs/img/line_transient.png)"),
    "fe-line-agreement": ("ttb_env.studies.fe_line_agreement",
                          "the substructure line solver against the FE line solver, the viaduct's DMF "
                          "(docs/lines.md, docs/img/viaduct_dmf.png)"),
}


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``study`` on the ``ttb`` parser's ``subparsers``."""
    s = subparsers.add_parser("study", help="run a study behind the docs' figures and tables",
                              description=describe(STUDIES, "ttb study"),
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(s, STUDIES, "ttb study")
    s.set_defaults(func=run)
    return s


def run(a) -> int:
    """Run the study of the parsed arguments ``a`` (its name and its own options)."""
    return run_study(STUDIES, a.name, a.args, "ttb study")


def add_arguments(p: argparse.ArgumentParser, studies, prog: str) -> None:
    """The study's name (one of ``studies``) and the options passed on to it."""
    p.add_argument("name", choices=sorted(studies), metavar="NAME", help="the study: " + ", ".join(sorted(studies)))
    p.add_argument("args", nargs=argparse.REMAINDER, help=f"the study's own options ({prog} NAME --help)")


def describe(studies, prog: str) -> str:
    """The list of ``studies`` and what each makes, for ``--help``."""
    return "Studies:\n\n" + "\n".join(f"  {prog} {n}: {what}" for n, (_, what) in sorted(studies.items()))


def run_study(studies, name: str, argv, prog: str) -> int:
    """Run the study ``name`` of ``studies`` with its options ``argv``; its exit status."""
    module = importlib.import_module(studies[name][0])
    return module.main(list(argv), prog=f"{prog} {name}")
