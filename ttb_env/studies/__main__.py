"""``python -m ttb_env.studies converge|reproduce|study ...``: the study commands of ``ttb`` on their own."""

import sys

from ..cli import build_parser, converge, reproduce, run, study

sys.exit(run(build_parser((converge, reproduce, study),
                          "Convergence study, the paper's figures and the docs' other studies.")))
