"""Sensor ablation (GPS noise / outages, single vs dual IMU, U-Net vs oracle) → table + figures.

    .venv/bin/python studies/ablation_sensors.py [--out DIR] [--workers N] [--scheduler ADDR] [--seeds N] [--set KEY=VALUE ...]
    (--set sim.ideal=true: the same study on the ideal field, into its own --out)
"""

import sys

from optnav.sweep.report import study_main

if __name__ == "__main__":
    sys.exit(study_main("ablation_sensors.toml", by=["variant"]))
