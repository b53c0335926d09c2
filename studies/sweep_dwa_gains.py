"""DWA gains α, β, γ on visual row navigation (oracle perception) → table + figures.

    .venv/bin/python studies/sweep_dwa_gains.py [--out DIR] [--workers N] [--scheduler ADDR] [--seeds N] [--set KEY=VALUE ...]
    (--set sim.ideal=true: the same study on the ideal field, into its own --out)
"""

import sys

from optnav.sweep.report import study_main

if __name__ == "__main__":
    sys.exit(study_main("sweep_dwa_gains.toml", by=["dwa.critics.heading.weight", "dwa.critics.clearance.weight", "dwa.critics.velocity.weight"]))
