"""``python -m agents.studies NAME [options]``: run one of :data:`agents.studies.STUDIES`."""

import argparse
import sys

from ttb_env.cli.study import add_arguments, describe, run_study

from . import STUDIES

PROG = "python -m agents.studies"
p = argparse.ArgumentParser(prog=PROG, description=describe(STUDIES, PROG),
                            formatter_class=argparse.RawDescriptionHelpFormatter)
add_arguments(p, STUDIES, PROG)
a = p.parse_args()
sys.exit(run_study(STUDIES, a.name, a.args, PROG))
