"""studies/compare_local_planners.py's verdict: NMPC vs pure pursuit in the turns, paired by (field, seed)."""

from __future__ import annotations

import sys

import pandas as pd
import pytest
from repo_paths import ROOT

sys.path.insert(0, str(ROOT / "studies"))

import compare_local_planners as clp  # noqa: E402

M = "metric."


def table(turns: dict[str, list[float]], fields=("candidate_1", "candidate_3")) -> pd.DataFrame:
    rows = []
    for p, vals in turns.items():
        for k, v in enumerate(vals):
            f, seed = fields[k // 2], k % 2
            rows.append({"variant": f"{p}@{f}", "seed": seed, "status": "ok", M + "lateral_error_turns_mean_cm": v,
                         M + "lateral_error_mean_cm": v / 2, M + "lateral_error_rows_mean_cm": 3.0, M + "plants_run_over": k % 2,
                         M + "trials_completed": 1})
    return pd.DataFrame(rows)


ARMS = ("dwa", "pure_pursuit", "nmpc")
VERDICT = (("nmpc", "pure_pursuit", "NMPC vs pure pursuit"),)


def test_the_verdict_is_the_paired_difference_in_the_turns():
    t = table({"dwa": [9.0, 9.0, 9.0, 9.0], "pure_pursuit": [10.0, 12.0, 8.0, 10.0], "nmpc": [7.0, 10.0, 6.0, 9.0]})
    s = clp.summarise(t, ARMS, VERDICT)
    v = s["verdicts"][0]
    assert v["pairs"] == 4 and v["per_pair"] == [-3.0, -2.0, -2.0, -1.0]  # nmpc − pure pursuit, per (field, seed)
    assert v["difference_mean"] == pytest.approx(-2.0) and v["a_beats_b"] and v["significant"] and v["a_wins"] == 4
    assert v["ratio"] == pytest.approx(8.0 / 10.0)
    pp = s["planners"]["pure_pursuit"]
    assert pp["turns"]["mean"] == pytest.approx(10.0) and pp["share_zero_run_over"] == 0.5 and pp["all_completed"]
    md = clp.markdown(s, {"commit": "abc", "scenario_field-best": "h"}, {}, None)
    assert "`nmpc` beats `pure_pursuit`" in md and "-2.00 cm" in md


def test_a_worse_nmpc_or_a_failed_run_is_reported_as_such():
    t = table({"dwa": [9.0] * 4, "pure_pursuit": [10.0, 12.0, 8.0, 10.0], "nmpc": [11.0, 12.5, 9.0, 11.0]})
    t.loc[(t["variant"] == "nmpc@candidate_3") & (t["seed"] == 1), "status"] = "failed"
    s = clp.summarise(t, ARMS, VERDICT)
    v = s["verdicts"][0]
    assert v["pairs"] == 3 and v["difference_mean"] > 0 and not v["a_beats_b"]
    assert s["planners"]["nmpc"]["failed"] == 1 and not s["planners"]["nmpc"]["all_completed"]
    assert "does not beat" in clp.markdown(s, {"commit": "abc", "scenario_field-best": "h"}, {}, None)


def test_the_report_only_page_keeps_the_cells_every_arm_ran():
    t = table({"dwa": [9.0] * 4, "pure_pursuit": [10.0] * 4, "nmpc": [8.0] * 4})
    t = t[~((t["variant"] == "nmpc@candidate_3") & (t["seed"] == 0))]  # a run not made yet
    kept = clp.complete_fields(t, ARMS)
    cells = set(zip(kept["variant"].str.partition("@")[2], kept["seed"]))
    assert cells == {("candidate_1", 0), ("candidate_1", 1), ("candidate_3", 1)} and len(kept) == 9
