"""Field-imperfection ablation on paper-gps: each imperfection of paper-gps-field alone, and all → table + figures.

    .venv/bin/python studies/ablation_realism.py [--out DIR] [--workers N] [--scheduler ADDR] [--seeds N] [--set KEY=VALUE ...]
"""

import sys

from optnav.sweep.report import MAIN_METRICS, study_main

METRICS = (*MAIN_METRICS, "paper_measure_mean_cm", "true_vs_recording_mean_cm", "est_err_mean_m")

if __name__ == "__main__":
    sys.exit(study_main("ablation_realism.toml", by=["variant"], metrics=METRICS))
