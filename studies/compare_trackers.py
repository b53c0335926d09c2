"""Pure pursuit vs NMPC vs LTV-MPC on rough ground → table + figures (box plots, lateral error along the path).

    .venv/bin/python studies/compare_trackers.py [--out DIR] [--workers N] [--scheduler ADDR] [--seeds N] [--set KEY=VALUE ...]
"""

import sys

from optnav.sweep.report import study_main

if __name__ == "__main__":
    sys.exit(study_main("compare_trackers.toml", by=["variant"]))
