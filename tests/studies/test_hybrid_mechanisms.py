"""studies/hybrid_mechanisms.py: one run per variant at the shipped medoid, and where the hand-over happens."""

import json
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from repo_paths import ROOT

sys.path.insert(0, str(ROOT / "studies"))
import hybrid_mechanisms as hm  # noqa: E402


def test_one_run_per_variant_on_the_scenarios_own_seeds():
    from optnav.sweep.design import validate_points

    cfg = hm.sweep_config(2)
    specs = cfg.runs(None)
    validate_points(cfg, specs)  # every variant's key is a real, in-range scenario key
    assert sorted(s.variant for s in specs) == sorted(hm.VARIANTS) and {s.seed for s in specs} == {0}
    assert cfg.base == "paper-hybrid" and cfg.set["experiment.trials"] == 2 and not cfg.one_trial_per_run
    assert hm.VARIANTS[hm.SHIPPED].set == {}  # the baseline changes nothing


def _trial(folder: Path, x, yaw, mode, row_length=30.0):
    folder.mkdir(parents=True)
    (folder / "scenario.json").write_text(json.dumps({"field": {"row_length": row_length}}))
    pd.DataFrame({"x": x, "yaw": yaw, "mode": pd.Categorical(mode)}).to_parquet(folder / "log.parquet")


def test_handover_is_measured_past_the_row_end_either_way(tmp_path):
    # out of the far end heading +x: switch at x = 30.5 (0.5 m past); out of the near end heading -x:
    # switch at x = -0.3 (0.3 m past); a switch mid-row (x = 15) is no row-end hand-over
    _trial(tmp_path / "trial_1", x=[29.0, 30.5, 31.0, 15.0, 15.2], yaw=[0, 0, 0, 0, 0], mode=["dwa", "gps", "gps", "dwa", "gps"])
    _trial(tmp_path / "trial_2", x=[1.0, -0.3, -1.0], yaw=[math.pi] * 3, mode=["dwa", "gps", "gps"])
    assert hm.handover_past_row_end(tmp_path) == np.mean([0.5, 0.3])
    early = tmp_path / "early"
    _trial(early / "trial_1", x=[29.0, 29.4], yaw=[0, 0], mode=["dwa", "gps"])  # before the row's end: negative
    assert abs(hm.handover_past_row_end(early) + 0.6) < 1e-9
