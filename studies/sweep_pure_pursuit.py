"""Pure pursuit gains: look-ahead × speed gain on paper-gps → table + figures.

    .venv/bin/python studies/sweep_pure_pursuit.py [--out DIR] [--workers N] [--scheduler ADDR] [--seeds N] [--set KEY=VALUE ...]
"""

import sys

from optnav.sweep.report import study_main

if __name__ == "__main__":
    sys.exit(study_main("sweep_pure_pursuit.toml", by=["pure_pursuit.lookahead", "pure_pursuit.speed_gain"]))
